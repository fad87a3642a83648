//! `tapvision demo`: the whole pipeline on a few held-out synthetic frames (one per lighting
//! mode) with the bundled model, and the same frames solved again from their ground-truth
//! masks, so a newcomer sees what the network and what the geometry each contribute.
//!
//! The frames are rendered on the spot from a fixed seed that no training set used
//! (`tapvision synth` is deterministic), so nothing large needs to be shipped.
use super::values::{f32_in, wxh_in};
use crate::detect::{labels::polygons_to_detections, DetectOptions, Detection, Detector, PostOptions, CLASS_NAMES};
use crate::eval::{evaluate_sample, PosesFile, SampleResult};
use crate::geometry::output::write_frame_outputs;
use crate::geometry::{solve_frame, DepthImage, FitMethod, FrameResult, PoseOptions, Rig};
use crate::gpu::Gpu;
use crate::synth::dataset::COLOR_SIDE;
use crate::synth::{dataset::write_frame_files, frame_seed, render_frame, Lighting, SceneRanges};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
// A negative number is a value (and then a range error naming its option), not a flag.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Output folder: one sub-folder per frame with the inputs, poses.json, overlay.png and cloud.ply.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Detector weights (default: the bundled model).
    #[arg(long, default_value = "models/yolov8n-rubber.safetensors")]
    pub weights: PathBuf,
    /// Seed of the demo frames (held out: the bundled model was trained on seeds 1, 2 and 3).
    #[arg(long, default_value_t = 20261214)]
    pub seed: u64,
    /// Colour image size WxH of the rendered frames (the bundled model was trained on 640x360).
    #[arg(long, default_value = "640x360", value_parser = wxh_in(64..=*COLOR_SIDE.end()))]
    pub size: (u32, u32),
    /// Detection confidence threshold.
    #[arg(long, default_value_t = 0.25, value_parser = f32_in(0.0..=1.0))]
    pub conf: f32,
    /// Per-slice centre model of the trunk skeleton.
    #[arg(long, value_enum, default_value = "ellipse")]
    pub fit: FitMethod,
    #[command(flatten)]
    pub device: super::values::DeviceArgs,
}

/// One pass (network or ground truth) over one frame.
struct Pass {
    detections: usize,
    result: FrameResult,
    score: SampleResult,
    detect_ms: Option<f64>,
}

/// One rendered frame of the demo, with what it is scored against.
struct DemoFrame<'a> {
    id: &'a str,
    rig: &'a Rig,
    color: &'a image::RgbImage,
    depth: &'a DepthImage,
    truth: &'a crate::synth::Truth,
}

fn solve_and_write(
    gpu: &Gpu,
    f: &DemoFrame,
    dets: &[Detection],
    opts: &PoseOptions,
    dir: &Path,
) -> Result<(FrameResult, SampleResult)> {
    let (rig, color, depth, truth, id) = (f.rig, f.color, f.depth, f.truth, f.id);
    let result = solve_frame(gpu, rig, color.dimensions(), depth, dets, opts);
    write_frame_outputs(dir, color, rig, dets, &result, None)?;
    let poses = dir.join("poses.json");
    // Score exactly what a user gets: the poses.json just written.
    let bytes = crate::files::read_file(&poses)?;
    let est: PosesFile = serde_json::from_slice(&bytes).map_err(|e| Error::io(&poses, e))?;
    Ok((result.clone(), evaluate_sample(id, truth, Some(&est))))
}

fn count_by_class(dets: &[Detection]) -> String {
    let mut n = [0usize; 4];
    for d in dets {
        if let Some(c) = n.get_mut(d.class_id as usize) {
            *c += 1;
        }
    }
    format!("{}/{}/{}/{}", n[0], n[1], n[2], n[3])
}

