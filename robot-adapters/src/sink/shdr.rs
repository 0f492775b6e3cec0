//! The MTConnect SHDR adapter: tend listens, an MTConnect agent (cppagent, MTConnect.NET, ...)
//! connects as it does to any adapter and reads the machine's state as SHDR lines.
//!
//! On connect an agent gets every data item (`UNAVAILABLE` where tend knows nothing), then one line
//! per change carrying only the items that changed; conditions go on lines of their own. An agent's
//! `* PING` is answered `* PONG <heartbeat ms>`. Several agents may connect; one that fails, stalls
//! past the write timeout or goes silent after pinging is dropped without touching the others.
//!
//! ```text
//! 2026-12-13T15:00:00.000000Z|avail|AVAILABLE|execution|ACTIVE|mode|AUTOMATIC|program|O1234|...
//! 2026-12-13T15:00:00.000000Z|system|NORMAL||||
//! 2026-12-13T15:00:04.250000Z|execution|STOPPED|estop|ARMED
//! 2026-12-13T15:00:04.250000Z|system|FAULT|1010|||SPINDLE OVERHEAT
//! ```
//!
//! Data items (the keys are the `id`s a Devices.xml must use; see `robot-adapters/mtconnect/`):
//!
//! | key | MTConnect type | value |
//! |---|---|---|
//! | `avail` | AVAILABILITY | `AVAILABLE` once the screen is read; `UNAVAILABLE` before, and while it cannot be read |
//! | `execution` | EXECUTION | [`mtconnect_execution`]: the MTConnect words as they are; ALARM and EMERGENCY → `STOPPED` |
//! | `mode` | CONTROLLER_MODE | AUTOMATIC, MANUAL, MANUAL_DATA_INPUT, SEMI_AUTOMATIC, EDIT (screen aliases mapped) |
//! | `program` | PROGRAM | the program name as read |
//! | `block` | BLOCK | the block being run, as read |
//! | `line` | LINE_NUMBER | the block's line number |
//! | `path_feedrate` | PATH_FEEDRATE | the feed as the screen shows it (declare its `nativeUnits`) |
//! | `Srpm` | ROTARY_VELOCITY | spindle speed, rev/min |
//! | `estop` | EMERGENCY_STOP | `TRIGGERED` in EMERGENCY, `ARMED` in any other known state |
//! | `partcount` | PART_COUNT | the part count as read |
//! | `system` | SYSTEM (condition) | `FAULT` per active alarm (native code = the alarm code), `NORMAL` without |
//!
//! ALARM becomes `STOPPED` because MTConnect's EXECUTION has no alarm word: a CNC in alarm has stopped
//! its program, and the alarm itself is the `system` condition (a `FAULT` per alarm). EMERGENCY is
//! `STOPPED` too, with `estop` `TRIGGERED`. tend's UNKNOWN and UNAVAILABLE are `UNAVAILABLE` (never a
//! guessed state); UNKNOWN keeps `avail` AVAILABLE (the screen is seen, its state is not sure).
//!
//! Status: [`SinkStatus::confirmed`] is the newest state written to an agent (SHDR has no
//! acknowledgement); `superseded` counts states replaced before any agent was sent them (every
//! state while no agent is connected); `failures` counts agents dropped for an error.
//!
//! Screen text is made safe for the line format: `|` becomes `/`, line breaks, tabs and other
//! control characters become spaces, and text that is empty after that is `UNAVAILABLE`.

use super::config::ShdrConfig;
use super::timestamp::utc_iso8601;
use super::{Confirmed, SinkError, SinkStartError, SinkStatus, StatusSink, check_config};
use machine_state::{Execution, StatusEvent};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, SystemTime};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::AbortHandle;
use tokio::time::Instant;

/// The data item keys, in the order of the full dump (the `system` condition follows on its own
/// line). A Devices.xml for tend uses these as DataItem `id`s.
pub const DATA_ITEM_KEYS: [&str; 10] = [
    "avail",
    "execution",
    "mode",
    "program",
    "block",
    "line",
    "path_feedrate",
    "Srpm",
    "estop",
    "partcount",
];

