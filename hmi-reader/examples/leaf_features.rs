//! Measures the features the segmenter's text tests use, on rendered screens whose text lines
//! and widgets are known: prints their distributions for text and non-text leaves and how the
//! default thresholds classify them. The thresholds in `SegmentOptions::default()` come from
//! this measurement (see hmi-reader/README.md).
//!
//!     cargo run --release -p hmi-reader --example leaf_features [SCREENS_PER_STYLE]

use hmi_reader::BBox;
use hmi_reader::segment::{LeafFeatures, SegmentOptions, segment_leaves};
use hmi_synth::screen::{ScreenContent, ScreenStyle, render_screen};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn pct(v: &mut [f32], q: f32) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f32 * q).round() as usize]
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(10);
    let opts = SegmentOptions::default();
    let (mut text, mut other): (Vec<LeafFeatures>, Vec<LeafFeatures>) = (Vec::new(), Vec::new());
    let (mut tp, mut fp, mut fn_, mut tn) = (0, 0, 0, 0);
    for style in ScreenStyle::ALL {
        for seed in 100..100 + n {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let content = ScreenContent::random(&mut rng, &[]);
            let Ok(s) = render_screen(style, 1280, 800, &content, &mut rng) else {
                continue;
            };
            let gray = hmi_reader::gray::to_gray(&s.image);
            let truth: Vec<BBox> = s
                .lines
                .iter()
                .map(|l| {
                    BBox::new(
                        l.bbox.x - 3.0,
                        l.bbox.y - 3.0,
                        l.bbox.w + 6.0,
                        l.bbox.h + 6.0,
                    )
                })
                .collect();
            for leaf in segment_leaves(&gray, &opts) {
                let is_text = truth.iter().any(|t| leaf.bbox.covered_by(t) > 0.8);
                match (is_text, leaf.is_text) {
                    (true, true) => tp += 1,
                    (true, false) => fn_ += 1,
                    (false, true) => fp += 1,
                    (false, false) => tn += 1,
                }
                if is_text {
                    text.push(leaf.features)
                } else {
                    other.push(leaf.features)
                }
            }
        }
    }
    println!(
        "leaves: {} text, {} non-text ({n} screens per style, 1280x800)",
        text.len(),
        other.len()
    );
    println!(
        "| feature | text p1 | text p50 | text p99 | non-text p10 | non-text p50 | non-text p90 |"
    );
    println!("|---|---|---|---|---|---|---|");
    type Getter = fn(&LeafFeatures) -> f32;
    let feats: [(&str, Getter); 5] = [
        ("height px", |f| f.height as f32),
        ("width/height", |f| f.width as f32 / f.height.max(1) as f32),
        ("ink density", |f| f.density),
        ("runs per column", |f| f.runs_per_column),
        ("width px", |f| f.width as f32),
    ];
    for (name, g) in feats {
        let mut a: Vec<f32> = text.iter().map(g).collect();
        let mut b: Vec<f32> = other.iter().map(g).collect();
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            pct(&mut a, 0.01),
            pct(&mut a, 0.5),
            pct(&mut a, 0.99),
            pct(&mut b, 0.1),
            pct(&mut b, 0.5),
            pct(&mut b, 0.9)
        );
    }
    println!(
        "with the default tests: text kept {tp}, text dropped {fn_}, non-text kept {fp}, non-text dropped {tn}"
    );
}
