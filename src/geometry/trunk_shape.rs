//! The trunk's section shape shared by every slice, fitted to all slices' points at once
//! ([`super::FitMethod::Cylinder`]): one centre per slice, and for the whole trunk a mean radius
//! linear in height and — for the elliptic model — one axis ratio and one major-axis direction.
//! Levenberg–Marquardt on the Sampson distance of every point; the normal equations have one
//! 2×2 block per slice and a small block of shared parameters, so each step eliminates the
//! slices' centres (a Schur complement) and solves only the shared block.
use super::fit::{solve, Poly};

/// A slice's points in its plane and its height along the axis.
pub(crate) type Slice<'a> = (&'a [[f64; 2]], f64);

/// The fitted shape: per-slice centres and the shared parameters.
#[derive(Clone, Debug)]
pub(crate) struct SharedFit {
    pub centres: Vec<[f64; 2]>,
    /// Mean radius r(h) = r0 + r1·(h − h_mid)/h_half.
    pub r: [f64; 2],
    pub h_mid: f64,
    pub h_half: f64,
    /// The semi-axes are r·e^(−s) along the direction at angle `phi` and r·e^(s) across it
    /// (s = ln √(minor/major) when `phi` is the major direction); 0 for the round model.
    pub s: f64,
    pub phi: f64,
    /// Sum of squared Sampson distances, mm².
    pub cost: f64,
    /// Points the fit was made to (set by [`refine`]).
    pub points: usize,
}

impl SharedFit {
    /// A start for [`refine`]: the slices' centres, the mean radius as a line in height (a
    /// degree-1 [`Poly`]), and the shape's s and phi.
    pub fn start(centres: Vec<[f64; 2]>, radius: &Poly, s: f64, phi: f64) -> SharedFit {
        SharedFit {
            centres,
            r: [radius.coef[0], radius.coef.get(1).copied().unwrap_or(0.0)],
            h_mid: radius.shift,
            h_half: radius.scale,
            s,
            phi,
            cost: f64::INFINITY,
            points: 0,
        }
    }

    pub fn radius_at(&self, h: f64) -> f64 {
        self.r[0] + self.r[1] * (h - self.h_mid) / self.h_half
    }

    /// Semi-axes (major, minor) and the unit major direction.
    pub fn axes_at(&self, h: f64) -> ([f64; 2], [f64; 2]) {
        let r = self.radius_at(h);
        let (along, across) = (r * (-self.s).exp(), r * self.s.exp());
        let u = [self.phi.cos(), self.phi.sin()];
        if along >= across {
            ([along, across], u)
        } else {
            ([across, along], [-u[1], u[0]])
        }
    }

    /// Sum of squared Sampson distances of one slice's points around its centre.
    pub fn slice_cost(&self, pts: &[[f64; 2]], k: usize, h: f64) -> f64 {
        let m = self.form(h).0;
        pts.iter().map(|p| sampson(p, self.centres[k], m).0.powi(2)).sum()
    }

    /// Each slice's points within `k_sigma` robust standard deviations (1.4826 × the median
    /// absolute Sampson distance over all points) of this fit; `None` for a slice that would keep
    /// fewer than `min_points`: kept whole, it would bring back the very points found far off,
    /// and the shared shape is fitted to every slice's points at once.
    pub fn inliers(&self, slices: &[Slice], k_sigma: f64, min_points: usize) -> Vec<Option<Vec<[f64; 2]>>> {
        let dist: Vec<Vec<f64>> = slices
            .iter()
            .enumerate()
            .map(|(k, (pts, h))| {
                let m = self.form(*h).0;
                pts.iter().map(|p| sampson(p, self.centres[k], m).0.abs()).collect()
            })
            .collect();
        let mut all: Vec<f64> = dist.iter().flatten().copied().collect();
        if all.is_empty() {
            return slices.iter().map(|(p, _)| Some(p.to_vec())).collect();
        }
        let mid = all.len() / 2;
        let median = *all.select_nth_unstable_by(mid, f64::total_cmp).1;
        let limit = k_sigma * 1.4826 * median;
        slices
            .iter()
            .zip(&dist)
            .map(|((pts, _), d)| {
                let kept: Vec<[f64; 2]> = pts.iter().zip(d).filter(|(_, &e)| e <= limit).map(|(p, _)| *p).collect();
                (kept.len() >= min_points).then_some(kept)
            })
            .collect()
    }

