//! The RGB-D rig as `camera.json` describes it (docs/design.md §5): two pinhole cameras (optionally with
//! OpenCV distortion: Brown–Conrady k1 k2 p1 p2 k3, or the rational model k1 k2 p1 p2 k3 k4 k5 k6)
//! and the rigid transform p_color = R·p_depth + t, in mm.
//! Pixel (u, v) integer indices are pixel centres: x = (u − cx)·z/fx (Open3D/OpenCV convention).
//!
//! A *registered* rig (`"registered": true`) is one whose depth image the driver already
//! re-projected into the colour camera: depth pixel (u, v) is colour pixel (u, v), the depth
//! intrinsics are the colour's and the transform is the identity. camera.json may then leave out
//! the depth pinhole keys and `depth_to_color` (they are filled in), and registration skips the
//! re-projection (docs/geometry.md, "Registered depth").
use crate::check;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Accepted ranges of camera.json's numbers: generous for any real RGB-D rig, tight enough that
/// a unit mix-up (metres for mm, a focal length of 0) fails here.
pub mod limits {
    use std::ops::RangeInclusive;
    pub const FOCAL_PX: RangeInclusive<f64> = 1e-3..=1e6;
    pub const CENTRE_PX: RangeInclusive<f64> = -1e6..=1e6;
    pub const DISTORTION: RangeInclusive<f64> = -1e3..=1e3;
    pub const DEPTH_UNIT_MM: RangeInclusive<f64> = 1e-3..=1e3;
    pub const TRANSLATION_MM: RangeInclusive<f64> = -1e5..=1e5;
    /// Largest |R·Rᵀ − I| entry of the depth-to-colour rotation.
    pub const ROTATION_TOLERANCE: f64 = 1e-3;
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// OpenCV order [k1, k2, p1, p2, k3] or [k1, k2, p1, p2, k3, k4, k5, k6]; absent = none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<Distortion>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepthIntrinsics {
    #[serde(flatten)]
    pub pinhole: Intrinsics,
    /// Depth PNG value × depth_unit_mm = depth in mm.
    #[serde(default = "one")]
    pub depth_unit_mm: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Extrinsics {
    /// Row-major 3×3 rotation.
    pub rotation: [f64; 9],
    pub translation_mm: [f64; 3],
}

/// The whole `camera.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rig {
    /// Depth already registered to colour (same size and intrinsics, identity transform).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub registered: bool,
    pub color: Intrinsics,
    pub depth: DepthIntrinsics,
    pub depth_to_color: Extrinsics,
}

/// The identity rotation, row-major.
pub const IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

impl Intrinsics {
    /// Pixel (u, v) of a camera-frame point, distorted when distortion is present; None behind
    /// the camera or where the distortion model folds over (a radial factor ≤ 0: far outside
    /// the image, the polynomials no longer describe the lens).
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if p[2] <= 0.0 {
            return None;
        }
        let (mut x, mut y) = (p[0] / p[2], p[1] / p[2]);
        if let Some(d) = &self.distortion {
            if !d.is_projectable(x * x + y * y) {
                return None;
            }
            (x, y) = d.distort(x, y);
        }
        Some([self.fx * x + self.cx, self.fy * y + self.cy])
    }

    /// Camera-frame point at depth z for pixel (u, v), undistorting when distortion is present.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> [f64; 3] {
        let (mut x, mut y) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        if let Some(d) = &self.distortion {
            (x, y) = d.undistort(x, y);
        }
        [x * z, y * z, z]
    }
}

/// OpenCV's lens distortion on normalised coordinates (x = X/Z, y = Y/Z), as `cv::projectPoints`
/// applies it: Brown–Conrady `[k1, k2, p1, p2, k3]`, or the rational model
/// `[k1, k2, p1, p2, k3, k4, k5, k6]` whose radial factor is
/// (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶). camera.json holds the 5 or 8
/// numbers in this order and is written back with as many as it held.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Distortion {
    BrownConrady([f64; 5]),
    Rational([f64; 8]),
}

