//! 2-D convolution with a fused epilogue (bias, activation, residual, slice write).
//!
//! Kernel families are types, one file each: [`RowOctet`] (`conv_oct.wgsl`), [`RowQuad`]
//! (`conv_quad.wgsl`), [`DepthwiseRowQuad`] and [`Depthwise`] (`dwconv.wgsl`), [`Tiled`]
//! (`conv_tiled.wgsl`), [`Gemm`] (`conv_gemm.wgsl`) and [`General`] (`conv.wgsl`). Each says
//! whether it can run a [`ConvProblem`] and prepares its dispatches; [`conv2d`] runs the first
//! family of the device's ordered table ([`conv_kernels_for`]: [`CONV_KERNELS`] on lavapipe,
//! [`GPU_CONV_KERNELS`] on GPUs) that accepts the problem. A new family is one file with a type
//! implementing [`ConvKernel`] and one line in a table.
mod depthwise;
mod gemm;
mod general;
mod row;
mod row_octet;
mod row_quad;
mod tiled;

pub use depthwise::{Depthwise, DepthwiseRowQuad};
pub use gemm::Gemm;
pub use general::General;
pub(super) use row::{QuadUniform, ROW_WORKGROUP_SIZE};
pub(super) use row_octet::octet_plane;
pub use row_octet::RowOctet;
pub use row_quad::RowQuad;
pub use tiled::Tiled;

use super::{check_shape_in, check_view_in, model_err, ConvParams};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, KernelTable, Precision, Tensor};

/// Conv weights on the GPU, repacked into blocks of 4 output channels (see `shaders/conv.wgsl`).
/// On the lavapipe kernel table everything is f32; on the gpu table `wts` and `gemm` are in the
/// storage precision ([`Gpu::precision`]) and the lavapipe-only layouts are not uploaded.
pub struct ConvWeights {
    pub c_out: u32,
    pub c_in: u32,
    pub params: ConvParams,
    /// The storage precision of the device the weights were uploaded for: that of the
    /// activations the conv reads and writes.
    pub(crate) precision: Precision,
    /// `[ceil(c_out/4)][c_in/groups][kh][kw]` vec4 over 4 output channels.
    pub(crate) wts: wgpu::Buffer,
    /// The gpu table only, convs [`Gemm`] takes: `[groups][K padded to 16][cout_pg padded to
    /// 64]`, K = (c_in/groups)·kh·kw in OIHW order (`conv_gemm.wgsl`).
    pub(crate) gemm: Option<wgpu::Buffer>,
    /// `[ceil(c_out/4)]` vec4.
    pub(crate) bias: wgpu::Buffer,
    /// Depthwise kernels up to 8 wide only: `[c][kh][8]` (taps padded to 8), the rows the
    /// row-quad depthwise kernel reads as two vec4 (`dwconv.wgsl`, `dwconv_q`).
    pub(crate) dw_rows: Option<wgpu::Buffer>,
    /// Dense 1x1 and 3x3 kernels on devices with 64-bit shader integers only:
    /// `[ceil(c_out/4CB)][c_in][kh][kw][4 CB]` with CB = [`blocks_per_invocation`], the channel
    /// groups the row-octet kernels (`conv_oct.wgsl`) read one tap of as CB / 2 octets. (The
    /// packed `wts` stay for the other kernels: widths off the quad grid, tables without [`RowOctet`].)
    pub(crate) grouped: Option<wgpu::Buffer>,
}

