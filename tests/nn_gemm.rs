//! The gpu kernel table's convolution families (`GPU_CONV_KERNELS`: implicit GEMM, the staged
//! depthwise kernel, the general kernel) against the f64 CPU reference, in both storage
//! precisions, on lavapipe with the gpu table forced (`GpuOptions::kernels`), so CI proves the
//! GPU kernels without a GPU.
//!
//! f32: error relative to max(1, |ref|) below 1e-5, as tests/nn_kernels.rs. f16: the reference
//! is computed from the f16-rounded input, weights and residual (what the kernel reads; the
//! bias stays f32), so what remains is f32 accumulation order and the final rounding of the
//! output to f16: |got − ref| ≤ 2⁻¹⁰·|ref| + 2⁻²²·K·Σ|w·x| + 1e-6, where 2⁻¹¹ would be the
//! rounding alone and Σ|w·x| (the sum of the magnitudes of the K products) bounds what the
//! order of an f32 sum of K terms can change.
use tapvision::gpu::{Gpu, GpuOptions, KernelTable, Precision, Tensor};
use tapvision::nn::ops::{self, Act, ConvParams};

#[path = "common/xorshift.rs"]
mod xorshift;

#[path = "common/conv_ref.rs"]
mod conv_ref;
use conv_ref::conv_ref;

#[path = "common/harness.rs"]
mod harness;
use harness::{gpu_table, run, stored, Rng};

/// The family a dispatch label's kernel token names (`gemm3x3s1`, `dwconv7x7d3`, `conv3x3s2`).
fn label_family(label: &str) -> &'static str {
    let token = label.rsplit(' ').next().unwrap();
    if token.starts_with("gemm") {
        "gemm"
    } else if token.starts_with("dwconv") {
        "depthwise"
    } else if token.starts_with("conv") {
        "general"
    } else {
        "unknown"
    }
}

/// `got` against `want` (f64 reference from what the kernel read); `mag` is Σ|w·x| per output
/// and `k` the reduction length, for the f16 bound (module docs).
fn check(what: &str, precision: Precision, got: &[f32], want: &[f64], mag: &[f64], k: usize) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let mut worst = (0.0f64, 0usize);
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let (err, tol) = match precision {
            Precision::F32 => ((g as f64 - w).abs() / w.abs().max(1.0), 1e-5),
            Precision::F16 => {
                let tol = w.abs() / 1024.0 + k as f64 * mag[i] / (1u64 << 22) as f64 + 1e-6;
                ((g as f64 - w).abs(), tol)
            }
        };
        // the error as a fraction of its tolerance, NaN counted as the worst
        let r = err / tol;
        if !(r <= worst.0) {
            worst = (r, i);
        }
    }
    assert!(
        worst.0 <= 1.0,
        "{what}: worst error {:.2}x the tolerance at {} (got {}, want {})",
        worst.0,
        worst.1,
        got[worst.1],
        want[worst.1]
    );
}

/// One conv: `c_in` → `c_out` on an `h`×`w` input, all tensors fresh, run through `table`
/// (None: the device's own, `conv2d`); checks the family that ran and the values.
#[allow(clippy::too_many_arguments)]
fn case(
    gpu: &Gpu,
    seed: u64,
    [c_in, c_out]: [u32; 2],
    [h, w]: [u32; 2],
    p: ConvParams,
    with_res: bool,
    table: Option<&[&str]>,
    family: &str,
) {
    let prec = gpu.precision();
    let mut rng = Rng::new(seed);
    let cin_pg = c_in / p.groups;
    let k = (cin_pg * p.kh * p.kw) as usize;
    let x = stored(&rng.vec((c_in * h * w) as usize, -1.0, 1.0), prec);
    let wt = stored(&rng.vec(c_out as usize * k, -0.5, 0.5), prec);
    let b = rng.vec(c_out as usize, -0.5, 0.5);
    let (oh, ow) = p.out_size(h, w).unwrap();
    let res = stored(&rng.vec((c_out * oh * ow) as usize, -1.0, 1.0), prec);
    let (cu, hu, wu, co) = (c_in as usize, h as usize, w as usize, c_out as usize);
    let (want, _, _) = conv_ref(&x, cu, hu, wu, &wt, &b, co, p, with_res.then_some(&res[..]));
    let abs = |v: &[f32]| v.iter().map(|a| a.abs()).collect::<Vec<f32>>();
    let zero = vec![0f32; co];
    let (mag, _, _) = conv_ref(&abs(&x), cu, hu, wu, &abs(&wt), &zero, co, ConvParams { act: Act::None, ..p }, None);

    let cw = ops::upload_conv(gpu, "t", &wt, &b, c_out, c_in, p).unwrap();
    let xt = Tensor::new(gpu.storage_store("x", &x), 0, [c_in, h, w]);
    let rt = Tensor::new(gpu.storage_store("r", &res), 0, [c_out, oh, ow]);
    let yt = Tensor::new(gpu.storage("y", gpu.store_len(want.len() as u64).next_multiple_of(4)), 0, [c_out, oh, ow]);
    let r = with_res.then_some(&rt);
    let ds = match table {
        None => ops::conv2d(gpu, "t", &xt, &cw, r, &yt).unwrap(),
        Some(names) => ops::conv2d_with(gpu, "t", &xt, &cw, r, &yt, &ops::conv_kernels_named(names).unwrap()).unwrap(),
    };
    assert_eq!(ds.len(), 1);
    let what = format!("[{}] {c_in}->{c_out} {h}x{w} {p:?} res={with_res} {}", ds[0].label, prec.name());
    assert_eq!(label_family(&ds[0].label), family, "{what}: family");
    let macs = c_out as u64 * (oh * ow) as u64 * k as u64;
    assert_eq!(ds[0].flops, 2 * macs, "{what}: flops");
    run(gpu, &ds);
    let got = gpu.read_store(&yt.buffer, 0, want.len()).unwrap();
    check(&what, prec, &got, &want, &mag, k);
}