pub fn run(args: Args) -> Result<()> {
    let (cw, ch) = args.size;
    if !args.weights.exists() {
        return Err(Error::io(
            &args.weights,
            "bundled model not found (run the demo from the repository root, or give --weights)",
        ));
    }
    let gpu = args.device.open()?;
    let mut detector = Detector::new(
        &gpu,
        &args.weights,
        DetectOptions { post: PostOptions { conf: args.conf, ..Default::default() }, ..Default::default() },
    )?;
    let rig = Rig::kinect_v2().with_color_size(cw, ch);
    let mut opts = PoseOptions::default();
    opts.skeleton.fit = args.fit;
    println!("tapvision demo: adapter {}", gpu.describe());
    println!(
        "model {} (imgsz {}), frames {cw}x{ch} + 512x424 depth, seed {}",
        args.weights.display(),
        detector.imgsz(),
        args.seed
    );

    let modes = [("sunny", Lighting::Sunny), ("cloudy", Lighting::Cloudy), ("night", Lighting::Night)];
    let mut rows = Vec::new();
    for (i, (name, lighting)) in modes.iter().enumerate() {
        let id = format!("{i}_{name}");
        let dir = args.out.join(&id);
        let frame = render_frame(frame_seed(args.seed, i as u64), &rig, &SceneRanges::default(), Some(*lighting), None);
        write_frame_files(&frame, &dir.join("input"))?;
        let color = frame.rendered.color.clone();
        let depth = DepthImage {
            width: frame.rendered.depth.width(),
            height: frame.rendered.depth.height(),
            data: frame.rendered.depth.as_raw().clone(),
        };

        // 1. The network: detection → poses.
        let (dets, t) = detector.detect_timed(&color)?;
        let shot = DemoFrame { id: &id, rig: &rig, color: &color, depth: &depth, truth: &frame.truth };
        let (mut result, score) = solve_and_write(&gpu, &shot, &dets, &opts, &dir)?;
        result.timing_ms.insert("detection".into(), t.total_ms());
        let net = Pass { detections: dets.len(), result, score, detect_ms: Some(t.total_ms()) };
        let net_classes = count_by_class(&dets);

        // 2. Ground-truth masks: the geometry alone.
        let gt_dets = polygons_to_detections(&frame.polygons, cw, ch, crate::synth::contour::LABEL_CONVENTION);
        let gt_dir = dir.join("ground_truth_masks");
        let (result, score) = solve_and_write(&gpu, &shot, &gt_dets, &opts, &gt_dir)?;
        let gt = Pass { detections: gt_dets.len(), result, score, detect_ms: None };
        rows.push((id, net_classes, net, gt));
    }

    println!();
    println!(
        "{:<10} {:<6} {:>5} {:<9} {:<44} {:>4} {:>8} {:>8}  errors vs truth: |dx| |dy| |dz| mm, a o n deg",
        "frame", "masks", "dets", "per class", "status", "cuts", "det ms", "pose ms"
    );
    println!("{:>23}  ({})", "", CLASS_NAMES.join("/"));
    for (id, classes, net, gt) in &rows {
        for (label, p, cls) in [("network", net, classes.as_str()), ("truth", gt, "")] {
            let status = match &p.result.failure {
                None => "ok".to_string(),
                Some(r) => format!("failed: {}", r.chars().take(36).collect::<String>()),
            };
            let pose_ms = p.result.timing_ms.get("total").copied().unwrap_or(0.0);
            let errs = if p.score.returned {
                let e = p.score.mean_err;
                format!(
                    "{:.2} {:.2} {:.2} | {:.1} {:.1} {:.1}{}",
                    e[0],
                    e[1],
                    e[2],
                    e[3],
                    e[4],
                    e[5],
                    if p.score.success { "  success" } else { "  (over 2 mm / 4 deg)" }
                )
            } else {
                "-".to_string()
            };
            let det_ms = p.detect_ms.map_or("-".to_string(), |m| format!("{m:.0}"));
            println!(
                "{:<10} {:<6} {:>5} {:<9} {:<44} {:>4} {:>8} {:>8.0}  {}",
                if label == "network" { id.as_str() } else { "" },
                label,
                p.detections,
                cls,
                status,
                p.result.poses.len(),
                det_ms,
                pose_ms,
                errs
            );
        }
    }
    let ok_net = rows.iter().filter(|r| r.2.score.success).count();
    let ok_gt = rows.iter().filter(|r| r.3.score.success).count();
    println!();
    println!(
        "pose success (≤ 2 mm, ≤ 4°): network {ok_net}/{n}, ground-truth masks {ok_gt}/{n}; outputs in {}",
        args.out.display(),
        n = rows.len()
    );
    Ok(())
}
