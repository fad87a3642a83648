//! The procedural scene: what is in it and where, sampled from a seed. Everything here is in a
//! world frame with Y up (gravity −Y), millimetres, the ground the plane y = 0. The renderer and
//! the truth writer move it into the depth camera's frame.
//!
//! The trunk is an elliptic cone: at height h along its (leaning) axis the section is an ellipse of
//! semi-axes s(h)·A1, s(h)·A2 along e1, e2, centred on the axis, with s(h) = 1 − k·h (taper).
//! Its surface is parameterised by (θ, h): P(θ, h) = base + h·axis + s(h)(A1 cos θ e1 + A2 sin θ e2).
//! The tapped panel is the part of that surface between θ_A and θ_B (the two cut ends) and
//! between the tapping line h_line(θ) and h_line(θ) + panel height; the tapping line rises from A
//! (start area) to B (end area) at the tapping slope — a half-spiral.
use super::rng::Rng;
use super::style::{BackgroundKind, Family, LightKind, Style, StyleSet};
use glam::{DMat3, DVec3};

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lighting {
    /// Direct sun through the canopy: hard shadows, dappled light, high contrast.
    Sunny,
    /// Overcast: soft sky light, no hard shadows.
    Cloudy,
    /// Night: a lamp beside the camera, dark background (tapping starts around 2 a.m.).
    Night,
}

impl Lighting {
    pub const ALL: [Lighting; 3] = [Lighting::Sunny, Lighting::Cloudy, Lighting::Night];
    pub fn name(self) -> &'static str {
        match self {
            Lighting::Sunny => "sunny",
            Lighting::Cloudy => "cloudy",
            Lighting::Night => "night",
        }
    }
}

/// Tapping age group label as the paper groups scenes: "1", "2", ">=3" years.
pub fn age_group(age_years: u32) -> &'static str {
    match age_years {
        0 | 1 => "1",
        2 => "2",
        _ => ">=3",
    }
}

/// An elliptic cone trunk (see the module docs).
#[derive(Clone, Debug)]
pub struct Trunk {
    pub base: DVec3,
    /// Unit axis, pointing up the trunk.
    pub axis: DVec3,
    pub e1: DVec3,
    pub e2: DVec3,
    /// Semi-axes at h = 0, mm.
    pub semi: [f64; 2],
    /// Relative taper per mm of height: s(h) = 1 − taper·h.
    pub taper: f64,
    pub height: f64,
    /// Texture seed and base bark colour (linear RGB albedo).
    pub tex_seed: u64,
    pub bark: [f64; 3],
}

/// A ray hit on a trunk: ray parameter, surface parameters, unit outward normal.
#[derive(Clone, Copy, Debug)]
pub struct TrunkHit {
    pub t: f64,
    pub theta: f64,
    pub h: f64,
    pub normal: DVec3,
}

impl Trunk {
    #[inline]
    pub fn scale(&self, h: f64) -> f64 {
        1.0 - self.taper * h
    }
    /// The centre of the section at height h (on the axis).
    #[inline]
    pub fn center(&self, h: f64) -> DVec3 {
        self.base + self.axis * h
    }
    #[inline]
    pub fn surface(&self, theta: f64, h: f64) -> DVec3 {
        let s = self.scale(h);
        self.center(h) + (self.e1 * (self.semi[0] * theta.cos()) + self.e2 * (self.semi[1] * theta.sin())) * s
    }
    /// Height of a point along the axis.
    #[inline]
    pub fn height_of(&self, p: DVec3) -> f64 {
        (p - self.base).dot(self.axis)
    }
    pub fn normal_at(&self, theta: f64, h: f64) -> DVec3 {
        let p = self.surface(theta, h) - self.base;
        let (x1, x2) = (p.dot(self.e1), p.dot(self.e2));
        let [a1, a2] = self.semi;
        (self.e1 * (x1 / (a1 * a1)) + self.e2 * (x2 / (a2 * a2)) + self.axis * (self.taper * self.scale(h))).normalize()
    }
    /// Mean radius at height h.
    pub fn mean_radius(&self, h: f64) -> f64 {
        0.5 * (self.semi[0] + self.semi[1]) * self.scale(h)
    }

