//! The committed models against the reference outputs PyTorch saved at export time: a broken
//! export, a tract upgrade that changes results, or a model/card mismatch fails here.

use hmi_reader::{BUILD_AFTER, Decoder, LineInput, Recognizer, WARM_UP_LINES, padded_width};
use serde_json::Value;

#[test]
fn bundled_model_matches_pytorch_reference_outputs() {
    check(
        &Recognizer::bundled().unwrap(),
        include_str!("../models/crnn.reference.json"),
    );
}

#[test]
fn bundled_small_text_model_matches_pytorch_reference_outputs() {
    check(
        &Recognizer::bundled_small().unwrap(),
        include_str!("../models/crnn_small.reference.json"),
    );
}

fn check(rec: &Recognizer, reference: &str) {
    let refs: Value = serde_json::from_str(reference).unwrap();
    let list = refs["references"].as_array().unwrap();
    assert!(!list.is_empty());
    let mut padded_any = false;
    for r in list {
        let width = r["width"].as_u64().unwrap() as u32;
        let pixels: Vec<u8> = r["pixels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as u8)
            .collect();
        let input = LineInput {
            width,
            content_width: width,
            pixels,
            inverted: false,
            scale: 1.0,
        };
        let probs = rec.probabilities(&input).unwrap();
        let want: Vec<f32> = r["probs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        assert_eq!(probs.len(), want.len(), "frames × classes");
        assert_eq!(
            probs.len(),
            r["frames"].as_u64().unwrap() as usize * rec.classes()
        );
        let max_diff = probs
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(max_diff < 1e-4, "max |tract - torch| = {max_diff}");
        let text = rec.decode(&probs, Decoder::Greedy).text();
        assert_eq!(text, r["greedy"].as_str().unwrap());
        // What the reader runs: the line padded to a plan width, first with the symbolic plan,
        // then (once the recogniser has read WARM_UP_LINES lines and this width BUILD_AFTER
        // times) with a fixed-width plan.
        let padded = padded_width(width);
        padded_any |= padded > width;
        for _ in 0..(WARM_UP_LINES + 1).max(BUILD_AFTER) {
            assert_eq!(rec.recognize(&input, Decoder::Greedy).unwrap().text(), text);
        }
        let t0 = std::time::Instant::now();
        while !rec.plans().ready_widths().contains(&padded) {
            assert!(
                t0.elapsed().as_secs() < 60,
                "no plan built for width {padded}"
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let fixed = rec.recognize(&input, Decoder::Greedy).unwrap();
        assert_eq!(fixed.text(), text);
        let padded_probs = rec.padded_probabilities(&input).unwrap();
        let frames = probs.len() / rec.classes();
        assert_eq!(
            padded_probs.len(),
            (padded / rec.stride()) as usize * rec.classes()
        );
        // The padding changes what the BiLSTM sees, a little, inside the line too.
        let max_diff = probs
            .iter()
            .zip(&padded_probs[..frames * rec.classes()])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(max_diff < 0.2, "padding moved a probability by {max_diff}");
    }
    assert!(padded_any, "a reference line exercises the padding");
}