fn cp(k: u32, s: u32, pad: u32, dilation: u32, groups: u32, act: Act) -> ConvParams {
    ConvParams { kh: k, kw: k, stride: s, pad, dilation, groups, act }
}

/// Dense shapes for the GEMM kernel: (channels, size, params, residual). Channel counts off the
/// 64-channel tile and K off the 16 of a K step (3·9 = 27, 33·9, 80, 144), maps off the
/// 64-pixel tile (13×17, 1×1, 20×20, 40×40), stride 2 and 3, pad 0/1/2, dilation 3, 5×5 and
/// 1×3 windows, every activation.
fn dense_cases() -> Vec<([u32; 2], [u32; 2], ConvParams, bool)> {
    vec![
        ([3, 16], [20, 20], cp(3, 2, 1, 1, 1, Act::Silu), false), // the first layer
        ([16, 33], [13, 17], cp(1, 1, 0, 1, 1, Act::None), false),
        ([33, 80], [13, 17], cp(3, 1, 1, 1, 1, Act::Sigmoid), true),
        ([80, 144], [20, 20], cp(1, 1, 0, 1, 1, Act::Gelu), true),
        ([144, 64], [9, 7], cp(3, 2, 0, 1, 1, Act::Silu), false),
        ([8, 8], [1, 1], cp(3, 1, 1, 1, 1, Act::Silu), true),
        ([16, 24], [11, 11], cp(3, 1, 3, 3, 1, Act::None), false),
        ([12, 20], [17, 13], cp(5, 3, 2, 1, 1, Act::Gelu), true),
        ([64, 130], [40, 40], cp(3, 1, 1, 1, 1, Act::Silu), true),
        ([7, 9], [5, 6], ConvParams { kh: 1, kw: 3, stride: 1, pad: 0, dilation: 1, groups: 1, act: Act::None }, true),
        ([32, 16], [2, 3], cp(3, 2, 1, 1, 1, Act::Sigmoid), false),
    ]
}

/// Grouped (not depthwise) shapes with at least 4 channels per group: EMA's shared 3×3 (4
/// channels per group), 16 per group at stride 2, c_in ≠ c_out per group.
fn grouped_cases() -> Vec<([u32; 2], [u32; 2], ConvParams, bool)> {
    vec![
        ([32, 32], [20, 20], cp(3, 1, 1, 1, 8, Act::None), false),
        ([64, 64], [13, 17], cp(3, 2, 1, 1, 4, Act::Silu), true),
        ([48, 96], [9, 11], cp(3, 1, 1, 1, 3, Act::Gelu), false),
        ([20, 40], [6, 5], cp(1, 1, 0, 1, 5, Act::Sigmoid), true),
    ]
}

fn gemm_dense(precision: Precision) {
    let gpu = gpu_table(precision);
    for (i, (c, hw, p, res)) in dense_cases().into_iter().enumerate() {
        case(&gpu, 100 + i as u64, c, hw, p, res, None, "gemm");
    }
}

