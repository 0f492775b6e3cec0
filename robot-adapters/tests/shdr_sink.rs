//! The MTConnect SHDR adapter over loopback, with the test playing the agent: the full dump on
//! connect, one line per change, conditions, PING/PONG, several agents, agents that leave or go
//! silent, garbage from an agent, and screen text with `|` and line breaks.

use machine_state::{Alarm, Execution, MachineFields, MachineState, StatusEvent};
use robot_adapters::{ShdrConfig, ShdrSink, StatusSink};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};

const WAIT: Duration = Duration::from_secs(5);

fn event(seq: u64, execution: Execution, fields: MachineFields) -> StatusEvent {
    StatusEvent {
        seq,
        previous: Execution::Unavailable,
        state: MachineState {
            execution,
            fields,
            confidence: 0.9,
            ..MachineState::unavailable(seq as f64)
        },
    }
}

fn running() -> MachineFields {
    MachineFields {
        controller_mode: Some("AUTOMATIC".into()),
        program: Some("O1234".into()),
        block: Some("G01 X10.|Y5.\nF1200".into()),
        line_number: Some(42),
        feed: Some(1200.0),
        spindle_speed: Some(8000.0),
        part_count: Some(7),
        ..Default::default()
    }
}

async fn start(heartbeat_ms: u64) -> ShdrSink {
    ShdrSink::start(ShdrConfig {
        listen: "127.0.0.1:0".into(),
        heartbeat_ms,
        timeout_ms: 1000,
        ..Default::default()
    })
    .await
    .expect("bind an ephemeral port")
}

struct Agent {
    rd: BufReader<OwnedReadHalf>,
    wr: OwnedWriteHalf,
}

impl Agent {
    async fn connect(sink: &ShdrSink) -> Agent {
        let s = TcpStream::connect(sink.local_addr()).await.unwrap();
        let (rd, wr) = s.into_split();
        Agent {
            rd: BufReader::new(rd),
            wr,
        }
    }

    /// The next line, without its newline; panics after `WAIT` or at the end of the stream.
    async fn line(&mut self) -> String {
        let mut l = String::new();
        let n = tokio::time::timeout(WAIT, self.rd.read_line(&mut l))
            .await
            .expect("a line within the wait")
            .expect("read");
        assert!(n > 0, "the adapter closed the connection");
        assert!(l.ends_with('\n'), "{l:?}");
        l.trim_end_matches('\n').to_string()
    }

    /// The next data line with its timestamp checked and removed: `|key|value|...`.
    async fn data(&mut self) -> String {
        let l = self.line().await;
        let (ts, rest) = l.split_at(l.find('|').expect("a `|` in the line"));
        assert_timestamp(ts);
        rest.to_string()
    }

    async fn send(&mut self, text: &[u8]) {
        self.wr.write_all(text).await.unwrap();
    }

    /// True when the adapter closes the connection within `wait`.
    async fn closed_within(&mut self, wait: Duration) -> bool {
        let mut l = String::new();
        loop {
            l.clear();
            match tokio::time::timeout(wait, self.rd.read_line(&mut l)).await {
                Ok(Ok(0)) | Ok(Err(_)) => return true,
                Ok(Ok(_)) => continue,
                Err(_) => return false,
            }
        }
    }
}

/// `2026-12-13T15:00:00.123456Z`: UTC, microseconds.
fn assert_timestamp(ts: &str) {
    let b = ts.as_bytes();
    let ok = b.len() == 27
        && b.iter().enumerate().all(|(i, &c)| match i {
            4 | 7 => c == b'-',
            10 => c == b'T',
            13 | 16 => c == b':',
            19 => c == b'.',
            26 => c == b'Z',
            _ => c.is_ascii_digit(),
        });
    assert!(
        ok,
        "not an ISO 8601 UTC timestamp with microseconds: {ts:?}"
    );
    let year: u32 = ts[..4].parse().unwrap();
    assert!(year >= 2024, "{ts}");
}

