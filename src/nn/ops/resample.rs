//! Data-movement ops: max-pool, nearest upsample, copy (`shaders/resample.wgsl`).
use super::{bytes_of, check_shape, check_view, make_dispatch, model_err};
use crate::error::Result;
use crate::gpu::{groups_1d, Dispatch, Gpu, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ResampleUniform {
    c: u32,
    h: u32,
    w: u32,
    x_off: u32,
    oh: u32,
    ow: u32,
    y_off: u32,
    n: u32,
    k: u32,
    stride: u32,
    pad: u32,
    scale: u32,
}

fn uniform(x: &Tensor, y: &Tensor) -> ResampleUniform {
    ResampleUniform {
        c: x.c(),
        h: x.h(),
        w: x.w(),
        x_off: x.offset,
        oh: y.h(),
        ow: y.w(),
        y_off: y.offset,
        n: y.len(),
        k: 1,
        stride: 1,
        pad: 0,
        scale: 1,
    }
}

fn prepare(gpu: &Gpu, label: String, entry: &str, u: ResampleUniform, x: &Tensor, y: &Tensor, flops: u64) -> Result<Vec<Dispatch>> {
    let bytes = bytes_of(x.len() as u64 + y.len() as u64);
    // copy is flat; maxpool and upsample take a (column, row, channel) grid
    let groups = match entry {
        "copy" => groups_1d(y.len(), 256),
        "upsample2x_quad" => [(x.w() / 4).div_ceil(256), x.h(), x.c()],
        _ => [y.w().div_ceil(256), y.h(), y.c()],
    };
    let d = make_dispatch(gpu, label, "resample", entry, &u, &[&x.buffer, &y.buffer], groups, flops, bytes)?;
    Ok(vec![d])
}

/// Max-pool with a `k`×`k` window (PyTorch `MaxPool2d`, padding acts as -inf, floor mode).
pub fn maxpool(gpu: &Gpu, label: &str, x: &Tensor, k: u32, stride: u32, pad: u32, y: &Tensor) -> Result<Vec<Dispatch>> {
    if k == 0 || stride == 0 || pad * 2 > k {
        return Err(model_err(label, format!("maxpool needs k > 0, stride > 0, pad <= k/2 (got k {k}, stride {stride}, pad {pad})")));
    }
    check_view(label, "input", x)?;
    let (hp, wp) = (x.h() + 2 * pad, x.w() + 2 * pad);
    if hp < k || wp < k {
        return Err(model_err(label, format!("input {}x{} is smaller than the {k}x{k} window", x.h(), x.w())));
    }
    let (oh, ow) = ((hp - k) / stride + 1, (wp - k) / stride + 1);
    check_shape(label, "output", y, [x.c(), oh, ow])?;
    let mut u = uniform(x, y);
    u.k = k;
    u.stride = stride;
    u.pad = pad;
    prepare(gpu, format!("{label} maxpool{k}"), "maxpool", u, x, y, y.len() as u64 * (k * k) as u64)
}

/// Nearest-neighbour upsample by an integer `scale` (`nn.Upsample(scale_factor, 'nearest')`).
pub fn upsample_nearest(gpu: &Gpu, label: &str, x: &Tensor, scale: u32, y: &Tensor) -> Result<Vec<Dispatch>> {
    if scale == 0 {
        return Err(model_err(label, "upsample scale must be positive"));
    }
    check_view(label, "input", x)?;
    check_shape(label, "output", y, [x.c(), x.h() * scale, x.w() * scale])?;
    let mut u = uniform(x, y);
    u.scale = scale;
    let quads = scale == 2 && x.w() % 4 == 0 && x.offset % 4 == 0 && y.offset % 4 == 0;
    let entry = if quads { "upsample2x_quad" } else { "upsample_nearest" };
    let tag = if quads { "q" } else { "" };
    prepare(gpu, format!("{label} upsample{scale}x{tag}"), entry, u, x, y, 0)
}

/// Copy `x` into `y` (same shape; either may be a channel slice).
pub fn copy(gpu: &Gpu, label: &str, x: &Tensor, y: &Tensor) -> Result<Vec<Dispatch>> {
    check_view(label, "input", x)?;
    check_shape(label, "output", y, x.shape)?;
    prepare(gpu, format!("{label} copy"), "copy", uniform(x, y), x, y, 0)
}
