//! The per-frame pipeline: SEARCH (global re-detection of the machine and its HMI from their
//! templates) → TRACK both → READ the HMI when it is big, sharp and still enough → FUSE → REPORT
//! through the hub; back to SEARCH when both are lost.
//!
//! Tracking runs on the caller's thread, reading and fusion on a thread of their own, so the
//! camera never waits for OCR: the queue between them holds at most one frame to read (a newer
//! one replaces it, counted as dropped) plus markers for frames that could not be read, which
//! are tiny and kept in order. `read_all` makes the queue block instead, for reproducible dry
//! runs that read every readable frame.

use crate::fusion::{Fuser, FusionConfig, Observation};
use crate::hub::{FrameView, Hub, LineSeen, Phase, TrackBox};
use crate::source::{Frame, FrameSource};
use anyhow::{Context, Result, anyhow};
use hmi_reader::vocab::Vocabulary;
use hmi_reader::{HmiReading, ReadOptions, Reader, Rectify};
use image::RgbImage;
use machine_state::StatusEvent;
use siamese_tracker::{Gray, NccConfig, Rect, TrackState, Tracker};
use skill::pixels::Pixels;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

/// What the pipeline needs to know about the cell.
pub struct CellSetup {
    /// The machine's template (a crop of a setup frame).
    pub machine_template: RgbImage,
    /// Crops of machines that look like it (the search must not take them for it).
    pub machine_look_alikes: Vec<RgbImage>,
    /// The HMI's template.
    pub hmi_template: RgbImage,
    /// Controller vocabularies.
    pub vocabularies: Vec<Vocabulary>,
    /// Reading thresholds.
    pub reader: crate::config::ReaderConfig,
    /// Fusion.
    pub fusion: FusionConfig,
    /// The tracker.
    pub tracker: crate::config::TrackerConfig,
}

/// How to run.
#[derive(Clone, Copy, Debug, Default)]
pub struct Options {
    /// Read every readable frame (the tracker waits for the reader) instead of the newest.
    pub read_all: bool,
    /// Encode the annotated frame for the hub (the status page) at most this often, seconds of
    /// source time (0: never).
    pub hub_frame_every: f64,
    /// Keep what the reader made of every frame it read ([`Summary::readings`]).
    pub keep_readings: bool,
}

/// What the reader made of one frame (kept with [`Options::keep_readings`]).
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrameReading {
    /// Frame index.
    pub frame: u64,
    /// Source time, seconds.
    pub time: f64,
    /// The execution state this frame alone says (before fusion).
    pub execution: machine_state::Execution,
    /// Its confidence.
    pub confidence: f32,
    /// The controller family whose words the frame was read with (the best fit when the cell
    /// says `controller = "auto"`).
    pub controller: String,
    /// Why it is UNKNOWN, when it is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unknown_because: Option<String>,
    /// Whether its state word also names other kinds of stop and the frame found no block to
    /// tell which (AXIS's `Paused`): fusion counts it UNKNOWN unless frames around it did.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub ambiguous: bool,
    /// The block being run, when this frame found it (by the header's sequence number or the
    /// listing's bar): what tells the kinds of stop apart.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub block: Option<String>,
    /// The frame region that was read (the tracked screen box with its margin), `[x, y, w,
    /// h]` in frame pixels: a line missing from `lines` may simply lie outside it.
    pub region: [f32; 4],
    /// The screen's corners (top left, top right, bottom right, bottom left) in frame pixels,
    /// when the reader found them in the region or carried them over from an earlier frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub screen: Option<[(f32, f32); 4]>,
    /// Whether those corners were carried over: this frame showed no outline of its screen, and
    /// its layout's regions were placed where an earlier frame found the screen in its box.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub screen_carried: bool,
    /// The lines read, in frame pixels.
    pub lines: Vec<LineSeen>,
}

/// What happened to one frame, for annotation and progress.
pub struct FrameResult {
    /// The phase after the frame.
    pub phase: Phase,
    /// The machine's box when tracked.
    pub machine: Option<TrackBox>,
    /// The HMI's box when tracked.
    pub hmi: Option<TrackBox>,
    /// Why the frame was not sent to the reader, if it was not.
    pub not_read: Option<&'static str>,
}

/// Something that wants to know about each frame (the annotated video, a progress bar).
pub trait FrameObserver {
    /// Called after tracking each frame, with the state as fused so far.
    fn frame(&mut self, frame: &Frame, result: &FrameResult, hub: &Hub) -> Result<()>;
}

/// A source of the arm's TCP speed (the Dobot feedback), mm/s.
pub trait ArmSpeed: Send {
    /// The newest speed, if known.
    fn tcp_speed(&self) -> Option<f64>;
}

/// A frame's job for the reader thread.
enum Job {
    Read {
        frame: u64,
        timestamp: f64,
        screen: Screen,
    },
    Unreadable {
        frame: u64,
        timestamp: f64,
    },
    /// The source failed after the frame at `timestamp`.
    SourceLost {
        timestamp: f64,
    },
}

/// The screen of a read job.
enum Screen {
    /// Cut out, checked for blur and sized by the tracking thread (when every frame is read, so
    /// that the frame's result can say it was blurred): the crop, its top-left corner in the
    /// frame and frame pixels per crop pixel.
    Crop(RgbImage, (f32, f32), f32),
    /// The frame and where its screen is, for the reader to cut out (latest frame wins: a
    /// frame replaced before the reader gets to it then costs the tracking thread nothing).
    Frame(Pixels, Rect),
}

struct Queue {
    jobs: Mutex<(VecDeque<Job>, bool)>,
    cv: Condvar,
}

impl Queue {
    /// Adds a job; a read job replaces a read job still waiting (latest frame wins) unless
    /// `block`, where it waits for the reader instead. Returns how many jobs were dropped.
    fn push(&self, job: Job, block: bool) -> u64 {
        let mut g = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
        let mut dropped = 0;
        if matches!(job, Job::Read { .. }) {
            if block {
                while g.0.iter().any(|j| matches!(j, Job::Read { .. })) {
                    g = self.cv.wait(g).unwrap_or_else(|p| p.into_inner());
                }
            } else {
                let before = g.0.len();
                g.0.retain(|j| !matches!(j, Job::Read { .. }));
                dropped = (before - g.0.len()) as u64;
            }
        }
        g.0.push_back(job);
        self.cv.notify_all();
        dropped
    }

