//! An MTConnect 1.4 agent view of the hub: `/probe`, `/current`, `/sample` (also under
//! `/{device}/`), and MTConnectError documents for bad requests.
//!
//! **Device model.** One device (name from `serve.mtconnect_device`, uuid derived from the cell
//! name) with Availability; a Controller with EmergencyStop, ControllerMode and a SYSTEM
//! condition; its Path with Execution, Program, Block, LineNumber and PathFeedrate; and a Rotary
//! spindle `S` under Axes with RotaryVelocity.
//!
//! **Mapping of tend's states.** UNAVAILABLE (the screen could not be read) makes every item
//! UNAVAILABLE, Availability included. UNKNOWN (read, but not sure) keeps Availability AVAILABLE
//! and the fields read, and reports Execution, EmergencyStop and the condition as UNAVAILABLE:
//! never as a good state. ALARM reports Execution STOPPED (tend's fields carry no execution of
//! their own; [`Execution::mtconnect_execution`]) and one SYSTEM Fault per alarm on the screen
//! (`nativeCode` = its code, text = its text; one Fault without code when the screen shows an
//! alarm state but no alarm line). EMERGENCY reports EmergencyStop TRIGGERED and Execution
//! STOPPED. Controller modes outside 1.4's list (e.g. FEED_HOLD) are UNAVAILABLE.
//!
//! **Units.** Screens show the path feed in mm/min; MTConnect's PATH_FEEDRATE is MILLIMETER/SECOND,
//! so the value is divided by 60 (`nativeUnits="MILLIMETER/MINUTE"` says so in `/probe`).
//! Spindle speed is REVOLUTION/MINUTE as read.
//!
//! **Sequence numbers.** Every state change in the hub's ring gives one observation of every
//! data item: hub event `n` has the sequence numbers `n*K+1 ..= n*K+K` (`K` = the number of data
//! items), and `1..=K` are the agent's start (everything UNAVAILABLE) while the ring still holds
//! event 1. `firstSequence`, `lastSequence` and `nextSequence` follow the ring; `bufferSize` is
//! its capacity in observations. The several Faults of one condition share its sequence number.
//!
//! **Timestamps.** The hub's start (wall clock) plus the state's timestamp (seconds since the
//! source started), so a recorded video replays on the time line of the service's start.

use super::{AppState, rfc3339, wall_time, xml};
use crate::hub::EVENTS_KEPT;
use axum::extract::{Path, Query, State, rejection::QueryRejection};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use machine_state::{Execution, MachineState};
use std::time::SystemTime;

const VERSION: &str = "1.4.0";
const SENDER: &str = "tend";
const DEVICES_NS: &str = "urn:mtconnect.org:MTConnectDevices:1.4";
const STREAMS_NS: &str = "urn:mtconnect.org:MTConnectStreams:1.4";
const ERROR_NS: &str = "urn:mtconnect.org:MTConnectError:1.4";
const XSI: &str = "http://www.w3.org/2001/XMLSchema-instance";
/// Observations a `/sample` returns when `count` is not given.
const DEFAULT_COUNT: u64 = 100;

/// Where a data item sits and how it is declared.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Component {
    Device,
    Controller,
    Path,
    Spindle,
}

