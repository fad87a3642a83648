//! `Detector` end to end (GPU letterbox → engine forward → post-processing) against
//! ultralytics `YOLO(...).predict(img, conf, iou, retina_masks=True)` on the same weights and
//! images (a 16:9, a portrait and an odd-size frame), and the `tapvision detect` command.
use std::path::{Path, PathBuf};
use tapvision::detect::{DetectOptions, DetectionsJson, Detector, Mask, PostOptions, Rle};
use tapvision::gpu::Gpu;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/detect").join(name)
}

#[derive(serde::Deserialize)]
struct RefDet {
    class_id: u32,
    score: f32,
    box_xyxy: [f32; 4],
    mask: Rle,
}

/// Match engine detections to ultralytics' (class, score within 1e-3, boxes within 0.5 px, mask
/// IoU >= 0.98); returns how many matched. Near the threshold a 1e-4 difference may put a
/// detection on either side: those may be unmatched; every other one must match.
fn compare(name: &str, got: &[tapvision::detect::Detection], want: &[RefDet], conf: f32, w: u32, h: u32) -> usize {
    let margin = 2e-3;
    let mut matched = 0;
    let mut used = vec![false; got.len()];
    let (mut ds, mut db, mut miou) = (0f32, 0f32, 1f64);
    for wd in want {
        let best = got
            .iter()
            .enumerate()
            .filter(|(i, g)| !used[*i] && g.class_id == wd.class_id && (g.score - wd.score).abs() < 1e-3)
            .map(|(i, g)| (i, (0..4).map(|k| (g.box_xyxy[k] - wd.box_xyxy[k]).abs()).fold(0f32, f32::max)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, e)) if e <= 0.5 => {
                used[i] = true;
                matched += 1;
                ds = ds.max((got[i].score - wd.score).abs());
                db = db.max(e);
                let iou = Mask::from_rle(&wd.mask).unwrap().iou(got[i].mask.as_ref().unwrap());
                assert!(iou >= 0.98, "{name}: mask IoU {iou:.4} for {} {:.3}", wd.class_id, wd.score);
                miou = miou.min(iou);
            }
            _ => assert!(
                wd.score < conf + margin,
                "{name}: reference detection {} {:.4} {:?} not found",
                wd.class_id,
                wd.score,
                wd.box_xyxy
            ),
        }
    }
    for (i, g) in got.iter().enumerate() {
        assert!(
            used[i] || g.score < conf + margin,
            "{name}: extra detection {} {:.4} {:?}",
            g.class_id,
            g.score,
            g.box_xyxy
        );
    }
    eprintln!(
        "{name} {w}x{h}: {} detections (ultralytics {}), max |Δscore| {ds:.2e}, max |Δbox| {db:.3} px, min mask IoU {miou:.4}",
        got.len(),
        want.len()
    );
    matched
}

#[test]
fn detector_matches_ultralytics_predict() {
    let gpu = Gpu::new().unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("predict.json")).unwrap()).unwrap();
    let conf = reference["conf"].as_f64().unwrap() as f32;
    let iou = reference["iou"].as_f64().unwrap() as f32;
    let opts = DetectOptions { post: PostOptions { conf, iou, ..Default::default() }, ..Default::default() };
    let mut det = Detector::new(&gpu, &fixture("tiny_seg.safetensors"), opts).unwrap();
    assert_eq!(det.imgsz(), reference["imgsz"].as_u64().unwrap() as u32, "imgsz comes from the weights' metadata");
    let mut matched = 0;
    for name in ["img_wide", "img_tall", "img_odd"] {
        let img = image::open(fixture(&format!("{name}.png"))).unwrap().to_rgb8();
        let want: Vec<RefDet> = serde_json::from_value(reference["images"][name]["detections"].clone()).unwrap();
        // Twice: the second run reuses every prepared buffer and must give the same answer.
        let first = det.detect(&img).unwrap();
        let got = det.detect(&img).unwrap();
        assert_eq!(first.len(), got.len());
        matched += compare(name, &got, &want, conf, img.width(), img.height());
    }
    assert!(matched >= 30, "only {matched} detections compared");
}

