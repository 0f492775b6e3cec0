//! The Siamese RPN tracker of seed 002 §3.1: a template branch and a search branch sharing an
//! ImageNet-pretrained backbone, a depth-wise cross-correlation RPN head with 2k classification
//! and 4k regression channels (k = 5 anchors), run with tract; pysot's post-processing
//! (`siamrpn_tracker.py`: crop with context 0.5 and mean padding, scale and ratio penalty,
//! cosine window, size smoothing); a Tracking / Uncertain / Lost state from the score; and
//! global re-detection: the correlation tracker's whole-frame scale-pyramid search proposes the
//! place, and the Siamese score of a search at that place accepts it or not.
//!
//! The three graphs (`siamrpn_template.onnx`, `siamrpn_search.onnx`, `siamrpn_head.onnx`) and
//! their card are trained and exported by `train/` (see the crate README); the template
//! features are computed once per target.

use crate::close::{CloseUp, recheck};
use crate::{Gray, Motion, NccConfig, NccTracker, Rect, Track, TrackState, Tracker};
use serde::Deserialize;
use std::path::Path;
use std::sync::Arc;
use tract::prelude::*;

const BUNDLED_TEMPLATE: &[u8] = include_bytes!("../models/siamrpn_template.onnx");
const BUNDLED_SEARCH: &[u8] = include_bytes!("../models/siamrpn_search.onnx");
const BUNDLED_HEAD: &[u8] = include_bytes!("../models/siamrpn_head.onnx");
const BUNDLED_CARD: &str = include_str!("../models/siamrpn.json");

/// A box may grow to this many times the frame's width and height. A target the camera comes
/// up to grows past the frame; a box held to the frame's size would not grow enough for the
/// close-up to take over ([`crate::close`]) and the target would be reported Lost.
const MAX_BOX_FRAMES: f32 = 2.0;

/// Why the model could not be loaded or run.
#[derive(Debug)]
pub struct ModelError(pub String);

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ModelError {}

fn err(what: &str, e: impl std::fmt::Display) -> ModelError {
    ModelError(format!("SiamRPN model: {what}: {e}"))
}

/// What the tracker needs of the model card (`siamrpn.json`).
#[derive(Debug, Clone, Deserialize)]
pub struct Card {
    /// Side of the template crop (127).
    pub exemplar_size: usize,
    /// Side of the search crop (255).
    pub instance_size: usize,
    /// Side of the score map.
    pub score_size: usize,
    /// Anchor stride in search-crop pixels.
    pub stride: usize,
    /// Anchor aspect ratios (h / w).
    pub ratios: Vec<f32>,
    /// Anchor scales.
    pub scales: Vec<f32>,
    /// Context around the box in the crops (0.5).
    pub context_amount: f32,
}

/// pysot's post-processing hyper-parameters. The bundled model runs pysot's defaults: the
/// tuning on the validation recordings (its card) moved only `lr`, to 0.55, for a gain within
/// the spread between checkpoints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hyper {
    /// Scale and ratio change penalty.
    pub penalty_k: f32,
    /// Weight of the cosine window.
    pub window_influence: f32,
    /// Size smoothing rate.
    pub lr: f32,
}

impl Default for Hyper {
    fn default() -> Self {
        // pysot's SiamRPN defaults.
        Hyper {
            penalty_k: 0.04,
            window_influence: 0.44,
            lr: 0.4,
        }
    }
}

/// The three graphs and the card, shared by every tracker made from them.
pub struct SiamRpnModel {
    template: Runnable,
    search: Runnable,
    head: Runnable,
    card: Card,
    /// Anchors `(cx, cy, w, h)` in k-major order, offsets from the search-crop centre.
    anchors: Vec<[f32; 4]>,
    /// The cosine window, tiled over the k anchors.
    window: Vec<f32>,
}

impl std::fmt::Debug for SiamRpnModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SiamRpnModel")
            .field("card", &self.card)
            .finish()
    }
}

fn load(bytes: &[u8], what: &str) -> Result<Runnable, ModelError> {
    tract::onnx()
        .and_then(|o| o.load_buffer(bytes))
        .and_then(|m| m.into_model())
        .and_then(|m| m.into_runnable())
        .map_err(|e| err(what, e))
}

