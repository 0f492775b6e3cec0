//! `tend fusion-tradeoff`: the latency and false changes of fusion settings, measured on
//! random state sequences with known changes and noisy, sometimes unreadable frames.

use crate::fusion::{Fuser, FusionConfig, Observation};
use anyhow::{Result, bail};
use machine_state::{Execution, MachineFields};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Options of the measurement.
pub struct Args {
    /// Random sequences per setting.
    pub sequences: usize,
    /// Frames per sequence.
    pub frames: usize,
    /// Readings per second.
    pub rate: f64,
    /// Share of frames that read a wrong state.
    pub errors: f64,
    /// Share of frames that are unreadable.
    pub unreadable: f64,
    /// Seed.
    pub seed: u64,
}

/// States a machine is in for seconds at a time: the known states but INTERRUPTED (which the
/// vocabularies rarely name).
fn states() -> Vec<Execution> {
    Execution::ALL
        .into_iter()
        .filter(|e| e.is_known() && *e != Execution::Interrupted)
        .collect()
}

/// What one setting did over all sequences.
#[derive(Debug, Default, Clone)]
pub struct Outcome {
    /// True changes in the sequences.
    pub changes: usize,
    /// True changes reported (the first event naming the new state while it holds).
    pub reported: usize,
    /// Events that named a state the machine was not in, or repeated one.
    pub false_changes: usize,
    /// Latencies of the reported changes, frames.
    pub latencies: Vec<usize>,
}

/// Runs one setting over `sequences` random sequences.
pub fn measure(cfg: FusionConfig, a: &Args) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let states = states();
    let mut out = Outcome::default();
    for _ in 0..a.sequences {
        // Segments of 3 to 15 s, each a different state from the one before.
        let mut truth = Vec::with_capacity(a.frames);
        let mut state = states[rng.random_range(0..states.len())];
        while truth.len() < a.frames {
            let len = rng.random_range((3.0 * a.rate) as usize..=(15.0 * a.rate) as usize);
            truth.extend(std::iter::repeat_n(state, len));
            let mut next = state;
            while next == state {
                next = states[rng.random_range(0..states.len())];
            }
            state = next;
        }
        truth.truncate(a.frames);
        let mut fuser = Fuser::new(cfg);
        let mut change_at = 0usize;
        let mut reported_current = false;
        let mut seen: Vec<Execution> = Vec::new();
        for (i, &t) in truth.iter().enumerate() {
            if i > 0 && t != truth[i - 1] {
                // Changes in the sequence's last 2 s have no time to be reported: not counted.
                if i + (2.0 * a.rate) as usize <= a.frames {
                    out.changes += 1;
                }
                change_at = i;
                reported_current = false;
            }
            let ts = i as f64 / a.rate;
            let r: f64 = rng.random();
            let obs = if r < a.unreadable {
                Observation::unreadable(i as u64, ts)
            } else {
                let wrong = r < a.unreadable + a.errors;
                let execution = if !wrong {
                    t
                } else if rng.random_bool(0.5) {
                    Execution::Unknown
                } else {
                    let mut e = t;
                    while e == t {
                        e = states[rng.random_range(0..states.len())];
                    }
                    e
                };
                Observation {
                    frame: i as u64,
                    timestamp: ts,
                    execution,
                    confidence: rng.random_range(0.6..1.0),
                    fields: MachineFields::default(),
                    lines: Vec::new(),
                    ambiguous: false,
                }
            };
            seen.push(obs.execution);
            if let Some(ev) = fuser.push(obs) {
                let first_state = change_at == 0 && !reported_current;
                if ev.state.execution == t && !reported_current {
                    reported_current = true;
                    if !first_state && change_at + (2.0 * a.rate) as usize <= a.frames {
                        out.reported += 1;
                        out.latencies.push(i - change_at);
                        if std::env::var_os("TEND_FUSION_DEBUG").is_some()
                            && (i - change_at) as f64 >= a.rate
                        {
                            eprintln!(
                                "slow change {} at {change_at}, reported {i}: {:?}",
                                t,
                                &seen[change_at.saturating_sub(12)..=i]
                            );
                        }
                    }
                } else {
                    out.false_changes += 1;
                    if std::env::var_os("TEND_FUSION_DEBUG").is_some() {
                        eprintln!(
                            "false change at frame {i}: {} -> {} (truth {t}, changed at {change_at}): {:?}",
                            ev.previous,
                            ev.state.execution,
                            &seen[i.saturating_sub(14)..=i]
                        );
                    }
                }
            }
        }
    }
    out
}

/// Prints the table over a grid of settings.
pub fn run(a: Args) -> Result<()> {
    if a.sequences == 0 || a.frames < 100 || a.rate <= 0.0 {
        bail!("--sequences must be at least 1, --frames at least 100 and --rate positive");
    }
    println!(
        "{} sequences x {} frames at {} readings/s; {:.0} % wrong readings (half UNKNOWN, half another state), {:.0} % unreadable",
        a.sequences,
        a.frames,
        a.rate,
        a.errors * 100.0,
        a.unreadable * 100.0
    );
    println!(
        "| window | min_votes | min_votes_absent | min_votes_unsure | lead | changes | reported | false changes | latency median | p99 | max | within 1 s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for window in [6usize, 8, 10, 12] {
        for (min_votes, absent, lead) in [
            (3, 3, 1.0f32),
            (3, 3, 2.0),
            (4, 4, 1.0),
            (4, 4, 2.0),
            (4, 3, 1.0),
            (4, 2, 1.0),
            (5, 5, 1.0),
            (5, 3, 1.0),
            (5, 4, 1.0),
        ] {
            let min_votes_unsure = (window * 4).div_ceil(5);
            let cfg = FusionConfig {
                window,
                // The default's span per frame of window: 1.25 s for 10 frames.
                window_seconds: window as f64 * 0.125,
                min_votes,
                min_votes_unsure,
                lead,
                min_votes_absent: absent,
            };
            if let Ok(only) = std::env::var("TEND_FUSION_ONLY")
                && only != format!("{window},{min_votes},{absent},{lead}")
            {
                continue;
            }
            let mut o = measure(cfg, &a);
            o.latencies.sort_unstable();
            let q = |p: f64| {
                o.latencies
                    .get(((o.latencies.len() as f64 - 1.0) * p).round() as usize)
                    .map_or(f64::NAN, |f| *f as f64 / a.rate)
            };
            // Latency counts frames after the first frame of the new state: 9 is the tenth
            // reading, within 1 s at 10 readings/s.
            let within = o.latencies.iter().filter(|l| (**l as f64) < a.rate).count();
            let default = if cfg == FusionConfig::default() {
                " **(default)**"
            } else {
                ""
            };
            println!(
                "| {window} | {min_votes} | {absent} | {min_votes_unsure} | {lead}{default} | {} | {} | {} | {:.1} s | {:.1} s | {:.1} s | {:.2} % |",
                o.changes,
                o.reported,
                o.false_changes,
                q(0.5),
                q(0.99),
                o.latencies.last().map_or(f64::NAN, |f| *f as f64 / a.rate),
                100.0 * within as f64 / o.changes.max(1) as f64
            );
        }
    }
    Ok(())
}