impl Component {
    /// (element name in /probe and `component` in streams, id, name)
    fn ident(self) -> (&'static str, &'static str, &'static str) {
        match self {
            Component::Device => ("Device", "dev", ""),
            Component::Controller => ("Controller", "cont", "controller"),
            Component::Path => ("Path", "path", "path"),
            Component::Spindle => ("Rotary", "spindle", "S"),
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Category {
    Sample,
    Event,
    Condition,
}

struct Item {
    id: &'static str,
    component: Component,
    category: Category,
    /// MTConnect type (`EXECUTION`) and streams element name (`Execution`).
    kind: &'static str,
    element: &'static str,
    units: Option<&'static str>,
    native_units: Option<&'static str>,
}

const fn item(
    id: &'static str,
    component: Component,
    category: Category,
    kind: &'static str,
    element: &'static str,
) -> Item {
    Item {
        id,
        component,
        category,
        kind,
        element,
        units: None,
        native_units: None,
    }
}

/// The data items, in sequence-slot order.
const ITEMS: [Item; 10] = [
    item(
        "avail",
        Component::Device,
        Category::Event,
        "AVAILABILITY",
        "Availability",
    ),
    item(
        "estop",
        Component::Controller,
        Category::Event,
        "EMERGENCY_STOP",
        "EmergencyStop",
    ),
    item(
        "mode",
        Component::Controller,
        Category::Event,
        "CONTROLLER_MODE",
        "ControllerMode",
    ),
    item(
        "system",
        Component::Controller,
        Category::Condition,
        "SYSTEM",
        "",
    ),
    item(
        "exec",
        Component::Path,
        Category::Event,
        "EXECUTION",
        "Execution",
    ),
    item(
        "program",
        Component::Path,
        Category::Event,
        "PROGRAM",
        "Program",
    ),
    item("block", Component::Path, Category::Event, "BLOCK", "Block"),
    item(
        "line",
        Component::Path,
        Category::Event,
        "LINE_NUMBER",
        "LineNumber",
    ),
    Item {
        units: Some("MILLIMETER/SECOND"),
        native_units: Some("MILLIMETER/MINUTE"),
        ..item(
            "feed",
            Component::Path,
            Category::Sample,
            "PATH_FEEDRATE",
            "PathFeedrate",
        )
    },
    Item {
        units: Some("REVOLUTION/MINUTE"),
        ..item(
            "spindle_speed",
            Component::Spindle,
            Category::Sample,
            "ROTARY_VELOCITY",
            "RotaryVelocity",
        )
    },
];
const K: u64 = ITEMS.len() as u64;

const UNAVAILABLE: &str = "UNAVAILABLE";

/// The value of one data item: a plain value, or a condition.
#[derive(Clone, Debug, PartialEq)]
enum Value {
    Text(String),
    Unavailable,
    Normal,
    /// (nativeCode, text) per active fault.
    Faults(Vec<(Option<String>, String)>),
}

fn text(s: &str) -> Value {
    Value::Text(s.to_string())
}

fn opt<T: ToString>(v: Option<T>) -> Value {
    v.map_or_else(|| text(UNAVAILABLE), |v| Value::Text(v.to_string()))
}

fn number(v: Option<f64>) -> Value {
    opt(v.filter(|v| v.is_finite()))
}

/// 1.4's ControllerMode words; anything else is UNAVAILABLE.
fn controller_mode(m: Option<&str>) -> Value {
    let m = m.map(|m| m.trim().to_ascii_uppercase().replace([' ', '-'], "_"));
    match m.as_deref() {
        Some(w @ ("AUTOMATIC" | "MANUAL" | "MANUAL_DATA_INPUT" | "SEMI_AUTOMATIC" | "EDIT")) => {
            text(w)
        }
        Some("AUTO") => text("AUTOMATIC"),
        Some("MDI") => text("MANUAL_DATA_INPUT"),
        Some("JOG") => text("MANUAL"),
        _ => text(UNAVAILABLE),
    }
}

/// Every item's value for `s`, in [`ITEMS`] order.
fn values(s: &MachineState) -> [Value; 10] {
    let f = &s.fields;
    if s.execution == Execution::Unavailable {
        let mut v: [Value; 10] = std::array::from_fn(|_| text(UNAVAILABLE));
        v[3] = Value::Unavailable;
        return v;
    }
    let known = s.execution.is_known();
    let estop = match s.execution {
        Execution::Emergency => "TRIGGERED",
        _ if known => "ARMED",
        _ => UNAVAILABLE,
    };
    let condition = if !known {
        Value::Unavailable
    } else if !f.alarms.is_empty() {
        Value::Faults(
            f.alarms
                .iter()
                .map(|a| (a.code.clone(), a.text.clone()))
                .collect(),
        )
    } else if s.execution == Execution::Alarm {
        Value::Faults(vec![(None, "alarm state shown on the HMI".into())])
    } else {
        Value::Normal
    };
    [
        text("AVAILABLE"),
        text(estop),
        controller_mode(f.controller_mode.as_deref()),
        condition,
        text(s.execution.mtconnect_execution()),
        opt(f.program.as_deref()),
        opt(f.block.as_deref()),
        opt(f.line_number),
        number(f.feed.map(|mm_per_min| mm_per_min / 60.0)),
        number(f.spindle_speed),
    ]
}

/// A name-based UUID (RFC 9562 layout, version 8) from FNV-1a-128 of the cell name: stable for a
/// cell across restarts, different between cells.
fn device_uuid(cell: &str) -> String {
    let mut h: u128 = 0x6c62272e07bb014262b821756295c58d;
    for b in b"tend-cell:".iter().chain(cell.as_bytes()) {
        h ^= u128::from(*b);
        h = h.wrapping_mul(0x0000000001000000000000000000013B);
    }
    let mut b = h.to_be_bytes();
    b[6] = (b[6] & 0x0F) | 0x80;
    b[8] = (b[8] & 0x3F) | 0x80;
    let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

fn root_attrs(ns: &'static str, file: &str) -> Vec<(&'static str, String)> {
    vec![
        ("xmlns", ns.to_string()),
        ("xmlns:m", ns.to_string()),
        ("xmlns:xsi", XSI.to_string()),
        (
            "xsi:schemaLocation",
            format!("{ns} http://schemas.mtconnect.org/schemas/{file}"),
        ),
    ]
}

/// The Header attributes every document has.
fn header_attrs(st: &AppState) -> Vec<(&'static str, String)> {
    vec![
        ("creationTime", rfc3339(SystemTime::now())),
        ("sender", SENDER.to_string()),
        ("instanceId", st.instance_id.to_string()),
        ("version", VERSION.to_string()),
        ("bufferSize", buffer_size().to_string()),
    ]
}

fn attrs<'a>(v: &'a [(&'a str, String)]) -> Vec<(&'a str, &'a str)> {
    v.iter().map(|(k, v)| (*k, v.as_str())).collect()
}

fn xml_response(status: StatusCode, body: String) -> Response {
    (
        status,
        [(header::CONTENT_TYPE, "application/xml; charset=utf-8")],
        body,
    )
        .into_response()
}

fn buffer_size() -> u64 {
    (EVENTS_KEPT as u64 + 1) * K
}

/// The MTConnectDevices document.
pub fn probe_doc(st: &AppState) -> String {
    let snap = st.hub.snapshot();
    let mut w = xml::Writer::new();
    w.open(
        "MTConnectDevices",
        &attrs(&root_attrs(DEVICES_NS, "MTConnectDevices_1.4.xsd")),
    );
    let mut header = header_attrs(st);
    header.extend([
        ("assetBufferSize", "1".to_string()),
        ("assetCount", "0".to_string()),
    ]);
    w.empty("Header", &attrs(&header));
    w.open("Devices", &[]);
    let uuid = device_uuid(&snap.cell);
    w.open(
        "Device",
        &[("id", "dev"), ("name", &st.device), ("uuid", &uuid)],
    );
    w.text(
        "Description",
        &[("manufacturer", "tend")],
        &format!(
            "The CNC machine of cell {}, read from its HMI screen by tend's camera",
            snap.cell
        ),
    );
    let data_items = |w: &mut xml::Writer, c: Component| {
        w.open("DataItems", &[]);
        for it in ITEMS.iter().filter(|i| i.component == c) {
            let category = match it.category {
                Category::Sample => "SAMPLE",
                Category::Event => "EVENT",
                Category::Condition => "CONDITION",
            };
            let mut a = vec![("category", category), ("id", it.id), ("type", it.kind)];
            if let Some(u) = it.units {
                a.push(("units", u));
            }
            if let Some(u) = it.native_units {
                a.push(("nativeUnits", u));
            }
            w.empty("DataItem", &a);
        }
        w.close();
    };
    data_items(&mut w, Component::Device);
    w.open("Components", &[]);
    w.open("Axes", &[("id", "axes"), ("name", "base")]);
    w.open("Components", &[]);
    w.open("Rotary", &[("id", "spindle"), ("name", "S")]);
    data_items(&mut w, Component::Spindle);
    w.close(); // Rotary
    w.close(); // Components
    w.close(); // Axes
    w.open("Controller", &[("id", "cont"), ("name", "controller")]);
    data_items(&mut w, Component::Controller);
    w.open("Components", &[]);
    w.open("Path", &[("id", "path"), ("name", "path")]);
    data_items(&mut w, Component::Path);
    w.finish()
}

/// The states in the ring as (hub seq, state, time), with the agent's start as seq 0 while the
/// ring still holds event 1; also the header's firstSequence, lastSequence, nextSequence.
struct Ring {
    blocks: Vec<(u64, MachineState, SystemTime)>,
    first: u64,
    last: u64,
}

impl Ring {
    fn read(st: &AppState) -> Ring {
        let (events, _) = st.hub.events_since(0);
        let mut blocks = Vec::with_capacity(events.len() + 1);
        if events.first().is_none_or(|e| e.seq <= 1) {
            blocks.push((0, MachineState::unavailable(0.0), st.hub_started));
        }
        for ev in events {
            let t = wall_time(st.hub_started, ev.state.timestamp);
            blocks.push((ev.seq, ev.state, t));
        }
        let first_e = blocks.first().map_or(0, |b| b.0);
        let last_e = blocks.last().map_or(0, |b| b.0);
        Ring {
            blocks,
            first: first_e * K + 1,
            last: last_e * K + K,
        }
    }
}

/// One observation to write.
struct Obs<'a> {
    seq: u64,
    item: &'a Item,
    value: Value,
    time: String,
}

fn streams_doc(st: &AppState, ring: &Ring, obs: &[Obs<'_>], next: u64) -> String {
    let snap = st.hub.snapshot();
    let mut w = xml::Writer::new();
    w.open(
        "MTConnectStreams",
        &attrs(&root_attrs(STREAMS_NS, "MTConnectStreams_1.4.xsd")),
    );
    let mut header = header_attrs(st);
    header.extend([
        ("nextSequence", next.to_string()),
        ("firstSequence", ring.first.to_string()),
        ("lastSequence", ring.last.to_string()),
    ]);
    w.empty("Header", &attrs(&header));
    w.open("Streams", &[]);
    let uuid = device_uuid(&snap.cell);
    w.open("DeviceStream", &[("name", &st.device), ("uuid", &uuid)]);
    for c in [
        Component::Device,
        Component::Controller,
        Component::Path,
        Component::Spindle,
    ] {
        let mine: Vec<&Obs<'_>> = obs.iter().filter(|o| o.item.component == c).collect();
        if mine.is_empty() {
            continue;
        }
        let (element, id, name) = c.ident();
        let name = if c == Component::Device {
            st.device.as_str()
        } else {
            name
        };
        w.open(
            "ComponentStream",
            &[("component", element), ("componentId", id), ("name", name)],
        );
        for (cat, container) in [
            (Category::Sample, "Samples"),
            (Category::Event, "Events"),
            (Category::Condition, "Condition"),
        ] {
            let of_cat: Vec<_> = mine.iter().filter(|o| o.item.category == cat).collect();
            if of_cat.is_empty() {
                continue;
            }
            w.open(container, &[]);
            for o in of_cat {
                let seq = o.seq.to_string();
                let base = [
                    ("dataItemId", o.item.id),
                    ("timestamp", o.time.as_str()),
                    ("sequence", seq.as_str()),
                ];
                match &o.value {
                    Value::Text(v) => w.text(o.item.element, &base, v),
                    Value::Unavailable | Value::Normal => {
                        let mut a = base.to_vec();
                        a.push(("type", o.item.kind));
                        let el = if o.value == Value::Normal {
                            "Normal"
                        } else {
                            "Unavailable"
                        };
                        w.empty(el, &a);
                    }
                    Value::Faults(faults) => {
                        for (code, msg) in faults {
                            let mut a = base.to_vec();
                            a.push(("type", o.item.kind));
                            if let Some(code) = code {
                                a.push(("nativeCode", code));
                            }
                            w.text("Fault", &a, msg);
                        }
                    }
                }
            }
            w.close();
        }
        w.close();
    }
    w.finish()
}

fn block_obs(e: u64, state: &MachineState, time: SystemTime) -> Vec<Obs<'static>> {
    let t = rfc3339(time);
    values(state)
        .into_iter()
        .enumerate()
        .map(|(i, value)| Obs {
            seq: e * K + i as u64 + 1,
            item: &ITEMS[i],
            value,
            time: t.clone(),
        })
        .collect()
}

/// The MTConnectStreams document of the newest value of every item.
pub fn current_doc(st: &AppState) -> String {
    let ring = Ring::read(st);
    let obs = ring
        .blocks
        .last()
        .map(|(e, s, t)| block_obs(*e, s, *t))
        .unwrap_or_default();
    streams_doc(st, &ring, &obs, ring.last + 1)
}

/// An MTConnectError document.
pub fn error_doc(st: &AppState, code: &str, message: &str) -> String {
    let mut w = xml::Writer::new();
    w.open(
        "MTConnectError",
        &attrs(&root_attrs(ERROR_NS, "MTConnectError_1.4.xsd")),
    );
    let header = header_attrs(st);
    w.empty("Header", &attrs(&header));
    w.open("Errors", &[]);
    w.text("Error", &[("errorCode", code)], message);
    w.finish()
}

fn error(st: &AppState, status: StatusCode, code: &str, message: &str) -> Response {
    xml_response(status, error_doc(st, code, message))
}

/// The MTConnectStreams document of `/sample`, or the error for bad parameters.
pub fn sample_doc(
    st: &AppState,
    params: &[(String, String)],
) -> Result<String, (StatusCode, &'static str, String)> {
    let ring = Ring::read(st);
    let next = ring.last + 1;
    let bad = |code, msg: String| Err((StatusCode::BAD_REQUEST, code, msg));
    let mut from = ring.first;
    let mut count = DEFAULT_COUNT;
    for (k, v) in params {
        let n = v.trim().parse::<u64>();
        match (k.as_str(), n) {
            ("from", Ok(n)) => from = n,
            ("count", Ok(n)) => count = n,
            ("from" | "count", Err(_)) => {
                return bad(
                    "INVALID_REQUEST",
                    format!("{k}={v:?} is not a whole number; use {k}=N with N ≥ 1"),
                );
            }
            ("interval" | "heartbeat", _) => {
                return bad(
                    "UNSUPPORTED",
                    format!(
                        "{k}: streaming samples is not supported; poll /sample?from=nextSequence instead"
                    ),
                );
            }
            ("path", _) => {
                return bad(
                    "UNSUPPORTED",
                    "path: filtering is not supported; this device has few data items, so take them all and pick by dataItemId".to_string(),
                );
            }
            _ => {
                return bad(
                    "INVALID_REQUEST",
                    format!("/sample has no parameter {k:?}; use from and count"),
                );
            }
        }
    }
    if from < ring.first || from > next {
        return bad(
            "OUT_OF_RANGE",
            format!(
                "from={from} is outside the buffer: use firstSequence {} to nextSequence {next}",
                ring.first
            ),
        );
    }
    if count == 0 || count > buffer_size() {
        return bad(
            "OUT_OF_RANGE",
            format!("count={count}: use 1 to {} (bufferSize)", buffer_size()),
        );
    }
    let mut obs = Vec::new();
    'outer: for (e, s, t) in &ring.blocks {
        if (e + 1) * K < from {
            continue;
        }
        for o in block_obs(*e, s, *t) {
            if o.seq < from {
                continue;
            }
            if obs.len() as u64 == count {
                break 'outer;
            }
            obs.push(o);
        }
    }
    let next_here = obs.last().map_or(from, |o| o.seq + 1);
    Ok(streams_doc(st, &ring, &obs, next_here))
}

fn check_device(st: &AppState, device: &str) -> Result<(), Response> {
    if device == st.device {
        Ok(())
    } else {
        Err(error(
            st,
            StatusCode::NOT_FOUND,
            "NO_DEVICE",
            &format!(
                "no device {device:?}: this agent has one device, {:?}; use /{0}/probe or /probe",
                st.device
            ),
        ))
    }
}

/// `GET /probe`.
pub async fn probe(State(st): State<AppState>) -> Response {
    xml_response(StatusCode::OK, probe_doc(&st))
}

/// Why `/current` cannot answer `params` as asked, when it cannot: it serves the newest value
/// of every item, so a parameter that asks for less or for another time is refused rather than
/// answered with data the client did not ask for.
fn current_params(params: &[(String, String)]) -> Result<(), (&'static str, String)> {
    let Some((k, _)) = params.first() else {
        return Ok(());
    };
    Err(match k.as_str() {
            "at" => (
                "UNSUPPORTED",
                "at: the values at a sequence are not kept apart; read them with /sample?from=N&count=K, or ask /current for the newest".to_string(),
            ),
            "path" => (
                "UNSUPPORTED",
                "path: filtering is not supported; this device has few data items, so ask /current for all of them and pick by dataItemId".to_string(),
            ),
            "interval" | "heartbeat" => (
                "UNSUPPORTED",
                format!("{k}: streaming is not supported; poll /current or /sample?from=nextSequence instead"),
            ),
            _ => (
                "INVALID_REQUEST",
                format!("/current has no parameter {k:?}; ask /current with none"),
            ),
        })
}

/// `GET /current`.
pub async fn current(
    State(st): State<AppState>,
    q: Result<Query<Vec<(String, String)>>, QueryRejection>,
) -> Response {
    let checked = match q {
        Ok(Query(p)) => current_params(&p),
        Err(e) => Err((
            "INVALID_REQUEST",
            format!("the query string cannot be read: {e}"),
        )),
    };
    match checked {
        Ok(()) => xml_response(StatusCode::OK, current_doc(&st)),
        Err((code, msg)) => error(&st, StatusCode::BAD_REQUEST, code, &msg),
    }
}

/// `GET /sample?from=&count=`.
pub async fn sample(
    State(st): State<AppState>,
    q: Result<Query<Vec<(String, String)>>, QueryRejection>,
) -> Response {
    let params = match q {
        Ok(Query(p)) => p,
        Err(e) => {
            return error(
                &st,
                StatusCode::BAD_REQUEST,
                "INVALID_REQUEST",
                &format!("the query string cannot be read: {e}"),
            );
        }
    };
    match sample_doc(&st, &params) {
        Ok(doc) => xml_response(StatusCode::OK, doc),
        Err((status, code, msg)) => error(&st, status, code, &msg),
    }
}

/// `GET /{device}/probe`.
pub async fn device_probe(st: State<AppState>, Path(device): Path<String>) -> Response {
    match check_device(&st, &device) {
        Ok(()) => probe(st).await,
        Err(r) => r,
    }
}

/// `GET /{device}/current`.
pub async fn device_current(
    st: State<AppState>,
    Path(device): Path<String>,
    q: Result<Query<Vec<(String, String)>>, QueryRejection>,
) -> Response {
    match check_device(&st, &device) {
        Ok(()) => current(st, q).await,
        Err(r) => r,
    }
}

/// `GET /{device}/sample`.
pub async fn device_sample(
    st: State<AppState>,
    Path(device): Path<String>,
    q: Result<Query<Vec<(String, String)>>, QueryRejection>,
) -> Response {
    match check_device(&st, &device) {
        Ok(()) => sample(st, q).await,
        Err(r) => r,
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{get, hub_with_events};
    use super::super::{ServeConfig, router};
    use super::*;
    use std::path::{Path as FsPath, PathBuf};
    use std::process::Command;

    fn schemas() -> PathBuf {
        FsPath::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mtconnect")
    }

    /// Validates `doc` against `xsd` with xmllint; fails with the installation hint when it is absent.
    fn validate(doc: &str, xsd: &str, name: &str) {
        let dir = std::env::temp_dir().join(format!("tend-mtconnect-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(format!("{name}.xml"));
        std::fs::write(&file, doc).unwrap();
        let out = match Command::new("xmllint")
            .arg("--noout")
            .arg("--schema")
            .arg(schemas().join(xsd))
            .arg(&file)
            .output()
        {
            Ok(o) => o,
            Err(e) => panic!(
                "xmllint cannot be run ({e}): install it with `apt-get install libxml2-utils` \
                 (Debian/Ubuntu; CI's .ci/run does) to validate the MTConnect documents"
            ),
        };
        assert!(
            out.status.success(),
            "{name} does not validate against {xsd}:\n{}\n--- document ---\n{doc}",
            String::from_utf8_lossy(&out.stderr)
        );
    }

    async fn body(app: &axum::Router, path: &str) -> (StatusCode, String) {
        let (s, ctype, b) = get(app, path, &[]).await;
        assert!(ctype.starts_with("application/xml"), "{path}: {ctype}");
        (s, String::from_utf8(b).unwrap())
    }

    #[tokio::test]
    async fn probe_current_sample_and_errors_validate_against_the_mtconnect_1_4_schemas() {
        let hub = hub_with_events();
        let app = router(hub.clone(), &ServeConfig::default());
        let (s, probe) = body(&app, "/probe").await;
        assert_eq!(s, StatusCode::OK);
        validate(&probe, "MTConnectDevices_1.4_1.0.xsd", "probe");
        for t in [
            "AVAILABILITY",
            "EXECUTION",
            "CONTROLLER_MODE",
            "PROGRAM",
            "BLOCK",
            "LINE_NUMBER",
            "PATH_FEEDRATE",
            "ROTARY_VELOCITY",
            "EMERGENCY_STOP",
            "SYSTEM",
        ] {
            assert!(
                probe.contains(&format!("type=\"{t}\"")),
                "{t} missing from /probe"
            );
        }
        assert!(probe.contains("name=\"tend\""));
        assert!(probe.contains(&format!("uuid=\"{}\"", device_uuid("cell <A&B>"))));
        assert!(
            probe.contains("cell cell &lt;A&amp;B&gt;"),
            "the cell name is escaped"
        );

        let (_, current) = body(&app, "/current").await;
        validate(&current, "MTConnectStreams_1.4_1.0.xsd", "current");
        // Newest state UNKNOWN: execution UNAVAILABLE, never a good state.
        assert!(current.contains(">UNAVAILABLE</Execution>"), "{current}");
        assert!(current.contains(">AVAILABLE</Availability>"));
        assert!(current.contains("<Unavailable dataItemId=\"system\""));

        // Everything: the start block and the four events.
        let (_, all) = body(&app, "/sample?from=1&count=1000").await;
        validate(&all, "MTConnectStreams_1.4_1.0.xsd", "sample");
        assert!(all.contains(">ACTIVE</Execution>"));
        assert!(all.contains(">O1234</Program>"));
        assert!(all.contains(">40</LineNumber>"));
        assert!(all.contains(">20</PathFeedrate>"), "1200 mm/min is 20 mm/s");
        assert!(all.contains(">8000</RotaryVelocity>"));
        assert!(all.contains(">AUTOMATIC</ControllerMode>"));
        assert!(all.contains("G01 X10.5 Y-2 F1200 &lt;tool &amp; &quot;probe&quot;&gt;</Block>"));
        assert!(all.contains("nativeCode=\"1010\""), "{all}");
        assert!(all.contains(">SPINDLE OVERLOAD &lt;S1&gt; &amp; &quot;hot&quot;</Fault>"));
        assert!(all.contains(">DOOR OPEN</Fault>"));
        assert!(all.contains(">TRIGGERED</EmergencyStop>"));
        assert!(all.contains(">ARMED</EmergencyStop>"));
        assert!(
            all.contains(">STOPPED</Execution>"),
            "alarm and e-stop report STOPPED"
        );
        assert!(
            !all.contains(">ALARM<") && !all.contains(">EMERGENCY<") && !all.contains(">UNKNOWN<")
        );
        assert!(
            all.contains(">UNAVAILABLE</ControllerMode>"),
            "a mode not read is UNAVAILABLE"
        );
        assert!(all.contains(">MANUAL</ControllerMode>"), "JOG is MANUAL");
        assert!(all.contains(&format!("firstSequence=\"1\" lastSequence=\"{}\"", 5 * K)));
        assert!(all.contains(&format!("nextSequence=\"{}\"", 5 * K + 1)));

        let (s, err) = body(&app, "/sample?from=999999").await;
        assert_eq!(s, StatusCode::BAD_REQUEST);
        validate(&err, "MTConnectError_1.4_1.0.xsd", "error");
        assert!(err.contains("errorCode=\"OUT_OF_RANGE\""));
        assert!(err.contains("firstSequence 1 to nextSequence"));
        let (s, err) = body(&app, "/mill/current").await;
        assert_eq!(s, StatusCode::NOT_FOUND);
        validate(&err, "MTConnectError_1.4_1.0.xsd", "no-device");
        assert!(err.contains("NO_DEVICE"));
        // /current answers with the newest value of every item, or refuses: never with
        // values the client did not ask for (the newest for an `at`, all for a `path`).
        for (q, code) in [
            ("at=3", "UNSUPPORTED"),
            ("path=//DataItem%5B@type=%22EXECUTION%22%5D", "UNSUPPORTED"),
            ("interval=100", "UNSUPPORTED"),
            ("colour=red", "INVALID_REQUEST"),
        ] {
            for route in ["/current", "/tend/current"] {
                let (s, err) = body(&app, &format!("{route}?{q}")).await;
                assert_eq!(s, StatusCode::BAD_REQUEST, "{route}?{q}");
                assert!(
                    err.contains(&format!("errorCode=\"{code}\"")),
                    "{route}?{q}: {err}"
                );
            }
        }
        let (_, err) = body(&app, "/current?at=3").await;
        validate(&err, "MTConnectError_1.4_1.0.xsd", "current-at");
        assert!(err.contains("/sample?from=N"), "{err}");
        let (s, err) = body(&app, "/sample?path=//Execution").await;
        assert_eq!(s, StatusCode::BAD_REQUEST);
        assert!(err.contains("errorCode=\"UNSUPPORTED\""), "{err}");
        let (s, err) = body(&app, "/sample?from=abc").await;
        assert_eq!(s, StatusCode::BAD_REQUEST);
        assert!(
            err.contains("INVALID_REQUEST") && err.contains("from=&quot;abc&quot;"),
            "{err}"
        );

        // Before any event: every item UNAVAILABLE at sequences 1..=K.
        let empty = router(
            crate::hub::Hub::new("c", Vec::new()),
            &ServeConfig::default(),
        );
        let (_, cur) = body(&empty, "/tend/current").await;
        validate(&cur, "MTConnectStreams_1.4_1.0.xsd", "current-empty");
        assert!(cur.contains(">UNAVAILABLE</Availability>"));
        assert!(cur.contains(&format!("lastSequence=\"{K}\"")));
    }

    #[tokio::test]
    async fn sample_pages_through_the_ring_with_from_count_and_next_sequence() {
        let app = router(hub_with_events(), &ServeConfig::default());
        let (_, page) = body(&app, "/sample?from=11&count=3").await;
        assert_eq!(page.matches("sequence=\"").count(), 3, "{page}");
        for s in ["11", "12", "13"] {
            assert!(page.contains(&format!(" sequence=\"{s}\"")), "{s}: {page}");
        }
        assert!(page.contains("nextSequence=\"14\""));
        // At the end: nothing, and nextSequence stays.
        let end = 5 * K + 1;
        let (s, page) = body(&app, &format!("/sample?from={end}")).await;
        assert_eq!(s, StatusCode::OK);
        assert!(!page.contains("<ComponentStream"));
        assert!(page.contains(&format!("nextSequence=\"{end}\"")));
        let (s, page) = body(&app, "/sample?count=0").await;
        assert_eq!(s, StatusCode::BAD_REQUEST);
        assert!(page.contains("OUT_OF_RANGE"));
    }

    #[test]
    fn every_execution_maps_to_a_value_of_the_schema() {
        let xsd = std::fs::read_to_string(schemas().join("MTConnectStreams_1.4_1.0.xsd")).unwrap();
        let start = xsd
            .find("<xs:simpleType name=\"ExecutionValueType\">")
            .unwrap();
        let end = start + xsd[start..].find("</xs:simpleType>").unwrap();
        let allowed = &xsd[start..end];
        for e in Execution::ALL {
            let mut s = MachineState::unavailable(0.0);
            s.execution = e;
            let Value::Text(v) = &values(&s)[4] else {
                panic!()
            };
            assert!(
                allowed.contains(&format!("value=\"{v}\"")),
                "{e} → {v} is not an MTConnect execution"
            );
            if !e.is_known() {
                assert_eq!(v, UNAVAILABLE, "{e} must never look like a machine state");
            }
        }
    }

    #[test]
    fn device_uuid_is_stable_per_cell_and_shaped_like_a_uuid() {
        let a = device_uuid("cell-1");
        assert_eq!(a, device_uuid("cell-1"));
        assert_ne!(a, device_uuid("cell-2"));
        assert_eq!(a.len(), 36);
        assert_eq!(&a[14..15], "8", "version 8");
        assert!(matches!(&a[19..20], "8" | "9" | "a" | "b"), "RFC variant");
    }
}
