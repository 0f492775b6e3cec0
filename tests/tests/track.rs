//! The tracker on frames the repository ships (the demo recording and its truth): `tend locate`
//! finds the set-up HMI template in a frame, `tend track` follows it, and a frame without it
//! is answered "not found".

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let ix = (a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]);
    let iy = (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]);
    if ix <= 0.0 || iy <= 0.0 {
        return 0.0;
    }
    ix * iy / (a[2] * a[3] + b[2] * b[3] - ix * iy)
}

/// The target HMI's true box in each frame (None where it is out of view).
fn hmi_truth() -> Vec<Option<[f64; 4]>> {
    let t: Value = serde_json::from_slice(
        &std::fs::read(root().join("examples/recordings/demo/truth.json")).unwrap(),
    )
    .unwrap();
    t["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let m = f["machines"]
                .as_array()
                .unwrap()
                .iter()
                .find(|m| m["target"] == true)
                .unwrap();
            let b = m["hmi"]["bbox"].as_array()?;
            (m["hmi"]["visible"].as_f64()? > 0.95)
                .then(|| [0, 1, 2, 3].map(|i| b[i].as_f64().unwrap()))
        })
        .collect()
}

/// Frames `range` of the demo recording as JPEG files in `dir`.
fn frames(dir: &Path, range: std::ops::Range<usize>) {
    std::fs::create_dir_all(dir).unwrap();
    let mut r =
        cell_sim::AviReader::open(&root().join("examples/recordings/demo/recording.avi")).unwrap();
    let mut i = 0;
    while let Some(j) = r.next_jpeg() {
        if range.contains(&i) {
            std::fs::write(dir.join(format!("{i:04}.jpg")), j.unwrap()).unwrap();
        }
        i += 1;
    }
}

/// Runs the command, which must succeed; its standard output.
fn tend_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    String::from_utf8(out.stdout).unwrap()
}

fn parse(line: &str) -> [f64; 5] {
    let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
    [v[0], v[1], v[2], v[3], v[4]]
}

/// `tend track --tracker KIND` over the 60 frames in `dir` (200-259) from the true box at frame
/// 200: the IoU of each frame's box with the truth.
fn track_ious(dir: &Path, truth: &[Option<[f64; 4]>], kind: &str) -> Vec<f64> {
    let t0 = truth[200].unwrap();
    let out = tend_ok(
        Command::new(env!("CARGO_BIN_EXE_tend"))
            .arg("track")
            .arg("--frames")
            .arg(dir)
            .args(["--fps", "8", "--tracker", kind, "--init"])
            .arg(format!("{},{},{},{}", t0[0], t0[1], t0[2], t0[3])),
    );
    let lines: Vec<[f64; 5]> = out.lines().map(parse).collect();
    assert_eq!(lines.len(), 60, "{kind}");
    lines
        .iter()
        .enumerate()
        .filter_map(|(i, l)| truth[200 + i].map(|t| iou([l[0], l[1], l[2], l[3]], t)))
        .collect()
}

/// The bundled SiamRPN on frames 200-259 of the bundled recording: measured IoU 0.87 to 0.96
/// (median 0.92) on every frame, the red emergency screen at the end included.
const SIAMRPN_GOOD_IOU: f64 = 0.75;
/// Percent of the frames above it.
const SIAMRPN_GOOD_SHARE: usize = 100;

#[test]
fn locate_and_track_the_screen_on_the_bundled_recording() {
    let dir = std::env::temp_dir().join(format!("tend-track-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    frames(&dir, 200..260);
    let truth = hmi_truth();
    let template = root().join("examples/cells/demo/hmi.png");
    // Found anywhere in a frame 5 s after the one the template came from.
    let out = tend_ok(
        Command::new(env!("CARGO_BIN_EXE_tend"))
            .arg("locate")
            .arg("--template")
            .arg(&template)
            .arg(dir.join("0240.jpg")),
    );
    let b = parse(out.trim());
    let t = truth[240].unwrap();
    assert!(iou([b[0], b[1], b[2], b[3]], t) > 0.7, "{b:?} vs {t:?}");
    // Followed from the true box at frame 200 through the next 59 frames (the arm moves).
    let ious = track_ious(&dir, &truth, "ncc");
    // Measured: 58 of 60 frames above 0.7; the last two, when the screen turns red for an
    // emergency stop, lose it (the correlation tracker's known weakness: a screen whose
    // content changes wholesale).
    let good = ious.iter().filter(|v| **v > 0.6).count();
    assert!(
        good * 10 >= ious.len() * 9,
        "{good} of {}: {ious:?}",
        ious.len()
    );
    let mut sorted = ious.clone();
    sorted.sort_by(f64::total_cmp);
    assert!(sorted[sorted.len() / 2] > 0.8, "median IoU: {ious:?}");
    // The Siamese RPN from the same box: the screen all the way, through the red emergency
    // screen too (its template is never updated and its features are not the raw pixels).
    let ious = track_ious(&dir, &truth, "siamrpn");
    eprintln!("siamrpn IoU: {ious:?}");
    let good = ious.iter().filter(|v| **v > SIAMRPN_GOOD_IOU).count();
    assert!(
        good * 100 >= ious.len() * SIAMRPN_GOOD_SHARE,
        "siamrpn: {good} of {}: {ious:?}",
        ious.len()
    );
    // A frame without the screen: nothing found, a non-zero exit.
    let blank = dir.join("blank.png");
    image::RgbImage::from_pixel(320, 240, image::Rgb([90, 90, 90]))
        .save(&blank)
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tend"))
        .arg("locate")
        .arg("--template")
        .arg(&template)
        .arg(&blank)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not found"));
    std::fs::remove_dir_all(&dir).unwrap();
}
