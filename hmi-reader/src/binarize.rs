//! Binarization: Otsu's global threshold, an adaptive (local mean) threshold for uneven light
//! and glare, and the polarity test (light text on dark, or dark on light).

use image::GrayImage;

/// Otsu's threshold of a histogram: pixels `<= t` form one class.
pub fn otsu_level(hist: &[u64; 256]) -> u8 {
    let total: u64 = hist.iter().sum();
    if total == 0 {
        return 127;
    }
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(v, &c)| v as f64 * c as f64)
        .sum();
    let (mut w0, mut sum0, mut best, mut best_t) = (0f64, 0f64, -1f64, 0u8);
    for (t, &c) in hist.iter().enumerate() {
        w0 += c as f64;
        if w0 == 0.0 {
            continue;
        }
        let w1 = total as f64 - w0;
        if w1 == 0.0 {
            break;
        }
        sum0 += t as f64 * c as f64;
        let m0 = sum0 / w0;
        let m1 = (sum_all - sum0) / w1;
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            best_t = t as u8;
        }
    }
    best_t
}

/// The histogram of an image.
pub fn histogram(img: &GrayImage) -> [u64; 256] {
    let mut h = [0u64; 256];
    for p in img.pixels() {
        h[usize::from(p.0[0])] += 1;
    }
    h
}

/// The gray level behind the text of a line's box `(x, y, w, h)` in `img` (clipped to the
/// image): the median of the larger of the box's two Otsu classes, since a line's text covers
/// less of its box than the background does. A box with no pixels in the image gives 0.
pub fn background_level(img: &GrayImage, x: u32, y: u32, w: u32, h: u32) -> u8 {
    let (x1, y1) = (
        x.saturating_add(w).min(img.width()),
        y.saturating_add(h).min(img.height()),
    );
    let mut hist = [0u64; 256];
    for yy in y.min(y1)..y1 {
        for xx in x.min(x1)..x1 {
            hist[usize::from(img.get_pixel(xx, yy).0[0])] += 1;
        }
    }
    let t = usize::from(otsu_level(&hist));
    let (dark, light) = hist.split_at(t + 1);
    let (n_dark, n_light) = (dark.iter().sum::<u64>(), light.iter().sum::<u64>());
    let (class, offset, n) = if n_light >= n_dark {
        (light, t + 1, n_light)
    } else {
        (dark, 0, n_dark)
    };
    let mut seen = 0;
    for (v, &c) in class.iter().enumerate() {
        seen += c;
        if seen * 2 > n {
            return (v + offset) as u8;
        }
    }
    0
}

/// Otsu's threshold of an image.
pub fn otsu(img: &GrayImage) -> u8 {
    otsu_level(&histogram(img))
}

/// Whether a region shows light text on a dark background. The background is what dominates
/// the region's border ring; text is the other Otsu class.
pub fn is_light_on_dark(img: &GrayImage) -> bool {
    let (w, h) = (img.width(), img.height());
    if w == 0 || h == 0 {
        return false;
    }
    let t = otsu(img);
    let (mut dark, mut light) = (0u64, 0u64);
    let mut count = |x: u32, y: u32| {
        if img.get_pixel(x, y).0[0] <= t {
            dark += 1;
        } else {
            light += 1;
        }
    };
    for x in 0..w {
        count(x, 0);
        count(x, h - 1);
    }
    for y in 1..h.saturating_sub(1) {
        count(0, y);
        count(w - 1, y);
    }
    if dark != light {
        return dark > light;
    }
    // A tie on the ring: the minority class over the whole region is the text.
    let hist = histogram(img);
    let below: u64 = hist[..=usize::from(t)].iter().sum();
    let total = u64::from(w) * u64::from(h);
    below * 2 > total
}

/// Inverts a gray image.
pub fn invert(img: &GrayImage) -> GrayImage {
    let mut out = img.clone();
    for p in out.pixels_mut() {
        p.0[0] = 255 - p.0[0];
    }
    out
}

/// Summed-area table with one row and column of zeros in front.
pub(crate) struct Integral {
    w: usize,
    /// Prefix sums modulo 2³²: a rectangle's sum comes out exact while it is below 2³² (any
    /// rectangle of fewer than 16 million pixels), at half the memory traffic of `u64`.
    sum: Vec<u32>,
}

