//! Text samplers: the strings an HMI shows. G-code blocks (from a corpus and from a grammar),
//! status and alarm wording of several controller families, DRO numbers, labels.
//!
//! Training and held-out texts are kept disjoint by a hash of the string: a string belongs to
//! exactly one split, whatever sampler produced it.

use crate::fonts::{FontKind, Split};
use rand::Rng;
use rand::seq::IndexedRandom;

/// The characters the reader's alphabet covers (printable ASCII).
pub const ALPHABET: &str = " !\"#$%&'()*+,-./0123456789:;<=>?@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_`abcdefghijklmnopqrstuvwxyz{|}~";

/// Longest line a sampler returns, in characters.
pub const MAX_CHARS: usize = 48;

/// The split a string belongs to (FNV-1a hash; one in eight strings is held out).
pub fn split_of(text: &str) -> Split {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    if h.is_multiple_of(8) {
        Split::Heldout
    } else {
        Split::Train
    }
}

/// Status words and phrases, per controller family (screen wording as the controls show it).
pub const STATUS_PHRASES: &[&str] = &[
    // Fanuc-like status line and modes.
    "MEM STRT MTN *** ",
    "MEM HOLD *** ***",
    "MEM STOP *** ***",
    "MDI **** *** ***",
    "EDIT **** *** ***",
    "JOG **** *** ***",
    "REF **** *** ***",
    "HND **** *** ***",
    "TJOG",
    "MSTR",
    "RESET",
    "EMG",
    "ALM",
    "BAT",
    "STRT",
    "HOLD",
    "STOP",
    "MEM",
    "MDI",
    "EDIT",
    "JOG",
    "REF",
    "HND",
    "*** EMG ***",
    "MEM STRT *** 12:04:55",
    "ALM EMG",
    "PROGRAM (MEMORY)",
    "PROGRAM CHECK",
    "ACTUAL POSITION",
    "RELATIVE",
    "ABSOLUTE",
    "MACHINE",
    "DISTANCE TO GO",
    "RUN TIME",
    "CYCLE TIME",
    "PART COUNT",
    "PARTS REQUIRED",
    "ALARM MESSAGE",
    "OPERATOR MESSAGE",
    // Haas-like.
    "RUNNING",
    "FEED HOLD",
    "ALARM",
    "IDLE",
    "STOPPED",
    "OPERATION: MEM",
    "OPERATION: MDI",
    "OPERATION: JOG",
    "CURRENT COMMANDS",
    "ACTIVE PROGRAM",
    "M01 OPTIONAL STOP",
    "M00 PROGRAM STOP",
    "PROGRAM END M30",
    "EMERGENCY STOP",
    "SINGLE BLOCK",
    "DRY RUN",
    "BLOCK DELETE",
    "COOLANT ON",
    "SPINDLE LOAD",
    "TOOL LOAD",
    "M30 PARTS COUNTER",
    // Siemens Sinumerik-like.
    "Channel reset",
    "Channel active",
    "Channel interrupted",
    "Program running",
    "Program aborted",
    "Program stopped",
    "Stop: M00/M01 active",
    "Stop: Block in single block ended",
    "AUTO",
    "MDA",
    "JOG",
    "REPOS",
    "REF POINT",
    "SKP",
    "DRY",
    "ROV",
    "SBL1",
    "M01",
    "PRT",
    "Feed stop",
    "Emergency stop active",
    "NC start disabled",
    "Wait: dwell time active",
    // Heidenhain-like.
    "PROGRAM RUN, FULL SEQUENCE",
    "PROGRAM RUN, SINGLE BLOCK",
    "MANUAL OPERATION",
    "POSITIONING W/ MDI",
    "Program run, full sequence",
    "Manual operation",
    "Emergency stop",
    "Error",
    "STOP",
    // Mazak-like.
    "MEMORY",
    "TAPE",
    "MANUAL",
    "AUTO",
    "CYCLE START",
    "FEED HOLD ON",
    "IN POSITION",
    // LinuxCNC GUIs (AXIS, gmoccapy, QtDragon, probe_basic, Touchy).
    "ESTOP",
    "ESTOP RESET",
    "Estop Reset",
    "Machine On",
    "Machine Off",
    "MANUAL",
    "MDI",
    "AUTO",
    "Paused",
    "Running",
    "Idle",
    "Tool 1, offset 0.511, diameter 0.125",
    "Feed Override:",
    "Rapid Override:",
    "Spindle Override:",
    "Max Velocity:",
    "Jog Speed:",
    "Home All",
    "Touch Off",
    "Preview",
    "DRO",
    "User Commands",
    "MDI Commands",
    "Active G-Codes:",
    "No tool",
    "Tool 0",
    "Prepared tool: 0",
    "FO: 100%",
    "SO: 100%",
    "RO: 100%",
    "MV: 100",
    "G54 WORK",
    "MACHINE",
    "DTG",
    "SPINDLE RPM",
    "FEEDRATE IN/M",
    "LENGTH",
    "DIAM",
    "Loaded:",
    "Program loaded",
    "Cycle Start",
    "Optional Stop",
    "Block Delete",
    "Flood",
    "Mist",
    "Coolant",
    "Spindle",
    "Forward",
    "Reverse",
];

