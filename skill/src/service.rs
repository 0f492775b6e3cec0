//! `tend serve`: the pipeline on the cell's camera, reporting to every configured sink (Dobot,
//! MTConnect SHDR, MQTT, webhooks) and serving the supervisor (HTTP, MTConnect, status page).

use crate::config::{CellConfig, SourceConfig};
use crate::dry_run::cell_setup;
use crate::hub::Hub;
use crate::live::{Reconnecting, open_url};
use crate::pipeline::{self, ArmSpeed, FrameObserver, FrameResult, Options};
use crate::serve::ServeConfig;
use crate::source::{self, Frame, FrameSource};
use anyhow::{Context, Result};
use robot_adapters::{
    DobotSink, FeedbackConfig, FeedbackReader, MqttConfig, MqttSink, ShdrConfig, ShdrSink,
    StatusSink, WebhookConfig, WebhookSink,
};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Options of `tend serve`.
#[derive(clap::Args)]
pub struct Args {
    /// The cell config (from `tend setup`, with [serve] and the sinks added).
    #[arg(long)]
    pub config: PathBuf,
    /// Listen here instead of the config's [serve] listen (port 0: any free port; the address
    /// is printed on stdout).
    #[arg(long)]
    pub listen: Option<SocketAddr>,
}

/// The service's own tables, checked together with every problem listed.
#[derive(Clone, Debug)]
pub(crate) struct ServiceTables {
    serve: ServeConfig,
    shdr: Option<ShdrConfig>,
    mqtt: Option<MqttConfig>,
    webhook: Option<WebhookConfig>,
}

/// The parts of a config the service's tables are read from.
pub(crate) struct TablesOf<'a> {
    /// The whole config.
    pub table: &'a toml::Table,
    /// The cell's name (MQTT's topics default to it).
    pub cell: &'a str,
    /// The config file (relative paths are relative to its folder).
    pub file: &'a std::path::Path,
    /// Its text.
    pub text: &'a str,
}

/// The service's tables, every problem added to `errors` (a `[serve]` table with problems is
/// taken as the defaults, another such table as absent). [`crate::config::CellConfig::parse`]
/// checks them with the rest of the config.
pub(crate) fn collect_service_tables(c: &TablesOf<'_>, errors: &mut Vec<String>) -> ServiceTables {
    let name = c.file.display().to_string();
    let serve = match c.table.get("serve") {
        Some(v) => match ServeConfig::deserialize(v.clone()) {
            Ok(s) => {
                errors.extend(s.problems().into_iter().map(|p| format!("[serve] {p}")));
                s
            }
            Err(e) => {
                // serde names no key for an address that does not parse: say which, and how.
                let listen = v.get("listen").and_then(|l| l.as_str());
                match listen.filter(|l| l.parse::<std::net::SocketAddr>().is_err()) {
                    Some(l) => errors.push(format!(
                        "[serve] listen = {l:?}: use IP:PORT, e.g. \"127.0.0.1:8080\" or \"0.0.0.0:8080\""
                    )),
                    None => errors.push(format!("[serve]: {}", e.message())),
                }
                ServeConfig::default()
            }
        },
        None => ServeConfig::default(),
    };
    let shdr = optional(c, "shdr", errors, || ShdrConfig::from_toml(c.text, &name));
    let mqtt = optional(c, "mqtt", errors, || {
        // The cell's name names the topics unless the table says otherwise.
        let text = edited(c, "mqtt", |m| {
            m.entry("cell")
                .or_insert_with(|| toml::Value::String(c.cell.to_string()));
        });
        MqttConfig::from_toml(&text, &name)
    });
    let webhook = optional(c, "webhook", errors, || {
        // A relative ca_file is relative to the config's folder, as the templates are.
        let text = edited(c, "webhook", |m| {
            if let Some(toml::Value::String(p)) = m.get_mut("ca_file")
                && std::path::Path::new(p.as_str()).is_relative()
            {
                let dir = c.file.parent().unwrap_or(std::path::Path::new("."));
                *p = dir.join(p.as_str()).display().to_string();
            }
        });
        WebhookConfig::from_toml(&text, &name)
    });
    ServiceTables {
        serve,
        shdr,
        mqtt,
        webhook,
    }
}

use serde::Deserialize;

/// The config's TOML text with its `key` table changed by `edit` (when it is a table).
fn edited(c: &TablesOf<'_>, key: &str, edit: impl FnOnce(&mut toml::Table)) -> String {
    let mut t = c.table.clone();
    if let Some(toml::Value::Table(m)) = t.get_mut(key) {
        edit(m);
    }
    toml::to_string(&t).unwrap_or_default()
}

/// A table that is present, parsed; its problems join the others.
fn optional<T>(
    c: &TablesOf<'_>,
    key: &str,
    errors: &mut Vec<String>,
    parse: impl FnOnce() -> Result<T, robot_adapters::ConfigErrors>,
) -> Option<T> {
    if !c.table.contains_key(key) {
        return None;
    }
    parse().map_err(|e| errors.extend(e.problems)).ok()
}

/// The arm's TCP speed from consecutive feedback packets.
struct FeedbackSpeed {
    reader: FeedbackReader,
    last: std::sync::Mutex<Option<([f64; 3], u64, f64)>>,
}

