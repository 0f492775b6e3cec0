//! How the status word's phrases score under the CTC likelihood, frame by frame of a dry run.
//!
//!     tend dry-run REC/recording.avi --readings readings.jsonl
//!     ffmpeg -i REC/recording.avi -vsync 0 frames/f_%04d.png
//!     cargo run --release -p hmi-reader --example phrase_scores -- readings.jsonl frames REC/truth.json [FROM_S]
//!
//! For every frame read from FROM_S (default 19) on, the line lowest in the region (where the
//! rendered screens show the status word) is cut out of the frame again, recognised, and each
//! status phrase the truth uses is scored (`Recognizer::log_likelihood`). Prints the decoded
//! text, its log-likelihood, the two best phrases and whether the best is the truth's.

use hmi_reader::{Decoder, Reader, Recognizer, SMALL_TEXT_BELOW, prepare_line};
use serde_json::Value;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [readings, frames_dir, truth, ..] = args.as_slice() else {
        return Err("usage: phrase_scores READINGS.jsonl FRAMES_DIR TRUTH.json [FROM_S]".into());
    };
    let from: f64 = args.get(3).map_or(Ok(19.0), |s| s.parse())?;
    let reader = Reader::bundled()?;
    let small = Recognizer::bundled_small()?;
    let truth: Value = serde_json::from_str(&std::fs::read_to_string(truth)?)?;
    let frames = truth["frames"]
        .as_array()
        .ok_or("truth.json has no frames")?;
    let mut phrases: Vec<String> = frames
        .iter()
        .filter_map(|f| f["state"]["lines"][0].as_str().map(str::to_string))
        .collect();
    phrases.sort();
    phrases.dedup();
    let (mut right, mut status_lines, mut n) = (0, 0, 0);
    for l in std::fs::read_to_string(readings)?.lines() {
        let r: Value = serde_json::from_str(l)?;
        let t = r["time"].as_f64().unwrap_or(0.0);
        let (Some(fi), Some(lines)) = (r["frame"].as_u64(), r["lines"].as_array()) else {
            continue;
        };
        let bottom =
            |v: &Value| v["bbox"][1].as_f64().unwrap_or(0.0) + v["bbox"][3].as_f64().unwrap_or(0.0);
        let Some(line) = lines.iter().max_by(|a, b| bottom(a).total_cmp(&bottom(b))) else {
            continue;
        };
        if t < from {
            continue;
        }
        let b: Vec<f64> = (0..4)
            .map(|i| line["bbox"][i].as_f64().unwrap_or(0.0))
            .collect();
        let img = image::open(format!("{frames_dir}/f_{:04}.png", fi + 1))?.to_luma8();
        // The reader's margins around a line (0.15 and 0.35 of its height).
        let (mv, mh) = (b[3] * 0.15, b[3] * 0.35);
        let x0 = (b[0] - mh).max(0.0) as u32;
        let y0 = (b[1] - mv).max(0.0) as u32;
        let x1 = ((b[0] + b[2] + mh).ceil() as u32).min(img.width());
        let y1 = ((b[1] + b[3] + mv).ceil() as u32).min(img.height());
        if x1 <= x0 || y1 <= y0 {
            continue;
        }
        let crop = image::imageops::crop_imm(&img, x0, y0, x1 - x0, y1 - y0).to_image();
        let input = prepare_line(&crop);
        let rec = if (b[3] as f32) < SMALL_TEXT_BELOW {
            &small
        } else {
            reader.recognizer()
        };
        let (decoded, probs) = rec.recognize_with_probabilities(&input, Decoder::Greedy)?;
        let text = decoded.text();
        let lp = rec.log_probs(&probs);
        let base = rec.log_likelihood(&lp, &text).unwrap_or(f64::NAN);
        let mut scored: Vec<(f64, &String)> = phrases
            .iter()
            .filter_map(|p| Some((rec.log_likelihood(&lp, p)?, p)))
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        let want = frames
            .get(fi as usize)
            .and_then(|f| f["state"]["lines"][0].as_str())
            .unwrap_or("");
        n += 1;
        let is_status =
            text.len() <= want.len() + 4 && strsim::normalized_levenshtein(&text, want) >= 0.4;
        status_lines += usize::from(is_status);
        let ok = scored.first().is_some_and(|s| s.1 == want);
        right += usize::from(ok && is_status);
        let fmt = |i: usize| {
            scored
                .get(i)
                .map_or(String::new(), |(ll, p)| format!("{p:18} {ll:8.2}"))
        };
        println!(
            "{t:6.2} truth {want:18} read {text:22} {base:7.2} | best {} | 2nd {} {}",
            fmt(0),
            fmt(1),
            if ok { "" } else { "WRONG" }
        );
    }
    println!(
        "{n} frames; bottom line like the status word in {status_lines}; best phrase the truth's in {right} of those"
    );
    Ok(())
}
