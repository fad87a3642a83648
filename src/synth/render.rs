//! CPU ray casting of a [`Scene`] through the two cameras of a [`Rig`]: analytic ray–primitive
//! intersections (elliptic cones, ellipsoids, the ground plane), procedural textures, three
//! lighting modes, and a time-of-flight noise model for the depth camera. Rows are shaded in
//! parallel with rayon; every random number is a hash of (seed, pixel), so the result does not
//! depend on the number of threads.
use super::rng::{fbm2, hash3, hash_normal, value_noise2};
use super::scene::{Lighting, Scene, Trunk};
use super::style::{
    self, BackgroundKind, BackgroundStyle, BarkKind, BarkStyle, Mark, MarkKind, PanelStyle, Style, TextureKind,
};
use crate::geometry::Rig;
use glam::{DMat3, DVec3};
use rayon::prelude::*;

/// Per-pixel label bits of the colour image (what the instance masks are made from).
pub const BIT_TAPPED: u8 = 1;
pub const BIT_TRUNK: u8 = 2;
pub const BIT_START: u8 = 4;
pub const BIT_END: u8 = 8;

/// A rendered frame.
pub struct Rendered {
    pub color: image::RgbImage,
    pub depth: image::ImageBuffer<image::Luma<u16>, Vec<u16>>,
    /// Label bits per colour pixel, row-major.
    pub classes: Vec<u8>,
}

#[derive(Clone, Copy)]
enum Surf {
    /// Trunk index (0 = main, 1.. = neighbours).
    Trunk(usize, f64, f64),
    Ground,
    Bush(usize),
    /// The latex cup (true: its inside).
    Cup(bool),
    Backdrop,
}

#[derive(Clone, Copy)]
struct Hit {
    t: f64,
    n: DVec3,
    surf: Surf,
}

struct World<'a> {
    scene: &'a Scene,
    trunks: Vec<&'a Trunk>,
}

impl<'a> World<'a> {
    fn new(scene: &'a Scene) -> World<'a> {
        let mut trunks = vec![&scene.trunk];
        trunks.extend(scene.neighbours.iter());
        World { scene, trunks }
    }

    fn trace(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut tm = tmax;
        for (i, tr) in self.trunks.iter().enumerate() {
            if let Some(h) = tr.intersect(o, d, 1e-6, tm) {
                tm = h.t;
                best = Some(Hit { t: h.t, n: h.normal, surf: Surf::Trunk(i, h.theta, h.h) });
            }
        }
        for (i, b) in self.scene.bushes.iter().enumerate() {
            if let Some((t, n)) = b.intersect(o, d, 1e-6, tm) {
                tm = t;
                best = Some(Hit { t, n, surf: Surf::Bush(i) });
            }
        }
        if let Some(c) = &self.scene.cup {
            if let Some((t, n, inside)) = c.intersect(o, d, 1e-6, tm) {
                tm = t;
                best = Some(Hit { t, n, surf: Surf::Cup(inside) });
            }
        }
        if self.scene.ground && d.y < -1e-12 {
            let t = -o.y / d.y;
            if t > 1e-6 && t < tm {
                tm = t;
                best = Some(Hit { t, n: DVec3::Y, surf: Surf::Ground });
            }
        }
        if let Some(b) = &self.scene.backdrop {
            let dn = d.dot(b.normal);
            if dn < -1e-12 {
                let t = (b.point - o).dot(b.normal) / dn;
                if t > 1e-6 && t < tm {
                    best = Some(Hit { t, n: b.normal, surf: Surf::Backdrop });
                }
            }
        }
        best
    }

    /// Any occluder between o and o + d·tmax (shadow rays).
    fn occluded(&self, o: DVec3, d: DVec3, tmax: f64) -> bool {
        self.trunks.iter().any(|tr| tr.intersect(o, d, 1e-3, tmax).is_some())
            || self.scene.bushes.iter().any(|b| b.intersect(o, d, 1e-3, tmax).is_some())
            || self.scene.cup.as_ref().is_some_and(|c| c.intersect(o, d, 1e-3, tmax).is_some())
    }
}

fn mix3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}
fn scale3(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn mul3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}
fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Bark albedo at surface coordinates (arc length s, height h), mm.
fn bark_albedo(tr: &Trunk, s: f64, h: f64) -> [f64; 3] {
    let seed = tr.tex_seed;
    let big = fbm2(seed, s / 45.0, h / 110.0, 4);
    let fine = fbm2(seed ^ 0x55, s / 5.0, h / 11.0, 3);
    // Shallow fissures, mostly along the trunk.
    let fis = value_noise2(seed ^ 0x77, s / 9.0, h / 70.0);
    let mut c = scale3(tr.bark, (0.7 + 0.6 * big) * (0.82 + 0.36 * fine) * (1.0 - 0.35 * smoothstep(0.72, 0.85, fis)));
    // Lichen patches, grey-green.
    let lichen = smoothstep(0.66, 0.74, fbm2(seed ^ 0x99, s / 70.0, h / 70.0, 3));
    c = mix3(c, [0.36, 0.38, 0.30], 0.6 * lichen * (0.7 + 0.3 * fine));
    c
}