    fn pop(&self) -> Option<Job> {
        let mut g = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if let Some(j) = g.0.pop_front() {
                self.cv.notify_all();
                return Some(j);
            }
            if g.1 {
                return None;
            }
            g = self.cv.wait(g).unwrap_or_else(|p| p.into_inner());
        }
    }

    fn close(&self) {
        let mut g = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
        g.1 = true;
        self.cv.notify_all();
    }
}

/// Totals of a run.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    /// Frames taken from the source.
    pub frames: u64,
    /// Seconds of source time covered.
    pub source_seconds: f64,
    /// Wall-clock seconds the run took.
    pub wall_seconds: f64,
    /// Events emitted.
    pub events: Vec<StatusEvent>,
    /// Every frame's reading, in order (with [`Options::keep_readings`]; empty otherwise).
    pub readings: Vec<FrameReading>,
    /// The controller family a cell set up with `controller = "auto"` settled on, and the
    /// frame whose reading settled it: the frames after it were read with that family's words
    /// alone ([`ControllerChoice`]).
    pub settled_controller: Option<(String, u64)>,
    /// Why the source stopped before its end (a video cut short, a frame that does not
    /// decode), when it did: the run then covers the frames before, and says so.
    pub source_error: Option<String>,
}

/// Sharpness of a gray crop: variance of its 4-neighbour Laplacian (values 0..1).
pub fn sharpness(g: &Gray) -> f32 {
    let w = g.width as usize;
    let h = g.height as usize;
    if w < 3 || h < 3 {
        return 0.0;
    }
    let mut sum = 0f64;
    let mut sq = 0f64;
    let mut n = 0f64;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let c = g.data[y * w + x];
            let l = g.data[y * w + x - 1]
                + g.data[y * w + x + 1]
                + g.data[(y - 1) * w + x]
                + g.data[(y + 1) * w + x]
                - 4.0 * c;
            sum += l as f64;
            sq += (l * l) as f64;
            n += 1.0;
        }
    }
    let mean = sum / n;
    (sq / n - mean * mean) as f32
}

use crate::track::gray as gray_of;

fn to_box(t: &siamese_tracker::Track) -> TrackBox {
    TrackBox {
        rect: [t.rect.x, t.rect.y, t.rect.w, t.rect.h],
        score: t.score,
    }
}

/// The two trackers and the search/track state machine.
pub struct Trackers {
    machine: Box<dyn Tracker>,
    hmi: Box<dyn Tracker>,
    phase: Phase,
    since_search: u32,
    /// Frames since the tracked screen was last checked against a whole-frame search.
    since_check: u32,
}

/// A tracked screen that looks less than this like its set-up template is checked against a
/// whole-frame search every [`RECHECK_EVERY`] frames: a re-detection that locked onto a part
/// of the screen (a panel looks like the whole at a smaller size) or a neighbour is otherwise
/// tracked steadily, and the reader reads the wrong region for seconds.
const RECHECK_BELOW: f32 = 0.85;
/// Frames between such checks (a search costs about ten tracking steps).
const RECHECK_EVERY: u32 = 10;
/// How much more like the template the searched place must look to replace the tracked one.
const RECHECK_MARGIN: f32 = 0.08;

impl Trackers {
    /// Trackers that know the templates; they start in SEARCH.
    pub fn new(
        machine_template: &RgbImage,
        machine_look_alikes: &[RgbImage],
        hmi_template: &RgbImage,
        choice: &crate::config::TrackerConfig,
    ) -> Result<Self> {
        let model = choice.model.as_deref();
        let mut machine = crate::track::make_tracker(choice.machine, model, NccConfig::default())?;
        let mut hmi = crate::track::make_tracker(
            choice.hmi,
            model,
            NccConfig {
                // The screen's content changes with the state; its frame and layout do not.
                update_rate: 0.04,
                ..NccConfig::default()
            },
        )?;
        for (t, img) in [(&mut machine, machine_template), (&mut hmi, hmi_template)] {
            let g = gray_of(img);
            t.init(&g, Rect::new(0.0, 0.0, g.width as f32, g.height as f32));
        }
        machine.set_look_alikes(&machine_look_alikes.iter().map(gray_of).collect::<Vec<_>>());
        // Nothing is tracked until the first search finds it.
        Ok(Trackers {
            machine,
            hmi,
            phase: Phase::Search,
            since_search: u32::MAX,
            since_check: 0,
        })
    }

    /// One frame: (machine, hmi) when tracked. A screen box narrower than `min_read_width`
    /// (pixels of `g`) is too small to read, and is then checked against a whole-frame search
    /// like one that looks little like its template.
    pub fn step(
        &mut self,
        g: &Gray,
        min_read_width: f32,
    ) -> (
        Option<siamese_tracker::Track>,
        Option<siamese_tracker::Track>,
    ) {
        let ok = |t: siamese_tracker::Track| (t.state != TrackState::Lost).then_some(t);
        // A lost tracker is searched for only every few frames; it counts the others too.
        for t in [&mut self.machine, &mut self.hmi] {
            if t.state() == TrackState::Lost {
                t.skip_frame();
            }
        }
        match self.phase {
            Phase::Search => {
                // A global search costs ~10 tracking steps: every third frame while nothing
                // is found.
                self.since_search = self.since_search.saturating_add(1);
                if self.since_search < 3 {
                    return (None, None);
                }
                self.since_search = 0;
                let hmi = self.hmi.redetect(g);
                let machine = self.machine.redetect(g);
                if hmi.is_some() || machine.is_some() {
                    self.phase = Phase::Track;
                }
                (machine, hmi)
            }
            Phase::Track => {
                let m = (self.machine.state() != TrackState::Lost)
                    .then(|| self.machine.update(g))
                    .and_then(ok);
                let mut h = (self.hmi.state() != TrackState::Lost)
                    .then(|| self.hmi.update(g))
                    .and_then(ok);
                self.since_search = self.since_search.saturating_add(1);
                // The machine is in view but its screen is lost: look for the screen now and
                // then (the arm may be turning towards it).
                if h.is_none() && m.is_some() && self.since_search >= 4 {
                    self.since_search = 0;
                    h = self.hmi.redetect(g);
                }
                self.since_check = self.since_check.saturating_add(1);
                // A screen tracked too small to read: the camera may have come up to it faster
                // than the tracker's size follows (a part of the screen then looks like the
                // whole at the old size), and a box that is not read may as well be searched.
                let unreadable = h.as_ref().is_some_and(|t| t.rect.w < min_read_width);
                if h.is_some()
                    && (self.hmi.likeness() < RECHECK_BELOW || unreadable)
                    && self.since_check >= RECHECK_EVERY
                {
                    self.since_check = 0;
                    let mut probe = self.hmi.boxed_clone();
                    if let Some(t) = probe.redetect(g)
                        && t.score > self.hmi.likeness() + RECHECK_MARGIN
                    {
                        self.hmi = probe;
                        h = Some(t);
                    }
                }
                if m.is_none() && h.is_some() && self.since_search >= 8 {
                    self.since_search = 0;
                    let _ = self.machine.redetect(g);
                }
                if m.is_none() && h.is_none() {
                    self.phase = Phase::Search;
                    self.since_search = u32::MAX;
                }
                (m, h)
            }
        }
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }
}

