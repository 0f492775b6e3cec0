//! The committed models against the reference outputs PyTorch saved at export time: a broken
//! export, a tract upgrade that changes results, or a model/card mismatch fails here.

use hmi_reader::{Decoder, LineInput, Recognizer};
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
    }
}
