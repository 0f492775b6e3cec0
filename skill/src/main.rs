//! tend: the machine-tending skill.

mod annotate;
mod arm;
mod config;
mod dry_run;
mod fusion;
mod fusion_tradeoff;
mod hub;
mod pipeline;
mod read_hmi;
mod serve;
mod service;
mod setup;
mod sim_dobot;
mod sim_record;
mod synth;
mod track;
mod vocab;

// The frame sources live in the library (src/lib.rs) so that integration tests reach them.
use skill::{live, source};

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "tend",
    version,
    about = "Machine-tending robot skill: finds the CNC machine, reads its HMI, reports its state"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum SplitArg {
    Train,
    Heldout,
}

#[derive(Clone, Copy, ValueEnum)]
enum StyleArg {
    Fanuc,
    Axis,
    Haas,
    Segment,
}

#[derive(Clone, Copy, ValueEnum)]
enum FirmwareArg {
    V3,
    V4,
}

impl From<FirmwareArg> for robot_adapters::Firmware {
    fn from(f: FirmwareArg) -> Self {
        match f {
            FirmwareArg::V3 => robot_adapters::Firmware::V3,
            FirmwareArg::V4 => robot_adapters::Firmware::V4,
        }
    }
}

/// Where the Dobot controller is (shared by the `arm` subcommands).
#[derive(clap::Args)]
struct ArmTarget {
    /// Controller address.
    #[arg(long)]
    addr: String,
    /// Dashboard port [default: 29999, or the config's].
    #[arg(long)]
    dashboard_port: Option<u16>,
    /// Feedback port [default: 30004, or the config's].
    #[arg(long)]
    feedback_port: Option<u16>,
    /// Firmware generation: v3 (CR) or v4 (CRA, Nova, E6) [default: v4, or the config's].
    #[arg(long, value_enum)]
    firmware: Option<FirmwareArg>,
    /// Timeout per request, milliseconds [default: 1000, or the config's].
    #[arg(long)]
    timeout_ms: Option<u64>,
}

impl From<ArmTarget> for arm::Target {
    fn from(t: ArmTarget) -> Self {
        arm::Target {
            addr: t.addr,
            dashboard_port: t.dashboard_port,
            feedback_port: t.feedback_port,
            firmware: t.firmware.map(Into::into),
            timeout: t.timeout_ms.map(std::time::Duration::from_millis),
        }
    }
}

