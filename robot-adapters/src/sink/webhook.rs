//! The webhook sink: every [`StatusEvent`] POSTed as JSON to each configured URL.
//!
//! Each URL has its own worker and queue, so a slow or dead receiver delays only itself. Events go
//! out one at a time, in order. Headers on every request:
//!
//! | header | value |
//! |---|---|
//! | `Content-Type` | `application/json` |
//! | `X-Tend-Seq` | the event's `seq` |
//! | `Idempotency-Key` | `<run>-<seq>`: `run` is the sink's start time in ms, so a key is never reused after a restart |
//! | `X-Tend-Signature` | `sha256=<hex HMAC-SHA256 of the body>` with `secret` as the key (only when `secret` is set) |
//!
//! A retry resends the same body and headers, so a receiver de-duplicates on `Idempotency-Key`.
//!
//! Delivery: a 2xx answer delivers the event. Network errors, timeouts (`timeout_ms` for the whole
//! exchange), 5xx and 429 are retried with exponential backoff (`backoff_min_ms` doubling to
//! `backoff_max_ms`), waiting as long as a `Retry-After` header asks (seconds or an HTTP date; at
//! most `retry_after_max_ms`), up to `max_attempts` attempts; then the event is given up and the
//! next one sent. Any other answer (4xx, 3xx: redirects are not followed) is not retried: the event
//! is given up at once and the answer is in `last_error`. Given-up events count in
//! [`SinkStatus::failures`] like failed attempts.
//!
//! Queue: `queue` events per URL (256 by default) wait behind the one being delivered. When it is
//! full the **oldest waiting** event is dropped and counted in [`SinkStatus::superseded`]: the
//! newest state matters most, and receivers see the gap in `X-Tend-Seq`. `report` never blocks.
//!
//! `https://` works through rustls with the *ring* provider (no aws-lc C build) and the system's
//! certificate store, plus the CA certificates of `ca_file` when it is set (a shop's own CA).

use super::config::WebhookConfig;
use super::{Confirmed, SinkError, SinkStartError, SinkStatus, StatusSink, check_config};
use crate::Backoff;
use hmac::{Hmac, Mac};
use machine_state::StatusEvent;
use sha2::Sha256;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tokio::sync::{Notify, watch};
use tokio::task::AbortHandle;

/// The value of `X-Tend-Signature` for `body`: `sha256=` and the hex HMAC-SHA256 keyed by `secret`.
pub fn signature(secret: &[u8], body: &[u8]) -> String {
    // HMAC takes keys of any length; `new_from_slice` cannot fail for it.
    let Ok(mut mac) = Hmac::<Sha256>::new_from_slice(secret) else {
        return String::new();
    };
    mac.update(body);
    let digest = mac.finalize().into_bytes();
    let mut out = String::with_capacity(7 + 64);
    out.push_str("sha256=");
    for b in digest {
        out.push_str(&format!("{b:02x}"));
    }
    out
}

/// One receiver's delivery state, as [`WebhookSink::url_status`] reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct UrlStatus {
    /// The receiver.
    pub url: String,
    /// Its progress: `confirmed` is the newest event it accepted.
    pub status: SinkStatus,
    /// Events waiting in its queue (not counting the one being delivered).
    pub queued: usize,
}

/// POSTs tend's events to webhook receivers. Cheap to share; see [`StatusSink`] and the module
/// docs. Dropping it stops the workers; waiting events are lost.
pub struct WebhookSink {
    targets: Vec<Arc<Target>>,
    statuses: Arc<watch::Sender<Vec<SinkStatus>>>,
    latest: Mutex<Option<Confirmed>>,
    workers: Vec<AbortHandle>,
}

struct Target {
    url: String,
    queue: Mutex<VecDeque<StatusEvent>>,
    cap: usize,
    wake: Notify,
}

