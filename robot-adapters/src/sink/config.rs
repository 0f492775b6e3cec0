//! The Dobot sink's configuration: the `[dobot]` table of tend's TOML file, validated with every
//! error reported at once.
//!
//! ```toml
//! [dobot]
//! host = "192.168.5.1"        # the controller (needed by the register and output mappings)
//! firmware = "v4"             # v3 (CR) or v4 (CRA, Nova, E6)
//! # dashboard_port = 29999, feedback_port = 30004, timeout_ms = 1000,
//! # backoff_min_ms = 100, backoff_max_ms = 5000, verify_interval_ms = 1000
//! pause_on_alarm = false      # Pause()/Continue() the robot program on ALARM and EMERGENCY
//!
//! [dobot.mapping]
//! kind = "holding_registers"  # the default; or "digital_outputs", or "line"
//! address = 3095              # state code at 3095, sequence number (mod 65536) at 3096
//! ```

use crate::Firmware;
use std::time::Duration;
use toml::Value;

/// Where the state goes on the controller.
#[derive(Clone, Debug, PartialEq)]
pub enum Mapping {
    /// Two holding registers of the controller's own Modbus slave: the state code at `address`,
    /// the event's sequence number (mod 65536) at `address + 1`. The default.
    HoldingRegisters {
        /// First register (the user range is 3095..=4095).
        address: u16,
        /// Modbus master index to use; `None` creates one with `ModbusCreate` (V4's default).
        index: Option<u8>,
        /// The slave `ModbusCreate` connects to (the controller's own: 127.0.0.1:502, id 1).
        slave_ip: String,
        /// Its port.
        slave_port: u16,
        /// Its id.
        slave_id: u8,
    },
    /// The state code on four digital outputs from `first` (bit 0 on `first`), and a `valid`
    /// output that is off while the code changes.
    DigitalOutputs {
        /// The output carrying bit 0.
        first: u16,
        /// The output that is on when the code is complete.
        valid: u16,
    },
    /// A line protocol: tend listens, the robot program connects (`deploy/dobot/tend_tending.lua`),
    /// reads `STATE <seq> <WORD> <code>` lines and answers `ACK <seq>`.
    Line {
        /// Address to listen on (127.0.0.1 unless configured: set the cell network's address).
        bind: String,
        /// Port to listen on.
        port: u16,
    },
}

/// The Dobot sink's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DobotConfig {
    /// Controller host; required unless the mapping is `line` and `pause_on_alarm` is off.
    pub host: Option<String>,
    /// Firmware generation.
    pub firmware: Firmware,
    /// Dashboard port.
    pub dashboard_port: u16,
    /// Feedback port.
    pub feedback_port: u16,
    /// Longest wait for one request or acknowledgement.
    pub timeout: Duration,
    /// First wait after a failure.
    pub backoff_min: Duration,
    /// Longest wait after failures.
    pub backoff_max: Duration,
    /// How often the written state is read back (and re-sent on the line) while nothing changes.
    pub verify_interval: Duration,
    /// Pause the robot program on ALARM / EMERGENCY and continue it after (off by default).
    pub pause_on_alarm: bool,
    /// Where the state goes.
    pub mapping: Mapping,
}

impl DobotConfig {
    /// Defaults for `firmware` with the default mapping (holding registers at 3095).
    pub fn new(host: Option<String>, firmware: Firmware) -> Self {
        DobotConfig {
            host,
            firmware,
            dashboard_port: 29999,
            feedback_port: 30004,
            timeout: Duration::from_secs(1),
            backoff_min: Duration::from_millis(100),
            backoff_max: Duration::from_secs(5),
            verify_interval: Duration::from_secs(1),
            pause_on_alarm: false,
            mapping: default_registers(firmware),
        }
    }
}

fn default_registers(firmware: Firmware) -> Mapping {
    Mapping::HoldingRegisters {
        address: 3095,
        index: (firmware == Firmware::V3).then_some(0),
        slave_ip: "127.0.0.1".into(),
        slave_port: 502,
        slave_id: 1,
    }
}

/// Everything wrong with a configuration, one line each.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{} problem(s) in {source_name}:\n  - {}", problems.len(), problems.join("\n  - "))]
pub struct ConfigErrors {
    /// The file (or text) read.
    pub source_name: String,
    /// Each problem, naming the key and the fix.
    pub problems: Vec<String>,
}

struct Table<'a> {
    path: &'static str,
    table: Option<&'a toml::Table>,
    used: Vec<&'static str>,
}

