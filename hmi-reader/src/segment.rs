//! Projection segmentation (seed 002 §3.2) applied recursively as an X–Y cut.
//!
//! 1. An ink map marks pixels that differ from their neighbourhood's mean in either direction,
//!    so light-on-dark and dark-on-light text on one screen are both found, and slow changes of
//!    light are not.
//! 2. A piece's horizontal projection (ink pixels per row) splits it into bands at rows whose
//!    count is at most `Q` (the paper's threshold, here derived from the piece: a small share
//!    of its typical row count, so thin frame lines do not join bands). A band's vertical
//!    projection splits it into fields at gaps wider than a multiple of the text height.
//!    Every piece is cut again until nothing splits: panels, columns and tables come apart
//!    into text lines. A tall piece that neither projection splits (broken panel borders put
//!    a little ink in every row) is cut at the valleys of its horizontal projection.
//! 3. Leaves that fail simple tests (height, width, ink density, strokes per column) are not
//!    text and are dropped: frame lines, bars, plots and icons. The thresholds are measured on
//!    rendered screens (see `hmi-reader/README.md`).
//! 4. A leaf far taller and wider than the screen's lines that is text, or too sparse to be text
//!    (a title or highlight bar whose moiré-broken edges glued its fields together, or filled its
//!    rows with dashes), is cut again at a higher ink contrast, which leaves only its words.
//! 5. A leaf too sparse to be text and far taller and wider than the screen's lines that the
//!    higher contrast does not part (a status line glued to the outlines of soft keys below it)
//!    is cut again without its outlines: the tall, sparse ink components in it.
//! 6. A leaf taller than a line that neither of those parts and that holds a highlight bar (a
//!    run of rows of another shade than the rows around the leaf: the listing's bar behind the
//!    block being run) is cut again with an ink map of its own for the bar's rows and for the
//!    rows beside it, so the bar's text is found on the bar's own background.

use crate::binarize::{is_flat, local_contrast_mask_on};
use crate::geometry::{BBox, PixRect};
use image::GrayImage;

/// Parameters of the segmentation (defaults are the measured ones).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentOptions {
    /// Side of the local-mean window, as a fraction of the image's shorter side.
    pub window_frac: f32,
    /// Smallest ink contrast (gray levels); the used contrast is the larger of this and a
    /// multiple of the image's noise level.
    pub min_delta: u8,
    /// A gap in a band's vertical projection splits fields when wider than this many text
    /// heights.
    pub field_gap: f32,
    /// Share of a piece's median row (column) count at or below which a row (column) is a gap.
    pub q_share: f32,
    /// Text-line height limits in pixels.
    pub min_height: u32,
    /// Text-line height limit in pixels.
    pub max_height: u32,
    /// Ink density limits of a text line (ink pixels / box area).
    pub min_density: f32,
    /// Upper ink density limit.
    pub max_density: f32,
    /// Mean ink runs per column at most this (plots and hatching have more).
    pub max_runs_per_column: f32,
    /// Mean ink runs per column at least this (a frame line or bar edge has exactly one).
    pub min_runs_per_column: f32,
    /// In a piece of several lines with ink in every row, rows under this share of its busy
    /// rows' count are gaps between lines.
    pub valley_share: f32,
    /// Ink density at most this for leaves under 8 px high.
    pub max_density_small: f32,
    /// A leaf under 8 px high with fewer runs per column than `min_runs_per_column` is still
    /// text when its ink's vertical centre moves by at most this share of its height from its
    /// first to its last quarter (blurred small text is one blob per column; a slanted edge
    /// climbs across its rows)...
    pub max_drift_small: f32,
    /// ... and at least this share of its columns, to the nearest column and at least one,
    /// has no ink (the gaps between words or letters; an edge is unbroken).
    pub min_gaps_small: f32,
    /// Whether the image comes from a camera (its tiles of two flat backgrounds, a bezel beside
    /// a screen's corner, are marked pixel by pixel: `binarize::local_contrast_mask_on`) or is a
    /// screenshot; `None`: told by the image's own flatness (`binarize::is_flat`). A camera's
    /// compressed video can be as flat as a screenshot, so a caller that knows says so.
    pub camera: Option<bool>,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        Self {
            window_frac: 0.04,
            min_delta: 18,
            field_gap: 1.2,
            q_share: 0.04,
            min_height: 5,
            max_height: 160,
            min_density: 0.15,
            max_density: 0.62,
            max_runs_per_column: 4.0,
            min_runs_per_column: 1.1,
            valley_share: 0.15,
            max_density_small: 0.72,
            max_drift_small: 0.3,
            min_gaps_small: 0.05,
            camera: None,
        }
    }
}

/// Features of a leaf, used by the text tests (public so that they can be measured).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeafFeatures {
    /// Height in pixels.
    pub height: u32,
    /// Width in pixels.
    pub width: u32,
    /// Ink pixels / area.
    pub density: f32,
    /// Mean number of ink runs in a column (over columns with ink).
    pub runs_per_column: f32,
    /// Share of the columns with no ink.
    pub gaps: f32,
    /// How far the ink's mean row moves from the first quarter of the inked columns to the
    /// last, as a share of the height (0 for a level line of text, near 1 for an edge slanted
    /// across the whole box).
    pub drift: f32,
}

/// A leaf of the cut with its features and whether it passed the text tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leaf {
    /// Box in image pixels.
    pub bbox: BBox,
    /// Its features.
    pub features: LeafFeatures,
    /// Whether it is kept as text.
    pub is_text: bool,
}

/// The ink map of a gray image with the options' window and contrast.
pub fn ink_mask(gray: &GrayImage, opts: &SegmentOptions) -> GrayImage {
    let (window, delta, camera) = mask_params(gray, opts);
    local_contrast_mask_on(gray, window, delta, camera)
}

/// The local-mean window and the contrast of the ink map of `gray`, and whether it is a camera
/// image (not a screenshot: see [`local_contrast_mask_on`]).
fn mask_params(gray: &GrayImage, opts: &SegmentOptions) -> (u32, u8, bool) {
    let side = gray.width().min(gray.height()) as f32;
    let window = ((side * opts.window_frac) as u32).clamp(9, 81) | 1;
    let camera = opts.camera.unwrap_or_else(|| !is_flat(gray));
    (window, opts.min_delta.max(noise_delta(gray)), camera)
}

