//! EMA attention (docs/reference-semantics.md §ema): directional pools, shared 1×1 conv and sigmoid gates,
//! per-channel GroupNorm, shared 3×3 conv, the two channel softmaxes, the cross-spatial
//! products and the final gating. The two convs run on the conv kernels as grouped convs
//! (G groups sharing one set of weights, replicated at upload); the rest is `shaders/ema.wgsl`.
use super::{check_shape, check_view, conv2d, model_err, upload_conv, Act, ConvParams, ConvWeights};
use crate::error::Result;
use crate::gpu::{groups_1d, Dispatch, Gpu, Kernel, KernelTable, Tensor};

/// GroupNorm eps (PyTorch default) used by EMA.
pub const EMA_GN_EPS: f32 = 1e-5;

/// The tensors of one EMA module, as in the state dict. Cg = `gn_w.len()`; G = c / Cg.
pub struct EmaTensors<'a> {
    /// Channels of the input (and output).
    pub c: u32,
    /// `gn.weight`, `gn.bias` [Cg].
    pub gn_w: &'a [f32],
    pub gn_b: &'a [f32],
    /// `conv1x1.weight` [Cg, Cg, 1, 1], `conv1x1.bias` [Cg].
    pub conv1x1_w: &'a [f32],
    pub conv1x1_b: &'a [f32],
    /// `conv3x3.weight` [Cg, Cg, 3, 3], `conv3x3.bias` [Cg].
    pub conv3x3_w: &'a [f32],
    pub conv3x3_b: &'a [f32],
}

/// An EMA module's weights on the GPU.
pub struct EmaWeights {
    pub c: u32,
    /// Number of groups G.
    pub groups: u32,
    /// Channels per group Cg = c / G.
    pub cg: u32,
    /// [γ (Cg), β (Cg), softmax(β) (Cg)].
    consts: wgpu::Buffer,
    c1: ConvWeights,
    c3: ConvWeights,
}

pub fn upload_ema(gpu: &Gpu, label: &str, t: &EmaTensors) -> Result<EmaWeights> {
    let cg = t.gn_w.len();
    if cg == 0 || !(t.c as usize).is_multiple_of(cg) {
        return Err(model_err(label, format!("{} channels do not split into groups of len(gn.weight) = {cg}", t.c)));
    }
    let groups = t.c / cg as u32;
    let check = |name: &str, v: &[f32], n: usize| {
        if v.len() != n {
            Err(model_err(label, format!("{name} has {} values, expected {n}", v.len())))
        } else {
            Ok(())
        }
    };
    check("gn.bias", t.gn_b, cg)?;
    check("conv1x1.weight", t.conv1x1_w, cg * cg)?;
    check("conv1x1.bias", t.conv1x1_b, cg)?;
    check("conv3x3.weight", t.conv3x3_w, cg * cg * 9)?;
    check("conv3x3.bias", t.conv3x3_b, cg)?;
    // s1 = softmax over channels of mean_hw(GroupNorm(t)) = softmax(β) exactly.
    let m = t.gn_b.iter().cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
    let e: Vec<f64> = t.gn_b.iter().map(|&b| (b as f64 - m).exp()).collect();
    let tot: f64 = e.iter().sum();
    let mut consts = t.gn_w.to_vec();
    consts.extend_from_slice(t.gn_b);
    consts.extend(e.iter().map(|v| (v / tot) as f32));
    let rep = |w: &[f32]| -> Vec<f32> { (0..groups).flat_map(|_| w.iter().cloned()).collect() };
    let c1p = ConvParams { kh: 1, kw: 1, stride: 1, pad: 0, dilation: 1, groups, act: Act::Sigmoid };
    let c1 = upload_conv(gpu, &format!("{label}.conv1x1"), &rep(t.conv1x1_w), &rep(t.conv1x1_b), t.c, t.c, c1p)?;
    let c3p = ConvParams { kh: 3, kw: 3, pad: 1, act: Act::None, ..c1p };
    let c3 = upload_conv(gpu, &format!("{label}.conv3x3"), &rep(t.conv3x3_w), &rep(t.conv3x3_b), t.c, t.c, c3p)?;
    Ok(EmaWeights {
        c: t.c,
        groups,
        cg: cg as u32,
        consts: gpu.storage_init(&format!("{label}.consts"), &consts),
        c1,
        c3,
    })
}

use crate::gpu::shader_types::ema::Params as EmaUniform;

