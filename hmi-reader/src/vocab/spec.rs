//! The vocabulary file: its TOML shape, loading, validation (every error at once) and merging.

use machine_state::Execution;
use serde::Deserialize;
use std::collections::BTreeMap;

/// The bundled vocabularies, by family name.
pub const BUNDLED: &[(&str, &str)] = &[
    ("fanuc", include_str!("../../vocab/fanuc.toml")),
    ("haas", include_str!("../../vocab/haas.toml")),
    ("siemens", include_str!("../../vocab/siemens.toml")),
    ("heidenhain", include_str!("../../vocab/heidenhain.toml")),
    ("mazak", include_str!("../../vocab/mazak.toml")),
    ("linuxcnc", include_str!("../../vocab/linuxcnc.toml")),
    ("dro", include_str!("../../vocab/dro.toml")),
];

/// Field names a `[labels]` table may use.
pub const LABEL_FIELDS: &[&str] = &[
    "feed",
    "feed_override",
    "spindle_speed",
    "spindle_override",
    "part_count",
    "program",
    "line_number",
];

/// Controller modes a `[mode]` table may use (MTConnect CONTROLLER_MODE words).
pub const MODES: &[&str] = &[
    "AUTOMATIC",
    "MANUAL",
    "MANUAL_DATA_INPUT",
    "SEMI_AUTOMATIC",
    "EDIT",
    "FEED_HOLD",
];

/// A part of the screen where a family shows one kind of field. A line whose centre falls in a
/// region is read as that kind of line first (an alarm line's text is an alarm even without a
/// code; a mode line's state words match more tolerantly; axis values are taken only from the
/// DRO block when the vocabulary names one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// The status line: mode and execution words.
    ModeLine,
    /// Where alarm messages appear.
    AlarmLine,
    /// Where the program number or name is shown.
    ProgramLine,
    /// The position readout.
    Dro,
}

impl Region {
    /// Every region, with its name in a vocabulary's `[regions]` table.
    pub const ALL: [(Region, &'static str); 4] = [
        (Region::ModeLine, "mode_line"),
        (Region::AlarmLine, "alarm_line"),
        (Region::ProgramLine, "program_line"),
        (Region::Dro, "dro"),
    ];
}

/// A vocabulary file or table could not be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("vocabulary {origin}: {}", problems.join("; "))]
pub struct VocabularyError {
    /// Where the vocabulary came from (a path, `bundled fanuc`, `cell config [vocabulary]`).
    pub origin: String,
    /// Every problem found.
    pub problems: Vec<String>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Raw {
    family: Option<String>,
    name: Option<String>,
    #[serde(default)]
    markers: Vec<String>,
    #[serde(default)]
    ignore: Vec<String>,
    marked_listing: Option<bool>,
    #[serde(default)]
    execution: BTreeMap<String, Vec<String>>,
    #[serde(default)]
    mode: BTreeMap<String, Vec<String>>,
    #[serde(default)]
    labels: BTreeMap<String, Vec<String>>,
    #[serde(default)]
    alarms: RawAlarms,
    /// Region name → `[x, y, w, h]` as fractions of the screen.
    #[serde(default)]
    regions: BTreeMap<String, Vec<f32>>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawAlarms {
    #[serde(default)]
    prefixes: Vec<String>,
    numeric_codes: Option<bool>,
    #[serde(default)]
    texts: Vec<String>,
}

/// What the words of one controller family mean.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Vocabulary {
    /// Family (`fanuc`, `haas`, ...).
    pub family: String,
    /// Display name.
    pub name: String,
    /// Phrases that only this family's screens show (titles, soft keys); used to tell families
    /// apart.
    pub markers: Vec<String>,
    /// Phrases that look like states but are not (button labels such as `ESTOP RESET`).
    pub ignore: Vec<String>,
    /// Whether the program listing marks the block being run by a bar of another shade behind
    /// it (AXIS): the screen's only sign of which block that is where no header shows its
    /// sequence number.
    pub marked_listing: bool,
    /// Phrases of each execution state.
    pub execution: Vec<(Execution, Vec<String>)>,
    /// Phrases of each controller mode.
    pub mode: Vec<(String, Vec<String>)>,
    /// Labels of each labelled field (`feed`, `spindle_speed`, ...).
    pub labels: Vec<(String, Vec<String>)>,
    /// Alarm code prefixes (`PS`, `SV`, ...).
    pub alarm_prefixes: Vec<String>,
    /// Whether a bare number followed by text can be an alarm (`1000 LUBE LEVEL LOW`).
    pub numeric_alarm_codes: bool,
    /// Alarm texts shown without a code.
    pub alarm_texts: Vec<String>,
    /// Screen regions, `[x, y, w, h]` as fractions of the screen (0..1, top-left origin).
    pub regions: Vec<(Region, [f32; 4])>,
}

impl Vocabulary {
    /// A bundled vocabulary by family name (`fanuc`, `haas`, `siemens`, `heidenhain`, `mazak`,
    /// `linuxcnc`).
    pub fn bundled(family: &str) -> Result<Vocabulary, VocabularyError> {
        let want = family.trim().to_ascii_lowercase();
        let Some((name, text)) = BUNDLED.iter().find(|(n, _)| *n == want) else {
            return Err(VocabularyError {
                origin: format!("`{family}`"),
                problems: vec![format!(
                    "no such bundled controller; use one of {}",
                    BUNDLED
                        .iter()
                        .map(|(n, _)| *n)
                        .collect::<Vec<_>>()
                        .join(", ")
                )],
            });
        };
        Vocabulary::from_toml(text, &format!("bundled {name}"))
    }

