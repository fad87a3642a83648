//! End to end on rendered RGB-D frames with exact truth (tests/geometry_scene): labels →
//! registration → trunk cloud → skeleton → new line → poses, scored as docs/design.md §6 (a frame
//! succeeds when its mean errors are ≤ 2 mm per axis and ≤ 4° per vector).
mod geometry_scene;
use geometry_scene::{pose_errors, Scene};
use tapvision::geometry::{solve_frame, FitMethod, LineDegree, LineSource, PoseOptions};
use tapvision::gpu::Gpu;

const FRAMES: u64 = 20;

fn run_family(gpu: &Gpu, frames: u64, ratio: f64, noise: f64, fit: FitMethod) -> (usize, [f64; 6], Vec<String>) {
    run_family_with(gpu, frames, ratio, noise, fit, LineSource::Cubic)
}

fn run_family_with(
    gpu: &Gpu,
    frames: u64,
    ratio: f64,
    noise: f64,
    fit: FitMethod,
    src: LineSource,
) -> (usize, [f64; 6], Vec<String>) {
    let mut ok = 0;
    let mut sum = [0.0; 6];
    let mut notes = Vec::new();
    for k in 0..frames {
        let mut scene = Scene::random(k, ratio);
        scene.depth_noise_mm = noise;
        let frame = scene.render();
        let mut opts = PoseOptions::default();
        opts.skeleton.fit = fit;
        opts.line_source = src;
        let (w, h) = (scene.rig.color.width, scene.rig.color.height);
        let r = solve_frame(gpu, &scene.rig, (w, h), &frame.depth, &frame.detections, &opts);
        if let Some(reason) = &r.failure {
            notes.push(format!("frame {k}: failed: {reason}"));
            continue;
        }
        let e = pose_errors(&r.poses, &frame.truth);
        for i in 0..6 {
            sum[i] += e[i];
        }
        let good = e[..3].iter().all(|&v| v <= 2.0) && e[3..].iter().all(|&v| v <= 4.0);
        if good {
            ok += 1;
        } else {
            notes.push(format!("frame {k}: errors {:?}", e.map(|v| (v * 100.0).round() / 100.0)));
        }
    }
    (ok, sum.map(|v| v / frames as f64), notes)
}

fn report(name: &str, ratio: f64, noise: f64, fit: FitMethod, gpu: &Gpu) -> usize {
    report_n(name, FRAMES, ratio, noise, fit, gpu)
}

fn report_n(name: &str, frames: u64, ratio: f64, noise: f64, fit: FitMethod, gpu: &Gpu) -> usize {
    let (ok, mean, notes) = run_family(gpu, frames, ratio, noise, fit);
    eprintln!(
        "{name} (rw/ru = {ratio}, depth σ {noise} mm, --fit {fit:?}): {ok}/{frames} frames within 2 mm / 4°; mean |dx| {:.2} |dy| {:.2} |dz| {:.2} mm, a {:.2}° o {:.2}° n {:.2}°",
        mean[0], mean[1], mean[2], mean[3], mean[4], mean[5]
    );
    for n in notes {
        eprintln!("  {n}");
    }
    ok
}

#[test]
fn circular_trunks_default_fit_meets_the_paper_criterion() {
    let gpu = Gpu::new().unwrap();
    let ok = report("circular", 1.0, 0.0, FitMethod::Ellipse, &gpu);
    assert!(ok as f64 >= 0.95 * FRAMES as f64, "{ok}/{FRAMES}");
    let ok = report("circular", 1.0, 0.0, FitMethod::Circle, &gpu);
    assert!(ok as f64 >= 0.95 * FRAMES as f64, "circle fit {ok}/{FRAMES}");
}

#[test]
fn elliptic_trunks_compare_fit_methods() {
    let gpu = Gpu::new().unwrap();
    let circle = report("elliptic", 0.92, 0.0, FitMethod::Circle, &gpu);
    let geometric = report("elliptic", 0.92, 0.0, FitMethod::Geometric, &gpu);
    let conic = report("elliptic", 0.92, 0.0, FitMethod::Conic, &gpu);
    let ellipse = report("elliptic", 0.92, 0.0, FitMethod::Ellipse, &gpu);
    let best = circle.max(geometric).max(conic);
    assert!(best as f64 >= 0.95 * FRAMES as f64, "best method {best}/{FRAMES}");
    assert!(ellipse as f64 >= 0.95 * FRAMES as f64, "default (Sampson ellipse) {ellipse}/{FRAMES}");
}