/// Clears straight ink runs too long for a character stroke: horizontal runs longer than
/// 1/16 of the width (at least 48 px) and vertical runs longer than 1/10 of the height (at least
/// 64 px). These are frame lines, bar and panel edges, and they would otherwise glue the text
/// inside highlight bars and title bars to the bar.
fn remove_rules(mask: &mut GrayImage) {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    let (lh, lv) = ((w / 16).max(48), (h / 10).max(64));
    let raw: &mut [u8] = mask.as_mut();
    let mut clear = vec![false; w * h];
    for y in 0..h {
        let mut x = 0;
        while x < w {
            if raw[y * w + x] == 0 {
                x += 1;
                continue;
            }
            let s = x;
            while x < w && raw[y * w + x] != 0 {
                x += 1;
            }
            if x - s >= lh {
                clear[y * w + s..y * w + x]
                    .iter_mut()
                    .for_each(|c| *c = true);
            }
        }
    }
    for x in 0..w {
        let mut y = 0;
        while y < h {
            if raw[y * w + x] == 0 {
                y += 1;
                continue;
            }
            let s = y;
            while y < h && raw[y * w + x] != 0 {
                y += 1;
            }
            if y - s >= lv {
                for yy in s..y {
                    clear[yy * w + x] = true;
                }
            }
        }
    }
    for (p, c) in raw.iter_mut().zip(clear) {
        if c {
            *p = 0;
        }
    }
}

/// Three times the median absolute horizontal difference of neighbours (a robust noise level;
/// zero on a clean screenshot, where the minimum contrast applies).
fn noise_delta(gray: &GrayImage) -> u8 {
    let mut hist = [0u64; 256];
    let raw = gray.as_raw();
    let w = gray.width() as usize;
    for row in raw.chunks(w.max(1)) {
        for p in row.windows(2) {
            hist[usize::from(p[0].abs_diff(p[1]))] += 1;
        }
    }
    let total: u64 = hist.iter().sum();
    let mut acc = 0;
    for (v, &c) in hist.iter().enumerate() {
        acc += c;
        if acc * 2 >= total {
            return (v * 3).min(80) as u8;
        }
    }
    0
}

/// Segments a gray screen into text-line boxes (in reading order: top to bottom, then left to
/// right within a band).
pub fn segment_lines(gray: &GrayImage, opts: &SegmentOptions) -> Vec<BBox> {
    segment_leaves(gray, opts)
        .into_iter()
        .filter(|l| l.is_text)
        .map(|l| l.bbox)
        .collect()
}

/// All leaves of the cut, text or not.
pub fn segment_leaves(gray: &GrayImage, opts: &SegmentOptions) -> Vec<Leaf> {
    if gray.width() < 2 || gray.height() < 2 {
        return Vec::new();
    }
    let params = mask_params(gray, opts);
    let mut mask = local_contrast_mask_on(gray, params.0, params.1, params.2);
    remove_rules(&mut mask);
    let full = PixRect {
        x0: 0,
        y0: 0,
        x1: gray.width(),
        y1: gray.height(),
    };
    // Pass 1 takes each piece's own height as its text height; its text-like leaves give the
    // screen's typical line height, which caps the text height of tall (multi-line) pieces in
    // pass 2.
    let mut leaves = Vec::new();
    cut(&mask, full, opts, u32::MAX, 0, &mut leaves);
    let mut heights: Vec<u32> = leaves
        .iter()
        .filter(|r| is_text_shaped(&features(&mask, **r), opts))
        .map(|r| r.h())
        .collect();
    if !heights.is_empty() {
        heights.sort_unstable();
        let line_h = heights[heights.len() / 2];
        leaves.clear();
        cut(&mask, full, opts, line_h, 0, &mut leaves);
    }
    let mut out: Vec<Leaf> = Vec::with_capacity(leaves.len());
    for r in leaves {
        let features = features(&mask, r);
        let leaf = Leaf {
            bbox: r.to_bbox(),
            features,
            is_text: is_text(&features, opts),
        };
        match heights.get(heights.len() / 2) {
            // A bar whose dashed edges fill its rows is too sparse to be text, and its words
            // would be dropped with it.
            Some(&line_h) if leaf.is_text || features.density < opts.min_density => {
                let parts =
                    recut_at_higher_contrast(gray, params, r, features.density, opts, line_h)
                        .or_else(|| {
                            (!leaf.is_text)
                                .then(|| recut_without_frames(&mask, r, opts, line_h))
                                .flatten()
                        })
                        .or_else(|| recut_by_shade(gray, params, r, opts, line_h));
                match parts {
                    Some(parts) => out.extend(parts),
                    None => out.push(leaf),
                }
            }
            _ => out.push(leaf),
        }
    }
    reading_order(&mut out);
    out
}

/// Gray levels within which a pixel of a leaf is of the background around it: a highlight
/// bar's row has at most a tenth of such pixels.
const BAR_SHADE: i32 = 30;
/// Gray levels within which two levels are one: the rows just above and just below a leaf (one
/// background), a bar's row and the bar's median level (not its blurred edge), and a row's
/// quartile and the background (a row of the background, with or without text).
const BAR_SPREAD: i32 = 15;

