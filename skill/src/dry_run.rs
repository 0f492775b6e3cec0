//! `tend dry-run`: the whole pipeline over a recording, with a progress bar, a state timeline,
//! events as JSONL and an annotated video, before any arm acts on what tend says.

use crate::config::{CellConfig, SourceConfig};
use crate::hub::{Hub, Snapshot};
use crate::pipeline::{self, CellSetup, FrameObserver, FrameResult, Options};
use crate::source::{self, Frame};
use anyhow::{Context, Result, bail};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// Options of `tend dry-run`.
#[derive(clap::Args)]
pub struct Args {
    /// The recording (image folder or video); default: the cell config's source, or the
    /// bundled demo recording.
    pub video: Option<PathBuf>,
    /// The cell config (default: the bundled demo cell, examples/cells/demo/cell.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write every state change as one JSON object per line.
    #[arg(long)]
    pub events: Option<PathBuf>,
    /// Write what the reader made of every frame it read (the frame's own state, why it is
    /// UNKNOWN, the lines with boxes) as one JSON object per line.
    #[arg(long)]
    pub readings: Option<PathBuf>,
    /// Write what the trackers made of every frame (the phase, the machine's and the screen's
    /// boxes with their scores, why the frame was not read) as one JSON object per line. A
    /// frame sent to the reader has no reason (with --latest a newer frame may replace it, and
    /// a blurred one is then only counted).
    #[arg(long)]
    pub tracks: Option<PathBuf>,
    /// Write an annotated video (boxes, lines read, state) through ffmpeg (.mp4, .mkv, .avi).
    #[arg(long)]
    pub annotate: Option<PathBuf>,
    /// One JSON object at the end (frames, speed, events) instead of the text timeline.
    #[arg(long)]
    pub json: bool,
    /// Read the newest frame each time the reader is free, as a live camera would be read,
    /// instead of every readable frame (the default: reproducible, and what the recording
    /// shows). Faster than real time, this reads fewer frames per second of video than live.
    #[arg(long)]
    pub latest: bool,
    /// Feed the recording at its own pace, as a live camera would (implies --latest): the
    /// timeline is then what the cell would have reported live, and the run takes as long as
    /// the recording.
    #[arg(long)]
    pub realtime: bool,
}

/// The bundled demo cell's config.
pub fn demo_config() -> PathBuf {
    let local = PathBuf::from("examples/cells/demo/cell.toml");
    if local.is_file() {
        return local;
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/cells/demo/cell.toml")
}

/// Loads the templates and vocabularies a config names.
pub fn cell_setup(cfg: &CellConfig) -> Result<CellSetup> {
    let load = |p: &Path, what: &str| -> Result<image::RgbImage> {
        Ok(image::open(p)
            .with_context(|| {
                format!(
                    "{}: cannot read the {what} template (run `tend setup` again)",
                    p.display()
                )
            })?
            .to_rgb8())
    };
    let user = cfg
        .table
        .contains_key("vocabulary")
        .then_some(cfg.file.as_path());
    Ok(CellSetup {
        machine_template: load(&cfg.machine_template, "machine")?,
        machine_look_alikes: cfg
            .machine_look_alikes
            .iter()
            .map(|p| load(p, "machine look-alike"))
            .collect::<Result<_>>()?,
        hmi_template: load(&cfg.hmi_template, "HMI")?,
        vocabularies: crate::vocab::load(&cfg.reader.controller, user)?,
        reader: cfg.reader.clone(),
        fusion: cfg.fusion,
        tracker: cfg.tracker.clone(),
    })
}

struct Observer {
    video: Option<Annotated>,
    /// Outputs that could not be written (`--annotate`, `--tracks`, `--events`, `--readings`):
    /// the run and its timeline go on without them (they are worth more than any one file), and
    /// the command fails at the end naming each.
    side_failed: Vec<String>,
    progress: Option<Progress>,
    /// `--tracks`: the file and its name (for errors).
    tracks: Option<(std::io::BufWriter<std::fs::File>, PathBuf)>,
}

/// One line of `--tracks`.
#[derive(serde::Serialize)]
struct TrackLine<'a> {
    frame: u64,
    time: f64,
    phase: crate::hub::Phase,
    machine: Option<crate::hub::TrackBox>,
    hmi: Option<crate::hub::TrackBox>,
    not_read: Option<&'a str>,
}

