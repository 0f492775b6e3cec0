//! The camera at the target: when a target that has grown well past its set-up size fills
//! the view, its template no longer matches (a tracker sees a small part of it, magnified),
//! yet it has not gone anywhere. Instead of turning Lost, a tracker then follows the view
//! itself: the target box is taken to fill the frame and moves with the whole view, measured
//! from small copies of consecutive frames. It ends when the view changes beyond a shift
//! (another scene, a cut), when the box has moved mostly out of the frame (the camera turned
//! away), or when a re-detection finds the whole target again (the camera backed off).

use crate::{Gray, Rect, Track, Tracker};

/// Width of the copies of the frame whose shifts are measured.
const VIEW_W: usize = 96;
/// Largest shift between two frames, in view pixels each way (a tenth of the frame width).
const MAX_SHIFT: i32 = 9;
/// Correlation of the shifted view with the last one below which the view has changed.
const MIN_VIEW_CORRELATION: f32 = 0.5;
/// Share of the frame the box must still cover.
const MIN_COVER: f32 = 0.25;
/// Frames between re-detections while the view is followed.
pub const RECHECK_EVERY: u32 = 10;

/// Whether a target whose tracker is about to lose it at `r` fills the view of a `fw × fh`
/// frame: `r` is at least `grown` times the size (square root of the area) of `set_up`, the
/// box the target was set up with, and the part of `r` inside the frame covers at least 40 %
/// of it. A target that leaves through an edge, or turns or is hidden at the size it was set
/// up, does not qualify.
pub fn fills_view(r: Rect, set_up: Rect, grown: f32, fw: f32, fh: f32) -> bool {
    let size = (r.w * r.h).max(0.0).sqrt();
    let set_up_size = (set_up.w * set_up.h).max(0.0).sqrt();
    let ix = (r.x + r.w).min(fw) - r.x.max(0.0);
    let iy = (r.y + r.h).min(fh) - r.y.max(0.0);
    set_up_size > 0.0
        && size >= grown * set_up_size
        && ix > 0.0
        && iy > 0.0
        && ix * iy >= 0.4 * fw * fh
}

/// Following the view while the target fills it.
#[derive(Clone, Debug, Default)]
pub struct CloseUp {
    /// The target's box (frame pixels; larger than the frame) while active.
    rect: Option<Rect>,
    /// The last view: `vw × vh`, frame pixels per view pixel `scale`.
    view: Vec<f32>,
    vw: usize,
    vh: usize,
    scale: f32,
    /// Correlation of the last two views.
    correlation: f32,
    /// Frames followed since it began.
    frames: u32,
}

impl CloseUp {
    /// Begins on `frame` with the target at `r`: the box, grown about its centre until it
    /// covers the frame (by at most 4 times), is where the target is taken to be.
    pub fn begin(&mut self, frame: &Gray, r: Rect) {
        let (fw, fh) = (frame.width as f32, frame.height as f32);
        let (cx, cy) = r.centre();
        let need_x = 2.0 * cx.max(fw - cx) / r.w.max(1.0);
        let need_y = 2.0 * cy.max(fh - cy) / r.h.max(1.0);
        let k = need_x.max(need_y).clamp(1.0, 4.0);
        self.rect = Some(Rect::new(
            cx - r.w * k / 2.0,
            cy - r.h * k / 2.0,
            r.w * k,
            r.h * k,
        ));
        (self.view, self.vw, self.vh, self.scale) = view_of(frame);
        self.correlation = 1.0;
        self.frames = 0;
    }

    /// Begins on `frame` when a tracker about to lose its target at `r` finds that it fills
    /// the view (see [`fills_view`]; a `grown` of 0 never does); whether it began.
    pub fn begin_if_filling(&mut self, frame: &Gray, r: Rect, set_up: Rect, grown: f32) -> bool {
        let (fw, fh) = (frame.width as f32, frame.height as f32);
        if grown > 0.0 && fills_view(r, set_up, grown, fw, fh) {
            self.begin(frame, r);
            true
        } else {
            false
        }
    }

    /// Ends it.
    pub fn end(&mut self) {
        self.rect = None;
        self.view.clear();
    }

    /// Whether the view is being followed.
    pub fn active(&self) -> bool {
        self.rect.is_some()
    }

    /// Frames followed since it began.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// A score for the box: half the correlation of the last two views, so never as high as
    /// a match of the target itself.
    pub fn score(&self) -> f32 {
        0.5 * self.correlation.clamp(0.0, 1.0)
    }