/// Upload OIHW weights `w` `[c_out, c_in/groups, kh, kw]` (BatchNorm already folded) and bias `b`.
pub fn upload_conv(
    gpu: &Gpu,
    label: &str,
    w: &[f32],
    b: &[f32],
    c_out: u32,
    c_in: u32,
    p: ConvParams,
) -> Result<ConvWeights> {
    if p.kh == 0 || p.kw == 0 || p.stride == 0 || p.dilation == 0 || p.groups == 0 {
        return Err(model_err(label, format!("conv parameters must be positive: {p:?}")));
    }
    if !c_in.is_multiple_of(p.groups) || !c_out.is_multiple_of(p.groups) {
        return Err(model_err(label, format!("c_in {c_in} and c_out {c_out} must both divide by groups {}", p.groups)));
    }
    let cin_pg = c_in / p.groups;
    let k = (p.kh * p.kw) as usize;
    let want = c_out as usize * cin_pg as usize * k;
    if w.len() != want {
        return Err(model_err(
            label,
            format!("weight has {} values, expected {want} = [{c_out}, {cin_pg}, {}, {}]", w.len(), p.kh, p.kw),
        ));
    }
    if b.len() != c_out as usize {
        return Err(model_err(label, format!("bias has {} values, expected {c_out}", b.len())));
    }
    // Blocks of 4 channels, padded to a multiple of 4 blocks: the tiled kernels take 8
    // channels at once, the row-quad kernels 8 or 16.
    let ncob = c_out.div_ceil(16) as usize * 4;
    let packed = channel_groups(w, c_out, cin_pg, k, 4, ncob * 4);
    let mut bias = vec![0f32; ncob * 4];
    bias[..c_out as usize].copy_from_slice(b);
    let bias = gpu.storage_init(&format!("{label}.b"), &bias);
    if gpu.kernel_table() == KernelTable::Gpu {
        // The gpu table's families (GPU_CONV_KERNELS) read `wts` (general, depthwise) and the
        // GEMM layout, in the storage precision; the bias stays f32.
        let gemm = gemm::takes(c_out, c_in, &p)
            .then(|| gpu.storage_store(&format!("{label}.wgemm"), &gemm::gemm_layout(w, c_out, c_in, &p)));
        let wts = gpu.storage_store(&format!("{label}.w"), &packed);
        let precision = gpu.precision();
        return Ok(ConvWeights { c_out, c_in, params: p, precision, wts, gemm, bias, dw_rows: None, grouped: None });
    }
    let depthwise = p.groups == c_in && p.groups == c_out;
    let dw_rows = (depthwise && p.kw <= 8).then(|| {
        let (kh, kw) = (p.kh as usize, p.kw as usize);
        let mut rows = vec![0f32; c_out as usize * kh * 8];
        for c in 0..c_out as usize {
            for ky in 0..kh {
                rows[(c * kh + ky) * 8..][..kw].copy_from_slice(&w[(c * kh + ky) * kw..][..kw]);
            }
        }
        gpu.storage_init(&format!("{label}.wrows"), &rows)
    });
    // the row-octet kernels: dense 1x1 and 3x3, and grouped 3x3 (EMA) with whole channel
    // groups per invocation
    let dense_row = p.groups == 1 && p.dilation == 1 && p.kh == p.kw && (p.kh == 1 || p.kh == 3);
    let grouped_row = p.groups > 1 && !depthwise && p.dilation == 1 && p.kh == 3 && p.kw == 3;
    let row_cb = row_blocks(c_out, p.groups).filter(|_| (dense_row || grouped_row) && gpu.has_int64());
    let grouped = row_cb.map(|cb| {
        let g = 4 * cb as usize;
        let out = channel_groups(w, c_out, cin_pg, k, g, (c_out as usize).div_ceil(g) * g);
        gpu.storage_init(&format!("{label}.wg"), &out)
    });
    Ok(ConvWeights {
        c_out,
        c_in,
        params: p,
        precision: Precision::F32,
        wts: gpu.storage_init(&format!("{label}.w"), &packed),
        gemm: None,
        bias,
        dw_rows,
        grouped,
    })
}

/// OIHW weights `w` (`[c_out][cin_pg][k]`, k taps) regrouped as `[c_pad / g][cin_pg][k][g]`:
/// groups of `g` output channels innermost, zero for the channels from `c_out` up to `c_pad`.
/// With g = 4 the packed layout of every conv kernel (blocks of 4 channels read as one vec4),
/// with g = 4 CB the grouped layout of the row-octet kernels.
fn channel_groups(w: &[f32], c_out: u32, cin_pg: u32, k: usize, g: usize, c_pad: usize) -> Vec<f32> {
    let cin_pg = cin_pg as usize;
    let mut out = vec![0f32; c_pad * cin_pg * k];
    for co in 0..c_out as usize {
        for ci in 0..cin_pg {
            for kk in 0..k {
                out[(((co / g) * cin_pg + ci) * k + kk) * g + co % g] = w[(co * cin_pg + ci) * k + kk];
            }
        }
    }
    out
}

pub(super) use crate::gpu::shader_types::include::conv_shape::ConvShape;

impl ConvShape {
    pub(super) fn new(x: &Tensor, w: &ConvWeights, y: &Tensor, (oh, ow): (u32, u32)) -> ConvShape {
        ConvShape { c_in: w.c_in, h: x.h(), w: x.w(), x_off: x.offset, c_out: w.c_out, oh, ow, y_off: y.offset }
    }
}

