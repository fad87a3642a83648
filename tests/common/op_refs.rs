//! CPU references of the network's non-conv ops, in f64: max-pool, the Detect/Segment head
//! decode, the 2×2 transposed conv, the FocalNext block and EMA, shared by the kernel tests.
//! (Needs `mod conv_ref` from common/conv_ref.rs next to it.)
//!
//! FocalNext and EMA store intermediates (scratch tensors, EMA's pools, gates and statistics)
//! in the storage precision, so an f16 kernel is not one rounding away from the exact result.
//! Their references therefore compute [`Bounded`] values: the exact f64 value from the inputs
//! and weights as given, and a first-order bound on how far a kernel can be from it that rounds
//! where the kernel stores ([`Rounding::store`]) and computes the rest in f32
//! ([`Rounding::sum`], [`Rounding::func`]). With [`Rounding::EXACT`] every bound is 0.
#![allow(dead_code)] // each test uses the part it needs

use crate::conv_ref::{act64, conv_ref};
use crate::harness::Rng;
use std::ops::{Add, Div, Mul, Sub};
use tapvision::nn::ops::{Act, ConvParams, EmaTensors, FocalTensors};

/// A reference value `v` and a bound `e` on the error of a kernel's value of it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bounded {
    pub v: f64,
    pub e: f64,
}

impl Bounded {
    pub fn exact(v: f64) -> Bounded {
        Bounded { v, e: 0.0 }
    }

    /// Times the constant `k`.
    pub fn scale(self, k: f64) -> Bounded {
        Bounded { v: self.v * k, e: self.e * k.abs() }
    }

    /// `f(self)`, with `f` monotone on [v − e, v + e] or turning at `turn`: the bound is the
    /// largest change of `f` over that interval (endpoints and turning point).
    pub fn map(self, f: impl Fn(f64) -> f64, turn: Option<f64>) -> Bounded {
        let y = f(self.v);
        let mut e = (f(self.v + self.e) - y).abs().max((f(self.v - self.e) - y).abs());
        if let Some(t) = turn.filter(|t| (t - self.v).abs() <= self.e) {
            e = e.max((f(t) - y).abs());
        }
        Bounded { v: y, e }
    }
}

impl Add for Bounded {
    type Output = Bounded;
    fn add(self, o: Bounded) -> Bounded {
        Bounded { v: self.v + o.v, e: self.e + o.e }
    }
}

impl Sub for Bounded {
    type Output = Bounded;
    fn sub(self, o: Bounded) -> Bounded {
        Bounded { v: self.v - o.v, e: self.e + o.e }
    }
}

impl Mul for Bounded {
    type Output = Bounded;
    fn mul(self, o: Bounded) -> Bounded {
        Bounded { v: self.v * o.v, e: self.v.abs() * o.e + o.v.abs() * self.e + self.e * o.e }
    }
}

impl Div for Bounded {
    type Output = Bounded;
    fn div(self, o: Bounded) -> Bounded {
        let q = self.v / o.v;
        let room = o.v.abs() - o.e; // |divisor| at least this
        let e = if room > 0.0 { (self.e + q.abs() * o.e) / room } else { f64::INFINITY };
        Bounded { v: q, e }
    }
}

/// The values of `b`.
pub fn values(b: &[Bounded]) -> Vec<f64> {
    b.iter().map(|b| b.v).collect()
}

/// How a kernel rounds: `unit` per stored value (relative; `tiny` absolute, below the normal
/// range) and `arith` per f32 operation.
#[derive(Clone, Copy, Debug)]
pub struct Rounding {
    pub unit: f64,
    pub tiny: f64,
    pub arith: f64,
}