impl ArmSpeed for FeedbackSpeed {
    fn tcp_speed(&self) -> Option<f64> {
        let (p, arrived) = self.reader.state().latest?;
        // A packet older than half a second says nothing about now.
        if arrived.elapsed() > Duration::from_millis(500) {
            return None;
        }
        let pos = [
            p.tool_vector_actual[0],
            p.tool_vector_actual[1],
            p.tool_vector_actual[2],
        ];
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let speed = match *last {
            Some((q, t, _)) if p.timestamp_ms > t => {
                let d =
                    ((pos[0] - q[0]).powi(2) + (pos[1] - q[1]).powi(2) + (pos[2] - q[2]).powi(2))
                        .sqrt();
                d / ((p.timestamp_ms - t) as f64 / 1000.0)
            }
            Some((_, _, v)) => v,
            None => {
                return {
                    *last = Some((pos, p.timestamp_ms, 0.0));
                    None
                };
            }
        };
        *last = Some((pos, p.timestamp_ms, speed));
        Some(speed)
    }
}

struct Quiet;

impl FrameObserver for Quiet {
    fn frame(&mut self, _: &Frame, _: &FrameResult, _: &Hub) -> Result<()> {
        Ok(())
    }
}

/// Runs the service until Ctrl-C (or SIGTERM).
pub fn run(a: Args) -> Result<()> {
    let cfg = CellConfig::load(&a.config)?;
    // Checked with the rest of the config when it was loaded.
    let mut tables = cfg.service.clone();
    if let Some(l) = a.listen {
        tables.serve.listen = l;
    }
    let setup = cell_setup(&cfg)?;
    let reader = hmi_reader::Reader::bundled().context("loading the bundled recogniser")?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async move {
        let mut sinks: Vec<Arc<dyn StatusSink>> = Vec::new();
        let mut arm: Option<FeedbackSpeed> = None;
        if let Some(d) = cfg.dobot.clone() {
            if let Some(host) = &d.host {
                arm = Some(FeedbackSpeed {
                    reader: FeedbackReader::spawn(FeedbackConfig {
                        host: host.clone(),
                        port: d.feedback_port,
                        firmware: d.firmware,
                        timeout: d.timeout.max(Duration::from_secs(1)),
                        backoff_min: d.backoff_min,
                        backoff_max: d.backoff_max,
                    }),
                    last: std::sync::Mutex::new(None),
                });
            }
            sinks.push(Arc::new(
                DobotSink::start(d)
                    .await
                    .context("starting the [dobot] sink")?,
            ));
        }
        if let Some(s) = tables.shdr.take() {
            let sink = ShdrSink::start(s).await.context("starting the [shdr] adapter")?;
            println!("MTConnect SHDR adapter on {}", sink.local_addr());
            sinks.push(Arc::new(sink));
        }
        if let Some(m) = tables.mqtt.take() {
            sinks.push(Arc::new(
                MqttSink::start(m).await.context("starting the [mqtt] sink")?,
            ));
        }
        if let Some(w) = tables.webhook.take() {
            sinks.push(Arc::new(
                WebhookSink::start(w).await.context("starting the [webhook] sink")?,
            ));
        }
        let hub = Hub::new(cfg.name.clone(), sinks);
        let stop = Arc::new(AtomicBool::new(false));
        let mut src: Box<dyn FrameSource> = match &cfg.source {
            Some(SourceConfig::Path(p)) if cfg.pace => {
                Box::new(source::Paced::new(source::open(p, cfg.fps)?).stop_on(stop.clone()))
            }
            Some(SourceConfig::Path(p)) => source::open(p, cfg.fps)?,
            Some(SourceConfig::Url(u)) => {
                let (u2, fps, h) = (u.clone(), cfg.fps, hub.clone());
                // Reconnecting never yields the errors: each one is counted for the metric and
                // makes the state UNAVAILABLE until the camera is back and read again.
                Box::new(
                    Reconnecting::new(u.clone(), move || open_url(&u2, fps), stop.clone())
                        .on_failure(move || h.source_failed()),
                )
            }
            None => anyhow::bail!(
                "{}: [source] is missing: give path = \"...\" or url = \"...\"",
                cfg.file.display()
            ),
        };
        let describe = src.describe();
        let pipeline = {
            let hub = hub.clone();
            std::thread::Builder::new()
                .name("tend-pipeline".into())
                .spawn(move || {
                    let opts = Options {
                        read_all: false,
                        hub_frame_every: 0.5,
                        keep_readings: false,
                    };
                    let r = pipeline::run(
                        src.as_mut(),
                        &setup,
                        reader,
                        hub,
                        opts,
                        arm.as_ref().map(|a| a as &dyn ArmSpeed),
                        &mut Quiet,
                    );
                    match &r {
                        Ok(s) => match &s.source_error {
                            Some(e) => eprintln!(
                                "{e}; the source stopped after {} frames; still serving the last state",
                                s.frames
                            ),
                            None => eprintln!(
                                "{describe}: the source ended after {} frames; still serving the last state",
                                s.frames
                            ),
                        },
                        Err(e) => eprintln!("{describe}: {e:#}; still serving the last state"),
                    }
                })
                .context("starting the pipeline thread")?
        };
        let listener = crate::serve::bind(&tables.serve).await?;
        println!("listening on http://{}", listener.local_addr()?);
        let shutdown = async {
            let ctrl_c = tokio::signal::ctrl_c();
            #[cfg(unix)]
            {
                let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                    .ok();
                tokio::select! {
                    _ = ctrl_c => {},
                    _ = async { match term.as_mut() { Some(t) => { t.recv().await; } None => std::future::pending::<()>().await } } => {},
                }
            }
            #[cfg(not(unix))]
            {
                let _ = ctrl_c.await;
            }
        };
        let served = crate::serve::serve_on(listener, hub.clone(), &tables.serve, shutdown).await;
        stop.store(true, Ordering::Relaxed);
        let _ = pipeline.join();
        served
    })
}