/// The lengths camera.json's `distortion` may have, for messages.
pub const DISTORTION_LENGTHS: &str = "5 (k1 k2 p1 p2 k3) or 8 (k1 k2 p1 p2 k3 k4 k5 k6)";

impl From<[f64; 5]> for Distortion {
    fn from(c: [f64; 5]) -> Distortion {
        Distortion::BrownConrady(c)
    }
}

impl From<[f64; 8]> for Distortion {
    fn from(c: [f64; 8]) -> Distortion {
        Distortion::Rational(c)
    }
}

impl Distortion {
    /// 5 or 8 coefficients in OpenCV's order; None for any other count.
    pub fn from_slice(c: &[f64]) -> Option<Distortion> {
        match c.len() {
            5 => c.try_into().ok().map(Distortion::BrownConrady),
            8 => c.try_into().ok().map(Distortion::Rational),
            _ => None,
        }
    }

    /// The coefficients as given (5 or 8).
    pub fn coefficients(&self) -> &[f64] {
        match self {
            Distortion::BrownConrady(c) => c,
            Distortion::Rational(c) => c,
        }
    }

    /// All eight, [k1, k2, p1, p2, k3, k4, k5, k6] (k4 = k5 = k6 = 0 for Brown–Conrady).
    pub fn rational(&self) -> [f64; 8] {
        let mut all = [0.0; 8];
        all[..self.coefficients().len()].copy_from_slice(self.coefficients());
        all
    }

    pub fn is_zero(&self) -> bool {
        self.coefficients().iter().all(|&v| v == 0.0)
    }

    /// The radial factor's numerator 1 + k1 r² + k2 r⁴ + k3 r⁶ and denominator
    /// 1 + k4 r² + k5 r⁴ + k6 r⁶ at r² = `r2`.
    pub fn radial_terms(&self, r2: f64) -> (f64, f64) {
        let [k1, k2, _, _, k3, k4, k5, k6] = self.rational();
        (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)), 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    }

    /// Whether a point at r² = `r2` projects: numerator and denominator both positive (where
    /// either is not, the model folds the ray back through the centre or sends it to infinity).
    pub fn is_projectable(&self, r2: f64) -> bool {
        let (num, den) = self.radial_terms(r2);
        num > 0.0 && den > 0.0
    }

    /// `cv::projectPoints`' distortion of an undistorted normalised point.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let (num, den) = self.radial_terms(r2);
        let radial = num / den;
        let (dx, dy) = self.tangential(x, y);
        (x * radial + dx, y * radial + dy)
    }

    fn tangential(&self, x: f64, y: f64) -> (f64, f64) {
        let [_, _, p1, p2, ..] = self.rational();
        let r2 = x * x + y * y;
        (2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)
    }

    /// ∂(xd, yd)/∂(x, y) of [`Distortion::distort`], row-major.
    fn jacobian(&self, x: f64, y: f64) -> [f64; 4] {
        let [k1, k2, p1, p2, k3, k4, k5, k6] = self.rational();
        let s = x * x + y * y;
        let (num, den) = self.radial_terms(s);
        let (dnum, dden) = (k1 + s * (2.0 * k2 + 3.0 * k3 * s), k4 + s * (2.0 * k5 + 3.0 * k6 * s));
        let radial = num / den;
        let dr = (dnum * den - num * dden) / (den * den);
        let cross = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
        [
            radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x,
            cross,
            cross,
            radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x,
        ]
    }

    /// Inverse of [`Distortion::distort`]: `cv::undistortPoints`' fixed-point iteration
    /// x ← (x_d − tangential(x))·icdist(x), icdist = (1 + k4 r² + k5 r⁴ + k6 r⁶)/(1 + k1 r² + k2 r⁴ + k3 r⁶),
    /// stopping early where icdist turns non-positive as OpenCV does (the result stays finite);
    /// then Newton steps on
    /// distort(x) = x_d (halved while they do not reduce the residual) take it to the exact
    /// inverse where the fixed point converges slowly (strong wide-angle models).
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (num, den) = self.radial_terms(x * x + y * y);
            let icdist = den / num;
            if !(icdist > 0.0 && icdist.is_finite()) {
                break;
            }
            let (dx, dy) = self.tangential(x, y);
            let (nx, ny) = ((xd - dx) * icdist, (yd - dy) * icdist);
            if !(nx.is_finite() && ny.is_finite()) {
                break;
            }
            let step = (nx - x).abs().max((ny - y).abs());
            (x, y) = (nx, ny);
            if step < 1e-15 {
                break;
            }
        }
        let residual = |x: f64, y: f64| {
            let (u, v) = self.distort(x, y);
            let e = (u - xd).abs().max((v - yd).abs());
            if e.is_finite() {
                e
            } else {
                f64::INFINITY
            }
        };
        let mut err = residual(x, y);
        for _ in 0..30 {
            if err < 1e-15 {
                break;
            }
            let (u, v) = self.distort(x, y);
            let (ex, ey) = (u - xd, v - yd);
            let [a, b, c, d] = self.jacobian(x, y);
            let det = a * d - b * c;
            if !(det.is_finite() && det != 0.0) {
                break;
            }
            let (sx, sy) = ((d * ex - b * ey) / det, (a * ey - c * ex) / det);
            let mut scale = 1.0;
            let mut improved = false;
            for _ in 0..8 {
                let (nx, ny) = (x - scale * sx, y - scale * sy);
                let e = residual(nx, ny);
                if e < err {
                    (x, y, err, improved) = (nx, ny, e, true);
                    break;
                }
                scale *= 0.5;
            }
            if !improved {
                break;
            }
        }
        (x, y)
    }
}