    /// The quadratic form M at height h (dᵀ·M·d = 1 on the section), and its derivatives in
    /// the shared parameters (r0, r1, s, phi).
    fn form(&self, h: f64) -> ([f64; 3], [[f64; 3]; 4]) {
        let t = (h - self.h_mid) / self.h_half;
        let r = self.radius_at(h);
        let (ia, ib) = ((2.0 * self.s).exp() / (r * r), (-2.0 * self.s).exp() / (r * r));
        let (u0, u1) = (self.phi.cos(), self.phi.sin());
        let m = [ia * u0 * u0 + ib * u1 * u1, (ia - ib) * u0 * u1, ia * u1 * u1 + ib * u0 * u0];
        let dr = m.map(|v| -2.0 * v / r);
        let ds = [2.0 * (ia * u0 * u0 - ib * u1 * u1), 2.0 * (ia + ib) * u0 * u1, 2.0 * (ia * u1 * u1 - ib * u0 * u0)];
        let dphi = [2.0 * u0 * u1 * (ib - ia), (ia - ib) * (u0 * u0 - u1 * u1), 2.0 * u0 * u1 * (ia - ib)];
        (m, [dr, dr.map(|v| v * t), ds, dphi])
    }
}

/// Sampson distance F/|∇F| of p for centre c and form m, with its gradient in c and in the
/// form's three entries.
fn sampson(p: &[f64; 2], c: [f64; 2], m: [f64; 3]) -> (f64, [f64; 2], [f64; 3]) {
    let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
    let (gx, gy) = (m[0] * dx + m[1] * dy, m[1] * dx + m[2] * dy);
    let f = dx * gx + dy * gy - 1.0;
    let norm = (gx * gx + gy * gy).sqrt().max(1e-12);
    // G = |∇F| = 2|g|; r = F/G, and ∂r = (∂F·G − F·∂G)/G² = ∂F/G − r·∂G/G.
    let inv_g = 0.5 / norm;
    let r = f * inv_g;
    let k = 2.0 * r * inv_g / norm;
    // Centre: ∂F/∂c = −2g, ∂G/∂c = −2·M·g/|g|.
    let (hx, hy) = (m[0] * gx + m[1] * gy, m[1] * gx + m[2] * gy);
    let dc = [-2.0 * gx * inv_g + k * hx, -2.0 * gy * inv_g + k * hy];
    // Form entries: ∂F/∂m = (dx², 2·dx·dy, dy²); ∂g/∂m0 = (dx, 0), ∂g/∂m1 = (dy, dx),
    // ∂g/∂m2 = (0, dy); ∂G/∂m = 2·g·∂g/∂m/|g|.
    let df = [dx * dx, 2.0 * dx * dy, dy * dy];
    let dgn = [gx * dx, gx * dy + gy * dx, gy * dy];
    let dm = [0, 1, 2].map(|j| df[j] * inv_g - k * dgn[j]);
    (r, dc, dm)
}

/// One slice's part of the normal equations: JᵀJ of its centre (a00, a01, a11), the centre's
/// coupling to the shared parameters (2 × 4), −Jᵀr of the centre; and its share of the shared
/// block and of the cost.
#[derive(Clone, Copy, Default)]
struct SliceBlock {
    d: [f64; 3],
    e: [[f64; 4]; 2],
    bc: [f64; 2],
    g: [[f64; 4]; 4],
    bg: [f64; 4],
    cost: f64,
}

/// Normal equations with one 2×2 block per slice and `ng` shared parameters.
struct Blocks {
    ng: usize,
    slices: Vec<SliceBlock>,
    g: [[f64; 4]; 4],
    bg: [f64; 4],
    cost: f64,
}

