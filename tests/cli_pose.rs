//! `tapvision pose` end to end through the binary: files in, poses.json / overlay.png /
//! cloud.ply out, failures reported in poses.json, bad input as a one-line error.
mod geometry_scene;
use geometry_scene::Scene;
use std::path::{Path, PathBuf};
use std::process::Command;
use tapvision::detect::labels::format_yolo_seg;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tapvision"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tapvision-cli-pose-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Write a frame directory (color.png, depth.png, camera.json, labels.txt) for scene `seed`;
/// `drop_class` leaves one class out of the labels.
fn write_frame(dir: &Path, seed: u64, drop_class: Option<u32>) {
    std::fs::create_dir_all(dir).unwrap();
    let scene = Scene::random(seed, 1.0);
    let frame = scene.render();
    let (w, h) = (scene.rig.color.width, scene.rig.color.height);
    // A plain picture: grey background, class colours where the masks are.
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([90, 110, 90]));
    for d in &frame.detections {
        let m = d.mask.as_ref().unwrap();
        let c = [[140, 100, 60], [110, 80, 50], [200, 200, 80], [80, 200, 200]][d.class_id as usize];
        for y in 0..h {
            for x in 0..w {
                if m.get(x, y) {
                    img.put_pixel(x, y, image::Rgb(c));
                }
            }
        }
    }
    img.save(dir.join("color.png")).unwrap();
    frame.depth.save(dir.join("depth.png")).unwrap();
    scene.rig.save(dir.join("camera.json")).unwrap();
    let polys: Vec<_> = frame.polygons.iter().filter(|p| Some(p.class_id) != drop_class).cloned().collect();
    std::fs::write(dir.join("labels.txt"), format_yolo_seg(&polys, w, h)).unwrap();
}

