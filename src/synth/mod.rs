//! Synthetic RGB-D rubber-tree scenes with exact truth (docs/design.md §7, `tapvision synth`).
//!
//! A scene ([`scene::Scene`]) is sampled from a seed: a slightly tapered, leaning elliptic-cone
//! trunk with procedural bark, a half-spiral tapped panel at 25–35° whose lower boundary is the
//! current tapping line, start and end areas at its two ends, neighbouring trunks, ground and
//! undergrowth, one of three lighting modes and a tapping age. [`render::render`] ray-casts it
//! through the Kinect V2 rig of camera.json (colour + ToF depth with noise, flying pixels and
//! holes); [`truth::Truth`] holds the exact geometry in the depth camera frame; [`dataset`] writes
//! frames and an ultralytics-ready data set.
//!
//! [`style`] adds the style families (bark, panel, marks, background, light, camera, geometry)
//! for domain randomisation: each draws from its own stream of the frame seed, so the classic
//! look (no family, [`SceneRanges::default`]) is exactly what the renderer drew before them.
pub mod contour;
pub mod dataset;
pub mod develop;
pub mod render;
pub mod rng;
pub mod scene;
pub mod style;
pub mod truth;

pub use dataset::{write_dataset, DatasetSummary, SynthOptions};
pub use scene::{Lighting, Scene, SceneRanges};
pub use style::{Family, Style, StyleSet};
pub use truth::Truth;

use crate::detect::labels::LabelPolygon;
use crate::detect::Mask;
use crate::geometry::Rig;

/// One rendered frame with everything written for it.
pub struct Frame {
    pub scene: Scene,
    pub rendered: render::Rendered,
    pub truth: Truth,
    /// Label polygons in colour pixels, class order 0..3 (a class whose mask is empty is absent).
    pub polygons: Vec<LabelPolygon>,
    pub rig: Rig,
}

/// The seed of frame `index` of a data set with seed `seed` (frames are independent, so any
/// frame can be re-rendered alone).
pub fn frame_seed(seed: u64, index: u64) -> u64 {
    rng::mix64(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ rng::mix64(index.wrapping_add(1)))
}

/// The mask of one class from the rendered label bits.
pub fn class_mask(rendered: &render::Rendered, class_id: u32) -> Mask {
    let bit = match class_id {
        0 => render::BIT_TAPPED,
        1 => render::BIT_TRUNK,
        2 => render::BIT_START,
        _ => render::BIT_END,
    };
    let (w, h) = rendered.color.dimensions();
    Mask { width: w, height: h, data: rendered.classes.iter().map(|&b| (b & bit != 0) as u8).collect() }
}

/// Render one frame of a scene drawn from `seed` through `rig`.
pub fn render_frame(seed: u64, rig: &Rig, ranges: &SceneRanges, lighting: Option<Lighting>, age: Option<u32>) -> Frame {
    let scene = Scene::sample(seed, ranges, &scene::ViewCheck { rig }, lighting, age);
    render_scene(scene, rig)
}

/// The frame of [`render_frame`] (the same scene, seen by the same colour camera) with its depth
/// registered to colour, as a driver that aligns depth to colour delivers it: the depth image is
/// rendered through the colour camera, at the colour image's size, and the frame's rig is
/// [`Rig::registered`] (truth and poses in the colour camera's frame).
pub fn render_frame_registered(
    seed: u64,
    rig: &Rig,
    ranges: &SceneRanges,
    lighting: Option<Lighting>,
    age: Option<u32>,
) -> Frame {
    let mut scene = Scene::sample(seed, ranges, &scene::ViewCheck { rig }, lighting, age);
    let (centre, color_to_world) = render::color_camera_world(&scene, rig);
    scene.camera = scene::Pose { centre, rot: color_to_world.transpose() };
    render_scene(scene, &Rig::registered(rig.color.clone(), rig.depth.depth_unit_mm))
}

fn render_scene(scene: Scene, rig: &Rig) -> Frame {
    let rendered = render::render(&scene, rig);
    let truth = Truth::compute(&scene, rig);
    let (w, h) = rendered.color.dimensions();
    // Tiny slivers are not worth a label: at least 0.002 % of the image (40 px at 1920×1080).
    let min_area = ((w as u64 * h as u64) / 50_000).max(6);
    // Unsimplified outlines (every turn of the traced boundary): read back, they give the
    // rendered masks exactly. Simplifying moves the tapped area's lower boundary by a pixel in a
    // fifth of the columns, 4 mm at 640 px wide and 1.5 m (see docs/geometry.md).
    let polygons = (0..4u32)
        .filter_map(|c| {
            contour::mask_polygon(&class_mask(&rendered, c), min_area, 0.0)
                .map(|points| LabelPolygon { class_id: c, points })
        })
        .collect();
    Frame { scene, rendered, truth, polygons, rig: rig.clone() }
}