impl Integral {
    pub fn new(img: &GrayImage) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let mut sum = vec![0u32; (w + 1) * (h + 1)];
        let raw = img.as_raw();
        for y in 0..h {
            let mut row = 0u32;
            let (above, below) = sum.split_at_mut((y + 1) * (w + 1));
            let above = &above[y * (w + 1)..];
            let below = &mut below[..w + 1];
            for x in 0..w {
                row = row.wrapping_add(u32::from(raw[y * w + x]));
                below[x + 1] = above[x + 1].wrapping_add(row);
            }
        }
        Self { w: w + 1, sum }
    }

    /// Sum over the half-open rectangle.
    pub fn rect(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> u64 {
        let s = &self.sum;
        let v = s[y1 * self.w + x1]
            .wrapping_add(s[y0 * self.w + x0])
            .wrapping_sub(s[y0 * self.w + x1])
            .wrapping_sub(s[y1 * self.w + x0]);
        u64::from(v)
    }

    /// Row `y` of the prefix sums (`w + 1` values).
    fn row(&self, y: usize) -> &[u32] {
        &self.sum[y * self.w..(y + 1) * self.w]
    }
}

/// Ink map by local contrast with the polarity chosen per region. The image is divided into
/// tiles of `window` pixels; in each tile the text is the minority side of the histogram (mean
/// above median: light text on dark; below: dark text on light). A pixel is ink when it lies on
/// its tile's text side of its `window × window` neighbourhood mean by more than `delta`.
/// Both polarities on one screen are found, the background around text is not (it lies on the
/// other side), and slow changes of light (glare, vignetting) are ignored.
///
/// In a camera image (not a screenshot, [`is_flat`]) the tiles whose neighbourhood is two flat
/// backgrounds side by side are marked pixel by pixel (see `by_background_around`).
pub fn local_contrast_mask(img: &GrayImage, window: u32, delta: u8) -> GrayImage {
    local_contrast_mask_on(img, window, delta, !is_flat(img))
}

