//! Style families (docs/synth-eval.md, "Style families"): named sets of random appearance and
//! geometry choices that widen what `tapvision synth` renders, for domain randomisation.
//!
//! Each family draws its choices from its own stream, seeded by the frame seed and the family
//! (never from the scene sampler's stream), so
//! - `classic` (no family) renders exactly what the renderer drew before the families existed;
//! - a family's choice for a frame is the same whichever other families are on: a frame of
//!   `--styles bark` is the classic frame with the bark of the `all` frame of that seed;
//! - the same seed and style set give byte-identical files.
//!
//! Appearance families (bark, panel, marks, background, light, camera) never move the trunk, the
//! panel or the start/end areas, so the truth is unchanged by them; `geometry` changes the
//! trunk's section and lean, and the truth follows (it is computed from the scene).
use super::rng::{mix64, Rng};
use super::scene::Lighting;
use crate::error::{Error, Result};
use serde::Serialize;

/// Linear RGB.
pub type Rgb = [f64; 3];

/// One style family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    Bark,
    Panel,
    Marks,
    Background,
    Light,
    Camera,
    Geometry,
}

impl Family {
    pub const ALL: [Family; 7] = [
        Family::Bark,
        Family::Panel,
        Family::Marks,
        Family::Background,
        Family::Light,
        Family::Camera,
        Family::Geometry,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Family::Bark => "bark",
            Family::Panel => "panel",
            Family::Marks => "marks",
            Family::Background => "background",
            Family::Light => "light",
            Family::Camera => "camera",
            Family::Geometry => "geometry",
        }
    }

    fn bit(self) -> u8 {
        1 << (self as u8)
    }

    /// The seed of this family's stream for a frame.
    fn seed(self, frame_seed: u64) -> u64 {
        mix64(frame_seed ^ 0x5717_1e5f_a3c1_0000 ^ (self as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15))
    }

    /// This family's stream for a frame.
    pub fn rng(self, frame_seed: u64) -> Rng {
        Rng::new(self.seed(frame_seed))
    }

    /// A second stream of the family, for placing things in the scene once it is sampled.
    pub fn placement_rng(self, frame_seed: u64) -> Rng {
        Rng::new(mix64(self.seed(frame_seed) ^ 0x00c0_ffee))
    }
}

/// Which families are randomised (the rest keep their classic look).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct StyleSet(u8);

impl StyleSet {
    /// No family: the look of the renderer before the families existed.
    pub const CLASSIC: StyleSet = StyleSet(0);
    /// Every family (the default of `tapvision synth`).
    pub const ALL: StyleSet = StyleSet(0x7f);

    pub fn of(families: &[Family]) -> StyleSet {
        StyleSet(families.iter().fold(0, |m, f| m | f.bit()))
    }
    pub fn contains(self, f: Family) -> bool {
        self.0 & f.bit() != 0
    }
    pub fn is_classic(self) -> bool {
        self.0 == 0
    }
    pub fn families(self) -> Vec<Family> {
        Family::ALL.into_iter().filter(|f| self.contains(*f)).collect()
    }

    /// Parse `--styles`: a comma list of family names, `all` or `classic`.
    pub fn parse(list: &str) -> Result<StyleSet> {
        let mut set = StyleSet::CLASSIC;
        for name in list.split(',').map(|s| s.trim().to_lowercase()) {
            set = match name.as_str() {
                "all" => StyleSet::ALL,
                "classic" => set,
                n => match Family::ALL.into_iter().find(|f| f.name() == n) {
                    Some(f) => StyleSet(set.0 | f.bit()),
                    None => {
                        let valid: Vec<&str> = Family::ALL.iter().map(|f| f.name()).collect();
                        return Err(Error::input(format!(
                            "--styles: unknown style {name:?}; valid: all, classic, {}",
                            valid.join(", ")
                        )));
                    }
                },
            };
        }
        Ok(set)
    }

    /// `classic`, `all`, or the comma list of families.
    pub fn label(self) -> String {
        match self {
            StyleSet::CLASSIC => "classic".into(),
            StyleSet::ALL => "all".into(),
            s => s.families().iter().map(|f| f.name()).collect::<Vec<_>>().join(","),
        }
    }
}

impl std::fmt::Display for StyleSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.label())
    }
}

fn pick<T: Copy>(rng: &mut Rng, items: &[T]) -> T {
    items[rng.below(items.len() as u64) as usize]
}

