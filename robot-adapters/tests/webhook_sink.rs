//! The webhook sink against a small HTTP/1.1 server on loopback that answers from a script:
//! retries on 503 and 429 (with `Retry-After`), no retry on 400, timeouts, order, headers (seq,
//! idempotency key, an HMAC signature checked with the secret), independent receivers, queue
//! overflow, an https:// URL whose TLS handshake fails, and an https:// receiver whose certificate
//! is signed by a CA that only `ca_file` trusts (the test certificates in `tests/data/tls/`).

use hmac::{Hmac, Mac};
use machine_state::{Execution, MachineState, StatusEvent};
use robot_adapters::{StatusSink, WebhookConfig, WebhookSink};
use sha2::Sha256;
use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::TcpListener;

const WAIT: Duration = Duration::from_secs(10);

/// How the server answers one request.
#[derive(Clone)]
struct Answer {
    status: u16,
    headers: Vec<(&'static str, &'static str)>,
    body: &'static str,
    delay: Duration,
}

fn answer(status: u16) -> Answer {
    Answer {
        status,
        headers: Vec::new(),
        body: "",
        delay: Duration::ZERO,
    }
}

/// A request as the server received it.
#[derive(Clone, Debug)]
struct Received {
    at: Instant,
    headers: HashMap<String, String>,
    body: Vec<u8>,
}

impl Received {
    fn seq(&self) -> u64 {
        self.headers["x-tend-seq"].parse().unwrap()
    }
}

#[derive(Clone)]
struct Server {
    addr: SocketAddr,
    script: Arc<Mutex<VecDeque<Answer>>>,
    received: Arc<Mutex<Vec<Received>>>,
}

impl Server {
    /// Answers from `script` in order, then 200.
    async fn start(script: Vec<Answer>) -> Server {
        Self::start_with(script, None).await
    }

    /// As [`Server::start`], over TLS with the test server certificate (for `localhost` and
    /// 127.0.0.1, signed by the test CA `tests/data/tls/ca.pem`). A failed handshake closes
    /// the connection.
    async fn start_tls(script: Vec<Answer>) -> Server {
        use rustls_pki_types::pem::PemObject;
        use rustls_pki_types::{CertificateDer, PrivateKeyDer};
        let certs: Vec<CertificateDer<'static>> =
            CertificateDer::pem_file_iter(tls_data("server.pem"))
                .unwrap()
                .map(Result::unwrap)
                .collect();
        let key = PrivateKeyDer::from_pem_file(tls_data("server.key")).unwrap();
        // ring, as the sink uses (rustls deprecates it for lacking post-quantum key exchange).
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let tls = rustls::ServerConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .unwrap()
            .with_no_client_auth()
            .with_single_cert(certs, key)
            .unwrap();
        Self::start_with(script, Some(tokio_rustls::TlsAcceptor::from(Arc::new(tls)))).await
    }

    /// Listens on loopback; each connection is served in plain or, with `tls`, after the
    /// handshake.
    async fn start_with(script: Vec<Answer>, tls: Option<tokio_rustls::TlsAcceptor>) -> Server {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let server = Server {
            addr: listener.local_addr().unwrap(),
            script: Arc::new(Mutex::new(script.into())),
            received: Arc::default(),
        };
        let s = server.clone();
        tokio::spawn(async move {
            while let Ok((stream, _)) = listener.accept().await {
                let (s, tls) = (s.clone(), tls.clone());
                tokio::spawn(async move {
                    match tls {
                        None => s.serve(stream).await,
                        Some(tls) => {
                            if let Ok(stream) = tls.accept(stream).await {
                                s.serve(stream).await;
                            }
                        }
                    }
                });
            }
        });
        server
    }

    fn url(&self) -> String {
        format!("http://{}/hook", self.addr)
    }