#[test]
fn noisy_depth_compare_fit_methods() {
    // ToF-like Gaussian depth noise (σ = 2 mm at ~1 m) on circular and elliptic trunks.
    let gpu = Gpu::new().unwrap();
    let n = 10;
    let c = report_n("circular+noise", n, 1.0, 2.0, FitMethod::Circle, &gpu);
    let _ = report_n("circular+noise", n, 1.0, 2.0, FitMethod::Conic, &gpu);
    let e = report_n("elliptic+noise", n, 0.92, 2.0, FitMethod::Circle, &gpu);
    let _ = report_n("elliptic+noise", n, 0.92, 2.0, FitMethod::Conic, &gpu);
    assert!(c.min(e) as f64 >= 0.8 * n as f64, "circle fit on noisy depth: {c}, {e} of {n}");
    let ce = report_n("circular+noise", n, 1.0, 2.0, FitMethod::Ellipse, &gpu);
    let ee = report_n("elliptic+noise", n, 0.92, 2.0, FitMethod::Ellipse, &gpu);
    assert!(ce.min(ee) as f64 >= 0.8 * n as f64, "Sampson ellipse on noisy depth: {ce}, {ee} of {n}");
}

#[test]
fn failures_are_reported_not_guessed() {
    let gpu = Gpu::new().unwrap();
    let scene = Scene::random(5, 1.0);
    let frame = scene.render();
    let size = (scene.rig.color.width, scene.rig.color.height);
    let opts = PoseOptions::default();
    let without = |class: u32| frame.detections.iter().filter(|d| d.class_id != class).cloned().collect::<Vec<_>>();
    for (class, what) in [(1, "no trunk"), (0, "no tapped area")] {
        let r = solve_frame(&gpu, &scene.rig, size, &frame.depth, &without(class), &opts);
        let reason = r.failure.clone().unwrap_or_default();
        assert!(reason.contains(what), "{what}: {reason}");
        assert!(r.poses.is_empty());
    }
    // A missing start or end area: that end of the cut comes from the tapped-area mask (and the
    // result says so), or, with `require_end_areas`, the frame fails.
    let strict_ends = PoseOptions { require_end_areas: true, ..PoseOptions::default() };
    for (class, what) in [(2, "no start area"), (3, "no end area")] {
        let r = solve_frame(&gpu, &scene.rig, size, &frame.depth, &without(class), &strict_ends);
        let reason = r.failure.clone().unwrap_or_default();
        assert!(reason.contains(what), "{what}: {reason}");
        assert!(r.poses.is_empty());
        let r = solve_frame(&gpu, &scene.rig, size, &frame.depth, &without(class), &opts);
        assert!(r.ok(), "{what} with the mask fallback: {:?}", r.failure);
        let cur = r.current.as_ref().unwrap();
        let (src, other) = if class == 2 { (cur.a_source, cur.b_source) } else { (cur.b_source, cur.a_source) };
        assert_eq!(src, "tapped_area_mask");
        assert!(other == "start_area" || other == "end_area");
        let e = pose_errors(&r.poses, &frame.truth);
        assert!(
            e[..3].iter().all(|&v| v <= 2.0) && e[3..].iter().all(|&v| v <= 4.0),
            "{what}, mask fallback: errors {e:?}"
        );
    }
    // No depth at all.
    let mut empty = frame.depth.clone();
    empty.data.iter_mut().for_each(|v| *v = 0);
    let r = solve_frame(&gpu, &scene.rig, size, &empty, &frame.detections, &opts);
    assert!(r.failure.as_deref().unwrap_or("").contains("no depth"), "{:?}", r.failure);
    // Too few slices: a demand no trunk can meet.
    let mut strict = PoseOptions::default();
    strict.skeleton.min_points = 100_000;
    let r = solve_frame(&gpu, &scene.rig, size, &frame.depth, &frame.detections, &strict);
    assert!(r.failure.as_deref().unwrap_or("").contains("too few trunk points"), "{:?}", r.failure);
    // Wrong colour size.
    let r = solve_frame(&gpu, &scene.rig, (640, 480), &frame.depth, &frame.detections, &opts);
    assert!(r.failure.as_deref().unwrap_or("").contains("640x480"), "{:?}", r.failure);
    // And the unmodified frame solves.
    assert!(solve_frame(&gpu, &scene.rig, size, &frame.depth, &frame.detections, &opts).ok());
}

