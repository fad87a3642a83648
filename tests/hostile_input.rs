//! Hostile and careless input through the binary, one test per kind of probe: every one is a
//! one-line error and exit status 1 (or the right answer), never a panic, an endless loop, an
//! exhausted memory, a silently wrong result or a user's file lost. The limits themselves are
//! tested at the library level in tests/input_limits.rs; docs/reliability.md lists both.
mod cli_support;
use cli_support::{fails, run};
use std::path::{Path, PathBuf};
use tapvision::geometry::{DepthImage, Rig};

fn tmp(name: &str) -> PathBuf {
    let d = cli_support::tmp("hostile_input", name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn tiny_weights() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/detect/tiny_seg.safetensors")
}

/// A frame folder with a 64×48 colour image, a depth image and a camera.json of that size.
fn frame(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    image::RgbImage::from_pixel(64, 48, image::Rgb([90, 110, 90])).save(dir.join("color.png")).unwrap();
    DepthImage { width: 64, height: 48, data: vec![1000; 64 * 48] }.save(dir.join("depth.png")).unwrap();
    Rig::kinect_v2().with_color_size(64, 48).save(dir.join("camera.json")).unwrap();
    dir.to_path_buf()
}

/// `pose` on the frame in `f` with extra arguments.
fn pose_args(f: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["pose", "--color", &s(&f.join("color.png")), "--depth", &s(&f.join("depth.png"))]
        .iter()
        .map(|x| x.to_string())
        .collect();
    a.extend(["--camera".into(), s(&f.join("camera.json")), "--out".into(), s(out)]);
    a.extend(extra.iter().map(|x| x.to_string()));
    a
}

/// (what, an edit of a valid camera.json, what the error must name).
type CameraEdit = (&'static str, fn(&mut serde_json::Value), &'static [&'static str]);
#[test]
fn label_coordinates_nan_or_inf_are_an_error_not_a_panic() {
    let d = tmp("labels");
    let f = frame(&d.join("f"));
    for (name, v) in [("nan", "nan"), ("inf", "inf"), ("neg", "-inf")] {
        let labels = d.join(format!("{name}.txt"));
        std::fs::write(&labels, format!("1 0.1 0.1 0.9 0.1 {v} 0.9\n")).unwrap();
        fails(
            &pose_args(&f, &d.join("o"), &["--labels", &s(&labels)]),
            &[&format!("{name}.txt"), "label line 1", "finite"],
        );
        // eval --labels reads them too (image sizes from a detections file).
        let (ld, dd) = (d.join(format!("l-{name}")), d.join(format!("d-{name}")));
        std::fs::create_dir_all(&ld).unwrap();
        std::fs::create_dir_all(&dd).unwrap();
        std::fs::copy(&labels, ld.join("a.txt")).unwrap();
        std::fs::write(dd.join("a.json"), r#"{"image": {"width": 64, "height": 48}, "detections": []}"#).unwrap();
        fails(
            &["eval", "--labels", &s(&ld), "--detections", &s(&dd), "--out", &s(&d.join("e"))],
            &["a.txt", "label line 1", "finite"],
        );
    }
}

#[test]
fn a_huge_rle_mask_is_refused_before_it_is_allocated() {
    // 65536×65536 overflowed u32 in Mask::new and indexed out of bounds.
    let d = tmp("rle");
    let f = frame(&d.join("f"));
    let json = r#"{"image": {"width": 65536, "height": 65536}, "detections": [{"class_id": 1, "score": 0.9,
        "box_xyxy": [0, 0, 10, 10], "mask": {"size": [65536, 65536], "counts": [4294967295, 1]}}]}"#;
    std::fs::write(d.join("big.json"), json).unwrap();
    fails(
        &pose_args(&f, &d.join("o"), &["--detections", &s(&d.join("big.json"))]),
        &["big.json", "65536x65536", "at most 16384"],
    );
    // A mask naming another size than its image, and NaN scores, too.
    let json = r#"{"image": {"width": 64, "height": 48}, "detections": [{"class_id": 1, "score": 0.9,
        "box_xyxy": [0, 0, 10, 10], "mask": {"size": [65536, 65536], "counts": [4294967295, 1]}}]}"#;
    std::fs::write(d.join("other.json"), json).unwrap();
    fails(
        &pose_args(&f, &d.join("o"), &["--detections", &s(&d.join("other.json"))]),
        &["other.json", "detection 0", "mask size"],
    );
}

