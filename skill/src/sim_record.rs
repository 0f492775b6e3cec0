//! `tend sim record`: renders a machine-cell recording with its ground truth.

use anyhow::{Context, Result, bail};
use cell_sim::{Format, Preset, RecordParams};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Options of `tend sim record`.
#[derive(clap::Args)]
pub struct Args {
    /// Random seed: the same seed and options give the same recording.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder (recording.avi, truth.json, manifest.json, ...).
    #[arg(long)]
    pub out: PathBuf,
    /// Scenario: approach, pan, lost-and-found, distractors or all.
    #[arg(long, default_value = "all")]
    pub preset: String,
    /// Frame size WxH.
    #[arg(long, default_value = "1280x720")]
    pub size: String,
    /// Length in seconds.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Machines in the row (the target among them).
    #[arg(long, default_value_t = 4)]
    pub machines: usize,
    /// JPEG quality of the frames (1-100).
    #[arg(long, default_value_t = 80)]
    pub quality: u8,
    /// Video outputs, comma-separated: avi (MJPEG, pure Rust), mp4 (H.264 via ffmpeg), frames.
    #[arg(long, default_value = "avi")]
    pub format: String,
    /// Rendering threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Every machine shares the target's livery and brand (differing only in size, model name
    /// and screen style), whatever the preset.
    #[arg(long)]
    pub look_alikes: bool,
    /// Sample the screens' pixel grid at one point per camera pixel (moiré at the grid's full
    /// contrast, as recordings made before area sampling, the bundled demo among them, show it).
    /// By default each pixel takes the grid's mean over its footprint, as a camera's sensor does.
    #[arg(long)]
    pub point_sampled_grid: bool,
}

pub fn run(a: Args) -> Result<()> {
    let preset: Preset = a.preset.parse().map_err(anyhow::Error::msg)?;
    let (width, height) = crate::synth::parse_size(&a.size)?;
    let formats = a
        .format
        .split(',')
        .map(|f| f.trim().parse::<Format>().map_err(anyhow::Error::msg))
        .collect::<Result<Vec<_>>>()?;
    if formats.is_empty() {
        bail!("--format is empty; use avi, mp4, frames or a comma-separated list");
    }
    let params = RecordParams {
        seed: a.seed,
        preset,
        width,
        height,
        fps: a.fps,
        seconds: a.seconds,
        machines: a.machines,
        quality: a.quality,
        look_alikes: a.look_alikes,
        point_sampled_grid: a.point_sampled_grid,
    };
    let threads = if a.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        a.threads
    };
    let command = format!(
        "tend sim record --seed {} --out DIR --preset {} --size {}x{} --seconds {} --fps {} --machines {} --quality {} --format {}{}{}",
        a.seed,
        preset,
        width,
        height,
        a.seconds,
        a.fps,
        a.machines,
        a.quality,
        a.format,
        if a.look_alikes { " --look-alikes" } else { "" },
        if a.point_sampled_grid {
            " --point-sampled-grid"
        } else {
            ""
        }
    );
    let mut last = 0;
    let summary = cell_sim::record(
        &params,
        &a.out,
        &formats,
        threads,
        &command,
        |done, total| {
            let pct = done * 100 / total.max(1);
            if pct != last || done == total {
                last = pct;
                eprint!("\rrendering {done}/{total} frames [{pct:3}%]");
                let _ = std::io::stderr().flush();
            }
        },
    )
    .with_context(|| format!("recording into {} failed", a.out.display()))?;
    eprintln!();
    let bytes: u64 = summary
        .files
        .iter()
        .filter_map(|f| std::fs::metadata(Path::new(&a.out).join(f)).ok())
        .filter(|m| m.is_file())
        .map(|m| m.len())
        .sum();
    eprintln!(
        "{} frames in {:.1} s ({:.1} frames/s on {threads} threads); {:.1} MB in {}",
        summary.frames,
        summary.seconds,
        summary.frames as f64 / summary.seconds.max(1e-9),
        bytes as f64 / 1e6,
        a.out.display()
    );
    for f in &summary.files {
        println!("{}", a.out.join(f).display());
    }
    Ok(())
}