impl SiamRpnModel {
    /// The model bundled with the crate.
    pub fn bundled() -> Result<Arc<Self>, ModelError> {
        let card = serde_json::from_str(BUNDLED_CARD).map_err(|e| err("bundled card", e))?;
        Self::from_bytes(BUNDLED_TEMPLATE, BUNDLED_SEARCH, BUNDLED_HEAD, card).map(Arc::new)
    }

    /// A model from a folder holding the three graphs and `siamrpn.json`.
    pub fn load_dir(dir: &Path) -> Result<Arc<Self>, ModelError> {
        let read = |name: &str| {
            let p = dir.join(name);
            std::fs::read(&p).map_err(|e| err(&format!("cannot read {}", p.display()), e))
        };
        let card_bytes = read("siamrpn.json")?;
        let card = serde_json::from_slice(&card_bytes)
            .map_err(|e| err(&format!("{}", dir.join("siamrpn.json").display()), e))?;
        Self::from_bytes(
            &read("siamrpn_template.onnx")?,
            &read("siamrpn_search.onnx")?,
            &read("siamrpn_head.onnx")?,
            card,
        )
        .map(Arc::new)
    }

    /// A model from the graphs' bytes and its card.
    pub fn from_bytes(
        template: &[u8],
        search: &[u8],
        head: &[u8],
        card: Card,
    ) -> Result<Self, ModelError> {
        if card.ratios.is_empty()
            || card.scales.is_empty()
            || card.score_size == 0
            || card.exemplar_size < 16
            || card.instance_size <= card.exemplar_size
        {
            return Err(err("card", format!("unusable geometry: {card:?}")));
        }
        let anchors = anchors(&card);
        let window = cosine_window(card.score_size, card.ratios.len() * card.scales.len());
        Ok(SiamRpnModel {
            template: load(template, "template graph")?,
            search: load(search, "search graph")?,
            head: load(head, "head graph")?,
            card,
            anchors,
            window,
        })
    }

    /// The card.
    pub fn card(&self) -> &Card {
        &self.card
    }

    /// Template features of a prepared `exemplar_size²` gray crop (0..1).
    pub fn template_features(&self, crop: &[f32]) -> Result<Tensor, ModelError> {
        let s = self.card.exemplar_size;
        let t = Tensor::from_slice(&[1, 1, s, s], crop).map_err(|e| err("template input", e))?;
        let out = self.template.run([t]);
        vector_state::clear_upper_vector_state();
        let mut out = out.map_err(|e| err("template run", e))?;
        if out.is_empty() {
            return Err(err("template run", "no output"));
        }
        Ok(out.remove(0))
    }

    /// The search features and the head's raw `cls` and `loc` outputs for a prepared
    /// `instance_size²` crop against template features `zf`.
    pub fn raw(&self, zf: &Tensor, crop: &[f32]) -> Result<(Tensor, Tensor, Tensor), ModelError> {
        let s = self.card.instance_size;
        let x = Tensor::from_slice(&[1, 1, s, s], crop).map_err(|e| err("search input", e))?;
        let mut xf = self.search.run([x]).map_err(|e| err("search run", e))?;
        if xf.is_empty() {
            return Err(err("search run", "no output"));
        }
        let xf = xf.remove(0);
        let out = self.head.run([zf.clone(), xf.clone()]);
        // tract's kernels leave the vector registers' upper halves dirty; what follows (the
        // anchor scoring, then the next frame's crop) is SSE code, which would pay for that.
        vector_state::clear_upper_vector_state();
        let mut out = out.map_err(|e| err("head run", e))?;
        if out.len() != 2 {
            return Err(err("head run", format!("{} outputs, not 2", out.len())));
        }
        let loc = out.remove(1);
        let cls = out.remove(0);
        Ok((xf, cls, loc))
    }

