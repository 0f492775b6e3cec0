//! Boxes in pixels of the input image.

use serde::{Deserialize, Serialize};

/// An axis-aligned box `{x, y, w, h}` in pixels, top-left origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct BBox {
    /// Left edge.
    pub x: f32,
    /// Top edge.
    pub y: f32,
    /// Width.
    pub w: f32,
    /// Height.
    pub h: f32,
}

impl BBox {
    /// A box from its left, top, width and height.
    pub const fn new(x: f32, y: f32, w: f32, h: f32) -> Self {
        Self { x, y, w, h }
    }

    /// The centre as fractions of `screen`'s width and height, from its top-left corner (where
    /// a vocabulary's regions are given).
    pub fn centre_in(&self, screen: BBox) -> (f32, f32) {
        (
            (self.x + self.w * 0.5 - screen.x) / screen.w.max(1e-6),
            (self.y + self.h * 0.5 - screen.y) / screen.h.max(1e-6),
        )
    }

    /// Area (zero for degenerate boxes).
    pub fn area(&self) -> f32 {
        self.w.max(0.0) * self.h.max(0.0)
    }

    /// Intersection over union with another box.
    pub fn iou(&self, o: &BBox) -> f32 {
        let x0 = self.x.max(o.x);
        let y0 = self.y.max(o.y);
        let x1 = (self.x + self.w).min(o.x + o.w);
        let y1 = (self.y + self.h).min(o.y + o.h);
        let inter = (x1 - x0).max(0.0) * (y1 - y0).max(0.0);
        let union = self.area() + o.area() - inter;
        if union <= 0.0 { 0.0 } else { inter / union }
    }

    /// The part of `self` covered by `o`, as a fraction of `self`'s area.
    pub fn covered_by(&self, o: &BBox) -> f32 {
        let x0 = self.x.max(o.x);
        let y0 = self.y.max(o.y);
        let x1 = (self.x + self.w).min(o.x + o.w);
        let y1 = (self.y + self.h).min(o.y + o.h);
        let inter = (x1 - x0).max(0.0) * (y1 - y0).max(0.0);
        if self.area() <= 0.0 {
            0.0
        } else {
            inter / self.area()
        }
    }

    /// `[x, y, w, h]` rounded to whole pixels.
    pub fn rounded(&self) -> [i64; 4] {
        [
            self.x.round() as i64,
            self.y.round() as i64,
            self.w.round() as i64,
            self.h.round() as i64,
        ]
    }
}

/// A box in integer pixels used inside the segmenter (half-open ranges).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PixRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl PixRect {
    pub fn w(&self) -> u32 {
        self.x1 - self.x0
    }
    pub fn h(&self) -> u32 {
        self.y1 - self.y0
    }
    pub fn to_bbox(self) -> BBox {
        BBox::new(
            self.x0 as f32,
            self.y0 as f32,
            self.w() as f32,
            self.h() as f32,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn iou_is_symmetric_and_bounded(a in 0f32..100., b in 0f32..100., w in 1f32..50., h in 1f32..50.,
                                        c in 0f32..100., d in 0f32..100., w2 in 1f32..50., h2 in 1f32..50.) {
            let p = BBox::new(a, b, w, h);
            let q = BBox::new(c, d, w2, h2);
            let i = p.iou(&q);
            prop_assert!((0.0..=1.0 + 1e-6).contains(&i));
            prop_assert!((i - q.iou(&p)).abs() < 1e-5);
            prop_assert!((p.iou(&p) - 1.0).abs() < 1e-5);
        }
    }
}
