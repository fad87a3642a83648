//! ConvTranspose2d, kernel 2, stride 2, padding 0 (the Proto upsample). Three kernels, tried in
//! the order of [`CONVT_KERNELS`]: [`ConvTRowOctet`] (`convt2x2o` in conv_oct.wgsl),
//! [`ConvTRowQuad`] (`convt2x2q`) and [`ConvTPixel`] (`convt2x2`, convt.wgsl).
use super::conv::{octet_plane, ConvShape, QuadUniform, ROW_WORKGROUP_SIZE};
use super::{check_shape, check_view, model_err};
use crate::error::Result;
use crate::gpu::shader_types::include::quad_acc;
use crate::gpu::{Dispatch, Gpu, Kernel, KernelTable, Tensor};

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
        return Err(model_err(
            label,
            format!("weight has {} values, expected {} = [{c_in}, {c_out}, 2, 2]", w.len(), ci_n * co_n * 4),
        ));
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

use crate::gpu::shader_types::convt::Params as ConvTUniform;

/// One transposed conv to prepare, checked: `y` is `[c_out, 2h, 2w]` for an input `x` of `h`x`w`.
pub struct ConvTProblem<'a> {
    pub label: &'a str,
    pub x: &'a Tensor,
    pub w: &'a ConvTWeights,
    pub y: &'a Tensor,
}

impl ConvTProblem<'_> {
    fn macs(&self) -> u64 {
        self.y.len() as u64 * self.w.c_in as u64
    }

    fn bytes(&self, gpu: &Gpu) -> u64 {
        gpu.store_len(self.x.len() as u64 + self.y.len() as u64) + self.w.wts.size()
    }
}

/// A transposed-conv kernel: which problems it runs, and how.
pub trait ConvTKernel: Sync {
    fn name(&self) -> &'static str;
    fn supports(&self, problem: &ConvTProblem) -> bool;
    fn prepare(&self, gpu: &Gpu, problem: &ConvTProblem) -> Result<Vec<Dispatch>>;
}

/// Fastest first; [`ConvTPixel`] runs anything.
pub const CONVT_KERNELS: &[&dyn ConvTKernel] = &[&ConvTRowOctet, &ConvTRowQuad, &ConvTPixel];

/// The gpu table's transposed conv: one output patch per invocation, in either precision.
pub const GPU_CONVT_KERNELS: &[&dyn ConvTKernel] = &[&ConvTPixel];

/// The table of transposed-conv kernels this device runs.
pub fn convt_kernels_for(gpu: &Gpu) -> &'static [&'static dyn ConvTKernel] {
    match gpu.kernel_table() {
        KernelTable::Lavapipe => CONVT_KERNELS,
        KernelTable::Gpu => GPU_CONVT_KERNELS,
    }
}

/// `y[co, 2i+ky, 2j+kx] = b[co] + sum_ci x[ci, i, j] W[ci, co, ky, kx]`; `y` is `[c_out, 2h, 2w]`.
pub fn conv_transpose2x2(gpu: &Gpu, label: &str, x: &Tensor, w: &ConvTWeights, y: &Tensor) -> Result<Vec<Dispatch>> {
    conv_transpose2x2_with(gpu, label, x, w, y, convt_kernels_for(gpu))
}

/// [`conv_transpose2x2`] with the first kernel of `kernels` that supports the problem.
pub fn conv_transpose2x2_with(
    gpu: &Gpu,
    label: &str,
    x: &Tensor,
    w: &ConvTWeights,
    y: &Tensor,
    kernels: &[&dyn ConvTKernel],
) -> Result<Vec<Dispatch>> {
    if x.c() != w.c_in {
        return Err(model_err(label, format!("input has {} channels, the transposed conv expects {}", x.c(), w.c_in)));
    }
    check_view(gpu, label, "input", x)?;
    check_shape(gpu, label, "output", y, [w.c_out, 2 * x.h(), 2 * x.w()])?;
    let problem = ConvTProblem { label, x, w, y };
    let kernel = kernels
        .iter()
        .find(|k| k.supports(&problem))
        .ok_or_else(|| model_err(label, "no kernel of the given table runs this transposed conv"))?;
    kernel.prepare(gpu, &problem)
}

/// `convt2x2o`: the transposed conv as conv1x1o's work split (its packed weights are the
/// row-octet 1x1 layout at 16 channels per group: 4 taps of 4 channels); the epilogue
/// interleaves the four taps into 2x2 output patches. Needs the per-tap bias, uploaded only on
/// devices with 64-bit shader integers, conv1x1o's input layout, rows of whole quads and an
/// octet output offset.
pub struct ConvTRowOctet;