/// Runs the pipeline over `source` until it ends; events go to the hub (and its sinks).
pub fn run(
    source: &mut dyn FrameSource,
    cell: &CellSetup,
    reader: Reader,
    hub: Arc<Hub>,
    opts: Options,
    arm: Option<&dyn ArmSpeed>,
    observer: &mut dyn FrameObserver,
) -> Result<Summary> {
    let started = Instant::now();
    let queue = Arc::new(Queue {
        jobs: Mutex::new((VecDeque::new(), false)),
        cv: Condvar::new(),
    });
    // The newest frame's time (f64 bits), for the event of a source failure.
    let newest = Arc::new(AtomicU64::new(0));
    {
        let (queue, newest) = (queue.clone(), newest.clone());
        hub.set_on_source_lost(Some(Box::new(move || {
            let timestamp = f64::from_bits(newest.load(Ordering::Relaxed));
            queue.push(Job::SourceLost { timestamp }, false);
        })));
    }
    let read_opts = ReadOptions {
        rectify: Rectify::Crop,
        // One recognition thread unless configured: the other core tracks and decodes.
        threads: cell.reader.threads.max(1),
        vocabularies: cell.vocabularies.clone(),
        ..ReadOptions::default()
    };
    let fusion = cell.fusion;
    let prepare = Prepare {
        min_sharpness: cell.reader.min_sharpness,
        enlarge: cell.reader.enlarge,
    };
    let reader_thread = {
        let queue = queue.clone();
        let hub = hub.clone();
        std::thread::Builder::new()
            .name("tend-reader".into())
            .spawn(move || {
                read_loop(
                    &queue,
                    &reader,
                    &read_opts,
                    &prepare,
                    fusion,
                    &hub,
                    opts.keep_readings,
                )
            })
            .context("starting the reader thread")?
    };
    let mut trackers = Trackers::new(
        &cell.machine_template,
        &cell.machine_look_alikes,
        &cell.hmi_template,
        &cell.tracker,
    )?;
    let mut frames = 0u64;
    let mut last_ts = 0.0;
    let mut last_hub_frame = f64::NEG_INFINITY;
    let mut failure = None;
    // A source that fails ends the run like its end: what was read before stays reported.
    let mut source_error = None;
    while let Some(frame) = source.next_frame() {
        let frame = match frame {
            Ok(f) => f,
            Err(e) => {
                // Nothing is seen after it: the state becomes UNAVAILABLE, not the last one.
                hub.source_failed();
                source_error = Some(format!(
                    "{:#}",
                    e.context(format!("reading {}", source.describe()))
                ));
                break;
            }
        };
        frames += 1;
        last_ts = frame.timestamp;
        newest.store(last_ts.to_bits(), Ordering::Relaxed);
        let t0 = Instant::now();
        // Tracking needs no more than about 960 pixels across: larger frames are binned.
        let bin = (frame.pixels.width() / 960).max(1);
        let g = frame.pixels.gray_binned(bin);
        let was = trackers.phase();
        let (m, h) = trackers.step(&g, cell.reader.min_hmi_width / bin as f32);
        let up = |t: Option<siamese_tracker::Track>| {
            t.map(|mut t| {
                let k = bin as f32;
                t.rect = Rect::new(t.rect.x * k, t.rect.y * k, t.rect.w * k, t.rect.h * k);
                t
            })
        };
        let (m, h) = (up(m), up(h));
        let track_ms = t0.elapsed().as_secs_f64() * 1e3;
        let phase = trackers.phase();
        hub.count(|c| {
            c.frames += 1;
            c.tracked += 1;
            c.track_ms = track_ms;
            if was == Phase::Track && phase == Phase::Search {
                c.lost += 1;
            }
            if was == Phase::Search && phase == Phase::Track {
                c.found += 1;
            }
        });
        if was != phase {
            hub.set_phase(phase);
        }
        let not_read = match &h {
            None => Some("screen not tracked"),
            Some(t) if t.state != TrackState::Tracking => Some("screen match uncertain"),
            Some(t) if t.rect.w < cell.reader.min_hmi_width => Some("screen too small"),
            Some(_)
                if arm
                    .and_then(|a| a.tcp_speed())
                    .is_some_and(|v| v > cell.reader.max_tcp_speed) =>
            {
                hub.count(|c| c.skipped_motion += 1);
                Some("arm moving fast")
            }
            Some(t) => {
                let screen = if opts.read_all {
                    screen_crop(&frame.pixels, t.rect, &prepare)
                        .map(|(c, o, k)| Screen::Crop(c, o, k))
                } else {
                    Some(Screen::Frame(frame.pixels.clone(), t.rect))
                };
                match screen {
                    None => {
                        hub.count(|c| c.skipped_blur += 1);
                        Some("screen blurred")
                    }
                    Some(screen) => {
                        let job = Job::Read {
                            frame: frame.index,
                            timestamp: frame.timestamp,
                            screen,
                        };
                        let dropped = queue.push(job, opts.read_all);
                        if dropped > 0 {
                            hub.count(|c| c.dropped += dropped);
                        }
                        None
                    }
                }
            }
        };
        if not_read.is_some() {
            queue.push(
                Job::Unreadable {
                    frame: frame.index,
                    timestamp: frame.timestamp,
                },
                opts.read_all,
            );
        }
        let result = FrameResult {
            phase,
            machine: m.as_ref().map(to_box),
            hmi: h.as_ref().map(to_box),
            not_read,
        };
        let jpeg = if opts.hub_frame_every > 0.0
            && frame.timestamp - last_hub_frame >= opts.hub_frame_every
        {
            last_hub_frame = frame.timestamp;
            let mut img = frame.pixels.clone().into_rgb();
            crate::annotate::draw(&mut img, &result, &hub.snapshot());
            crate::annotate::jpeg(&img).ok().map(Arc::new)
        } else {
            None
        };
        if jpeg.is_some() || opts.hub_frame_every <= 0.0 {
            hub.set_frame(FrameView {
                index: frame.index,
                timestamp: frame.timestamp,
                machine: result.machine,
                hmi: result.hmi,
                jpeg: jpeg.or_else(|| hub.frame_jpeg()),
            });
        }
        if let Err(e) = observer.frame(&frame, &result, &hub) {
            failure = Some(e);
            break;
        }
    }
    hub.set_on_source_lost(None);
    queue.close();
    let ReadOutcome {
        events,
        readings,
        settled_controller,
    } = reader_thread
        .join()
        .map_err(|_| anyhow!("the reader thread failed; this is a bug, please report it"))??;
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(Summary {
        frames,
        source_seconds: last_ts,
        wall_seconds: started.elapsed().as_secs_f64(),
        events,
        readings,
        settled_controller,
        source_error,
    })
}

