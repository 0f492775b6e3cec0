use hmi_reader::*;
use serde_json::Value;

fn ll(probs: &[f32], classes: usize, label: &[usize]) -> f64 {
    let t_n = probs.len() / classes;
    let s_n = 2 * label.len() + 1;
    let ext: Vec<usize> = (0..s_n)
        .map(|s| if s % 2 == 0 { 0 } else { label[s / 2] })
        .collect();
    let lp = |t: usize, c: usize| (probs[t * classes + c].max(1e-30) as f64).ln();
    let lse = |a: f64, b: f64| {
        if a == f64::NEG_INFINITY {
            b
        } else if b == f64::NEG_INFINITY {
            a
        } else {
            a.max(b) + (-(a - b).abs()).exp().ln_1p()
        }
    };
    let mut alpha = vec![f64::NEG_INFINITY; s_n];
    alpha[0] = lp(0, 0);
    if s_n > 1 {
        alpha[1] = lp(0, ext[1]);
    }
    for t in 1..t_n {
        let mut next = vec![f64::NEG_INFINITY; s_n];
        for s in 0..s_n {
            let mut a = alpha[s];
            if s >= 1 {
                a = lse(a, alpha[s - 1]);
            }
            if s >= 2 && ext[s] != 0 && ext[s] != ext[s - 2] {
                a = lse(a, alpha[s - 2]);
            }
            next[s] = a + lp(t, ext[s]);
        }
        alpha = next;
    }
    if s_n > 1 {
        lse(alpha[s_n - 1], alpha[s_n - 2])
    } else {
        alpha[0]
    }
}

fn main() {
    let reader = Reader::bundled().unwrap();
    let small = Recognizer::bundled_small().unwrap();
    let big = reader.recognizer();
    let truth: Value = serde_json::from_str(
        &std::fs::read_to_string("examples/recordings/demo/truth.json").unwrap(),
    )
    .unwrap();
    let frames = truth["frames"].as_array().unwrap();
    let cands = [
        "RUNNING",
        "IDLE",
        "ALARM",
        "EMERGENCY STOP",
        "PROGRAM END M30",
        "FEED HOLD",
        "M01 OPTIONAL STOP",
    ];
    let enc = |s: &str| {
        s.chars()
            .map(|c| ALPHABET.find(c).unwrap() + 1)
            .collect::<Vec<_>>()
    };
    let (mut right, mut n) = (0, 0);
    for l in std::fs::read_to_string("/work/scratch/readings.jsonl")
        .unwrap()
        .lines()
    {
        let r: Value = serde_json::from_str(l).unwrap();
        let t = r["time"].as_f64().unwrap();
        if t < 19.0 {
            continue;
        }
        let fi = r["frame"].as_u64().unwrap() as usize;
        let lines = r["lines"].as_array().unwrap();
        let Some(line) = lines.iter().max_by(|a, b| {
            let f = |v: &Value| v["bbox"][1].as_f64().unwrap() + v["bbox"][3].as_f64().unwrap();
            f(a).total_cmp(&f(b))
        }) else {
            continue;
        };
        let b: Vec<f64> = (0..4).map(|i| line["bbox"][i].as_f64().unwrap()).collect();
        let img = image::open(format!("/work/scratch/frames/f_{:04}.png", fi + 1))
            .unwrap()
            .to_luma8();
        let (mv, mh) = (b[3] * 0.15, b[3] * 0.35);
        let x0 = (b[0] - mh).max(0.0) as u32;
        let y0 = (b[1] - mv).max(0.0) as u32;
        let x1 = ((b[0] + b[2] + mh).ceil() as u32).min(img.width());
        let y1 = ((b[1] + b[3] + mv).ceil() as u32).min(img.height());
        let crop = image::imageops::crop_imm(&img, x0, y0, x1 - x0, y1 - y0).to_image();
        let input = prepare_line(&crop);
        let rec = if b[3] < 8.0 { &small } else { big };
        let probs = rec.probabilities(&input).unwrap();
        let k = rec.classes();
        let greedy = rec.decode(&probs, Decoder::Greedy).text();
        let lg = ll(&probs, k, &enc(&greedy));
        let mut sc: Vec<(f64, &str)> = cands.iter().map(|c| (ll(&probs, k, &enc(c)), *c)).collect();
        sc.sort_by(|a, b| b.0.total_cmp(&a.0));
        let tt = frames[fi]["state"]["lines"][0].as_str().unwrap_or("");
        n += 1;
        if sc[0].1 == tt {
            right += 1;
        }
        println!(
            "{t:6.2} truth {tt:18} read {greedy:18} ll {lg:7.2} | best {:18} {:7.2} 2nd {:18} {:7.2} {}",
            sc[0].1,
            sc[0].0,
            sc[1].1,
            sc[1].0,
            if sc[0].1 == tt { "" } else { "WRONG" }
        );
    }
    println!("best candidate = truth in {right} of {n}");
}
