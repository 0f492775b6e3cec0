//! Rendering one frame of a recording and computing its ground truth.

use crate::SimError;
use crate::camera::Camera;
use crate::effects;
use crate::math::{Vec3, v3};
use crate::path::{CameraPath, Preset};
use crate::raster::{Canvas, Glass, Quad, Shade, draw_quad, projected_polygon};
use crate::scene::{SCREEN_PX, Scene};
use crate::texture::Texture;
use crate::timeline::{self, Timeline};
use crate::truth::{BoxTruth, CameraTruth, FrameTruth, MachineTruth, ScreenTruth, StateTruth};
use image::RgbImage;
use machine_state::Execution;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::sync::Arc;

/// What a recording is made of; everything else follows from these and the seed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RecordParams {
    /// Random seed: the same parameters and seed give the same recording.
    pub seed: u64,
    /// Scenario.
    pub preset: Preset,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// Frames per second.
    pub fps: f64,
    /// Length, seconds.
    pub seconds: f64,
    /// Number of machines in the row (the target among them).
    pub machines: usize,
    /// JPEG quality of the MJPEG frames (1–100).
    pub quality: u8,
    /// Every machine shares the target's livery and brand, differing only in size, model name
    /// and screen style (the distractors preset always does; other presets in 30 % of seeds).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub look_alikes: bool,
    /// Samples the screens' pixel grid at one point per camera pixel, which beats into moiré of
    /// the grid's full contrast (recordings made before cell-sim averaged the grid over each
    /// pixel, the bundled demo among them). Off: each pixel takes the mean of the grid over its
    /// footprint, as a camera's sensor does; moiré remains where the grid is about as fine as
    /// the camera's pixels.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub point_sampled_grid: bool,
}

impl RecordParams {
    /// Checks the parameters; every problem is reported at once.
    pub fn validate(&self) -> Result<(), SimError> {
        let mut bad = Vec::new();
        if !(64..=7680).contains(&self.width) || !(48..=4320).contains(&self.height) {
            bad.push(format!(
                "size {}x{} is outside 64x48..7680x4320",
                self.width, self.height
            ));
        }
        if !(self.fps.is_finite() && (1.0..=240.0).contains(&self.fps)) {
            bad.push(format!("fps {} is outside 1..240", self.fps));
        }
        if !(self.seconds.is_finite() && self.seconds > 0.0 && self.seconds <= 3600.0) {
            bad.push(format!("seconds {} is outside (0, 3600]", self.seconds));
        }
        if !(1..=8).contains(&self.machines) {
            bad.push(format!("machines {} is outside 1..8", self.machines));
        }
        if !(1..=100).contains(&self.quality) {
            bad.push(format!("quality {} is outside 1..100", self.quality));
        }
        if bad.is_empty() {
            Ok(())
        } else {
            Err(SimError::Params(bad.join("; ")))
        }
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        (self.seconds * self.fps).round().max(1.0) as usize
    }
}

/// A screen drawn for (machine, screen index).
type DrawnScreen = ((usize, usize), Arc<Texture>);

/// Slow changes of the camera over the recording: exposure, focus hunting, glare.
#[derive(Debug, Clone)]
struct CameraDrift {
    exposure_phase: f64,
    exposure_step: (f64, f64),
    hunts: Vec<(f64, f64)>,
    glare: Vec<f32>,
    grid_depth: f32,
    noise: f32,
}

/// A recording being rendered: the scene, the timelines of every machine's screen, the camera path
/// and the screens drawn so far.
pub struct Renderer {
    /// The parameters.
    pub params: RecordParams,
    /// The cell.
    pub scene: Scene,
    /// One screen timeline per machine (same order as `scene.machines`).
    pub timelines: Vec<Timeline>,
    /// The camera path.
    pub path: CameraPath,
    drift: CameraDrift,
    screen_seeds: Vec<u64>,
    screens: HashMap<(usize, usize), Arc<Texture>>,
}