impl Serialize for Distortion {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.coefficients().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Distortion {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Distortion, D::Error> {
        let c = Vec::<f64>::deserialize(d)?;
        Distortion::from_slice(&c).ok_or_else(|| serde::de::Error::invalid_length(c.len(), &DISTORTION_LENGTHS))
    }
}

impl Extrinsics {
    /// p_color = R·p_depth + t.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation_mm;
        [
            r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + t[0],
            r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + t[1],
            r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + t[2],
        ]
    }
}

impl Rig {
    /// The Kinect V2 defaults of docs/design.md §5 (Open3D's Kinect2 intrinsics, 52 mm baseline).
    pub fn kinect_v2() -> Rig {
        Rig {
            registered: false,
            color: Intrinsics {
                width: 1920,
                height: 1080,
                fx: 1059.97,
                fy: 1059.97,
                cx: 975.72,
                cy: 545.95,
                distortion: None,
            },
            depth: DepthIntrinsics {
                pinhole: Intrinsics {
                    width: 512,
                    height: 424,
                    fx: 365.456,
                    fy: 365.456,
                    cx: 254.878,
                    cy: 205.395,
                    distortion: None,
                },
                depth_unit_mm: 1.0,
            },
            depth_to_color: Extrinsics {
                rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                translation_mm: [52.0, 0.0, 0.0],
            },
        }
    }

    pub fn load(path: impl AsRef<Path>) -> Result<Rig> {
        let path = path.as_ref();
        let bytes = crate::files::read_file(path)?;
        Rig::from_json(&bytes, &path.display().to_string())
    }

    /// The registered rig of a colour camera: depth pixel (u, v) is colour pixel (u, v).
    pub fn registered(color: Intrinsics, depth_unit_mm: f64) -> Rig {
        Rig {
            registered: true,
            depth: DepthIntrinsics { pinhole: color.clone(), depth_unit_mm },
            color,
            depth_to_color: Extrinsics { rotation: IDENTITY, translation_mm: [0.0; 3] },
        }
    }