impl Target {
    fn queue(&self) -> MutexGuard<'_, VecDeque<StatusEvent>> {
        // Plain pushes and pops cannot leave the queue inconsistent: use it even if poisoned.
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl WebhookSink {
    /// Checks the config, builds the HTTP client and starts one worker per URL on the current
    /// tokio runtime.
    pub async fn start(config: WebhookConfig) -> Result<WebhookSink, SinkStartError> {
        check_config("webhook", config.problems())?;
        crate::ensure_tls_provider();
        let timeout = Duration::from_millis(config.timeout_ms);
        let roots = config
            .ca_certificates()
            .map_err(|e| SinkStartError::Http(e.to_string()))?;
        let client = reqwest::Client::builder()
            .tls_certs_merge(roots)
            .timeout(timeout)
            .connect_timeout(timeout)
            .redirect(reqwest::redirect::Policy::none())
            .user_agent(concat!("tend/", env!("CARGO_PKG_VERSION")))
            .build()
            .map_err(|e| SinkStartError::Http(e.to_string()))?;
        let run = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default()
            .as_millis();
        let statuses = Arc::new(watch::channel(vec![SinkStatus::default(); config.urls.len()]).0);
        let mut targets = Vec::new();
        let mut workers = Vec::new();
        for (index, url) in config.urls.iter().enumerate() {
            let target = Arc::new(Target {
                url: url.clone(),
                queue: Mutex::new(VecDeque::new()),
                cap: config.queue.max(1),
                wake: Notify::new(),
            });
            let worker = Worker {
                index,
                target: target.clone(),
                client: client.clone(),
                statuses: statuses.clone(),
                secret: config.secret.clone(),
                run,
                timeout,
                max_attempts: config.max_attempts.max(1),
                backoff: Backoff::new(
                    Duration::from_millis(config.backoff_min_ms),
                    Duration::from_millis(config.backoff_max_ms),
                ),
                retry_after_max: Duration::from_millis(config.retry_after_max_ms),
            };
            workers.push(tokio::spawn(worker.run()).abort_handle());
            targets.push(target);
        }
        Ok(WebhookSink {
            targets,
            statuses,
            latest: Mutex::new(None),
            workers,
        })
    }

    /// Each receiver's delivery state, in the order of `urls`.
    pub fn url_status(&self) -> Vec<UrlStatus> {
        let statuses = self.statuses.borrow();
        self.targets
            .iter()
            .zip(statuses.iter())
            .map(|(t, s)| UrlStatus {
                url: t.url.clone(),
                status: s.clone(),
                queued: t.queue().len(),
            })
            .collect()
    }

    /// Waits until every receiver accepted event `seq` (or a newer one); the status then, or
    /// `None` after `wait`.
    pub async fn wait_confirmed(&self, seq: u64, wait: Duration) -> Option<SinkStatus> {
        let mut rx = self.statuses.subscribe();
        let ok = |v: &Vec<SinkStatus>| v.iter().all(|s| s.confirmed.is_some_and(|c| c.seq >= seq));
        tokio::time::timeout(wait, rx.wait_for(ok))
            .await
            .ok()?
            .ok()?;
        Some(self.status())
    }
}

impl Drop for WebhookSink {
    fn drop(&mut self) {
        for w in &self.workers {
            w.abort();
        }
    }
}

impl StatusSink for WebhookSink {
    fn name(&self) -> &str {
        "webhook"
    }

    fn report(&self, event: &StatusEvent) -> Result<(), SinkError> {
        if self.workers.iter().any(|w| w.is_finished()) {
            return Err(SinkError::Stopped("webhook".into()));
        }
        let latest = Some(Confirmed {
            seq: event.seq,
            execution: event.state.execution,
        });
        *self.latest.lock().unwrap_or_else(|p| p.into_inner()) = latest;
        self.statuses
            .send_modify(|v| v.iter_mut().for_each(|s| s.latest = latest));
        for (i, t) in self.targets.iter().enumerate() {
            let dropped = {
                let mut q = t.queue();
                q.push_back(event.clone());
                let mut dropped = 0;
                while q.len() > t.cap {
                    q.pop_front();
                    dropped += 1;
                }
                dropped
            };
            if dropped > 0 {
                tracing::warn!(url = %t.url, "webhook: queue full; dropped the oldest waiting event");
                self.statuses.send_modify(|v| v[i].superseded += dropped);
            }
            t.wake.notify_one();
        }
        Ok(())
    }