#[test]
fn gemm_dense_f32() {
    gemm_dense(Precision::F32);
}

#[test]
fn gemm_dense_f16() {
    gemm_dense(Precision::F16);
}

fn gemm_grouped(precision: Precision) {
    let gpu = gpu_table(precision);
    for (i, (c, hw, p, res)) in grouped_cases().into_iter().enumerate() {
        case(&gpu, 200 + i as u64, c, hw, p, res, None, "gemm");
    }
}

#[test]
fn gemm_grouped_f32() {
    gemm_grouped(Precision::F32);
}

#[test]
fn gemm_grouped_f16() {
    gemm_grouped(Precision::F16);
}

/// What the gpu table does not send to GEMM: depthwise (FocalNext's 7×7, dilation 1 and 3, on
/// the staged kernel; stride 2 and a halo past 18 on the general one) and groups of fewer than
/// 4 channels (general); and the general kernel alone on dense shapes, in both precisions.
fn other_families(precision: Precision) {
    let gpu = gpu_table(precision);
    case(&gpu, 300, [32, 32], [20, 20], cp(7, 1, 3, 1, 32, Act::None), true, None, "depthwise");
    case(&gpu, 301, [16, 16], [23, 19], cp(7, 1, 9, 3, 16, Act::Gelu), true, None, "depthwise");
    case(&gpu, 302, [24, 24], [13, 17], cp(3, 2, 1, 1, 24, Act::Silu), false, None, "general");
    case(&gpu, 303, [8, 8], [30, 30], cp(7, 1, 12, 4, 8, Act::None), false, None, "general");
    case(&gpu, 304, [16, 16], [9, 10], cp(3, 1, 1, 1, 8, Act::Sigmoid), true, None, "general");
    case(&gpu, 305, [12, 12], [7, 7], cp(3, 1, 1, 1, 4, Act::None), false, None, "general"); // 3 per group
    for (i, (c, hw, p, res)) in dense_cases().into_iter().chain(grouped_cases()).enumerate() {
        case(&gpu, 400 + i as u64, c, hw, p, res, Some(&["general"]), "general");
    }
}

#[test]
fn gpu_table_depthwise_and_general_f32() {
    other_families(Precision::F32);
}

#[test]
fn gpu_table_depthwise_and_general_f16() {
    other_families(Precision::F16);
}

/// Input, residual and output as channel slices of one buffer, at offsets off every vec4 and
/// tile grid (13×17 planes), with sentinels around: the conv reads its slices and writes its
/// own channels only.
fn slices_in_one_buffer(precision: Precision) {
    let gpu = gpu_table(precision);
    let (h, w, plane) = (13u32, 17u32, 13 * 17);
    for (i, (c_in, c_out, groups)) in [(33u32, 70u32, 1u32), (16, 16, 4)].into_iter().enumerate() {
        let p = cp(3, 1, 1, 1, groups, Act::Silu);
        let mut rng = Rng::new(500 + i as u64);
        let (x0, r0, y0) = (1, 1 + c_in + 2, 1 + c_in + 2 + c_out + 1); // channel offsets
        let total = (y0 + c_out + 2) * plane;
        let init = stored(&rng.vec(total as usize, -1.0, 1.0), precision);
        let k = (c_in / groups * 9) as usize;
        let wt = stored(&rng.vec(c_out as usize * k, -0.5, 0.5), precision);
        let b = rng.vec(c_out as usize, -0.5, 0.5);
        let at = |c: u32, n: u32| &init[(c * plane) as usize..((c + n) * plane) as usize];
        let (cu, co) = (c_in as usize, c_out as usize);
        let (want, _, _) = conv_ref(at(x0, c_in), cu, h as usize, w as usize, &wt, &b, co, p, Some(at(r0, c_out)));
        let abs = |v: &[f32]| v.iter().map(|a| a.abs()).collect::<Vec<f32>>();
        let zero = vec![0f32; co];
        let mag_p = ConvParams { act: Act::None, ..p };
        let (mag, _, _) = conv_ref(&abs(at(x0, c_in)), cu, h as usize, w as usize, &abs(&wt), &zero, co, mag_p, None);
        let buf = gpu.storage_store("one", &init);
        let cw = ops::upload_conv(&gpu, "t", &wt, &b, c_out, c_in, p).unwrap();
        let xt = Tensor::new(buf.clone(), x0 * plane, [c_in, h, w]);
        let rt = Tensor::new(buf.clone(), r0 * plane, [c_out, h, w]);
        let yt = Tensor::new(buf.clone(), y0 * plane, [c_out, h, w]);
        let ds = ops::conv2d(&gpu, "t", &xt, &cw, Some(&rt), &yt).unwrap();
        assert_eq!(label_family(&ds[0].label), "gemm", "{}", ds[0].label);
        run(&gpu, &ds);
        let got = gpu.read_store(&buf, 0, total as usize).unwrap();
        let (ys, ye) = ((y0 * plane) as usize, ((y0 + c_out) * plane) as usize);
        let what = format!("slices {c_in}->{c_out} g{groups} {}", precision.name());
        check(&what, precision, &got[ys..ye], &want, &mag, k);
        assert_eq!(&got[..ys], &init[..ys], "{what}: changed before the output slice");
        assert_eq!(&got[ye..], &init[ye..], "{what}: changed after the output slice");
    }
}

