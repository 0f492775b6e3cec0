//! The cell config: one TOML file, written by `tend setup`, validated on load with every error
//! reported at once.
//!
//! ```toml
//! [cell]
//! name = "cell-3"                 # names the cell in the service, MQTT topics, MTConnect
//!
//! [source]                        # one of path, url
//! path = "recording.avi"          # an image folder or a video file (relative to this file)
//! # url = "rtsp://10.0.0.7/stream" (anything ffmpeg reads), "http://cam/snapshot.jpg" (HTTP
//! # snapshots, polled), "http://cam/video.mjpg" (HTTP MJPEG), "v4l2:///dev/video0"
//! # fps = 10                      # image folders and HTTP snapshots
//! # pace = true                   # tend serve plays a recording at its own pace
//!
//! [templates]                     # written by tend setup (relative to this file)
//! machine = "machine.png"
//! hmi = "hmi.png"
//! machine_look_alikes = ["machine_look_alike_1.png"]  # machines like it in the set-up frame
//!
//! [reader]
//! controller = "auto"             # or fanuc, haas, siemens, heidenhain, mazak, linuxcnc, dro
//! min_hmi_width = 120             # screens narrower than this (pixels) are not read
//! min_sharpness = 0.0008          # crops blurrier than this are not read
//! max_tcp_speed = 80.0            # mm/s; frames taken while the arm moves faster are not read
//! enlarge = 1.0                   # small screen crops are enlarged up to this many times
//!
//! [fusion]                        # see BENCHMARKS.md for the trade-off
//! window = 10
//!
//! [vocabulary]                    # your own words, added to the controller's
//! ```
//!
//! The `[dobot]` table is the Dobot sink's (robot-adapters); `[serve]`, `[shdr]`, `[mqtt]` and
//! `[[webhook]]` configure the service and the other sinks.

use crate::fusion::FusionConfig;
use crate::track::TrackerKind;
use anyhow::{Result, anyhow};
use robot_adapters::DobotConfig;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Where frames come from.
#[derive(Clone, Debug, PartialEq)]
pub enum SourceConfig {
    /// An image folder or a video file.
    Path(PathBuf),
    /// A live camera or stream URL.
    Url(String),
}

/// `[source]` as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSource {
    path: Option<PathBuf>,
    url: Option<String>,
    fps: Option<f64>,
    pace: Option<bool>,
}

/// `[cell]`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCell {
    name: String,
}

/// `[templates]`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTemplates {
    machine: PathBuf,
    hmi: PathBuf,
    #[serde(default)]
    machine_look_alikes: Vec<PathBuf>,
}

/// The default of `[reader] enlarge` (measured in BENCHMARKS.md, reading on camera frames).
pub const ENLARGE_DEFAULT: f32 = 1.0;

/// How and when the screen is read.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReaderConfig {
    /// Controller vocabulary (auto: the best fit among the bundled ones).
    pub controller: String,
    /// Screens narrower than this many frame pixels are not read.
    pub min_hmi_width: f32,
    /// Crops whose sharpness (variance of the Laplacian of the gray crop, 0..1 values) is below
    /// this are not read. The default 0.0008 reads the camera's defocus of 1-2 px (0.0015
    /// skipped it and missed a state change held only through it; see BENCHMARKS.md).
    pub min_sharpness: f32,
    /// Frames taken while the arm's TCP moves faster than this (mm/s, from the Dobot feedback)
    /// are not read.
    pub max_tcp_speed: f64,
    /// Recognition threads (default 1, leaving the other cores to tracking and decoding).
    pub threads: usize,
    /// Screen crops narrower than the reading width (900 px) are enlarged by up to this
    /// factor before reading (1: never): text a few pixels high is segmented and recognised
    /// better after a smooth upsampling.
    pub enlarge: f32,
}

impl Default for ReaderConfig {
    fn default() -> Self {
        ReaderConfig {
            controller: "auto".into(),
            min_hmi_width: 120.0,
            min_sharpness: 0.0008,
            max_tcp_speed: 80.0,
            threads: 1,
            enlarge: ENLARGE_DEFAULT,
        }
    }
}

