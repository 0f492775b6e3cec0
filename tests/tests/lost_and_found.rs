//! The target leaves the view while look-alike machines stay in it (`tend sim record`'s
//! lost-and-found preset, seed 7, 8 s at 480x270): `tend track` must say Lost within 5 frames,
//! must not follow a look-alike meanwhile, and must find the target again within 10 frames of
//! its coming back. Both trackers. Before the motion gate and the exit hold-off
//! (`siamese_tracker::Motion`, `NccTracker::hold_off`) both trackers followed a look-alike
//! here for 10 frames and more. This recording is where those rules were worked out; their
//! held-out figures are in BENCHMARKS.md.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tend() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tend"))
}

fn iou(a: &[f64], b: &[f64]) -> f64 {
    let ix = (a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]);
    let iy = (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]);
    if ix <= 0.0 || iy <= 0.0 {
        return 0.0;
    }
    ix * iy / (a[2] * a[3] + b[2] * b[3] - ix * iy)
}

/// One machine in one frame: its box (None when out of view) and visible share.
struct Seen {
    target: bool,
    bbox: Option<Vec<f64>>,
    visible: f64,
}

fn render(dir: &Path) -> Vec<Vec<Seen>> {
    let run = tend()
        .args(["sim", "record", "--seed", "7", "--preset", "lost-and-found"])
        .args(["--size", "480x270", "--seconds", "8", "--format", "frames"])
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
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
                        .map(|b| b.iter().map(|v| v.as_f64().unwrap()).collect()),
                    visible: m["machine"]["visible"].as_f64().unwrap_or(0.0),
                })
                .collect()
        })
        .collect()
}

#[test]
fn a_machine_that_leaves_is_lost_not_swapped_for_a_look_alike_and_found_again() {
    let dir: PathBuf = std::env::temp_dir().join(format!("tend-lostfound-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let truth = render(&dir);
    let target = |i: usize| truth[i].iter().find(|m| m.target).unwrap();
    let gone = |i: usize| target(i).bbox.is_none() || target(i).visible < 0.05;
    let left = (1..truth.len())
        .find(|&i| gone(i))
        .expect("the target leaves");
    let back = (left..truth.len())
        .find(|&i| target(i).visible >= 0.5)
        .expect("the target comes back");
    let init = target(0).bbox.clone().unwrap();
    for kind in ["ncc", "siamrpn"] {
        let out = tend()
            .arg("track")
            .arg("--frames")
            .arg(dir.join("frames"))
            .args(["--tracker", kind, "--init"])
            .arg(format!("{},{},{},{}", init[0], init[1], init[2], init[3]))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let rows: Vec<Vec<f64>> = String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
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
                    .any(|m| !m.target && m.bbox.as_ref().is_some_and(|b| iou(&rows[i], b) > 0.3))
            })
            .collect();
        assert!(swapped.is_empty(), "{kind}: on a look-alike at {swapped:?}");
        // Found again within 10 frames of coming back.
        let refound = (back..(back + 11).min(rows.len())).any(|i| {
            !lost(i)
                && target(i)
                    .bbox
                    .as_ref()
                    .is_some_and(|b| iou(&rows[i], b) > 0.5)
        });
        assert!(
            refound,
            "{kind}: not found again within 10 frames of frame {back}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
