//! `/openapi.json`: an OpenAPI 3.1 description of every route, written by hand.

use axum::Json;
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

fn op(summary: &str, description: &str, params: Value, responses: Value) -> Value {
    json!({ "get": {
        "summary": summary,
        "description": description,
        "parameters": params,
        "responses": responses,
    }})
}

fn content(media: &str, schema: Value) -> Value {
    json!({ media: { "schema": schema } })
}

fn resp(description: &str, media: &str, schema: Value) -> Value {
    json!({ "description": description, "content": content(media, schema) })
}

fn error_resp(description: &str) -> Value {
    resp(
        description,
        "application/json",
        json!({ "$ref": "#/components/schemas/Error" }),
    )
}

fn xml(description: &str) -> Value {
    resp(description, "application/xml", json!({ "type": "string" }))
}

fn mtconnect_error() -> Value {
    xml("An MTConnectError document (OUT_OF_RANGE, INVALID_REQUEST or NO_DEVICE)")
}

fn device_param() -> Value {
    json!({ "name": "device", "in": "path", "required": true,
            "description": "The MTConnect device name (serve.mtconnect_device)",
            "schema": { "type": "string" } })
}

fn sample_params() -> Value {
    json!([
        { "name": "from", "in": "query", "required": false,
          "description": "First sequence number to return (default: firstSequence); between firstSequence and nextSequence",
          "schema": { "type": "integer", "minimum": 1 } },
        { "name": "count", "in": "query", "required": false,
          "description": "Most observations to return (default 100, at most bufferSize)",
          "schema": { "type": "integer", "minimum": 1 } }
    ])
}

