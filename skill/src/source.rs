//! Frame sources: image folders, MJPEG AVI recordings (pure Rust) and any video the `ffmpeg`
//! command reads, behind one trait. Every error names the input and what to do about it.

use crate::pixels::{Matrix, Pixels, Yuv420};
use anyhow::{Context, Result, anyhow, bail};
use image::RgbImage;
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::Arc;

/// One frame: its index from 0, its time in seconds from the start, its pixels (shared, so
/// that the reader thread can cut the screen out of the frame without a copy).
pub struct Frame {
    pub index: u64,
    pub timestamp: f64,
    pub pixels: Pixels,
}

impl Frame {
    pub fn new(index: u64, timestamp: f64, image: RgbImage) -> Self {
        Frame {
            index,
            timestamp,
            pixels: Pixels::Rgb(Arc::new(image)),
        }
    }
}

/// Something that yields frames in order.
pub trait FrameSource: Send {
    /// The next frame, `None` after the last. An error for one frame (a corrupt image in a
    /// folder) does not end a folder; for a video stream it does.
    fn next_frame(&mut self) -> Option<Result<Frame>>;
    /// Frames per second, when the source knows it.
    fn fps(&self) -> Option<f64>;
    /// Number of frames, when the source knows it in advance.
    fn len_hint(&self) -> Option<usize>;
    /// What it reads (for messages).
    fn describe(&self) -> String;
}

/// A recording fed at its own pace: each frame is handed over no sooner than its time after
/// the first frame's, counted from when the first frame was handed over, as a live camera
/// would deliver it. (When the consumer is slower than real time it is not waited for; frames
/// are never dropped.)
pub struct Paced {
    inner: Box<dyn FrameSource>,
    /// When the first frame was handed over, and its timestamp.
    started: Option<(std::time::Instant, f64)>,
    stop: Option<Arc<std::sync::atomic::AtomicBool>>,
}

impl Paced {
    pub fn new(inner: Box<dyn FrameSource>) -> Self {
        Paced {
            inner,
            started: None,
            stop: None,
        }
    }

    /// Ends the recording early once `stop` is set (a service shutting down).
    pub fn stop_on(mut self, stop: Arc<std::sync::atomic::AtomicBool>) -> Self {
        self.stop = Some(stop);
        self
    }
}

