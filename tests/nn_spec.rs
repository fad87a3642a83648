//! Model spec, registry keys, parameter counts, output shapes and the memory plan, against
//! ultralytics' own model (tests/fixtures/nnspec/*.json, made by
//! scripts/make-nnspec-fixtures.sh). No GPU needed.
use tapvision::nn::graph::Role;
use tapvision::nn::plan::Plan;
use tapvision::nn::summary::summarize;
use tapvision::nn::{expected_keys, ModelSpec};

/// An input size and the output shape of every layer at it (None where the layer has none).
type SizeShapes = ((u32, u32), Vec<Option<Vec<u32>>>);
struct Reference {
    yaml: serde_json::Value,
    keys: Vec<(String, Vec<usize>)>,
    params: u64,
    layer_params: Vec<u64>,
    shapes: Vec<SizeShapes>,
}

fn reference(name: &str) -> Reference {
    let path = format!("{}/tests/fixtures/nnspec/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let keys = v["keys"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| {
            (
                k[0].as_str().unwrap().to_string(),
                k[1].as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect(),
            )
        })
        .collect();
    let layer_params = v["layers"].as_array().unwrap().iter().map(|l| l["params"].as_u64().unwrap()).collect();
    let shapes = v["shapes"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, s)| {
            let hw: Vec<u32> = k.split(',').map(|x| x.parse().unwrap()).collect();
            let per = s
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_array().map(|a| a.iter().map(|y| y.as_u64().unwrap() as u32).collect()))
                .collect();
            ((hw[0], hw[1]), per)
        })
        .collect();
    Reference { yaml: v["yaml"].clone(), keys, params: v["params"].as_u64().unwrap(), layer_params, shapes }
}

fn spec_of(r: &Reference) -> ModelSpec {
    ModelSpec::from_text(&serde_json::to_string(&r.yaml).unwrap()).unwrap()
}

fn check_model(name: &str, gflops_640: (f64, f64)) {
    let r = reference(name);
    let spec = spec_of(&r);
    // Every key and shape, in ultralytics' state_dict order.
    let ours: Vec<(String, Vec<usize>)> = expected_keys(&spec).into_iter().map(|k| (k.name, k.shape)).collect();
    assert_eq!(ours.len(), r.keys.len(), "{name}: key count");
    for (a, b) in ours.iter().zip(&r.keys) {
        assert_eq!(a, b, "{name}: key/shape differs");
    }
    // Parameters per layer and in total.
    let s = summarize(&spec, 640, 640, &|_| false).unwrap();
    for (row, &p) in s.layers.iter().zip(&r.layer_params) {
        assert_eq!(row.params, p, "{name}: params of layer {}", row.index);
    }
    assert_eq!(s.params, r.params, "{name}: total params");
    // GFLOPs at 640 against the documented hook count (docs/reference-semantics.md §flop-counts).
    assert!(s.gflops > gflops_640.0 && s.gflops < gflops_640.1, "{name}: {} GFLOPs", s.gflops);
    // Output shapes at every reference size (square and not).
    for ((h, w), per) in &r.shapes {
        let g = tapvision::nn::lower(&spec, *h, *w).unwrap();
        for (i, want) in per.iter().enumerate() {
            if let Some(want) = want {
                assert_eq!(g.layer_shapes[i].to_vec(), *want, "{name} at {h}x{w}: layer {i}");
            }
        }
        // The memory plan never lets two live tensors share a buffer, and it saves memory.
        let plan = Plan::new(&g, 4);
        plan.verify(&g, 4).unwrap();
        assert!(plan.bytes_with_reuse < plan.bytes_without_reuse / 2, "{name}: plan saves little");
    }
}

#[test]
fn yolov8n_seg_matches_ultralytics() {
    check_model("yolov8n-seg_nc80", (11.9, 12.1));
}

#[test]
fn yolov8n_seg_p2_matches_ultralytics() {
    check_model("yolov8n-seg-p2_nc80", (28.4, 28.7));
}