/// Alarm codes with messages (the form the controls display them in).
pub const ALARMS: &[&str] = &[
    "PS0010 IMPROPER G-CODE",
    "PS0011 FEED ZERO (COMMAND)",
    "PS0020 OVER TOLERANCE OF RADIUS",
    "PS0070 NO PROGRAM SPACE IN MEMORY",
    "SV0401 IMPROPER V_READY OFF",
    "SV0410 EXCESS ERROR (STOP)",
    "OT0500 + OVERTRAVEL ( SOFT 1 )",
    "OT0501 - OVERTRAVEL ( SOFT 1 )",
    "SP1241 SPINDLE ALARM",
    "EX1000 DOOR OPEN",
    "1000 LUBE LEVEL LOW",
    "2001 AIR PRESSURE LOW",
    "102 SERVOS OFF",
    "107 EMERGENCY OFF",
    "108 SERVO OVERLOAD",
    "143 SPINDLE NOT LOCKED",
    "160 LOW VOLTAGE",
    "187 RS-232 BUFFER OVERFLOW",
    "304 INVALID I, J, OR K IN G02 OR G03",
    "310 INVALID G CODE",
    "9001 TOOL LIFE EXPIRED",
    "3000 Emergency stop",
    "10720 Channel 1 block N120 software limit switch",
    "25000 Axis X1 hardware fault",
    "700100 Door not closed",
    "14010 Invalid default parameter",
    "E-STOP ACTIVE",
    "Joint 0 following error",
    "Joint 2 on limit switch error",
    "Spindle at speed timeout",
    "Probe tripped during non-probe move",
    "G-code error on line 42",
    "Unknown g code used",
    "Arc radius too small to reach end point",
    "Tool change aborted",
    "ALARM 1010 SPINDLE OVERHEAT",
    "ALM 0085 OVERRUN ERROR",
    "COOLANT LEVEL LOW",
];

/// Words that GUIs put on buttons, tabs and panels.
pub const LABEL_WORDS: &[&str] = &[
    "File",
    "Machine",
    "View",
    "Help",
    "Open",
    "Reload",
    "Save",
    "Edit",
    "Run",
    "Step",
    "Pause",
    "Stop",
    "Resume",
    "Abort",
    "Tool",
    "Offset",
    "Offsets",
    "Work",
    "Position",
    "Abs",
    "Rel",
    "Actual",
    "Commanded",
    "Joint",
    "Axis",
    "Velocity",
    "Feed",
    "Rate",
    "Speed",
    "Override",
    "Spindle",
    "Coolant",
    "Status",
    "Settings",
    "Program",
    "Probe",
    "Load",
    "Unload",
    "Part",
    "Count",
    "Time",
    "Cycle",
    "Remaining",
    "Elapsed",
    "Mode",
    "Auto",
    "Manual",
    "Home",
    "Zero",
    "Touch",
    "Jog",
    "Continuous",
    "Increment",
    "Preview",
    "Camera",
    "Alarm",
    "History",
    "Message",
    "Diameter",
    "Radius",
    "Length",
    "Wear",
    "Geometry",
    "Pocket",
    "Comment",
    "Units",
    "inch",
    "mm",
    "Conversational",
    "Utilities",
    "Network",
    "Parameter",
    "Diagnostic",
    "Backup",
    "Graph",
];

