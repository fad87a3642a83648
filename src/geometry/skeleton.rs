//! Trunk skeleton (docs/design.md §5 step 3): PCA axis, slices perpendicular to it, one centre per slice
//! (the paper's conic, a Taubin circle, or a geometric circle seeded by Taubin), then a cubic
//! smoothing spline of the centres over height = the skeleton GF.
use super::fit::{
    circle_geometric, circle_taubin, conic_paper, ellipse_centre, ellipse_sampson, solve, sym_eigen3, Fit2, Poly,
    SmoothingSpline,
};

/// Per-slice centre model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FitMethod {
    /// The paper's 5-parameter conic (its Eq. 5), centre by the corrected formula.
    Conic,
    /// Taubin's algebraic circle (robust on the half arc a depth camera sees).
    Circle,
    /// Orthogonal-distance circle (Levenberg–Marquardt) seeded by Taubin.
    Geometric,
    /// The paper's conic refined to the Sampson (first-order geometric) distance: the same
    /// ellipse model without the algebraic fit's pull away from the camera on a partial arc.
    Ellipse,
    /// The Sampson ellipse's shape shared along the trunk (mean radius linear in height, one
    /// axis ratio, one major-axis direction, from all slices' ellipses), then each slice's centre
    /// fitted with that shape: two free parameters per slice instead of five, so the centres
    /// hold on the short, noisy arcs a depth camera sees.
    Cylinder,
}

/// One slice's points (in its plane), its fitted centre and the shape's radius there.
type PlacedSlice<'a> = (&'a [[f64; 2]], [f64; 2], f64);

#[derive(Clone, Debug)]
pub struct SkeletonOptions {
    /// Slice thickness along the axis, mm.
    pub slice_mm: f64,
    /// Slices with fewer points are rejected.
    pub min_points: usize,
    /// Accepted slice radius range, mm.
    pub radius_range: [f64; 2],
    pub fit: FitMethod,
    /// Expected noise of the slice centres (mm): the spline's residual RMS target.
    pub smooth_sigma_mm: f64,
    /// Fewer accepted slices fail the frame.
    pub min_slices: usize,
}

impl Default for SkeletonOptions {
    fn default() -> Self {
        SkeletonOptions {
            slice_mm: 20.0,
            min_points: 20,
            radius_range: [30.0, 400.0],
            // The Sampson ellipse's shape shared along the trunk, each slice's centre fitted
            // with it: the free per-slice ellipse wobbles by 1-5 mm in depth from slice to slice
            // on the half arc a ToF camera sees, which turns a by up to 1.5°; see
            // docs/geometry.md for the measurements.
            fit: FitMethod::Cylinder,
            smooth_sigma_mm: 2.0,
            min_slices: 4,
        }
    }
}

/// One slice and what became of it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SliceFit {
    /// Height of the slice centre along the axis (from the cloud mean), mm.
    pub height: f64,
    pub points: usize,
    /// 3D centre (None when rejected).
    pub center: Option<[f64; 3]>,
    pub radius: Option<f64>,
    /// Why it was rejected (None when accepted).
    pub rejected: Option<String>,
}

/// The fitted skeleton.
#[derive(Clone, Debug)]
pub struct Skeleton {
    /// Mean of the trunk cloud: heights are measured from here.
    pub origin: [f64; 3],
    /// Unit PCA axis pointing up the trunk (negative image y).
    pub axis: [f64; 3],
    /// Unit vectors spanning the slice planes.
    pub basis: [[f64; 3]; 2],
    pub slices: Vec<SliceFit>,
    /// Median accepted slice radius, mm.
    pub radius_mm: f64,
    spline: SmoothingSpline,
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub(crate) fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
pub(crate) fn unit(a: [f64; 3]) -> [f64; 3] {
    scale(a, 1.0 / norm(a))
}

/// Mean and unit principal axis of a cloud (largest-variance direction, pointing to −y).
pub fn pca_axis(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let n = points.len() as f64;
    let mut m = [0.0; 3];
    for p in points {
        m = add(m, *p);
    }
    m = scale(m, 1.0 / n);
    let mut c = [[0.0; 3]; 3];
    for p in points {
        let d = sub(*p, m);
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] += d[i] * d[j] / n;
            }
        }
    }
    let (_, vecs) = sym_eigen3(c);
    let mut axis = unit(vecs[0]);
    if axis[1] > 0.0 {
        axis = scale(axis, -1.0);
    }
    (m, axis)
}

