//! One RGB-D frame to tapping poses: [`solve_frame`] runs docs/design.md §5 end to end and never
//! panics; a frame that cannot be solved comes back as `"failed"` with the reason.
use super::camera::Rig;
use super::cloud::{pass_through_flags, radius_filter, radius_filter_gpu, voxel_down_sample_kept, GpuCloud, Voxel};
use super::depth::DepthImage;
use super::outline::lower_boundary_weights;
use super::pose::{poses, Pose};
use super::registration::{
    class_bit, class_bits, merge_class_into, register, DepthInColor, FLAG_IN_COLOR, FLAG_VALID, HIST_BINS,
};
use super::skeleton::{fit_skeleton, norm, sub, Skeleton, SkeletonOptions};
use super::surface_line::SurfaceLine;
use super::tapping_line::{current_line_ends, lift, CurrentLine, Ends, SpaceCurve};
use super::trunk_cloud::{CloudRequest, TrunkCloud};
use crate::detect::types::{END_AREA, START_AREA, TAPPED_AREA, TRUNK};
use crate::detect::Detection;
use crate::detect::Mask;
use crate::gpu::Gpu;
use std::collections::BTreeMap;
use std::time::Instant;

/// How far the new line lies below the current one (the paper's m1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shift {
    /// m1 in colour pixels.
    Px(f64),
    /// m1 in mm, converted to pixels through the median depth along the current line.
    Mm(f64),
}

/// How the new line is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LineSource {
    /// The mask's lower boundary lifted onto the trunk and fitted there as height and radius
    /// over the angle around the skeleton; the new line is that curve moved `shift` down the
    /// trunk axis ([`SurfaceLine`]).
    Surface,
    /// The paper: the cubic Q (fitted in image x) sampled every 2 px.
    Cubic,
    /// The tapped mask's lower boundary every 2 px; TN's cubic in 3D does the smoothing (a cubic
    /// in image x cannot follow the cut where it steepens towards the trunk's silhouette).
    Boundary,
}

/// Degree of the surface line's height over the arc length around the trunk
/// ([`LineSource::Surface`]): 1 = a constant slope along the bark (a helix on a round trunk),
/// 2 lets the slope change once along the cut.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineDegree {
    /// By where the tapped area's mask comes from: 2 for a label's outline, whose boundary holds
    /// the cut to the pixel; 1 for the network's mask, upsampled from a proto grid four input
    /// pixels wide, whose boundary errors a second coefficient follows more than it follows the
    /// cut (docs/geometry.md, "The line's degree on the network's masks").
    Auto,
    /// This degree (1–3) whatever the mask.
    Fixed(usize),
}

impl LineDegree {
    /// The degree for a tapped area with (`true`) or without a label outline.
    pub fn for_mask(self, from_label: bool) -> usize {
        match self {
            LineDegree::Auto if from_label => 2,
            LineDegree::Auto => 1,
            LineDegree::Fixed(d) => d,
        }
    }
}

/// How the GPU stages of a frame run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuStages {
    /// Registration, pass-through and voxels in one submit with one read-back
    /// ([`TrunkCloud`]).
    Fused,
    /// Stage by stage, a submit and a read-back each: the reference the fused path is tested and
    /// timed against.
    Staged,
}

/// Which radius-filter implementation runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RadiusBackend {
    /// A uniform grid on the CPU (`kdtree`, its earlier k-d tree's name, still selects it).
    #[value(alias = "kdtree")]
    Grid,
    /// Brute force on the GPU.
    Gpu,
}