/// [`local_contrast_mask`] of `img`, a part of a camera image when `camera` (its flatness is
/// that of the whole image, not of the part: a crop of a camera frame's flat screen may be
/// flat).
pub fn local_contrast_mask_on(img: &GrayImage, window: u32, delta: u8, camera: bool) -> GrayImage {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let ii = Integral::new(img);
    // A wider window would overflow the i32 sums below; no screen needs one.
    let window = window.min(2047);
    let r = (window / 2).max(1) as usize;
    let raw = img.as_raw();
    let d = i64::from(delta);
    let tile = (window as usize).max(8);
    let (tw, th) = (w.div_ceil(tile), h.div_ceil(tile));
    // Per-tile histograms; a tile's polarity is decided on it and its eight neighbours, so a
    // flat tile beside text takes the text's polarity.
    // Two banks per tile, for even and odd pixels: on a flat screen every pixel hits the same
    // bin, and one bank would make each count wait for the one before.
    let mut hists = vec![[[0u32; 256]; 2]; tw * th];
    for y in 0..h {
        let trow = (y / tile) * tw;
        for (banks, run) in hists[trow..trow + tw]
            .iter_mut()
            .zip(raw[y * w..(y + 1) * w].chunks(tile))
        {
            let [even, odd] = banks;
            let mut pairs = run.chunks_exact(2);
            for p in &mut pairs {
                even[usize::from(p[0])] += 1;
                odd[usize::from(p[1])] += 1;
            }
            for &v in pairs.remainder() {
                even[usize::from(v)] += 1;
            }
        }
    }
    let tile_hists: Vec<[u32; 256]> = hists
        .iter()
        .map(|[even, odd]| std::array::from_fn(|i| even[i] + odd[i]))
        .collect();
    let mut light = vec![false; tw * th];
    let mut split = vec![Split::default(); tw * th];
    for ty in 0..th {
        for tx in 0..tw {
            let mut hist = [0u64; 256];
            let around = || {
                (ty.saturating_sub(1)..(ty + 2).min(th)).flat_map(move |ny| {
                    (tx.saturating_sub(1)..(tx + 2).min(tw)).map(move |nx| ny * tw + nx)
                })
            };
            for t in around() {
                for (a, &b) in hist.iter_mut().zip(&tile_hists[t]) {
                    *a += u64::from(b);
                }
            }
            // Text is the rare extreme: light text when the brightest pixels lie farther above
            // the median than the darkest lie below it. (The mean against the median, which
            // this replaced, was pulled down by a dark bezel or panel edge beside light text.)
            let n: u64 = hist.iter().sum();
            let at = |share: f64| {
                let want = (share * n as f64).ceil().max(1.0) as u64;
                let mut acc = 0u64;
                hist.iter()
                    .position(|&c| {
                        acc += c;
                        acc >= want
                    })
                    .unwrap_or(255) as i64
            };
            let (lo, median, hi) = (at(0.005), at(0.5), at(0.995));
            light[ty * tw + tx] = hi - median > median - lo;
            if camera {
                split[ty * tw + tx] = two_backgrounds(&hist, around().map(|t| &tile_hists[t]));
            }
        }
    }
    let mut out = GrayImage::new(w as u32, h as u32);
    let o = out.as_mut();
    // With the window at most 2047 px, a pixel times its window's pixel count and a window sum
    // plus delta times that count both stay below 2047² × 255 × 2 < 2³¹.
    let d = d as i32;
    // Each column's span of the window, clamped at the edges.
    let spans: Vec<(usize, usize)> = (0..w)
        .map(|x| (x.saturating_sub(r), (x + r + 1).min(w)))
        .collect();
    let widths: Vec<i32> = spans.iter().map(|&(a, b)| (b - a) as i32).collect();
    // Columns whose window does not touch an edge: there the sums are shifted differences.
    let (lo, hi) = (r.min(w), w.saturating_sub(r + 1).max(r.min(w)));
    let mut strip = vec![0u32; w + 1];
    let mut sums = vec![0i32; w];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        let (top, bot) = (ii.row(y0), ii.row(y1));
        let rows = (y1 - y0) as i32;
        // strip[x]: the sum of columns 0..x over the window's rows.
        for ((s, &b), &t) in strip.iter_mut().zip(bot).zip(top) {
            *s = b.wrapping_sub(t);
        }
        for x in (0..lo).chain(hi..w) {
            let (x0, x1) = spans[x];
            sums[x] = strip[x1].wrapping_sub(strip[x0]) as i32;
        }
        if hi > lo {
            let (left, right) = (&strip[lo - r..hi - r], &strip[lo + r + 1..hi + r + 1]);
            for ((s, &a), &b) in sums[lo..hi].iter_mut().zip(left).zip(right) {
                *s = b.wrapping_sub(a) as i32;
            }
        }
        let light_row = &light[(y / tile) * tw..(y / tile + 1) * tw];
        let src = &raw[y * w..(y + 1) * w];
        let dst = &mut o[y * w..(y + 1) * w];
        for (tx, &is_light) in light_row.iter().enumerate() {
            let span = tx * tile..((tx + 1) * tile).min(w);
            let px = dst[span.clone()]
                .iter_mut()
                .zip(&src[span.clone()])
                .zip(sums[span.clone()].iter().zip(&widths[span]));
            if is_light {
                for ((o, &v), (&s, &nw)) in px {
                    let n = nw * rows;
                    *o = if i32::from(v) * n > s + d * n { 255 } else { 0 };
                }
            } else {
                for ((o, &v), (&s, &nw)) in px {
                    let n = nw * rows;
                    *o = if i32::from(v) * n < s - d * n { 255 } else { 0 };
                }
            }
        }
    }
    if camera {
        by_background_around(img, &ii, r, d, tile, &split, &mut out);
    }
    out
}

/// Whether `img` is a screenshot rather than a camera image: at least 60 % of its horizontally
/// adjacent pixels are equal (as `rectify::looks_like_screenshot` tells them apart). A screenshot
/// shows no bezel, and between its panels (a dark plot under a strip of light panel under
/// buttons) the larger class of a window is no guide to the background around a pixel.
pub fn is_flat(img: &GrayImage) -> bool {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w < 2 {
        return true;
    }
    let raw = img.as_raw();
    let same: usize = raw
        .chunks_exact(w)
        .map(|row| row.windows(2).filter(|p| p[0] == p[1]).count())
        .sum();
    same * 10 >= (w - 1) * h * 6
}