fn jitter(rng: &mut Rng, c: Rgb, each: f64, all: f64) -> Rgb {
    let k = rng.range(1.0 - all, 1.0 + all);
    [
        c[0] * k * rng.range(1.0 - each, 1.0 + each),
        c[1] * k * rng.range(1.0 - each, 1.0 + each),
        c[2] * k * rng.range(1.0 - each, 1.0 + each),
    ]
}

/// The choices drawn for one frame, one entry per randomised family (absent: classic).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Style {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bark: Option<BarkStyle>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub panel: Option<PanelStyle>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub marks: Option<MarksStyle>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub background: Option<BackgroundStyle>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub light: Option<LightStyle>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraStyle>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geometry: Option<GeometryStyle>,
}

/// The classic style (no family), for what must not depend on the style (the depth camera's IR).
pub static CLASSIC: Style =
    Style { bark: None, panel: None, marks: None, background: None, light: None, camera: None, geometry: None };

impl Style {
    /// Draw the families of `set` for the frame seed; `lighting` is the scene's lighting mode
    /// (the light family varies within it, so the `lighting` tag and `--lighting` keep meaning).
    pub fn draw(seed: u64, set: StyleSet, lighting: Lighting) -> Style {
        let on = |f: Family| set.contains(f).then(|| f.rng(seed));
        Style {
            bark: on(Family::Bark).map(|mut r| BarkStyle::draw(&mut r)),
            panel: on(Family::Panel).map(|mut r| PanelStyle::draw(&mut r)),
            marks: on(Family::Marks).map(|mut r| MarksStyle::draw(&mut r)),
            background: on(Family::Background).map(|mut r| BackgroundStyle::draw(&mut r)),
            light: on(Family::Light).map(|mut r| LightStyle::draw(&mut r, lighting)),
            camera: on(Family::Camera).map(|mut r| CameraStyle::draw(&mut r)),
            geometry: on(Family::Geometry).map(|mut r| GeometryStyle::draw(&mut r)),
        }
    }

    pub fn is_classic(&self) -> bool {
        self.bark.is_none()
            && self.panel.is_none()
            && self.marks.is_none()
            && self.background.is_none()
            && self.light.is_none()
            && self.camera.is_none()
            && self.geometry.is_none()
    }
}

// ---------------------------------------------------------------- bark

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BarkKind {
    /// Fine-grained noise, little large-scale variation.
    Fine,
    /// Vertical fissures between ridges (plates), warped.
    Fissured,
    /// Nearly uniform, hardly any relief.
    Smooth,
    /// Large light and dark blotches.
    Blotchy,
}

#[derive(Clone, Debug, Serialize)]
pub struct BarkStyle {
    pub kind: BarkKind,
    /// 0 = grey … 1 = reddish brown.
    pub redness: f64,
    /// Mean linear albedo.
    pub brightness: f64,
    /// The main trunk's base albedo (neighbours vary around it).
    pub color: Rgb,
    /// Texture contrast multiplier.
    pub contrast: f64,
    /// Texture scale multiplier (> 1: coarser).
    pub scale: f64,
    /// Lichen and moss cover, 0 (none) … 0.5 (much).
    pub lichen: f64,
    pub moss: f64,
    /// Strength of the bump-mapped relief (classic 0.35).
    pub bump: f64,
}

impl BarkStyle {
    fn draw(rng: &mut Rng) -> BarkStyle {
        let kind = pick(rng, &[BarkKind::Fine, BarkKind::Fissured, BarkKind::Smooth, BarkKind::Blotchy]);
        let redness = rng.f64();
        let brightness = rng.range(0.08, 0.32);
        let (grey, red) = ([1.0, 1.0, 0.97], [1.45, 0.82, 0.55]);
        let color = std::array::from_fn(|i| brightness * (grey[i] + (red[i] - grey[i]) * redness));
        let contrast = rng.range(0.5, 1.5);
        let scale = rng.range(0.6, 1.6);
        let lichen = if rng.f64() < 0.6 { rng.range(0.0, 0.5) } else { 0.0 };
        let moss = if rng.f64() < 0.45 { rng.range(0.0, 0.4) } else { 0.0 };
        let bump = match kind {
            BarkKind::Fine => 0.3,
            BarkKind::Fissured => 0.55,
            BarkKind::Smooth => 0.06,
            BarkKind::Blotchy => 0.25,
        } * rng.range(0.7, 1.3);
        BarkStyle { kind, redness, brightness, color, contrast, scale, lichen, moss, bump }
    }
}

