//! What a machine's screen shows over time: a state plan (running, feed hold, optional stop, alarm,
//! e-stop, program end, idle), a program whose current block advances while it runs, and the true
//! fields of every screen shown.

use crate::materials::Lamp;
use hmi_synth::screen::{ScreenContent, ScreenStyle};
use machine_state::{Alarm, AxisPosition, Execution, MachineFields};
use rand::Rng;
use rand::seq::IndexedRandom;
use serde::Serialize;

/// A span of time in one execution state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Span {
    /// Start, seconds.
    pub start: f64,
    /// End, seconds (exclusive).
    pub end: f64,
    /// The state.
    pub execution: Execution,
    /// The state as the screen shows it ([`shown_state`]): what a reader of this screen can
    /// report, and what a dry run is scored against.
    pub shown: Execution,
}

/// One screen the machine shows, with its truth.
#[derive(Debug, Clone)]
pub struct ScreenState {
    /// What is drawn.
    pub content: ScreenContent,
    /// The state it shows.
    pub execution: Execution,
    /// The fields it shows.
    pub fields: MachineFields,
    /// The lit lamp of the stack light.
    pub lamp: Lamp,
}

/// A machine's screen over time.
#[derive(Debug, Clone)]
pub struct Timeline {
    /// The state spans, in order, covering `0..duration`.
    pub spans: Vec<Span>,
    /// `(start time, index into screens)`, in order.
    changes: Vec<(f64, usize)>,
    /// Every distinct screen shown.
    pub screens: Vec<ScreenState>,
}

/// The status words each controller family shows for a state (as the controls word them).
pub fn status_words(style: ScreenStyle, e: Execution) -> &'static str {
    use Execution as E;
    match style {
        ScreenStyle::FanucLike => match e {
            E::Active => "MEM STRT MTN ***",
            E::FeedHold => "MEM HOLD *** ***",
            E::OptionalStop | E::ProgramStopped | E::Stopped | E::Interrupted => "MEM STOP *** ***",
            E::Alarm => "MEM **** *** ALM",
            E::Emergency => "MEM -EMG- ALM",
            _ => "MEM **** *** ***",
        },
        ScreenStyle::HaasLike => match e {
            E::Active => "RUNNING",
            E::FeedHold => "FEED HOLD",
            E::OptionalStop => "M01 OPTIONAL STOP",
            E::ProgramStopped => "M00 PROGRAM STOP",
            E::ProgramCompleted => "PROGRAM END M30",
            E::Alarm => "ALARM",
            E::Emergency => "EMERGENCY STOP",
            E::Stopped | E::Interrupted => "STOPPED",
            _ => "IDLE",
        },
        ScreenStyle::AxisLike => match e {
            E::Active => "Running",
            E::FeedHold | E::OptionalStop | E::ProgramStopped | E::Interrupted => "Paused",
            E::Emergency => "ESTOP",
            _ => "Idle",
        },
        ScreenStyle::SevenSegment => match e {
            E::Active => "RUN",
            E::FeedHold => "HOLD",
            E::OptionalStop | E::ProgramStopped | E::Stopped | E::Interrupted => "STOP",
            E::ProgramCompleted => "END",
            E::Alarm => "ALARM",
            E::Emergency => "E-STOP",
            _ => "READY",
        },
    }
}

/// The state a reader can tell from a screen of `style` showing `e`: `e` itself where the
/// screen's words, or the block it shows, tell it from the other states; else the state its
/// words name for all the kinds they cover. A seven-segment panel says `STOP` for an optional
/// stop, a program stop and a stop button alike and shows no block (its M01 or M00), so on it
/// any of these is STOPPED. The other styles show the block being run beside their words
/// (Fanuc's `MEM STOP` and AXIS's `Paused` are told apart by it), or word every state apart.
pub fn shown_state(style: ScreenStyle, e: Execution) -> Execution {
    use Execution as E;
    match (style, e) {
        (ScreenStyle::SevenSegment, E::OptionalStop | E::ProgramStopped | E::Interrupted) => {
            E::Stopped
        }
        _ => e,
    }
}

/// The stack-light lamp for a state (green running, amber waiting or done, red alarm).
pub fn lamp_of(e: Execution) -> Lamp {
    match e {
        Execution::Active => Lamp::Green,
        Execution::Alarm | Execution::Emergency => Lamp::Red,
        Execution::Ready | Execution::Unavailable | Execution::Unknown => Lamp::Off,
        _ => Lamp::Amber,
    }
}

