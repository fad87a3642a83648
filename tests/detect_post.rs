//! Post-processing: NMS edge cases, the GPU candidate filter, native-resolution masks against
//! ultralytics' process_mask_native, RLE round trips, and the whole post-processing chain on
//! the ultralytics predictor's own network outputs (no network engine involved).
use std::path::{Path, PathBuf};
use tapvision::detect::nms::{nms, Candidate, NmsParams};
use tapvision::detect::post_kernels::{crop_region, process_mask_native_cpu, CandidateFilter, MaskAssembler};
use tapvision::detect::{Detection, DetectionsJson, Mask, PostOptions, PostProcessor, Rle};
use tapvision::gpu::{Gpu, Tensor};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/detect").join(name)
}

fn cand(b: [f32; 4], score: f32, class_id: u32, anchor: u32) -> Candidate {
    Candidate { box_xyxy: b, score, class_id, anchor }
}

// ---------------------------------------------------------------- NMS

#[test]
fn nms_equal_scores_keep_anchor_order() {
    let p = NmsParams::default();
    // Identical boxes and scores: the lower anchor wins, whatever the input order.
    let a = cand([0.0, 0.0, 10.0, 10.0], 0.5, 0, 7);
    let b = cand([0.0, 0.0, 10.0, 10.0], 0.5, 0, 3);
    let k = nms(vec![a, b], &p);
    assert_eq!(k.len(), 1);
    assert_eq!(k[0].anchor, 3);
    let k = nms(vec![b, a], &p);
    assert_eq!(k[0].anchor, 3);
}

#[test]
fn nms_touching_boxes_both_survive() {
    let p = NmsParams { iou: 0.0, ..Default::default() };
    // Sharing an edge: intersection 0, IoU 0, and 0 > 0 is false.
    let k = nms(vec![cand([0.0, 0.0, 10.0, 10.0], 0.9, 0, 0), cand([10.0, 0.0, 20.0, 10.0], 0.8, 0, 1)], &p);
    assert_eq!(k.len(), 2);
    // Overlapping by a sliver: suppressed at iou 0.
    let k = nms(vec![cand([0.0, 0.0, 10.0, 10.0], 0.9, 0, 0), cand([9.5, 0.0, 20.0, 10.0], 0.8, 0, 1)], &p);
    assert_eq!(k.len(), 1);
}

#[test]
fn nms_iou_at_threshold_is_not_suppressed() {
    // IoU exactly 0.5: [0,10]x[0,10] vs [0,10]x[0,5] → 50 / 100.
    let boxes = vec![cand([0.0, 0.0, 10.0, 10.0], 0.9, 0, 0), cand([0.0, 0.0, 10.0, 5.0], 0.8, 0, 1)];
    assert_eq!(nms(boxes.clone(), &NmsParams { iou: 0.5, ..Default::default() }).len(), 2);
    assert_eq!(nms(boxes, &NmsParams { iou: 0.49, ..Default::default() }).len(), 1);
}

#[test]
fn nms_is_class_aware_unless_agnostic() {
    let boxes = vec![cand([0.0, 0.0, 10.0, 10.0], 0.9, 0, 0), cand([0.0, 0.0, 10.0, 10.0], 0.8, 1, 1)];
    assert_eq!(nms(boxes.clone(), &NmsParams::default()).len(), 2);
    assert_eq!(nms(boxes, &NmsParams { agnostic: true, ..Default::default() }).len(), 1);
}

#[test]
fn nms_max_det_and_max_nms() {
    let boxes: Vec<Candidate> = (0..50)
        .map(|i| cand([i as f32 * 20.0, 0.0, i as f32 * 20.0 + 10.0, 10.0], 0.3 + i as f32 * 0.01, 0, i))
        .collect();
    let k = nms(boxes.clone(), &NmsParams { max_det: 7, ..Default::default() });
    assert_eq!(k.len(), 7);
    // Highest scores first.
    assert_eq!(k.iter().map(|c| c.anchor).collect::<Vec<_>>(), (43..50).rev().collect::<Vec<_>>());
    // max_nms keeps only the best candidates before NMS.
    let k = nms(boxes, &NmsParams { max_nms: 5, ..Default::default() });
    assert_eq!(k.len(), 5);
    assert_eq!(k[4].anchor, 45);
}

