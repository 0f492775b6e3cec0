//! The demo recording the repository ships (`examples/recordings/demo`): small enough to bundle,
//! decodable in pure Rust, and exactly what its manifest regenerates.

use cell_sim::{AviReader, Preset, RecordParams, Renderer};
use serde_json::Value;
use std::path::PathBuf;

fn demo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/recordings/demo")
}

#[test]
fn the_bundled_demo_is_small_decodes_and_regenerates_from_its_manifest() {
    let dir = demo();
    let size: u64 = ["recording.avi", "truth.json", "manifest.json"]
        .iter()
        .map(|f| {
            std::fs::metadata(dir.join(f))
                .expect("demo file present")
                .len()
        })
        .sum();
    assert!(
        size <= 10_000_000,
        "the demo is {size} bytes, over the 10 MB budget"
    );

    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let p = &manifest["params"];
    let params = RecordParams {
        seed: p["seed"].as_u64().unwrap(),
        preset: p["preset"].as_str().unwrap().parse::<Preset>().unwrap(),
        width: p["width"].as_u64().unwrap() as u32,
        height: p["height"].as_u64().unwrap() as u32,
        fps: p["fps"].as_f64().unwrap(),
        seconds: p["seconds"].as_f64().unwrap(),
        machines: p["machines"].as_u64().unwrap() as usize,
        quality: p["quality"].as_u64().unwrap() as u8,
        look_alikes: false,
        point_sampled_grid: p["point_sampled_grid"].as_bool().unwrap_or(false),
    };

    // Every frame decodes in pure Rust.
    let mut avi = AviReader::open(&dir.join("recording.avi")).unwrap();
    assert_eq!((avi.width, avi.height), (params.width, params.height));
    let mut decoded = Vec::new();
    while let Some(f) = avi.next_frame() {
        decoded.push(f.expect("demo frame decodes"));
    }
    assert_eq!(decoded.len(), params.frame_count());
    assert_eq!(truth["frames"].as_array().unwrap().len(), decoded.len());

    // The manifest regenerates the truth, and the frames (up to JPEG rounding).
    let mut r = Renderer::new(params.clone()).unwrap();
    let frames = truth["frames"].as_array().unwrap();
    let n = params.frame_count();
    for start in (0..n).step_by(24) {
        let end = (start + 24).min(n);
        r.prepare(start..end, 2).unwrap();
        for i in start..end {
            let (img, t) = r.render(i).unwrap();
            // Through text, as the file was written (f32 fields keep their shortest form).
            let again: Value = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
            assert_eq!(again, frames[i], "truth of frame {i}");
            if i % 48 == 0 {
                let diff: f64 = img
                    .as_raw()
                    .iter()
                    .zip(decoded[i].as_raw())
                    .map(|(&a, &b)| (f64::from(a) - f64::from(b)).abs())
                    .sum::<f64>()
                    / img.as_raw().len() as f64;
                assert!(
                    diff < 6.0,
                    "frame {i} differs from its regeneration by {diff:.1} levels"
                );
            }
        }
    }
    // The manifest regenerates the state spans too, each with the state its screen shows.
    let spans = serde_json::to_value(&r.timelines[r.scene.target].spans).unwrap();
    assert_eq!(spans, truth["spans"], "the truth's spans");
    // The demo shows the states a dry run must tell apart.
    let states: Vec<&str> = truth["spans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["execution"].as_str().unwrap())
        .collect();
    for s in [
        "ACTIVE",
        "FEED_HOLD",
        "OPTIONAL_STOP",
        "ALARM",
        "EMERGENCY",
        "PROGRAM_COMPLETED",
        "READY",
    ] {
        assert!(states.contains(&s), "the demo lacks {s}: {states:?}");
    }
}