/// Bark albedo of the `bark` family (see [`style::BarkStyle`]); `main`: the tapped tree (the
/// neighbours vary around its colour).
fn styled_bark_albedo(b: &BarkStyle, tr: &Trunk, main: bool, s: f64, h: f64) -> [f64; 3] {
    let seed = tr.tex_seed;
    let (s, h) = (s / b.scale, h / b.scale);
    let base = if main { b.color } else { scale3(b.color, 0.7 + 0.6 * hash3(seed, 0, 0, 11)) };
    let k = b.contrast;
    let fine = fbm2(seed ^ 0x55, s / 3.0, h / 7.0, 3);
    let f = match b.kind {
        BarkKind::Fine => {
            let big = fbm2(seed, s / 45.0, h / 110.0, 3);
            (1.0 + 0.25 * k * (2.0 * big - 1.0)) * (1.0 + 0.5 * k * (2.0 * fine - 1.0))
        }
        BarkKind::Fissured => {
            let warp = fbm2(seed ^ 0x11, s / 40.0, h / 300.0, 3);
            let q = s / 24.0 + 2.0 * warp;
            let plate = value_noise2(seed ^ 0x22, q.floor(), h / 180.0);
            let fis = smoothstep(0.6, 0.85, (q.fract() - 0.5).abs() * 2.0);
            (1.0 - 0.6 * k.min(1.4) * fis) * (1.0 + 0.25 * k * (2.0 * fine - 1.0)) * (0.85 + 0.3 * plate)
        }
        BarkKind::Smooth => 1.0 + 0.12 * k * (2.0 * fbm2(seed, s / 90.0, h / 200.0, 3) - 1.0),
        BarkKind::Blotchy => {
            let blot = smoothstep(0.4, 0.62, fbm2(seed ^ 0x44, s / 28.0, h / 40.0, 3));
            (1.0 + 0.7 * k.min(1.3) * (blot - 0.5)) * (1.0 + 0.15 * (2.0 * fine - 1.0))
        }
    };
    let mut c = scale3(base, f.max(0.05));
    if b.kind == BarkKind::Blotchy {
        let grey = 0.5 * (base[0] + base[1]);
        let blot = fbm2(seed ^ 0x46, s / 35.0, h / 50.0, 2);
        c = mix3(c, [grey * 1.2, grey * 1.2, grey * 1.15], 0.5 * smoothstep(0.5, 0.65, blot));
    }
    if b.lichen > 0.0 {
        let t = 0.7 - 0.35 * b.lichen;
        let m = smoothstep(t, t + 0.05, fbm2(seed ^ 0x99, s / 60.0, h / 60.0, 3));
        c = mix3(c, scale3([0.42, 0.45, 0.36], 0.8 + 0.4 * fine), 0.75 * m);
    }
    if b.moss > 0.0 {
        let t = 0.72 - 0.4 * b.moss;
        let m = smoothstep(t, t + 0.06, fbm2(seed ^ 0xa5, s / 35.0, h / 80.0, 4));
        c = mix3(c, scale3([0.05, 0.12, 0.03], 0.7 + 0.6 * fine), 0.85 * m);
    }
    c
}