    /// One request per connection (answers say `Connection: close`); garbage closes it.
    async fn serve(&self, mut stream: impl AsyncRead + AsyncWrite + Unpin) {
        let mut buf = Vec::new();
        let mut chunk = [0u8; 4096];
        let head_end = loop {
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i;
            }
            match stream.read(&mut chunk).await {
                Ok(0) | Err(_) => return,
                Ok(n) => buf.extend_from_slice(&chunk[..n]),
            }
            if buf.len() > 64 * 1024 {
                return;
            }
        };
        let Ok(head) = std::str::from_utf8(&buf[..head_end]) else {
            return;
        };
        let mut lines = head.split("\r\n");
        let Some(request_line) = lines.next() else {
            return;
        };
        if !request_line.starts_with("POST /hook HTTP/1.1") {
            return;
        }
        let headers: HashMap<String, String> = lines
            .filter_map(|l| l.split_once(':'))
            .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
            .collect();
        let len: usize = headers
            .get("content-length")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        let mut body = buf[head_end + 4..].to_vec();
        while body.len() < len {
            match stream.read(&mut chunk).await {
                Ok(0) | Err(_) => return,
                Ok(n) => body.extend_from_slice(&chunk[..n]),
            }
        }
        self.received.lock().unwrap().push(Received {
            at: Instant::now(),
            headers,
            body,
        });
        let a = self
            .script
            .lock()
            .unwrap()
            .pop_front()
            .unwrap_or_else(|| answer(200));
        tokio::time::sleep(a.delay).await;
        let mut resp = format!(
            "HTTP/1.1 {} X\r\nContent-Length: {}\r\nConnection: close\r\n",
            a.status,
            a.body.len()
        );
        for (k, v) in &a.headers {
            resp.push_str(&format!("{k}: {v}\r\n"));
        }
        resp.push_str("\r\n");
        resp.push_str(a.body);
        stream.write_all(resp.as_bytes()).await.ok();
        stream.shutdown().await.ok();
    }

    fn received(&self) -> Vec<Received> {
        self.received.lock().unwrap().clone()
    }

    fn seqs(&self) -> Vec<u64> {
        self.received().iter().map(Received::seq).collect()
    }

    async fn wait_requests(&self, n: usize) {
        wait_until(&format!("{n} requests"), || self.received().len() >= n).await;
    }
}

async fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + WAIT;
    while !f() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

fn event(seq: u64, execution: Execution) -> StatusEvent {
    let mut state = MachineState::unavailable(seq as f64);
    state.execution = execution;
    state.confidence = 0.8;
    StatusEvent {
        seq,
        previous: Execution::Unavailable,
        state,
    }
}

fn tls_data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/tls")
        .join(name)
}

fn config(urls: Vec<String>) -> WebhookConfig {
    WebhookConfig {
        urls,
        timeout_ms: 2_000,
        backoff_min_ms: 10,
        backoff_max_ms: 40,
        ..Default::default()
    }
}

#[tokio::test]
async fn retries_503_then_delivers_in_order_with_signed_headers() {
    let server = Server::start(vec![answer(503), answer(502)]).await;
    let mut c = config(vec![server.url()]);
    c.secret = Some("s3cret".into());
    let sink = WebhookSink::start(c).await.unwrap();
    let events: Vec<_> = (1..=3).map(|s| event(s, Execution::Active)).collect();
    for ev in &events {
        sink.report(ev).unwrap();
    }
    let st = sink.wait_confirmed(3, WAIT).await.expect("all delivered");
    assert_eq!(
        server.seqs(),
        vec![1, 1, 1, 2, 3],
        "two retries of 1, then in order"
    );
    assert_eq!(st.writes, 3);
    assert_eq!(st.failures, 2);
    assert!(st.last_error.is_none());
    assert!(st.up_to_date());

    let got = server.received();
    let key = |r: &Received| r.headers["idempotency-key"].clone();
    assert_eq!(
        key(&got[0]),
        key(&got[1]),
        "a retry keeps its idempotency key"
    );
    assert_eq!(key(&got[1]), key(&got[2]));
    assert_ne!(key(&got[2]), key(&got[3]));
    assert!(key(&got[3]).ends_with("-2"), "{}", key(&got[3]));
    for (r, ev) in got[2..].iter().zip(&events) {
        assert_eq!(r.headers["content-type"], "application/json");
        let body: StatusEvent = serde_json::from_slice(&r.body).unwrap();
        assert_eq!(&body, ev);
        // The receiver's check: HMAC-SHA256 of the raw body with the shared secret.
        let mut mac = Hmac::<Sha256>::new_from_slice(b"s3cret").unwrap();
        mac.update(&r.body);
        let hex: String = mac
            .finalize()
            .into_bytes()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(r.headers["x-tend-signature"], format!("sha256={hex}"));
    }
    assert_eq!(got[0].body, got[2].body, "a retry sends the same body");
}

#[tokio::test]
async fn no_signature_without_a_secret() {
    let server = Server::start(vec![]).await;
    let sink = WebhookSink::start(config(vec![server.url()]))
        .await
        .unwrap();
    sink.report(&event(1, Execution::Ready)).unwrap();
    sink.wait_confirmed(1, WAIT).await.expect("delivered");
    assert!(
        !server.received()[0]
            .headers
            .contains_key("x-tend-signature")
    );
}