// ---------------------------------------------------------------- panel

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PanelKind {
    /// Freshly cut: pale cream, moist near the cut, little regrowth.
    Fresh,
    /// Tan/orange renewed bark (close to classic).
    Tan,
    /// Old renewed bark: dark brown, regrowing toward the bark.
    Old,
    /// Weathered, greyish brown.
    Weathered,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CupKind {
    Plastic,
    Clay,
    Coconut,
    Metal,
}

/// A latex streak running down the bark from the cut.
#[derive(Clone, Debug, Serialize)]
pub struct Streak {
    /// Where along the cut, 0 (A) … 1 (B).
    pub at: f64,
    pub width_mm: f64,
    pub length_mm: f64,
}

/// The latex cup hanging below the start area (an occluder, not a labelled class).
#[derive(Clone, Debug, Serialize)]
pub struct CupStyle {
    pub kind: CupKind,
    pub color: Rgb,
    pub radius_mm: f64,
    /// Gap between the start area's lower edge and the cup's rim, mm.
    pub drop_mm: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct PanelStyle {
    pub kind: PanelKind,
    /// Albedo just above the cut.
    pub cut_color: Rgb,
    /// How far the renewed bark regrows toward the bark colour higher up (× classic).
    pub regrow: f64,
    /// Contrast of the striations (one per tapping).
    pub stripe: f64,
    /// Darkening of the moist band above the cut, and its height.
    pub moist: f64,
    pub wet_mm: f64,
    /// Cover of the latex film along the cut, 0 … 1.
    pub cut_latex: f64,
    pub latex_color: Rgb,
    pub streaks: Vec<Streak>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cup: Option<CupStyle>,
}

impl PanelStyle {
    fn draw(rng: &mut Rng) -> PanelStyle {
        let kind = pick(rng, &[PanelKind::Fresh, PanelKind::Tan, PanelKind::Old, PanelKind::Weathered]);
        let (base, regrow, moist) = match kind {
            PanelKind::Fresh => ([0.70, 0.58, 0.36], rng.range(0.0, 0.3), rng.range(0.2, 0.45)),
            PanelKind::Tan => ([0.50, 0.30, 0.15], rng.range(0.6, 1.0), rng.range(0.0, 0.2)),
            PanelKind::Old => ([0.20, 0.12, 0.07], rng.range(0.8, 1.3), rng.range(0.0, 0.15)),
            PanelKind::Weathered => ([0.30, 0.26, 0.20], rng.range(0.5, 1.0), rng.range(0.0, 0.1)),
        };
        let cut_color = jitter(rng, base, 0.08, 0.15);
        let stripe = rng.range(0.03, 0.14);
        let wet_mm = rng.range(10.0, 40.0);
        let cut_latex = rng.range(0.0, 0.9);
        let dried = rng.range(0.0, 0.6);
        let latex_color =
            std::array::from_fn(|i| [0.82, 0.80, 0.72][i] + ([0.62, 0.52, 0.30][i] - [0.82, 0.80, 0.72][i]) * dried);
        let n = rng.below(7);
        let streaks = (0..n)
            .map(|_| Streak { at: rng.f64(), width_mm: rng.range(1.2, 3.5), length_mm: rng.range(15.0, 160.0) })
            .collect();
        let cup = (rng.f64() < 0.6).then(|| {
            let kind = pick(rng, &[CupKind::Plastic, CupKind::Clay, CupKind::Coconut, CupKind::Metal]);
            let color = match kind {
                CupKind::Plastic => pick(
                    rng,
                    &[
                        [0.03, 0.03, 0.03],
                        [0.70, 0.70, 0.68],
                        [0.05, 0.12, 0.45],
                        [0.45, 0.05, 0.04],
                        [0.06, 0.30, 0.08],
                    ],
                ),
                CupKind::Clay => [0.42, 0.22, 0.12],
                CupKind::Coconut => [0.20, 0.12, 0.06],
                CupKind::Metal => [0.45, 0.46, 0.48],
            };
            CupStyle {
                kind,
                color: jitter(rng, color, 0.05, 0.1),
                radius_mm: rng.range(40.0, 65.0),
                drop_mm: rng.range(80.0, 220.0),
            }
        });
        PanelStyle { kind, cut_color, regrow, stripe, moist, wet_mm, cut_latex, latex_color, streaks, cup }
    }
}

// ---------------------------------------------------------------- marks

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MarkKind {
    /// Today's look: latex-stained spout channel (start), dark scraped marker (end).
    Classic,
    /// Opaque paint.
    Paint,
    /// Chalk strokes, the bark showing through.
    Chalk,
    /// Bare scraped wood.
    Wood,
    /// Flat tape with sharp, slightly darker edges.
    Tape,
}

#[derive(Clone, Debug, Serialize)]
pub struct Mark {
    pub kind: MarkKind,
    pub color_name: &'static str,
    pub color: Rgb,
    /// Direction of chalk strokes.
    pub angle_deg: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct MarksStyle {
    /// `<start kind>/<end kind>`.
    pub kind: String,
    pub start: Mark,
    pub end: Mark,
}

/// Paint and tape colours (linear RGB), the independent renderer's among them.
pub const MARK_PALETTE: [(&str, Rgb); 10] = [
    ("red", [0.62, 0.04, 0.03]),
    ("orange", [0.80, 0.26, 0.02]),
    ("yellow", [0.82, 0.66, 0.04]),
    ("green", [0.04, 0.36, 0.06]),
    ("blue", [0.03, 0.10, 0.55]),
    ("white", [0.82, 0.82, 0.80]),
    ("black", [0.02, 0.02, 0.02]),
    ("pink", [0.80, 0.20, 0.40]),
    ("purple", [0.25, 0.05, 0.42]),
    ("cyan", [0.04, 0.48, 0.62]),
];

const CHALK: [(&str, Rgb); 4] = [
    ("white", [0.75, 0.75, 0.72]),
    ("yellow", [0.78, 0.70, 0.35]),
    ("pink", [0.75, 0.45, 0.50]),
    ("blue", [0.40, 0.55, 0.75]),
];

impl Mark {
    fn draw(rng: &mut Rng) -> Mark {
        use MarkKind::*;
        let kind = pick(rng, &[Classic, Paint, Paint, Paint, Chalk, Chalk, Wood, Tape, Tape]);
        let (color_name, color) = match kind {
            Classic => ("classic", [0.0; 3]),
            Paint | Tape => pick(rng, &MARK_PALETTE),
            Chalk => pick(rng, &CHALK),
            Wood => ("wood", [0.58, 0.44, 0.26]),
        };
        let color = if kind == Classic { color } else { jitter(rng, color, 0.06, 0.12) };
        Mark { kind, color_name, color, angle_deg: rng.range(0.0, 180.0) }
    }
}

impl MarksStyle {
    fn draw(rng: &mut Rng) -> MarksStyle {
        let start = Mark::draw(rng);
        let end = Mark::draw(rng);
        let name = |m: &Mark| serde_json::to_value(m.kind).ok().and_then(|v| v.as_str().map(String::from));
        let kind = format!("{}/{}", name(&start).unwrap_or_default(), name(&end).unwrap_or_default());
        MarksStyle { kind, start, end }
    }
}

// ---------------------------------------------------------------- background

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundKind {
    /// Today's plantation: neighbouring trunks, undergrowth, leaf litter, canopy.
    Forest,
    /// A uniform backdrop behind the trunk, no ground, no clutter.
    Plain,
    /// A backdrop with a vertical gradient between two colours.
    Gradient,
    /// Open sky (with clouds) over the ground, no clutter.
    Sky,
    /// A backdrop with a random procedural texture.
    Texture,
    /// Neighbouring trunks at all depths, near ones included, over the ground.
    Trunks,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TextureKind {
    Noise,
    Stripes,
    Checker,
    Blobs,
}

#[derive(Clone, Debug, Serialize)]
pub struct BackgroundStyle {
    pub kind: BackgroundKind,
    pub colors: [Rgb; 2],
    /// Backdrop distance behind the trunk's axis, mm.
    pub distance_mm: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub texture: Option<TextureKind>,
    pub scale_mm: f64,
    pub angle_deg: f64,
    /// Trunks placed by the `trunks` kind (at most; lines of sight to the panel stay clear).
    pub neighbours: u32,
    pub cloudiness: f64,
    /// Sky brightness multiplier.
    pub brightness: f64,
}

fn backdrop_color(rng: &mut Rng) -> Rgb {
    if rng.f64() < 0.5 {
        let g = rng.range(0.03, 0.85);
        jitter(rng, [g, g, g], 0.05, 0.0)
    } else {
        [rng.range(0.02, 0.8), rng.range(0.02, 0.8), rng.range(0.02, 0.8)]
    }
}

impl BackgroundStyle {
    fn draw(rng: &mut Rng) -> BackgroundStyle {
        use BackgroundKind::*;
        let kind = pick(rng, &[Forest, Plain, Plain, Gradient, Sky, Texture, Trunks]);
        let colors = [backdrop_color(rng), backdrop_color(rng)];
        let distance_mm = rng.range(350.0, 3000.0);
        let tex = pick(rng, &[TextureKind::Noise, TextureKind::Stripes, TextureKind::Checker, TextureKind::Blobs]);
        BackgroundStyle {
            kind,
            colors,
            distance_mm,
            texture: (kind == Texture).then_some(tex),
            scale_mm: rng.range(15.0, 400.0),
            angle_deg: rng.range(0.0, 180.0),
            neighbours: 5 + rng.below(14) as u32,
            cloudiness: rng.f64(),
            brightness: rng.range(0.8, 1.4),
        }
    }

    /// Kinds with a backdrop plane behind the trunk (and no ground).
    pub fn has_backdrop(&self) -> bool {
        matches!(self.kind, BackgroundKind::Plain | BackgroundKind::Gradient | BackgroundKind::Texture)
    }
}

// ---------------------------------------------------------------- light

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LightKind {
    /// Sun 30–80° high (lighting `sunny`).
    Sun,
    /// Morning or evening sun 8–25° high, warm (lighting `sunny`).
    LowSun,
    /// Overcast sky (lighting `cloudy`).
    Overcast,
    /// A lamp up to 450 mm beside the camera (lighting `night`).
    Lamp,
    /// A flash next to the lens (lighting `night`).
    Flash,
}

#[derive(Clone, Debug, Serialize)]
pub struct LightStyle {
    pub kind: LightKind,
    /// Colour temperature, K, and the linear RGB tint it gives (luminance 1).
    pub kelvin: f64,
    pub tint: Rgb,
    /// Key light strength (classic: sun 3.2, sky 1, lamp 1) and ambient term.
    pub strength: f64,
    pub ambient: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub elevation_deg: Option<f64>,
    /// Lamp offset in the camera's x (right) and y (down), mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lamp_offset_mm: Option<[f64; 2]>,
}

/// Linear RGB tint of a black body at `kelvin`, relative to 6500 K, luminance 1: Planck's law at
/// three representative wavelengths (610, 550, 465 nm).
pub fn kelvin_tint(kelvin: f64) -> Rgb {
    let planck = |lambda: f64, t: f64| lambda.powi(-5) / ((1.4388e-2 / (lambda * t)).exp() - 1.0);
    let l = [610e-9, 550e-9, 465e-9];
    let rel: Rgb = std::array::from_fn(|i| planck(l[i], kelvin) / planck(l[i], 6500.0));
    let y = 0.2126 * rel[0] + 0.7152 * rel[1] + 0.0722 * rel[2];
    [rel[0] / y, rel[1] / y, rel[2] / y]
}

impl LightStyle {
    fn draw(rng: &mut Rng, lighting: Lighting) -> LightStyle {
        use LightKind::*;
        let u = rng.f64();
        let kind = match lighting {
            Lighting::Sunny if u < 0.7 => Sun,
            Lighting::Sunny => LowSun,
            Lighting::Cloudy => Overcast,
            Lighting::Night if u < 0.6 => Lamp,
            Lighting::Night => Flash,
        };
        let (k0, k1, s0, s1, a0, a1) = match kind {
            Sun => (4800.0, 6500.0, 1.6, 5.0, 0.1, 0.35),
            LowSun => (2700.0, 4200.0, 1.2, 3.5, 0.06, 0.2),
            Overcast => (6000.0, 7500.0, 0.45, 1.25, 0.0, 0.0),
            Lamp => (2700.0, 4500.0, 0.5, 2.2, 0.002, 0.02),
            Flash => (5000.0, 6500.0, 0.8, 2.5, 0.001, 0.006),
        };
        let kelvin = rng.range(k0, k1);
        let strength = rng.range(s0, s1);
        let ambient = rng.range(a0, a1);
        let elevation_deg = match kind {
            Sun => Some(rng.range(30.0, 80.0)),
            LowSun => Some(rng.range(8.0, 25.0)),
            _ => None,
        };
        let lamp_offset_mm = match kind {
            Lamp => Some([rng.range(-450.0, 450.0), rng.range(-450.0, -60.0)]),
            Flash => Some([rng.range(-60.0, 60.0), rng.range(-60.0, -20.0)]),
            _ => None,
        };
        LightStyle { kind, kelvin, tint: kelvin_tint(kelvin), strength, ambient, elevation_deg, lamp_offset_mm }
    }
}

// ---------------------------------------------------------------- camera

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraKind {
    /// Only the mild, always-drawn effects (exposure, white balance, gamma, noise, vignetting).
    Clean,
    /// Out of focus.
    Defocus,
    /// Motion blur.
    Motion,
    /// Strong sensor noise.
    Noisy,
    /// Strong JPEG compression.
    Jpeg,
}

/// Colour-camera effects (the depth image keeps its ToF model). Pixel sizes are at 1920 px
/// width and scale with the image.
#[derive(Clone, Debug, Serialize)]
pub struct CameraStyle {
    pub kind: CameraKind,
    /// Exposure multiplier (on top of the scene's).
    pub exposure: f64,
    /// White-balance error: gains of R, G, B.
    pub white_balance: Rgb,
    /// Gamma error: linear values are raised to this power before the sRGB curve.
    pub gamma: f64,
    /// Sensor noise σ (linear, at full signal; read noise is 40 % of it).
    pub noise: f64,
    pub defocus_px: f64,
    pub motion_px: f64,
    pub motion_angle_deg: f64,
    /// The colour image is JPEG-encoded at this quality and decoded again.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jpeg_quality: Option<u8>,
    /// Corner darkening, 0 … 0.5.
    pub vignette: f64,
}

impl CameraStyle {
    fn draw(rng: &mut Rng) -> CameraStyle {
        use CameraKind::*;
        let kind = pick(rng, &[Clean, Defocus, Motion, Noisy, Jpeg]);
        let exposure = rng.range(0.55f64.ln(), 1.7f64.ln()).exp();
        let white_balance = [rng.range(0.82, 1.2), 1.0, rng.range(0.82, 1.2)];
        let gamma = rng.range(0.8, 1.25);
        let noise = if kind == Noisy { rng.range(0.03, 0.08) } else { rng.range(0.004, 0.02) };
        let u = rng.f64();
        let defocus_px = match kind {
            Defocus => rng.range(1.0, 4.0),
            _ if u < 0.3 => rng.range(0.3, 1.0),
            _ => 0.0,
        };
        let motion_px = if kind == Motion { rng.range(4.0, 18.0) } else { 0.0 };
        let motion_angle_deg = rng.range(0.0, 180.0);
        let v = rng.f64();
        let jpeg_quality = match kind {
            Jpeg => Some(rng.range(12.0, 45.0) as u8),
            _ if v < 0.5 => Some(rng.range(60.0, 95.0) as u8),
            _ => None,
        };
        let vignette = rng.range(0.0, 0.5);
        CameraStyle {
            kind,
            exposure,
            white_balance,
            gamma,
            noise,
            defocus_px,
            motion_px,
            motion_angle_deg,
            jpeg_quality,
            vignette,
        }
    }
}

// ---------------------------------------------------------------- geometry

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GeometryKind {
    /// Circular section, nearly upright.
    Circular,
    /// Clearly elliptic section (axis ratio 0.65–0.92).
    Elliptic,
    /// Leaning 6–15°.
    Leaning,
}

/// The main trunk's shape (replaces the classic draws: semi-axes 85–160 mm, ratio 0.82–0.97,
/// lean 0–6°). The camera distance is `--distance` (default 500–1500 mm) in every style set.
#[derive(Clone, Debug, Serialize)]
pub struct GeometryStyle {
    pub kind: GeometryKind,
    /// Major semi-axis at the foot, mm.
    pub radius_mm: f64,
    /// Minor / major semi-axis.
    pub ratio: f64,
    pub lean_deg: f64,
}

impl GeometryStyle {
    fn draw(rng: &mut Rng) -> GeometryStyle {
        let kind = pick(rng, &[GeometryKind::Circular, GeometryKind::Elliptic, GeometryKind::Leaning]);
        let radius_mm = rng.range(80.0, 180.0);
        let (ratio, lean_deg) = match kind {
            GeometryKind::Circular => (1.0, rng.range(0.0, 4.0)),
            GeometryKind::Elliptic => (rng.range(0.65, 0.92), rng.range(0.0, 6.0)),
            GeometryKind::Leaning => (rng.range(0.85, 1.0), rng.range(6.0, 15.0)),
        };
        GeometryStyle { kind, radius_mm, ratio, lean_deg }
    }
}
