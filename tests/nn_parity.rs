//! Parity with PyTorch f32 (ultralytics export-mode outputs) on random weights with randomised
//! BatchNorm statistics, for every committed fixture case (tests/fixtures/nn, made by
//! `scripts/make-fixtures.sh`). Tolerances (docs/design.md §3.4): boxes ≤ 0.05 px,
//! class scores ≤ 1e-3, mask coefficients and protos ≤ 1e-3 relative to the largest reference
//! magnitude of the tensor. Run with `--nocapture` to see the figures.
//!
//! The same checks run on the gpu kernel table (forced on lavapipe) in f32 with the same
//! tolerances, and in f16 storage against PyTorch fp16 (`*.fp16.safetensors`, made by
//! `scripts/make-fp16-fixtures.py`): per output group, the f16 engine may be at most
//! [`F16_FACTOR`] times as far from the fp32 reference as PyTorch's own fp16 forward is
//! (docs/kernels.md, "f16 storage").
use safetensors::SafeTensors;
use std::path::PathBuf;
use tapvision::gpu::{Gpu, GpuOptions, KernelTable, Precision};
use tapvision::nn::Network;

/// How much further from fp32 than PyTorch fp16 the engine's f16 path may be, per output group.
const F16_FACTOR: f32 = 2.0;

fn table_gpu(precision: Precision) -> Gpu {
    Gpu::with_options(&GpuOptions { kernels: Some(KernelTable::Gpu), precision, ..Default::default() })
        .expect("a Vulkan adapter (with SHADER_F16 for f16)")
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/nn").join(name)
}

fn tensor(st: &SafeTensors, name: &str) -> (Vec<usize>, Vec<f32>) {
    let t = st.tensor(name).unwrap_or_else(|_| panic!("fixture lacks {name}"));
    assert_eq!(t.dtype(), safetensors::Dtype::F32);
    (t.shape().to_vec(), t.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect())
}

/// Max |Δ| and max |reference| over rows [r0, r1) of a [rows, A] matrix.
fn row_stats(ours: &[f32], want: &[f32], a: usize, r0: usize, r1: usize) -> (f32, f32) {
    let (mut d, mut m) = (0f32, 0f32);
    for i in r0 * a..r1 * a {
        d = d.max((ours[i] - want[i]).abs());
        m = m.max(want[i].abs());
    }
    (d, m)
}

/// Run one model on each of its fixture sizes and check every output group.
fn parity(model: &str, sizes: &[&str]) {
    parity_on(&Gpu::new().expect("a Vulkan adapter"), model, sizes);
}

fn parity_on(gpu: &Gpu, model: &str, sizes: &[&str]) {
    let gpu = gpu.clone();
    let mut net = Network::load(&gpu, &fixture(&format!("{model}.safetensors"))).unwrap();
    let nc = net.meta().nc as usize;
    for size in sizes {
        let io_bytes = std::fs::read(fixture(&format!("{model}_{size}.io.safetensors"))).unwrap();
        let io = SafeTensors::deserialize(&io_bytes).unwrap();
        let (ishape, images) = tensor(&io, "images");
        let (h, w) = (ishape[2] as u32, ishape[3] as u32);
        let (oshape, want0) = tensor(&io, "output0");
        let out = net.forward(&images, h, w).unwrap();
        assert_eq!(out.output0_shape.to_vec(), oshape, "{model} {size}: output0 shape");
        let (rows, a) = (oshape[1], oshape[2]);
        let (dbox, _) = row_stats(&out.output0, &want0, a, 0, 4);
        let (dcls, _) = row_stats(&out.output0, &want0, a, 4, 4 + nc);
        let (dmc, mmc) = row_stats(&out.output0, &want0, a, 4 + nc, rows);
        let mut line = format!("{model} {size}: boxes max|Δ| {dbox:.2e} px, scores {dcls:.2e}");
        assert!(dbox <= 0.05, "{model} {size}: box error {dbox} px");
        assert!(dcls <= 1e-3, "{model} {size}: score error {dcls}");
        if rows > 4 + nc {
            let rel = dmc / mmc.max(1e-12);
            line += &format!(", mask coefs {dmc:.2e} (rel {rel:.2e} of {mmc:.2})");
            assert!(rel <= 1e-3, "{model} {size}: mask coefficient error {dmc} (relative {rel})");
        }
        match io.tensor("output1") {
            Ok(_) => {
                let (pshape, want1) = tensor(&io, "output1");
                let ours = out.output1.as_ref().expect("engine returned no protos");
                assert_eq!(out.output1_shape.to_vec(), pshape, "{model} {size}: protos shape");
                let (d, m) = row_stats(ours, &want1, 1, 0, want1.len());
                let rel = d / m.max(1e-12);
                line += &format!(", protos {d:.2e} (rel {rel:.2e} of {m:.2})");
                assert!(rel <= 1e-3, "{model} {size}: proto error {d} (relative {rel})");
            }
            Err(_) => assert!(out.output1.is_none(), "{model}: protos from a Detect model"),
        }
        eprintln!("{line}");
    }
}

