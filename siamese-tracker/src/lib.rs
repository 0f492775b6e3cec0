//! Keeping the tended machine and its HMI screen in view: the tracker interface, its state
//! (Tracking / Uncertain / Lost) and global re-detection.
//!
//! * [`Tracker`]: what the pipeline needs of a tracker.
//! * [`ncc::NccTracker`]: normalised cross-correlation at three scales with a slowly updated
//!   template and re-detection over a scale pyramid; the classical baseline.
//! * [`close`]: following the view while a target the camera has come up to fills it.
//!
//! The Siamese RPN model of seed 002 (see README.md) implements the same trait when it is
//! trained.
#![warn(missing_docs)]

pub mod close;
pub mod ncc;
pub mod siamrpn;

pub use ncc::{NccConfig, NccTracker};
pub use siamrpn::{SiamRpnConfig, SiamRpnModel, SiamRpnTracker};

/// An axis-aligned box in frame pixels (top-left origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Left.
    pub x: f32,
    /// Top.
    pub y: f32,
    /// Width.
    pub w: f32,
    /// Height.
    pub h: f32,
}

impl Rect {
    /// A box from its left, top, width and height.
    pub fn new(x: f32, y: f32, w: f32, h: f32) -> Self {
        Rect { x, y, w, h }
    }

    /// Its centre.
    pub fn centre(&self) -> (f32, f32) {
        (self.x + self.w / 2.0, self.y + self.h / 2.0)
    }

    /// Intersection over union with another box.
    pub fn iou(&self, o: &Rect) -> f32 {
        let ix = (self.x + self.w).min(o.x + o.w) - self.x.max(o.x);
        let iy = (self.y + self.h).min(o.y + o.h) - self.y.max(o.y);
        if ix <= 0.0 || iy <= 0.0 {
            return 0.0;
        }
        let i = ix * iy;
        i / (self.w * self.h + o.w * o.h - i)
    }

    /// The share of the box inside a frame of this size.
    pub fn visible_share(&self, fw: f32, fh: f32) -> f32 {
        let ix = (self.x + self.w).min(fw) - self.x.max(0.0);
        let iy = (self.y + self.h).min(fh) - self.y.max(0.0);
        if ix <= 0.0 || iy <= 0.0 || self.w <= 0.0 || self.h <= 0.0 {
            return 0.0;
        }
        ix * iy / (self.w * self.h)
    }

    /// The box cut to a frame of this size (at least 1 pixel each way).
    pub fn clamped(&self, fw: f32, fh: f32) -> Rect {
        let x = self.x.clamp(0.0, fw - 1.0);
        let y = self.y.clamp(0.0, fh - 1.0);
        let w = (self.x + self.w).min(fw) - x;
        let h = (self.y + self.h).min(fh) - y;
        Rect::new(x, y, w.max(1.0), h.max(1.0))
    }
}

/// How the target has been moving: a constant-velocity prediction of the box centre, and the
/// check that a tracker's next box is not a jump away from it. A Siamese or correlation
/// tracker that loses its target to a look-alike does so in one step, to a place the target
/// could not have moved to (the look-alike beside it, while the target leaves the view).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    cx: f32,
    cy: f32,
    vx: f32,
    vy: f32,
}

/// Weight of the newest step in the velocity estimate.
const VELOCITY_SMOOTHING: f32 = 0.5;

impl Motion {
    /// Starts again from `r`, at rest (after `init` or a re-detection).
    pub fn reset(&mut self, r: Rect) {
        (self.cx, self.cy) = r.centre();
        (self.vx, self.vy) = (0.0, 0.0);
    }

    /// `r`'s size at the centre the motion so far predicts for the next frame.
    pub fn predicted(&self, r: Rect) -> Rect {
        let (cx, cy) = (self.cx + self.vx, self.cy + self.vy);
        Rect::new(cx - r.w / 2.0, cy - r.h / 2.0, r.w, r.h)
    }