#[test]
fn nms_greedy_chain() {
    // A suppresses B, B would have suppressed C, but B is gone so C survives.
    let a = cand([0.0, 0.0, 10.0, 10.0], 0.9, 0, 0);
    let b = cand([4.0, 0.0, 14.0, 10.0], 0.8, 0, 1);
    let c = cand([8.0, 0.0, 18.0, 10.0], 0.7, 0, 2);
    let k = nms(vec![c, b, a], &NmsParams { iou: 0.4, ..Default::default() });
    assert_eq!(k.iter().map(|c| c.anchor).collect::<Vec<_>>(), vec![0, 2]);
}

// ---------------------------------------------------------------- candidate filter

/// A synthetic output0 [4+nc+nm, 1, A] with a pseudo-random but reproducible content.
fn synthetic_output0(nc: usize, nm: usize, a: usize) -> Vec<f32> {
    let mut s = 12345u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 33) as f32) / (1u64 << 31) as f32
    };
    let mut v = vec![0f32; (4 + nc + nm) * a];
    for i in 0..a {
        v[i] = rnd() * 300.0;
        v[a + i] = rnd() * 200.0;
        v[2 * a + i] = 5.0 + rnd() * 60.0;
        v[3 * a + i] = 5.0 + rnd() * 60.0;
        for c in 0..nc {
            v[(4 + c) * a + i] = rnd().powi(4);
        }
        for m in 0..nm {
            v[(4 + nc + m) * a + i] = rnd() * 2.0 - 1.0;
        }
    }
    // Ties between classes: the first maximum wins.
    v[4 * a + 5] = 0.6;
    v[5 * a + 5] = 0.6;
    // Exactly at the threshold: not a candidate.
    for c in 0..nc {
        v[(4 + c) * a + 6] = if c == 1 { 0.25 } else { 0.0 };
    }
    v
}

fn cpu_candidates(v: &[f32], nc: usize, a: usize, conf: f32, allowed: &[bool]) -> Vec<Candidate> {
    let mut out = Vec::new();
    for i in 0..a {
        let (mut best, mut cls) = (v[4 * a + i], 0);
        for c in 1..nc {
            if v[(4 + c) * a + i] > best {
                best = v[(4 + c) * a + i];
                cls = c;
            }
        }
        if best > conf && (allowed.is_empty() || allowed[cls]) {
            let (cx, cy, w, h) = (v[i], v[a + i], v[2 * a + i], v[3 * a + i]);
            out.push(cand([cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0], best, cls as u32, i as u32));
        }
    }
    out
}

#[test]
fn gpu_candidate_filter_matches_cpu() {
    let gpu = Gpu::new().unwrap();
    let (nc, nm, a) = (4usize, 8usize, 3000usize);
    let v = synthetic_output0(nc, nm, a);
    // Put output0 at an offset inside a bigger buffer, as a real session may.
    let mut data = vec![-1f32; 100];
    data.extend_from_slice(&v);
    let buf = gpu.storage_init("out0", &data);
    let t = Tensor::new(buf, 100, [(4 + nc + nm) as u32, 1, a as u32]);
    for allowed in [vec![], vec![false, true, false, true]] {
        let f = CandidateFilter::new(&gpu, &t, nc as u32, 0.25, &allowed).unwrap();
        let mut enc = gpu.encoder();
        f.record(&mut enc);
        gpu.queue.submit([enc.finish()]);
        let mut got = f.read(&gpu).unwrap();
        got.sort_by_key(|c| c.anchor);
        let want = cpu_candidates(&v, nc, a, 0.25, &allowed);
        if allowed.is_empty() {
            assert!(want.len() > 1100, "the test needs > 1024 candidates to cover the second read, has {}", want.len());
        }
        assert_eq!(got, want, "allowed {allowed:?}");
        assert!(!got.iter().any(|c| c.anchor == 6), "score == conf is not a candidate");
        if allowed.is_empty() {
            assert_eq!(got.iter().find(|c| c.anchor == 5).unwrap().class_id, 0, "first max wins a tie");
        }
    }
}

// ---------------------------------------------------------------- masks

fn load_tensors(name: &str) -> std::collections::HashMap<String, (Vec<usize>, Vec<f32>)> {
    let bytes = std::fs::read(fixture(name)).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    st.tensors()
        .into_iter()
        .map(|(k, v)| {
            let data: Vec<f32> = match v.dtype() {
                safetensors::Dtype::F32 => {
                    v.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
                }
                safetensors::Dtype::F16 => {
                    v.data().chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32()).collect()
                }
                d => panic!("{k}: dtype {d:?}"),
            };
            (k, (v.shape().to_vec(), data))
        })
        .collect()
}