struct Progress {
    total: Option<usize>,
    started: std::time::Instant,
    last: std::time::Instant,
}

impl FrameObserver for Observer {
    fn frame(&mut self, frame: &Frame, r: &FrameResult, hub: &Hub) -> Result<()> {
        if let Some(v) = &mut self.video
            && let Err(e) = v.write(frame, r, &hub.snapshot())
        {
            // As a message, not an io error: a broken pipe to ffmpeg is no closed stdout.
            let why = format!("{e:#}");
            eprintln!("{why}; the run goes on without the video");
            if let Some(v) = self.video.take() {
                v.abandon();
            }
            self.side_failed.push(video_stopped(&why));
        }
        if let Some((w, path)) = &mut self.tracks {
            let line = TrackLine {
                frame: frame.index,
                time: frame.timestamp,
                phase: r.phase,
                machine: r.machine,
                hmi: r.hmi,
                not_read: r.not_read,
            };
            if let Err(e) = serde_json::to_writer(&mut *w, &line)
                .map_err(std::io::Error::from)
                .and_then(|()| w.write_all(b"\n"))
            {
                // The run goes on without the file, as without a video that failed.
                let why = format!("--tracks {}: cannot write ({e})", path.display());
                eprintln!("{why}; the run goes on without it");
                self.tracks = None;
                self.side_failed.push(why);
            }
        }
        if let Some(p) = &mut self.progress
            && p.last.elapsed().as_millis() >= 200
        {
            p.last = std::time::Instant::now();
            let speed = frame.timestamp / p.started.elapsed().as_secs_f64().max(1e-9);
            let n = frame.index as usize + 1;
            let bar = match p.total {
                Some(t) if t > 0 => {
                    let filled = (30 * n / t).min(30);
                    format!(
                        "[{}{}] {n}/{t}",
                        "=".repeat(filled),
                        " ".repeat(30 - filled)
                    )
                }
                _ => format!("{n} frames"),
            };
            eprint!(
                "\r{bar}  {:.1} s  {speed:.1}x real time  {}   ",
                frame.timestamp,
                hub.execution()
            );
        }
        Ok(())
    }
}

/// An ffmpeg process that encodes the annotated frames.
struct Annotated {
    path: PathBuf,
    child: Child,
    stdin: Option<ChildStdin>,
    size: (u32, u32),
}

impl Annotated {
    fn start(path: &Path, w: u32, h: u32, fps: f64) -> Result<Self> {
        let mut child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", "rgb24", "-s", &format!("{w}x{h}")])
            .args(["-r", &format!("{fps}"), "-i", "-"])
            .args([
                "-pix_fmt",
                "yuv420p",
                "-vf",
                "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            ])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| {
                format!(
                    "--annotate {}: cannot start ffmpeg (install it: apt install ffmpeg)",
                    path.display()
                )
            })?;
        let stdin = child.stdin.take();
        Ok(Annotated {
            path: path.to_path_buf(),
            child,
            stdin,
            size: (w, h),
        })
    }

    fn write(&mut self, frame: &Frame, r: &FrameResult, s: &Snapshot) -> Result<()> {
        let mut img = frame.pixels.clone().into_rgb();
        if img.dimensions() != self.size {
            img = image::imageops::resize(
                &img,
                self.size.0,
                self.size.1,
                image::imageops::FilterType::Triangle,
            );
        }
        crate::annotate::draw(&mut img, r, s);
        let stdin = self
            .stdin
            .as_mut()
            .context("the annotation encoder has ended")?;
        stdin.write_all(img.as_raw()).with_context(|| {
            format!(
                "--annotate {}: ffmpeg stopped taking frames (see its message above)",
                self.path.display()
            )
        })
    }

