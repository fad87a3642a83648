//! Seed corpora for the fuzz targets in `fuzz/` from the test fixtures and the library's own
//! writers, so every seed starts valid and the fuzzer mutates from inputs that reach deep:
//! `cargo run --release --example fuzz_seeds -- fuzz/corpus` (scripts/fuzz.sh does this).
//! One folder per target; nothing here needs a GPU.
use safetensors::{tensor::TensorView, Dtype};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use tapvision::detect::{labels::format_yolo_seg, DetectionsJson, LabelPolygon};
use tapvision::geometry::Rig;
use tapvision::nn::{check_file, expected_keys, ModelSpec, WeightFile};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn put(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::create_dir_all(dir).expect("corpus folder");
    std::fs::write(dir.join(name), bytes).expect("corpus file");
}

/// Two small models, a Detect and a Segment head on three 8-channel levels: a few KiB each,
/// so the fuzzer spends its mutations on the header and the metadata rather than on data.
fn tiny_models() -> Vec<(&'static str, String)> {
    let backbone = r#"[[-1, 1, "Conv", [8, 3, 2]], [-1, 1, "Conv", [8, 3, 2]], [-1, 1, "C2f", [8, true]], [-1, 1, "Conv", [8, 3, 2]]]"#;
    [("detect", r#"[[[1, 2, 3], 1, "Detect", ["nc"]]]"#), ("segment", r#"[[[1, 2, 3], 1, "Segment", ["nc", 4, 8]]]"#)]
        .into_iter()
        .map(|(name, head)| (name, format!(r#"{{"nc": 2, "reg_max": 4, "backbone": {backbone}, "head": {head}}}"#)))
        .collect()
}

/// A valid weights file for `yaml`: zeros, unit BatchNorm variances and DFL's fixed ramp.
fn weights_for(yaml: &str) -> Vec<u8> {
    let spec = ModelSpec::from_text(yaml).expect("seed model");
    let head = spec.layers.len() - 1;
    let dfl = format!("model.{head}.dfl.conv.weight");
    let tensors: Vec<(String, Vec<usize>, Vec<u8>)> = expected_keys(&spec)
        .into_iter()
        .filter(|k| !k.optional)
        .map(|k| {
            let n: usize = k.shape.iter().product();
            let value = |i: usize| -> f32 {
                if k.name == dfl {
                    i as f32
                } else if k.name.ends_with("running_var") {
                    1.0
                } else {
                    0.0
                }
            };
            let bytes = (0..n).flat_map(|i| value(i).to_le_bytes()).collect();
            (k.name, k.shape, bytes)
        })
        .collect();
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .map(|(n, s, b)| (n.clone(), TensorView::new(Dtype::F32, s.clone(), b).expect("tensor")))
        .collect();
    let meta = HashMap::from([
        ("yaml".to_string(), yaml.to_string()),
        ("names".to_string(), r#"["a", "b"]"#.to_string()),
        ("imgsz".to_string(), "64".to_string()),
    ]);
    let bytes = safetensors::serialize(views, Some(meta)).expect("serialize");
    let file = WeightFile::parse(&bytes, "seed").expect("seed parses");
    check_file(&file, "seed").expect("seed is a valid weights file");
    bytes
}

fn fixture_files(dir: &str, ext: &str, at_most: usize) -> Vec<(String, Vec<u8>)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .expect("fixture folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    paths.sort();
    paths.truncate(at_most);
    paths
        .iter()
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(p).expect("fixture")))
        .collect()
}

fn main() {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "fuzz/corpus".into()));

    for (name, yaml) in tiny_models() {
        put(&out.join("weights"), &format!("{name}.safetensors"), &weights_for(&yaml));
        put(&out.join("model_spec"), &format!("{name}.json"), yaml.as_bytes());
    }
    for (name, bytes) in fixture_files("models", "yaml", 8) {
        put(&out.join("model_spec"), &name, &bytes);
    }

    // Labels: two bytes of image size, then the text.
    for (name, bytes) in fixture_files("tests/fixtures/eval/labels", "txt", 3) {
        put(&out.join("labels"), &name, &[&[95u8, 71][..], &bytes].concat());
    }
    let square = LabelPolygon { class_id: 1, points: vec![[4.0, 4.0], [60.0, 6.0], [58.0, 40.0], [5.0, 38.0]] };
    put(
        &out.join("labels"),
        "square.txt",
        &[&[63u8, 47][..], format_yolo_seg(std::slice::from_ref(&square), 64, 48).as_bytes()].concat(),
    );

    for (name, bytes) in fixture_files("tests/fixtures/eval/detections", "json", 3) {
        put(&out.join("detect_json"), &name, &bytes);
    }
    let dets = tapvision::detect::labels::polygons_to_detections(&[square], 64, 48, Default::default());
    put(
        &out.join("detect_json"),
        "square.json",
        serde_json::to_string(&DetectionsJson::new(64, 48, &dets)).unwrap().as_bytes(),
    );

    let rig = Rig::kinect_v2();
    put(&out.join("camera_json"), "kinect_v2.json", serde_json::to_string_pretty(&rig).unwrap().as_bytes());
    let mut distorted = rig.with_color_size(960, 540);
    distorted.color.distortion = Some([0.1, -0.05, 0.001, -0.001, 0.01].into());
    distorted.depth.depth_unit_mm = 0.25;
    put(&out.join("camera_json"), "distorted.json", serde_json::to_string(&distorted).unwrap().as_bytes());
    distorted.color.distortion = Some([0.5, -2.6, 1e-3, -5e-4, 1.5, 0.4, -2.4, 1.4].into());
    distorted.depth.pinhole.distortion = Some([5.62, 3.52, 2.8e-5, -7.4e-5, 0.17, 5.95, 5.33, 0.92].into());
    put(&out.join("camera_json"), "rational.json", serde_json::to_string(&distorted).unwrap().as_bytes());
    put(
        &out.join("camera_json"),
        "base_from_camera.json",
        br#"{"quaternion_xyzw": [0, 0, 0.7071068, 0.7071068], "translation_m": [0.4, -0.1, 0.9]}"#,
    );
    put(
        &out.join("camera_json"),
        "base_matrix.json",
        br#"{"matrix": [[1, 0, 0, 10], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}"#,
    );

    // camera_import: a format byte, a mode byte, then a fixture of that format.
    let cameras = root().join("tests/fixtures/cameras");
    for (kind, file) in [
        (0u8, "ros_color.yaml"),
        (0, "ros_depth.yaml"),
        (1, "open3d_color.json"),
        (0, "ros_color_rational.yaml"),
        (2, "k4a_calibration.json"),
        (2, "k4a_calibration_rational.json"),
        (3, "realsense.json"),
        (4, "depth_to_color.yaml"),
    ] {
        let bytes = std::fs::read(cameras.join(file)).expect("camera fixture");
        put(&out.join("camera_import"), file, &[&[kind, 0][..], &bytes].concat());
    }

    let command_lines: [&[&str]; 8] = [
        &[
            "pose",
            "--color",
            "c.png",
            "--depth",
            "d.png",
            "--camera",
            "camera.json",
            "--labels",
            "l.txt",
            "--out",
            "o",
            "--slice-mm",
            "20",
            "--cut-spacing-mm",
            "10",
            "--radius-min",
            "6",
            "--z-min",
            "300",
        ],
        &[
            "pose",
            "--frames",
            "f",
            "--weights",
            "w.safetensors",
            "--conf",
            "0.25",
            "--imgsz",
            "640",
            "--out",
            "o",
            "--shift-px",
            "4",
        ],
        &[
            "detect",
            "--weights",
            "w",
            "a.png",
            "--out",
            "o",
            "--conf",
            "0.25",
            "--iou",
            "0.7",
            "--max-det",
            "300",
            "--classes",
            "0,1",
        ],
        &[
            "synth",
            "--out",
            "d",
            "--count",
            "3",
            "--size",
            "640x360",
            "--distance",
            "500-1500",
            "--split",
            "80/20",
            "--age",
            "2",
        ],
        &["eval", "--data", "d", "--detections", "x", "--conf", "0.5", "--max-det", "100"],
        &["bench", "--weights", "w", "--imgsz", "384,640", "--runs", "3", "--warmup", "1"],
        &["info", "--weights", "w", "--imgsz", "640"],
        &["gallery", "--data", "d", "--count", "4", "--cols", "2", "--tile", "320"],
    ];
    for (i, args) in command_lines.iter().enumerate() {
        put(&out.join("cli_options"), &format!("args{i}"), args.join("\0").as_bytes());
    }
    println!("seeded {}", out.display());
}