/// Screens wider than this (pixels) are shrunk before reading: text on them is larger than the
/// recogniser needs, and segmentation costs grow with the area.
const MAX_READ_WIDTH: u32 = 900;

/// The box grown by `margin` of its size on each side, cut to the frame and shrunk to at most
/// `max_w` wide; the crop, its top-left corner in the frame and frame pixels per crop pixel.
fn crop(img: &Pixels, r: Rect, margin: f32, max_w: u32) -> (RgbImage, (f32, f32), f32) {
    let fw = img.width() as f32;
    let fh = img.height() as f32;
    let x0 = (r.x - r.w * margin).clamp(0.0, fw - 1.0).floor();
    let y0 = (r.y - r.h * margin).clamp(0.0, fh - 1.0).floor();
    let x1 = (r.x + r.w * (1.0 + margin)).clamp(x0 + 1.0, fw).ceil();
    let y1 = (r.y + r.h * (1.0 + margin)).clamp(y0 + 1.0, fh).ceil();
    let c = img.region(x0 as u32, y0 as u32, (x1 - x0) as u32, (y1 - y0) as u32);
    if c.width() > max_w {
        let scale = c.width() as f32 / max_w as f32;
        let h = ((c.height() as f32 / scale).round() as u32).max(1);
        let small = image::imageops::resize(&c, max_w, h, image::imageops::FilterType::Triangle);
        return (small, (x0, y0), scale);
    }
    (c, (x0, y0), 1.0)
}

/// Enlarges a small crop (by up to `up`×, to at most `max_w` wide; Catmull-Rom): the
/// segmentation and the recogniser read text 5–6 px high better after a smooth upsampling.
/// Returns the crop and its frame pixels per crop pixel (`scale` was that before).
fn enlarge(c: RgbImage, scale: f32, max_w: u32, up: f32) -> (RgbImage, f32) {
    let f = (max_w as f32 / c.width() as f32).min(up);
    if f > 1.2 {
        let w = (c.width() as f32 * f).round() as u32;
        let h = (c.height() as f32 * f).round() as u32;
        let big = image::imageops::resize(&c, w, h, image::imageops::FilterType::CatmullRom);
        return (big, scale / f);
    }
    (c, scale)
}

/// How a frame becomes the crop the reader reads.
#[derive(Clone, Copy)]
struct Prepare {
    /// Crops blurrier than this are not read (0: all are).
    min_sharpness: f32,
    /// Small crops are enlarged by up to this much.
    enlarge: f32,
}

/// The screen's crop (margin 8 %, at most the reading width), its top-left corner in the frame
/// and frame pixels per crop pixel; `None` when the crop is too blurred to read.
fn screen_crop(image: &Pixels, screen: Rect, p: &Prepare) -> Option<(RgbImage, (f32, f32), f32)> {
    let (crop, offset, scale) = crop(image, screen, 0.08, MAX_READ_WIDTH);
    if p.min_sharpness > 0.0 && sharpness(&gray_of(&crop)) < p.min_sharpness {
        return None;
    }
    let (crop, scale) = enlarge(crop, scale, MAX_READ_WIDTH, p.enlarge);
    Some((crop, offset, scale))
}

/// Frames that must have named a state with one controller family's words, and the share of all
/// frames that named one they must be, before a cell set up with `controller = "auto"` reads
/// with that family's words alone ([`ControllerChoice`]).
const SETTLE_AFTER: u32 = 10;
const SETTLE_SHARE: f32 = 0.8;

/// The controller family a cell set up with `controller = "auto"` settles on. A cell watches one
/// machine, whose controller does not change from frame to frame, but a frame read at 4–6 px
/// fits another family's words as often as its own (seed 31's AXIS screen, averaged grid: from
/// 19 s, 60 of 161 read frames fitted LinuxCNC's words best, the rest Siemens', Mazak's and
/// Fanuc's), and a word of its own family then names no state (seed 41 at 20.6 s: `Paused` read,
/// and a position that fitted Heidenhain's layout, which has no `Paused`). Once one family has
/// named a state in [`SETTLE_AFTER`] frames and in [`SETTLE_SHARE`] of all frames that named
/// one, every later frame is read with that family's words alone.
#[derive(Debug, Default)]
struct ControllerChoice {
    /// Frames that named a state, by the family they were read with.
    named: Vec<(String, u32)>,
    /// The family settled on, once it is.
    settled: Option<Settled>,
}

/// The family a [`ControllerChoice`] settled on.
#[derive(Debug)]
struct Settled {
    family: String,
    /// The frame after whose reading it settled.
    after_frame: u64,
    /// The options with that family's vocabulary alone.
    options: ReadOptions,
}