/// The text lines of a leaf at least 1.3 typical line heights high and 8 wide that holds a
/// highlight bar, cut again with the bar's rows apart from the rest; `None` when the leaf holds
/// no bar or no text comes of it.
///
/// A camera's view of a listing's highlight bar (AXIS's light blue bar behind the block being
/// run, 9 px high behind 5 px text on a screen 480 px wide): the ink map's window is wider than
/// the bar is high, so every pixel inside the bar is darker than its neighbourhood's mean, which
/// holds the white around it. The text in it is lost in the bar, and the bar glues itself to
/// the line next to it. The background is the median gray of the rows just outside the leaf
/// (the nearest above and below, up to three out, that agree within [`BAR_SPREAD`]); on the
/// leaf's columns, a bar's row has at most a tenth of its pixels within [`BAR_SHADE`] of it, and
/// a run of at least a line height of such rows, less the rows at its ends off the bar's level
/// (its blurred edges), is a bar. The bar's rows and the background's rows beside it each get an
/// ink map of their own (the bar's own background and polarity: the cleanup's polarity per
/// region), and the text leaves at most 1.3 line heights high replace the leaf.
fn recut_by_shade(
    gray: &GrayImage,
    (window, delta, camera): (u32, u8, bool),
    r: PixRect,
    opts: &SegmentOptions,
    line_h: u32,
) -> Option<Vec<Leaf>> {
    if (r.h() as f32) < 1.3 * line_h as f32 || r.w() < 8 * line_h {
        return None;
    }
    // Per row of the leaf's columns: its quartiles and median, and the share of it near `bg`.
    let row_stats = |y: u32, bg: i32| -> ([i32; 3], f32) {
        let mut v: Vec<u8> = (r.x0..r.x1).map(|x| gray.get_pixel(x, y).0[0]).collect();
        v.sort_unstable();
        let q = |p: usize| i32::from(v[(v.len() - 1) * p / 4]);
        let near = v
            .iter()
            .filter(|&&p| (i32::from(p) - bg).abs() < BAR_SHADE)
            .count();
        ([q(1), q(2), q(3)], near as f32 / v.len() as f32)
    };
    // The background: the nearest rows above and below the leaf, up to three rows out (past a
    // bar's blurred edge), whose medians agree.
    let level = |y: u32| row_stats(y, 0).0[1];
    let above: Vec<i32> = (1..=3)
        .filter_map(|d| r.y0.checked_sub(d))
        .map(level)
        .collect();
    let below: Vec<i32> = (r.y1..(r.y1 + 3).min(gray.height())).map(level).collect();
    let bg = (0..above.len() + below.len()).find_map(|sum| {
        (0..=sum).find_map(|i| {
            let (a, b) = (above.get(i)?, below.get(sum - i)?);
            ((a - b).abs() <= BAR_SPREAD).then_some((a + b) / 2)
        })
    })?;
    let stats: Vec<([i32; 3], f32)> = (r.y0..r.y1).map(|y| row_stats(y, bg)).collect();
    // A bar's row: at most a tenth of it near the background (a row of text on the background
    // has the background between its strokes, however blurred: a third of it or more).
    let in_bar = |(_, near): &([i32; 3], f32)| *near <= 0.1;
    let mut levels: Vec<i32> = stats.iter().filter(|s| in_bar(s)).map(|s| s.0[1]).collect();
    if levels.is_empty() {
        return None;
    }
    levels.sort_unstable();
    let bar_level = levels[levels.len() / 2];
    // Each row is the bar's, the background's (one of its quartiles there: the text of either
    // polarity takes the other), or the blurred edge between them (neither).
    let kind = |s: &([i32; 3], f32)| -> Option<bool> {
        let [q1, _, q3] = s.0;
        if in_bar(s) {
            Some(true)
        } else if (q1 - bg).abs().min((q3 - bg).abs()) <= BAR_SPREAD {
            Some(false)
        } else {
            None
        }
    };
    // Runs of rows of one kind, as (bar, first row, end row) in image rows; a bar's run without
    // the rows at its ends that are off the bar's level (its blurred edges, which the text's
    // rows inside it are not: they have the bar between their strokes).
    let mut runs: Vec<(bool, u32, u32)> = Vec::new();
    let mut last: Option<bool> = None;
    for (i, s) in stats.iter().enumerate() {
        let y = r.y0 + i as u32;
        let k = kind(s);
        match (k, runs.last_mut()) {
            (Some(k), Some(run)) if last == Some(k) => run.2 = y + 1,
            (Some(k), _) => runs.push((k, y, y + 1)),
            (None, _) => {}
        }
        last = k;
    }
    let off_level = |y: u32| (stats[(y - r.y0) as usize].0[1] - bar_level).abs() > BAR_SPREAD;
    for run in runs.iter_mut().filter(|run| run.0) {
        while run.1 < run.2 && off_level(run.1) {
            run.1 += 1;
        }
        while run.1 < run.2 && off_level(run.2 - 1) {
            run.2 -= 1;
        }
    }
    if !runs.iter().any(|&(b, a, e)| b && e - a >= line_h) {
        return None;
    }
    // Each run gets an ink map of its own: the bar's background and polarity are its own, and
    // the background's rows are cut without the bar's edge beside them.
    let mut parts = Vec::new();
    for &(bar, y0, y1) in runs.iter().filter(|run| run.2 > run.1) {
        let crop = image::imageops::crop_imm(gray, r.x0, y0, r.w(), y1 - y0).to_image();
        let mut own = local_contrast_mask_on(&crop, window, delta, camera);
        remove_rules(&mut own);
        let whole = PixRect {
            x0: 0,
            y0: 0,
            x1: r.w(),
            y1: y1 - y0,
        };
        let mut pieces = Vec::new();
        cut(&own, whole, opts, line_h, 0, &mut pieces);
        // The bar's own map marks only the cores of its blurred strokes: a row more each way,
        // within the bar, is the text's height on the screen's map.
        if bar {
            for p in &mut pieces {
                (p.y0, p.y1) = (p.y0.saturating_sub(1), (p.y1 + 1).min(y1 - y0));
            }
        }
        parts.extend(text_leaves(&own, pieces, opts, (r.x0, y0)));
    }
    parts.retain(|l| l.features.height as f32 <= 1.3 * line_h as f32);
    (!parts.is_empty()).then_some(parts)
}

/// Ink density under which a leaf hardly taller than a line is tried again at a higher contrast.
const SPARSE_BAR_DENSITY: f32 = 0.2;

/// The text lines inside a leaf (text, or too sparse to be text) much taller than the screen's
/// lines, found again with a higher ink contrast (`params`: the window and contrast of the
/// screen's ink map); `None` when the leaf is not such a leaf or none of the higher contrasts
/// gives lines of the screen's height.
///
/// A title or highlight bar seen by a camera: moiré and noise break the bar's edges (slanted by
/// the view) into dashes too short to clear as rules, and they glue the words inside the bar into
/// one piece the height of the bar, the gaps between its fields filled. The words stand out from
/// the bar far more than its edges and its moiré do from their surroundings, so at two, three or
/// four times the contrast only the words are left. A leaf at least 1.6 typical line heights high
/// (1.3 when its ink density is under [`SPARSE_BAR_DENSITY`]) and 8 wide is tried; the first
/// contrast whose text leaves are all at most 1.3 line heights high replaces it with them.
fn recut_at_higher_contrast(
    gray: &GrayImage,
    (window, delta, camera): (u32, u8, bool),
    r: PixRect,
    density: f32,
    opts: &SegmentOptions,
    line_h: u32,
) -> Option<Vec<Leaf>> {
    // A bar hardly taller than a line whose words sit at its ends is tried too when its ink is
    // sparse for text (a title bar's two fields and the dashes of its edge, density 0.16,
    // against 0.30-0.45 for the lines of the same camera frame).
    let h = r.h() as f32;
    let sparse_bar = h >= 1.3 * line_h as f32 && density < SPARSE_BAR_DENSITY;
    if (h < 1.6 * line_h as f32 && !sparse_bar) || r.w() < 8 * line_h {
        return None;
    }
    // The neighbourhood of every pixel of the leaf, so that its local means are as before.
    let m = window / 2 + 1;
    let (x0, y0) = (r.x0.saturating_sub(m), r.y0.saturating_sub(m));
    let (x1, y1) = ((r.x1 + m).min(gray.width()), (r.y1 + m).min(gray.height()));
    let crop = image::imageops::crop_imm(gray, x0, y0, x1 - x0, y1 - y0).to_image();
    let inner = PixRect {
        x0: r.x0 - x0,
        y0: r.y0 - y0,
        x1: r.x1 - x0,
        y1: r.y1 - y0,
    };
    for k in [2u16, 3, 4] {
        let Ok(d) = u8::try_from(u16::from(delta) * k) else {
            break;
        };
        let mut mask = local_contrast_mask_on(&crop, window, d, camera);
        remove_rules(&mut mask);
        let mut pieces = Vec::new();
        cut(&mask, inner, opts, line_h, 0, &mut pieces);
        let parts = text_leaves(&mask, pieces, opts, (x0, y0));
        if !parts.is_empty()
            && parts
                .iter()
                .all(|l| l.features.height as f32 <= 1.3 * line_h as f32)
        {
            return Some(parts);
        }
    }
    None
}

