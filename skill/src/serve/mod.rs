//! The supervisor service of `tend serve`: read-only HTTP views of the [`Hub`].
//!
//! | route | what |
//! |---|---|
//! | `/` | status page for people in the cell (HTML + JavaScript, live over SSE) |
//! | `/status` | the hub's [`crate::hub::Snapshot`] as JSON |
//! | `/events` | SSE (`Accept: text/event-stream`) or long poll (`?since=N&wait=S`) |
//! | `/healthz` | liveness (200; 503 only when the pipeline stalled, see [`ServeConfig::stall_after_s`]) |
//! | `/metrics` | Prometheus text exposition |
//! | `/openapi.json` | OpenAPI 3.1 description of every route |
//! | `/frame.jpg` | the newest annotated frame |
//! | `/probe`, `/current`, `/sample` (and `/{device}/...`) | an MTConnect 1.4 agent view |
//!
//! Everything is GET and read-only; the service binds 127.0.0.1 unless configured otherwise.

mod api;
mod metrics;
mod mtconnect;
mod openapi;
mod page;
mod xml;

use crate::hub::Hub;
use anyhow::Context as _;
use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tokio::sync::watch;

/// Settings of the supervisor service (the `[serve]` table of the cell's config).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServeConfig {
    /// Address and port to listen on (default `127.0.0.1:8080`; loopback unless configured).
    pub listen: SocketAddr,
    /// The MTConnect device name in `/probe`, `/current`, `/sample` (default `tend`).
    pub mtconnect_device: String,
    /// The longest a long poll of `/events` waits, seconds (default 60; larger `wait` is cut to it).
    pub max_wait_s: u64,
    /// Seconds between keep-alive comments on an SSE stream (default 15).
    pub sse_keep_alive_s: u64,
    /// `/healthz` answers 503 when the pipeline made no progress (no frame, no source error, no
    /// update of any kind) for this many seconds; 0 (the default) never does. Set it where a
    /// restart helps, e.g. a live camera that must deliver frames all the time.
    pub stall_after_s: u64,
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 8080)),
            mtconnect_device: "tend".into(),
            max_wait_s: 60,
            sse_keep_alive_s: 15,
            stall_after_s: 0,
        }
    }
}

impl ServeConfig {
    /// Every problem with the values, at once (empty when they are usable).
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        let name = &self.mtconnect_device;
        if name.is_empty() || !name.chars().all(xml::is_nmtoken_char) {
            p.push(format!(
                "serve.mtconnect_device = {name:?}: use a non-empty name of letters, digits, \
                 '.', '-', '_' or ':' (MTConnect's NMTOKEN), e.g. \"tend\" or \"mill-3\""
            ));
        }
        if !(1..=600).contains(&self.max_wait_s) {
            p.push(format!(
                "serve.max_wait_s = {}: use 1 to 600 seconds",
                self.max_wait_s
            ));
        }
        if !(1..=300).contains(&self.sse_keep_alive_s) {
            p.push(format!(
                "serve.sse_keep_alive_s = {}: use 1 to 300 seconds",
                self.sse_keep_alive_s
            ));
        }
        if self.stall_after_s > 86_400 {
            p.push(format!(
                "serve.stall_after_s = {}: use 0 (never report a stall) to 86400 seconds",
                self.stall_after_s
            ));
        }
        p
    }
}

/// What every handler shares.
#[derive(Clone)]
struct AppState {
    hub: Arc<Hub>,
    device: String,
    max_wait: Duration,
    keep_alive: Duration,
    stall_after: Option<Duration>,
    /// MTConnect `instanceId`: seconds since 1970 when the router was made (changes per start).
    instance_id: u64,
    /// Wall-clock time the hub was made (now minus its uptime when the router was made).
    hub_started: SystemTime,
    /// Becomes true when the service shuts down, so that SSE streams and long polls end.
    shutdown: watch::Receiver<bool>,
    progress: Arc<Mutex<api::Progress>>,
}

/// The router of every endpoint, without binding. `cfg` should be valid ([`ServeConfig::problems`]).
#[cfg_attr(not(test), allow(dead_code))] // tests drive the router without a socket
pub fn router(hub: Arc<Hub>, cfg: &ServeConfig) -> axum::Router {
    build(hub, cfg, watch::channel(false).1)
}

