//! The committed SiamRPN graphs against the reference outputs onnxruntime saved at export time:
//! a graph that tract loads differently, a wrong input layout or a stale card fails here.

use serde_json::Value;
use siamese_tracker::SiamRpnModel;
use std::path::Path;
use tract::prelude::*;

fn models() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/models"))
}

fn png(dir: &Path, name: &str) -> (usize, usize, Vec<f32>) {
    let img = image::open(dir.join(name)).unwrap().to_luma8();
    let (w, h) = img.dimensions();
    let v = img.as_raw().iter().map(|&p| f32::from(p) / 255.0).collect();
    (w as usize, h as usize, v)
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn close(what: &str, got: &[f32], want: &[f32], abs: f32, rel: f32) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let mut worst = 0f32;
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let d = (g - w).abs();
        assert!(
            d <= abs + rel * w.abs(),
            "{what}[{i}]: tract {g}, reference {w}"
        );
        worst = worst.max(d);
    }
    eprintln!("{what}: max abs diff {worst:.2e}");
}

#[test]
fn bundled_siamrpn_matches_the_export_time_reference_outputs() {
    check(models(), &SiamRpnModel::bundled().unwrap());
}

/// The opt-in model with the distilled search branch (`--model siamese-tracker/models/distilled`),
/// loaded from its folder as a user would.
#[test]
fn distilled_siamrpn_matches_its_export_time_reference_outputs() {
    let dir = models().join("distilled");
    check(&dir, &SiamRpnModel::load_dir(&dir).unwrap());
}

fn check(dir: &Path, model: &SiamRpnModel) {
    let text = std::fs::read_to_string(dir.join("siamrpn.reference.json")).unwrap();
    let refs: Value = serde_json::from_str(&text).unwrap();
    let tol = &refs["tolerance"];
    let abs = tol["abs"].as_f64().unwrap() as f32;
    let rel = tol["rel"].as_f64().unwrap() as f32;
    let sum_rel = tol["xf_sum_rel"].as_f64().unwrap();
    let pairs = refs["pairs"].as_array().unwrap();
    assert!(pairs.len() >= 2);
    for (k, p) in pairs.iter().enumerate() {
        let (zw, zh, z) = png(dir, p["z_png"].as_str().unwrap());
        let (xw, xh, x) = png(dir, p["x_png"].as_str().unwrap());
        assert_eq!((zw, zh, xw, xh), (127, 127, 255, 255));
        let zf = model.template_features(&z).unwrap();
        close(
            &format!("pair {k} zf"),
            zf.as_slice::<f32>().unwrap(),
            &floats(&p["zf"]["data"]),
            abs,
            rel,
        );
        // The search features by their summary, then the head on them.
        let (xf, cls, loc) = model.raw(&zf, &x).unwrap();
        let flat = xf.as_slice::<f32>().unwrap();
        let s = &p["xf_summary"];
        let sum: f64 = flat.iter().map(|&v| f64::from(v)).sum();
        let want = s["sum"].as_f64().unwrap();
        assert!(
            (sum - want).abs() <= sum_rel * want.abs().max(1.0),
            "pair {k} xf sum: tract {sum}, reference {want}"
        );
        let idx: Vec<usize> = s["indices"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        let got: Vec<f32> = idx.iter().map(|&i| flat[i]).collect();
        close(
            &format!("pair {k} xf"),
            &got,
            &floats(&s["values"]),
            abs,
            rel,
        );
        let want_cls = floats(&p["cls"]["data"]);
        close(
            &format!("pair {k} cls"),
            cls.as_slice::<f32>().unwrap(),
            &want_cls,
            abs,
            rel,
        );
        close(
            &format!("pair {k} loc"),
            loc.as_slice::<f32>().unwrap(),
            &floats(&p["loc"]["data"]),
            abs,
            rel,
        );
        // The tracker's scores are the softmax of the reference's (background, foreground).
        let (scores, _) = model.score(&zf, &x).unwrap();
        let n = scores.len();
        assert_eq!(want_cls.len(), 2 * n);
        for i in (0..n).step_by(97) {
            let want = 1.0 / (1.0 + (want_cls[i] - want_cls[n + i]).exp());
            assert!((scores[i] - want).abs() < 1e-3, "pair {k} score {i}");
        }
    }
}
