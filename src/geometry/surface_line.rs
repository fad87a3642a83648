//! The tapping line as a curve on the trunk ([`LineSource::Surface`](super::LineSource), the
//! default): the current cut's image boundary is lifted onto the trunk and described in the
//! skeleton's cylindrical coordinates, height h(θ) along the axis and distance ρ(θ) from the
//! skeleton, as functions of the angle θ around it. A cut made along a slope template on a
//! round trunk is a helix, h linear and ρ constant in θ; a cubic h and a quadratic ρ also follow
//! a bent cut on an elliptic section. In the image the same cut is x ∝ sin θ: a cubic in image x
//! (the paper's Q) cannot follow it where it steepens towards the silhouette, and extended over
//! the columns the start and end marks hide it bends away from the cut.
//!
//! Steps: lift the boundary pixels with the depth image (θ, h of the line's stretch of trunk);
//! fit the trunk's surface there, ρ(θ, h), to the trunk cloud's points around the line (many
//! more than the line's own, and also under the marks, where the line is extended); move every
//! boundary pixel along its colour ray onto that surface, which removes the depth noise from its
//! θ and h, and fit h(θ) (trimmed at 3σ); find θ at the marks' columns (A and B). The new line
//! is h(θ) − shift on the same surface, cut every `spacing` mm of arc length from A.
use super::camera::Rig;
use super::depth::DepthImage;
use super::fit::{least_squares, Poly};
use super::registration::DepthInColor;
use super::skeleton::{add, dot, norm, scale, sub, Skeleton};
use super::tapping_line::{arc_length_points, lift};

/// How far past the line's own angles (rad) it may be extended to reach the marks' columns.
const EXTEND: f64 = 0.5;

/// Cylindrical coordinates about a straight line: the skeleton's axis through a point of it
/// near the cut, θ measured in the skeleton's slice basis from `theta0`. Straight, so the
/// wobble of the slice centres along the trunk does not enter the line's shape; the surface
/// model absorbs the offset of the true axis from it.
struct Cylinder {
    origin: [f64; 3],
    axis: [f64; 3],
    basis: [[f64; 3]; 2],
    theta0: f64,
}

/// A point in the cylindrical coordinates.
#[derive(Clone, Copy, Debug)]
struct Cyl {
    theta: f64,
    h: f64,
    rho: f64,
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

impl Cylinder {
    fn to_cyl(&self, p: [f64; 3]) -> Cyl {
        let d = sub(p, self.origin);
        let h = dot(d, self.axis);
        let d = sub(d, scale(self.axis, h));
        let [e1, e2] = self.basis;
        Cyl { theta: wrap(dot(d, e2).atan2(dot(d, e1)) - self.theta0), h, rho: norm(d) }
    }

    fn to_point(&self, c: Cyl) -> [f64; 3] {
        let [e1, e2] = self.basis;
        let t = c.theta + self.theta0;
        add(add(self.origin, scale(self.axis, c.h)), add(scale(e1, c.rho * t.cos()), scale(e2, c.rho * t.sin())))
    }
}

/// The colour ray of pixel (u, v) in the depth frame: origin and direction (unit colour-frame
/// depth per step, so the parameter is the colour-frame z).
fn color_ray(rig: &Rig, u: f64, v: f64) -> ([f64; 3], [f64; 3]) {
    let r = &rig.depth_to_color.rotation;
    let t = &rig.depth_to_color.translation_mm;
    let rt = |q: [f64; 3]| {
        [
            r[0] * q[0] + r[3] * q[1] + r[6] * q[2],
            r[1] * q[0] + r[4] * q[1] + r[7] * q[2],
            r[2] * q[0] + r[5] * q[1] + r[8] * q[2],
        ]
    };
    (rt([-t[0], -t[1], -t[2]]), rt(rig.color.unproject(u, v, 1.0)))
}

/// The trunk's surface near the cut as the distance from the reference line: the first two
/// harmonics of θ (an offset axis, an elliptic section) and, linear in height, the constant and
/// the first harmonic (taper, lean).
struct Surface {
    c: [f64; TERMS],
    h0: f64,
}

const TERMS: usize = 8;

impl Surface {
    fn terms(&self, theta: f64, h: f64) -> [f64; TERMS] {
        let (s1, c1) = theta.sin_cos();
        let (s2, c2) = (2.0 * theta).sin_cos();
        let hn = (h - self.h0) / 100.0;
        [1.0, c1, s1, c2, s2, hn, hn * c1, hn * s1]
    }

