//! The gpu kernel table's non-conv ops (max-pool, upsample, copy, the f32 ↔ storage
//! conversions, head decode, FocalNext, EMA, the 2×2 transposed conv) against the f64 CPU
//! references of tests/common/op_refs.rs, in both storage precisions, on lavapipe with the gpu
//! table forced (`GpuOptions::kernels`). Every case checks by its dispatch labels that the gpu
//! table's kernels ran (never a lavapipe `_q` / quad / octet entry).
//!
//! Inputs (and the weights an op stores in the storage precision: the conv weights inside
//! FocalNext and EMA; the transposed conv keeps its weights f32) are written with
//! `storage_store`, and the references read what the kernel reads: the f16-rounded values.
//! Tolerances:
//! - f32: 1e-5 relative to max(1, |ref|), as tests/nn_kernels.rs.
//! - max-pool, upsample, copy, narrow, widen: exact in both (a max of f16 values is an f16
//!   value; narrow rounds once, to nearest even, as `store_bytes` does).
//! - head decode: output0 is f32 and the reference sees the kernel's rounded inputs, so only
//!   f32 arithmetic is left (16-bin softmax, boxes ×stride): the f32 tolerance in f16 too.
//! - transposed conv: one rounding of the f32 result, 2⁻¹¹·|ref| (half an f16 ulp), after an f32
//!   sum of K = c_in + 1 terms, K·2⁻²²·(Σ|w·x| + |b|), and 2⁻²⁵ absolute (subnormals).
//! - FocalNext and EMA round intermediates: the reference carries a first-order bound built
//!   from every f16 rounding of the kernels' chain (each ≤ 2⁻¹¹ of the value stored, propagated
//!   through what follows; `op_refs::Rounding::F16`): FocalNext 5 (a, b, the normalised b, the
//!   hidden layer, the output), EMA 9 (pools, gates, mean, 1/std, x2, x2's channel means,
//!   their exps, s2, the output). Each check also asserts that the bound is tight: the kernel's
//!   output scaled by 1.01 fails it.
use tapvision::gpu::{Dispatch, Gpu, Precision, Tensor};
use tapvision::nn::ops;

#[path = "common/xorshift.rs"]
mod xorshift;

#[path = "common/conv_ref.rs"]
mod conv_ref;

#[path = "common/harness.rs"]
mod harness;
use harness::{assert_close, gpu_table, read, run, stored, Rng};

#[path = "common/op_refs.rs"]
mod op_refs;
use op_refs::{
    convt_ref, ema_ref, ema_tensors, focal_ref, head_ref, maxpool_ref, random_ema, upsample2_ref, values, Bounded,
    Rounding,
};

/// Every dispatch is a gpu-table kernel: no lavapipe quad (`…q`, `…q8`, `…_q`) or octet
/// (`…o`, `…o8`) entry; and the non-conv one among them ends with `entry` where given.
fn assert_gpu_kernels(ds: &[Dispatch], entry: Option<&str>) {
    for d in ds {
        let token = d.label.rsplit(' ').next().unwrap();
        let stem = token.trim_end_matches(|c: char| c.is_ascii_digit());
        assert!(!stem.ends_with('q') && !stem.ends_with('o'), "{}: a lavapipe-table kernel", d.label);
    }
    if let Some(e) = entry {
        let labels: Vec<&str> = ds.iter().map(|d| d.label.as_str()).collect();
        assert!(labels.iter().any(|l| l.rsplit(' ').next() == Some(e)), "no `{e}` dispatch in {labels:?}");
    }
}

