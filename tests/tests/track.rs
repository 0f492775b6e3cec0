//! The tracker on frames the repository ships (the demo recording and its truth): `tend locate`
//! finds the set-up HMI template in a frame, `tend track` follows it, and a frame without it
//! is answered "not found". And on a rendered recording where the machine leaves the view
//! beside look-alikes: Lost, not swapped for one of them, and found again.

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

/// One machine in one frame of a rendered recording: its box (None when out of view) and
/// visible share.
struct Seen {
    target: bool,
    bbox: Option<[f64; 4]>,
    visible: f64,
}

/// Renders `tend sim record`'s `preset` (`seed`, `seconds` at 480x270) into `dir`: the
/// machines of each frame.
fn render(dir: &Path, preset: &str, seed: u32, seconds: u32) -> Vec<Vec<Seen>> {
    tend_ok(
        Command::new(env!("CARGO_BIN_EXE_tend"))
            .args([
                "sim",
                "record",
                "--seed",
                &seed.to_string(),
                "--preset",
                preset,
            ])
            .args(["--size", "480x270", "--seconds", &seconds.to_string()])
            .args(["--format", "frames", "--out"])
            .arg(dir),
    );
    let t: Value = serde_json::from_slice(&std::fs::read(dir.join("truth.json")).unwrap()).unwrap();
    t["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            f["machines"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| Seen {
                    target: m["target"] == true,
                    bbox: m["machine"]["bbox"]
                        .as_array()
                        .map(|b| [0, 1, 2, 3].map(|i| b[i].as_f64().unwrap())),
                    visible: m["machine"]["visible"].as_f64().unwrap_or(0.0),
                })
                .collect()
        })
        .collect()
}

/// `tend track --tracker kind` over the frames `render` wrote to `dir`, from `init`: one
/// `x,y,w,h,score` row a frame.
fn track_rows(dir: &Path, kind: &str, init: [f64; 4]) -> Vec<[f64; 5]> {
    tend_ok(
        Command::new(env!("CARGO_BIN_EXE_tend"))
            .arg("track")
            .arg("--frames")
            .arg(dir.join("frames"))
            .args(["--tracker", kind, "--init"])
            .arg(format!("{},{},{},{}", init[0], init[1], init[2], init[3])),
    )
    .lines()
    .map(parse)
    .collect()
}