#[tokio::test]
async fn retry_after_is_honoured_on_429() {
    let mut busy = answer(429);
    busy.headers = vec![("Retry-After", "1")];
    let server = Server::start(vec![busy]).await;
    let sink = WebhookSink::start(config(vec![server.url()]))
        .await
        .unwrap();
    sink.report(&event(1, Execution::Active)).unwrap();
    sink.wait_confirmed(1, WAIT)
        .await
        .expect("delivered after the wait");
    let got = server.received();
    assert_eq!(got.len(), 2);
    let gap = got[1].at - got[0].at;
    // Without Retry-After the backoff would have waited 10 ms.
    assert!(gap >= Duration::from_millis(900), "retried after {gap:?}");
}

#[tokio::test]
async fn a_400_is_not_retried_and_named_in_last_error() {
    let mut bad = answer(400);
    bad.body = "bad payload: missing cell";
    let server = Server::start(vec![bad]).await;
    let sink = WebhookSink::start(config(vec![server.url()]))
        .await
        .unwrap();
    sink.report(&event(1, Execution::Active)).unwrap();
    wait_until("the refusal is counted", || sink.status().failures == 1).await;
    let err = sink.status().last_error.expect("an error");
    for needle in [
        "HTTP 400",
        "bad payload: missing cell",
        "not retried",
        "event 1",
        &server.url(),
    ] {
        assert!(err.contains(needle), "missing {needle:?} in {err}");
    }
    // The next event goes out; had event 1 been retried, it would have come first.
    sink.report(&event(2, Execution::Ready)).unwrap();
    let st = sink
        .wait_confirmed(2, WAIT)
        .await
        .expect("event 2 delivered");
    assert_eq!(server.seqs(), vec![1, 2]);
    assert_eq!(st.failures, 1);
}

#[tokio::test]
async fn a_slow_receiver_times_out_and_is_retried() {
    let mut slow = answer(200);
    slow.delay = Duration::from_secs(3);
    let server = Server::start(vec![slow]).await;
    let mut c = config(vec![server.url()]);
    c.timeout_ms = 200;
    let sink = WebhookSink::start(c).await.unwrap();
    sink.report(&event(1, Execution::Active)).unwrap();
    wait_until("the timeout is reported", || sink.status().failures >= 1).await;
    let err = sink.status().last_error.expect("an error");
    assert!(err.contains("no answer within 200ms"), "{err}");
    sink.wait_confirmed(1, WAIT)
        .await
        .expect("delivered on the retry");
    assert_eq!(server.seqs(), vec![1, 1]);
}

#[tokio::test]
async fn gives_up_after_max_attempts_and_moves_on() {
    let server = Server::start(vec![answer(500), answer(500), answer(500)]).await;
    let mut c = config(vec![server.url()]);
    c.max_attempts = 3;
    let sink = WebhookSink::start(c).await.unwrap();
    sink.report(&event(1, Execution::Active)).unwrap();
    sink.report(&event(2, Execution::Ready)).unwrap();
    sink.wait_confirmed(2, WAIT)
        .await
        .expect("event 2 delivered");
    assert_eq!(server.seqs(), vec![1, 1, 1, 2]);
    assert_eq!(sink.status().failures, 3);
}

#[tokio::test]
async fn receivers_are_independent_and_a_failed_tls_handshake_is_an_error() {
    let good = Server::start(vec![]).await;
    // An https:// URL to a plain-HTTP server: the TLS handshake fails every time.
    let plain = Server::start(vec![]).await;
    let tls = format!("https://{}/hook", plain.addr);
    let sink = WebhookSink::start(config(vec![good.url(), tls.clone()]))
        .await
        .unwrap();
    for seq in 1..=3 {
        sink.report(&event(seq, Execution::Active)).unwrap();
    }
    wait_until("the good receiver has all three", || {
        sink.url_status()[0]
            .status
            .confirmed
            .is_some_and(|c| c.seq == 3)
    })
    .await;
    assert_eq!(good.seqs(), vec![1, 2, 3]);
    wait_until("the TLS failure is reported", || {
        sink.url_status()[1].status.failures >= 1
    })
    .await;
    let st = &sink.url_status()[1];
    assert_eq!(st.url, tls);
    assert!(st.status.confirmed.is_none());
    let err = st.status.last_error.clone().unwrap_or_default();
    assert!(err.contains(&tls) && err.contains("attempt"), "{err}");
    assert!(plain.received().is_empty(), "no request got through");
    assert!(
        sink.status().confirmed.is_none(),
        "not every receiver has it"
    );
}