fn emergency_alarm(style: ScreenStyle) -> &'static str {
    match style {
        ScreenStyle::FanucLike => "EX1000 EMERGENCY STOP",
        ScreenStyle::HaasLike => "107 EMERGENCY OFF",
        ScreenStyle::AxisLike => "E-STOP ACTIVE",
        ScreenStyle::SevenSegment => "3000 Emergency stop",
    }
}

/// The message an alarm span shows: `picked`, or when it names the emergency stop (`107
/// EMERGENCY OFF`, `E-STOP ACTIVE`: a controller shows those when the e-stop is pressed, which is
/// the EMERGENCY state, not ALARM) the next message of the list that does not. The choice draws
/// nothing more from the random stream, so only recordings that drew such a message change.
fn alarm_of(picked: Option<&'static str>) -> &'static str {
    let all = hmi_synth::text::ALARMS;
    let Some(p) = picked else { return "ALARM" };
    let start = all.iter().position(|a| *a == p).unwrap_or(0);
    (0..all.len())
        .map(|k| all[(start + k) % all.len()])
        .find(|a| !names_emergency_stop(a))
        .unwrap_or("ALARM")
}

/// Whether an alarm message names the emergency stop.
pub fn names_emergency_stop(text: &str) -> bool {
    let t = text.to_ascii_uppercase();
    t.contains("EMERGENCY") || t.contains("E-STOP") || t.contains("ESTOP")
}

/// Splits "PS0010 IMPROPER G-CODE" into its code and text (a leading token with a digit is a code).
pub fn split_alarm(s: &str) -> Alarm {
    let mut it = s.splitn(2, ' ');
    let first = it.next().unwrap_or("");
    let rest = it.next().unwrap_or("");
    let first_is_code = first.chars().any(|c| c.is_ascii_digit()) && !rest.is_empty();
    if first_is_code {
        Alarm {
            code: Some(first.to_string()),
            text: rest.to_string(),
        }
    } else {
        Alarm {
            code: None,
            text: s.to_string(),
        }
    }
}

/// A generated part program: blocks with their sequence numbers and the feed and spindle in effect.
#[derive(Debug, Clone)]
struct Program {
    number: u32,
    blocks: Vec<Block>,
}

#[derive(Debug, Clone)]
struct Block {
    text: String,
    n: u32,
    feed: f64,
    spindle: f64,
    end: [f64; 3],
}

impl Program {
    fn generate<R: Rng>(rng: &mut R, len: usize) -> Program {
        let mut blocks = Vec::with_capacity(len);
        let mut n = 10;
        let mut feed = 0.0;
        let mut spindle = 0.0;
        let mut pos = [0.0f64, 0.0, 50.0];
        let tool = rng.random_range(1..24);
        let s_cmd = f64::from(rng.random_range(8..60) * 100);
        let push = |blocks: &mut Vec<Block>,
                    text: String,
                    n: &mut u32,
                    feed: f64,
                    spindle: f64,
                    pos: [f64; 3]| {
            blocks.push(Block {
                text: format!("N{:04} {text}", *n),
                n: *n,
                feed,
                spindle,
                end: pos,
            });
            *n += 10;
        };
        push(
            &mut blocks,
            "G90 G54 G17 G21".into(),
            &mut n,
            feed,
            spindle,
            pos,
        );
        push(
            &mut blocks,
            format!("T{tool} M06"),
            &mut n,
            feed,
            spindle,
            pos,
        );
        spindle = s_cmd;
        push(
            &mut blocks,
            format!("S{s_cmd:.0} M03"),
            &mut n,
            feed,
            spindle,
            pos,
        );
        pos = [
            rng.random_range(-80.0..80.0),
            rng.random_range(-60.0..60.0),
            5.0,
        ];
        push(
            &mut blocks,
            format!("G00 X{:.3} Y{:.3}", pos[0], pos[1]),
            &mut n,
            feed,
            spindle,
            pos,
        );
        push(
            &mut blocks,
            format!("G43 Z5. H{tool} M08"),
            &mut n,
            feed,
            spindle,
            pos,
        );
        while blocks.len() < len {
            let r: f64 = rng.random();
            if r < 0.15 {
                feed = f64::from(rng.random_range(2..40) * 25);
                pos[2] = -rng.random_range(0.5..6.0f64);
                push(
                    &mut blocks,
                    format!("G01 Z{:.3} F{feed:.0}", pos[2]),
                    &mut n,
                    feed,
                    spindle,
                    pos,
                );
            } else if r < 0.75 {
                pos[0] = (pos[0] + rng.random_range(-40.0..40.0)).clamp(-150.0, 150.0);
                pos[1] = (pos[1] + rng.random_range(-30.0..30.0)).clamp(-100.0, 100.0);
                // The first cut states its feed.
                let f = if feed == 0.0 {
                    feed = 300.0;
                    " F300"
                } else {
                    ""
                };
                push(
                    &mut blocks,
                    format!("G01 X{:.3} Y{:.3}{f}", pos[0], pos[1]),
                    &mut n,
                    feed,
                    spindle,
                    pos,
                );
            } else {
                let g = if rng.random_bool(0.5) { "G02" } else { "G03" };
                pos[0] = (pos[0] + rng.random_range(-25.0..25.0)).clamp(-150.0, 150.0);
                pos[1] = (pos[1] + rng.random_range(-25.0..25.0)).clamp(-100.0, 100.0);
                let rad = rng.random_range(10.0..40.0);
                push(
                    &mut blocks,
                    format!("{g} X{:.3} Y{:.3} R{rad:.3}", pos[0], pos[1]),
                    &mut n,
                    feed,
                    spindle,
                    pos,
                );
            }
        }
        Program {
            number: rng.random_range(1000..9999),
            blocks,
        }
    }
}

/// The default plan of the demo: every state the skill must tell apart, each long enough to see.
pub const TOUR: &[(Execution, f64)] = &[
    (Execution::FeedHold, 1.8),
    (Execution::Active, 1.5),
    (Execution::OptionalStop, 1.8),
    (Execution::Active, 1.5),
    (Execution::Alarm, 2.0),
    (Execution::Ready, 1.5),
    (Execution::Active, 1.5),
    (Execution::Emergency, 2.0),
    (Execution::Ready, 1.5),
    (Execution::Active, 1.5),
    (Execution::ProgramCompleted, 2.0),
    (Execution::Ready, 1.5),
];

/// A random plan: states follow each other as they do on a machine (alarms and e-stops are
/// cleared to idle, idle starts a cycle, holds and stops resume), each 1.5–5 s long.
pub fn random_plan<R: Rng>(rng: &mut R, first_active: f64, total: f64) -> Vec<(Execution, f64)> {
    use Execution as E;
    let mut plan = vec![(E::Active, first_active.max(1.0))];
    let mut t = plan[0].1;
    while t < total {
        let prev = plan.last().map(|p| p.0).unwrap_or(E::Active);
        let next = match prev {
            E::Active => *[
                E::FeedHold,
                E::OptionalStop,
                E::ProgramStopped,
                E::Alarm,
                E::Emergency,
                E::ProgramCompleted,
            ]
            .choose(rng)
            .unwrap_or(&E::FeedHold),
            E::Alarm | E::Emergency | E::ProgramCompleted => E::Ready,
            _ => E::Active,
        };
        let d = rng.random_range(1.5..5.0);
        plan.push((next, d));
        t += d;
    }
    plan
}

impl Timeline {
    /// Plays `plan` (states and durations, starting at t = 0) on a machine drawn in `style`,
    /// cut or extended with idle to `duration` seconds. While running, the current block advances
    /// every `block_secs` seconds.
    pub fn build<R: Rng>(
        rng: &mut R,
        style: ScreenStyle,
        plan: &[(Execution, f64)],
        duration: f64,
        block_secs: f64,
    ) -> Timeline {
        let mut program = Program::generate(rng, 400);
        let mut spans = Vec::new();
        let mut changes = Vec::new();
        let mut screens = Vec::new();
        let mut cursor = 4usize; // the block being run
        let mut parts = rng.random_range(0..200u32);
        let mut t = 0.0f64;
        let alarm_text = alarm_of(hmi_synth::text::ALARMS.choose(rng).copied());
        let mut steps: Vec<(Execution, f64)> = plan.to_vec();
        let planned: f64 = steps.iter().map(|s| s.1).sum();
        if planned < duration {
            steps.push((Execution::Ready, duration - planned));
        }
        for (e, d) in steps {
            if t >= duration {
                break;
            }
            let end = (t + d).min(duration);
            spans.push(Span {
                start: t,
                end,
                execution: e,
                shown: shown_state(style, e),
            });
            match e {
                Execution::Active => {
                    let mut bt = t;
                    while bt < end {
                        cursor += 1;
                        if cursor + 8 >= program.blocks.len() {
                            program = Program::generate(rng, 400);
                            cursor = 5;
                        }
                        changes.push((bt, screens.len()));
                        screens.push(screen_of(style, e, &program, cursor, None, parts));
                        bt += block_secs * rng.random_range(0.7..1.3);
                    }
                }
                other => {
                    let special = match other {
                        Execution::OptionalStop => Some("M01"),
                        Execution::ProgramStopped => Some("M00"),
                        Execution::ProgramCompleted => Some("M30"),
                        _ => None,
                    };
                    if let Some(m) = special {
                        cursor += 1;
                        let n = program.blocks[cursor - 1].n + 5;
                        let prev = program.blocks[cursor - 1].clone();
                        program.blocks.insert(
                            cursor,
                            Block {
                                text: format!("N{n:04} {m}"),
                                n,
                                ..prev
                            },
                        );
                    }
                    if other == Execution::ProgramCompleted {
                        parts += 1;
                    }
                    let alarm = match other {
                        Execution::Alarm => Some(alarm_text.to_string()),
                        Execution::Emergency => Some(emergency_alarm(style).to_string()),
                        _ => None,
                    };
                    changes.push((t, screens.len()));
                    screens.push(screen_of(style, other, &program, cursor, alarm, parts));
                    if matches!(other, Execution::ProgramCompleted) {
                        // After the end the control rewinds to the top of a fresh program.
                        program = Program::generate(rng, 400);
                        cursor = 4;
                    }
                }
            }
            t = end;
        }
        Timeline {
            spans,
            changes,
            screens,
        }
    }

    /// Index of the screen shown at `t` seconds.
    pub fn screen_at(&self, t: f64) -> usize {
        let i = self.changes.partition_point(|c| c.0 <= t);
        self.changes[i.saturating_sub(1)].1
    }

    /// The state at `t` seconds.
    pub fn execution_at(&self, t: f64) -> Execution {
        self.screens[self.screen_at(t)].execution
    }
}

fn screen_of(
    style: ScreenStyle,
    e: Execution,
    program: &Program,
    cursor: usize,
    alarm: Option<String>,
    parts: u32,
) -> ScreenState {
    let first = cursor.saturating_sub(2);
    let shown: Vec<String> = program.blocks[first..(first + 9).min(program.blocks.len())]
        .iter()
        .map(|b| b.text.clone())
        .collect();
    let b = &program.blocks[cursor];
    let moving = e == Execution::Active;
    let spindle_on = matches!(e, Execution::Active | Execution::FeedHold);
    let feed = if moving { b.feed } else { 0.0 };
    let spindle = if spindle_on { b.spindle } else { 0.0 };
    let positions: Vec<(char, f64)> = ['X', 'Y', 'Z'].into_iter().zip(b.end).collect();
    let content = ScreenContent {
        status: status_words(style, e).to_string(),
        alarm: alarm.clone(),
        program: shown,
        current: cursor - first,
        positions: positions.clone(),
        feed,
        spindle,
        program_number: Some(program.number),
        sequence_number: Some(b.n),
        part_count: Some(parts),
    };
    let fields = MachineFields {
        controller_mode: Some("AUTOMATIC".into()),
        program: Some(format!("O{:04}", program.number)),
        block: Some(b.text.clone()),
        line_number: Some(u64::from(b.n)),
        feed: Some(feed),
        spindle_speed: Some(spindle),
        part_count: Some(u64::from(parts)),
        alarms: alarm.iter().map(|a| split_alarm(a)).collect(),
        positions: positions
            .into_iter()
            .map(|(axis, value)| AxisPosition {
                axis,
                // As the screen shows it (three decimals).
                value: (value * 1000.0).round() / 1000.0,
            })
            .collect(),
        ..Default::default()
    };
    ScreenState {
        content,
        execution: e,
        fields,
        lamp: lamp_of(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_tour_plays_in_order_and_its_screens_say_so() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut plan = vec![(Execution::Active, 3.0)];
        plan.extend_from_slice(TOUR);
        let tl = Timeline::build(&mut rng, ScreenStyle::FanucLike, &plan, 30.0, 0.6);
        assert_eq!(tl.spans[0].execution, Execution::Active);
        assert_eq!(tl.spans[1].execution, Execution::FeedHold);
        assert!((tl.spans[1].start - 3.0).abs() < 1e-9);
        assert_eq!(tl.execution_at(3.1), Execution::FeedHold);
        assert_eq!(tl.execution_at(2.9), Execution::Active);
        // Spans tile the duration.
        for w in tl.spans.windows(2) {
            assert_eq!(w[0].end, w[1].start);
        }
        assert_eq!(tl.spans.last().unwrap().end, 30.0);
        // The block advances while running.
        assert_ne!(tl.screen_at(0.1), tl.screen_at(2.5));
        // Optional stop shows M01 as the current block; alarm carries its code.
        let opt = &tl.screens[tl.screen_at(3.0 + 1.8 + 1.5 + 0.1)];
        assert_eq!(opt.execution, Execution::OptionalStop);
        assert!(opt.fields.block.as_deref().unwrap().ends_with("M01"));
        assert_eq!(
            opt.content.program[opt.content.current],
            opt.fields.block.clone().unwrap()
        );
        let alarm = &tl.screens[tl.screen_at(3.0 + 1.8 + 1.5 + 1.8 + 1.5 + 0.1)];
        assert_eq!(alarm.execution, Execution::Alarm);
        assert_eq!(alarm.fields.alarms.len(), 1);
        assert_eq!(alarm.lamp, Lamp::Red);
        assert_eq!(alarm.fields.feed, Some(0.0));
    }

    /// A span is scored as the state its screen can show: a stop commanded by an M01 or M00 is
    /// told apart from a plain stop exactly where the screen draws the block that commands it,
    /// or words the stop apart; elsewhere it is shown as STOPPED.
    #[test]
    fn spans_say_a_stop_is_shown_as_its_kind_only_where_the_screen_tells_it() {
        for style in ScreenStyle::ALL {
            for (kind, m) in [
                (Execution::OptionalStop, "M01"),
                (Execution::ProgramStopped, "M00"),
            ] {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
                let plan = [(Execution::Active, 2.0), (kind, 2.0)];
                let tl = Timeline::build(&mut rng, style, &plan, 6.0, 0.6);
                let stop = &tl.screens[tl.screen_at(2.5)];
                assert_eq!(stop.execution, kind);
                let drawn =
                    hmi_synth::screen::render_screen(style, 1280, 800, &stop.content, &mut rng)
                        .unwrap();
                let block_drawn = drawn.lines.iter().any(|l| l.text.contains(m));
                let worded_apart =
                    status_words(style, kind) != status_words(style, Execution::Stopped);
                let want = if block_drawn || worded_apart {
                    kind
                } else {
                    Execution::Stopped
                };
                assert_eq!(shown_state(style, kind), want, "{style:?} {kind:?}");
                assert_eq!(tl.spans[1].shown, want, "{style:?} {kind:?}");
                assert_eq!(tl.spans[0].shown, Execution::Active);
            }
        }
        // The seven-segment panel is the one that cannot tell them.
        assert_eq!(
            shown_state(ScreenStyle::SevenSegment, Execution::OptionalStop),
            Execution::Stopped
        );
    }

    #[test]
    fn random_plans_follow_machine_logic() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let plan = random_plan(&mut rng, 4.0, 120.0);
        assert!(plan.iter().map(|p| p.1).sum::<f64>() >= 120.0);
        for w in plan.windows(2) {
            if matches!(w[0].0, Execution::Alarm | Execution::Emergency) {
                assert_eq!(w[1].0, Execution::Ready);
            }
            assert_ne!(w[0].0, w[1].0);
        }
    }

    #[test]
    fn an_alarm_span_never_shows_an_emergency_stop_message() {
        // The list holds e-stop messages (for the EMERGENCY spans of other styles); an ALARM
        // span that drew one shows the next other message instead.
        assert!(
            hmi_synth::text::ALARMS
                .iter()
                .any(|a| names_emergency_stop(a))
        );
        for a in hmi_synth::text::ALARMS {
            let shown = alarm_of(Some(a));
            assert!(!names_emergency_stop(shown), "{a} -> {shown}");
            if !names_emergency_stop(a) {
                assert_eq!(shown, *a);
            }
        }
        assert_eq!(alarm_of(Some("E-STOP ACTIVE")), "Joint 0 following error");
    }

    #[test]
    fn alarm_codes_are_split_from_their_text() {
        let a = split_alarm("PS0010 IMPROPER G-CODE");
        assert_eq!(a.code.as_deref(), Some("PS0010"));
        assert_eq!(a.text, "IMPROPER G-CODE");
        let b = split_alarm("COOLANT LEVEL LOW");
        assert_eq!(b.code, None);
    }
}
