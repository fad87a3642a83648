//! `tapvision pose`: tapping poses for one RGB-D frame or a set of frames (docs/design.md §5).
//! A thin layer over [`crate::geometry::FrameSolver`] and [`crate::geometry::output`].
use super::values::{f32_in, f64_in, imgsz_range, int_in};
use super::{outputs, Outcome};
use crate::detect::{load_labels_as, DetectOptions, Detector, LabelConvention};
use crate::eval::io::load_detections;
use crate::geometry::frame::limits;
use crate::geometry::output::{write_frame_outputs, FRAME_OUTPUTS};
use crate::geometry::{
    BaseFromCamera, DepthImage, FitMethod, FrameResult, FrameSolver, LineDegree, LineSource, PoseOptions,
    RadiusBackend, Rig, Shift,
};
use crate::gpu::Gpu;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// `--line-degree`: `auto` or a degree in [`limits::LINE_DEGREE`].
fn line_degree(s: &str) -> std::result::Result<LineDegree, String> {
    if s.trim() == "auto" {
        return Ok(LineDegree::Auto);
    }
    let r = limits::LINE_DEGREE;
    int_in::<usize>(r.clone())(s)
        .map(LineDegree::Fixed)
        .map_err(|_| format!("must be auto or an integer in {}..={}", r.start(), r.end()))
}

