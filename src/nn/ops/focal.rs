//! FocalNextBlock (docs/reference-semantics.md §focal-next, design.md §3.1), the unit inside CFB:
//! `a = dw7(x) + x; b = dw7_dil3(a) + a; t = pwconv2(GELU(pwconv1(LN_c(b)))) [· gamma]; out = x + t`.
//!
//! Five dispatches: two depthwise convs with their skip fused (conv.wgsl), the channel
//! LayerNorm (focal.wgsl), and the MLP as two 1x1 convs (GELU fused into the first; gamma folded
//! into the second's weights; the block residual fused into its epilogue).
use super::{check_shape, check_view, conv2d, model_err, upload_conv, Act, ConvParams, ConvWeights};
use crate::error::Result;
use crate::gpu::{groups_1d, Dispatch, Gpu, Kernel, Tensor};

/// The tensors of one FocalNextBlock, as in the state dict (f32, unfolded).
pub struct FocalTensors<'a> {
    /// Channels (`dim`).
    pub c: u32,
    /// `dwconv.weight` [c,1,7,7], `dwconv.bias` [c].
    pub dw_w: &'a [f32],
    pub dw_b: &'a [f32],
    /// `dwconv_3.weight` [c,1,7,7] (dilation 3, padding 9), `dwconv_3.bias` [c].
    pub dw3_w: &'a [f32],
    pub dw3_b: &'a [f32],
    /// `norm.weight`, `norm.bias` [c] (LayerNorm over channels, eps 1e-6).
    pub norm_w: &'a [f32],
    pub norm_b: &'a [f32],
    /// `pwconv1.weight` [4c, c], `pwconv1.bias` [4c].
    pub pw1_w: &'a [f32],
    pub pw1_b: &'a [f32],
    /// `pwconv2.weight` [c, 4c], `pwconv2.bias` [c].
    pub pw2_w: &'a [f32],
    pub pw2_b: &'a [f32],
    /// Optional layer scale `gamma` [c].
    pub gamma: Option<&'a [f32]>,
}

/// A FocalNextBlock's weights on the GPU (LayerNorm affine folded into pwconv1, gamma into pwconv2).
pub struct FocalWeights {
    pub c: u32,
    dw: ConvWeights,
    dw3: ConvWeights,
    pw1: ConvWeights,
    pw2: ConvWeights,
}

/// LayerNorm eps of the community FocalNextBlock.
pub const FOCAL_LN_EPS: f32 = 1e-6;

fn want_len(label: &str, name: &str, v: &[f32], n: usize) -> Result<()> {
    if v.len() != n {
        return Err(model_err(label, format!("{name} has {} values, expected {n}", v.len())));
    }
    Ok(())
}