/// `got` within the bounds of `want` (f16) or 1e-5 relative to max(1, |ref|) (f32). For f16
/// also: `got` scaled by 1.01 fails the bound (it is tight enough to catch a 1 % error).
fn check_bounded(what: &str, precision: Precision, got: &[f32], want: &[Bounded]) {
    if precision == Precision::F32 {
        return assert_close(what, got, &values(want), 1e-5);
    }
    assert_eq!(got.len(), want.len(), "{what}: length");
    // the error as a fraction of its bound, NaN counted as the worst
    let worst = |scale: f64| {
        let mut worst = (0.0f64, 0usize);
        for (i, (&g, w)) in got.iter().zip(want).enumerate() {
            let r = (g as f64 * scale - w.v).abs() / w.e;
            if !(r <= worst.0) {
                worst = (r, i);
            }
        }
        worst
    };
    let (r, i) = worst(1.0);
    assert!(
        r <= 1.0,
        "{what}: worst error {:.2}x the bound at {i} (got {}, want {} ± {:.3e})",
        r,
        got[i],
        want[i].v,
        want[i].e
    );
    let (r1, _) = worst(1.01);
    assert!(r1 > 1.0, "{what}: the bound is too loose to catch a 1 % error (×1.01 gives {r1:.2}x)");
    eprintln!("{what}: worst {r:.2}x of the bound; ×1.01 {r1:.1}x");
}

// ---------- max-pool, upsample, copy, conversions: exact ----------

fn maxpool_cases(precision: Precision) {
    let g = gpu_table(precision);
    let mut rng = Rng::new(50);
    // (c, h, w, k, stride, pad): SPPF's 5/1/2 (also on widths the lavapipe table runs on
    // quads), a strided 3/2/1, windows wider than the map, rows wider than a workgroup
    for &(c, h, w, k, s, pad) in &[
        (3usize, 7usize, 9usize, 5usize, 1usize, 2usize),
        (3, 7, 12, 5, 1, 2),
        (2, 9, 6, 3, 2, 1),
        (2, 2, 3, 5, 1, 2),
        (2, 6, 4, 9, 1, 4),
        (2, 4, 300, 5, 1, 2),
    ] {
        // all-negative values: a padded cell treated as 0 instead of -inf would win
        let x = stored(&rng.vec(c * h * w, -3.0, -0.1), precision);
        let (want, oh, ow) = maxpool_ref(&x, c, h, w, k, s, pad);
        let xt = Tensor::new(g.storage_store("x", &x), 0, [c as u32, h as u32, w as u32]);
        let yt = Tensor::new(g.storage("y", g.store_len(want.len() as u64)), 0, [c as u32, oh as u32, ow as u32]);
        let ds = ops::maxpool(&g, "sppf.m", &xt, k as u32, s as u32, pad as u32, &yt).unwrap();
        assert_gpu_kernels(&ds, Some(&format!("maxpool{k}")));
        run(&g, &ds);
        let what = format!("maxpool k{k} s{s} p{pad} on {h}x{w} {}", precision.name());
        assert_close(&what, &g.read_store(&yt.buffer, 0, want.len()).unwrap(), &want, 0.0);
    }
    // the SPPF chain: a -> pool -> pool -> pool, each into its slice of one concat buffer
    let (c, h, w) = (3usize, 5usize, 8usize);
    let plane = h * w;
    let mut init = stored(&rng.vec(c * plane, -2.0, 2.0), precision);
    init.extend(vec![0.0; 3 * c * plane]);
    let buf = g.storage_store("cat", &init);
    let cat = Tensor::new(buf.clone(), 0, [4 * c as u32, h as u32, w as u32]);
    let mut ds = Vec::new();
    for i in 0..3u32 {
        let (src, dst) = (cat.channels(i * c as u32, c as u32), cat.channels((i + 1) * c as u32, c as u32));
        ds.extend(ops::maxpool(&g, "sppf", &src, 5, 1, 2, &dst).unwrap());
    }
    assert_gpu_kernels(&ds, Some("maxpool5"));
    run(&g, &ds);
    let out = g.read_store(&buf, 0, init.len()).unwrap();
    let mut cur = init[..c * plane].to_vec();
    for i in 1..4 {
        let (want, _, _) = maxpool_ref(&cur, c, h, w, 5, 1, 2);
        let what = format!("sppf pool {i} {}", precision.name());
        assert_close(&what, &out[i * c * plane..(i + 1) * c * plane], &want, 0.0);
        cur = want.iter().map(|&v| v as f32).collect();
    }
}