/// Renewed bark of the `panel` family at arc length s and height dh above the cut.
fn styled_panel_albedo(scene: &Scene, ps: &PanelStyle, bark: [f64; 3], seed: u64, s: f64, dh: f64) -> [f64; 3] {
    let band = scene.panel.band;
    let age = scene.age_years.min(4) as f64;
    let regrow = smoothstep(0.0, 1.0, dh / band).powf(1.6 / age) * (ps.regrow * (0.35 + 0.15 * age)).min(0.95);
    let n = fbm2(seed, s / 20.0, dh / 25.0, 3);
    let mut c = mix3(scale3(ps.cut_color, 0.85 + 0.3 * n), scale3(bark, 1.15), regrow);
    let stripe = (dh / 1.6 + 0.6 * value_noise2(seed ^ 1, s / 15.0, dh / 15.0)).fract();
    c = scale3(c, 1.0 - ps.stripe + 2.0 * ps.stripe * smoothstep(0.3, 0.7, stripe));
    if dh < ps.wet_mm {
        c = scale3(c, 1.0 - ps.moist * (1.0 - dh / ps.wet_mm));
    }
    if dh < 2.0 {
        c = scale3(c, 0.45);
    } else if dh < 5.0 {
        let t = 1.0 - ps.cut_latex;
        let latex = smoothstep(t - 0.1, t + 0.1, value_noise2(seed ^ 2, s / 8.0, 0.0));
        c = mix3(c, ps.latex_color, 0.85 * latex);
    }
    c
}

/// Latex streaks running down the bark below the cut (and the spout line to the cup).
fn latex_streaks(scene: &Scene, ps: &PanelStyle, u: f64, dh: f64, c: [f64; 3]) -> [f64; 3] {
    let p = &scene.panel;
    let spout = scene.cup.as_ref().map(|_| style::Streak {
        at: 0.0,
        width_mm: 1.6,
        length_mm: p.end_half_h + ps.cup.as_ref().map_or(0.0, |k| k.drop_mm) + 10.0,
    });
    for st in ps.streaks.iter().chain(spout.iter()) {
        let down = -dh;
        if down > st.length_mm {
            continue;
        }
        let t = down / st.length_mm;
        let ds = (u - st.at * p.span()) * p.rbar + 2.5 * (down / 17.0 + st.at * 40.0).sin() * t;
        let w = st.width_mm * (1.0 - 0.6 * t);
        if ds.abs() < w {
            return mix3(c, ps.latex_color, 0.85 * (1.0 - 0.5 * t));
        }
    }
    c
}

/// A start or end area of the `marks` family (not `classic`): `arc`, `dh` from its centre, mm.
fn mark_albedo(m: &Mark, under: [f64; 3], seed: u64, arc: f64, dh: f64, half: [f64; 2]) -> [f64; 3] {
    match m.kind {
        MarkKind::Paint => {
            let n = fbm2(seed, arc / 3.0, dh / 3.0, 2);
            mix3(under, scale3(m.color, 0.88 + 0.24 * n), 0.94)
        }
        MarkKind::Chalk => {
            let (sa, ca) = m.angle_deg.to_radians().sin_cos();
            let (a, b) = (arc * ca + dh * sa, -arc * sa + dh * ca);
            let k = value_noise2(seed, a / 1.3, b / 14.0);
            mix3(under, m.color, 0.45 + 0.5 * smoothstep(0.3, 0.7, k))
        }
        MarkKind::Wood => {
            let g = fbm2(seed, arc / 1.2, dh / 25.0, 3);
            mix3(under, scale3(m.color, 0.8 + 0.4 * g), 0.95)
        }
        MarkKind::Tape => {
            let e = (half[0] - arc.abs()).min(half[1] - dh.abs());
            if e < 1.2 {
                scale3(m.color, 0.7)
            } else {
                scale3(m.color, 0.97 + 0.06 * value_noise2(seed, arc / 10.0, dh / 10.0))
            }
        }
        MarkKind::Classic => under,
    }
}