#[test]
fn masks_match_ultralytics_process_mask_native() {
    let gpu = Gpu::new().unwrap();
    let t = load_tensors("masks_native.safetensors");
    let cases: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(fixture("masks_native.json")).unwrap()).unwrap();
    let mut worst_cpu: f64 = 1.0;
    let mut worst_gpu: f64 = 1.0;
    for (i, case) in cases.iter().enumerate() {
        let (h0, w0) = (case["h0"].as_u64().unwrap() as u32, case["w0"].as_u64().unwrap() as u32);
        let (ps, protos) = &t[&format!("protos{i}")];
        let (_, coefs) = &t[&format!("coefs{i}")];
        let (_, boxes) = &t[&format!("boxes{i}")];
        let (nm, mh, mw) = (ps[0], ps[1], ps[2]);
        let n = boxes.len() / 4;
        // output0 with nc = 1: rows 0..5 unused here, coefficient rows 5.. at anchors 0..n.
        let a = n + 3;
        let mut out0 = vec![0f32; (5 + nm) * a];
        for k in 0..n {
            for c in 0..nm {
                out0[(5 + c) * a + k + 3] = coefs[k * nm + c];
            }
        }
        let out0 = Tensor::new(gpu.storage_init("out0", &out0), 0, [(5 + nm) as u32, 1, a as u32]);
        let pt = Tensor::new(gpu.storage_init("protos", protos), 0, [nm as u32, mh as u32, mw as u32]);
        let mut ma = MaskAssembler::new(&gpu, &out0, &pt, 1).unwrap();
        let dets: Vec<(u32, [f32; 4])> = (0..n)
            .map(|k| ((k + 3) as u32, [boxes[4 * k], boxes[4 * k + 1], boxes[4 * k + 2], boxes[4 * k + 3]]))
            .collect();
        let gpu_masks = ma.masks(&gpu, &dets, w0, h0).unwrap();
        for k in 0..n {
            let rle: Rle = serde_json::from_value(case["masks"][k].clone()).unwrap();
            let want = Mask::from_rle(&rle).unwrap();
            assert!(want.area() > 0 || k > 1, "case {i} det {k}: reference mask is empty, the fixture is too weak");
            let cpu = process_mask_native_cpu(
                protos,
                [nm as u32, mh as u32, mw as u32],
                &coefs[k * nm..(k + 1) * nm],
                dets[k].1,
                w0,
                h0,
            );
            worst_cpu = worst_cpu.min(cpu.iou(&want));
            worst_gpu = worst_gpu.min(gpu_masks[k].iou(&want));
            // Nothing outside the crop region.
            let [x0, y0, x1, y1] = crop_region(dets[k].1, w0, h0);
            for y in 0..h0 {
                for x in 0..w0 {
                    if gpu_masks[k].get(x, y) {
                        assert!(
                            x >= x0 && x < x1 && y >= y0 && y < y1,
                            "case {i} det {k}: pixel ({x},{y}) outside the box"
                        );
                    }
                }
            }
        }
    }
    eprintln!("process_mask_native parity: worst IoU cpu {worst_cpu:.5}, gpu {worst_gpu:.5}");
    assert!(worst_cpu >= 0.99, "CPU reference worst IoU {worst_cpu}");
    assert!(worst_gpu >= 0.99, "GPU worst IoU {worst_gpu}");
}

#[test]
fn rle_round_trip_and_coco_layout() {
    let mut m = Mask::new(7, 5);
    for (x, y) in [(0, 0), (0, 1), (3, 2), (6, 4), (5, 4), (4, 0)] {
        m.data[y * 7 + x] = 1;
    }
    let rle = m.to_rle();
    assert_eq!(rle.size, [5, 7]);
    // Column-major, starting with ones: a leading zero-length run of zeros.
    assert_eq!(rle.counts[0], 0);
    assert_eq!(rle.counts[1], 2);
    assert_eq!(rle.counts.iter().sum::<u32>(), 35);
    assert_eq!(Mask::from_rle(&rle).unwrap(), m);
    let empty = Mask::new(3, 2);
    assert_eq!(empty.to_rle().counts, vec![6]);
    assert!(Mask::from_rle(&Rle { size: [2, 3], counts: vec![5] }).is_err());
    // The fixture's RLEs (written by the Python side) decode and re-encode to themselves.
    let cases: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(fixture("masks_native.json")).unwrap()).unwrap();
    for c in &cases {
        for r in c["masks"].as_array().unwrap() {
            let rle: Rle = serde_json::from_value(r.clone()).unwrap();
            assert_eq!(Mask::from_rle(&rle).unwrap().to_rle(), rle);
        }
    }
}