/// Every knob of docs/design.md §5 with its default.
#[derive(Clone, Debug)]
pub struct PoseOptions {
    /// Absolute depth window of the trunk cloud, mm.
    pub z_range: [f64; 2],
    /// Half width of the window around the trunk's median depth, mm.
    pub median_window_mm: f64,
    pub voxel_mm: f64,
    pub radius_mm: f64,
    /// Keep points with at least this many *other* points within `radius_mm`.
    pub radius_min_others: usize,
    pub radius_backend: RadiusBackend,
    pub gpu_stages: GpuStages,
    pub skeleton: SkeletonOptions,
    /// Key-point spacing of the current line, px. The paper (docs/design.md §5) samples every 10 px; every
    /// column (1) averages the mask's pixel steps over ten times as many points: on 50 held-out
    /// frames with ground-truth masks |Δy| 0.71 → 0.28 mm and the o angle 1.42° → 0.87°.
    pub key_step_px: u32,
    pub shift: Shift,
    pub line_source: LineSource,
    /// Degree of the surface line's height over the arc length ([`LineDegree`]).
    pub line_degree: LineDegree,
    /// Spacing of the cut points along TN, mm.
    pub cut_spacing_mm: f64,
    /// Fail a frame without a start or an end area instead of taking that end of the cut from
    /// the tapped-area mask (docs/design.md §5 lists only trunk, tapped area and points as required).
    pub require_end_areas: bool,
}

impl Default for PoseOptions {
    fn default() -> Self {
        PoseOptions {
            z_range: [300.0, 3000.0],
            median_window_mm: 400.0,
            voxel_mm: 5.0,
            radius_mm: 15.0,
            radius_min_others: 6,
            radius_backend: RadiusBackend::Grid,
            gpu_stages: GpuStages::Fused,
            skeleton: SkeletonOptions::default(),
            key_step_px: 1,
            shift: Shift::Mm(2.0),
            line_source: LineSource::Surface,
            line_degree: LineDegree::Auto,
            cut_spacing_mm: 10.0,
            require_end_areas: false,
        }
    }
}

/// Accepted ranges of the pose options; `tapvision pose` parses its options with the same.
/// Each bounds the work a value implies: slices per trunk, cut points per line, neighbours
/// asked of the radius filter, so no value can make a frame loop or allocate without end.
pub mod limits {
    use std::ops::RangeInclusive;
    /// Degree of the surface line's height over the arc length.
    pub const LINE_DEGREE: RangeInclusive<u64> = 1..=3;
    /// Pass-through depth window (both ends), mm.
    pub const Z_MM: RangeInclusive<f64> = 0.0..=100_000.0;
    pub const MEDIAN_WINDOW_MM: RangeInclusive<f64> = 1.0..=100_000.0;
    pub const VOXEL_MM: RangeInclusive<f64> = 0.1..=1000.0;
    pub const RADIUS_MM: RangeInclusive<f64> = 0.1..=10_000.0;
    pub const RADIUS_MIN_OTHERS: RangeInclusive<u64> = 0..=1000;
    pub const SLICE_MM: RangeInclusive<f64> = 1.0..=10_000.0;
    pub const SLICE_MIN_POINTS: RangeInclusive<u64> = 1..=1_000_000;
    /// Accepted slice radii (both ends), mm.
    pub const SLICE_RADIUS_MM: RangeInclusive<f64> = 0.0..=10_000.0;
    pub const SMOOTH_MM: RangeInclusive<f64> = 0.0..=1000.0;
    pub const KEY_STEP_PX: RangeInclusive<u64> = 1..=10_000;
    pub const SHIFT_MM: RangeInclusive<f64> = 0.0..=1000.0;
    pub const SHIFT_PX: RangeInclusive<f64> = 0.0..=10_000.0;
    pub const CUT_SPACING_MM: RangeInclusive<f64> = 1.0..=10_000.0;
}

