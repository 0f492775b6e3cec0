//! A correlation tracker: normalised cross-correlation of a gray template over a search window,
//! at three scales, with a slowly updated template, a Tracking / Uncertain / Lost state and
//! global re-detection over a scale pyramid of the whole frame.
//!
//! This is the classical baseline the pipeline runs until the Siamese model is trained; it
//! shares the [`Tracker`](crate::Tracker) interface with it. Normalised correlation is
//! invariant to the gain and offset of the camera's exposure, which is what changes most between
//! frames of one machine; it is not invariant to large rotations or out-of-plane turns, which
//! the slow template update follows when they are gradual.

use crate::close::{CloseUp, recheck};
use crate::{Gray, Motion, Rect, Track, TrackState, Tracker};

/// Settings of the correlation tracker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NccConfig {
    /// The template's long side in working pixels.
    pub template_side: u32,
    /// The search window is this many box sizes wide and high, centred on the last box.
    pub search_factor: f32,
    /// Scale step tried each frame (the box grows or shrinks by up to this factor).
    pub scale_step: f32,
    /// Correlation at or above which the target is Tracking.
    pub track_threshold: f32,
    /// Correlation below which the target is Lost (between the two: Uncertain).
    pub lost_threshold: f32,
    /// Frames below `lost_threshold` (or mostly out of view) before the state is Lost.
    pub lost_after: u32,
    /// Share of the new appearance blended into the template on a confident frame.
    pub update_rate: f32,
    /// Correlation a global re-detection needs to be believed.
    pub redetect_threshold: f32,
    /// Correlation with the set-up template below which the box is taken to have drifted onto
    /// something else (the updated template followed it); after `lost_after` such frames the
    /// target is Lost and the template is reset.
    pub drift_threshold: f32,
    /// Weight of the look-alike penalty in a re-detection: a place scores its correlation with
    /// the target minus this times its best correlation with a look-alike.
    pub look_alike_weight: f32,
    /// A re-detected place whose correlation with a look-alike exceeds its correlation with
    /// the target by this much is taken for the look-alike and refused.
    pub look_alike_margin: f32,
    /// A step whose box centre lies more than this many box sizes from where the motion so
    /// far puts it is a jump onto something else: it counts as a lost frame, the box coasts
    /// on, and the place jumped to is remembered as a look-alike. 0 turns the check off.
    pub jump_gate: f32,
    /// Re-detections refused after the target is lost while leaving the view through an edge
    /// (one a frame): what they find meanwhile is a look-alike, learnt as such.
    pub exit_hold_off: u32,
    /// Frames a look-alike learnt while tracking is remembered.
    pub learnt_frames: u32,
    /// A re-detection looks for boxes at least this share of the set-up width: small patches
    /// of anything match a template shrunk far enough. (There is no upper bound: a camera
    /// that comes up to its target sees it many times its set-up size.)
    pub redetect_min_scale: f32,
    /// A target about to be lost at this many times its set-up size, covering 40 % of the
    /// frame or more, fills the view (the camera is at it): the tracker follows the view
    /// instead (see [`crate::close`]), Uncertain, and tries a re-detection every
    /// [`crate::close::RECHECK_EVERY`] frames. 0 turns this off.
    pub close_up_growth: f32,
    /// Weight of the set-up template in choosing each frame's size (against the updated
    /// template's correlation); 0 chooses by the updated template alone.
    pub scale_anchor: f32,
}

impl Default for NccConfig {
    fn default() -> Self {
        NccConfig {
            template_side: 40,
            search_factor: 2.2,
            scale_step: 1.06,
            track_threshold: 0.55,
            lost_threshold: 0.35,
            lost_after: 2,
            update_rate: 0.08,
            redetect_threshold: 0.6,
            drift_threshold: 0.3,
            look_alike_weight: 0.5,
            look_alike_margin: 0.05,
            jump_gate: 0.6,
            exit_hold_off: 5,
            learnt_frames: 150,
            redetect_min_scale: 0.25,
            close_up_growth: 1.5,
            scale_anchor: 0.5,
        }
    }
}

/// The correlation tracker of one target.
#[derive(Clone, Debug)]
pub struct NccTracker {
    cfg: NccConfig,
    /// Template size in working pixels.
    tw: usize,
    th: usize,
    /// The first template (zero mean, unit norm) and the current one.
    first: Vec<f32>,
    current: Vec<f32>,
    /// Box in frame pixels.
    rect: Rect,
    /// Aspect ratio of the target (w / h), kept fixed.
    aspect: f32,
    bad_frames: u32,
    drift_frames: u32,
    state: TrackState,
    score: f32,
    /// Correlation of the box with the set-up template (the drift check's measure).
    likeness: f32,
    initialised: bool,
    /// Templates (normalised, at the template's size) of look-alikes of the target: machines of
    /// the same livery beside it. A re-detection prefers the place that looks more like the
    /// target than like any of them (DaSiamRPN's distractor-aware score).
    look_alikes: Vec<Vec<f32>>,
    /// Look-alikes learnt while tracking (places jumped to, places found just after the
    /// target left the view) and the frame after which each is forgotten; at most
    /// [`LEARNT_MAX`], the oldest replaced first.
    learnt: Vec<(Vec<f32>, u64)>,
    motion: Motion,
    /// Frames seen: calls of `update` and `tick`, and of `redetect` when it follows another
    /// `redetect` (a re-detection right after an update is on the same frame).
    frame: u64,
    /// Whether the last call was `update` or `tick`.
    updated: bool,
    /// Re-detections still to refuse after the target left the view, and where it left.
    hold_off: u32,
    exit: Rect,
    /// The box given to `init`.
    set_up: Rect,
    /// The view followed while the target fills it.
    close: CloseUp,
}

/// A place found during the hold-off after an exit is learnt as a look-alike only when its
/// width is within this ratio of the exit box's ([`NccTracker::hold_off`]).
const EXIT_SIZE_RATIO: f32 = 1.5;

/// Look-alikes learnt while tracking, at most.
pub const LEARNT_MAX: usize = 8;