/// Region of the main trunk at (θ, h): label bits and albedo, in style `st`.
fn main_trunk_albedo(scene: &Scene, st: &Style, theta: f64, h: f64) -> (u8, [f64; 3]) {
    let tr = &scene.trunk;
    let p = &scene.panel;
    let r = tr.mean_radius(h);
    let u = p.progress(theta);
    let s = u * r;
    let mut bits = BIT_TRUNK;
    let (mut c, bark) = match &st.bark {
        None => (bark_albedo(tr, theta * r, h), tr.bark),
        Some(b) => (styled_bark_albedo(b, tr, true, theta * r, h), b.color),
    };
    let line = p.line_h(u);
    let dh = h - line;
    let seed = tr.tex_seed ^ 0xabc;
    let tapped = u >= 0.0 && u <= p.span() && dh >= 0.0 && dh <= p.band;
    if let (Some(ps), false) = (&st.panel, tapped) {
        if dh < 0.0 {
            c = latex_streaks(scene, ps, u, dh, c);
        }
    }
    if let (Some(ps), true) = (&st.panel, tapped) {
        bits |= BIT_TAPPED;
        c = styled_panel_albedo(scene, ps, bark, seed, s, dh);
    } else if tapped {
        bits |= BIT_TAPPED;
        // Renewed bark: tan/orange just above the cut, regrowing toward bark colour higher up
        // (older cuts), more so for older panels.
        let fresh = [0.50, 0.30, 0.15];
        let age = scene.age_years.min(4) as f64;
        let regrow = smoothstep(0.0, 1.0, dh / p.band).powf(1.6 / age) * (0.35 + 0.15 * age).min(0.9);
        let n = fbm2(seed, s / 20.0, dh / 25.0, 3);
        c = mix3(scale3(fresh, 0.85 + 0.3 * n), scale3(bark, 1.25), regrow);
        // Striations parallel to the cut, one per tapping (~1.6 mm of bark each).
        let stripe = (dh / 1.6 + 0.6 * value_noise2(seed ^ 1, s / 15.0, dh / 15.0)).fract();
        c = scale3(c, 0.9 + 0.14 * smoothstep(0.3, 0.7, stripe));
        // The fresh cut: a dark wet groove with latex along it.
        if dh < 2.0 {
            c = scale3(c, 0.45);
        } else if dh < 5.0 {
            let latex = smoothstep(0.4, 0.6, value_noise2(seed ^ 2, s / 8.0, 0.0));
            c = mix3(c, [0.82, 0.80, 0.72], 0.8 * latex);
        }
    }
    // Start area (around A): latex-stained spout channel; end area (around B): a dark marker.
    let arc_a = u * p.rbar;
    let arc_b = (u - p.span()) * p.rbar;
    let (dha, dhb) = (h - p.line_h(0.0), h - p.line_h(p.span()));
    let half = [p.end_half_arc, p.end_half_h];
    if arc_a.abs() <= p.end_half_arc && dha.abs() <= p.end_half_h {
        bits |= BIT_START;
        if let Some(m) = st.marks.as_ref().map(|m| &m.start).filter(|m| m.kind != MarkKind::Classic) {
            return (bits, mark_albedo(m, c, seed ^ 3, arc_a, dha, half));
        }
        let streak = smoothstep(0.35, 0.65, value_noise2(seed ^ 3, arc_a / 2.5, dha / 30.0));
        c = mix3(c, [0.85, 0.84, 0.78], 0.45 + 0.4 * streak);
        if arc_a.abs() < 2.5 {
            c = scale3(c, 0.35);
        }
    }
    if arc_b.abs() <= p.end_half_arc && dhb.abs() <= p.end_half_h {
        bits |= BIT_END;
        if let Some(m) = st.marks.as_ref().map(|m| &m.end).filter(|m| m.kind != MarkKind::Classic) {
            return (bits, mark_albedo(m, c, seed ^ 4, arc_b, dhb, half));
        }
        let tex = fbm2(seed ^ 4, arc_b / 4.0, dhb / 4.0, 2);
        c = mix3(c, [0.09, 0.06, 0.04], 0.55 + 0.25 * tex);
        if arc_b.abs() < 2.0 {
            c = scale3(c, 0.5);
        }
    }
    (bits, c)
}