#[test]
fn concat_inputs_are_written_in_place() {
    let r = reference("yolov8n-seg_nc80");
    let spec = spec_of(&r);
    let g = tapvision::nn::lower(&spec, 192, 256).unwrap();
    // The stock graph needs no copies: every concat input is produced into its slice.
    assert!(!g.ops.iter().any(|o| o.kind == tapvision::nn::graph::OpKind::Copy));
    // Layer 6's output is the channel slice [256, 384) of layer 11's concat tensor.
    let l6 = g.ops.iter().rfind(|o| o.layer == 6).unwrap().output;
    let l10 = g.ops.iter().rfind(|o| o.layer == 10).unwrap().output;
    assert_eq!(l6.id, l10.id);
    assert_eq!((l10.c0, l10.c, l6.c0, l6.c), (0, 256, 256, 128));
    // Only input, output0, protos are dedicated.
    let dedicated: Vec<Role> = g.tensors.iter().map(|t| t.role).filter(|r| *r != Role::Pooled).collect();
    assert_eq!(dedicated, vec![Role::Input, Role::Output0, Role::Protos]);
}

#[test]
fn first_scale_is_used_when_none_is_named() {
    let r = reference("yolov8n-seg_nc80");
    // JSON text written by hand so the key order is ours (serde_json would sort the keys).
    let text = |scale: &str| {
        format!(
            "{{\"nc\": 80, {scale}\"scales\": {{\"n\": [0.33, 0.25, 1024], \"s\": [0.33, 0.5, 1024], \"l\": [1.0, 1.0, 512]}}, \"backbone\": {}, \"head\": {}}}",
            r.yaml["backbone"], r.yaml["head"]
        )
    };
    // ultralytics takes the first scale listed (n), not the alphabetically first (l).
    let spec = ModelSpec::from_text(&text("")).unwrap();
    assert_eq!(spec.scale.as_deref(), Some("n"));
    assert_eq!(spec.layers[0].c_out, 16);
    let spec = ModelSpec::from_text(&text("\"scale\": \"s\", ")).unwrap();
    assert_eq!(spec.layers[0].c_out, 32);
    let spec = ModelSpec::from_text(&text("\"scale\": \"l\", ")).unwrap();
    // l: width 1.0, max_channels 512 (1024 → 512), depth 1.0 (C2f at layer 6 repeats 6).
    assert_eq!((spec.layers[0].c_out, spec.layers[7].c_out, spec.layers[6].repeats), (64, 512, 6));
}

#[test]
fn rubber_yaml_resolves_like_design() {
    let path = format!("{}/models/yolov8n-rubber.yaml", env!("CARGO_MANIFEST_DIR"));
    let spec = ModelSpec::load_yaml(std::path::Path::new(&path)).unwrap();
    assert_eq!(spec.layers.len(), 35);
    let head = spec.head().unwrap();
    assert_eq!((head.nc, head.nm, head.npr), (4, 32, 64));
    assert_eq!(head.ch, vec![32, 64, 128, 256]);
    // Layer 6 repeats 9 → round(9·0.33) = 3 FocalNext blocks.
    assert_eq!(spec.layers[6].repeats, 3);
    let g = tapvision::nn::lower(&spec, 640, 640).unwrap();
    // 160² + 80² + 40² + 20² anchors, protos at stride 2.
    assert_eq!(g.output0.shape(), [4 + 4 + 32, 1, 34_000]);
    assert_eq!(g.protos.unwrap().shape(), [32, 320, 320]);
    let s = summarize(&spec, 640, 640, &|_| false).unwrap();
    eprintln!("{}", s.render());
}

#[test]
fn errors_name_module_and_layer() {
    let bad = "nc: 4\nscales:\n  n: [0.33, 0.25, 1024]\nbackbone:\n  - [-1, 1, Conv, [64, 3, 2]]\n  - [-1, 1, Bogus, [3]]\nhead:\n  - [[1], 1, Detect, [nc]]\n";
    let e = ModelSpec::from_text(bad).unwrap_err().to_string();
    assert!(e.contains("Bogus") && e.contains("layer 1"), "{e}");
    let bad_from = "nc: 4\nbackbone:\n  - [-1, 1, Conv, [64, 3, 2]]\n  - [5, 1, Conv, [64, 3, 2]]\nhead:\n  - [[1], 1, Detect, [nc]]\n";
    let e = ModelSpec::from_text(bad_from).unwrap_err().to_string();
    assert!(e.contains("layer 1") && e.contains("from"), "{e}");
    let e = ModelSpec::from_text("backbone: []").unwrap_err().to_string();
    assert!(e.contains("nc"), "{e}");
    let e = ModelSpec::from_text("nc: 4\nbackbone: [[-1, 1, Conv, [16, 3, 2]]]\n").unwrap_err().to_string();
    assert!(e.contains("head"), "{e}");
}
