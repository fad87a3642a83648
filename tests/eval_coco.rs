//! Detection metrics against known answers: hand-built AP cases, and box/mask mAP equal to
//! pycocotools' COCOeval on the fixture of scripts/make-eval-fixtures.py (within 1e-3).
use tapvision::detect::labels::{load_labels_as, LabelConvention};
use tapvision::detect::{Detection, Mask};
use tapvision::eval::{evaluate, io::load_detections, ImagePair, IouKind};

fn det(class_id: u32, score: f32, b: [f32; 4]) -> Detection {
    Detection { class_id, class_name: String::new(), score, box_xyxy: b, mask: None, outline: None }
}

fn mask_det(class_id: u32, score: f32, w: u32, h: u32, r: [u32; 4]) -> Detection {
    let mut m = Mask::new(w, h);
    for y in r[1]..r[3] {
        for x in r[0]..r[2] {
            m.data[(y * w + x) as usize] = 1;
        }
    }
    Detection { class_id, class_name: String::new(), score, box_xyxy: m.bbox().unwrap(), mask: Some(m), outline: None }
}

fn ap(gts: &[Detection], dts: &[Detection], kind: IouKind) -> (f64, f64) {
    let m = evaluate(&[ImagePair { gts, dts }], 1, kind, 100, None);
    (m.classes[0].ap50, m.classes[0].ap50_95)
}

