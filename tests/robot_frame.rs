//! Poses for a robot: tool rotation and quaternion against closed forms, and
//! `pose --base-from-camera`: turning and moving the camera by T turns and moves every pose,
//! skeleton point and axis by T, checked against T applied by hand; bad transform files are
//! one-line errors.
use std::path::{Path, PathBuf};
use std::process::Command;
use tapvision::geometry::robot::{quaternion_xyzw, rotation_of_quaternion, tool_rotation, BaseFromCamera};
use tapvision::geometry::Pose;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tapvision"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tapvision-robot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn quaternions_of_known_rotations() {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    // identity; 90° about z; 180° about x (trace -1: the branch without w); 120° about (1,1,1)
    let cases: [([[f64; 3]; 3], [f64; 4]); 4] = [
        ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.0, 1.0]),
        ([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, h, h]),
        ([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]], [1.0, 0.0, 0.0, 0.0]),
        ([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [0.5, 0.5, 0.5, 0.5]),
    ];
    for (r, want) in cases {
        let q = quaternion_xyzw(&r);
        assert!(close(&q, &want, 1e-12), "{r:?}: {q:?} != {want:?}");
        assert!(close(&rotation_of_quaternion(q).concat(), &r.concat(), 1e-12));
    }
}

#[test]
fn tool_rotation_columns_are_o_n_a() {
    let s = 0.6f64;
    let c = 0.8f64;
    let a = [0.0, 0.0, 1.0];
    let o = [c, s, 0.0];
    let n = [-s, c, 0.0]; // a × o
    let r = tool_rotation(&Pose { position: [0.0; 3], a, o, n });
    assert_eq!(r, [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]);
    let q = quaternion_xyzw(&r);
    assert!(close(&rotation_of_quaternion(q).concat(), &r.concat(), 1e-12));
}

