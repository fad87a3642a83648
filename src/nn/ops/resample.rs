//! Data-movement ops: max-pool, nearest upsample, copy (`shaders/resample.wgsl`).
use super::{check_shape, check_shape_in, check_view, check_view_in, model_err};
use crate::error::Result;
use crate::gpu::{groups_1d, Dispatch, Gpu, Kernel, KernelTable, Tensor};

use crate::gpu::shader_types::resample::{self, Params as ResampleUniform};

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

/// The dispatch of `entry` over `x` and `y`; the caller adds its label (and overrides).
fn kernel<'a>(
    gpu: &'a Gpu,
    entry: &'a str,
    u: &ResampleUniform,
    x: &'a Tensor,
    y: &'a Tensor,
    flops: u64,
) -> Kernel<'a> {
    let bytes = gpu.store_len(x.len() as u64 + y.len() as u64);
    // The copy and the quad kernels are flat over `u.n` items; the per-element maxpool and
    // upsample take a (column, row, channel) grid.
    let groups = match entry {
        "copy" | "narrow" | "widen" | "upsample2x_quad" | "maxpool_quad" => groups_1d(u.n, 256),
        _ => [y.w().div_ceil(256), y.h(), y.c()],
    };
    Kernel::new(gpu, "resample", entry)
        .uniform(u)
        .bindings(&[(1, &x.buffer), (2, &y.buffer)])
        .groups(groups)
        .cost(flops, bytes)
}

/// Whether the quad kernels (lavapipe's table only) run these views: both start on a quad and
/// the rows are whole quads.
fn quad_rows(gpu: &Gpu, x: &Tensor, y: &Tensor) -> bool {
    gpu.kernel_table() == KernelTable::Lavapipe
        && x.w().is_multiple_of(4)
        && x.offset.is_multiple_of(4)
        && y.offset.is_multiple_of(4)
}

/// Max-pool with a `k`×`k` window (PyTorch `MaxPool2d`, padding acts as -inf, floor mode).
pub fn maxpool(gpu: &Gpu, label: &str, x: &Tensor, k: u32, stride: u32, pad: u32, y: &Tensor) -> Result<Vec<Dispatch>> {
    if k == 0 || stride == 0 || pad * 2 > k {
        return Err(model_err(
            label,
            format!("maxpool needs k > 0, stride > 0, pad <= k/2 (got k {k}, stride {stride}, pad {pad})"),
        ));
    }
    check_view(gpu, label, "input", x)?;
    let (hp, wp) = (x.h() + 2 * pad, x.w() + 2 * pad);
    if hp < k || wp < k {
        return Err(model_err(label, format!("input {}x{} is smaller than the {k}x{k} window", x.h(), x.w())));
    }
    let (oh, ow) = ((hp - k) / stride + 1, (wp - k) / stride + 1);
    check_shape(gpu, label, "output", y, [x.c(), oh, ow])?;
    let mut u = uniform(x, y);
    u.k = k;
    u.stride = stride;
    u.pad = pad;
    let flops = y.len() as u64 * (k * k) as u64;
    // SPPF's pools (k 5, stride 1, pad 2) on rows of whole quads: the quad kernel
    if stride == 1 && k % 2 == 1 && k <= 9 && pad == k / 2 && quad_rows(gpu, x, y) {
        u.n = y.len() / 4;
        let d = kernel(gpu, "maxpool_quad", &u, x, y, flops)
            .label(format!("{label} maxpool{k}q"))
            .overrides(&resample::Overrides { pool_k: Some(k) });
        return Ok(vec![d.build()?]);
    }
    Ok(vec![kernel(gpu, "maxpool", &u, x, y, flops).label(format!("{label} maxpool{k}")).build()?])
}

/// Nearest-neighbour upsample by an integer `scale` (`nn.Upsample(scale_factor, 'nearest')`).
pub fn upsample_nearest(gpu: &Gpu, label: &str, x: &Tensor, scale: u32, y: &Tensor) -> Result<Vec<Dispatch>> {
    if scale == 0 {
        return Err(model_err(label, "upsample scale must be positive"));
    }
    check_view(gpu, label, "input", x)?;
    check_shape(gpu, label, "output", y, [x.c(), x.h() * scale, x.w() * scale])?;
    let mut u = uniform(x, y);
    u.scale = scale;
    if scale == 2 && quad_rows(gpu, x, y) {
        u.n = x.len() / 4;
        return Ok(vec![kernel(gpu, "upsample2x_quad", &u, x, y, 0)
            .label(format!("{label} upsample{scale}xq"))
            .build()?]);
    }
    Ok(vec![kernel(gpu, "upsample_nearest", &u, x, y, 0).label(format!("{label} upsample{scale}x")).build()?])
}

/// Copy `x` into `y` (same shape; either may be a channel slice).
pub fn copy(gpu: &Gpu, label: &str, x: &Tensor, y: &Tensor) -> Result<Vec<Dispatch>> {
    check_view(gpu, label, "input", x)?;
    check_shape(gpu, label, "output", y, x.shape)?;
    Ok(vec![kernel(gpu, "copy", &uniform(x, y), x, y, 0).label(format!("{label} copy")).build()?])
}

/// Between the f32 boundary of the network and its stored activations: `narrow` an f32 `x`
/// into stored `y`, or `widen` a stored `x` into an f32 `y` (same shape).
pub fn convert_precision(gpu: &Gpu, label: &str, x: &Tensor, y: &Tensor, narrow: bool) -> Result<Vec<Dispatch>> {
    // the f32 side is 4-byte elements, the other the storage precision
    let (xb, yb) = if narrow { (4, gpu.precision().bytes()) } else { (gpu.precision().bytes(), 4) };
    check_view_in(label, "input", x, xb)?;
    check_shape_in(label, "output", y, x.shape, yb)?;
    let entry = if narrow { "narrow" } else { "widen" };
    Ok(vec![kernel(gpu, entry, &uniform(x, y), x, y, 0).label(format!("{label} {entry}")).build()?])
}
