//! `tend serve` end to end on loopback: the demo cell over a stretch of the bundled recording,
//! with the Dobot controller simulator in the loop (feedback for the arm's speed, the line
//! protocol read as the robot program reads it), a real mosquitto, an MTConnect agent on the
//! SHDR port, and the HTTP service (status, long-poll events, metrics, MTConnect current).

use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const WAIT: Duration = Duration::from_secs(60);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed when dropped (also when the test fails).
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_port(port: u16) {
    let deadline = Instant::now() + WAIT;
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "nothing listens on {port}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A mosquitto broker of the test's own on a free port, and the port. A broker that exits at
/// start (the port taken between `free_port` and its bind, on IPv6 say) is started again on
/// another port, with what it printed shown; one that neither listens nor exits within `WAIT`
/// fails the test.
fn start_broker(dir: &Path) -> (Proc, u16) {
    let mosquitto = if Path::new("/usr/sbin/mosquitto").exists() {
        "/usr/sbin/mosquitto"
    } else {
        "mosquitto"
    };
    for _ in 0..5 {
        let port = free_port();
        let log = dir.join(format!("mosquitto-{port}.log"));
        let mut child = Command::new(mosquitto)
            .args(["-p", &port.to_string()])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot start mosquitto ({e}): apt-get install mosquitto (.ci/run does)")
            });
        let deadline = Instant::now() + WAIT;
        loop {
            if TcpStream::connect(("127.0.0.1", port)).is_ok() {
                return (Proc(child), port);
            }
            if let Ok(Some(status)) = child.try_wait() {
                let said = std::fs::read_to_string(&log).unwrap_or_default();
                eprintln!("mosquitto on port {port} exited at start ({status}): {said}");
                break;
            }
            assert!(
                Instant::now() < deadline,
                "mosquitto does not listen on {port}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    panic!("mosquitto exited at start five times (what it printed is above)");
}

fn http_get(addr: &str, path: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    let status = out
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = out.split_once("\r\n\r\n").map_or("", |b| b.1).to_string();
    // Chunked bodies: keep the JSON/XML text, drop the chunk sizes.
    let body = if out
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        let mut text = String::new();
        let mut rest = body.as_str();
        while let Some((size, tail)) = rest.split_once("\r\n") {
            let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
            if n == 0 || tail.len() < n {
                break;
            }
            text.push_str(&tail[..n]);
            rest = tail[n..].trim_start_matches("\r\n");
        }
        text
    } else {
        body
    };
    (status, body)
}

/// Frames 160–279 of the demo recording (20–35 s: FEED_HOLD, ACTIVE, OPTIONAL_STOP, ACTIVE,
/// ALARM, READY, ACTIVE, EMERGENCY) as JPEG files.
fn demo_frames(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let mut r =
        cell_sim::AviReader::open(&root().join("examples/recordings/demo/recording.avi")).unwrap();
    let mut i = 0;
    while let Some(j) = r.next_jpeg() {
        let j = j.unwrap();
        if (160..280).contains(&i) {
            std::fs::write(dir.join(format!("{i:04}.jpg")), j).unwrap();
        }
        i += 1;
    }
}

#[test]
fn serve_reports_to_every_sink_and_answers_the_supervisor() {
    let dir = std::env::temp_dir().join(format!("tend-serve-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    demo_frames(&dir.join("frames"));
    for f in ["machine.png", "hmi.png"] {
        std::fs::copy(root().join("examples/cells/demo").join(f), dir.join(f)).unwrap();
    }
    let (_broker, mqtt_port) = start_broker(&dir);
    // The Dobot controller simulator: tend reads the arm's speed from its feedback port.
    let (dash, feed) = (free_port(), free_port());
    let _dobot = Proc(
        Command::new(env!("CARGO_BIN_EXE_tend"))
            .args(["sim-dobot", "--dashboard-port", &dash.to_string()])
            .args(["--feedback-port", &feed.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_port(dash);
    let line_port = free_port();
    let cfg = format!(
        r#"[cell]
name = "demo-cell"
[source]
path = "frames"
fps = 8
pace = true
[templates]
machine = "machine.png"
hmi = "hmi.png"
[reader]
controller = "haas"
[dobot]
host = "127.0.0.1"
dashboard_port = {dash}
feedback_port = {feed}
firmware = "v4"
[dobot.mapping]
kind = "line"
bind = "127.0.0.1"
port = {line_port}
[shdr]
listen = "127.0.0.1:0"
[mqtt]
url = "mqtt://127.0.0.1:{mqtt_port}"
"#
    );
    std::fs::write(dir.join("cell.toml"), cfg).unwrap();
    let mut serve = Proc(
        Command::new(env!("CARGO_BIN_EXE_tend"))
            .arg("serve")
            .arg("--config")
            .arg(dir.join("cell.toml"))
            .args(["--listen", "127.0.0.1:0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    // The addresses tend prints on start.
    let (tx, rx) = mpsc::channel();
    let stdout = serve.0.stdout.take().unwrap();
    std::thread::spawn(move || {
        for l in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    let (mut http, mut shdr) = (None, None);
    let deadline = Instant::now() + WAIT;
    while http.is_none() || shdr.is_none() {
        let l = rx
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("tend serve printed its addresses");
        if let Some(a) = l.strip_prefix("listening on http://") {
            http = Some(a.trim().to_string());
        }
        if let Some(a) = l.strip_prefix("MTConnect SHDR adapter on ") {
            shdr = Some(a.trim().to_string());
        }
    }
    let (http, shdr) = (http.unwrap(), shdr.unwrap());
    // An MTConnect agent and the robot program connect.
    let agent = TcpStream::connect(&shdr).unwrap();
    agent.set_read_timeout(Some(WAIT)).unwrap();
    let mut agent = BufReader::new(agent);
    let robot = TcpStream::connect(("127.0.0.1", line_port)).unwrap();
    robot.set_read_timeout(Some(WAIT)).unwrap();
    let mut robot_w = robot.try_clone().unwrap();
    let mut robot = BufReader::new(robot);
    // Long poll: the first machine state tend is sure of.
    let mut since = 0;
    let mut known = None;
    while known.is_none() {
        assert!(
            Instant::now() < deadline,
            "no machine state within {WAIT:?}"
        );
        let (code, body) = http_get(&http, &format!("/events?since={since}&wait=20"));
        assert_eq!(code, 200, "{body}");
        let v: Value = serde_json::from_str(&body).unwrap();
        for e in v["events"].as_array().unwrap() {
            since = e["seq"].as_u64().unwrap();
            let x = e["state"]["execution"].as_str().unwrap().to_string();
            if !["UNKNOWN", "UNAVAILABLE"].contains(&x.as_str()) {
                known = Some(x);
            }
        }
    }
    let known = known.unwrap();
    // The robot program gets STATE lines and acknowledges them.
    let mut got_state = false;
    let mut line = String::new();
    while !got_state {
        line.clear();
        robot.read_line(&mut line).expect("a STATE line");
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.first() == Some(&"STATE") {
            writeln!(robot_w, "ACK {}", parts[1]).unwrap();
            got_state = !["UNKNOWN", "UNAVAILABLE"].contains(&parts[2]);
        }
    }
    // The agent gets SHDR lines with an execution.
    let mut shdr_exec = false;
    while !shdr_exec {
        line.clear();
        agent.read_line(&mut line).expect("an SHDR line");
        shdr_exec = line.contains("|execution|");
    }
    // /status, /metrics and MTConnect /current agree that the pipeline ran.
    let (code, body) = http_get(&http, "/status");
    assert_eq!(code, 200);
    let status: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(status["cell"], "demo-cell", "{status}");
    let (code, metrics) = http_get(&http, "/metrics");
    assert_eq!(code, 200);
    let frames: f64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("tend_frames_total "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no tend_frames_total in {metrics}"));
    assert!(frames > 0.0);
    let (code, current) = http_get(&http, "/current");
    assert_eq!(code, 200);
    assert!(current.contains("<Execution"), "{current}");
    // MQTT: a late subscriber gets the retained state of the cell.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let retained: Value = rt.block_on(async {
        let mut o = rumqttc::MqttOptions::new("tend-test", "127.0.0.1", mqtt_port);
        o.set_keep_alive(Duration::from_secs(5));
        let (c, mut ev) = rumqttc::AsyncClient::new(o, 10);
        c.subscribe("tend/demo-cell/state", rumqttc::QoS::AtLeastOnce)
            .await
            .unwrap();
        tokio::time::timeout(WAIT, async {
            loop {
                if let Ok(rumqttc::Event::Incoming(rumqttc::Incoming::Publish(p))) = ev.poll().await
                {
                    return serde_json::from_slice::<Value>(&p.payload).unwrap();
                }
            }
        })
        .await
        .expect("the retained state")
    });
    assert!(retained["execution"].is_string(), "{retained}");
    assert!(!known.is_empty());
    drop(serve);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_wrong_service_config_lists_every_problem_and_starts_nothing() {
    let dir = std::env::temp_dir().join(format!("tend-serve-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["machine.png", "hmi.png"] {
        std::fs::copy(root().join("examples/cells/demo").join(f), dir.join(f)).unwrap();
    }
    std::fs::write(
        dir.join("cell.toml"),
        "[cell]\nname = \"c\"\n[source]\npath = \"frames\"\n[templates]\nmachine = \"machine.png\"\nhmi = \"hmi.png\"\n[serve]\nmax_wait_s = 0\n[mqtt]\nurl = \"mqtts://broker:8883\"\n[webhook]\nurls = [\"ftp://x\"]\nca_file = \"shop-ca.pem\"\n[shdr]\nlisten = \"nonsense\"\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tend"))
        .arg("serve")
        .arg("--config")
        .arg(dir.join("cell.toml"))
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    // A relative ca_file is looked for beside the config.
    let ca = dir.join("shop-ca.pem").display().to_string();
    for needle in [
        "5 problems",
        "max_wait_s = 0",
        "shdr.listen = \"nonsense\"",
        "mqtts://",
        "ftp://x",
        &format!("webhook.ca_file = {ca:?}: cannot read it"),
    ] {
        assert!(err.contains(needle), "{needle:?} not in {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