#[test]
fn perfect_detection_has_ap_one() {
    let g = [det(0, 1.0, [10.0, 10.0, 50.0, 40.0])];
    let (a50, a) = ap(&g, &[det(0, 0.9, [10.0, 10.0, 50.0, 40.0])], IouKind::Box);
    assert!((a50 - 1.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12, "{a50} {a}");
}

#[test]
fn iou_0_62_counts_at_three_of_ten_thresholds() {
    // Box 0..100 × 0..10 vs 0..62 × 0..10: IoU 0.62 ⇒ matched at 0.50, 0.55, 0.60 only.
    let g = [det(0, 1.0, [0.0, 0.0, 100.0, 10.0])];
    let (a50, a) = ap(&g, &[det(0, 0.9, [0.0, 0.0, 62.0, 10.0])], IouKind::Box);
    assert!((a50 - 1.0).abs() < 1e-12);
    assert!((a - 0.3).abs() < 1e-12, "AP50:95 {a}");
}

#[test]
fn half_recall_gives_51_of_101_points() {
    let g = [det(0, 1.0, [0.0, 0.0, 10.0, 10.0]), det(0, 1.0, [50.0, 50.0, 60.0, 60.0])];
    let (a50, _) = ap(&g, &[det(0, 0.8, [0.0, 0.0, 10.0, 10.0])], IouKind::Box);
    assert!((a50 - 51.0 / 101.0).abs() < 1e-12, "{a50}");
}

#[test]
fn false_positive_ranked_first_halves_precision() {
    // FP at 0.9 then TP at 0.8: precision 0.5 at recall 1 ⇒ AP 0.5 at every threshold.
    let g = [det(0, 1.0, [0.0, 0.0, 10.0, 10.0])];
    let d = [det(0, 0.9, [30.0, 30.0, 40.0, 40.0]), det(0, 0.8, [0.0, 0.0, 10.0, 10.0])];
    let (a50, a) = ap(&g, &d, IouKind::Box);
    assert!((a50 - 0.5).abs() < 1e-9 && (a - 0.5).abs() < 1e-9, "{a50} {a}");
    // The same FP ranked last costs nothing.
    let d = [det(0, 0.7, [30.0, 30.0, 40.0, 40.0]), det(0, 0.8, [0.0, 0.0, 10.0, 10.0])];
    assert!((ap(&g, &d, IouKind::Box).0 - 1.0).abs() < 1e-12);
}

#[test]
fn duplicate_detection_is_a_false_positive_and_classes_do_not_mix() {
    let g = [det(0, 1.0, [0.0, 0.0, 10.0, 10.0]), det(1, 1.0, [20.0, 20.0, 30.0, 30.0])];
    let d = [
        det(0, 0.9, [0.0, 0.0, 10.0, 10.0]),
        det(0, 0.8, [0.0, 0.0, 10.0, 10.0]),
        det(0, 0.7, [20.0, 20.0, 30.0, 30.0]), // right place, wrong class
    ];
    let m = evaluate(&[ImagePair { gts: &g, dts: &d }], 2, IouKind::Box, 100, None);
    assert!((m.classes[0].ap50 - 1.0).abs() < 1e-12); // FPs after the only TP do not lower AP
    assert_eq!(m.classes[1].ap50, 0.0);
    assert!((m.map50 - 0.5).abs() < 1e-12);
    // P/R/F1 at the best-F1 confidence (0.9): class 0 P=1 R=1, class 1 P=0 R=0.
    assert!((m.conf - 0.9).abs() < 1e-6, "conf {}", m.conf);
    assert!((m.classes[0].precision - 1.0).abs() < 1e-12 && (m.classes[0].recall - 1.0).abs() < 1e-12);
    // At conf 0.5 class 0 has 1 TP, 1 duplicate FP and 1 FP at the class-1 object.
    let m = evaluate(&[ImagePair { gts: &g, dts: &d }], 2, IouKind::Box, 100, Some(0.5));
    assert!((m.classes[0].precision - 1.0 / 3.0).abs() < 1e-12 && (m.classes[0].f1 - 0.5).abs() < 1e-12);
}

#[test]
fn mask_iou_drives_mask_ap() {
    // GT 25×10 block; detection covers its left 18 columns: IoU 0.72 ⇒ 5 of 10 thresholds.
    let g = [mask_det(0, 1.0, 40, 30, [5, 5, 30, 15])];
    let d = [mask_det(0, 0.9, 40, 30, [5, 5, 23, 15])];
    let (a50, a) = ap(&g, &d, IouKind::Mask);
    assert!((a50 - 1.0).abs() < 1e-12 && (a - 0.5).abs() < 1e-12, "{a50} {a}");
}

#[test]
fn class_without_ground_truth_is_left_out_of_the_mean() {
    let g = [det(0, 1.0, [0.0, 0.0, 10.0, 10.0])];
    let d = [det(0, 0.9, [0.0, 0.0, 10.0, 10.0]), det(3, 0.9, [0.0, 0.0, 10.0, 10.0])];
    let m = evaluate(&[ImagePair { gts: &g, dts: &d }], 4, IouKind::Box, 100, None);
    assert_eq!(m.classes[3].ap50, -1.0);
    assert!((m.map50 - 1.0).abs() < 1e-12);
}

#[test]
fn matches_pycocotools_on_the_fixture() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/eval");
    let exp: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("expected.json")).unwrap()).unwrap();
    let (w, h) = (exp["width"].as_u64().unwrap() as u32, exp["height"].as_u64().unwrap() as u32);
    let n = exp["images"].as_u64().unwrap();
    let mut gts = Vec::new();
    let mut dts = Vec::new();
    for i in 0..n {
        let stem = format!("img{i:02}");
        // The fixture's masks were rasterised by pixel centres (scripts/make-eval-fixtures.py).
        gts.push(load_labels_as(dir.join("labels").join(format!("{stem}.txt")), w, h, LabelConvention::Edges).unwrap());
        let (size, d) = load_detections(&dir.join("detections").join(format!("{stem}.json"))).unwrap();
        assert_eq!(size, (w, h));
        dts.push(d);
    }
    let pairs: Vec<ImagePair> = gts.iter().zip(&dts).map(|(g, d)| ImagePair { gts: g, dts: d }).collect();
    for (kind, key) in [(IouKind::Box, "box"), (IouKind::Mask, "mask")] {
        let m = evaluate(&pairs, 4, kind, 100, None);
        let e = &exp[key];
        let close =
            |a: f64, b: f64, what: &str| assert!((a - b).abs() < 1e-3, "{key} {what}: ours {a}, pycocotools {b}");
        close(m.map50_95, e["map50_95"].as_f64().unwrap(), "mAP50-95");
        close(m.map50, e["map50"].as_f64().unwrap(), "mAP50");
        for (c, ec) in m.classes.iter().zip(e["classes"].as_array().unwrap()) {
            close(c.ap50, ec["ap50"].as_f64().unwrap(), &format!("class {} AP50", c.class_id));
            close(c.ap50_95, ec["ap50_95"].as_f64().unwrap(), &format!("class {} AP50-95", c.class_id));
        }
        eprintln!(
            "{key}: mAP50-95 {:.6} (pycocotools {:.6}), mAP50 {:.6} (pycocotools {:.6})",
            m.map50_95, e["map50_95"], m.map50, e["map50"]
        );
    }
}