/// Backdrop albedo of the background kinds plain, gradient and texture.
fn backdrop_albedo(bg: &BackgroundStyle, scene: &Scene, p: DVec3) -> [f64; 3] {
    let Some(b) = &scene.backdrop else { return bg.colors[0] };
    let (x, y) = ((p - b.point).dot(b.right), p.y);
    let [c0, c1] = bg.colors;
    match (bg.kind, bg.texture) {
        (BackgroundKind::Gradient, _) => mix3(c0, c1, smoothstep(-500.0, 3000.0, y)),
        (BackgroundKind::Texture, Some(t)) => {
            let (sa, ca) = bg.angle_deg.to_radians().sin_cos();
            let (u, v) = ((x * ca + y * sa) / bg.scale_mm, (-x * sa + y * ca) / bg.scale_mm);
            let k = match t {
                TextureKind::Noise => fbm2(b.tex_seed, u, v, 4),
                TextureKind::Stripes => smoothstep(0.4, 0.6, (u.fract() - 0.5).abs() * 2.0),
                TextureKind::Checker => ((u.floor() as i64 + v.floor() as i64) & 1) as f64,
                TextureKind::Blobs => smoothstep(0.48, 0.55, fbm2(b.tex_seed, u, v, 3)),
            };
            mix3(c0, c1, k)
        }
        _ => c0,
    }
}

/// Label bits and albedo at a hit, in style `st` (the depth camera's IR uses the classic one).
fn albedo(world: &World, st: &Style, hit: &Hit, p: DVec3) -> (u8, [f64; 3]) {
    let scene = world.scene;
    match hit.surf {
        Surf::Trunk(0, theta, h) => main_trunk_albedo(scene, st, theta, h),
        Surf::Trunk(i, theta, h) => {
            let tr = world.trunks[i];
            match &st.bark {
                None => (0, bark_albedo(tr, theta * tr.mean_radius(h), h)),
                Some(b) => (0, styled_bark_albedo(b, tr, false, theta * tr.mean_radius(h), h)),
            }
        }
        Surf::Cup(inside) => {
            let c = scene.cup.as_ref().map_or([0.3; 3], |c| c.color);
            let latex = scene.style.panel.as_ref().map_or([0.8, 0.78, 0.7], |p| p.latex_color);
            (0, if inside { mix3(c, latex, 0.7) } else { c })
        }
        Surf::Backdrop => match &scene.style.background {
            Some(bg) => (0, backdrop_albedo(bg, scene, p)),
            None => (0, [0.3; 3]),
        },
        Surf::Ground => {
            let s = scene.ground_seed;
            let n = fbm2(s, p.x / 150.0, p.z / 150.0, 4);
            let leaf = value_noise2(s ^ 1, p.x / 18.0, p.z / 18.0);
            let moss = smoothstep(0.6, 0.7, fbm2(s ^ 2, p.x / 600.0, p.z / 600.0, 3));
            let c = mix3([0.20, 0.13, 0.07], [0.32, 0.22, 0.11], n);
            let c = scale3(c, 0.75 + 0.5 * leaf);
            (0, mix3(c, [0.07, 0.13, 0.04], moss))
        }
        Surf::Bush(i) => {
            let b = &scene.bushes[i];
            let q = (p - b.center) / b.radii;
            let n = fbm2(b.tex_seed, q.x * 9.0 + q.z * 4.0, q.y * 9.0, 3);
            (0, scale3(b.color, 0.5 + 1.0 * n))
        }
    }
}

/// Background colour for rays that hit nothing, tinted by the light family.
fn background(scene: &Scene, d: DVec3) -> [f64; 3] {
    let c = match &scene.style.background {
        Some(bg) if bg.kind == BackgroundKind::Sky => sky(scene, bg, d),
        _ => classic_background(scene, d),
    };
    match &scene.style.light {
        Some(l) => mul3(c, l.tint),
        None => c,
    }
}

/// Open sky: horizon to zenith gradient with clouds; a dark blue sky at night.
fn sky(scene: &Scene, bg: &BackgroundStyle, d: DVec3) -> [f64; 3] {
    if scene.lighting == Lighting::Night {
        return [0.004, 0.006, 0.014];
    }
    let c = mix3([0.85, 0.9, 0.95], [0.25, 0.45, 0.9], smoothstep(-0.05, 0.6, d.y));
    let cloud = fbm2(scene.ground_seed ^ 0x5c, d.x.atan2(d.z) * 4.0, d.y * 6.0, 4);
    let t = 0.68 - 0.25 * bg.cloudiness;
    let grey = if scene.lighting == Lighting::Cloudy { 0.8 } else { 1.1 };
    scale3(mix3(c, [grey, grey, grey], smoothstep(t, t + 0.08, cloud)), bg.brightness)
}