#[derive(clap::Args, Debug)]
// A negative number is a value (and then a range error naming its option), not a flag.
#[command(allow_negative_numbers = true)]
#[command(after_help = "A frame directory holds color.png, depth.png and optionally camera.json and labels.txt; \
--frames takes such a directory, a directory of them, or a text file listing them (one per line). \
Outputs per frame: poses.json, overlay.png, cloud.ply (in --out for --color/--depth, in --out/<frame name> \
for --frames, with --out/summary.json).")]
pub struct Args {
    /// Colour image (PNG/JPEG) of a single frame.
    #[arg(long, requires = "depth", conflicts_with = "frames")]
    pub color: Option<PathBuf>,
    /// Depth image of a single frame: single-channel 16-bit PNG (value × depth_unit_mm = mm, 0 = none).
    #[arg(long, requires = "color")]
    pub depth: Option<PathBuf>,
    /// Frames to run: a frame directory, a directory of frame directories, or a list file.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// camera.json (docs/design.md §5); for --frames, a frame's own camera.json wins.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// YOLO-seg label file (ground-truth masks instead of the network); for --frames, a frame's labels.txt.
    #[arg(long, conflicts_with = "weights")]
    pub labels: Option<PathBuf>,
    /// How the label polygons sit on the pixels: `pixels` = vertices are pixel indices and the
    /// outline's pixels belong to the mask (ultralytics/cv2.fillPoly, Labelme, traced mask
    /// boundaries, `tapvision synth`); `edges` = coordinates over pixel edges, a pixel belongs
    /// when its centre is inside (COCO/pycocotools, CVAT).
    #[arg(long, value_enum, default_value = "pixels")]
    pub label_convention: LabelConvention,
    /// Detector weights (safetensors): run YOLOv8n-rubber first.
    #[arg(long, conflicts_with = "detections")]
    pub weights: Option<PathBuf>,
    /// Detections saved by `tapvision detect` instead of running the network: its JSON for one
    /// frame, or for --frames a folder holding `<frame name>.json` (detect names its outputs by
    /// image stem). Lets the geometry be re-run without the detector.
    #[arg(long, conflicts_with = "labels")]
    pub detections: Option<PathBuf>,
    /// Detection confidence threshold (a detection needs score > conf), for --weights and --detections.
    #[arg(long, default_value_t = 0.25, value_parser = f32_in(0.0..=1.0))]
    pub conf: f32,
    /// With --weights: letterbox size (default: the weights' imgsz metadata, else 640).
    #[arg(long, value_parser = int_in::<u32>(imgsz_range()))]
    pub imgsz: Option<u32>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Per-slice centre model: the Sampson ellipse's shape shared along the trunk with each
    /// slice's centre fitted to it (cylinder, default), the paper's ellipse by Sampson distance
    /// per slice, its algebraic conic, a Taubin circle, or a geometric circle.
    #[arg(long, value_enum, default_value = "cylinder")]
    pub fit: FitMethod,
    /// Shift m1 of the new line below the current one, in colour pixels (instead of --shift-mm).
    #[arg(long, conflicts_with = "shift_mm", value_parser = f64_in(limits::SHIFT_PX))]
    pub shift_px: Option<f64>,
    /// Shift m1 in mm, converted to pixels at the median depth of the current line.
    #[arg(long, default_value_t = 2.0, value_parser = f64_in(limits::SHIFT_MM))]
    pub shift_mm: f64,
    /// Pass-through depth window: nearest depth kept, mm.
    #[arg(long, default_value_t = 300.0, value_parser = f64_in(limits::Z_MM))]
    pub z_min: f64,
    /// Pass-through depth window: farthest depth kept, mm.
    #[arg(long, default_value_t = 3000.0, value_parser = f64_in(limits::Z_MM))]
    pub z_max: f64,
    /// Keep trunk points within ± this of the trunk's median depth, mm.
    #[arg(long, default_value_t = 400.0, value_parser = f64_in(limits::MEDIAN_WINDOW_MM))]
    pub median_window_mm: f64,
    /// Voxel edge (world-anchored grid floor(p / v)), mm.
    #[arg(long, default_value_t = 5.0, value_parser = f64_in(limits::VOXEL_MM))]
    pub voxel_mm: f64,
    /// Radius outlier filter radius (inclusive), mm.
    #[arg(long, default_value_t = 15.0, value_parser = f64_in(limits::RADIUS_MM))]
    pub radius_mm: f64,
    /// Radius filter: minimum number of *other* points within the radius.
    #[arg(long, default_value_t = 6, value_parser = int_in::<usize>(limits::RADIUS_MIN_OTHERS))]
    pub radius_min: usize,
    /// Radius filter implementation.
    #[arg(long, value_enum, default_value = "grid")]
    pub radius_backend: RadiusBackend,
    /// Slice thickness along the trunk axis, mm.
    #[arg(long, default_value_t = 20.0, value_parser = f64_in(limits::SLICE_MM))]
    pub slice_mm: f64,
    /// Minimum points per slice.
    #[arg(long, default_value_t = 20, value_parser = int_in::<usize>(limits::SLICE_MIN_POINTS))]
    pub slice_min_points: usize,
    /// Smallest accepted slice radius, mm.
    #[arg(long, default_value_t = 30.0, value_parser = f64_in(limits::SLICE_RADIUS_MM))]
    pub radius_min_mm: f64,
    /// Largest accepted slice radius, mm.
    #[arg(long, default_value_t = 400.0, value_parser = f64_in(limits::SLICE_RADIUS_MM))]
    pub radius_max_mm: f64,
    /// Expected noise of the slice centres: the smoothing spline's residual RMS, mm.
    #[arg(long, default_value_t = 2.0, value_parser = f64_in(limits::SMOOTH_MM))]
    pub smooth_mm: f64,
    /// How the new line is made: `surface` = the mask's lower boundary fitted on the trunk
    /// (height and radius over the angle around the skeleton) and moved down the axis; `cubic` =
    /// the paper's cubic Q moved along E1E2 in the image; `boundary` = the boundary itself moved
    /// in the image (both lifted and smoothed by TN's 3D cubic).
    #[arg(long, value_enum, default_value = "surface")]
    pub line_source: LineSource,
    /// With --line-source surface: degree of the cut's height over the arc length around the
    /// trunk (1 = constant slope, a helix on a round trunk; 2 lets the slope change once; 3).
    /// `auto`: 2 where the tapped area is a label's outline, 1 where it is the network's mask.
    #[arg(long, default_value = "auto", value_parser = line_degree)]
    pub line_degree: LineDegree,
    /// Key-point spacing along the current line, px (the paper: 10; every column averages the
    /// mask's pixel steps better).
    #[arg(long, default_value_t = 1, value_parser = int_in::<u32>(limits::KEY_STEP_PX))]
    pub key_step_px: u32,
    /// Cut-point spacing along the new line, mm.
    #[arg(long, default_value_t = 10.0, value_parser = f64_in(limits::CUT_SPACING_MM))]
    pub cut_spacing_mm: f64,
    /// Fail frames without a detected start or end area. By default a missing end of the cut is
    /// taken from the tapped-area mask and poses.json says so (`tapping_line.a_source`/`b_source`).
    #[arg(long)]
    pub require_end_areas: bool,
    /// Write poses.json in the robot's base frame: a JSON file with the hand-eye transform
    /// p_base = R p_camera + t, as `matrix` (4x4, mm) or `rotation` (3x3) or `quaternion_xyzw`
    /// with `translation_mm` or `translation_m` (docs/geometry.md, "Robot frame").
    #[arg(long, value_name = "T.json")]
    pub base_from_camera: Option<PathBuf>,
    #[command(flatten)]
    pub device: super::values::DeviceArgs,
}