    fn rho(&self, theta: f64, h: f64) -> f64 {
        self.terms(theta, h).iter().zip(&self.c).map(|(t, c)| t * c).sum()
    }

    /// Least squares on `pts`, refitted without the points further than 3σ (σ from the median
    /// absolute residual, at least 0.5 mm).
    fn fit(pts: &[Cyl], h0: f64) -> Option<Surface> {
        let mut s = Surface { c: [0.0; TERMS], h0 };
        let mut keep: Vec<&Cyl> = pts.iter().collect();
        for _ in 0..5 {
            if keep.len() < 4 * TERMS {
                return None;
            }
            let rows: Vec<Vec<f64>> = keep.iter().map(|c| s.terms(c.theta, c.h).to_vec()).collect();
            let y: Vec<f64> = keep.iter().map(|c| c.rho).collect();
            let k = least_squares(&rows, &y)?;
            s.c.copy_from_slice(&k);
            let mut r: Vec<f64> = keep.iter().map(|c| (c.rho - s.rho(c.theta, c.h)).abs()).collect();
            r.sort_by(f64::total_cmp);
            let limit = (3.0 * 1.4826 * r[r.len() / 2]).max(0.5);
            let next: Vec<&Cyl> =
                keep.iter().copied().filter(|c| (c.rho - s.rho(c.theta, c.h)).abs() <= limit).collect();
            if next.len() == keep.len() {
                break;
            }
            keep = next;
        }
        Some(s)
    }
}

/// Arc length around the trunk's section (at one height) as a function of θ, tabulated.
struct ArcLength {
    theta: Vec<f64>,
    s: Vec<f64>,
}

impl ArcLength {
    fn along(surface: &Surface, range: [f64; 2], h: f64) -> ArcLength {
        let n = 1000;
        let dt = (range[1] - range[0]) / n as f64;
        let theta: Vec<f64> = (0..=n).map(|k| range[0] + k as f64 * dt).collect();
        let mut s = vec![0.0];
        for w in theta.windows(2) {
            let (r0, r1) = (surface.rho(w[0], h), surface.rho(w[1], h));
            let rm = 0.5 * (r0 + r1);
            s.push(s.last().unwrap() + (rm * dt).hypot(r1 - r0));
        }
        ArcLength { theta, s }
    }

