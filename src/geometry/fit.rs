//! Small f64 least-squares tools for the skeleton and the tapping line: a dense solver, the
//! 3×3 symmetric eigenproblem (PCA), circle fits (Taubin, geometric), the paper's 5-parameter
//! conic, polynomial fits on a normalised abscissa and the cubic smoothing spline.
//!
//! Every fit centres and scales its data first (docs/reference-semantics.md §conic-fit-numerics: raw millimetre
//! coordinates make the design matrices ill-conditioned; f32 normal equations fail outright).

/// Solve the square system `a · x = b` (row-major n×n) by Gaussian elimination with partial
/// pivoting. None when singular.
pub fn solve(mut a: Vec<f64>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))?;
        let scale = (0..n).map(|j| a[col * n + j].abs()).fold(0.0, f64::max).max(1e-300);
        if a[piv * n + col].abs() <= 1e-13 * scale {
            return None;
        }
        if piv != col {
            for j in 0..n {
                a.swap(piv * n + j, col * n + j);
            }
            b.swap(piv, col);
        }
        let d = a[col * n + col];
        for i in col + 1..n {
            let f = a[i * n + col] / d;
            if f != 0.0 {
                for j in col..n {
                    a[i * n + j] -= f * a[col * n + j];
                }
                b[i] -= f * b[col];
            }
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|j| a[i * n + j] * x[j]).sum();
        x[i] = (b[i] - s) / a[i * n + i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Least squares min |A x − y| through the normal equations (callers pass well-scaled A).
pub fn least_squares(rows: &[Vec<f64>], y: &[f64]) -> Option<Vec<f64>> {
    let m = rows.first()?.len();
    let mut ata = vec![0.0; m * m];
    let mut aty = vec![0.0; m];
    for (r, &yi) in rows.iter().zip(y) {
        for i in 0..m {
            aty[i] += r[i] * yi;
            for j in 0..m {
                ata[i * m + j] += r[i] * r[j];
            }
        }
    }
    solve(ata, aty)
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations: eigenvalues in
/// descending order with unit eigenvectors (columns of the returned `vectors`, i.e. `vectors[k]`).
pub fn sym_eigen3(m: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]; // v[row][col]
    for _ in 0..50 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        if off < 1e-30 * (a[0][0].powi(2) + a[1][1].powi(2) + a[2][2].powi(2)).max(1e-300) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A ← Jᵀ A J
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]));
    let vals = [a[idx[0]][idx[0]], a[idx[1]][idx[1]], a[idx[2]][idx[2]]];
    let vecs = idx.map(|k| [v[0][k], v[1][k], v[2][k]]);
    (vals, vecs)
}

/// Mean and RMS distance from the mean of 2D points: the normalisation every 2D fit uses.
fn normalise(pts: &[[f64; 2]]) -> ([f64; 2], f64) {
    let n = pts.len() as f64;
    let m = [pts.iter().map(|p| p[0]).sum::<f64>() / n, pts.iter().map(|p| p[1]).sum::<f64>() / n];
    let s = (pts.iter().map(|p| (p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2)).sum::<f64>() / n).sqrt();
    (m, if s > 0.0 { s } else { 1.0 })
}

/// A fitted circle or ellipse centre with its size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fit2 {
    pub center: [f64; 2],
    /// Circle radius, or for the conic the geometric mean of the semi-axes.
    pub radius: f64,
    /// Semi-axes (major, minor); equal for a circle.
    pub axes: [f64; 2],
    /// Unit direction of the major axis ([1, 0] for a circle).
    pub major_dir: [f64; 2],
    /// RMS geometric residual (circle) or algebraic residual scaled to mm (conic).
    pub rms: f64,
}