    /// Stops feeding ffmpeg after a failed write and reaps it.
    fn abandon(mut self) {
        drop(self.stdin.take());
        let _ = self.child.wait();
    }

    fn finish(mut self) -> Result<()> {
        drop(self.stdin.take());
        let st = self.child.wait()?;
        if !st.success() {
            bail!("--annotate {}: ffmpeg failed ({st})", self.path.display());
        }
        Ok(())
    }
}

/// The failure of the annotated video, for the end of the run.
fn video_stopped(why: &str) -> String {
    format!("{why}\nthe video stops there; the timeline and the other files do not")
}

/// Writes each item as one JSON line.
fn write_lines<T: serde::Serialize>(w: &mut impl Write, items: &[T]) -> Result<()> {
    for item in items {
        serde_json::to_writer(&mut *w, item)?;
        w.write_all(b"\n")?;
    }
    w.flush()?;
    Ok(())
}

/// Runs the dry run.
pub fn run(a: Args) -> Result<()> {
    let config = a.config.clone().unwrap_or_else(demo_config);
    let cfg = CellConfig::load(&config)?;
    let video = match (&a.video, &cfg.source) {
        (Some(v), _) => v.clone(),
        (None, Some(SourceConfig::Path(p))) => p.clone(),
        (None, Some(SourceConfig::Url(u))) => bail!(
            "{}: the source is a live stream ({u}); a dry run needs a recording: give VIDEO",
            config.display()
        ),
        (None, None) => bail!(
            "{}: no [source] path; give the recording as VIDEO",
            config.display()
        ),
    };
    let setup = cell_setup(&cfg)?;
    let mut src = source::open(&video, cfg.fps)?;
    if a.realtime {
        src = Box::new(source::Paced::new(src));
    }
    let reader = hmi_reader::Reader::bundled().context("loading the bundled recogniser")?;
    let hub = Hub::new(cfg.name.clone(), Vec::new());
    let mut events_out = match &a.events {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p)
                .with_context(|| format!("--events {}: cannot create the file", p.display()))?,
        )),
        None => None,
    };
    let mut readings_out = match &a.readings {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p)
                .with_context(|| format!("--readings {}: cannot create the file", p.display()))?,
        )),
        None => None,
    };
    let video_out = match &a.annotate {
        Some(p) => {
            // Before the run, not after it: ffmpeg would only say so at the first frame.
            let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
            if let Some(d) = dir.filter(|d| !d.is_dir()) {
                bail!(
                    "--annotate {}: the folder {} does not exist; create it or write the video elsewhere",
                    p.display(),
                    d.display()
                );
            }
            // The size of the first frame decides; peek by opening the source a second time.
            let mut probe = source::open(&video, cfg.fps)?;
            let first = probe
                .next_frame()
                .with_context(|| format!("{}: no frames", video.display()))??;
            let fps = src.fps().or(cfg.fps).unwrap_or(30.0);
            Some(Annotated::start(
                p,
                first.pixels.width(),
                first.pixels.height(),
                fps,
            )?)
        }
        None => None,
    };
    let tracks = match &a.tracks {
        Some(p) => Some((
            std::io::BufWriter::new(
                std::fs::File::create(p)
                    .with_context(|| format!("--tracks {}: cannot create the file", p.display()))?,
            ),
            p.clone(),
        )),
        None => None,
    };
    let mut observer = Observer {
        tracks,
        video: video_out,
        side_failed: Vec::new(),
        progress: std::io::stderr().is_terminal().then(|| Progress {
            total: src.len_hint(),
            started: std::time::Instant::now(),
            last: std::time::Instant::now(),
        }),
    };
    let opts = Options {
        read_all: !(a.latest || a.realtime),
        hub_frame_every: 0.0,
        keep_readings: readings_out.is_some(),
    };
    let summary = pipeline::run(
        src.as_mut(),
        &setup,
        reader,
        hub.clone(),
        opts,
        None,
        &mut observer,
    )?;
    if observer.progress.is_some() {
        eprintln!();
    }
    if let Some(v) = observer.video.take()
        && let Err(e) = v.finish()
    {
        observer.side_failed.push(video_stopped(&format!("{e:#}")));
    }
    if let Some((mut w, p)) = observer.tracks.take()
        && let Err(e) = w.flush()
    {
        observer
            .side_failed
            .push(format!("--tracks {}: cannot write ({e})", p.display()));
    }
    // A file that cannot be written does not keep the timeline below from being printed.
    if let (Some(w), Some(p)) = (&mut events_out, &a.events)
        && let Err(e) = write_lines(w, &summary.events)
    {
        observer
            .side_failed
            .push(format!("--events {}: cannot write ({e:#})", p.display()));
    }
    if let (Some(w), Some(p)) = (&mut readings_out, &a.readings)
        && let Err(e) = write_lines(w, &summary.readings)
    {
        observer
            .side_failed
            .push(format!("--readings {}: cannot write ({e:#})", p.display()));
    }
    let counters = hub.snapshot().counters;
    let speed = summary.source_seconds / summary.wall_seconds.max(1e-9);
    if a.json {
        let out = serde_json::json!({
            "video": video,
            "config": config,
            "frames": summary.frames,
            "source_seconds": summary.source_seconds,
            "wall_seconds": summary.wall_seconds,
            "speed": speed,
            "counters": counters,
            "source_error": summary.source_error,
            "settled_controller": summary.settled_controller.as_ref().map(|(family, frame)| {
                serde_json::json!({ "family": family, "after_frame": frame })
            }),
            "timeline": summary.events.iter().map(|e| serde_json::json!({
                "time": e.state.timestamp,
                "seq": e.seq,
                "previous": e.previous,
                "execution": e.state.execution,
                "confidence": e.state.confidence,
                "program": e.state.fields.program,
                "alarms": e.state.fields.alarms,
                "evidence": e.state.evidence.lines,
            })).collect::<Vec<_>>(),
        });
        println!("{out}");
    } else {
        println!(
            "{}: {} frames, {:.1} s of video in {:.1} s ({speed:.1}x real time); {} read, {} not read (screen not in view, small, blurred or uncertain), {} dropped while the reader was busy",
            video.display(),
            summary.frames,
            summary.source_seconds,
            summary.wall_seconds,
            counters.read,
            counters
                .frames
                .saturating_sub(counters.read + counters.dropped),
            counters.dropped
        );
        if let Some((family, frame)) = &summary.settled_controller {
            println!(
                "controller: {family} (auto; the frames after frame {frame} were read with its words alone; set [reader] controller in the config to choose it yourself)"
            );
        }
        println!("state timeline:");
        for e in &summary.events {
            let mut line = format!(
                "{:>8.2} s  {:<17} (was {}, confidence {:.2})",
                e.state.timestamp,
                e.state.execution.as_str(),
                e.previous,
                e.state.confidence
            );
            if let Some(p) = &e.state.fields.program {
                line.push_str(&format!("  program {p}"));
            }
            for al in &e.state.fields.alarms {
                line.push_str(&format!(
                    "  alarm {} {}",
                    al.code.as_deref().unwrap_or(""),
                    al.text
                ));
            }
            if let Some(l) = e.state.evidence.lines.first() {
                line.push_str(&format!("  from {l:?}"));
            }
            println!("{line}");
        }
    }
    // A video cut short is read up to the cut and reported above; the run still fails, so
    // that a script sees the recording was not read to its end. So does one whose annotated
    // video could not be written.
    let mut problems = observer.side_failed;
    if let Some(e) = &summary.source_error {
        problems.push(format!(
            "{e}\nthe run stopped there: its timeline and the files it wrote cover the {} frame{} ({:.1} s) before it",
            summary.frames,
            if summary.frames == 1 { "" } else { "s" },
            summary.source_seconds
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        bail!("{}", problems.join("\n"))
    }
}
