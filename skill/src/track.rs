//! `tend track` and `tend locate`: the tracker on its own, for checking a recording or a template.

use crate::source;
use anyhow::{Context, Result, bail};
use siamese_tracker::{
    Gray, NccConfig, NccTracker, Rect, SiamRpnConfig, SiamRpnModel, SiamRpnTracker, TrackState,
    Tracker,
};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Options of `tend track`.
#[derive(clap::Args)]
pub struct Args {
    /// A folder of images (sorted by name) or a video file.
    #[arg(long)]
    pub frames: PathBuf,
    /// The target's box in the first frame: x,y,w,h (pixels, top-left origin).
    #[arg(long)]
    pub init: String,
    /// Output file (default: standard output): one `x,y,w,h,score` line per frame.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Frame rate of an image folder.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Which tracker: `ncc` (normalised correlation) or `siamrpn` (the Siamese RPN).
    #[arg(long, default_value = "ncc")]
    pub tracker: TrackerKind,
    /// A folder with other SiamRPN graphs and card (default: the bundled model).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

/// The trackers `tend track` and the pipeline can run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackerKind {
    /// Normalised cross-correlation with re-detection.
    #[default]
    Ncc,
    /// The Siamese RPN (seed 002 §3.1) with re-detection.
    Siamrpn,
}

/// A tracker of `kind`; `model` replaces the bundled SiamRPN graphs.
pub fn make_tracker(
    kind: TrackerKind,
    model: Option<&std::path::Path>,
    ncc: NccConfig,
) -> Result<Box<dyn Tracker>> {
    Ok(match kind {
        TrackerKind::Ncc => Box::new(NccTracker::new(ncc)),
        TrackerKind::Siamrpn => {
            let m = match model {
                Some(dir) => SiamRpnModel::load_dir(dir)
                    .with_context(|| format!("--model {}", dir.display()))?,
                None => SiamRpnModel::bundled()?,
            };
            Box::new(SiamRpnTracker::new(m, SiamRpnConfig::default(), ncc))
        }
    })
}

/// Parses `x,y,w,h`; `what` names the option in errors.
pub fn parse_box(s: &str, what: &str) -> Result<Rect> {
    let v: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{what} {s:?}: give four numbers x,y,w,h"))?;
    if v.len() != 4 {
        bail!("{what} {s:?}: give four numbers x,y,w,h, not {}", v.len());
    }
    if !(v[2] >= 2.0 && v[3] >= 2.0) || v.iter().any(|x| !x.is_finite()) {
        bail!("{what} {s:?}: the width and height must be at least 2 pixels");
    }
    Ok(Rect::new(v[0], v[1], v[2], v[3]))
}

/// The gray copy the tracker works on.
pub fn gray(img: &image::RgbImage) -> Gray {
    Gray::from_rgb8(img.width(), img.height(), img.as_raw())
}

/// Runs the tracker over a recording.
pub fn run(a: Args) -> Result<()> {
    let init = parse_box(&a.init, "--init")?;
    let mut src = source::open(&a.frames, a.fps)?;
    let mut out: Box<dyn Write> = match &a.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("cannot write {}", p.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(crate::Stdout)),
    };
    let mut tracker = make_tracker(a.tracker, a.model.as_deref(), NccConfig::default())?;
    let mut n = 0usize;
    let mut busy = 0f64;
    while let Some(frame) = src.next_frame() {
        let frame = frame?;
        let g = frame.pixels.gray_binned(1);
        let t0 = Instant::now();
        let (r, score) = if n == 0 {
            if init.visible_share(g.width as f32, g.height as f32) < 0.5 {
                bail!(
                    "--init {}: the box is mostly outside the {}x{} frame",
                    a.init,
                    g.width,
                    g.height
                );
            }
            tracker.init(&g, init);
            (init, 1.0)
        } else {
            let mut t = tracker.update(&g);
            if t.state == TrackState::Lost {
                t = tracker.redetect(&g).unwrap_or(t);
            }
            if t.state == TrackState::Lost {
                (Rect::new(0.0, 0.0, 0.0, 0.0), 0.0)
            } else {
                (t.rect, t.score)
            }
        };
        if n > 0 {
            busy += t0.elapsed().as_secs_f64();
        }
        writeln!(
            out,
            "{:.1},{:.1},{:.1},{:.1},{:.3}",
            r.x, r.y, r.w, r.h, score
        )?;
        n += 1;
    }
    out.flush()?;
    if n == 0 {
        bail!("{}: no frames", a.frames.display());
    }
    eprintln!(
        "{n} frames, {:.1} tracked frames/s",
        (n - 1) as f64 / busy.max(1e-9)
    );
    Ok(())
}