impl Rounding {
    /// No rounding at all: the plain f64 reference, every bound 0.
    pub const EXACT: Rounding = Rounding { unit: 0.0, tiny: 0.0, arith: 0.0 };
    /// f16 storage, f32 arithmetic. A stored value is rounded to nearest: at most 2⁻¹¹ of it
    /// (half an f16 ulp), 2⁻²⁵ absolute among the subnormals. An f32 operation is off by at most
    /// 2⁻²⁴ (a few ulp for exp and 1/sqrt); allowed 4× that, 2⁻²², per term of a sum and per
    /// function value, as tests/nn_gemm.rs allows its GEMM sums.
    pub const F16: Rounding = Rounding { unit: 1.0 / 2048.0, tiny: 1.0 / 33_554_432.0, arith: 1.0 / 4_194_304.0 };

    /// `b` written to storage (and read back).
    pub fn store(&self, b: Bounded) -> Bounded {
        Bounded { v: b.v, e: b.e + self.unit * (b.v.abs() + b.e) + self.tiny }
    }

    /// The f32 sum of `terms`: their bounds add, and any order of an f32 sum of n terms is
    /// within n·2⁻²⁴·Σ|t| of the exact sum.
    pub fn sum(&self, terms: impl IntoIterator<Item = Bounded>) -> Bounded {
        let (mut s, mut mag, mut n) = (Bounded::default(), 0.0, 0.0);
        for t in terms {
            s = s + t;
            mag += t.v.abs();
            n += 1.0;
        }
        Bounded { v: s.v, e: s.e + n * self.arith * mag }
    }

    /// `f(b)` evaluated in f32 ([`Bounded::map`] plus the evaluation's own error).
    pub fn func(&self, b: Bounded, f: impl Fn(f64) -> f64, turn: Option<f64>) -> Bounded {
        let y = b.map(f, turn);
        Bounded { v: y.v, e: y.e + self.arith * y.v.abs() }
    }
}

/// Where `a` turns (SiLU and GELU have one minimum), for [`Bounded::map`].
fn act_turn(a: Act) -> Option<f64> {
    match a {
        Act::Silu => Some(-1.278_464_542_761_074),
        Act::Gelu => Some(-0.751_791_524_693_564),
        Act::None | Act::Sigmoid => None,
    }
}

/// [`conv_ref`] on bounded inputs, output not yet stored: values from the values; bounds
/// Σ|w|·e(x) through the activation, plus the f32 sum of the K products and the bias
/// (K·2⁻²²·(Σ|w·x| + |b|)), plus the residual's.
#[allow(clippy::too_many_arguments)]
pub fn conv_bounded(
    x: &[Bounded],
    c_in: usize,
    h: usize,
    w: usize,
    wt: &[f32],
    b: &[f32],
    c_out: usize,
    p: ConvParams,
    res: Option<&[Bounded]>,
    r: &Rounding,
) -> Vec<Bounded> {
    let lin = ConvParams { act: Act::None, ..p };
    let f32s = |f: &dyn Fn(&Bounded) -> f64| x.iter().map(|v| f(v) as f32).collect::<Vec<f32>>();
    let (pre, _, _) = conv_ref(&f32s(&|v| v.v), c_in, h, w, wt, b, c_out, lin, None);
    let abs = |v: &[f32]| v.iter().map(|a| a.abs()).collect::<Vec<f32>>();
    let (ein, _, _) = conv_ref(&f32s(&|v| v.e), c_in, h, w, &abs(wt), &vec![0.0; c_out], c_out, lin, None);
    let (mag, _, _) = conv_ref(&f32s(&|v| v.v.abs()), c_in, h, w, &abs(wt), &abs(b), c_out, lin, None);
    let k = (c_in / p.groups as usize * (p.kh * p.kw) as usize + 1) as f64;
    (0..pre.len())
        .map(|i| {
            let z = Bounded { v: pre[i], e: ein[i] + k * r.arith * mag[i] };
            let y = r.func(z, |v| act64(p.act, v), act_turn(p.act));
            res.map_or(y, |res| y + res[i])
        })
        .collect()
}

