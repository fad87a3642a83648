//! The `tapvision` command line: one binary, one file per subcommand. Each subcommand file has
//! an `Args` struct (clap derive, every option documented with its default) and a `run`.
use clap::{Parser, Subcommand};

pub mod bench;
pub mod camera;
pub mod demo;
pub mod detect;
pub mod eval;
pub mod forward;
pub mod gallery;
pub mod info;
pub mod outputs;
pub mod pose;
pub mod startup;
pub mod synth;
pub mod values;

/// The exit status of the process, for scripts (like grep's 0/1/2).
pub const EXIT_STATUS_HELP: &str = "Exit status: 0 done (every frame solved), 1 error (one line on stderr, nothing \
half-done is claimed), 2 the run worked but some frames failed (pose: a frame without poses, its \
reason in poses.json and summary.json; eval: frames without a detections file or without poses).";

#[derive(Parser)]
#[command(name = "tapvision", version, about = "Tapping poses for rubber-tapping robots from one RGB-D frame", long_about = None,
    after_help = EXIT_STATUS_HELP)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Raw network outputs (output0, output1) for a preprocessed input tensor.
    Forward(forward::Args),
    /// Layer table, parameter count and GFLOPs of a weights file.
    Info(info::Args),
    /// Detect and segment tapped area, trunk, start and end areas in images.
    Detect(detect::Args),
    /// Tapping poses from an RGB-D frame (or a folder of frames).
    Pose(pose::Args),
    /// Render synthetic RGB-D rubber-tree frames with exact truth.
    Synth(synth::Args),
    /// The paper's detection and pose metrics against labels and truth.
    Eval(eval::Args),
    /// Draw a few frames of a synthetic data set with their labels and truth.
    Gallery(gallery::Args),
    /// Forward-pass timing, per layer.
    Bench(bench::Args),
    /// The whole pipeline on bundled frames with the bundled model.
    Demo(demo::Args),
    /// camera.json tools: `camera import` from ROS, Open3D, Azure Kinect / Femto, RealSense files.
    Camera(camera::Args),
}

/// How a run that returned no error ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Everything asked for was done (exit status 0).
    Done,
    /// The run worked, but some frames failed (exit status 2).
    SomeFramesFailed,
}

/// Exit status of a run that returned an error, or whose command line did not parse.
pub const EXIT_ERROR: i32 = 1;

impl Outcome {
    /// `SomeFramesFailed` when `failed` is true.
    pub fn from_failures(failed: bool) -> Outcome {
        if failed {
            Outcome::SomeFramesFailed
        } else {
            Outcome::Done
        }
    }

    pub fn exit_code(self) -> i32 {
        match self {
            Outcome::Done => 0,
            Outcome::SomeFramesFailed => 2,
        }
    }
}

pub fn run(cli: Cli) -> crate::Result<Outcome> {
    let done = |r: crate::Result<()>| r.map(|()| Outcome::Done);
    match cli.command {
        Command::Forward(a) => done(forward::run(a)),
        Command::Info(a) => done(info::run(a)),
        Command::Detect(a) => done(detect::run(a)),
        Command::Pose(a) => pose::run(a),
        Command::Synth(a) => done(synth::run(a)),
        Command::Eval(a) => eval::run(a),
        Command::Gallery(a) => done(gallery::run(a)),
        Command::Bench(a) => done(bench::run(a)),
        Command::Demo(a) => done(demo::run(a)),
        Command::Camera(a) => done(camera::run(a)),
    }
}

/// A command-line error as one line: clap's message with its indented details (the missing
/// arguments) joined on, the usage block and the `--help` hint left off.
pub fn parse_error_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.is_empty())
        .collect();
    let line = lines.join(" ");
    let line = line.strip_prefix("error: ").unwrap_or(&line);
    format!("{line} (see --help)")
}