/// Canopy with sky gaps, or the night.
fn classic_background(scene: &Scene, d: DVec3) -> [f64; 3] {
    let gap = fbm2(scene.ground_seed ^ 7, d.x.atan2(d.z) * 6.0, d.y * 8.0, 4);
    match scene.lighting {
        Lighting::Sunny => mix3([0.10, 0.16, 0.07], [1.4, 1.45, 1.5], smoothstep(0.55, 0.62, gap)),
        Lighting::Cloudy => mix3([0.14, 0.18, 0.12], [0.75, 0.78, 0.8], smoothstep(0.5, 0.6, gap)),
        Lighting::Night => [0.004, 0.004, 0.006],
    }
}

/// Radiance (linear) arriving at the colour camera along one ray, and the label bits there.
/// Also returns a surface key (0 background, 1 ground, 2 + trunk index, 1000 + bush index) so
/// that the renderer can find silhouettes to supersample.
fn shade(world: &World, o: DVec3, d: DVec3) -> ([f64; 3], u8, u32) {
    let scene = world.scene;
    let Some(hit) = world.trace(o, d, 1e8) else {
        return (background(scene, d), 0, 0);
    };
    let p = o + d * hit.t;
    let (bits, alb) = albedo(world, &scene.style, &hit, p);
    // Bump the normal a little with the texture so the bark reads as rough.
    let mut n = hit.n;
    if let Surf::Trunk(i, theta, h) = hit.surf {
        let tr = world.trunks[i];
        let s = theta * tr.mean_radius(h);
        let b = value_noise2(tr.tex_seed ^ 0x33, s / 3.0, h / 6.0) - 0.5;
        let tangent = tr.axis.cross(n).normalize_or_zero();
        let bump = scene.style.bark.as_ref().map_or(0.35, |s| s.bump);
        n = (n + tangent * (bump * b)).normalize();
    }
    if n.dot(d) > 0.0 {
        n = -n;
    }
    let ls = scene.style.light.as_ref();
    let light = match scene.lighting {
        Lighting::Sunny => {
            let (key, ambient) = ls.map_or((3.2, 0.22), |l| (l.strength, l.ambient));
            let sd = scene.sun_dir;
            let ndl = n.dot(sd).max(0.0);
            let mut vis = 0.0;
            if ndl > 0.0 && !world.occluded(p + n * 0.5, sd, 1e6) {
                // Dappled light through the canopy, about 7 m up.
                let tc = ((7000.0 - p.y) / sd.y).max(0.0);
                let q = p + sd * tc;
                vis = smoothstep(0.47, 0.52, fbm2(scene.ground_seed ^ 9, q.x / 1300.0, q.z / 1300.0, 4));
            }
            key * ndl * vis + ambient * (0.6 + 0.4 * n.y)
        }
        Lighting::Cloudy => {
            let ao = 0.75 + 0.25 * smoothstep(0.0, 400.0, p.y);
            let sky = (0.75 * (0.55 + 0.45 * n.y) + 0.25 * n.dot(scene.sun_dir).max(0.0)) * ao;
            ls.map_or(sky, |l| sky * l.strength)
        }
        Lighting::Night => {
            let l = scene.lamp - p;
            let dist = l.length();
            let ld = l / dist;
            let ndl = n.dot(ld).max(0.0);
            let vis = if ndl > 0.0 && !world.occluded(p + n * 0.5, ld, dist) { 1.0 } else { 0.0 };
            // Intensity set so the tapping line is well exposed at the camera distance.
            let i0 = 2.0 * scene.camera_distance_mm * scene.camera_distance_mm;
            match ls {
                None => i0 * ndl * vis / (dist * dist) + 0.004,
                Some(l) => l.strength * i0 * ndl * vis / (dist * dist) + l.ambient,
            }
        }
    };
    let mut c = scale3(alb, light);
    if let Some(l) = ls {
        c = mul3(c, l.tint);
    }
    // Haze toward a flat sky colour with distance (daylight only; a constant rather than the
    // textured background keeps this cheap).
    if scene.lighting != Lighting::Night {
        let f = 1.0 - (-hit.t / 30000.0).exp();
        let haze = if scene.lighting == Lighting::Sunny { [0.55, 0.62, 0.5] } else { [0.45, 0.5, 0.45] };
        c = mix3(c, haze, f * 0.6);
    }
    let key = match hit.surf {
        Surf::Ground => 1,
        Surf::Trunk(i, ..) => 2 + i as u32,
        Surf::Bush(i) => 1000 + i as u32,
        Surf::Cup(_) => 3000,
        Surf::Backdrop => 4000,
    };
    (c, bits, key)
}