/// One convolution to prepare: the operands, checked against each other, and what every kernel
/// family needs to know about them.
pub struct ConvProblem<'a> {
    pub label: &'a str,
    pub x: &'a Tensor,
    pub w: &'a ConvWeights,
    pub residual: Option<&'a Tensor>,
    pub y: &'a Tensor,
    /// Output height and width.
    pub oh: u32,
    pub ow: u32,
}

impl<'a> ConvProblem<'a> {
    /// Checks the shapes and views: the input's channels, the window against the input, the
    /// output's and the residual's shapes.
    pub fn new(
        label: &'a str,
        x: &'a Tensor,
        w: &'a ConvWeights,
        residual: Option<&'a Tensor>,
        y: &'a Tensor,
    ) -> Result<Self> {
        let p = w.params;
        if x.c() != w.c_in {
            return Err(model_err(label, format!("input has {} channels, the conv expects {}", x.c(), w.c_in)));
        }
        // views count elements of the storage precision
        let eb = w.precision.bytes();
        check_view_in(label, "input", x, eb)?;
        let (oh, ow) = p.out_size(x.h(), x.w()).ok_or_else(|| {
            model_err(label, format!("input {}x{} is smaller than the {}x{} window", x.h(), x.w(), p.kh, p.kw))
        })?;
        check_shape_in(label, "output", y, [w.c_out, oh, ow], eb)?;
        if let Some(r) = residual {
            check_shape_in(label, "residual", r, [w.c_out, oh, ow], eb)?;
        }
        Ok(ConvProblem { label, x, w, residual, y, oh, ow })
    }

    fn params(&self) -> &ConvParams {
        &self.w.params
    }

    /// Every view starts on a quad (a multiple of 4 elements): what the row kernels load.
    fn quad_aligned(&self) -> bool {
        self.x.offset.is_multiple_of(4)
            && self.y.offset.is_multiple_of(4)
            && self.residual.is_none_or(|r| r.offset % 4 == 0)
    }

    /// One group, no dilation: the dense kernels.
    fn dense(&self) -> bool {
        let p = self.params();
        p.groups == 1 && p.dilation == 1
    }

    /// groups == c_in == c_out.
    fn depthwise(&self) -> bool {
        let p = self.params();
        p.groups > 1 && p.groups == self.w.c_in && p.groups == self.w.c_out
    }

    /// The residual's buffer, or the output's where there is none (bound, never read).
    fn residual_buffer(&self) -> &wgpu::Buffer {
        self.residual.map_or(&self.y.buffer, |r| &r.buffer)
    }

    /// Multiply-adds of the whole conv, for the profiler's GFLOP/s.
    fn macs(&self) -> u64 {
        let p = self.params();
        self.w.c_out as u64 * self.oh as u64 * self.ow as u64 * (self.w.c_in / p.groups * p.kh * p.kw) as u64
    }

    /// Bytes moved (input, the packed weights the family reads, output, residual), for the
    /// profiler: activations in the storage precision.
    fn store_bytes(&self, gpu: &Gpu, weights: &wgpu::Buffer) -> u64 {
        let outputs = self.y.len() as u64 * (1 + self.residual.is_some() as u64);
        gpu.store_len(self.x.len() as u64 + outputs) + weights.size()
    }

    fn shape(&self) -> ConvShape {
        ConvShape::new(self.x, self.w, self.y, (self.oh, self.ow))
    }
}

/// A convolution kernel family: which problems it runs, and how.
pub trait ConvKernel: Sync {
    /// The family's name (`row_octet`, `row_quad`, ...), for tables chosen by name.
    fn name(&self) -> &'static str;
    /// Whether this family runs `problem` on this device (its weights layout uploaded, its shape
    /// and alignment conditions met).
    fn supports(&self, problem: &ConvProblem) -> bool;
    /// The dispatches of `problem`; called only where [`ConvKernel::supports`] holds.
    fn prepare(&self, gpu: &Gpu, problem: &ConvProblem) -> Result<Vec<Dispatch>>;
}

/// Every family, fastest first: the order [`conv2d`] tries them in. [`General`] runs anything.
pub const CONV_KERNELS: &[&dyn ConvKernel] = &[&RowOctet, &RowQuad, &DepthwiseRowQuad, &Depthwise, &Tiled, &General];

/// The gpu kernel table's families ([`KernelTable::Gpu`]): implicit GEMM for every conv it
/// takes, the staged depthwise kernel, and the general kernel for the rest (depthwise at
/// stride 2 or with a larger halo, grouped convs of fewer than 4 channels per group). Each runs
/// in both storage precisions.
pub const GPU_CONV_KERNELS: &[&dyn ConvKernel] = &[&Gemm, &Depthwise, &General];

