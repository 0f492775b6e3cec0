//! `tend read-hmi` as a user runs it: the shipped example screens, JSON output, bad input.

use std::path::PathBuf;
use std::process::Command;

fn tend() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tend"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn example(name: &str) -> PathBuf {
    root().join("examples").join("screens").join(name)
}

#[test]
fn json_has_one_object_per_image_with_lines_in_image_coordinates() {
    let out = tend()
        .args(["read-hmi", "--json"])
        .arg(example("fanuc-like.png"))
        .arg(example("haas-like.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let objs: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(objs.len(), 2);
    for o in &objs {
        assert!(o["image"].as_str().unwrap().ends_with(".png"));
        assert!(o["elapsed_ms"].as_f64().unwrap() > 0.0);
        let lines = o["lines"].as_array().unwrap();
        assert!(lines.len() >= 8, "{o}");
        for l in lines {
            let b: Vec<i64> = l["bbox"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_i64().unwrap())
                .collect();
            assert!(
                b[0] >= 0 && b[1] >= 0 && b[0] + b[2] <= 1280 && b[1] + b[3] <= 800,
                "{l}"
            );
            let c = l["confidence"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&c));
        }
    }
}

#[test]
fn bad_files_are_named_and_the_others_still_read() {
    let dir = std::env::temp_dir().join(format!("tend-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = dir.join("notes.png");
    std::fs::write(&text, "this is not an image").unwrap();
    let good = std::fs::read(example("fanuc-like.png")).unwrap();
    let truncated = dir.join("truncated.png");
    std::fs::write(&truncated, &good[..good.len() / 3]).unwrap();
    let missing = dir.join("missing.png");
    // A PNG whose header says 40000 x 40000 (a decompression bomb's shape, 65 bytes): too
    // large to decode, which is not the same as corrupt.
    let huge = dir.join("huge.png");
    std::fs::write(
        &huge,
        [
            0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48,
            0x44, 0x52, 0x00, 0x00, 0x9c, 0x40, 0x00, 0x00, 0x9c, 0x40, 0x01, 0x00, 0x00, 0x00,
            0x00, 0x79, 0x77, 0x33, 0xa8, 0x00, 0x00, 0x00, 0x08, 0x49, 0x44, 0x41, 0x54, 0x78,
            0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01, 0x48, 0x06, 0x89, 0xd2, 0x00, 0x00, 0x00,
            0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82u8,
        ],
    )
    .unwrap();
    let out = tend()
        .args(["read-hmi", "--json"])
        .arg(&text)
        .arg(&truncated)
        .arg(&missing)
        .arg(&huge)
        .arg(example("fanuc-like.png"))
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "a bad file makes the exit code non-zero"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    for p in [&text, &truncated, &missing, &huge] {
        assert!(
            stderr.contains(&p.display().to_string()),
            "stderr names {}: {stderr}",
            p.display()
        );
    }
    assert!(stderr.contains("not an image"), "{stderr}");
    assert!(stderr.contains("corrupt or truncated"), "{stderr}");
    assert!(
        stderr.contains("(40000x40000) is too large to decode"),
        "{stderr}"
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let objs: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(objs.len(), 5);
    assert!(objs[..4].iter().all(|o| o["error"].is_string()));
    assert!(
        objs[4]["lines"].as_array().unwrap().len() >= 8,
        "the good image is still read"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn single_line_mode_reads_a_crop_as_one_line() {
    let img = image::open(example("fanuc-like.png")).unwrap().to_rgb8();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(example("fanuc-like.json")).unwrap())
            .unwrap();
    let line = &truth["lines"][1];
    let b: Vec<u32> = line["bbox"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as u32)
        .collect();
    let (m, mh) = (b[3] / 6, b[3] / 3);
    let crop = image::imageops::crop_imm(&img, b[0] - mh, b[1] - m, b[2] + 2 * mh, b[3] + 2 * m)
        .to_image();
    let path = std::env::temp_dir().join(format!("tend-crop-{}.png", std::process::id()));
    crop.save(&path).unwrap();
    let out = tend()
        .args(["read-hmi", "--json", "--single-line"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success());
    let o: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let lines = o["lines"].as_array().unwrap();
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0]["text"], line["text"], "{o}");
    std::fs::remove_file(&path).ok();
}

#[test]
fn wrong_options_explain_themselves() {
    let out = tend()
        .args(["read-hmi", "--quad", "1,2,3"])
        .arg(example("fanuc-like.png"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("eight numbers"));
    let out = tend()
        .args(["read-hmi", "--rectify", "sideways"])
        .arg(example("fanuc-like.png"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("auto, on or off"));
}

#[test]
fn json_has_fields_and_gcode_read_from_the_screen() {
    let out = tend()
        .args(["read-hmi", "--json"])
        .arg(example("fanuc-like.png"))
        .arg(example("haas-like.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let objs: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (fanuc, haas) = (&objs[0], &objs[1]);
    // The truth beside the images: O4654 N56866, X 416.827, F 3985, S 2210, OPERATION: JOG.
    let f = &fanuc["fields"]["values"];
    assert_eq!(f["program"], "O4654", "{fanuc}");
    assert_eq!(f["line_number"], 56866);
    assert_eq!(f["feed"], 3985.0);
    assert_eq!(f["spindle_speed"], 2210.0);
    assert_eq!(f["positions"][0]["axis"], "X");
    assert_eq!(f["positions"][0]["value"], 416.827);
    // The screens name a mode but no execution state: tend says so rather than guess.
    assert_eq!(fanuc["fields"]["execution"], "UNKNOWN");
    let h = &haas["fields"];
    assert_eq!(h["controller"], "haas");
    assert_eq!(h["values"]["controller_mode"], "MANUAL");
    assert_eq!(h["values"]["part_count"], 284);
    for s in h["sources"].as_array().unwrap() {
        let i = s["line"].as_u64().unwrap() as usize;
        assert_eq!(
            s["text"], haas["lines"][i]["text"],
            "a source names its line"
        );
    }
    let g = haas["gcode"].as_array().unwrap();
    assert!(g.len() >= 8, "{haas}");
    assert!(g.iter().any(|b| b["text"] == "N41714 T12 M6"));
    let first = &g[0]["items"][0];
    assert_eq!(
        (first["kind"].as_str(), first["letter"].as_str()),
        (Some("word"), Some("N"))
    );
}

#[test]
fn a_wrong_controller_or_vocabulary_explains_itself() {
    let out = tend()
        .args(["read-hmi", "--controller", "okuma"])
        .arg(example("fanuc-like.png"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("okuma") && err.contains("fanuc"), "{err}");
    let bad = std::env::temp_dir().join(format!("tend-vocab-{}.toml", std::process::id()));
    std::fs::write(&bad, "[vocabulary.execution]\nGOING = [\"GO\"]\n").unwrap();
    let out = tend()
        .args(["read-hmi", "--vocabulary"])
        .arg(&bad)
        .arg(example("fanuc-like.png"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&bad.display().to_string()) && err.contains("GOING"),
        "{err}"
    );
    std::fs::remove_file(&bad).ok();
}

#[test]
fn fuse_reads_images_as_frames_and_reports_changes() {
    let mut cmd = tend();
    cmd.args(["read-hmi", "--fuse"]);
    for _ in 0..9 {
        cmd.arg(example("haas-like.png"));
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let objs: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // The screen names a mode but no execution state. After four frames the mode is settled
    // (an event, still UNAVAILABLE); after eight, tend says UNKNOWN with the frames behind it.
    assert_eq!(objs.len(), 3, "{objs:?}");
    let first = &objs[0]["event"];
    assert_eq!(
        (first["seq"].as_u64(), first["state"]["execution"].as_str()),
        (Some(1), Some("UNAVAILABLE"))
    );
    assert_eq!(first["state"]["fields"]["controller_mode"], "MANUAL");
    assert_eq!(first["state"]["timestamp"], 0.3);
    let ev = &objs[1]["event"];
    assert_eq!(ev["seq"], 2);
    assert_eq!(ev["previous"], "UNAVAILABLE");
    assert_eq!(ev["state"]["execution"], "UNKNOWN");
    assert_eq!(
        ev["state"]["evidence"]["frames"].as_array().unwrap().len(),
        8
    );
    let state = &objs[2]["state"];
    assert_eq!(state["fields"]["controller_mode"], "MANUAL");
    assert_eq!(state["fields"]["part_count"], 284);
}

#[test]
fn a_reader_of_the_output_that_goes_away_ends_the_command_quietly() {
    // `tend read-hmi *.png | head -1`: the pipe closes before the results are written.
    let mut child = tend()
        .args(["read-hmi", "--json"])
        .arg(example("fanuc-like.png"))
        .arg(example("haas-like.png"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    assert!(!err.contains("Error") && !err.contains("panicked"), "{err}");
}