impl FrameSource for Paced {
    fn next_frame(&mut self) -> Option<Result<Frame>> {
        if self
            .stop
            .as_ref()
            .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
        {
            return None;
        }
        let frame = self.inner.next_frame()?;
        if let Ok(f) = &frame {
            let (at, first) = *self
                .started
                .get_or_insert_with(|| (std::time::Instant::now(), f.timestamp));
            let due = at + std::time::Duration::from_secs_f64((f.timestamp - first).max(0.0));
            let now = std::time::Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        Some(frame)
    }
    fn fps(&self) -> Option<f64> {
        self.inner.fps()
    }
    fn len_hint(&self) -> Option<usize> {
        self.inner.len_hint()
    }
    fn describe(&self) -> String {
        format!("{} (at its own pace)", self.inner.describe())
    }
}

/// Opens a folder of images, an MJPEG AVI, or (through ffmpeg) any other video. `fps` is the
/// rate of an image folder (default 30).
pub fn open(path: &Path, fps: Option<f64>) -> Result<Box<dyn FrameSource>> {
    if !path.exists() {
        bail!(
            "{} does not exist: give a folder of images or a video file",
            path.display()
        );
    }
    if path.is_dir() {
        return Ok(Box::new(ImageFolder::open(path, fps.unwrap_or(30.0))?));
    }
    let is_avi = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("avi"));
    if is_avi {
        match cell_sim::AviReader::open(path) {
            Ok(r) => {
                return Ok(Box::new(Avi {
                    reader: r,
                    index: 0,
                }));
            }
            // Not MJPEG (or damaged headers): ffmpeg may still read it.
            Err(e) if ffmpeg_available() => {
                eprintln!("{e}; trying ffmpeg");
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(Box::new(Ffmpeg::open(path)?))
}

/// File name extensions read as images.
pub const IMAGE_EXTENSIONS: &[&str] = &[
    "png", "jpg", "jpeg", "bmp", "tif", "tiff", "webp", "pnm", "ppm",
];

/// Image files of a folder, sorted by name.
pub struct ImageFolder {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
    fps: f64,
}

impl ImageFolder {
    fn open(dir: &Path, fps: f64) -> Result<ImageFolder> {
        if !(fps.is_finite() && fps > 0.0) {
            bail!("--fps {fps}: give a positive frame rate for the image folder");
        }
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading the folder {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.is_file()
                    && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                    })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            bail!(
                "{} holds no images ({}): give a folder of frames or a video file",
                dir.display(),
                IMAGE_EXTENSIONS.join(", ")
            );
        }
        Ok(ImageFolder {
            dir: dir.to_path_buf(),
            files,
            next: 0,
            fps,
        })
    }
}

impl FrameSource for ImageFolder {
    fn next_frame(&mut self) -> Option<Result<Frame>> {
        let path = self.files.get(self.next)?.clone();
        let index = self.next as u64;
        self.next += 1;
        Some(
            image::open(&path)
                .map(|i| Frame::new(index, index as f64 / self.fps, i.to_rgb8()))
                .map_err(|e| {
                    // A picture too large to decode is not a corrupt one: say its size.
                    let size = matches!(e, image::ImageError::Limits(_))
                        .then(|| image::image_dimensions(&path).ok())
                        .flatten();
                    match size {
                        Some((w, h)) => anyhow!(
                            "{} (frame {index}) is {w}x{h}, too large to decode ({e}); scale it down or remove the file",
                            path.display()
                        ),
                        None => anyhow!(
                            "{} (frame {index}) could not be decoded: {e}; replace or remove the file",
                            path.display()
                        ),
                    }
                }),
        )
    }
    fn fps(&self) -> Option<f64> {
        Some(self.fps)
    }
    fn len_hint(&self) -> Option<usize> {
        Some(self.files.len())
    }
    fn describe(&self) -> String {
        format!("{} ({} images)", self.dir.display(), self.files.len())
    }
}

/// An MJPEG AVI, decoded in pure Rust.
struct Avi {
    reader: cell_sim::AviReader,
    index: u64,
}

impl FrameSource for Avi {
    fn next_frame(&mut self) -> Option<Result<Frame>> {
        let r = self.reader.next_frame()?;
        let index = self.index;
        self.index += 1;
        let fps = self.reader.fps.max(1e-9);
        Some(
            r.map(|image| Frame::new(index, index as f64 / fps, image))
                .map_err(anyhow::Error::from),
        )
    }
    fn fps(&self) -> Option<f64> {
        (self.reader.fps > 0.0).then_some(self.reader.fps)
    }
    fn len_hint(&self) -> Option<usize> {
        (self.reader.frames > 0).then_some(self.reader.frames as usize)
    }
    fn describe(&self) -> String {
        format!(
            "MJPEG AVI {}x{} at {:.2} frames/s",
            self.reader.width, self.reader.height, self.reader.fps
        )
    }
}

fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Any video ffmpeg reads, decoded by the `ffmpeg` command into raw frames through a pipe:
/// YUV 4:2:0 as decoded when the stream is limited-range `yuv420p` (most H.264 and H.265;
/// half the bytes of RGB, and no conversion but where colour is needed), RGB otherwise.
pub(crate) struct Ffmpeg {
    /// What it reads, as messages name it (a file's path; a camera's URL without its password).
    name: String,
    child: Child,
    out: ChildStdout,
    width: u32,
    height: u32,
    /// The matrix of frames piped as YUV; `None`: they come as RGB.
    yuv: Option<Matrix>,
    fps: f64,
    index: u64,
    done: bool,
    /// A live source: ffmpeg's last complaint (why the stream ended), read off its stderr.
    complaint: Option<std::thread::JoinHandle<String>>,
}

/// The last line ffmpeg wrote on stderr, without the input's name it starts with, and with
/// `input` shown as `name` elsewhere (so that a camera's password stays out of messages).
fn complaint(stderr: &str, input: &str, name: &str) -> String {
    let line = stderr
        .lines()
        .map(str::trim)
        .rfind(|l| !l.is_empty() && !l.starts_with("Last message repeated"))
        .unwrap_or("");
    // `[tcp @ 0x55d0c8a3e940] ...`: the component is noise to an operator.
    let line = match line.split_once("] ") {
        Some((tag, rest)) if tag.starts_with('[') && tag.contains(" @ ") => rest,
        _ => line,
    };
    let line = line
        .strip_prefix(input)
        .map_or(line, |l| l.trim_start_matches(':').trim_start());
    line.replace(input, name)
}

/// What ffprobe says of a video stream (`-of default=noprint_wrappers=1`: `key=value` lines).
#[derive(Debug, Default, PartialEq)]
struct Probed {
    /// `None` when ffprobe could not learn it (no frame came), or said 0.
    width: Option<u32>,
    height: Option<u32>,
    /// Frames per second (0 when unknown).
    fps: f64,
    pix_fmt: String,
    color_space: String,
    color_range: String,
}

impl Probed {
    fn parse(text: &str) -> Probed {
        let mut p = Probed::default();
        for (key, value) in text.lines().filter_map(|l| l.trim().split_once('=')) {
            match key {
                "width" => p.width = value.parse().ok().filter(|&w| w > 0),
                "height" => p.height = value.parse().ok().filter(|&h| h > 0),
                "avg_frame_rate" => {
                    p.fps = match value.split_once('/') {
                        Some((n, d)) => {
                            n.parse::<f64>().unwrap_or(0.0) / d.parse::<f64>().unwrap_or(1.0)
                        }
                        None => value.parse().unwrap_or(0.0),
                    }
                }
                "pix_fmt" => p.pix_fmt = value.to_string(),
                "color_space" => p.color_space = value.to_string(),
                "color_range" => p.color_range = value.to_string(),
                _ => {}
            }
        }
        p
    }