    /// Arc length at θ (linear between the table's entries, and beyond its ends).
    fn at(&self, theta: f64) -> f64 {
        let n = self.theta.len();
        let i = self.theta.partition_point(|&t| t <= theta).clamp(1, n - 1);
        let (t0, t1, s0, s1) = (self.theta[i - 1], self.theta[i], self.s[i - 1], self.s[i]);
        s0 + (theta - t0) / (t1 - t0) * (s1 - s0)
    }
}

/// The fitted current cut and where it ends.
pub struct SurfaceLine {
    cyl: Cylinder,
    /// Height along the axis over the arc length around the trunk.
    h: Poly,
    arc: ArcLength,
    surface: Surface,
    /// θ at A (start) and at B (end).
    pub theta_ab: [f64; 2],
    /// Median colour-frame depth of the lifted boundary, mm (converts a shift in pixels).
    pub median_depth: f64,
}

impl SurfaceLine {
    /// Fit the current cut through its boundary pixels `boundary` (colour px, from A to B, each
    /// with its weight in `weights`: [`super::outline`]) on the trunk of `sk` (whose cloud is
    /// `trunk`), its height a polynomial of `degree` in the arc length around the trunk;
    /// `ends_x` = the colour columns of A and B.
    #[allow(clippy::too_many_arguments)]
    pub fn fit(
        rig: &Rig,
        zmap: &DepthInColor,
        depth: &DepthImage,
        sk: &Skeleton,
        trunk: &[[f64; 3]],
        boundary: &[[f64; 2]],
        weights: &[f64],
        ends_x: [f64; 2],
        degree: usize,
    ) -> Result<SurfaceLine, String> {
        let radius = sk.radius_mm;
        let on_trunk = |p: &[f64; 3]| (norm(sub(*p, sk.at_height(sk.height_of(*p)))) - radius).abs() <= 0.3 * radius;
        let lifted: Vec<([f64; 2], [f64; 3], f64)> = boundary
            .iter()
            .zip(weights)
            .filter_map(|(px, &w)| lift(rig, zmap, depth, px[0], px[1]).filter(on_trunk).map(|p| (*px, p, w)))
            .collect();
        if lifted.len() < 8 {
            return Err(format!("only {} points of the current tapping line have depth on the trunk", lifted.len()));
        }
        // The reference line through the skeleton at the line's middle; θ = 0 at the middle of
        // the lifted line (circular mean), so no cut wraps around ±π.
        let mid = lifted[lifted.len() / 2].1;
        let mut cyl = Cylinder { origin: sk.at_height(sk.height_of(mid)), axis: sk.axis, basis: sk.basis, theta0: 0.0 };
        let (s, c) = lifted
            .iter()
            .map(|(_, p, _)| cyl.to_cyl(*p).theta)
            .fold((0.0, 0.0), |(s, c), t| (s + t.sin(), c + t.cos()));
        cyl.theta0 = s.atan2(c);
        let first: Vec<Cyl> = lifted.iter().map(|(_, p, _)| cyl.to_cyl(*p)).collect();
        let span = |f: fn(&Cyl) -> f64| {
            first.iter().map(f).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), v| (l.min(v), u.max(v)))
        };
        let ((tlo, thi), (hlo, hhi)) = (span(|c| c.theta), span(|c| c.h));
        // The trunk around the line: 40 mm above and below it, and the angles it may be
        // extended over.
        // (The window first: it is cheap and leaves a tenth of the trunk for the skeleton test.)
        let near: Vec<Cyl> = trunk
            .iter()
            .map(|p| (p, cyl.to_cyl(*p)))
            .filter(|(_, c)| {
                c.h >= hlo - 40.0 && c.h <= hhi + 40.0 && c.theta >= tlo - EXTEND && c.theta <= thi + EXTEND
            })
            .filter(|(p, _)| on_trunk(p))
            .map(|(_, c)| c)
            .collect();
        let surface = Surface::fit(&near, 0.5 * (hlo + hhi))
            .ok_or("the trunk's surface along the tapping line could not be fitted")?;
        // Every boundary pixel moved onto that surface along its colour ray.
        let (on_surface, w): (Vec<Cyl>, Vec<f64>) =
            lifted.iter().filter_map(|(px, p, w)| Some((onto_surface(rig, &cyl, &surface, *px, *p)?, *w))).unzip();
        if on_surface.len() < 8 {
            return Err("the current tapping line does not meet the fitted trunk surface".into());
        }
        let th: Vec<f64> = on_surface.iter().map(|c| c.theta).collect();
        let (lo, hi) = th.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), &t| (l.min(t), u.max(t)));
        let arc = ArcLength::along(&surface, [lo - EXTEND, hi + EXTEND], surface.h0);
        let s: Vec<f64> = th.iter().map(|&t| arc.at(t)).collect();
        let h = Poly::fit_weighted_trimmed(&s, &on_surface.iter().map(|c| c.h).collect::<Vec<_>>(), &w, degree, 0.2)
            .ok_or("height fit of the tapping line failed")?;
        let mut zs: Vec<f64> = lifted.iter().map(|(_, p, _)| rig.depth_to_color.apply(*p)[2]).collect();
        zs.sort_by(f64::total_cmp);
        let median_depth = zs[zs.len() / 2];
        let mut line = SurfaceLine { cyl, h, arc, surface, theta_ab: [th[0], th[th.len() - 1]], median_depth };
        line.theta_ab = [
            line.theta_at_column(rig, ends_x[0], th[0], [lo, hi]),
            line.theta_at_column(rig, ends_x[1], th[th.len() - 1], [lo, hi]),
        ];
        Ok(line)
    }

    /// The point of the cut at θ, moved `dh` mm along the axis (up).
    pub fn point(&self, theta: f64, dh: f64) -> [f64; 3] {
        let h = self.h.eval(self.arc.at(theta)) + dh;
        self.cyl.to_point(Cyl { theta, h, rho: self.surface.rho(theta, h) })
    }

    /// θ where the cut's image crosses column `x`: the crossing nearest `near` within the data
    /// range `range` extended by [`EXTEND`] (without a crossing, `near`).
    fn theta_at_column(&self, rig: &Rig, x: f64, near: f64, range: [f64; 2]) -> f64 {
        let (lo, hi) = (range[0] - EXTEND, range[1] + EXTEND);
        let steps = 2000;
        let col = |t: f64| rig.color.project(rig.depth_to_color.apply(self.point(t, 0.0))).map(|uv| uv[0] - x);
        let mut best: Option<f64> = None;
        let mut prev: Option<(f64, f64)> = None;
        for k in 0..=steps {
            let t = lo + (hi - lo) * k as f64 / steps as f64;
            let Some(d) = col(t) else {
                prev = None;
                continue;
            };
            if let Some((tp, dp)) = prev {
                if (dp <= 0.0) != (d <= 0.0) {
                    let tc = tp + (t - tp) * dp / (dp - d);
                    if best.is_none_or(|b| (tc - near).abs() < (b - near).abs()) {
                        best = Some(tc);
                    }
                }
            }
            prev = Some((t, d));
        }
        best.unwrap_or(near)
    }

    /// Points every `spacing` mm of arc length along the cut moved `dh` mm along the axis, from A.
    pub fn cut_points(&self, dh: f64, spacing: f64) -> Vec<[f64; 3]> {
        let [ta, tb] = self.theta_ab;
        arc_length_points(|s| self.point(ta + (tb - ta) * s, dh), spacing)
    }
}