impl PoseOptions {
    /// Every option inside [`limits`], and each window's low end below its high end.
    pub fn validate(&self) -> crate::Result<()> {
        use crate::check::{finite_in, int_in};
        let [z0, z1] = self.z_range;
        finite_in("z_min", z0, &limits::Z_MM)?;
        finite_in("z_max", z1, &limits::Z_MM)?;
        finite_in("median_window_mm", self.median_window_mm, &limits::MEDIAN_WINDOW_MM)?;
        finite_in("voxel_mm", self.voxel_mm, &limits::VOXEL_MM)?;
        finite_in("radius_mm", self.radius_mm, &limits::RADIUS_MM)?;
        int_in("radius_min_others", self.radius_min_others as u64, &limits::RADIUS_MIN_OTHERS)?;
        let sk = &self.skeleton;
        finite_in("slice_mm", sk.slice_mm, &limits::SLICE_MM)?;
        int_in("slice_min_points", sk.min_points as u64, &limits::SLICE_MIN_POINTS)?;
        int_in("min_slices", sk.min_slices as u64, &(1..=10_000))?;
        let [r0, r1] = sk.radius_range;
        finite_in("radius_min_mm", r0, &limits::SLICE_RADIUS_MM)?;
        finite_in("radius_max_mm", r1, &limits::SLICE_RADIUS_MM)?;
        finite_in("smooth_mm", sk.smooth_sigma_mm, &limits::SMOOTH_MM)?;
        int_in("key_step_px", self.key_step_px as u64, &limits::KEY_STEP_PX)?;
        match self.shift {
            Shift::Px(px) => finite_in("shift_px", px, &limits::SHIFT_PX)?,
            Shift::Mm(mm) => finite_in("shift_mm", mm, &limits::SHIFT_MM)?,
        };
        finite_in("cut_spacing_mm", self.cut_spacing_mm, &limits::CUT_SPACING_MM)?;
        if let LineDegree::Fixed(d) = self.line_degree {
            int_in("line_degree", d as u64, &limits::LINE_DEGREE)?;
        }
        if z0 >= z1 {
            return Err(crate::Error::input(format!("z_min {z0} must be below z_max {z1}")));
        }
        if r0 >= r1 {
            return Err(crate::Error::input(format!("radius_min_mm {r0} must be below radius_max_mm {r1}")));
        }
        Ok(())
    }
}

/// Everything a frame produced, including the intermediate results the outputs draw.
#[derive(Clone, Debug, Default)]
pub struct FrameResult {
    /// None = ok; Some(reason) = failed.
    pub failure: Option<String>,
    /// Trunk cloud after all filters (depth frame, mm).
    pub trunk_points: Vec<[f64; 3]>,
    pub skeleton: Option<Skeleton>,
    pub current: Option<CurrentLine>,
    /// Shift used, px.
    pub shift_px: Option<f64>,
    pub new_px: Vec<[f64; 2]>,
    /// The fitted space curve TN sampled every 2 mm.
    pub new_3d: Vec<[f64; 3]>,
    pub poses: Vec<Pose>,
    pub timing_ms: BTreeMap<String, f64>,
}

impl FrameResult {
    pub fn ok(&self) -> bool {
        self.failure.is_none()
    }

    fn fail(mut self, reason: impl Into<String>) -> FrameResult {
        self.failure = Some(reason.into());
        self.poses.clear();
        self
    }
}

fn best(dets: &[Detection], class: u32) -> Option<&Detection> {
    dets.iter().filter(|d| d.class_id == class).max_by(|a, b| a.score.total_cmp(&b.score))
}

struct Timer(Instant);
impl Timer {
    fn lap(&mut self, map: &mut BTreeMap<String, f64>, name: &str) {
        let now = Instant::now();
        *map.entry(name.to_string()).or_default() += (now - self.0).as_secs_f64() * 1e3;
        self.0 = now;
    }
}

/// Solve one frame. `color_size` is the colour image's (width, height); detections carry
/// masks at that size. GPU errors become a failed frame with the error as reason. Makes its GPU
/// buffers for this call: for a sequence of frames keep a [`FrameSolver`].
pub fn solve_frame(
    gpu: &Gpu,
    rig: &Rig,
    color_size: (u32, u32),
    depth: &DepthImage,
    detections: &[Detection],
    opts: &PoseOptions,
) -> FrameResult {
    FrameSolver::default().solve(gpu, rig, color_size, depth, detections, opts)
}

/// [`solve_frame`] for a sequence of frames: the GPU buffers of the trunk cloud are made for the
/// first frame of a rig and reused (no GPU allocation per frame).
#[derive(Default)]
pub struct FrameSolver {
    cloud: Option<TrunkCloud>,
}

impl FrameSolver {
    /// Solve one frame (see [`solve_frame`]).
    pub fn solve(
        &mut self,
        gpu: &Gpu,
        rig: &Rig,
        color_size: (u32, u32),
        depth: &DepthImage,
        detections: &[Detection],
        opts: &PoseOptions,
    ) -> FrameResult {
        let mut r = FrameResult::default();
        let total = Instant::now();
        let out = solve_inner(&mut self.cloud, gpu, rig, color_size, depth, detections, opts, &mut r);
        r.timing_ms.insert("total".into(), total.elapsed().as_secs_f64() * 1e3);
        match out {
            Ok(()) => r,
            Err(reason) => r.fail(reason),
        }
    }
}

