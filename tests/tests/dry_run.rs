//! `tend dry-run` and `tend setup` as a user runs them: the bundled demo cell over the bundled
//! recording, compared with the recording's ground truth; setup writing a config that loads;
//! clear errors for bad configs.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tend() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tend"))
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tend-dryrun-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The truth's spans: (start, end, the state as the screen shows it).
fn spans() -> Vec<(f64, f64, String)> {
    let t: Value = serde_json::from_slice(
        &std::fs::read(root().join("examples/recordings/demo/truth.json")).unwrap(),
    )
    .unwrap();
    t["spans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["start"].as_f64().unwrap(),
                s["end"].as_f64().unwrap(),
                s["shown"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

const UNSURE: [&str; 2] = ["UNKNOWN", "UNAVAILABLE"];

#[test]
fn the_bundled_dry_run_reports_only_true_states_and_finds_most_changes() {
    let dir = temp("demo");
    let events = dir.join("events.jsonl");
    let video = dir.join("annotated.mp4");
    let readings = dir.join("readings.jsonl");
    let tracks = dir.join("tracks.jsonl");
    let run = tend()
        .current_dir(root())
        .args(["dry-run", "--json", "--events"])
        .arg(&events)
        .arg("--readings")
        .arg(&readings)
        .arg("--tracks")
        .arg(&tracks)
        .arg("--annotate")
        .arg(&video)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let out: Value = serde_json::from_slice(run.stdout.trim_ascii()).unwrap();
    // Read to its end: no source error.
    assert!(out["source_error"].is_null(), "{}", out["source_error"]);
    assert_eq!(out["frames"], 320);
    let timeline = out["timeline"].as_array().unwrap();
    let spans = spans();
    // None invented: every machine state reported was the truth at the event or during the
    // second before it (the fusion's lag).
    let mut found = Vec::new();
    for e in timeline {
        let state = e["execution"].as_str().unwrap();
        let t = e["time"].as_f64().unwrap();
        if UNSURE.contains(&state) {
            continue;
        }
        let held = spans
            .iter()
            .position(|(s, end, x)| x == state && *s <= t && *end > t - 1.5)
            .unwrap_or_else(|| panic!("{state} at {t:.2} s was never the truth then: {e}"));
        found.push(held);
    }
    // Nearly every change of the reading phase (from 20 s, where the screen is in reading
    // range) is found; BENCHMARKS.md has the latencies. Measured: 12 of 12 since the reader
    // rescores garbled status words (9 before the small-text model, 11 before the rescoring).
    found.dedup();
    let changes = spans.iter().filter(|s| s.0 >= 20.0).count();
    assert!(
        found.len() >= 11,
        "found {} of {changes} changes: {timeline:?}",
        found.len()
    );
    // The JSONL file holds the same events, numbered without gaps.
    let lines: Vec<Value> = std::fs::read_to_string(&events)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), timeline.len());
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["seq"], i as u64 + 1);
        assert_eq!(l["state"]["execution"], timeline[i]["execution"]);
    }
    // The readings file has one object per frame read (the counters' `read`), in frame order,
    // each frame's own state with the lines behind it; a frame's own state is wrong far less
    // often than it is right (fusion absorbs the rest).
    let per_frame: Vec<Value> = std::fs::read_to_string(&readings)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(
        per_frame.len() as u64,
        out["counters"]["read"].as_u64().unwrap()
    );
    let (mut right, mut wrong) = (0, 0);
    for w in per_frame.windows(2) {
        assert!(w[0]["frame"].as_u64() < w[1]["frame"].as_u64());
    }
    for r in &per_frame {
        let (t, state) = (
            r["time"].as_f64().unwrap(),
            r["execution"].as_str().unwrap(),
        );
        if state == "UNKNOWN" {
            assert!(r["unknown_because"].is_string(), "{r}");
            continue;
        }
        assert!(!r["lines"].as_array().unwrap().is_empty(), "{r}");
        let truth = spans
            .iter()
            .find(|(s, e, _)| *s <= t && *e > t)
            .map(|s| &s.2);
        if truth.is_some_and(|x| x == state) {
            right += 1;
        } else {
            wrong += 1;
        }
    }
    assert!(right >= 10 * wrong.max(1), "{right} right, {wrong} wrong");
    // A frame that showed no outline of its screen takes the corners an earlier frame found in
    // its box (the demo's screen outline is lost in most frames), and they lie in its region.
    let corners = |r: &Value| -> Option<Vec<(f64, f64)>> {
        let q = r["screen"].as_array()?;
        Some(
            q.iter()
                .filter_map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
                .collect(),
        )
    };
    let first_found = per_frame
        .iter()
        .position(|r| corners(r).is_some() && r["screen_carried"].is_null())
        .expect("no frame found its screen");
    let carried: Vec<&Value> = per_frame
        .iter()
        .filter(|r| r["screen_carried"] == true)
        .collect();
    assert!(!carried.is_empty(), "no frame carried its screen's corners");
    for r in &carried {
        assert!(
            r["frame"].as_u64() > per_frame[first_found]["frame"].as_u64(),
            "{r}"
        );
        let q = corners(r).expect("carried corners");
        let g: Vec<f64> = r["region"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|v| v.as_f64())
            .collect();
        assert_eq!(q.len(), 4);
        for (x, y) in q {
            assert!(x >= g[0] - 1.0 && x <= g[0] + g[2] + 1.0, "{r}");
            assert!(y >= g[1] - 1.0 && y <= g[1] + g[3] + 1.0, "{r}");
        }
    }
    // The tracks file has every frame, in order: a frame read had its screen tracked and no
    // reason not to read it; every other frame says why it was not read, and the reasons add
    // up to the counters.
    let per_track: Vec<Value> = std::fs::read_to_string(&tracks)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(per_track.len(), 320);
    for (i, t) in per_track.iter().enumerate() {
        assert_eq!(t["frame"], i as u64, "{t}");
        assert!(
            ["SEARCH", "TRACK"].contains(&t["phase"].as_str().unwrap()),
            "{t}"
        );
    }
    for r in &per_frame {
        let t = &per_track[r["frame"].as_u64().unwrap() as usize];
        assert!(t["not_read"].is_null(), "{t}");
        assert_eq!(t["hmi"]["rect"].as_array().map(Vec::len), Some(4), "{t}");
    }
    let reason = |why: &str| per_track.iter().filter(|t| t["not_read"] == why).count() as u64;
    let unread = per_track
        .iter()
        .filter(|t| !t["not_read"].is_null())
        .count() as u64;
    assert_eq!(unread, 320 - per_frame.len() as u64);
    assert_eq!(
        reason("screen blurred"),
        out["counters"]["skipped_blur"].as_u64().unwrap()
    );
    assert!(
        reason("screen not tracked") > 0,
        "the demo starts searching"
    );
    // A line the reader read as a vocabulary phrase keeps what it decoded beside it (at the
    // demo's distance the status word decodes garbled, as `OLE` for `IDLE`).
    let rescored: Vec<(&str, &str)> = per_frame
        .iter()
        .flat_map(|r| r["lines"].as_array().unwrap())
        .filter_map(|l| Some((l["text"].as_str()?, l["raw_text"].as_str()?)))
        .collect();
    assert!(!rescored.is_empty(), "no line kept its decoded text");
    assert!(rescored.iter().all(|(t, raw)| t != raw), "{rescored:?}");
    // The annotated video has every frame.
    let probe = tend()
        .arg("frames")
        .arg(&video)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        probe.status.success(),
        "{}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let p: Value = serde_json::from_slice(probe.stdout.trim_ascii()).unwrap();
    assert_eq!(p["frames"], 320, "{p}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn setup_writes_templates_and_a_config_that_a_dry_run_loads() {
    let dir = temp("setup");
    let rec = root().join("examples/recordings/demo/recording.avi");
    let run = tend()
        .args(["setup", "--frame"])
        .arg(&rec)
        .args(["--machine", "473,174,138,146", "--hmi", "210,110,436,271"])
        .args(["--hmi-at", "20", "--vocabulary", "haas", "--name", "cell-7"])
        .arg("--source")
        .arg(&rec)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let cfg = std::fs::read_to_string(dir.join("cell.toml")).unwrap();
    assert!(cfg.contains("name = \"cell-7\""), "{cfg}");
    let hmi = image_size(&dir.join("hmi.png"));
    assert_eq!(hmi, (436, 271));
    assert_eq!(image_size(&dir.join("machine.png")), (138, 146));
    // The machine beside it has the same livery: it is kept as a look-alike, the size of the
    // machine's box, not overlapping it.
    assert!(
        cfg.contains("machine_look_alikes = [\"machine_look_alike_1.png\"]"),
        "{cfg}"
    );
    let (w, h) = image_size(&dir.join("machine_look_alike_1.png"));
    assert!(
        (110..=175).contains(&w) && (115..=185).contains(&h),
        "{w}x{h}"
    );
    // The config loads with it and a dry run (the newest frame read, for speed) goes through.
    let dry = tend()
        .args(["dry-run", "--latest", "--json", "--config"])
        .arg(dir.join("cell.toml"))
        .output()
        .unwrap();
    assert!(
        dry.status.success(),
        "{}",
        String::from_utf8_lossy(&dry.stderr)
    );
    // A look-alike file that went missing is named in the config error.
    std::fs::remove_file(dir.join("machine_look_alike_1.png")).unwrap();
    let gone = tend()
        .args(["dry-run", "--json", "--config"])
        .arg(dir.join("cell.toml"))
        .output()
        .unwrap();
    assert!(!gone.status.success());
    let err = String::from_utf8_lossy(&gone.stderr);
    assert!(
        err.contains("machine_look_alikes") && err.contains("machine_look_alike_1.png"),
        "{err}"
    );
    // A setup that must be refused: its stderr.
    let refused = |args: &[&str], out: &Path| -> String {
        let run = tend()
            .args(["setup", "--frame"])
            .arg(&rec)
            .args(args)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(!run.status.success(), "{args:?} was accepted");
        String::from_utf8_lossy(&run.stderr).into_owned()
    };
    // A box outside the frame is refused with the frame's size.
    let err = refused(
        &["--machine", "800,400,200,200", "--hmi", "1,1,10,10"],
        &dir.join("bad"),
    );
    assert!(
        err.contains("--machine") && err.contains("864x486"),
        "{err}"
    );
    // A name the config would refuse is refused before any file is written.
    let err = refused(
        &[
            "--machine",
            "10,10,50,50",
            "--hmi",
            "1,1,10,10",
            "--name",
            "cell 7",
        ],
        &dir.join("named"),
    );
    assert!(err.contains("--name \"cell 7\": use letters"), "{err}");
    assert!(
        !dir.join("named").exists(),
        "setup wrote files for a config it refused"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn image_size(p: &Path) -> (u32, u32) {
    // PNG: width and height are the big-endian words at bytes 16..24.
    let b = std::fs::read(p).unwrap();
    (
        u32::from_be_bytes(b[16..20].try_into().unwrap()),
        u32::from_be_bytes(b[20..24].try_into().unwrap()),
    )
}

#[test]
fn a_wrong_config_lists_every_problem() {
    let dir = temp("badcfg");
    let cfg = dir.join("cell.toml");
    std::fs::write(
        &cfg,
        "[cell]\nname = \"a b\"\n[templates]\nmachine = \"m.png\"\nhmi = \"h.png\"\n[fusion]\nmin_votes = 50\n[reader]\ncontroller = \"okuma\"\n[mqtt]\nurl = \"http//broker\"\n",
    )
    .unwrap();
    // A dry run the config must make fail: its stderr.
    let refused = || -> String {
        let run = tend()
            .args(["dry-run", "--config"])
            .arg(&cfg)
            .output()
            .unwrap();
        assert!(!run.status.success());
        String::from_utf8_lossy(&run.stderr).into_owned()
    };
    let err = refused();
    for needle in [
        "name = \"a b\"",
        "m.png does not exist",
        "h.png does not exist",
        "min_votes = 50",
        "okuma",
        // The service's tables in the same list, though a dry run uses none of them.
        "mqtt.url = \"http//broker\"",
    ] {
        assert!(err.contains(needle), "{needle:?} not in {err}");
    }
    // The service's tables are checked by a dry run too, before the cell goes live.
    let demo = root().join("examples/cells/demo");
    let mut text = std::fs::read_to_string(demo.join("cell.toml")).unwrap();
    text = text.replace(
        "../../recordings/",
        &format!("{}/", root().join("examples/recordings").display()),
    );
    for png in ["machine.png", "hmi.png", "machine_look_alike_1.png"] {
        std::fs::copy(demo.join(png), dir.join(png)).unwrap();
    }
    text.push_str(
        "[serve]\nlisten = \"localhost\"\n[mqtt]\nurl = \"http//broker\"\n[webhook]\nurl = \"https://x\"\n",
    );
    std::fs::write(&cfg, text).unwrap();
    let err = refused();
    assert!(
        err.contains("[serve] listen = \"localhost\": use IP:PORT")
            && err.contains("mqtt.url = \"http//broker\"")
            && err.contains("[webhook]: unknown field `url`"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_that_meets_trouble_reports_what_it_read_and_fails() {
    // A recording cut short, a video ffmpeg will not write and a file the disk refuses: the
    // run reports everything read before the cut, and fails naming each.
    let dir = temp("cut");
    let bytes = std::fs::read(root().join("examples/recordings/demo/recording.avi")).unwrap();
    // Three quarters of the file: the cut falls inside frame 239 (29.75 s), after the feed
    // hold, the optional stop and the alarm.
    let cut = dir.join("cut.avi");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).unwrap();
    let events = dir.join("events.jsonl");
    // Linux's /dev/full refuses every write as a full disk does.
    let full = Path::new("/dev/full").exists();
    // A video ffmpeg will not write (no format for the name): the run goes on without it.
    let video = dir.join("annotated.notavideo");
    let run = tend()
        .current_dir(root())
        .arg("dry-run")
        .arg(&cut)
        .arg("--annotate")
        .arg(&video)
        .args(if full {
            &["--readings", "/dev/full"][..]
        } else {
            &[][..]
        })
        .args([
            "--config",
            "examples/cells/demo/cell.toml",
            "--json",
            "--events",
        ])
        .arg(&events)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success(),
        "a cut recording must not pass as read whole"
    );
    assert!(
        err.contains("cut.avi")
            && err.contains("cut short")
            && err.contains("the run stopped there"),
        "{err}"
    );
    assert!(
        err.contains("--annotate") && err.contains("the run goes on without the video"),
        "{err}"
    );
    assert!(
        !full || err.contains("--readings /dev/full: cannot write"),
        "{err}"
    );
    let out: Value = serde_json::from_slice(run.stdout.trim_ascii()).unwrap();
    let frames = out["frames"].as_u64().unwrap();
    assert!((200..320).contains(&frames), "{frames}");
    assert!(out["source_error"].as_str().unwrap().contains("cut short"));
    // What was read before the cut is reported, in the timeline and in the events file.
    let timeline: Vec<&str> = out["timeline"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["execution"].as_str().unwrap())
        .collect();
    for state in ["FEED_HOLD", "OPTIONAL_STOP", "ALARM"] {
        assert!(timeline.contains(&state), "{state} missing: {timeline:?}");
    }
    // Nothing is seen after the cut: the state ends UNAVAILABLE, not held at the last one.
    assert_eq!(timeline.last(), Some(&"UNAVAILABLE"), "{timeline:?}");
    let written = std::fs::read_to_string(&events).unwrap();
    assert_eq!(written.lines().count(), timeline.len());
    // A video into a folder that does not exist is refused before the run.
    let run = tend()
        .current_dir(root())
        .args(["dry-run", "--annotate"])
        .arg(dir.join("no/such/folder/a.mp4"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("--annotate") && err.contains("does not exist"),
        "{err}"
    );
    assert!(run.stdout.is_empty(), "nothing was run");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_example_cell_config_is_valid_but_for_its_templates() {
    // deploy/cells/lathe-3.toml shows every table: each must load as written. Its templates
    // are the integrator's to take with `tend setup`, so they are the only problems.
    let run = tend()
        .current_dir(root())
        .args(["dry-run", "--config", "deploy/cells/lathe-3.toml"])
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    let problems: Vec<&str> = err.lines().filter(|l| l.starts_with("  - ")).collect();
    assert_eq!(problems.len(), 2, "{err}");
    assert!(
        problems.iter().all(|p| p.starts_with("  - [templates]")),
        "{err}"
    );
}