/// The document.
pub fn document() -> Value {
    let probe = op(
        "MTConnect Devices document",
        "One device (name from serve.mtconnect_device, uuid derived from the cell name) with its data items. MTConnect 1.4.",
        json!([]),
        json!({ "200": xml("MTConnectDevices 1.4") }),
    );
    let current = op(
        "MTConnect current observations",
        "The newest value of every data item. UNKNOWN and UNAVAILABLE tend states are reported as UNAVAILABLE. Takes no parameters: at, path and interval are refused (UNSUPPORTED), any other INVALID_REQUEST, rather than answered with values not asked for.",
        json!([]),
        json!({ "200": xml("MTConnectStreams 1.4"), "400": mtconnect_error() }),
    );
    let sample = op(
        "MTConnect observations from the event ring",
        "Observations of the kept state changes, oldest first. Hub event n has the sequence numbers n*K+1 ..= n*K+K (K data items); 1..=K are the agent's start.",
        sample_params(),
        json!({ "200": xml("MTConnectStreams 1.4"), "400": mtconnect_error() }),
    );
    let with_device = |v: &Value, extra: Value| {
        let mut v = v.clone();
        let mut params = vec![device_param()];
        if let Some(a) = extra.as_array() {
            params.extend(a.iter().cloned());
        }
        v["get"]["parameters"] = Value::Array(params);
        v["get"]["responses"]["404"] = mtconnect_error();
        v
    };
    json!({
        "openapi": "3.1.0",
        "info": {
            "title": "tend supervisor service",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Read-only views of a machine-tending cell: the machine state tend reads from the CNC's screen, its events, health, metrics, the annotated camera frame and an MTConnect agent view.",
            "license": { "name": "MIT OR Apache-2.0", "identifier": "MIT OR Apache-2.0" }
        },
        "paths": {
            "/": op("Status page", "HTML and JavaScript for people in the cell; updates live over SSE.", json!([]),
                json!({ "200": resp("The page", "text/html", json!({ "type": "string" })) })),
            "/status": op("Current state", "The hub's snapshot: cell, state (execution, fields, confidence, evidence), phase, newest frame, lines read, counters, uptime, last_seq.", json!([]),
                json!({ "200": resp("Snapshot", "application/json", json!({ "$ref": "#/components/schemas/Snapshot" })) })),
            "/events": op("State changes",
                "With Accept: text/event-stream, a Server-Sent Events stream: each event has `id: seq` and `data: StatusEvent`; Last-Event-ID (or since) replays missed events from the ring; an event named `missed` tells that some were dropped; keep-alive comments. Otherwise a long poll.",
                json!([
                    { "name": "since", "in": "query", "required": false, "description": "Return events with a larger sequence number (default 0: every event kept). Ahead of the newest event (the service restarted): every event kept, missed = true.", "schema": { "type": "integer", "minimum": 0 } },
                    { "name": "wait", "in": "query", "required": false, "description": "Seconds to wait for an event when there is none yet (default 0; cut to serve.max_wait_s)", "schema": { "type": "number", "minimum": 0 } },
                    { "name": "Last-Event-ID", "in": "header", "required": false, "description": "SSE only: the id of the last event received", "schema": { "type": "integer", "minimum": 0 } }
                ]),
                json!({
                    "200": { "description": "Events", "content": {
                        "application/json": { "schema": { "$ref": "#/components/schemas/EventsPage" } },
                        "text/event-stream": { "schema": { "type": "string" } } } },
                    "400": error_resp("A bad since, wait or Last-Event-ID (named in `parameter`)")
                })),
            "/healthz": op("Liveness",
                "200 while the service answers. 503 only when serve.stall_after_s is set and the pipeline made no progress (no frame, no source error, no update) for that long. An unreadable screen or a sink that is down is reported in the body, never as 503: a restart does not fix them.",
                json!([]),
                json!({ "200": resp("Live", "application/json", json!({ "$ref": "#/components/schemas/Health" })),
                        "503": resp("The pipeline stalled", "application/json", json!({ "$ref": "#/components/schemas/Health" })) })),
            "/metrics": op("Prometheus metrics", "Text exposition format 0.0.4: pipeline counters, uptime, one-hot tend_execution{state}, events, per-sink writes/failures/superseded/up_to_date.", json!([]),
                json!({ "200": resp("Metrics", "text/plain", json!({ "type": "string" })) })),
            "/openapi.json": op("This document", "OpenAPI 3.1.", json!([]),
                json!({ "200": resp("OpenAPI", "application/json", json!({ "type": "object" })) })),
            "/frame.jpg": op("Newest annotated frame", "JPEG of the newest frame the pipeline handled, with the tracked boxes drawn.", json!([]),
                json!({ "200": resp("Frame", "image/jpeg", json!({ "type": "string", "contentEncoding": "binary" })),
                        "404": error_resp("No frame yet") })),
            "/probe": probe.clone(),
            "/current": current.clone(),
            "/sample": sample.clone(),
            "/{device}/probe": with_device(&probe, json!([])),
            "/{device}/current": with_device(&current, json!([])),
            "/{device}/sample": with_device(&sample, sample_params()),
        },
        "components": { "schemas": {
            "Error": { "type": "object", "required": ["error", "fix"], "properties": {
                "error": { "type": "string", "description": "What is wrong" },
                "parameter": { "type": "string", "description": "The input at fault" },
                "fix": { "type": "string", "description": "What to do" } } },
            "Execution": { "type": "string", "enum": machine_state::Execution::ALL.iter().map(|e| e.as_str()).collect::<Vec<_>>() },
            "MachineState": { "type": "object", "required": ["execution", "fields", "confidence", "timestamp", "evidence"], "properties": {
                "execution": { "$ref": "#/components/schemas/Execution" },
                "fields": { "type": "object", "description": "controller_mode, program, block, line_number, feed, feed_override, spindle_speed, spindle_override, part_count, alarms [{code, text}], positions [{axis, value}]; absent when not read" },
                "confidence": { "type": "number", "minimum": 0, "maximum": 1 },
                "timestamp": { "type": "number", "description": "Seconds since the source's start" },
                "evidence": { "type": "object", "properties": {
                    "frames": { "type": "array", "items": { "type": "integer" } },
                    "lines": { "type": "array", "items": { "type": "string" } } } } } },
            "StatusEvent": { "type": "object", "required": ["seq", "previous", "state"], "properties": {
                "seq": { "type": "integer", "minimum": 1 },
                "previous": { "$ref": "#/components/schemas/Execution" },
                "state": { "$ref": "#/components/schemas/MachineState" } } },
            "EventsPage": { "type": "object", "required": ["events", "missed", "last_seq"], "properties": {
                "events": { "type": "array", "items": { "$ref": "#/components/schemas/StatusEvent" } },
                "missed": { "type": "boolean", "description": "Events between since and the first returned are gone (dropped from the ring, or the service restarted)" },
                "last_seq": { "type": "integer", "description": "Pass as since next time" } } },
            "Snapshot": { "type": "object", "required": ["cell", "state", "phase", "lines", "counters", "uptime_s", "last_seq"], "properties": {
                "cell": { "type": "string" },
                "state": { "$ref": "#/components/schemas/MachineState" },
                "phase": { "type": "string", "enum": ["SEARCH", "TRACK"] },
                "frame": { "type": ["object", "null"] },
                "lines": { "type": "array", "items": { "type": "object" } },
                "counters": { "type": "object" },
                "controller": { "type": ["string", "null"], "description": "The controller family whose words the screen is read with: the configured one, or the one a cell set up with controller = \"auto\" settled on (null until it has)" },
                "uptime_s": { "type": "number" },
                "last_seq": { "type": "integer" } } },
            "Health": { "type": "object", "required": ["status", "uptime_s", "phase", "execution", "last_seq", "idle_s", "sinks_up_to_date", "sinks"], "properties": {
                "status": { "type": "string", "enum": ["ok", "stalled"] },
                "uptime_s": { "type": "number" },
                "phase": { "type": "string" },
                "execution": { "$ref": "#/components/schemas/Execution" },
                "last_seq": { "type": "integer" },
                "idle_s": { "type": "number", "description": "Seconds since the pipeline last made progress" },
                "stall_after_s": { "type": ["integer", "null"] },
                "sinks_up_to_date": { "type": "boolean" },
                "sinks": { "type": "array", "items": { "type": "object" } } } }
        } }
    })
}