impl Renderer {
    /// Builds the scene, timelines and path from the parameters.
    pub fn new(params: RecordParams) -> Result<Renderer, SimError> {
        params.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let count = params.machines;
        let target = rng.random_range(0..count);
        // The draw is made whatever the flag, so that a seed's other choices stay the same.
        let drawn = rng.random_bool(0.3);
        let similar = matches!(params.preset, Preset::Distractors) || drawn || params.look_alikes;
        let scene = Scene::build(&mut rng, count, target, similar)?;
        let path = CameraPath::new(&mut rng, &scene, params.preset, params.seconds);
        let timelines = scene
            .machines
            .iter()
            .map(|m| {
                if m.target {
                    let hold = path.reading_from.map_or(1.5, |t| t + 0.8);
                    let mut plan = vec![(Execution::Active, hold)];
                    if matches!(params.preset, Preset::All | Preset::Approach) {
                        plan.extend_from_slice(timeline::TOUR);
                        let used: f64 = plan.iter().map(|p| p.1).sum();
                        if used < params.seconds {
                            plan.extend(timeline::random_plan(
                                &mut rng,
                                2.0,
                                params.seconds - used,
                            ));
                        }
                    } else {
                        plan = timeline::random_plan(&mut rng, hold, params.seconds);
                    }
                    Timeline::build(&mut rng, m.style, &plan, params.seconds, 0.6)
                } else {
                    let first = rng.random_range(1.0..6.0);
                    let plan = timeline::random_plan(&mut rng, first, params.seconds);
                    Timeline::build(&mut rng, m.style, &plan, params.seconds, 2.5)
                }
            })
            .collect();
        let drift = CameraDrift {
            exposure_phase: rng.random_range(0.0..std::f64::consts::TAU),
            exposure_step: (
                rng.random_range(0.0..params.seconds),
                rng.random_range(-0.25..0.25),
            ),
            hunts: (0..(params.seconds / 8.0).ceil() as usize)
                .map(|_| {
                    (
                        rng.random_range(0.0..params.seconds),
                        rng.random_range(1.0..3.0),
                    )
                })
                .collect(),
            glare: (0..count).map(|_| rng.random_range(10.0..90.0)).collect(),
            grid_depth: rng.random_range(0.1..0.3),
            noise: rng.random_range(1.5..4.5),
        };
        let screen_seeds = (0..count).map(|_| rng.random()).collect();
        Ok(Renderer {
            params,
            scene,
            timelines,
            path,
            drift,
            screen_seeds,
            screens: HashMap::new(),
        })
    }

    /// Time of frame `i`, seconds.
    pub fn time_of(&self, i: usize) -> f64 {
        i as f64 / self.params.fps
    }

    /// The camera at `t` seconds.
    pub fn camera_at(&self, t: f64) -> Camera {
        let (pos, yaw, pitch, roll) = self.path.angles(t);
        Camera {
            pos: [pos.x, pos.y, pos.z],
            yaw,
            pitch,
            roll,
            hfov: 55f64.to_radians(),
            width: self.params.width,
            height: self.params.height,
        }
    }

