//! Each input check of the library, one table row per limit: the value just inside passes,
//! the value just outside (or NaN, or a typo) is an error naming what and the range. No GPU.
use serde_json::json;
use tapvision::detect::labels::{parse_labels, MAX_POINTS};
use tapvision::eval::io::parse_detections;
use tapvision::geometry::{PoseOptions, Rig, Shift};
use tapvision::nn::plan::Plan;
use tapvision::nn::spec::{Layer, Source};
use tapvision::nn::ModelSpec;

/// A small valid model whose backbone rows `rows` (YAML flow lists) come after a stem conv.
fn model(top: &str, rows: &[&str]) -> String {
    let mut t = format!("nc: 4\n{top}\nbackbone:\n  - [-1, 1, Conv, [16, 3, 2]]\n");
    for r in rows {
        t += &format!("  - {r}\n");
    }
    t + "  - [-1, 1, Conv, [32, 3, 2]]\n  - [-1, 1, Conv, [64, 3, 2]]\nhead:\n  - [[-3, -2, -1], 1, Detect, [nc]]\n"
}

fn spec_err(text: &str) -> String {
    match ModelSpec::from_text(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

/// (what, an edit of a valid camera.json, the error it must give).
type JsonEdit = (&'static str, fn(&mut serde_json::Value), &'static str);
type OptionsEdit = fn(&mut PoseOptions);
#[test]
fn model_spec_limits() {
    // (top-level keys, layer rows, accepted?, words the error must hold)
    let cases: &[(&str, &[&str], bool, &[&str])] = &[
        ("", &["[-1, 1, Conv, [16, 15, 1]]"], true, &[]),
        ("", &["[-1, 1, Conv, [16, 17, 1]]"], false, &["layer 1", "Conv kernel 17", "1..=15"]),
        ("", &["[-1, 1, Conv, [16, 3, 9]]"], false, &["Conv stride 9", "1..=8"]),
        ("", &["[-1, 1, Conv, [16, 3, 1, null, 1, 9]]"], false, &["Conv dilation 9", "1..=8"]),
        ("", &["[-1, 1, Conv, [16, 3, 1, 129]]"], false, &["Conv padding 129", "0..=128"]),
        ("", &["[-1, 1, Conv, [8192, 1, 1]]"], true, &[]),
        ("", &["[-1, 1, Conv, [8193, 1, 1]]"], false, &["8193 channels", "1..=8192"]),
        ("", &["[-1, 64, C2f, [16]]"], true, &[]),
        ("", &["[-1, 65, C2f, [16]]"], false, &["repeats after depth scaling 65", "0..=64"]),
        ("", &["[-1, 4294967295, C2f, [16]]"], false, &["repeats", "0..=64"]),
        ("", &["[-1, 1, C2f, [16, false, 1, 5.0]]"], false, &["C2f expansion e 5", "0.001..=4"]),
        ("", &["[-1, 1, nn.Upsample, [None, 9, nearest]]", "[-1, 1, Conv, [16, 9, 9]]"], false, &["scale_factor 9", "1..=8"]),
        ("", &["[[-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1], 1, Concat, [1]]"], false, &["65 layers", "1..=64"]),
        ("depth_multiple: 4.0", &[], true, &[]),
        ("depth_multiple: 1.0e9", &[], false, &["depth multiple", "0.001..=4"]),
        ("width_multiple: .nan", &[], false, &["width multiple", "NaN"]),
        ("width_multiple: 0", &[], false, &["width multiple 0"]),
        ("reg_max: 65", &[], false, &["`reg_max` 65", "2..=64"]),
        ("scales: {n: [0.33, 0.25, 0]}", &[], false, &["max_channels 0"]),
    ];
    for (top, rows, ok, needles) in cases {
        let text = model(top, rows);
        if *ok {
            ModelSpec::from_text(&text).unwrap_or_else(|e| panic!("{rows:?}: {e}"));
            continue;
        }
        let e = spec_err(&text);
        for n in *needles {
            assert!(e.contains(n), "{rows:?} {top}: {e:?} lacks {n:?}");
        }
    }
    assert!(spec_err(&model("", &[]).replace("nc: 4", "nc: 5000")).contains("`nc` 5000"));
    let seg = model("", &[]).replace("Detect, [nc]", "Segment, [nc, 257, 64]");
    assert!(spec_err(&seg).contains("Segment nm 257"));
    // Layer count and text size.
    let rows = vec!["[-1, 1, Conv, [16, 1, 1]]"; 996];
    assert_eq!(ModelSpec::from_text(&model("", &rows)).unwrap().layers.len(), 1000);
    let rows = vec!["[-1, 1, Conv, [16, 1, 1]]"; 997];
    assert!(spec_err(&model("", &rows)).contains("1001 layers, more than the 1000 accepted"));
    let big = model(&format!("# {}", "x".repeat(1 << 20)), &[]);
    assert!(spec_err(&big).contains("more than the 1048576 accepted"));
}

#[test]
fn graph_planes_are_bounded() {
    let up = "[-1, 1, nn.Upsample, [None, 8, nearest]]";
    let spec = ModelSpec::from_text(&model(
        "",
        &[up, up, up, up, up, up, "[-1, 1, Conv, [16, 3, 8]]", "[-1, 1, Conv, [16, 3, 8]]"],
    ))
    .unwrap();
    let e = tapvision::nn::lower(&spec, 256, 256).unwrap_err().to_string();
    assert!(e.contains("each side must be at most 16384"), "{e}");
    let e = tapvision::nn::lower(&ModelSpec::from_text(&model("", &[])).unwrap(), 20000, 64).unwrap_err().to_string();
    assert!(e.contains("20000×64"), "{e}");
}

#[test]
fn memory_plan_of_a_long_model_is_fast() {
    // 2·10^5 layers: the plan looked at every earlier lifetime of a buffer (quadratic; about
    // 20 s here), now one ordered look-up per buffer.
    let base = ModelSpec::from_text(&model("", &["[-1, 1, Conv, [16, 1, 1]]"])).unwrap();
    let (stem, body, tail) = (&base.layers[0], &base.layers[1], &base.layers[2..]);
    let n = 200_000;
    let mut layers: Vec<Layer> = vec![stem.clone()];
    for i in 1..=n {
        layers.push(Layer { index: i, inputs: vec![Source::Layer(i - 1)], ..body.clone() });
    }
    for (k, l) in tail.iter().enumerate() {
        let index = n + 1 + k;
        let inputs = match l.inputs.len() {
            1 => vec![Source::Layer(index - 1)],
            _ => (1..=3).rev().map(|d| Source::Layer(index - d)).collect(),
        };
        layers.push(Layer { index, inputs, ..l.clone() });
    }
    let spec = ModelSpec { layers, ..base };
    let t = std::time::Instant::now();
    let g = tapvision::nn::lower(&spec, 64, 64).unwrap();
    let plan = Plan::new(&g, 4);
    assert!(t.elapsed().as_secs_f64() < 8.0, "{:?} for {n} layers", t.elapsed());
    assert!(plan.buffers.len() <= 8, "a chain needs few buffers: {}", plan.buffers.len());
}

fn rig_json() -> serde_json::Value {
    serde_json::to_value(Rig::kinect_v2()).unwrap()
}

fn rig_err(v: &serde_json::Value) -> String {
    Rig::from_json(v.to_string().as_bytes(), "camera.json").map(|_| ()).unwrap_err().to_string()
}

#[test]
fn camera_json_keys_and_values() {
    Rig::from_json(rig_json().to_string().as_bytes(), "camera.json").unwrap();
    let edits: &[JsonEdit] = &[
        ("top", |v| v["depth_to_colour"] = json!({}), "did you mean \"depth_to_color\""),
        ("pinhole", |v| v["color"]["fxx"] = json!(1.0), "unknown key \"fxx\" in `color` (did you mean \"fx\"?)"),
        ("unit", |v| v["depth"]["depth_units_mm"] = json!(0.1), "did you mean \"depth_unit_mm\""),
        ("far", |v| v["depth"]["zzz"] = json!(0.1), "known keys: width"),
        ("extrinsics", |v| v["depth_to_color"]["translation"] = json!([0, 0, 0]), "did you mean \"translation_mm\""),
        ("width", |v| v["color"]["width"] = json!(0), "`color.width` 0"),
        ("height", |v| v["depth"]["height"] = json!(20000), "`depth.height` 20000"),
        ("fx", |v| v["color"]["fx"] = json!(-1.0), "`color.fx` -1"),
        ("cy", |v| v["depth"]["cy"] = json!(1e7), "`depth.cy`"),
        ("distortion", |v| v["color"]["distortion"] = json!([0, 0, 0, 0, 1e6]), "`color.distortion` value"),
        ("unit range", |v| v["depth"]["depth_unit_mm"] = json!(0.0), "`depth.depth_unit_mm` 0"),
        ("translation", |v| v["depth_to_color"]["translation_mm"] = json!([1e9, 0, 0]), "translation_mm"),
        ("not rotation", |v| v["depth_to_color"]["rotation"] = json!([1, 0, 0, 0, 1, 0, 0, 0, 2]), "not a rotation"),
        ("mirror", |v| v["depth_to_color"]["rotation"] = json!([1, 0, 0, 0, 1, 0, 0, 0, -1]), "det -1"),
    ];
    for (name, edit, needle) in edits {
        let mut v = rig_json();
        edit(&mut v);
        let e = rig_err(&v);
        assert!(e.contains(needle), "{name}: {e:?} lacks {needle:?}");
    }
}

#[test]
fn label_files_are_checked_before_masks_are_made() {
    assert_eq!(parse_labels("1 0.1 0.1 0.9 0.1 0.5 0.9\n", 64, 48).unwrap().len(), 1);
    // Beyond the image is clipped, not an error (trunks leave the frame).
    assert_eq!(parse_labels("1 -0.5 0.1 1.5 0.1 0.5 2.5\n", 64, 48).unwrap().len(), 1);
    for (text, needle) in [
        ("1 0.1 nan 0.9 0.1 0.5 0.9", "coordinate NaN"),
        ("1 0.1 0.1 inf 0.1 0.5 0.9", "coordinate inf"),
        ("1 0.1 0.1 0.9 0.1 0.5 1001", "-1000..=1000"),
        ("1 0.1 0.1 0.9 0.1 0.5", "≥ 3 x y pairs"),
    ] {
        let e = parse_labels(text, 64, 48).unwrap_err().to_string();
        assert!(e.contains("label line 1") && e.contains(needle), "{e}");
    }
    let long = format!("1{}", " 0.5 0.5".repeat(MAX_POINTS + 1));
    assert!(parse_labels(&long, 8, 8).unwrap_err().to_string().contains("polygon points"));
    // 5000 instances of a 16384×16384 image: 1.25 TiB of masks, refused before the first.
    let many = "1 0.1 0.1 0.9 0.1 0.5 0.9\n".repeat(5000);
    let e = parse_labels(&many, 16384, 16384).unwrap_err().to_string();
    assert!(e.contains("5000 masks of 16384x16384") && e.contains("1024 MiB"), "{e}");
}

fn detections(image: serde_json::Value, dets: serde_json::Value) -> Result<usize, String> {
    parse_detections(json!({"image": image, "detections": dets}).to_string().as_bytes())
        .map(|(_, d)| d.len())
        .map_err(|e| e.to_string())
}

#[test]
fn detections_json_is_checked_before_masks_are_decoded() {
    let img = json!({"width": 4, "height": 2});
    let det = |score: f64, mask: serde_json::Value| json!([{"class_id": 1, "score": score, "box_xyxy": [0, 0, 2, 2], "mask": mask}]);
    assert_eq!(detections(img.clone(), det(0.5, json!({"size": [2, 4], "counts": [3, 2, 3]}))), Ok(1));
    let cases = [
        (img.clone(), det(1.5, json!(null)), "score 1.5"),
        (img.clone(), det(0.5, json!({"size": [2, 4], "counts": [3, 2, 2]})), "RLE counts sum to 7"),
        (img.clone(), det(0.5, json!({"size": [4, 2], "counts": [8]})), "mask size [4, 2] differs"),
        (json!({"width": 0, "height": 2}), json!([]), "zero-size"),
        (
            json!({"width": 65536, "height": 65536}),
            det(0.5, json!({"size": [65536, 65536], "counts": [4294967295u32, 1]})),
            "at most 16384",
        ),
        (
            json!({"width": 16384, "height": 16384}),
            json!(vec![
                json!({"class_id": 0, "score": 0.5, "box_xyxy": [0, 0, 1, 1], "mask": {"size": [16384, 16384], "counts": [268435456]}});
                5
            ]),
            "5 masks of 16384x16384",
        ),
        (img.clone(), json!([{"class_id": 1, "score": 0.5, "box_xyxy": [0, 0, 1e39, 2]}]), "box_xyxy"),
        (
            img.clone(),
            json!([{"class_id": 0, "score": 1, "box_xyxy": [0, 0, 2, 2], "outline": [[0, 0], [1, 1]]}]),
            "outline needs ≥ 3 points",
        ),
        (
            img.clone(),
            json!([{"class_id": 0, "score": 1, "box_xyxy": [0, 0, 2, 2], "outline": [[0, 0], [1, 1e9], [2, 0]]}]),
            "outline coordinate 1000000000",
        ),
    ];
    let with_outline =
        json!([{"class_id": 0, "score": 1, "box_xyxy": [0, 0, 2, 2], "outline": [[0, 0], [1, 1], [2, 0]]}]);
    assert_eq!(detections(img.clone(), with_outline), Ok(1));
    for (image, dets, needle) in cases {
        let e = detections(image, dets).unwrap_err();
        assert!(e.contains(needle), "{e:?} lacks {needle:?}");
    }
}

#[test]
fn pose_options_are_checked_by_the_library_too() {
    PoseOptions::default().validate().unwrap();
    let edits: &[(OptionsEdit, &str)] = &[
        (|o| o.cut_spacing_mm = 0.0, "cut_spacing_mm 0"),
        (|o| o.cut_spacing_mm = f64::NAN, "cut_spacing_mm NaN"),
        (|o| o.skeleton.slice_mm = 1e-300, "slice_mm"),
        (|o| o.radius_min_others = usize::MAX, "radius_min_others"),
        (|o| o.skeleton.min_points = usize::MAX, "slice_min_points"),
        (|o| o.z_range = [f64::NAN, 3000.0], "z_min NaN"),
        (|o| o.z_range = [2000.0, 1000.0], "below z_max"),
        (|o| o.skeleton.radius_range = [500.0, 400.0], "below radius_max_mm"),
        (|o| o.voxel_mm = 0.0, "voxel_mm 0"),
        (|o| o.shift = Shift::Px(f64::INFINITY), "shift_px inf"),
        (|o| o.key_step_px = 0, "key_step_px 0"),
    ];
    for (edit, needle) in edits {
        let mut o = PoseOptions::default();
        edit(&mut o);
        let e = o.validate().unwrap_err().to_string();
        assert!(e.contains(needle), "{e:?} lacks {needle:?}");
    }
}