impl<'a> Table<'a> {
    fn get(&mut self, key: &'static str) -> Option<&'a Value> {
        self.used.push(key);
        self.table.and_then(|t| t.get(key))
    }

    fn int(&mut self, errs: &mut Vec<String>, key: &'static str, lo: i64, hi: i64) -> Option<i64> {
        let v = self.get(key)?;
        match v.as_integer() {
            Some(i) if (lo..=hi).contains(&i) => Some(i),
            _ => {
                errs.push(format!(
                    "{}.{key} = {v}: use an integer from {lo} to {hi}",
                    self.path
                ));
                None
            }
        }
    }

    fn string(&mut self, errs: &mut Vec<String>, key: &'static str) -> Option<String> {
        let v = self.get(key)?;
        match v.as_str() {
            Some(s) if !s.trim().is_empty() => Some(s.trim().to_string()),
            _ => {
                errs.push(format!("{}.{key} = {v}: use a non-empty string", self.path));
                None
            }
        }
    }

    fn boolean(&mut self, errs: &mut Vec<String>, key: &'static str) -> Option<bool> {
        let v = self.get(key)?;
        v.as_bool().or_else(|| {
            errs.push(format!("{}.{key} = {v}: use true or false", self.path));
            None
        })
    }

    fn ms(&mut self, errs: &mut Vec<String>, key: &'static str, lo: i64) -> Option<Duration> {
        self.int(errs, key, lo, 600_000)
            .map(|v| Duration::from_millis(v as u64))
    }

    fn unknown_keys(&self, errs: &mut Vec<String>) {
        if let Some(t) = self.table {
            for k in t.keys() {
                if !self.used.contains(&k.as_str()) {
                    errs.push(format!(
                        "{}.{k}: unknown key (known: {})",
                        self.path,
                        self.used.join(", ")
                    ));
                }
            }
        }
    }
}

impl DobotConfig {
    /// Reads the `[dobot]` table of a TOML text. `source_name` names the file in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<DobotConfig, ConfigErrors> {
        Self::from_toml_with_host(text, source_name, None)
    }

    /// Like [`DobotConfig::from_toml`], with `host` standing in for a missing `dobot.host` (the
    /// CLI's `--addr`).
    pub fn from_toml_with_host(
        text: &str,
        source_name: &str,
        host: Option<&str>,
    ) -> Result<DobotConfig, ConfigErrors> {
        let fail = |problems| ConfigErrors {
            source_name: source_name.to_string(),
            problems,
        };
        let root: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| fail(vec![format!("not valid TOML: {}", e.message())]))?;
        let mut errs = Vec::new();
        let dobot = match root.get("dobot") {
            Some(Value::Table(t)) => Some(t),
            Some(_) => {
                errs.push("dobot: must be a table ([dobot])".into());
                None
            }
            None => {
                errs.push(
                    "[dobot] is missing: add it with at least `firmware = \"v4\"` (or \"v3\")"
                        .into(),
                );
                None
            }
        };
        let mut t = Table {
            path: "dobot",
            table: dobot,
            used: Vec::new(),
        };
        let firmware = match t.string(&mut errs, "firmware") {
            Some(f) => match f.parse::<Firmware>() {
                Ok(f) => Some(f),
                Err(e) => {
                    errs.push(format!("dobot.firmware: {e}"));
                    None
                }
            },
            None if dobot.is_some() => {
                errs.push(
                    "dobot.firmware is missing: set \"v3\" (CR series) or \"v4\" (CRA, Nova, E6)"
                        .into(),
                );
                None
            }
            None => None,
        };
        let fw = firmware.unwrap_or(Firmware::V4);
        let host_given = t.string(&mut errs, "host");
        let mut cfg = DobotConfig::new(host_given.or(host.map(str::to_string)), fw);
        let port = |t: &mut Table, errs: &mut Vec<String>, key| {
            t.int(errs, key, 1, 65535).map(|p| p as u16)
        };
        if let Some(p) = port(&mut t, &mut errs, "dashboard_port") {
            cfg.dashboard_port = p;
        }
        if let Some(p) = port(&mut t, &mut errs, "feedback_port") {
            cfg.feedback_port = p;
        }
        if let Some(d) = t.ms(&mut errs, "timeout_ms", 10) {
            cfg.timeout = d;
        }
        if let Some(d) = t.ms(&mut errs, "backoff_min_ms", 1) {
            cfg.backoff_min = d;
        }
        if let Some(d) = t.ms(&mut errs, "backoff_max_ms", 1) {
            cfg.backoff_max = d;
        }
        if let Some(d) = t.ms(&mut errs, "verify_interval_ms", 10) {
            cfg.verify_interval = d;
        }
        if let Some(b) = t.boolean(&mut errs, "pause_on_alarm") {
            cfg.pause_on_alarm = b;
        }
        if cfg.backoff_max < cfg.backoff_min {
            errs.push("dobot.backoff_max_ms is below dobot.backoff_min_ms: raise it".into());
        }
        let mapping = match t.get("mapping") {
            None => None,
            Some(Value::Table(m)) => Some(m),
            Some(_) => {
                errs.push("dobot.mapping: must be a table ([dobot.mapping])".into());
                None
            }
        };
        t.unknown_keys(&mut errs);
        if let Some(mapping) = mapping.and_then(|m| read_mapping(m, fw, &mut errs)) {
            cfg.mapping = mapping;
        }
        let needs_host = !matches!(cfg.mapping, Mapping::Line { .. }) || cfg.pause_on_alarm;
        if dobot.is_some() && needs_host && cfg.host.is_none() {
            errs.push(
                "dobot.host is missing: the register and output mappings and pause_on_alarm write \
                 to the controller; set its address (e.g. \"192.168.5.1\")"
                    .into(),
            );
        }
        if errs.is_empty() {
            Ok(cfg)
        } else {
            Err(fail(errs))
        }
    }
}

