//! Tensor ops on the GPU: each op checks its shapes, then prepares [`Dispatch`]es from tensor
//! views and uploaded weights; the WGSL kernels behind them live in `shaders/`.
//!
//! The contract (shared with `src/nn`):
//! - Activations are CHW f32 [`Tensor`] views (batch 1). A view may be a channel slice of a bigger
//!   buffer, for inputs and outputs alike, so Concat is producers writing into slices of one
//!   buffer and split is a view.
//! - Weights are uploaded once (`upload_*`), repacked into the layout the kernel wants.
//! - `prepare`-style functions (`conv2d`, `maxpool`, ...) build the dispatches for one input size
//!   and allocate only their uniforms (and private scratch) at that time, never per frame.
//! - Shapes that do not fit are `Error::Model` naming the op's label.
//!
//! Every activation binding in the kernels is declared `read_write`, even when the kernel only
//! reads it: wgpu allows one buffer to be bound several times as writable storage in a
//! dispatch, but never as read-only and writable at once, and a conv reading slice A of a
//! concat buffer while writing slice B of the same buffer is the normal case here.
mod conv;
mod convt;
mod ema;
mod focal;
mod head;
mod resample;

pub use conv::{
    conv2d, conv2d_with, conv_kernel_choice, conv_kernels_for, conv_kernels_named, upload_conv, ConvKernel,
    ConvProblem, ConvWeights, Depthwise, DepthwiseRowQuad, Gemm, General, RowOctet, RowQuad, Tiled, CONV_KERNELS,
    GPU_CONV_KERNELS,
};
pub use convt::{
    conv_transpose2x2, conv_transpose2x2_with, upload_convt2x2, ConvTKernel, ConvTPixel, ConvTProblem, ConvTRowOctet,
    ConvTRowQuad, ConvTWeights, CONVT_KERNELS,
};
pub use ema::{ema, upload_ema, EmaTensors, EmaWeights, EMA_GN_EPS};
pub use focal::{focal_next, upload_focal, FocalTensors, FocalWeights, FOCAL_LN_EPS};
pub use head::head_decode;
pub use resample::{convert_precision, copy, maxpool, upsample_nearest};

use crate::error::{Error, Result};
use crate::gpu::{Gpu, Tensor};

/// Activation applied after bias (and before an optional residual add).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Act {
    None,
    Silu,
    Sigmoid,
    /// GELU in its exact erf form (PyTorch `nn.GELU()` default).
    Gelu,
}

impl Act {
    /// The code the kernels switch on (`include/activations.wgsl`, `apply_act`).
    pub(crate) fn code(self) -> u32 {
        match self {
            Act::None => 0,
            Act::Silu => 1,
            Act::Sigmoid => 2,
            Act::Gelu => 3,
        }
    }

    /// The same function on the CPU (reference for tests, and for tiny host-side work).
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Act::None => x,
            Act::Silu => x / (1.0 + (-x).exp()),
            Act::Sigmoid => 1.0 / (1.0 + (-x).exp()),
            Act::Gelu => 0.5 * x * (1.0 + erf(x as f64 / std::f64::consts::SQRT_2) as f32),
        }
    }
}

/// erf in f64 (Abramowitz-Stegun 7.1.26 refined by one Newton step is not needed: this series /
/// continued-fraction pair is accurate to ~1e-15), for CPU references.
pub fn erf(x: f64) -> f64 {
    let a = x.abs();
    let r = if a < 2.5 {
        // Maclaurin series: erf(x) = 2/sqrt(pi) * sum (-1)^n x^(2n+1) / (n! (2n+1))
        let mut term = a;
        let mut sum = a;
        let x2 = a * a;
        let mut n = 0.0;
        loop {
            n += 1.0;
            term *= -x2 / n;
            let t = term / (2.0 * n + 1.0);
            sum += t;
            if t.abs() < 1e-17 * sum.abs() {
                break;
            }
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else {
        // Continued fraction for erfc (Lentz), converges fast for a >= 2.5.
        let mut f = a;
        let mut c = a;
        let mut d = 0.0;
        for k in 1..200 {
            let an = k as f64 * 0.5;
            d = a + an * d;
            d = if d == 0.0 { 1e-300 } else { 1.0 / d };
            c = a + an / c;
            let delta = c * d;
            f *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (-a * a).exp() / (f * std::f64::consts::PI.sqrt())
    };
    if x < 0.0 {
        -r
    } else {
        r
    }
}

/// Convolution hyper-parameters (PyTorch `Conv2d` semantics; symmetric padding).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvParams {
    pub kh: u32,
    pub kw: u32,
    pub stride: u32,
    pub pad: u32,
    pub dilation: u32,
    pub groups: u32,
    pub act: Act,
}

impl ConvParams {
    /// A `k`×`k` conv with "same" padding (ultralytics autopad for odd k), stride `s`, no groups.
    pub fn square(k: u32, s: u32, act: Act) -> ConvParams {
        ConvParams { kh: k, kw: k, stride: s, pad: k / 2, dilation: 1, groups: 1, act }
    }

    /// Output (h, w) for an input of (h, w), or `None` when the window does not fit.
    pub fn out_size(&self, h: u32, w: u32) -> Option<(u32, u32)> {
        let eh = self.dilation * (self.kh - 1) + 1;
        let ew = self.dilation * (self.kw - 1) + 1;
        let (hp, wp) = (h + 2 * self.pad, w + 2 * self.pad);
        if self.stride == 0 || hp < eh || wp < ew {
            return None;
        }
        Some(((hp - eh) / self.stride + 1, (wp - ew) / self.stride + 1))
    }
}

// ---- helpers shared by the ops ----

fn model_err(label: &str, msg: impl std::fmt::Display) -> Error {
    Error::Model(format!("{label}: {msg}"))
}

/// The view must lie inside its buffer (of f32 elements).
fn check_view(gpu: &Gpu, label: &str, what: &str, t: &Tensor) -> Result<()> {
    check_view_in(label, what, t, gpu.precision().bytes())
}

/// [`check_view`] for a buffer of `elem_bytes`-byte elements (2 for f16 storage).
fn check_view_in(label: &str, what: &str, t: &Tensor, elem_bytes: u64) -> Result<()> {
    let elems = t.buffer.size() / elem_bytes;
    let end = t.offset as u64 + t.len() as u64;
    if end > elems {
        return Err(model_err(
            label,
            format!(
                "{what} view {:?} at offset {} ends at element {end}, past its buffer of {elems}",
                t.shape, t.offset
            ),
        ));
    }
    Ok(())
}

fn check_shape(gpu: &Gpu, label: &str, what: &str, t: &Tensor, want: [u32; 3]) -> Result<()> {
    check_shape_in(label, what, t, want, gpu.precision().bytes())
}

/// [`check_shape`] for a buffer of `elem_bytes`-byte elements.
fn check_shape_in(label: &str, what: &str, t: &Tensor, want: [u32; 3], elem_bytes: u64) -> Result<()> {
    if t.shape != want {
        return Err(model_err(label, format!("{what} has shape {:?}, expected {:?}", t.shape, want)));
    }
    check_view_in(label, what, t, elem_bytes)
}