#[test]
fn pose_options_out_of_range_fail_while_parsing() {
    let d = tmp("pose-options");
    let f = frame(&d.join("f"));
    let o = d.join("o");
    for (opt, v, range) in [
        ("--radius-min", "18446744073709551615", "0..=1000"),
        ("--slice-mm", "1e-300", "1..=10000"),
        ("--cut-spacing-mm", "0", "1..=10000"),
        ("--cut-spacing-mm", "-5", "1..=10000"),
        ("--z-min", "NaN", "0..=100000"),
        ("--voxel-mm", "inf", "0.1..=1000"),
        ("--conf", "NaN", "0..=1"),
        ("--key-step-px", "0", "1..=10000"),
        ("--line-degree", "4", "auto or an integer in 1..=3"),
        ("--line-degree", "cubic", "auto or an integer in 1..=3"),
    ] {
        fails(&pose_args(&f, &o, &["--labels", "l.txt", opt, v]), &[opt, v, range]);
    }
    // Each is in range, but the window is empty.
    fails(
        &pose_args(&f, &o, &["--labels", "l.txt", "--z-min", "900", "--z-max", "400"]),
        &["z_min 900", "below z_max 400"],
    );
    assert!(!o.exists(), "nothing written");
}

#[test]
fn sizes_that_exhaust_memory_fail_while_parsing() {
    let d = tmp("sizes");
    fails(&["synth", "--out", &s(&d.join("s")), "--size", "100000x100000"], &["--size", "100000x100000", "32..=4096"]);
    fails(&["synth", "--out", &s(&d.join("s")), "--count", "0"], &["--count", "1..=1000000"]);
    fails(
        &["detect", "--weights", &s(&tiny_weights()), "--out", &s(&d.join("o")), "a.png", "--imgsz", "100000"],
        &["--imgsz", "32..=4096"],
    );
    // NaN thresholds were accepted and compared false everywhere.
    for (opt, v) in [("--conf", "NaN"), ("--iou", "2"), ("--max-det", "-1")] {
        fails(&["detect", "--weights", &s(&tiny_weights()), "--out", &s(&d.join("o")), "a.png", opt, v], &[opt, v]);
    }
    fails(&["eval", "--labels", &s(&d), "--detections", &s(&d), "--conf", "nan"], &["--conf", "0..=1"]);
    fails(&["gallery", "--data", &s(&d), "--tile", "100000"], &["--tile", "32..=2048"]);
}