impl ControllerChoice {
    /// The options to read the next frame with.
    fn options<'a>(&'a self, all: &'a ReadOptions) -> &'a ReadOptions {
        self.settled.as_ref().map_or(all, |s| &s.options)
    }

    /// Counts a frame read with `all`'s vocabularies; returns the family when this frame
    /// settled it.
    fn saw(
        &mut self,
        fields: &hmi_reader::vocab::ScreenFields,
        all: &ReadOptions,
        frame: u64,
    ) -> Option<&str> {
        use machine_state::Execution as E;
        if self.settled.is_some()
            || all.vocabularies.len() < 2
            || matches!(fields.execution, E::Unknown | E::Unavailable)
        {
            return None;
        }
        match self.named.iter_mut().find(|(f, _)| *f == fields.controller) {
            Some((_, n)) => *n += 1,
            None => self.named.push((fields.controller.clone(), 1)),
        }
        let total: u32 = self.named.iter().map(|(_, n)| n).sum();
        let (family, n) = self.named.iter().max_by_key(|(_, n)| *n)?;
        if *n < SETTLE_AFTER || (*n as f32) < SETTLE_SHARE * total as f32 {
            return None;
        }
        let options = ReadOptions {
            vocabularies: all
                .vocabularies
                .iter()
                .filter(|v| v.family == *family)
                .cloned()
                .collect(),
            ..all.clone()
        };
        let settled = self.settled.insert(Settled {
            family: family.clone(),
            after_frame: frame,
            options,
        });
        Some(&settled.family)
    }
}

/// Where the last frame that found its screen found it, in the read crop's own proportions
/// (corners over the crop's width and height): the tracked box holds the screen at the same
/// place, so a frame whose screen outline is lost to blur or glare places its layout's regions
/// (the mode line's status word) by it.
#[derive(Debug, Clone, Copy, Default)]
struct ScreenMemory {
    last: Option<(hmi_reader::rectify::Quad, f32)>,
}

impl ScreenMemory {
    /// A crop whose width over height differs from the remembered crop's by more than this
    /// share is not taken to hold the screen at the same place.
    const MAX_ASPECT_CHANGE: f32 = 0.1;

    /// The remembered corners in a crop of this size.
    fn corners_for(&self, w: u32, h: u32) -> Option<hmi_reader::rectify::Quad> {
        let (q, aspect) = self.last?;
        let (w, h) = (w.max(1) as f32, h.max(1) as f32);
        ((w / h - aspect).abs() <= Self::MAX_ASPECT_CHANGE * aspect)
            .then(|| q.map(|(x, y)| (x * w, y * h)))
    }

    /// The least share of the crop that corners must enclose to be carried: the tracked box is
    /// the screen with its margin (8 % a side) and bezel, the screen over half of it (59–62 % on
    /// the rendered cells). A smaller quad that the reader took for the screen may be a panel on
    /// it (AXIS's tool-path plot, 35 % of seed 41's box at 35.6 s); carried to the frames after,
    /// it would put the layout's regions on the panel.
    const MIN_SHARE: f32 = 0.5;

    /// Remembers corners found in a crop of this size, when they enclose enough of it.
    fn found(&mut self, q: hmi_reader::rectify::Quad, w: u32, h: u32) {
        let (w, h) = (w.max(1) as f32, h.max(1) as f32);
        if hmi_reader::rectify::quad_area(&q) >= Self::MIN_SHARE * w * h {
            self.last = Some((q.map(|(x, y)| (x / w, y / h)), w / h));
        }
    }

    /// Forgets them (the source was lost; the next screen may sit elsewhere in its box).
    fn forget(&mut self) {
        self.last = None;
    }
}

/// What the reader thread made of a run (see [`Summary`]).
struct ReadOutcome {
    events: Vec<StatusEvent>,
    readings: Vec<FrameReading>,
    settled_controller: Option<(String, u64)>,
}