/// The cost of `fit` over `slices` and its normal equations (slices in parallel).
fn evaluate(fit: &SharedFit, slices: &[Slice], ng: usize) -> Blocks {
    use rayon::prelude::*;
    let per_slice: Vec<SliceBlock> = slices
        .par_iter()
        .enumerate()
        .map(|(k, (pts, h))| {
            let (m, dmg) = fit.form(*h);
            let mut b = SliceBlock::default();
            for p in pts.iter() {
                let (r, dc, dm) = sampson(p, fit.centres[k], m);
                b.cost += r * r;
                let jg: [f64; 4] = std::array::from_fn(|q| dm[0] * dmg[q][0] + dm[1] * dmg[q][1] + dm[2] * dmg[q][2]);
                b.d = [b.d[0] + dc[0] * dc[0], b.d[1] + dc[0] * dc[1], b.d[2] + dc[1] * dc[1]];
                b.bc = [b.bc[0] - dc[0] * r, b.bc[1] - dc[1] * r];
                for q in 0..ng {
                    b.e[0][q] += dc[0] * jg[q];
                    b.e[1][q] += dc[1] * jg[q];
                    b.bg[q] -= jg[q] * r;
                    for w in q..ng {
                        b.g[q][w] += jg[q] * jg[w];
                    }
                }
            }
            b
        })
        .collect();
    // Summed in slice order, so the result does not depend on the thread count.
    let mut out = Blocks { ng, slices: Vec::new(), g: [[0.0; 4]; 4], bg: [0.0; 4], cost: 0.0 };
    for b in &per_slice {
        out.cost += b.cost;
        for q in 0..4 {
            out.bg[q] += b.bg[q];
            for w in q..4 {
                out.g[q][w] += b.g[q][w];
            }
        }
    }
    // The slices filled the upper triangle only.
    for q in 0..4 {
        for w in 0..q {
            out.g[q][w] = out.g[w][q];
        }
    }
    out.slices = per_slice;
    out
}

/// The damped step (centres, shared) from the normal equations, by eliminating the centres.
fn step(b: &Blocks, lambda: f64) -> Option<(Vec<[f64; 2]>, [f64; 4])> {
    let ng = b.ng;
    let mut s = vec![0.0; ng * ng];
    let mut rhs = vec![0.0; ng];
    for q in 0..ng {
        // The floor keeps a parameter the data does not see (the direction of a round shape)
        // from making the system singular.
        s[q * ng + q] = b.g[q][q] * (1.0 + lambda) + lambda * 1e-9;
        for w in 0..ng {
            if w != q {
                s[q * ng + w] = b.g[q][w];
            }
        }
        rhs[q] = b.bg[q];
    }
    // D_k⁻¹ of each damped centre block, then S = G − Σ Eᵀ D⁻¹ E and rhs = bg − Σ Eᵀ D⁻¹ bc.
    let mut inv = Vec::with_capacity(b.slices.len());
    for sb in &b.slices {
        let d = sb.d;
        let (a0, a1, a2) = (d[0] * (1.0 + lambda), d[1], d[2] * (1.0 + lambda));
        let det = a0 * a2 - a1 * a1;
        if !(det.abs() > 1e-300) {
            return None;
        }
        let di = [a2 / det, -a1 / det, a0 / det];
        let e = &sb.e;
        // D⁻¹·E (2 × ng) and D⁻¹·bc.
        let de: [[f64; 4]; 2] = [
            std::array::from_fn(|q| di[0] * e[0][q] + di[1] * e[1][q]),
            std::array::from_fn(|q| di[1] * e[0][q] + di[2] * e[1][q]),
        ];
        let db = [di[0] * sb.bc[0] + di[1] * sb.bc[1], di[1] * sb.bc[0] + di[2] * sb.bc[1]];
        for q in 0..ng {
            for w in 0..ng {
                s[q * ng + w] -= e[0][q] * de[0][w] + e[1][q] * de[1][w];
            }
            rhs[q] -= e[0][q] * db[0] + e[1][q] * db[1];
        }
        inv.push((de, db));
    }
    let dg = solve(s, rhs)?;
    let mut shared = [0.0; 4];
    shared[..ng].copy_from_slice(&dg);
    let centres = inv
        .iter()
        .map(|(de, db)| {
            let corr = |row: &[f64; 4]| (0..ng).map(|q| row[q] * shared[q]).sum::<f64>();
            [db[0] - corr(&de[0]), db[1] - corr(&de[1])]
        })
        .collect();
    Some((centres, shared))
}

