//! `tapvision camera import`: each format's fixture (written from the format's documented
//! schema), a synthetic frame's rig written in each format and imported back solving to the same
//! poses as its camera.json, registered frames, and bad input as a one-line error.
mod cli_support;
use cli_support::{fails, run, tmp};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use tapvision::geometry::robot::quaternion_xyzw;
use tapvision::geometry::{Intrinsics, Rig};
use tapvision::synth::dataset::write_frame_files;
use tapvision::synth::{render_frame, SceneRanges};

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/cameras");

fn fixture(name: &str) -> PathBuf {
    Path::new(FIXTURES).join(name)
}

fn dir(name: &str) -> PathBuf {
    let d = tmp("camera-import", name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `camera import` with `args`, writing `out`; the imported rig.
fn import(args: &[&str], out: &Path) -> Rig {
    let mut a: Vec<String> = ["camera", "import"].iter().chain(args).map(|s| s.to_string()).collect();
    a.extend(["--out".into(), out.display().to_string(), "--overwrite".into()]);
    let o = run(&a);
    assert!(o.status.success(), "{a:?}: {}", String::from_utf8_lossy(&o.stderr));
    Rig::load(out).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Rotation about y by `a` then x by `b`, row-major.
fn rotation(a: f64, b: f64) -> [f64; 9] {
    let (ca, sa, cb, sb) = (a.cos(), a.sin(), b.cos(), b.sin());
    [ca, 0.0, sa, sb * sa, cb, -sb * ca, -cb * sa, sb, cb * ca]
}

fn rows(r: &[f64; 9]) -> [[f64; 3]; 3] {
    [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]]
}

fn mat_mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut c = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            c[3 * i + j] = (0..3).map(|k| a[3 * i + k] * b[3 * k + j]).sum();
        }
    }
    c
}

fn mat_vec(a: &[f64; 9], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[3 * i + k] * v[k]).sum())
}

/// Row-major to column-major (its own inverse).
fn transpose(r: &[f64; 9]) -> [f64; 9] {
    [0, 1, 2, 3, 4, 5, 6, 7, 8].map(|n| r[3 * (n % 3) + n / 3])
}

/// A rig with a rotated, shifted colour camera and (optionally) distortion on both cameras.
fn test_rig(distortion: bool) -> Rig {
    let mut rig = Rig::kinect_v2().with_color_size(640, 360);
    rig.depth_to_color.rotation = rotation(0.03, -0.02);
    rig.depth_to_color.translation_mm = [52.0, -3.0, 4.0];
    rig.depth.pinhole.cx += 1.7;
    rig.depth.pinhole.fy *= 1.01;
    rig.color.cy -= 2.3;
    if distortion {
        rig.depth.pinhole.distortion = Some([0.09, -0.27, 0.001, -0.002, 0.095].into());
        rig.color.distortion = Some([0.02, -0.05, 0.0005, 0.0003, 0.01].into());
    }
    rig
}

/// Rational coefficients [k1, k2, p1, p2, k3, k4, k5, k6] of the magnitudes an Azure Kinect
/// reports: colour (k1..k3 and k4..k6 nearly cancel) and depth (wide angle, all positive).
const RATIONAL_COLOR: [f64; 8] = [0.5, -2.6, 1e-3, -5e-4, 1.5, 0.4, -2.4, 1.4];
const RATIONAL_DEPTH: [f64; 8] = [5.62, 3.52, 2.8e-5, -7.4e-5, 0.17, 5.95, 5.33, 0.92];

/// `rig` with the rational model on both cameras.
fn rational(mut rig: Rig) -> Rig {
    rig.color.distortion = Some(RATIONAL_COLOR.into());
    rig.depth.pinhole.distortion = Some(RATIONAL_DEPTH.into());
    rig.validate().unwrap();
    rig
}