#[test]
fn boundary_line_source_against_the_papers_cubic() {
    // --line-source boundary on the circular family (compare with the cubic default above).
    let gpu = Gpu::new().unwrap();
    let (ok, mean, notes) = run_family_with(&gpu, FRAMES, 1.0, 0.0, FitMethod::Circle, LineSource::Boundary);
    eprintln!(
        "circular, --line-source boundary: {ok}/{FRAMES} frames within 2 mm / 4°; mean |dx| {:.2} |dy| {:.2} |dz| {:.2} mm, a {:.2}° o {:.2}° n {:.2}°",
        mean[0], mean[1], mean[2], mean[3], mean[4], mean[5]
    );
    for n in notes {
        eprintln!("  {n}");
    }
    assert!(ok as f64 >= 0.95 * FRAMES as f64, "{ok}/{FRAMES}");
}

#[test]
fn default_options_on_rendered_frames() {
    // The defaults (--line-source surface, --fit cylinder) on the four families: every frame
    // within the paper's criterion, and the mean errors at most half the paper's Table 4
    // (0.35 / 0.37 / 0.54 mm, 0.83° / 1.27° / 1.13°).
    let gpu = Gpu::new().unwrap();
    for (name, ratio, noise, frames) in [
        ("circular", 1.0, 0.0, FRAMES),
        ("elliptic", 0.92, 0.0, FRAMES),
        ("circular+noise", 1.0, 2.0, 10),
        ("elliptic+noise", 0.92, 2.0, 10),
    ] {
        let (ok, mean, notes) = run_family_with(&gpu, frames, ratio, noise, FitMethod::Cylinder, LineSource::Surface);
        eprintln!(
            "{name} (defaults): {ok}/{frames} frames within 2 mm / 4°; mean |dx| {:.2} |dy| {:.2} |dz| {:.2} mm, a {:.2}° o {:.2}° n {:.2}°",
            mean[0], mean[1], mean[2], mean[3], mean[4], mean[5]
        );
        assert_eq!(ok as u64, frames, "{name}: {notes:?}");
        let half_paper = [0.35, 0.37, 0.54, 0.83, 1.27, 1.13];
        assert!(mean.iter().zip(half_paper).all(|(m, h)| *m <= h), "{name}: {mean:?}");
    }
}

#[test]
fn sparse_label_polygons_are_fitted_through_their_vertices() {
    // An annotator's polygon, as the independent renderer's hard frames have them: the traced
    // outer boundary of the panel's pixel mask (pixel indices) simplified by Douglas–Peucker at
    // 1.25 px of these 960×540 frames (2.5 px at 1920×1080), so its cut is a few chords, each up
    // to that far off the true cut between its vertices. Read with its outline (the default for
    // labels) the surface line trusts the vertices; without it (every column weighted alike, as
    // for a network mask) it follows the chords.
    use tapvision::detect::labels::{polygons_to_detections, LabelConvention, LabelPolygon};
    use tapvision::synth::contour::mask_polygon;
    let gpu = Gpu::new().unwrap();
    let frames = 12;
    let (mut with, mut without) = ([0.0; 6], [0.0; 6]);
    let mut vertices = 0;
    for k in 0..frames {
        let scene = Scene::random(100 + k, 1.0);
        let frame = scene.render();
        let polygons: Vec<LabelPolygon> = frame
            .detections
            .iter()
            .map(|d| {
                let eps = if d.class_id == 0 { 1.25 } else { 0.3 };
                LabelPolygon { class_id: d.class_id, points: mask_polygon(d.mask.as_ref().unwrap(), 0, eps).unwrap() }
            })
            .collect();
        vertices += polygons.iter().find(|p| p.class_id == 0).unwrap().points.len();
        let (w, h) = (scene.rig.color.width, scene.rig.color.height);
        let dets = polygons_to_detections(&polygons, w, h, LabelConvention::Pixels);
        let mut bare = dets.clone();
        bare.iter_mut().for_each(|d| d.outline = None);
        // One degree for both: the default would fit a mask without an outline with degree 1.
        let opts = PoseOptions { line_degree: LineDegree::Fixed(2), ..PoseOptions::default() };
        for (dets, sum) in [(&dets, &mut with), (&bare, &mut without)] {
            let r = solve_frame(&gpu, &scene.rig, (w, h), &frame.depth, dets, &opts);
            assert!(r.failure.is_none(), "frame {k}: {:?}", r.failure);
            let e = pose_errors(&r.poses, &frame.truth);
            for i in 0..6 {
                sum[i] += e[i] / frames as f64;
            }
        }
    }
    eprintln!(
        "panel outlines of {:.1} vertices on average; mean |dx| |dy| |dz| mm, a o n °: with the outline {:.2?}, without {:.2?}",
        vertices as f64 / frames as f64,
        with,
        without
    );
    // Half the paper's Table 4 with the outline, and the height (y) and the tangent (o), which
    // the chords bend, clearly better than without it.
    let half_paper = [0.35, 0.37, 0.54, 0.83, 1.27, 1.13];
    assert!(with.iter().zip(half_paper).all(|(m, h)| *m <= h), "{with:?}");
    assert!(with[1] < 0.8 * without[1] && with[4] < 0.9 * without[4], "with {with:?}, without {without:?}");
}