const AXES: &[char] = &['X', 'Y', 'Z', 'A', 'B', 'C', 'U', 'V', 'W'];

/// One kind of text, so callers can balance the mix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextKind {
    /// A G-code block (corpus or generated).
    Gcode,
    /// A status word or phrase.
    Status,
    /// An alarm code and message.
    Alarm,
    /// A DRO value, with or without axis letter and unit.
    Dro,
    /// Labels and button text.
    Label,
    /// Random characters of the alphabet (keeps the model from leaning on language).
    Random,
}

/// Samples texts for a font kind. `corpus` holds G-code lines (may be empty).
pub struct TextSampler<'a> {
    corpus: &'a [String],
}

impl<'a> TextSampler<'a> {
    /// A sampler over the given G-code corpus lines.
    pub fn new(corpus: &'a [String]) -> Self {
        Self { corpus }
    }

    /// A text of the given split that the font kind can draw, and its kind.
    pub fn sample<R: Rng>(&self, rng: &mut R, font: FontKind, split: Split) -> (String, TextKind) {
        for _ in 0..200 {
            let (text, kind) = match font {
                FontKind::SevenSegment => (seven_segment_text(rng), TextKind::Dro),
                FontKind::FourteenSegment => {
                    let (t, k) = self.any(rng);
                    (fourteen_segment_filter(&t), k)
                }
                _ => self.any(rng),
            };
            let text = tidy(&text);
            if !text.is_empty() && split_of(&text) == split {
                return (text, kind);
            }
        }
        // Unreachable in practice (one string in eight is held out); fall back to a digit
        // string whose split is checked like any other.
        loop {
            let t = format!("{}", rng.random_range(0..1_000_000u32));
            if split_of(&t) == split {
                return (t, TextKind::Dro);
            }
        }
    }

    fn any<R: Rng>(&self, rng: &mut R) -> (String, TextKind) {
        let r: f32 = rng.random();
        if r < 0.34 {
            let text = match self.corpus.choose(rng) {
                Some(line) if rng.random_bool(0.7) => line.clone(),
                _ => gcode_block(rng),
            };
            (text, TextKind::Gcode)
        } else if r < 0.50 {
            (dro_text(rng), TextKind::Dro)
        } else if r < 0.64 {
            let mut t = STATUS_PHRASES
                .choose(rng)
                .copied()
                .unwrap_or("IDLE")
                .to_string();
            if rng.random_bool(0.2) {
                t = t.to_uppercase();
            }
            (t, TextKind::Status)
        } else if r < 0.74 {
            (
                ALARMS.choose(rng).copied().unwrap_or("ALARM").to_string(),
                TextKind::Alarm,
            )
        } else if r < 0.90 {
            (label_text(rng), TextKind::Label)
        } else {
            (random_text(rng), TextKind::Random)
        }
    }
}

/// Collapses whitespace runs, trims, and cuts at [`MAX_CHARS`] on a word boundary; drops
/// characters outside the alphabet.
pub fn tidy(text: &str) -> String {
    let mut out = String::new();
    for word in text.split_whitespace() {
        let word: String = word.chars().filter(|c| ALPHABET.contains(*c)).collect();
        if word.is_empty() {
            continue;
        }
        let extra = usize::from(!out.is_empty());
        if out.len() + extra + word.len() > MAX_CHARS {
            if out.is_empty() {
                out = word.chars().take(MAX_CHARS).collect();
            }
            break;
        }
        if extra == 1 {
            out.push(' ');
        }
        out.push_str(&word);
    }
    out
}

fn number<R: Rng>(rng: &mut R, max_int: u32, decimals: usize, comma: bool) -> String {
    let v = rng.random_range(0..=max_int);
    let mut s = if decimals == 0 {
        v.to_string()
    } else {
        let frac = rng.random_range(0..10u32.pow(decimals as u32));
        let mut s = format!("{v}.{frac:0width$}", width = decimals);
        if rng.random_bool(0.1) && v == 0 {
            s = s.trim_start_matches('0').to_string();
        }
        s
    };
    if comma {
        s = s.replace('.', ",");
    }
    s
}

fn signed<R: Rng>(rng: &mut R, s: String) -> String {
    match rng.random_range(0..10) {
        0..=3 => format!("-{s}"),
        4 => format!("+{s}"),
        _ => s,
    }
}

