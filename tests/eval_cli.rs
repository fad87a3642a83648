//! `tapvision eval` end to end on the pycocotools fixture: tables, metrics.json and plots; and
//! `--weights` running the detector over a rendered data set.
use tapvision::cli::eval::{run, Args};

fn args(out: std::path::PathBuf) -> Args {
    let fx = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/eval");
    Args {
        data: None,
        split: "val".into(),
        labels: Some(fx.join("labels")),
        images: None,
        // The fixture's masks were rasterised by pixel centres (scripts/make-eval-fixtures.py).
        label_convention: tapvision::detect::LabelConvention::Edges,
        detections: Some(fx.join("detections")),
        weights: None,
        poses: None,
        out,
        conf: None,
        max_det: 100,
        json: true,
    }
}

#[test]
fn eval_writes_metrics_and_plots() {
    let out = std::env::temp_dir().join(format!("tapvision-eval-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    run(args(out.clone())).unwrap();
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    let exp: serde_json::Value = serde_json::from_slice(
        &std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/eval/expected.json"))
            .unwrap(),
    )
    .unwrap();
    let all = &m["detection"]["groups"][0];
    assert_eq!(all["group"], "all");
    assert!((all["mask"]["map50_95"].as_f64().unwrap() - exp["mask"]["map50_95"].as_f64().unwrap()).abs() < 1e-3);
    for p in ["pr_box.png", "pr_mask.png"] {
        let (w, h) = image::image_dimensions(out.join(p)).unwrap();
        assert!(w > 100 && h > 100);
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn weights_run_the_detector_over_the_data_set() {
    // Two small rendered frames and the detect fixtures' tiny random-weight model: eval must
    // run the detector on every val image and report metrics (near zero for random weights),
    // also per kind of the style family the frames were rendered with.
    let root = std::env::temp_dir().join(format!("tapvision-eval-cli-w-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    tapvision::synth::write_dataset(&tapvision::synth::SynthOptions {
        out: root.join("data"),
        count: 2,
        seed: 5,
        train_fraction: 0.0,
        color_size: (320, 180),
        lighting: None,
        age: None,
        ranges: tapvision::synth::SceneRanges {
            styles: tapvision::synth::StyleSet::parse("background").unwrap(),
            ..Default::default()
        },
        progress: false,
        registered: false,
    })
    .unwrap();
    let mut a = args(root.join("out"));
    a.labels = None;
    a.detections = None;
    a.data = Some(root.join("data"));
    a.weights =
        Some(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/detect/tiny_seg.safetensors"));
    run(a).unwrap();
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(root.join("out/metrics.json")).unwrap()).unwrap();
    let all = &m["detection"]["groups"][0];
    assert_eq!(all["group"], "all", "{m}");
    for kind in ["box", "mask"] {
        let v = all[kind]["map50_95"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&v), "{kind}: {v}");
    }
    // one group per background kind drawn, together covering both frames
    let groups = m["detection"]["groups"].as_array().unwrap();
    let styled: Vec<&serde_json::Value> =
        groups.iter().filter(|g| g["group"].as_str().unwrap().starts_with("background:")).collect();
    let names: Vec<&str> = groups.iter().filter_map(|g| g["group"].as_str()).collect();
    assert!(!styled.is_empty(), "no style groups among {names:?}");
    let frames: u64 = styled.iter().map(|g| g["mask"]["images"].as_u64().unwrap_or(0)).sum();
    assert_eq!(frames, 2, "the style groups hold every frame once: {styled:?}");
    // Labels without their images: a clear error, not a guess.
    let mut b = args(root.join("out2"));
    b.detections = None;
    b.weights = Some("model.safetensors".into());
    let e = run(b).unwrap_err().to_string();
    assert!(e.contains("no image found"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}
