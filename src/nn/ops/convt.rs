//! ConvTranspose2d, kernel 2, stride 2, padding 0 (the Proto upsample).
use super::conv::{octet_kernel_for, workgroup_size_for, ConvShape, QuadUniform};
use super::{bytes_of, check_shape, check_view, make_dispatch, make_dispatch_full, model_err, ConvPath};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Tensor};

/// Transposed-conv weights on the GPU, repacked per block of 4 output channels.
pub struct ConvTWeights {
    pub c_in: u32,
    pub c_out: u32,
    pub(crate) wts: wgpu::Buffer,
    pub(crate) bias: wgpu::Buffer,
    /// On devices with 64-bit shader integers only, the bias of `convt2x2o` (conv_oct.wgsl),
    /// which runs the transposed conv as a 1x1 conv with 16 channels per block of 4 output
    /// channels: the bias repeated per tap, `[ceil(c_out/4)][tap][4]`. (Its weights are `wts`:
    /// `[ceil(c_out/4)][c_in][tap = 2 ky + kx][4]` is also the row-octet 1x1 layout at CB = 4.)
    pub(crate) bias_per_tap: Option<wgpu::Buffer>,
}

/// Upload PyTorch-layout weights `w` `[c_in, c_out, 2, 2]` and bias `b` `[c_out]`.
pub fn upload_convt2x2(gpu: &Gpu, label: &str, w: &[f32], b: &[f32], c_in: u32, c_out: u32) -> Result<ConvTWeights> {
    let (ci_n, co_n) = (c_in as usize, c_out as usize);
    if w.len() != ci_n * co_n * 4 {
        return Err(model_err(label, format!("weight has {} values, expected {} = [{c_in}, {c_out}, 2, 2]", w.len(), ci_n * co_n * 4)));
    }
    if b.len() != co_n {
        return Err(model_err(label, format!("bias has {} values, expected {c_out}", b.len())));
    }
    let ncob = co_n.div_ceil(4);
    let mut packed = vec![0f32; ncob * ci_n * 16];
    for ci in 0..ci_n {
        for co in 0..co_n {
            for k in 0..4 {
                packed[((co / 4 * ci_n + ci) * 4 + k) * 4 + co % 4] = w[(ci * co_n + co) * 4 + k];
            }
        }
    }
    let mut bias = vec![0f32; ncob * 4];
    bias[..co_n].copy_from_slice(b);
    let bias_per_tap = gpu.has_int64().then(|| {
        let mut b16 = vec![0f32; ncob * 16];
        for cob in 0..ncob {
            for tap in 0..4 {
                b16[(cob * 4 + tap) * 4..][..4].copy_from_slice(&bias[cob * 4..][..4]);
            }
        }
        gpu.storage_init(&format!("{label}.b4"), &b16)
    });
    Ok(ConvTWeights {
        c_in,
        c_out,
        wts: gpu.storage_init(&format!("{label}.w"), &packed),
        bias: gpu.storage_init(&format!("{label}.b"), &bias),
        bias_per_tap,
    })
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ConvTUniform {
    c_in: u32,
    h: u32,
    w: u32,
    x_off: u32,
    c_out: u32,
    y_off: u32,
    _p: [u32; 2],
}

/// `y[co, 2i+ky, 2j+kx] = b[co] + sum_ci x[ci, i, j] W[ci, co, ky, kx]`; `y` is `[c_out, 2h, 2w]`.
pub fn conv_transpose2x2(gpu: &Gpu, label: &str, x: &Tensor, w: &ConvTWeights, y: &Tensor) -> Result<Vec<Dispatch>> {
    conv_transpose2x2_path(gpu, label, x, w, y, ConvPath::Auto)
}

/// [`conv_transpose2x2`] with a choice of kernel: [`ConvPath::Auto`] takes `convt2x2o`
/// (conv_oct.wgsl) where the device has 64-bit shader integers and the layout allows it (input
/// planes of a multiple of 8 pixels at octet offsets, a multiple of 4 input channels, an octet
/// output offset), else `convt2x2q` on rows of whole quads, else the per-pixel `convt2x2`;
/// every other path never takes `convt2x2o`.
pub fn conv_transpose2x2_path(gpu: &Gpu, label: &str, x: &Tensor, w: &ConvTWeights, y: &Tensor, path: ConvPath) -> Result<Vec<Dispatch>> {
    if x.c() != w.c_in {
        return Err(model_err(label, format!("input has {} channels, the transposed conv expects {}", x.c(), w.c_in)));
    }
    check_view(label, "input", x)?;
    check_shape(label, "output", y, [w.c_out, 2 * x.h(), 2 * x.w()])?;
    let u = ConvTUniform { c_in: w.c_in, h: x.h(), w: x.w(), x_off: x.offset, c_out: w.c_out, y_off: y.offset, _p: [0; 2] };
    let macs = y.len() as u64 * w.c_in as u64;
    let bytes = bytes_of(x.len() as u64 + y.len() as u64 + w.wts.size() / 4);
    // conv1x1o's input layout (octet_kernel_for), whole-quad rows for the epilogue's
    // row split, and octet output stores
    let octets = octet_kernel_for("conv1x1q", w.c_in, x.h(), x.w(), x.offset).is_some() && x.w() % 4 == 0 && y.offset % 8 == 0;
    if let (ConvPath::Auto, true, Some(bias)) = (path, octets, &w.bias_per_tap) {
        // conv1x1o's work split: QN = 8 input quads x 4 blocks (the 4 taps of 4 channels)
        let qn = 8;
        let n_inv = (x.plane() / 4).div_ceil(qn);
        let n_cb = w.c_out.div_ceil(4);
        let shape = ConvShape { c_in: w.c_in, h: x.h(), w: x.w(), x_off: x.offset, c_out: w.c_out, oh: y.h(), ow: y.w(), y_off: y.offset };
        let u = QuadUniform { shape, segs: 1, n_inv, r_off: 0, n_cb, cin_pg: w.c_in, cout_pg: w.c_out, _p: [0; 2] };
        let wg = workgroup_size_for(n_inv * n_cb);
        let consts = [("QN", qn as f64), ("CB", 4.0), ("WG", wg as f64)];
        let d = make_dispatch_full(
            gpu,
            format!("{label} convt2x2o"),
            "conv_oct",
            "convt2x2o",
            &consts,
            &u,
            &[(1, &w.wts), (2, bias), (3, &x.buffer), (7, &y.buffer)],
            [(n_inv * n_cb).div_ceil(wg), 1, 1],
            2 * macs,
            bytes,
        )?;
        return Ok(vec![d]);
    }
    // The row-quad kernel wherever the input rows are whole quads (convt.wgsl).
    let quads = x.w() % 4 == 0 && x.offset % 4 == 0 && y.offset % 4 == 0;
    let (entry, gx) = if quads { ("convt2x2q", (x.plane() / 4).div_ceil(2).div_ceil(64)) } else { ("convt2x2", x.plane().div_ceil(64)) };
    let d = make_dispatch(
        gpu,
        format!("{label} {entry}"),
        "convt",
        entry,
        &u,
        &[&w.wts, &w.bias, &x.buffer, &y.buffer],
        [gx, w.c_out.div_ceil(4), 1],
        2 * macs,
        bytes,
    )?;
    Ok(vec![d])
}