    /// All receivers together: `confirmed` is the newest event every receiver accepted; counters
    /// are sums; `last_error` is a receiver's last error, naming its URL.
    fn status(&self) -> SinkStatus {
        let statuses = self.statuses.borrow();
        let confirmed = statuses
            .iter()
            .map(|s| s.confirmed)
            .try_fold(None::<Confirmed>, |acc, c| {
                let c = c?;
                Some(Some(match acc {
                    Some(a) if a.seq <= c.seq => a,
                    _ => c,
                }))
            })
            .flatten();
        SinkStatus {
            confirmed,
            latest: *self.latest.lock().unwrap_or_else(|p| p.into_inner()),
            writes: statuses.iter().map(|s| s.writes).sum(),
            failures: statuses.iter().map(|s| s.failures).sum(),
            superseded: statuses.iter().map(|s| s.superseded).sum(),
            last_error: statuses.iter().find_map(|s| s.last_error.clone()),
        }
    }
}

struct Worker {
    index: usize,
    target: Arc<Target>,
    client: reqwest::Client,
    statuses: Arc<watch::Sender<Vec<SinkStatus>>>,
    secret: Option<String>,
    run: u128,
    timeout: Duration,
    max_attempts: u32,
    backoff: Backoff,
    retry_after_max: Duration,
}

/// How one attempt ended.
enum Outcome {
    Delivered,
    /// Worth another try, after `Retry-After` if the receiver sent one.
    Retry(String, Option<Duration>),
    /// Retrying would not help.
    Refused(String),
}

impl Worker {
    async fn run(mut self) {
        loop {
            let next = self.target.queue().pop_front();
            match next {
                Some(ev) => self.deliver(&ev).await,
                None => self.target.wake.notified().await,
            }
        }
    }

    fn update(&self, f: impl FnOnce(&mut SinkStatus)) {
        self.statuses.send_modify(|v| f(&mut v[self.index]));
    }

    async fn deliver(&mut self, ev: &StatusEvent) {
        let body = match serde_json::to_vec(ev) {
            Ok(b) => b,
            Err(e) => {
                let msg = format!(
                    "{}: event {} cannot be written as JSON: {e}",
                    self.target.url, ev.seq
                );
                self.update(|s| {
                    s.failures += 1;
                    s.last_error = Some(msg);
                });
                return;
            }
        };
        let signature = self.secret.as_ref().map(|k| signature(k.as_bytes(), &body));
        self.backoff.reset();
        for attempt in 1..=self.max_attempts {
            let outcome = self.attempt(ev.seq, &body, signature.as_deref()).await;
            let url = &self.target.url;
            let (msg, retry_after) = match outcome {
                Outcome::Delivered => {
                    self.update(|s| {
                        s.writes += 1;
                        s.confirmed = Some(Confirmed {
                            seq: ev.seq,
                            execution: ev.state.execution,
                        });
                        s.last_error = None;
                    });
                    return;
                }
                Outcome::Refused(why) => {
                    let msg = format!("{url}: event {} refused, not retried: {why}", ev.seq);
                    tracing::warn!("webhook: {msg}");
                    self.update(|s| {
                        s.failures += 1;
                        s.last_error = Some(msg);
                    });
                    return;
                }
                Outcome::Retry(why, after) => (why, after),
            };
            let last = attempt == self.max_attempts;
            let msg = if last {
                format!(
                    "{url}: event {} given up after {attempt} attempts: {msg}",
                    ev.seq
                )
            } else {
                format!("{url}: event {} attempt {attempt} failed: {msg}", ev.seq)
            };
            tracing::warn!("webhook: {msg}");
            self.update(|s| {
                s.failures += 1;
                s.last_error = Some(msg);
            });
            if last {
                return;
            }
            let backoff = self.backoff.fail();
            let wait = retry_after.map_or(backoff, |d| d.min(self.retry_after_max));
            tokio::time::sleep(wait).await;
        }
    }