/// The profiler's bytes count stored activations at the storage precision's size: the same
/// maxpool moves half the bytes in f16.
#[test]
fn profiler_bytes_follow_the_storage_precision() {
    let bytes = |precision: Precision| {
        let g = gpu_table(precision);
        let (c, h, w) = (3u32, 7u32, 9u32);
        let x = Tensor::new(g.storage("x", g.store_len((c * h * w) as u64)), 0, [c, h, w]);
        let y = Tensor::new(g.storage("y", g.store_len((c * h * w) as u64)), 0, [c, h, w]);
        let ds = ops::maxpool(&g, "sppf.m", &x, 5, 1, 2, &y).unwrap();
        ds.iter().map(|d| d.bytes).sum::<u64>()
    };
    let (f32_bytes, f16_bytes) = (bytes(Precision::F32), bytes(Precision::F16));
    assert_eq!(f32_bytes, 2 * 3 * 7 * 9 * 4, "input and output in f32");
    assert_eq!(f16_bytes, f32_bytes / 2, "f16 storage moves half the bytes");
}

#[test]
fn maxpool_f32() {
    maxpool_cases(Precision::F32);
}

#[test]
fn maxpool_f16() {
    maxpool_cases(Precision::F16);
}

/// Upsample ×2 into channels 2..5 of a 7-channel buffer, then a copy of two of those channels
/// into channels 5..7; the channels before stay as they were.
fn upsample_copy_cases(precision: Precision) {
    let g = gpu_table(precision);
    for (seed, w) in [(60u64, 5usize), (62, 8), (63, 1028)] {
        let mut rng = Rng::new(seed);
        let (c, h) = (3usize, 3usize);
        let x = stored(&rng.vec(c * h * w, -1.0, 1.0), precision);
        let xt = Tensor::new(g.storage_store("x", &x), 0, [c as u32, h as u32, w as u32]);
        let (oh, ow) = (2 * h, 2 * w);
        let plane = oh * ow;
        let sentinel = 9.0f32;
        let cat = g.storage_store("cat", &vec![sentinel; 7 * plane]);
        let catt = Tensor::new(cat.clone(), 0, [7, oh as u32, ow as u32]);
        let mut ds = ops::upsample_nearest(&g, "up", &xt, 2, &catt.channels(2, 3)).unwrap();
        assert_gpu_kernels(&ds, Some("upsample2x"));
        ds.extend(ops::copy(&g, "cp", &catt.channels(3, 2), &catt.channels(5, 2)).unwrap());
        assert_gpu_kernels(&ds, Some("copy"));
        run(&g, &ds);
        let out = g.read_store(&cat, 0, 7 * plane).unwrap();
        let want = upsample2_ref(&x, c, h, w);
        let what = format!("{w} wide {}", precision.name());
        assert_close(&format!("upsample {what}"), &out[2 * plane..5 * plane], &want, 0.0);
        assert_close(&format!("copy {what}"), &out[5 * plane..7 * plane], &want[plane..], 0.0);
        assert!(out[..2 * plane].iter().all(|&v| v == sentinel), "{what}: wrote before the slice");
    }
}

#[test]
fn upsample_and_copy_f32() {
    upsample_copy_cases(Precision::F32);
}

#[test]
fn upsample_and_copy_f16() {
    upsample_copy_cases(Precision::F16);
}

