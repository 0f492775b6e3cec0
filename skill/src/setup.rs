//! `tend setup`: takes the machine and HMI templates from a frame and writes the cell config.

use crate::source;
use crate::track::{LOOK_ALIKE_MIN, LOOK_ALIKES_MAX, parse_box};
use anyhow::{Context, Result, bail};
use image::RgbImage;
use siamese_tracker::{NccConfig, NccTracker, Rect, Tracker};
use std::path::{Path, PathBuf};

/// Options of `tend setup`.
#[derive(clap::Args)]
pub struct Args {
    /// The setup frame: an image, or a recording (with --at).
    #[arg(long)]
    pub frame: PathBuf,
    /// Seconds into the recording for the setup frame.
    #[arg(long, default_value_t = 0.0)]
    pub at: f64,
    /// The machine's box in the frame: x,y,w,h.
    #[arg(long)]
    pub machine: String,
    /// The HMI screen's box: x,y,w,h (in the --hmi-at frame when given).
    #[arg(long)]
    pub hmi: String,
    /// Take the HMI template from another moment of the recording (seconds): the pose the arm
    /// reads from, where the screen is large.
    #[arg(long)]
    pub hmi_at: Option<f64>,
    /// Controller vocabulary: auto, fanuc, haas, siemens, heidenhain, mazak, linuxcnc, dro.
    #[arg(long, default_value = "auto")]
    pub vocabulary: String,
    /// The cell's name.
    #[arg(long, default_value = "cell")]
    pub name: String,
    /// The frame source the service will read: a path (relative to the config) or a URL.
    #[arg(long)]
    pub source: Option<String>,
    /// Folder for the config and templates.
    #[arg(long, default_value = "cell")]
    pub out: PathBuf,
}

fn frame_at(path: &Path, at: f64) -> Result<RgbImage> {
    let is_image = path.extension().is_some_and(|e| {
        source::IMAGE_EXTENSIONS
            .iter()
            .any(|x| e.eq_ignore_ascii_case(x))
    });
    if is_image {
        return Ok(image::open(path)
            .with_context(|| format!("--frame {}: not a readable image", path.display()))?
            .to_rgb8());
    }
    let mut src = source::open(path, None)?;
    let mut last = None;
    while let Some(f) = src.next_frame() {
        let f = f?;
        if f.timestamp + 1e-6 >= at {
            return Ok(f.pixels.into_rgb());
        }
        last = Some(f.timestamp);
    }
    bail!(
        "{}: no frame at {at} s (the recording ends at {:.2} s)",
        path.display(),
        last.unwrap_or(0.0)
    )
}

fn crop(img: &RgbImage, r: Rect, what: &str) -> Result<RgbImage> {
    let (w, h) = img.dimensions();
    if r.x < 0.0 || r.y < 0.0 || r.x + r.w > w as f32 + 0.5 || r.y + r.h > h as f32 + 0.5 {
        bail!(
            "{what} {},{},{},{} reaches outside the {w}x{h} frame: give a box inside it",
            r.x,
            r.y,
            r.w,
            r.h
        );
    }
    let r = r.clamped(w as f32, h as f32);
    Ok(image::imageops::crop_imm(
        img,
        r.x.round() as u32,
        r.y.round() as u32,
        (r.w.round() as u32).max(2),
        (r.h.round() as u32).max(2),
    )
    .to_image())
}

/// Writes the templates and the config; prints the config's path.
pub fn run(a: Args) -> Result<()> {
    // Checked before anything is written: a config that would not load is no setup.
    if !crate::config::valid_cell_name(&a.name) {
        anyhow::bail!("--name {:?}: {}", a.name, crate::config::CELL_NAME_RULE);
    }
    let machine = parse_box(&a.machine, "--machine")?;
    let hmi = parse_box(&a.hmi, "--hmi")?;
    crate::vocab::load(&a.vocabulary, None)
        .with_context(|| format!("--vocabulary {}", a.vocabulary))?;
    let frame = frame_at(&a.frame, a.at)?;
    let hmi_frame = match a.hmi_at {
        Some(t) => frame_at(&a.frame, t)?,
        None => frame.clone(),
    };
    let m = crop(&frame, machine, "--machine")?;
    let h = crop(&hmi_frame, hmi, "--hmi")?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("--out {}: cannot create the folder", a.out.display()))?;
    m.save(a.out.join("machine.png"))
        .with_context(|| format!("writing {}", a.out.join("machine.png").display()))?;
    h.save(a.out.join("hmi.png"))
        .with_context(|| format!("writing {}", a.out.join("hmi.png").display()))?;
    let look_alikes = save_look_alikes(&frame, machine, &a.out)?;
    if !look_alikes.is_empty() {
        eprintln!(
            "{} look-alike(s) of the machine in the set-up frame ({}): the search will not take them for it. \
             If one is the machine itself, delete it from [templates] machine_look_alikes.",
            look_alikes.len(),
            look_alikes.join(", ")
        );
    }
    let look_alikes_line = if look_alikes.is_empty() {
        String::new()
    } else {
        let names: Vec<String> = look_alikes.iter().map(|n| toml_str(n)).collect();
        format!("machine_look_alikes = [{}]\n", names.join(", "))
    };
    let source = match &a.source {
        Some(s) if s.contains("://") => format!("[source]\nurl = {}\n", toml_str(s)),
        Some(s) => format!("[source]\npath = {}\n", toml_str(s)),
        None => String::new(),
    };
    let text = format!(
        "# Written by `tend setup` from {frame}{at}.\n[cell]\nname = {name}\n\n{source}\n[templates]\nmachine = \"machine.png\"\nhmi = \"hmi.png\"\n{look_alikes_line}\n[reader]\ncontroller = {voc}\n",
        frame = a.frame.display(),
        at = if a.at > 0.0 || a.hmi_at.is_some() {
            format!(
                " (machine at {} s, HMI at {} s)",
                a.at,
                a.hmi_at.unwrap_or(a.at)
            )
        } else {
            String::new()
        },
        name = toml_str(&a.name),
        voc = toml_str(&a.vocabulary),
    );
    let file = a.out.join("cell.toml");
    // Check what was written the way `tend serve` will load it.
    crate::config::CellConfig::parse(&text, &file)?;
    std::fs::write(&file, text).with_context(|| format!("writing {}", file.display()))?;
    println!("{}", file.display());
    Ok(())
}

/// Machines in the set-up frame that look like the tended one, saved beside its template as
/// `machine_look_alike_N.png`; returns the file names.
fn save_look_alikes(frame: &RgbImage, machine: Rect, out: &Path) -> Result<Vec<String>> {
    let g = crate::track::gray(frame);
    let mut t = NccTracker::new(NccConfig::default());
    let machine = machine.clamped(frame.width() as f32, frame.height() as f32);
    t.init(&g, machine);
    let mut names = Vec::new();
    for (i, (_, r)) in t
        .find_look_alikes(&g, machine, LOOK_ALIKE_MIN, LOOK_ALIKES_MAX)
        .into_iter()
        .enumerate()
    {
        let img = crop(
            frame,
            r.clamped(frame.width() as f32, frame.height() as f32),
            "a look-alike",
        )?;
        let name = format!("machine_look_alike_{}.png", i + 1);
        img.save(out.join(&name))
            .with_context(|| format!("writing {}", out.join(&name).display()))?;
        names.push(name);
    }
    Ok(names)
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}