#[test]
fn gemm_slices_in_one_buffer_f32() {
    slices_in_one_buffer(Precision::F32);
}

#[test]
fn gemm_slices_in_one_buffer_f16() {
    slices_in_one_buffer(Precision::F16);
}

/// The gpu table is what `conv2d` uses there, and only there: the lavapipe table never
/// chooses GEMM (its weights are not uploaded), the gpu table never a lavapipe-only family.
#[test]
fn tables_by_device() {
    let names = |t: &[&dyn ops::ConvKernel]| t.iter().map(|k| k.name()).collect::<Vec<_>>();
    assert_eq!(names(ops::GPU_CONV_KERNELS), ["gemm", "depthwise", "general"]);
    let all = ops::conv_kernels_named(&["general", "gemm", "row_octet"]).unwrap();
    assert_eq!(names(&all), ["gemm", "row_octet", "general"]);
    let shapes = [(16u32, 16u32, cp(3, 1, 1, 1, 1, Act::Silu)), (16, 16, cp(7, 1, 3, 1, 16, Act::None))];
    for table in [KernelTable::Lavapipe, KernelTable::Gpu] {
        let gpu = Gpu::with_options(&GpuOptions { kernels: Some(table), ..Default::default() }).unwrap();
        assert_eq!(gpu.kernel_table(), table);
        let own = names(ops::conv_kernels_for(&gpu));
        assert_eq!(own.contains(&"gemm"), table == KernelTable::Gpu);
        let every = ops::conv_kernels_named(&[
            "gemm",
            "row_octet",
            "row_quad",
            "depthwise_row_quad",
            "depthwise",
            "tiled",
            "general",
        ])
        .unwrap();
        for (c_in, c_out, p) in shapes {
            let wt = vec![0.1f32; (c_out * c_in / p.groups * p.kh * p.kw) as usize];
            let cw = ops::upload_conv(&gpu, "t", &wt, &vec![0.0; c_out as usize], c_out, c_in, p).unwrap();
            let x = Tensor::new(gpu.storage_store("x", &[0.0; 16 * 64]), 0, [c_in, 8, 8]);
            let y = Tensor::new(gpu.storage_store("y", &[0.0; 16 * 64]), 0, [c_out, 8, 8]);
            let chosen = ops::conv_kernel_choice(&every, "t", &x, &cw, None, &y).unwrap().unwrap();
            let want = match (table, p.groups) {
                (KernelTable::Gpu, 1) => "gemm",
                (KernelTable::Gpu, _) => "depthwise",
                (KernelTable::Lavapipe, 1) if gpu.has_int64() => "row_octet",
                (KernelTable::Lavapipe, 1) => "row_quad",
                (KernelTable::Lavapipe, _) => "depthwise_row_quad",
            };
            assert_eq!(chosen, want, "{table:?} {p:?}");
        }
    }
}

/// The gpu table's conv shaders have an f16 variant (tests/shaders_valid.rs validates every
/// variant); the lavapipe-only conv_tiled, which shares their bindings, has none and refuses f16.
#[test]
fn f16_variants_exactly_where_the_gpu_table_needs_them() {
    use tapvision::gpu::{has_f16_variant, shader_source, store_variant};
    for name in ["conv_gemm", "conv", "dwconv"] {
        assert!(has_f16_variant(&shader_source(name).unwrap()), "{name}: no f16 variant");
    }
    let tiled = shader_source("conv_tiled").unwrap();
    assert!(!has_f16_variant(&tiled), "conv_tiled is lavapipe-only");
    let e = store_variant("conv_tiled", tiled, Precision::F16).unwrap_err().to_string();
    assert!(e.contains("no f16 variant"), "{e}");
}