/// `narrow` an f32 tensor into a stored slice at an odd element offset (f16: half of a word)
/// and `widen` it back into an f32 slice; nothing around either slice changes. f16 rounding
/// ties (1 + 2⁻¹¹ → 1, 1 + 3·2⁻¹¹ → 1 + 2⁻⁹) and a subnormal are among the values.
fn convert_cases(precision: Precision) {
    let g = gpu_table(precision);
    let mut rng = Rng::new(64);
    let (c, h, w) = (3u32, 5u32, 7u32);
    let n = (c * h * w) as usize;
    let mut x = rng.vec(n, -300.0, 300.0);
    x[..6].copy_from_slice(&[1.0 + 1.0 / 2048.0, 1.0 + 3.0 / 2048.0, -2.5e-5, 0.1, -0.0, 65504.0]);
    let xt = Tensor::new(g.storage_init("x", &x), 0, [c, h, w]);
    let sentinel = -7.0f32;
    let (off, total) = (3u32, n + 5);
    let sb = g.storage_store("s", &vec![sentinel; total]);
    let st = Tensor::new(sb.clone(), off, [c, h, w]);
    let fb = g.storage_init("f", &vec![sentinel; total]);
    let ft = Tensor::new(fb.clone(), off, [c, h, w]);
    let mut ds = ops::convert_precision(&g, "in", &xt, &st, true).unwrap();
    assert_gpu_kernels(&ds, Some("narrow"));
    ds.extend(ops::convert_precision(&g, "out", &st, &ft, false).unwrap());
    assert_gpu_kernels(&ds, Some("widen"));
    run(&g, &ds);
    let want: Vec<f64> = stored(&x, precision).iter().map(|&v| v as f64).collect();
    let (lo, hi) = (off as usize, off as usize + n);
    for (what, out) in [("narrow", g.read_store(&sb, 0, total).unwrap()), ("widen", read(&g, &fb, total))] {
        let what = format!("{what} {}", precision.name());
        assert_close(&what, &out[lo..hi], &want, 0.0);
        assert!(out[..lo].iter().chain(&out[hi..]).all(|&v| v == sentinel), "{what}: wrote outside the slice");
    }
}

#[test]
fn narrow_and_widen_f32() {
    convert_cases(Precision::F32);
}

#[test]
fn narrow_and_widen_f16() {
    convert_cases(Precision::F16);
}

// ---------- head decode ----------

fn head_cases(precision: Precision) {
    let g = gpu_table(precision);
    let mut rng = Rng::new(70);
    let reg = 16usize;
    for &nm in &[5usize, 0] {
        let nc = 3usize;
        let levels = [(6usize, 5usize, 8u32), (3, 3, 16)]; // odd sizes
        let a_total: usize = levels.iter().map(|(h, w, _)| h * w).sum();
        let rows = 4 + nc + nm;
        let obuf = g.storage("out0", (rows * a_total * 4) as u64); // f32 in every precision
        let out0 = Tensor::new(obuf.clone(), 0, [rows as u32, 1, a_total as u32]);
        let mut want = vec![0f64; rows * a_total];
        let mut ds = Vec::new();
        let mut a0 = 0usize;
        for &(h, w, s) in &levels {
            let plane = h * w;
            // logits spread over [-8, 8] so the softmax is far from uniform; the three branches
            // as slices of one buffer after one unused channel, as a network lays them out
            let mut all = vec![0.0; plane];
            all.extend(rng.vec(4 * reg * plane, -8.0, 8.0));
            all.extend(rng.vec(nc * plane, -6.0, 6.0));
            all.extend(rng.vec(nm * plane, -3.0, 3.0));
            let all = stored(&all, precision);
            let (bx, rest) = all[plane..].split_at(4 * reg * plane);
            let (cl, mc) = rest.split_at(nc * plane);
            head_ref(&mut want, a_total, a0, bx, cl, (nm > 0).then_some(mc), nc, nm, h, w, reg, s as f64);
            let t = Tensor::new(g.storage_store("lvl", &all), 0, [(1 + 4 * reg + nc + nm) as u32, h as u32, w as u32]);
            let (r, c) = (reg as u32, nc as u32);
            let mct = t.channels(1 + 4 * r + c, nm as u32);
            let mct = (nm > 0).then_some(&mct);
            ds.extend(
                ops::head_decode(
                    &g,
                    "head",
                    &t.channels(1, 4 * r),
                    &t.channels(1 + 4 * r, c),
                    mct,
                    r,
                    s,
                    a0 as u32,
                    &out0,
                )
                .unwrap(),
            );
            a0 += plane;
        }
        assert_gpu_kernels(&ds, Some("head_decode"));
        run(&g, &ds);
        let got = read(&g, &obuf, want.len());
        let what = format!("head decode nm={nm} {}", precision.name());
        // The boxes come from terms up to stride·(max(h, w) + 2·reg_max) (anchor, two DFL
        // expectations) that can cancel: 2⁻¹⁸ of that (f32: two 16-term exp sums, a quotient,
        // the box arithmetic, ≈ 40 ulp) absolute; scores and coefficients the f32 tolerance.
        let tol: Vec<f64> = (0..want.len())
            .map(|i| {
                let (row, a) = (i / a_total, i % a_total);
                let (h, w, s) = if a < levels[0].0 * levels[0].1 { levels[0] } else { levels[1] };
                let box_tol = s as f64 * (h.max(w) + 2 * reg) as f64 / (1u64 << 18) as f64;
                if row < 4 {
                    box_tol
                } else {
                    1e-5 * want[i].abs().max(1.0)
                }
            })
            .collect();
        let worst = |scale: f32| {
            got.iter()
                .zip(&want)
                .zip(&tol)
                .map(|((&g, w), t)| {
                    let r = (g as f64 * scale as f64 - w).abs() / t;
                    if r.is_nan() {
                        f64::INFINITY
                    } else {
                        r
                    }
                })
                .fold(0.0, f64::max)
        };
        assert!(worst(1.0) <= 1.0, "{what}: worst error {:.2}x the tolerance", worst(1.0));
        assert!(worst(1.01) > 1.0, "{what}: a 1 % error passes");
        eprintln!("{what}: worst {:.2}x of the tolerance; ×1.01 {:.1}x", worst(1.0), worst(1.01));
    }
}