    /// Nearest intersection with t in (tmin, tmax) and 0 ≤ h ≤ height.
    /// In units of the semi-axes the cone is X² + Y² = (1 − k·z)², a quadratic in t.
    pub fn intersect(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<TrunkHit> {
        let q = o - self.base;
        let [a1, a2] = self.semi;
        let (x, y, z) = (q.dot(self.e1) / a1, q.dot(self.e2) / a2, q.dot(self.axis));
        let (dx, dy, dz) = (d.dot(self.e1) / a1, d.dot(self.e2) / a2, d.dot(self.axis));
        let (w, dw) = (1.0 - self.taper * z, -self.taper * dz);
        let a = dx * dx + dy * dy - dw * dw;
        let b = 2.0 * (x * dx + y * dy - w * dw);
        let c = x * x + y * y - w * w;
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 || a.abs() < 1e-18 {
            return None;
        }
        let sq = disc.sqrt();
        // Numerically stable roots.
        let qq = -0.5 * (b + b.signum() * sq);
        let (mut t0, mut t1) = (qq / a, c / qq);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        for t in [t0, t1] {
            if t <= tmin || t >= tmax {
                continue;
            }
            let h = z + t * dz;
            let s = 1.0 - self.taper * h;
            if h < 0.0 || h > self.height || s <= 0.0 {
                continue;
            }
            let (px, py) = ((x + t * dx) / s, (y + t * dy) / s);
            let theta = py.atan2(px);
            let normal = (self.e1 * (px / a1) + self.e2 * (py / a2) + self.axis * (self.taper * s)).normalize();
            return Some(TrunkHit { t, theta, h, normal });
        }
        None
    }
}

/// The tapped panel on the main trunk.
#[derive(Clone, Debug)]
pub struct Panel {
    /// θ of the start-area end A (lower, image right) and of the end-area end B.
    pub theta_a: f64,
    pub theta_b: f64,
    /// Height of the tapping line at A.
    pub h_a: f64,
    /// Tapping slope (rad) of the line against the section plane.
    pub slope: f64,
    /// Height of the tapped (renewed-bark) band above the line.
    pub band: f64,
    /// Radius used to turn Δθ into arc length for the slope (mean radius at h_a).
    pub rbar: f64,
    /// Start/end area patch half-sizes: arc half-width and height half-extent (mm).
    pub end_half_arc: f64,
    pub end_half_h: f64,
}

impl Panel {
    /// Signed progress from A toward B in radians (0 at A, span at B).
    #[inline]
    pub fn progress(&self, theta: f64) -> f64 {
        let dir = (self.theta_b - self.theta_a).signum();
        wrap_pi(theta - self.theta_a) * dir
    }
    pub fn span(&self) -> f64 {
        (self.theta_b - self.theta_a).abs()
    }
    /// θ at progress u.
    #[inline]
    pub fn theta_at(&self, u: f64) -> f64 {
        self.theta_a + u * (self.theta_b - self.theta_a).signum()
    }
    /// Height of the current tapping line at progress u (may be evaluated beyond the ends).
    #[inline]
    pub fn line_h(&self, u: f64) -> f64 {
        self.h_a + u * self.rbar * self.slope.tan()
    }
}

/// Wrap an angle into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a % t;
    if x > std::f64::consts::PI {
        x -= t;
    } else if x <= -std::f64::consts::PI {
        x += t;
    }
    x
}

/// An undergrowth clump: an ellipsoid (centre, semi-axes along world x, y, z).
#[derive(Clone, Debug)]
pub struct Bush {
    pub center: DVec3,
    pub radii: DVec3,
    pub color: [f64; 3],
    pub tex_seed: u64,
}

