//! The depthwise family (`dwconv.wgsl`, groups == c_in == c_out): a row-quad kernel for
//! "same" padding over rows of whole quads, and a staged one for everything else it covers.
use super::row::fewest_loads_per_row;
use super::{ConvKernel, ConvProblem};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Kernel};

/// The uniform of both depthwise kernels; `tiles_x` is the staged kernel's tiles per row or the
/// row-quad kernel's segments per row.
use crate::gpu::shader_types::dwconv::{Overrides as DwOverrides, Params as DwUniform};

impl DwUniform {
    fn new(problem: &ConvProblem, tiles_x: u32) -> DwUniform {
        let (x, p) = (problem.x, problem.params());
        DwUniform {
            c: problem.w.c_in,
            h: x.h(),
            w: x.w(),
            x_off: x.offset,
            kh: p.kh,
            kw: p.kw,
            dil: p.dilation,
            pad: p.pad,
            act: p.act.code(),
            has_res: problem.residual.is_some() as u32,
            r_off: problem.residual.map_or(0, |r| r.offset),
            y_off: problem.y.offset,
            tiles_x,
            oh: problem.oh,
            ow: problem.ow,
            ..Default::default()
        }
    }
}

/// Square windows at stride 1 whose halo the staged kernel's tile holds (18 pixels).
fn staged_fits(problem: &ConvProblem) -> bool {
    let p = problem.params();
    let halo_ok = (p.kh - 1) * p.dilation <= 18 && (p.kw - 1) * p.dilation <= 18;
    problem.depthwise() && p.kh == p.kw && p.stride == 1 && halo_ok && p.pad <= 18
}

/// `dwconv_q`: one invocation computes a segment of quads of one output row of one channel,
/// reading each kernel row's taps as two vec4 (kernels up to 8 wide).
pub struct DepthwiseRowQuad;

impl ConvKernel for DepthwiseRowQuad {
    fn name(&self) -> &'static str {
        "depthwise_row_quad"
    }

    fn supports(&self, problem: &ConvProblem) -> bool {
        let p = problem.params();
        let same_pad = p.kh == p.kw && p.pad * 2 == (p.kw - 1) * p.dilation && p.pad <= 12;
        staged_fits(problem)
            && problem.quad_aligned()
            && same_pad
            && problem.x.w().is_multiple_of(4)
            && problem.w.dw_rows.is_some()
    }

    fn prepare(&self, gpu: &Gpu, problem: &ConvProblem) -> Result<Vec<Dispatch>> {
        let (w, p) = (problem.w, problem.params());
        let rows = w.dw_rows.as_ref().expect("supports() checked the weights");
        let hq = p.pad.div_ceil(4);
        // the segment's quads and halo, and the row's two weight vec4
        let qn = fewest_loads_per_row(problem.ow / 4, |n| n + 2 * hq + 2);
        let segs = (problem.ow / 4).div_ceil(qn);
        let consts = DwOverrides {
            k: Some(p.kh),
            dil: Some(p.dilation),
            qn: Some(qn),
            pad: Some(p.pad),
            hq: Some(hq),
            act: Some(p.act.code()),
            has_res: Some(problem.residual.is_some()),
        };
        let d = Kernel::new(gpu, "dwconv", "dwconv_q")
            .label(format!("{} dwconv{}x{}d{}q{qn}", problem.label, p.kh, p.kw, p.dilation))
            .overrides(&consts)
            .uniform(&DwUniform::new(problem, segs))
            .bind(1, rows)
            .bind(2, &w.bias)
            .bind(3, &problem.x.buffer)
            .bind(4, problem.residual_buffer())
            .bind(5, &problem.y.buffer)
            .groups([(segs * problem.oh * w.c_out).div_ceil(64), 1, 1])
            .cost(2 * problem.macs(), problem.store_bytes(gpu, &problem.w.wts))
            .build()?;
        Ok(vec![d])
    }
}

/// `dwconv`: tiles of 64 output pixels of one channel staged with their halo in workgroup memory.
pub struct Depthwise;

impl ConvKernel for Depthwise {
    fn name(&self) -> &'static str {
        "depthwise"
    }

    fn supports(&self, problem: &ConvProblem) -> bool {
        staged_fits(problem)
    }

    fn prepare(&self, gpu: &Gpu, problem: &ConvProblem) -> Result<Vec<Dispatch>> {
        let (w, p) = (problem.w, problem.params());
        let tiles_x = problem.ow.div_ceil(64);
        let d = Kernel::new(gpu, "dwconv", "dwconv")
            .label(format!("{} dwconv{}x{}d{}", problem.label, p.kh, p.kw, p.dilation))
            .overrides(&DwOverrides { k: Some(p.kh), dil: Some(p.dilation), ..Default::default() })
            .uniform(&DwUniform::new(problem, tiles_x))
            .bind(1, &w.wts)
            .bind(2, &w.bias)
            .bind(3, &problem.x.buffer)
            .bind(4, problem.residual_buffer())
            .bind(5, &problem.y.buffer)
            .groups([tiles_x * problem.oh.div_ceil(8), w.c_out, 1])
            .cost(2 * problem.macs(), problem.store_bytes(gpu, &w.wts))
            .build()?;
        Ok(vec![d])
    }
}