/// `tapvision pose` on the frame written to `f`: its colour image, the depth file `depth` and its
/// camera; the caller adds the masks' source and `--out`.
fn pose_frame(f: &Path, depth: &str) -> Command {
    let mut c = bin();
    c.args(["pose", "--color"]).arg(f.join("color.png")).arg("--depth").arg(f.join(depth));
    c.arg("--camera").arg(f.join("camera.json"));
    c
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn single_frame_writes_poses_overlay_and_cloud() {
    let dir = tmp("single");
    let f = dir.join("f");
    write_frame(&f, 11, None);
    let out = dir.join("out");
    let o =
        pose_frame(&f, "depth.png").arg("--labels").arg(f.join("labels.txt")).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j = read_json(&out.join("poses.json"));
    assert_eq!(j["status"], "ok", "{j}");
    assert_eq!(j["units"], "mm");
    assert_eq!(j["frame"], "depth_camera");
    let poses = j["poses"].as_array().unwrap();
    assert!(poses.len() >= 10, "{} poses", poses.len());
    for p in poses {
        for k in ["a", "o", "n"] {
            let v: Vec<f64> = p[k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert!((v.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-3, "{k} is a unit vector");
        }
    }
    assert!(j["trunk"]["skeleton"].as_array().unwrap().len() > 10);
    assert!(j["timing_ms"]["total"].as_f64().unwrap() > 0.0);
    let ply = std::fs::read_to_string(out.join("cloud.ply")).unwrap();
    assert!(ply.starts_with("ply\nformat ascii 1.0\n") && ply.contains("element edge"));
    let ov = image::open(out.join("overlay.png")).unwrap();
    assert_eq!((ov.width(), ov.height()), (960, 540));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn frames_directory_with_a_failing_frame_and_summary() {
    let dir = tmp("many");
    let frames = dir.join("frames");
    write_frame(&frames.join("a"), 12, None);
    write_frame(&frames.join("b"), 13, Some(0)); // no tapped area
    let out = dir.join("out");
    let o = bin().args(["pose", "--frames"]).arg(&frames).arg("--out").arg(&out).output().unwrap();
    // The run worked, one frame failed: exit status 2.
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["frames"], 2);
    assert_eq!(s["ok"], 1, "{s}");
    let b = read_json(&out.join("b").join("poses.json"));
    assert_eq!(b["status"], "failed");
    assert!(b["reason"].as_str().unwrap().contains("tapped area"), "{b}");
    assert!(b["poses"].as_array().unwrap().is_empty(), "no made-up poses");
    assert_eq!(read_json(&out.join("a").join("poses.json"))["status"], "ok");
    // The same frames through a list file (paths relative to the list), only frame a.
    std::fs::write(frames.join("list.txt"), "# frames\na\n").unwrap();
    let out2 = dir.join("out2");
    let o = bin().args(["pose", "--frames"]).arg(frames.join("list.txt")).arg("--out").arg(&out2).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read_json(&out2.join("a").join("poses.json"))["status"], "ok");
    assert!(!out2.join("b").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_is_a_one_line_error() {
    let dir = tmp("bad");
    let f = dir.join("f");
    write_frame(&f, 14, None);
    let run = |c: &mut Command| {
        let o = c.output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).trim().to_string())
    };
    let s = |p: PathBuf| p.to_string_lossy().into_owned();
    let labels = ["--labels", &s(f.join("labels.txt")), "--out", &s(dir.join("o"))];
    let (code, err) = run(pose_frame(&f, "nope.png").args(labels));
    assert_eq!(code, Some(1));
    assert!(err.starts_with("error:") && err.contains("nope.png") && err.lines().count() == 1, "{err}");
    // An 8-bit "depth" image.
    let (code, err) = run(pose_frame(&f, "color.png").args(labels));
    assert_eq!(code, Some(1));
    assert!(err.contains("16-bit"), "{err}");
    // Missing detector weights: named in a one-line error.
    let (code, err) = run(pose_frame(&f, "depth.png").args(["--weights", "w.safetensors", "--out", &s(dir.join("o"))]));
    assert_eq!(code, Some(1));
    assert!(err.contains("w.safetensors") && err.lines().count() == 1, "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn weights_run_the_detector_first() {
    // The detect fixtures' tiny random-weight model: its detections are not a rubber tree, so
    // the frame may fail — but it must fail with a reason, after detection ran, never panic.
    let dir = tmp("weights");
    let f = dir.join("f");
    write_frame(&f, 14, None);
    let s = |p: PathBuf| p.to_string_lossy().into_owned();
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/detect/tiny_seg.safetensors");
    let o = pose_frame(&f, "depth.png")
        .args(["--weights", &s(weights), "--imgsz", "320", "--out", &s(dir.join("o"))])
        .output()
        .unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("o/poses.json")).unwrap()).unwrap();
    assert!(doc["timing_ms"]["detection"].as_f64().unwrap() > 0.0, "{doc}");
    let status = doc["status"].as_str().unwrap();
    // Exit status 0 for a solved frame, 2 for a failed one.
    assert_eq!(o.status.code(), Some(if status == "ok" { 0 } else { 2 }), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(status == "ok" || (status == "failed" && doc["reason"].is_string()), "{doc}");
    if status == "failed" {
        assert!(doc["poses"].as_array().unwrap().is_empty());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn saved_detections_give_the_same_poses_as_the_masks_they_hold() {
    // detect's JSON (RLE masks) of a frame's own labels: `--detections` must reproduce the
    // `--labels` run exactly, for a folder of <frame name>.json and for one file; a JSON for
    // another image size is a one-line error naming the file.
    let dir = tmp("dets");
    let frames = dir.join("frames");
    let f = frames.join("a");
    write_frame(&f, 15, None);
    let img = image::open(f.join("color.png")).unwrap();
    let (w, h) = (img.width(), img.height());
    let dets = tapvision::detect::load_labels(f.join("labels.txt"), w, h).unwrap();
    let det_dir = dir.join("dets");
    std::fs::create_dir_all(&det_dir).unwrap();
    let doc = tapvision::detect::DetectionsJson::new(w, h, &dets);
    std::fs::write(det_dir.join("a.json"), serde_json::to_string(&doc).unwrap()).unwrap();
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let run = |extra: &[String], out: &Path| {
        let o = bin().args(["pose", "--frames", &s(&frames), "--out", &s(out)]).args(extra).output().unwrap();
        let j = read_json(&out.join("a").join("poses.json"));
        assert_eq!(
            o.status.code(),
            Some(if j["status"] == "ok" { 0 } else { 2 }),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        j
    };
    let from_labels = run(&[], &dir.join("o1"));
    let from_dets = run(&["--detections".into(), s(&det_dir)], &dir.join("o2"));
    assert_eq!(from_labels["status"], "ok", "{from_labels}");
    assert_eq!(from_labels["poses"], from_dets["poses"]);
    // One frame given by its files (not a frames folder), with saved detections.
    let single = |dets: &Path, out: &Path| {
        pose_frame(&f, "depth.png").args(["--detections", &s(dets), "--out", &s(out)]).output().unwrap()
    };
    let o = single(&det_dir.join("a.json"), &dir.join("o3"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read_json(&dir.join("o3").join("poses.json"))["poses"], from_labels["poses"]);
    // --conf applies to saved detections: a tapped area at score 0.1 is dropped at the default
    // 0.25 (the frame fails naming it) and kept at 0.05.
    let mut low = doc.clone();
    for d in low.detections.iter_mut().filter(|d| d.class_id == 0) {
        d.score = 0.1;
    }
    std::fs::write(det_dir.join("a.json"), serde_json::to_string(&low).unwrap()).unwrap();
    let dropped = run(&["--detections".into(), s(&det_dir)], &dir.join("o5"));
    assert_eq!(dropped["status"], "failed");
    assert!(dropped["reason"].as_str().unwrap().contains("tapped area"), "{dropped}");
    let kept = run(&["--detections".into(), s(&det_dir), "--conf".into(), "0.05".into()], &dir.join("o6"));
    assert_eq!(kept["poses"], from_labels["poses"]);
    let small = tapvision::detect::DetectionsJson::new(w / 2, h / 2, &[]);
    std::fs::write(det_dir.join("small.json"), serde_json::to_string(&small).unwrap()).unwrap();
    let o = single(&det_dir.join("small.json"), &dir.join("o4"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("small.json") && err.contains("colour image") && err.trim().lines().count() == 1, "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