#[derive(Subcommand)]
enum ArmCommand {
    /// Prints robot mode, enabled, error ids, TCP pose, digital inputs and outputs.
    Status {
        #[command(flatten)]
        target: ArmTarget,
        /// JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Writes one machine state through the configured mapping and reads it back.
    Report {
        #[command(flatten)]
        target: ArmTarget,
        /// The state word (READY, ACTIVE, PROGRAM_COMPLETED, ALARM, ...).
        #[arg(long)]
        state: String,
        /// tend's TOML config with a [dobot] table (default: holding registers 3095/3096).
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum SimCommand {
    /// Renders a machine-cell recording (video and frame-by-frame ground truth).
    Record(sim_record::Args),
}

#[derive(Subcommand)]
enum Command {
    /// Runs the whole pipeline over a recording: state timeline, events, annotated video.
    DryRun(dry_run::Args),
    /// Takes the machine and HMI templates from a frame and writes the cell config.
    Setup(setup::Args),
    /// Runs the cell: the pipeline on its camera, every configured sink, and the supervisor
    /// service (status page, /status, /events, /metrics, MTConnect).
    Serve(service::Args),
    /// Tracks one target through a recording: one `x,y,w,h,score` line per frame (0,0,0,0,0
    /// while it is lost), FPS on stderr.
    Track(track::Args),
    /// Finds a template anywhere in a frame: prints the best `x,y,w,h,score`.
    Locate(track::LocateArgs),
    /// Reads every frame of a recording (image folder, MJPEG AVI, or any video ffmpeg reads) and
    /// says what it holds: a check before a dry run.
    Frames {
        /// A folder of images (sorted by name) or a video file.
        path: PathBuf,
        /// Frame rate of an image folder.
        #[arg(long)]
        fps: Option<f64>,
        /// One JSON object: source, frames, size, fps, seconds, errors.
        #[arg(long)]
        json: bool,
    },
    /// Simulation: rendered machine-cell recordings.
    Sim {
        #[command(subcommand)]
        command: SimCommand,
    },
    /// Runs a Dobot controller simulator (dashboard, feedback, V3 motion port) for dry runs.
    SimDobot {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1")]
        bind: String,
        /// Dashboard port.
        #[arg(long, default_value_t = 29999)]
        dashboard_port: u16,
        /// Feedback port (8 ms packets).
        #[arg(long, default_value_t = 30004)]
        feedback_port: u16,
        /// Firmware to behave as.
        #[arg(long, value_enum, default_value = "v4")]
        firmware: FirmwareArg,
        /// V3's motion port (30003 on a controller); V4 has none.
        #[arg(long)]
        motion_port: Option<u16>,
    },
    /// Talks to a Dobot arm controller: read its state, write tend's state.
    Arm {
        #[command(subcommand)]
        command: ArmCommand,
    },
    /// Draws a synthetic HMI screen and the truth of its text lines (JSON).
    SynthScreen {
        /// Output image (PNG).
        #[arg(long)]
        out: PathBuf,
        /// Truth file (JSON: each line's text, box and role).
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Controller family style.
        #[arg(long, value_enum, default_value = "fanuc")]
        style: StyleArg,
        /// Size WxH.
        #[arg(long, default_value = "1280x800")]
        size: String,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Reads the text of HMI screens (screenshots or photos) or of line crops.
    ReadHmi {
        /// Image files (PNG, JPEG, BMP, ...).
        images: Vec<PathBuf>,
        /// One JSON object per image on its own line.
        #[arg(long)]
        json: bool,
        /// Treat each image as one text line (a crop).
        #[arg(long)]
        single_line: bool,
        /// Beam-search CTC decoding with this many beams (default: greedy).
        #[arg(long)]
        beam: Option<usize>,
        /// A lexicon file (one expected word or phrase per line) for corrections.
        #[arg(long)]
        lexicon: Option<PathBuf>,
        /// Find and straighten the screen in photos: auto (photos only), on, off.
        #[arg(long, default_value = "auto")]
        rectify: String,
        /// The screen's corners x1,y1,...,x4,y4 (TL, TR, BR, BL) instead of finding them.
        #[arg(long)]
        quad: Option<String>,
        /// A recogniser ONNX file (with its .json card beside it) for every line, instead of the
        /// bundled two (crnn.onnx, and crnn_small.onnx for text under 8 px high).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Recognition threads (0 = one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Drop lines below this confidence.
        #[arg(long, default_value_t = 0.0)]
        min_confidence: f32,
        /// Controller vocabulary: auto (the best fit), fanuc, haas, siemens, heidenhain, mazak,
        /// linuxcnc or dro (seven-segment DRO panels).
        #[arg(long, default_value = "auto")]
        controller: String,
        /// A TOML file of your own words (a vocabulary, or a cell config with a [vocabulary]
        /// table); they are added to the controller's.
        #[arg(long)]
        vocabulary: Option<PathBuf>,
        /// Treat the images as consecutive frames (10 per second): print a JSON event on every
        /// fused state change, and the final state.
        #[arg(long)]
        fuse: bool,
    },
    /// Writes synthetic text-line data for training or measuring the recogniser.
    SynthLines {
        /// Output shard file (or folder with --preview).
        #[arg(long)]
        out: PathBuf,
        /// Which fonts and texts: train or heldout (disjoint).
        #[arg(long, value_enum)]
        split: SplitArg,
        /// Number of lines.
        #[arg(long, default_value_t = 1000)]
        count: usize,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Folders of G-code files whose lines are drawn (repeatable).
        #[arg(long)]
        gcode: Vec<PathBuf>,
        /// Worker threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Write PNG files and labels.tsv into --out instead of a shard.
        #[arg(long)]
        preview: bool,
        /// Share of lines drawn at camera resolution (text 5.5-9 px high, degraded there,
        /// enlarged again); 0 leaves a seed's data as it always was.
        #[arg(long, default_value_t = 0.0)]
        camera_share: f32,
        /// Draw training lines with the extra training fonts too (other weights, slants and
        /// widths of the training families); off leaves a seed's data as it always was.
        #[arg(long)]
        extra_fonts: bool,
    },
    /// Measures fusion settings: latency and false state changes on random noisy sequences.
    FusionTradeoff {
        /// Random sequences per setting.
        #[arg(long, default_value_t = 200)]
        sequences: usize,
        /// Frames per sequence.
        #[arg(long, default_value_t = 600)]
        frames: usize,
        /// Readings per second.
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        /// Share of readings that are wrong.
        #[arg(long, default_value_t = 0.10)]
        errors: f64,
        /// Share of frames that are unreadable.
        #[arg(long, default_value_t = 0.05)]
        unreadable: f64,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The reader of the output went away (`tend read-hmi ... | head`): nothing is left to
        // say, and a message about it would only be noise.
        Err(e) if is_broken_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:?}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Whether `e` is standard output's reader going away ([`Stdout`]), not any broken pipe: one to
/// ffmpeg or to a robot controller is a failure to report.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>().is_some_and(|io| {
            io.kind() == std::io::ErrorKind::BrokenPipe
                && io.get_ref().is_some_and(|r| r.is::<StdoutClosed>())
        })
    })
}