    /// The matrix to convert the stream with when it may be piped as decoded: planar 4:2:0
    /// in limited range (full-range `yuvj420p`, MJPEG's, and every other layout come as RGB).
    fn yuv(&self) -> Option<Matrix> {
        (self.pix_fmt == "yuv420p" && self.color_range != "pc")
            .then(|| Matrix::of_color_space(&self.color_space))
    }
}

impl Ffmpeg {
    fn open(path: &Path) -> Result<Ffmpeg> {
        Self::start(path.as_os_str(), &path.display().to_string(), &[], false)
    }

    /// A live stream or device: `input` is what ffmpeg opens (a URL, a device), `name` how
    /// messages show it, `before` its input options (`-f v4l2`, `-rtsp_transport tcp`, a
    /// timeout). Errors name the camera and say what to check; when the stream ends, the end
    /// is an error carrying ffmpeg's reason (a timeout, a refused connection) if it gave one.
    pub(crate) fn open_live(input: &str, name: &str, before: &[&str]) -> Result<Ffmpeg> {
        Self::start(std::ffi::OsStr::new(input), name, before, true)
    }

    fn start(input: &std::ffi::OsStr, name: &str, before: &[&str], live: bool) -> Result<Ffmpeg> {
        let input_text = input.to_string_lossy();
        let probe = Command::new("ffprobe")
            .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
            .args(["stream=width,height,avg_frame_rate,pix_fmt,color_space,color_range"])
            .args(["-of", "default=noprint_wrappers=1"])
            .args(before)
            .arg(input)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| {
                if live {
                    anyhow!(
                        "camera {name}: reading it needs ffmpeg ({e}); install it (apt install ffmpeg)"
                    )
                } else {
                    anyhow!(
                        "{name}: reading this video needs ffmpeg ({e}); install it (apt install ffmpeg) or give an MJPEG .avi or a folder of images"
                    )
                }
            })?;
        let text = String::from_utf8_lossy(&probe.stdout);
        let stream = Probed::parse(&text);
        let (width, height, fps) = (stream.width, stream.height, stream.fps);
        // A stream whose size ffprobe could not learn (no frame came) reads as 0x0.
        let (Some(width), Some(height)) = (width.filter(|&w| w > 0), height.filter(|&h| h > 0))
        else {
            let stderr = String::from_utf8_lossy(&probe.stderr);
            if live {
                let why = complaint(&stderr, &input_text, name);
                let why = if why.is_empty() {
                    // ffprobe gave up on a camera that answered but sent no frame in time.
                    "it sent no frame".to_string()
                } else {
                    why
                };
                bail!(
                    "camera {name}: no video ({why}); check the address, port, stream path and credentials, and that the camera is on"
                );
            }
            bail!(
                "{name} is not a video ffmpeg can read ({}); check the file or convert it",
                stderr.trim()
            );
        };
        let yuv = stream.yuv();
        let mut child = Command::new("ffmpeg")
            .args(["-v", "error"])
            .args(before)
            .arg("-i")
            .arg(input)
            .args(["-f", "rawvideo", "-pix_fmt"])
            .arg(if yuv.is_some() { "yuv420p" } else { "rgb24" })
            .arg("-")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(if live { Stdio::piped() } else { Stdio::null() })
            .spawn()
            .with_context(|| format!("starting ffmpeg for {name}"))?;
        let out = child
            .stdout
            .take()
            .ok_or_else(|| anyhow!("ffmpeg started without an output pipe"))?;
        // Drained all along (a full pipe would stall ffmpeg); the last line says why it ended.
        let complaint = child.stderr.take().map(|err| {
            let (input, name) = (input_text.to_string(), name.to_string());
            std::thread::spawn(move || {
                // The last few lines: `complaint` picks the one that says why (it skips the
                // blank ones and "Last message repeated").
                let mut tail = std::collections::VecDeque::with_capacity(8);
                for line in std::io::BufReader::new(err).lines().map_while(|l| l.ok()) {
                    if tail.len() == 8 {
                        tail.pop_front();
                    }
                    tail.push_back(line);
                }
                complaint(&Vec::from(tail).join("\n"), &input, &name)
            })
        });
        Ok(Ffmpeg {
            name: name.to_string(),
            child,
            out,
            width,
            height,
            yuv,
            fps: if fps.is_finite() && fps > 0.0 {
                fps
            } else {
                30.0
            },
            index: 0,
            done: false,
            complaint,
        })
    }