fn read_mapping(m: &toml::Table, fw: Firmware, errs: &mut Vec<String>) -> Option<Mapping> {
    let mut t = Table {
        path: "dobot.mapping",
        table: Some(m),
        used: Vec::new(),
    };
    let kind = t
        .string(errs, "kind")
        .unwrap_or_else(|| "holding_registers".into());
    let mapping = match kind.as_str() {
        "holding_registers" => {
            let mut mapping = default_registers(fw);
            if let Mapping::HoldingRegisters {
                address,
                index,
                slave_ip,
                slave_port,
                slave_id,
            } = &mut mapping
            {
                if let Some(a) = t.int(errs, "address", 0, 65534) {
                    *address = a as u16;
                }
                if let Some(i) = t.int(errs, "index", 0, 4) {
                    *index = Some(i as u8);
                }
                if let Some(ip) = t.string(errs, "slave_ip") {
                    *slave_ip = ip;
                }
                if let Some(p) = t.int(errs, "slave_port", 1, 65535) {
                    *slave_port = p as u16;
                }
                if let Some(s) = t.int(errs, "slave_id", 0, 247) {
                    *slave_id = s as u8;
                }
            }
            Some(mapping)
        }
        "digital_outputs" => {
            let first = t.int(errs, "first", 1, 60).map(|v| v as u16);
            let valid = t.int(errs, "valid", 1, 64).map(|v| v as u16);
            match (first, valid) {
                (Some(first), Some(valid)) if (first..first + 4).contains(&valid) => {
                    errs.push(format!(
                        "dobot.mapping.valid = {valid} overlaps the code outputs {first}..={}: pick another output",
                        first + 3
                    ));
                    None
                }
                (Some(first), Some(valid)) => Some(Mapping::DigitalOutputs { first, valid }),
                _ => {
                    errs.push(
                        "dobot.mapping: digital_outputs needs `first` (the output of bit 0; four outputs are used) \
                         and `valid` (an output that is on when the code is complete)"
                            .into(),
                    );
                    None
                }
            }
        }
        "line" => {
            let bind = t.string(errs, "bind").unwrap_or_else(|| "127.0.0.1".into());
            let port = t.int(errs, "port", 1, 65535).map(|p| p as u16);
            match port {
                Some(port) => Some(Mapping::Line { bind, port }),
                None => {
                    errs.push("dobot.mapping: line needs `port` (the port the robot program connects to, e.g. 6601)".into());
                    None
                }
            }
        }
        other => {
            errs.push(format!(
                "dobot.mapping.kind = \"{other}\": use \"holding_registers\" (default), \"digital_outputs\" or \"line\""
            ));
            None
        }
    };
    t.unknown_keys(errs);
    mapping
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_mapping_is_holding_registers_at_3095() {
        let c = DobotConfig::from_toml(
            "[dobot]\nhost = \"10.0.0.2\"\nfirmware = \"v4\"\n",
            "cell.toml",
        )
        .unwrap();
        assert_eq!(c.firmware, Firmware::V4);
        assert!(!c.pause_on_alarm);
        assert!(matches!(
            c.mapping,
            Mapping::HoldingRegisters {
                address: 3095,
                index: None,
                ..
            }
        ));
        let c = DobotConfig::from_toml("[dobot]\nhost = \"h\"\nfirmware = \"v3\"\n", "x").unwrap();
        assert!(matches!(
            c.mapping,
            Mapping::HoldingRegisters { index: Some(0), .. }
        ));
    }

    #[test]
    fn reads_each_mapping() {
        let c = DobotConfig::from_toml(
            "[dobot]\nfirmware=\"v3\"\nhost=\"h\"\ntimeout_ms=250\n[dobot.mapping]\nkind=\"digital_outputs\"\nfirst=9\nvalid=13\n",
            "x",
        )
        .unwrap();
        assert_eq!(
            c.mapping,
            Mapping::DigitalOutputs {
                first: 9,
                valid: 13
            }
        );
        assert_eq!(c.timeout, Duration::from_millis(250));
        let c = DobotConfig::from_toml(
            "[dobot]\nfirmware=\"v4\"\n[dobot.mapping]\nkind=\"line\"\nport=6601\n",
            "x",
        )
        .unwrap();
        assert_eq!(
            c.mapping,
            Mapping::Line {
                bind: "127.0.0.1".into(),
                port: 6601
            }
        );
    }

    #[test]
    fn every_problem_is_reported_at_once_with_its_fix() {
        let e = DobotConfig::from_toml(
            "[dobot]\nfirmware=\"v5\"\ntimeout_ms=-3\npause_on_alarm=\"yes\"\ncolour=1\n\
             [dobot.mapping]\nkind=\"digital_outputs\"\nfirst=9\nvalid=10\n",
            "cell.toml",
        )
        .unwrap_err();
        let text = e.to_string();
        for needle in [
            "cell.toml",
            "`v5` is not a Dobot firmware",
            "dobot.timeout_ms = -3",
            "dobot.pause_on_alarm",
            "dobot.colour: unknown key",
            "overlaps the code outputs 9..=12",
            "dobot.host is missing",
        ] {
            assert!(text.contains(needle), "missing `{needle}` in:\n{text}");
        }
        assert_eq!(e.problems.len(), 6, "{text}");
        let e = DobotConfig::from_toml("[dobot\n", "bad.toml").unwrap_err();
        assert!(e.to_string().contains("not valid TOML"));
        let e = DobotConfig::from_toml("", "empty.toml").unwrap_err();
        assert!(e.to_string().contains("[dobot] is missing"));
    }
}

