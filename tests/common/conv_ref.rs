//! CPU references of the convolution kernels, in f64: PyTorch Conv2d with the fused epilogue
//! (bias, activation, residual added after the activation), shared by the kernel tests.
use tapvision::nn::ops::{self, Act, ConvParams};

/// The activation `a` in f64.
pub fn act64(a: Act, x: f64) -> f64 {
    match a {
        Act::None => x,
        Act::Silu => x / (1.0 + (-x).exp()),
        Act::Sigmoid => 1.0 / (1.0 + (-x).exp()),
        Act::Gelu => 0.5 * x * (1.0 + ops::erf(x / std::f64::consts::SQRT_2)),
    }
}

/// PyTorch Conv2d (+ bias, act, residual after act) on CHW data, in f64.
#[allow(clippy::too_many_arguments)]
pub fn conv_ref(
    x: &[f32],
    c_in: usize,
    h: usize,
    w: usize,
    wt: &[f32],
    b: &[f32],
    c_out: usize,
    p: ConvParams,
    res: Option<&[f32]>,
) -> (Vec<f64>, usize, usize) {
    let (kh, kw, s, pad, d, g) =
        (p.kh as usize, p.kw as usize, p.stride as usize, p.pad as i64, p.dilation as usize, p.groups as usize);
    let oh = (h + 2 * pad as usize - d * (kh - 1) - 1) / s + 1;
    let ow = (w + 2 * pad as usize - d * (kw - 1) - 1) / s + 1;
    let (cin_pg, cout_pg) = (c_in / g, c_out / g);
    let mut y = vec![0f64; c_out * oh * ow];
    for co in 0..c_out {
        let grp = co / cout_pg;
        for oy in 0..oh {
            for ox in 0..ow {
                let mut acc = b[co] as f64;
                for ci in 0..cin_pg {
                    let cx = grp * cin_pg + ci;
                    for ky in 0..kh {
                        let iy = (oy * s + ky * d) as i64 - pad;
                        if iy < 0 || iy >= h as i64 {
                            continue;
                        }
                        for kx in 0..kw {
                            let ix = (ox * s + kx * d) as i64 - pad;
                            if ix < 0 || ix >= w as i64 {
                                continue;
                            }
                            acc += wt[((co * cin_pg + ci) * kh + ky) * kw + kx] as f64
                                * x[(cx * h + iy as usize) * w + ix as usize] as f64;
                        }
                    }
                }
                let i = (co * oh + oy) * ow + ox;
                y[i] = act64(p.act, acc) + res.map_or(0.0, |r| r[i] as f64);
            }
        }
    }
    (y, oh, ow)
}