/// PyTorch `MaxPool2d(k, s, pad)` (padding acts as -inf, floor mode) on CHW data.
pub fn maxpool_ref(
    x: &[f32],
    c: usize,
    h: usize,
    w: usize,
    k: usize,
    s: usize,
    pad: usize,
) -> (Vec<f64>, usize, usize) {
    let oh = (h + 2 * pad - k) / s + 1;
    let ow = (w + 2 * pad - k) / s + 1;
    let mut y = vec![0f64; c * oh * ow];
    for ch in 0..c {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut m = f64::NEG_INFINITY;
                for ky in 0..k {
                    for kx in 0..k {
                        let (iy, ix) = ((oy * s + ky) as i64 - pad as i64, (ox * s + kx) as i64 - pad as i64);
                        if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                            m = m.max(x[(ch * h + iy as usize) * w + ix as usize] as f64);
                        }
                    }
                }
                y[(ch * oh + oy) * ow + ox] = m;
            }
        }
    }
    (y, oh, ow)
}

/// Nearest upsample by 2 of CHW data.
pub fn upsample2_ref(x: &[f32], c: usize, h: usize, w: usize) -> Vec<f64> {
    let (oh, ow) = (2 * h, 2 * w);
    (0..c * oh * ow)
        .map(|i| {
            let (ch, yy, xx) = (i / (oh * ow), (i / ow) % oh, i % ow);
            x[(ch * h + yy / 2) * w + xx / 2] as f64
        })
        .collect()
}

/// ConvTranspose2d k2 s2 p0: `y[o, 2i+ky, 2j+kx] = b[o] + Σ_c x[c, i, j]·W[c, o, ky, kx]`.
pub fn convt_ref(x: &[f32], ci: usize, h: usize, w: usize, wt: &[f32], b: &[f32], co: usize) -> Vec<f64> {
    let (oh, ow) = (2 * h, 2 * w);
    let mut want = vec![0f64; co * oh * ow];
    for o in 0..co {
        for yy in 0..oh {
            for xx in 0..ow {
                let mut acc = b[o] as f64;
                for c in 0..ci {
                    acc +=
                        x[(c * h + yy / 2) * w + xx / 2] as f64 * wt[((c * co + o) * 2 + yy % 2) * 2 + xx % 2] as f64;
                }
                want[(o * oh + yy) * ow + xx] = acc;
            }
        }
    }
    want
}

/// ultralytics' export-mode decode for one level, in f64, into a [4+nc+nm, a_total] array.
#[allow(clippy::too_many_arguments)]
pub fn head_ref(
    out: &mut [f64],
    a_total: usize,
    a0: usize,
    bx: &[f32],
    cl: &[f32],
    mc: Option<&[f32]>,
    nc: usize,
    nm: usize,
    h: usize,
    w: usize,
    reg: usize,
    stride: f64,
) {
    let plane = h * w;
    for i in 0..plane {
        let (ax, ay) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        let mut d = [0f64; 4];
        for (side, ds) in d.iter_mut().enumerate() {
            let logits: Vec<f64> = (0..reg).map(|k| bx[(side * reg + k) * plane + i] as f64).collect();
            let m = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = logits.iter().map(|l| (l - m).exp()).collect();
            let s: f64 = e.iter().sum();
            *ds = e.iter().enumerate().map(|(k, v)| k as f64 * v / s).sum();
        }
        let (x1, y1, x2, y2) = (ax - d[0], ay - d[1], ax + d[2], ay + d[3]);
        let xywh = [(x1 + x2) / 2.0, (y1 + y2) / 2.0, x2 - x1, y2 - y1];
        for r in 0..4 {
            out[r * a_total + a0 + i] = xywh[r] * stride;
        }
        for c in 0..nc {
            out[(4 + c) * a_total + a0 + i] = 1.0 / (1.0 + (-(cl[c * plane + i] as f64)).exp());
        }
        for c in 0..nm {
            out[(4 + nc + c) * a_total + a0 + i] = mc.unwrap()[c * plane + i] as f64;
        }
    }
}

