//! `tapvision camera import`: camera.json (docs/design.md §5) from the calibration files RGB-D
//! drivers and tools write (docs/cameras.md).
use super::outputs;
use super::values::f64_in;
use crate::geometry::camera::limits::DEPTH_UNIT_MM;
use crate::geometry::camera_import::{self, Format, ImportRequest, K4aColorResolution, K4aDepthMode};
use crate::{Error, Result};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: CameraCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum CameraCommand {
    /// Write camera.json from a ROS CameraInfo YAML, Open3D intrinsics, an Azure Kinect / Orbbec
    /// Femto calibration or RealSense intrinsics (docs/cameras.md).
    Import(ImportArgs),
}

#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  tapvision camera import --from ros --color color.yaml --depth depth.yaml \
--depth-to-color tf.json --out camera.json\n  tapvision camera import --from ros --color color.yaml --registered \
--out camera.json\n  tapvision camera import --from k4a --calibration calibration.json --depth-mode nfov-unbinned \
--color-resolution 1080p --out camera.json\n  tapvision camera import --from realsense --calibration rs.json --out camera.json")]
pub struct ImportArgs {
    /// Format of the calibration files.
    #[arg(long, value_enum)]
    pub from: Format,
    /// ros, open3d: the colour camera's file.
    #[arg(long)]
    pub color: Option<PathBuf>,
    /// ros, open3d: the depth camera's file (not with --registered).
    #[arg(long, conflicts_with = "registered")]
    pub depth: Option<PathBuf>,
    /// ros, open3d: the depth → colour transform, p_color = R·p_depth + t: JSON or YAML with
    /// `matrix` (4x4, mm) or `rotation` (3x3 row-major) or `quaternion_xyzw`, and `translation_m`
    /// or `translation_mm` (a ROS tf from the depth frame to the colour frame).
    #[arg(long, value_name = "T", conflicts_with = "registered")]
    pub depth_to_color: Option<PathBuf>,
    /// k4a, realsense: the calibration file.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Depth registered to colour by the driver (same pixels as the colour image): the colour
    /// camera serves both, and camera.json says `registered: true`.
    #[arg(long)]
    pub registered: bool,
    /// ros, open3d: depth PNG value × this = mm (realsense: from depth_scale; k4a: 1).
    #[arg(long, default_value_t = 1.0, value_parser = f64_in(DEPTH_UNIT_MM))]
    pub depth_unit_mm: f64,
    /// k4a: the depth mode the frames were recorded in (the calibration is the full sensor's).
    #[arg(long, value_enum, default_value = "nfov-unbinned")]
    pub depth_mode: K4aDepthMode,
    /// k4a: the colour resolution the frames were recorded at.
    #[arg(long, value_enum, default_value = "1080p")]
    pub color_resolution: K4aColorResolution,
    /// camera.json to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace --out when it exists (without it, an existing file is refused).
    #[arg(long)]
    pub overwrite: bool,
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        CameraCommand::Import(a) => import(a),
    }
}

/// `--from` and the other options by their command-line names.
fn flag(key: &str) -> String {
    format!("--{}", key.replace('_', "-"))
}

fn import(a: ImportArgs) -> Result<()> {
    let request = ImportRequest {
        from: a.from,
        color: a.color.as_deref(),
        depth: a.depth.as_deref(),
        depth_to_color: a.depth_to_color.as_deref(),
        calibration: a.calibration.as_deref(),
        registered: a.registered,
        depth_unit_mm: a.depth_unit_mm,
        depth_mode: a.depth_mode,
        color_resolution: a.color_resolution,
    };
    let rig = camera_import::import(&request, flag)?;
    let inputs: Vec<PathBuf> = request.inputs().into_iter().map(PathBuf::from).collect();
    outputs::refuse_overwriting_inputs(&inputs, std::slice::from_ref(&a.out))?;
    if a.out.exists() && !a.overwrite {
        return Err(Error::io(&a.out, "exists: give --overwrite to replace it, or another --out"));
    }
    rig.save(&a.out)?;
    let kind = if rig.registered { "registered depth" } else { "depth" };
    println!(
        "wrote {}: colour {}x{}, {kind} {}x{}, depth unit {} mm",
        a.out.display(),
        rig.color.width,
        rig.color.height,
        rig.depth.pinhole.width,
        rig.depth.pinhole.height,
        rig.depth.depth_unit_mm
    );
    Ok(())
}