#[test]
fn line_degree_auto_follows_where_the_tapped_area_comes_from() {
    // `auto` fits a tapped area read from a label's outline with degree 2 and one without an
    // outline (the network's mask) with degree 1: the same poses as those degrees set by hand,
    // on elliptic trunks, where the two degrees give different lines.
    use tapvision::detect::labels::{polygons_to_detections, LabelConvention, LabelPolygon};
    use tapvision::synth::contour::mask_polygon;
    let gpu = Gpu::new().unwrap();
    let fixed = |d| PoseOptions { line_degree: LineDegree::Fixed(d), ..PoseOptions::default() };
    assert_eq!(PoseOptions::default().line_degree, LineDegree::Auto);
    for k in 0..3 {
        let scene = Scene::random(200 + k, 0.9);
        let frame = scene.render();
        let (w, h) = (scene.rig.color.width, scene.rig.color.height);
        let polygons: Vec<LabelPolygon> = frame
            .detections
            .iter()
            .map(|d| LabelPolygon {
                class_id: d.class_id,
                points: mask_polygon(d.mask.as_ref().unwrap(), 0, 0.3).unwrap(),
            })
            .collect();
        let labelled = polygons_to_detections(&polygons, w, h, LabelConvention::Pixels);
        let mut network = labelled.clone();
        network.iter_mut().for_each(|d| d.outline = None);
        let poses = |dets: &[tapvision::detect::Detection], opts: &PoseOptions| {
            let r = solve_frame(&gpu, &scene.rig, (w, h), &frame.depth, dets, opts);
            assert!(r.failure.is_none(), "frame {k}: {:?}", r.failure);
            r.poses.iter().map(|p| format!("{p:?}")).collect::<Vec<_>>()
        };
        let auto = PoseOptions::default();
        assert!(poses(&labelled, &auto) == poses(&labelled, &fixed(2)), "frame {k}: a label's outline is not degree 2");
        assert!(poses(&network, &auto) == poses(&network, &fixed(1)), "frame {k}: a mask alone is not degree 1");
        assert!(poses(&network, &fixed(1)) != poses(&network, &fixed(2)), "frame {k}: the degrees give one line");
    }
}

#[test]
fn each_class_uses_its_highest_scoring_instance() {
    // A decoy of every class on the background (the image's top-left corner): scored below the
    // true instances it changes nothing, neither the cloud nor the poses; a decoy trunk scored
    // above the true one is the trunk the cloud is taken from.
    let gpu = Gpu::new().unwrap();
    let scene = Scene::random(0, 1.0);
    let frame = scene.render();
    let (w, h) = (scene.rig.color.width, scene.rig.color.height);
    let opts = PoseOptions::default();
    let base = solve_frame(&gpu, &scene.rig, (w, h), &frame.depth, &frame.detections, &opts);
    assert!(base.ok(), "{:?}", base.failure);
    let decoy = |class_id: u32, score: f32| {
        let mut data = vec![0u8; (w * h) as usize];
        for y in 0..h / 5 {
            for x in 0..w / 8 {
                data[(y * w + x) as usize] = 1;
            }
        }
        let mask = tapvision::detect::Mask { width: w, height: h, data };
        let box_xyxy = [0.0, 0.0, (w / 8) as f32, (h / 5) as f32];
        tapvision::detect::Detection {
            class_id,
            class_name: String::new(),
            score,
            box_xyxy,
            mask: Some(mask),
            outline: None,
        }
    };
    let lowest = frame.detections.iter().map(|d| d.score).fold(f32::INFINITY, f32::min);
    let mut below = frame.detections.clone();
    below.extend((0..4).map(|c| decoy(c, lowest - 0.01)));
    let r = solve_frame(&gpu, &scene.rig, (w, h), &frame.depth, &below, &opts);
    assert!(r.ok() && r.trunk_points == base.trunk_points && r.poses == base.poses, "{:?}", r.failure);
    let mut above = frame.detections.clone();
    above.push(decoy(1, 2.0));
    let r = solve_frame(&gpu, &scene.rig, (w, h), &frame.depth, &above, &opts);
    // (the cloud keeps the tapped area's points, which the decoy does not move)
    assert!(r.trunk_points.len() < base.trunk_points.len(), "{} points", r.trunk_points.len());
}