impl Bush {
    pub fn intersect(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<(f64, DVec3)> {
        let q = (o - self.center) / self.radii;
        let dd = d / self.radii;
        let a = dd.dot(dd);
        let b = 2.0 * q.dot(dd);
        let c = q.dot(q) - 1.0;
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        for t in [(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)] {
            if t > tmin && t < tmax {
                let p = o + d * t;
                let n = ((p - self.center) / (self.radii * self.radii)).normalize();
                return Some((t, n));
            }
        }
        None
    }
}

/// The latex cup below the start area: the lower half of an ellipsoid (open at the top) with
/// horizontal radius `radius` and depth `depth`, its rim at `center.y`.
#[derive(Clone, Debug)]
pub struct Cup {
    pub center: DVec3,
    pub radius: f64,
    pub depth: f64,
    pub color: [f64; 3],
}

impl Cup {
    /// Nearest hit: ray parameter, outward normal, and whether it is the cup's inside.
    pub fn intersect(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<(f64, DVec3, bool)> {
        let r = DVec3::new(self.radius, self.depth, self.radius);
        let q = (o - self.center) / r;
        let dd = d / r;
        let a = dd.dot(dd);
        let b = 2.0 * q.dot(dd);
        let c = q.dot(q) - 1.0;
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        for (k, t) in [(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)].into_iter().enumerate() {
            if t > tmin && t < tmax {
                let p = o + d * t;
                if p.y <= self.center.y {
                    let n = ((p - self.center) / (r * r)).normalize();
                    return Some((t, n, k == 1));
                }
            }
        }
        None
    }
}

/// A backdrop plane behind the trunk (background kinds plain, gradient, texture).
#[derive(Clone, Debug)]
pub struct Backdrop {
    pub point: DVec3,
    /// Unit normal, toward the camera.
    pub normal: DVec3,
    /// Unit horizontal direction in the plane.
    pub right: DVec3,
    pub tex_seed: u64,
}

/// A pinhole camera pose in the world: centre and rotation whose rows are the camera's x (right),
/// y (down) and z (forward) axes, so p_cam = rot · (p_world − centre).
#[derive(Clone, Debug)]
pub struct Pose {
    pub centre: DVec3,
    pub rot: DMat3,
}

impl Pose {
    pub fn to_cam(&self, p: DVec3) -> DVec3 {
        self.rot * (p - self.centre)
    }
    pub fn dir_to_cam(&self, d: DVec3) -> DVec3 {
        self.rot * d
    }
    pub fn dir_to_world(&self, d: DVec3) -> DVec3 {
        self.rot.transpose() * d
    }
}

/// One whole scene.
#[derive(Clone, Debug)]
pub struct Scene {
    pub seed: u64,
    pub lighting: Lighting,
    pub age_years: u32,
    pub trunk: Trunk,
    pub panel: Panel,
    pub neighbours: Vec<Trunk>,
    pub bushes: Vec<Bush>,
    /// The depth camera in the world (the colour camera follows from camera.json's extrinsics).
    pub camera: Pose,
    /// Unit direction toward the sun (sunny/cloudy key light).
    pub sun_dir: DVec3,
    /// Lamp position for night scenes (beside the camera).
    pub lamp: DVec3,
    pub ground_seed: u64,
    /// Exposure multiplier of the colour camera.
    pub exposure: f64,
    /// Distance from the depth camera centre to the middle of the tapping line, mm.
    pub camera_distance_mm: f64,
    /// The style families' choices for this frame (all `None`: classic).
    pub style: Style,
    /// Whether the ground plane is there (not with a backdrop).
    pub ground: bool,
    pub backdrop: Option<Backdrop>,
    pub cup: Option<Cup>,
}

/// Accepted camera distances, mm: the sampler's geometry (and the 16-bit depth) hold inside it.
pub const DISTANCE_MM: std::ops::RangeInclusive<f64> = 200.0..=10_000.0;

/// Ranges the scene sampler draws from (the defaults are the issue's).
#[derive(Clone, Debug)]
pub struct SceneRanges {
    pub distance_mm: [f64; 2],
    pub slope_deg: [f64; 2],
    /// Randomised style families (default: none, the classic look; `tapvision synth` defaults
    /// to all).
    pub styles: StyleSet,
}

impl Default for SceneRanges {
    fn default() -> Self {
        SceneRanges { distance_mm: [500.0, 1500.0], slope_deg: [25.0, 35.0], styles: StyleSet::CLASSIC }
    }
}

/// Orthonormal (e1, e2) perpendicular to a unit axis, rotated by `phase` around it.
fn frame_around(axis: DVec3, phase: f64) -> (DVec3, DVec3) {
    let helper = if axis.x.abs() < 0.9 { DVec3::X } else { DVec3::Z };
    let u = axis.cross(helper).normalize();
    let v = axis.cross(u);
    let (s, c) = phase.sin_cos();
    (u * c + v * s, v * c - u * s)
}

fn look_rotation(forward: DVec3, roll: f64) -> DMat3 {
    let f = forward.normalize();
    let right = f.cross(DVec3::Y).normalize();
    let down = f.cross(right);
    let (s, c) = roll.sin_cos();
    let (r2, d2) = (right * c + down * s, down * c - right * s);
    DMat3::from_cols(r2, d2, f).transpose()
}

fn bark_color(rng: &mut Rng) -> [f64; 3] {
    // Rubber-tree bark: grey-brown, a little variation per tree (linear albedo).
    let g = rng.range(0.16, 0.26);
    [g * rng.range(1.0, 1.15), g * rng.range(0.92, 1.0), g * rng.range(0.78, 0.9)]
}

/// What the sampler needs to know about the cameras: the depth and colour intrinsics and the
/// colour camera's offset, to keep the cut ends inside both images.
pub struct ViewCheck<'a> {
    pub rig: &'a crate::geometry::Rig,
}

impl Scene {
    /// Sample a scene. Lighting and age are drawn uniformly unless forced.
    pub fn sample(
        seed: u64,
        ranges: &SceneRanges,
        check: &ViewCheck,
        lighting: Option<Lighting>,
        age: Option<u32>,
    ) -> Scene {
        let mut rng = Rng::new(seed);
        let lighting = lighting.unwrap_or(Lighting::ALL[rng.below(3) as usize]);
        let age_years = age.unwrap_or(1 + rng.below(3) as u32);
        // The families draw from their own streams: the classic stream below stays as it was.
        let style = Style::draw(seed, ranges.styles, lighting);
        let geometry = style.geometry.clone();

        // Main trunk: lean up to 6° toward a random azimuth; girth 50–100 cm.
        let lean_deg = rng.range(0.0, 6.0f64);
        let lean = geometry.as_ref().map_or(lean_deg, |g| g.lean_deg).to_radians();
        let lean_az = rng.range(0.0, std::f64::consts::TAU);
        let axis = DVec3::new(lean.sin() * lean_az.cos(), lean.cos(), lean.sin() * lean_az.sin()).normalize();
        let (e1, e2) = frame_around(axis, rng.range(0.0, std::f64::consts::PI));
        let a1 = rng.range(85.0, 160.0);
        let a2 = a1 * rng.range(0.82, 0.97);
        let (a1, a2) = geometry.as_ref().map_or((a1, a2), |g| (g.radius_mm, g.radius_mm * g.ratio));
        let trunk = Trunk {
            base: DVec3::ZERO,
            axis,
            e1,
            e2,
            semi: [a1, a2],
            taper: rng.range(2e-5, 8e-5),
            height: 5000.0,
            tex_seed: rng.fork(),
            bark: bark_color(&mut rng),
        };

        let slope = rng.range(ranges.slope_deg[0], ranges.slope_deg[1]).to_radians();
        let band = match age_years {
            0 | 1 => rng.range(110.0, 190.0),
            2 => rng.range(240.0, 340.0),
            _ => rng.range(380.0, 560.0),
        };
        let h_a = rng.range(750.0, 1250.0);
        let span = rng.range(100.0, 130.0f64).to_radians();
        let rbar = trunk.mean_radius(h_a);
        let end_half_arc = rng.range(14.0, 22.0);
        let end_half_h = rng.range(16.0, 26.0);

        // Camera and panel orientation: retry until both cut ends face the camera and project
        // well inside both images (the paper's frames all show the start and end areas).
        let rig = check.rig;
        let mut tries = 0;
        loop {
            tries += 1;
            let theta_c = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
            let dir = if rng.f64() < 0.5 { 1.0 } else { -1.0 };
            let panel = Panel {
                theta_a: theta_c - dir * span / 2.0,
                theta_b: theta_c + dir * span / 2.0,
                h_a,
                slope,
                band,
                rbar,
                end_half_arc,
                end_half_h,
            };
            let mid_u = span / 2.0;
            let mid = trunk.surface(theta_c, panel.line_h(mid_u));
            let n_mid = trunk.normal_at(theta_c, panel.line_h(mid_u));
            // View direction: from the panel's outward normal, swung around the axis and tilted.
            let az = rng.range(-18.0, 18.0f64).to_radians();
            let el = rng.range(-12.0, 18.0f64).to_radians();
            let horiz = (n_mid - axis * n_mid.dot(axis)).normalize();
            let side = axis.cross(horiz);
            let out = (horiz * az.cos() + side * az.sin()) * el.cos() + axis * el.sin();
            let dist = rng.range(ranges.distance_mm[0], ranges.distance_mm[1]);
            let centre = mid + out * dist;
            // Aim near the line's middle, jittered so the target is not always centred.
            let aim = mid + axis * rng.range(-0.05, 0.12) * dist + side * rng.range(-0.08, 0.08) * dist;
            let rot = look_rotation(aim - centre, rng.range(-5.0, 5.0f64).to_radians());
            let camera = Pose { centre, rot };

            let mut ok = true;
            let mut xa = 0.0;
            let mut xb = 0.0;
            for (k, u) in [0.0, span].into_iter().enumerate() {
                let th = panel.theta_at(u);
                let h = panel.line_h(u);
                for (dth, dh) in [(0.0, 0.0), (0.0, band), (0.0, -end_half_h - 10.0)] {
                    let p = trunk.surface(th + dth, h + dh);
                    let n = trunk.normal_at(th, h + dh);
                    let facing = n.dot((centre - p).normalize());
                    let pc = camera.to_cam(p);
                    if facing < 0.3 || (dh == 0.0 && !inside_both(rig, pc, 0.06)) {
                        ok = false;
                    }
                    if dh == 0.0 {
                        let px = rig.depth.pinhole.project(pc.to_array()).map(|q| q[0]).unwrap_or(0.0);
                        if k == 0 {
                            xa = px
                        } else {
                            xb = px
                        }
                    }
                }
            }
            // The start area must be the image-right end (docs/design.md §5).
            if ok && xa <= xb {
                ok = false;
            }
            if ok || tries > 5000 {
                let mut scene = Scene {
                    seed,
                    lighting,
                    age_years,
                    trunk,
                    panel,
                    neighbours: Vec::new(),
                    bushes: Vec::new(),
                    camera,
                    sun_dir: DVec3::Y,
                    lamp: centre,
                    ground_seed: rng.fork(),
                    exposure: 1.0,
                    camera_distance_mm: dist,
                    style,
                    ground: true,
                    backdrop: None,
                    cup: None,
                };
                scene.add_clutter(&mut rng, mid);
                scene.set_lights(&mut rng);
                scene.apply_style(mid);
                return scene;
            }
        }
    }