// ---------------------------------------------------------------- the whole chain

#[derive(serde::Deserialize)]
pub struct RefDet {
    class_id: u32,
    score: f32,
    box_xyxy: [f32; 4],
    mask: Option<Rle>,
}

/// Compare engine detections with ultralytics' for one image; returns (max score error, max
/// box error, min mask IoU). Detections within `margin` of the confidence threshold may be
/// missing on either side (a 1e-4 difference may put them across it).
pub fn compare(got: &[Detection], want: &[RefDet], conf: f32, margin: f32, what: &str) -> (f32, f32, f64) {
    let (mut ds, mut db, mut iou) = (0f32, 0f32, 1f64);
    let mut used = vec![false; got.len()];
    for w in want {
        let best = got
            .iter()
            .enumerate()
            .filter(|(i, g)| !used[*i] && g.class_id == w.class_id && (g.score - w.score).abs() < 1e-3)
            .map(|(i, g)| (i, (0..4).map(|k| (g.box_xyxy[k] - w.box_xyxy[k]).abs()).fold(0f32, f32::max)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, e)) if e < 0.5 => {
                used[i] = true;
                ds = ds.max((got[i].score - w.score).abs());
                db = db.max(e);
                if let (Some(wm), Some(gm)) = (&w.mask, &got[i].mask) {
                    iou = iou.min(Mask::from_rle(wm).unwrap().iou(gm));
                }
            }
            _ => assert!(
                w.score < conf + margin,
                "{what}: reference detection {} {:.4} {:?} not found",
                w.class_id,
                w.score,
                w.box_xyxy
            ),
        }
    }
    for (i, g) in got.iter().enumerate() {
        assert!(
            used[i] || g.score < conf + margin,
            "{what}: extra detection {} {:.4} {:?}",
            g.class_id,
            g.score,
            g.box_xyxy
        );
    }
    (ds, db, iou)
}

#[test]
fn postprocess_on_ultralytics_outputs_matches_predict() {
    let gpu = Gpu::new().unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("predict.json")).unwrap()).unwrap();
    let conf = reference["conf"].as_f64().unwrap() as f32;
    let iou = reference["iou"].as_f64().unwrap() as f32;
    let names: Vec<String> = ["tapped_area", "trunk", "start_area", "end_area"].iter().map(|s| s.to_string()).collect();
    let mut total = 0;
    for name in ["img_wide", "img_tall", "img_odd"] {
        let r = &reference["images"][name];
        let (w0, h0) = (r["width"].as_u64().unwrap() as u32, r["height"].as_u64().unwrap() as u32);
        let ih = r["input_hw"][0].as_u64().unwrap() as u32;
        let iw = r["input_hw"][1].as_u64().unwrap() as u32;
        let want: Vec<RefDet> = serde_json::from_value(r["detections"].clone()).unwrap();
        let t = load_tensors(&format!("raw_{name}.safetensors"));
        let (os, o0) = &t["output0"];
        let (ps, pr) = &t["protos"];
        let out0 = Tensor::new(gpu.storage_init("out0", o0), 0, [os[1] as u32, 1, os[2] as u32]);
        let protos = Tensor::new(gpu.storage_init("protos", pr), 0, [ps[1] as u32, ps[2] as u32, ps[3] as u32]);
        let opts = PostOptions { conf, iou, ..Default::default() };
        let mut post = PostProcessor::new(&gpu, &out0, Some(&protos), &names, (ih, iw), &opts).unwrap();
        let mut enc = gpu.encoder();
        post.record(&mut enc);
        gpu.queue.submit([enc.finish()]);
        let (got, _) = post.finish(&gpu, w0, h0).unwrap();
        let (ds, db, miou) = compare(&got, &want, conf, 1e-3, name);
        eprintln!("{name}: {} detections (reference {}), max |Δscore| {ds:.2e}, max |Δbox| {db:.3} px, min mask IoU {miou:.4}", got.len(), want.len());
        // protos are stored in f16 in this fixture, so masks are compared a little looser
        // than the end-to-end test does.
        assert!(miou >= 0.97, "{name}: mask IoU {miou}");
        total += want.len();
        // The JSON document round-trips through serde.
        let doc = DetectionsJson::new(w0, h0, &got);
        let back: DetectionsJson = serde_json::from_str(&serde_json::to_string(&doc).unwrap()).unwrap();
        assert_eq!(back, doc);
    }
    assert!(total >= 30, "fixture too weak: {total} reference detections");
}