/// The frame's stages; the trunk cloud's GPU buffers in `cloud` (made or remade for `rig`).
#[allow(clippy::too_many_arguments)]
fn solve_inner(
    cloud: &mut Option<TrunkCloud>,
    gpu: &Gpu,
    rig: &Rig,
    color_size: (u32, u32),
    depth: &DepthImage,
    dets: &[Detection],
    opts: &PoseOptions,
    r: &mut FrameResult,
) -> Result<(), String> {
    // Callers check options up front (the CLI does while parsing); this keeps a library
    // caller's out-of-range value from looping or allocating without end.
    opts.validate().map_err(|e| format!("invalid options: {e}"))?;
    if color_size != (rig.color.width, rig.color.height) {
        return Err(format!(
            "colour image is {}x{}, camera.json says {}x{}",
            color_size.0, color_size.1, rig.color.width, rig.color.height
        ));
    }
    let trunk = best(dets, TRUNK).ok_or("no trunk detected")?;
    let tapped = best(dets, TAPPED_AREA).ok_or("no tapped area detected")?;
    let start = best(dets, START_AREA);
    let end = best(dets, END_AREA);
    if opts.require_end_areas {
        start.ok_or("no start area detected")?;
        end.ok_or("no end area detected")?;
    }
    if trunk.mask.is_none() || tapped.mask.is_none() {
        return Err("trunk and tapped area need masks".into());
    }
    let mut t = Timer(Instant::now());
    let e = |e: crate::Error| e.to_string();

    // 1-2. Registration, the depth-in-colour map and the trunk cloud: pass-through around the
    // median trunk depth, voxel down-sampling (GPU), then the radius filter.
    let chosen: Vec<&Detection> = [Some(tapped), Some(trunk), start, end].into_iter().flatten().collect();
    let mut bits = class_bits(&chosen, color_size.0, color_size.1).map_err(e)?;
    // The tapped area is part of the trunk's surface: count it in the trunk cloud even where the
    // trunk mask leaves it out (a network trained on overlapping instance masks learns a trunk with
    // a hole there, which leaves the slices through the panel with two short arcs).
    merge_class_into(&mut bits, TAPPED_AREA, TRUNK);
    t.lap(&mut r.timing_ms, "class_bits");
    let req = CloudRequest {
        need_bits: FLAG_VALID | FLAG_IN_COLOR | class_bit(TRUNK),
        z_range: opts.z_range,
        median_window_mm: opts.median_window_mm,
        voxel_mm: opts.voxel_mm,
        zmap_rows: line_rows(tapped.box_xyxy, color_size.1),
    };
    let fused = match opts.gpu_stages {
        GpuStages::Fused => {
            if !cloud.as_ref().is_some_and(|c| c.fits(rig)) {
                *cloud = Some(TrunkCloud::new(gpu, rig).map_err(e)?);
            }
            cloud.as_ref().unwrap().run(gpu, depth, &bits, &req).map_err(e)?
        }
        GpuStages::Staged => None,
    };
    let (voxels, zmap) = match fused {
        Some(f) => {
            check_window(f.trunk_pixels, f.median_mm, f.window, opts)?;
            (f.voxels, f.zmap)
        }
        None => staged_cloud(gpu, rig, depth, &bits, &req, opts)?,
    };
    t.lap(&mut r.timing_ms, "gpu_cloud");
    let pts: Vec<[f64; 3]> = voxels.iter().map(|v| v.centroid).collect();
    let kept = match opts.radius_backend {
        RadiusBackend::Grid => radius_filter(&pts, opts.radius_mm, opts.radius_min_others),
        RadiusBackend::Gpu => radius_filter_gpu(gpu, &pts, opts.radius_mm, opts.radius_min_others).map_err(e)?,
    };
    r.trunk_points = kept.iter().map(|&i| pts[i]).collect();
    t.lap(&mut r.timing_ms, "radius_filter");

    // 3. Skeleton.
    let sk = fit_skeleton(&r.trunk_points, &opts.skeleton)?;
    t.lap(&mut r.timing_ms, "skeleton");
    r.skeleton = Some(sk);
    let sk = r.skeleton.as_ref().unwrap();

    // 4. Tapping line.
    let ends = Ends {
        start: start.map(|d| d.box_xyxy),
        end: end.map(|d| d.box_xyxy),
        masks: [start.and_then(|d| d.mask.as_ref()), end.and_then(|d| d.mask.as_ref())],
    };
    let mut cur = current_line_ends(tapped.mask.as_ref().unwrap(), ends, opts.key_step_px)?;
    cur.open_weights = lower_boundary_weights(tapped.outline.as_deref(), &cur.open_boundary);
    let new = match opts.line_source {
        LineSource::Surface => {
            let degree = opts.line_degree.for_mask(tapped.outline.is_some());
            new_line_on_surface(rig, &zmap, depth, sk, &r.trunk_points, &cur, degree, opts)
        }
        LineSource::Cubic | LineSource::Boundary => {
            new_line_in_image(rig, &zmap, depth, sk, &cur, tapped.mask.as_ref().unwrap(), opts)
        }
    };
    r.current = Some(cur);
    let new = new?;
    (r.shift_px, r.new_px, r.new_3d) = (Some(new.shift_px), new.new_px, new.new_3d);
    let cut = new.cut;
    if cut.len() < 2 {
        return Err(format!("new tapping line is shorter than one cut spacing ({} mm)", opts.cut_spacing_mm));
    }
    t.lap(&mut r.timing_ms, "tapping_line");

    // 5. Poses.
    r.poses = poses(&cut, sk);
    t.lap(&mut r.timing_ms, "poses");
    Ok(())
}

