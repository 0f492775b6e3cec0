//! The Dobot sink: keeps the newest state and writes it through the configured mapping, reading it
//! back, retrying with backoff, re-checking it while nothing changes, and rewriting it when the
//! controller lost it (a restart, another writer).

use super::config::{DobotConfig, Mapping};
use super::line::LineTarget;
use super::writers::{Outputs, Registers, Target};
use super::{Confirmed, SinkError, SinkStatus, StatusSink};
use crate::{Backoff, ClientConfig, DashboardClient, FeedbackConfig, FeedbackReader, Firmware};
use machine_state::{Execution, StatusEvent};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// Writes tend's state to a Dobot controller. Cheap to share; see [`StatusSink`].
pub struct DobotSink {
    latest: watch::Sender<Option<StatusEvent>>,
    status: Arc<watch::Sender<SinkStatus>>,
    client: Option<DashboardClient>,
    line_addr: Option<SocketAddr>,
}

impl DobotSink {
    /// Starts the sink on the current tokio runtime. Fails only when the line mapping's port
    /// cannot be bound; a controller that is down is retried, not an error.
    pub async fn start(config: DobotConfig) -> std::io::Result<DobotSink> {
        let client = config.host.as_ref().map(|host| {
            DashboardClient::spawn(ClientConfig {
                host: host.clone(),
                port: config.dashboard_port,
                firmware: config.firmware,
                timeout: config.timeout,
                backoff_min: config.backoff_min,
                backoff_max: config.backoff_max,
                queue: 16,
            })
        });
        let missing_host = || {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "dobot.host is required by this mapping",
            )
        };
        let mut line_addr = None;
        let target = match &config.mapping {
            Mapping::HoldingRegisters {
                address,
                index,
                slave_ip,
                slave_port,
                slave_id,
            } => Target::Registers(Registers {
                client: client.clone().ok_or_else(missing_host)?,
                address: *address,
                configured_index: *index,
                created_index: None,
                slave: (slave_ip.clone(), *slave_port, *slave_id),
            }),
            Mapping::DigitalOutputs { first, valid } => {
                let feedback = (config.firmware == Firmware::V3).then(|| {
                    FeedbackReader::spawn(FeedbackConfig {
                        host: config.host.clone().unwrap_or_default(),
                        port: config.feedback_port,
                        firmware: config.firmware,
                        timeout: config.timeout,
                        backoff_min: config.backoff_min,
                        backoff_max: config.backoff_max,
                    })
                });
                Target::Outputs(Outputs {
                    client: client.clone().ok_or_else(missing_host)?,
                    first: *first,
                    valid: *valid,
                    feedback,
                    timeout: config.timeout,
                })
            }
            Mapping::Line { bind, port } => {
                let t = LineTarget::bind(bind, *port, config.timeout).await?;
                line_addr = Some(t.addr());
                Target::Line(t)
            }
        };
        let (latest, rx) = watch::channel(None);
        let status = Arc::new(watch::channel(SinkStatus::default()).0);
        let writer = Writer {
            target,
            status: status.clone(),
            backoff: Backoff::new(config.backoff_min, config.backoff_max),
            verify_interval: config.verify_interval,
            pause: (config.pause_on_alarm).then(|| client.clone()).flatten(),
            paused: false,
        };
        tokio::spawn(writer.run(rx));
        Ok(DobotSink {
            latest,
            status,
            client,
            line_addr,
        })
    }

    /// The dashboard client the sink uses, when the mapping needs one (for health pages).
    pub fn client(&self) -> Option<&DashboardClient> {
        self.client.as_ref()
    }

    /// Where the line mapping listens.
    pub fn line_addr(&self) -> Option<SocketAddr> {
        self.line_addr
    }

    /// Waits until the event `seq` (or a newer one) is confirmed; the status then, or `None` after
    /// `wait`.
    pub async fn wait_confirmed(&self, seq: u64, wait: Duration) -> Option<SinkStatus> {
        super::wait_confirmed(&self.status, seq, wait).await
    }
}

impl StatusSink for DobotSink {
    fn name(&self) -> &str {
        "dobot"
    }

    fn report(&self, event: &StatusEvent) -> Result<(), SinkError> {
        self.status.send_modify(|s| {
            if !s.up_to_date() && s.latest.is_some() {
                s.superseded += 1;
            }
            s.latest = Some(Confirmed {
                seq: event.seq,
                execution: event.state.execution,
            });
        });
        self.latest
            .send(Some(event.clone()))
            .map_err(|_| SinkError::Stopped("dobot".into()))
    }

    fn status(&self) -> SinkStatus {
        self.status.borrow().clone()
    }
}

struct Writer {
    target: Target,
    status: Arc<watch::Sender<SinkStatus>>,
    backoff: Backoff,
    verify_interval: Duration,
    pause: Option<DashboardClient>,
    paused: bool,
}

fn stops_the_cell(e: Execution) -> bool {
    matches!(e, Execution::Alarm | Execution::Emergency)
}

impl Writer {
    async fn run(mut self, mut rx: watch::Receiver<Option<StatusEvent>>) {
        let mut written: Option<u64> = None;
        loop {
            let current = rx.borrow_and_update().clone();
            if let Some(ev) = current.as_ref().filter(|ev| written != Some(ev.seq)) {
                match self.target.write(ev).await {
                    Ok(()) => {
                        written = Some(ev.seq);
                        self.backoff.reset();
                        self.status.send_modify(|s| {
                            s.confirmed = Some(Confirmed {
                                seq: ev.seq,
                                execution: ev.state.execution,
                            });
                            s.writes += 1;
                            s.last_error = None;
                        });
                        self.pause_or_continue(ev.state.execution).await;
                    }
                    Err(e) => {
                        tracing::warn!(seq = ev.seq, error = %e, "dobot sink: write failed; retrying");
                        self.status.send_modify(|s| {
                            s.failures += 1;
                            s.last_error = Some(e);
                        });
                        let wait = self.backoff.fail();
                        tokio::select! {
                            r = rx.changed() => if r.is_err() { return },
                            _ = tokio::time::sleep(wait) => {}
                            _ = self.target.peer_arrived() => {}
                        }
                        continue;
                    }
                }
            }
            tokio::select! {
                r = rx.changed() => if r.is_err() { return },
                _ = self.target.peer_arrived() => written = None,
                _ = tokio::time::sleep(self.verify_interval) => {
                    if let Some(ev) = current.as_ref() {
                        match self.target.verify(ev).await {
                            Ok(true) => {}
                            Ok(false) => {
                                tracing::warn!(seq = ev.seq, "dobot sink: the controller lost the state; rewriting");
                                written = None;
                            }
                            Err(e) => {
                                self.status.send_modify(|s| s.last_error = Some(e));
                                written = None;
                            }
                        }
                    }
                }
            }
        }
    }

    async fn pause_or_continue(&mut self, execution: Execution) {
        let Some(client) = &self.pause else { return };
        let result = if stops_the_cell(execution) && !self.paused {
            client.pause().await.map(|()| self.paused = true)
        } else if self.paused && execution.is_known() && !stops_the_cell(execution) {
            client.resume().await.map(|()| self.paused = false)
        } else {
            Ok(())
        };
        if let Err(e) = result {
            tracing::warn!(error = %e, "dobot sink: pause_on_alarm");
            self.status
                .send_modify(|s| s.last_error = Some(e.to_string()));
        }
    }
}
