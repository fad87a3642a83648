//! Trunk skeleton (docs/design.md §5 step 3): PCA axis, slices perpendicular to it, one centre per slice
//! (a section shape shared along the trunk, the paper's conic and its Sampson refinement, a
//! Taubin circle, or a geometric circle seeded by Taubin), then a cubic smoothing spline of the
//! centres over height = the skeleton GF.
use super::fit::{
    circle_geometric, circle_taubin, conic_paper, ellipse_sampson, sym_eigen3, Fit2, Poly, SmoothingSpline,
};
use super::trunk_shape;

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
    /// One section shape shared along the trunk — mean radius linear in height, and for an
    /// elliptic shape one axis ratio and one major-axis direction — fitted jointly with every
    /// slice's centre to all points (Sampson distance); round unless the ellipse lowers the
    /// residual by more than its two extra parameters are worth. Two free parameters per slice
    /// instead of five, so the centres hold on the short, noisy arcs a depth camera sees.
    Cylinder,
}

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
            // One section shape shared along the trunk, each slice's centre fitted with it: the
            // free per-slice ellipse wobbles by 1-5 mm in depth from slice to slice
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
}

/// [`FitMethod::Cylinder`]: the trunk's section shape shared by every slice. The elliptic shape
/// (started from the slices' own ellipses) and, separately, the round one (started from each
/// slice's own Taubin circle) are fitted to every point jointly ([`trunk_shape::refine`]),
/// each slice keeping its own centre. The round shape is kept unless the ellipse lowers the
/// residual by more than its two extra parameters are worth (the Bayesian information
/// criterion: 2·ln N residual variances): on a short arc the data cannot pin an ellipse's ratio
/// and direction, and a free ratio then fits the noise and moves every centre with it.
fn fit_with_shared_shape(
    buckets: &[Vec<[f64; 2]>],
    own: &[Option<Fit2>],
    height: impl Fn(usize) -> f64 + Sync,
    opts: &SkeletonOptions,
) -> Result<Vec<Option<Fit2>>, String> {
    use rayon::prelude::*;
    let in_range = |f: &Fit2| f.radius >= opts.radius_range[0] && f.radius <= opts.radius_range[1];
    let first: Vec<(f64, Fit2)> =
        own.iter().enumerate().filter_map(|(k, f)| f.filter(in_range).map(|f| (height(k), f))).collect();
    let shape = SharedShape::of(&first).ok_or("too few slices with an ellipse for the trunk's shape")?;
    // Each slice's Taubin circle: the round shape's start, and the start of its centre where
    // the slice's own ellipse failed.
    let circles: Vec<Option<Fit2>> =
        buckets.par_iter().map(|b| (b.len() >= opts.min_points).then(|| circle_taubin(b)).flatten()).collect();
    // Every slice with enough points takes part, its centre started from its own ellipse (or,
    // where that failed, its Taubin circle).
    let placed: Vec<Option<Fit2>> = buckets
        .iter()
        .zip(own)
        .zip(&circles)
        .map(|((b, f), c)| if b.len() < opts.min_points { None } else { f.filter(in_range).or(*c) })
        .collect();
    let used: Vec<usize> = (0..buckets.len()).filter(|&k| placed[k].is_some()).collect();
    let all: Vec<trunk_shape::Slice> = used.iter().map(|&k| (buckets[k].as_slice(), height(k))).collect();
    // A first round fit over every point finds the points far off any trunk surface (the radius
    // filter keeps small clusters of background and flying pixels: 1-2 % of one held-out
    // frame's cloud lay 30 mm and more outside its trunk, and pulled the least-squares ellipse
    // to 238 × 147 mm on a 109 × 101 mm trunk); every fit after it runs on the points within 3
    // robust standard deviations of it. (That first fit only has to find points centimetres
    // off, so it runs on every fourth.)
    let sparse: Vec<Vec<[f64; 2]>> = all.iter().map(|(p, _)| p.iter().step_by(4).copied().collect()).collect();
    let sparse: Vec<trunk_shape::Slice> = sparse.iter().zip(&all).map(|(p, (_, h))| (p.as_slice(), *h)).collect();
    let (hs, rs): (Vec<f64>, Vec<f64>) =
        used.iter().filter_map(|&k| circles[k].filter(in_range).map(|c| (height(k), c.radius))).unzip();
    let first_round = Poly::fit_trimmed(&hs, &rs, 1, 0.5).and_then(|radius| {
        let centres = used.iter().map(|&k| circles[k].filter(in_range).unwrap_or(placed[k].unwrap()).center);
        trunk_shape::refine(&sparse, trunk_shape::SharedFit::start(centres.collect(), &radius, 0.0, 0.0), false)
    });
    let inliers: Vec<Option<Vec<[f64; 2]>>> = match &first_round {
        // Judged against the centre the neighbouring slices agree on: a slice's own centre is
        // free, and in an edge slice of 20-odd points it follows a few background points.
        Some(r) => trunk_shape::SharedFit { centres: neighbour_median(&r.centres, 2), ..r.clone() }.inliers(
            &all,
            3.0,
            opts.min_points,
        ),
        None => all.iter().map(|(p, _)| Some(p.to_vec())).collect(),
    };
    // From here on only the slices with enough points near the first fit take part.
    let part: Vec<usize> = (0..used.len()).filter(|&j| inliers[j].is_some()).collect();
    let first_round =
        first_round.map(|r| trunk_shape::SharedFit { centres: part.iter().map(|&j| r.centres[j]).collect(), ..r });
    let used: Vec<usize> = part.iter().map(|&j| used[j]).collect();
    let kept: Vec<Vec<[f64; 2]>> = inliers.into_iter().flatten().collect();
    let slices: Vec<trunk_shape::Slice> = kept.iter().zip(&used).map(|(p, &k)| (p.as_slice(), height(k))).collect();
    let round = first_round.and_then(|r| trunk_shape::refine(&slices, r, false));
    let (s0, phi0) = ((0.5 * shape.ratio.ln()).max(-0.9), shape.major_dir[1].atan2(shape.major_dir[0]));
    let centres = used.iter().map(|&k| placed[k].unwrap().center).collect();
    let from_own = trunk_shape::SharedFit::start(centres, &shape.radius, s0, phi0);
    // Whether the ellipse is worth its two extra parameters over the round fit.
    let worth_it = |e: &trunk_shape::SharedFit, r: &trunk_shape::SharedFit| {
        let dof = e.points.saturating_sub(2 * slices.len() + 4).max(1) as f64;
        r.cost - e.cost > 2.0 * (e.points.max(2) as f64).ln() * e.cost / dof
    };
    let mut elliptic = trunk_shape::refine(&slices, from_own, true);
    if let Some(r) = &round {
        // Where the ellipse from the slices' own does not beat the round fit, the ellipse
        // started from the round fit may.
        if elliptic.as_ref().is_none_or(|e| !worth_it(e, r)) {
            let from_round = trunk_shape::SharedFit { s: s0, phi: phi0, ..r.clone() };
            if let Some(e) = trunk_shape::refine(&slices, from_round, true) {
                if elliptic.as_ref().is_none_or(|x| e.cost < x.cost) {
                    elliptic = Some(e);
                }
            }
        }
    }
    let chosen = match (elliptic, round) {
        (Some(e), Some(r)) => {
            if worth_it(&e, &r) {
                e
            } else {
                r
            }
        }
        (Some(f), None) | (None, Some(f)) => f,
        (None, None) => return Ok(placed),
    };
    let mut fits = vec![None; buckets.len()];
    for (j, &k) in used.iter().enumerate() {
        let h = height(k);
        let (axes, major_dir) = chosen.axes_at(h);
        let rms = (chosen.slice_cost(&kept[j], j, h) / kept[j].len() as f64).sqrt();
        fits[k] = Some(Fit2 { center: chosen.centres[j], radius: chosen.radius_at(h), axes, major_dir, rms });
    }
    Ok(fits)
}

/// Each point replaced by the component-wise median of itself and its `reach` neighbours on
/// either side (fewer at the ends).
fn neighbour_median(points: &[[f64; 2]], reach: usize) -> Vec<[f64; 2]> {
    (0..points.len())
        .map(|j| {
            let window = &points[j.saturating_sub(reach)..(j + reach + 1).min(points.len())];
            let mut m = [0.0; 2];
            for (axis, v) in m.iter_mut().enumerate() {
                let mut xs: Vec<f64> = window.iter().map(|p| p[axis]).collect();
                *v = crate::stats::median(&mut xs).unwrap_or(f64::NAN);
            }
            m
        })
        .collect()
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
                None => {
                    s.rejected =
                        Some("fit failed (not an ellipse, degenerate, or too few points on the trunk's surface)".into())
                }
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
