//! Per-stage timing of the pose pipeline on a rendered 512×424 depth + 1920×1080 colour frame
//! (the truth renderer of the tests), the GPU stages fused into one submit against stage by stage
//! in turns (same run), with each per-slice fit; and the radius filter on the frame's voxelised
//! trunk cloud both ways (grid vs GPU brute force). Median of `GEOMETRY_BENCH_RUNS`
//! (default 7) runs after one warm-up (pipeline compilation, buffers). `GEOMETRY_BENCH_FITS`
//! (e.g. `cylinder,circle`) times only those fits, `GEOMETRY_BENCH_RADIUS=0` skips the radius
//! filter comparison (for profiling one path).
//!
//!     cargo bench --bench geometry
#[path = "../tests/geometry_scene/mod.rs"]
mod geometry_scene;

use std::collections::BTreeMap;
use std::time::Instant;
use tapvision::geometry::cloud::{radius_filter, radius_filter_gpu};
use tapvision::geometry::{solve_frame, FitMethod, FrameSolver, GpuStages, PoseOptions, Rig};
use tapvision::gpu::Gpu;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let runs: usize = std::env::var("GEOMETRY_BENCH_RUNS").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
    let gpu = Gpu::new().expect("a Vulkan adapter");
    println!("adapter: {}", gpu.describe());
    let mut scene = geometry_scene::Scene::random(3, 0.92);
    scene.rig = Rig::kinect_v2();
    let frame = scene.render();
    let size = (scene.rig.color.width, scene.rig.color.height);
    let only = std::env::var("GEOMETRY_BENCH_FITS").ok();
    let fits = [FitMethod::Cylinder, FitMethod::Ellipse, FitMethod::Circle, FitMethod::Geometric, FitMethod::Conic];
    let wanted = |fit: &FitMethod| {
        only.as_deref().is_none_or(|o| o.split(',').any(|n| n.trim().eq_ignore_ascii_case(&format!("{fit:?}"))))
    };
    for fit in fits.into_iter().filter(wanted) {
        let paths = [GpuStages::Staged, GpuStages::Fused];
        let mut solver = FrameSolver::default();
        let opts = |stages| PoseOptions {
            gpu_stages: stages,
            skeleton: tapvision::geometry::skeleton::SkeletonOptions { fit, ..Default::default() },
            ..Default::default()
        };
        let mut points = 0;
        for stages in paths {
            let warm = solver.solve(&gpu, &scene.rig, size, &frame.depth, &frame.detections, &opts(stages));
            assert!(warm.ok(), "{:?}", warm.failure);
            points = warm.trunk_points.len();
        }
        let mut stages: [BTreeMap<String, Vec<f64>>; 2] = Default::default();
        for _ in 0..runs {
            for (k, path) in paths.iter().enumerate() {
                let r = solver.solve(&gpu, &scene.rig, size, &frame.depth, &frame.detections, &opts(*path));
                for (name, v) in r.timing_ms {
                    stages[k].entry(name).or_default().push(v);
                }
            }
        }
        for (path, st) in paths.iter().zip(stages.iter_mut()) {
            let line: Vec<String> = st.iter_mut().map(|(k, v)| format!("{k} {:.1}", median(v))).collect();
            println!(
                "--fit {fit:?}, {path:?} GPU stages ({points} trunk points, median ms of {runs}): {}",
                line.join(", ")
            );
        }
    }
    if std::env::var("GEOMETRY_BENCH_RADIUS").is_ok_and(|v| v == "0") {
        return;
    }
    // Radius filter both ways on the voxelised (unfiltered) trunk cloud of this frame.
    // Keep everything: the cloud the filter sees in the pipeline.
    let opts = PoseOptions { radius_min_others: 0, ..PoseOptions::default() };
    let r = solve_frame(&gpu, &scene.rig, size, &frame.depth, &frame.detections, &opts);
    let pts = r.trunk_points;
    let _ = radius_filter_gpu(&gpu, &pts, 15.0, 6).unwrap(); // warm-up
    let (mut gr, mut gp) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        let t = Instant::now();
        let a = radius_filter(&pts, 15.0, 6);
        gr.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let b = radius_filter_gpu(&gpu, &pts, 15.0, 6).unwrap();
        gp.push(t.elapsed().as_secs_f64() * 1e3);
        assert_eq!(a, b);
    }
    println!(
        "radius filter on {} points: grid {:.2} ms, GPU brute force {:.2} ms (median of {runs})",
        pts.len(),
        median(&mut gr),
        median(&mut gp)
    );
}