pub fn upload_focal(gpu: &Gpu, label: &str, t: &FocalTensors) -> Result<FocalWeights> {
    let c = t.c as usize;
    if c == 0 {
        return Err(model_err(label, "FocalNextBlock with 0 channels"));
    }
    want_len(label, "norm.weight", t.norm_w, c)?;
    want_len(label, "norm.bias", t.norm_b, c)?;
    want_len(label, "pwconv1.weight", t.pw1_w, 4 * c * c)?;
    want_len(label, "pwconv1.bias", t.pw1_b, 4 * c)?;
    want_len(label, "pwconv2.weight", t.pw2_w, 4 * c * c)?;
    want_len(label, "pwconv2.bias", t.pw2_b, c)?;
    if let Some(g) = t.gamma {
        want_len(label, "gamma", g, c)?;
    }
    let dwp = ConvParams { kh: 7, kw: 7, stride: 1, pad: 3, dilation: 1, groups: t.c, act: Act::None };
    let dw = upload_conv(gpu, &format!("{label}.dwconv"), t.dw_w, t.dw_b, t.c, t.c, dwp)?;
    let dw3 = upload_conv(
        gpu,
        &format!("{label}.dwconv_3"),
        t.dw3_w,
        t.dw3_b,
        t.c,
        t.c,
        ConvParams { pad: 9, dilation: 3, ..dwp },
    )?;
    // Fold the LayerNorm affine into pwconv1 (f64 sums for the bias).
    let mut w1 = vec![0f32; 4 * c * c];
    let mut b1 = vec![0f32; 4 * c];
    for j in 0..4 * c {
        let mut acc = t.pw1_b[j] as f64;
        for i in 0..c {
            w1[j * c + i] = t.pw1_w[j * c + i] * t.norm_w[i];
            acc += t.pw1_w[j * c + i] as f64 * t.norm_b[i] as f64;
        }
        b1[j] = acc as f32;
    }
    let pw = ConvParams { kh: 1, kw: 1, stride: 1, pad: 0, dilation: 1, groups: 1, act: Act::Gelu };
    let pw1 = upload_conv(gpu, &format!("{label}.pwconv1"), &w1, &b1, 4 * t.c, t.c, pw)?;
    // Fold gamma into pwconv2: gamma·(W2·h + b2).
    let (mut w2, mut b2) = (t.pw2_w.to_vec(), t.pw2_b.to_vec());
    if let Some(g) = t.gamma {
        for o in 0..c {
            for v in &mut w2[o * 4 * c..(o + 1) * 4 * c] {
                *v *= g[o];
            }
            b2[o] *= g[o];
        }
    }
    let pw2 =
        upload_conv(gpu, &format!("{label}.pwconv2"), &w2, &b2, t.c, 4 * t.c, ConvParams { act: Act::None, ..pw })?;
    Ok(FocalWeights { c: t.c, dw, dw3, pw1, pw2 })
}

use crate::gpu::shader_types::focal::Params as LnUniform;

/// The whole block including its residual: `y = x + mlp(LN(skip-dw3(skip-dw(x))))`.
/// Allocates its private scratch (2 × [c,h,w] and [4c,h,w]) here, at prepare time.
/// `y` must not overlap `x`.
pub fn focal_next(gpu: &Gpu, label: &str, x: &Tensor, w: &FocalWeights, y: &Tensor) -> Result<Vec<Dispatch>> {
    if x.c() != w.c {
        return Err(model_err(label, format!("input has {} channels, the FocalNextBlock expects {}", x.c(), w.c)));
    }
    check_view(gpu, label, "input", x)?;
    check_shape(gpu, label, "output", y, x.shape)?;
    let [c, h, wd] = x.shape;
    let n = gpu.store_len((c * h * wd) as u64);
    let s1 = Tensor::new(gpu.storage(&format!("{label}.scratch1"), n), 0, x.shape);
    let s2 = Tensor::new(gpu.storage(&format!("{label}.scratch2"), n), 0, x.shape);
    let hid = Tensor::new(gpu.storage(&format!("{label}.hidden"), 4 * n), 0, [4 * c, h, wd]);
    let mut ds = Vec::new();
    ds.extend(conv2d(gpu, &format!("{label}.dwconv"), x, &w.dw, Some(x), &s1)?);
    ds.extend(conv2d(gpu, &format!("{label}.dwconv_3"), &s1, &w.dw3, Some(&s1), &s2)?);
    let plane = h * wd;
    let u = LnUniform { c, plane, x_off: 0, y_off: 0, eps: FOCAL_LN_EPS, ..Default::default() };
    ds.push(
        Kernel::new(gpu, "focal", "ln_channels")
            .label(format!("{label}.norm layernorm_c"))
            .uniform(&u)
            .buffers(&[&s2.buffer, &s1.buffer])
            .groups(groups_1d(plane, 64))
            .cost(5 * (c * plane) as u64, gpu.store_len(2 * (c * plane) as u64))
            .build()?,
    );
    ds.extend(conv2d(gpu, &format!("{label}.pwconv1"), &s1, &w.pw1, None, &hid)?);
    ds.extend(conv2d(gpu, &format!("{label}.pwconv2"), &hid, &w.pw2, Some(x), y)?);
    Ok(ds)
}