    /// Follows the view into `frame`: the target's box moved with it (cut to the frame), or
    /// `None` when it ends (the view changed beyond a shift, or the box covers less than a
    /// quarter of the frame).
    pub fn follow(&mut self, frame: &Gray) -> Option<Rect> {
        let r = self.rect?;
        let (view, vw, vh, scale) = view_of(frame);
        let shift = if (vw, vh) == (self.vw, self.vh) {
            best_shift(&self.view, &view, vw, vh)
        } else {
            None
        };
        let Some((dx, dy, c)) = shift.filter(|s| s.2 >= MIN_VIEW_CORRELATION) else {
            self.end();
            return None;
        };
        let moved = Rect::new(r.x + dx * scale, r.y + dy * scale, r.w, r.h);
        let (fw, fh) = (frame.width as f32, frame.height as f32);
        let ix = (moved.x + moved.w).min(fw) - moved.x.max(0.0);
        let iy = (moved.y + moved.h).min(fh) - moved.y.max(0.0);
        if ix <= 0.0 || iy <= 0.0 || ix * iy < MIN_COVER * fw * fh {
            self.end();
            return None;
        }
        self.rect = Some(moved);
        (self.view, self.scale, self.correlation) = (view, scale, c);
        self.frames += 1;
        Some(moved.clamped(fw, fh))
    }
}

/// The whole-frame re-detection a tracker following the view for `followed` frames tries
/// every [`RECHECK_EVERY`] frames: on a copy of `tracker`, which replaces it when the box
/// found is at least as wide as `set_up` (backing off, the camera sees the whole target big
/// first; a small match now is something else).
pub(crate) fn recheck<T: Tracker + Clone>(
    tracker: &mut T,
    followed: u32,
    set_up: Rect,
    frame: &Gray,
) -> Option<Track> {
    if followed % RECHECK_EVERY != RECHECK_EVERY - 1 {
        return None;
    }
    let mut probe = tracker.clone();
    let t = probe.redetect(frame).filter(|t| t.rect.w >= set_up.w)?;
    *tracker = probe;
    Some(t)
}

/// A small copy of the whole frame, `VIEW_W` wide: (pixels, width, height, frame pixels per
/// view pixel).
fn view_of(frame: &Gray) -> (Vec<f32>, usize, usize, f32) {
    let (fw, fh) = (frame.width as f32, frame.height as f32);
    let vw = VIEW_W.min(frame.width.max(1) as usize);
    let scale = fw / vw as f32;
    let vh = ((fh / scale).round() as usize).max(1);
    let v = frame.resample(Rect::new(0.0, 0.0, fw, fh), vw, vh);
    (v, vw, vh, scale)
}

/// Correlation of `a` with `b` shifted by (dx, dy) (b's pixel (x + dx, y + dy) against a's
/// (x, y)), over the part where both are defined.
fn shifted_correlation(a: &[f32], b: &[f32], w: usize, h: usize, dx: i32, dy: i32) -> f32 {
    let (w, h) = (w as i32, h as i32);
    let (x0, x1) = (0.max(-dx), w.min(w - dx));
    let (y0, y1) = (0.max(-dy), h.min(h - dy));
    if x1 - x0 < 8 || y1 - y0 < 8 {
        return 0.0;
    }
    let (mut sa, mut sb, mut saa, mut sbb, mut sab) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for y in y0..y1 {
        let ra = &a[(y * w) as usize..((y + 1) * w) as usize];
        let rb = &b[((y + dy) * w) as usize..((y + dy + 1) * w) as usize];
        for x in x0..x1 {
            let (p, q) = (ra[x as usize] as f64, rb[(x + dx) as usize] as f64);
            sa += p;
            sb += q;
            saa += p * p;
            sbb += q * q;
            sab += p * q;
        }
    }
    let n = ((x1 - x0) * (y1 - y0)) as f64;
    let cov = sab - sa * sb / n;
    let va = saa - sa * sa / n;
    let vb = sbb - sb * sb / n;
    if va <= 1e-9 || vb <= 1e-9 {
        return 0.0;
    }
    (cov / (va * vb).sqrt()) as f32
}