    /// Foreground scores and boxes (`cx, cy, w, h` offsets in search-crop pixels) of every
    /// anchor for a prepared `instance_size²` crop against template features `zf`.
    pub fn score(
        &self,
        zf: &Tensor,
        crop: &[f32],
    ) -> Result<(Vec<f32>, Vec<[f32; 4]>), ModelError> {
        let (_, cls, loc) = self.raw(zf, crop)?;
        let cls = cls.as_slice::<f32>().map_err(|e| err("cls", e))?;
        let loc = loc.as_slice::<f32>().map_err(|e| err("loc", e))?;
        let n = self.anchors.len();
        if cls.len() != 2 * n || loc.len() != 4 * n {
            return Err(err(
                "head output",
                format!(
                    "{} cls and {} loc values for {n} anchors",
                    cls.len(),
                    loc.len()
                ),
            ));
        }
        let scores = (0..n)
            .map(|i| {
                // Softmax over (background, foreground).
                let (b, f) = (cls[i], cls[n + i]);
                1.0 / (1.0 + (b - f).exp())
            })
            .collect();
        let boxes = self
            .anchors
            .iter()
            .enumerate()
            .map(|(i, a)| {
                [
                    loc[i] * a[2] + a[0],
                    loc[n + i] * a[3] + a[1],
                    loc[2 * n + i].clamp(-10.0, 10.0).exp() * a[2],
                    loc[3 * n + i].clamp(-10.0, 10.0).exp() * a[3],
                ]
            })
            .collect();
        Ok((scores, boxes))
    }
}

/// pysot's `Anchors.generate_anchors` + `SiamRPNTracker.generate_anchor`.
fn anchors(card: &Card) -> Vec<[f32; 4]> {
    let stride = card.stride as f32;
    let size = stride * stride;
    let mut base = Vec::new();
    for &r in &card.ratios {
        let ws = (size / r).sqrt().trunc();
        let hs = (ws * r).trunc();
        for &s in &card.scales {
            base.push((ws * s, hs * s));
        }
    }
    let n = card.score_size;
    let ori = -((n / 2) as f32) * stride;
    let mut out = Vec::with_capacity(base.len() * n * n);
    for &(w, h) in &base {
        for row in 0..n {
            for col in 0..n {
                out.push([ori + stride * col as f32, ori + stride * row as f32, w, h]);
            }
        }
    }
    out
}

/// `outer(hanning(n), hanning(n))`, flattened and tiled `k` times.
fn cosine_window(n: usize, k: usize) -> Vec<f32> {
    let h: Vec<f32> = (0..n)
        .map(|i| {
            if n == 1 {
                1.0
            } else {
                0.5 - 0.5 * (2.0 * std::f32::consts::PI * i as f32 / (n - 1) as f32).cos()
            }
        })
        .collect();
    let one: Vec<f32> = h
        .iter()
        .flat_map(|a| h.iter().map(move |b| a * b))
        .collect();
    (0..k).flat_map(|_| one.iter().copied()).collect()
}

/// The square window of side `side` centred on `(cx, cy)`, resampled to `out × out`; what lies
/// outside the frame is the frame's mean (pysot pads with the mean colour), which `mean` gives
/// when it is needed.
fn crop(
    frame: &Gray,
    cx: f32,
    cy: f32,
    side: f32,
    out: usize,
    mean: impl FnOnce() -> f32,
) -> Vec<f32> {
    let side = side.round().max(1.0);
    let x0 = (cx - (side + 1.0) / 2.0 + 0.5).floor();
    let y0 = (cy - (side + 1.0) / 2.0 + 0.5).floor();
    let r = Rect::new(x0, y0, side, side);
    let mut v = frame.resample(r, out, out);
    let fw = frame.width as f32;
    let fh = frame.height as f32;
    let step = side / out as f32;
    if x0 < 0.0 || y0 < 0.0 || x0 + side > fw || y0 + side > fh {
        let mean = mean();
        for (j, row) in v.chunks_exact_mut(out).enumerate() {
            let y = y0 + (j as f32 + 0.5) * step;
            let outside_y = y < 0.0 || y >= fh;
            for (i, p) in row.iter_mut().enumerate() {
                let x = x0 + (i as f32 + 0.5) * step;
                if outside_y || x < 0.0 || x >= fw {
                    *p = mean;
                }
            }
        }
    }
    v
}

/// Thresholds of the state and the re-detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiamRpnConfig {
    /// Post-processing (default: pysot's).
    pub hyper: Hyper,
    /// Score at and above which the state is Tracking.
    pub track_threshold: f32,
    /// Score below which a frame counts towards Lost (between the two: Uncertain).
    pub lost_threshold: f32,
    /// Frames below `lost_threshold` (or mostly out of view) before the state is Lost.
    pub lost_after: u32,
    /// Siamese score a re-detected place needs.
    pub redetect_threshold: f32,
    /// A step whose box centre lies more than this many box sizes from where the motion so
    /// far puts it is a jump onto a look-alike: it counts as a lost frame, the box coasts on,
    /// and the re-detection learns the place as a look-alike. 0 turns the check off.
    pub jump_gate: f32,
    /// Re-detections refused after the target is lost while leaving the view through an edge
    /// (see [`NccTracker::hold_off`]).
    pub exit_hold_off: u32,
    /// A target about to be lost at this many times its set-up size, covering 40 % of the
    /// frame or more, fills the view: the view is followed instead, as
    /// [`NccConfig::close_up_growth`] says. 0 turns this off.
    pub close_up_growth: f32,
}