    /// Draws the screens frames `range` need and forgets the others (so memory stays bounded on
    /// long recordings). Screens are drawn on `threads` threads.
    pub fn prepare(
        &mut self,
        range: std::ops::Range<usize>,
        threads: usize,
    ) -> Result<(), SimError> {
        let mut need: Vec<(usize, usize)> = Vec::new();
        for i in range {
            let t = self.time_of(i);
            for (m, tl) in self.timelines.iter().enumerate() {
                let key = (m, tl.screen_at(t));
                if !need.contains(&key) {
                    need.push(key);
                }
            }
        }
        self.screens.retain(|k, _| need.contains(k));
        let missing: Vec<(usize, usize)> = need
            .into_iter()
            .filter(|k| !self.screens.contains_key(k))
            .collect();
        let chunks: Vec<Vec<(usize, usize)>> = (0..threads.max(1))
            .map(|j| {
                missing
                    .iter()
                    .copied()
                    .skip(j)
                    .step_by(threads.max(1))
                    .collect()
            })
            .collect();
        let drawn: Vec<Result<Vec<DrawnScreen>, SimError>> = std::thread::scope(|s| {
            let handles: Vec<_> = chunks
                .iter()
                .map(|chunk| {
                    s.spawn(|| {
                        chunk
                            .iter()
                            .map(|&(m, idx)| {
                                self.draw_screen(m, idx).map(|t| ((m, idx), Arc::new(t)))
                            })
                            .collect::<Result<Vec<_>, _>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or(Err(SimError::Worker)))
                .collect()
        });
        for batch in drawn {
            self.screens.extend(batch?);
        }
        Ok(())
    }

    fn draw_screen(&self, m: usize, idx: usize) -> Result<Texture, SimError> {
        let machine = &self.scene.machines[m];
        let state = &self.timelines[m].screens[idx];
        // The same seed for every screen of a machine keeps its fixed parts (titles, plots) still.
        let mut rng = ChaCha8Rng::seed_from_u64(self.screen_seeds[m]);
        let screen = hmi_synth::screen::render_screen(
            machine.style,
            SCREEN_PX.0,
            SCREEN_PX.1,
            &state.content,
            &mut rng,
        )
        .map_err(|e| SimError::Screen(e.to_string()))?;
        Ok(Texture::rgb(&screen.image))
    }

    /// Renders frame `i` and its truth. [`Renderer::prepare`] must have covered `i`.
    pub fn render(&self, i: usize) -> Result<(RgbImage, FrameTruth), SimError> {
        let t = self.time_of(i);
        let cam = self.camera_at(t);
        let (w, h) = (self.params.width, self.params.height);
        // Nearest first: each pixel is drawn once (see `Canvas`).
        let mut canvas = Canvas::new(w, h);
        let person = self.person_at(t);
        if let Some((q, k)) = person {
            draw_quad(
                &mut canvas,
                &cam,
                &q,
                &self.scene.people[k],
                Shade {
                    gain: 0.9,
                    glass: None,
                },
            );
        }
        let camv = v3(cam.pos[0], cam.pos[1], cam.pos[2]);
        for (mi, m) in self.scene.machines.iter().enumerate() {
            let key = (mi, self.timelines[mi].screen_at(t));
            let tex = self.screens.get(&key).ok_or(SimError::NotPrepared(i))?;
            let sc = m.screen_centre();
            let (sw, sh) = (SCREEN_PX.0 as f32, SCREEN_PX.1 as f32);
            let glass = Glass {
                pitch: 1.6,
                grid_depth: self.drift.grid_depth,
                glare_at: (
                    sw * (0.5 - ((camv.x - sc.x) * 0.9) as f32),
                    sh * (0.3 - ((camv.y - sc.y) * 0.8) as f32),
                ),
                glare_radius: sw * 0.22,
                glare: self.drift.glare[mi],
                point_sampled: self.params.point_sampled_grid,
            };
            let lit = Shade {
                gain: 1.0,
                glass: Some(glass),
            };
            draw_quad(&mut canvas, &cam, &m.screen_quad(), tex, lit);
            draw_quad(
                &mut canvas,
                &cam,
                &m.pendant_quad(),
                m.pendant_texture(),
                Shade::PLAIN,
            );
            let state = &self.timelines[mi].screens[key.1];
            if let Some((q, tex)) = m.stack_light(state.lamp) {
                draw_quad(&mut canvas, &cam, &q, tex, Shade::PLAIN);
            }
            draw_quad(
                &mut canvas,
                &cam,
                &m.front_quad(),
                m.front_texture(),
                Shade::PLAIN,
            );
        }
        let cx = cam.pos[0];
        let mut sides: Vec<(f64, Quad, &Texture)> = self
            .scene
            .machines
            .iter()
            .filter_map(|m| {
                m.side_quad(cx)
                    .map(|q| ((q.origin.x - cx).abs(), q, m.side_texture()))
            })
            .collect();
        sides.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, q, tex) in &sides {
            draw_quad(
                &mut canvas,
                &cam,
                q,
                tex,
                Shade {
                    gain: 0.85,
                    glass: None,
                },
            );
        }
        let (fq, ft) = self.scene.floor();
        draw_quad(&mut canvas, &cam, &fq, ft, Shade::PLAIN);
        let (wq, wt) = self.scene.wall();
        draw_quad(&mut canvas, &cam, &wq, wt, Shade::PLAIN);
        for (q, tex) in self.scene.enclosure() {
            draw_quad(
                &mut canvas,
                &cam,
                &q,
                tex,
                Shade {
                    gain: 0.9,
                    glass: None,
                },
            );
        }
        let mut frame = canvas.image;
        // Camera defects.
        let (blur_dx, blur_dy) = self.motion_px(t, &cam);
        effects::motion_blur(&mut frame, blur_dx, blur_dy);
        let defocus = self.defocus_px(t, &cam);
        effects::defocus(&mut frame, defocus.round() as usize);
        let gain = self.gain_at(t);
        effects::sensor(
            &mut frame,
            gain as f32,
            0.35,
            self.drift.noise * (0.7 + 0.6 * gain as f32),
            self.params.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i as u64,
        );
        let truth = self.truth(
            i,
            t,
            &cam,
            person.as_ref(),
            (blur_dx, blur_dy),
            defocus,
            gain,
        );
        Ok((frame, truth))
    }

    fn person_at(&self, t: f64) -> Option<(Quad, usize)> {
        let walk = self
            .path
            .walks
            .iter()
            .find(|w| t >= w.start && t < w.start + w.duration)?;
        let u = (t - walk.start) / walk.duration;
        let x = walk.x.0 + (walk.x.1 - walk.x.0) * u;
        let tex = &self.scene.people[0];
        let (pw, ph) = (0.6, 1.75);
        let steps = walk.duration * 1.8;
        let k = ((u * steps * 4.0) as usize) % self.scene.people.len();
        Some((
            Quad {
                origin: v3(x - pw * 0.5, ph, walk.z),
                axis_s: v3(pw / tex.width() as f64, 0.0, 0.0),
                axis_t: v3(0.0, -ph / tex.height() as f64, 0.0),
            },
            k,
        ))
    }

    /// Image motion of the gaze point during the exposure: half a frame interval, at most
    /// 1/60 s (a camera in a lit workshop does not expose longer, whatever its frame rate).
    fn motion_px(&self, t: f64, cam: &Camera) -> (f64, f64) {
        let exposure = (0.5 / self.params.fps).min(1.0 / 60.0);
        let (_, look) = self.path.at(t);
        let later = self.camera_at(t + exposure);
        match (cam.project(look), later.project(look)) {
            (Some(a), Some(b)) => (b.0 - a.0, b.1 - a.1),
            _ => (0.0, 0.0),
        }
    }

    /// Defocus blur radius: the autofocus follows the gaze distance with a lag, and hunts now
    /// and then.
    fn defocus_px(&self, t: f64, cam: &Camera) -> f64 {
        let (pos, look) = self.path.at(t);
        let d = (look - pos).norm().max(0.2);
        let (pos_l, look_l) = self.path.at((t - 0.35).max(0.0));
        let df = (look_l - pos_l).norm().max(0.2);
        let aperture = 0.004;
        let mut r = aperture * cam.focal() * (1.0 / df - 1.0 / d).abs();
        for &(at, amp) in &self.drift.hunts {
            let k = ((t - at) / 0.25).powi(2);
            r += amp * (-k).exp();
        }
        r.min(6.0)
    }

    /// Exposure gain: a slow swing and one auto-exposure step that settles over a second.
    fn gain_at(&self, t: f64) -> f64 {
        let (at, step) = self.drift.exposure_step;
        let settle = if t >= at {
            step * (-(t - at) / 0.6).exp()
        } else {
            0.0
        };
        1.0 + 0.1 * (0.45 * t + self.drift.exposure_phase).sin() + settle
    }

    #[allow(clippy::too_many_arguments)]
    fn truth(
        &self,
        i: usize,
        t: f64,
        cam: &Camera,
        person: Option<&(Quad, usize)>,
        blur: (f64, f64),
        defocus: f64,
        gain: f64,
    ) -> FrameTruth {
        // The passer-by's plane, once per frame: image → texture, and its depth.
        let walker = person.and_then(|(q, k)| {
            let inv = cam
                .image_from_plane(q.origin, q.axis_s, q.axis_t)
                .inverse()?;
            Some((inv, cam.to_camera(q.origin).z, &self.scene.people[*k]))
        });
        let occluded = |p: Vec3| -> bool {
            let Some((inv, cz, tex)) = &walker else {
                return false;
            };
            let Some(px) = cam.project(p) else {
                return false;
            };
            let st = inv.apply(v3(px.0, px.1, 1.0));
            if st.z <= 0.0 {
                return false;
            }
            // Only when the person stands between the camera and the point.
            *cz < cam.to_camera(p).z && tex.alpha_at(st.x / st.z, st.y / st.z) > 0.5
        };
        let (w, h) = (f64::from(cam.width), f64::from(cam.height));
        let measure = |q: &Quad, tw: f64, th: f64, grid: usize| -> (Option<[f32; 4]>, f32) {
            let poly = projected_polygon(cam, &q.corners(tw, th));
            let mut seen = 0usize;
            for gy in 0..grid {
                for gx in 0..grid {
                    let p = q.origin
                        + q.axis_s * (tw * (gx as f64 + 0.5) / grid as f64)
                        + q.axis_t * (th * (gy as f64 + 0.5) / grid as f64);
                    if let Some(px) = cam.project(p)
                        && px.0 >= 0.0
                        && px.1 >= 0.0
                        && px.0 < w
                        && px.1 < h
                        && !occluded(p)
                    {
                        seen += 1;
                    }
                }
            }
            let visible = seen as f32 / (grid * grid) as f32;
            let bbox = clip_box(&poly, w, h);
            (if visible >= 0.02 { bbox } else { None }, visible)
        };
        let machines = self
            .scene
            .machines
            .iter()
            .enumerate()
            .map(|(mi, m)| {
                let fq = m.front_quad();
                let (bbox, visible) = measure(
                    &fq,
                    m.front_texture().width() as f64,
                    m.front_texture().height() as f64,
                    12,
                );
                let sq = m.screen_quad();
                let (sw, sh) = (f64::from(SCREEN_PX.0), f64::from(SCREEN_PX.1));
                let (sbbox, svisible) = measure(&sq, sw, sh, 8);
                let corners = sq
                    .corners(sw, sh)
                    .iter()
                    .map(|&p| cam.project(p).map(|(x, y)| [x as f32, y as f32]))
                    .collect::<Option<Vec<_>>>()
                    .and_then(|v| <[[f32; 2]; 4]>::try_from(v).ok());
                MachineTruth {
                    id: m.id,
                    target: m.target,
                    machine: BoxTruth { bbox, visible },
                    hmi: ScreenTruth {
                        bbox: sbbox,
                        visible: svisible,
                        corners: if svisible > 0.0 { corners } else { None },
                    },
                    execution: self.timelines[mi].execution_at(t),
                }
            })
            .collect();
        let tl = &self.timelines[self.scene.target];
        let st = &tl.screens[tl.screen_at(t)];
        let mut lines = vec![st.content.status.clone()];
        lines.extend(st.content.alarm.clone());
        if let Some(b) = &st.fields.block {
            lines.push(b.clone());
        }
        FrameTruth {
            index: i,
            time: t,
            camera: CameraTruth {
                pos: cam.pos,
                yaw: cam.yaw,
                pitch: cam.pitch,
                roll: cam.roll,
                motion_blur_px: blur.0.hypot(blur.1) as f32,
                defocus_px: defocus as f32,
                gain: gain as f32,
            },
            machines,
            state: StateTruth {
                execution: st.execution,
                fields: st.fields.clone(),
                lines,
            },
            passer_by: person.is_some(),
        }
    }
}

/// The bounding box of a polygon clipped to the frame, `[x, y, w, h]`, or `None` when nothing
/// of it is inside.
fn clip_box(poly: &[(f64, f64)], w: f64, h: f64) -> Option<[f32; 4]> {
    if poly.len() < 3 {
        return None;
    }
    let x0 = poly
        .iter()
        .map(|p| p.0)
        .fold(f64::INFINITY, f64::min)
        .max(0.0);
    let y0 = poly
        .iter()
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min)
        .max(0.0);
    let x1 = poly
        .iter()
        .map(|p| p.0)
        .fold(f64::NEG_INFINITY, f64::max)
        .min(w);
    let y1 = poly
        .iter()
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max)
        .min(h);
    (x1 - x0 >= 1.0 && y1 - y0 >= 1.0).then_some([
        x0 as f32,
        y0 as f32,
        (x1 - x0) as f32,
        (y1 - y0) as f32,
    ])
}