/// The condition's key.
pub const CONDITION_KEY: &str = "system";

/// A Devices.xml fragment declaring tend's data items, for the agent's device file.
pub const DEVICES_XML: &str = include_str!("../../mtconnect/Devices.xml");

/// Longest line accepted from an agent; longer ones are skipped.
const MAX_AGENT_LINE: usize = 1024;

/// The value of the EXECUTION item for a tend state (see the module docs for the mapping).
pub fn mtconnect_execution(e: Execution) -> &'static str {
    e.mtconnect_execution()
}

/// Makes screen text safe as one SHDR value: no `|`, no line breaks or control characters.
pub fn sanitize(text: &str) -> String {
    let cleaned: String = text
        .chars()
        .map(|c| match c {
            '|' => '/',
            c if c.is_control() => ' ',
            c => c,
        })
        .collect();
    let trimmed = cleaned.trim();
    if trimmed.is_empty() {
        UNAVAILABLE.to_string()
    } else {
        trimmed.to_string()
    }
}

const UNAVAILABLE: &str = "UNAVAILABLE";

/// The CONTROLLER_MODE word for the mode text a screen shows, or `UNAVAILABLE` when it is not one
/// MTConnect knows.
pub fn controller_mode(text: &str) -> &'static str {
    let norm: String = text
        .trim()
        .chars()
        .map(|c| match c {
            ' ' | '-' => '_',
            c => c.to_ascii_uppercase(),
        })
        .collect();
    match norm.as_str() {
        "AUTOMATIC" | "AUTO" | "MEM" | "MEMORY" | "TAPE" | "DNC" => "AUTOMATIC",
        "MANUAL" | "JOG" | "HANDLE" | "HND" | "INC" | "INCREMENTAL" | "REF" | "ZRN" => "MANUAL",
        "MANUAL_DATA_INPUT" | "MDI" | "MDA" => "MANUAL_DATA_INPUT",
        "SEMI_AUTOMATIC" | "SINGLE_BLOCK" | "SBK" => "SEMI_AUTOMATIC",
        "EDIT" => "EDIT",
        _ => UNAVAILABLE,
    }
}

fn number(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v}"),
        _ => UNAVAILABLE.into(),
    }
}

/// The system condition.
#[derive(Clone, Debug, PartialEq)]
enum Condition {
    Unavailable,
    Normal,
    /// One `(native code, text)` per active alarm.
    Fault(Vec<(String, String)>),
}

/// Every value an agent holds for tend, as SHDR text.
#[derive(Clone, Debug, PartialEq)]
struct Snapshot {
    items: [String; DATA_ITEM_KEYS.len()],
    condition: Condition,
}

impl Snapshot {
    fn of(event: Option<&StatusEvent>) -> Snapshot {
        let Some(ev) = event else {
            return Snapshot {
                items: std::array::from_fn(|_| UNAVAILABLE.to_string()),
                condition: Condition::Unavailable,
            };
        };
        let s = &ev.state;
        let f = &s.fields;
        let e = s.execution;
        let text = |t: &Option<String>| t.as_deref().map_or(UNAVAILABLE.into(), sanitize);
        let avail = if e == Execution::Unavailable {
            UNAVAILABLE
        } else {
            "AVAILABLE"
        };
        let estop = match e {
            Execution::Emergency => "TRIGGERED",
            e if e.is_known() => "ARMED",
            _ => UNAVAILABLE,
        };
        let condition = if !e.is_known() {
            Condition::Unavailable
        } else if !f.alarms.is_empty() {
            Condition::Fault(
                f.alarms
                    .iter()
                    .map(|a| {
                        let code = a.code.as_deref().map(sanitize);
                        let code = code.filter(|c| c != UNAVAILABLE).unwrap_or_default();
                        (code, sanitize(&a.text))
                    })
                    .collect(),
            )
        } else if e == Execution::Alarm {
            Condition::Fault(vec![(
                String::new(),
                "alarm shown without code or text".into(),
            )])
        } else {
            Condition::Normal
        };
        Snapshot {
            items: [
                avail.to_string(),
                mtconnect_execution(e).to_string(),
                f.controller_mode
                    .as_deref()
                    .map_or(UNAVAILABLE, controller_mode)
                    .to_string(),
                text(&f.program),
                text(&f.block),
                f.line_number.map_or(UNAVAILABLE.into(), |n| n.to_string()),
                number(f.feed),
                number(f.spindle_speed),
                estop.to_string(),
                f.part_count.map_or(UNAVAILABLE.into(), |n| n.to_string()),
            ],
            condition,
        }
    }