    /// Every bundled vocabulary.
    pub fn all_bundled() -> Result<Vec<Vocabulary>, VocabularyError> {
        BUNDLED
            .iter()
            .map(|(n, t)| Vocabulary::from_toml(t, &format!("bundled {n}")))
            .collect()
    }

    /// Parses and validates a vocabulary; `origin` names it in errors. Every problem is
    /// reported at once.
    pub fn from_toml(text: &str, origin: &str) -> Result<Vocabulary, VocabularyError> {
        let raw: Raw = toml::from_str(text).map_err(|e| VocabularyError {
            origin: origin.to_string(),
            problems: vec![e.message().to_string() + &span_note(text, e.span())],
        })?;
        Vocabulary::from_raw(raw, origin)
    }

    /// Reads a `[vocabulary]` table (the same shape as a vocabulary file) from a parsed TOML
    /// value, such as the cell config's.
    pub fn from_value(v: toml::Value, origin: &str) -> Result<Vocabulary, VocabularyError> {
        let raw: Raw = v.try_into().map_err(|e: toml::de::Error| VocabularyError {
            origin: origin.to_string(),
            problems: vec![e.message().to_string()],
        })?;
        Vocabulary::from_raw(raw, origin)
    }

    fn from_raw(raw: Raw, origin: &str) -> Result<Vocabulary, VocabularyError> {
        let mut problems = Vec::new();
        let mut execution = Vec::new();
        for (k, words) in raw.execution {
            match k.parse::<Execution>() {
                Ok(e) if e.is_known() => execution.push((e, clean(words, &k, &mut problems))),
                Ok(e) => problems.push(format!(
                    "[execution] {e}: UNKNOWN and UNAVAILABLE come from the reader, not from words; remove it"
                )),
                Err(err) => problems.push(format!("[execution] {err}")),
            }
        }
        let mut mode = Vec::new();
        for (k, words) in raw.mode {
            if MODES.contains(&k.as_str()) {
                mode.push((k.clone(), clean(words, &k, &mut problems)));
            } else {
                problems.push(format!(
                    "[mode] `{k}` is not a controller mode; use one of {}",
                    MODES.join(", ")
                ));
            }
        }
        let mut labels = Vec::new();
        for (k, words) in raw.labels {
            if LABEL_FIELDS.contains(&k.as_str()) {
                labels.push((k.clone(), clean(words, &k, &mut problems)));
            } else {
                problems.push(format!(
                    "[labels] `{k}` is not a field; use one of {}",
                    LABEL_FIELDS.join(", ")
                ));
            }
        }
        for p in &raw.alarms.prefixes {
            if p.is_empty() || !p.chars().all(|c| c.is_ascii_alphabetic()) {
                problems.push(format!(
                    "[alarms] prefix `{p}`: write the letters before the code's digits, like PS or SV"
                ));
            }
        }
        let mut regions = Vec::new();
        for (k, b) in raw.regions {
            let Some(&(r, _)) = Region::ALL.iter().find(|(_, n)| *n == k) else {
                problems.push(format!(
                    "[regions] `{k}` is not a region; use one of {}",
                    Region::ALL.map(|(_, n)| n).join(", ")
                ));
                continue;
            };
            let ok = b.len() == 4
                && b.iter().all(|v| (0.0..=1.0).contains(v))
                && b[2] > 0.0
                && b[3] > 0.0
                && b[0] + b[2] <= 1.0 + 1e-6
                && b[1] + b[3] <= 1.0 + 1e-6;
            if ok {
                regions.push((r, [b[0], b[1], b[2], b[3]]));
            } else {
                problems.push(format!(
                    "[regions] {k} = {b:?}: write [x, y, w, h] as fractions of the screen (0 to 1, x + w and y + h at most 1)"
                ));
            }
        }
        if !problems.is_empty() {
            return Err(VocabularyError {
                origin: origin.to_string(),
                problems,
            });
        }
        Ok(Vocabulary {
            family: raw.family.unwrap_or_default(),
            name: raw.name.unwrap_or_default(),
            markers: raw.markers,
            ignore: raw.ignore,
            marked_listing: raw.marked_listing.unwrap_or(false),
            execution,
            mode,
            labels,
            alarm_prefixes: raw
                .alarms
                .prefixes
                .iter()
                .map(|p| p.to_ascii_uppercase())
                .collect(),
            numeric_alarm_codes: raw.alarms.numeric_codes.unwrap_or(false),
            alarm_texts: raw.alarms.texts,
            regions,
        })
    }