impl Args {
    /// The library options these arguments give (checked by [`PoseOptions::validate`]).
    pub fn options(&self) -> PoseOptions {
        let d = PoseOptions::default();
        PoseOptions {
            z_range: [self.z_min, self.z_max],
            median_window_mm: self.median_window_mm,
            voxel_mm: self.voxel_mm,
            radius_mm: self.radius_mm,
            radius_min_others: self.radius_min,
            radius_backend: self.radius_backend,
            skeleton: crate::geometry::skeleton::SkeletonOptions {
                slice_mm: self.slice_mm,
                min_points: self.slice_min_points,
                radius_range: [self.radius_min_mm, self.radius_max_mm],
                fit: self.fit,
                smooth_sigma_mm: self.smooth_mm,
                ..d.skeleton.clone()
            },
            key_step_px: self.key_step_px,
            line_source: self.line_source,
            line_degree: self.line_degree,
            require_end_areas: self.require_end_areas,
            shift: match self.shift_px {
                Some(px) => Shift::Px(px),
                None => Shift::Mm(self.shift_mm),
            },
            cut_spacing_mm: self.cut_spacing_mm,
            ..d
        }
    }
}

/// One frame's inputs.
struct FrameFiles {
    name: String,
    color: PathBuf,
    depth: PathBuf,
    camera: Option<PathBuf>,
    labels: Option<PathBuf>,
}

fn frame_dir(dir: &Path) -> Option<FrameFiles> {
    let color = ["color.png", "color.jpg"].iter().map(|n| dir.join(n)).find(|p| p.is_file())?;
    let depth = dir.join("depth.png");
    if !depth.is_file() {
        return None;
    }
    let opt = |n: &str| Some(dir.join(n)).filter(|p| p.is_file());
    Some(FrameFiles {
        name: dir.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "frame".into()),
        color,
        depth,
        camera: opt("camera.json"),
        labels: opt("labels.txt"),
    })
}

