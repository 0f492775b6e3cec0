//! The MQTT sink: tend's state on a broker, for dashboards, MES bridges and anything else that
//! subscribes.
//!
//! | topic | payload | retained | QoS |
//! |---|---|---|---|
//! | `<prefix>/state` | the newest [`MachineState`](machine_state::MachineState), JSON | yes | `qos` |
//! | `<prefix>/events` | every [`StatusEvent`], JSON, in order | no | `max(qos, 1)` |
//! | `<prefix>/availability` | `online`; the Last Will sets `offline` | yes | `qos` |
//!
//! `<prefix>` is `topic_prefix`, by default `tend/<cell>`.
//!
//! `report` never blocks. The state topic keeps only the newest state (latest wins); events wait in
//! a bounded queue (`events_queue`, 256 by default) and, when it is full, the oldest waiting event
//! is dropped and counted in [`SinkStatus::superseded`] (as is a state replaced before it was
//! published); subscribers see the gap in `seq`. An event leaves the queue only when the broker
//! acknowledged it: events in flight when the connection drops are published again after the
//! reconnection (at least once; `seq` lets subscribers drop duplicates).
//!
//! The connection is re-made with exponential backoff (`backoff_min_ms` doubling to
//! `backoff_max_ms`). Every new connection publishes `online` and the newest state again (a broker
//! that restarted without persistence has lost its retained messages). The broker publishes the
//! Last Will `offline` (retained) when the sink's connection dies without an MQTT DISCONNECT:
//! tend crashed, the network went, or the sink was dropped. [`MqttSink::shutdown`] instead
//! publishes `offline` itself and disconnects cleanly.
//!
//! [`SinkStatus::confirmed`] is the newest state the broker acknowledged (PUBACK / PUBCOMP; at QoS
//! 0 the state written to the socket). Only plain `mqtt://` is built in (no TLS).

use super::config::MqttConfig;
use super::{Confirmed, SinkError, SinkStartError, SinkStatus, StatusSink, check_config};
use crate::Backoff;
use machine_state::StatusEvent;
use rumqttc::{
    AsyncClient, ClientError, ConnectionError, Event, EventLoop, Incoming, LastWill, MqttOptions,
    Outgoing, QoS,
};
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::sync::{Notify, watch};
use tokio::task::JoinHandle;

/// Largest packet the sink sends; a state or event whose JSON is larger is not published.
const MAX_PACKET: usize = 1 << 20;
/// Requests handed to the MQTT client at once (its channel); the rest wait in the sink's queue.
const CLIENT_CHANNEL: usize = 32;

/// The three topics under a prefix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topics {
    /// `<prefix>/state` (retained).
    pub state: String,
    /// `<prefix>/events`.
    pub events: String,
    /// `<prefix>/availability` (retained; `online` / `offline`).
    pub availability: String,
}

impl Topics {
    /// The topics under `prefix`.
    pub fn new(prefix: &str) -> Topics {
        Topics {
            state: format!("{prefix}/state"),
            events: format!("{prefix}/events"),
            availability: format!("{prefix}/availability"),
        }
    }
}

/// Publishes tend's state to an MQTT broker. Cheap to share; see [`StatusSink`] and the module
/// docs. Dropping it ends the connection abruptly, so the broker publishes the Last Will.
pub struct MqttSink {
    shared: Arc<Shared>,
    status: Arc<watch::Sender<SinkStatus>>,
    topics: Topics,
    task: Mutex<Option<JoinHandle<()>>>,
}

struct Shared {
    queue: Mutex<Queue>,
    wake: Notify,
    connected: AtomicBool,
}

#[derive(Default)]
struct Queue {
    /// The newest state not yet handed to the client.
    state: Option<StatusEvent>,
    /// Events not yet handed to the client, oldest first.
    events: VecDeque<StatusEvent>,
    cap: usize,
    closing: bool,
}