#[test]
fn tiny_seg_f32() {
    parity("tiny_seg_f32", &["128x160"]);
}

#[test]
fn yolov8n_seg_nc4() {
    parity("v8nseg_nc4", &["192x256", "320x192"]);
}

#[test]
fn yolov8n_seg_nc80() {
    parity("v8nseg_nc80", &["256x192"]);
}

#[test]
fn yolov8n_seg_p2_nc4() {
    parity("v8nseg_p2_nc4", &["192x256", "96x160"]);
}

#[test]
fn yolov8n_rubber_nc4() {
    parity("rubber_nc4", &["192x256", "320x192"]);
}

#[test]
fn session_rejects_bad_sizes_and_is_cached() {
    let gpu = Gpu::new().expect("a Vulkan adapter");
    let mut net = Network::load(&gpu, &fixture("tiny_seg_f32.safetensors")).unwrap();
    let e = net.session(100, 128).err().expect("100 is not a multiple of 32").to_string();
    assert!(e.contains("100×128") && e.contains("32"), "{e}");
    let e = net.forward(&[0.0; 10], 128, 160).expect_err("wrong length").to_string();
    assert!(e.contains("3×128×160"), "{e}");
    let n = net.session(128, 160).unwrap().dispatches().len();
    let before = gpu.allocated();
    // The same size again is the cached session: nothing new is built or allocated.
    assert_eq!(net.session(128, 160).unwrap().dispatches().len(), n);
    net.forward(&vec![0.5; 3 * 128 * 160], 128, 160).unwrap();
    assert_eq!(gpu.allocated(), before, "a forward pass on a built session allocated buffers");
    let m = net.meta();
    assert_eq!((m.nc, m.nm, m.strides.clone(), m.proto_stride), (4, 32, vec![8, 16, 32], Some(4)));
    assert_eq!(m.names, vec!["tapped_area", "trunk", "start_area", "end_area"]);
}

#[test]
fn gpu_table_f32_yolov8n_seg_nc4() {
    parity_on(&table_gpu(Precision::F32), "v8nseg_nc4", &["192x256", "320x192"]);
}

#[test]
fn gpu_table_f32_yolov8n_seg_p2_nc4() {
    parity_on(&table_gpu(Precision::F32), "v8nseg_p2_nc4", &["96x160"]);
}

#[test]
fn gpu_table_f32_yolov8n_rubber_nc4() {
    parity_on(&table_gpu(Precision::F32), "rubber_nc4", &["192x256", "320x192"]);
}

/// Mean |Δ| over rows [r0, r1) of a [rows, A] matrix.
fn row_mean(ours: &[f32], want: &[f32], a: usize, r0: usize, r1: usize) -> f32 {
    let n = (r1 - r0) * a;
    let s: f64 = (r0 * a..r1 * a).map(|i| (ours[i] - want[i]).abs() as f64).sum();
    if n == 0 {
        0.0
    } else {
        (s / n as f64) as f32
    }
}

