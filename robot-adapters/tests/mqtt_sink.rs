//! The MQTT sink against a real broker: retained state for late subscribers, events in order,
//! availability, the Last Will when the sink's connection dies, a clean shutdown, and
//! reconnection after the broker restarts.
//!
//! Each test starts its own `mosquitto -p <free port>` (Debian package `mosquitto`; `.ci/run`
//! installs it) and kills it at the end, also when the test fails. With `TEND_MQTT_URL` set
//! (`mqtt://host:port`) the tests that do not restart the broker use that broker instead.

use machine_state::{Execution, MachineFields, MachineState, StatusEvent};
use robot_adapters::{MqttConfig, MqttSink, StatusSink};
use rumqttc::{AsyncClient, Event, Incoming, MqttOptions, Publish, QoS};
use std::net::TcpListener;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

const WAIT: Duration = Duration::from_secs(10);

/// A mosquitto process, killed when dropped.
struct Broker {
    child: Option<Child>,
    port: u16,
    host: String,
}

impl Broker {
    /// A broker of this test's own, on `port` (a free one when `None`).
    fn spawn(port: Option<u16>) -> Broker {
        let port = port.unwrap_or_else(|| {
            TcpListener::bind("127.0.0.1:0")
                .and_then(|l| l.local_addr())
                .expect("a free port")
                .port()
        });
        // Debian installs it in /usr/sbin, which is not on every user's PATH.
        let program = if std::path::Path::new("/usr/sbin/mosquitto").exists() {
            "/usr/sbin/mosquitto"
        } else {
            "mosquitto"
        };
        let child = Command::new(program)
            .args(["-p", &port.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!(
                    "cannot start `mosquitto` ({e}): install the Debian package `mosquitto` \
                     (apt-get install mosquitto; .ci/run does), or set TEND_MQTT_URL=mqtt://HOST:PORT"
                )
            });
        let broker = Broker {
            child: Some(child),
            port,
            host: "127.0.0.1".into(),
        };
        broker.wait_listening();
        broker
    }

    /// `TEND_MQTT_URL`'s broker if set, else one of our own.
    fn any() -> Broker {
        match std::env::var("TEND_MQTT_URL") {
            Ok(url) => {
                let c = MqttConfig {
                    url: Some(url.clone()),
                    ..Default::default()
                };
                let (host, port) = c.broker().unwrap_or_else(|e| panic!("TEND_MQTT_URL: {e}"));
                Broker {
                    child: None,
                    port,
                    host,
                }
            }
            Err(_) => Broker::spawn(None),
        }
    }