impl NccTracker {
    /// A tracker with these settings; call [`Tracker::init`] before use.
    pub fn new(cfg: NccConfig) -> Self {
        NccTracker {
            cfg,
            tw: 1,
            th: 1,
            first: Vec::new(),
            current: Vec::new(),
            rect: Rect::new(0.0, 0.0, 1.0, 1.0),
            aspect: 1.0,
            bad_frames: 0,
            drift_frames: 0,
            state: TrackState::Lost,
            score: 0.0,
            likeness: 0.0,
            initialised: false,
            look_alikes: Vec::new(),
            learnt: Vec::new(),
            motion: Motion::default(),
            frame: 0,
            updated: false,
            hold_off: 0,
            exit: Rect::new(0.0, 0.0, 1.0, 1.0),
            set_up: Rect::new(0.0, 0.0, 1.0, 1.0),
            close: CloseUp::default(),
        }
    }

    /// Counts a frame, so that learnt look-alikes are forgotten and the hold-off after an exit
    /// ends on time. `update` calls it, and `redetect` when no `update` came before it in the
    /// frame; a tracker that uses this one only to propose re-detections calls it on each of its
    /// own updates.
    pub fn tick(&mut self) {
        self.updated = true;
        self.frame += 1;
        self.hold_off = self.hold_off.saturating_sub(1);
        let now = self.frame;
        self.learnt.retain(|(_, until)| *until >= now);
    }

    /// Remembers the place `r` of `frame` as a look-alike of the target for
    /// `learnt_frames` frames: it looked like the target but cannot be it.
    pub fn learn_look_alike(&mut self, frame: &Gray, r: Rect) {
        if !self.initialised || r.visible_share(frame.width as f32, frame.height as f32) < 0.5 {
            return;
        }
        let t = self.template_at(frame, r);
        if self.learnt.len() >= LEARNT_MAX {
            self.learnt.remove(0);
        }
        self.learnt
            .push((t, self.frame + u64::from(self.cfg.learnt_frames)));
    }

    /// For the next `frames` frames, re-detections refuse places that neither overlap `exit`
    /// nor lie within half its size of it, and learn them as look-alikes: the target just left
    /// the view at `exit` and cannot be back elsewhere at once. A place half again as wide as
    /// `exit`, or narrower than `exit` by as much, is refused but not learnt: it is no neighbour
    /// seen beside what left (the neighbours in a row of machines are at its distance), and on
    /// camera recordings it was most often the target itself, come nearer or seen whole again
    /// while the box that left had slid off it. (A part of the target, which looks like the
    /// whole at a smaller size, may then be taken after the hold-off; the pipeline's check of a
    /// screen that looks unlike its template finds the whole again.)
    pub fn hold_off(&mut self, frames: u32, exit: Rect) {
        self.hold_off = frames;
        self.exit = exit;
    }

    /// How many look-alikes are known (set up and learnt).
    fn look_alike_count(&self) -> usize {
        self.look_alikes.len() + self.learnt.len()
    }

    fn template_size(&self, r: Rect) -> (usize, usize) {
        let side = self.cfg.template_side as f32;
        if r.w >= r.h {
            (side as usize, ((side * r.h / r.w).round() as usize).max(4))
        } else {
            (((side * r.w / r.h).round() as usize).max(4), side as usize)
        }
    }

    /// The search window for boxes of width `bw` (height from the aspect) whose centre lies in
    /// `region`, resampled so that a box maps onto the template: (pixels, width, height, the
    /// window in frame pixels, working pixels per frame pixel). `None` when it is smaller than
    /// the template or unreasonably large.
    fn window(
        &self,
        frame: &Gray,
        region: Rect,
        bw: f32,
    ) -> Option<(Vec<f32>, usize, usize, Rect, f32)> {
        let bh = bw / self.aspect;
        // Working scale: the box maps onto the template.
        let s = self.tw as f32 / bw;
        // The window of frame pixels that holds every candidate box.
        let win = Rect::new(
            region.x - bw / 2.0,
            region.y - bh / 2.0,
            region.w + bw,
            region.h + bh,
        );
        let ww = (win.w * s).round() as usize;
        let wh = (win.h * s).round() as usize;
        if ww < self.tw || wh < self.th || ww * wh > 4_000_000 {
            return None;
        }
        Some((frame.resample(win, ww, wh), ww, wh, win, s))
    }

    /// Best match of `tmpl` for boxes of width `bw` (height from the aspect) whose centre lies in
    /// `region` (frame pixels); returns (correlation, box).
    fn search(&self, frame: &Gray, tmpl: &[f32], region: Rect, bw: f32) -> Option<(f32, Rect)> {
        let (img, ww, wh, win, s) = self.window(frame, region, bw)?;
        let (c, x, y) = best_ncc(&img, ww, wh, tmpl, self.tw, self.th)?;
        let rect = Rect::new(
            win.x + x as f32 / s,
            win.y + y as f32 / s,
            bw,
            bw / self.aspect,
        );
        Some((c, rect))
    }

    /// Like [`NccTracker::search`], but the best `k` places at least half a box apart.
    fn search_top(
        &self,
        frame: &Gray,
        tmpl: &[f32],
        region: Rect,
        bw: f32,
        k: usize,
    ) -> Vec<(f32, Rect)> {
        let Some((img, ww, wh, win, s)) = self.window(frame, region, bw) else {
            return Vec::new();
        };
        top_ncc(&img, ww, wh, tmpl, self.tw, self.th, k)
            .into_iter()
            .map(|(c, x, y)| {
                (
                    c,
                    Rect::new(
                        win.x + x as f32 / s,
                        win.y + y as f32 / s,
                        bw,
                        bw / self.aspect,
                    ),
                )
            })
            .collect()
    }

    /// Places in `frame` that look like the target set up at `target` (correlation with its
    /// template at least `min_score`, within a factor 1.25 of its size) and do not overlap it:
    /// the look-alikes to give [`NccTracker::set_look_alikes`]. At most `max`, best first.
    pub fn find_look_alikes(
        &self,
        frame: &Gray,
        target: Rect,
        min_score: f32,
        max: usize,
    ) -> Vec<(f32, Rect)> {
        if !self.initialised {
            return Vec::new();
        }
        let (fw, fh) = (frame.width as f32, frame.height as f32);
        let mut found: Vec<(f32, Rect)> = Vec::new();
        for k in [1.0 / 1.25, 1.0 / 1.12, 1.0, 1.12, 1.25] {
            let bw = target.w * k;
            let bh = bw / self.aspect;
            if bw > fw || bh > fh {
                continue;
            }
            let region = Rect::new(bw / 2.0, bh / 2.0, fw - bw, fh - bh);
            found.extend(
                self.search_top(frame, &self.first, region, bw, max + 2)
                    .into_iter()
                    .filter(|(c, r)| *c >= min_score && r.iou(&target) < 0.1),
            );
        }
        found.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut out: Vec<(f32, Rect)> = Vec::new();
        for (c, r) in found {
            if out.len() < max && out.iter().all(|(_, o)| o.iou(&r) < 0.3) {
                out.push((c, r));
            }
        }
        out
    }