#[tokio::test]
async fn a_full_queue_drops_the_oldest_waiting_event() {
    let mut slow = answer(200);
    slow.delay = Duration::from_millis(300);
    let server = Server::start(vec![slow]).await;
    let mut c = config(vec![server.url()]);
    c.queue = 2;
    let sink = WebhookSink::start(c).await.unwrap();
    sink.report(&event(1, Execution::Active)).unwrap();
    server.wait_requests(1).await; // 1 is in flight: the queue holds what comes next
    for seq in 2..=10 {
        sink.report(&event(seq, Execution::Active)).unwrap();
    }
    assert_eq!(sink.status().superseded, 7);
    assert_eq!(sink.url_status()[0].queued, 2);
    sink.wait_confirmed(10, WAIT)
        .await
        .expect("the newest delivered");
    assert_eq!(server.seqs(), vec![1, 9, 10]);
}

#[tokio::test]
async fn a_bad_config_is_refused_with_its_fix() {
    let e = WebhookSink::start(config(vec!["ftp://x/".into()]))
        .await
        .err()
        .expect("refused");
    assert!(
        e.to_string().contains("use an http:// or https:// URL"),
        "{e}"
    );
}

#[tokio::test]
async fn an_https_receiver_is_trusted_through_ca_file_and_refused_without_it() {
    let server = Server::start_tls(vec![answer(503)]).await;
    let url = format!("https://127.0.0.1:{}/hook", server.addr.port());
    // The system's store does not know the test CA: every handshake fails, nothing is sent.
    let untrusted = WebhookSink::start(config(vec![url.clone()])).await.unwrap();
    untrusted.report(&event(1, Execution::Active)).unwrap();
    wait_until("the untrusted certificate is reported", || {
        untrusted.url_status()[0].status.failures >= 1
    })
    .await;
    let err = untrusted.url_status()[0]
        .status
        .last_error
        .clone()
        .unwrap_or_default();
    assert!(
        err.contains(&url) && err.contains("certificate") && err.contains("webhook.ca_file"),
        "{err}"
    );
    assert!(server.received().is_empty(), "no request got through");
    drop(untrusted);
    // With the CA in ca_file: delivered in order, signed, a 503 retried, over TLS.
    let sink = WebhookSink::start(WebhookConfig {
        ca_file: Some(tls_data("ca.pem")),
        secret: Some("s3cret".into()),
        ..config(vec![url.clone()])
    })
    .await
    .unwrap();
    for (seq, e) in [(1, Execution::Active), (2, Execution::Ready)] {
        sink.report(&event(seq, e)).unwrap();
    }
    wait_until("both events confirmed", || {
        sink.status().confirmed.is_some_and(|c| c.seq == 2)
    })
    .await;
    assert_eq!(
        server.seqs(),
        vec![1, 1, 2],
        "the 503 was retried, then in order"
    );
    let last = server.received().pop().unwrap();
    let body: StatusEvent = serde_json::from_slice(&last.body).unwrap();
    assert_eq!(body, event(2, Execution::Ready));
    assert!(last.headers["x-tend-signature"].starts_with("sha256="));
}

#[test]
fn a_bad_ca_file_is_named_with_its_fix() {
    let dir = std::env::temp_dir().join(format!("tend-webhook-ca-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let not_pem = dir.join("not.pem");
    std::fs::write(&not_pem, "hello").unwrap();
    for (path, says) in [
        (dir.join("missing.pem"), "cannot read it"),
        (not_pem, "holds no certificate"),
    ] {
        let cfg = WebhookConfig {
            ca_file: Some(path.clone()),
            ..config(vec!["https://127.0.0.1:9/x".into()])
        };
        let problems = cfg.problems().join("\n");
        assert!(
            problems.contains("webhook.ca_file")
                && problems.contains(says)
                && problems.contains(&path.display().to_string())
                && problems.contains("give the PEM file"),
            "{problems}"
        );
    }
    assert!(
        WebhookConfig {
            ca_file: Some(tls_data("ca.pem")),
            ..config(vec!["https://127.0.0.1:9/x".into()])
        }
        .problems()
        .is_empty()
    );
    std::fs::remove_dir_all(&dir).ok();
}