    fn wait_listening(&self) {
        let deadline = Instant::now() + WAIT;
        while std::net::TcpStream::connect((self.host.as_str(), self.port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "mosquitto did not listen on {}",
                self.port
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            c.kill().ok();
            c.wait().ok();
        }
    }

    fn config(&self, prefix: &str) -> MqttConfig {
        MqttConfig {
            host: Some(self.host.clone()),
            port: Some(self.port),
            client_id: Some(format!("tend-test-{prefix}")),
            topic_prefix: Some(format!("tend-test/{prefix}")),
            keep_alive_s: 5,
            backoff_min_ms: 20,
            backoff_max_ms: 200,
            ..Default::default()
        }
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A topic prefix no other test (or earlier run on a shared broker) uses.
fn unique(name: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    format!("{name}-{}-{nanos}", std::process::id())
}

fn event(seq: u64, execution: Execution) -> StatusEvent {
    StatusEvent {
        seq,
        previous: Execution::Unavailable,
        state: MachineState {
            execution,
            fields: MachineFields {
                program: Some(format!("O{seq:04}")),
                ..Default::default()
            },
            confidence: 0.9,
            ..MachineState::unavailable(seq as f64)
        },
    }
}

/// A subscriber: the messages on `topic`, after the broker acknowledged the subscription.
async fn subscribe(
    broker: &Broker,
    topic: &str,
) -> (AsyncClient, mpsc::UnboundedReceiver<Publish>) {
    let mut opts = MqttOptions::new(unique("sub"), broker.host.clone(), broker.port);
    opts.set_keep_alive(Duration::from_secs(5));
    opts.set_max_packet_size(1 << 20, 1 << 20);
    let (client, mut eventloop) = AsyncClient::new(opts, 10);
    client.subscribe(topic, QoS::AtLeastOnce).await.unwrap();
    let (tx, rx) = mpsc::unbounded_channel();
    let (subscribed_tx, subscribed_rx) = tokio::sync::oneshot::channel();
    tokio::spawn(async move {
        let mut subscribed = Some(subscribed_tx);
        loop {
            match eventloop.poll().await {
                Ok(Event::Incoming(Incoming::SubAck(_))) => {
                    if let Some(s) = subscribed.take() {
                        s.send(()).ok();
                    }
                }
                Ok(Event::Incoming(Incoming::Publish(p))) => {
                    if tx.send(p).is_err() {
                        return;
                    }
                }
                Ok(_) => {}
                Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
            }
        }
    });
    tokio::time::timeout(WAIT, subscribed_rx)
        .await
        .expect("SUBACK within the wait")
        .unwrap();
    (client, rx)
}

async fn next(rx: &mut mpsc::UnboundedReceiver<Publish>) -> Publish {
    tokio::time::timeout(WAIT, rx.recv())
        .await
        .expect("a message within the wait")
        .expect("subscriber alive")
}

async fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + WAIT;
    while !f() {
        assert!(Instant::now() < deadline, "timed out waiting until {what}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test]
async fn retained_state_events_in_order_and_availability() {
    let broker = Broker::any();
    let prefix = unique("state");
    let sink = MqttSink::start(broker.config(&prefix)).await.unwrap();
    let topics = sink.topics().clone();
    assert_eq!(topics.state, format!("tend-test/{prefix}/state"));
    let (_events_client, mut events) = subscribe(&broker, &topics.events).await;

    let reported: Vec<_> = [
        Execution::Active,
        Execution::FeedHold,
        Execution::Active,
        Execution::ProgramCompleted,
    ]
    .into_iter()
    .enumerate()
    .map(|(i, e)| event(i as u64 + 1, e))
    .collect();
    for ev in &reported {
        sink.report(ev).unwrap();
    }
    let st = sink
        .wait_confirmed(4, WAIT)
        .await
        .expect("state 4 acknowledged");
    assert_eq!(
        st.confirmed.map(|c| c.execution),
        Some(Execution::ProgramCompleted)
    );
    assert!(sink.connected());

    for ev in &reported {
        let p = next(&mut events).await;
        assert!(!p.retain, "events are not retained");
        assert_eq!(p.qos, QoS::AtLeastOnce);
        let got: StatusEvent = serde_json::from_slice(&p.payload).unwrap();
        assert_eq!(&got, ev, "events arrive in order");
    }

    // A late subscriber gets the newest state, retained.
    let (_c, mut state) = subscribe(&broker, &topics.state).await;
    let p = next(&mut state).await;
    assert!(p.retain);
    let got: MachineState = serde_json::from_slice(&p.payload).unwrap();
    assert_eq!(got, reported[3].state);

    let (_c, mut avail) = subscribe(&broker, &topics.availability).await;
    let p = next(&mut avail).await;
    assert!(p.retain);
    assert_eq!(&p.payload[..], b"online");
}

#[tokio::test]
async fn the_last_will_says_offline_when_the_connection_dies() {
    let broker = Broker::any();
    let prefix = unique("will");
    let sink = MqttSink::start(broker.config(&prefix)).await.unwrap();
    let topic = sink.topics().availability.clone();
    sink.report(&event(1, Execution::Ready)).unwrap();
    sink.wait_confirmed(1, WAIT)
        .await
        .expect("connected and acknowledged");
    let (_c, mut avail) = subscribe(&broker, &topic).await;
    assert_eq!(&next(&mut avail).await.payload[..], b"online");

    // Dropping the sink closes the socket without an MQTT DISCONNECT, as a crash would.
    drop(sink);
    let p = next(&mut avail).await;
    assert_eq!(
        &p.payload[..],
        b"offline",
        "the broker published the Last Will"
    );

    // And it is retained for whoever looks later.
    let (_c, mut late) = subscribe(&broker, &topic).await;
    let p = next(&mut late).await;
    assert!(p.retain);
    assert_eq!(&p.payload[..], b"offline");
}

#[tokio::test]
async fn a_clean_shutdown_publishes_offline_itself() {
    let broker = Broker::any();
    let prefix = unique("bye");
    let sink = MqttSink::start(broker.config(&prefix)).await.unwrap();
    let topic = sink.topics().availability.clone();
    sink.report(&event(1, Execution::Ready)).unwrap();
    sink.wait_confirmed(1, WAIT).await.expect("acknowledged");
    let (_c, mut avail) = subscribe(&broker, &topic).await;
    assert_eq!(&next(&mut avail).await.payload[..], b"online");
    sink.shutdown(WAIT).await;
    assert_eq!(&next(&mut avail).await.payload[..], b"offline");
    assert!(
        sink.report(&event(2, Execution::Active)).is_err(),
        "a stopped sink says so"
    );
}

#[tokio::test]
async fn reconnects_after_the_broker_restarts_and_republishes_the_state() {
    let mut broker = Broker::spawn(None);
    let prefix = unique("restart");
    let sink = MqttSink::start(broker.config(&prefix)).await.unwrap();
    let topics = sink.topics().clone();
    sink.report(&event(1, Execution::Active)).unwrap();
    sink.wait_confirmed(1, WAIT).await.expect("acknowledged");

    broker.kill();
    wait_until("the sink notices the broker is gone", || !sink.connected()).await;
    sink.report(&event(2, Execution::Stopped)).unwrap();
    wait_until("a failed reconnection is reported", || {
        sink.status()
            .last_error
            .is_some_and(|e| e.contains(&format!("127.0.0.1:{}", broker.port)))
    })
    .await;
    assert!(!sink.status().up_to_date());

    // Same port, fresh broker: no retained messages survive (no persistence).
    let broker = Broker::spawn(Some(broker.port));
    let st = sink
        .wait_confirmed(2, WAIT)
        .await
        .expect("state 2 after the reconnection");
    assert_eq!(st.confirmed.map(|c| c.execution), Some(Execution::Stopped));
    assert!(st.last_error.is_none(), "{st:?}");

    let (_c, mut state) = subscribe(&broker, &topics.state).await;
    let got: MachineState = serde_json::from_slice(&next(&mut state).await.payload).unwrap();
    assert_eq!(got.execution, Execution::Stopped);
    let (_c, mut avail) = subscribe(&broker, &topics.availability).await;
    assert_eq!(&next(&mut avail).await.payload[..], b"online");

    // The sink keeps going on the new connection.
    let (_c, mut events) = subscribe(&broker, &topics.events).await;
    sink.report(&event(3, Execution::Ready)).unwrap();
    let got: StatusEvent = serde_json::from_slice(&next(&mut events).await.payload).unwrap();
    assert_eq!(got.seq, 3);
}

#[tokio::test]
async fn a_full_event_queue_drops_the_oldest_and_counts_it() {
    // No broker at all: everything waits, the queue keeps the newest `events_queue` events.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let sink = MqttSink::start(MqttConfig {
        port: Some(port),
        events_queue: 3,
        ..Default::default()
    })
    .await
    .unwrap();
    for seq in 1..=10 {
        sink.report(&event(seq, Execution::Active)).unwrap();
    }
    let st = sink.status();
    // 7 events dropped from the queue, 9 states replaced before they were published.
    assert_eq!(st.superseded, 7 + 9, "{st:?}");
    assert_eq!(st.latest.map(|l| l.seq), Some(10));
    assert!(st.confirmed.is_none());
    wait_until("the refused connection is reported", || {
        sink.status()
            .last_error
            .is_some_and(|e| e.contains("is the broker running"))
    })
    .await;

    let e = MqttSink::start(MqttConfig {
        qos: 7,
        ..Default::default()
    })
    .await
    .err()
    .expect("a bad config is refused");
    assert!(e.to_string().contains("mqtt.qos = 7"), "{e}");
}