impl Skeleton {
    /// Height of a point along the axis.
    pub fn height_of(&self, p: [f64; 3]) -> f64 {
        dot(sub(p, self.origin), self.axis)
    }

    /// The skeleton point at height `h` (the spline, linear beyond the end slices).
    pub fn at_height(&self, h: f64) -> [f64; 3] {
        [self.spline.eval(0, h), self.spline.eval(1, h), self.spline.eval(2, h)]
    }

    /// Height range covered by accepted slices.
    pub fn height_range(&self) -> [f64; 2] {
        [self.spline.x[0], *self.spline.x.last().unwrap()]
    }

    /// Skeleton points every `step` mm over the accepted slices' range.
    pub fn sample(&self, step: f64) -> Vec<[f64; 3]> {
        let [lo, hi] = self.height_range();
        let n = ((hi - lo) / step).floor() as usize;
        (0..=n).map(|i| self.at_height(lo + i as f64 * step)).collect()
    }
}

fn fit_slice(pts: &[[f64; 2]], method: FitMethod) -> Option<Fit2> {
    match method {
        FitMethod::Conic => conic_paper(pts),
        FitMethod::Circle => circle_taubin(pts),
        FitMethod::Geometric => circle_geometric(pts),
        FitMethod::Ellipse | FitMethod::Cylinder => ellipse_sampson(pts),
    }
}

/// The section shape shared along the trunk ([`FitMethod::Cylinder`]).
struct SharedShape {
    /// Mean radius (geometric mean of the semi-axes) as a line in height.
    radius: Poly,
    /// Minor over major semi-axis.
    ratio: f64,
    /// Unit major-axis direction in the slice plane.
    major_dir: [f64; 2],
}

impl SharedShape {
    /// From the slices' own ellipses (height, fit): a trimmed line through the radii, the median
    /// axis ratio, and the major directions averaged as doubled angles (a direction and its
    /// opposite are the same axis), weighted by how elliptic each slice is.
    fn of(fits: &[(f64, Fit2)]) -> Option<SharedShape> {
        if fits.len() < 3 {
            return None;
        }
        let hs: Vec<f64> = fits.iter().map(|f| f.0).collect();
        let radius = Poly::fit_trimmed(&hs, &fits.iter().map(|f| f.1.radius).collect::<Vec<_>>(), 1, 0.5)?;
        let mut ratios: Vec<f64> = fits.iter().map(|f| f.1.axes[1] / f.1.axes[0]).collect();
        ratios.sort_by(f64::total_cmp);
        let (s2, c2) = fits.iter().fold((0.0, 0.0), |(s, c), (_, f)| {
            let (w, a) = (1.0 - f.axes[1] / f.axes[0], 2.0 * f.major_dir[1].atan2(f.major_dir[0]));
            (s + w * a.sin(), c + w * a.cos())
        });
        let phi = 0.5 * s2.atan2(c2);
        Some(SharedShape { radius, ratio: ratios[ratios.len() / 2], major_dir: [phi.cos(), phi.sin()] })
    }

    /// The slice's centre with this shape at height `h`, from `seed`; None when it would move
    /// the centre by more than a third of the radius (a fit that ran away).
    fn fit_centre(&self, pts: &[[f64; 2]], h: f64, seed: [f64; 2]) -> Option<Fit2> {
        let r = self.radius.eval(h);
        let q = self.ratio.sqrt();
        let f = ellipse_centre(pts, [r / q, r * q], self.major_dir, seed)?;
        ((f.center[0] - seed[0]).hypot(f.center[1] - seed[1]) < r / 3.0).then_some(f)
    }