/// A tile's split into two backgrounds, when its neighbourhood holds two.
#[derive(Clone, Copy, Default)]
struct Split {
    /// Its Otsu level: pixels above it are of the light class.
    level: u8,
    /// Whether the neighbourhood is two backgrounds side by side rather than text on one.
    two: bool,
}

/// A tile's neighbourhood is two backgrounds (a bezel beside a screen's corner, a dark plot beside
/// a light panel) when each Otsu class covers at least this share of it: text covers less of
/// its surroundings than this.
const TWO_BACKGROUNDS_SHARE: f64 = 0.3;
/// ...and the two classes' means lie at least this far apart (gray levels): glare and shading
/// split a plain background into two classes closer than this.
const TWO_BACKGROUNDS_CONTRAST: f64 = 60.0;
/// ...and at most this share of it lies between them (within a quarter of their contrast of the
/// Otsu level): two flat backgrounds leave only their edge and the text there, while a third
/// shade between them (a gray title bar between a light housing and a dark screen) would be
/// split into both classes by noise.
const MID_TONES: f64 = 0.1;
/// ...and each class fills at least one of its tiles almost alone (this share of the tile):
/// a bar (a title bar, a listing's current-line bar) is thinner than a tile and is the
/// background of the text on it, which one polarity for the neighbourhood reads.
const PURE_TILE: u64 = 90;
/// The width (pixels) of the blurred edge between two backgrounds that is not ink.
const EDGE_DEPTH: u8 = 4;

/// The Otsu split of a tile's neighbourhood histogram (`hist`, the sum of `tiles`, the
/// histograms of the tile and its neighbours) and whether it is two backgrounds.
fn two_backgrounds<'a>(hist: &[u64; 256], tiles: impl Iterator<Item = &'a [u32; 256]>) -> Split {
    let level = otsu_level(hist);
    let (mut n, mut s) = ([0f64; 2], [0f64; 2]);
    for (v, &c) in hist.iter().enumerate() {
        let k = usize::from(v > usize::from(level));
        n[k] += c as f64;
        s[k] += c as f64 * v as f64;
    }
    let total = n[0] + n[1];
    let two = total > 0.0
        && n[0].min(n[1]) >= TWO_BACKGROUNDS_SHARE * total
        && s[1] / n[1] - s[0] / n[0] >= TWO_BACKGROUNDS_CONTRAST
        && {
            let band = (s[1] / n[1] - s[0] / n[0]) / 4.0;
            let mid: u64 = hist
                .iter()
                .enumerate()
                .filter(|&(v, _)| (v as f64 - f64::from(level)).abs() < band)
                .map(|(_, &c)| c)
                .sum();
            (mid as f64) <= MID_TONES * total
        }
        && {
            let (mut pure_dark, mut pure_light) = (false, false);
            for t in tiles {
                let all: u64 = t.iter().map(|&c| u64::from(c)).sum();
                let lit: u64 = t[usize::from(level) + 1..]
                    .iter()
                    .map(|&c| u64::from(c))
                    .sum();
                pure_light |= all > 0 && lit * 100 >= PURE_TILE * all;
                pure_dark |= all > 0 && (all - lit) * 100 >= PURE_TILE * all;
            }
            pure_dark && pure_light
        };
    Split { level, two }
}