    /// A rig from camera.json text; `origin` names where it came from in errors (a path, or
    /// "camera dict" for the Python API). Unknown keys (a misspelt key would silently leave its
    /// default in place) and values out of range are errors naming the key.
    pub fn from_json(bytes: &[u8], origin: &str) -> Result<Rig> {
        Self::parse_checked(bytes).map_err(|e| Error::io(origin, e))
    }

    fn parse_checked(bytes: &[u8]) -> Result<Rig> {
        let mut v: serde_json::Value =
            serde_json::from_slice(bytes).map_err(|e| Error::input(format!("not a camera.json: {e}")))?;
        // serde's deny_unknown_fields does not combine with the flattened pinhole of `depth`,
        // so the keys are checked on the JSON tree, one object at a time.
        const PINHOLE: [&str; 7] = ["width", "height", "fx", "fy", "cx", "cy", "distortion"];
        let depth_keys: Vec<&str> = PINHOLE.iter().copied().chain(["depth_unit_mm"]).collect();
        check::known_keys(&v, "", &["registered", "color", "depth", "depth_to_color"])?;
        check::known_keys(&v["color"], "color", &PINHOLE)?;
        check::known_keys(&v["depth"], "depth", &depth_keys)?;
        check::known_keys(&v["depth_to_color"], "depth_to_color", &["rotation", "translation_mm"])?;
        for name in ["color", "depth"] {
            if let Some(d) = v[name].get("distortion").and_then(|d| d.as_array()) {
                if Distortion::from_slice(&vec![0.0; d.len()]).is_none() {
                    return Err(Error::input(format!(
                        "`{name}.distortion` holds {} numbers: it must hold {DISTORTION_LENGTHS}",
                        d.len()
                    )));
                }
            }
        }
        if v["registered"] == serde_json::Value::Bool(true) {
            fill_registered(&mut v);
        }
        let rig: Rig = serde_json::from_value(v).map_err(|e| Error::input(format!("not a camera.json: {e}")))?;
        rig.validate()?;
        Ok(rig)
    }

    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        crate::files::write_file(path, self.to_json()?.as_bytes())
    }

    /// The camera.json text of the rig (what [`Rig::save`] writes).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| Error::input(e.to_string()))
    }

    /// Every number finite and in range (see [`limits`]), the rotation a rotation; a registered
    /// rig's depth camera the colour camera.
    pub fn validate(&self) -> Result<()> {
        if self.registered {
            let d = &self.depth.pinhole;
            if *d != self.color {
                return Err(Error::input(format!(
                    "`registered` is true but the depth intrinsics differ from the colour's ({}x{} fx {} cx {} vs {}x{} fx {} cx {}): \
                     a registered depth image has the colour image's pixels",
                    d.width, d.height, d.fx, d.cx, self.color.width, self.color.height, self.color.fx, self.color.cx
                )));
            }
            if self.depth_to_color.rotation != IDENTITY || self.depth_to_color.translation_mm != [0.0; 3] {
                return Err(Error::input(
                    "`registered` is true but `depth_to_color` is not the identity: a registered depth image is in the colour camera's frame",
                ));
            }
        }
        for (name, c) in [("color", &self.color), ("depth", &self.depth.pinhole)] {
            for (key, v) in [("width", c.width), ("height", c.height)] {
                check::int_in(&format!("`{name}.{key}`"), v, &(1..=check::MAX_IMAGE_SIDE))?;
            }
            for (key, v) in [("fx", c.fx), ("fy", c.fy)] {
                check::finite_in(&format!("`{name}.{key}`"), v, &limits::FOCAL_PX)?;
            }
            for (key, v) in [("cx", c.cx), ("cy", c.cy)] {
                check::finite_in(&format!("`{name}.{key}`"), v, &limits::CENTRE_PX)?;
            }
            for v in c.distortion.iter().flat_map(|d| d.coefficients()) {
                check::finite_in(&format!("`{name}.distortion` value"), *v, &limits::DISTORTION)?;
            }
            check_invertible(name, c)?;
        }
        check::finite_in("`depth.depth_unit_mm`", self.depth.depth_unit_mm, &limits::DEPTH_UNIT_MM)?;
        for v in self.depth_to_color.translation_mm {
            check::finite_in("`depth_to_color.translation_mm` value", v, &limits::TRANSLATION_MM)?;
        }
        let r = &self.depth_to_color.rotation;
        if let Some(v) = r.iter().find(|v| !v.is_finite()) {
            return Err(Error::input(format!("`depth_to_color.rotation` holds {v}: it must be finite")));
        }
        // R·Rᵀ = I and det R = +1, to calibration precision.
        let row = |i: usize| [r[3 * i], r[3 * i + 1], r[3 * i + 2]];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let off = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| (dot(row(i), row(j)) - (i == j) as u8 as f64).abs())
            .fold(0.0, f64::max);
        let (a, b, c) = (row(0), row(1), row(2));
        let det = dot(a, [b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0]]);
        if off > limits::ROTATION_TOLERANCE || det < 0.0 {
            return Err(Error::input(format!(
                "`depth_to_color.rotation` is not a rotation (|R·Rᵀ − I| = {off:.2e}, det {det:.3}; tolerance {:.0e})",
                limits::ROTATION_TOLERANCE
            )));
        }
        Ok(())
    }

    /// Whether depth pixel (u, v) is colour pixel (u, v) by declaration (`registered: true`).
    pub fn is_registered(&self) -> bool {
        self.registered
    }

    /// A mirror of the rig for a smaller colour image (e.g. `synth --size 960x540`): scales the
    /// colour intrinsics so that the same rays land on the same relative pixels.
    pub fn with_color_size(&self, width: u32, height: u32) -> Rig {
        let mut r = self.clone();
        let (sx, sy) = (width as f64 / self.color.width as f64, height as f64 / self.color.height as f64);
        r.color.width = width;
        r.color.height = height;
        r.color.fx *= sx;
        r.color.fy *= sy;
        // Pixel centres: u' + 0.5 = (u + 0.5)·s.
        r.color.cx = (self.color.cx + 0.5) * sx - 0.5;
        r.color.cy = (self.color.cy + 0.5) * sy - 0.5;
        if r.registered {
            r.depth.pinhole = r.color.clone();
        }
        r
    }
}