#[cfg(test)]
mod example {
    use super::*;

    #[test]
    fn the_shipped_example_config_is_valid() {
        let text = include_str!("../../../deploy/dobot/tend.example.toml");
        let c = DobotConfig::from_toml(text, "deploy/dobot/tend.example.toml").unwrap();
        assert_eq!(c.host.as_deref(), Some("192.168.5.1"));
        assert_eq!(c.mapping, DobotConfig::new(None, Firmware::V4).mapping);
        assert!(!c.pause_on_alarm);
        let c =
            DobotConfig::from_toml_with_host("[dobot]\nfirmware = \"v3\"\n", "x", Some("10.1.1.1"))
                .unwrap();
        assert_eq!(c.host.as_deref(), Some("10.1.1.1"));
    }
}

// ---------------------------------------------------------------------------------------------
// The network sinks: `[shdr]`, `[mqtt]` and `[webhook]`. These are plain serde structs (defaults,
// `deny_unknown_fields`); serde reports a mistyped or unknown key, then `problems()` lists every
// out-of-range or inconsistent value at once, each with its fix.
// ---------------------------------------------------------------------------------------------

/// Reads table `table` of a TOML text into `T`, then checks it with `problems`.
fn load_table<T: serde::de::DeserializeOwned>(
    text: &str,
    source_name: &str,
    table: &str,
    problems: impl Fn(&T) -> Vec<String>,
) -> Result<T, ConfigErrors> {
    let fail = |problems| ConfigErrors {
        source_name: source_name.to_string(),
        problems,
    };
    let root: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| fail(vec![format!("not valid TOML: {}", e.message())]))?;
    let value = match root.get(table) {
        Some(v @ Value::Table(_)) => v.clone(),
        Some(_) => return Err(fail(vec![format!("{table}: must be a table ([{table}])")])),
        None => return Err(fail(vec![format!("[{table}] is missing: add the table")])),
    };
    let config: T = value
        .try_into()
        .map_err(|e: toml::de::Error| fail(vec![format!("[{table}]: {}", e.message())]))?;
    let found = problems(&config);
    if found.is_empty() {
        Ok(config)
    } else {
        Err(fail(found))
    }
}

fn check_range(errs: &mut Vec<String>, key: &str, v: u64, lo: u64, hi: u64) {
    if !(lo..=hi).contains(&v) {
        errs.push(format!("{key} = {v}: use a value from {lo} to {hi}"));
    }
}

fn check_backoff(errs: &mut Vec<String>, table: &str, min: u64, max: u64) {
    check_range(errs, &format!("{table}.backoff_min_ms"), min, 1, 600_000);
    check_range(errs, &format!("{table}.backoff_max_ms"), max, 1, 600_000);
    if max < min {
        errs.push(format!(
            "{table}.backoff_max_ms = {max} is below {table}.backoff_min_ms = {min}: raise it"
        ));
    }
}

/// The MTConnect SHDR adapter's settings, the `[shdr]` table.
///
/// ```toml
/// [shdr]
/// listen = "127.0.0.1:7878"   # where agents connect (cppagent's adapter default port)
/// # heartbeat_ms = 10000, timeout_ms = 2000, max_agents = 8
/// ```
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShdrConfig {
    /// `IP:PORT` to listen on. Default `127.0.0.1:7878`; set the cell network's address (or
    /// `0.0.0.0:7878`) for an agent on another machine.
    pub listen: String,
    /// The heartbeat announced in `* PONG <ms>`; an agent that pinged once and then sends nothing
    /// for twice this long is dropped. Default 10000.
    pub heartbeat_ms: u64,
    /// Longest wait for one write to an agent; a slower agent is dropped. Default 2000.
    pub timeout_ms: u64,
    /// Most agents connected at once; more are refused. Default 8.
    pub max_agents: usize,
}

impl Default for ShdrConfig {
    fn default() -> Self {
        ShdrConfig {
            listen: "127.0.0.1:7878".into(),
            heartbeat_ms: 10_000,
            timeout_ms: 2_000,
            max_agents: 8,
        }
    }
}

impl ShdrConfig {
    /// Reads the `[shdr]` table of a TOML text. `source_name` names the file in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<ShdrConfig, ConfigErrors> {
        load_table(text, source_name, "shdr", ShdrConfig::problems)
    }

    /// Every bad value, each naming the key and the fix; empty when the config is usable.
    pub fn problems(&self) -> Vec<String> {
        let mut errs = Vec::new();
        if self.listen.parse::<std::net::SocketAddr>().is_err() {
            errs.push(format!(
                "shdr.listen = {:?}: use IP:PORT, e.g. \"127.0.0.1:7878\" or \"0.0.0.0:7878\"",
                self.listen
            ));
        }
        check_range(
            &mut errs,
            "shdr.heartbeat_ms",
            self.heartbeat_ms,
            100,
            600_000,
        );
        check_range(&mut errs, "shdr.timeout_ms", self.timeout_ms, 10, 60_000);
        check_range(&mut errs, "shdr.max_agents", self.max_agents as u64, 1, 64);
        errs
    }

    /// [`ShdrConfig::heartbeat_ms`] as a duration.
    pub fn heartbeat(&self) -> Duration {
        Duration::from_millis(self.heartbeat_ms)
    }

    /// [`ShdrConfig::timeout_ms`] as a duration.
    pub fn timeout(&self) -> Duration {
        Duration::from_millis(self.timeout_ms)
    }
}