    /// After the end of a live stream: ffmpeg's reason, once it has exited.
    fn reason(&mut self) -> String {
        let _ = self.child.wait();
        match self.complaint.take().and_then(|t| t.join().ok()) {
            Some(c) if !c.is_empty() => format!(" ({c})"),
            _ => String::new(),
        }
    }
}

impl FrameSource for Ffmpeg {
    fn next_frame(&mut self) -> Option<Result<Frame>> {
        if self.done {
            return None;
        }
        let len = match self.yuv {
            Some(_) => Yuv420::frame_len(self.width, self.height),
            None => self.width as usize * self.height as usize * 3,
        };
        // Read into fresh capacity: the pipe fills it, nothing zeroes it first.
        let mut buf = Vec::with_capacity(len);
        if let Err(e) = (&mut self.out).take(len as u64).read_to_end(&mut buf) {
            self.done = true;
            return Some(Err(anyhow!(
                "{}: reading from ffmpeg failed: {e}",
                self.name
            )));
        }
        let got = buf.len();
        if got == 0 {
            self.done = true;
            if self.complaint.is_some() {
                let why = self.reason();
                return (!why.is_empty())
                    .then(|| Err(anyhow!("camera {}: the stream ended{why}", self.name)));
            }
            let _ = self.child.wait();
            return None;
        }
        if got < len {
            self.done = true;
            if self.complaint.is_some() {
                let why = self.reason();
                return Some(Err(anyhow!(
                    "camera {}: the stream ended inside frame {}{why}",
                    self.name,
                    self.index
                )));
            }
            return Some(Err(anyhow!(
                "{}: the stream ends inside frame {} (truncated); the frames before it are fine",
                self.name,
                self.index
            )));
        }
        let index = self.index;
        self.index += 1;
        let timestamp = index as f64 / self.fps;
        // A whole frame was read, so both hold; a stream that ends here would lose frames.
        let pixels =
            match self.yuv {
                Some(matrix) => Yuv420::new(self.width, self.height, buf, matrix)
                    .map(|f| Pixels::Yuv(Arc::new(f))),
                None => RgbImage::from_raw(self.width, self.height, buf)
                    .map(|i| Pixels::Rgb(Arc::new(i))),
            };
        let Some(pixels) = pixels else {
            self.done = true;
            return Some(Err(anyhow!(
                "{}: frame {index} is not {}x{} pixels as ffprobe said; convert the video or report it",
                self.name,
                self.width,
                self.height
            )));
        };
        Some(Ok(Frame {
            index,
            timestamp,
            pixels,
        }))
    }
    fn fps(&self) -> Option<f64> {
        Some(self.fps)
    }
    fn len_hint(&self) -> Option<usize> {
        None
    }
    fn describe(&self) -> String {
        format!(
            "{} {}x{} at {:.2} frames/s (ffmpeg)",
            self.name, self.width, self.height, self.fps
        )
    }
}