impl Default for SiamRpnConfig {
    fn default() -> Self {
        SiamRpnConfig {
            hyper: Hyper::default(),
            track_threshold: 0.6,
            lost_threshold: 0.3,
            lost_after: 2,
            redetect_threshold: 0.6,
            jump_gate: 0.6,
            exit_hold_off: 5,
            close_up_growth: 1.5,
        }
    }
}

/// The Siamese RPN tracker for one target.
#[derive(Clone)]
pub struct SiamRpnTracker {
    model: Arc<SiamRpnModel>,
    cfg: SiamRpnConfig,
    zf: Option<Tensor>,
    /// Proposes places for re-detection with its set-up template.
    finder: NccTracker,
    cx: f32,
    cy: f32,
    w: f32,
    h: f32,
    score: f32,
    low: u32,
    state: TrackState,
    motion: Motion,
    /// The box given to `init`.
    set_up: Rect,
    /// The view followed while the target fills it.
    close: CloseUp,
}

impl std::fmt::Debug for SiamRpnTracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SiamRpnTracker")
            .field("cfg", &self.cfg)
            .field("box", &(self.cx, self.cy, self.w, self.h))
            .field("score", &self.score)
            .field("state", &self.state)
            .finish()
    }
}

fn mean(frame: &Gray) -> f32 {
    if frame.data.is_empty() {
        return 0.5;
    }
    frame.data.iter().sum::<f32>() / frame.data.len() as f32
}

impl SiamRpnTracker {
    /// A tracker running `model`; the re-detection proposals come from a correlation tracker
    /// configured by `finder`.
    pub fn new(model: Arc<SiamRpnModel>, cfg: SiamRpnConfig, finder: NccConfig) -> Self {
        SiamRpnTracker {
            model,
            cfg,
            zf: None,
            finder: NccTracker::new(finder),
            cx: 0.0,
            cy: 0.0,
            w: 0.0,
            h: 0.0,
            score: 0.0,
            low: 0,
            state: TrackState::Lost,
            motion: Motion::default(),
            set_up: Rect::new(0.0, 0.0, 1.0, 1.0),
            close: CloseUp::default(),
        }
    }

    fn rect(&self) -> Rect {
        Rect::new(
            self.cx - self.w / 2.0,
            self.cy - self.h / 2.0,
            self.w,
            self.h,
        )
    }

    fn s_z(&self) -> f32 {
        let c = self.model.card.context_amount * (self.w + self.h);
        ((self.w + c) * (self.h + c)).sqrt()
    }

    fn set_rect(&mut self, r: Rect) {
        (self.cx, self.cy) = r.centre();
        (self.w, self.h) = (r.w, r.h);
    }

    /// One frame while the target fills the view: a re-detection now and then (taken when
    /// its box is at least the set-up size), else the box moves with the view; Lost when the
    /// view is left.
    fn follow_view(&mut self, frame: &Gray) -> Track {
        let (followed, set_up) = (self.close.frames(), self.set_up);
        if let Some(t) = recheck(self, followed, set_up, frame) {
            return t;
        }
        match self.close.follow(frame) {
            Some(r) => {
                self.set_rect(r);
                self.score = self.close.score();
                self.state = TrackState::Uncertain;
            }
            None => {
                self.score = 0.0;
                self.state = TrackState::Lost;
            }
        }
        Track {
            rect: self.rect(),
            score: self.score,
            state: self.state,
        }
    }