/// `GET /openapi.json`.
pub async fn openapi() -> Response {
    Json(document()).into_response()
}

#[cfg(test)]
mod tests {
    use super::super::testing::{get, get_json, hub_with_events};
    use super::super::{ROUTES, ServeConfig, router};
    use axum::http::StatusCode;

    #[tokio::test]
    async fn every_route_of_the_router_is_described_and_nothing_else() {
        let app = router(hub_with_events(), &ServeConfig::default());
        let (s, doc) = get_json(&app, "/openapi.json").await;
        assert_eq!(s, StatusCode::OK);
        assert_eq!(doc["openapi"], "3.1.0");
        let paths = doc["paths"].as_object().unwrap();
        for r in ROUTES {
            let p = &paths
                .get(*r)
                .unwrap_or_else(|| panic!("{r} is not in /openapi.json"));
            assert!(
                p["get"]["responses"]["200"].is_object(),
                "{r} has no 200 response"
            );
        }
        assert_eq!(
            paths.len(),
            ROUTES.len(),
            "a path in /openapi.json the router does not serve"
        );
        // Every listed route is really served (the fallback answers "no route" otherwise).
        for r in ROUTES {
            let path = r.replace("{device}", "tend");
            let (_, _, body) = get(&app, &path, &[]).await;
            assert!(
                !String::from_utf8_lossy(&body).contains("no route"),
                "{r} is not routed"
            );
        }
        // Every $ref points to a schema that exists.
        let text = doc.to_string();
        for part in text.split("\"$ref\":\"#/components/schemas/").skip(1) {
            let name = part.split('"').next().unwrap();
            assert!(
                doc["components"]["schemas"][name].is_object(),
                "missing schema {name}"
            );
        }
    }
}
