//! Renders small scenes and checks their ground truth: boxes inside the frame, one target, states
//! that follow the timeline, presets that do what they say, and recordings that regenerate.

use cell_sim::{AviReader, Format, Preset, RecordParams, record};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn params(preset: Preset, seed: u64) -> RecordParams {
    RecordParams {
        seed,
        preset,
        width: 320,
        height: 180,
        fps: 10.0,
        seconds: 4.0,
        machines: 3,
        quality: 80,
        look_alikes: false,
        point_sampled_grid: false,
    }
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tend-cellsim-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn render(p: &RecordParams, dir: &Path) -> Value {
    record(p, dir, &[Format::Avi], 2, "test", |_, _| {}).expect("recording renders");
    let text = std::fs::read_to_string(dir.join("truth.json")).expect("truth.json written");
    serde_json::from_str(&text).expect("truth.json is JSON")
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

/// The checks every recording's truth must pass.
fn validate(truth: &Value, p: &RecordParams) {
    let frames = truth["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), p.frame_count());
    let spans = truth["spans"].as_array().expect("spans");
    assert_eq!(f(&spans[0]["start"]), 0.0);
    assert!((f(&spans[spans.len() - 1]["end"]) - p.seconds).abs() < 1e-9);
    for w in spans.windows(2) {
        assert_eq!(
            f(&w[0]["end"]),
            f(&w[1]["start"]),
            "spans tile the recording"
        );
    }
    for (i, fr) in frames.iter().enumerate() {
        assert_eq!(fr["index"].as_u64(), Some(i as u64));
        let t = f(&fr["time"]);
        assert!((t - i as f64 / p.fps).abs() < 1e-9);
        let machines = fr["machines"].as_array().expect("machines");
        assert_eq!(machines.len(), p.machines);
        assert_eq!(machines.iter().filter(|m| m["target"] == true).count(), 1);
        for m in machines {
            for part in [&m["machine"], &m["hmi"]] {
                let vis = f(&part["visible"]);
                assert!((0.0..=1.0).contains(&vis));
                match part["bbox"].as_array() {
                    Some(b) => {
                        assert!(vis >= 0.02, "a box is given only for objects in view");
                        let (x, y, w, h) = (f(&b[0]), f(&b[1]), f(&b[2]), f(&b[3]));
                        assert!(x >= 0.0 && y >= 0.0 && w >= 1.0 && h >= 1.0);
                        assert!(
                            x + w <= f64::from(p.width) + 1e-3
                                && y + h <= f64::from(p.height) + 1e-3
                        );
                    }
                    None => assert!(vis < 0.02),
                }
            }
            if f(&m["hmi"]["visible"]) > 0.0 {
                assert!(
                    m["hmi"]["corners"].is_array(),
                    "a visible screen has its corners"
                );
            }
        }
        // The state is the one of the span holding this frame's time.
        let span = spans
            .iter()
            .find(|s| f(&s["start"]) <= t && t < f(&s["end"]))
            .expect("a span holds every frame");
        assert_eq!(fr["state"]["execution"], span["execution"], "frame {i}");
        let target = machines.iter().find(|m| m["target"] == true).unwrap();
        assert_eq!(target["execution"], span["execution"]);
    }
}

fn target_area(fr: &Value) -> f64 {
    let m = fr["machines"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["target"] == true)
        .unwrap();
    m["machine"]["bbox"]
        .as_array()
        .map_or(0.0, |b| f(&b[2]) * f(&b[3]))
}

#[test]
fn every_preset_renders_valid_truth_and_a_readable_video() {
    for (k, preset) in Preset::ALL.into_iter().enumerate() {
        let p = params(preset, 40 + k as u64);
        let dir = temp(preset.name());
        let truth = render(&p, &dir);
        validate(&truth, &p);
        assert_eq!(truth["manifest"]["params"]["seed"], 40 + k as u64);
        let mut avi = AviReader::open(&dir.join("recording.avi")).expect("avi opens");
        assert_eq!((avi.width, avi.height), (p.width, p.height));
        let mut n = 0;
        while let Some(frame) = avi.next_frame() {
            let img = frame.expect("frame decodes");
            assert_eq!(img.dimensions(), (p.width, p.height));
            n += 1;
        }
        assert_eq!(n, p.frame_count());
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn presets_do_what_they_say() {
    // Approach: from far to near, the target grows.
    let p = RecordParams {
        seconds: 6.0,
        ..params(Preset::Approach, 3)
    };
    let dir = temp("approach-grows");
    let truth = render(&p, &dir);
    let frames = truth["frames"].as_array().unwrap();
    let first = target_area(&frames[0]).max(target_area(&frames[5]));
    let last = target_area(&frames[frames.len() - 1]);
    assert!(last > 4.0 * first.max(1.0), "near {last} vs far {first}");
    std::fs::remove_dir_all(&dir).ok();

    // Lost and found: the target leaves the view and comes back; a passer-by crosses.
    let p = RecordParams {
        seconds: 8.0,
        ..params(Preset::LostAndFound, 4)
    };
    let dir = temp("lost");
    let truth = render(&p, &dir);
    let frames = truth["frames"].as_array().unwrap();
    let seen: Vec<bool> = frames.iter().map(|fr| target_area(fr) > 0.0).collect();
    let lost_at = seen
        .iter()
        .position(|s| !s)
        .expect("the target leaves the view");
    assert!(seen[0], "in view at the start");
    assert!(seen[lost_at..].iter().any(|&s| s), "and comes back");
    assert!(frames.iter().any(|fr| fr["passer_by"] == true));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_same_seed_gives_the_same_recording_and_another_seed_does_not() {
    let p = params(Preset::All, 9);
    let (a, b) = (temp("same-a"), temp("same-b"));
    let ta = render(&p, &a);
    let tb = render(&p, &b);
    assert_eq!(ta["frames"], tb["frames"]);
    assert_eq!(
        std::fs::read(a.join("recording.avi")).unwrap(),
        std::fs::read(b.join("recording.avi")).unwrap()
    );
    let c = temp("other");
    let tc = render(&params(Preset::All, 10), &c);
    assert_ne!(ta["frames"], tc["frames"]);
    for d in [a, b, c] {
        std::fs::remove_dir_all(&d).ok();
    }
}

#[test]
fn bad_parameters_are_all_reported() {
    let p = RecordParams {
        width: 10,
        fps: 0.0,
        machines: 0,
        ..params(Preset::Pan, 1)
    };
    let err = record(&p, &temp("bad"), &[Format::Avi], 1, "test", |_, _| {})
        .expect_err("rejected")
        .to_string();
    for part in ["size", "fps", "machines"] {
        assert!(err.contains(part), "{err}");
    }
}