    /// One search around the current box: the new box and its raw score, pysot's way. `None`
    /// when the model fails (reported as a lost frame by the caller).
    fn step(&self, frame: &Gray) -> Option<(f32, f32, f32, f32, f32)> {
        let zf = self.zf.as_ref()?;
        let card = &self.model.card;
        let s_z = self.s_z();
        let scale_z = card.exemplar_size as f32 / s_z;
        let s_x = s_z * card.instance_size as f32 / card.exemplar_size as f32;
        let x = crop(frame, self.cx, self.cy, s_x, card.instance_size, || {
            mean(frame)
        });
        let (scores, boxes) = self.model.score(zf, &x).ok()?;
        let sz = |w: f32, h: f32| {
            let pad = (w + h) * 0.5;
            ((w + pad) * (h + pad)).sqrt()
        };
        let change = |r: f32| r.max(1.0 / r);
        let target_sz = sz(self.w * scale_z, self.h * scale_z);
        let target_ratio = self.w / self.h;
        let hy = self.cfg.hyper;
        let mut best = (f32::MIN, 0usize, 0f32);
        for (i, (&s, b)) in scores.iter().zip(&boxes).enumerate() {
            let s_c = change(sz(b[2], b[3]) / target_sz);
            let r_c = change(target_ratio / (b[2] / b[3]));
            let penalty = (-(r_c * s_c - 1.0) * hy.penalty_k).exp();
            let pscore = penalty * s * (1.0 - hy.window_influence)
                + self.model.window[i] * hy.window_influence;
            if pscore > best.0 {
                best = (pscore, i, penalty);
            }
        }
        let (_, i, penalty) = best;
        let b = boxes[i];
        let score = scores[i];
        let lr = penalty * score * hy.lr;
        let cx = b[0] / scale_z + self.cx;
        let cy = b[1] / scale_z + self.cy;
        let w = self.w * (1.0 - lr) + b[2] / scale_z * lr;
        let h = self.h * (1.0 - lr) + b[3] / scale_z * lr;
        let fw = frame.width as f32;
        let fh = frame.height as f32;
        Some((
            cx.clamp(0.0, fw),
            cy.clamp(0.0, fh),
            w.clamp(10f32.min(fw), fw.max(1.0) * MAX_BOX_FRAMES),
            h.clamp(10f32.min(fh), fh.max(1.0) * MAX_BOX_FRAMES),
            score,
        ))
    }
}

impl Tracker for SiamRpnTracker {
    fn set_look_alikes(&mut self, crops: &[Gray]) {
        // The whole-frame search that proposes where to look is the correlation tracker's.
        self.finder.set_look_alikes(crops);
    }

    fn init(&mut self, frame: &Gray, rect: Rect) {
        let (cx, cy) = rect.centre();
        self.cx = cx;
        self.cy = cy;
        self.w = rect.w.max(2.0);
        self.h = rect.h.max(2.0);
        let card = &self.model.card;
        let z = crop(frame, cx, cy, self.s_z(), card.exemplar_size, || {
            mean(frame)
        });
        self.zf = self.model.template_features(&z).ok();
        self.finder.init(frame, rect);
        self.motion.reset(rect);
        self.set_up = rect;
        self.close.end();
        self.score = 1.0;
        self.low = 0;
        self.state = if self.zf.is_some() {
            TrackState::Tracking
        } else {
            TrackState::Lost
        };
    }

    fn update(&mut self, frame: &Gray) -> Track {
        self.finder.tick();
        if self.state == TrackState::Lost {
            return Track {
                rect: self.rect(),
                score: 0.0,
                state: TrackState::Lost,
            };
        }
        if self.close.active() {
            return self.follow_view(frame);
        }
        let Some((cx, cy, w, h, score)) = self.step(frame) else {
            self.state = TrackState::Lost;
            return Track {
                rect: self.rect(),
                score: 0.0,
                state: TrackState::Lost,
            };
        };
        let fw = frame.width as f32;
        let fh = frame.height as f32;
        let found = Rect::new(cx - w / 2.0, cy - h / 2.0, w, h);
        let jumped = !self.motion.accept(found, self.cfg.jump_gate);
        if jumped {
            // The best place is not where the target can be: a look-alike. The box coasts on.
            if score >= self.cfg.lost_threshold {
                self.finder.learn_look_alike(frame, found);
            }
            (self.cx, self.cy) = self.motion.coast(self.rect()).centre();
            self.score = 0.0;
        } else {
            (self.cx, self.cy, self.w, self.h, self.score) = (cx, cy, w, h, score);
        }
        let out_of_view = self.rect().visible_share(fw, fh) < 0.3;
        if jumped || self.score < self.cfg.lost_threshold || out_of_view {
            self.low += 1;
        } else {
            self.low = 0;
        }
        self.state = if self.low >= self.cfg.lost_after {
            let (r, set_up) = (self.rect(), self.set_up);
            if self
                .close
                .begin_if_filling(frame, r, set_up, self.cfg.close_up_growth)
            {
                // The camera is at the target: follow the view.
                self.set_rect(self.rect().clamped(fw, fh));
                self.score = self.close.score();
                TrackState::Uncertain
            } else {
                if self.motion.leaving(self.rect(), fw, fh) {
                    self.finder.hold_off(self.cfg.exit_hold_off, self.rect());
                }
                TrackState::Lost
            }
        } else if self.score >= self.cfg.track_threshold && self.low == 0 {
            TrackState::Tracking
        } else {
            TrackState::Uncertain
        };
        let score = self.score;
        Track {
            rect: self.rect(),
            score,
            state: self.state,
        }
    }