    /// The box's best correlation with a look-alike, set up or learnt (`None` with none).
    fn most_like_look_alike(&self, frame: &Gray, r: Rect) -> Option<f32> {
        if self.look_alike_count() == 0 {
            return None;
        }
        let mut p = frame.resample(r, self.tw, self.th);
        normalise(&mut p);
        let learnt = self.learnt.iter().map(|(t, _)| t);
        self.look_alikes
            .iter()
            .chain(learnt)
            .map(|t| dot8(&p, t))
            .reduce(f32::max)
    }

    fn template_at(&self, frame: &Gray, r: Rect) -> Vec<f32> {
        let mut t = frame.resample(r, self.tw, self.th);
        normalise(&mut t);
        t
    }

    /// Turns Lost; when the box is leaving the view, re-detections are held off. A target
    /// grown to fill the view is not lost: the view is followed instead (Uncertain).
    fn lose(&mut self, frame: &Gray) {
        let (fw, fh) = (frame.width as f32, frame.height as f32);
        let was = self.state;
        if self
            .close
            .begin_if_filling(frame, self.rect, self.set_up, self.cfg.close_up_growth)
        {
            self.rect = self.rect.clamped(fw, fh);
            self.score = self.close.score();
            self.likeness = 0.0;
            self.state = TrackState::Uncertain;
            return;
        }
        self.state = TrackState::Lost;
        if was != TrackState::Lost && self.motion.leaving(self.rect, fw, fh) {
            self.hold_off(self.cfg.exit_hold_off, self.rect);
        }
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
                self.rect = r;
                self.score = self.close.score();
                self.state = TrackState::Uncertain;
            }
            None => {
                self.score = 0.0;
                self.bad_frames = self.cfg.lost_after;
                self.state = TrackState::Lost;
            }
        }
        self.last()
    }

    /// The current box and score without a new frame.
    pub fn last(&self) -> Track {
        Track {
            rect: self.rect,
            score: self.score,
            state: self.state,
        }
    }
}

impl Tracker for NccTracker {
    fn skip_frame(&mut self) {
        if self.initialised {
            self.tick();
        }
    }

    fn init(&mut self, frame: &Gray, rect: Rect) {
        let rect = rect.clamped(frame.width as f32, frame.height as f32);
        (self.tw, self.th) = self.template_size(rect);
        self.aspect = rect.w / rect.h;
        self.rect = rect;
        self.first = self.template_at(frame, rect);
        self.current = self.first.clone();
        self.bad_frames = 0;
        self.state = TrackState::Tracking;
        self.score = 1.0;
        self.likeness = 1.0;
        self.initialised = true;
        self.motion.reset(rect);
        self.learnt.clear();
        self.hold_off = 0;
        self.set_up = rect;
        self.close.end();
    }

    fn update(&mut self, frame: &Gray) -> Track {
        if !self.initialised {
            return self.last();
        }
        self.tick();
        if self.close.active() {
            return self.follow_view(frame);
        }
        let r = self.rect;
        let (cx, cy) = r.centre();
        let region = Rect::new(
            cx - r.w * (self.cfg.search_factor - 1.0) / 2.0,
            cy - r.h * (self.cfg.search_factor - 1.0) / 2.0,
            r.w * (self.cfg.search_factor - 1.0),
            r.h * (self.cfg.search_factor - 1.0),
        );
        let mut best: Option<(f32, f32, Rect)> = None;
        let a = self.cfg.scale_anchor;
        for k in [1.0 / self.cfg.scale_step, 1.0, self.cfg.scale_step] {
            if let Some((c, b)) = self.search(frame, &self.current, region, r.w * k) {
                // The size is chosen with the set-up template too: the updated one follows
                // whatever the box holds, a part of the target included, so alone it lets
                // the box stay small while the target grows.
                let c0 = if a > 0.0 {
                    dot8(&self.template_at(frame, b), &self.first)
                } else {
                    0.0
                };
                // A small preference for keeping the size: scale changes must earn it.
                let rank = (1.0 - a) * c + a * c0 + if k == 1.0 { 0.01 } else { 0.0 };
                let c = if k == 1.0 { c + 0.01 } else { c };
                if best.is_none_or(|(br, _, _)| rank > br) {
                    best = Some((rank, c, b));
                }
            }
        }
        let best = best.map(|(_, c, b)| (c, b));
        let fw = frame.width as f32;
        let fh = frame.height as f32;
        match best {
            Some((c, b)) => {
                let visible = b.visible_share(fw, fh);
                // Does the box still look like what was set up?
                let c0: f32 = self
                    .template_at(frame, b)
                    .iter()
                    .zip(&self.first)
                    .map(|(p, q)| p * q)
                    .sum();
                self.likeness = c0;
                if c0 < self.cfg.drift_threshold && visible > 0.9 {
                    self.drift_frames += 1;
                    if self.drift_frames >= self.cfg.lost_after {
                        self.drift_frames = 0;
                        self.current = self.first.clone();
                        self.score = c0.max(0.0);
                        self.lose(frame);
                        self.bad_frames = self.cfg.lost_after;
                        return self.last();
                    }
                } else {
                    self.drift_frames = 0;
                }
                self.score = (c * visible).clamp(0.0, 1.0);
                if self.score >= self.cfg.lost_threshold {
                    if !self.motion.accept(b, self.cfg.jump_gate) {
                        // A jump: the place is a look-alike; the target coasts on.
                        self.learn_look_alike(frame, b);
                        self.rect = self.motion.coast(self.rect);
                        self.score = 0.0;
                        self.bad_frames += 1;
                        if self.bad_frames >= self.cfg.lost_after {
                            self.lose(frame);
                        } else {
                            self.state = TrackState::Uncertain;
                        }
                        return self.last();
                    }
                    self.rect = b;
                }
                if self.score >= self.cfg.track_threshold {
                    self.bad_frames = 0;
                    self.state = TrackState::Tracking;
                    if visible > 0.95 {
                        let fresh = self.template_at(frame, b);
                        let a = self.cfg.update_rate;
                        for (t, f) in self.current.iter_mut().zip(&fresh) {
                            *t = (1.0 - a) * *t + a * f;
                        }
                        normalise(&mut self.current);
                    }
                } else if self.score >= self.cfg.lost_threshold {
                    self.bad_frames = 0;
                    self.state = TrackState::Uncertain;
                } else {
                    self.bad_frames += 1;
                    if self.bad_frames >= self.cfg.lost_after {
                        self.lose(frame);
                    } else {
                        self.state = TrackState::Uncertain;
                    }
                }
            }
            None => {
                self.score = 0.0;
                self.bad_frames += 1;
                if self.bad_frames >= self.cfg.lost_after {
                    self.lose(frame);
                }
            }
        }
        self.last()
    }