/// A DRO value in one of the forms controls show.
pub fn dro_text<R: Rng>(rng: &mut R) -> String {
    let decimals = *[0usize, 1, 2, 3, 3, 4, 4].choose(rng).unwrap_or(&3);
    let comma = rng.random_bool(0.15);
    let max = *[9u32, 99, 999, 9999].choose(rng).unwrap_or(&999);
    let n = number(rng, max, decimals, comma);
    let value = signed(rng, n);
    let axis = AXES.choose(rng).copied().unwrap_or('X');
    match rng.random_range(0..12) {
        0..=3 => value,
        4 | 5 => format!("{axis} {value}"),
        6 => format!("{axis}{value}"),
        7 => format!("{axis}: {value}"),
        8 => format!(
            "{value} {}",
            ["mm", "in", "mm/min", "IPM", "%", "RPM", "deg"]
                .choose(rng)
                .unwrap_or(&"mm")
        ),
        9 => format!("S {} RPM", rng.random_range(0..24000)),
        10 => {
            let d = rng.random_range(0..3);
            format!("F {}", number(rng, 9999, d, comma))
        }
        _ => format!(
            "{:02}:{:02}:{:02}",
            rng.random_range(0..24),
            rng.random_range(0..60),
            rng.random_range(0..60)
        ),
    }
}

fn seven_segment_text<R: Rng>(rng: &mut R) -> String {
    let decimals = rng.random_range(0..5usize);
    let max = *[9u32, 99, 999, 9999, 99999].choose(rng).unwrap_or(&999);
    let v = number(rng, max, decimals, false);
    match rng.random_range(0..8) {
        0..=2 => format!("-{v}"),
        3 => format!(
            "{:02}:{:02}:{:02}",
            rng.random_range(0..24),
            rng.random_range(0..60),
            rng.random_range(0..60)
        ),
        _ => v,
    }
}

fn fourteen_segment_filter(text: &str) -> String {
    text.to_uppercase()
        .chars()
        .filter(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || " -.:%+/*".contains(*c))
        .collect()
}

fn label_text<R: Rng>(rng: &mut R) -> String {
    let n = rng.random_range(1..=4);
    let mut words: Vec<String> = (0..n)
        .map(|_| {
            LABEL_WORDS
                .choose(rng)
                .copied()
                .unwrap_or("Tool")
                .to_string()
        })
        .collect();
    if rng.random_bool(0.25) {
        for w in &mut words {
            *w = w.to_uppercase();
        }
    }
    let mut t = words.join(" ");
    match rng.random_range(0..6) {
        0 => t.push(':'),
        1 => t = format!("{t}: {}", dro_text(rng)),
        2 => t = format!("{t} {}", rng.random_range(0..200)),
        _ => {}
    }
    t
}

fn random_text<R: Rng>(rng: &mut R) -> String {
    let chars: Vec<char> = ALPHABET.chars().collect();
    let n = rng.random_range(1..=24);
    (0..n)
        .map(|_| chars.choose(rng).copied().unwrap_or('x'))
        .collect()
}

fn coord<R: Rng>(rng: &mut R) -> String {
    let decimals = *[0usize, 1, 2, 3, 3, 4].choose(rng).unwrap_or(&3);
    let n = number(rng, 999, decimals, false);
    let v = signed(rng, n);
    if decimals == 0 && rng.random_bool(0.5) {
        format!("{v}.")
    } else {
        v
    }
}