fn list_frames(path: &Path) -> Result<Vec<FrameFiles>> {
    if path.is_file() {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let base = path.parent().unwrap_or(Path::new("."));
        return text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(|l| {
                let p = base.join(l);
                frame_dir(&p).ok_or_else(|| Error::io(&p, "not a frame directory (needs color.png and depth.png)"))
            })
            .collect();
    }
    if let Some(f) = frame_dir(path) {
        return Ok(vec![f]);
    }
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| Error::io(path, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    let frames: Vec<FrameFiles> = dirs.iter().filter_map(|d| frame_dir(d)).collect();
    if frames.is_empty() {
        return Err(Error::io(path, "no frames found (frame directories hold color.png and depth.png)"));
    }
    Ok(frames)
}

impl FrameFiles {
    /// Every file this frame reads, as far as known before running.
    fn inputs(&self, args: &Args) -> Vec<PathBuf> {
        let own = [Some(&self.color), Some(&self.depth), self.camera.as_ref(), self.labels.as_ref()];
        let shared =
            [args.camera.as_ref(), args.labels.as_ref(), args.weights.as_ref(), args.base_from_camera.as_ref()];
        let mut v: Vec<PathBuf> = own.into_iter().chain(shared).flatten().cloned().collect();
        if let Some(d) = &args.detections {
            v.push(detections_file(d, &self.name));
        }
        v
    }
}

/// The detections JSON of frame `name`: `path` itself, or `<path>/<name>.json` for a folder.
fn detections_file(path: &Path, name: &str) -> PathBuf {
    if path.is_dir() {
        path.join(format!("{name}.json"))
    } else {
        path.to_path_buf()
    }
}

/// Refuse before any work when outputs would overwrite inputs or each other: two frames of
/// one name (from different folders of a list file) would write the same folder.
fn check_outputs(args: &Args, frames: &[FrameFiles], single: bool) -> Result<()> {
    let dir_of = |f: &FrameFiles| if single { args.out.clone() } else { args.out.join(&f.name) };
    if !single {
        let dirs: Vec<(String, PathBuf)> =
            frames.iter().map(|f| (f.name.clone(), f.color.parent().unwrap_or(Path::new(".")).to_path_buf())).collect();
        outputs::refuse_shared_outputs(dirs.iter().map(|(n, d)| (n.clone(), d.as_path())), "frame name")?;
    }
    let inputs: Vec<PathBuf> = frames.iter().flat_map(|f| f.inputs(args)).collect();
    let mut writes: Vec<PathBuf> = frames.iter().flat_map(|f| FRAME_OUTPUTS.map(|n| dir_of(f).join(n))).collect();
    if !single {
        writes.push(args.out.join("summary.json"));
    }
    outputs::refuse_overwriting_inputs(&inputs, &writes)
}

#[allow(clippy::too_many_arguments)]
fn run_frame(
    gpu: &Gpu,
    solver: &mut FrameSolver,
    detector: Option<&mut Detector>,
    args: &Args,
    f: &FrameFiles,
    out: &Path,
    opts: &PoseOptions,
    base: Option<&BaseFromCamera>,
) -> Result<FrameResult> {
    let camera = f
        .camera
        .as_ref()
        .or(args.camera.as_ref())
        .ok_or_else(|| Error::input(format!("{}: no camera.json (use --camera)", f.name)))?;
    let rig = Rig::load(camera)?;
    let color = image::open(&f.color).map_err(|e| Error::io(&f.color, e))?.to_rgb8();
    let depth = DepthImage::load(&f.depth)?;
    let (w, h) = color.dimensions();
    let mut detect_ms = None;
    let dets = if let Some(detector) = detector {
        let (dets, t) = detector.detect_timed(&color)?;
        detect_ms = Some(t.total_ms());
        dets
    } else if let Some(path) = &args.detections {
        let file = detections_file(path, &f.name);
        let (size, dets) = load_detections(&file)?;
        if size != (w, h) {
            return Err(Error::input(format!(
                "{}: detections are for a {}x{} image, the colour image is {w}x{h}",
                file.display(),
                size.0,
                size.1
            )));
        }
        // Saved detections may come from a low-threshold run (evaluation saves conf 0.001).
        dets.into_iter().filter(|d| d.score > args.conf).collect()
    } else {
        let labels =
            f.labels.as_ref().or(args.labels.as_ref()).ok_or_else(|| {
                Error::input(format!("{}: no labels (use --labels, --weights or --detections)", f.name))
            })?;
        load_labels_as(labels, w, h, args.label_convention)?
    };
    let mut result = solver.solve(gpu, &rig, (w, h), &depth, &dets, opts);
    if let Some(ms) = detect_ms {
        result.timing_ms.insert("detection".into(), ms);
    }
    write_frame_outputs(out, &color, &rig, &dets, &result, base)?;
    Ok(result)
}

/// Exit status 2 ([`Outcome::SomeFramesFailed`]) when a frame has no poses.
pub fn run(args: Args) -> Result<Outcome> {
    let frames = match (&args.color, &args.depth, &args.frames) {
        (Some(c), Some(d), None) => {
            vec![FrameFiles { name: "frame".into(), color: c.clone(), depth: d.clone(), camera: None, labels: None }]
        }
        (None, None, Some(f)) => list_frames(f)?,
        _ => return Err(Error::input("give --color and --depth for one frame, or --frames")),
    };
    if args.weights.is_none()
        && args.labels.is_none()
        && args.detections.is_none()
        && frames.iter().any(|f| f.labels.is_none())
    {
        return Err(Error::input("give --labels (YOLO-seg), --weights or --detections"));
    }
    if args.camera.is_none() && frames.iter().any(|f| f.camera.is_none()) {
        return Err(Error::input("give --camera camera.json"));
    }
    let opts = args.options();
    opts.validate()?;
    check_outputs(&args, &frames, args.color.is_some())?;
    let base = args.base_from_camera.as_ref().map(BaseFromCamera::load).transpose()?;
    let gpu = args.device.open()?;
    // One solver for all frames: the trunk cloud's GPU buffers are made once per rig.
    let mut solver = FrameSolver::default();
    // One detector for all frames: weights uploaded once, per-size plans reused.
    let mut detector = match &args.weights {
        Some(w) => Some(Detector::new(
            &gpu,
            w,
            DetectOptions {
                imgsz: args.imgsz,
                post: crate::detect::PostOptions { conf: args.conf, ..Default::default() },
                ..Default::default()
            },
        )?),
        None => None,
    };
    if args.color.is_some() {
        let r = run_frame(&gpu, &mut solver, detector.as_mut(), &args, &frames[0], &args.out, &opts, base.as_ref())?;
        match &r.failure {
            None => println!("ok: {} poses → {}", r.poses.len(), args.out.join("poses.json").display()),
            Some(reason) => println!("failed: {reason} → {}", args.out.join("poses.json").display()),
        }
        return Ok(Outcome::from_failures(!r.ok()));
    }
    let bar = indicatif::ProgressBar::new(frames.len() as u64);
    let mut summary = Vec::new();
    let (mut ok, mut total_ms) = (0usize, 0.0f64);
    for f in &frames {
        bar.set_message(f.name.clone());
        let out = args.out.join(&f.name);
        let entry = match run_frame(&gpu, &mut solver, detector.as_mut(), &args, f, &out, &opts, base.as_ref()) {
            Ok(r) => {
                ok += r.ok() as usize;
                total_ms += r.timing_ms.get("total").copied().unwrap_or(0.0);
                serde_json::json!({"frame": f.name, "status": if r.ok() {"ok"} else {"failed"}, "reason": r.failure, "poses": r.poses.len()})
            }
            Err(e) => serde_json::json!({"frame": f.name, "status": "error", "reason": e.to_string(), "poses": 0}),
        };
        summary.push(entry);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let doc = serde_json::json!({"frames": frames.len(), "ok": ok, "mean_ms": total_ms / frames.len() as f64, "results": summary});
    crate::files::write_file(
        args.out.join("summary.json"),
        serde_json::to_string_pretty(&doc).unwrap_or_default().as_bytes(),
    )?;
    println!("{ok}/{} frames solved → {}", frames.len(), args.out.join("summary.json").display());
    Ok(Outcome::from_failures(ok < frames.len()))
}