impl ConvTKernel for ConvTRowOctet {
    fn name(&self) -> &'static str {
        "convt_row_octet"
    }

    fn supports(&self, p: &ConvTProblem) -> bool {
        let (x, y) = (p.x, p.y);
        p.w.bias_per_tap.is_some()
            && octet_plane(p.w.c_in, x.h(), x.w(), x.offset)
            && x.w() % 4 == 0
            && y.offset % 8 == 0
    }

    fn prepare(&self, gpu: &Gpu, p: &ConvTProblem) -> Result<Vec<Dispatch>> {
        let (x, w, y) = (p.x, p.w, p.y);
        let bias = w.bias_per_tap.as_ref().expect("supports() checked the bias");
        // conv1x1o's work split: QN = 8 input quads x 4 blocks (the 4 taps of 4 channels)
        let qn = 8;
        let n_inv = (x.plane() / 4).div_ceil(qn);
        let n_cb = w.c_out.div_ceil(4);
        let shape = ConvShape {
            c_in: w.c_in,
            h: x.h(),
            w: x.w(),
            x_off: x.offset,
            c_out: w.c_out,
            oh: y.h(),
            ow: y.w(),
            y_off: y.offset,
        };
        let u = QuadUniform {
            shape,
            segs: 1,
            n_inv,
            r_off: 0,
            n_cb,
            cin_pg: w.c_in,
            cout_pg: w.c_out,
            ..Default::default()
        };
        let wg = ROW_WORKGROUP_SIZE;
        let consts = quad_acc::Overrides { qn: Some(qn), cb: Some(4), wg: Some(wg), ..Default::default() };
        let d = Kernel::new(gpu, "conv_oct", "convt2x2o")
            .label(format!("{} convt2x2o", p.label))
            .overrides(&consts)
            .uniform(&u)
            .bind(1, &w.wts)
            .bind(2, bias)
            .bind(3, &x.buffer)
            .bind(7, &y.buffer)
            .groups([(n_inv * n_cb).div_ceil(wg), 1, 1])
            .cost(2 * p.macs(), p.bytes(gpu))
            .build()?;
        Ok(vec![d])
    }
}

/// `convt2x2q`: two input quads of a row per invocation, wherever rows are whole quads.
pub struct ConvTRowQuad;

impl ConvTKernel for ConvTRowQuad {
    fn name(&self) -> &'static str {
        "convt_row_quad"
    }

    fn supports(&self, p: &ConvTProblem) -> bool {
        p.x.w().is_multiple_of(4) && p.x.offset.is_multiple_of(4) && p.y.offset.is_multiple_of(4)
    }

    fn prepare(&self, gpu: &Gpu, p: &ConvTProblem) -> Result<Vec<Dispatch>> {
        pixel_kernel(gpu, p, "convt2x2q", (p.x.plane() / 4).div_ceil(2).div_ceil(64))
    }
}

/// `convt2x2`: one input pixel per invocation.
pub struct ConvTPixel;

impl ConvTKernel for ConvTPixel {
    fn name(&self) -> &'static str {
        "convt_pixel"
    }

    fn supports(&self, _p: &ConvTProblem) -> bool {
        true
    }

    fn prepare(&self, gpu: &Gpu, p: &ConvTProblem) -> Result<Vec<Dispatch>> {
        pixel_kernel(gpu, p, "convt2x2", p.x.plane().div_ceil(64))
    }
}

/// The dispatch of the two convt.wgsl kernels, which share their uniform and bindings.
fn pixel_kernel(gpu: &Gpu, p: &ConvTProblem, entry: &str, gx: u32) -> Result<Vec<Dispatch>> {
    let (x, w, y) = (p.x, p.w, p.y);
    let u = ConvTUniform {
        c_in: w.c_in,
        h: x.h(),
        w: x.w(),
        x_off: x.offset,
        c_out: w.c_out,
        y_off: y.offset,
        ..Default::default()
    };
    let d = Kernel::new(gpu, "convt", entry)
        .label(format!("{} {entry}", p.label))
        .uniform(&u)
        .buffers(&[&w.wts, &w.bias, &x.buffer, &y.buffer])
        .groups([gx, w.c_out.div_ceil(4), 1])
        .cost(2 * p.macs(), p.bytes(gpu))
        .build()?;
    Ok(vec![d])
}
