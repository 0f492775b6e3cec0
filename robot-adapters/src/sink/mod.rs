//! Where tend's machine state goes: the [`StatusSink`] trait; the Dobot sink that writes the
//! state where the cell's robot program reads it; and the supervisor's sinks: an MTConnect SHDR
//! adapter ([`shdr`]), MQTT ([`mqtt`]) and HTTP webhooks ([`webhook`]).

pub mod codes;
pub mod config;
pub mod dobot;
pub mod line;
pub mod mqtt;
pub mod shdr;
mod timestamp;
pub mod webhook;
mod writers;

use machine_state::{Execution, StatusEvent};

/// A sink for tend's state changes (the Dobot controller, an MTConnect agent, an MQTT broker,
/// webhook receivers).
///
/// `report` never blocks. A sink keeps the newest state and writes it as fast as its peer allows,
/// so a slow peer sees the latest state, not a backlog (the Dobot and SHDR sinks keep nothing
/// else). The MQTT and webhook sinks also deliver every event, through bounded queues that drop
/// the oldest waiting event when full (counted in [`SinkStatus::superseded`]). What the peer
/// really holds is in [`SinkStatus::confirmed`]: a sink claims a state only after writing it and,
/// where the protocol allows, reading it back or having it acknowledged.
pub trait StatusSink: Send + Sync {
    /// A short name for logs (`dobot`, `mtconnect`, ...).
    fn name(&self) -> &str;
    /// Hands over a new state; replaces any state not yet written.
    fn report(&self, event: &StatusEvent) -> Result<(), SinkError>;
    /// What the sink has written and how its link is.
    fn status(&self) -> SinkStatus;
}

/// A state the peer is known to hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Confirmed {
    /// The event's sequence number.
    pub seq: u64,
    /// The state written.
    pub execution: Execution,
}

/// A sink's progress and health.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SinkStatus {
    /// The newest state written and confirmed.
    pub confirmed: Option<Confirmed>,
    /// The newest state handed over (may not be written yet).
    pub latest: Option<Confirmed>,
    /// Writes confirmed.
    pub writes: u64,
    /// Write attempts that failed (each is retried with the newest state).
    pub failures: u64,
    /// States replaced before they were written (the peer was slower than the changes), and for
    /// the queueing sinks, events dropped from a full queue.
    pub superseded: u64,
    /// The last failure, cleared by the next success.
    pub last_error: Option<String>,
}

impl SinkStatus {
    /// True when the newest state handed over is the one confirmed.
    pub fn up_to_date(&self) -> bool {
        self.latest.is_some() && self.latest.map(|l| l.seq) == self.confirmed.map(|c| c.seq)
    }
}

/// A sink that cannot take states any more.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SinkError {
    /// Its writer task ended (the runtime shut down).
    #[error("the {0} sink has stopped; restart tend")]
    Stopped(String),
}

/// A sink that could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SinkStartError {
    /// The configuration has problems (each names the key and the fix).
    #[error(transparent)]
    Config(#[from] config::ConfigErrors),
    /// The listening address could not be bound.
    #[error("cannot listen on {addr}: {source}; pick a free port or another address")]
    Bind {
        /// The address asked for.
        addr: String,
        /// Why binding failed.
        source: std::io::Error,
    },
    /// The HTTP client could not be built.
    #[error("cannot build the HTTP client: {0}")]
    Http(String),
}

/// Turns the problems of a config into the error `start` returns.
pub(crate) fn check_config(section: &str, problems: Vec<String>) -> Result<(), SinkStartError> {
    if problems.is_empty() {
        Ok(())
    } else {
        Err(SinkStartError::Config(config::ConfigErrors {
            source_name: format!("the [{section}] settings"),
            problems,
        }))
    }
}

/// Waits up to `wait` until a sink's status says the peer holds event `seq` (or a newer one);
/// the status then, or `None` on timeout or when the sink has stopped.
pub(crate) async fn wait_confirmed(
    status: &tokio::sync::watch::Sender<SinkStatus>,
    seq: u64,
    wait: std::time::Duration,
) -> Option<SinkStatus> {
    let mut rx = status.subscribe();
    let ok = |s: &SinkStatus| s.confirmed.is_some_and(|c| c.seq >= seq);
    let got = tokio::time::timeout(wait, rx.wait_for(ok))
        .await
        .ok()?
        .ok()?;
    Some(got.clone())
}
