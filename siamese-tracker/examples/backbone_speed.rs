//! Backbone feasibility bench (issue 4): per-tracked-frame cost of candidate SiamRPN graphs in tract.
//!
//! Reads the manifest written by `train/backbone_speed.py` (one line per candidate, tab-separated:
//! name, search-backbone ONNX, head ONNX, template-feature shape, template-backbone ONNX or `-`, and
//! optionally the input channels, 3 by default),
//! runs the template branch once, then times search backbone + head per frame.
//!
//! ```text
//! cargo run --release -p siamese-tracker --example backbone_speed -- /tmp/tend-speed/manifest.txt [RUNS] [WARMUP]
//! ```

use std::time::Instant;
use tract::prelude::*;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn load(path: &str, input: &[usize]) -> Res<Runnable> {
    let mut model = tract::onnx()?.load(path)?;
    let fact = input
        .iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join(",");
    model.set_input_fact(0, format!("{fact},f32").as_str())?;
    Ok(model.into_model()?.into_runnable()?)
}

fn noise(shape: &[usize], seed: u32) -> Res<Tensor> {
    let n: usize = shape.iter().product();
    let mut s = seed.wrapping_mul(2_654_435_761).max(1);
    let data: Vec<f32> = (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1u32 << 24) as f32
        })
        .collect();
    Ok(Tensor::from_slice(shape, &data)?)
}

fn median_ms(runs: usize, warmup: usize, mut f: impl FnMut() -> Res<()>) -> Res<f64> {
    for _ in 0..warmup {
        f()?;
    }
    let mut ts = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        f()?;
        ts.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ts.sort_by(f64::total_cmp);
    Ok(ts[ts.len() / 2])
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    let manifest = args
        .get(1)
        .ok_or("usage: backbone_speed MANIFEST [RUNS] [WARMUP]")?;
    let runs: usize = args.get(2).map_or(Ok(200), |s| s.parse())?;
    let warmup: usize = args.get(3).map_or(Ok(20), |s| s.parse())?;
    println!(
        "tract {} | {runs} runs after {warmup} warm-up, medians",
        tract::version()
    );
    for line in std::fs::read_to_string(manifest)?.lines() {
        let f: Vec<&str> = line.split('\t').collect();
        // An optional sixth column gives the input channels (3 by default; 1 for the shipped gray graphs).
        let (name, search, head, zshape, template, channels) = match f[..] {
            [n, s, h, z, t] => (n, s, h, z, t, 3),
            [n, s, h, z, t, c] => (n, s, h, z, t, c.parse()?),
            _ => return Err(format!("bad manifest line: {line}").into()),
        };
        let zshape: Vec<usize> = zshape
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()?;
        let s = load(search, &[1, channels, 255, 255])?;
        let x = noise(&[1, channels, 255, 255], 1)?;
        let xf = s.run([x.clone()])?.remove(0);
        let h = load(head, &zshape)?;
        let (zf, t_ms) = if template == "-" {
            (noise(&zshape, 2)?, None)
        } else {
            let t = load(template, &[1, channels, 127, 127])?;
            let z = noise(&[1, channels, 127, 127], 3)?;
            let zf = t.run([z.clone()])?.remove(0);
            let ms = median_ms(runs / 4, warmup / 4, || {
                t.run([z.clone()])?;
                Ok(())
            })?;
            (zf, Some(ms))
        };
        let mut ss = s.spawn_state()?;
        let mut hs = h.spawn_state()?;
        let frame = median_ms(runs, warmup, || {
            let xf = ss.run([x.clone()])?.remove(0);
            hs.run([zf.clone(), xf])?;
            Ok(())
        })?;
        let search_ms = median_ms(runs, warmup, || {
            ss.run([x.clone()])?;
            Ok(())
        })?;
        let head_ms = median_ms(runs, warmup, || {
            hs.run([zf.clone(), xf.clone()])?;
            Ok(())
        })?;
        println!(
            "{name:24} tract 1t  frame {frame:7.2} ms ({:6.1} fps)  search {search_ms:6.2}  head {head_ms:6.2}  template {}",
            1e3 / frame,
            t_ms.map_or("-".to_string(), |m| format!("{m:.2}")),
        );
    }
    Ok(())
}