/// Marks the ink of the tiles that hold two backgrounds again, each pixel by the background
/// around it. There the tile's one polarity is wrong for one of them: the side of the light
/// screen's corner beside a dark bezel would be all light "ink" and the dark words on it lost.
/// Each pixel takes the polarity of the larger class of its window (the tile's Otsu classes):
/// dark ink on the light class, light ink on the dark one, measured against that class's own
/// mean, so that the other background does not pull the mean towards the pixel. The blurred
/// edge between the two backgrounds would still be a thin line of ink, and it would glue the
/// words beside it to the edge: ink touching a pixel of the other background (of its class
/// and of its window's larger class) or ink of the other kind (where the larger class changes
/// halfway up the edge's ramp) is not ink, nor is ink of its kind joined to it within
/// [`EDGE_DEPTH`] pixels.
fn by_background_around(
    img: &GrayImage,
    ii: &Integral,
    r: usize,
    d: i32,
    tile: usize,
    split: &[Split],
    out: &mut GrayImage,
) {
    if !split.iter().any(|s| s.two) {
        return;
    }
    let (w, h) = (img.width() as usize, img.height() as usize);
    let tw = w.div_ceil(tile);
    let raw = img.as_raw();
    let tile_of = |x: usize, y: usize| split[(y / tile) * tw + x / tile];
    // The light class's pixels (1) and their values, for their counts and sums in each window.
    let (mut light, mut light_sum) = (
        GrayImage::new(w as u32, h as u32),
        GrayImage::new(w as u32, h as u32),
    );
    for (i, ((l, s), &v)) in light
        .iter_mut()
        .zip(light_sum.iter_mut())
        .zip(raw)
        .enumerate()
    {
        if v > tile_of(i % w, i / w).level {
            (*l, *s) = (1, v);
        }
    }
    let (count, sum) = (Integral::new(&light), Integral::new(&light_sum));
    let d = i64::from(d);
    // Per pixel of a split tile: its ink (dark ink on a light background, or light on dark) and
    // whether it is itself the light or the dark background.
    #[derive(Clone, Copy, PartialEq)]
    enum Px {
        Other,
        DarkInk,
        LightInk,
        LightBackground,
        DarkBackground,
    }
    let mut px = vec![Px::Other; w * h];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        for x in 0..w {
            let t = tile_of(x, y);
            if !t.two {
                continue;
            }
            let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
            let n = ((x1 - x0) * (y1 - y0)) as i64;
            let all = ii.rect(x0, y0, x1, y1) as i64;
            let (nl, sl) = (
                count.rect(x0, y0, x1, y1) as i64,
                sum.rect(x0, y0, x1, y1) as i64,
            );
            let v = raw[y * w + x];
            let is_light = v > t.level;
            let v = i64::from(v);
            px[y * w + x] = if 2 * nl >= n {
                if v * nl < sl - d * nl {
                    Px::DarkInk
                } else if is_light {
                    Px::LightBackground
                } else {
                    Px::Other
                }
            } else {
                let (nd, sd) = (n - nl, all - sl);
                if v * nd > sd + d * nd {
                    Px::LightInk
                } else if !is_light {
                    Px::DarkBackground
                } else {
                    Px::Other
                }
            };
        }
    }
    // The edge's line: ink touching the other background or the other kind of ink, and ink of
    // its kind joined to that within EDGE_DEPTH steps (a blurred edge is a ramp a few pixels
    // wide).
    // Per kind of ink: the other background, and the ink of the other kind (where the window's
    // larger class changes halfway up the ramp, its two sides are ink of both kinds).
    let other = |p: Px| match p {
        Px::DarkInk => Some((Px::DarkBackground, Px::LightInk)),
        Px::LightInk => Some((Px::LightBackground, Px::DarkInk)),
        _ => None,
    };
    let mut depth = vec![0u8; w * h];
    let mut queue = std::collections::VecDeque::new();
    let around = |x: usize, y: usize| {
        (y.saturating_sub(1)..(y + 2).min(h))
            .flat_map(move |yy| (x.saturating_sub(1)..(x + 2).min(w)).map(move |xx| (xx, yy)))
    };
    for y in 0..h {
        for x in 0..w {
            if let Some((b, i)) = other(px[y * w + x])
                && around(x, y).any(|(xx, yy)| px[yy * w + xx] == b || px[yy * w + xx] == i)
            {
                depth[y * w + x] = 1;
                queue.push_back((x, y));
            }
        }
    }
    while let Some((x, y)) = queue.pop_front() {
        let (p, k) = (px[y * w + x], depth[y * w + x]);
        if k >= EDGE_DEPTH {
            continue;
        }
        for (xx, yy) in around(x, y) {
            if px[yy * w + xx] == p && depth[yy * w + xx] == 0 {
                depth[yy * w + xx] = k + 1;
                queue.push_back((xx, yy));
            }
        }
    }
    let o = out.as_mut();
    for y in 0..h {
        for x in 0..w {
            if tile_of(x, y).two {
                let ink = other(px[y * w + x]).is_some() && depth[y * w + x] == 0;
                o[y * w + x] = if ink { 255 } else { 0 };
            }
        }
    }
}