/// What a cell's name may hold, as its error says it.
pub const CELL_NAME_RULE: &str =
    "use letters, digits, - and _ (it names MQTT topics and the MTConnect device)";

/// Whether `name` can name a cell ([`CELL_NAME_RULE`]).
pub fn valid_cell_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// A loaded, checked cell config.
#[derive(Clone, Debug)]
pub struct CellConfig {
    /// The file it came from.
    pub file: PathBuf,
    /// The cell's name.
    pub name: String,
    /// Where frames come from (paths resolved against the file's folder).
    pub source: Option<SourceConfig>,
    /// Frame rate of image folders and HTTP snapshots.
    pub fps: Option<f64>,
    /// `tend serve` plays a recording at its own pace, as a camera would (default); false
    /// plays it as fast as the pipeline runs.
    pub pace: bool,
    /// The machine template image.
    pub machine_template: PathBuf,
    /// The HMI template image.
    pub hmi_template: PathBuf,
    /// Crops of machines that look like the tended one (`tend setup` finds them in the set-up
    /// frame): the search must not take them for it.
    pub machine_look_alikes: Vec<PathBuf>,
    /// Reading.
    pub reader: ReaderConfig,
    /// Fusion.
    pub fusion: FusionConfig,
    /// Which tracker follows the machine and the screen.
    pub tracker: TrackerConfig,
    /// The Dobot sink, when configured.
    pub dobot: Option<DobotConfig>,
    /// The whole file, for the tables other modules read (`[vocabulary]`, `[serve]`, sinks).
    pub table: toml::Table,
    /// The service's tables (`[serve]`, `[shdr]`, `[mqtt]`, `[webhook]`), checked with the rest.
    pub(crate) service: crate::service::ServiceTables,
}

/// `[tracker]`: which tracker follows each target.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// The machine's: `ncc` (normalised correlation, the default) or `siamrpn` (the Siamese
    /// RPN).
    pub machine: TrackerKind,
    /// The screen's.
    pub hmi: TrackerKind,
    /// A folder with other SiamRPN graphs and card (relative to the config file); the bundled
    /// model when absent.
    pub model: Option<PathBuf>,
}

const KNOWN: &[&str] = &[
    "cell",
    "source",
    "templates",
    "reader",
    "fusion",
    "tracker",
    "vocabulary",
    "dobot",
    "serve",
    "shdr",
    "mqtt",
    "webhook",
];

fn section<T: serde::de::DeserializeOwned>(
    table: &toml::Table,
    key: &str,
    errors: &mut Vec<String>,
) -> Option<T> {
    let v = table.get(key)?;
    match T::deserialize(v.clone()) {
        Ok(t) => Some(t),
        Err(e) => {
            errors.push(format!("[{key}]: {}", e.message()));
            None
        }
    }
}

impl CellConfig {
    /// Reads and checks `file`; the error lists every problem, each with its fix.
    pub fn load(file: &Path) -> Result<CellConfig> {
        let text = std::fs::read_to_string(file).map_err(|e| {
            anyhow!(
                "{}: cannot read the cell config ({e}); write one with `tend setup`",
                file.display()
            )
        })?;
        Self::parse(&text, file)
    }