/// The MQTT sink's settings, the `[mqtt]` table.
///
/// ```toml
/// [mqtt]
/// url = "mqtt://broker.cell:1883"   # or host = "..." and port = 1883
/// cell = "lathe-3"                  # topics under tend/lathe-3/, client id tend-lathe-3
/// # client_id, topic_prefix, qos = 1, username, password, keep_alive_s = 30,
/// # backoff_min_ms = 200, backoff_max_ms = 10000, events_queue = 256
/// ```
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MqttConfig {
    /// The broker as `mqtt://host[:port]` (also `tcp://`); instead of `host` and `port`.
    pub url: Option<String>,
    /// The broker's host, when `url` is not set. Default `127.0.0.1`.
    pub host: Option<String>,
    /// The broker's port, when `url` is not set. Default 1883.
    pub port: Option<u16>,
    /// The cell's name, used in the default client id and topic prefix. Default `cell`.
    pub cell: String,
    /// MQTT client id. Default `tend-<cell>`.
    pub client_id: Option<String>,
    /// Topic prefix. Default `tend/<cell>`.
    pub topic_prefix: Option<String>,
    /// QoS of the state and availability topics (0, 1 or 2); events use at least 1. Default 1.
    pub qos: u8,
    /// User name, if the broker wants one.
    pub username: Option<String>,
    /// Password (needs `username`).
    pub password: Option<String>,
    /// MQTT keep-alive in seconds; the broker declares the sink dead (and publishes its Last
    /// Will) after 1.5 times this without traffic. Default 30.
    pub keep_alive_s: u64,
    /// First wait after a failed connection. Default 200.
    pub backoff_min_ms: u64,
    /// Longest wait between connection attempts. Default 10000.
    pub backoff_max_ms: u64,
    /// Events waiting to be published; past it the oldest waiting event is dropped and counted
    /// in `superseded`. Default 256.
    pub events_queue: usize,
}

impl Default for MqttConfig {
    fn default() -> Self {
        MqttConfig {
            url: None,
            host: None,
            port: None,
            cell: "cell".into(),
            client_id: None,
            topic_prefix: None,
            qos: 1,
            username: None,
            password: None,
            keep_alive_s: 30,
            backoff_min_ms: 200,
            backoff_max_ms: 10_000,
            events_queue: 256,
        }
    }
}