const ALL_UNAVAILABLE: &str = "|avail|UNAVAILABLE|execution|UNAVAILABLE|mode|UNAVAILABLE|program|UNAVAILABLE|block|UNAVAILABLE|line|UNAVAILABLE|path_feedrate|UNAVAILABLE|Srpm|UNAVAILABLE|estop|UNAVAILABLE|partcount|UNAVAILABLE";

const RUNNING: &str = "|avail|AVAILABLE|execution|ACTIVE|mode|AUTOMATIC|program|O1234|block|G01 X10./Y5. F1200|line|42|path_feedrate|1200|Srpm|8000|estop|ARMED|partcount|7";

async fn wait_agents(sink: &ShdrSink, n: usize) {
    tokio::time::timeout(WAIT, async {
        while sink.agents() != n {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("{} agents, expected {n}", sink.agents()));
}

#[tokio::test]
async fn dump_then_changes_alarm_and_clear() {
    let sink = start(10_000).await;
    let mut a = Agent::connect(&sink).await;
    assert_eq!(a.data().await, ALL_UNAVAILABLE);
    assert_eq!(a.data().await, "|system|UNAVAILABLE||||");

    sink.report(&event(1, Execution::Active, running()))
        .unwrap();
    assert_eq!(a.data().await, RUNNING);
    assert_eq!(a.data().await, "|system|NORMAL||||");

    let mut alarm = running();
    alarm.feed = Some(0.0);
    alarm.spindle_speed = Some(0.0);
    alarm.alarms = vec![Alarm {
        code: Some("1010".into()),
        text: "SPINDLE|OVERHEAT\r\nCHECK".into(),
    }];
    sink.report(&event(2, Execution::Alarm, alarm.clone()))
        .unwrap();
    assert_eq!(a.data().await, "|execution|STOPPED|path_feedrate|0|Srpm|0");
    assert_eq!(
        a.data().await,
        "|system|FAULT|1010|||SPINDLE/OVERHEAT  CHECK"
    );

    let mut cleared = alarm;
    cleared.alarms.clear();
    sink.report(&event(3, Execution::Ready, cleared)).unwrap();
    assert_eq!(a.data().await, "|execution|READY");
    assert_eq!(a.data().await, "|system|NORMAL||||");

    let st = sink.wait_confirmed(3, WAIT).await.expect("confirmed");
    assert_eq!(st.confirmed.map(|c| c.execution), Some(Execution::Ready));
    assert!(st.up_to_date());

    // PING is answered with the heartbeat; the agent's line may arrive in pieces.
    a.send(b"* PI").await;
    a.send(b"NG\r\n").await;
    assert_eq!(a.line().await, "* PONG 10000");

    // Emergency and unreadable screens.
    sink.report(&event(4, Execution::Emergency, Default::default()))
        .unwrap();
    assert_eq!(
        a.data().await,
        "|execution|STOPPED|mode|UNAVAILABLE|program|UNAVAILABLE|block|UNAVAILABLE|line|UNAVAILABLE|path_feedrate|UNAVAILABLE|Srpm|UNAVAILABLE|estop|TRIGGERED|partcount|UNAVAILABLE"
    );
    sink.report(&event(5, Execution::Unknown, Default::default()))
        .unwrap();
    assert_eq!(a.data().await, "|execution|UNAVAILABLE|estop|UNAVAILABLE");
    assert_eq!(a.data().await, "|system|UNAVAILABLE||||");
}

#[tokio::test]
async fn several_alarms_one_line_each() {
    let sink = start(10_000).await;
    let alarms = vec![
        Alarm {
            code: Some("EX0123".into()),
            text: "DOOR OPEN".into(),
        },
        Alarm {
            code: None,
            text: "LOW AIR".into(),
        },
    ];
    let fields = MachineFields {
        alarms,
        ..Default::default()
    };
    sink.report(&event(1, Execution::Alarm, fields)).unwrap();
    let mut a = Agent::connect(&sink).await;
    a.data().await;
    assert_eq!(a.data().await, "|system|FAULT|EX0123|||DOOR OPEN");
    assert_eq!(a.data().await, "|system|FAULT||||LOW AIR");
}

#[tokio::test]
async fn two_agents_and_one_leaves() {
    let sink = start(10_000).await;
    let mut a = Agent::connect(&sink).await;
    a.data().await;
    a.data().await;
    sink.report(&event(1, Execution::Active, running()))
        .unwrap();
    assert_eq!(a.data().await, RUNNING);
    a.data().await;

    // A second agent gets the current state in full.
    let mut b = Agent::connect(&sink).await;
    assert_eq!(b.data().await, RUNNING);
    assert_eq!(b.data().await, "|system|NORMAL||||");
    wait_agents(&sink, 2).await;

    let mut done = running();
    done.part_count = Some(8);
    sink.report(&event(2, Execution::ProgramCompleted, done.clone()))
        .unwrap();
    for agent in [&mut a, &mut b] {
        assert_eq!(
            agent.data().await,
            "|execution|PROGRAM_COMPLETED|partcount|8"
        );
    }

    // The first agent goes away abruptly; the second one carries on.
    drop(a);
    wait_agents(&sink, 1).await;
    done.program = Some("O2000".into());
    sink.report(&event(3, Execution::Ready, done)).unwrap();
    assert_eq!(b.data().await, "|execution|READY|program|O2000");
    b.send(b"* PING\n").await;
    assert_eq!(b.line().await, "* PONG 10000");
}

#[tokio::test]
async fn garbage_from_an_agent_is_skipped() {
    let sink = start(10_000).await;
    let mut a = Agent::connect(&sink).await;
    a.data().await;
    a.data().await;
    a.send(&[0xff; 5000]).await; // no newline, not UTF-8, over the line limit
    a.send(b"\n|execution|ACTIVE\n* what\n\n").await;
    a.send(b"* PING\n").await;
    assert_eq!(a.line().await, "* PONG 10000");
    sink.report(&event(1, Execution::Ready, Default::default()))
        .unwrap();
    assert_eq!(
        a.data().await,
        "|avail|AVAILABLE|execution|READY|estop|ARMED"
    );
}

#[tokio::test]
async fn an_agent_silent_after_ping_is_dropped_and_others_stay() {
    let sink = start(100).await;
    let mut silent = Agent::connect(&sink).await;
    let mut quiet = Agent::connect(&sink).await; // never pings: no heartbeat is expected of it
    silent.data().await;
    silent.data().await;
    quiet.data().await;
    quiet.data().await;
    silent.send(b"* PING\n").await;
    assert_eq!(silent.line().await, "* PONG 100");
    assert!(
        silent.closed_within(Duration::from_secs(3)).await,
        "an agent silent for 2x the heartbeat after a PING is dropped"
    );
    wait_agents(&sink, 1).await;
    let st = sink.status();
    assert!(st.failures >= 1);
    assert!(
        st.last_error
            .as_deref()
            .is_some_and(|e| e.contains("twice the heartbeat")),
        "{st:?}"
    );
    sink.report(&event(1, Execution::Ready, Default::default()))
        .unwrap();
    assert_eq!(
        quiet.data().await,
        "|avail|AVAILABLE|execution|READY|estop|ARMED"
    );
}

#[tokio::test]
async fn a_taken_port_is_a_clear_error() {
    let first = start(10_000).await;
    let err = ShdrSink::start(ShdrConfig {
        listen: first.local_addr().to_string(),
        ..Default::default()
    })
    .await
    .err()
    .expect("the port is taken");
    let text = err.to_string();
    assert!(text.contains(&first.local_addr().to_string()), "{text}");
    assert!(text.contains("pick a free port"), "{text}");
    let err = ShdrSink::start(ShdrConfig {
        listen: "localhost".into(),
        ..Default::default()
    })
    .await
    .err()
    .expect("a bad address");
    assert!(err.to_string().contains("shdr.listen"), "{err}");
}