/// Border pixels (the image's outer edge, 16 steps a side) at which [`check_invertible`] tries
/// the distortion model.
const BORDER_STEPS: u32 = 16;

/// Largest |distort(undistort(p)) − p|, in pixels, accepted at the image border.
const INVERSE_TOLERANCE_PX: f64 = 1e-3;

/// The smallest value of 1 + a·s + b·s² + c·s³ over s ∈ [0, s_max] and where it is reached
/// (the ends and the cubic's critical points inside).
fn cubic_min(a: f64, b: f64, c: f64, s_max: f64) -> (f64, f64) {
    let f = |s: f64| 1.0 + s * (a + s * (b + s * c));
    let mut at = vec![0.0, s_max];
    // f'(s) = a + 2b·s + 3c·s².
    if c != 0.0 {
        let disc = 4.0 * b * b - 12.0 * a * c;
        if disc >= 0.0 {
            at.extend([(-2.0 * b + disc.sqrt()) / (6.0 * c), (-2.0 * b - disc.sqrt()) / (6.0 * c)]);
        }
    } else if b != 0.0 {
        at.push(-a / (2.0 * b));
    }
    at.into_iter().filter(|s| (0.0..=s_max).contains(s)).map(|s| (f(s), s)).fold((f64::INFINITY, 0.0), |m, v| {
        if v.0 < m.0 {
            v
        } else {
            m
        }
    })
}