    /// Every item and the condition: what an agent gets when it connects.
    fn full(&self, ts: &str) -> String {
        let mut out = String::from(ts);
        for (k, v) in DATA_ITEM_KEYS.iter().zip(&self.items) {
            out.push_str(&format!("|{k}|{v}"));
        }
        out.push('\n');
        condition_lines(&mut out, ts, &self.condition);
        out
    }

    /// The lines that take an agent from `self` to `next` (empty when nothing changed).
    fn changes(&self, next: &Snapshot, ts: &str) -> String {
        let mut out = String::new();
        let changed: Vec<_> = DATA_ITEM_KEYS
            .iter()
            .zip(self.items.iter().zip(&next.items))
            .filter(|(_, (a, b))| a != b)
            .collect();
        if !changed.is_empty() {
            out.push_str(ts);
            for (k, (_, v)) in changed {
                out.push_str(&format!("|{k}|{v}"));
            }
            out.push('\n');
        }
        match (&self.condition, &next.condition) {
            (a, b) if a == b => {}
            (Condition::Fault(old), Condition::Fault(new))
                if old.iter().all(|a| new.contains(a)) =>
            {
                let added: Vec<_> = new.iter().filter(|a| !old.contains(a)).cloned().collect();
                condition_lines(&mut out, ts, &Condition::Fault(added));
            }
            (Condition::Fault(_), Condition::Fault(new)) => {
                // An alarm went away: clear them all, then assert the ones still active.
                condition_lines(&mut out, ts, &Condition::Normal);
                condition_lines(&mut out, ts, &Condition::Fault(new.clone()));
            }
            (_, next) => condition_lines(&mut out, ts, next),
        }
        out
    }
}

fn condition_lines(out: &mut String, ts: &str, c: &Condition) {
    match c {
        Condition::Unavailable => out.push_str(&format!("{ts}|{CONDITION_KEY}|UNAVAILABLE||||\n")),
        Condition::Normal => out.push_str(&format!("{ts}|{CONDITION_KEY}|NORMAL||||\n")),
        Condition::Fault(alarms) => {
            for (code, text) in alarms {
                out.push_str(&format!("{ts}|{CONDITION_KEY}|FAULT|{code}|||{text}\n"));
            }
        }
    }
}

/// Serves tend's state to MTConnect agents over SHDR. Cheap to share; see [`StatusSink`]. Dropping
/// it stops listening and closes every agent's connection.
pub struct ShdrSink {
    latest: watch::Sender<Option<StatusEvent>>,
    status: Arc<watch::Sender<SinkStatus>>,
    addr: SocketAddr,
    agents: Arc<AtomicUsize>,
    accept: AbortHandle,
}

impl ShdrSink {
    /// Checks the config, binds `listen` and starts accepting agents on the current tokio runtime.
    pub async fn start(config: ShdrConfig) -> Result<ShdrSink, SinkStartError> {
        check_config("shdr", config.problems())?;
        let listener =
            TcpListener::bind(&config.listen)
                .await
                .map_err(|source| SinkStartError::Bind {
                    addr: config.listen.clone(),
                    source,
                })?;
        let addr = listener
            .local_addr()
            .map_err(|source| SinkStartError::Bind {
                addr: config.listen.clone(),
                source,
            })?;
        let (latest, _) = watch::channel(None);
        let status = Arc::new(watch::channel(SinkStatus::default()).0);
        let agents = Arc::new(AtomicUsize::new(0));
        let server = Server {
            config,
            latest: latest.clone(),
            status: status.clone(),
            agents: agents.clone(),
        };
        let accept = tokio::spawn(server.accept(listener)).abort_handle();
        tracing::info!(%addr, "shdr: listening for MTConnect agents");
        Ok(ShdrSink {
            latest,
            status,
            addr,
            agents,
            accept,
        })
    }