#[test]
fn model_yaml_bounds_and_the_million_layer_model() {
    let d = tmp("yaml");
    let yaml = |name: &str, text: String| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let head = "head:\n  - [[-3, -2, -1], 1, Detect, [nc]]\n";
    let chain = |n: usize| {
        let mut t = String::from("nc: 4\nbackbone:\n  - [-1, 1, Conv, [16, 3, 2]]\n");
        t.push_str(&"  - [-1, 1, Conv, [16, 1, 1]]\n".repeat(n));
        t + "  - [-1, 1, Conv, [32, 3, 2]]\n  - [-1, 1, Conv, [64, 3, 2]]\n" + head
    };
    let p = yaml("depth.yaml", "nc: 4\ndepth_multiple: 1e9\nbackbone:\n  - [-1, 3, C2f, [16]]\n".to_string() + head);
    fails(&["info", "--weights", &s(&p)], &["depth.yaml", "depth multiple", "0.001..=4"]);
    let p = yaml(
        "repeats.yaml",
        "nc: 4\nbackbone:\n  - [-1, 1, Conv, [16, 3, 2]]\n  - [-1, 4294967295, C2f, [16]]\n".to_string() + head,
    );
    fails(&["info", "--weights", &s(&p)], &["repeats.yaml", "layer 1", "repeats", "0..=64"]);
    // 10^6 layers took minutes (quadratic); now the text size stops it at once, and a
    // model just over the layer limit says so.
    let t = std::time::Instant::now();
    let p = yaml("million.yaml", chain(1_000_000));
    fails(&["info", "--weights", &s(&p)], &["million.yaml", "bytes"]);
    let p = yaml("thousand.yaml", chain(1000));
    fails(&["info", "--weights", &s(&p)], &["thousand.yaml", "1004 layers", "1000 accepted"]);
    assert!(t.elapsed().as_secs() < 20, "{:?}", t.elapsed());
    // Within the limit, a long model is fast.
    let p = yaml("long.yaml", chain(990));
    let o = run(&["info", "--weights", &s(&p)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn max_det_zero_gives_zero_detections() {
    let d = tmp("maxdet");
    let img = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/detect/img_odd.png");
    // At conf 0 every anchor is a candidate and without masks none is dropped for an empty
    // mask, so max-det alone decides.
    for (max_det, want) in [("0", 0usize), ("2", 2)] {
        let out = d.join(format!("o{max_det}"));
        let o = run(&[
            "detect",
            "--weights",
            &s(&tiny_weights()),
            &s(&img),
            "--out",
            &s(&out),
            "--conf",
            "0",
            "--no-masks",
            "--max-det",
            max_det,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("img_odd.json")).unwrap()).unwrap();
        assert_eq!(doc["detections"].as_array().unwrap().len(), want, "--max-det {max_det}");
    }
}

#[test]
fn misspelt_camera_keys_and_bad_values_are_named() {
    let d = tmp("camera");
    let f = frame(&d.join("f"));
    let good: serde_json::Value = serde_json::from_slice(&std::fs::read(f.join("camera.json")).unwrap()).unwrap();
    let cases: [CameraEdit; 5] = [
        ("typo", |v| v["depth"]["depth_units_mm"] = 0.1.into(), &["depth_units_mm", "did you mean \"depth_unit_mm\""]),
        ("top", |v| v["colour"] = serde_json::json!({}), &["\"colour\"", "did you mean \"color\""]),
        ("focal", |v| v["color"]["fx"] = 0.0.into(), &["`color.fx` 0", "0.001..=1000000"]),
        ("unit", |v| v["depth"]["depth_unit_mm"] = (-1.0).into(), &["depth_unit_mm", "-1"]),
        ("rotation", |v| v["depth_to_color"]["rotation"][0] = 2.0.into(), &["rotation", "not a rotation"]),
    ];
    for (name, edit, needles) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let cam = d.join(format!("{name}.json"));
        std::fs::write(&cam, v.to_string()).unwrap();
        let mut a = pose_args(&f, &d.join("o"), &["--labels", "l.txt"]);
        let at = a.iter().position(|x| x == "--camera").unwrap();
        a[at + 1] = s(&cam);
        let file = format!("{name}.json");
        let mut all = vec![file.as_str()];
        all.extend(needles.iter());
        fails(&a, &all);
    }
}

#[test]
fn synth_distance_must_be_finite_and_a_data_set_is_not_mixed() {
    let d = tmp("synth");
    let out = d.join("data");
    fails(&["synth", "--out", &s(&out), "--distance", "1-inf"], &["--distance", "1-inf", "finite"]);
    fails(&["synth", "--out", &s(&out), "--distance", "900-500"], &["--distance", "MIN <= MAX"]);
    let out_arg = s(&out);
    let synth = |count: &str, extra: &[&str]| {
        let mut a = vec!["synth", "--out", &out_arg, "--count", count, "--size", "64x48", "--seed", "3"];
        a.extend(extra);
        run(&a)
    };
    assert!(synth("2", &[]).status.success());
    // A user's own file in the folder survives --overwrite; only the data set goes.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let o = synth("1", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("already holds a data set") && err.contains("--overwrite") && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(out.join("frames/000001").exists(), "the refused run removed nothing");
    let o = synth("1", &["--overwrite"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let frames: Vec<_> = std::fs::read_dir(out.join("frames")).unwrap().collect();
    assert_eq!(frames.len(), 1, "old frames removed first");
    let images = std::fs::read_dir(out.join("images/train")).unwrap().count()
        + std::fs::read_dir(out.join("images/val")).unwrap().count();
    assert_eq!(images, 1);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["count"], 1);
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "mine");
}

#[test]
fn detect_never_writes_over_its_own_inputs() {
    // `detect --out ov ov`: ov/a.png would write ov/a.overlay.png, which is also an input.
    let d = tmp("detect-inputs");
    let ov = d.join("ov");
    std::fs::create_dir_all(&ov).unwrap();
    let img = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/detect/img_odd.png");
    std::fs::copy(&img, ov.join("a.png")).unwrap();
    std::fs::copy(&img, ov.join("a.overlay.png")).unwrap();
    let before = std::fs::read(ov.join("a.overlay.png")).unwrap();
    fails(
        &["detect", "--weights", &s(&tiny_weights()), "--out", &s(&ov), &s(&ov)],
        &["a.overlay.png", "would overwrite the input"],
    );
    assert_eq!(std::fs::read(ov.join("a.overlay.png")).unwrap(), before);
    assert!(!ov.join("a.json").exists(), "nothing written");
    // Two images of one stem.
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::copy(&img, other.join("a.png")).unwrap();
    fails(
        &[
            "detect",
            "--weights",
            &s(&tiny_weights()),
            "--out",
            &s(&d.join("o")),
            &s(&ov.join("a.png")),
            &s(&other.join("a.png")),
        ],
        &["same image stem `a`"],
    );
}

#[test]
fn two_frames_of_one_name_are_refused() {
    // A list file naming x/f and y/f: the second frame overwrote the first, and the summary
    // said 2/2 ok.
    let d = tmp("frame-names");
    frame(&d.join("x/f"));
    frame(&d.join("y/f"));
    std::fs::write(d.join("list.txt"), "x/f\ny/f\n").unwrap();
    let out = d.join("out");
    fails(
        &["pose", "--frames", &s(&d.join("list.txt")), "--out", &s(&out), "--labels", "l.txt"],
        &["same frame name `f`", "x/f", "y/f"],
    );
    assert!(!out.exists(), "nothing written");
    // An --out inside a frame that would replace its inputs.
    let f = frame(&d.join("z"));
    std::fs::copy(f.join("color.png"), f.join("overlay.png")).unwrap();
    let a = [
        "pose",
        "--color",
        &s(&f.join("overlay.png")),
        "--depth",
        &s(&f.join("depth.png")),
        "--camera",
        &s(&f.join("camera.json")),
        "--labels",
        "l.txt",
        "--out",
        &s(&f),
    ];
    fails(&a, &["overlay.png", "would overwrite the input"]);
}

#[test]
fn exit_status_two_when_some_frames_failed_and_help_says_so() {
    // eval: one of two frames has no detections file → 2; both have one → 0.
    let d = tmp("exit");
    let (labels, dets) = (d.join("labels"), d.join("dets"));
    std::fs::create_dir_all(&labels).unwrap();
    std::fs::create_dir_all(&dets).unwrap();
    for stem in ["a", "b"] {
        std::fs::write(labels.join(format!("{stem}.txt")), "1 0.1 0.1 0.9 0.1 0.5 0.9\n").unwrap();
    }
    std::fs::write(dets.join("a.json"), r#"{"image": {"width": 64, "height": 48}, "detections": []}"#).unwrap();
    let images = d.join("images");
    std::fs::create_dir_all(&images).unwrap();
    for stem in ["a", "b"] {
        image::RgbImage::new(64, 48).save(images.join(format!("{stem}.png"))).unwrap();
    }
    let eval = || {
        run(&[
            "eval",
            "--labels",
            &s(&labels),
            "--images",
            &s(&images),
            "--detections",
            &s(&dets),
            "--out",
            &s(&d.join("e")),
        ])
    };
    let o = eval();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::copy(dets.join("a.json"), dets.join("b.json")).unwrap();
    let o = eval();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let help = String::from_utf8_lossy(&run(&["--help"]).stdout).to_string();
    assert!(help.contains("Exit status: 0") && help.contains("2 the run worked but some frames failed"), "{help}");
    // A command-line error is one line too, and exit status 1 (clap's own is 2).
    fails(&["pose", "--color", "c.png", "--out", "o"], &["--depth", "required"]);
}