/// A generated RS274/NGC block in LinuxCNC, Fanuc or Haas style.
pub fn gcode_block<R: Rng>(rng: &mut R) -> String {
    let mut words: Vec<String> = Vec::new();
    let fanuc = rng.random_bool(0.4);
    if rng.random_bool(0.4) {
        words.push(format!(
            "N{}",
            rng.random_range(1..100_000) * if rng.random_bool(0.5) { 10 } else { 1 }
        ));
    }
    match rng.random_range(0..14) {
        0 => words.push(format!("O{:04}", rng.random_range(0..10_000))),
        1 => {
            words.push(format!("T{}", rng.random_range(1..40)));
            words.push("M6".into());
        }
        2 => {
            words.push(format!(
                "M{}",
                ["3", "4", "03", "04"].choose(rng).unwrap_or(&"3")
            ));
            words.push(format!("S{}", rng.random_range(100..24000)));
        }
        3 => words.push(format!(
            "M{}",
            [
                "0", "1", "2", "5", "8", "9", "30", "00", "01", "05", "09", "98 P1000", "99"
            ]
            .choose(rng)
            .unwrap_or(&"30")
        )),
        4 => words.push(format!(
            "G{} G{} G{}",
            ["17", "18", "19"].choose(rng).unwrap_or(&"17"),
            ["20", "21"].choose(rng).unwrap_or(&"21"),
            ["90", "91"].choose(rng).unwrap_or(&"90")
        )),
        5 => words.push(format!("({})", tidy(&label_text(rng)))),
        6 => words.push(format!(
            "#<{}> = {}",
            ["scale", "depth", "xscale", "feed", "_tool"]
                .choose(rng)
                .unwrap_or(&"scale"),
            coord(rng)
        )),
        7 => words.push(format!(
            "o{} {}",
            rng.random_range(100..1000),
            [
                "sub",
                "endsub",
                "call",
                "if [#1 GT 0]",
                "while [#2 LT 10]",
                "endwhile",
                "repeat [5]",
                "endrepeat",
                "else",
                "endif"
            ]
            .choose(rng)
            .unwrap_or(&"sub")
        )),
        8 => words.push(format!("G43 H{} Z{}", rng.random_range(1..40), coord(rng))),
        _ => {
            let g = *["0", "1", "2", "3", "00", "01", "02", "03", "81", "83", "73"]
                .choose(rng)
                .unwrap_or(&"1");
            words.push(format!("G{g}"));
            let n_axes = rng.random_range(1..=3);
            for &a in AXES
                .iter()
                .take(3)
                .collect::<Vec<_>>()
                .choose_multiple(rng, n_axes)
            {
                if rng.random_bool(0.15) {
                    words.push(format!(
                        "{a}[{}*#<{}scale>]",
                        coord(rng),
                        a.to_ascii_lowercase()
                    ));
                } else {
                    words.push(format!("{a}{}", coord(rng)));
                }
            }
            if g.ends_with('2') || g.ends_with('3') {
                words.push(format!("I{}", coord(rng)));
                words.push(format!("J{}", coord(rng)));
            }
            if rng.random_bool(0.4) {
                let d = rng.random_range(0..2);
                words.push(format!("F{}", number(rng, 3000, d, false)));
            }
        }
    }
    let sep = if rng.random_bool(0.15) { "" } else { " " };
    let mut block = words.join(sep);
    if fanuc && rng.random_bool(0.5) {
        block.push_str(" ;");
    }
    if rng.random_bool(0.05) {
        block = format!("/{block}");
    }
    block
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn splits_are_disjoint_and_respected() {
        let corpus = vec!["G1 X1 Y2".to_string(), "M30".to_string()];
        let s = TextSampler::new(&corpus);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..500 {
            let (t, _) = s.sample(&mut rng, FontKind::Mono, Split::Heldout);
            assert_eq!(split_of(&t), Split::Heldout);
            let (t, _) = s.sample(&mut rng, FontKind::Mono, Split::Train);
            assert_eq!(split_of(&t), Split::Train);
        }
    }

    #[test]
    fn samples_fit_the_alphabet_and_length() {
        let s = TextSampler::new(&[]);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for kind in [
            FontKind::Mono,
            FontKind::SevenSegment,
            FontKind::FourteenSegment,
        ] {
            for _ in 0..300 {
                let (t, _) = s.sample(&mut rng, kind, Split::Train);
                assert!(!t.is_empty() && t.chars().count() <= MAX_CHARS, "{t:?}");
                assert!(t.chars().all(|c| ALPHABET.contains(c)), "{t:?}");
                assert_eq!(t, tidy(&t));
                if kind == FontKind::SevenSegment {
                    assert!(t.chars().all(|c| "0123456789-.:".contains(c)), "{t:?}");
                }
            }
        }
    }

    #[test]
    fn tidy_collapses_and_cuts() {
        assert_eq!(tidy("  G1   X1\tY2 "), "G1 X1 Y2");
        let long = "WORD ".repeat(30);
        assert!(tidy(&long).len() <= MAX_CHARS);
        assert_eq!(tidy("G1 X°1"), "G1 X1");
    }
}