/// `y = EMA(x)` (same shape). Allocates its private scratch here, at prepare time.
/// `y` must not overlap `x`.
pub fn ema(gpu: &Gpu, label: &str, x: &Tensor, w: &EmaWeights, y: &Tensor) -> Result<Vec<Dispatch>> {
    if x.c() != w.c {
        return Err(model_err(label, format!("input has {} channels, EMA expects {}", x.c(), w.c)));
    }
    check_view(gpu, label, "input", x)?;
    check_shape(gpu, label, "output", y, x.shape)?;
    let [c, h, wd] = x.shape;
    let n = h * wd;
    if n >= 1 << 24 {
        // ema.wgsl splits pixel indices with an f32 quotient, exact below 2^24
        return Err(model_err(label, format!("EMA supports at most 2^24 pixels per channel, got {h}x{wd}")));
    }
    let hw1 = h + wd;
    let (pool_off, gate_off) = (0, c * hw1);
    let stat_off = 2 * c * hw1;
    let s2_off = stat_off + 2 * c;
    let sm = gpu.storage(&format!("{label}.small"), gpu.store_len((s2_off + c) as u64));
    let x2 = Tensor::new(gpu.storage(&format!("{label}.x2"), gpu.store_len((c * n) as u64)), 0, x.shape);
    let u = EmaUniform {
        c,
        h,
        w: wd,
        cg: w.cg,
        x_off: x.offset,
        y_off: y.offset,
        pool_off,
        gate_off,
        stat_off,
        s2_off,
        eps: EMA_GN_EPS,
        ..Default::default()
    };
    let pools = Tensor::new(sm.clone(), pool_off, [c, 1, hw1]);
    let gates = Tensor::new(sm.clone(), gate_off, [c, 1, hw1]);
    let cn = (c * n) as u64;
    // The quad variants where rows are whole quads at quad offsets (ema.wgsl): every pass with
    // a quarter of the loads. The small buffer's gate rows then start on quads too (h + w is a
    // multiple of 4).
    let quads = gpu.kernel_table() == KernelTable::Lavapipe
        && h % 4 == 0
        && wd % 4 == 0
        && x.offset.is_multiple_of(4)
        && y.offset.is_multiple_of(4);
    let (sfx, pool_items, out_items) =
        if quads { ("_q", c * h + c * wd / 4, w.groups * n / 4) } else { ("", c * hw1, w.groups * n) };
    let entry = |name: &str| format!("{name}{sfx}");
    let mut ds = Vec::new();
    ds.push(
        Kernel::new(gpu, "ema", &entry("ema_pool"))
            .label(format!("{label} ema_pool{sfx}"))
            .uniform(&u)
            .bind(2, &x.buffer)
            .bind(3, &sm)
            .groups([pool_items.div_ceil(64), 1, 1])
            .cost(2 * cn, gpu.store_len(2 * cn))
            .build()?,
    );
    ds.extend(conv2d(gpu, &format!("{label}.conv1x1"), &pools, &w.c1, None, &gates)?);
    ds.push(
        Kernel::new(gpu, "ema", &entry("ema_gn_stats"))
            .label(format!("{label} ema_gn_stats{sfx}"))
            .uniform(&u)
            .bind(2, &x.buffer)
            .bind(3, &sm)
            .groups([c, 1, 1])
            .cost(8 * cn, gpu.store_len(2 * cn))
            .build()?,
    );
    ds.extend(conv2d(gpu, &format!("{label}.conv3x3"), x, &w.c3, None, &x2)?);
    ds.push(
        Kernel::new(gpu, "ema", &entry("ema_softmax2"))
            .label(format!("{label} ema_softmax2{sfx}"))
            .uniform(&u)
            .bind(3, &sm)
            .bind(4, &x2.buffer)
            .groups([w.groups, 1, 1])
            .cost(cn, gpu.store_len(cn))
            .build()?,
    );
    ds.push(
        Kernel::new(gpu, "ema", &entry("ema_out"))
            .label(format!("{label} ema_out{sfx}"))
            .uniform(&u)
            .bind(1, &w.consts)
            .bind(2, &x.buffer)
            .bind(3, &sm)
            .bind(4, &x2.buffer)
            .bind(5, &y.buffer)
            .groups(groups_1d(out_items, 64))
            .cost(12 * cn, gpu.store_len(4 * cn))
            .build()?,
    );
    Ok(ds)
}