impl MqttConfig {
    /// Reads the `[mqtt]` table of a TOML text. `source_name` names the file in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<MqttConfig, ConfigErrors> {
        load_table(text, source_name, "mqtt", MqttConfig::problems)
    }

    /// The broker's host and port, from `url` or `host`/`port`.
    pub fn broker(&self) -> Result<(String, u16), String> {
        let Some(url) = &self.url else {
            let host = self.host.clone().unwrap_or_else(|| "127.0.0.1".into());
            return Ok((host, self.port.unwrap_or(1883)));
        };
        let (scheme, rest) = url.split_once("://").ok_or_else(|| {
            format!("mqtt.url = {url:?}: use mqtt://HOST[:PORT], e.g. \"mqtt://127.0.0.1:1883\"")
        })?;
        match scheme {
            "mqtt" | "tcp" => {}
            "mqtts" | "ssl" | "tls" => {
                return Err(format!(
                    "mqtt.url = {url:?}: TLS to the broker is not built into tend; use mqtt:// on \
                     the cell network or a TLS-terminating proxy"
                ));
            }
            other => {
                return Err(format!(
                    "mqtt.url = {url:?}: unknown scheme `{other}`; use mqtt://HOST[:PORT]"
                ));
            }
        }
        let authority = rest.trim_end_matches('/');
        if authority.contains('/') || authority.contains('@') || authority.contains('?') {
            return Err(format!(
                "mqtt.url = {url:?}: only mqtt://HOST[:PORT] is understood (no path, query or \
                 credentials: set mqtt.username and mqtt.password)"
            ));
        }
        let bad_port =
            |p: &str| format!("mqtt.url = {url:?}: the port `{p}` is not a number from 1 to 65535");
        let parse_port = |p: &str| {
            p.parse::<u16>()
                .ok()
                .filter(|p| *p > 0)
                .ok_or_else(|| bad_port(p))
        };
        let (host, port) = if let Some(v6) = authority.strip_prefix('[') {
            let (host, rest) = v6.split_once(']').ok_or_else(|| {
                format!("mqtt.url = {url:?}: `[` without `]` around the IPv6 host")
            })?;
            match rest.strip_prefix(':') {
                Some(p) => (host, parse_port(p)?),
                None if rest.is_empty() => (host, 1883),
                None => return Err(bad_port(rest)),
            }
        } else {
            match authority.rsplit_once(':') {
                Some((h, _)) if h.contains(':') => {
                    return Err(format!(
                        "mqtt.url = {url:?}: write an IPv6 host in brackets, e.g. mqtt://[::1]:1883"
                    ));
                }
                Some((h, p)) => (h, parse_port(p)?),
                None => (authority, 1883),
            }
        };
        if host.is_empty() {
            return Err(format!("mqtt.url = {url:?}: the host is missing"));
        }
        Ok((host.to_string(), port))
    }

    /// The client id: `client_id`, or `tend-<cell>`.
    pub fn client_id(&self) -> String {
        self.client_id
            .clone()
            .unwrap_or_else(|| format!("tend-{}", self.cell))
    }

    /// The topic prefix: `topic_prefix`, or `tend/<cell>`.
    pub fn topic_prefix(&self) -> String {
        self.topic_prefix
            .clone()
            .unwrap_or_else(|| format!("tend/{}", self.cell))
    }

    /// Every bad value, each naming the key and the fix; empty when the config is usable.
    pub fn problems(&self) -> Vec<String> {
        let mut errs = Vec::new();
        if self.url.is_some() && (self.host.is_some() || self.port.is_some()) {
            errs.push("mqtt.url and mqtt.host/mqtt.port are both set: keep one of them".into());
        }
        if let Err(e) = self.broker() {
            errs.push(e);
        }
        if self.host.as_deref().is_some_and(|h| h.trim().is_empty()) {
            errs.push("mqtt.host is empty: set the broker's address".into());
        }
        if self.port == Some(0) {
            errs.push("mqtt.port = 0: use the broker's port (1883 by default)".into());
        }
        let bad_name = |s: &str| s.is_empty() || s.chars().any(|c| c.is_whitespace() || c == '/');
        if bad_name(&self.cell) || self.cell.contains(['+', '#']) {
            errs.push(format!(
                "mqtt.cell = {:?}: use a non-empty name without spaces, `/`, `+` or `#`",
                self.cell
            ));
        }
        let id = self.client_id();
        if id.is_empty() || id.starts_with(' ') || id.len() > 65535 {
            errs.push(format!(
                "mqtt.client_id = {id:?}: use a non-empty id not starting with a space"
            ));
        }
        let prefix = self.topic_prefix();
        if prefix.is_empty()
            || prefix.contains(['+', '#', '\0'])
            || prefix.ends_with('/')
            || prefix.starts_with('$')
        {
            errs.push(format!(
                "mqtt.topic_prefix = {prefix:?}: use a topic like \"tend/cell-1\" (no `+`, `#`, \
                 leading `$` or trailing `/`)"
            ));
        }
        if self.qos > 2 {
            errs.push(format!("mqtt.qos = {}: use 0, 1 or 2", self.qos));
        }
        if self.password.is_some() && self.username.is_none() {
            errs.push("mqtt.password is set without mqtt.username: set the user name too".into());
        }
        check_range(&mut errs, "mqtt.keep_alive_s", self.keep_alive_s, 1, 65_535);
        check_backoff(&mut errs, "mqtt", self.backoff_min_ms, self.backoff_max_ms);
        check_range(
            &mut errs,
            "mqtt.events_queue",
            self.events_queue as u64,
            1,
            65_536,
        );
        errs
    }
}

/// The webhook sink's settings, the `[webhook]` table.
///
/// ```toml
/// [webhook]
/// urls = ["http://mes.cell:8080/tend", "https://hooks.example.com/tend"]
/// secret = "shared with the receivers"   # optional: X-Tend-Signature: sha256=<hex HMAC>
/// # ca_file = "shop-ca.pem"            # optional: a CA to trust besides the system's store
/// # timeout_ms = 5000, max_attempts = 8, backoff_min_ms = 500, backoff_max_ms = 60000,
/// # retry_after_max_ms = 300000, queue = 256
/// ```
#[derive(Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WebhookConfig {
    /// Where each event is POSTed (`http://` or `https://`), each with its own ordered queue.
    pub urls: Vec<String>,
    /// Shared secret for the `X-Tend-Signature` HMAC-SHA256 header; no header when unset.
    pub secret: Option<String>,
    /// A PEM file of CA certificates trusted for `https://` receivers in addition to the
    /// system's store: a shop's own CA, or a receiver's self-signed certificate.
    pub ca_file: Option<std::path::PathBuf>,
    /// Longest wait for one request (connect, send, response). Default 5000.
    pub timeout_ms: u64,
    /// Attempts per event before it is given up (logged in `last_error`). Default 8.
    pub max_attempts: u32,
    /// First wait before a retry. Default 500.
    pub backoff_min_ms: u64,
    /// Longest wait between retries (without `Retry-After`). Default 60000.
    pub backoff_max_ms: u64,
    /// Longest `Retry-After` honoured; a longer one is cut to this. Default 300000.
    pub retry_after_max_ms: u64,
    /// Events waiting per URL; past it the oldest waiting event is dropped and counted in
    /// `superseded` (receivers see the gap in `X-Tend-Seq`). Default 256.
    pub queue: usize,
}