/// An Azure-Kinect-shaped rig: NFOV 2x2 binned depth (320x288), 720p colour.
fn k4a_rig() -> Rig {
    let mut rig = test_rig(true);
    let d = &mut rig.depth.pinhole;
    (d.width, d.height, d.fx, d.fy, d.cx, d.cy) = (320, 288, 252.3, 252.1, 160.6, 165.2);
    let c = &mut rig.color;
    (c.width, c.height, c.fx, c.fy, c.cx, c.cy) = (1280, 720, 608.4, 608.2, 637.9, 366.1);
    rig.depth_to_color.translation_mm = [-32.1, -2.0, 3.9];
    rig
}

fn assert_rig_close(a: &Rig, b: &Rig, what: &str) {
    let ja = serde_json::to_value(a).unwrap();
    let jb = serde_json::to_value(b).unwrap();
    fn walk(x: &Value, y: &Value, at: &str, what: &str) {
        match (x, y) {
            (Value::Object(m), Value::Object(n)) => {
                assert_eq!(m.keys().collect::<Vec<_>>(), n.keys().collect::<Vec<_>>(), "{what}: keys at {at}");
                for (k, v) in m {
                    walk(v, &n[k], &format!("{at}.{k}"), what);
                }
            }
            (Value::Array(m), Value::Array(n)) => {
                assert_eq!(m.len(), n.len(), "{what}: length at {at}");
                for (i, (v, w)) in m.iter().zip(n).enumerate() {
                    walk(v, w, &format!("{at}[{i}]"), what);
                }
            }
            (Value::Number(p), Value::Number(q)) => {
                let (p, q) = (p.as_f64().unwrap(), q.as_f64().unwrap());
                assert!((p - q).abs() <= 1e-9 * (1.0 + p.abs()), "{what}: {at} {p} vs {q}");
            }
            _ => assert_eq!(x, y, "{what}: {at}"),
        }
    }
    walk(&ja, &jb, "", what);
}

// --- writers: a rig in each format, from the format's documentation ---

/// A camera's CameraInfo YAML: plumb_bob for Brown–Conrady (or none), rational_polynomial for
/// the rational model.
fn ros_yaml(c: &Intrinsics, name: &str) -> String {
    let d: Vec<f64> = c.distortion.map(|d| d.coefficients().to_vec()).unwrap_or(vec![0.0; 5]);
    let model = if d.len() == 8 { "rational_polynomial" } else { "plumb_bob" };
    let data = d.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ");
    format!(
        "image_width: {}\nimage_height: {}\ncamera_name: {name}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}, 0, {}, 0, {}, {}, 0, 0, 1]\n\
         distortion_model: {model}\ndistortion_coefficients:\n  rows: 1\n  cols: {}\n  data: [{data}]\n\
         rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n\
         projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}, 0, {}, 0, 0, {}, {}, 0, 0, 0, 1, 0]\n",
        c.width,
        c.height,
        c.fx,
        c.cx,
        c.fy,
        c.cy,
        d.len(),
        c.fx,
        c.cx,
        c.fy,
        c.cy
    )
}

/// The depth → colour transform as a ROS tf gives it: a quaternion and a translation in metres.
fn tf_json(rig: &Rig) -> String {
    let t = rig.depth_to_color.translation_mm.map(|v| v / 1000.0);
    json!({"quaternion_xyzw": quaternion_xyzw(&rows(&rig.depth_to_color.rotation)), "translation_m": t}).to_string()
}

fn write_ros(rig: &Rig, d: &Path) -> Vec<String> {
    std::fs::write(d.join("color.yaml"), ros_yaml(&rig.color, "rgb")).unwrap();
    std::fs::write(d.join("depth.yaml"), ros_yaml(&rig.depth.pinhole, "depth")).unwrap();
    std::fs::write(d.join("tf.json"), tf_json(rig)).unwrap();
    let unit = rig.depth.depth_unit_mm.to_string();
    let p = |n: &str| d.join(n).display().to_string();
    ["--from", "ros", "--color", &p("color.yaml"), "--depth", &p("depth.yaml"), "--depth-to-color", &p("tf.json")]
        .iter()
        .map(|s| s.to_string())
        .chain(["--depth-unit-mm".into(), unit])
        .collect()
}

/// Open3D's PinholeCameraIntrinsic: the matrix column-major.
fn open3d_json(c: &Intrinsics) -> String {
    let k = [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0];
    json!({"width": c.width, "height": c.height, "intrinsic_matrix": transpose(&k)}).to_string()
}