    fn redetect(&mut self, frame: &Gray) -> Option<Track> {
        if !self.initialised {
            return None;
        }
        if !self.updated {
            self.tick();
        }
        self.updated = false;
        let holding = self.hold_off > 0;
        let fw = frame.width as f32;
        let fh = frame.height as f32;
        // Coarse pass: the first template at half its size (at least 20 pixels on its long
        // side), over the whole frame, box widths from 6 % of the frame to nearly all of it
        // (and at least `redetect_min_scale` of the set-up width) in steps of 1.25; the best
        // place at each width is a candidate.
        let k = (self.tw.max(self.th) as f32 / 20.0).clamp(1.0, 2.0);
        let coarse = NccTracker {
            tw: ((self.tw as f32 / k) as usize).max(6),
            th: ((self.th as f32 / k) as usize).max(6),
            ..self.clone()
        };
        let first = {
            let mut t = shrink(&self.first, self.tw, self.th, coarse.tw, coarse.th);
            normalise(&mut t);
            t
        };
        // With look-alikes known, the best place of a width may be one of them: the best few
        // of every width go on to the fine pass.
        let per_width = 1 + self.look_alike_count().min(4);
        let mut candidates: Vec<(f32, Rect)> = Vec::new();
        let mut bw = fw * 0.06;
        while bw < self.set_up.w * self.cfg.redetect_min_scale {
            bw *= 1.25;
        }
        while bw <= fw * 0.95 && bw / self.aspect <= fh * 0.98 {
            let bh = bw / self.aspect;
            let region = Rect::new(bw / 2.0, bh / 2.0, fw - bw, fh - bh);
            if per_width == 1 {
                candidates.extend(coarse.search(frame, &first, region, bw));
            } else {
                candidates.extend(coarse.search_top(frame, &first, region, bw, per_width));
            }
            bw *= 1.25;
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        // Fine pass around the best place of every width that matched at all, with the full
        // template, at three scales. Parts of a target often look like the whole at a smaller
        // size (the panels of a screen) and win the coarse pass, so every width gets its chance.
        // A place is ranked by its correlation with the target, less the look-alike penalty.
        let mut best: Option<(f32, f32, Option<f32>, Rect)> = None;
        for (_, r) in candidates.into_iter().filter(|c| c.0 > 0.2) {
            let (cx, cy) = r.centre();
            let region = Rect::new(cx - r.w * 0.15, cy - r.h * 0.15, r.w * 0.3, r.h * 0.3);
            for k in [1.0 / 1.12, 1.0, 1.12] {
                if let Some((c, b)) = self.search(frame, &self.first, region, r.w * k) {
                    let most = self.most_like_look_alike(frame, b);
                    let rank = c - self.cfg.look_alike_weight * most.unwrap_or(0.0).max(0.0);
                    if best.is_none_or(|(br, _, _, _)| rank > br) {
                        best = Some((rank, c, most, b));
                    }
                }
            }
        }
        let (_, c, most, b) = best?;
        if c < self.cfg.redetect_threshold {
            return None;
        }
        if holding {
            // The target has just left the view: what looks like it away from there is
            // something else.
            let ((bx, by), (ex, ey)) = (b.centre(), self.exit.centre());
            let size = (self.exit.w * self.exit.h).max(1.0).sqrt();
            let away = (bx - ex).hypot(by - ey) > 0.5 * size && b.iou(&self.exit) < 0.1;
            if away {
                let ratio = b.w / self.exit.w.max(1.0);
                if (1.0 / EXIT_SIZE_RATIO..=EXIT_SIZE_RATIO).contains(&ratio) {
                    self.learn_look_alike(frame, b);
                }
                return None;
            }
        }
        if most.is_some_and(|m| m >= c + self.cfg.look_alike_margin) {
            // Clearly more like a look-alike than like the target.
            return None;
        }
        self.rect = b;
        self.motion.reset(b);
        self.close.end();
        self.score = c;
        self.likeness = c;
        self.state = TrackState::Tracking;
        self.bad_frames = 0;
        self.drift_frames = 0;
        // Start again from the template that was set up, not from what drifted.
        self.current = self.first.clone();
        Some(self.last())
    }

    fn set_look_alikes(&mut self, crops: &[Gray]) {
        self.look_alikes = crops
            .iter()
            .filter(|c| c.width >= 4 && c.height >= 4)
            .map(|c| {
                let mut t = c.resample(
                    Rect::new(0.0, 0.0, c.width as f32, c.height as f32),
                    self.tw,
                    self.th,
                );
                normalise(&mut t);
                t
            })
            .collect();
    }

    fn state(&self) -> TrackState {
        self.state
    }

    /// The correlation of the box with the set-up template (-1..1): low while a wrong place
    /// is tracked steadily, which the score against the updated template does not show.
    fn likeness(&self) -> f32 {
        self.likeness
    }

    fn boxed_clone(&self) -> Box<dyn Tracker> {
        Box::new(self.clone())
    }
}

/// A `w × h` patch resampled to `nw × nh` (area average).
fn shrink(t: &[f32], w: usize, h: usize, nw: usize, nh: usize) -> Vec<f32> {
    let g = Gray {
        width: w as u32,
        height: h as u32,
        data: t.to_vec(),
    };
    g.resample(Rect::new(0.0, 0.0, w as f32, h as f32), nw, nh)
}

/// Zero mean, unit norm (all zeros for a flat patch).
fn normalise(t: &mut [f32]) {
    let n = t.len().max(1) as f32;
    let mean = t.iter().sum::<f32>() / n;
    let mut ss = 0.0f32;
    for v in t.iter_mut() {
        *v -= mean;
        ss += *v * *v;
    }
    let norm = ss.sqrt();
    if norm > 1e-6 {
        for v in t.iter_mut() {
            *v /= norm;
        }
    }
}

/// A dot product over eight independent partial sums, which the compiler turns into SIMD
/// (a single running sum must add in order and cannot be vectorised).
fn dot8(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(p, q)| p * q)
        .sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// The position of the best normalised cross-correlation of a normalised template over an
/// image: (correlation, x, y) of the template's top-left corner.
fn best_ncc(
    img: &[f32],
    iw: usize,
    ih: usize,
    t: &[f32],
    tw: usize,
    th: usize,
) -> Option<(f32, usize, usize)> {
    let mut best: Option<(f32, usize, usize)> = None;
    scan_ncc(img, iw, ih, t, tw, th, |c, x, y| {
        if best.is_none_or(|(bc, _, _)| c > bc) {
            best = Some((c, x, y));
        }
    });
    best
}

/// The normalised cross-correlation of a normalised template at every position of an image,
/// row-major over the `(iw - tw + 1) × (ih - th + 1)` top-left corners; `-inf` where the window
/// is flat.
fn ncc_map(img: &[f32], iw: usize, ih: usize, t: &[f32], tw: usize, th: usize) -> Option<Vec<f32>> {
    if iw < tw || ih < th {
        return None;
    }
    let mw = iw - tw + 1;
    let mut map = vec![f32::NEG_INFINITY; mw * (ih - th + 1)];
    scan_ncc(img, iw, ih, t, tw, th, |c, x, y| map[y * mw + x] = c);
    Some(map)
}

/// Calls `visit(correlation, x, y)` for every top-left corner, row by row, whose window is not
/// flat (nothing when the image is smaller than the template).
fn scan_ncc(
    img: &[f32],
    iw: usize,
    ih: usize,
    t: &[f32],
    tw: usize,
    th: usize,
    mut visit: impl FnMut(f32, usize, usize),
) {
    if iw < tw || ih < th {
        return;
    }
    let windows = WindowVariance::new(img, iw, ih, tw, th);
    // The template has zero mean, so the window's mean drops out of the dot product.
    let last = iw - tw;
    for y in 0..=ih - th {
        let mut x = 0;
        // `LANES` neighbouring places at once, each summed exactly as `dot8` sums it.
        while x + LANES - 1 <= last {
            let dots = dot8_across(img, iw, x, y, t, tw, th);
            for (p, &dot) in dots.iter().enumerate() {
                if let Some(var) = windows.at(x + p, y) {
                    visit((dot as f64 / var.sqrt()) as f32, x + p, y);
                }
            }
            x += LANES;
        }
        for x in x..=last {
            if let Some(var) = windows.at(x, y) {
                visit(
                    (dot8_at(img, iw, x, y, t, tw, th) as f64 / var.sqrt()) as f32,
                    x,
                    y,
                );
            }
        }
    }
}

/// The variance of every `tw × th` window of an image, from integral images of its values and
/// their squares.
struct WindowVariance {
    s1: Vec<f64>,
    s2: Vec<f64>,
    stride: usize,
    tw: usize,
    th: usize,
}

impl WindowVariance {
    fn new(img: &[f32], iw: usize, ih: usize, tw: usize, th: usize) -> Self {
        let stride = iw + 1;
        let mut s1 = vec![0f64; stride * (ih + 1)];
        let mut s2 = vec![0f64; stride * (ih + 1)];
        for y in 0..ih {
            let mut r1 = 0f64;
            let mut r2 = 0f64;
            for x in 0..iw {
                let v = img[y * iw + x] as f64;
                r1 += v;
                r2 += v * v;
                s1[(y + 1) * stride + x + 1] = s1[y * stride + x + 1] + r1;
                s2[(y + 1) * stride + x + 1] = s2[y * stride + x + 1] + r2;
            }
        }
        Self {
            s1,
            s2,
            stride,
            tw,
            th,
        }
    }

