//! Geometry: the camera rig, RGB-D registration, the trunk cloud, its skeleton, the new
//! tapping line and the tapping poses (docs/design.md §5).
//!
//! Stages (each a module with a small API), and the one call that runs them all:
//! - [`camera_import`]: camera.json from ROS, Open3D, Azure Kinect / Femto and RealSense files;
//! - [`registration`]: depth → colour on the GPU, instance-mask class bits, depth-in-colour map;
//! - [`cloud`]: pass-through and voxel down-sampling on the GPU, radius outlier filter;
//! - [`trunk_cloud`]: registration, pass-through and voxels of a frame in one submit;
//! - [`skeleton`]: PCA axis, slices, circle/conic centres, smoothing spline (fits in [`fit`],
//!   the trunk's shared section shape in [`trunk_shape`]);
//! - [`tapping_line`]: the paper's current/new line in the image, lifted to a 3D curve;
//! - [`outline`]: how well a labelled mask's lower boundary is known, column by column;
//! - [`surface_line`]: the same cut as a curve on the trunk (height and radius over the angle);
//! - [`pose`]: (x, y, z, a, o, n) per cut point;
//! - [`output`]: poses.json, cloud.ply, overlay.png;
//! - [`robot`]: tool rotation and quaternion of a pose, the hand-eye transform to the base frame;
//! - [`frame::solve_frame`]: all of the above for one frame, failures reported with a reason.
pub mod camera;
pub mod camera_import;
pub mod cloud;
pub mod depth;
pub mod fit;
pub mod frame;
pub mod outline;
pub mod output;
pub mod pose;
pub mod registration;
pub mod robot;
pub mod skeleton;
pub mod surface_line;
pub mod tapping_line;
pub mod trunk_cloud;
pub(crate) mod trunk_shape;

pub use camera::{DepthIntrinsics, Distortion, Extrinsics, Intrinsics, Rig};
pub use depth::DepthImage;
pub use frame::{
    solve_frame, FrameResult, FrameSolver, GpuStages, LineDegree, LineSource, PoseOptions, RadiusBackend, Shift,
};
pub use pose::Pose;
pub use robot::BaseFromCamera;
pub use skeleton::FitMethod;
