//! What the two row-kernel families share ([`super::RowQuad`], [`super::RowOctet`]): which
//! shapes are rows of whole quads, how long a segment one invocation computes (QN), how many
//! channel blocks (CB), the workgroup size, and the one dispatch both prepare.
use super::{row_blocks, ConvProblem};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Kernel};

/// The uniform of the row kernels, also used by the row-octet transposed conv.
pub(in crate::nn::ops) use crate::gpu::shader_types::include::quad_acc::Params as QuadUniform;
use crate::gpu::shader_types::{conv_oct, include::quad_acc};

/// The row-kernel families: 4 floats per load (`vec4<f32>`, conv_quad.wgsl) or 8
/// (`vec4<u64>`, conv_oct.wgsl, devices with 64-bit shader integers).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum RowFamily {
    Quad,
    Octet,
}

/// The convolutions the row kernels run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum RowShape {
    /// 1x1, stride 1, no padding, over a plane of a multiple of 4 pixels.
    OneByOne,
    /// 3x3, padding 1, stride 1 or 2 (even input height), input and output rows of whole quads.
    ThreeByThree { stride: u32 },
}

/// The row shape of `problem`, if it is one, for its dense twin when `any_groups` (a grouped
/// conv runs on the row-octet 3x3 wherever its dense twin would).
pub(super) fn row_shape(problem: &ConvProblem, any_groups: bool) -> Option<RowShape> {
    let p = problem.params();
    if p.dilation != 1 || (p.groups != 1 && !any_groups) || p.kh != p.kw {
        return None;
    }
    let (h, w) = (problem.x.h(), problem.x.w());
    let quad_rows = w % 4 == 0 && problem.ow.is_multiple_of(4);
    match (p.kh, p.stride, p.pad) {
        (1, 1, 0) if (h * w) % 4 == 0 => Some(RowShape::OneByOne),
        (3, 1, 1) if quad_rows => Some(RowShape::ThreeByThree { stride: 1 }),
        (3, 2, 1) if quad_rows && h % 2 == 0 => Some(RowShape::ThreeByThree { stride: 2 }),
        _ => None,
    }
}

/// The kernel's name in dispatch labels (and the entry point, without the stride).
fn kernel_name(family: RowFamily, shape: RowShape) -> &'static str {
    match (family, shape) {
        (RowFamily::Quad, RowShape::OneByOne) => "conv1x1q",
        (RowFamily::Quad, RowShape::ThreeByThree { stride: 1 }) => "conv3x3q",
        (RowFamily::Quad, RowShape::ThreeByThree { .. }) => "conv3x3s2q",
        (RowFamily::Octet, RowShape::OneByOne) => "conv1x1o",
        (RowFamily::Octet, RowShape::ThreeByThree { stride: 1 }) => "conv3x3o",
        (RowFamily::Octet, RowShape::ThreeByThree { .. }) => "conv3x3s2o",
    }
}

/// Invocations per workgroup (`WG`) of the row kernels, the smallest one SIMD row of lavapipe
/// runs (8 lanes of 32 bits at 256 bits). Lavapipe hands each workgroup to one of its worker
/// threads, so small layers need small workgroups to keep every thread busy (a 20x20 P5 layer
/// of 128 channels is 160 invocations: 3 workgroups of 64 for 2 threads). On the largest layers
/// 8 is a few percent slower than 64, not measurable per frame. One size for every layer keeps
/// one pipeline per kernel variant: sizes picked per layer (64, 32, 16 or 8) had made 30 row
/// pipelines of 12, which lavapipe creates in every process and compiles at every cold start
/// (docs/benchmarks.md, "Start-up").
pub(in crate::nn::ops) const ROW_WORKGROUP_SIZE: u32 = 8;

/// Output quads per invocation (`QN`) over output rows of `row_quads` quads: the count out of
/// 8, 5 and 4 that loads the least per row, counting the input loads of a segment (row-quad:
/// QN + 2 quads at stride 1, 2 QN + 1 at stride 2; row-octet: (QN + 4) / 2 and QN + 1 octets)
/// plus its weight loads per kernel row (3 CB vec4, 3 CB / 2 octets), and for the row-octet
/// kernels [`OCTET_QUAD_COST`] per output quad, times the segments (the last may be partly
/// past the row end). The 1x1 kernels run over the whole plane and take 8.
fn quads_per_invocation(family: RowFamily, shape: RowShape, row_quads: u32, cb: u32) -> u32 {
    let stride = match shape {
        RowShape::OneByOne => return 8,
        RowShape::ThreeByThree { stride } => stride,
    };
    match (family, stride) {
        (RowFamily::Quad, 1) => fewest_loads_per_row(row_quads, |n| n + 2 + 3 * cb),
        (RowFamily::Quad, _) => fewest_loads_per_row(row_quads, |n| 2 * n + 1 + 3 * cb),
        (RowFamily::Octet, 1) => fewest_loads_per_row(row_quads, |n| (n + 4) / 2 + 3 * cb / 2 + OCTET_QUAD_COST * n),
        (RowFamily::Octet, _) => fewest_loads_per_row(row_quads, |n| n + 1 + 3 * cb / 2 + OCTET_QUAD_COST * n),
    }
}