    /// The variance (sum of squares less the squared sum over n) of the window whose top-left
    /// corner is `(x, y)`, or `None` when the window is flat.
    fn at(&self, x: usize, y: usize) -> Option<f64> {
        let (s1, s2, stride, tw, th) = (&self.s1, &self.s2, self.stride, self.tw, self.th);
        let a = y * stride + x;
        let b = y * stride + x + tw;
        let c = (y + th) * stride + x;
        let d = (y + th) * stride + x + tw;
        let sum = s1[d] - s1[b] - s1[c] + s1[a];
        let sq = s2[d] - s2[b] - s2[c] + s2[a];
        let var = sq - sum * sum / (tw * th) as f64;
        (var > 1e-6).then_some(var)
    }
}

/// The dot product of a `tw × th` template with the window whose top-left corner is `(x, y)`,
/// summed row by row with `dot8`.
fn dot8_at(img: &[f32], iw: usize, x: usize, y: usize, t: &[f32], tw: usize, th: usize) -> f32 {
    let mut dot = 0f32;
    for ty in 0..th {
        let row = &img[(y + ty) * iw + x..(y + ty) * iw + x + tw];
        dot += dot8(row, &t[ty * tw..(ty + 1) * tw]);
    }
    dot
}

/// How many neighbouring places `dot8_across` correlates at once (four: its 8 × 4 partial sums
/// fit the sixteen SSE registers; eight spill them and were slower).
const LANES: usize = 4;

/// The dot products of a `tw × th` template with the windows whose top-left corners are
/// `(x + p, y)` for p in `0..LANES`, each the same to the bit as `dot8` summed row by row: every
/// addition of `dot8` (its eight partial sums, their sum, the tail) is done in the same order,
/// only for neighbouring places side by side, so the compiler can use SIMD across the places.
/// `dot8` alone ends every row of a 20-pixel template with a serial sum of its eight partial
/// sums, which is most of the work of re-detection's small templates.
fn dot8_across(
    img: &[f32],
    iw: usize,
    x: usize,
    y: usize,
    t: &[f32],
    tw: usize,
    th: usize,
) -> [f32; LANES] {
    // The value `Iterator::sum` starts from, which `dot8` adds its sums to.
    let start: f32 = std::iter::empty::<f32>().sum();
    let whole = tw - tw % 8;
    let mut dot = [0f32; LANES];
    for ty in 0..th {
        let row = &img[(y + ty) * iw + x..(y + ty) * iw + x + tw + LANES - 1];
        let tr = &t[ty * tw..(ty + 1) * tw];
        // acc[i][p]: the partial sum i of `dot8` for the place p.
        let mut acc = [[0f32; LANES]; 8];
        for j in (0..whole).step_by(8) {
            let (Some(seg), Some(tc)) = (
                row[j..].first_chunk::<{ 8 + LANES - 1 }>(),
                tr[j..].first_chunk::<8>(),
            ) else {
                break;
            };
            for i in 0..8 {
                for p in 0..LANES {
                    acc[i][p] += seg[i + p] * tc[i];
                }
            }
        }
        let mut tail = [start; LANES];
        for k in whole..tw {
            let tv = tr[k];
            for (a, v) in tail.iter_mut().zip(&row[k..k + LANES]) {
                *a += v * tv;
            }
        }
        for p in 0..LANES {
            let mut s = start;
            for a in &acc {
                s += a[p];
            }
            dot[p] += s + tail[p];
        }
    }
    dot
}

/// A place of a correlation map, ordered by its correlation, then the earlier place first.
struct Place(f32, usize);

impl PartialEq for Place {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}

impl Eq for Place {}

impl PartialOrd for Place {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

impl Ord for Place {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0).then(o.1.cmp(&self.1))
    }
}