pub(crate) fn to_srgb8(v: f64) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.0031308 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0 + 0.5).floor().clamp(0.0, 255.0) as u8
}

/// Camera ray directions in the world for pixel (u, v) of a pinhole camera whose frame is
/// `cam_to_world` (columns = camera x, y, z in the world).
fn pixel_dir(cam: &crate::geometry::Intrinsics, cam_to_world: &DMat3, u: f64, v: f64) -> DVec3 {
    let [x, y, _] = cam.unproject(u, v, 1.0);
    (*cam_to_world * DVec3::new(x, y, 1.0)).normalize()
}

/// The colour camera in the world: centre and camera-to-world rotation.
pub fn color_camera_world(scene: &Scene, rig: &Rig) -> (DVec3, DMat3) {
    let r = &rig.depth_to_color.rotation;
    let rdc = DMat3::from_cols_array(&[r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8]]); // row-major → glam
    let t = DVec3::from_array(rig.depth_to_color.translation_mm);
    // Colour centre in the depth frame: p_color = R p + t = 0 ⇒ p = −Rᵀ t.
    let c_depth = -(rdc.transpose() * t);
    let depth_to_world = scene.camera.rot.transpose();
    let centre = scene.camera.centre + depth_to_world * c_depth;
    // A colour-frame direction d_c is Rᵀ d_c in the depth frame.
    (centre, depth_to_world * rdc.transpose())
}

/// Standard deviation of the ToF depth noise (mm) at depth z (mm) and incidence cosine `cos_inc`:
/// about 1.4 mm at 1 m growing with z², and up to 1.5× larger at grazing incidence.
pub fn tof_sigma_mm(z: f64, cos_inc: f64) -> f64 {
    let zm = z / 1000.0;
    (0.8 + 0.6 * zm * zm) * (1.0 + 0.5 * (1.0 - cos_inc.clamp(0.0, 1.0)))
}

/// Render both images.
pub fn render(scene: &Scene, rig: &Rig) -> Rendered {
    let world = World::new(scene);
    let (cw, ch) = (rig.color.width as usize, rig.color.height as usize);
    let (ccentre, c2w) = color_camera_world(scene, rig);
    let night = scene.lighting == Lighting::Night;
    let noise_sigma = if night { 0.03 } else { 0.012 };
    let pix_seed = scene.seed ^ 0xc0105;
    // Pass 1: one ray through each pixel centre (this also decides the label bits).
    let mut lin = vec![[0.0f32; 3]; cw * ch];
    let mut keys = vec![0u32; cw * ch];
    let mut classes = vec![0u8; cw * ch];
    lin.par_chunks_mut(cw).zip(keys.par_chunks_mut(cw)).zip(classes.par_chunks_mut(cw)).enumerate().for_each(
        |(y, ((row, krow), crow))| {
            for x in 0..cw {
                let d = pixel_dir(&rig.color, &c2w, x as f64, y as f64);
                let (c, bits, key) = shade(&world, ccentre, d);
                row[x] = [c[0] as f32, c[1] as f32, c[2] as f32];
                krow[x] = key;
                crow[x] = bits;
            }
        },
    );
    // Pass 2: anti-alias silhouettes only: where a 4-neighbour sees another surface, average
    // a 2×2 grid of sub-pixel rays instead.
    let resolve = |x: usize, y: usize| -> [f64; 3] {
        let i = y * cw + x;
        let k = keys[i];
        let edge = (x > 0 && keys[i - 1] != k)
            || (x + 1 < cw && keys[i + 1] != k)
            || (y > 0 && keys[i - cw] != k)
            || (y + 1 < ch && keys[i + cw] != k);
        if edge {
            let mut acc = [0.0f64; 3];
            for (dx, dy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                let d = pixel_dir(&rig.color, &c2w, x as f64 + dx, y as f64 + dy);
                let (c, _, _) = shade(&world, ccentre, d);
                for j in 0..3 {
                    acc[j] += 0.25 * c[j];
                }
            }
            acc
        } else {
            let l = lin[i];
            [l[0] as f64, l[1] as f64, l[2] as f64]
        }
    };
    let rgb = match &scene.style.camera {
        None => {
            let mut rgb = vec![0u8; cw * ch * 3];
            rgb.par_chunks_mut(cw * 3).enumerate().for_each(|(y, row)| {
                for x in 0..cw {
                    let c = resolve(x, y);
                    for j in 0..3 {
                        let n = noise_sigma * hash_normal(pix_seed, x as i64, y as i64, j as i64);
                        row[3 * x + j] = to_srgb8(c[j] * scene.exposure + n);
                    }
                }
            });
            rgb
        }
        Some(cs) => {
            let mut img = vec![[0.0f32; 3]; cw * ch];
            img.par_chunks_mut(cw).enumerate().for_each(|(y, row)| {
                for (x, px) in row.iter_mut().enumerate() {
                    let c = resolve(x, y);
                    *px = [c[0] as f32, c[1] as f32, c[2] as f32];
                }
            });
            super::develop::develop(img, cw, ch, cs, scene.exposure, pix_seed, night)
        }
    };
    let color = image::RgbImage::from_raw(cw as u32, ch as u32, rgb).expect("buffer size matches");
    let depth = render_depth(&world, rig);
    Rendered { color, depth, classes }
}