/// The ordered table for this device: [`GPU_CONV_KERNELS`] on the gpu kernel table,
/// [`CONV_KERNELS`] otherwise (the row-octet family needs 64-bit shader integers and finds its
/// weights uploaded only where the device has them).
pub fn conv_kernels_for(gpu: &Gpu) -> &'static [&'static dyn ConvKernel] {
    match gpu.kernel_table() {
        KernelTable::Gpu => GPU_CONV_KERNELS,
        KernelTable::Lavapipe => CONV_KERNELS,
    }
}

/// The families of [`CONV_KERNELS`] and [`GPU_CONV_KERNELS`] named in `names` (for tests and
/// before/after benchmarks), in one order both tables agree with: the gpu-only families
/// (`gemm`) first, then [`CONV_KERNELS`]'s order; `None` if a name is unknown. A family whose
/// weight layout was not uploaded for this device's table declines every problem
/// ([`ConvKernel::supports`]).
pub fn conv_kernels_named(names: &[&str]) -> Option<Vec<&'static dyn ConvKernel>> {
    let gpu_only = GPU_CONV_KERNELS.iter().filter(|k| !CONV_KERNELS.iter().any(|c| c.name() == k.name()));
    let all: Vec<&'static dyn ConvKernel> = gpu_only.chain(CONV_KERNELS).copied().collect();
    if names.iter().any(|n| !all.iter().any(|k| k.name() == *n)) {
        return None;
    }
    Some(all.into_iter().filter(|k| names.contains(&k.name())).collect())
}

/// `y = act(conv(x) + b) (+ residual)`. `x`, `residual` and `y` may be channel slices, also of
/// the same buffer (they must not overlap each other in memory).
pub fn conv2d(
    gpu: &Gpu,
    label: &str,
    x: &Tensor,
    w: &ConvWeights,
    residual: Option<&Tensor>,
    y: &Tensor,
) -> Result<Vec<Dispatch>> {
    conv2d_with(gpu, label, x, w, residual, y, conv_kernels_for(gpu))
}

/// [`conv2d`] with the first family of `kernels` that supports the problem.
pub fn conv2d_with(
    gpu: &Gpu,
    label: &str,
    x: &Tensor,
    w: &ConvWeights,
    residual: Option<&Tensor>,
    y: &Tensor,
    kernels: &[&dyn ConvKernel],
) -> Result<Vec<Dispatch>> {
    let problem = ConvProblem::new(label, x, w, residual, y)?;
    let kernel = kernels
        .iter()
        .find(|k| k.supports(&problem))
        .ok_or_else(|| model_err(label, "no kernel of the given table runs this conv (the general kernel runs any)"))?;
    kernel.prepare(gpu, &problem)
}

/// The family of `kernels` that [`conv2d_with`] would run for these operands.
pub fn conv_kernel_choice(
    kernels: &[&'static dyn ConvKernel],
    label: &str,
    x: &Tensor,
    w: &ConvWeights,
    residual: Option<&Tensor>,
    y: &Tensor,
) -> Result<Option<&'static str>> {
    let problem = ConvProblem::new(label, x, w, residual, y)?;
    Ok(kernels.iter().find(|k| k.supports(&problem)).map(|k| k.name()))
}

/// Blocks of 4 output channels per invocation of the row kernels (`CB`): 4 (16
/// channels: each input quad feeds 16 channels) where the channel count is a multiple of 16,
/// else 2 (16 is the faster of the two on the 3x3 and 1x1 layers of 16–256 channels,
/// docs/kernels.md); the weights are padded to 16 channels at upload.
fn blocks_per_invocation(c_out: u32) -> u32 {
    if c_out.is_multiple_of(16) {
        4
    } else {
        2
    }
}

/// Blocks of 4 output channels per invocation of the row kernels for a conv of `c_out` channels
/// in `groups` groups: [`blocks_per_invocation`] when dense; grouped convs (only the row-octet
/// 3x3 takes them) need the 4 CB channels of an invocation inside one group, so 4 where 16
/// divides the channels per group, 2 where 8 does, else none.
fn row_blocks(c_out: u32, groups: u32) -> Option<u32> {
    let cout_pg = c_out / groups;
    match groups {
        1 => Some(blocks_per_invocation(c_out)),
        _ if cout_pg.is_multiple_of(16) => Some(4),
        _ if cout_pg.is_multiple_of(8) => Some(2),
        _ => None,
    }
}