impl std::fmt::Debug for WebhookConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebhookConfig")
            .field("urls", &self.urls)
            .field("secret", &self.secret.as_ref().map(|_| "<set>"))
            .field("ca_file", &self.ca_file)
            .field("timeout_ms", &self.timeout_ms)
            .field("max_attempts", &self.max_attempts)
            .field("backoff_min_ms", &self.backoff_min_ms)
            .field("backoff_max_ms", &self.backoff_max_ms)
            .field("retry_after_max_ms", &self.retry_after_max_ms)
            .field("queue", &self.queue)
            .finish()
    }
}

impl Default for WebhookConfig {
    fn default() -> Self {
        WebhookConfig {
            urls: Vec::new(),
            secret: None,
            ca_file: None,
            timeout_ms: 5_000,
            max_attempts: 8,
            backoff_min_ms: 500,
            backoff_max_ms: 60_000,
            retry_after_max_ms: 300_000,
            queue: 256,
        }
    }
}

impl WebhookConfig {
    /// The certificates of `ca_file` (none without it), or the problem with the file.
    pub fn ca_certificates(&self) -> Result<Vec<reqwest::Certificate>, String> {
        let Some(path) = &self.ca_file else {
            return Ok(Vec::new());
        };
        let fix = "give the PEM file of the CA that signed the receivers' certificates";
        let shown = path.display();
        let pem = std::fs::read(path)
            .map_err(|e| format!("webhook.ca_file = {shown:?}: cannot read it ({e}); {fix}"))?;
        match reqwest::Certificate::from_pem_bundle(&pem) {
            Ok(certs) if !certs.is_empty() => Ok(certs),
            Ok(_) => Err(format!(
                "webhook.ca_file = {shown:?}: holds no certificate (no -----BEGIN CERTIFICATE----- \
                 block); {fix}"
            )),
            Err(e) => Err(format!(
                "webhook.ca_file = {shown:?}: not a PEM certificate file ({e}); {fix}"
            )),
        }
    }

    /// Reads the `[webhook]` table of a TOML text. `source_name` names the file in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<WebhookConfig, ConfigErrors> {
        load_table(text, source_name, "webhook", WebhookConfig::problems)
    }

    /// Every bad value, each naming the key and the fix; empty when the config is usable.
    pub fn problems(&self) -> Vec<String> {
        let mut errs = Vec::new();
        if self.urls.is_empty() {
            errs.push(
                "webhook.urls is empty: list at least one receiver, e.g. [\"http://127.0.0.1:8080/tend\"]"
                    .into(),
            );
        }
        for (i, url) in self.urls.iter().enumerate() {
            match reqwest::Url::parse(url) {
                Ok(u) if !matches!(u.scheme(), "http" | "https") => errs.push(format!(
                    "webhook.urls[{i}] = {url:?}: use an http:// or https:// URL"
                )),
                Ok(u) if u.host_str().is_none_or(str::is_empty) => {
                    errs.push(format!("webhook.urls[{i}] = {url:?}: the host is missing"))
                }
                Ok(_) => {}
                Err(e) => errs.push(format!(
                    "webhook.urls[{i}] = {url:?}: not a URL ({e}); use e.g. \"http://host:8080/path\""
                )),
            }
            if self.urls[..i].contains(url) {
                errs.push(format!(
                    "webhook.urls[{i}] = {url:?}: listed twice; remove one"
                ));
            }
        }
        if self.secret.as_deref().is_some_and(str::is_empty) {
            errs.push("webhook.secret is empty: set a secret or remove the key".into());
        }
        if let Err(e) = self.ca_certificates() {
            errs.push(e);
        }
        check_range(
            &mut errs,
            "webhook.timeout_ms",
            self.timeout_ms,
            10,
            600_000,
        );
        check_range(
            &mut errs,
            "webhook.max_attempts",
            self.max_attempts as u64,
            1,
            1000,
        );
        check_backoff(
            &mut errs,
            "webhook",
            self.backoff_min_ms,
            self.backoff_max_ms,
        );
        check_range(
            &mut errs,
            "webhook.retry_after_max_ms",
            self.retry_after_max_ms,
            0,
            3_600_000,
        );
        check_range(&mut errs, "webhook.queue", self.queue as u64, 1, 65_536);
        errs
    }
}

#[cfg(test)]
mod network_sink_tests {
    use super::*;

    #[test]
    fn defaults_are_usable() {
        assert!(ShdrConfig::default().problems().is_empty());
        assert!(MqttConfig::default().problems().is_empty());
        let w = WebhookConfig {
            urls: vec!["http://127.0.0.1:9/x".into()],
            ..Default::default()
        };
        assert!(w.problems().is_empty(), "{:?}", w.problems());
        let m = MqttConfig::default();
        assert_eq!(m.broker().unwrap(), ("127.0.0.1".to_string(), 1883));
        assert_eq!(m.client_id(), "tend-cell");
        assert_eq!(m.topic_prefix(), "tend/cell");
    }