    /// The address agents connect to (with the real port when `listen` asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Agents connected now.
    pub fn agents(&self) -> usize {
        self.agents.load(Ordering::Relaxed)
    }

    /// Waits until the event `seq` (or a newer one) has been written to an agent; the status
    /// then, or `None` after `wait`.
    pub async fn wait_confirmed(&self, seq: u64, wait: Duration) -> Option<SinkStatus> {
        super::wait_confirmed(&self.status, seq, wait).await
    }
}

impl Drop for ShdrSink {
    fn drop(&mut self) {
        self.accept.abort();
    }
}

impl StatusSink for ShdrSink {
    fn name(&self) -> &str {
        "mtconnect"
    }

    fn report(&self, event: &StatusEvent) -> Result<(), SinkError> {
        if self.accept.is_finished() {
            return Err(SinkError::Stopped("mtconnect".into()));
        }
        self.status.send_modify(|s| {
            if !s.up_to_date() && s.latest.is_some() {
                s.superseded += 1;
            }
            s.latest = Some(Confirmed {
                seq: event.seq,
                execution: event.state.execution,
            });
        });
        // `send_replace` stores the state even while no agent is connected.
        self.latest.send_replace(Some(event.clone()));
        Ok(())
    }

    fn status(&self) -> SinkStatus {
        self.status.borrow().clone()
    }
}

struct Server {
    config: ShdrConfig,
    latest: watch::Sender<Option<StatusEvent>>,
    status: Arc<watch::Sender<SinkStatus>>,
    agents: Arc<AtomicUsize>,
}

impl Server {
    async fn accept(self, listener: TcpListener) {
        let mut backoff = crate::Backoff::new(Duration::from_millis(50), Duration::from_secs(2));
        loop {
            let (stream, peer) = match listener.accept().await {
                Ok(s) => {
                    backoff.reset();
                    s
                }
                Err(e) => {
                    // Out of file descriptors and the like: wait, keep listening.
                    tracing::warn!(error = %e, "shdr: accepting an agent failed");
                    tokio::time::sleep(backoff.fail()).await;
                    continue;
                }
            };
            if self.agents.load(Ordering::Relaxed) >= self.config.max_agents {
                tracing::warn!(%peer, max = self.config.max_agents,
                    "shdr: refusing an agent: shdr.max_agents are connected; raise it if this agent is wanted");
                drop(stream);
                continue;
            }
            stream.set_nodelay(true).ok();
            self.agents.fetch_add(1, Ordering::Relaxed);
            let agent = Agent {
                peer,
                heartbeat: self.config.heartbeat(),
                timeout: self.config.timeout(),
                status: self.status.clone(),
            };
            let rx = self.latest.subscribe();
            let agents = self.agents.clone();
            tokio::spawn(async move {
                tracing::info!(%peer, "shdr: agent connected");
                match agent.serve(stream, rx).await {
                    Ok(why) => tracing::info!(%peer, "shdr: agent gone: {why}"),
                    Err(e) => {
                        tracing::warn!(%peer, "shdr: agent dropped: {e}");
                        agent.status.send_modify(|s| {
                            s.failures += 1;
                            s.last_error = Some(format!("agent {peer}: {e}"));
                        });
                    }
                }
                agents.fetch_sub(1, Ordering::Relaxed);
            });
        }
    }
}

struct Agent {
    peer: SocketAddr,
    heartbeat: Duration,
    timeout: Duration,
    status: Arc<watch::Sender<SinkStatus>>,
}