    fn add_clutter(&mut self, rng: &mut Rng, target: DVec3) {
        let cam = self.camera.centre;
        // Neighbouring trunks, plantation-like (3 m × 7 m rows, jittered), never between the
        // camera and the panel.
        let row_az = rng.range(0.0, std::f64::consts::PI);
        let (ra, rb) = (DVec3::new(row_az.cos(), 0.0, row_az.sin()), DVec3::new(-row_az.sin(), 0.0, row_az.cos()));
        for i in -3i32..=3 {
            for j in -1i32..=1 {
                if i == 0 && j == 0 {
                    continue;
                }
                let pos = ra * (i as f64 * 3000.0 + rng.range(-400.0, 400.0))
                    + rb * (j as f64 * 6500.0 + rng.range(-600.0, 600.0));
                let r = rng.range(80.0, 170.0);
                if segment_distance(DVec3::new(pos.x, target.y, pos.z), cam, target) < r + 250.0 {
                    continue;
                }
                let lean = rng.range(0.0, 7.0f64).to_radians();
                let az = rng.range(0.0, std::f64::consts::TAU);
                let axis = DVec3::new(lean.sin() * az.cos(), lean.cos(), lean.sin() * az.sin());
                let (e1, e2) = frame_around(axis, rng.range(0.0, 3.0));
                self.neighbours.push(Trunk {
                    base: pos,
                    axis,
                    e1,
                    e2,
                    semi: [r, r * rng.range(0.85, 1.0)],
                    taper: rng.range(2e-5, 8e-5),
                    height: 6000.0,
                    tex_seed: rng.fork(),
                    bark: bark_color(rng),
                });
            }
        }
        // Undergrowth: low clumps on the ground, kept out of the line of sight to the panel.
        let n = 6 + rng.below(8) as usize;
        for _ in 0..n {
            let ang = rng.range(0.0, std::f64::consts::TAU);
            let dist = rng.range(250.0, 4000.0);
            let c = self.trunk.base + DVec3::new(ang.cos(), 0.0, ang.sin()) * dist;
            let rx = rng.range(150.0, 500.0);
            let ry = rng.range(120.0, 450.0);
            let center = DVec3::new(c.x, ry * rng.range(0.2, 0.7), c.z);
            let top = center.y + ry;
            // Reject clumps that would hide part of the panel.
            let mut hides = false;
            for u in [0.0, 0.5, 1.0] {
                let th = self.panel.theta_at(u * self.panel.span());
                let h0 = self.panel.line_h(u * self.panel.span());
                for dh in [-40.0, 0.0, self.panel.band] {
                    let p = self.trunk.surface(th, h0 + dh);
                    if segment_distance(center, cam, p) < rx.max(ry) + 60.0
                        || (p.y < top + 50.0 && segment_distance(center, cam, p) < rx * 1.5)
                    {
                        hides = true;
                    }
                }
            }
            if hides || (center - self.trunk.base).length() < rx + self.trunk.semi[0] + 30.0 {
                continue;
            }
            let g = rng.range(0.5, 1.0);
            self.bushes.push(Bush {
                center,
                radii: DVec3::new(rx, ry, rx * rng.range(0.7, 1.3)),
                color: [0.05 * g, rng.range(0.12, 0.2) * g, 0.03 * g],
                tex_seed: rng.fork(),
            });
        }
    }