/// Standard output for a command's results, whose broken pipe is marked as its own
/// ([`is_broken_pipe`]).
pub(crate) struct Stdout;

/// The reader of standard output went away.
#[derive(Debug)]
struct StdoutClosed;

impl std::fmt::Display for StdoutClosed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("standard output was closed")
    }
}

impl std::error::Error for StdoutClosed {}

fn marked(e: std::io::Error) -> std::io::Error {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::io::Error::new(std::io::ErrorKind::BrokenPipe, StdoutClosed)
    } else {
        e
    }
}

impl std::io::Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        std::io::stdout().lock().write(buf).map_err(marked)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stdout().lock().flush().map_err(marked)
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Track(args) => track::run(args),
        Command::Locate(args) => {
            if !track::locate(args)? {
                std::process::exit(1);
            }
            Ok(())
        }
        Command::DryRun(args) => dry_run::run(args),
        Command::Setup(args) => setup::run(args),
        Command::Serve(args) => service::run(args),
        Command::Frames { path, fps, json } => {
            if !source::probe(&path, fps, json)? {
                std::process::exit(1);
            }
            Ok(())
        }
        Command::Sim {
            command: SimCommand::Record(args),
        } => sim_record::run(args),
        Command::SimDobot {
            bind,
            dashboard_port,
            feedback_port,
            firmware,
            motion_port,
        } => sim_dobot::run(sim_dobot::Args {
            bind,
            dashboard_port,
            feedback_port,
            motion_port,
            firmware: firmware.into(),
        }),
        Command::Arm { command } => match command {
            ArmCommand::Status { target, json } => arm::status(target.into(), json),
            ArmCommand::Report {
                target,
                state,
                config,
            } => arm::report(target.into(), &state, config),
        },
        Command::SynthScreen {
            out,
            truth,
            style,
            size,
            seed,
        } => {
            let style = match style {
                StyleArg::Fanuc => hmi_synth::screen::ScreenStyle::FanucLike,
                StyleArg::Axis => hmi_synth::screen::ScreenStyle::AxisLike,
                StyleArg::Haas => hmi_synth::screen::ScreenStyle::HaasLike,
                StyleArg::Segment => hmi_synth::screen::ScreenStyle::SevenSegment,
            };
            synth::synth_screen(&out, truth.as_deref(), style, &size, seed)
        }
        Command::ReadHmi {
            images,
            json,
            single_line,
            beam,
            lexicon,
            rectify,
            quad,
            model,
            threads,
            min_confidence,
            controller,
            vocabulary,
            fuse,
        } => {
            let ok = read_hmi::run(read_hmi::Args {
                images,
                json,
                single_line,
                beam,
                lexicon,
                rectify,
                quad,
                model,
                threads,
                min_confidence,
                controller,
                vocabulary,
                fuse,
            })?;
            if !ok {
                std::process::exit(1);
            }
            Ok(())
        }
        Command::FusionTradeoff {
            sequences,
            frames,
            rate,
            errors,
            unreadable,
            seed,
        } => fusion_tradeoff::run(fusion_tradeoff::Args {
            sequences,
            frames,
            rate,
            errors,
            unreadable,
            seed,
        }),
        Command::SynthLines {
            out,
            split,
            count,
            seed,
            gcode,
            threads,
            preview,
            camera_share,
            extra_fonts,
        } => {
            let recipe = synth::LineRecipe {
                camera_share,
                extra_fonts,
            };
            let split = match split {
                SplitArg::Train => hmi_synth::Split::Train,
                SplitArg::Heldout => hmi_synth::Split::Heldout,
            };
            let corpus = synth::load_corpus(&gcode)?;
            if preview {
                synth::synth_preview(&out, split, count, seed, &corpus, recipe)
            } else {
                synth::synth_lines(&out, split, count, seed, &corpus, threads, recipe)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Error, ErrorKind};

    #[test]
    fn only_stdouts_broken_pipe_ends_a_command_quietly() {
        // `tend read-hmi ... | head`: standard output's reader went away.
        let closed = anyhow::Error::new(marked(Error::from(ErrorKind::BrokenPipe)))
            .context("writing the result");
        assert!(is_broken_pipe(&closed));
        // ffmpeg or a robot controller that went away is a failure, not a quiet success.
        let other = anyhow::Error::new(Error::from(ErrorKind::BrokenPipe))
            .context("--annotate out.mp4: ffmpeg stopped taking frames");
        assert!(!is_broken_pipe(&other));
        // Other errors of standard output are not marked.
        assert_eq!(
            marked(Error::from(ErrorKind::WriteZero)).kind(),
            ErrorKind::WriteZero
        );
        assert!(!is_broken_pipe(&anyhow::Error::new(marked(Error::from(
            ErrorKind::WriteZero
        )))));
    }
}
