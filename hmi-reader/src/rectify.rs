//! Finding the screen in a camera photo and warping it to a top-down view (seed 001 §4.3):
//! contrast correction with 2 % clipping, edges, the largest four-corner contour, a perspective
//! warp that keeps the screen's aspect ratio. Screenshots skip this step.

use crate::error::ReaderError;
use crate::gray::{stretch_contrast, to_gray};
use image::{Rgb, RgbImage, imageops};
use imageproc::contours::{BorderType, find_contours};
use imageproc::geometric_transformations::{Border, Interpolation, Projection, warp_into};
use imageproc::geometry::{approximate_polygon_dp, arc_length, contour_area};

/// Four corners in image pixels, in order top-left, top-right, bottom-right, bottom-left.
pub type Quad = [(f32, f32); 4];

/// The axis-aligned box around a quad's corners.
pub fn quad_bounds(q: &Quad) -> crate::BBox {
    let (x0, x1) = q
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = q
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    crate::BBox::new(x0, y0, (x1 - x0).max(0.0), (y1 - y0).max(0.0))
}

/// The area a quad's corners enclose (shoelace formula).
pub fn quad_area(q: &Quad) -> f32 {
    let twice: f32 = (0..4)
        .map(|i| {
            let (a, b) = (q[i], q[(i + 1) % 4]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum();
    twice.abs() * 0.5
}

/// A rectified screen and the mapping back to the input image.
#[derive(Debug, Clone)]
pub struct Rectified {
    /// The top-down view of the screen.
    pub image: RgbImage,
    /// The screen's corners in the input image.
    pub quad: Quad,
    /// Maps screen-view pixels to input-image pixels.
    pub frame_from_screen: Projection,
}

/// Whether an image looks like a screenshot rather than a camera photo: screenshots are made of
/// flat runs of identical pixels, photos have sensor noise and blur. Measured on the LinuxCNC
/// screenshots (≥ 0.80 of horizontal neighbours identical) and on rendered camera views
/// (≤ 0.35); the threshold sits between.
pub fn looks_like_screenshot(img: &RgbImage) -> bool {
    identical_neighbour_share(img) >= 0.6
}

/// Share of horizontally adjacent pixel pairs that are exactly equal.
pub fn identical_neighbour_share(img: &RgbImage) -> f32 {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w < 2 || h == 0 {
        return 1.0;
    }
    let raw = img.as_raw();
    let step = (h / 200).max(1);
    let (mut same, mut total) = (0u64, 0u64);
    for y in (0..h).step_by(step) {
        let row = &raw[y * w * 3..(y + 1) * w * 3];
        for x in 0..w - 1 {
            same += u64::from(row[x * 3..x * 3 + 3] == row[x * 3 + 3..x * 3 + 6]);
            total += 1;
        }
    }
    same as f32 / total.max(1) as f32
}

/// Finds the screen: the largest convex four-corner contour of the edge map covering at least
/// `min_area` of the image (share, e.g. 0.1). `None` when there is none.
pub fn find_screen(img: &RgbImage, min_area: f32) -> Option<Quad> {
    // Work at a bounded size: edges of a screen's frame survive down-scaling.
    let scale = (640.0 / img.width().max(img.height()) as f32).min(1.0);
    // Gray first: a third of the pixels to resample.
    let gray = to_gray(img);
    let small = if scale < 1.0 {
        imageops::resize(
            &gray,
            ((img.width() as f32 * scale) as u32).max(1),
            ((img.height() as f32 * scale) as u32).max(1),
            imageops::FilterType::Triangle,
        )
    } else {
        gray
    };
    let gray = stretch_contrast(&small, 0.02);
    let gray = imageproc::filter::gaussian_blur_f32(&gray, 1.2);
    let edges = imageproc::edges::canny(&gray, 30.0, 80.0);
    let edges = imageproc::morphology::dilate(&edges, imageproc::distance_transform::Norm::LInf, 1);
    let total = (gray.width() * gray.height()) as f64;
    let mut best: Option<(f64, Quad)> = None;
    for c in find_contours::<i32>(&edges) {
        if c.border_type != BorderType::Outer || c.points.len() < 8 {
            continue;
        }
        let area = contour_area(&c.points).abs();
        if area < total * f64::from(min_area) || best.as_ref().is_some_and(|b| b.0 >= area) {
            continue;
        }
        let eps = 0.02 * arc_length(&c.points, true);
        let poly = approximate_polygon_dp(&c.points, eps, true);
        if poly.len() != 4 {
            continue;
        }
        // The polygon only validates the shape; the corners are the contour's extreme points
        // along the diagonals, which Douglas-Peucker may miss by a few pixels.
        let ext = |f: &dyn Fn(i32, i32) -> i32, max: bool| {
            let it = c.points.iter();
            let p = if max {
                it.max_by_key(|p| f(p.x, p.y))
            } else {
                it.min_by_key(|p| f(p.x, p.y))
            };
            p.map(|p| (p.x as f32 / scale, p.y as f32 / scale))
        };
        let corners = [
            ext(&|x, y| x + y, false),
            ext(&|x, y| x - y, true),
            ext(&|x, y| x + y, true),
            ext(&|x, y| x - y, false),
        ];
        let pts: Vec<(f32, f32)> = corners.iter().flatten().copied().collect();
        if let Some(q) = order_quad(&pts)
            && is_convex(&q)
        {
            best = Some((area, q));
        }
    }
    best.map(|b| b.1)
}

/// Orders four points as TL, TR, BR, BL (by sums and differences of coordinates).
pub fn order_quad(pts: &[(f32, f32)]) -> Option<Quad> {
    if pts.len() != 4 {
        return None;
    }
    let by = |f: &dyn Fn(&(f32, f32)) -> f32, max: bool| {
        let it = pts.iter().copied();
        if max {
            it.max_by(|a, b| f(a).total_cmp(&f(b)))
        } else {
            it.min_by(|a, b| f(a).total_cmp(&f(b)))
        }
    };
    let tl = by(&|p| p.0 + p.1, false)?;
    let br = by(&|p| p.0 + p.1, true)?;
    let tr = by(&|p| p.0 - p.1, true)?;
    let bl = by(&|p| p.0 - p.1, false)?;
    let q = [tl, tr, br, bl];
    for i in 0..4 {
        for j in i + 1..4 {
            if (q[i].0 - q[j].0).abs() < 1.0 && (q[i].1 - q[j].1).abs() < 1.0 {
                return None;
            }
        }
    }
    Some(q)
}

fn is_convex(q: &Quad) -> bool {
    let mut sign = 0.0f32;
    for i in 0..4 {
        let (a, b, c) = (q[i], q[(i + 1) % 4], q[(i + 2) % 4]);
        let cross = (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0);
        if cross.abs() < 1e-3 || (sign != 0.0 && cross.signum() != sign) {
            return false;
        }
        sign = cross.signum();
    }
    true
}

fn dist(a: (f32, f32), b: (f32, f32)) -> f32 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// Warps the quad to a top-down view whose sides are the quad's longer opposite sides (keeping
/// the screen's aspect ratio as seen).
pub fn warp_screen(img: &RgbImage, quad: Quad) -> Result<Rectified, ReaderError> {
    if !is_convex(&quad) {
        return Err(ReaderError::BadQuad(quad));
    }
    let w = dist(quad[0], quad[1])
        .max(dist(quad[3], quad[2]))
        .round()
        .max(1.0);
    let h = dist(quad[0], quad[3])
        .max(dist(quad[1], quad[2]))
        .round()
        .max(1.0);
    let dst = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)];
    let screen_from_frame =
        Projection::from_control_points(quad, dst).ok_or(ReaderError::BadQuad(quad))?;
    let mut out = RgbImage::new(w as u32, h as u32);
    warp_into(
        img,
        screen_from_frame,
        Interpolation::Bilinear,
        Border::Constant(Rgb([0, 0, 0])),
        &mut out,
    );
    Ok(Rectified {
        image: out,
        quad,
        frame_from_screen: screen_from_frame.invert(),
    })
}

/// Maps a box in the screen view to the axis-aligned box of its corners in the input image.
pub fn box_to_frame(p: &Projection, b: crate::BBox) -> crate::BBox {
    let corners = [
        (b.x, b.y),
        (b.x + b.w, b.y),
        (b.x + b.w, b.y + b.h),
        (b.x, b.y + b.h),
    ];
    let mapped: Vec<(f32, f32)> = corners.iter().map(|c| p * c).collect();
    let x0 = mapped.iter().map(|m| m.0).fold(f32::INFINITY, f32::min);
    let y0 = mapped.iter().map(|m| m.1).fold(f32::INFINITY, f32::min);
    let x1 = mapped.iter().map(|m| m.0).fold(f32::NEG_INFINITY, f32::max);
    let y1 = mapped.iter().map(|m| m.1).fold(f32::NEG_INFINITY, f32::max);
    crate::BBox::new(x0, y0, x1 - x0, y1 - y0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright screen quad on a dark textured background.
    fn photo() -> (RgbImage, Quad) {
        let quad: Quad = [(90.0, 60.0), (520.0, 80.0), (500.0, 380.0), (110.0, 350.0)];
        let p =
            Projection::from_control_points([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)], quad)
                .unwrap();
        let inv = p.invert();
        let img = RgbImage::from_fn(640, 440, |x, y| {
            let (u, v) = inv * (x as f32, y as f32);
            if (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v) {
                // Screen content: light background with dark "text" stripes.
                if (0.05..0.95).contains(&u)
                    && (0.05..0.95).contains(&v)
                    && (v * 20.0) as i32 % 3 == 0
                    && (u * 40.0) as i32 % 2 == 0
                {
                    Rgb([30, 30, 30])
                } else {
                    Rgb([210, 215, 220])
                }
            } else {
                let n = ((x * 7 + y * 13) % 17) as u8;
                Rgb([40 + n, 35 + n, 30 + n])
            }
        });
        (img, quad)
    }

    #[test]
    fn finds_the_screen_corners() {
        let (img, truth) = photo();
        let q = find_screen(&img, 0.1).expect("a screen");
        for (a, b) in q.iter().zip(truth.iter()) {
            assert!(dist(*a, *b) < 8.0, "{q:?} vs {truth:?}");
        }
    }

    #[test]
    fn warp_keeps_aspect_and_maps_back() {
        let (img, quad) = photo();
        let r = warp_screen(&img, quad).unwrap();
        let (w, h) = (r.image.width() as f32, r.image.height() as f32);
        assert!((w / h - 430.0 / 300.0).abs() < 0.1, "{w}x{h}");
        let b = box_to_frame(&r.frame_from_screen, crate::BBox::new(0.0, 0.0, w, h));
        assert!(
            (b.x - 90.0).abs() < 2.0 && (b.y - 60.0).abs() < 2.0,
            "{b:?}"
        );
    }

    #[test]
    fn degenerate_quads_are_refused() {
        let (img, _) = photo();
        let bad: Quad = [(0.0, 0.0), (10.0, 0.0), (20.0, 0.0), (30.0, 0.0)];
        assert!(matches!(
            warp_screen(&img, bad),
            Err(ReaderError::BadQuad(_))
        ));
        assert!(order_quad(&[(1.0, 1.0); 4]).is_none());
    }

    #[test]
    fn screenshots_and_photos_are_told_apart() {
        let flat = RgbImage::from_fn(200, 100, |x, _| {
            if x < 100 {
                Rgb([10, 10, 10])
            } else {
                Rgb([200, 200, 200])
            }
        });
        assert!(looks_like_screenshot(&flat));
        let (img, _) = photo();
        assert!(!looks_like_screenshot(&img));
    }
}