    #[test]
    fn reads_tables_with_defaults() {
        let s = ShdrConfig::from_toml("[shdr]\nlisten = \"0.0.0.0:7879\"\n", "x").unwrap();
        assert_eq!(s.listen, "0.0.0.0:7879");
        assert_eq!(s.heartbeat_ms, 10_000);
        let m = MqttConfig::from_toml(
            "[mqtt]\nurl = \"mqtt://broker:1884\"\ncell = \"lathe-3\"\nqos = 0\n",
            "x",
        )
        .unwrap();
        assert_eq!(m.broker().unwrap(), ("broker".to_string(), 1884));
        assert_eq!(m.topic_prefix(), "tend/lathe-3");
        assert_eq!(m.client_id(), "tend-lathe-3");
        let m = MqttConfig::from_toml("[mqtt]\nurl = \"tcp://[::1]\"\n", "x").unwrap();
        assert_eq!(m.broker().unwrap(), ("::1".to_string(), 1883));
        let m = MqttConfig::from_toml("[mqtt]\nurl = \"mqtt://[::1]:1884/\"\n", "x").unwrap();
        assert_eq!(m.broker().unwrap(), ("::1".to_string(), 1884));
        for bad in [
            "mqtt://h:0",
            "mqtt://h:x",
            "mqtt://::1",
            "mqtt://",
            "mqtt://u@h",
            "h:1883",
        ] {
            let e = MqttConfig::from_toml(&format!("[mqtt]\nurl = \"{bad}\"\n"), "x").unwrap_err();
            assert!(e.to_string().contains("mqtt.url"), "{bad}: {e}");
        }
        let w = WebhookConfig::from_toml(
            "[webhook]\nurls = [\"https://a.example/x\", \"http://b:81/\"]\nsecret = \"s\"\n",
            "x",
        )
        .unwrap();
        assert_eq!(w.urls.len(), 2);
        assert!(
            !format!("{w:?}").contains("\"s\""),
            "the secret is not logged"
        );
    }

    #[test]
    fn the_example_sinks_config_is_valid() {
        let text = include_str!("../../config/sinks.example.toml");
        let name = "robot-adapters/config/sinks.example.toml";
        assert_eq!(
            ShdrConfig::from_toml(text, name).unwrap(),
            ShdrConfig::default()
        );
        let m = MqttConfig::from_toml(text, name).unwrap();
        assert_eq!(m.broker().unwrap(), ("127.0.0.1".to_string(), 1883));
        assert_eq!(m.events_queue, MqttConfig::default().events_queue);
        let w = WebhookConfig::from_toml(text, name).unwrap();
        assert_eq!(w.urls, vec!["http://127.0.0.1:8080/tend".to_string()]);
        assert_eq!(w.max_attempts, WebhookConfig::default().max_attempts);
    }

    #[test]
    fn every_bad_value_is_listed_with_its_key() {
        let e = ShdrConfig::from_toml(
            "[shdr]\nlisten = \"localhost\"\nheartbeat_ms = 1\nmax_agents = 0\n",
            "cell.toml",
        )
        .unwrap_err();
        assert_eq!(e.problems.len(), 3, "{e}");
        for needle in [
            "cell.toml",
            "shdr.listen",
            "shdr.heartbeat_ms = 1",
            "shdr.max_agents = 0",
        ] {
            assert!(e.to_string().contains(needle), "missing {needle} in {e}");
        }
        let e = MqttConfig::from_toml(
            "[mqtt]\nurl = \"mqtts://b\"\nport = 1\nqos = 3\npassword = \"p\"\ntopic_prefix = \"a/#\"\nkeep_alive_s = 0\nbackoff_min_ms = 50\nbackoff_max_ms = 10\n",
            "x",
        )
        .unwrap_err();
        for needle in [
            "both set",
            "TLS to the broker is not built into tend",
            "mqtt.qos = 3",
            "mqtt.password is set without mqtt.username",
            "mqtt.topic_prefix = \"a/#\"",
            "mqtt.keep_alive_s = 0",
            "below mqtt.backoff_min_ms",
        ] {
            assert!(e.to_string().contains(needle), "missing {needle} in {e}");
        }
        let e = MqttConfig::from_toml("[mqtt]\nkeepalive = 3\n", "x").unwrap_err();
        assert!(e.to_string().contains("unknown field `keepalive`"), "{e}");
        let e = WebhookConfig::from_toml(
            "[webhook]\nurls = [\"ftp://x/\", \"nonsense\", \"http://a/\", \"http://a/\"]\nsecret = \"\"\nqueue = 0\n",
            "x",
        )
        .unwrap_err();
        for needle in [
            "webhook.urls[0] = \"ftp://x/\": use an http:// or https:// URL",
            "webhook.urls[1] = \"nonsense\": not a URL",
            "webhook.urls[3] = \"http://a/\": listed twice",
            "webhook.secret is empty",
            "webhook.queue = 0",
        ] {
            assert!(e.to_string().contains(needle), "missing {needle} in {e}");
        }
        let e = WebhookConfig::from_toml("[webhook]\n", "x").unwrap_err();
        assert!(e.to_string().contains("webhook.urls is empty"), "{e}");
        let e = WebhookConfig::from_toml("", "x").unwrap_err();
        assert!(e.to_string().contains("[webhook] is missing"), "{e}");
    }
}