/// What the row-octet kernels' QN choice counts for computing one output quad of a segment, in
/// octet loads: with loads halved the MACs weigh more, and segments past the row end cost
/// their MACs too (docs/kernels.md has the measurement).
const OCTET_QUAD_COST: u32 = 2;

/// Out of 8, 5 and 4 output quads per invocation (the QN of the row kernels), the one whose
/// segments load the least over a row of `row_quads` quads, given the loads of one segment of
/// QN quads per kernel row; ties go to the one computing fewer quads past the row end, then to
/// the larger QN.
pub(super) fn fewest_loads_per_row(row_quads: u32, segment_loads: impl Fn(u32) -> u32) -> u32 {
    let cost = |n: u32| (row_quads.div_ceil(n) * segment_loads(n), row_quads.div_ceil(n) * n);
    [8, 5, 4].into_iter().min_by_key(|&n| cost(n)).unwrap_or(8)
}

/// The one dispatch of a row kernel of `family` for `problem` of row shape `shape`, reading
/// the weights in `wts` (the packed layout for row-quad, the grouped one for row-octet).
pub(super) fn prepare(
    gpu: &Gpu,
    problem: &ConvProblem,
    family: RowFamily,
    shape: RowShape,
    wts: &wgpu::Buffer,
) -> Result<Vec<Dispatch>> {
    let (w, y, p) = (problem.w, problem.y, problem.params());
    let (oh, ow) = (problem.oh, problem.ow);
    let cb = row_blocks(w.c_out, p.groups).unwrap_or(2);
    let qn = quads_per_invocation(family, shape, ow / 4, cb);
    let (segs, n_inv) = match shape {
        RowShape::OneByOne => (1, (oh * ow / 4).div_ceil(qn)),
        RowShape::ThreeByThree { .. } => {
            let segs = (ow / 4).div_ceil(qn);
            (segs, segs * oh)
        }
    };
    let n_cb = w.c_out.div_ceil(4 * cb);
    let u = QuadUniform {
        shape: problem.shape(),
        segs,
        n_inv,
        r_off: problem.residual.map_or(0, |r| r.offset),
        n_cb,
        cin_pg: w.c_in / p.groups,
        cout_pg: w.c_out / p.groups,
        ..Default::default()
    };
    let wg = ROW_WORKGROUP_SIZE;
    let mut consts = quad_acc::Overrides {
        act: Some(p.act.code()),
        has_res: Some(problem.residual.is_some()),
        qn: Some(qn),
        cb: Some(cb),
        wg: Some(wg),
        stride: None,
    };
    // One 3x3 entry point per family; the stride is a pipeline constant.
    let entry = match (family, shape) {
        (RowFamily::Quad, RowShape::OneByOne) => "conv1x1q",
        (RowFamily::Quad, _) => "conv3x3q",
        (RowFamily::Octet, RowShape::OneByOne) => "conv1x1o",
        (RowFamily::Octet, _) => "conv3x3o",
    };
    if let RowShape::ThreeByThree { stride } = shape {
        consts.stride = Some(stride);
    }
    let res = problem.residual_buffer();
    let mut buffers = vec![(1, wts), (2, &w.bias), (3, &problem.x.buffer), (4, res), (5, &y.buffer)];
    let mut octet = None;
    let shader = match family {
        RowFamily::Quad => "conv_quad",
        RowFamily::Octet => {
            // octet stores need octet rows (3x3) split into even segments, or an octet plane
            // (1x1), and aligned offsets
            let rows_ok = match shape {
                RowShape::OneByOne => (oh * ow) % 8 == 0,
                RowShape::ThreeByThree { .. } => ow % 8 == 0 && qn.is_multiple_of(2),
            };
            let out8 = rows_ok && y.offset % 8 == 0 && problem.residual.is_none_or(|r| r.offset % 8 == 0);
            octet = Some(conv_oct::Overrides { out8: Some(out8) });
            buffers.extend([(6, res), (7, &y.buffer)]);
            "conv_oct"
        }
    };
    let mut k = Kernel::new(gpu, shader, entry)
        .label(format!("{} {}{qn}", problem.label, kernel_name(family, shape)))
        .overrides(&consts);
    if let Some(o) = &octet {
        k = k.overrides(o);
    }
    let d = k
        .uniform(&u)
        .bindings(&buffers)
        .groups([(n_inv * n_cb).div_ceil(wg), 1, 1])
        .cost(2 * problem.macs(), problem.store_bytes(gpu, &problem.w.wts))
        .build()?;
    Ok(vec![d])
}