/// Taubin's algebraic circle fit (Newton on its characteristic polynomial, after Chernov).
/// Robust on partial arcs. Needs ≥ 3 non-collinear points.
pub fn circle_taubin(pts: &[[f64; 2]]) -> Option<Fit2> {
    if pts.len() < 3 {
        return None;
    }
    let (m, s) = normalise(pts);
    let n = pts.len() as f64;
    let (mut mxx, mut myy, mut mxy, mut mxz, mut myz, mut mzz) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for p in pts {
        let x = (p[0] - m[0]) / s;
        let y = (p[1] - m[1]) / s;
        let z = x * x + y * y;
        mxx += x * x;
        myy += y * y;
        mxy += x * y;
        mxz += x * z;
        myz += y * z;
        mzz += z * z;
    }
    let (mxx, myy, mxy, mxz, myz, mzz) = (mxx / n, myy / n, mxy / n, mxz / n, myz / n, mzz / n);
    let mz = mxx + myy;
    let cov_xy = mxx * myy - mxy * mxy;
    let var_z = mzz - mz * mz;
    let a3 = 4.0 * mz;
    let a2 = -3.0 * mz * mz - mzz;
    let a1 = var_z * mz + 4.0 * cov_xy * mz - mxz * mxz - myz * myz;
    let a0 = mxz * (mxz * myy - myz * mxy) + myz * (myz * mxx - mxz * mxy) - var_z * cov_xy;
    let (mut x, mut y) = (0.0f64, 1e20f64);
    for _ in 0..100 {
        let yold = y;
        y = a0 + x * (a1 + x * (a2 + x * a3));
        if y.abs() > yold.abs() {
            x = 0.0; // Newton went the wrong way: fall back to the Kåsa-like root
            break;
        }
        let dy = a1 + x * (2.0 * a2 + 3.0 * x * a3);
        let xold = x;
        x = xold - y / dy;
        if !x.is_finite() {
            return None;
        }
        if ((x - xold) / x).abs() < 1e-12 {
            break;
        }
        if x < 0.0 {
            x = 0.0;
            break;
        }
    }
    let det = x * x - x * mz + cov_xy;
    if det.abs() < 1e-14 {
        return None;
    }
    let cx = (mxz * (myy - x) - myz * mxy) / det / 2.0;
    let cy = (myz * (mxx - x) - mxz * mxy) / det / 2.0;
    let r = (cx * cx + cy * cy + mz).sqrt();
    let center = [m[0] + cx * s, m[1] + cy * s];
    let radius = r * s;
    let f =
        Fit2 { center, radius, axes: [radius, radius], major_dir: [1.0, 0.0], rms: circle_rms(pts, center, radius) };
    (f.center.iter().all(|v| v.is_finite()) && radius.is_finite()).then_some(f)
}

fn circle_rms(pts: &[[f64; 2]], c: [f64; 2], r: f64) -> f64 {
    (pts.iter().map(|p| ((p[0] - c[0]).hypot(p[1] - c[1]) - r).powi(2)).sum::<f64>() / pts.len() as f64).sqrt()
}

/// The normal equations JᵀJ·δ = −Jᵀr of a least-squares problem with at most five parameters,
/// accumulated one residual at a time (no Jacobian is stored).
struct Normal {
    n: usize,
    jtj: [f64; 25],
    jtr: [f64; 5],
}

impl Normal {
    fn new(n: usize) -> Normal {
        debug_assert!(n <= 5);
        Normal { n, jtj: [0.0; 25], jtr: [0.0; 5] }
    }

    /// One residual `r` and its Jacobian row (the first `n` entries are used).
    fn add(&mut self, row: &[f64], r: f64) {
        let n = self.n;
        for a in 0..n {
            self.jtr[a] -= row[a] * r;
            for b in 0..n {
                self.jtj[a * n + b] += row[a] * row[b];
            }
        }
    }
}

