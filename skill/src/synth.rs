//! `tend synth-lines`: writes recogniser training or held-out data.
//!
//! Each line is drawn by `hmi-synth`, then prepared by `hmi_reader::prepare_line` exactly as the
//! reader prepares a crop, so training sees the reader's input. The shard format (read by
//! `hmi-reader/train/data.py`): the magic `TENDLN01`, then per record a little-endian `u16`
//! width, a `u16` text length, the UTF-8 text, and `32 × width` gray bytes row-major.

use anyhow::{Context, Result, bail};
use hmi_synth::{LineGenerator, Split};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Magic at the start of a shard.
pub const MAGIC: &[u8; 8] = b"TENDLN01";

/// Reads G-code lines from every `.ngc`/`.nc`/`.tap` file under the given folders.
pub fn load_corpus(dirs: &[PathBuf]) -> Result<Vec<String>> {
    let mut lines = Vec::new();
    for d in dirs {
        if !d.exists() {
            bail!(
                "G-code folder {} does not exist: pass an existing --gcode folder or none",
                d.display()
            );
        }
        walk(d, &mut lines)?;
    }
    lines.sort();
    lines.dedup();
    Ok(lines)
}

fn walk(p: &Path, out: &mut Vec<String>) -> Result<()> {
    if p.is_dir() {
        let mut entries: Vec<_> = std::fs::read_dir(p)
            .with_context(|| format!("reading folder {}", p.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for e in entries {
            walk(&e, out)?;
        }
    } else if matches!(
        p.extension().and_then(|e| e.to_str()),
        Some("ngc" | "nc" | "tap" | "NGC" | "NC")
    ) {
        let bytes = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
        for line in String::from_utf8_lossy(&bytes).lines() {
            let t = hmi_synth::text::tidy(line);
            if !t.is_empty() {
                out.push(t);
            }
        }
    }
    Ok(())
}

/// How training lines are drawn beyond their split and seed.
#[derive(Debug, Clone, Copy, Default)]
pub struct LineRecipe {
    /// Share of lines drawn at camera resolution (see `LineGenerator::with_camera_share`).
    pub camera_share: f32,
    /// Draw training lines with the extra training fonts too.
    pub extra_fonts: bool,
}

impl LineRecipe {
    fn generator<'a>(&self, corpus: &'a [String], split: Split) -> Result<LineGenerator<'a>> {
        Ok(LineGenerator::new(corpus, split)?
            .with_camera_share(self.camera_share)
            .with_extra_fonts(self.extra_fonts)?)
    }
}

/// Writes `count` samples of `split` with seed `seed` to `out` using `threads` workers.
pub fn synth_lines(
    out: &Path,
    split: Split,
    count: usize,
    seed: u64,
    corpus: &[String],
    threads: usize,
    recipe: LineRecipe,
) -> Result<()> {
    let threads = threads.max(1);
    let per = count.div_ceil(threads);
    let chunks: Vec<Vec<u8>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                s.spawn(move || -> Result<Vec<u8>> {
                    let generator = recipe.generator(corpus, split)?;
                    let mut rng = ChaCha8Rng::seed_from_u64(
                        seed.wrapping_mul(1_000_003).wrapping_add(t as u64),
                    );
                    let mut buf = Vec::new();
                    let n = per.min(count.saturating_sub(t * per));
                    for _ in 0..n {
                        let sample = generator.sample(&mut rng);
                        let gray = hmi_reader::gray::to_gray(&sample.image);
                        let input = hmi_reader::prepare_line(&gray);
                        buf.extend_from_slice(&(input.width as u16).to_le_bytes());
                        buf.extend_from_slice(&(sample.text.len() as u16).to_le_bytes());
                        buf.extend_from_slice(sample.text.as_bytes());
                        buf.extend_from_slice(&input.pixels);
                    }
                    Ok(buf)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().map_err(|_| anyhow::anyhow!("a worker panicked"))?)
            .collect::<Result<Vec<_>>>()
    })?;
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut w = BufWriter::new(file);
    w.write_all(MAGIC)?;
    for c in chunks {
        w.write_all(&c)?;
    }
    w.flush()?;
    Ok(())
}

/// Writes the first `n` samples as PNG files plus `labels.tsv` (for looking at the data).
pub fn synth_preview(
    dir: &Path,
    split: Split,
    n: usize,
    seed: u64,
    corpus: &[String],
    recipe: LineRecipe,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let generator = recipe.generator(corpus, split)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tsv = String::new();
    for i in 0..n {
        let s = generator.sample(&mut rng);
        let gray = hmi_reader::gray::to_gray(&s.image);
        let input = hmi_reader::prepare_line(&gray);
        let img = image::GrayImage::from_raw(input.width, hmi_reader::INPUT_HEIGHT, input.pixels)
            .context("prepared line has the wrong size")?;
        let name = format!("{i:05}.png");
        s.image.save(dir.join(format!("{i:05}_raw.png")))?;
        img.save(dir.join(&name))?;
        tsv.push_str(&format!("{name}\t{}\t{}\n", s.font, s.text));
    }
    std::fs::write(dir.join("labels.tsv"), tsv)?;
    Ok(())
}

/// Parses `WxH`.
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("size {s:?}: expected WxH, e.g. 1280x800"))?;
    let w: u32 = w
        .trim()
        .parse()
        .with_context(|| format!("size {s:?}: width is not a number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .with_context(|| format!("size {s:?}: height is not a number"))?;
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        bail!("size {s:?}: width and height must be between 64 and 8192");
    }
    Ok((w, h))
}

/// Draws one synthetic screen to `out` and its truth to `truth`.
pub fn synth_screen(
    out: &Path,
    truth: Option<&Path>,
    style: hmi_synth::screen::ScreenStyle,
    size: &str,
    seed: u64,
) -> Result<()> {
    let (w, h) = parse_size(size)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let content = hmi_synth::screen::ScreenContent::random(&mut rng, &[]);
    let screen = hmi_synth::screen::render_screen(style, w, h, &content, &mut rng)?;
    screen
        .image
        .save(out)
        .with_context(|| format!("writing {}", out.display()))?;
    if let Some(t) = truth {
        let lines: Vec<serde_json::Value> = screen
            .lines
            .iter()
            .map(|l| {
                serde_json::json!({
                    "text": l.text,
                    "bbox": [l.bbox.x.round(), l.bbox.y.round(), l.bbox.w.round(), l.bbox.h.round()],
                    "role": format!("{:?}", l.role).to_lowercase(),
                })
            })
            .collect();
        let v = serde_json::json!({"style": format!("{style:?}"), "seed": seed, "size": [w, h], "lines": lines});
        std::fs::write(t, serde_json::to_string_pretty(&v)?)
            .with_context(|| format!("writing {}", t.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_ones_explain() {
        assert_eq!(parse_size("1280x800").unwrap(), (1280, 800));
        assert!(parse_size("1280").unwrap_err().to_string().contains("WxH"));
        assert!(parse_size("10x10").is_err());
        assert!(parse_size("axb").is_err());
    }
}