fn build(hub: Arc<Hub>, cfg: &ServeConfig, shutdown: watch::Receiver<bool>) -> axum::Router {
    let now = SystemTime::now();
    let uptime = Duration::from_secs_f64(hub.snapshot().uptime_s.max(0.0));
    let state = AppState {
        progress: Arc::new(Mutex::new(api::Progress::new(&hub))),
        hub,
        device: cfg.mtconnect_device.clone(),
        max_wait: Duration::from_secs(cfg.max_wait_s),
        keep_alive: Duration::from_secs(cfg.sse_keep_alive_s.max(1)),
        stall_after: (cfg.stall_after_s > 0).then(|| Duration::from_secs(cfg.stall_after_s)),
        instance_id: now
            .duration_since(UNIX_EPOCH)
            .map_or(1, |d| d.as_secs().max(1)),
        hub_started: now.checked_sub(uptime).unwrap_or(now),
        shutdown,
    };
    routes(axum::Router::new())
        .fallback(no_route)
        .with_state(state)
}

/// Declares every route once: the router and [`ROUTES`] (which the OpenAPI test checks) come
/// from the same list, so neither can miss one.
macro_rules! routes {
    ($($path:literal => $handler:expr),* $(,)?) => {
        /// Every path the router serves (all GET).
        const ROUTES: &[&str] = &[$($path),*];
        fn routes(r: axum::Router<AppState>) -> axum::Router<AppState> {
            r $(.route($path, axum::routing::get($handler)))*
        }
    };
}

routes! {
    "/" => page::index,
    "/status" => api::status,
    "/events" => api::events,
    "/healthz" => api::healthz,
    "/metrics" => metrics::metrics,
    "/openapi.json" => openapi::openapi,
    "/frame.jpg" => api::frame,
    "/probe" => mtconnect::probe,
    "/current" => mtconnect::current,
    "/sample" => mtconnect::sample,
    "/{device}/probe" => mtconnect::device_probe,
    "/{device}/current" => mtconnect::device_current,
    "/{device}/sample" => mtconnect::device_sample,
}

async fn no_route(uri: axum::http::Uri) -> Response {
    json_error(
        StatusCode::NOT_FOUND,
        format!("no route {}", uri.path()),
        None,
        &format!(
            "use one of {} (all GET; /openapi.json describes them)",
            ROUTES.join(", ")
        ),
    )
}

/// A JSON error `{"error", "parameter", "fix"}`: what is wrong, with which input, and what to do.
fn json_error(status: StatusCode, error: String, parameter: Option<&str>, fix: &str) -> Response {
    let mut body = serde_json::json!({ "error": error, "fix": fix });
    if let Some(p) = parameter {
        body["parameter"] = serde_json::Value::from(p);
    }
    (status, Json(body)).into_response()
}

/// Checks `cfg` and binds `cfg.listen`. A bind error names the address and says how to fix it.
/// Serve on the listener with [`serve_on`].
pub async fn bind(cfg: &ServeConfig) -> anyhow::Result<tokio::net::TcpListener> {
    let problems = cfg.problems();
    anyhow::ensure!(
        problems.is_empty(),
        "bad [serve] config:\n  {}",
        problems.join("\n  ")
    );
    tokio::net::TcpListener::bind(cfg.listen)
        .await
        .map_err(|e| bind_error(cfg.listen, &e))
}

fn bind_error(addr: SocketAddr, e: &std::io::Error) -> anyhow::Error {
    let why = match e.kind() {
        std::io::ErrorKind::AddrInUse => {
            "another process listens there (an earlier `tend serve`?); stop it or pick a free port"
        }
        std::io::ErrorKind::PermissionDenied => {
            "ports below 1024 need privileges; use a port of 1024 or above"
        }
        std::io::ErrorKind::AddrNotAvailable => {
            "that address is not one of this machine's; use 127.0.0.1 or an address of one of its interfaces"
        }
        _ => "check the address",
    };
    anyhow::anyhow!(
        "cannot listen on {addr}: {e}: {why}; set `listen = \"127.0.0.1:PORT\"` in the [serve] table of the config"
    )
}

/// Serves every endpoint on a bound listener until `shutdown` completes; SSE streams and long
/// polls end when it fires.
pub async fn serve_on(
    listener: tokio::net::TcpListener,
    hub: Arc<Hub>,
    cfg: &ServeConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let addr = listener.local_addr().context("reading the bound address")?;
    let (tx, rx) = watch::channel(false);
    let app = build(hub, cfg, rx);
    tracing::info!("supervisor service on http://{addr}/");
    axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            shutdown.await;
            // Wakes SSE streams and long polls so that their connections close.
            tx.send_replace(true);
        })
        .await
        .with_context(|| format!("serving HTTP on {addr}"))
}

