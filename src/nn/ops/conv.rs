//! 2-D convolution with a fused epilogue (bias, activation, residual, slice write).
use super::{bytes_of, check_shape, check_view, make_dispatch, make_dispatch_full, model_err, ConvParams};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Tensor};

/// Conv weights on the GPU, repacked into blocks of 4 output channels (see `shaders/conv.wgsl`).
pub struct ConvWeights {
    pub c_out: u32,
    pub c_in: u32,
    pub params: ConvParams,
    /// `[ceil(c_out/4)][c_in/groups][kh][kw]` vec4 over 4 output channels.
    pub(crate) wts: wgpu::Buffer,
    /// `[ceil(c_out/4)]` vec4.
    pub(crate) bias: wgpu::Buffer,
    /// Depthwise kernels up to 8 wide only: `[c][kh][8]` (taps padded to 8), the rows the
    /// row-quad depthwise kernel reads as two vec4 (`dwconv.wgsl`, `dwconv_q`).
    pub(crate) dw_rows: Option<wgpu::Buffer>,
    /// Dense 1x1 and 3x3 kernels on devices with 64-bit shader integers only:
    /// `[ceil(c_out/4CB)][c_in][kh][kw][4 CB]` with CB = [`blocks_per_invocation`], the channel
    /// groups the row-octet kernels (`conv_oct.wgsl`) read one tap of as CB / 2 octets. (The
    /// packed `wts` stay for the other kernels: widths off the quad grid, `ConvPath::Quads`.)
    pub(crate) grouped: Option<wgpu::Buffer>,
}