/// Ink density under which an ink component taller than a line is a frame (an outline).
const FRAME_DENSITY: f32 = 0.25;

/// The text lines of a leaf too sparse to be text and much taller than the screen's lines
/// (at least 1.6 line heights high and 8 wide), cut again once the frames in it are cleared:
/// the 8-connected ink components more than 1.5 line heights high whose ink fills under
/// [`FRAME_DENSITY`] of their box (outlines). A status line just above a row of soft keys cut
/// by the view's edge shares rows with the keys' slanted tops (in steps too short to clear as
/// rules) and columns with their labels, so neither projection parts it from them; apart from
/// their outlines it stands alone. The text leaves at most 1.3 line heights high replace the
/// leaf; `None` when it is no such leaf, has no frame, or leaves no such text.
fn recut_without_frames(
    mask: &GrayImage,
    r: PixRect,
    opts: &SegmentOptions,
    line_h: u32,
) -> Option<Vec<Leaf>> {
    if (r.h() as f32) < 1.6 * line_h as f32 || r.w() < 8 * line_h {
        return None;
    }
    let (w, h) = (r.w() as usize, r.h() as usize);
    let mut sub = image::imageops::crop_imm(mask, r.x0, r.y0, r.w(), r.h()).to_image();
    let raw: &mut [u8] = sub.as_mut();
    let mut seen = vec![false; w * h];
    let mut cleared = false;
    let frame_h = 1.5 * line_h as f32;
    for start in 0..w * h {
        if raw[start] == 0 || seen[start] {
            continue;
        }
        // One component, by a flood fill over its 8 neighbours.
        let mut stack = vec![start];
        let mut pixels = Vec::new();
        seen[start] = true;
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        while let Some(i) = stack.pop() {
            pixels.push(i);
            let (x, y) = (i % w, i / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            for ny in y.saturating_sub(1)..(y + 2).min(h) {
                for nx in x.saturating_sub(1)..(x + 2).min(w) {
                    let j = ny * w + nx;
                    if raw[j] != 0 && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
        if ch as f32 > frame_h && (pixels.len() as f32) < FRAME_DENSITY * (cw * ch) as f32 {
            for i in pixels {
                raw[i] = 0;
            }
            cleared = true;
        }
    }
    if !cleared {
        return None;
    }
    let mut pieces = Vec::new();
    let whole = PixRect {
        x0: 0,
        y0: 0,
        x1: r.w(),
        y1: r.h(),
    };
    cut(&sub, whole, opts, line_h, 0, &mut pieces);
    let mut parts = text_leaves(&sub, pieces, opts, (r.x0, r.y0));
    parts.retain(|l| l.features.height as f32 <= 1.3 * line_h as f32);
    (!parts.is_empty()).then_some(parts)
}

/// The pieces of `mask` that are text, as leaves placed `offset` further in the image (the
/// mask is a crop of it).
fn text_leaves(
    mask: &GrayImage,
    pieces: Vec<PixRect>,
    opts: &SegmentOptions,
    (ox, oy): (u32, u32),
) -> Vec<Leaf> {
    pieces
        .into_iter()
        .filter_map(|p| {
            let features = features(mask, p);
            is_text(&features, opts).then(|| Leaf {
                bbox: BBox::new(
                    (p.x0 + ox) as f32,
                    (p.y0 + oy) as f32,
                    p.w() as f32,
                    p.h() as f32,
                ),
                features,
                is_text: true,
            })
        })
        .collect()
}

/// Sorts leaves into reading order: rows top to bottom (a leaf joins the current row when its
/// vertical centre lies within half a height of the row's first leaf), left to right in a row.
fn reading_order(leaves: &mut Vec<Leaf>) {
    let centre = |l: &Leaf| l.bbox.y + l.bbox.h / 2.0;
    leaves.sort_by(|a, b| centre(a).total_cmp(&centre(b)));
    let mut rows: Vec<Vec<Leaf>> = Vec::new();
    for l in leaves.drain(..) {
        match rows.last_mut() {
            Some(row)
                if (centre(&l) - centre(&row[0])).abs() < row[0].bbox.h.min(l.bbox.h) / 2.0 =>
            {
                row.push(l)
            }
            _ => rows.push(vec![l]),
        }
    }
    for mut row in rows {
        row.sort_by(|a, b| a.bbox.x.total_cmp(&b.bbox.x));
        leaves.extend(row);
    }
}

fn is_ink(mask: &GrayImage, x: u32, y: u32) -> bool {
    mask.as_raw()[(y * mask.width() + x) as usize] != 0
}

fn row_counts(mask: &GrayImage, r: PixRect) -> Vec<u32> {
    let w = mask.width() as usize;
    let raw = mask.as_raw();
    (r.y0..r.y1)
        .map(|y| {
            let row = &raw[y as usize * w + r.x0 as usize..y as usize * w + r.x1 as usize];
            row.iter().map(|&v| u32::from(v != 0)).sum::<u32>()
        })
        .collect()
}

fn col_counts(mask: &GrayImage, r: PixRect) -> Vec<u32> {
    let w = mask.width() as usize;
    let raw = mask.as_raw();
    let mut cols = vec![0u32; r.w() as usize];
    for y in r.y0..r.y1 {
        let row = &raw[y as usize * w + r.x0 as usize..y as usize * w + r.x1 as usize];
        for (c, &v) in cols.iter_mut().zip(row) {
            *c += u32::from(v != 0);
        }
    }
    cols
}

/// The threshold Q of a projection: a share of its median non-zero count.
fn q_of(counts: &[u32], share: f32) -> u32 {
    let mut nz: Vec<u32> = counts.iter().copied().filter(|&c| c > 0).collect();
    if nz.is_empty() {
        return 0;
    }
    nz.sort_unstable();
    (nz[nz.len() / 2] as f32 * share).floor() as u32
}

/// Runs of entries above `q`, as half-open index ranges.
fn runs_above(counts: &[u32], q: u32) -> Vec<(u32, u32)> {
    let mut runs = Vec::new();
    let mut start = None;
    for (i, &c) in counts.iter().enumerate() {
        match (c > q, start) {
            (true, None) => start = Some(i as u32),
            (false, Some(s)) => {
                runs.push((s, i as u32));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, counts.len() as u32));
    }
    runs
}

fn trim(mask: &GrayImage, r: PixRect) -> Option<PixRect> {
    let rows = row_counts(mask, r);
    let y0 = rows.iter().position(|&c| c > 0)? as u32;
    let y1 = rows.iter().rposition(|&c| c > 0)? as u32 + 1;
    let r = PixRect {
        y0: r.y0 + y0,
        y1: r.y0 + y1,
        ..r
    };
    let cols = col_counts(mask, r);
    let x0 = cols.iter().position(|&c| c > 0)? as u32;
    let x1 = cols.iter().rposition(|&c| c > 0)? as u32 + 1;
    Some(PixRect {
        x0: r.x0 + x0,
        x1: r.x0 + x1,
        ..r
    })
}

fn cut(
    mask: &GrayImage,
    r: PixRect,
    opts: &SegmentOptions,
    line_h: u32,
    depth: u32,
    out: &mut Vec<PixRect>,
) {
    let Some(r) = trim(mask, r) else { return };
    if depth > 64 {
        out.push(r);
        return;
    }
    // Horizontal projection: bands.
    let rows = row_counts(mask, r);
    let q = q_of(&rows, opts.q_share);
    let bands = runs_above(&rows, q);
    if bands.len() > 1 {
        cut_bands(mask, r, &bands, opts, line_h, depth, out);
        return;
    }
    // Vertical projection: fields, split at gaps wider than a multiple of the text height.
    // The height of the piece is the text height when the piece is one line; a piece of
    // several interleaved lines is taller, and its text height is capped at twice the screen's
    // typical line height.
    let cols = col_counts(mask, r);
    let text_h = r.h().min(line_h.saturating_mul(2));
    let min_gap = ((text_h as f32 * opts.field_gap).ceil() as u32).max(2);
    let q = q_of(&cols, opts.q_share);
    let fields = runs_above(&cols, q);
    let mut groups: Vec<(u32, u32)> = Vec::new();
    for (a, b) in fields {
        match groups.last_mut() {
            Some(last) if a - last.1 < min_gap => last.1 = b,
            _ => groups.push((a, b)),
        }
    }
    if groups.len() > 1 {
        let pieces = groups.into_iter().map(|(a, b)| PixRect {
            x0: r.x0 + a,
            x1: r.x0 + b,
            ..r
        });
        cut_each(mask, pieces, opts, line_h, depth, out);
        return;
    }
    // Neither projection has a gap. On a camera frame, the remnants of panel borders that noise
    // broke up (too short to be removed as rules) can leave a few ink pixels in every row of a
    // panel, and a piece of several lines that is not text would be dropped whole. In such a
    // piece, rows far emptier than its busy ones are the gaps between lines.
    if r.h() >= 3 * opts.min_height.max(2) && !is_text_shaped(&features(mask, r), opts) {
        let bands = valley_bands(&rows, opts.valley_share);
        if bands.len() > 1 {
            cut_bands(mask, r, &bands, opts, line_h, depth, out);
            return;
        }
    }
    out.push(r);
}

/// Cuts each band (a half-open row range of `r`) again, one level deeper.
fn cut_bands(
    mask: &GrayImage,
    r: PixRect,
    bands: &[(u32, u32)],
    opts: &SegmentOptions,
    line_h: u32,
    depth: u32,
    out: &mut Vec<PixRect>,
) {
    let pieces = bands.iter().map(|&(a, b)| PixRect {
        y0: r.y0 + a,
        y1: r.y0 + b,
        ..r
    });
    cut_each(mask, pieces, opts, line_h, depth, out);
}

/// Cuts each piece again, one level deeper.
fn cut_each(
    mask: &GrayImage,
    pieces: impl Iterator<Item = PixRect>,
    opts: &SegmentOptions,
    line_h: u32,
    depth: u32,
    out: &mut Vec<PixRect>,
) {
    for piece in pieces {
        cut(mask, piece, opts, line_h, depth + 1, out);
    }
}

/// Bands of a projection with no empty row: runs of rows above `share` of its busy rows'
/// count (the 75th percentile of the non-zero counts), each grown outward over the fainter rows
/// next to it (ascenders, descenders, accents) by up to a third of its height, and never into
/// a neighbour.
fn valley_bands(counts: &[u32], share: f32) -> Vec<(u32, u32)> {
    let mut nz: Vec<u32> = counts.iter().copied().filter(|&c| c > 0).collect();
    if nz.is_empty() {
        return Vec::new();
    }
    nz.sort_unstable();
    let busy = nz[nz.len() * 3 / 4];
    let q = (busy as f32 * share).floor() as u32;
    let cores = runs_above(counts, q);
    let n = counts.len() as u32;
    let mut bands: Vec<(u32, u32)> = Vec::with_capacity(cores.len());
    for (i, &(a, b)) in cores.iter().enumerate() {
        let grow = (b - a).div_ceil(3);
        // Halfway to the neighbours' cores, so that two bands never share a row.
        let lo = if i == 0 {
            0
        } else {
            (cores[i - 1].1 + a).div_ceil(2)
        };
        let hi = cores.get(i + 1).map_or(n, |next| (b + next.0) / 2);
        let mut a2 = a;
        while a2 > lo && a - a2 < grow && counts[(a2 - 1) as usize] > 0 {
            a2 -= 1;
        }
        let mut b2 = b;
        while b2 < hi && b2 - b < grow && counts[b2 as usize] > 0 {
            b2 += 1;
        }
        bands.push((a2, b2));
    }
    bands
}

/// The leaf's features.
fn features(mask: &GrayImage, r: PixRect) -> LeafFeatures {
    let mut ink = 0u64;
    let mut runs = 0u64;
    // The mean ink row of each inked column, for the drift.
    let mut centres: Vec<f32> = Vec::with_capacity(r.w() as usize);
    for x in r.x0..r.x1 {
        let mut prev = false;
        let (mut n, mut rows) = (0u64, 0u64);
        for y in r.y0..r.y1 {
            let v = is_ink(mask, x, y);
            if v {
                n += 1;
                rows += u64::from(y - r.y0);
                if !prev {
                    runs += 1;
                }
            }
            prev = v;
        }
        ink += n;
        if n > 0 {
            centres.push(rows as f32 / n as f32);
        }
    }
    let area = (u64::from(r.w()) * u64::from(r.h())).max(1);
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    let drift = match centres.len() {
        0 => 0.0,
        n => {
            let q = (n / 4).max(1);
            (mean(&centres[n - q..]) - mean(&centres[..q])).abs() / r.h().max(1) as f32
        }
    };
    LeafFeatures {
        height: r.h(),
        width: r.w(),
        density: ink as f32 / area as f32,
        runs_per_column: runs as f32 / (centres.len() as f32).max(1.0),
        gaps: 1.0 - centres.len() as f32 / r.w().max(1) as f32,
        drift,
    }
}

/// The densest a text leaf may be: text a few pixels high (a camera's view of a screen) is
/// blurred into blobs denser than larger text's strokes.
fn max_density(height: u32, opts: &SegmentOptions) -> f32 {
    if height < 8 {
        opts.max_density_small
    } else {
        opts.max_density
    }
}

/// The text tests: a leaf shaped like text of any size ([`is_text_shaped`]), or a blurred line
/// of small text.
pub fn is_text(f: &LeafFeatures, opts: &SegmentOptions) -> bool {
    is_text_shaped(f, opts) || small_blurred_line(f, opts)
}

/// The text tests that also shape the cut (the screen's line height, the valley cut): height,
/// width, density and runs per column. The blurred small lines that [`is_text`] adds are only
/// a verdict on the leaves the cut gives, so that a screen's segmentation does not change with
/// them.
fn is_text_shaped(f: &LeafFeatures, opts: &SegmentOptions) -> bool {
    shaped_with_runs_from(f, opts, opts.min_runs_per_column)
}

/// The size, density and runs tests, with at least `min_runs` ink runs per column.
fn shaped_with_runs_from(f: &LeafFeatures, opts: &SegmentOptions, min_runs: f32) -> bool {
    f.height >= opts.min_height
        && f.height <= opts.max_height
        && f.width >= 2
        // A thin upright stroke alone is a frame line or a bar edge, not a character.
        && (f.width as f32) >= 0.15 * f.height as f32
        && f.density >= opts.min_density
        && f.density <= max_density(f.height, opts)
        && f.runs_per_column <= opts.max_runs_per_column
        && f.runs_per_column >= min_runs
}

/// A line of text under 8 px high, blurred (defocus, a distant camera) until each column holds
/// one blob: fewer runs per column than larger text, but level (its ink's mean row stays put
/// from one end to the other) and broken by the gaps between its words, where a frame line or
/// a bar edge slanted by the view climbs across its rows without a gap. The gaps are counted
/// in whole columns: a single word 21 px wide (AXIS's status word at the camera's distance) has
/// one gap, 4.8 % of its columns.
fn small_blurred_line(f: &LeafFeatures, opts: &SegmentOptions) -> bool {
    let width = f.width as f32;
    let empty = (f.gaps * width).round();
    f.height < 8
        && width >= 2.0 * f.height as f32
        && f.drift <= opts.max_drift_small
        && empty >= (opts.min_gaps_small * width).round().max(1.0)
        && shaped_with_runs_from(f, opts, 1.0)
}

/// The ink density up to which a word blob under 8 px high may be a status word.
const SMALL_WORD_DENSITY: f32 = 0.8;

/// A word under 8 px high blurred into one blob, no column between its letters left empty: as
/// [`small_blurred_line`] but for the gap, so a slanted frame line or bar edge passes too unless
/// its drift gives it away. Not text by itself; the reader reads such a leaf only where the
/// layout puts a status word, and keeps it only if it reads as one.
pub fn small_word_blob(f: &LeafFeatures, opts: &SegmentOptions) -> bool {
    // A short word of tall letters fills more of its box than a line does: AXIS's `Idle` 5 px
    // high, its `I`, `d` and `l` as high as the box, 0.76 (seed 52 at 34 s).
    let density = if f.density <= SMALL_WORD_DENSITY {
        f.density.min(opts.max_density_small)
    } else {
        f.density
    };
    let dense = LeafFeatures { density, ..*f };
    f.height < 8
        && f.width as f32 >= 2.0 * f.height as f32
        && f.drift <= opts.max_drift_small
        && shaped_with_runs_from(&dense, opts, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    fn blank(w: u32, h: u32, v: u8) -> GrayImage {
        GrayImage::from_pixel(w, h, Luma([v]))
    }

    /// Draws fake "characters": vertical bars of height `h` every `pitch` pixels.
    fn fake_text(img: &mut GrayImage, x: u32, y: u32, n: u32, h: u32, v: u8) {
        for i in 0..n {
            for dy in 0..h {
                for dx in 0..2 {
                    img.put_pixel(x + i * 6 + dx, y + dy, Luma([v]));
                }
                if dy == 0 || dy == h - 1 {
                    for dx in 2..4 {
                        img.put_pixel(x + i * 6 + dx, y + dy, Luma([v]));
                    }
                }
            }
        }
    }

    #[test]
    fn two_columns_of_lines_on_two_polarities() {
        let mut img = blank(400, 200, 230);
        // A dark panel on the right half with light text.
        for y in 0..200 {
            for x in 200..400 {
                img.put_pixel(x, y, Luma([20]));
            }
        }
        for row in 0..4 {
            fake_text(&mut img, 20, 20 + row * 40, 10, 12, 10);
            fake_text(&mut img, 230, 30 + row * 40, 12, 12, 240);
        }
        let lines = segment_lines(&img, &SegmentOptions::default());
        assert_eq!(lines.len(), 8, "{lines:?}");
        for l in &lines {
            assert!((11.0..=14.0).contains(&l.h), "{l:?}");
        }
        // Reading order: by band, then left to right.
        assert!(lines[0].y < lines[2].y);
    }

    #[test]
    fn frame_lines_and_filled_bars_are_not_text() {
        let mut img = blank(300, 120, 230);
        for x in 10..290 {
            img.put_pixel(x, 5, Luma([0]));
            img.put_pixel(x, 110, Luma([0]));
        }
        for y in 5..111 {
            img.put_pixel(10, y, Luma([0]));
            img.put_pixel(289, y, Luma([0]));
        }
        fake_text(&mut img, 40, 50, 8, 12, 0);
        let lines = segment_lines(&img, &SegmentOptions::default());
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(lines[0].x >= 39.0 && lines[0].x <= 41.0);
    }

    #[test]
    fn a_broken_border_in_every_row_does_not_glue_a_panel_into_one_piece() {
        // A camera's view of a panel: its left border is broken into dashes too short to be
        // cleared as rules, and two of them side by side put ink in every row.
        let mut img = blank(300, 130, 230);
        for y in 0..130 {
            let x = if (y / 12) % 2 == 0 { 5 } else { 8 };
            img.put_pixel(x, y, Luma([0]));
        }
        for row in 0..5 {
            fake_text(&mut img, 40, 10 + row * 24, 12, 10, 0);
        }
        let lines = segment_lines(&img, &SegmentOptions::default());
        assert_eq!(lines.len(), 5, "{lines:?}");
        for (i, l) in lines.iter().enumerate() {
            assert!((39.0..=41.0).contains(&l.x), "{l:?}");
            let top = 10.0 + 24.0 * i as f32;
            assert!(
                (l.y - top).abs() <= 1.0 && (9.0..=13.0).contains(&l.h),
                "{l:?}"
            );
        }
    }

    #[test]
    fn a_status_line_over_soft_keys_cut_by_the_view_is_found() {
        // A dark screen whose status line sits just above a row of soft keys, as a camera
        // sees it near the frame's bottom edge: the keys' tops slant up to the right into the
        // status line's rows, their sides run off the image, and the status line spans the
        // gaps between keys, so neither projection parts it from them.
        let mut img = blank(400, 112, 20);
        for row in 0..3 {
            fake_text(&mut img, 20, 10 + row * 20, 20, 10, 220);
        }
        fake_text(&mut img, 20, 80, 30, 10, 220);
        for (k, top) in [96u32, 95, 91, 88].into_iter().enumerate() {
            // The top in steps of 20 px, each a row higher: too short to clear as rules.
            let x0 = 10 + 95 * k as u32;
            let y_at = |x: u32| top - (x - x0) / 20;
            for x in x0..x0 + 86 {
                img.put_pixel(x, y_at(x), Luma([200]));
            }
            for y in y_at(x0)..112 {
                img.put_pixel(x0, y, Luma([200]));
            }
            for y in y_at(x0 + 85)..112 {
                img.put_pixel(x0 + 85, y, Luma([200]));
            }
            // The key's label, close under its top.
            fake_text(&mut img, x0 + 10, top + 3, 4, 8, 220);
        }
        let lines = segment_lines(&img, &SegmentOptions::default());
        assert!(
            lines.iter().any(|l| (l.x - 20.0).abs() <= 1.0
                && (l.y - 80.0).abs() <= 1.0
                && (178.0..=182.0).contains(&l.w)
                && (9.0..=11.0).contains(&l.h)),
            "{lines:?}"
        );
        // No key's outline is taken for a line.
        assert!(lines.iter().all(|l| l.h <= 15.0), "{lines:?}");
    }

    #[test]
    fn the_text_in_a_highlight_bar_of_a_small_listing_is_found() {
        // A camera's view of AXIS's listing, 5 px text 10 px apart, the block being run on a
        // light blue bar (gray 160) hardly taller than two lines, its edges blurred into the
        // rows beside it: the ink map's window is wider than the bar is high, so all of the
        // bar is ink, glued to the line under it.
        let mut img = blank(400, 330, 245);
        for row in 0..7u32 {
            let y = 150 + row * 10;
            if row == 2 {
                for x in 10..390 {
                    img.put_pixel(x, y - 2, Luma([200]));
                    for dy in -1..8i32 {
                        img.put_pixel(x, (y as i32 + dy) as u32, Luma([160]));
                    }
                    img.put_pixel(x, y + 8, Luma([180]));
                }
                fake_text(&mut img, 20, y + 1, 14, 4, 60);
            } else {
                fake_text(&mut img, 20, y, 16, 5, 60);
            }
        }
        let opts = SegmentOptions {
            camera: Some(true),
            ..SegmentOptions::default()
        };
        let lines = segment_lines(&img, &opts);
        // The bar's text, as high as the text (a row more each way than its strokes' cores),
        // as wide as its 14 characters, and the line under the bar on its own.
        let in_bar = |l: &&BBox| l.y >= 169.0 && l.y + l.h <= 178.0;
        assert!(
            lines
                .iter()
                .filter(in_bar)
                .any(|l| (l.x - 20.0).abs() <= 1.0
                    && (80.0..=86.0).contains(&l.w)
                    && (4.0..=7.0).contains(&l.h)),
            "{lines:?}"
        );
        assert!(
            lines
                .iter()
                .any(|l| (l.y - 180.0).abs() <= 1.0 && l.h <= 6.0),
            "{lines:?}"
        );
        // The bar's empty end is no text, and nothing is as tall as the bar.
        assert!(
            lines.iter().all(|l| l.x + l.w <= 130.0 && l.h <= 7.0),
            "{lines:?}"
        );
    }

    #[test]
    fn camera_sized_words_are_text() {
        // `IDLE` 5 px high, as a camera 2 m away sees a status bar: blurred into a dense blob.
        let f = LeafFeatures {
            height: 5,
            width: 15,
            density: 0.63,
            runs_per_column: 1.33,
            gaps: 0.1,
            drift: 0.0,
        };
        assert!(is_text(&f, &SegmentOptions::default()));
        // A filled bar of that height is not.
        let bar = LeafFeatures {
            height: 5,
            width: 60,
            density: 0.97,
            runs_per_column: 1.0,
            gaps: 0.0,
            drift: 0.0,
        };
        assert!(!is_text(&bar, &SegmentOptions::default()));
    }

    #[test]
    fn blurred_small_lines_are_text_and_slanted_edges_are_not() {
        // Measured on camera frames of rendered recordings: a Fanuc status line `MEM **** ***
        // ***` 7 px high and a defocused listing line, each column one blob (fewer runs per
        // column than the 1.1 larger text has), level and broken by word gaps; and a panel
        // edge the view slants across 7 rows, unbroken.
        let opts = SegmentOptions::default();
        let line = |runs_per_column, gaps, drift| LeafFeatures {
            height: 7,
            width: 76,
            density: 0.33,
            runs_per_column,
            gaps,
            drift,
        };
        assert!(is_text(&line(1.09, 0.38, 0.22), &opts));
        assert!(is_text(&line(1.0, 0.47, 0.03), &opts));
        let edge = LeafFeatures {
            height: 7,
            width: 261,
            density: 0.15,
            runs_per_column: 1.0,
            gaps: 0.0,
            drift: 0.67,
        };
        assert!(!is_text(&edge, &opts));
        // A single blurred word: one empty column in 21 (AXIS's `Paused`, seed 31, frame 200).
        let word = LeafFeatures {
            height: 5,
            width: 21,
            density: 0.53,
            runs_per_column: 1.0,
            gaps: 1.0 / 21.0,
            drift: 0.06,
        };
        assert!(is_text(&word, &opts));
        // Level but unbroken (a bar's edge seen straight on), or broken but climbing: not text.
        assert!(!is_text(&line(1.0, 0.0, 0.04), &opts));
        assert!(!is_text(&LeafFeatures { gaps: 0.0, ..word }, &opts));
        // A long level edge broken by a column or two is still an edge: 5 % of 76 is 4.
        assert!(!is_text(&line(1.0, 3.0 / 76.0, 0.04), &opts));
        assert!(is_text(&line(1.0, 4.0 / 76.0, 0.04), &opts));
        assert!(!is_text(&line(1.0, 0.23, 0.36), &opts));
        // From 8 px up the runs per column still decide.
        assert!(!is_text(
            &LeafFeatures {
                height: 9,
                ..line(1.05, 0.38, 0.0)
            },
            &opts
        ));
    }

    #[test]
    fn a_word_blurred_into_one_blob_may_be_a_status_word_and_a_slanted_edge_may_not() {
        let opts = SegmentOptions::default();
        // AXIS's `Running` 6 px high (rendered seed 41, frame 287): no empty column in 22.
        let blob = LeafFeatures {
            height: 6,
            width: 22,
            density: 0.49,
            runs_per_column: 1.0,
            gaps: 0.0,
            drift: 0.15,
        };
        assert!(!is_text(&blob, &opts));
        assert!(small_word_blob(&blob, &opts));
        // An edge the view slants across its rows, a blob not twice as wide as high, one of
        // 8 px or more, or a solid block: not a word.
        assert!(!small_word_blob(
            &LeafFeatures {
                drift: 0.67,
                ..blob
            },
            &opts
        ));
        assert!(!small_word_blob(&LeafFeatures { width: 11, ..blob }, &opts));
        assert!(!small_word_blob(
            &LeafFeatures {
                height: 8,
                width: 30,
                ..blob
            },
            &opts
        ));
        assert!(!small_word_blob(
            &LeafFeatures {
                density: 1.0,
                ..blob
            },
            &opts
        ));
        // AXIS's `Idle` 5 px high (seed 52, frame 272): a short word of tall letters, denser
        // than a line may be, is a word; a blob denser still is a block.
        let idle = LeafFeatures {
            height: 5,
            width: 11,
            density: 0.76,
            runs_per_column: 1.0,
            gaps: 0.0,
            drift: 0.05,
        };
        assert!(!is_text(&idle, &opts));
        assert!(small_word_blob(&idle, &opts));
        assert!(!small_word_blob(
            &LeafFeatures {
                density: 0.85,
                ..idle
            },
            &opts
        ));
    }

    #[test]
    fn a_slanted_edge_drifts_and_a_level_line_does_not() {
        let mut img = GrayImage::new(60, 7);
        for x in 0..60u32 {
            img.put_pixel(x, (x * 7 / 60).min(6), Luma([255]));
        }
        let r = PixRect {
            x0: 0,
            y0: 0,
            x1: 60,
            y1: 7,
        };
        let f = features(&img, r);
        assert!(f.drift > 0.6 && f.gaps == 0.0, "{f:?}");
        let mut img = GrayImage::new(60, 7);
        for x in (0..60u32).filter(|x| x % 10 < 7) {
            for y in 2..5 {
                img.put_pixel(x, y, Luma([255]));
            }
        }
        let f = features(&img, r);
        assert!(f.drift < 0.01 && (f.gaps - 0.3).abs() < 1e-6, "{f:?}");
    }

    #[test]
    fn words_stay_together_and_far_fields_split() {
        let mut img = blank(400, 40, 230);
        fake_text(&mut img, 10, 10, 4, 14, 0);
        fake_text(&mut img, 10 + 24 + 6, 10, 4, 14, 0); // a word gap of 8 px (< 1.2·14)
        fake_text(&mut img, 250, 10, 4, 14, 0); // a far field
        let lines = segment_lines(&img, &SegmentOptions::default());
        assert_eq!(lines.len(), 2, "{lines:?}");
    }

    proptest::proptest! {
        #[test]
        fn reading_order_is_a_permutation_and_never_panics(
            boxes in proptest::collection::vec((0f32..500., 0f32..500., 1f32..60., 1f32..60.), 0..60)
        ) {
            let f = LeafFeatures { height: 1, width: 1, density: 0.0, runs_per_column: 0.0, gaps: 0.0, drift: 0.0 };
            let mut leaves: Vec<Leaf> = boxes.iter()
                .map(|&(x, y, w, h)| Leaf { bbox: BBox::new(x, y, w, h), features: f, is_text: true })
                .collect();
            let n = leaves.len();
            reading_order(&mut leaves);
            proptest::prop_assert_eq!(leaves.len(), n);
            let mut before: Vec<(u32, u32)> = boxes.iter().map(|b| (b.0.to_bits(), b.1.to_bits())).collect();
            let mut after: Vec<(u32, u32)> = leaves.iter().map(|l| (l.bbox.x.to_bits(), l.bbox.y.to_bits())).collect();
            before.sort_unstable();
            after.sort_unstable();
            proptest::prop_assert_eq!(before, after);
        }

        #[test]
        fn bands_of_any_shade_with_text_on_them_are_cut_inside_the_image(
            bands in proptest::collection::vec((1u32..14, 0u8..=255, proptest::option::of(0u8..=255)), 1..24),
            camera in proptest::bool::ANY,
        ) {
            // Rows of bands of random shades and heights (bars, edges, one-row lines), some with
            // fake text on them: whatever the shades, the cut stays inside the image.
            let h: u32 = bands.iter().map(|b| b.0).sum();
            let mut img = blank(160, h, 0);
            let mut y = 0;
            for &(bh, shade, text) in &bands {
                for yy in y..y + bh {
                    for x in 0..160 {
                        img.put_pixel(x, yy, Luma([shade]));
                    }
                }
                if let Some(v) = text.filter(|_| bh >= 3) {
                    fake_text(&mut img, 4, y + 1, 20, bh - 2, v);
                }
                y += bh;
            }
            let opts = SegmentOptions { camera: Some(camera), ..SegmentOptions::default() };
            for l in segment_leaves(&img, &opts) {
                proptest::prop_assert!(l.bbox.x >= 0.0 && l.bbox.y >= 0.0);
                proptest::prop_assert!(l.bbox.x + l.bbox.w <= 160.0 && l.bbox.y + l.bbox.h <= h as f32);
            }
        }
    }

    #[test]
    fn empty_and_tiny_images_give_nothing() {
        assert!(segment_lines(&blank(1, 1, 0), &SegmentOptions::default()).is_empty());
        assert!(segment_lines(&blank(50, 50, 128), &SegmentOptions::default()).is_empty());
    }
}