    fn set_lights(&mut self, rng: &mut Rng) {
        let el = rng.range(30.0, 62.0f64).to_radians();
        let az = rng.range(0.0, std::f64::consts::TAU);
        self.sun_dir = DVec3::new(el.cos() * az.cos(), el.sin(), el.cos() * az.sin());
        // Lamp: beside the camera (head-lamp or robot light), 80–200 mm off.
        let off = self.camera.dir_to_world(DVec3::new(rng.range(-200.0, 200.0), rng.range(-200.0, -80.0), 0.0));
        self.lamp = self.camera.centre + off;
        self.exposure = match self.lighting {
            Lighting::Sunny => rng.range(1.0, 1.35),
            Lighting::Cloudy => rng.range(0.85, 1.15),
            Lighting::Night => rng.range(0.8, 1.2),
        };
    }
}

impl Scene {
    /// Points of the panel (and just below its cut) whose lines of sight must stay clear.
    fn panel_probes(&self) -> Vec<DVec3> {
        let mut out = Vec::new();
        for u in [0.0, 0.25, 0.5, 0.75, 1.0] {
            let th = self.panel.theta_at(u * self.panel.span());
            let h0 = self.panel.line_h(u * self.panel.span());
            for dh in [-40.0, 0.0, self.panel.band] {
                out.push(self.trunk.surface(th, h0 + dh));
            }
        }
        out
    }