fn render_depth(world: &World, rig: &Rig) -> image::ImageBuffer<image::Luma<u16>, Vec<u16>> {
    let scene = world.scene;
    let cam = &rig.depth.pinhole;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let d2w = scene.camera.rot.transpose();
    let o = scene.camera.centre;
    let seed = scene.seed ^ 0xdeb7;
    // Pass 1: true depth (z in the depth frame), incidence and IR albedo per pixel.
    let mut truth = vec![(0.0f64, 0.0f64, 0.0f64); w * h];
    truth.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        for u in 0..w {
            let d = pixel_dir(cam, &d2w, u as f64, v as f64);
            if let Some(hit) = world.trace(o, d, 1e8) {
                let p = o + d * hit.t;
                let z = scene.camera.to_cam(p).z;
                let (_, alb) = albedo(world, &style::CLASSIC, &hit, p);
                let ir = (0.3 * alb[0] + 0.4 * alb[1] + 0.3 * alb[2]) * 2.2;
                row[u] = (z, hit.n.dot(-d).abs(), ir.min(1.0));
            }
        }
    });
    // Pass 2: noise, holes and flying pixels.
    let unit = rig.depth.depth_unit_mm;
    let mut out = vec![0u16; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        for u in 0..w {
            let (z, cos_inc, ir) = truth[v * w + u];
            let r = |k: i64| hash3(seed, u as i64, v as i64, k);
            if z <= 0.0 {
                continue;
            }
            // Out of the reliable range, grazing, or too little returned IR: no data.
            let signal = ir * cos_inc / (z / 1000.0).powi(2);
            if !(500.0..=4500.0).contains(&z) || cos_inc < 0.1 || signal < 0.015 {
                continue;
            }
            if signal < 0.08 && r(1) < (0.08 - signal) / 0.08 * 0.7 {
                continue;
            }
            // Flying pixels: at a depth jump the ToF pixel mixes foreground and background.
            let mut zf = z;
            // The neighbour whose depth differs most from this pixel's (z itself if none).
            let mut far = z;
            let mut miss = false;
            for (du, dv) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                let (uu, vv) = (u as i64 + du, v as i64 + dv);
                if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                    continue;
                }
                let zn = truth[vv as usize * w + uu as usize].0;
                if zn <= 0.0 {
                    miss = true;
                } else if (zn - z).abs() > (far - z).abs() {
                    far = zn;
                }
            }
            if (far - z).abs() > 40.0 && r(2) < 0.6 {
                zf = z + (far - z) * (0.15 + 0.7 * r(3));
            } else if miss && r(4) < 0.5 {
                continue;
            }
            let zn = zf + tof_sigma_mm(zf, cos_inc) * hash_normal(seed, u as i64, v as i64, 5);
            row[u] = (zn / unit).round().clamp(0.0, 65535.0) as u16;
        }
    });
    image::ImageBuffer::from_raw(w as u32, h as u32, out).expect("buffer size matches")
}