#[test]
fn masks_without_protos_is_a_clear_error() {
    let gpu = Gpu::new().unwrap();
    let out0 = Tensor::new(gpu.storage("o", 4 * 8 * 10), 0, [8, 1, 10]);
    let names = vec!["a".to_string(), "b".into(), "c".into(), "d".into()];
    let err =
        PostProcessor::new(&gpu, &out0, None, &names, (32, 32), &PostOptions::default()).err().unwrap().to_string();
    assert!(err.contains("Segment"), "{err}");
    let err = PostProcessor::new(
        &gpu,
        &out0,
        None,
        &names,
        (32, 32),
        &PostOptions { masks: false, classes: Some(vec![9]), ..Default::default() },
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("class 9"), "{err}");
}

#[test]
fn overlay_tints_masks_and_draws_boxes() {
    let img = image::RgbImage::from_pixel(120, 80, image::Rgb([100, 100, 100]));
    let mut m = Mask::new(120, 80);
    for y in 20..40 {
        for x in 30..60 {
            m.data[y * 120 + x] = 1;
        }
    }
    let d = Detection {
        class_id: 1,
        class_name: "trunk".into(),
        score: 0.87,
        box_xyxy: [25.0, 15.0, 70.0, 50.0],
        mask: Some(m),
        outline: None,
    };
    let ov = tapvision::detect::overlay(&img, &[d]);
    assert_eq!(ov.dimensions(), (120, 80));
    let c = tapvision::draw::class_color(1);
    let inside = ov.get_pixel(45, 30).0;
    // Tinted toward the class colour, not replaced by it.
    for k in 0..3 {
        let (lo, hi) = (c[k].min(100), c[k].max(100));
        assert!(inside[k] >= lo && inside[k] <= hi, "{inside:?}");
    }
    assert_ne!(inside, [100, 100, 100]);
    // Untouched far away, box outline in the class colour.
    assert_eq!(ov.get_pixel(110, 75).0, [100, 100, 100]);
    assert_eq!(ov.get_pixel(25, 45).0, c);
}

#[test]
fn many_large_masks_are_chunked_and_stay_exact() {
    // 40 near-full-image detections with a buffer budget of 200 000 values: the 40 masks need
    // ~1.7 M output words, so the assembler must split the work into ~9 chunks (and reuse its
    // buffers across them); every mask must still equal the CPU reference.
    let gpu = Gpu::new().unwrap();
    let (nm, mh, mw, n) = (4usize, 24usize, 40usize, 40usize);
    let protos: Vec<f32> = (0..nm * mh * mw).map(|i| ((i * 7919) % 113) as f32 / 56.0 - 1.0).collect();
    let a = n;
    let mut out0 = vec![0f32; (5 + nm) * a];
    for k in 0..n {
        for c in 0..nm {
            out0[(5 + c) * a + k] = ((k * 31 + c * 17) % 11) as f32 / 5.0 - 1.0;
        }
    }
    let out0_t = Tensor::new(gpu.storage_init("out0", &out0), 0, [(5 + nm) as u32, 1, a as u32]);
    let pt = Tensor::new(gpu.storage_init("protos", &protos), 0, [nm as u32, mh as u32, mw as u32]);
    let mut ma = MaskAssembler::new(&gpu, &out0_t, &pt, 1).unwrap();
    ma.set_buffer_budget(200_000);
    let (w0, h0) = (1500u32, 900u32);
    let dets: Vec<(u32, [f32; 4])> =
        (0..n).map(|k| (k as u32, [k as f32 * 3.3, 0.5, w0 as f32, h0 as f32 - k as f32])).collect();
    let got = ma.masks(&gpu, &dets, w0, h0).unwrap();
    assert_eq!(got.len(), n);
    for k in [0, 17, n - 1] {
        let coefs: Vec<f32> = (0..nm).map(|c| out0[(5 + c) * a + k]).collect();
        let want = process_mask_native_cpu(&protos, [nm as u32, mh as u32, mw as u32], &coefs, dets[k].1, w0, h0);
        assert!(want.area() > 1000);
        assert!(got[k].iou(&want) > 0.999, "det {k}: IoU {}", got[k].iou(&want));
    }
}