/// The boundary pixel `px` (lifted to `p`) moved along its colour ray onto `surface`: a few
/// secant steps on the ray parameter from the lifted point. None when it does not converge
/// within 20 mm of the lifted point (the ray misses the fitted surface).
fn onto_surface(rig: &Rig, cyl: &Cylinder, surface: &Surface, px: [f64; 2], p: [f64; 3]) -> Option<Cyl> {
    let (o, d) = color_ray(rig, px[0], px[1]);
    let at = |s: f64| add(o, scale(d, s));
    let gap = |s: f64| {
        let c = cyl.to_cyl(at(s));
        c.rho - surface.rho(c.theta, c.h)
    };
    let s0 = rig.depth_to_color.apply(p)[2];
    let (mut s1, mut s2) = (s0, s0 + 1.0);
    let (mut g1, mut g2) = (gap(s1), gap(s2));
    for _ in 0..12 {
        if (g2 - g1).abs() < 1e-12 {
            break;
        }
        let s3 = s2 - g2 * (s2 - s1) / (g2 - g1);
        (s1, g1) = (s2, g2);
        s2 = s3;
        g2 = gap(s2);
        if g2.abs() < 1e-6 {
            break;
        }
    }
    (g2.abs() < 1e-3 && (s2 - s0).abs() < 20.0).then(|| cyl.to_cyl(at(s2)))
}