/// Options of `tend locate`.
#[derive(clap::Args)]
pub struct LocateArgs {
    /// The template image (a crop of the target, e.g. from `tend setup`).
    #[arg(long, required_unless_present = "setup", conflicts_with = "setup")]
    pub template: Option<PathBuf>,
    /// A set-up frame instead of a template: the target is its --box, and places in it that
    /// look like the target (look-alike machines beside it) are learnt as what not to find.
    #[arg(long, requires = "target_box")]
    pub setup: Option<PathBuf>,
    /// The target's box x,y,w,h in the --setup frame.
    #[arg(long = "box", requires = "setup")]
    pub target_box: Option<String>,
    /// The frame to search.
    pub frame: PathBuf,
    /// JSON instead of `x,y,w,h,score`.
    #[arg(long)]
    pub json: bool,
}

/// The least correlation with the target's template for a place of the set-up frame to count
/// as a look-alike.
pub const LOOK_ALIKE_MIN: f32 = 0.5;
/// Look-alikes learnt from a set-up frame, at most.
pub const LOOK_ALIKES_MAX: usize = 4;

/// Finds a template anywhere in a frame (global search over a scale pyramid). Prints the best
/// box and score; exits non-zero when nothing matches well enough.
pub fn locate(a: LocateArgs) -> Result<bool> {
    let open = |p: &std::path::Path, what: &str| -> Result<image::RgbImage> {
        Ok(image::open(p)
            .with_context(|| format!("{what} {}: not a readable image", p.display()))?
            .to_rgb8())
    };
    let f = open(&a.frame, "FRAME")?;
    let mut tracker = NccTracker::new(NccConfig::default());
    let mut look_alikes: Vec<Rect> = Vec::new();
    match (&a.template, &a.setup, &a.target_box) {
        (Some(path), _, _) => {
            let t = open(path, "--template")?;
            if t.width() < 4 || t.height() < 4 {
                bail!(
                    "--template {}: at least 4x4 pixels are needed",
                    path.display()
                );
            }
            let tg = gray(&t);
            tracker.init(&tg, Rect::new(0.0, 0.0, tg.width as f32, tg.height as f32));
        }
        (None, Some(path), Some(b)) => {
            let s = open(path, "--setup")?;
            let r = parse_box(b, "--box")?;
            let clamped = r.clamped(s.width() as f32, s.height() as f32);
            if clamped.w < 4.0 || clamped.h < 4.0 {
                bail!(
                    "--box {b}: it must lie in the --setup frame ({}x{}) and be at least 4x4 pixels",
                    s.width(),
                    s.height()
                );
            }
            let sg = gray(&s);
            tracker.init(&sg, clamped);
            let found = tracker.find_look_alikes(&sg, clamped, LOOK_ALIKE_MIN, LOOK_ALIKES_MAX);
            look_alikes = found.iter().map(|(_, r)| *r).collect();
            let crops: Vec<Gray> = look_alikes.iter().map(|r| sg.window(*r)).collect();
            tracker.set_look_alikes(&crops);
        }
        _ => bail!("give --template IMAGE, or --setup FRAME --box x,y,w,h"),
    }
    let found = tracker.redetect(&gray(&f));
    let boxes: Vec<[f32; 4]> = look_alikes.iter().map(|r| [r.x, r.y, r.w, r.h]).collect();
    match (found, a.json) {
        (Some(t), true) => println!(
            "{}",
            serde_json::json!({"found": true, "box": [t.rect.x, t.rect.y, t.rect.w, t.rect.h], "score": t.score, "look_alikes": boxes})
        ),
        (Some(t), false) => println!(
            "{:.1},{:.1},{:.1},{:.1},{:.3}",
            t.rect.x, t.rect.y, t.rect.w, t.rect.h, t.score
        ),
        (None, true) => println!("{}", serde_json::json!({"found": false})),
        (None, false) => eprintln!(
            "{}: the template was not found (no match scored 0.6 or more)",
            a.frame.display()
        ),
    }
    Ok(found.is_some())
}