impl Shared {
    fn queue(&self) -> MutexGuard<'_, Queue> {
        // A panic while holding the lock cannot leave the queue inconsistent (plain pushes and
        // pops), so a poisoned lock is used as is.
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl MqttSink {
    /// Checks the config and starts the sink on the current tokio runtime. The broker need not be
    /// up: the sink connects in the background and retries with backoff.
    pub async fn start(config: MqttConfig) -> Result<MqttSink, SinkStartError> {
        check_config("mqtt", config.problems())?;
        let (host, port) = config.broker().map_err(|e| {
            SinkStartError::Config(super::config::ConfigErrors {
                source_name: "the [mqtt] settings".into(),
                problems: vec![e],
            })
        })?;
        let topics = Topics::new(&config.topic_prefix());
        let qos = qos_of(config.qos);
        let mut options = MqttOptions::new(config.client_id(), host.clone(), port);
        options
            .set_keep_alive(Duration::from_secs(config.keep_alive_s.max(1)))
            .set_clean_session(true)
            .set_max_packet_size(64 * 1024, MAX_PACKET)
            .set_request_channel_capacity(CLIENT_CHANNEL)
            .set_last_will(LastWill::new(&topics.availability, "offline", qos, true));
        if let Some(user) = &config.username {
            options.set_credentials(user.clone(), config.password.clone().unwrap_or_default());
        }
        let (client, eventloop) = AsyncClient::new(options, CLIENT_CHANNEL);
        let shared = Arc::new(Shared {
            queue: Mutex::new(Queue {
                cap: config.events_queue.max(1),
                ..Default::default()
            }),
            wake: Notify::new(),
            connected: AtomicBool::new(false),
        });
        let status = Arc::new(watch::channel(SinkStatus::default()).0);
        let publisher = Publisher {
            broker: format!("{host}:{port}"),
            client,
            eventloop,
            shared: shared.clone(),
            status: status.clone(),
            topics: topics.clone(),
            qos,
            event_qos: if qos == QoS::AtMostOnce {
                QoS::AtLeastOnce
            } else {
                qos
            },
            backoff: Backoff::new(
                Duration::from_millis(config.backoff_min_ms),
                Duration::from_millis(config.backoff_max_ms),
            ),
            online_sent: false,
            newest_state: None,
            sent: VecDeque::new(),
            awaiting: HashMap::new(),
        };
        let task = tokio::spawn(publisher.run());
        Ok(MqttSink {
            shared,
            status,
            topics,
            task: Mutex::new(Some(task)),
        })
    }

    /// The topics the sink publishes to.
    pub fn topics(&self) -> &Topics {
        &self.topics
    }

    /// True while a broker connection is up (CONNACK received, no error since).
    pub fn connected(&self) -> bool {
        self.shared.connected.load(Ordering::Relaxed)
    }

    /// Waits until the broker acknowledged the state of event `seq` (or a newer one); the status
    /// then, or `None` after `wait`.
    pub async fn wait_confirmed(&self, seq: u64, wait: Duration) -> Option<SinkStatus> {
        super::wait_confirmed(&self.status, seq, wait).await
    }

    /// Publishes `offline` (retained), disconnects cleanly (so the Last Will is not sent) and
    /// stops, waiting at most `wait`. Events not yet published are dropped.
    pub async fn shutdown(&self, wait: Duration) {
        self.shared.queue().closing = true;
        self.shared.wake.notify_one();
        let task = self.task.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(mut task) = task
            && tokio::time::timeout(wait, &mut task).await.is_err()
        {
            tracing::warn!("mqtt: no clean disconnect within {wait:?}; closing the connection");
            task.abort();
        }
    }
}

impl Drop for MqttSink {
    fn drop(&mut self) {
        if let Some(task) = self
            .task
            .get_mut()
            .unwrap_or_else(|p| p.into_inner())
            .take()
        {
            // Aborting drops the socket without an MQTT DISCONNECT: the broker sends the will.
            task.abort();
        }
    }
}

impl StatusSink for MqttSink {
    fn name(&self) -> &str {
        "mqtt"
    }

    fn report(&self, event: &StatusEvent) -> Result<(), SinkError> {
        let stopped = self
            .task
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .is_none_or(|t| t.is_finished());
        if stopped {
            return Err(SinkError::Stopped("mqtt".into()));
        }
        let mut dropped = 0;
        {
            let mut q = self.shared.queue();
            if q.state.is_some() {
                dropped += 1;
            }
            q.state = Some(event.clone());
            q.events.push_back(event.clone());
            while q.events.len() > q.cap {
                q.events.pop_front();
                dropped += 1;
            }
        }
        self.status.send_modify(|s| {
            s.superseded += dropped;
            s.latest = Some(Confirmed {
                seq: event.seq,
                execution: event.state.execution,
            });
        });
        self.shared.wake.notify_one();
        Ok(())
    }