    /// The first of the vocabulary's regions that holds the point (`x`, `y`), in fractions of
    /// the screen.
    pub fn region_at(&self, x: f32, y: f32) -> Option<Region> {
        self.regions
            .iter()
            .find(|(_, b)| x >= b[0] && x < b[0] + b[2] && y >= b[1] && y < b[1] + b[3])
            .map(|(r, _)| *r)
    }

    /// Adds another vocabulary's words (a user's table) to this one. The family and name stay;
    /// `numeric_codes` and `marked_listing` are switched on when the other one asks for them.
    pub fn extend(&mut self, other: Vocabulary) {
        fn merge<K: PartialEq>(into: &mut Vec<(K, Vec<String>)>, from: Vec<(K, Vec<String>)>) {
            for (k, words) in from {
                match into.iter_mut().find(|(x, _)| *x == k) {
                    Some((_, w)) => w.extend(words),
                    None => into.push((k, words)),
                }
            }
        }
        merge(&mut self.execution, other.execution);
        merge(&mut self.mode, other.mode);
        merge(&mut self.labels, other.labels);
        self.markers.extend(other.markers);
        self.ignore.extend(other.ignore);
        self.alarm_prefixes.extend(other.alarm_prefixes);
        self.alarm_texts.extend(other.alarm_texts);
        self.numeric_alarm_codes |= other.numeric_alarm_codes;
        self.marked_listing |= other.marked_listing;
        // A user's region replaces the bundled one of the same name.
        for (r, b) in other.regions {
            self.regions.retain(|(x, _)| *x != r);
            self.regions.push((r, b));
        }
    }
}

fn clean(words: Vec<String>, key: &str, problems: &mut Vec<String>) -> Vec<String> {
    let out: Vec<String> = words
        .into_iter()
        .map(|w| w.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect();
    if out.iter().any(String::is_empty) {
        problems.push(format!("`{key}`: an empty phrase; remove it"));
    }
    out
}

fn span_note(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(r) => {
            let line = text.get(..r.start).map_or(0, |p| p.matches('\n').count()) + 1;
            format!(" (line {line})")
        }
        None => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bundled_vocabulary_loads() {
        let all = Vocabulary::all_bundled().unwrap();
        assert_eq!(all.len(), 7);
        for v in &all {
            assert!(!v.execution.is_empty(), "{}", v.family);
            assert!(!v.labels.is_empty(), "{}", v.family);
            assert!(
                !v.regions.is_empty(),
                "{} names no screen regions",
                v.family
            );
        }
        assert!(Vocabulary::bundled("Fanuc").is_ok());
        let e = Vocabulary::bundled("okuma").unwrap_err().to_string();
        assert!(e.contains("okuma") && e.contains("haas"), "{e}");
    }

    #[test]
    fn every_problem_is_reported_at_once() {
        let text = r#"
            [execution]
            RUNNING = ["GO"]
            UNKNOWN = ["??"]
            [mode]
            AUTO = ["A"]
            [labels]
            speed = ["SPD"]
        "#;
        let e = Vocabulary::from_toml(text, "my.toml").unwrap_err();
        assert_eq!(e.problems.len(), 4, "{e}");
        let s = e.to_string();
        assert!(s.starts_with("vocabulary my.toml"), "{s}");
        assert!(s.contains("RUNNING") && s.contains("AUTOMATIC") && s.contains("spindle_speed"));
        let e = Vocabulary::from_toml("[execution\n", "bad.toml").unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        let e = Vocabulary::from_toml(
            "[regions]\nalarm_line = [0.0, 0.9, 1.0, 0.2]\nstatus = [0, 0, 1, 1]",
            "r.toml",
        )
        .unwrap_err();
        assert_eq!(e.problems.len(), 2, "{e}");
        assert!(e.to_string().contains("alarm_line") && e.to_string().contains("`status`"));
        let e = Vocabulary::from_toml("colour = 1", "x.toml").unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
    }

    #[test]
    fn user_words_extend_a_bundled_vocabulary() {
        let mut v = Vocabulary::bundled("haas").unwrap();
        let user: toml::Value = toml::from_str(
            r#"
            marked_listing = true
            [execution]
            ACTIVE = ["ZYKLUS LAEUFT"]
            [labels]
            part_count = ["STUECKZAHL"]
            "#,
        )
        .unwrap();
        v.extend(Vocabulary::from_value(user, "cell config [vocabulary]").unwrap());
        let active = &v
            .execution
            .iter()
            .find(|(e, _)| *e == Execution::Active)
            .unwrap()
            .1;
        assert!(
            active.contains(&"RUNNING".to_string())
                && active.contains(&"ZYKLUS LAEUFT".to_string())
        );
        assert_eq!(v.family, "haas");
        // Only LinuxCNC's listing marks the block being run by a bar; a user can say theirs does.
        assert!(v.marked_listing);
        let marked: Vec<String> = Vocabulary::all_bundled()
            .unwrap()
            .into_iter()
            .filter(|v| v.marked_listing)
            .map(|v| v.family)
            .collect();
        assert_eq!(marked, ["linuxcnc"]);
    }
}