/// The camera's distortion is usable over its image: at every border pixel it can be undistorted
/// (distort ∘ undistort returns the pixel within [`INVERSE_TOLERANCE_PX`]), and the radial factor's
/// denominator 1 + k4 r² + k5 r⁴ + k6 r⁶ and numerator 1 + k1 r² + k2 r⁴ + k3 r⁶ stay positive
/// for every r up to the largest border radius, distorted or undistorted (a zero there is a
/// pole or a fold of the model inside the image: an error here rather than NaN rays later).
fn check_invertible(name: &str, c: &Intrinsics) -> Result<()> {
    let Some(d) = &c.distortion else { return Ok(()) };
    let (w, h) = (c.width as f64, c.height as f64);
    let edge = |t: f64| -> [[f64; 2]; 4] {
        [[t * w - 0.5, -0.5], [t * w - 0.5, h - 0.5], [-0.5, t * h - 0.5], [w - 0.5, t * h - 0.5]]
    };
    let border = (0..=BORDER_STEPS).flat_map(|i| edge(i as f64 / BORDER_STEPS as f64));
    let mut s_max = 0.0f64;
    let mut worst: Option<([f64; 2], f64)> = None;
    for [u, v] in border {
        let (xd, yd) = ((u - c.cx) / c.fx, (v - c.cy) / c.fy);
        let (x, y) = d.undistort(xd, yd);
        let (xr, yr) = d.distort(x, y);
        let err = ((xr - xd) * c.fx).abs().max(((yr - yd) * c.fy).abs());
        let err = if err.is_finite() { err } else { f64::INFINITY };
        if worst.is_none_or(|(_, e)| err > e) {
            worst = Some(([u, v], err));
        }
        s_max = s_max.max(xd * xd + yd * yd);
        if (x * x + y * y).is_finite() {
            s_max = s_max.max(x * x + y * y);
        }
    }
    let [k1, k2, _, _, k3, k4, k5, k6] = d.rational();
    for (what, [a, b, cc]) in
        [("denominator 1 + k4 r² + k5 r⁴ + k6 r⁶", [k4, k5, k6]), ("numerator 1 + k1 r² + k2 r⁴ + k3 r⁶", [k1, k2, k3])]
    {
        let (min, s) = cubic_min(a, b, cc, s_max);
        if min <= 0.0 {
            return Err(Error::input(format!(
                "`{name}.distortion`: the radial {what} reaches {min:.3e} at r = {:.3} inside the image (border radius up to {:.3}): \
                 the model cannot be inverted there",
                s.sqrt(),
                s_max.sqrt()
            )));
        }
    }
    if let Some(([u, v], err)) = worst.filter(|(_, e)| *e > INVERSE_TOLERANCE_PX) {
        return Err(Error::input(format!(
            "`{name}.distortion` cannot be inverted at pixel ({u}, {v}) of the {}x{} image: undistorting and distorting again misses by {err:.2e} px",
            c.width, c.height
        )));
    }
    Ok(())
}

/// A registered camera.json's missing depth pinhole keys (the colour's) and `depth_to_color`
/// (the identity); keys given stay, so that validation can refuse ones that contradict.
fn fill_registered(v: &mut serde_json::Value) {
    let color = v["color"].clone();
    if let (Some(depth), Some(color)) = (v.get_mut("depth").and_then(|d| d.as_object_mut()), color.as_object()) {
        for (k, val) in color {
            depth.entry(k.clone()).or_insert_with(|| val.clone());
        }
    } else if v.get("depth").is_none() {
        if let Some(o) = v.as_object_mut() {
            o.insert("depth".into(), color);
        }
    }
    if let Some(o) = v.as_object_mut() {
        o.entry("depth_to_color")
            .or_insert_with(|| serde_json::json!({"rotation": IDENTITY, "translation_mm": [0.0, 0.0, 0.0]}));
    }
}
