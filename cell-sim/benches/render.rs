//! Rendering speed of cell recordings at 1280×720 (the target: ≥ 60 frames/s on this
//! 2-core machine). Run: `cargo bench -p cell-sim --bench render`.
//!
//! There is no peer renderer to run beside it; the figure is compared with the target. CPU time
//! per frame is printed too: wall-clock figures on a shared machine swing with its load, CPU time
//! much less.

use cell_sim::{Format, Preset, RecordParams, Renderer, record};
use std::time::Instant;

/// User + system CPU seconds of this process so far (Linux `/proc/self/stat`, 100 ticks/s).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let fields: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (tick(11) + tick(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let params = RecordParams {
        seed: 5,
        preset: Preset::All,
        width: 1280,
        height: 720,
        fps: 30.0,
        seconds: 10.0,
        machines: 4,
        quality: 80,
        look_alikes: false,
        point_sampled_grid: false,
    };
    let n = params.frame_count();
    let out = std::env::temp_dir().join(format!("tend-render-bench-{}", std::process::id()));
    let mut fps = Vec::new();
    let mut cpu = Vec::new();
    for run in 0..3 {
        let (t0, c0) = (Instant::now(), cpu_seconds());
        record(&params, &out, &[Format::Avi], 2, "bench", |_, _| {}).expect("records");
        let (wall, c) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
        println!(
            "run {run}: {n} frames 1280x720 (render + JPEG + AVI) in {wall:.2} s = {:.1} frames/s, {:.1} ms CPU per frame",
            n as f64 / wall,
            1000.0 * c / n as f64
        );
        fps.push(n as f64 / wall);
        cpu.push(1000.0 * c / n as f64);
    }
    std::fs::remove_dir_all(&out).ok();
    let m = median(fps);
    let mc = median(cpu);
    println!(
        "median: {m:.1} frames/s on 2 threads ({:.2}x the 60 frames/s target); {mc:.1} ms CPU per frame (= {:.1} frames/s if both cores were free)",
        m / 60.0,
        2000.0 / mc
    );

    // Render only (no encoding), one thread: where the time goes.
    let mut r = Renderer::new(params.clone()).expect("renderer");
    let mut per = Vec::new();
    for start in (0..n).step_by(30) {
        r.prepare(start..(start + 30).min(n), 1).expect("screens");
        for i in start..(start + 30).min(n) {
            let t0 = Instant::now();
            let _ = r.render(i).expect("frame");
            per.push(t0.elapsed().as_secs_f64() * 1000.0);
        }
    }
    println!(
        "render only, 1 thread: median {:.1} ms per frame",
        median(per)
    );
}