#[test]
fn head_decode_f32() {
    head_cases(Precision::F32);
}

#[test]
fn head_decode_f16() {
    head_cases(Precision::F16);
}

// ---------- FocalNext ----------

/// One FocalNextBlock from a concat buffer's channel slice into the next one. The LayerNorm
/// weight and gamma are powers of two, so folding them into the f16 weights (upload_focal)
/// rounds nothing the reference does not see; tests/nn_kernels.rs covers other values in f32.
fn focal_case(g: &Gpu, seed: u64, c: usize, h: usize, w: usize, with_gamma: bool) {
    let prec = g.precision();
    let mut rng = Rng::new(seed);
    let x = stored(&rng.vec(c * h * w, -1.0, 1.0), prec);
    let mut pow2 = |n: usize, signed: bool| -> Vec<f32> {
        rng.vec(n, 0.0, 1.0)
            .iter()
            .enumerate()
            .map(|(i, u)| {
                [0.25f32, 0.5, 1.0, 2.0][(u * 4.0) as usize % 4] * if signed && i % 2 == 1 { -1.0 } else { 1.0 }
            })
            .collect()
    };
    let (norm_w, gamma) = (pow2(c, false), pow2(c, true));
    let v: Vec<Vec<f32>> = vec![
        stored(&rng.vec(c * 49, -0.2, 0.2), prec),
        rng.vec(c, -0.3, 0.3),
        stored(&rng.vec(c * 49, -0.2, 0.2), prec),
        rng.vec(c, -0.3, 0.3),
        rng.vec(c, -0.3, 0.3),
        stored(&rng.vec(4 * c * c, -0.5, 0.5), prec),
        rng.vec(4 * c, -0.5, 0.5),
        stored(&rng.vec(4 * c * c, -0.3, 0.3), prec),
        rng.vec(c, -0.3, 0.3),
    ];
    let t = ops::FocalTensors {
        c: c as u32,
        dw_w: &v[0],
        dw_b: &v[1],
        dw3_w: &v[2],
        dw3_b: &v[3],
        norm_w: &norm_w,
        norm_b: &v[4],
        pw1_w: &v[5],
        pw1_b: &v[6],
        pw2_w: &v[7],
        pw2_b: &v[8],
        gamma: with_gamma.then_some(&gamma[..]),
    };
    let rounding = if prec == Precision::F16 { Rounding::F16 } else { Rounding::EXACT };
    let want = focal_ref(&x, c, h, w, &t, &rounding);
    let fw = ops::upload_focal(g, "m.2.m.0", &t).unwrap();
    let plane = h * w;
    let mut init = vec![0f32; plane];
    init.extend(&x);
    init.extend(vec![0.5f32; c * plane + plane]);
    let buf = g.storage_store("cat", &init);
    let all = Tensor::new(buf.clone(), 0, [2 * c as u32 + 2, h as u32, w as u32]);
    let (xs, ys) = (all.channels(1, c as u32), all.channels(1 + c as u32, c as u32));
    let ds = ops::focal_next(g, "m.2.m.0", &xs, &fw, &ys).unwrap();
    assert_gpu_kernels(&ds, Some("layernorm_c"));
    run(g, &ds);
    let out = g.read_store(&buf, 0, init.len()).unwrap();
    let what = format!("focal c={c} {h}x{w} gamma={with_gamma} {}", prec.name());
    check_bounded(&what, prec, &out[(1 + c) * plane..(1 + 2 * c) * plane], &want);
    assert!(out[(1 + 2 * c) * plane..].iter().all(|&v| v == 0.5), "{what}: wrote past the output slice");
    assert_eq!(&out[plane..(1 + c) * plane], &x[..], "{what}: input changed");
}