    fn status(&self) -> SinkStatus {
        self.status.borrow().clone()
    }
}

fn qos_of(q: u8) -> QoS {
    match q {
        0 => QoS::AtMostOnce,
        2 => QoS::ExactlyOnce,
        _ => QoS::AtLeastOnce,
    }
}

/// What a publish handed to the client was.
enum Tag {
    Online,
    Offline,
    State(Confirmed),
    Event(Box<StatusEvent>),
}

struct Publisher {
    broker: String,
    client: AsyncClient,
    eventloop: EventLoop,
    shared: Arc<Shared>,
    status: Arc<watch::Sender<SinkStatus>>,
    topics: Topics,
    qos: QoS,
    event_qos: QoS,
    backoff: Backoff,
    online_sent: bool,
    /// The newest state handed to the client, published again after a reconnection.
    newest_state: Option<StatusEvent>,
    /// Publishes handed to the client, in order, not yet written.
    sent: VecDeque<(Tag, QoS)>,
    /// Written publishes waiting for the broker's acknowledgement, by packet id.
    awaiting: HashMap<u16, Tag>,
}

impl Publisher {
    async fn run(mut self) {
        let mut closing_sent = false;
        loop {
            let connected = self.shared.connected.load(Ordering::Relaxed);
            if connected {
                if self.shared.queue().closing {
                    if !closing_sent {
                        closing_sent = true;
                        self.say_goodbye();
                    }
                } else {
                    self.hand_over();
                }
            } else if self.shared.queue().closing {
                return;
            }
            let polled = if connected {
                tokio::select! {
                    ev = self.eventloop.poll() => Some(ev),
                    _ = self.shared.wake.notified() => None,
                }
            } else {
                // Not cancelled while connecting: a half-made connection would be thrown away.
                Some(self.eventloop.poll().await)
            };
            match polled {
                None => {}
                Some(Ok(Event::Outgoing(Outgoing::Disconnect))) => {
                    tracing::info!(broker = %self.broker, "mqtt: disconnected cleanly");
                    return;
                }
                Some(Ok(ev)) => self.on_event(ev),
                Some(Err(e)) => {
                    if closing_sent {
                        return;
                    }
                    let wait = self.on_error(e);
                    tokio::time::sleep(wait).await;
                }
            }
        }
    }

    /// Hands the client what is waiting: `online` once per connection, the newest state, the
    /// events in order — as far as its channel takes them without waiting.
    fn hand_over(&mut self) {
        if !self.online_sent {
            if !self.try_publish(Tag::Online, self.qos) {
                return;
            }
            self.online_sent = true;
        }
        let state = self.shared.queue().state.take();
        if let Some(ev) = state {
            let tag = Tag::State(Confirmed {
                seq: ev.seq,
                execution: ev.state.execution,
            });
            if self.try_publish_with(tag, self.qos, &ev) {
                self.newest_state = Some(ev);
            } else {
                let mut q = self.shared.queue();
                // A newer state may have arrived meanwhile; it wins.
                if q.state.is_none() {
                    q.state = Some(ev);
                }
                return;
            }
        }
        loop {
            let Some(ev) = self.shared.queue().events.pop_front() else {
                return;
            };
            let qos = self.event_qos;
            if !self.try_publish_with(Tag::Event(Box::new(ev.clone())), qos, &ev) {
                self.shared.queue().events.push_front(ev);
                return;
            }
        }
    }

    fn say_goodbye(&mut self) {
        self.try_publish(Tag::Offline, self.qos);
        if let Err(e) = self.client.try_disconnect() {
            tracing::warn!(error = %e, "mqtt: could not queue the disconnect");
        }
    }

    fn try_publish(&mut self, tag: Tag, qos: QoS) -> bool {
        let (topic, payload) = match &tag {
            Tag::Online => (&self.topics.availability, b"online".to_vec()),
            Tag::Offline => (&self.topics.availability, b"offline".to_vec()),
            Tag::State(_) | Tag::Event(_) => return false,
        };
        match self.client.try_publish(topic, qos, true, payload) {
            Ok(()) => {
                self.sent.push_back((tag, qos));
                true
            }
            Err(ClientError::TryRequest(_) | ClientError::Request(_)) => false,
        }
    }