/// The shift of the view from `a` to `b` (in view pixels, to a fraction of a pixel by a
/// parabola through the peak and its neighbours) and its correlation; `None` for a flat view.
fn best_shift(a: &[f32], b: &[f32], w: usize, h: usize) -> Option<(f32, f32, f32)> {
    let n = (2 * MAX_SHIFT + 1) as usize;
    let mut map = vec![f32::MIN; n * n];
    let mut best = (f32::MIN, 0usize, 0usize);
    for (j, dy) in (-MAX_SHIFT..=MAX_SHIFT).enumerate() {
        for (i, dx) in (-MAX_SHIFT..=MAX_SHIFT).enumerate() {
            let c = shifted_correlation(a, b, w, h, dx, dy);
            map[j * n + i] = c;
            if c > best.0 {
                best = (c, i, j);
            }
        }
    }
    let (c, i, j) = best;
    if c <= 0.0 {
        return None;
    }
    let sub = |l: f32, m: f32, r: f32| {
        let d = l - 2.0 * m + r;
        if d < 0.0 {
            (0.5 * (l - r) / d).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let fx = if i > 0 && i + 1 < n {
        sub(map[j * n + i - 1], c, map[j * n + i + 1])
    } else {
        0.0
    };
    let fy = if j > 0 && j + 1 < n {
        sub(map[(j - 1) * n + i], c, map[(j + 1) * n + i])
    } else {
        0.0
    };
    Some((
        i as f32 - MAX_SHIFT as f32 + fx,
        j as f32 - MAX_SHIFT as f32 + fy,
        c,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured scene of `w × h` seen with its origin at (ox, oy).
    fn scene(w: u32, h: u32, ox: f32, oy: f32) -> Gray {
        let mut data = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f32 + ox, y as f32 + oy);
                let t = (u * 0.05).sin() * (v * 0.07).cos() + 0.5 * (u * 0.013 + v * 0.021).sin();
                data.push(0.5 + 0.3 * t);
            }
        }
        Gray {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn a_target_grown_past_its_set_up_size_fills_the_view_and_one_at_its_size_does_not() {
        let set_up = Rect::new(400.0, 200.0, 150.0, 170.0);
        let (fw, fh) = (960.0, 540.0);
        // The camera came up to it: 3.5 times the size, over half the frame.
        assert!(fills_view(
            Rect::new(-60.0, 30.0, 600.0, 540.0),
            set_up,
            2.0,
            fw,
            fh
        ));
        // A tall machine set up at nearly the frame's height, leaving at that size.
        let tall = Rect::new(160.0, 0.0, 640.0, 540.0);
        assert!(!fills_view(
            Rect::new(500.0, 0.0, 600.0, 540.0),
            tall,
            2.0,
            fw,
            fh
        ));
        // Grown, but mostly out of the frame.
        assert!(!fills_view(
            Rect::new(800.0, 0.0, 600.0, 540.0),
            set_up,
            2.0,
            fw,
            fh
        ));
    }

    #[test]
    fn follows_the_view_as_it_pans_and_ends_when_the_target_is_behind_the_camera() {
        let (w, h) = (480u32, 270u32);
        let mut c = CloseUp::default();
        let start = scene(w, h, 0.0, 0.0);
        c.begin(&start, Rect::new(40.0, 10.0, 300.0, 260.0));
        assert!(c.active());
        // Covers the frame at first.
        let mut ox = 0.0;
        let mut last = None;
        for _ in 0..6 {
            // The camera pans right 12 px a frame: the scene, and the target, move left.
            ox += 12.0;
            last = c.follow(&scene(w, h, ox, 0.0));
            let r = last.expect("the view is still followed");
            assert!(r.x.abs() < 1.0, "{r:?}");
        }
        let r = last.expect("followed");
        // The box's right edge moved left with the view by about 72 px from the frame's edge.
        let right = r.x + r.w;
        assert!((right - (w as f32 - 72.0)).abs() < 12.0, "{r:?}");
        assert!(c.score() > 0.4 && c.score() <= 0.5, "{}", c.score());
        // Panning on, the box leaves the frame and the close-up ends.
        let mut ended = false;
        for _ in 0..80 {
            ox += 12.0;
            if c.follow(&scene(w, h, ox, 0.0)).is_none() {
                ended = true;
                break;
            }
        }
        assert!(ended && !c.active());
        // Another scene altogether ends it at once.
        c.begin(&start, Rect::new(40.0, 10.0, 300.0, 260.0));
        let other = Gray {
            width: w,
            height: h,
            data: (0..w * h)
                .map(|i| ((i * 7919) % 251) as f32 / 250.0)
                .collect(),
        };
        assert_eq!(c.follow(&other), None);
        assert!(!c.active());
    }
}
