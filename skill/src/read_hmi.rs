//! `tend read-hmi`: reads HMI screens or line crops from image files.

use crate::fusion::{Fuser, FusionConfig, Observation};
use crate::vocab;
use anyhow::{Context, Result, bail};
use hmi_reader::lexicon::{Lexicon, LexiconOptions};
use hmi_reader::vocab::read_fields;
use hmi_reader::{Decoder, HmiReading, ReadOptions, Reader, Recognizer, Rectify, TextLine};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of the command, as parsed by clap.
pub struct Args {
    pub images: Vec<PathBuf>,
    pub json: bool,
    pub single_line: bool,
    pub beam: Option<usize>,
    pub lexicon: Option<PathBuf>,
    pub rectify: String,
    pub quad: Option<String>,
    pub model: Option<PathBuf>,
    pub threads: usize,
    pub min_confidence: f32,
    pub controller: String,
    pub vocabulary: Option<PathBuf>,
    pub fuse: bool,
}

/// Parses `x1,y1,x2,y2,x3,y3,x4,y4` (TL, TR, BR, BL).
fn parse_quad(s: &str) -> Result<[(f32, f32); 4]> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .with_context(|| {
            format!("--quad {s:?}: expected eight numbers x1,y1,...,x4,y4 (TL, TR, BR, BL)")
        })?;
    if v.len() != 8 {
        bail!(
            "--quad {s:?}: expected eight numbers x1,y1,...,x4,y4 (TL, TR, BR, BL), got {}",
            v.len()
        );
    }
    Ok([(v[0], v[1]), (v[2], v[3]), (v[4], v[5]), (v[6], v[7])])
}

fn options(a: &Args) -> Result<ReadOptions> {
    let rectify = match (a.quad.as_deref(), a.rectify.as_str()) {
        (Some(q), _) => Rectify::Quad(parse_quad(q)?),
        (None, "auto") => Rectify::Auto,
        (None, "off") => Rectify::Off,
        (None, "on") => Rectify::On,
        (None, other) => bail!("--rectify {other:?}: use auto, on or off (or give --quad)"),
    };
    let lexicon = match &a.lexicon {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| {
                format!(
                    "reading lexicon {}: give a text file with one phrase per line",
                    p.display()
                )
            })?;
            Some(Lexicon::parse(&text, LexiconOptions::default()))
        }
        None => None,
    };
    Ok(ReadOptions {
        decoder: a.beam.map_or(Decoder::Greedy, Decoder::Beam),
        lexicon,
        rectify,
        threads: a.threads,
        min_confidence: a.min_confidence,
        vocabularies: vocab::load(&a.controller, a.vocabulary.as_deref())?,
        ..ReadOptions::default()
    })
}

/// Loads an image by its content (not its extension), naming the file in errors.
pub fn load_image(p: &Path) -> Result<image::RgbImage> {
    let bytes = std::fs::read(p).with_context(|| {
        format!(
            "{}: cannot open the file (check the path and permissions)",
            p.display()
        )
    })?;
    let Ok(format) = image::guess_format(&bytes) else {
        bail!(
            "{}: not an image (PNG, JPEG, BMP, GIF, TIFF, WebP or PNM expected)",
            p.display()
        );
    };
    let img = match image::load_from_memory_with_format(&bytes, format) {
        Ok(img) => img,
        // A picture too large to decode in memory is not a corrupt one: say which it is.
        Err(image::ImageError::Limits(e)) => {
            let size = image::ImageReader::with_format(std::io::Cursor::new(&bytes), format)
                .into_dimensions()
                .map(|(w, h)| format!(" ({w}x{h})"))
                .unwrap_or_default();
            bail!(
                "{}: the image{size} is too large to decode ({e}); scale it down or crop it to the screen",
                p.display()
            );
        }
        Err(e) => {
            return Err(anyhow::Error::new(e).context(format!(
                "{}: the image is corrupt or truncated; re-export or re-capture it",
                p.display()
            )));
        }
    };
    Ok(img.to_rgb8())
}

fn line_json(l: &TextLine) -> serde_json::Value {
    let [x, y, w, h] = l.bbox.rounded();
    let mut v = json!({
        "text": l.text,
        "confidence": (f64::from(l.confidence) * 1000.0).round() / 1000.0,
        "bbox": [x, y, w, h],
    });
    if let Some(raw) = &l.raw_text {
        v["raw_text"] = json!(raw);
    }
    v
}