    fn skip_frame(&mut self) {
        self.finder.skip_frame();
    }

    fn redetect(&mut self, frame: &Gray) -> Option<Track> {
        self.zf.as_ref()?;
        let proposal = self.finder.redetect(frame)?;
        // The Siamese score of a search at the proposed place decides.
        let saved = (self.cx, self.cy, self.w, self.h);
        let (cx, cy) = proposal.rect.centre();
        (self.cx, self.cy, self.w, self.h) = (cx, cy, proposal.rect.w, proposal.rect.h);
        match self.step(frame) {
            Some((cx, cy, w, h, score)) if score >= self.cfg.redetect_threshold => {
                (self.cx, self.cy, self.w, self.h, self.score) = (cx, cy, w, h, score);
                self.motion.reset(self.rect());
                self.close.end();
                self.low = 0;
                self.state = TrackState::Tracking;
                Some(Track {
                    rect: self.rect(),
                    score,
                    state: self.state,
                })
            }
            _ => {
                (self.cx, self.cy, self.w, self.h) = saved;
                None
            }
        }
    }

    fn state(&self) -> TrackState {
        self.state
    }

    /// The Siamese score of the last frame: the template is never updated, so this is the
    /// likeness to the target as set up.
    fn likeness(&self) -> f32 {
        if self.state == TrackState::Lost {
            0.0
        } else {
            self.score
        }
    }

    fn boxed_clone(&self) -> Box<dyn Tracker> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn card() -> Card {
        Card {
            exemplar_size: 127,
            instance_size: 255,
            score_size: 25,
            stride: 8,
            ratios: vec![0.33, 0.5, 1.0, 2.0, 3.0],
            scales: vec![8.0],
            context_amount: 0.5,
        }
    }

    #[test]
    fn anchors_follow_pysot_order_and_sizes() {
        let a = anchors(&card());
        assert_eq!(a.len(), 5 * 25 * 25);
        // pysot: ratio 0.33 -> ws = int(sqrt(64 / 0.33)) = 13, hs = int(13 * 0.33) = 4; x8.
        assert_eq!((a[0][2], a[0][3]), (104.0, 32.0));
        // The first anchor of a ratio is the top-left cell, -(25 // 2) * 8 = -96 from the centre.
        assert_eq!((a[0][0], a[0][1]), (-96.0, -96.0));
        // k-major: the centre cell of ratio 1 (index 2) is at offset 0 with a 64x64 box.
        let c = 2 * 625 + 12 * 25 + 12;
        assert_eq!(a[c], [0.0, 0.0, 64.0, 64.0]);
        // Columns run along x.
        assert_eq!(a[1][0] - a[0][0], 8.0);
        assert_eq!(a[25][1] - a[0][1], 8.0);
    }

    #[test]
    fn cosine_window_peaks_at_the_centre_and_is_zero_at_the_edges() {
        let w = cosine_window(25, 5);
        assert_eq!(w.len(), 5 * 625);
        assert!((w[12 * 25 + 12] - 1.0).abs() < 1e-6);
        assert!(w[0].abs() < 1e-6);
        assert_eq!(w[625 + 12 * 25 + 12], w[12 * 25 + 12]);
    }

    #[test]
    fn a_crop_past_the_frame_edge_is_padded_with_the_mean() {
        let g = Gray {
            width: 40,
            height: 30,
            data: vec![0.8; 1200],
        };
        let v = crop(&g, 0.0, 0.0, 40.0, 20, || 0.25);
        // The top-left quarter lies outside the frame, the bottom-right inside.
        assert_eq!(v[0], 0.25);
        assert!((v[19 * 20 + 19] - 0.8).abs() < 1e-6);
    }
}