fn focal_cases(precision: Precision) {
    let g = gpu_table(precision);
    focal_case(&g, 80, 8, 7, 9, false);
    focal_case(&g, 81, 5, 11, 6, true); // c not a multiple of 4; image smaller than the dilated window
    focal_case(&g, 82, 16, 20, 20, true); // the MLP on GEMM tiles
}

#[test]
fn focal_next_f32() {
    focal_cases(Precision::F32);
}

#[test]
fn focal_next_f16() {
    focal_cases(Precision::F16);
}

// ---------- EMA ----------

/// EMA on `c` channels in groups of `cg`, the input at channel 2 of a stored buffer, the output
/// channels 0..c of another with a sentinel channel after.
fn ema_case(g: &Gpu, seed: u64, c: usize, cg: usize, h: usize, w: usize) {
    let prec = g.precision();
    let (x, v) = random_ema(&mut Rng::new(seed), c, cg, h, w, |v| stored(&v, prec));
    let t = ema_tensors(c, &v);
    let rounding = if prec == Precision::F16 { Rounding::F16 } else { Rounding::EXACT };
    let want = ema_ref(&x, c, h, w, &t, &rounding);
    let ew = ops::upload_ema(g, "m.21", &t).unwrap();
    let plane = h * w;
    let mut init = vec![7f32; 2 * plane];
    init.extend(&x);
    let xt = Tensor::new(g.storage_store("x", &init), 0, [c as u32 + 2, h as u32, w as u32]).channels(2, c as u32);
    let yb = g.storage_store("y", &vec![-5f32; (c + 1) * plane]);
    let yt = Tensor::new(yb.clone(), 0, [c as u32 + 1, h as u32, w as u32]).channels(0, c as u32);
    let ds = ops::ema(g, "m.21", &xt, &ew, &yt).unwrap();
    for entry in ["ema_pool", "ema_gn_stats", "ema_softmax2", "ema_out"] {
        assert_gpu_kernels(&ds, Some(entry));
    }
    run(g, &ds);
    let out = g.read_store(&yb, 0, (c + 1) * plane).unwrap();
    let what = format!("ema c={c} cg={cg} {h}x{w} {}", prec.name());
    check_bounded(&what, prec, &out[..c * plane], &want);
    assert!(out[c * plane..].iter().all(|&v| v == -5.0), "{what}: wrote past the output slice");
}