/// Seconds since `started` plus `offset_s` as a wall-clock time; negative or non-finite offsets
/// count as 0.
fn wall_time(started: SystemTime, offset_s: f64) -> SystemTime {
    let off = if offset_s.is_finite() && offset_s > 0.0 {
        Duration::from_secs_f64(offset_s.min(1e9))
    } else {
        Duration::ZERO
    };
    started.checked_add(off).unwrap_or(started)
}

/// Time as RFC 3339 / xs:dateTime in UTC with milliseconds (`2026-12-13T15:25:31.123Z`).
fn rfc3339(t: SystemTime) -> String {
    let d = t.duration_since(UNIX_EPOCH).unwrap_or(Duration::ZERO);
    let secs = d.as_secs();
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        d.subsec_millis()
    )
}

#[cfg(test)]
pub(crate) mod testing {
    //! Requests against the router without a socket, and a hub with a few events.

    use super::*;
    use axum::body::Body;
    use axum::http::Request;
    use machine_state::{Alarm, Evidence, Execution, MachineFields, MachineState, StatusEvent};
    use tower::ServiceExt as _;

    /// Status, content type and body of `GET path` with the given headers.
    pub async fn get(
        app: &axum::Router,
        path: &str,
        headers: &[(&str, &str)],
    ) -> (StatusCode, String, Vec<u8>) {
        let mut req = Request::get(path);
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        let resp = app
            .clone()
            .oneshot(req.body(Body::empty()).unwrap())
            .await
            .unwrap();
        let status = resp.status();
        let ctype = resp
            .headers()
            .get("content-type")
            .map(|v| v.to_str().unwrap().to_string())
            .unwrap_or_default();
        let body = axum::body::to_bytes(resp.into_body(), 1 << 24)
            .await
            .unwrap()
            .to_vec();
        (status, ctype, body)
    }

    /// The body as JSON.
    pub async fn get_json(app: &axum::Router, path: &str) -> (StatusCode, serde_json::Value) {
        let (s, _, b) = get(app, path, &[]).await;
        (s, serde_json::from_slice(&b).unwrap())
    }

    /// An event with sequence `seq` and state `e`, with `fields`.
    pub fn event(
        seq: u64,
        previous: Execution,
        e: Execution,
        fields: MachineFields,
    ) -> StatusEvent {
        StatusEvent {
            seq,
            previous,
            state: MachineState {
                execution: e,
                fields,
                confidence: 0.9,
                timestamp: seq as f64 * 1.5,
                evidence: Evidence {
                    frames: vec![seq * 10, seq * 10 + 1],
                    lines: vec![format!("line for {e}")],
                },
            },
        }
    }