    async fn attempt(&self, seq: u64, body: &[u8], signature: Option<&str>) -> Outcome {
        let mut req = self
            .client
            .post(&self.target.url)
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .header("X-Tend-Seq", seq.to_string())
            .header("Idempotency-Key", format!("{}-{seq}", self.run))
            .body(body.to_vec());
        if let Some(sig) = signature {
            req = req.header("X-Tend-Signature", sig);
        }
        let resp = match req.send().await {
            Ok(r) => r,
            Err(e) if e.is_timeout() => {
                return Outcome::Retry(
                    format!("no answer within {:?} (webhook.timeout_ms)", self.timeout),
                    None,
                );
            }
            Err(e) if e.is_connect() => {
                let chain = error_chain(&e);
                // rustls names certificate failures "invalid peer certificate: ...".
                let hint = if chain.contains("certificate") {
                    "the receiver's certificate is not trusted: set webhook.ca_file to the PEM \
                     file of the CA that signed it"
                } else {
                    "is the receiver running?"
                };
                return Outcome::Retry(format!("cannot connect ({chain}); {hint}"), None);
            }
            Err(e) => return Outcome::Retry(error_chain(&e), None),
        };
        let code = resp.status();
        if code.is_success() {
            return Outcome::Delivered;
        }
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(parse_retry_after);
        let mut resp = resp;
        let snippet = match tokio::time::timeout(self.timeout, resp.chunk()).await {
            Ok(Ok(Some(bytes))) => {
                format!(": {}", printable(&bytes, 200))
            }
            _ => String::new(),
        };
        let why = format!("HTTP {code}{snippet}");
        if code.as_u16() == 429 || code.is_server_error() {
            Outcome::Retry(why, retry_after)
        } else if code.is_redirection() {
            Outcome::Refused(format!(
                "{why} (redirects are not followed: configure the final URL)"
            ))
        } else {
            Outcome::Refused(why)
        }
    }
}

/// Up to `max` characters of a receiver's answer for a message: control characters (a binary
/// body, terminal escapes) become spaces, runs of space one, and what is not UTF-8 `?`.
fn printable(bytes: &[u8], max: usize) -> String {
    let text = String::from_utf8_lossy(bytes);
    let mut out = String::new();
    for c in text.chars().take(max) {
        let c = match c {
            '\u{FFFD}' => '?',
            c if c.is_control() => ' ',
            c => c,
        };
        if !(c == ' ' && (out.is_empty() || out.ends_with(' '))) {
            out.push(c);
        }
    }
    out.trim_end().to_string()
}

fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        out.push_str(": ");
        out.push_str(&s.to_string());
        source = s.source();
    }
    out
}

/// `Retry-After` as seconds (`120`) or an HTTP date (`Wed, 21 Oct 2026 07:28:00 GMT`).
pub(crate) fn parse_retry_after(v: &str) -> Option<Duration> {
    let v = v.trim();
    if let Ok(secs) = v.parse::<u64>() {
        return Some(Duration::from_secs(secs));
    }
    let at = httpdate::parse_http_date(v).ok()?;
    Some(at.duration_since(SystemTime::now()).unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signature_matches_a_known_hmac() {
        // RFC 4231 test case 2.
        assert_eq!(
            signature(b"Jefe", b"what do ya want for nothing?"),
            "sha256=5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
        );
    }

    #[test]
    fn retry_after_in_seconds_or_as_a_date() {
        assert_eq!(parse_retry_after(" 3 "), Some(Duration::from_secs(3)));
        assert_eq!(
            parse_retry_after("Wed, 21 Oct 2015 07:28:00 GMT"),
            Some(Duration::ZERO)
        );
        let later = httpdate::fmt_http_date(SystemTime::now() + Duration::from_secs(100));
        let d = parse_retry_after(&later).unwrap();
        assert!(
            d > Duration::from_secs(90) && d <= Duration::from_secs(100),
            "{d:?}"
        );
        assert_eq!(parse_retry_after("soon"), None);
    }

    #[test]
    fn a_receivers_answer_is_quoted_printable_and_short() {
        // A binary or escape-laden body must not reach logs and /healthz as raw bytes.
        assert_eq!(
            printable(b"\x00\xff\xff  bad\r\n\x1b[31mred\x1b[0m\tend", 200),
            "?? bad [31mred [0m end"
        );
        assert_eq!(printable(b"  ok  ", 200), "ok");
        assert_eq!(
            printable("é".repeat(300).as_bytes(), 200).chars().count(),
            200
        );
    }
}
