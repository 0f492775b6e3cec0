//! Whole-screen reads with the recogniser's fixed-width plans against the same reader without
//! them, in one process, screen by screen in alternation (so the machine's drift hits both).
//!
//!     cargo bench -p hmi-reader --bench screen_plans [-- ROUNDS]
//!
//! Screens: 12 rendered 1280×800 screens (four styles × seeds 1–3, as `tend synth-screen`
//! draws them) and, when `../shared` is present, the 11 LinuxCNC screenshots. Cold = the first
//! pass of a fresh reader (its plans are built while it reads); warm = later passes, the
//! steady state of a service or a dry run. Prints medians of the per-screen times and ratios.

use hmi_reader::{ReadOptions, Reader};
use hmi_synth::screen::{ScreenContent, ScreenStyle, render_screen};
use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::error::Error;
use std::path::Path;
use std::time::Instant;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn ms(reader: &Reader, img: &RgbImage, opts: &ReadOptions) -> Result<f64, Box<dyn Error>> {
    let t0 = Instant::now();
    let r = reader.read_screen(img, opts)?;
    std::hint::black_box(r);
    Ok(t0.elapsed().as_secs_f64() * 1e3)
}

fn bench(name: &str, screens: &[RgbImage], rounds: usize) -> Result<(), Box<dyn Error>> {
    let opts = ReadOptions::default();
    let (mut cold_a, mut cold_b, mut warm_a, mut warm_b) = (vec![], vec![], vec![], vec![]);
    let mut stats = Default::default();
    let mut plans_ready = 0;
    for round in 0..rounds {
        let with = Reader::bundled()?;
        let without = Reader::bundled()?.with_max_plans(0);
        for pass in 0..4 {
            for (i, img) in screens.iter().enumerate() {
                // Alternate which reader goes first.
                let (a, b) = if (i + round + pass) % 2 == 0 {
                    let a = ms(&with, img, &opts)?;
                    (a, ms(&without, img, &opts)?)
                } else {
                    let b = ms(&without, img, &opts)?;
                    (ms(&with, img, &opts)?, b)
                };
                if pass == 2 && i == 0 {
                    stats = with.recognizer().plans().stats();
                }
                match pass {
                    0 => {
                        cold_a.push(a);
                        cold_b.push(b);
                    }
                    1 => {}
                    _ => {
                        warm_a.push(a);
                        warm_b.push(b);
                    }
                }
            }
        }
        plans_ready = with.recognizer().plans().ready_widths().len();
        let end = with.recognizer().plans().stats();
        let warm_cols =
            end.fixed_columns + end.symbolic_columns - stats.fixed_columns - stats.symbolic_columns;
        println!(
            "  round {round}: {} plans built in the cold passes, {} in the warm ones; warm columns read with a plan: {:.0} %",
            stats.builds,
            end.builds - stats.builds,
            100.0 * (end.fixed_columns - stats.fixed_columns) as f64 / warm_cols.max(1) as f64
        );
    }
    let (ca, cb, wa, wb) = (
        median(&mut cold_a),
        median(&mut cold_b),
        median(&mut warm_a),
        median(&mut warm_b),
    );
    println!("{name}: {} screens, {rounds} rounds", screens.len());
    println!(
        "  cold: with plans {ca:.1} ms, without {cb:.1} ms (median per screen), {:.2}x",
        cb / ca
    );
    println!(
        "  warm: with plans {wa:.1} ms, without {wb:.1} ms (median per screen), {:.2}x",
        wb / wa
    );
    println!("  plans ready at the end: {plans_ready} (general model)");
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let rounds = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(3);
    let mut rendered = Vec::new();
    for style in [
        ScreenStyle::FanucLike,
        ScreenStyle::AxisLike,
        ScreenStyle::HaasLike,
        ScreenStyle::SevenSegment,
    ] {
        for seed in 1..=3 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let content = ScreenContent::random(&mut rng, &[]);
            let screen = render_screen(style, 1280, 800, &content, &mut rng)?;
            rendered.push(screen.image);
        }
    }
    bench("rendered 1280x800 screens", &rendered, rounds)?;
    let shots =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/hmi/linuxcnc-screens");
    if let Ok(dir) = std::fs::read_dir(&shots) {
        let mut files: Vec<_> = dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        files.sort();
        let imgs: Vec<RgbImage> = files
            .iter()
            .filter_map(|p| image::open(p).ok().map(|i| i.to_rgb8()))
            .collect();
        bench("LinuxCNC screenshots (../shared)", &imgs, rounds)?;
    } else {
        println!("LinuxCNC screenshots: ../shared absent, skipped");
    }
    Ok(())
}
