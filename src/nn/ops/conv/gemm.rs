//! The implicit-GEMM family (`conv_gemm.wgsl`), the gpu table's convolution: any kernel size,
//! stride, padding and dilation, dense or grouped with at least 4 channels per group, as
//! 64 × 64 output tiles (channels × pixels) per 16 × 16 workgroup with K staged 16 at a time in
//! workgroup memory. Depthwise convs (a K of kh·kw and one channel per group: nothing to tile)
//! go to [`super::Depthwise`] or [`super::General`].
use super::{ConvKernel, ConvProblem, ConvWeights};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Kernel};
use crate::nn::ops::ConvParams;

use crate::gpu::shader_types::conv_gemm::{Overrides as GemmOverrides, Params as GemmUniform};

/// Output channels (M), pixels (N) and reduction length (K) of one workgroup tile; `BM`, `BN`
/// and `BK` in conv_gemm.wgsl, which says why these sizes.
const TILE_M: u32 = 64;
const TILE_N: u32 = 64;
const TILE_K: u32 = 16;

/// `conv_gemm`.
pub struct Gemm;

/// Whether a conv of these parameters is one the GEMM family takes (and so gets the GEMM weight
/// layout uploaded): not depthwise, and every group at least 4 input and output channels (fewer
/// make tiles of mostly padding; the general kernel handles those).
pub(super) fn takes(c_out: u32, c_in: u32, p: &ConvParams) -> bool {
    let depthwise = p.groups > 1 && p.groups == c_in && p.groups == c_out;
    !depthwise && (p.groups == 1 || (c_in / p.groups >= 4 && c_out / p.groups >= 4))
}

/// Padded GEMM dimensions of a conv: (K tiles, M padded to the tile) per group.
fn padded(c_out: u32, c_in: u32, p: &ConvParams) -> (u32, u32) {
    let k = c_in / p.groups * p.kh * p.kw;
    (k.div_ceil(TILE_K), (c_out / p.groups).div_ceil(TILE_M) * TILE_M)
}

/// OIHW weights `w` as the GEMM layout of conv_gemm.wgsl: `[groups][K padded][M padded]`,
/// zeros in the padding.
pub(super) fn gemm_layout(w: &[f32], c_out: u32, c_in: u32, p: &ConvParams) -> Vec<f32> {
    let (k_tiles, mp) = padded(c_out, c_in, p);
    let (kp, mp) = ((k_tiles * TILE_K) as usize, mp as usize);
    let cout_pg = (c_out / p.groups) as usize;
    let k_len = (c_in / p.groups * p.kh * p.kw) as usize;
    let mut out = vec![0f32; p.groups as usize * kp * mp];
    for g in 0..p.groups as usize {
        for m in 0..cout_pg {
            let src = &w[(g * cout_pg + m) * k_len..][..k_len];
            for (k, v) in src.iter().enumerate() {
                out[(g * kp + k) * mp + m] = *v;
            }
        }
    }
    out
}

fn weights(w: &ConvWeights) -> Option<&wgpu::Buffer> {
    w.gemm.as_ref()
}

impl ConvKernel for Gemm {
    fn name(&self) -> &'static str {
        "gemm"
    }

    fn supports(&self, problem: &ConvProblem) -> bool {
        weights(problem.w).is_some() && takes(problem.w.c_out, problem.w.c_in, problem.params())
    }

    fn prepare(&self, gpu: &Gpu, problem: &ConvProblem) -> Result<Vec<Dispatch>> {
        let (w, p) = (problem.w, problem.params());
        let wts = weights(w).expect("supports() checked the weights");
        let (k_tiles, mp) = padded(w.c_out, w.c_in, p);
        let (cin_pg, cout_pg) = (w.c_in / p.groups, w.c_out / p.groups);
        let n_len = problem.oh * problem.ow;
        let u = GemmUniform {
            shape: problem.shape(),
            stride: p.stride,
            pad: p.pad,
            dil: p.dilation,
            act: p.act.code(),
            cin_pg,
            cout_pg,
            k_len: cin_pg * p.kh * p.kw,
            k_tiles,
            m_vec4: mp / 4,
            n_len,
            has_res: problem.residual.is_some() as u32,
            r_off: problem.residual.map_or(0, |r| r.offset),
        };
        let d = Kernel::new(gpu, "conv_gemm", "conv_gemm")
            .label(format!("{} gemm{}x{}s{}", problem.label, p.kh, p.kw, p.stride))
            .overrides(&GemmOverrides { kh: Some(p.kh), kw: Some(p.kw) })
            .uniform(&u)
            .buffers(&[wts, &w.bias, &problem.x.buffer, problem.residual_buffer(), &problem.y.buffer])
            .groups([n_len.div_ceil(TILE_N), cout_pg.div_ceil(TILE_M), p.groups])
            .cost(2 * problem.macs(), problem.store_bytes(gpu, wts))
            .build()?;
        Ok(vec![d])
    }
}