    /// Whether the centre of `r` lies within `gate` times its size (the square root of its
    /// area) of the prediction. When it does, it becomes the position and the velocity follows
    /// it; when not, nothing changes (see [`Motion::coast`]). A gate of 0 or less accepts all.
    pub fn accept(&mut self, r: Rect, gate: f32) -> bool {
        let (px, py) = self.predicted(r).centre();
        let (cx, cy) = r.centre();
        let size = (r.w * r.h).max(1.0).sqrt();
        if gate > 0.0 && ((cx - px).powi(2) + (cy - py).powi(2)).sqrt() > gate * size {
            return false;
        }
        let a = VELOCITY_SMOOTHING;
        self.vx = (1.0 - a) * self.vx + a * (cx - self.cx);
        self.vy = (1.0 - a) * self.vy + a * (cy - self.cy);
        (self.cx, self.cy) = (cx, cy);
        true
    }

    /// One frame without a believable position: `r`'s size moved on by the velocity.
    pub fn coast(&mut self, r: Rect) -> Rect {
        self.cx += self.vx;
        self.cy += self.vy;
        Rect::new(self.cx - r.w / 2.0, self.cy - r.h / 2.0, r.w, r.h)
    }

    /// Whether `r` touches an edge of a `fw × fh` frame that the motion is heading for: the
    /// target is leaving the view, so it will not be back anywhere else at once.
    pub fn leaving(&self, r: Rect, fw: f32, fh: f32) -> bool {
        let slow = 0.01 * (r.w * r.h).max(1.0).sqrt();
        (r.x <= 0.0 && self.vx < -slow)
            || (r.y <= 0.0 && self.vy < -slow)
            || (r.x + r.w >= fw && self.vx > slow)
            || (r.y + r.h >= fh && self.vy > slow)
    }
}

/// How sure the tracker is that it still sees its target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackState {
    /// The target is where the box says.
    Tracking,
    /// The match is weak (occlusion, blur, a fast turn); the box is the best guess.
    Uncertain,
    /// The target is not in the frame, or not found for several frames: re-detect.
    Lost,
}

impl TrackState {
    /// Upper-case word for logs and files.
    pub fn as_str(self) -> &'static str {
        match self {
            TrackState::Tracking => "TRACKING",
            TrackState::Uncertain => "UNCERTAIN",
            TrackState::Lost => "LOST",
        }
    }
}

/// One tracking result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    /// The box.
    pub rect: Rect,
    /// Score 0..=1.
    pub score: f32,
    /// The state.
    pub state: TrackState,
}

/// A single-target tracker.
pub trait Tracker: Send {
    /// Starts on `rect` in `frame`.
    fn init(&mut self, frame: &Gray, rect: Rect);
    /// Follows the target into the next frame.
    fn update(&mut self, frame: &Gray) -> Track;
    /// Looks for the target in the whole frame; `None` when it is not there.
    fn redetect(&mut self, frame: &Gray) -> Option<Track>;
    /// A frame went by in which the tracker is neither updated nor asked to re-detect (a
    /// pipeline searches for a lost target only every few frames): it counts the frame, so
    /// that what is timed in frames (the hold-off after the target left the view, learnt
    /// look-alikes) runs in frames of the video, not in calls. Call it instead of `update`,
    /// once a frame; a `redetect` in the same frame after it does not count the frame again.
    fn skip_frame(&mut self);
    /// The state after the last call.
    fn state(&self) -> TrackState;
    /// How much the current box looks like the target as it was set up (1 right after `init`
    /// or a re-detection): low while a wrong place is followed steadily.
    fn likeness(&self) -> f32;
    /// A copy, to try a re-detection without giving up the current track.
    fn boxed_clone(&self) -> Box<dyn Tracker>;
    /// Crops of look-alikes of the target (machines of the same livery beside it, e.g. found
    /// by [`NccTracker::find_look_alikes`] in the set-up frame): a re-detection prefers places
    /// that look more like the target than like them. Call after `init`.
    fn set_look_alikes(&mut self, crops: &[Gray]);
}

/// A gray image with values in 0..=1, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Gray {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` values.
    pub data: Vec<f32>,
}