    /// What the style families place in the scene once it is sampled (the classic look when
    /// none is on): lights, background, the cup. Draws come from the families' placement streams.
    fn apply_style(&mut self, target: DVec3) {
        if let Some(l) = self.style.light.clone() {
            if let Some(el) = l.elevation_deg {
                let az = self.sun_dir.z.atan2(self.sun_dir.x);
                let el = el.to_radians();
                self.sun_dir = DVec3::new(el.cos() * az.cos(), el.sin(), el.cos() * az.sin());
            }
            if let Some([x, y]) = l.lamp_offset_mm {
                let z = if l.kind == LightKind::Flash { 0.0 } else { -30.0 };
                self.lamp = self.camera.centre + self.camera.dir_to_world(DVec3::new(x, y, z));
            }
        }
        if let Some(bg) = self.style.background.clone() {
            if bg.kind != BackgroundKind::Forest {
                self.neighbours.clear();
                self.bushes.clear();
            }
            let cam = self.camera.centre;
            let to = target - cam;
            let fwd = DVec3::new(to.x, 0.0, to.z).normalize_or(DVec3::Z);
            if bg.has_backdrop() {
                self.ground = false;
                let axis_pt = self.trunk.center(self.trunk.height_of(target));
                let dist = bg.distance_mm.max(self.trunk.semi[0] + 350.0);
                let mut rng = Family::Background.placement_rng(self.seed);
                self.backdrop = Some(Backdrop {
                    point: axis_pt + fwd * dist,
                    normal: -fwd,
                    right: DVec3::new(-fwd.z, 0.0, fwd.x),
                    tex_seed: rng.fork(),
                });
            }
            if bg.kind == BackgroundKind::Trunks {
                self.add_trunks_at_all_depths(bg.neighbours, fwd);
            }
        }
        if let Some(cup) = self.style.panel.as_ref().and_then(|p| p.cup.clone()) {
            let p = &self.panel;
            let th = p.theta_at(0.0);
            let h = p.line_h(0.0) - p.end_half_h - cup.drop_mm;
            let at = self.trunk.surface(th, h);
            let n = self.trunk.normal_at(th, h);
            let nh = DVec3::new(n.x, 0.0, n.z).normalize_or(n);
            self.cup = Some(Cup {
                center: at + nh * (cup.radius_mm + 4.0),
                radius: cup.radius_mm,
                depth: cup.radius_mm * 0.8,
                color: cup.color,
            });
        }
    }