    /// Checks the text of a config that lives at `file` (paths are relative to its folder).
    pub fn parse(text: &str, file: &Path) -> Result<CellConfig> {
        let name = file.display().to_string();
        let table: toml::Table = toml::from_str(text)
            .map_err(|e| anyhow!("{name}: not valid TOML: {}", e.to_string().trim()))?;
        let dir = file.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut errors = Vec::new();
        for k in table.keys() {
            if !KNOWN.contains(&k.as_str()) {
                errors.push(format!(
                    "unknown table [{k}]: the tables are {}",
                    KNOWN.join(", ")
                ));
            }
        }
        let cell: Option<RawCell> = section(&table, "cell", &mut errors);
        if !table.contains_key("cell") {
            errors.push("[cell] is missing: add [cell] with name = \"...\"".into());
        }
        let cell_name = cell.map(|c| c.name).unwrap_or_default();
        if table.contains_key("cell") && !valid_cell_name(&cell_name) {
            errors.push(format!("[cell] name = {cell_name:?}: {CELL_NAME_RULE}"));
        }
        let mut source = None;
        let mut fps = None;
        let mut pace = true;
        if let Some(s) = section::<RawSource>(&table, "source", &mut errors) {
            match (s.path, s.url) {
                (Some(p), None) => source = Some(SourceConfig::Path(dir.join(p))),
                (None, Some(u)) => source = Some(SourceConfig::Url(u)),
                (Some(_), Some(_)) => {
                    errors.push("[source]: give path or url, not both".into());
                }
                (None, None) => errors.push(
                    "[source]: give path = \"video.mp4\" (or a folder) or url = \"rtsp://...\""
                        .into(),
                ),
            }
            if let Some(f) = s.fps {
                if !(f > 0.0 && f <= 240.0) {
                    errors.push(format!("[source] fps = {f}: use 0 < fps <= 240"));
                }
                fps = Some(f);
            }
            pace = s.pace.unwrap_or(true);
        }
        let templates: Option<RawTemplates> = section(&table, "templates", &mut errors);
        if !table.contains_key("templates") {
            errors.push(
                "[templates] is missing: run `tend setup` to take the machine and HMI templates"
                    .into(),
            );
        }
        let (machine_template, hmi_template, machine_look_alikes) = match templates {
            Some(t) => (
                dir.join(t.machine),
                dir.join(t.hmi),
                t.machine_look_alikes.iter().map(|p| dir.join(p)).collect(),
            ),
            None => (PathBuf::new(), PathBuf::new(), Vec::new()),
        };
        let named = [("machine", &machine_template), ("hmi", &hmi_template)]
            .into_iter()
            .chain(
                machine_look_alikes
                    .iter()
                    .map(|p| ("machine_look_alikes", p)),
            );
        for (what, p) in named {
            if !p.as_os_str().is_empty() && !p.is_file() {
                errors.push(format!(
                    "[templates] {what}: {} does not exist; run `tend setup` again",
                    p.display()
                ));
            }
        }
        let reader: ReaderConfig = section(&table, "reader", &mut errors).unwrap_or_default();
        if reader.min_hmi_width.is_nan() || reader.min_hmi_width < 8.0 {
            errors.push(format!(
                "[reader] min_hmi_width = {}: use at least 8 pixels",
                reader.min_hmi_width
            ));
        }
        if reader.min_sharpness.is_nan() || reader.min_sharpness < 0.0 {
            errors.push(format!(
                "[reader] min_sharpness = {}: use 0 (read every crop) or more",
                reader.min_sharpness
            ));
        }
        if reader.max_tcp_speed.is_nan() || reader.max_tcp_speed <= 0.0 {
            errors.push(format!(
                "[reader] max_tcp_speed = {}: use a speed in mm/s above 0",
                reader.max_tcp_speed
            ));
        }
        if !(1.0..=4.0).contains(&reader.enlarge) {
            errors.push(format!(
                "[reader] enlarge = {}: use a factor from 1 (never enlarge) to 4",
                reader.enlarge
            ));
        }
        if let Err(e) = crate::vocab::load(&reader.controller, None) {
            errors.push(format!("[reader] controller: {e:#}"));
        }
        let fusion: FusionConfig = section(&table, "fusion", &mut errors).unwrap_or_default();
        let mut tracker: TrackerConfig =
            section(&table, "tracker", &mut errors).unwrap_or_default();
        if let Some(m) = &tracker.model {
            let m = dir.join(m);
            if !m.join("siamrpn.json").is_file() {
                errors.push(format!(
                    "[tracker] model: {} holds no siamrpn.json; give the folder of an exported \
                     SiamRPN model (siamese-tracker/train/export.py) or leave it out for the \
                     bundled one",
                    m.display()
                ));
            }
            tracker.model = Some(m);
        }
        for p in fusion.problems() {
            errors.push(format!("[fusion] {p}"));
        }
        let dobot = if table.contains_key("dobot") {
            match DobotConfig::from_toml(text, &name) {
                Ok(d) => Some(d),
                Err(e) => {
                    errors.extend(e.problems);
                    None
                }
            }
        } else {
            None
        };
        // The service's tables too, though only `tend serve` uses them: a cell checked by a
        // dry run must not fail when it goes live.
        let service = crate::service::collect_service_tables(
            &crate::service::TablesOf {
                table: &table,
                cell: &cell_name,
                file,
                text,
            },
            &mut errors,
        );
        if !errors.is_empty() {
            return Err(problems_error(&name, &errors));
        }
        Ok(CellConfig {
            file: file.to_path_buf(),
            name: cell_name,
            source,
            fps,
            pace,
            machine_template,
            hmi_template,
            machine_look_alikes,
            reader,
            fusion,
            tracker,
            dobot,
            table,
            service,
        })
    }
}