impl Gray {
    /// From interleaved 8-bit RGB (`3 * width * height` bytes; a shorter buffer gives black
    /// pixels where it ends).
    pub fn from_rgb8(width: u32, height: u32, rgb: &[u8]) -> Self {
        let n = width as usize * height as usize;
        let mut data = vec![0f32; n];
        for (d, p) in data.iter_mut().zip(rgb.chunks_exact(3)) {
            *d = (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0;
        }
        Gray {
            width,
            height,
            data,
        }
    }

    /// Bilinear sample at (x, y) in pixel-centre coordinates, clamped at the border (the
    /// definition `resample` is checked against).
    #[cfg(test)]
    fn at(&self, x: f32, y: f32) -> f32 {
        let w = self.width as usize;
        let h = self.height as usize;
        if w == 0 || h == 0 {
            return 0.0;
        }
        let x = (x - 0.5).clamp(0.0, (w - 1) as f32);
        let y = (y - 0.5).clamp(0.0, (h - 1) as f32);
        let x0 = x as usize;
        let y0 = y as usize;
        let x1 = (x0 + 1).min(w - 1);
        let y1 = (y0 + 1).min(h - 1);
        let fx = x - x0 as f32;
        let fy = y - y0 as f32;
        let r0 = self.data[y0 * w + x0] * (1.0 - fx) + self.data[y0 * w + x1] * fx;
        let r1 = self.data[y1 * w + x0] * (1.0 - fx) + self.data[y1 * w + x1] * fx;
        r0 * (1.0 - fy) + r1 * fy
    }

    /// The window `r` at its own size (rounded; at least 1×1).
    pub fn window(&self, r: Rect) -> Gray {
        let (w, h) = ((r.w.round() as usize).max(1), (r.h.round() as usize).max(1));
        Gray {
            width: w as u32,
            height: h as u32,
            data: self.resample(r, w, h),
        }
    }

    /// The window `r` of the frame resampled to `w × h` (area-averaged when shrinking, so that
    /// small working copies do not alias). Outside the frame the border pixels repeat.
    pub fn resample(&self, r: Rect, w: usize, h: usize) -> Vec<f32> {
        let sx = r.w / w.max(1) as f32;
        let sy = r.h / h.max(1) as f32;
        let kx = (sx.ceil() as usize).clamp(1, 4);
        let ky = (sy.ceil() as usize).clamp(1, 4);
        let mut out = vec![0f32; w * h];
        let (fw, fh) = (self.width as usize, self.height as usize);
        if fw == 0 || fh == 0 || w == 0 || h == 0 {
            return out;
        }
        let norm = 1.0 / (kx * ky) as f32;
        // The bilinear taps of every sample column and row, computed once (the same arithmetic
        // as `at`, and added in the same order, so the result is the same to the bit).
        let taps = |start: f32, step: f32, k: usize, n: usize, size: usize| {
            let mut t = Vec::with_capacity(n * k);
            for o in 0..n {
                for i in 0..k {
                    let v = start + (o as f32 + (i as f32 + 0.5) / k as f32) * step;
                    let v = (v - 0.5).clamp(0.0, (size - 1) as f32);
                    let v0 = v as usize;
                    t.push((v0, (v0 + 1).min(size - 1), v - v0 as f32));
                }
            }
            t
        };
        let xs = taps(r.x, sx, kx, w, fw);
        let ys = taps(r.y, sy, ky, h, fh);
        // In two passes: first the horizontal bilinear taps of every frame row the vertical
        // taps reach, kept tap by tap; then, for each output row, the vertical taps over them,
        // added in `at`'s order (row tap, then column tap) along whole rows, which vectorises.
        // A window shrunk many times reaches only some of the rows it spans (at most 2 × ky
        // per output row), so only those get the first pass.
        let (top, bottom) = ys
            .iter()
            .fold((fh - 1, 0), |(t, b), &(y0, y1, _)| (t.min(y0), b.max(y1)));
        let mut reached = vec![false; bottom + 1 - top];
        for &(y0, y1, _) in &ys {
            reached[y0 - top] = true;
            reached[y1 - top] = true;
        }
        // The rows reached, top down, and slot[row - top]: where a reached row's taps are kept.
        let rows: Vec<usize> = (top..=bottom).filter(|&y| reached[y - top]).collect();
        let mut slot = vec![0; bottom + 1 - top];
        for (k, &y) in rows.iter().enumerate() {
            slot[y - top] = k;
        }
        let d = &self.data;
        // band[slot * kx + i][ox]: the i-th horizontal tap of output column ox.
        let mut band = vec![0f32; rows.len() * kx * w];
        for (&y, taps_of_row) in rows.iter().zip(band.chunks_exact_mut(kx * w)) {
            let row = &d[y * fw..(y + 1) * fw];
            for (i, lane) in taps_of_row.chunks_exact_mut(w).enumerate() {
                for (v, col_taps) in lane.iter_mut().zip(xs.chunks_exact(kx)) {
                    let (x0, x1, fx) = col_taps[i];
                    *v = row[x0] * (1.0 - fx) + row[x1] * fx;
                }
            }
        }
        let lane = |y: usize, i: usize| {
            let at = slot[y - top] * kx + i;
            &band[at * w..(at + 1) * w]
        };
        for (o, row_taps) in out.chunks_exact_mut(w).zip(ys.chunks_exact(ky)) {
            for &(y0, y1, fy) in row_taps {
                for i in 0..kx {
                    for ((o, &a), &b) in o.iter_mut().zip(lane(y0, i)).zip(lane(y1, i)) {
                        *o += a * (1.0 - fy) + b * fy;
                    }
                }
            }
            for o in o.iter_mut() {
                *o *= norm;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_follows_steady_steps_and_refuses_a_jump() {
        let mut m = Motion::default();
        let mut r = Rect::new(100.0, 50.0, 40.0, 40.0);
        m.reset(r);
        // Steady steps of 10 px to the left are believed, however many.
        for _ in 0..6 {
            r.x -= 10.0;
            assert!(m.accept(r, 0.6), "{r:?}");
        }
        // The prediction has learnt the velocity.
        let p = m.predicted(r);
        assert!((p.x - (r.x - 10.0)).abs() < 1.0, "{p:?}");
        // A step of two box sizes the other way is a jump, and changes nothing.
        let jump = Rect::new(r.x + 80.0, r.y, 40.0, 40.0);
        assert!(!m.accept(jump, 0.6));
        assert_eq!(m.predicted(r), p);
        // A gate of 0 accepts anything.
        assert!(m.clone().accept(jump, 0.0));
        // Coasting moves on by the velocity.
        let c = m.coast(r);
        assert!((c.x - p.x).abs() < 1e-3, "{c:?} vs {p:?}");
        // Heading out through the left edge is leaving; at rest, or heading in, it is not.
        let at_edge = Rect::new(-5.0, 50.0, 40.0, 40.0);
        assert!(m.leaving(at_edge, 320.0, 240.0));
        assert!(!m.leaving(Rect::new(300.0, 50.0, 40.0, 40.0), 320.0, 240.0));
        m.reset(at_edge);
        assert!(!m.leaving(at_edge, 320.0, 240.0));
    }

    /// `resample` with its tap tables, in two passes, gives exactly what sampling `at` point by
    /// point gives, when shrinking, enlarging and reaching past the border.
    #[test]
    fn resample_matches_point_sampling_to_the_bit() {
        let (w, h) = (37u32, 23u32);
        let data: Vec<f32> = (0..w * h)
            .map(|i| ((i * 7919) % 251) as f32 / 250.0)
            .collect();
        let g = Gray {
            width: w,
            height: h,
            data,
        };
        for (r, ow, oh) in [
            (Rect::new(0.0, 0.0, 37.0, 23.0), 9, 6),
            (Rect::new(3.3, 2.1, 10.0, 7.0), 25, 17),
            (Rect::new(-5.0, -4.0, 50.0, 30.0), 13, 8),
            (Rect::new(1.0, 1.0, 30.0, 21.0), 10, 7),
            // Shrunk so far that the taps skip rows and columns.
            (Rect::new(0.0, 0.0, 37.0, 23.0), 4, 2),
            (Rect::new(2.5, -3.0, 36.0, 30.0), 3, 3),
        ] {
            let fast = g.resample(r, ow, oh);
            let sx = r.w / ow as f32;
            let sy = r.h / oh as f32;
            let kx = (sx.ceil() as usize).clamp(1, 4);
            let ky = (sy.ceil() as usize).clamp(1, 4);
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = 0f32;
                    for j in 0..ky {
                        let y = r.y + (oy as f32 + (j as f32 + 0.5) / ky as f32) * sy;
                        for i in 0..kx {
                            let x = r.x + (ox as f32 + (i as f32 + 0.5) / kx as f32) * sx;
                            acc += g.at(x, y);
                        }
                    }
                    let slow = acc * (1.0 / (kx * ky) as f32);
                    assert_eq!(
                        fast[oy * ow + ox].to_bits(),
                        slow.to_bits(),
                        "{r:?} {ox},{oy}"
                    );
                }
            }
        }
    }
}
