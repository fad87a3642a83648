//! The general direct convolution (`conv.wgsl`): any kernel size, stride, padding, dilation and
//! grouping. Slow, and the reference every other family is tested against.
use super::{ConvKernel, ConvProblem};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Kernel};

use crate::gpu::shader_types::conv::Params as ConvUniform;

/// `conv_block4` (4 output channels per invocation) or `conv_single`.
pub struct General;

impl ConvKernel for General {
    fn name(&self) -> &'static str {
        "general"
    }

    fn supports(&self, _problem: &ConvProblem) -> bool {
        true
    }

    fn prepare(&self, gpu: &Gpu, problem: &ConvProblem) -> Result<Vec<Dispatch>> {
        let (w, p) = (problem.w, problem.params());
        let (cin_pg, cout_pg) = (w.c_in / p.groups, w.c_out / p.groups);
        let tiles_x = problem.ow.div_ceil(4);
        let n_tiles = problem.oh * tiles_x;
        let u = ConvUniform {
            shape: problem.shape(),
            kh: p.kh,
            kw: p.kw,
            stride: p.stride,
            pad: p.pad,
            dil: p.dilation,
            cin_pg,
            cout_pg,
            act: p.act.code(),
            r_off: problem.residual.map_or(0, |r| r.offset),
            has_res: problem.residual.is_some() as u32,
            tiles_x,
            n_tiles,
        };
        // Blocks of 4 output channels share one input channel group when groups == 1 or every
        // group has a multiple of 4 output channels; otherwise one channel per workgroup row.
        let block4 = p.groups == 1 || cout_pg % 4 == 0;
        let (entry, gy) = if block4 { ("conv_block4", w.c_out.div_ceil(4)) } else { ("conv_single", w.c_out) };
        let d = Kernel::new(gpu, "conv", entry)
            .label(format!("{} conv{}x{}s{}", problem.label, p.kh, p.kw, p.stride))
            .uniform(&u)
            .buffers(&[&w.wts, &w.bias, &problem.x.buffer, problem.residual_buffer(), &problem.y.buffer])
            .groups([n_tiles.div_ceil(64), gy, 1])
            .cost(2 * problem.macs(), problem.store_bytes(gpu, &w.wts))
            .build()?;
        Ok(vec![d])
    }
}