    /// Background kind `trunks`: trunks anywhere from 0.4 to 14 m from the camera inside its
    /// field of view (near ones included), kept off the camera, the main trunk and the lines
    /// of sight to the panel.
    fn add_trunks_at_all_depths(&mut self, n: u32, fwd: DVec3) {
        let mut rng = Family::Background.placement_rng(self.seed ^ 0x7275);
        let cam = self.camera.centre;
        let cam_g = DVec3::new(cam.x, 0.0, cam.z);
        let side = DVec3::new(-fwd.z, 0.0, fwd.x);
        let probes = self.panel_probes();
        let base = self.trunk.base;
        let mut placed = 0;
        for _ in 0..300 {
            if placed >= n {
                break;
            }
            let along = rng.range(0.4, 14.0) * 1000.0;
            let lateral = along * rng.range(-40.0, 40.0f64).to_radians().tan();
            let pos = cam_g + fwd * along + side * lateral;
            let r = rng.range(60.0, 220.0);
            let lean = rng.range(0.0, 4.0f64).to_radians();
            let az = rng.range(0.0, std::f64::consts::TAU);
            let phase = rng.range(0.0, 3.0);
            let ratio = rng.range(0.85, 1.0);
            let bark = bark_color(&mut rng);
            let tex_seed = rng.fork();
            if (pos - cam_g).length() < r + 300.0
                || (pos - DVec3::new(base.x, 0.0, base.z)).length() < r + self.trunk.semi[0] + 150.0
                || probes.iter().any(|&p| segment_distance(DVec3::new(pos.x, p.y, pos.z), cam, p) < r + 150.0)
            {
                continue;
            }
            let axis = DVec3::new(lean.sin() * az.cos(), lean.cos(), lean.sin() * az.sin());
            let (e1, e2) = frame_around(axis, phase);
            self.neighbours.push(Trunk {
                base: pos,
                axis,
                e1,
                e2,
                semi: [r, r * ratio],
                taper: 4e-5,
                height: 8000.0,
                tex_seed,
                bark,
            });
            placed += 1;
        }
    }
}

/// True when a depth-camera-frame point projects inside both images, `margin` (fraction of the
/// size) away from the borders.
pub fn inside_both(rig: &crate::geometry::Rig, p_depth: DVec3, margin: f64) -> bool {
    let pc = rig.depth_to_color.apply(p_depth.to_array());
    let ok = |cam: &crate::geometry::Intrinsics, p: [f64; 3]| match cam.project(p) {
        Some([u, v]) => {
            let (mx, my) = (cam.width as f64 * margin, cam.height as f64 * margin);
            u > mx && u < cam.width as f64 - mx && v > my && v < cam.height as f64 - my
        }
        None => false,
    };
    ok(&rig.depth.pinhole, p_depth.to_array()) && ok(&rig.color, pc)
}

/// Distance from point p to the segment a–b.
pub fn segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (a + ab * t - p).length()
}