/// The target leaves the view while look-alike machines stay in it (`tend sim record`'s
/// lost-and-found preset, seed 7, 8 s at 480x270): `tend track` must say Lost within 5 frames,
/// must not follow a look-alike meanwhile, and must find the target again within 10 frames of
/// its coming back. Both trackers. Before the motion gate and the exit hold-off
/// (`siamese_tracker::Motion`, `NccTracker::hold_off`) both trackers followed a look-alike
/// here for 10 frames and more. This recording is where those rules were worked out; their
/// held-out figures are in BENCHMARKS.md.
#[test]
fn a_machine_that_leaves_is_lost_not_swapped_for_a_look_alike_and_found_again() {
    let dir = std::env::temp_dir().join(format!("tend-lostfound-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let truth = render(&dir, "lost-and-found", 7, 8);
    let target = |i: usize| truth[i].iter().find(|m| m.target).unwrap();
    let gone = |i: usize| target(i).bbox.is_none() || target(i).visible < 0.05;
    let left = (1..truth.len())
        .find(|&i| gone(i))
        .expect("the target leaves");
    let back = (left..truth.len())
        .find(|&i| target(i).visible >= 0.5)
        .expect("the target comes back");
    let init = target(0).bbox.unwrap();
    for kind in ["ncc", "siamrpn"] {
        let rows: Vec<[f64; 4]> = track_rows(&dir, kind, init)
            .into_iter()
            .map(|r| [r[0], r[1], r[2], r[3]])
            .collect();
        assert_eq!(rows.len(), truth.len(), "{kind}");
        let lost = |i: usize| rows[i][2] <= 0.0;
        // Lost by 5 frames after the target left (or already on its way out).
        assert!(
            (left.saturating_sub(10)..=left + 5).any(lost),
            "{kind}: not lost within 5 frames of frame {left}"
        );
        // Never on a look-alike while the target is away.
        let swapped: Vec<usize> = (left..back)
            .filter(|&i| !lost(i))
            .filter(|&i| {
                truth[i]
                    .iter()
                    .any(|m| !m.target && m.bbox.is_some_and(|b| iou(rows[i], b) > 0.3))
            })
            .collect();
        assert!(swapped.is_empty(), "{kind}: on a look-alike at {swapped:?}");
        // Found again within 10 frames of coming back.
        let refound = (back..(back + 11).min(rows.len()))
            .any(|i| !lost(i) && target(i).bbox.is_some_and(|b| iou(rows[i], b) > 0.5));
        assert!(
            refound,
            "{kind}: not found again within 10 frames of frame {back}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Both trackers from the target's box in frame `from` of the recording `render` wrote to
/// `dir`: on the frames after it with less than 30 % of the machine in view (at least 100),
/// each must keep a box on the machine (IoU > 0.5) on 90 % of them, with a score no higher than
/// 0.5 (a guess, not a match).
fn assert_followed_close_up(dir: &Path, truth: &[Vec<Seen>], from: usize) {
    let truth = &truth[from..];
    // From a later frame: a copy of the frames from there on (from the first: the recording).
    let run = if from == 0 {
        dir.to_path_buf()
    } else {
        let run = dir.join(format!("from-{from}"));
        std::fs::create_dir_all(run.join("frames")).unwrap();
        let mut names: Vec<PathBuf> = std::fs::read_dir(dir.join("frames"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        names.sort();
        assert_eq!(names.len(), from + truth.len(), "one image a frame");
        for (i, p) in names[from..].iter().enumerate() {
            std::fs::copy(p, run.join("frames").join(format!("{i:06}.jpg"))).unwrap();
        }
        run
    };
    let target = |i: usize| truth[i].iter().find(|m| m.target).unwrap();
    let close: Vec<usize> = (0..truth.len())
        .filter(|&i| target(i).bbox.is_some() && target(i).visible < 0.3)
        .collect();
    assert!(close.len() >= 100, "the camera comes up to the machine");
    let init = target(0).bbox.unwrap();
    for kind in ["ncc", "siamrpn"] {
        let rows = track_rows(&run, kind, init);
        assert_eq!(rows.len(), truth.len(), "{kind}");
        let on: Vec<usize> = close
            .iter()
            .copied()
            .filter(|&i| {
                let r = rows[i];
                r[2] > 0.0 && iou([r[0], r[1], r[2], r[3]], target(i).bbox.unwrap()) > 0.5
            })
            .collect();
        assert!(
            on.len() * 10 >= close.len() * 9,
            "{kind} from frame {from}: on the machine on {} of {} close frames",
            on.len(),
            close.len()
        );
        let sure: Vec<usize> = on.iter().copied().filter(|&i| rows[i][4] > 0.5).collect();
        assert!(sure.is_empty(), "{kind}: a confident score at {sure:?}");
    }
}

/// The camera comes up to the machine until it fills the view (`tend sim record`'s approach
/// preset, seed 7, 10 s at 480x270; from frame 140 on less than 30 % of the machine is in
/// view). The machine has not gone: `tend track` must keep a box on it (the view it fills)
/// on those frames, with a score no higher than 0.5, for both trackers
/// ([`assert_followed_close_up`]). Before the close-up (`siamese_tracker::close`) the SiamRPN
/// reported Lost on all 160 of those frames and the correlation tracker kept a confident box
/// (score 1.0) on the wrong place (IoU 0) on all of them.
///
/// The same recording set up where the machine is already near (frame 100, 175x177 px): the
/// camera is at it before it has grown to twice that size. With the close-up starting only at
/// twice the set-up size and the SiamRPN's box held to the frame's size, the SiamRPN reported
/// Lost on all 160 close frames from there.
#[test]
fn a_machine_the_camera_comes_up_to_is_followed_not_lost() {
    let dir = std::env::temp_dir().join(format!("tend-approach-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let truth = render(&dir, "approach", 7, 10);
    assert_followed_close_up(&dir, &truth, 0);
    assert_followed_close_up(&dir, &truth, 100);
    let _ = std::fs::remove_dir_all(&dir);
}