/// Upload OIHW weights `w` `[c_out, c_in/groups, kh, kw]` (BatchNorm already folded) and bias `b`.
pub fn upload_conv(gpu: &Gpu, label: &str, w: &[f32], b: &[f32], c_out: u32, c_in: u32, p: ConvParams) -> Result<ConvWeights> {
    if p.kh == 0 || p.kw == 0 || p.stride == 0 || p.dilation == 0 || p.groups == 0 {
        return Err(model_err(label, format!("conv parameters must be positive: {p:?}")));
    }
    if c_in % p.groups != 0 || c_out % p.groups != 0 {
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
        wts: gpu.storage_init(&format!("{label}.w"), &packed),
        bias: gpu.storage_init(&format!("{label}.b"), &bias),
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

/// The first 8 words of the uniform of every dense conv kernel family (`Params` in conv.wgsl,
/// conv_tiled.wgsl and conv_quad.wgsl): input and output shapes and view offsets.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct ConvShape {
    pub(super) c_in: u32,
    pub(super) h: u32,
    pub(super) w: u32,
    pub(super) x_off: u32,
    pub(super) c_out: u32,
    pub(super) oh: u32,
    pub(super) ow: u32,
    pub(super) y_off: u32,
}

impl ConvShape {
    fn new(x: &Tensor, w: &ConvWeights, y: &Tensor, (oh, ow): (u32, u32)) -> ConvShape {
        ConvShape { c_in: w.c_in, h: x.h(), w: x.w(), x_off: x.offset, c_out: w.c_out, oh, ow, y_off: y.offset }
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ConvUniform {
    shape: ConvShape,
    kh: u32,
    kw: u32,
    stride: u32,
    pad: u32,
    dil: u32,
    cin_pg: u32,
    cout_pg: u32,
    act: u32,
    r_off: u32,
    has_res: u32,
    tiles_x: u32,
    n_tiles: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct TiledUniform {
    shape: ConvShape,
    stride: u32,
    pad: u32,
    act: u32,
    has_res: u32,
    r_off: u32,
    _p: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct QuadUniform {
    pub(super) shape: ConvShape,
    pub(super) segs: u32,
    pub(super) n_inv: u32,
    pub(super) r_off: u32,
    pub(super) n_cb: u32,
    /// Input and output channels per group (`shape.c_in` and `shape.c_out` when dense).
    pub(super) cin_pg: u32,
    pub(super) cout_pg: u32,
    pub(super) _p: [u32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct DwUniform {
    c: u32,
    h: u32,
    w: u32,
    x_off: u32,
    kh: u32,
    kw: u32,
    dil: u32,
    pad: u32,
    act: u32,
    has_res: u32,
    r_off: u32,
    y_off: u32,
    tiles_x: u32,
    oh: u32,
    ow: u32,
    _p: u32,
}

/// The uniform of both depthwise kernels; `tiles_x` is the staged kernel's tiles per row or the
/// row-quad kernel's segments per row.
fn dw_uniform(x: &Tensor, w: &ConvWeights, residual: Option<&Tensor>, y: &Tensor, (oh, ow): (u32, u32), tiles_x: u32) -> DwUniform {
    let p = w.params;
    DwUniform {
        c: w.c_in,
        h: x.h(),
        w: x.w(),
        x_off: x.offset,
        kh: p.kh,
        kw: p.kw,
        dil: p.dilation,
        pad: p.pad,
        act: p.act.code(),
        has_res: residual.is_some() as u32,
        r_off: residual.map_or(0, |r| r.offset),
        y_off: y.offset,
        tiles_x,
        oh,
        ow,
        _p: 0,
    }
}

/// Output pixels per invocation of the tiled kernels (`PXN` in conv_tiled.wgsl). Measured on
/// lavapipe, same run: 8 gives 1.5-3x the GFLOP/s of 4 on 1x1 and 3x3 (docs/kernels.md).
const TILED_PIXELS: u32 = 8;

/// Which kernel runs a convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConvPath {
    /// The fastest kernel for the shape: where the width is a multiple of 4, row-octet 1x1 /
    /// 3x3 (`conv_oct.wgsl`) on devices with 64-bit shader integers ([`octet_kernel_for`])
    /// and row-quad (`conv_quad.wgsl`) otherwise; register-tiled 1x1 / 3x3
    /// (`conv_tiled.wgsl`) for other widths, depthwise (`dwconv.wgsl`), the general kernel
    /// otherwise.
    Auto,
    /// Never the row-octet kernels (the path of devices without 64-bit shader integers).
    Quads,
    /// Never the row-quad kernels (the previous best, for before/after benchmarks and tests).
    Tiled,
    /// Always the general direct kernel (`conv.wgsl`): for tests and before/after benchmarks.
    General,
}

/// The kernel [`ConvPath::Auto`] picks for these parameters and an `h`x`w` input whose view
/// offsets are multiples of 4 (channel slices of a plane of a multiple of 4 pixels always are):
/// the row-quad kernels of conv_quad.wgsl `"conv1x1q"`, `"conv3x3q"` and `"conv3x3s2q"`, the
/// tiled `"conv1x1"` / `"conv3x3"` for other widths, `"dwconv"` (depthwise: groups == c_in ==
/// c_out) or `"general"`.
pub fn conv_kernel_for(p: &ConvParams, c_in: u32, c_out: u32, h: u32, w: u32) -> &'static str {
    let quad_rows = w % 4 == 0 && p.out_size(h, w).is_some_and(|(_, ow)| ow % 4 == 0);
    match tiled_kernel_for(p, c_in, c_out) {
        "conv1x1" if (h * w) % 4 == 0 => "conv1x1q",
        "conv3x3" if quad_rows && p.pad == 1 && p.stride == 1 => "conv3x3q",
        "conv3x3" if quad_rows && p.pad == 1 && p.stride == 2 && h % 2 == 0 => "conv3x3s2q",
        k => k,
    }
}

/// Blocks of 4 output channels per invocation of the row-quad kernels (`CB`): 4 (16
/// channels: each input quad feeds 16 channels) where the channel count is a multiple of 16,
/// else 2. Measured against 2 in alternating runs: 1.2-1.6x on the 3x3 and 1x1 layers of
/// 16-256 channels; the weights are padded to 16 channels at upload.
fn blocks_per_invocation(c_out: u32) -> u32 {
    if c_out % 16 == 0 {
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
        _ if cout_pg % 16 == 0 => Some(4),
        _ if cout_pg % 8 == 0 => Some(2),
        _ => None,
    }
}

/// Invocations per workgroup (`WG` of the row kernels) for a dispatch of `invocations`: 64
/// unless that gives fewer than 16 workgroups, then the largest of 32, 16 and 8 that gives 16
/// (or 8). Lavapipe runs each workgroup on one worker thread; a 20x20 P5 layer of 128 channels
/// is 160 invocations, 3 workgroups of 64 for 2 threads.
pub(super) fn workgroup_size_for(invocations: u32) -> u32 {
    [64, 32, 16].into_iter().find(|&wg| invocations.div_ceil(wg) >= 16).unwrap_or(8)
}

/// Output quads per invocation (`QN` of conv_quad.wgsl and conv_oct.wgsl) for a row kernel over
/// output rows of `row_quads` quads: the count out of 8, 5 and 4 that loads the least per row,
/// counting the input loads of a segment (row-quad: QN + 2 quads at stride 1, 2 QN + 1 at
/// stride 2; row-octet: (QN + 4) / 2 and QN + 1 octets) plus its weight loads per kernel row
/// (3 CB vec4, 3 CB / 2 octets), and for the row-octet kernels [`OCTET_QUAD_COST`] per output
/// quad, times the segments (the last may be partly past the row end). Rows of 5 and 10 quads
/// (the P5 and P4 maps at 640) get 5, long rows 8; the row-octet kernels also take 5 for the
/// 20-quad rows of the 80-wide maps. The 1x1 kernels run over the whole plane and take 8.
fn quads_per_invocation(kernel: &str, row_quads: u32, cb: u32) -> u32 {
    match kernel {
        "conv1x1q" | "conv1x1o" => 8,
        "conv3x3s2q" => fewest_loads_per_row(row_quads, |n| 2 * n + 1 + 3 * cb),
        "conv3x3o" => fewest_loads_per_row(row_quads, |n| (n + 4) / 2 + 3 * cb / 2 + OCTET_QUAD_COST * n),
        "conv3x3s2o" => fewest_loads_per_row(row_quads, |n| n + 1 + 3 * cb / 2 + OCTET_QUAD_COST * n),
        _ => fewest_loads_per_row(row_quads, |n| n + 2 + 3 * cb),
    }
}

/// What the row-octet kernels' QN choice counts for computing one output quad of a segment, in
/// octet loads: with loads halved the MACs weigh more, and segments past the row end cost
/// their MACs too. Same-run kernels bench on the 80-wide 3x3 layers (20 quads per row): QN 5
/// (4 segments, no waste) took 0.92-0.94x the time of QN 8 (3 segments, 4 quads of waste),
/// which counting loads alone had picked.
const OCTET_QUAD_COST: u32 = 2;

/// Out of 8, 5 and 4 output quads per invocation (the QN of the row kernels), the one whose
/// segments load the least over a row of `row_quads` quads, given the loads of one segment of
/// QN quads per kernel row; ties go to the one computing fewer quads past the row end, then to
/// the larger QN.
fn fewest_loads_per_row(row_quads: u32, segment_loads: impl Fn(u32) -> u32) -> u32 {
    let cost = |n: u32| (row_quads.div_ceil(n) * segment_loads(n), row_quads.div_ceil(n) * n);
    [8, 5, 4].into_iter().min_by_key(|&n| cost(n)).unwrap_or(8)
}

/// The row-octet kernel (conv_oct.wgsl) that [`ConvPath::Auto`] runs instead of row-quad
/// `kernel` (as [`conv_kernel_for`] names it) on a device with 64-bit shader integers, for a
/// `c_in`-channel `h`x`w` input at element offset `x_off`: every 3x3 row-quad case, and a 1x1
/// over a plane of a multiple of 8 pixels at an octet-aligned offset with a multiple of 4
/// input channels.
pub fn octet_kernel_for(kernel: &str, c_in: u32, h: u32, w: u32, x_off: u32) -> Option<&'static str> {
    match kernel {
        "conv1x1q" if (h * w) % 8 == 0 && c_in % 4 == 0 && x_off % 8 == 0 => Some("conv1x1o"),
        "conv3x3q" => Some("conv3x3o"),
        "conv3x3s2q" => Some("conv3x3s2o"),
        _ => None,
    }
}

/// The kernel [`ConvPath::Tiled`] picks (the choice before the row-quad kernels).
fn tiled_kernel_for(p: &ConvParams, c_in: u32, c_out: u32) -> &'static str {
    let dense = p.groups == 1 && p.dilation == 1;
    let halo_ok = (p.kh - 1) * p.dilation <= 18 && (p.kw - 1) * p.dilation <= 18;
    if p.groups > 1 && p.kh == p.kw && p.groups == c_in && p.groups == c_out && p.stride == 1 && halo_ok && p.pad <= 18 {
        "dwconv"
    } else if dense && p.kh == 1 && p.kw == 1 && p.stride == 1 && p.pad == 0 {
        "conv1x1"
    } else if dense && p.kh == 3 && p.kw == 3 && (p.stride == 1 || p.stride == 2) {
        "conv3x3"
    } else {
        "general"
    }
}

/// `y = act(conv(x) + b) (+ residual)`. `x`, `residual` and `y` may be channel slices, also of
/// the same buffer (they must not overlap each other in memory).
pub fn conv2d(gpu: &Gpu, label: &str, x: &Tensor, w: &ConvWeights, residual: Option<&Tensor>, y: &Tensor) -> Result<Vec<Dispatch>> {
    conv2d_path(gpu, label, x, w, residual, y, ConvPath::Auto)
}

/// [`conv2d`] with an explicit choice of kernel.
pub fn conv2d_path(
    gpu: &Gpu,
    label: &str,
    x: &Tensor,
    w: &ConvWeights,
    residual: Option<&Tensor>,
    y: &Tensor,
    path: ConvPath,
) -> Result<Vec<Dispatch>> {
    let p = w.params;
    if x.c() != w.c_in {
        return Err(model_err(label, format!("input has {} channels, the conv expects {}", x.c(), w.c_in)));
    }
    check_view(label, "input", x)?;
    let (oh, ow) = p
        .out_size(x.h(), x.w())
        .ok_or_else(|| model_err(label, format!("input {}x{} is smaller than the {}x{} window", x.h(), x.w(), p.kh, p.kw)))?;
    check_shape(label, "output", y, [w.c_out, oh, ow])?;
    if let Some(r) = residual {
        check_shape(label, "residual", r, [w.c_out, oh, ow])?;
    }
    let cin_pg = w.c_in / p.groups;
    let cout_pg = w.c_out / p.groups;
    let res_buf = residual.map_or(&y.buffer, |r| &r.buffer);
    let macs = w.c_out as u64 * oh as u64 * ow as u64 * (cin_pg * p.kh * p.kw) as u64;
    let bytes = bytes_of(x.len() as u64 + w.wts.size() / 4 + y.len() as u64 * (1 + residual.is_some() as u64));
    let aligned = x.offset % 4 == 0 && y.offset % 4 == 0 && residual.is_none_or(|r| r.offset % 4 == 0);
    let kernel = match path {
        ConvPath::Auto | ConvPath::Quads if aligned => conv_kernel_for(&p, w.c_in, w.c_out, x.h(), x.w()),
        ConvPath::Auto | ConvPath::Quads | ConvPath::Tiled => tiled_kernel_for(&p, w.c_in, w.c_out),
        ConvPath::General => "general",
    };
    // A grouped 3x3 (pad 1, stride 1 or 2) runs the row-octet 3x3 where its weights were
    // uploaded for it (64-bit integers, whole groups per invocation): the shape choice of its
    // dense twin.
    let kernel = match (kernel, &w.grouped, path) {
        ("general", Some(_), ConvPath::Auto) if p.groups > 1 && aligned => {
            match conv_kernel_for(&ConvParams { groups: 1, ..p }, w.c_in, w.c_out, x.h(), x.w()) {
                k @ ("conv3x3q" | "conv3x3s2q") => k,
                _ => kernel,
            }
        }
        _ => kernel,
    };
    // `grouped` exists only where the device has 64-bit shader integers
    let octets = match (&w.grouped, path) {
        (Some(g), ConvPath::Auto) => octet_kernel_for(kernel, w.c_in, x.h(), x.w(), x.offset).map(|k| (k, g)),
        _ => None,
    };
    let (kernel, family, wts) = match octets {
        Some((k, g)) => (k, "conv_oct", g),
        None => (kernel, "conv_quad", &w.wts),
    };
    if family == "conv_oct" || kernel.ends_with('q') {
        let cb = row_blocks(w.c_out, p.groups).unwrap_or(2);
        let qn = quads_per_invocation(kernel, ow / 4, cb);
        let one = kernel.starts_with("conv1x1");
        let segs = if one { 1 } else { (ow / 4).div_ceil(qn) };
        let n_inv = if one { (oh * ow / 4).div_ceil(qn) } else { segs * oh };
        let n_cb = w.c_out.div_ceil(4 * cb);
        let u = QuadUniform {
            shape: ConvShape::new(x, w, y, (oh, ow)),
            segs,
            n_inv,
            r_off: residual.map_or(0, |r| r.offset),
            n_cb,
            cin_pg,
            cout_pg,
            _p: [0; 2],
        };
        let invocations = n_inv * n_cb;
        let wg = workgroup_size_for(invocations);
        let mut consts = vec![
            ("ACT", p.act.code() as f64),
            ("HAS_RES", residual.is_some() as u32 as f64),
            ("QN", qn as f64),
            ("CB", cb as f64),
            ("WG", wg as f64),
        ];
        // One 3x3 entry point per family; the stride is a pipeline constant.
        let entry = match kernel {
            "conv3x3s2q" => "conv3x3q",
            "conv3x3s2o" => "conv3x3o",
            k => k,
        };
        if !one {
            consts.push(("STRIDE", p.stride as f64));
        }
        let mut buffers = vec![(1, wts), (2, &w.bias), (3, &x.buffer), (4, res_buf), (5, &y.buffer)];
        if family == "conv_oct" {
            // octet stores need octet rows (3x3) split into even segments, or an octet plane
            // (1x1), and aligned offsets
            let rows_ok = if one { (oh * ow) % 8 == 0 } else { ow % 8 == 0 && qn % 2 == 0 };
            let out8 = rows_ok && y.offset % 8 == 0 && residual.is_none_or(|r| r.offset % 8 == 0);
            consts.push(("OUT8", out8 as u32 as f64));
            buffers.extend([(6, res_buf), (7, &y.buffer)]);
        }
        let d = make_dispatch_full(
            gpu,
            format!("{label} {kernel}{qn}"),
            family,
            entry,
            &consts,
            &u,
            &buffers,
            [invocations.div_ceil(wg), 1, 1],
            2 * macs,
            bytes,
        )?;
        return Ok(vec![d]);
    }
    // Depthwise with "same" padding over rows of whole quads: the row-quad kernel.
    let same_pad = p.kh == p.kw && p.pad * 2 == (p.kw - 1) * p.dilation && p.pad <= 12;
    let dw_quad = path == ConvPath::Auto && kernel == "dwconv" && aligned && same_pad && x.w() % 4 == 0;
    if let (true, Some(rows)) = (dw_quad, &w.dw_rows) {
        let hq = p.pad.div_ceil(4);
        let row_quads = ow / 4;
        // the segment's quads and halo, and the row's two weight vec4
        let qn = fewest_loads_per_row(row_quads, |n| n + 2 * hq + 2);
        let segs = row_quads.div_ceil(qn);
        let u = dw_uniform(x, w, residual, y, (oh, ow), segs);
        let consts = [
            ("K", p.kh as f64),
            ("DIL", p.dilation as f64),
            ("QN", qn as f64),
            ("PAD", p.pad as f64),
            ("HQ", hq as f64),
            ("ACT", p.act.code() as f64),
            ("HAS_RES", residual.is_some() as u32 as f64),
        ];
        let d = make_dispatch_full(
            gpu,
            format!("{label} dwconv{}x{}d{}q{qn}", p.kh, p.kw, p.dilation),
            "dwconv",
            "dwconv_q",
            &consts,
            &u,
            &[(1, rows), (2, &w.bias), (3, &x.buffer), (4, res_buf), (5, &y.buffer)],
            [(segs * oh * w.c_out).div_ceil(64), 1, 1],
            2 * macs,
            bytes,
        )?;
        return Ok(vec![d]);
    }
    if kernel == "dwconv" {
        let tiles_x = ow.div_ceil(64);
        let u = dw_uniform(x, w, residual, y, (oh, ow), tiles_x);
        let d = make_dispatch_full(
            gpu,
            format!("{label} dwconv{}x{}d{}", p.kh, p.kw, p.dilation),
            "dwconv",
            "dwconv",
            &[("K", p.kh as f64), ("DIL", p.dilation as f64)],
            &u,
            &[(1, &w.wts), (2, &w.bias), (3, &x.buffer), (4, res_buf), (5, &y.buffer)],
            [tiles_x * oh.div_ceil(8), w.c_out, 1],
            2 * macs,
            bytes,
        )?;
        return Ok(vec![d]);
    }
    if kernel != "general" {
        let u = TiledUniform {
            shape: ConvShape::new(x, w, y, (oh, ow)),
            stride: p.stride,
            pad: p.pad,
            act: p.act.code(),
            has_res: residual.is_some() as u32,
            r_off: residual.map_or(0, |r| r.offset),
            _p: [0; 3],
        };
        let pxn = TILED_PIXELS;
        let consts = [("PXN", pxn as f64)];
        let d = make_dispatch_full(
            gpu,
            format!("{label} {kernel}s{}", p.stride),
            "conv_tiled",
            kernel,
            &consts,
            &u,
            &[(1, &w.wts), (2, &w.bias), (3, &x.buffer), (4, res_buf), (5, &y.buffer)],
            [(oh * ow).div_ceil(64 * pxn), w.c_out.div_ceil(8), 1],
            2 * macs,
            bytes,
        )?;
        return Ok(vec![d]);
    }
    let tiles_x = ow.div_ceil(4);
    let n_tiles = oh * tiles_x;
    let u = ConvUniform {
        shape: ConvShape::new(x, w, y, (oh, ow)),
        kh: p.kh,
        kw: p.kw,
        stride: p.stride,
        pad: p.pad,
        dil: p.dilation,
        cin_pg,
        cout_pg,
        act: p.act.code(),
        r_off: residual.map_or(0, |r| r.offset),
        has_res: residual.is_some() as u32,
        tiles_x,
        n_tiles,
    };
    // Blocks of 4 output channels share one input channel group when groups == 1 or every
    // group has a multiple of 4 output channels; otherwise one channel per workgroup row.
    let block4 = p.groups == 1 || cout_pg % 4 == 0;
    let (entry, gy) = if block4 { ("conv_block4", w.c_out.div_ceil(4)) } else { ("conv_single", w.c_out) };
    let d = make_dispatch(
        gpu,
        format!("{label} conv{}x{}s{}", p.kh, p.kw, p.stride),
        "conv",
        entry,
        &u,
        &[&w.wts, &w.bias, &x.buffer, res_buf, &y.buffer],
        [n_tiles.div_ceil(64), gy, 1],
        2 * macs,
        bytes,
    )?;
    Ok(vec![d])
}
