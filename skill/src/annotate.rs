//! Drawing what tend saw on a frame: the machine and HMI boxes, the lines read, the state.

use crate::hub::Snapshot;
use crate::pipeline::FrameResult;
use ab_glyph::{FontRef, PxScale};
use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_hollow_rect_mut, draw_text_mut};
use imageproc::rect::Rect as PRect;
use machine_state::Execution;
use std::sync::OnceLock;

fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| {
        hmi_synth::FONTS
            .iter()
            .find(|f| f.name == "DejaVuSansMono-Bold.ttf")
            .and_then(|f| f.font().ok())
    })
    .as_ref()
}

/// The colour of a state: green running, amber stopped or held, red alarm, grey unsure.
pub fn colour(e: Execution) -> Rgb<u8> {
    match e {
        Execution::Active => Rgb([40, 200, 60]),
        Execution::Ready | Execution::ProgramCompleted => Rgb([60, 140, 230]),
        Execution::FeedHold
        | Execution::Interrupted
        | Execution::Stopped
        | Execution::OptionalStop
        | Execution::ProgramStopped => Rgb([240, 170, 30]),
        Execution::Alarm | Execution::Emergency => Rgb([230, 40, 40]),
        Execution::Unknown | Execution::Unavailable => Rgb([150, 150, 150]),
    }
}

fn rect(img: &mut RgbImage, r: [f32; 4], c: Rgb<u8>, thick: i32) {
    for t in 0..thick {
        let x = r[0].round() as i32 - t;
        let y = r[1].round() as i32 - t;
        let w = (r[2].round() as i32 + 2 * t).max(1) as u32;
        let h = (r[3].round() as i32 + 2 * t).max(1) as u32;
        draw_hollow_rect_mut(img, PRect::at(x, y).of_size(w, h), c);
    }
}

/// Draws the boxes, the lines read and a banner with the state onto `img`.
pub fn draw(img: &mut RgbImage, r: &FrameResult, s: &Snapshot) {
    let scale = (img.width() as f32 / 864.0).max(0.6);
    let c = colour(s.state.execution);
    if let Some(m) = r.machine {
        rect(img, m.rect, Rgb([80, 160, 255]), (2.0 * scale) as i32);
    }
    if let Some(h) = r.hmi {
        rect(img, h.rect, c, (3.0 * scale) as i32);
    }
    let Some(font) = font() else { return };
    let px = 18.0 * scale;
    let banner_h = (px * 1.5) as u32;
    draw_filled_rect_mut(
        img,
        PRect::at(0, 0).of_size(img.width(), banner_h),
        Rgb([20, 20, 20]),
    );
    draw_filled_rect_mut(img, PRect::at(0, 0).of_size((px * 0.6) as u32, banner_h), c);
    let mut text = format!(
        "{}  {:>3.0}%  {}",
        s.state.execution,
        s.state.confidence * 100.0,
        match (r.phase, r.not_read) {
            (crate::hub::Phase::Search, _) => "searching for the machine",
            (_, Some(why)) => why,
            (_, None) => "reading",
        }
    );
    if let Some(p) = &s.state.fields.program {
        text.push_str(&format!("  {p}"));
    }
    if let Some(a) = s.state.fields.alarms.first() {
        text.push_str(&format!("  {} {}", a.code.as_deref().unwrap_or(""), a.text));
    }
    draw_text_mut(
        img,
        Rgb([240, 240, 240]),
        (px * 0.9) as i32,
        (px * 0.2) as i32,
        PxScale::from(px),
        font,
        &text,
    );
    // The lines read, small, at their places.
    let small = PxScale::from((11.0 * scale).max(9.0));
    for l in s.lines.iter().take(40) {
        let y = (l.bbox[1] - 12.0 * scale).max(banner_h as f32);
        draw_text_mut(
            img,
            Rgb([255, 255, 0]),
            l.bbox[0] as i32,
            y as i32,
            small,
            font,
            &l.text,
        );
    }
}

/// The image as JPEG (quality 80).
pub fn jpeg(img: &RgbImage) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 80)
        .encode_image(img)
        .context("encoding the annotated frame")?;
    Ok(out)
}