/// Runs the command; returns whether every image was read.
pub fn run(a: Args) -> Result<bool> {
    if a.images.is_empty() {
        bail!("no images given: tend read-hmi [--json] [--single-line] IMAGE...");
    }
    let opts = options(&a)?;
    // A model of the user's reads every line; the bundled ones split lines by text size.
    let reader = match &a.model {
        Some(p) => Reader::new(
            Recognizer::from_file(p).with_context(|| format!("loading model {}", p.display()))?,
        ),
        None => Reader::bundled().context("loading the bundled models")?,
    };
    let mut all_ok = true;
    let cfg = FusionConfig::default();
    let problems = cfg.problems();
    if !problems.is_empty() {
        bail!("fusion settings: {}", problems.join("; "));
    }
    let mut fuser = Fuser::new(cfg);
    let mut fuser_frames = 0u64;
    for path in &a.images {
        let t0 = Instant::now();
        let result = load_image(path).and_then(|img| {
            if a.single_line {
                let lines = vec![reader.read_line(&img, &opts)?];
                let fields = read_fields(&lines, &opts.vocabularies, &opts.matching);
                Ok(HmiReading {
                    lines,
                    fields,
                    screen: None,
                    screen_carried: false,
                })
            } else {
                reader
                    .read_screen(&img, &opts)
                    .with_context(|| format!("{}: reading the screen", path.display()))
            }
        });
        let elapsed_ms = t0.elapsed().as_secs_f64() * 1000.0;
        let mut out = crate::Stdout;
        if a.fuse {
            // Images are frames at 10 readings/s; an unreadable image is an unreadable frame.
            let (frame, ts) = (fuser_frames, fuser_frames as f64 / 10.0);
            fuser_frames += 1;
            let obs = match &result {
                Ok(r) if !r.lines.is_empty() => Observation::from_fields(frame, ts, &r.fields),
                _ => Observation::unreadable(frame, ts),
            };
            if let Some(ev) = fuser.push(obs) {
                writeln!(out, "{}", json!({ "event": ev }))?;
            }
            if let Err(e) = &result {
                all_ok = false;
                eprintln!("error: {e:#}");
            }
            continue;
        }
        match result {
            Ok(reading) => {
                if a.json {
                    let mut v = json!({
                        "image": path.display().to_string(),
                        "lines": reading.lines.iter().map(line_json).collect::<Vec<_>>(),
                        "fields": vocab::fields_json(&reading.fields),
                        "gcode": vocab::gcode_json(&reading.fields),
                        "elapsed_ms": (elapsed_ms * 100.0).round() / 100.0,
                    });
                    if let Some(q) = reading.screen {
                        v["screen"] = json!(
                            q.iter()
                                .map(|p| [p.0.round(), p.1.round()])
                                .collect::<Vec<_>>()
                        );
                    }
                    writeln!(out, "{v}")?;
                } else {
                    writeln!(out, "{}:", path.display())?;
                    for l in &reading.lines {
                        let [x, y, w, h] = l.bbox.rounded();
                        writeln!(
                            out,
                            "  {:>5.3}  [{x},{y},{w},{h}]  {}",
                            l.confidence, l.text
                        )?;
                    }
                    writeln!(out, "  {}", vocab::fields_summary(&reading.fields))?;
                }
            }
            Err(e) => {
                all_ok = false;
                eprintln!("error: {e:#}");
                if a.json {
                    writeln!(
                        out,
                        "{}",
                        json!({"image": path.display().to_string(), "error": format!("{e:#}")})
                    )?;
                }
            }
        }
    }
    if a.fuse {
        writeln!(crate::Stdout, "{}", json!({ "state": fuser.state() }))?;
    }
    Ok(all_ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quads_parse_and_bad_ones_explain() {
        let q = parse_quad("0,0, 10,0,10,5,0,5").unwrap();
        assert_eq!(q[2], (10.0, 5.0));
        let e = parse_quad("1,2,3").unwrap_err().to_string();
        assert!(e.contains("eight numbers"), "{e}");
        assert!(parse_quad("a,b,c,d,e,f,g,h").is_err());
    }
}