/// Mean colour focal length, px.
fn color_focal(rig: &Rig) -> f64 {
    0.5 * (rig.color.fx + rig.color.fy)
}

/// The new line and its cut points.
struct NewLine {
    cut: Vec<[f64; 3]>,
    /// Every 2 mm.
    new_3d: Vec<[f64; 3]>,
    new_px: Vec<[f64; 2]>,
    shift_px: f64,
}

/// The new line on the trunk's surface ([`SurfaceLine`]), its height of `degree` in the arc length.
#[allow(clippy::too_many_arguments)]
fn new_line_on_surface(
    rig: &Rig,
    zmap: &DepthInColor,
    depth: &DepthImage,
    sk: &Skeleton,
    trunk: &[[f64; 3]],
    cur: &CurrentLine,
    degree: usize,
    opts: &PoseOptions,
) -> Result<NewLine, String> {
    let line = SurfaceLine::fit(
        rig,
        zmap,
        depth,
        sk,
        trunk,
        &cur.open_boundary,
        &cur.open_weights,
        [cur.a[0], cur.b[0]],
        degree,
    )?;
    let f = color_focal(rig);
    let shift_mm = match opts.shift {
        Shift::Mm(mm) => mm,
        Shift::Px(px) => px * line.median_depth / f,
    };
    // The new cut lies `shift_mm` further down the trunk (the axis points up).
    let new_3d = line.cut_points(-shift_mm, 2.0);
    let new_px = new_3d.iter().filter_map(|p| rig.color.project(rig.depth_to_color.apply(*p))).collect();
    Ok(NewLine {
        cut: line.cut_points(-shift_mm, opts.cut_spacing_mm),
        new_3d,
        new_px,
        shift_px: shift_mm * f / line.median_depth,
    })
}