impl Agent {
    /// Serves one agent until it leaves (`Ok`, why) or fails (`Err`, what went wrong).
    async fn serve(
        &self,
        stream: TcpStream,
        mut rx: watch::Receiver<Option<StatusEvent>>,
    ) -> Result<&'static str, String> {
        let (mut rd, mut wr) = stream.into_split();
        let current = rx.borrow_and_update().clone();
        let mut sent = Snapshot::of(current.as_ref());
        let ts = utc_iso8601(SystemTime::now());
        self.write(&mut wr, &sent.full(&ts), current.as_ref())
            .await?;
        let mut buf = Vec::with_capacity(256);
        let mut skipping = false;
        let mut chunk = [0u8; 512];
        let mut last_heard: Option<Instant> = None;
        loop {
            let silence_deadline = last_heard.map(|t| t + self.heartbeat * 2);
            tokio::select! {
                changed = rx.changed() => {
                    if changed.is_err() {
                        return Ok("tend stopped the adapter");
                    }
                    let current = rx.borrow_and_update().clone();
                    let next = Snapshot::of(current.as_ref());
                    let lines = sent.changes(&next, &utc_iso8601(SystemTime::now()));
                    if !lines.is_empty() {
                        self.write(&mut wr, &lines, current.as_ref()).await?;
                    } else if let Some(ev) = current.as_ref() {
                        // Nothing the agent shows changed; the state is still delivered.
                        self.confirm(ev);
                    }
                    sent = next;
                }
                n = rd.read(&mut chunk) => {
                    let n = n.map_err(|e| format!("read failed: {e}"))?;
                    if n == 0 {
                        return Ok("the agent closed the connection");
                    }
                    last_heard = Some(Instant::now());
                    for &b in &chunk[..n] {
                        if b == b'\n' {
                            if !skipping {
                                self.handle_line(&mut wr, &buf).await?;
                            }
                            buf.clear();
                            skipping = false;
                        } else if buf.len() >= MAX_AGENT_LINE {
                            if !skipping {
                                tracing::warn!(peer = %self.peer,
                                    "shdr: skipping a line over {MAX_AGENT_LINE} bytes from the agent");
                            }
                            skipping = true;
                            buf.clear();
                        } else if !skipping {
                            buf.push(b);
                        }
                    }
                }
                _ = sleep_until_opt(silence_deadline) => {
                    return Err(format!(
                        "nothing heard for {:?} (twice the heartbeat) after a PING; the agent is gone",
                        self.heartbeat * 2
                    ));
                }
            }
        }
    }

    async fn handle_line(
        &self,
        wr: &mut tokio::net::tcp::OwnedWriteHalf,
        line: &[u8],
    ) -> Result<(), String> {
        let text = String::from_utf8_lossy(line);
        let text = text.trim();
        if text.is_empty() {
            return Ok(());
        }
        if text.eq_ignore_ascii_case("* PING") {
            let pong = format!("* PONG {}\n", self.heartbeat.as_millis());
            return self.write_raw(wr, &pong).await;
        }
        let shown: String = text.chars().take(80).collect();
        tracing::debug!(peer = %self.peer, line = ?shown, "shdr: ignoring a line from the agent (only `* PING` is expected)");
        Ok(())
    }

    async fn write_raw(
        &self,
        wr: &mut tokio::net::tcp::OwnedWriteHalf,
        text: &str,
    ) -> Result<(), String> {
        match tokio::time::timeout(self.timeout, wr.write_all(text.as_bytes())).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(format!("write failed: {e}")),
            Err(_) => Err(format!(
                "a write took over {:?} (shdr.timeout_ms); the agent is not reading",
                self.timeout
            )),
        }
    }

    async fn write(
        &self,
        wr: &mut tokio::net::tcp::OwnedWriteHalf,
        text: &str,
        event: Option<&StatusEvent>,
    ) -> Result<(), String> {
        self.write_raw(wr, text).await?;
        self.status.send_modify(|s| {
            s.writes += 1;
            s.last_error = None;
        });
        if let Some(ev) = event {
            self.confirm(ev);
        }
        Ok(())
    }

    fn confirm(&self, ev: &StatusEvent) {
        self.status.send_modify(|s| {
            if s.confirmed.is_none_or(|c| c.seq < ev.seq) {
                s.confirmed = Some(Confirmed {
                    seq: ev.seq,
                    execution: ev.state.execution,
                });
            }
        });
    }
}

