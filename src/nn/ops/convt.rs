//! ConvTranspose2d, kernel 2, stride 2, padding 0 (the Proto upsample).
use super::{bytes_of, check_shape, check_view, make_dispatch, model_err};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Tensor};

/// Transposed-conv weights on the GPU, repacked per block of 4 output channels.
pub struct ConvTWeights {
    pub c_in: u32,
    pub c_out: u32,
    pub(crate) wts: wgpu::Buffer,
    pub(crate) bias: wgpu::Buffer,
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
    Ok(ConvTWeights {
        c_in,
        c_out,
        wts: gpu.storage_init(&format!("{label}.w"), &packed),
        bias: gpu.storage_init(&format!("{label}.b"), &bias),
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
    if x.c() != w.c_in {
        return Err(model_err(label, format!("input has {} channels, the transposed conv expects {}", x.c(), w.c_in)));
    }
    check_view(label, "input", x)?;
    check_shape(label, "output", y, [w.c_out, 2 * x.h(), 2 * x.w()])?;
    let u = ConvTUniform { c_in: w.c_in, h: x.h(), w: x.w(), x_off: x.offset, c_out: w.c_out, y_off: y.offset, _p: [0; 2] };
    let macs = y.len() as u64 * w.c_in as u64;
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
        bytes_of(x.len() as u64 + y.len() as u64 + w.wts.size() / 4),
    )?;
    Ok(vec![d])
}