/// The FocalNextBlock `x + γ·pwconv2(GELU(pwconv1(LN_c(b))))`, `b = dw3(a) + a`,
/// `a = dw7(x) + x`. Rounded as the kernels store: `a`, `b`, the normalised `b` (before the
/// LayerNorm affine, which the kernels fold into pwconv1), the hidden layer and the output.
pub fn focal_ref(x: &[f32], c: usize, h: usize, w: usize, t: &FocalTensors, r: &Rounding) -> Vec<Bounded> {
    let dw = ConvParams { kh: 7, kw: 7, stride: 1, pad: 3, dilation: 1, groups: c as u32, act: Act::None };
    let xb: Vec<Bounded> = x.iter().map(|&v| Bounded::exact(v as f64)).collect();
    let stored = |v: Vec<Bounded>| v.into_iter().map(|v| r.store(v)).collect::<Vec<_>>();
    let a = stored(conv_bounded(&xb, c, h, w, t.dw_w, t.dw_b, c, dw, Some(&xb), r));
    let dw3 = ConvParams { pad: 9, dilation: 3, ..dw };
    let b = stored(conv_bounded(&a, c, h, w, t.dw3_w, t.dw3_b, c, dw3, Some(&a), r));
    let plane = h * w;
    let mut out = vec![Bounded::default(); c * plane];
    for i in 0..plane {
        let v: Vec<Bounded> = (0..c).map(|ch| b[ch * plane + i]).collect();
        let mean = r.sum(v.iter().copied()).scale(1.0 / c as f64);
        let var = r.sum(v.iter().map(|&z| (z - mean) * (z - mean))).scale(1.0 / c as f64);
        let rstd = r.func(var, |s| 1.0 / (s + 1e-6).sqrt(), None);
        let n: Vec<Bounded> = (0..c)
            .map(|ch| {
                let z = r.store(r.func((v[ch] - mean) * rstd, |z| z, None));
                z.scale(t.norm_w[ch] as f64) + Bounded::exact(t.norm_b[ch] as f64)
            })
            .collect();
        // pwconv1's pre-activations and GELU, stored
        let w1 = |j: usize, k: usize| t.pw1_w[j * c + k] as f64;
        let pre: Vec<Bounded> = (0..4 * c)
            .map(|j| {
                let terms = (0..c).map(|k| n[k].scale(w1(j, k)));
                r.sum(std::iter::once(Bounded::exact(t.pw1_b[j] as f64)).chain(terms))
            })
            .collect();
        let gelu = |v: f64| act64(Act::Gelu, v);
        let hid: Vec<Bounded> = pre.iter().map(|&z| r.store(r.func(z, gelu, act_turn(Act::Gelu)))).collect();
        // A tighter first-order bound of pwconv2's sum than the running one (Σ|w2|·e(hid)
        // takes |·| of every path from n twice): n's errors through the composite Jacobian
        // Σ_j w2·GELU'(pre_j)·w1, one signed sum per n_k; the rest per hidden unit: pre's own
        // f32 sum through |GELU'|, GELU's curvature (|GELU''| ≤ 0.8) over pre's whole bound,
        // and the GELU and the store of hid (|GELU'| ≤ 1.13).
        let slope: Vec<f64> = pre.iter().map(|z| gelu_slope(z.v)).collect();
        let own: Vec<f64> = (0..4 * c)
            .map(|j| {
                let from_n: f64 = (0..c).map(|k| w1(j, k).abs() * n[k].e).sum();
                let local = r.store(r.func(Bounded::exact(pre[j].v), gelu, None)).e;
                slope[j].abs() * (pre[j].e - from_n) + 0.4 * pre[j].e * pre[j].e + local + r.unit * 1.13 * pre[j].e
            })
            .collect();
        for o in 0..c {
            let w2 = |j: usize| t.pw2_w[o * 4 * c + j] as f64;
            let terms = (0..4 * c).map(|j| hid[j].scale(w2(j)));
            let mut z = r.sum(std::iter::once(Bounded::exact(t.pw2_b[o] as f64)).chain(terms));
            let via_n: f64 =
                (0..c).map(|k| (0..4 * c).map(|j| w2(j) * slope[j] * w1(j, k)).sum::<f64>().abs() * n[k].e).sum();
            let mag: f64 = (t.pw2_b[o] as f64).abs() + (0..4 * c).map(|j| (w2(j) * hid[j].v).abs()).sum::<f64>();
            let tight =
                via_n + (0..4 * c).map(|j| w2(j).abs() * own[j]).sum::<f64>() + (4 * c + 1) as f64 * r.arith * mag;
            z.e = z.e.min(tight);
            if let Some(g) = t.gamma {
                z = z.scale(g[o] as f64);
            }
            out[o * plane + i] = r.store(Bounded::exact(x[o * plane + i] as f64) + z);
        }
    }
    out
}