#[test]
fn square_letterbox_matches_ultralytics_rect_false() {
    // --square = ultralytics predict with rect=False: imgsz x imgsz input (320x320 here).
    let gpu = Gpu::new().unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("predict.json")).unwrap()).unwrap();
    let conf = reference["conf"].as_f64().unwrap() as f32;
    let iou = reference["iou"].as_f64().unwrap() as f32;
    let mut det = Detector::new(
        &gpu,
        &fixture("tiny_seg.safetensors"),
        DetectOptions { square: true, post: PostOptions { conf, iou, ..Default::default() }, ..Default::default() },
    )
    .unwrap();
    let r = &reference["square"]["img_tall"];
    assert_eq!(r["input_hw"], serde_json::json!([320, 320]));
    let img = image::open(fixture("img_tall.png")).unwrap().to_rgb8();
    let want: Vec<RefDet> = serde_json::from_value(r["detections"].clone()).unwrap();
    let got = det.detect(&img).unwrap();
    let matched = compare("img_tall --square", &got, &want, conf, img.width(), img.height());
    assert!(matched >= 20, "only {matched} detections compared");
}

#[test]
fn detector_errors_are_clear() {
    let gpu = Gpu::new().unwrap();
    let mut det = Detector::new(&gpu, &fixture("tiny_seg.safetensors"), DetectOptions::default()).unwrap();
    let e = det.detect_bytes(&[0u8; 16], 2, 2, 4).unwrap_err().to_string();
    assert!(e.contains("4 channels"), "{e}");
    let e = det.detect_bytes(&[], 0, 5, 3).unwrap_err().to_string();
    assert!(e.contains("zero-size"), "{e}");
    let e = det.detect_bytes(&[0u8; 5], 2, 2, 3).unwrap_err().to_string();
    assert!(e.contains("bytes"), "{e}");
    let e = Detector::new(
        &gpu,
        &fixture("tiny_seg.safetensors"),
        DetectOptions { post: PostOptions { classes: Some(vec![7]), ..Default::default() }, ..Default::default() },
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("class 7"), "{e}");
}

#[test]
fn cli_writes_json_and_overlays() {
    let out = std::env::temp_dir().join(format!("tapvision-detect-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    // The pipeline cache goes to a folder of the test's own, never the user's.
    let cache = out.join("pipeline-cache");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_tapvision"))
        .env("TAPVISION_PIPELINE_CACHE", &cache)
        .arg("detect")
        .arg("--weights")
        .arg(fixture("tiny_seg.safetensors"))
        .arg(fixture("img_tall.png"))
        .arg(fixture("img_o?d.png"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success(), "{stdout} {}", String::from_utf8_lossy(&status.stderr));
    assert!(stdout.contains("2 images"), "{stdout}");
    for stem in ["img_tall", "img_odd"] {
        let doc: DetectionsJson =
            serde_json::from_slice(&std::fs::read(out.join(format!("{stem}.json"))).unwrap()).unwrap();
        let img = image::open(fixture(&format!("{stem}.png"))).unwrap();
        assert_eq!((doc.image.width, doc.image.height), (img.width(), img.height()));
        for d in &doc.detections {
            let m = Mask::from_rle(d.mask.as_ref().unwrap()).unwrap();
            assert_eq!((m.width, m.height), (img.width(), img.height()));
        }
        let ov = image::open(out.join(format!("{stem}.overlay.png"))).unwrap();
        assert_eq!(ov.width(), img.width());
    }
    // Where the backend has a pipeline cache, start-up saved it there.
    if let Some(c) = tapvision::gpu::Gpu::with_options(&tapvision::gpu::GpuOptions {
        pipeline_cache: Some(cache.clone()),
        ..Default::default()
    })
    .unwrap()
    .pipeline_cache()
    {
        assert!(c.path().exists(), "{}", c.path().display());
    }
    // An unreadable image is a one-line error and exit status 1.
    let bad = out.join("bad.png");
    std::fs::write(&bad, b"not a png").unwrap();
    let r = std::process::Command::new(env!("CARGO_BIN_EXE_tapvision"))
        .env("TAPVISION_PIPELINE_CACHE", "off")
        .args(["detect", "--weights"])
        .arg(fixture("tiny_seg.safetensors"))
        .arg(&bad)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("bad.png"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}