async fn sleep_until_opt(deadline: Option<Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use machine_state::{Alarm, MachineFields, MachineState};

    fn event(seq: u64, execution: Execution, fields: MachineFields) -> StatusEvent {
        StatusEvent {
            seq,
            previous: Execution::Unavailable,
            state: MachineState {
                execution,
                fields,
                ..MachineState::unavailable(1.0)
            },
        }
    }

    #[test]
    fn unknown_state_is_all_unavailable() {
        let s = Snapshot::of(None);
        assert_eq!(
            s.full("T"),
            "T|avail|UNAVAILABLE|execution|UNAVAILABLE|mode|UNAVAILABLE|program|UNAVAILABLE|block|UNAVAILABLE|line|UNAVAILABLE|path_feedrate|UNAVAILABLE|Srpm|UNAVAILABLE|estop|UNAVAILABLE|partcount|UNAVAILABLE\nT|system|UNAVAILABLE||||\n"
        );
    }

    #[test]
    fn every_execution_maps_to_a_valid_mtconnect_word() {
        let valid = [
            "READY",
            "ACTIVE",
            "INTERRUPTED",
            "FEED_HOLD",
            "STOPPED",
            "OPTIONAL_STOP",
            "PROGRAM_STOPPED",
            "PROGRAM_COMPLETED",
            "UNAVAILABLE",
        ];
        for e in Execution::ALL {
            assert!(valid.contains(&mtconnect_execution(e)), "{e}");
        }
        let unknown = Snapshot::of(Some(&event(1, Execution::Unknown, Default::default())));
        assert_eq!(unknown.items[0], "AVAILABLE");
        assert_eq!(unknown.items[1], "UNAVAILABLE");
        assert_eq!(unknown.items[8], "UNAVAILABLE");
        let emergency = Snapshot::of(Some(&event(1, Execution::Emergency, Default::default())));
        assert_eq!(emergency.items[1], "STOPPED");
        assert_eq!(emergency.items[8], "TRIGGERED");
        assert_eq!(emergency.condition, Condition::Normal);
    }

    #[test]
    fn alarms_add_faults_and_a_removed_one_clears_and_reasserts() {
        let alarm = |code: &str, text: &str| Alarm {
            code: Some(code.into()),
            text: text.into(),
        };
        let one = MachineFields {
            alarms: vec![alarm("1", "A")],
            ..Default::default()
        };
        let two = MachineFields {
            alarms: vec![alarm("1", "A"), alarm("2", "B|C\nD")],
            ..Default::default()
        };
        let a = Snapshot::of(Some(&event(1, Execution::Alarm, one.clone())));
        let b = Snapshot::of(Some(&event(2, Execution::Alarm, two)));
        assert_eq!(a.changes(&b, "T"), "T|system|FAULT|2|||B/C D\n");
        assert_eq!(
            b.changes(&a, "T"),
            "T|system|NORMAL||||\nT|system|FAULT|1|||A\n"
        );
        let bare = Snapshot::of(Some(&event(3, Execution::Alarm, Default::default())));
        assert_eq!(
            bare.condition,
            Condition::Fault(vec![(
                String::new(),
                "alarm shown without code or text".into()
            )])
        );
        assert_eq!(a.changes(&a, "T"), "");
    }

    #[test]
    fn text_is_sanitised_and_modes_are_mapped() {
        assert_eq!(sanitize(" G01 X1|Y2\r\n"), "G01 X1/Y2");
        assert_eq!(sanitize("\n\t"), "UNAVAILABLE");
        assert_eq!(controller_mode("mdi"), "MANUAL_DATA_INPUT");
        assert_eq!(controller_mode("Auto"), "AUTOMATIC");
        assert_eq!(controller_mode("semi-automatic"), "SEMI_AUTOMATIC");
        assert_eq!(controller_mode("TEACH"), "UNAVAILABLE");
        assert_eq!(number(Some(f64::NAN)), "UNAVAILABLE");
        assert_eq!(number(Some(1200.0)), "1200");
        assert_eq!(number(Some(12.5)), "12.5");
    }

    #[test]
    fn the_devices_xml_declares_every_key() {
        for key in DATA_ITEM_KEYS.iter().chain([&CONDITION_KEY]) {
            assert!(
                DEVICES_XML.contains(&format!("id=\"{key}\"")),
                "Devices.xml lacks {key}"
            );
        }
    }
}