/// One error listing every problem of the file `name`.
pub fn problems_error(name: &str, errors: &[String]) -> anyhow::Error {
    anyhow!(
        "{name}: {} problem{}:\n  - {}",
        errors.len(),
        if errors.len() == 1 { "" } else { "s" },
        errors.join("\n  - ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_problem_is_reported_at_once() {
        let text = r#"
[cell]
name = "cell 3"
[source]
path = "a.mp4"
url = "rtsp://x"
[templates]
machine = "nope.png"
hmi = "nope2.png"
[reader]
min_hmi_width = 2
colour = "red"
[fusion]
window = 0
[extra]
"#;
        let e = CellConfig::parse(text, Path::new("/tmp/tend-no-such-dir/cell.toml"))
            .unwrap_err()
            .to_string();
        for needle in [
            "unknown table [extra]",
            "name = \"cell 3\"",
            "path or url, not both",
            "nope.png does not exist",
            "nope2.png does not exist",
            "unknown field `colour`",
            "fusion.window = 0",
        ] {
            assert!(e.contains(needle), "{needle:?} missing from:\n{e}");
        }
        // The window of 0 also makes min_votes and min_votes_unsure too large: 9 in all.
        assert!(e.contains("9 problems"), "{e}");
    }

    #[test]
    fn reader_limits_are_checked_together() {
        let text = "[reader]\nmin_hmi_width = 2\nmin_sharpness = -1\nenlarge = 0.5\n";
        let e = CellConfig::parse(text, Path::new("/tmp/tend-no-such-dir/cell.toml"))
            .unwrap_err()
            .to_string();
        for needle in [
            "min_hmi_width = 2: use at least 8",
            "min_sharpness = -1",
            "enlarge = 0.5: use a factor from 1 (never enlarge) to 4",
        ] {
            assert!(e.contains(needle), "{needle:?} missing from:\n{e}");
        }
    }

    #[test]
    fn tracker_choice_is_checked() {
        let path = Path::new("/tmp/tend-no-such-dir/cell.toml");
        let e = CellConfig::parse("[tracker]\nhmi = \"kcf\"\n", path)
            .unwrap_err()
            .to_string();
        assert!(e.contains("kcf") && e.contains("ncc"), "{e}");
        let e = CellConfig::parse("[tracker]\nhmi = \"siamrpn\"\nmodel = \"nope\"\n", path)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/tmp/tend-no-such-dir/nope holds no siamrpn.json"),
            "{e}"
        );
        let c = CellConfig::parse(
            "[tracker]\nmachine = \"siamrpn\"\nhmi = \"siamrpn\"\n",
            path,
        );
        // Only the missing templates and source remain wrong; the tracker table is good.
        if let Err(e) = c {
            assert!(!e.to_string().contains("[tracker]"), "{e}");
        }
    }

    #[test]
    fn a_good_config_resolves_paths_against_its_folder() {
        let dir = std::env::temp_dir().join(format!("tend-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["m.png", "h.png"] {
            std::fs::write(dir.join(f), b"x").unwrap();
        }
        let text = "[cell]\nname = \"c1\"\n[source]\npath = \"v.avi\"\n[templates]\nmachine = \"m.png\"\nhmi = \"h.png\"\n[fusion]\nwindow = 12\n";
        let c = CellConfig::parse(text, &dir.join("cell.toml")).unwrap();
        assert_eq!(c.name, "c1");
        assert_eq!(c.source, Some(SourceConfig::Path(dir.join("v.avi"))));
        assert_eq!(c.hmi_template, dir.join("h.png"));
        assert_eq!(c.fusion.window, 12);
        assert_eq!(c.reader, ReaderConfig::default());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