    /// The axis ratio and major direction from all slices' points at once, each slice centred
    /// on its fitted centre and scaled by the shape's radius there: the quadratic form Q with
    /// dᵀ·Q·d ≈ 1 by linear least squares over every point (pooled, so the slices' short arcs
    /// do not leave it undetermined as they leave each slice's own ellipse).
    fn pooled_form(&mut self, slices: &[PlacedSlice]) {
        // Normal equations of the rows [x², 2xy, y²] · q = 1, accumulated point by point.
        let (mut ata, mut atb) = (vec![0.0; 9], vec![0.0; 3]);
        for (pts, c, h) in slices {
            let r = self.radius.eval(*h);
            for p in pts.iter() {
                let (x, y) = ((p[0] - c[0]) / r, (p[1] - c[1]) / r);
                let row = [x * x, 2.0 * x * y, y * y];
                for i in 0..3 {
                    atb[i] += row[i];
                    for j in 0..3 {
                        ata[i * 3 + j] += row[i] * row[j];
                    }
                }
            }
        }
        let Some(q) = solve(ata, atb) else { return };
        let (a, b, c) = (q[0], q[1], q[2]);
        let (tr, disc) = (a + c, ((a - c).powi(2) + 4.0 * b * b).sqrt());
        let (big, small) = ((tr + disc) / 2.0, (tr - disc) / 2.0);
        if !(small > 0.0) {
            return;
        }
        // The major axis belongs to the smaller eigenvalue (semi-axis 1/√λ).
        let v = if b.abs() > 1e-12 {
            [b, small - a]
        } else if a <= c {
            [1.0, 0.0]
        } else {
            [0.0, 1.0]
        };
        let n = v[0].hypot(v[1]);
        self.major_dir = [v[0] / n, v[1] / n];
        self.ratio = (small / big).sqrt();
    }

    /// The mean radius at which the slice's points lie around `centre` (the shape's size that
    /// fits them, its ratio and direction kept).
    fn size_around(&self, pts: &[[f64; 2]], centre: [f64; 2]) -> f64 {
        let (u, q) = (self.major_dir, self.ratio.sqrt());
        let elliptic = |p: &[f64; 2]| {
            let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
            let (a, b) = (dx * u[0] + dy * u[1], -dx * u[1] + dy * u[0]);
            (a * a * q * q + b * b / (q * q)).sqrt()
        };
        pts.iter().map(elliptic).sum::<f64>() / pts.len() as f64
    }
}

/// Rounds of centres and shape in [`FitMethod::Cylinder`], at most.
const ROUNDS: usize = 4;
/// A round that moves no slice centre further than this (mm) ends them: a hundredth of the
/// millimetre the skeleton is judged in.
const SETTLED_MM: f64 = 0.01;

/// [`FitMethod::Cylinder`]: an elliptic shape shared along the trunk, from the slices' own
/// ellipses, then in turns every slice's centre with it and, from all points at once, its ratio,
/// direction and size.
fn fit_with_shared_shape(
    buckets: &[Vec<[f64; 2]>],
    own: &[Option<Fit2>],
    height: impl Fn(usize) -> f64 + Sync,
    opts: &SkeletonOptions,
) -> Result<Vec<Option<Fit2>>, String> {
    let in_range = |f: &Fit2| f.radius >= opts.radius_range[0] && f.radius <= opts.radius_range[1];
    let first: Vec<(f64, Fit2)> =
        own.iter().enumerate().filter_map(|(k, f)| f.filter(in_range).map(|f| (height(k), f))).collect();
    let mut shape = SharedShape::of(&first).ok_or("too few slices with an ellipse for the trunk's shape")?;
    let mut fits: Vec<Option<Fit2>> = own.to_vec();
    for round in 0..ROUNDS {
        let before = fits.clone();
        use rayon::prelude::*;
        fits = buckets
            .par_iter()
            .zip(&fits)
            .enumerate()
            .map(|(k, (b, f))| {
                let seed = f.or_else(|| circle_taubin(b))?.center;
                (b.len() >= opts.min_points).then(|| shape.fit_centre(b, height(k), seed)).flatten()
            })
            .collect();
        let placed: Vec<PlacedSlice> = fits
            .iter()
            .enumerate()
            .filter_map(|(k, f)| f.map(|f| (buckets[k].as_slice(), f.center, height(k))))
            .collect();
        shape.pooled_form(&placed);
        let (hs, rs): (Vec<f64>, Vec<f64>) = placed.iter().map(|(pts, c, h)| (*h, shape.size_around(pts, *c))).unzip();
        shape.radius = Poly::fit_trimmed(&hs, &rs, 1, 0.5).ok_or("too few slices for the trunk's shape")?;
        // Converged when no centre moved by more than SETTLED_MM in this round (the first round
        // always runs: it replaces the slices' own ellipses).
        let moved = fits.iter().zip(&before).filter_map(|(f, b)| Some((f.as_ref()?.center, b.as_ref()?.center)));
        if round > 0 && moved.map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1])).fold(0.0, f64::max) < SETTLED_MM {
            break;
        }
    }
    Ok(fits)
}