    /// Publishes a state (`Tag::State`, retained, on the state topic) or an event.
    fn try_publish_with(&mut self, tag: Tag, qos: QoS, ev: &StatusEvent) -> bool {
        let (topic, json, retain) = match &tag {
            Tag::State(_) => (&self.topics.state, serde_json::to_vec(&ev.state), true),
            _ => (&self.topics.events, serde_json::to_vec(ev), false),
        };
        let payload = match json {
            Ok(p) if p.len() + topic.len() + 16 <= MAX_PACKET => p,
            Ok(p) => {
                self.fail(format!(
                    "event {} is {} bytes as JSON, over the {MAX_PACKET}-byte packet limit; not published",
                    ev.seq,
                    p.len()
                ));
                return true;
            }
            Err(e) => {
                self.fail(format!("event {} cannot be written as JSON: {e}", ev.seq));
                return true;
            }
        };
        match self.client.try_publish(topic, qos, retain, payload) {
            Ok(()) => {
                self.sent.push_back((tag, qos));
                true
            }
            Err(_) => false,
        }
    }

    fn on_event(&mut self, ev: Event) {
        match ev {
            Event::Incoming(Incoming::ConnAck(ack)) => {
                tracing::info!(broker = %self.broker, "mqtt: connected");
                self.backoff.reset();
                self.shared.connected.store(true, Ordering::Relaxed);
                self.online_sent = false;
                if !ack.session_present {
                    self.requeue();
                }
                let mut q = self.shared.queue();
                if q.state.is_none() {
                    q.state = self.newest_state.clone();
                }
            }
            Event::Outgoing(Outgoing::Publish(pkid)) => {
                if let Some((tag, qos)) = self.sent.pop_front() {
                    if qos == QoS::AtMostOnce {
                        self.acknowledged(tag);
                    } else {
                        self.awaiting.insert(pkid, tag);
                    }
                }
            }
            Event::Incoming(Incoming::PubAck(a)) => {
                if let Some(tag) = self.awaiting.remove(&a.pkid) {
                    self.acknowledged(tag);
                }
            }
            Event::Incoming(Incoming::PubComp(c)) => {
                if let Some(tag) = self.awaiting.remove(&c.pkid) {
                    self.acknowledged(tag);
                }
            }
            _ => {}
        }
    }

    fn acknowledged(&mut self, tag: Tag) {
        match tag {
            Tag::State(c) => self.status.send_modify(|s| {
                if s.confirmed.is_none_or(|old| old.seq <= c.seq) {
                    s.confirmed = Some(c);
                }
                s.writes += 1;
                s.last_error = None;
            }),
            Tag::Event(_) => self.status.send_modify(|s| s.writes += 1),
            Tag::Online | Tag::Offline => {}
        }
    }

    /// Puts back what the lost connection had not acknowledged: events before the waiting ones
    /// (oldest first, trimmed to the queue's size), the newest state if no newer one waits.
    fn requeue(&mut self) {
        let mut events: Vec<StatusEvent> = Vec::new();
        let tags = self
            .sent
            .drain(..)
            .map(|(t, _)| t)
            .chain(self.awaiting.drain().map(|(_, t)| t));
        for tag in tags {
            if let Tag::Event(ev) = tag {
                events.push(*ev);
            }
        }
        events.sort_by_key(|e| e.seq);
        let mut dropped = 0;
        {
            let mut q = self.shared.queue();
            for ev in events.into_iter().rev() {
                if !q.events.iter().any(|e| e.seq == ev.seq) {
                    q.events.push_front(ev);
                }
            }
            while q.events.len() > q.cap {
                q.events.pop_front();
                dropped += 1;
            }
        }
        if dropped > 0 {
            self.status.send_modify(|s| s.superseded += dropped);
        }
    }

    fn on_error(&mut self, e: ConnectionError) -> Duration {
        let was_connected = self.shared.connected.swap(false, Ordering::Relaxed);
        let hint = match &e {
            ConnectionError::ConnectionRefused(code) => format!(
                "the broker refused the connection ({code:?}); check mqtt.username, mqtt.password \
                 and mqtt.client_id"
            ),
            ConnectionError::Io(io) => format!("{io}; is the broker running at this address?"),
            other => other.to_string(),
        };
        let wait = self.backoff.fail();
        let msg = format!("mqtt broker {}: {hint}", self.broker);
        if was_connected {
            tracing::warn!("{msg}; reconnecting");
        } else {
            tracing::debug!("{msg}; retrying in {wait:?}");
        }
        self.fail(msg);
        self.requeue();
        wait
    }

    fn fail(&self, msg: String) {
        self.status.send_modify(|s| {
            s.failures += 1;
            s.last_error = Some(msg);
        });
    }
}