fn ema_cases(precision: Precision) {
    let g = gpu_table(precision);
    // the gpu table reduces with subgroup operations where the device has them (lavapipe
    // does): 256 lanes in many subgroups, whose partials ema.wgsl adds up
    eprintln!("shader flags: {:?}", g.shader_flags());
    ema_case(&g, 90, 16, 4, 7, 9); // 4 groups of 4: the shared 3x3 on GEMM
    ema_case(&g, 91, 8, 8, 5, 11); // one group
    ema_case(&g, 92, 6, 2, 6, 5); // groups of 2: the general kernel
    ema_case(&g, 93, 4, 1, 3, 4); // Cg = 1: both softmaxes are 1
    ema_case(&g, 94, 8, 4, 40, 33); // long reductions: 1320 pixels per channel
    ema_case(&g, 95, 32, 4, 40, 36); // 1440 pixels, 8 groups, rows of whole quads
    ema_case(&g, 96, 9, 3, 41, 31); // 1271 pixels, odd everything, 3 per group
    ema_case(&g, 97, 4, 1, 37, 29); // Cg = 1 over 1073 pixels
    ema_case(&g, 98, 16, 8, 8, 12); // 2 groups of 8
}

#[test]
fn ema_f32() {
    ema_cases(Precision::F32);
}

#[test]
fn ema_f16() {
    ema_cases(Precision::F16);
}

// ---------- transposed conv ----------

/// ConvTranspose2d k2 s2 into channels 1..=co of a (co + 2)-channel buffer. Its weights stay
/// f32 (convt.wgsl); the input is stored, the output rounded once (module docs).
fn convt_cases(precision: Precision) {
    let g = gpu_table(precision);
    let rounding = if precision == Precision::F16 { Rounding::F16 } else { Rounding::EXACT };
    for (seed, ci, co, h, w) in [
        (40u64, 5usize, 6usize, 3usize, 5usize),
        (41, 5, 6, 3, 8),
        (43, 16, 8, 20, 20),
        (44, 12, 6, 4, 12),
        (46, 32, 20, 10, 16),
    ] {
        let mut rng = Rng::new(seed);
        let x = stored(&rng.vec(ci * h * w, -1.0, 1.0), precision);
        let wt = rng.vec(ci * co * 4, -0.5, 0.5);
        let b = rng.vec(co, -0.5, 0.5);
        let abs = |v: &[f32]| v.iter().map(|a| a.abs()).collect::<Vec<f32>>();
        let mag = convt_ref(&abs(&x), ci, h, w, &abs(&wt), &abs(&b), co);
        let k = (ci + 1) as f64;
        let want: Vec<Bounded> = convt_ref(&x, ci, h, w, &wt, &b, co)
            .into_iter()
            .zip(&mag)
            .map(|(v, m)| rounding.store(Bounded { v, e: k * rounding.arith * m }))
            .collect();
        let cw = ops::upload_convt2x2(&g, "proto.up", &wt, &b, ci as u32, co as u32).unwrap();
        let xt = Tensor::new(g.storage_store("x", &x), 0, [ci as u32, h as u32, w as u32]);
        let plane = 4 * h * w;
        let sentinel = -77.0f32;
        let ybuf = g.storage_store("y", &vec![sentinel; (co + 2) * plane]);
        let yt = Tensor::new(ybuf.clone(), 0, [co as u32 + 2, 2 * h as u32, 2 * w as u32]).channels(1, co as u32);
        let ds = ops::conv_transpose2x2(&g, "proto.up", &xt, &cw, &yt).unwrap();
        assert_gpu_kernels(&ds, Some("convt2x2"));
        run(&g, &ds);
        let out = g.read_store(&ybuf, 0, (co + 2) * plane).unwrap();
        let what = format!("convt2x2 {ci}->{co} {h}x{w} {}", precision.name());
        check_bounded(&what, precision, &out[plane..(1 + co) * plane], &want);
        assert!(out[..plane].iter().chain(&out[(1 + co) * plane..]).all(|&v| v == sentinel), "{what}: outside");
    }
}

#[test]
fn convt2x2_f32() {
    convt_cases(Precision::F32);
}

#[test]
fn convt2x2_f16() {
    convt_cases(Precision::F16);
}