/// Fit the skeleton of a trunk cloud; `Err(reason)` when it cannot be done.
pub fn fit_skeleton(points: &[[f64; 3]], opts: &SkeletonOptions) -> Result<Skeleton, String> {
    if points.len() < opts.min_points * opts.min_slices {
        return Err(format!("too few trunk points ({}) for a skeleton", points.len()));
    }
    if !(opts.slice_mm > 0.0) {
        return Err("slice thickness must be positive".into());
    }
    let (origin, axis) = pca_axis(points);
    // Slice-plane basis: e1 = camera x made perpendicular to the axis, e2 = axis × e1.
    let x = if axis[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 0.0, 1.0] };
    let e1 = unit(sub(x, scale(axis, dot(x, axis))));
    let e2 = cross(axis, e1);
    let heights: Vec<f64> = points.iter().map(|p| dot(sub(*p, origin), axis)).collect();
    let lo = heights.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = heights.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let nslices = (((hi - lo) / opts.slice_mm).floor() as usize).max(1);
    let mut buckets: Vec<Vec<[f64; 2]>> = vec![Vec::new(); nslices];
    for (p, &h) in points.iter().zip(&heights) {
        let k = (((h - lo) / opts.slice_mm) as usize).min(nslices - 1);
        let d = sub(*p, origin);
        buckets[k].push([dot(d, e1), dot(d, e2)]);
    }
    use rayon::prelude::*;
    let fits: Vec<Option<Fit2>> =
        buckets.par_iter().map(|b| (b.len() >= opts.min_points).then(|| fit_slice(b, opts.fit)).flatten()).collect();
    let height = |k: usize| lo + (k as f64 + 0.5) * opts.slice_mm;
    let in_range = |f: &Fit2| f.radius >= opts.radius_range[0] && f.radius <= opts.radius_range[1];
    let fits =
        if opts.fit == FitMethod::Cylinder { fit_with_shared_shape(&buckets, &fits, height, opts)? } else { fits };
    let mut slices = Vec::with_capacity(nslices);
    for (k, (b, fit)) in buckets.iter().zip(fits).enumerate() {
        let mut s = SliceFit { height: height(k), points: b.len(), center: None, radius: None, rejected: None };
        if b.len() < opts.min_points {
            s.rejected = Some(format!("{} points < {}", b.len(), opts.min_points));
        } else {
            match fit {
                None => s.rejected = Some("fit failed (not an ellipse or degenerate)".into()),
                Some(f) if !in_range(&f) => {
                    s.rejected = Some(format!("radius {:.1} mm outside {:?}", f.radius, opts.radius_range))
                }
                Some(f) => {
                    let c =
                        add(add(origin, scale(axis, s.height)), add(scale(e1, f.center[0]), scale(e2, f.center[1])));
                    s.center = Some(c);
                    s.radius = Some(f.radius);
                }
            }
        }
        slices.push(s);
    }
    let good: Vec<&SliceFit> = slices.iter().filter(|s| s.center.is_some()).collect();
    if good.len() < opts.min_slices {
        return Err(format!(
            "only {} usable slices of {} (need {}): trunk too short or too sparse",
            good.len(),
            slices.len(),
            opts.min_slices
        ));
    }
    let xs: Vec<f64> = good.iter().map(|s| s.height).collect();
    let ys: Vec<Vec<f64>> = (0..3).map(|i| good.iter().map(|s| s.center.unwrap()[i]).collect()).collect();
    let spline = SmoothingSpline::fit_to_noise(&xs, &ys, opts.smooth_sigma_mm).ok_or("smoothing spline failed")?;
    let mut radii: Vec<f64> = good.iter().map(|s| s.radius.unwrap()).collect();
    radii.sort_by(f64::total_cmp);
    let radius_mm = radii[radii.len() / 2];
    Ok(Skeleton { origin, axis, basis: [e1, e2], slices, radius_mm, spline })
}
