//! The register-tiled family (`conv_tiled.wgsl`): dense 1x1 (stride 1, no padding) and 3x3
//! (stride 1 or 2) convolutions of any width; each invocation computes 8 output pixels for 8
//! channels. What runs where rows are not whole quads or views not quad-aligned.
use super::{ConvKernel, ConvProblem};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Kernel};

use crate::gpu::shader_types::conv_tiled::{self, Params as TiledUniform};

/// Output pixels per invocation (`PXN` in conv_tiled.wgsl); docs/kernels.md has the measurement
/// that chose 8.
const TILED_PIXELS: u32 = 8;

/// `conv1x1` and `conv3x3`.
pub struct Tiled;

/// The entry point for `problem`, if this family runs it.
fn entry(problem: &ConvProblem) -> Option<&'static str> {
    let p = problem.params();
    if !problem.dense() || p.kh != p.kw {
        return None;
    }
    match (p.kh, p.stride, p.pad) {
        (1, 1, 0) => Some("conv1x1"),
        (3, 1 | 2, _) => Some("conv3x3"),
        _ => None,
    }
}

impl ConvKernel for Tiled {
    fn name(&self) -> &'static str {
        "tiled"
    }

    fn supports(&self, problem: &ConvProblem) -> bool {
        entry(problem).is_some()
    }

    fn prepare(&self, gpu: &Gpu, problem: &ConvProblem) -> Result<Vec<Dispatch>> {
        let kernel = entry(problem).expect("supports() checked the shape");
        let (w, p) = (problem.w, problem.params());
        let u = TiledUniform {
            shape: problem.shape(),
            stride: p.stride,
            pad: p.pad,
            act: p.act.code(),
            has_res: problem.residual.is_some() as u32,
            r_off: problem.residual.map_or(0, |r| r.offset),
            ..Default::default()
        };
        let d = Kernel::new(gpu, "conv_tiled", kernel)
            .label(format!("{} {kernel}s{}", problem.label, p.stride))
            .overrides(&conv_tiled::Overrides { pxn: Some(TILED_PIXELS) })
            .uniform(&u)
            .bind(1, &w.wts)
            .bind(2, &w.bias)
            .bind(3, &problem.x.buffer)
            .bind(4, problem.residual_buffer())
            .bind(5, &problem.y.buffer)
            .groups([(problem.oh * problem.ow).div_ceil(64 * TILED_PIXELS), w.c_out.div_ceil(8), 1])
            .cost(2 * problem.macs(), problem.store_bytes(gpu, &problem.w.wts))
            .build()?;
        Ok(vec![d])
    }
}