    /// A hub that saw ACTIVE (program O1234), ALARM 1010 (with a text that needs escaping),
    /// EMERGENCY, then UNKNOWN.
    pub fn hub_with_events() -> Arc<Hub> {
        let hub = Hub::new("cell <A&B>", Vec::new());
        let running = MachineFields {
            controller_mode: Some("AUTOMATIC".into()),
            program: Some("O1234".into()),
            block: Some("G01 X10.5 Y-2 F1200 <tool & \"probe\">".into()),
            line_number: Some(40),
            feed: Some(1200.0),
            spindle_speed: Some(8000.0),
            ..Default::default()
        };
        hub.publish(event(
            1,
            Execution::Unavailable,
            Execution::Active,
            running.clone(),
        ));
        let alarm = MachineFields {
            alarms: vec![
                Alarm {
                    code: Some("1010".into()),
                    text: "SPINDLE OVERLOAD <S1> & \"hot\"".into(),
                },
                Alarm {
                    code: None,
                    text: "DOOR OPEN".into(),
                },
            ],
            ..running.clone()
        };
        hub.publish(event(2, Execution::Active, Execution::Alarm, alarm));
        hub.publish(event(
            3,
            Execution::Alarm,
            Execution::Emergency,
            MachineFields {
                controller_mode: Some("JOG".into()),
                ..Default::default()
            },
        ));
        hub.publish(event(
            4,
            Execution::Emergency,
            Execution::Unknown,
            MachineFields::default(),
        ));
        hub
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_every_bad_value_is_listed_at_once() {
        let d = ServeConfig::default();
        assert!(d.problems().is_empty(), "{:?}", d.problems());
        assert_eq!(d.listen.to_string(), "127.0.0.1:8080");
        assert_eq!(d.mtconnect_device, "tend");
        let bad = ServeConfig {
            mtconnect_device: "mill 3".into(),
            max_wait_s: 0,
            sse_keep_alive_s: 1000,
            stall_after_s: 100_000,
            ..d
        };
        let p = bad.problems();
        assert_eq!(p.len(), 4, "{p:?}");
        assert!(p[0].contains("mtconnect_device") && p[0].contains("\"mill 3\""));
        assert!(p[1].contains("max_wait_s = 0") && p[1].contains("1 to 600"));
        assert!(p[2].contains("sse_keep_alive_s"));
        assert!(p[3].contains("stall_after_s"));
    }

    #[test]
    fn config_reads_from_toml_and_refuses_unknown_keys() {
        let c: ServeConfig =
            toml::from_str("listen = \"0.0.0.0:9000\"\nmtconnect_device = \"mill-3\"").unwrap();
        assert_eq!(c.listen.port(), 9000);
        assert_eq!(c.mtconnect_device, "mill-3");
        assert_eq!(c.max_wait_s, 60);
        let err = toml::from_str::<ServeConfig>("listne = \"127.0.0.1:1\"").unwrap_err();
        assert!(err.to_string().contains("listne"), "{err}");
        let err = toml::from_str::<ServeConfig>("listen = \"localhost\"").unwrap_err();
        assert!(err.to_string().contains("listen"), "{err}");
    }

    #[test]
    fn times_are_rfc3339_utc() {
        assert_eq!(rfc3339(UNIX_EPOCH), "1970-01-01T00:00:00.000Z");
        let t = UNIX_EPOCH + Duration::from_millis(1_709_251_199_123); // a leap-year day
        assert_eq!(rfc3339(t), "2024-02-29T23:59:59.123Z");
        assert_eq!(
            rfc3339(wall_time(UNIX_EPOCH, 86_400.5)),
            "1970-01-02T00:00:00.500Z"
        );
        assert_eq!(wall_time(UNIX_EPOCH, f64::NAN), UNIX_EPOCH);
        assert_eq!(wall_time(UNIX_EPOCH, -3.0), UNIX_EPOCH);
    }

    #[tokio::test]
    async fn a_bind_error_names_the_address_and_the_fix() {
        let taken = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let cfg = ServeConfig {
            listen: taken.local_addr().unwrap(),
            ..Default::default()
        };
        let err = bind(&cfg).await.unwrap_err().to_string();
        assert!(err.contains(&cfg.listen.to_string()), "{err}");
        assert!(err.contains("listen = "), "{err}");
        let bad = ServeConfig {
            max_wait_s: 0,
            ..cfg
        };
        let err = bind(&bad).await.unwrap_err().to_string();
        assert!(err.contains("max_wait_s"), "{err}");
    }

    #[tokio::test]
    async fn unknown_routes_get_a_json_404_that_points_to_the_openapi_document() {
        let app = router(Hub::new("c", Vec::new()), &ServeConfig::default());
        let (s, body) = testing::get_json(&app, "/nope/deeper/still").await;
        assert_eq!(s, StatusCode::NOT_FOUND);
        assert!(
            body["error"]
                .as_str()
                .unwrap()
                .contains("/nope/deeper/still")
        );
        assert!(body["fix"].as_str().unwrap().contains("/openapi.json"));
        assert!(body["fix"].as_str().unwrap().contains("/status, /events"));
    }

    #[tokio::test]
    async fn serve_stops_on_shutdown_even_with_an_sse_client_connected() {
        use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(async move {
            serve_on(
                listener,
                Hub::new("c", Vec::new()),
                &ServeConfig::default(),
                async {
                    let _ = stop_rx.await;
                },
            )
            .await
        });
        let mut c = tokio::net::TcpStream::connect(addr).await.unwrap();
        c.write_all(b"GET /events HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n\r\n")
            .await
            .unwrap();
        let mut buf = [0u8; 256];
        let n = c.read(&mut buf).await.unwrap();
        assert!(String::from_utf8_lossy(&buf[..n]).contains("text/event-stream"));
        stop_tx.send(()).unwrap();
        let done = tokio::time::timeout(Duration::from_secs(5), server).await;
        assert!(done.is_ok(), "the server must not wait for the SSE client");
    }
}