fn read_loop(
    queue: &Queue,
    reader: &Reader,
    opts: &ReadOptions,
    prepare: &Prepare,
    fusion: FusionConfig,
    hub: &Hub,
    keep_readings: bool,
) -> Result<ReadOutcome> {
    let mut fuser = Fuser::new(fusion);
    let mut events = Vec::new();
    let mut readings = Vec::new();
    let mut memory = ScreenMemory::default();
    let mut controller = ControllerChoice::default();
    if let [v] = opts.vocabularies.as_slice() {
        hub.set_controller(&v.family);
    }
    while let Some(job) = queue.pop() {
        let obs = match job {
            Job::SourceLost { timestamp } => {
                memory.forget();
                if let Some(ev) = fuser.source_lost(timestamp) {
                    hub.publish(ev.clone());
                    events.push(ev);
                }
                continue;
            }
            Job::Unreadable { frame, timestamp } => Observation::unreadable(frame, timestamp),
            Job::Read {
                frame,
                timestamp,
                screen,
            } => {
                let t0 = Instant::now();
                let prepared = match screen {
                    Screen::Crop(c, o, k) => Some((c, o, k)),
                    Screen::Frame(image, screen) => screen_crop(&image, screen, prepare),
                };
                match prepared.map(|(crop, offset, scale)| {
                    let carried = memory.corners_for(crop.width(), crop.height());
                    let read = reader.read_screen_or(&crop, controller.options(opts), carried);
                    if let Ok(HmiReading {
                        screen: Some(q),
                        screen_carried: false,
                        ..
                    }) = &read
                    {
                        memory.found(*q, crop.width(), crop.height());
                    }
                    (read, crop, offset, scale)
                }) {
                    None => {
                        hub.count(|c| c.skipped_blur += 1);
                        Observation::unreadable(frame, timestamp)
                    }
                    Some((read, crop, offset, scale)) => match read {
                        Ok(reading) => {
                            let ms = t0.elapsed().as_secs_f64() * 1e3;
                            hub.count(|c| {
                                c.read += 1;
                                c.read_ms = ms;
                            });
                            let lines: Vec<LineSeen> = reading
                                .lines
                                .iter()
                                .map(|l| LineSeen {
                                    text: l.text.clone(),
                                    confidence: l.confidence,
                                    bbox: [
                                        offset.0 + l.bbox.x * scale,
                                        offset.1 + l.bbox.y * scale,
                                        l.bbox.w * scale,
                                        l.bbox.h * scale,
                                    ],
                                    raw_text: l.raw_text.clone(),
                                })
                                .collect();
                            if keep_readings {
                                readings.push(FrameReading {
                                    frame,
                                    time: timestamp,
                                    execution: reading.fields.execution,
                                    confidence: reading.fields.confidence,
                                    controller: reading.fields.controller.clone(),
                                    unknown_because: reading.fields.unknown_because.clone(),
                                    ambiguous: reading.fields.ambiguous,
                                    block: reading.fields.fields.block.clone(),
                                    region: [
                                        offset.0,
                                        offset.1,
                                        crop.width() as f32 * scale,
                                        crop.height() as f32 * scale,
                                    ],
                                    screen: reading.screen.map(|q| {
                                        q.map(|(x, y)| (offset.0 + x * scale, offset.1 + y * scale))
                                    }),
                                    screen_carried: reading.screen_carried,
                                    lines: lines.clone(),
                                });
                            }
                            hub.set_lines(lines);
                            if let Some(family) = controller.saw(&reading.fields, opts, frame) {
                                hub.set_controller(family);
                            }
                            Observation::from_fields(frame, timestamp, &reading.fields)
                        }
                        // A crop the reader cannot take (too small after rectification, say) is
                        // an unreadable frame, not the end of the run.
                        Err(e) => {
                            tracing::debug!("frame {frame}: {e}");
                            Observation::unreadable(frame, timestamp)
                        }
                    },
                }
            }
        };
        match fuser.push(obs) {
            Some(ev) => {
                hub.publish(ev.clone());
                events.push(ev);
            }
            None => hub.set_state(fuser.state().clone()),
        }
    }
    Ok(ReadOutcome {
        events,
        readings,
        settled_controller: controller.settled.map(|s| (s.family, s.after_frame)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_auto_cell_settles_on_the_family_that_names_its_states() {
        use hmi_reader::vocab::ScreenFields;
        use machine_state::Execution;
        let all = ReadOptions {
            vocabularies: Vocabulary::all_bundled().unwrap(),
            ..ReadOptions::default()
        };
        let read = |family: &str, execution: Execution| ScreenFields {
            controller: family.into(),
            execution,
            ..ScreenFields::default()
        };
        let families = |c: &ControllerChoice| -> Vec<String> {
            c.options(&all)
                .vocabularies
                .iter()
                .map(|v| v.family.clone())
                .collect()
        };
        let mut c = ControllerChoice::default();
        // Frames that named no state do not count, nor does a family that named few.
        for _ in 0..30 {
            c.saw(&read("siemens", Execution::Unknown), &all, 1);
        }
        c.saw(&read("fanuc", Execution::Active), &all, 2);
        for _ in 0..9 {
            c.saw(&read("linuxcnc", Execution::Active), &all, 3);
        }
        assert_eq!(families(&c).len(), all.vocabularies.len());
        // The tenth: 10 of the 11 frames that named a state.
        c.saw(&read("linuxcnc", Execution::Ready), &all, 4);
        assert_eq!(families(&c), vec!["linuxcnc".to_string()]);
        // Settled, it stays.
        c.saw(&read("fanuc", Execution::Active), &all, 5);
        assert_eq!(families(&c), vec!["linuxcnc".to_string()]);
        // Two families that both name states (a share under 0.8): no choice yet.
        let mut c = ControllerChoice::default();
        for _ in 0..12 {
            c.saw(&read("linuxcnc", Execution::Active), &all, 1);
            c.saw(&read("haas", Execution::Active), &all, 1);
        }
        assert_eq!(families(&c).len(), all.vocabularies.len());
        // A cell that named its controller reads with it alone, as configured.
        let one = ReadOptions {
            vocabularies: vec![Vocabulary::bundled("fanuc").unwrap()],
            ..ReadOptions::default()
        };
        let mut c = ControllerChoice::default();
        for _ in 0..20 {
            c.saw(&read("fanuc", Execution::Active), &one, 1);
        }
        assert!(c.settled.is_none());
    }

    #[test]
    fn a_screen_found_in_one_crop_is_carried_to_the_next_of_its_shape() {
        let mut m = ScreenMemory::default();
        assert_eq!(m.corners_for(500, 300), None);
        m.found(
            [(50.0, 30.0), (450.0, 30.0), (450.0, 270.0), (50.0, 270.0)],
            500,
            300,
        );
        // The box grew by a fifth: the screen is at the same place in it.
        assert_eq!(
            m.corners_for(600, 360),
            Some([(60.0, 36.0), (540.0, 36.0), (540.0, 324.0), (60.0, 324.0)])
        );
        // A box of another shape (the tracker took something else, or the view turned):
        // nothing is carried.
        assert_eq!(m.corners_for(500, 400), None);
        assert!(m.corners_for(545, 300).is_some());
        assert_eq!(m.corners_for(560, 300), None);
        // A panel on the screen, found instead of it, is not carried: the screen is kept.
        m.found(
            [(150.0, 40.0), (450.0, 40.0), (450.0, 190.0), (150.0, 190.0)],
            500,
            300,
        );
        assert_eq!(m.corners_for(500, 300).map(|q| q[0]), Some((50.0, 30.0)));
        m.forget();
        assert_eq!(m.corners_for(500, 300), None);
    }

    #[test]
    fn a_newer_frame_replaces_a_waiting_one_but_markers_stay_in_order() {
        let q = Queue {
            jobs: Mutex::new((VecDeque::new(), false)),
            cv: Condvar::new(),
        };
        let read = |frame| Job::Read {
            frame,
            timestamp: 0.0,
            screen: Screen::Crop(RgbImage::new(1, 1), (0.0, 0.0), 1.0),
        };
        assert_eq!(q.push(read(1), false), 0);
        assert_eq!(
            q.push(
                Job::Unreadable {
                    frame: 2,
                    timestamp: 0.0
                },
                false
            ),
            0
        );
        assert_eq!(q.push(read(3), false), 1, "frame 1 was still waiting");
        // A source failure is a marker too: never dropped, kept in order.
        assert_eq!(q.push(Job::SourceLost { timestamp: 1.0 }, false), 0);
        q.close();
        let order: Vec<u64> = std::iter::from_fn(|| q.pop())
            .map(|j| match j {
                Job::Read { frame, .. } | Job::Unreadable { frame, .. } => frame,
                Job::SourceLost { .. } => u64::MAX,
            })
            .collect();
        assert_eq!(order, vec![2, 3, u64::MAX]);
    }

    #[test]
    fn small_crops_are_enlarged_and_their_scale_follows() {
        let (big, scale) = enlarge(RgbImage::new(300, 100), 1.0, 900, 2.0);
        assert_eq!((big.width(), big.height()), (600, 200));
        assert!((scale - 0.5).abs() < 1e-6, "{scale}");
        // Capped by the reading width, and left alone when the gain would be small.
        let (c, scale) = enlarge(RgbImage::new(600, 100), 1.0, 900, 2.0);
        assert_eq!((c.width(), scale), (900, 1.0 / 1.5));
        let (c, scale) = enlarge(RgbImage::new(800, 100), 1.0, 900, 2.0);
        assert_eq!((c.width(), scale), (800, 1.0));
        let (c, _) = enlarge(RgbImage::new(300, 100), 1.0, 900, 1.0);
        assert_eq!(c.width(), 300);
    }

    /// A tracker that never finds anything and counts how it is called.
    #[derive(Clone, Default)]
    struct Counting {
        /// (frames counted by `skip_frame`, searches).
        calls: Arc<Mutex<(u32, u32)>>,
    }

    impl Tracker for Counting {
        fn init(&mut self, _: &Gray, _: Rect) {}
        fn update(&mut self, _: &Gray) -> siamese_tracker::Track {
            panic!("a lost tracker is not updated")
        }
        fn redetect(&mut self, _: &Gray) -> Option<siamese_tracker::Track> {
            self.calls.lock().unwrap().1 += 1;
            None
        }
        fn skip_frame(&mut self) {
            self.calls.lock().unwrap().0 += 1;
        }
        fn state(&self) -> TrackState {
            TrackState::Lost
        }
        fn likeness(&self) -> f32 {
            0.0
        }
        fn boxed_clone(&self) -> Box<dyn Tracker> {
            Box::new(self.clone())
        }
        fn set_look_alikes(&mut self, _: &[Gray]) {}
    }

    /// While nothing is found, the trackers are searched only every third frame, and every
    /// frame is counted once by each of them (what they time in frames, the hold-off after an
    /// exit among it, runs at the video's pace).
    #[test]
    fn lost_trackers_count_every_frame_between_their_searches() {
        let (machine, hmi) = (Counting::default(), Counting::default());
        let mut t = Trackers {
            machine: Box::new(machine.clone()),
            hmi: Box::new(hmi.clone()),
            phase: Phase::Search,
            since_search: u32::MAX,
            since_check: 0,
        };
        let g = Gray {
            width: 8,
            height: 8,
            data: vec![0.5; 64],
        };
        for _ in 0..30 {
            assert_eq!(t.step(&g, 0.0), (None, None));
        }
        for c in [&machine, &hmi] {
            let (counted, searched) = *c.calls.lock().unwrap();
            assert_eq!(counted, 30);
            assert!((10..=11).contains(&searched), "{searched} searches");
        }
    }

    /// A screen tracker that follows a part of the screen at its old size (a likeness the
    /// usual check lets through) while a search would find the whole screen, near.
    #[derive(Clone)]
    struct OnAPart {
        /// Searches made.
        searches: Arc<Mutex<u32>>,
    }

    impl OnAPart {
        const PART: Rect = Rect {
            x: 40.0,
            y: 60.0,
            w: 30.0,
            h: 20.0,
        };
        const WHOLE: Rect = Rect {
            x: 20.0,
            y: 20.0,
            w: 120.0,
            h: 80.0,
        };
    }

    impl Tracker for OnAPart {
        fn init(&mut self, _: &Gray, _: Rect) {}
        fn update(&mut self, _: &Gray) -> siamese_tracker::Track {
            siamese_tracker::Track {
                rect: Self::PART,
                score: 0.95,
                state: TrackState::Tracking,
            }
        }
        fn redetect(&mut self, _: &Gray) -> Option<siamese_tracker::Track> {
            *self.searches.lock().unwrap() += 1;
            Some(siamese_tracker::Track {
                rect: Self::WHOLE,
                score: 0.97,
                state: TrackState::Tracking,
            })
        }
        fn skip_frame(&mut self) {}
        fn state(&self) -> TrackState {
            TrackState::Tracking
        }
        fn likeness(&self) -> f32 {
            0.88
        }
        fn boxed_clone(&self) -> Box<dyn Tracker> {
            Box::new(self.clone())
        }
        fn set_look_alikes(&mut self, _: &[Gray]) {}
    }

    /// A screen box too small to read is checked against a whole-frame search, as one that
    /// looks little like its template is: the camera came up faster than the box grew (seed
    /// 31 of the rendered grid: 26 frames on a part of the screen at a quarter of its size).
    #[test]
    fn a_screen_tracked_too_small_to_read_is_searched_for_at_its_size() {
        let g = Gray {
            width: 160,
            height: 120,
            data: vec![0.5; 160 * 120],
        };
        let run = |min_read_width: f32| {
            let searches = Arc::new(Mutex::new(0));
            let mut t = Trackers {
                machine: Box::new(Counting::default()),
                hmi: Box::new(OnAPart {
                    searches: searches.clone(),
                }),
                phase: Phase::Track,
                since_search: 0,
                since_check: 0,
            };
            let boxes: Vec<Rect> = (0..2 * RECHECK_EVERY)
                .map(|_| t.step(&g, min_read_width).1.expect("tracked").rect)
                .collect();
            let n = *searches.lock().unwrap();
            (boxes, n)
        };
        // Readable at 30 px: the part is kept, and the search that the lost machine's screen
        // needs is the only one.
        let (boxes, _) = run(20.0);
        assert!(boxes.iter().all(|b| *b == OnAPart::PART), "{boxes:?}");
        // Not readable: searched after RECHECK_EVERY frames, and the whole screen taken.
        let (boxes, n) = run(60.0);
        let first = boxes.iter().position(|b| *b == OnAPart::WHOLE);
        assert_eq!(first, Some(RECHECK_EVERY as usize - 1), "{boxes:?}");
        assert!(n >= 1);
    }

    #[test]
    fn sharpness_separates_a_sharp_crop_from_a_blurred_one() {
        let w = 64u32;
        let sharp = Gray {
            width: w,
            height: w,
            data: (0..w * w)
                .map(|i| {
                    if (i % w / 4 + i / w / 4).is_multiple_of(2) {
                        0.9
                    } else {
                        0.1
                    }
                })
                .collect(),
        };
        // The same pattern after two 3x3 box blurs.
        let mut blurred = sharp.clone();
        for _ in 0..2 {
            let src = blurred.clone();
            for y in 1..63usize {
                for x in 1..63usize {
                    let mut acc = 0.0;
                    for dy in 0..3 {
                        for dx in 0..3 {
                            acc += src.data[(y + dy - 1) * 64 + x + dx - 1];
                        }
                    }
                    blurred.data[y * 64 + x] = acc / 9.0;
                }
            }
        }
        assert!(sharpness(&sharp) > 10.0 * sharpness(&blurred).max(1e-6));
    }
}

#[cfg(test)]
mod outage {
    use super::*;
    use crate::source::{self, Frame, FrameSource};
    use machine_state::Execution;
    use std::path::PathBuf;

    /// The demo recording up to frame `to`; then the camera fails (as `Reconnecting` reports
    /// it through the hub) and nothing more comes.
    struct Failing {
        inner: Box<dyn FrameSource>,
        hub: Arc<Hub>,
        to: u64,
    }

    impl FrameSource for Failing {
        fn next_frame(&mut self) -> Option<Result<Frame>> {
            let f = self.inner.next_frame()?;
            if f.as_ref().is_ok_and(|f| f.index > self.to) {
                self.hub.source_failed();
                return None;
            }
            Some(f)
        }
        fn fps(&self) -> Option<f64> {
            self.inner.fps()
        }
        fn len_hint(&self) -> Option<usize> {
            None
        }
        fn describe(&self) -> String {
            "failing camera".into()
        }
    }

    struct Quiet;
    impl FrameObserver for Quiet {
        fn frame(&mut self, _: &Frame, _: &FrameResult, _: &Hub) -> Result<()> {
            Ok(())
        }
    }

    /// Frames `from..to` of the demo recording (the screen in reading range).
    struct From {
        inner: Box<dyn FrameSource>,
        from: u64,
        to: u64,
    }

    impl FrameSource for From {
        fn next_frame(&mut self) -> Option<Result<Frame>> {
            loop {
                let f = self.inner.next_frame()?;
                match &f {
                    Ok(f) if f.index >= self.to => return None,
                    Ok(f) if f.index < self.from => continue,
                    _ => return Some(f),
                }
            }
        }
        fn fps(&self) -> Option<f64> {
            self.inner.fps()
        }
        fn len_hint(&self) -> Option<usize> {
            None
        }
        fn describe(&self) -> String {
            "the demo recording from a frame on".into()
        }
    }

    #[test]
    fn with_the_newest_frame_read_the_reader_cuts_the_true_screen_out() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let rec = root.join("examples/recordings/demo");
        let cfg =
            crate::config::CellConfig::load(&root.join("examples/cells/demo/cell.toml")).unwrap();
        let setup = crate::dry_run::cell_setup(&cfg).unwrap();
        // Frames 200-259 at their own pace (7.5 s), as a camera gives them: how many the reader
        // takes then depends little on how busy the machine is.
        let mut src = source::Paced::new(Box::new(From {
            inner: source::open(&rec.join("recording.avi"), None).unwrap(),
            from: 200,
            to: 260,
        }));
        let opts = Options {
            read_all: false,
            keep_readings: true,
            ..Options::default()
        };
        let hub = Hub::new("demo", Vec::new());
        let summary = run(
            &mut src,
            &setup,
            Reader::bundled().unwrap(),
            hub,
            opts,
            None,
            &mut Quiet,
        )
        .unwrap();
        let truth: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(rec.join("truth.json")).unwrap())
                .unwrap();
        let frames = truth["frames"].as_array().unwrap();
        let read = &summary.readings;
        assert!(read.len() >= 5, "{} frames read", read.len());
        // Each region read is the frame's true screen (the region is the screen with a margin).
        let on_screen = read
            .iter()
            .filter(|r| {
                let m = frames[r.frame as usize]["machines"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|m| m["target"] == true)
                    .unwrap();
                let b: Vec<f32> = m["hmi"]["bbox"]
                    .as_array()
                    .map(|b| b.iter().map(|v| v.as_f64().unwrap() as f32).collect())
                    .unwrap_or_default();
                let [x, y, w, h] = r.region;
                let (cx, cy) = (x + w / 2.0, y + h / 2.0);
                b.len() == 4
                    && (b[0]..b[0] + b[2]).contains(&cx)
                    && (b[1]..b[1] + b[3]).contains(&cy)
                    && w >= b[2]
                    && w <= b[2] * 1.5
            })
            .count();
        assert!(
            on_screen * 10 >= read.len() * 9,
            "{on_screen} of {} on the screen",
            read.len()
        );
        assert!(
            read.iter().filter(|r| r.execution.is_known()).count() * 2 >= read.len(),
            "most frames read name a state"
        );
    }

    #[test]
    fn a_failed_camera_turns_a_known_state_unavailable_at_once() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let cfg =
            crate::config::CellConfig::load(&root.join("examples/cells/demo/cell.toml")).unwrap();
        let setup = crate::dry_run::cell_setup(&cfg).unwrap();
        let hub = Hub::new("demo", Vec::new());
        // 23.3–25.1 s of the recording is OPTIONAL_STOP, read at 8 fps.
        let mut src = Failing {
            inner: source::open(&root.join("examples/recordings/demo/recording.avi"), None)
                .unwrap(),
            hub: hub.clone(),
            to: 200,
        };
        let opts = Options {
            read_all: true,
            ..Options::default()
        };
        let summary = run(
            &mut src,
            &setup,
            Reader::bundled().unwrap(),
            hub.clone(),
            opts,
            None,
            &mut Quiet,
        )
        .unwrap();
        let last = summary.events.last().expect("events");
        assert_eq!(last.state.execution, Execution::Unavailable, "{last:?}");
        assert!(last.previous.is_known(), "{last:?}");
        assert_eq!(hub.snapshot().state.execution, Execution::Unavailable);
        assert_eq!(hub.snapshot().counters.source_errors, 1);
    }
}