/// Levenberg–Marquardt from `start` over `slices`; `elliptic` frees s and phi (else the shape
/// stays round). None when no step can be taken at all (degenerate data).
pub(crate) fn refine(slices: &[Slice], start: SharedFit, elliptic: bool) -> Option<SharedFit> {
    let ng = if elliptic { 4 } else { 2 };
    let valid = |f: &SharedFit| {
        f.s.abs() < 1.0
            && slices.iter().all(|(_, h)| f.radius_at(*h) > 0.0)
            && f.centres.iter().flatten().all(|v| v.is_finite())
    };
    let mut fit = SharedFit { points: slices.iter().map(|(p, _)| p.len()).sum(), ..start };
    let mut blocks = evaluate(&fit, slices, ng);
    fit.cost = blocks.cost;
    let mut lambda = 1e-3;
    for _ in 0..100 {
        let mut improved = false;
        for _ in 0..12 {
            let Some((dc, dg)) = step(&blocks, lambda) else { break };
            let mut next = fit.clone();
            for (c, d) in next.centres.iter_mut().zip(&dc) {
                c[0] += d[0];
                c[1] += d[1];
            }
            next.r = [fit.r[0] + dg[0], fit.r[1] + dg[1]];
            if elliptic {
                next.s = fit.s + dg[2];
                next.phi = fit.phi + dg[3];
            }
            if !valid(&next) {
                lambda *= 10.0;
                continue;
            }
            let trial = evaluate(&next, slices, ng);
            if trial.cost < fit.cost {
                improved = fit.cost - trial.cost > 1e-12 * fit.cost;
                next.cost = trial.cost;
                (fit, blocks) = (next, trial);
                lambda = (lambda * 0.3).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    fit.cost.is_finite().then_some(fit)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic gradients of the Sampson distance (in the centre, the form, and through the
    /// form in the shared parameters) against central differences.
    #[test]
    fn gradients_match_finite_differences() {
        let fit = SharedFit {
            centres: vec![[3.0, -2.0]],
            r: [140.0, 6.0],
            h_mid: 10.0,
            h_half: 200.0,
            s: -0.07,
            phi: 0.4,
            cost: 0.0,
            points: 1,
        };
        let h = 90.0;
        let p = [120.0, 70.0];
        let (m, dmg) = fit.form(h);
        let (_, dc, dm) = sampson(&p, fit.centres[0], m);
        let eps = 1e-6;
        let at = |f: &SharedFit, c: [f64; 2]| sampson(&p, c, f.form(h).0).0;
        for i in 0..2 {
            let (mut lo, mut hi) = (fit.centres[0], fit.centres[0]);
            lo[i] -= eps;
            hi[i] += eps;
            let num = (at(&fit, hi) - at(&fit, lo)) / (2.0 * eps);
            assert!((num - dc[i]).abs() < 1e-6 * (1.0 + num.abs()), "centre {i}: {num} vs {}", dc[i]);
        }
        let shared: [fn(&mut SharedFit, f64); 4] =
            [|f, d| f.r[0] += d, |f, d| f.r[1] += d, |f, d| f.s += d, |f, d| f.phi += d];
        for (q, bump) in shared.iter().enumerate() {
            let (mut lo, mut hi) = (fit.clone(), fit.clone());
            bump(&mut lo, -eps);
            bump(&mut hi, eps);
            let num = (at(&hi, fit.centres[0]) - at(&lo, fit.centres[0])) / (2.0 * eps);
            let analytic: f64 = (0..3).map(|j| dm[j] * dmg[q][j]).sum();
            assert!((num - analytic).abs() < 1e-6 * (1.0 + num.abs()), "shared {q}: {num} vs {analytic}");
        }
    }

    /// A slice left with fewer than `min_points` near the fit is left out, not kept whole with
    /// the points the fit found far off.
    #[test]
    fn a_slice_with_too_few_inliers_is_left_out() {
        let fit = SharedFit {
            centres: vec![[0.0, 0.0]; 2],
            r: [100.0, 0.0],
            h_mid: 0.0,
            h_half: 1.0,
            s: 0.0,
            phi: 0.0,
            cost: 0.0,
            points: 0,
        };
        let on = |k: usize, dr: f64| {
            let t = 0.05 * k as f64;
            [(100.0 + dr) * t.cos(), (100.0 + dr) * t.sin()]
        };
        // slice 0: 40 points within ±1 mm; slice 1: 15 on the surface, 10 80 mm outside
        let a: Vec<[f64; 2]> = (0..40).map(|k| on(k, if k % 2 == 0 { 1.0 } else { -1.0 })).collect();
        let b: Vec<[f64; 2]> = (0..25).map(|k| on(k, if k < 15 { 0.5 } else { 80.0 })).collect();
        let kept = fit.inliers(&[(&a, 0.0), (&b, 20.0)], 3.0, 20);
        assert_eq!(kept[0].as_ref().map(Vec::len), Some(40));
        assert!(kept[1].is_none(), "{:?}", kept[1].as_ref().map(Vec::len));
        // with a lower minimum the slice keeps its 15 surface points only
        let kept = fit.inliers(&[(&a, 0.0), (&b, 20.0)], 3.0, 10);
        assert_eq!(kept[1].as_ref().map(Vec::len), Some(15));
    }
}