#[test]
fn transform_files_are_checked() {
    let ok = |t: &str| BaseFromCamera::from_json(t.as_bytes());
    let m = ok(r#"{"matrix": [[0,-1,0,10],[1,0,0,20],[0,0,1,30],[0,0,0,1]]}"#).unwrap();
    assert_eq!(m.translation_mm, [10.0, 20.0, 30.0]);
    let r = ok(r#"{"rotation": [0,-1,0, 1,0,0, 0,0,1], "translation_m": [0.01, 0.02, 0.03]}"#).unwrap();
    assert!(close(&r.translation_mm, &m.translation_mm, 1e-12) && r.rotation == m.rotation);
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let q = ok(&format!(r#"{{"quaternion_xyzw": [0, 0, {h}, {h}], "translation_mm": [10, 20, 30]}}"#)).unwrap();
    assert!(close(&q.rotation.concat(), &m.rotation.concat(), 1e-12));
    for (text, needle) in [
        (r#"{"rotation": [1,0,0, 0,1,0, 0,0,1.1], "translation_mm": [0,0,0]}"#, "not a proper rotation"),
        (r#"{"rotation": [-1,0,0, 0,1,0, 0,0,1], "translation_mm": [0,0,0]}"#, "not a proper rotation"),
        (r#"{"rotation": [1,0,0, 0,1,0, 0,0,1]}"#, "translation"),
        (r#"{"rotation": [1,0,0, 0,1,0], "translation_mm": [0,0,0]}"#, "9 numbers"),
        (r#"{"matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]}"#, "last row"),
        (r#"{"matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "translation_mm": [1,2,3]}"#, "matrix holds"),
        (r#"{"rotation": [1,0,0, 0,1,0, 0,0,1], "translaton_mm": [0,0,0]}"#, "unknown field"),
        (r#"{"quaternion_xyzw": [0, 0, 0, 2], "translation_mm": [0,0,0]}"#, "unit quaternion"),
    ] {
        let e = ok(text).unwrap_err();
        assert!(e.contains(needle), "{text}: {e}");
    }
}

/// A frame of `tapvision synth` (colour, depth, camera, labels).
fn synth_frame(dir: &Path) -> PathBuf {
    let out = bin()
        .args(["synth", "--out"])
        .arg(dir)
        .args(["--count", "1", "--seed", "77", "--size", "640x360", "--styles", "classic"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    dir.join("frames").join("000000")
}

fn pose(frame: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut cmd = bin();
    cmd.arg("pose").arg("--color").arg(frame.join("color.png")).arg("--depth").arg(frame.join("depth.png"));
    cmd.arg("--camera")
        .arg(frame.join("camera.json"))
        .arg("--labels")
        .arg(frame.join("labels.txt"))
        .arg("--out")
        .arg(out);
    let r = cmd.args(extra).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    serde_json::from_slice(&std::fs::read(out.join("poses.json")).unwrap()).unwrap()
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    let a: Vec<f64> = v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    [a[0], a[1], a[2]]
}

#[test]
fn base_frame_poses_are_the_camera_poses_moved_by_t() {
    let dir = tmp("base");
    let frame = synth_frame(&dir.join("set"));
    let camera = pose(&frame, &dir.join("camera"), &[]);
    assert_eq!(camera["frame"], "depth_camera");
    // A hand-eye result: 30° about an oblique axis, then 1.2 m / -0.4 m / 0.25 m.
    let axis = [0.3f64, -0.5, 0.81];
    let norm = axis.iter().map(|v| v * v).sum::<f64>().sqrt();
    let half = 15f64.to_radians();
    let q = [axis[0] / norm * half.sin(), axis[1] / norm * half.sin(), axis[2] / norm * half.sin(), half.cos()];
    let t_file = dir.join("T.json");
    std::fs::write(&t_file, format!(r#"{{"quaternion_xyzw": {q:?}, "translation_m": [1.2, -0.4, 0.25]}}"#)).unwrap();
    let base = pose(&frame, &dir.join("base"), &["--base-from-camera", t_file.to_str().unwrap()]);
    assert_eq!(base["frame"], "base");
    let r = rotation_of_quaternion(q);
    let t = [1200.0, -400.0, 250.0];
    let turn = |v: [f64; 3]| [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2]);
    let moved = |p: [f64; 3]| {
        let v = turn(p);
        [v[0] + t[0], v[1] + t[1], v[2] + t[2]]
    };
    let (cp, bp) = (camera["poses"].as_array().unwrap(), base["poses"].as_array().unwrap());
    assert!(cp.len() >= 2 && cp.len() == bp.len());
    for (c, b) in cp.iter().zip(bp) {
        // poses.json rounds to 1e-4 (mm and unit vectors)
        assert!(close(&vec3(&b["position"]), &moved(vec3(&c["position"])), 1e-3), "{c} -> {b}");
        for k in ["a", "o", "n"] {
            assert!(close(&vec3(&b[k]), &turn(vec3(&c[k])), 1e-3), "{k}: {c} -> {b}");
        }
        // the rotation's columns are (o, n, a) and the quaternion is the same rotation
        let rot: Vec<Vec<f64>> = serde_json::from_value(b["rotation"].clone()).unwrap();
        let cols = [vec3(&b["o"]), vec3(&b["n"]), vec3(&b["a"])];
        for (j, col) in cols.iter().enumerate() {
            assert!(close(&[rot[0][j], rot[1][j], rot[2][j]], col, 1e-3));
        }
        let qb: Vec<f64> = serde_json::from_value(b["quaternion_xyzw"].clone()).unwrap();
        assert!(qb[3] >= 0.0 && (qb.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-5);
        let back = rotation_of_quaternion([qb[0], qb[1], qb[2], qb[3]]);
        assert!(close(&back.concat(), &rot.concat(), 1e-5));
    }
    let (cs, bs) = (camera["trunk"]["skeleton"].as_array().unwrap(), base["trunk"]["skeleton"].as_array().unwrap());
    assert!(cs.iter().zip(bs).all(|(c, b)| close(&vec3(b), &moved(vec3(c)), 1e-3)));
    assert!(close(&vec3(&base["trunk"]["axis"]), &turn(vec3(&camera["trunk"]["axis"])), 1e-3));
    // a bad transform file: one line naming the file, non-zero exit, no outputs
    std::fs::write(&t_file, r#"{"rotation": [1,0,0, 0,1,0, 0,0,2], "translation_mm": [0,0,0]}"#).unwrap();
    let mut cmd = bin();
    cmd.arg("pose").arg("--color").arg(frame.join("color.png")).arg("--depth").arg(frame.join("depth.png"));
    cmd.arg("--camera").arg(frame.join("camera.json")).arg("--labels").arg(frame.join("labels.txt"));
    let r = cmd.arg("--out").arg(dir.join("bad")).arg("--base-from-camera").arg(&t_file).output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("T.json") && err.contains("not a proper rotation"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!dir.join("bad").join("poses.json").exists());
}
