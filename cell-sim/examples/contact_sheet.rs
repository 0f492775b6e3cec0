//! Draws a contact sheet of rendered frames (one row per preset, four moments each) with their
//! truth boxes: `cargo run --release -p cell-sim --example contact_sheet -- docs/cell-sim-contact-sheet.jpg`.

use cell_sim::{Preset, RecordParams, Renderer};
use image::{Rgb, RgbImage, imageops};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/cell-sim-contact-sheet.jpg".into());
    let (tw, th) = (400u32, 225u32);
    let presets = [
        Preset::Approach,
        Preset::Pan,
        Preset::LostAndFound,
        Preset::Distractors,
    ];
    let moments = [0.05, 0.35, 0.6, 0.95];
    let mut sheet = RgbImage::from_pixel(
        tw * moments.len() as u32,
        th * presets.len() as u32,
        Rgb([0, 0, 0]),
    );
    for (row, preset) in presets.into_iter().enumerate() {
        let params = RecordParams {
            seed: 21 + row as u64,
            preset,
            width: 1280,
            height: 720,
            fps: 30.0,
            seconds: 12.0,
            machines: 4,
            quality: 85,
            look_alikes: false,
            point_sampled_grid: false,
        };
        let mut r = Renderer::new(params.clone())?;
        for (col, m) in moments.iter().enumerate() {
            let i = ((params.seconds * m) * params.fps) as usize;
            r.prepare(i..i + 1, 2)?;
            let (mut frame, truth) = r.render(i)?;
            // Truth boxes: the target green, its HMI cyan, distractors red.
            for mt in &truth.machines {
                let color = if mt.target {
                    Rgb([40, 230, 60])
                } else {
                    Rgb([230, 40, 40])
                };
                if let Some(b) = mt.machine.bbox {
                    outline(&mut frame, b, color);
                }
                if mt.target
                    && let Some(b) = mt.hmi.bbox
                {
                    outline(&mut frame, b, Rgb([40, 220, 230]));
                }
            }
            let thumb = imageops::resize(&frame, tw, th, imageops::FilterType::Triangle);
            imageops::replace(
                &mut sheet,
                &thumb,
                i64::from(tw) * col as i64,
                i64::from(th) * row as i64,
            );
            eprintln!("{preset} t={:.1}s {}", truth.time, truth.state.execution);
        }
    }
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 85).encode_image(&sheet)?;
    std::fs::write(&out, bytes)?;
    eprintln!("wrote {out}");
    Ok(())
}

fn outline(img: &mut RgbImage, b: [f32; 4], c: Rgb<u8>) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (x0, y0) = (b[0] as i64, b[1] as i64);
    let (x1, y1) = ((b[0] + b[2]) as i64 - 1, (b[1] + b[3]) as i64 - 1);
    for t in 0..3 {
        for x in x0..=x1 {
            for y in [y0 + t, y1 - t] {
                if (0..w).contains(&x) && (0..h).contains(&y) {
                    img.put_pixel(x as u32, y as u32, c);
                }
            }
        }
        for y in y0..=y1 {
            for x in [x0 + t, x1 - t] {
                if (0..w).contains(&x) && (0..h).contains(&y) {
                    img.put_pixel(x as u32, y as u32, c);
                }
            }
        }
    }
}