impl Drop for Ffmpeg {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `tend frames`: reads every frame of a source and says what it holds (a check before a dry
/// run). Returns whether every frame decoded.
pub fn probe(path: &Path, fps: Option<f64>, json: bool) -> Result<bool> {
    let mut src = open(path, fps)?;
    let (mut ok, mut bad, mut size) = (0usize, Vec::new(), None);
    let (mut last_t, mut last_i) = (0.0, 0);
    let total = src.len_hint();
    let mut seen = 0usize;
    while let Some(f) = src.next_frame() {
        seen += 1;
        match f {
            Ok(frame) => {
                ok += 1;
                (last_t, last_i) = (frame.timestamp, frame.index);
                size.get_or_insert(frame.pixels.dimensions());
            }
            Err(e) => bad.push(format!("{e:#}")),
        }
        if !json && seen.is_multiple_of(50) {
            match total {
                Some(n) => eprint!("\rread {seen}/{n} frames"),
                None => eprint!("\rread {seen} frames"),
            }
        }
    }
    if !json && seen >= 50 {
        eprintln!();
    }
    if json {
        println!(
            "{}",
            serde_json::json!({
                "source": src.describe(),
                "frames": ok,
                "errors": bad,
                "size": size.map(|(w, h)| [w, h]),
                "fps": src.fps(),
                "seconds": src.fps().map(|r| ok as f64 / r),
            })
        );
    } else {
        println!("{}", src.describe());
        match size {
            Some((w, h)) => {
                println!("{ok} frames of {w}x{h}, the last (index {last_i}) at {last_t:.2} s")
            }
            None => println!("no frame decoded"),
        }
        for e in &bad {
            eprintln!("error: {e}");
        }
    }
    Ok(bad.is_empty() && ok > 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tend-src-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_folder_yields_its_images_in_name_order_and_names_a_corrupt_one() {
        let d = temp("folder");
        for (name, v) in [("b.png", 20u8), ("a.png", 10), ("c.png", 30)] {
            RgbImage::from_pixel(8, 6, Rgb([v, 0, 0]))
                .save(d.join(name))
                .unwrap();
        }
        std::fs::write(d.join("d.png"), b"not a png").unwrap();
        // A PNG whose header says 40000 x 40000 (a decompression bomb's shape).
        let mut bomb =
            b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR\0\0\x9c\x40\0\0\x9c\x40\x01\0\0\0\0\x79\x77\x33\xa8"
                .to_vec();
        bomb.extend_from_slice(
            b"\0\0\0\x08IDAT\x78\x9c\x03\0\0\0\0\x01\x48\x06\x89\xd2\0\0\0\0IEND\xae\x42\x60\x82",
        );
        std::fs::write(d.join("e.png"), bomb).unwrap();
        std::fs::write(d.join("notes.txt"), b"ignored").unwrap();
        let mut s = open(&d, Some(10.0)).unwrap();
        assert_eq!(s.len_hint(), Some(5));
        let reds: Vec<u8> = (0..3)
            .map(|_| {
                s.next_frame()
                    .unwrap()
                    .unwrap()
                    .pixels
                    .rgb()
                    .get_pixel(0, 0)
                    .0[0]
            })
            .collect();
        assert_eq!(reds, [10, 20, 30]);
        let err = format!("{:#}", s.next_frame().unwrap().err().unwrap());
        assert!(err.contains("d.png") && err.contains("frame 3"), "{err}");
        let err = format!("{:#}", s.next_frame().unwrap().err().unwrap());
        assert!(
            err.contains("e.png (frame 4) is 40000x40000, too large to decode"),
            "{err}"
        );
        assert!(s.next_frame().is_none());
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_paced_recording_hands_each_frame_over_no_sooner_than_its_time() {
        let d = temp("paced");
        for k in 0..4u8 {
            RgbImage::from_pixel(4, 4, Rgb([k, 0, 0]))
                .save(d.join(format!("{k}.png")))
                .unwrap();
        }
        // 20 frames/s: the fourth frame is due 0.15 s after the first.
        let mut s = Paced::new(open(&d, Some(20.0)).unwrap());
        let t0 = std::time::Instant::now();
        let first = s.next_frame().unwrap().unwrap();
        assert!(
            t0.elapsed().as_secs_f64() < 0.1,
            "the first frame is not held back"
        );
        let rest: Vec<u8> = std::iter::from_fn(|| s.next_frame())
            .map(|f| f.unwrap().pixels.rgb().get_pixel(0, 0).0[0])
            .collect();
        assert!(t0.elapsed().as_secs_f64() >= 0.15);
        assert_eq!(
            (first.pixels.rgb().get_pixel(0, 0).0[0], rest),
            (0, vec![1, 2, 3])
        );
        assert_eq!(s.len_hint(), Some(4));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn an_avi_recording_is_read_in_pure_rust_with_its_timing() {
        let d = temp("avi");
        let path = d.join("r.avi");
        let mut w = cell_sim::AviWriter::create(&path, 16, 8, 5.0).unwrap();
        for k in 0..3u8 {
            let mut jpeg = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
                .encode_image(&RgbImage::from_pixel(16, 8, Rgb([k * 60, 0, 0])))
                .unwrap();
            w.push(&jpeg).unwrap();
        }
        w.finish().unwrap();
        let mut s = open(&path, None).unwrap();
        assert_eq!(s.fps(), Some(5.0));
        let times: Vec<f64> = std::iter::from_fn(|| s.next_frame())
            .map(|f| f.unwrap().timestamp)
            .collect();
        assert_eq!(times, [0.0, 0.2, 0.4]);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn ffmpeg_complaints_are_shortened_to_their_last_line_without_the_password() {
        let url = "rtsp://admin:pw@cam/s";
        let err = "[tcp @ 0x5640291e9480] Connection to tcp://cam:554?timeout=0 failed: Connection refused\n\
                   rtsp://admin:pw@cam/s: Connection refused\n";
        assert_eq!(
            complaint(err, url, "rtsp://admin:***@cam/s"),
            "Connection refused"
        );
        let err =
            "[rtsp @ 0x55d0] CSeq 5 expected, 0 received.\n    Last message repeated 3 times\n";
        assert_eq!(complaint(err, url, "x"), "CSeq 5 expected, 0 received.");
        assert_eq!(
            complaint(
                "could not open rtsp://admin:pw@cam/s\n",
                url,
                "rtsp://admin:***@cam/s"
            ),
            "could not open rtsp://admin:***@cam/s"
        );
        assert_eq!(complaint("", url, "x"), "");
    }

    #[test]
    fn ffprobe_fields_say_which_streams_come_as_decoded_yuv() {
        let p = Probed::parse(
            "width=1920\nheight=1080\npix_fmt=yuv420p\ncolor_range=tv\ncolor_space=bt709\navg_frame_rate=30000/1001\n",
        );
        assert_eq!((p.width, p.height), (Some(1920), Some(1080)));
        assert!((p.fps - 29.97).abs() < 0.01, "{}", p.fps);
        assert_eq!(p.yuv(), Some(Matrix::Bt709));
        let yuv = |fields: &str| Probed::parse(fields).yuv();
        assert_eq!(
            yuv("pix_fmt=yuv420p\ncolor_range=unknown\ncolor_space=unknown"),
            Some(Matrix::Bt601)
        );
        // Full range (MJPEG cameras), other layouts and RGB come converted by ffmpeg.
        assert_eq!(yuv("pix_fmt=yuvj420p\ncolor_range=pc"), None);
        assert_eq!(yuv("pix_fmt=yuv420p\ncolor_range=pc"), None);
        assert_eq!(yuv("pix_fmt=yuv422p\ncolor_range=tv"), None);
        assert_eq!(yuv("pix_fmt=rgb24"), None);
        // No frame came: no size.
        let p = Probed::parse("width=0\nheight=0\navg_frame_rate=0/0\n");
        assert_eq!((p.width, p.height), (None, None));
    }

    /// Encodes ffmpeg's test pattern losslessly as `pix_fmt` into `path`, and returns the RGB
    /// ffmpeg itself makes of each frame.
    fn pattern_video(path: &Path, pix_fmt: &str, frames: usize) -> Vec<Vec<u8>> {
        let ok = Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-f", "lavfi", "-i"])
            .arg("testsrc2=size=62x34:rate=10")
            .args([
                "-frames:v",
                &frames.to_string(),
                "-c:v",
                "ffv1",
                "-pix_fmt",
                pix_fmt,
            ])
            .arg(path)
            .status()
            .expect("these tests need ffmpeg on PATH (apt install ffmpeg; .ci/run installs it)");
        assert!(ok.success());
        let rgb = Command::new("ffmpeg")
            .args(["-v", "error", "-i"])
            .arg(path)
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
            .output()
            .unwrap();
        rgb.stdout.chunks(62 * 34 * 3).map(<[u8]>::to_vec).collect()
    }

    #[test]
    fn a_yuv420p_video_comes_as_decoded_and_converts_as_ffmpeg_would() {
        let d = temp("yuv");
        let path = d.join("pattern.mkv");
        let theirs = pattern_video(&path, "yuv420p", 3);
        let mut s = open(&path, None).unwrap();
        assert_eq!(s.fps(), Some(10.0));
        let frames: Vec<Frame> = std::iter::from_fn(|| s.next_frame())
            .map(|f| f.unwrap())
            .collect();
        assert_eq!(frames.len(), 3);
        for (f, theirs) in frames.iter().zip(&theirs) {
            assert!(matches!(f.pixels, Pixels::Yuv(_)), "not piped as YUV");
            assert_eq!(
                f.pixels.dimensions(),
                (62, 34),
                "odd chroma sizes are read whole"
            );
            let ours = f.pixels.rgb();
            let diff: Vec<i32> = ours
                .as_raw()
                .iter()
                .zip(theirs)
                .map(|(&a, &b)| (a as i32 - b as i32).abs())
                .collect();
            let mean = diff.iter().sum::<i32>() as f64 / diff.len() as f64;
            // ffmpeg's own converter rounds down by a level or two; the pattern's colours
            // are otherwise the same.
            assert!(
                mean < 2.0 && diff.iter().all(|&d| d <= 4),
                "mean {mean}, max {:?}",
                diff.iter().max()
            );
            // Tracking's gray is the luma plane's, and agrees with the RGB's gray.
            let (g, from_rgb) = (f.pixels.gray_binned(2), Pixels::Rgb(ours).gray_binned(2));
            let worst = g
                .data
                .iter()
                .zip(&from_rgb.data)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(worst < 0.03, "gray from luma off by {worst}");
        }
        assert_eq!(frames[2].timestamp, 0.2);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn other_layouts_come_as_ffmpeg_converts_them() {
        let d = temp("yuv444");
        let path = d.join("pattern.mkv");
        let theirs = pattern_video(&path, "yuv444p", 2);
        let mut s = open(&path, None).unwrap();
        for theirs in &theirs {
            let f = s.next_frame().unwrap().unwrap();
            assert!(matches!(f.pixels, Pixels::Rgb(_)));
            assert_eq!(f.pixels.rgb().as_raw(), theirs);
        }
        assert!(s.next_frame().is_none());
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn missing_and_empty_inputs_are_explained() {
        let err = open(Path::new("/nonexistent/recording.avi"), None)
            .err()
            .unwrap();
        assert!(err.to_string().contains("does not exist"), "{err}");
        let d = temp("empty");
        let err = open(&d, None).err().unwrap();
        assert!(err.to_string().contains("holds no images"), "{err}");
        std::fs::remove_dir_all(&d).ok();
    }
}