/// Levenberg–Marquardt for a small least-squares problem. `cost(x, normal)` returns the sum of
/// squared residuals at `x` and, when given `normal`, adds each residual and its Jacobian row to
/// it; `valid(x)` rejects steps that leave the model's domain. Stops when a step no longer lowers
/// the cost by a relative 1e-14 or after `max_iter` accepted steps. Returns the parameters and
/// the sum of squared residuals.
fn levenberg_marquardt(
    mut x: Vec<f64>,
    cost_of: impl Fn(&[f64], Option<&mut Normal>) -> f64,
    valid: impl Fn(&[f64]) -> bool,
    max_iter: usize,
) -> (Vec<f64>, f64) {
    let n = x.len();
    let mut normal = Normal::new(n);
    let mut cost = cost_of(&x, Some(&mut normal));
    let mut lambda = 1e-3;
    for _ in 0..max_iter {
        let (jtj, jtr) = (normal.jtj[..n * n].to_vec(), normal.jtr[..n].to_vec());
        let mut improved = false;
        for _ in 0..10 {
            let mut m = jtj.clone();
            for a in 0..n {
                m[a * (n + 1)] *= 1.0 + lambda;
            }
            let Some(step) = solve(m, jtr.clone()) else { break };
            let nx: Vec<f64> = x.iter().zip(&step).map(|(v, d)| v + d).collect();
            if !valid(&nx) {
                lambda *= 10.0;
                continue;
            }
            // The trial point's normal equations come with its cost: most steps are accepted,
            // and one pass over the residuals then serves both.
            let mut trial = Normal::new(n);
            let ncost = cost_of(&nx, Some(&mut trial));
            if ncost < cost {
                improved = cost - ncost > 1e-14 * cost;
                (x, cost, normal) = (nx, ncost, trial);
                lambda = (lambda * 0.3).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (x, cost)
}

/// Geometric (orthogonal-distance) circle fit by Levenberg–Marquardt, seeded by Taubin.
pub fn circle_geometric(pts: &[[f64; 2]]) -> Option<Fit2> {
    let seed = circle_taubin(pts)?;
    let cost_of = |v: &[f64], mut normal: Option<&mut Normal>| {
        let (cx, cy, r) = (v[0], v[1], v[2]);
        let mut cost = 0.0;
        for p in pts {
            let (dx, dy) = (p[0] - cx, p[1] - cy);
            let d = (dx * dx + dy * dy).sqrt().max(1e-12);
            if let Some(nm) = normal.as_deref_mut() {
                nm.add(&[-dx / d, -dy / d, -1.0], d - r);
            }
            cost += (d - r) * (d - r);
        }
        cost
    };
    let (v, cost) = levenberg_marquardt(vec![seed.center[0], seed.center[1], seed.radius], cost_of, |_| true, 50);
    let (c, r) = ([v[0], v[1]], v[2]);
    Some(Fit2 { center: c, radius: r, axes: [r, r], major_dir: [1.0, 0.0], rms: (cost / pts.len() as f64).sqrt() })
}

/// The paper's conic x² + a·xy + b·y² + c·x + d·y + e = 0 (its Eq. 5), solved by least squares
/// on centred, scaled coordinates. Centre x0 = (a·d − 2b·c)/(4b − a²), y0 = (a·c − 2d)/(4b − a²)
/// (docs/design.md §5 step 3; the paper's Eq. 4 letters belong to the general conic). None when the
/// solution is not an ellipse (4b − a² ≤ 0) or degenerate.
pub fn conic_paper(pts: &[[f64; 2]]) -> Option<Fit2> {
    if pts.len() < 5 {
        return None;
    }
    let (m, s) = normalise(pts);
    let (rows, rhs) = conic_system(&normalised(pts, m, s));
    let k = least_squares(&rows, &rhs)?;
    let resid = (rows
        .iter()
        .zip(&rhs)
        .map(|(r, y)| (r.iter().zip(&k).map(|(u, v)| u * v).sum::<f64>() - y).powi(2))
        .sum::<f64>()
        / pts.len() as f64)
        .sqrt();
    conic_ellipse([k[0], k[1], k[2], k[3], k[4]], m, s, resid * s)
}

/// `pts` centred on `m` and divided by `s` (see [`normalise`]).
fn normalised(pts: &[[f64; 2]], m: [f64; 2], s: f64) -> Vec<[f64; 2]> {
    pts.iter().map(|p| [(p[0] - m[0]) / s, (p[1] - m[1]) / s]).collect()
}

/// The paper's conic as a linear least-squares system: rows [xy, y², x, y, 1], right-hand
/// side −x², so the solution is (a, b, c, d, e) with the x² coefficient fixed at 1.
fn conic_system(q: &[[f64; 2]]) -> (Vec<Vec<f64>>, Vec<f64>) {
    q.iter().map(|&[x, y]| (vec![x * y, y * y, x, y, 1.0], -x * x)).unzip()
}

/// Whether (a, b, …) of the paper's conic describes an ellipse: 4b − a² > 0.
fn is_ellipse(k: &[f64]) -> bool {
    4.0 * k[1] - k[0] * k[0] > 1e-12
}

/// Centre and semi-axes of x² + a·xy + b·y² + c·x + d·y + e = 0 in normalised coordinates
/// (mean `m`, scale `s`); None unless it is a real ellipse.
fn conic_ellipse(k: [f64; 5], m: [f64; 2], s: f64, rms: f64) -> Option<Fit2> {
    let [a, b, c, d, e] = k;
    if !is_ellipse(&k) {
        return None;
    }
    let den = 4.0 * b - a * a;
    let x0 = (a * d - 2.0 * b * c) / den;
    let y0 = (a * c - 2.0 * d) / den;
    // Semi-axes: at the centre the conic is [x y] M [x y]ᵀ + f0 = 0, M = [[1, a/2], [a/2, b]].
    let f0 = e + (c * x0 + d * y0) / 2.0;
    let tr = 1.0 + b;
    let disc = ((1.0 - b).powi(2) + a * a).sqrt();
    let (l1, l2) = ((tr + disc) / 2.0, (tr - disc) / 2.0);
    if !(f0 < 0.0 && l2 > 0.0) {
        return None; // imaginary ellipse
    }
    let (ax_minor, ax_major) = ((-f0 / l1).sqrt() * s, (-f0 / l2).sqrt() * s);
    let center = [m[0] + x0 * s, m[1] + y0 * s];
    // The major axis is M's eigenvector of the smaller eigenvalue l2: (M − l2)·v = 0.
    let v = if a.abs() > 1e-12 {
        [a / 2.0, l2 - 1.0]
    } else if 1.0 <= b {
        [1.0, 0.0]
    } else {
        [0.0, 1.0]
    };
    let nv = v[0].hypot(v[1]);
    let major_dir = [v[0] / nv, v[1] / nv];
    let f = Fit2 { center, radius: (ax_major * ax_minor).sqrt(), axes: [ax_major, ax_minor], major_dir, rms };
    (f.center.iter().chain(&f.axes).all(|v| v.is_finite())).then_some(f)
}

/// Sampson residuals F/|∇F| of the conic `k` (the paper's form, x² coefficient 1) at normalised
/// points, and, when asked, their Jacobian rows.
fn sampson(k: &[f64], pts: &[[f64; 2]], mut normal: Option<&mut Normal>) -> f64 {
    let (a, b, c, d, e) = (k[0], k[1], k[2], k[3], k[4]);
    let mut cost = 0.0;
    for &[x, y] in pts {
        let f = x * x + a * x * y + b * y * y + c * x + d * y + e;
        let (fx, fy) = (2.0 * x + a * y + c, a * x + 2.0 * b * y + d);
        // √(x² + y²), not hypot: the values are far from overflow, and libm's hypot was the
        // inner loops' largest single cost.
        let g = (fx * fx + fy * fy).sqrt().max(1e-12);
        if let Some(nm) = normal.as_deref_mut() {
            let df = [x * y, y * y, x, y, 1.0];
            let dfx = [y, 0.0, 1.0, 0.0, 0.0];
            let dfy = [x, 2.0 * y, 0.0, 1.0, 0.0];
            let row: [f64; 5] = std::array::from_fn(|j| (df[j] * g - f * (fx * dfx[j] + fy * dfy[j]) / g) / (g * g));
            nm.add(&row, f / g);
        }
        cost += (f / g) * (f / g);
    }
    cost
}

/// The paper's conic refined to minimise the Sampson distance F/|∇F| (a first-order orthogonal
/// distance) by Levenberg–Marquardt, seeded by [`conic_paper`] (or, when that is no ellipse, by
/// Taubin's circle). The algebraic fit weights points by |∇F|, which on the part of the trunk a
/// depth camera sees drags the centre away from the camera by 10–40 mm at 1.3–1.5 m (docs/design.md
/// §5 step 3 pitfalls); the Sampson fit removes that first-order bias, keeps the ellipse shape,
/// and costs a few iterations per slice. `rms` is the Sampson RMS in mm.
pub fn ellipse_sampson(pts: &[[f64; 2]]) -> Option<Fit2> {
    if pts.len() < 5 {
        return None;
    }
    let (m, s) = normalise(pts);
    let q = normalised(pts, m, s);
    // Seed: the paper's algebraic solve on the same normalised points, or Taubin's circle
    // written as a conic when that is no ellipse.
    let (rows, rhs) = conic_system(&q);
    let k = match least_squares(&rows, &rhs) {
        Some(v) if is_ellipse(&v) => [v[0], v[1], v[2], v[3], v[4]],
        _ => {
            let c = circle_taubin(pts)?;
            let (cx, cy, r) = ((c.center[0] - m[0]) / s, (c.center[1] - m[1]) / s, c.radius / s);
            [0.0, 1.0, -2.0 * cx, -2.0 * cy, cx * cx + cy * cy - r * r]
        }
    };
    let (k, cost) = levenberg_marquardt(k.to_vec(), |k, normal| sampson(k, &q, normal), is_ellipse, 50);
    conic_ellipse([k[0], k[1], k[2], k[3], k[4]], m, s, (cost / q.len() as f64).sqrt() * s)
}

/// A least-squares polynomial y = Σ c_k t^k on the normalised abscissa t = (x − shift)/scale
/// (numpy's Polynomial.fit domain mapping to [−1, 1]).
#[derive(Clone, Debug, PartialEq)]
pub struct Poly {
    pub coef: Vec<f64>,
    pub shift: f64,
    pub scale: f64,
}

impl Poly {
    pub fn fit(x: &[f64], y: &[f64], degree: usize) -> Option<Poly> {
        Poly::fit_weighted(x, y, &vec![1.0; x.len()], degree)
    }

    /// Weighted least squares: minimises Σ w_i (y_i − p(x_i))².
    pub fn fit_weighted(x: &[f64], y: &[f64], w: &[f64], degree: usize) -> Option<Poly> {
        if x.len() != y.len() || x.len() != w.len() || x.len() <= degree {
            return None;
        }
        let lo = x.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let shift = (lo + hi) / 2.0;
        let scale = if hi > lo { (hi - lo) / 2.0 } else { 1.0 };
        let rows: Vec<Vec<f64>> = x
            .iter()
            .zip(w)
            .map(|(&xi, &wi)| (0..=degree).map(|k| wi.sqrt() * ((xi - shift) / scale).powi(k as i32)).collect())
            .collect();
        let yw: Vec<f64> = y.iter().zip(w).map(|(&yi, &wi)| wi.sqrt() * yi).collect();
        let coef = least_squares(&rows, &yw)?;
        Some(Poly { coef, shift, scale })
    }

    /// [`Poly::fit`], refitted without the points further than 3σ from the fit (σ from the median
    /// absolute residual, at least `floor`) until none is dropped.
    pub fn fit_trimmed(x: &[f64], y: &[f64], degree: usize, floor: f64) -> Option<Poly> {
        Poly::fit_weighted_trimmed(x, y, &vec![1.0; x.len()], degree, floor)
    }

    /// [`Poly::fit_weighted`] with [`Poly::fit_trimmed`]'s trimming, on residuals in units of
    /// each point's own σ (∝ 1/√w), σ their weighted median: a point the weights already trust
    /// little is not dropped for a residual its weight allows, and the many points of little
    /// weight do not set the scale for the few that carry the fit. With equal weights this is
    /// [`Poly::fit_trimmed`] exactly.
    pub fn fit_weighted_trimmed(x: &[f64], y: &[f64], w: &[f64], degree: usize, floor: f64) -> Option<Poly> {
        let mut keep: Vec<usize> = (0..x.len()).collect();
        let pick = |keep: &[usize], v: &[f64]| keep.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let fit = |keep: &[usize]| Poly::fit_weighted(&pick(keep, x), &pick(keep, y), &pick(keep, w), degree);
        let residual = |p: &Poly, i: usize| (y[i] - p.eval(x[i])).abs() * w[i].sqrt();
        for _ in 0..8 {
            let p = fit(&keep)?;
            let mut r: Vec<(f64, f64)> = keep.iter().map(|&i| (residual(&p, i), w[i])).collect();
            r.sort_by(|a, b| a.0.total_cmp(&b.0));
            let half = r.iter().map(|e| e.1).sum::<f64>() / 2.0;
            let mut acc = 0.0;
            let median = r.iter().find(|e| {
                acc += e.1;
                acc > half
            });
            let limit = (3.0 * 1.4826 * median.map_or(0.0, |e| e.0)).max(floor);
            let next: Vec<usize> = keep.iter().copied().filter(|&i| residual(&p, i) <= limit).collect();
            if next.len() == keep.len() || next.len() <= degree + 2 {
                return Some(p);
            }
            keep = next;
        }
        fit(&keep)
    }

    pub fn eval(&self, x: f64) -> f64 {
        let t = (x - self.shift) / self.scale;
        self.coef.iter().rev().fold(0.0, |acc, c| acc * t + c)
    }

    pub fn derivative(&self, x: f64) -> f64 {
        let t = (x - self.shift) / self.scale;
        let mut d = 0.0;
        for (k, c) in self.coef.iter().enumerate().skip(1) {
            d += k as f64 * c * t.powi(k as i32 - 1);
        }
        d / self.scale
    }
}

/// Cholesky factor L (A = L·Lᵀ) of a symmetric positive definite pentadiagonal matrix, kept as
/// its three bands: l[k][j] = L[j + k][j]. O(m) to factor and to solve, where the dense solve
/// was O(m³) per right-hand side.
struct BandCholesky {
    l: [Vec<f64>; 3],
}

impl BandCholesky {
    /// From the bands a[k][j] = A[j][j + k]; None when A is not positive definite.
    fn new(a: &[Vec<f64>; 3]) -> Option<BandCholesky> {
        let m = a[0].len();
        let mut l = [vec![0.0; m], vec![0.0; m], vec![0.0; m]];
        for j in 0..m {
            let left1 = if j >= 1 { l[1][j - 1] } else { 0.0 };
            let left2 = if j >= 2 { l[2][j - 2] } else { 0.0 };
            let pivot = a[0][j] - left1 * left1 - left2 * left2;
            if !(pivot > 0.0) {
                return None;
            }
            l[0][j] = pivot.sqrt();
            if j + 1 < m {
                // L[j+1][j] = (A[j+1][j] − L[j+1][j−1]·L[j][j−1]) / L[j][j]
                let across = if j >= 1 { l[2][j - 1] * left1 } else { 0.0 };
                l[1][j] = (a[1][j] - across) / l[0][j];
            }
            if j + 2 < m {
                l[2][j] = a[2][j] / l[0][j];
            }
        }
        Some(BandCholesky { l })
    }

    fn solve(&self, mut b: Vec<f64>) -> Vec<f64> {
        let [l0, l1, l2] = &self.l;
        let m = b.len();
        for j in 0..m {
            let mut v = b[j];
            if j >= 1 {
                v -= l1[j - 1] * b[j - 1];
            }
            if j >= 2 {
                v -= l2[j - 2] * b[j - 2];
            }
            b[j] = v / l0[j];
        }
        for j in (0..m).rev() {
            let mut v = b[j];
            if j + 1 < m {
                v -= l1[j] * b[j + 1];
            }
            if j + 2 < m {
                v -= l2[j] * b[j + 2];
            }
            b[j] = v / l0[j];
        }
        b
    }
}

/// A natural cubic smoothing spline f minimising Σ (y_i − f(x_i))² + λ ∫ f''² (Reinsch), for
/// several value columns sharing the knots x (strictly increasing) and λ.
#[derive(Clone, Debug, PartialEq)]
pub struct SmoothingSpline {
    pub x: Vec<f64>,
    /// Fitted values g[col][i] at the knots.
    pub g: Vec<Vec<f64>>,
    /// Second derivatives at the knots (0 at both ends).
    pub gamma: Vec<Vec<f64>>,
    pub lambda: f64,
}

impl SmoothingSpline {
    /// Fit with a given λ (units: x³ when y and x share units). Needs ≥ 3 knots.
    pub fn fit(x: &[f64], ys: &[Vec<f64>], lambda: f64) -> Option<SmoothingSpline> {
        let n = x.len();
        if n < 3 || ys.iter().any(|y| y.len() != n) || x.windows(2).any(|w| !(w[1] > w[0])) || !(lambda >= 0.0) {
            return None;
        }
        let d: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        let m = n - 2;
        // Q (n × m) and R (m × m) of Green & Silverman §2.1.
        let q = |i: usize, j: usize| -> f64 {
            if i == j {
                1.0 / d[j]
            } else if i == j + 1 {
                -1.0 / d[j] - 1.0 / d[j + 1]
            } else if i == j + 2 {
                1.0 / d[j + 1]
            } else {
                0.0
            }
        };
        // A = R + λ·QᵀQ is symmetric, positive definite and pentadiagonal: its bands
        // band[k][j] = A[j][j + k], factored once for all columns.
        let mut band = [vec![0.0; m], vec![0.0; m], vec![0.0; m]];
        for j in 0..m {
            band[0][j] = (d[j] + d[j + 1]) / 3.0;
            if j + 1 < m {
                band[1][j] = d[j + 1] / 6.0;
            }
            for k in j..(j + 3).min(m) {
                let s: f64 = (k..(j + 3).min(n)).map(|i| q(i, j) * q(i, k)).sum();
                band[k - j][j] += lambda * s;
            }
        }
        let chol = BandCholesky::new(&band)?;
        let mut g = Vec::new();
        let mut gamma = Vec::new();
        for y in ys {
            let rhs: Vec<f64> = (0..m).map(|j| (j..j + 3).map(|i| q(i, j) * y[i]).sum()).collect();
            let gm = chol.solve(rhs);
            let gi: Vec<f64> = (0..n)
                .map(|i| y[i] - lambda * (i.saturating_sub(2)..=i.min(m - 1)).map(|j| q(i, j) * gm[j]).sum::<f64>())
                .collect();
            let mut full = vec![0.0; n];
            full[1..n - 1].copy_from_slice(&gm);
            g.push(gi);
            gamma.push(full);
        }
        Some(SmoothingSpline { x: x.to_vec(), g, gamma, lambda })
    }

    /// Choose λ so that the residual sum of squares over all columns equals n·σ² (splprep's
    /// s = m with weights 1/σ); a straight line when even that is within budget.
    pub fn fit_to_noise(x: &[f64], ys: &[Vec<f64>], sigma: f64) -> Option<SmoothingSpline> {
        let target = x.len() as f64 * sigma * sigma;
        let rss = |s: &SmoothingSpline| -> f64 {
            s.g.iter().zip(ys).map(|(g, y)| g.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum::<f64>()).sum()
        };
        let span = x.last()? - x.first()?;
        // λ scale: x³ spreads across ~25 decades between interpolation and a straight line.
        let (mut lo, mut hi) = ((span.powi(3) * 1e-12).ln(), (span.powi(3) * 1e8).ln());
        let stiff = SmoothingSpline::fit(x, ys, hi.exp())?;
        if rss(&stiff) <= target {
            return Some(stiff);
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            let s = SmoothingSpline::fit(x, ys, mid.exp())?;
            if rss(&s) > target {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        SmoothingSpline::fit(x, ys, lo.exp())
    }

    /// Value of column `col` at `t` (linear extrapolation outside the knots).
    pub fn eval(&self, col: usize, t: f64) -> f64 {
        let (x, g, c) = (&self.x, &self.g[col], &self.gamma[col]);
        let n = x.len();
        if t <= x[0] {
            let d = x[1] - x[0];
            let slope = (g[1] - g[0]) / d - d * c[1] / 6.0;
            return g[0] + slope * (t - x[0]);
        }
        if t >= x[n - 1] {
            let d = x[n - 1] - x[n - 2];
            let slope = (g[n - 1] - g[n - 2]) / d + d * c[n - 2] / 6.0;
            return g[n - 1] + slope * (t - x[n - 1]);
        }
        let i = x.partition_point(|&v| v <= t).saturating_sub(1).min(n - 2);
        let d = x[i + 1] - x[i];
        let (a, b) = (t - x[i], x[i + 1] - t);
        (b * g[i] + a * g[i + 1]) / d - a * b / 6.0 * ((1.0 + a / d) * c[i + 1] + (1.0 + b / d) * c[i])
    }
}