fn write_open3d(rig: &Rig, d: &Path) -> Vec<String> {
    std::fs::write(d.join("color.json"), open3d_json(&rig.color)).unwrap();
    std::fs::write(d.join("depth.json"), open3d_json(&rig.depth.pinhole)).unwrap();
    // A row-major rotation and metres this time.
    let t = rig.depth_to_color.translation_mm.map(|v| v / 1000.0);
    std::fs::write(d.join("tf.json"), json!({"rotation": rig.depth_to_color.rotation, "translation_m": t}).to_string())
        .unwrap();
    let p = |n: &str| d.join(n).display().to_string();
    ["--from", "open3d", "--color", &p("color.json"), "--depth", &p("depth.json"), "--depth-to-color", &p("tf.json")]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// One k4a camera: normalised, 0-cornered parameters of the full sensor for a mode's pixel
/// intrinsics (binned resolution, crop offset), and its pose p_cam = R·p_world + t in metres.
fn k4a_camera(
    c: &Intrinsics,
    loc: &str,
    sensor: [u32; 2],
    binned: [f64; 2],
    crop: [f64; 2],
    r: [f64; 9],
    t: [f64; 3],
) -> Value {
    // [k1, k2, p1, p2, k3, k4, k5, k6] into [.., k1, k2, k3, k4, k5, k6, codx, cody, p2, p1].
    let d = c.distortion.map(|d| d.rational()).unwrap_or([0.0; 8]);
    let cx = (c.cx + 0.5 + crop[0]) / binned[0];
    let cy = (c.cy + 0.5 + crop[1]) / binned[1];
    let params = [cx, cy, c.fx / binned[0], c.fy / binned[1], d[0], d[1], d[4], d[5], d[6], d[7], 0.0, 0.0, d[3], d[2]];
    json!({
        "Intrinsics": {"ModelParameterCount": 14, "ModelParameters": params,
                       "ModelType": "CALIBRATION_LensDistortionModelBrownConrady"},
        "Location": loc, "MetricRadius": 1.7, "Purpose": "CALIBRATION_CameraPurposeDepth",
        "Rt": {"Rotation": r, "Translation": t}, "SensorHeight": sensor[1], "SensorWidth": sensor[0],
    })
}

fn write_k4a(rig: &Rig, d: &Path) -> Vec<String> {
    // An arbitrary "world" (k4a's is the depth camera itself, Rt = identity): the importer must
    // compose the two poses, not take the colour camera's alone.
    let (rw, tw) = (rotation(-0.1, 0.05), [0.01, -0.02, 0.003]);
    let rdc = &rig.depth_to_color.rotation;
    let tdc = rig.depth_to_color.translation_mm.map(|v| v / 1000.0);
    let rc = mat_mul(rdc, &rw);
    let tc = {
        let v = mat_vec(rdc, tw);
        [v[0] + tdc[0], v[1] + tdc[1], v[2] + tdc[2]]
    };
    let cams = [
        k4a_camera(
            &rig.depth.pinhole,
            "CALIBRATION_CameraLocationD0",
            [1024, 1024],
            [512.0, 512.0],
            [96.0, 90.0],
            rw,
            tw,
        ),
        k4a_camera(&rig.color, "CALIBRATION_CameraLocationPV0", [4096, 3072], [1280.0, 960.0], [0.0, 120.0], rc, tc),
    ];
    let doc =
        json!({"CalibrationInformation": {"Cameras": cams, "InertialSensors": [], "Metadata": {"SerialId": "test"}}});
    std::fs::write(d.join("calibration.json"), doc.to_string()).unwrap();
    let p = d.join("calibration.json").display().to_string();
    ["--from", "k4a", "--calibration", &p, "--depth-mode", "nfov2x2binned", "--color-resolution", "720p"]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

fn rs_intrinsics(c: &Intrinsics) -> Value {
    let (model, coeffs) = match c.distortion {
        Some(d) => ("Brown Conrady", d.coefficients().to_vec()),
        None => ("None", vec![0.0; 5]),
    };
    json!({"width": c.width, "height": c.height, "ppx": c.cx, "ppy": c.cy, "fx": c.fx, "fy": c.fy,
           "model": model, "coeffs": coeffs})
}

fn write_realsense(rig: &Rig, d: &Path) -> Vec<String> {
    let e = &rig.depth_to_color;
    let doc = json!({
        "depth_scale": rig.depth.depth_unit_mm / 1000.0,
        "color": rs_intrinsics(&rig.color),
        "depth": rs_intrinsics(&rig.depth.pinhole),
        "depth_to_color": {"rotation": transpose(&e.rotation), "translation": e.translation_mm.map(|v| v / 1000.0)},
    });
    std::fs::write(d.join("rs.json"), doc.to_string()).unwrap();
    let p = d.join("rs.json").display().to_string();
    ["--from", "realsense", "--calibration", &p].iter().map(|s| s.to_string()).collect()
}

// --- frames and poses ---

/// A synthetic frame of `rig` written to `d` (color.png, depth.png, camera.json, labels.txt).
fn write_frame(rig: &Rig, seed: u64, d: &Path, registered: bool) {
    let render = if registered { tapvision::synth::render_frame_registered } else { render_frame };
    let frame = render(seed, rig, &SceneRanges { distance_mm: [700.0, 1000.0], ..SceneRanges::default() }, None, None);
    write_frame_files(&frame, d).unwrap();
}

/// `pose` on frame `f` with camera file `camera`; its poses as (position, a, o, n).
fn poses(f: &Path, camera: &Path, out: &Path) -> Vec<[[f64; 3]; 4]> {
    let o = run(&[
        "pose",
        "--color",
        s(&f.join("color.png")),
        "--depth",
        s(&f.join("depth.png")),
        "--camera",
        s(camera),
        "--labels",
        s(&f.join("labels.txt")),
        "--out",
        s(out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: Value = serde_json::from_str(&std::fs::read_to_string(out.join("poses.json")).unwrap()).unwrap();
    assert_eq!(j["status"], "ok", "{j}");
    let v3 = |v: &Value| -> [f64; 3] { [0, 1, 2].map(|i| v[i].as_f64().unwrap()) };
    let p: Vec<_> = j["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| [v3(&p["position"]), v3(&p["a"]), v3(&p["o"]), v3(&p["n"])])
        .collect();
    assert!(p.len() >= 10, "{} poses", p.len());
    p
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Largest position (mm) and direction (|Δ| of the unit vectors) differences of two pose lists.
fn pose_diff(a: &[[[f64; 3]; 4]], b: &[[[f64; 3]; 4]]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let mut worst = (0.0f64, 0.0f64);
    for (p, q) in a.iter().zip(b) {
        worst.0 = worst.0.max(dist(p[0], q[0]));
        for k in 1..4 {
            worst.1 = worst.1.max(dist(p[k], q[k]));
        }
    }
    worst
}

/// Write `rig` in a format, import it, and solve the frame with both camera files.
fn round_trip(name: &str, rig: &Rig, writer: fn(&Rig, &Path) -> Vec<String>) {
    let d = dir(name);
    let f = d.join("frame");
    write_frame(rig, 5, &f, false);
    let args = writer(rig, &d);
    let imported = d.join("imported.json");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let got = import(&args, &imported);
    assert_rig_close(&got, rig, name);
    let base = poses(&f, &f.join("camera.json"), &d.join("out-camera-json"));
    let via = poses(&f, &imported, &d.join("out-imported"));
    let (dp, dd) = pose_diff(&base, &via);
    eprintln!("{name}: {} poses, largest position difference {dp:.3e} mm, direction {dd:.3e}", base.len());
    assert!(dp <= 1e-3 && dd <= 1e-6, "{name}: poses differ by {dp} mm, {dd} in direction");
}

#[test]
fn ros_camera_info_round_trip_solves_the_same_poses() {
    round_trip("ros", &test_rig(true), write_ros);
}

/// rational_polynomial with non-zero k4..k6 on both cameras: the frame is rendered through
/// the rational model (synth casts each pixel's undistorted ray), so the imported rig must carry
/// all eight coefficients for the poses to agree.
#[test]
fn ros_rational_round_trip_solves_the_same_poses() {
    round_trip("ros-rational", &rational(test_rig(true)), write_ros);
}

#[test]
fn open3d_round_trip_solves_the_same_poses() {
    round_trip("open3d", &test_rig(false), write_open3d);
}

#[test]
fn k4a_round_trip_solves_the_same_poses() {
    round_trip("k4a", &k4a_rig(), write_k4a);
}

/// k4a ModelParameters with non-zero k4..k6 (what real Azure Kinect / Femto calibrations hold).
#[test]
fn k4a_rational_round_trip_solves_the_same_poses() {
    round_trip("k4a-rational", &rational(k4a_rig()), write_k4a);
}

#[test]
fn realsense_round_trip_solves_the_same_poses() {
    let mut rig = test_rig(true);
    rig.depth.depth_unit_mm = 0.25; // a D400 at depth_scale 0.00025
                                    // synth writes 16-bit depth in its rig's unit: the frame is rendered with this rig.
    round_trip("realsense", &rig, write_realsense);
}

// --- registered depth ---

/// A registered frame solved through the registered fast path and through the re-projection
/// path (the same rig without the flag: identical intrinsics, identity transform) gives the
/// same poses: with the identity the re-projection lands every depth pixel on its own colour
/// pixel, with a one-pixel splat footprint.
#[test]
fn registered_fast_path_equals_reprojection() {
    let d = dir("registered-exact");
    let f = d.join("frame");
    write_frame(&test_rig(false), 7, &f, true);
    let rig = Rig::load(f.join("camera.json")).unwrap();
    assert!(rig.registered);
    assert_eq!((rig.depth.pinhole.width, rig.depth.pinhole.height), (640, 360));
    let mut plain = rig.clone();
    plain.registered = false;
    plain.save(d.join("plain.json")).unwrap();
    let fast = poses(&f, &f.join("camera.json"), &d.join("out-fast"));
    let slow = poses(&f, &d.join("plain.json"), &d.join("out-reprojected"));
    let (dp, dd) = pose_diff(&fast, &slow);
    eprintln!("registered fast path vs re-projection: {dp:.3e} mm, {dd:.3e}");
    assert!(dp == 0.0 && dd == 0.0, "{dp} mm, {dd}");
}

/// A registered frame (depth rendered through the colour camera) against its unregistered
/// counterpart (the same scene, depth through the depth camera), in the colour camera's frame.
/// The depth images sample the trunk on different grids (512x424 against 640x360 pixels) with
/// independent ToF noise (σ ≈ 1.4 mm per pixel at 1 m), so the two solves differ like two shots
/// of one tree, not by a convention: measured 0.27 mm and 0.36° here; a convention error (the
/// 52 mm baseline, a transposed rotation) would be tens of mm. Bound: 2 mm and 2°.
#[test]
fn registered_frame_solves_like_its_unregistered_counterpart() {
    let d = dir("registered-counterpart");
    let rig = test_rig(false);
    let (fu, fr) = (d.join("unregistered"), d.join("registered"));
    write_frame(&rig, 7, &fu, false);
    write_frame(&rig, 7, &fr, true);
    let pu = poses(&fu, &fu.join("camera.json"), &d.join("out-u"));
    let pr = poses(&fr, &fr.join("camera.json"), &d.join("out-r"));
    let e = &rig.depth_to_color;
    let moved: Vec<[[f64; 3]; 4]> = pu
        .iter()
        .map(|p| {
            let q = e.apply(p[0]);
            [q, mat_vec(&e.rotation, p[1]), mat_vec(&e.rotation, p[2]), mat_vec(&e.rotation, p[3])]
        })
        .collect();
    // Match each registered pose to the nearest unregistered one (the lines' ends may differ).
    let (mut worst_p, mut worst_a) = (0.0f64, 0.0f64);
    for p in &pr {
        let q = moved.iter().min_by(|a, b| dist(a[0], p[0]).total_cmp(&dist(b[0], p[0]))).unwrap();
        worst_p = worst_p.max(dist(p[0], q[0]));
        worst_a = worst_a.max(dist(p[1], q[1]).asin().to_degrees());
    }
    eprintln!(
        "registered vs unregistered: {} / {} poses, position {worst_p:.2} mm, approach {worst_a:.2} deg",
        pr.len(),
        pu.len()
    );
    assert!(worst_p < 2.0 && worst_a < 2.0, "{worst_p} mm, {worst_a} deg");
}

// --- fixtures, written from each format's documentation ---

#[test]
fn fixtures_import_with_their_documented_conventions() {
    let d = dir("fixtures");
    let out = d.join("camera.json");
    let rig = import(
        &[
            "--from",
            "ros",
            "--color",
            s(&fixture("ros_color.yaml")),
            "--depth",
            s(&fixture("ros_depth.yaml")),
            "--depth-to-color",
            s(&fixture("depth_to_color.yaml")),
        ],
        &out,
    );
    assert_eq!((rig.color.width, rig.color.fx, rig.color.cx, rig.color.cy), (640, 615.0, 320.5, 240.25));
    assert_eq!(rig.color.distortion, Some([0.1, -0.2, 0.001, 0.002, 0.03].into()));
    assert_eq!(rig.depth.pinhole.distortion, None, "rational_polynomial with zero coefficients");
    assert!((rig.depth_to_color.translation_mm[0] - 15.0).abs() < 1e-9, "metres to mm");
    let reg = import(&["--from", "ros", "--color", s(&fixture("ros_color.yaml")), "--registered"], &out);
    assert_eq!(reg, Rig::registered(rig.color.clone(), 1.0));

    let o3 = import(&["--from", "open3d", "--color", s(&fixture("open3d_color.json")), "--registered"], &out);
    assert_eq!((o3.color.fx, o3.color.fy, o3.color.cx, o3.color.cy), (525.0, 526.0, 319.5, 239.5), "column-major");

    let k = import(&["--from", "k4a", "--calibration", s(&fixture("k4a_calibration.json"))], &out);
    // NFOV unbinned: fx = 0.5 · 1024, cx = 0.5 · 1024 − 192 − 0.5; 1080p: fx = 0.5 · 1920, cy = 0.5 · 1440 − 180 − 0.5.
    assert_eq!((k.depth.pinhole.width, k.depth.pinhole.height, k.depth.pinhole.fx), (640, 576, 512.0));
    assert_eq!((k.depth.pinhole.cx, k.depth.pinhole.cy), (319.5, 331.5));
    assert_eq!((k.color.width, k.color.height, k.color.fx, k.color.cy), (1920, 1080, 960.0, 539.5));
    assert!((k.color.fy - 960.0).abs() < 1e-9);
    // ModelParameters hold p2 before p1.
    assert_eq!(k.color.distortion, Some([0.1, -0.05, 0.002, 0.001, 0.01].into()));
    assert!((k.depth_to_color.translation_mm[0] + 32.0).abs() < 1e-9, "{:?}", k.depth_to_color);
    let kw = import(
        &["--from", "k4a", "--calibration", s(&fixture("k4a_calibration.json")), "--depth-mode", "wfov2x2binned"],
        &out,
    );
    assert_eq!((kw.depth.pinhole.width, kw.depth.pinhole.fx, kw.depth.pinhole.cx), (512, 256.0, 255.5));

    // The rational model: all eight coefficients kept, k4a's p2-before-p1 order undone.
    let rr = import(&["--from", "ros", "--color", s(&fixture("ros_color_rational.yaml")), "--registered"], &out);
    assert_eq!(rr.color.distortion, Some([0.5, -2.6, 0.001, -0.0005, 1.5, 0.4, -2.4, 1.4].into()));
    let written: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(written["color"]["distortion"].as_array().unwrap().len(), 8);
    let kr = import(&["--from", "k4a", "--calibration", s(&fixture("k4a_calibration_rational.json"))], &out);
    assert_eq!(kr.color.distortion, Some([0.5, -2.6, 0.001, -0.0005, 1.5, 0.4, -2.4, 1.4].into()));
    assert_eq!(kr.depth.pinhole.distortion, Some([5.62, 3.52, 2.8e-5, -7.4e-5, 0.17, 5.95, 5.33, 0.92].into()));

    let r = import(&["--from", "realsense", "--calibration", s(&fixture("realsense.json"))], &out);
    assert_eq!(r.depth.depth_unit_mm, 1.0);
    assert_eq!(r.color.distortion, None, "Inverse Brown Conrady with zero coefficients");
    assert_eq!(r.depth_to_color.rotation[1], -0.01, "column-major: rotation[3] is row 0, column 1");
    assert!((r.depth_to_color.translation_mm[0] - 15.0).abs() < 1e-9);
}

// --- bad input ---

#[test]
fn bad_calibrations_fail_in_one_line_naming_file_and_field() {
    let d = dir("bad");
    let out = d.join("camera.json");
    let o = s(&out);
    let color = fixture("ros_color.yaml");
    let ros = std::fs::read_to_string(&color).unwrap();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let missing = write("missing.yaml", &ros.replace("image_height: 480\n", ""));
    fails(
        &["camera", "import", "--from", "ros", "--color", &missing, "--registered", "--out", o],
        &["missing.yaml", "`image_height`"],
    );
    let typed = write("typed.yaml", &ros.replace("image_width: 640", "image_width: wide"));
    fails(
        &["camera", "import", "--from", "ros", "--color", &typed, "--registered", "--out", o],
        &["typed.yaml", "`image_width`"],
    );
    let model = write("model.yaml", &ros.replace("plumb_bob", "equidistant"));
    fails(
        &["camera", "import", "--from", "ros", "--color", &model, "--registered", "--out", o],
        &["model.yaml", "equidistant"],
    );
    for (n, data) in [(6, "[0.1, -0.2, 0.001, 0.002, 0.03, 0.1]"), (9, "[0.1, -0.2, 0.001, 0.002, 0.03, 0, 0, 0, 0]")] {
        let name = format!("rational{n}.yaml");
        let p = write(
            &name,
            &ros.replace("plumb_bob", "rational_polynomial").replace("[0.1, -0.2, 0.001, 0.002, 0.03]", data),
        );
        fails(
            &["camera", "import", "--from", "ros", "--color", &p, "--registered", "--out", o],
            &[&name, "distortion_coefficients.data", "must hold 8 numbers", &format!("got {n}")],
        );
    }
    // 1 − 2.5r² vanishes at r = 0.63, inside this 640x480 image at f = 615 (corner radius 0.65
    // distorted, further undistorted): a pole of the model in the image.
    let pole = write(
        "pole.yaml",
        &ros.replace("plumb_bob", "rational_polynomial")
            .replace("[0.1, -0.2, 0.001, 0.002, 0.03]", "[0, 0, 0, 0, 0, -2.5, 0, 0]"),
    );
    fails(
        &["camera", "import", "--from", "ros", "--color", &pole, "--registered", "--out", o],
        &["pole.yaml", "`color.distortion`", "denominator", "cannot be inverted"],
    );
    let nan = write("nan.yaml", &ros.replace("615.0", ".nan"));
    fails(
        &["camera", "import", "--from", "ros", "--color", &nan, "--registered", "--out", o],
        &["nan.yaml", "camera_matrix.data"],
    );

    let o3 = std::fs::read_to_string(fixture("open3d_color.json")).unwrap();
    let no_matrix = write("o3.json", &o3.replace("intrinsic_matrix", "matrix"));
    fails(
        &["camera", "import", "--from", "open3d", "--color", &no_matrix, "--registered", "--out", o],
        &["o3.json", "`intrinsic_matrix`"],
    );

    let k4a: Value = serde_json::from_str(&std::fs::read_to_string(fixture("k4a_calibration.json")).unwrap()).unwrap();
    let mut bad = k4a.clone();
    bad["CalibrationInformation"]["Cameras"][1]["Intrinsics"]["ModelType"] =
        json!("CALIBRATION_LensDistortionModelRational6KT");
    let p = write("k4a-model.json", &bad.to_string());
    fails(
        &["camera", "import", "--from", "k4a", "--calibration", &p, "--out", o],
        &["k4a-model.json", "ModelType", "Rational6KT"],
    );
    let mut bad = k4a.clone();
    bad["CalibrationInformation"]["Cameras"][0]["Rt"].as_object_mut().unwrap().remove("Translation");
    let p = write("k4a-rt.json", &bad.to_string());
    fails(
        &["camera", "import", "--from", "k4a", "--calibration", &p, "--out", o],
        &["k4a-rt.json", "Cameras[0].Rt.Translation"],
    );

    let rs: Value = serde_json::from_str(&std::fs::read_to_string(fixture("realsense.json")).unwrap()).unwrap();
    let mut bad = rs.clone();
    bad["depth"]["model"] = json!("Kannala Brandt4");
    let p = write("rs-model.json", &bad.to_string());
    fails(
        &["camera", "import", "--from", "realsense", "--calibration", &p, "--out", o],
        &["rs-model.json", "depth.model", "Kannala"],
    );
    let mut bad = rs.clone();
    bad["color"]["coeffs"] = json!([0.1, 0, 0, 0, 0]);
    bad["color"]["model"] = json!("Inverse Brown Conrady");
    let p = write("rs-inverse.json", &bad.to_string());
    fails(
        &["camera", "import", "--from", "realsense", "--calibration", &p, "--out", o],
        &["rs-inverse.json", "color.model"],
    );
    let mut bad = rs.clone();
    bad["depth_scale"] = json!("0.001");
    let p = write("rs-scale.json", &bad.to_string());
    fails(
        &["camera", "import", "--from", "realsense", "--calibration", &p, "--out", o],
        &["rs-scale.json", "`depth_scale`"],
    );
    // A wrong value passes the parser but not camera.json's own checks.
    let mut bad = rs.clone();
    bad["depth_scale"] = json!(10.0);
    let p = write("rs-unit.json", &bad.to_string());
    fails(
        &["camera", "import", "--from", "realsense", "--calibration", &p, "--out", o],
        &["rs-unit.json", "depth_unit_mm"],
    );
    let big = write("big.yaml", &"#".repeat(2 << 20));
    fails(
        &["camera", "import", "--from", "ros", "--color", &big, "--registered", "--out", o],
        &["big.yaml", "at most"],
    );
    assert!(!out.exists(), "nothing written on error");

    // Outputs: never an input, never an existing file without --overwrite.
    fails(
        &["camera", "import", "--from", "ros", "--color", s(&color), "--registered", "--out", s(&color), "--overwrite"],
        &["would overwrite the input"],
    );
    std::fs::write(&out, "keep").unwrap();
    fails(
        &["camera", "import", "--from", "ros", "--color", s(&color), "--registered", "--out", o],
        &["exists", "--overwrite"],
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep");
    fails(&["camera", "import", "--from", "ros", "--color", s(&color), "--out", o], &["--depth"]);
}

#[test]
fn registered_camera_json_fills_and_checks_the_depth_camera() {
    let color = json!({"width": 64, "height": 48, "fx": 50.0, "fy": 50.0, "cx": 31.5, "cy": 23.5});
    let short = json!({"registered": true, "color": color, "depth": {"depth_unit_mm": 0.5}});
    let rig = Rig::from_json(short.to_string().as_bytes(), "test").unwrap();
    assert_eq!(rig, Rig::registered(serde_json::from_value(color.clone()).unwrap(), 0.5));
    let back = Rig::from_json(serde_json::to_string(&rig).unwrap().as_bytes(), "test").unwrap();
    assert_eq!(back, rig);
    let off = json!({"registered": true, "color": color, "depth": {"width": 32}});
    let e = Rig::from_json(off.to_string().as_bytes(), "test").unwrap_err().to_string();
    assert!(e.contains("registered") && e.contains("depth intrinsics"), "{e}");
    let moved = json!({"registered": true, "color": color,
        "depth_to_color": {"rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "translation_mm": [52, 0, 0]}});
    let e = Rig::from_json(moved.to_string().as_bytes(), "test").unwrap_err().to_string();
    assert!(e.contains("identity"), "{e}");
}