/// The paper's new line: QN = Q (or the mask's lower boundary) moved m1 px along E1E2 in the
/// image, lifted to 3D and fitted by the cubic space curve TN.
fn new_line_in_image(
    rig: &Rig,
    zmap: &DepthInColor,
    depth: &DepthImage,
    sk: &Skeleton,
    cur: &CurrentLine,
    tapped: &Mask,
    opts: &PoseOptions,
) -> Result<NewLine, String> {
    let shift_px = match opts.shift {
        Shift::Px(px) => px,
        Shift::Mm(mm) => {
            let mut zs: Vec<f32> = cur.sample(10.0).iter().filter_map(|p| zmap.nearest(p[0], p[1], 3)).collect();
            if zs.is_empty() {
                return Err("no depth along the current tapping line (needed for --shift-mm)".into());
            }
            zs.sort_by(f32::total_cmp);
            mm * color_focal(rig) / zs[zs.len() / 2] as f64
        }
    };
    let new_px: Vec<[f64; 2]> = match opts.line_source {
        LineSource::Boundary => {
            let d = cur.down();
            cur.boundary(tapped, 2.0).into_iter().map(|p| [p[0] + shift_px * d[0], p[1] + shift_px * d[1]]).collect()
        }
        _ => cur.shifted(shift_px, 2.0),
    };
    // Lift QN; drop points that do not lie on the trunk surface (background through mask
    // edges, holes): their distance to the skeleton must be within 30 % of the trunk radius.
    let radius = sk.radius_mm;
    let lifted: Vec<[f64; 3]> = new_px
        .iter()
        .filter_map(|p| lift(rig, zmap, depth, p[0], p[1]))
        .filter(|p| {
            let d = norm(sub(*p, sk.at_height(sk.height_of(*p))));
            (d - radius).abs() <= 0.3 * radius
        })
        .collect();
    if lifted.len() < 4 {
        return Err(format!("only {} points of the new tapping line have depth on the trunk", lifted.len()));
    }
    let tn = SpaceCurve::fit(&lifted).ok_or("cubic space curve of the new line failed")?;
    Ok(NewLine { cut: tn.cut_points(opts.cut_spacing_mm), new_3d: tn.cut_points(2.0), new_px, shift_px })
}

/// Depth-in-colour rows a frame's tapping line can reach: the tapped area's box rows with a
/// margin (the new line lies a shift below the current one; lifting searches 3 px around a pixel).
fn line_rows(b: [f32; 4], height: u32) -> [u32; 2] {
    let margin = 32.0;
    [(b[1] - margin).max(0.0) as u32, ((b[3] + margin) as u32).min(height - 1)]
}

/// A frame's failures at the pass-through: no trunk pixels with depth, or a median outside the
/// absolute window.
fn check_window(trunk_pixels: u64, median: f64, window: [f32; 2], opts: &PoseOptions) -> Result<(), String> {
    if trunk_pixels == 0 {
        return Err("no depth pixels on the trunk mask".into());
    }
    if window[0] > window[1] {
        return Err(format!("trunk median depth {median} mm is outside the pass-through range {:?}", opts.z_range));
    }
    Ok(())
}

/// The GPU stages one by one with a read-back each (the reference [`GpuStages::Staged`]).
fn staged_cloud(
    gpu: &Gpu,
    rig: &Rig,
    depth: &DepthImage,
    bits: &[u32],
    req: &CloudRequest,
    opts: &PoseOptions,
) -> Result<(Vec<Voxel>, DepthInColor), String> {
    let e = |e: crate::Error| e.to_string();
    let reg = register(gpu, rig, depth, bits).map_err(e)?;
    let zmap = reg.read_depth_in_color(gpu).map_err(e)?;
    let hist = reg.depth_histogram(gpu, req.need_bits).map_err(e)?;
    let n_trunk: u64 = hist.iter().map(|&c| c as u64).sum();
    let mut acc = 0u64;
    let median = (0..HIST_BINS as usize)
        .find(|&i| {
            acc += hist[i] as u64;
            acc * 2 >= n_trunk
        })
        .unwrap_or(0) as f64;
    let zlo = opts.z_range[0].max(median - opts.median_window_mm) as f32;
    let zhi = opts.z_range[1].min(median + opts.median_window_mm) as f32;
    check_window(n_trunk, median, [zlo, zhi], opts)?;
    let cloud = GpuCloud { points: &reg.points, flags: &reg.flags, n: reg.len() };
    let keep = pass_through_flags(gpu, &cloud, req.need_bits, [-1e9, -1e9, zlo], [1e9, 1e9, zhi]).map_err(e)?;
    let voxels = voxel_down_sample_kept(gpu, &cloud, &keep, opts.voxel_mm as f32).map_err(e)?;
    Ok((voxels, zmap))
}