/// (max |Δ|, mean |Δ|) per output group (boxes, scores, mask coefficients, protos) of `ours`
/// against `want`.
fn group_errors(
    out0: &[f32],
    out1: Option<&[f32]>,
    want0: &[f32],
    want1: Option<&[f32]>,
    a: usize,
    nc: usize,
) -> [(f32, f32); 4] {
    let rows = want0.len() / a;
    let group = |r0, r1| (row_stats(out0, want0, a, r0, r1).0, row_mean(out0, want0, a, r0, r1));
    let p = match (out1, want1) {
        (Some(o), Some(w)) => (row_stats(o, w, 1, 0, w.len()).0, row_mean(o, w, 1, 0, w.len())),
        _ => (0.0, 0.0),
    };
    [group(0, 4), group(4, 4 + nc), group(4 + nc, rows), p]
}

fn f16_tensor(st: &SafeTensors, name: &str) -> Vec<f32> {
    let t = st.tensor(name).unwrap_or_else(|_| panic!("fixture lacks {name}"));
    assert_eq!(t.dtype(), safetensors::Dtype::F16);
    t.data().chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect()
}

/// f16 storage against PyTorch fp16: per output group, the engine's distance from the fp32
/// reference is at most F16_FACTOR times PyTorch fp16's.
fn f16_parity(model: &str, size: &str) {
    let gpu = table_gpu(Precision::F16);
    let mut net = Network::load(&gpu, &fixture(&format!("{model}.safetensors"))).unwrap();
    let nc = net.meta().nc as usize;
    let io_bytes = std::fs::read(fixture(&format!("{model}_{size}.io.safetensors"))).unwrap();
    let io = SafeTensors::deserialize(&io_bytes).unwrap();
    let fp16_bytes = std::fs::read(fixture(&format!("{model}_{size}.fp16.safetensors"))).unwrap();
    let fp16 = SafeTensors::deserialize(&fp16_bytes).unwrap();
    let (ishape, images) = tensor(&io, "images");
    let (oshape, want0) = tensor(&io, "output0");
    let want1 = io.tensor("output1").ok().map(|_| tensor(&io, "output1").1);
    let torch0 = f16_tensor(&fp16, "output0");
    let torch1 = want1.as_ref().map(|_| f16_tensor(&fp16, "output1"));
    let out = net.forward(&images, ishape[2] as u32, ishape[3] as u32).unwrap();
    assert_eq!(out.output0_shape.to_vec(), oshape);
    let a = oshape[2];
    let ours = group_errors(&out.output0, out.output1.as_deref(), &want0, want1.as_deref(), a, nc);
    let torch = group_errors(&torch0, torch1.as_deref(), &want0, want1.as_deref(), a, nc);
    let names = ["boxes (px)", "scores", "mask coefficients", "protos"];
    let mut line = format!("{model} {size} f16, |Δ| from fp32 max / mean, engine vs PyTorch fp16:");
    for i in 0..4 {
        let ((om, oa), (tm, ta)) = (ours[i], torch[i]);
        line += &format!(" {} {om:.2e} / {oa:.2e} vs {tm:.2e} / {ta:.2e};", names[i]);
    }
    eprintln!("{line}");
    for i in 0..4 {
        let ((om, oa), (tm, ta)) = (ours[i], torch[i]);
        // + 1e-3: a group PyTorch fp16 reproduces exactly must be exact here too, up to f16's
        // own resolution of the reference values
        for (what, o, t) in [("max", om, tm), ("mean", oa, ta)] {
            let allowed = F16_FACTOR * t + 1e-3;
            assert!(
                o <= allowed,
                "{model} {size}: f16 {what} {} error {o} > {F16_FACTOR} × PyTorch fp16's {t}",
                names[i]
            );
        }
    }
}

#[test]
fn gpu_table_f16_yolov8n_seg_nc4_against_pytorch_fp16() {
    f16_parity("v8nseg_nc4", "192x256");
}

#[test]
fn gpu_table_f16_yolov8n_rubber_nc4_against_pytorch_fp16() {
    f16_parity("rubber_nc4", "192x256");
}