/// Adaptive binarization (dark text → 255 in the output): a pixel is text when it is darker
/// than its local mean by more than `delta`. Use on a region after [`is_light_on_dark`] has
/// set the polarity.
pub fn adaptive_dark(img: &GrayImage, window: u32, delta: u8) -> GrayImage {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let ii = Integral::new(img);
    let r = (window / 2).max(1) as usize;
    let mut out = GrayImage::new(w as u32, h as u32);
    let raw = img.as_raw();
    let o = out.as_mut();
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
            let n = ((x1 - x0) * (y1 - y0)) as i64;
            let mean = ii.rect(x0, y0, x1, y1) as i64;
            if (i64::from(raw[y * w + x]) + i64::from(delta)) * n < mean {
                o[y * w + x] = 255;
            }
        }
    }
    out
}

/// Global binarization with Otsu (dark text → 255).
pub fn otsu_dark(img: &GrayImage) -> GrayImage {
    let t = otsu(img);
    let mut out = GrayImage::new(img.width(), img.height());
    for (o, p) in out.pixels_mut().zip(img.pixels()) {
        o.0[0] = if p.0[0] <= t { 255 } else { 0 };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    #[test]
    fn the_background_is_the_larger_class_whatever_its_shade() {
        // Dark text covering a third of a light bar, and light text on a dark one.
        let mut img = GrayImage::from_pixel(30, 10, Luma([170]));
        for x in 0..10 {
            for y in 0..10 {
                img.put_pixel(x, y, Luma([20]));
            }
        }
        assert_eq!(background_level(&img, 0, 0, 30, 10), 170);
        let inverse = invert(&img);
        assert_eq!(background_level(&inverse, 0, 0, 30, 10), 255 - 170);
        // Only the box counts: its left third alone is all text.
        assert_eq!(background_level(&img, 0, 0, 10, 10), 20);
        // A box reaching past the image is clipped; one outside it gives 0.
        assert_eq!(background_level(&img, 20, 5, 50, 50), 170);
        assert_eq!(background_level(&img, 40, 0, 5, 5), 0);
    }

    /// The mask as first written: u64 window sums summed pixel by pixel, no row slices.
    fn reference_mask(img: &GrayImage, window: u32, delta: u8) -> GrayImage {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let ii = |x0: usize, y0: usize, x1: usize, y1: usize| -> u64 {
            (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .map(|(x, y)| u64::from(img.get_pixel(x as u32, y as u32).0[0]))
                .sum()
        };
        let r = (window / 2).max(1) as usize;
        let raw = img.as_raw();
        let d = i64::from(delta);
        let tile = (window as usize).max(8);
        let (tw, th) = (w.div_ceil(tile), h.div_ceil(tile));
        // Per-tile histograms; a tile's polarity is decided on it and its eight neighbours, so a
        // flat tile beside text takes the text's polarity.
        let mut hists = vec![[0u32; 256]; tw * th];
        for y in 0..h {
            let trow = (y / tile) * tw;
            for (x, &v) in raw[y * w..(y + 1) * w].iter().enumerate() {
                hists[trow + x / tile][usize::from(v)] += 1;
            }
        }
        let mut light = vec![false; tw * th];
        let mut split = vec![Split::default(); tw * th];
        for ty in 0..th {
            for tx in 0..tw {
                let mut hist = [0u64; 256];
                for ny in ty.saturating_sub(1)..(ty + 2).min(th) {
                    for nx in tx.saturating_sub(1)..(tx + 2).min(tw) {
                        for (a, &b) in hist.iter_mut().zip(hists[ny * tw + nx].iter()) {
                            *a += u64::from(b);
                        }
                    }
                }
                // Text is the rare extreme: light text when the brightest pixels lie farther above
                // the median than the darkest lie below it. (The mean against the median, which
                // this replaced, was pulled down by a dark bezel or panel edge beside light text.)
                let n: u64 = hist.iter().sum();
                let at = |share: f64| {
                    let want = (share * n as f64).ceil().max(1.0) as u64;
                    let mut acc = 0u64;
                    hist.iter()
                        .position(|&c| {
                            acc += c;
                            acc >= want
                        })
                        .unwrap_or(255) as i64
                };
                let (lo, median, hi) = (at(0.005), at(0.5), at(0.995));
                light[ty * tw + tx] = hi - median > median - lo;
                let hists = &hists;
                let around = (ty.saturating_sub(1)..(ty + 2).min(th)).flat_map(move |ny| {
                    (tx.saturating_sub(1)..(tx + 2).min(tw)).map(move |nx| &hists[ny * tw + nx])
                });
                split[ty * tw + tx] = two_backgrounds(&hist, around);
            }
        }
        let mut out = GrayImage::new(w as u32, h as u32);
        let o = out.as_mut();
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
            let trow = (y / tile) * tw;
            for x in 0..w {
                let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
                let n = ((x1 - x0) * (y1 - y0)) as i64;
                let mean = ii(x0, y0, x1, y1) as i64;
                let v = i64::from(raw[y * w + x]) * n;
                let ink = if light[trow + x / tile] {
                    v > mean + d * n
                } else {
                    v < mean - d * n
                };
                if ink {
                    o[y * w + x] = 255;
                }
            }
        }
        if !is_flat(img) {
            let ii = Integral::new(img);
            by_background_around(img, &ii, r, d as i32, tile, &split, &mut out);
        }
        out
    }

    #[test]
    fn the_fast_mask_equals_the_plain_computation() {
        let mut seed = 7u32;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        for (w, h, window, delta) in [
            (97, 61, 9, 18),
            (130, 40, 33, 12),
            (20, 90, 15, 30),
            (12, 50, 33, 18),
        ] {
            // Noise over a gradient with a few text-like blocks of both polarities.
            let img = GrayImage::from_fn(w, h, |x, y| {
                let base = (x * 200 / w) as i32 + (next() % 40) as i32;
                let block = ((x / 7 + y / 5) % 4) as i32;
                Luma([(base + [0, 90, -90, 0][block as usize]).clamp(0, 255) as u8])
            });
            assert_eq!(
                local_contrast_mask(&img, window, delta),
                reference_mask(&img, window, delta),
                "{w}x{h}, window {window}"
            );
        }
    }

    fn text_like(light_on_dark: bool) -> GrayImage {
        let (bg, fg) = if light_on_dark { (20, 230) } else { (230, 20) };
        GrayImage::from_fn(40, 12, |x, y| {
            Luma([
                if (3..9).contains(&y) && x % 4 == 1 && (4..36).contains(&x) {
                    fg
                } else {
                    bg
                },
            ])
        })
    }

    #[test]
    fn otsu_splits_two_levels() {
        let img = text_like(false);
        let t = otsu(&img);
        assert!((20..230).contains(&t));
    }

    #[test]
    fn polarity_is_found_both_ways() {
        assert!(is_light_on_dark(&text_like(true)));
        assert!(!is_light_on_dark(&text_like(false)));
    }

    #[test]
    fn adaptive_ignores_a_light_gradient_that_defeats_a_global_threshold() {
        // Dark strokes on a background that brightens strongly from left to right (glare).
        let img = GrayImage::from_fn(200, 20, |x, y| {
            let bg = 40 + (x * 200 / 200) as u8;
            Luma([if x % 10 == 5 && (5..15).contains(&y) {
                bg.saturating_sub(35)
            } else {
                bg
            }])
        });
        let a = adaptive_dark(&img, 15, 12);
        let strokes = (0..200).filter(|x| x % 10 == 5).count() as u32;
        let hits: u32 = (0..200).filter(|&x| a.get_pixel(x, 10).0[0] == 255).count() as u32;
        assert_eq!(hits, strokes, "each stroke and nothing else");
        let o = otsu_dark(&img);
        let wrong: u32 = (0..200)
            .filter(|&x| x % 10 != 5 && o.get_pixel(x, 10).0[0] == 255)
            .count() as u32;
        assert!(wrong > 20, "a global threshold marks the dark half as text");
    }

    #[test]
    fn background_between_light_lines_is_not_ink() {
        // Two lines of bright strokes on black, 8 px apart: the black gap must stay empty.
        let img = GrayImage::from_fn(80, 40, |x, y| {
            let on_line = (6..14).contains(&y) || (22..30).contains(&y);
            Luma([if on_line && x % 3 == 0 { 240 } else { 0 }])
        });
        let m = local_contrast_mask(&img, 33, 18);
        for y in 16..20 {
            assert!(
                (0..80).all(|x| m.get_pixel(x, y).0[0] == 0),
                "row {y} has ink"
            );
        }
        assert_eq!(m.get_pixel(30, 10).0[0], 255);
    }

    #[test]
    fn local_contrast_finds_both_polarities() {
        let mut img = GrayImage::from_pixel(60, 20, Luma([128]));
        for y in 6..14 {
            img.put_pixel(10, y, Luma([250]));
            img.put_pixel(40, y, Luma([5]));
        }
        let m = local_contrast_mask(&img, 11, 30);
        assert_eq!(m.get_pixel(10, 10).0[0], 255);
        assert_eq!(m.get_pixel(40, 10).0[0], 255);
        assert_eq!(m.get_pixel(25, 10).0[0], 0);
        // A thick bright stroke on black is ink through its middle.
        let mut big = GrayImage::from_pixel(60, 60, Luma([0]));
        for y in 10..50 {
            for x in 20..28 {
                big.put_pixel(x, y, Luma([230]));
            }
        }
        let m = local_contrast_mask(&big, 33, 18);
        assert_eq!(m.get_pixel(24, 30).0[0], 255);
        assert_eq!(
            m.get_pixel(34, 30).0[0],
            0,
            "the background beside it is not"
        );
    }

    #[test]
    fn light_text_beside_a_darker_bezel_keeps_its_polarity() {
        // A camera frame: a near-black bezel (12) on the left third, a dark screen (27) with a
        // short light word (strokes of 140) near the bezel. The bezel pulls the neighbourhood's
        // mean below its median; the word must still be marked as light ink, stroke by stroke.
        let img = GrayImage::from_fn(120, 60, |x, y| {
            let v = if x < 40 {
                12
            } else if (24..36).contains(&y) && (46..70).contains(&x) && x % 4 < 2 {
                140
            } else {
                27
            };
            Luma([v])
        });
        let m = local_contrast_mask(&img, 33, 18);
        for x in (46..70).filter(|x| x % 4 < 2) {
            assert_eq!(m.get_pixel(x, 30).0[0], 255, "stroke at x = {x}");
        }
        // The screen between the strokes is not ink.
        assert_eq!(m.get_pixel(50, 30).0[0], 0);
    }

    #[test]
    fn dark_words_on_a_light_screen_beside_a_dark_bezel_are_ink_and_the_edge_is_not() {
        // A camera frame at a screen's edge: a dark bezel (25) on the left, a light screen (220)
        // from x = 53 on, a 3 px blurred edge between, and a dark word (strokes of 60) on the
        // screen 3 px from the edge, with a camera's noise. The neighbourhood is half bezel: one
        // polarity for it would make the screen "ink" and lose the word, or glue the word to the
        // edge's line.
        let mut seed = 11u32;
        let img = GrayImage::from_fn(132, 66, |x, y| {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            let v = match x {
                0..50 => 25,
                50..53 => 25 + (x - 49) * 49,
                _ if (28..34).contains(&y) && (56..76).contains(&x) && x % 4 < 2 => 60,
                _ => 220,
            };
            Luma([(v + seed % 7) as u8 - 3])
        });
        let m = local_contrast_mask(&img, 33, 18);
        for x in (56..76).filter(|x| x % 4 < 2) {
            assert_eq!(m.get_pixel(x, 30).0[0], 255, "stroke at x = {x}");
        }
        for x in (56..76).filter(|x| x % 4 >= 2) {
            assert_eq!(
                m.get_pixel(x, 30).0[0],
                0,
                "screen between strokes at x = {x}"
            );
        }
        for y in [10, 30, 50] {
            for x in 40..56 {
                assert_eq!(m.get_pixel(x, y).0[0], 0, "edge at ({x}, {y})");
            }
        }
        // Marked as a screenshot's, with one polarity per tile, the word's first stroke is lost.
        assert_eq!(
            local_contrast_mask_on(&img, 33, 18, false)
                .get_pixel(56, 30)
                .0[0],
            0
        );
        // A screenshot (no noise) shows no bezel: its mask is the one polarity per tile.
        let clean = GrayImage::from_fn(132, 66, |x, _| Luma([if x < 50 { 25 } else { 220 }]));
        let mut one = clean.clone();
        one.put_pixel(0, 0, Luma([26]));
        assert!(is_flat(&clean) && is_flat(&one) && !is_flat(&img));
    }
}