/// The best `k` local maxima of the correlation, each at least half a template from the
/// better ones: (correlation, x, y).
fn top_ncc(
    img: &[f32],
    iw: usize,
    ih: usize,
    t: &[f32],
    tw: usize,
    th: usize,
    k: usize,
) -> Vec<(f32, usize, usize)> {
    let Some(map) = ncc_map(img, iw, ih, t, tw, th) else {
        return Vec::new();
    };
    let mw = iw - tw + 1;
    // Places in falling correlation (the earlier place first on a tie), taken from a heap: only
    // as many come off it as it takes to find `k` apart, not the whole map sorted.
    let mut order: std::collections::BinaryHeap<Place> = map
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(|(i, &v)| Place(v, i))
        .collect();
    let (sx, sy) = (tw / 2, th / 2);
    let mut out: Vec<(f32, usize, usize)> = Vec::new();
    while let Some(Place(_, i)) = order.pop() {
        let (x, y) = (i % mw, i / mw);
        if out
            .iter()
            .all(|&(_, ox, oy)| ox.abs_diff(x) > sx || oy.abs_diff(y) > sy)
        {
            out.push((map[i], x, y));
            if out.len() == k {
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The heap gives the places of a correlation map as sorting it would: highest first, the
    /// earlier place first on a tie.
    #[test]
    fn places_come_off_the_heap_in_falling_correlation_earlier_first_on_a_tie() {
        let map = [0.2, 0.9, -0.5, 0.9, 0.4, 0.9, 0.1];
        let mut heap: std::collections::BinaryHeap<Place> =
            map.iter().enumerate().map(|(i, &v)| Place(v, i)).collect();
        let mut order = Vec::new();
        while let Some(Place(_, i)) = heap.pop() {
            order.push(i);
        }
        assert_eq!(order, vec![1, 3, 5, 4, 0, 6, 2]);
    }

    /// The correlation of every place, computed one place at a time with `dot8` (the scan as it
    /// was before `dot8_across`): (bits of the correlation, x, y) in visiting order.
    fn scan_one_place_at_a_time(
        img: &[f32],
        iw: usize,
        ih: usize,
        t: &[f32],
        tw: usize,
        th: usize,
    ) -> Vec<(u32, usize, usize)> {
        let windows = WindowVariance::new(img, iw, ih, tw, th);
        let mut out = Vec::new();
        for y in 0..=ih - th {
            for x in 0..=iw - tw {
                if let Some(var) = windows.at(x, y) {
                    let dot = dot8_at(img, iw, x, y, t, tw, th);
                    out.push((((dot as f64 / var.sqrt()) as f32).to_bits(), x, y));
                }
            }
        }
        out
    }

    /// Correlating neighbouring places side by side gives every place the correlation it had
    /// one place at a time, to the bit, and visits the same places in the same order: for
    /// templates narrower than, as wide as and wider than `dot8`'s eight lanes, image widths
    /// that leave places over after the last group, and a flat band whose places are skipped.
    #[test]
    fn side_by_side_correlation_matches_one_place_at_a_time_to_the_bit() {
        for (iw, ih, tw, th) in [
            (31usize, 17usize, 3usize, 4usize),
            (40, 20, 8, 5),
            (57, 30, 13, 9),
            (90, 41, 20, 12),
            (67, 45, 40, 25),
            (21, 9, 21, 9),
        ] {
            let img: Vec<f32> = (0..iw * ih)
                .map(|i| {
                    let (x, y) = (i % iw, i / iw);
                    if (5..9).contains(&y) && x < iw / 2 {
                        0.5
                    } else {
                        ((i * 7919) % 251) as f32 / 250.0 - 0.3
                    }
                })
                .collect();
            let mut t: Vec<f32> = (0..tw * th)
                .map(|i| ((i * 104729) % 97) as f32 / 96.0)
                .collect();
            normalise(&mut t);
            let mut seen = Vec::new();
            scan_ncc(&img, iw, ih, &t, tw, th, |c, x, y| {
                seen.push((c.to_bits(), x, y))
            });
            let want = scan_one_place_at_a_time(&img, iw, ih, &t, tw, th);
            assert!(!want.is_empty(), "{iw}x{ih} / {tw}x{th}");
            assert_eq!(seen, want, "{iw}x{ih} / {tw}x{th}");
        }
    }

    /// A textured frame with a distinctive patch at (px, py).
    fn scene(w: usize, h: usize, px: f32, py: f32, size: f32, gain: f32) -> Gray {
        let mut data = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                // Low-contrast background texture.
                let bg = 0.3 + 0.05 * ((x as f32 * 0.37).sin() * (y as f32 * 0.23).cos());
                let u = (x as f32 - px) / size;
                let v = (y as f32 - py) / size;
                let obj = if (0.0..1.0).contains(&u) && (0.0..0.7).contains(&v) {
                    // A panel with a window and a dark screen.
                    if (0.6..0.9).contains(&u) && (0.1..0.3).contains(&v) {
                        0.05
                    } else if (0.1..0.5).contains(&u) && (0.1..0.5).contains(&v) {
                        0.5 + 0.3 * ((u * 20.0).sin())
                    } else {
                        0.8
                    }
                } else {
                    bg
                };
                data[y * w + x] = obj * gain;
            }
        }
        Gray {
            width: w as u32,
            height: h as u32,
            data,
        }
    }

    /// A frame holding machines that share one livery and differ in a small badge: each is
    /// (x, y, badge on the left, noise amplitude). Parts outside the frame are cut off.
    fn row(w: usize, h: usize, machines: &[(i64, i64, bool, f32)]) -> Gray {
        let mut data: Vec<f32> = (0..w * h)
            .map(|i| 0.3 + 0.05 * ((i % w) as f32 * 0.37).sin() * ((i / w) as f32 * 0.23).cos())
            .collect();
        for &(mx, my, left, noise) in machines {
            for y in 0..48 {
                for x in 0..64 {
                    let body = 0.75 + 0.15 * ((x as f32 * 0.5).sin() * (y as f32 * 0.3).cos());
                    let window = (8..30).contains(&x) && (8..30).contains(&y);
                    let badge_x = if left { 36..42 } else { 50..56 };
                    let badge = badge_x.contains(&x) && (10..16).contains(&y);
                    // The badge is as dark as the window.
                    let mut v = if badge || window { 0.35 } else { body };
                    // Deterministic pseudo-noise.
                    let seed = (x * 7919 + y * 104_729) as i64 + mx * 31;
                    let n = (seed.rem_euclid(1000) as f32 / 1000.0) - 0.5;
                    v += noise * n;
                    let (fx, fy) = (mx + x as i64, my + y as i64);
                    if (0..w as i64).contains(&fx) && (0..h as i64).contains(&fy) {
                        data[fy as usize * w + fx as usize] = v;
                    }
                }
            }
        }
        Gray {
            width: w as u32,
            height: h as u32,
            data,
        }
    }

    /// A copy of the target a fifth of its set-up size is not the target: a re-detection
    /// does not look that small (without the bound it takes the copy).
    #[test]
    fn re_detection_does_not_take_a_far_smaller_copy_for_the_target() {
        let set_up = scene(480, 270, 100.0, 60.0, 200.0, 1.0);
        let small = scene(480, 270, 300.0, 150.0, 40.0, 1.0);
        let mut bounded = NccTracker::new(NccConfig::default());
        bounded.init(&set_up, Rect::new(100.0, 60.0, 200.0, 140.0));
        let mut unbounded = NccTracker::new(NccConfig {
            redetect_min_scale: 0.0,
            ..NccConfig::default()
        });
        unbounded.init(&set_up, Rect::new(100.0, 60.0, 200.0, 140.0));
        let copy = Rect::new(300.0, 150.0, 40.0, 28.0);
        let found = unbounded.redetect(&small).expect("the copy matches");
        assert!(found.rect.iou(&copy) > 0.3, "{found:?}");
        assert_eq!(bounded.redetect(&small), None);
    }

    #[test]
    fn a_look_alike_learnt_at_set_up_is_not_taken_for_the_target() {
        // Set-up: the target (badge left) and a look-alike (badge right).
        let setup = row(400, 200, &[(40, 40, true, 0.0), (240, 40, false, 0.0)]);
        let target = Rect::new(40.0, 40.0, 64.0, 48.0);
        let mut t = NccTracker::new(NccConfig::default());
        t.init(&setup, target);
        let found = t.find_look_alikes(&setup, target, 0.5, 4);
        assert!(
            found
                .iter()
                .any(|(_, r)| r.iou(&Rect::new(240.0, 40.0, 64.0, 48.0)) > 0.7),
            "{found:?}"
        );
        assert!(found.iter().all(|(_, r)| r.iou(&target) < 0.1), "{found:?}");
        // Later the target is seen through noise and the look-alike clearly.
        let later = row(400, 200, &[(250, 120, true, 0.7), (60, 110, false, 0.0)]);
        let truth = Rect::new(250.0, 120.0, 64.0, 48.0);
        let plain = t.clone().redetect(&later).expect("something found");
        assert!(
            plain.rect.iou(&truth) < 0.3,
            "the template alone should pick the look-alike here: {plain:?}"
        );
        let crops: Vec<Gray> = found.iter().map(|(_, r)| setup.window(*r)).collect();
        t.set_look_alikes(&crops);
        let aware = t.redetect(&later).expect("found");
        assert!(aware.rect.iou(&truth) > 0.7, "{aware:?}");
    }

    /// A small screen the camera comes up to grows sevenfold, 2 % a frame, while its exposure
    /// flickers; the box must grow with it. Choosing the size by the updated template alone
    /// (`scale_anchor` 0) the box lags behind.
    #[test]
    fn a_small_target_that_grows_steadily_is_followed_at_its_size() {
        let run = |anchor: f32| {
            let mut t = NccTracker::new(NccConfig {
                scale_anchor: anchor,
                ..NccConfig::default()
            });
            let (px, py, mut size) = (140.0f32, 100.0f32, 30.0f32);
            t.init(
                &scene(400, 300, px, py, size, 1.0),
                Rect::new(px, py, size, size * 0.7),
            );
            let mut worst = 1f32;
            for i in 0..100 {
                size *= 1.02;
                // The exposure flickers.
                let gain = if i % 9 == 4 { 0.8 } else { 1.0 };
                let tr = t.update(&scene(400, 300, px - size / 4.0, py, size, gain));
                let truth = Rect::new(px - size / 4.0, py, size, size * 0.7);
                worst = worst.min(tr.rect.iou(&truth));
            }
            worst
        };
        // Measured: worst IoU 0.86 anchored, 0.77 not.
        let anchored = run(NccConfig::default().scale_anchor);
        assert!(anchored > 0.8, "worst IoU {anchored}");
        let unanchored = run(0.0);
        assert!(unanchored < anchored - 0.05, "{unanchored} vs {anchored}");
    }

    #[test]
    fn follows_a_moving_growing_target_through_exposure_changes() {
        let mut t = NccTracker::new(NccConfig::default());
        let f0 = scene(320, 240, 60.0, 80.0, 60.0, 1.0);
        t.init(&f0, Rect::new(60.0, 80.0, 60.0, 42.0));
        let (mut px, mut py, mut size) = (60.0f32, 80.0f32, 60.0f32);
        for i in 0..30 {
            px += 3.0;
            py += 1.0;
            size *= 1.02;
            let gain = if i % 7 == 3 { 0.7 } else { 1.0 };
            let tr = t.update(&scene(320, 240, px, py, size, gain));
            let truth = Rect::new(px, py, size, size * 0.7);
            assert!(
                tr.rect.iou(&truth) > 0.6,
                "frame {i}: {:?} vs {truth:?}",
                tr.rect
            );
            assert_eq!(tr.state, TrackState::Tracking, "frame {i}");
        }
    }

    #[test]
    fn says_lost_when_the_target_leaves_and_finds_it_again() {
        let mut t = NccTracker::new(NccConfig::default());
        t.init(
            &scene(320, 240, 100.0, 80.0, 60.0, 1.0),
            Rect::new(100.0, 80.0, 60.0, 42.0),
        );
        // The target is gone: a frame with the background only.
        let empty = scene(320, 240, 1000.0, 1000.0, 60.0, 1.0);
        let mut states = Vec::new();
        for _ in 0..3 {
            states.push(t.update(&empty).state);
        }
        assert_eq!(states.last(), Some(&TrackState::Lost), "{states:?}");
        assert!(t.redetect(&empty).is_none(), "nothing to find");
        // It comes back elsewhere, a little bigger.
        let back = scene(320, 240, 220.0, 150.0, 70.0, 0.9);
        let found = t.redetect(&back).expect("found again");
        assert!(
            found.rect.iou(&Rect::new(220.0, 150.0, 70.0, 49.0)) > 0.5,
            "{found:?}"
        );
        assert_eq!(t.state(), TrackState::Tracking);
    }

    /// The camera comes up to the target fast, the box slides off it onto a part and out
    /// through the bottom edge, and the target is lost there, in view and three times the
    /// size of the box that left. A pipeline searches for a lost target every fourth frame and
    /// tells the tracker of the frames between (`skip_frame`): the hold-off after the exit lasts
    /// five frames, not five searches, and the target found meanwhile at a size the box never
    /// had is refused but not learnt as a look-alike. It is found again at the second search,
    /// four frames on (before: refused at five searches, twenty frames, and learnt each time).
    #[test]
    fn a_target_come_near_while_its_box_slid_off_is_found_again_soon_after() {
        let set_up = scene(480, 270, 200.0, 100.0, 80.0, 1.0);
        let mut t = NccTracker::new(NccConfig::default());
        t.init(&set_up, Rect::new(200.0, 100.0, 80.0, 56.0));
        // Lost leaving through the bottom edge with a box of 70 px.
        t.hold_off(5, Rect::new(150.0, 240.0, 70.0, 49.0));
        // Its screen shows something else now: it looks like the set-up only so much.
        let mut near = scene(480, 270, 90.0, 40.0, 240.0, 1.0);
        for y in 40..208 {
            for x in 90..330 {
                near.data[y * 480 + x] += 0.25 * (x as f32 * 0.08).sin() * (y as f32 * 0.06).cos();
            }
        }
        let mut found_at = None;
        for i in 0..40u32 {
            // As the pipeline does: every frame counted, a search every fourth.
            t.skip_frame();
            if i % 4 == 0
                && let Some(tr) = t.redetect(&near)
            {
                found_at = Some(i);
                assert!(
                    tr.rect.iou(&Rect::new(90.0, 40.0, 240.0, 168.0)) > 0.6,
                    "{tr:?}"
                );
                break;
            }
        }
        assert_eq!(found_at, Some(4), "found again at frame {found_at:?}");

        // A place about as wide as the box that left (a neighbour seen beside it) is learnt,
        // and refused after the hold-off too.
        let mut t = NccTracker::new(NccConfig::default());
        t.init(&set_up, Rect::new(200.0, 100.0, 80.0, 56.0));
        t.hold_off(5, Rect::new(-40.0, 60.0, 70.0, 49.0));
        let mut part = scene(480, 270, 300.0, 120.0, 80.0, 1.0);
        for y in 120..176 {
            for x in 300..380 {
                part.data[y * 480 + x] += 0.25 * (x as f32 * 0.3).sin() * (y as f32 * 0.2).cos();
            }
        }
        for i in 0..12u32 {
            t.skip_frame();
            if i % 4 == 0 {
                assert!(t.redetect(&part).is_none(), "taken at frame {i}");
            }
        }
    }

    /// The camera pans: the target leaves through the left edge while a look-alike (the same
    /// livery, the badge elsewhere) is still in view. The target is reported lost, and the
    /// look-alike is never taken for it, neither right after it left nor later; when the
    /// target comes back it is found again.
    #[test]
    fn a_target_that_leaves_the_view_is_not_replaced_by_a_look_alike() {
        let (w, h) = (400usize, 200usize);
        let at = |tx: i64, ax: i64| row(w, h, &[(tx, 60, true, 0.0), (ax, 70, false, 0.0)]);
        let mut t = NccTracker::new(NccConfig::default());
        t.init(&at(100, 300), Rect::new(100.0, 60.0, 64.0, 48.0));
        let mut lost_at = None;
        let mut look_alike_taken = Vec::new();
        for i in 1..60i64 {
            // 8 px a frame to the left; the target is gone from frame 21 on (x < -64).
            let (tx, ax) = (100 - 8 * i, 300 - 8 * i + 8 * (i - 30).max(0));
            let f = at(tx, ax);
            let mut tr = t.update(&f);
            if tr.state == TrackState::Lost {
                tr = t.redetect(&f).unwrap_or(tr);
            }
            if tr.state == TrackState::Lost {
                lost_at.get_or_insert(i);
            } else if tr.rect.iou(&Rect::new(ax as f32, 70.0, 64.0, 48.0)) > 0.3 {
                look_alike_taken.push(i);
            }
        }
        let lost_at = lost_at.expect("never reported lost");
        assert!(lost_at <= 21 + 5, "lost at frame {lost_at}");
        assert!(look_alike_taken.is_empty(), "{look_alike_taken:?}");
        // The target is back beside the look-alike.
        let back = at(60, 260);
        let found = t.redetect(&back).expect("found again");
        assert!(
            found.rect.iou(&Rect::new(60.0, 60.0, 64.0, 48.0)) > 0.7,
            "{found:?}"
        );
    }
}