/// GELU'(x) = Φ(x) + x·φ(x).
fn gelu_slope(x: f64) -> f64 {
    let cdf = 0.5 * (1.0 + tapvision::nn::ops::erf(x / std::f64::consts::SQRT_2));
    cdf + x * (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// The softmax of `v`.
fn softmax(v: &[f64]) -> Vec<f64> {
    let m = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = v.iter().map(|z| (z - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.into_iter().map(|z| z / s).collect()
}

/// EMA (docs/reference-semantics.md §ema) on CHW data. Rounded as ema.wgsl and the convs
/// store: the pools, the gates, the GroupNorm mean and 1/std, x2, and s2 three times (the
/// channel means of x2, their exps, the quotients), and the output.
pub fn ema_ref(x: &[f32], c: usize, h: usize, w: usize, t: &EmaTensors, r: &Rounding) -> Vec<Bounded> {
    let cg = t.gn_w.len();
    let groups = c / cg;
    let (n, hw1) = (h * w, h + w);
    let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
    let stored = |v: Vec<Bounded>| v.into_iter().map(|v| r.store(v)).collect::<Vec<_>>();
    let mut out = vec![Bounded::default(); c * n];
    for k in 0..groups {
        let g: Vec<Bounded> = x[k * cg * n..(k + 1) * cg * n].iter().map(|&v| Bounded::exact(v as f64)).collect();
        // directional pools as a [cg, 1, h + w] map: the row means, then the column means
        let mut pools = vec![Bounded::default(); cg * hw1];
        for ch in 0..cg {
            let at = |yy: usize, xx: usize| g[ch * n + yy * w + xx];
            for yy in 0..h {
                pools[ch * hw1 + yy] = r.store(r.sum((0..w).map(|xx| at(yy, xx))).scale(1.0 / w as f64));
            }
            for xx in 0..w {
                pools[ch * hw1 + h + xx] = r.store(r.sum((0..h).map(|yy| at(yy, xx))).scale(1.0 / h as f64));
            }
        }
        // the shared 1x1 conv and sigmoid over the pools: the row and column gates
        let one = ConvParams { kh: 1, kw: 1, stride: 1, pad: 0, dilation: 1, groups: 1, act: Act::Sigmoid };
        let gates = stored(conv_bounded(&pools, cg, 1, hw1, t.conv1x1_w, t.conv1x1_b, cg, one, None, r));
        let gated: Vec<Bounded> = (0..cg * n)
            .map(|i| {
                let (o, yy, xx) = (i / n, (i % n) / w, i % w);
                r.func(g[i] * gates[o * hw1 + yy] * gates[o * hw1 + h + xx], |z| z, None)
            })
            .collect();
        // GroupNorm(num_groups = num_channels): per channel over h*w
        let mut x1 = vec![Bounded::default(); cg * n];
        for o in 0..cg {
            let s = &gated[o * n..(o + 1) * n];
            let mean = r.sum(s.iter().copied()).scale(1.0 / n as f64);
            let var = r.sum(s.iter().map(|&v| (v - mean) * (v - mean))).scale(1.0 / n as f64);
            let rstd = r.store(r.func(var, |v| 1.0 / (v + 1e-5).sqrt(), None));
            let mean = r.store(mean);
            for i in 0..n {
                x1[o * n + i] = ((s[i] - mean) * rstd).scale(t.gn_w[o] as f64) + Bounded::exact(t.gn_b[o] as f64);
            }
        }
        let three = ConvParams { kh: 3, kw: 3, pad: 1, act: Act::None, ..one };
        let x2 = stored(conv_bounded(&g, cg, h, w, t.conv3x3_w, t.conv3x3_b, cg, three, None, r));
        // s1: the softmax of the channel means of x1, which are exactly β; the kernel takes it
        // from its upload (softmax(β) in f32), so it carries no bound from the x1 it never reads
        let m1: Vec<f64> =
            (0..cg).map(|o| x1[o * n..(o + 1) * n].iter().map(|b| b.v).sum::<f64>() / n as f64).collect();
        let s1: Vec<Bounded> = softmax(&m1).into_iter().map(|v| Bounded { v, e: r.arith * v }).collect();
        // s2: the softmax of the channel means of x2 (softmax is shift-invariant, so the shift
        // by the max costs the bound nothing)
        let m2: Vec<Bounded> =
            (0..cg).map(|o| r.store(r.sum(x2[o * n..(o + 1) * n].iter().copied()).scale(1.0 / n as f64))).collect();
        let top = Bounded::exact(m2.iter().map(|m| m.v).fold(f64::NEG_INFINITY, f64::max));
        let ex: Vec<Bounded> = m2.iter().map(|&m| r.func(m - top, f64::exp, None)).collect();
        let tot = r.sum(ex.iter().copied());
        let s2: Vec<Bounded> = ex.iter().map(|&e| r.store(r.store(e) / tot)).collect();
        for i in 0..n {
            let wm = r.sum((0..cg).flat_map(|o| [s1[o] * x2[o * n + i], s2[o] * x1[o * n + i]]));
            let gate = r.func(wm, sig, None);
            for o in 0..cg {
                out[(k * cg + o) * n + i] = r.store(g[o * n + i] * gate);
            }
        }
    }
    out
}

/// A random EMA case on `c` channels in groups of `cg`: the input (c·h·w values) and the six
/// weight tensors in [`EmaTensors`] order. `store` is applied to what the kernels keep in the
/// storage precision (the input and the two conv weights).
pub fn random_ema(
    rng: &mut Rng,
    c: usize,
    cg: usize,
    h: usize,
    w: usize,
    store: impl Fn(Vec<f32>) -> Vec<f32>,
) -> (Vec<f32>, [Vec<f32>; 6]) {
    let x = store(rng.vec(c * h * w, -1.0, 2.0));
    let v = [
        rng.vec(cg, 0.5, 1.5),
        rng.vec(cg, -0.5, 0.5),
        store(rng.vec(cg * cg, -0.8, 0.8)),
        rng.vec(cg, -0.3, 0.3),
        store(rng.vec(cg * cg * 9, -0.4, 0.4)),
        rng.vec(cg, -0.3, 0.3),
    ];
    (x, v)
}

/// The [`EmaTensors`] view of [`random_ema`]'s weights.
pub fn ema_tensors(c: usize, v: &[Vec<f32>; 6]) -> EmaTensors<'_> {
    EmaTensors {
        c: c as u32,
        gn_w: &v[0],
        gn_b: &v[1],
        conv1x1_w: &v[2],
        conv1x1_b: &v[3],
        conv3x3_w: &v[4],
        conv3x3_b: &v[5],
    }
}
