//! Writing frames and whole data sets.
//!
//! Layout of `tapvision synth --out DIR` (ultralytics trains on `DIR/data.yaml` directly):
//! ```text
//! DIR/data.yaml                      train/val relative to the yaml's folder, no `path:` key
//! DIR/images/{train,val}/<id>.png    colour frames
//! DIR/labels/{train,val}/<id>.txt    YOLO-seg polygons (0 tapped_area, 1 trunk, 2 start_area, 3 end_area)
//! DIR/annotations/instances_{train,val}.json   COCO instances (RLE masks, category_id = class_id + 1)
//! DIR/frames/<id>/color.png          hard link to the image (a copy where links fail)
//! DIR/frames/<id>/labels.txt         hard link to the label file
//! DIR/frames/<id>/depth.png          16-bit depth, mm, 0 = no data
//! DIR/frames/<id>/camera.json        the rig (docs/design.md §5)
//! DIR/frames/<id>/truth.json         exact truth (see truth.rs)
//! DIR/manifest.json                  style set; id, split, scene tags and style choices of every frame
//! ```
use super::contour::LABEL_CONVENTION;
use super::{frame_seed, render_frame, render_frame_registered, Frame, Lighting, SceneRanges};
use crate::detect::labels::{format_yolo_seg, rasterize};
use crate::error::{Error, Result};
use crate::files::write_file;
use crate::geometry::Rig;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Frames of one data set.
pub const MAX_FRAMES: u64 = 1_000_000;

/// Colour image sides, px (the renderer's buffers grow with the area: 4096×4096 takes GiBs).
pub const COLOR_SIDE: std::ops::RangeInclusive<u32> = 32..=4096;

/// What a data set consists of, relative to its folder: the marks by which one is recognised
/// and exactly what [`remove_dataset`] removes (nothing else in the folder is touched).
const DATASET_PARTS: [&str; 8] =
    ["manifest.json", "data.yaml", "frames", "annotations", "images/train", "images/val", "labels/train", "labels/val"];

#[derive(Clone, Debug)]
pub struct SynthOptions {
    pub out: PathBuf,
    pub count: usize,
    pub seed: u64,
    /// Fraction of frames that go to the training split (the rest to val).
    pub train_fraction: f64,
    pub color_size: (u32, u32),
    pub lighting: Option<Lighting>,
    pub age: Option<u32>,
    pub ranges: SceneRanges,
    pub progress: bool,
    /// Depth registered to colour ([`super::render_frame_registered`]): depth.png at the colour
    /// image's size, camera.json `registered: true`.
    pub registered: bool,
}

#[derive(Clone, Debug, Default)]
pub struct DatasetSummary {
    pub train: usize,
    pub val: usize,
    pub render_ms: Vec<f64>,
}

/// Split of frame `i` of `n`: train fractions spread evenly over the indices (deterministic).
pub fn split_of(i: usize, train_fraction: f64) -> &'static str {
    let f = 1.0 - train_fraction.clamp(0.0, 1.0);
    if ((i + 1) as f64 * f).floor() > (i as f64 * f).floor() {
        "val"
    } else {
        "train"
    }
}

fn png_bytes<P: image::PixelWithColorType, C: std::ops::Deref<Target = [P::Subpixel]>>(
    img: &image::ImageBuffer<P, C>,
) -> Result<Vec<u8>>
where
    [P::Subpixel]: image::EncodableLayout,
{
    let mut buf = Vec::new();
    img.write_with_encoder(image::codecs::png::PngEncoder::new(&mut buf))
        .map_err(|e| Error::input(format!("png encode: {e}")))?;
    Ok(buf)
}

/// Write one frame's files into `dir` (color.png, depth.png, camera.json, labels.txt, truth.json).
pub fn write_frame_files(frame: &Frame, dir: &Path) -> Result<()> {
    let (w, h) = frame.rendered.color.dimensions();
    write_file(dir.join("color.png"), &png_bytes(&frame.rendered.color)?)?;
    write_file(dir.join("depth.png"), &png_bytes(&frame.rendered.depth)?)?;
    frame.rig.save(dir.join("camera.json"))?;
    write_file(dir.join("labels.txt"), format_yolo_seg(&frame.polygons, w, h).as_bytes())?;
    write_truth(frame, &dir.join("truth.json"))
}

/// truth.json with the frame's style choices (the `style` key; absent in classic frames, whose
/// truth.json is as it was before the style families).
#[derive(serde::Serialize)]
struct TruthWithStyle<'a> {
    #[serde(flatten)]
    truth: &'a super::Truth,
    style: &'a super::Style,
}

fn write_truth(frame: &Frame, path: &Path) -> Result<()> {
    let text = if frame.scene.style.is_classic() {
        serde_json::to_string(&frame.truth)
    } else {
        serde_json::to_string(&TruthWithStyle { truth: &frame.truth, style: &frame.scene.style })
    }
    .map_err(|e| Error::input(e.to_string()))?;
    write_file(path, text.as_bytes())
}

fn link_or_copy(src: &Path, dst: &Path) -> Result<()> {
    if dst.exists() {
        std::fs::remove_file(dst).map_err(|e| Error::io(dst, e))?;
    }
    if std::fs::hard_link(src, dst).is_err() {
        std::fs::copy(src, dst).map_err(|e| Error::io(dst, e))?;
    }
    Ok(())
}

const DATA_YAML: &str = "# tapvision synthetic rubber-tree scenes (tapvision synth).\n\
# No `path:` key: ultralytics resolves train/val against this file's folder.\n\
train: images/train\n\
val: images/val\n\
nc: 4\n\
names:\n  0: tapped_area\n  1: trunk\n  2: start_area\n  3: end_area\n";

/// The first part of a data set found in `dir` (None: `dir` holds none).
fn dataset_part(dir: &Path) -> Option<PathBuf> {
    DATASET_PARTS[..4].iter().map(|p| dir.join(p)).find(|p| p.exists())
}

/// Remove the data set in `dir` (what [`write_dataset`] writes, nothing else), so that a new
/// one written there never mixes with old frames.
pub fn remove_dataset(dir: &Path) -> Result<()> {
    for part in DATASET_PARTS {
        let p = dir.join(part);
        let gone = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else if p.exists() {
            std::fs::remove_file(&p)
        } else {
            Ok(())
        };
        gone.map_err(|e| Error::io(&p, e))?;
    }
    // `images` and `labels` go too when the splits were all they held (else: not ours).
    for parent in ["images", "labels"] {
        let _ = std::fs::remove_dir(dir.join(parent));
    }
    Ok(())
}

/// Render and write a whole data set. A folder that already holds one is refused (old and new
/// frames would mix, and the manifest would disagree with the files): see [`remove_dataset`].
pub fn write_dataset(opts: &SynthOptions) -> Result<DatasetSummary> {
    crate::check::int_in("--count", opts.count as u64, &(1..=MAX_FRAMES))?;
    let (cw, ch) = opts.color_size;
    crate::check::int_in("--size width", cw, &COLOR_SIDE)?;
    crate::check::int_in("--size height", ch, &COLOR_SIDE)?;
    let [d0, d1] = opts.ranges.distance_mm;
    crate::check::finite_in("--distance MIN", d0, &super::scene::DISTANCE_MM)?;
    crate::check::finite_in("--distance MAX", d1, &super::scene::DISTANCE_MM)?;
    if d0 > d1 {
        return Err(Error::input(format!("--distance {d0}-{d1}: MIN must not exceed MAX")));
    }
    if let Some(part) = dataset_part(&opts.out) {
        return Err(Error::io(
            &opts.out,
            format!(
                "already holds a data set ({} exists): give --overwrite to replace it, or another --out",
                part.display()
            ),
        ));
    }
    let rig = Rig::kinect_v2().with_color_size(cw, ch);
    let out = &opts.out;
    let mut coco: [(Vec<serde_json::Value>, Vec<serde_json::Value>); 2] = Default::default();
    let mut manifest = Vec::new();
    let mut summary = DatasetSummary::default();
    let bar =
        if opts.progress { indicatif::ProgressBar::new(opts.count as u64) } else { indicatif::ProgressBar::hidden() };
    for i in 0..opts.count {
        let id = format!("{i:06}");
        let split = split_of(i, opts.train_fraction);
        let t0 = std::time::Instant::now();
        let render = if opts.registered { render_frame_registered } else { render_frame };
        let frame = render(frame_seed(opts.seed, i as u64), &rig, &opts.ranges, opts.lighting, opts.age);
        summary.render_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        let fdir = out.join("frames").join(&id);
        write_frame_files(&frame, &fdir)?;
        let img = out.join("images").join(split).join(format!("{id}.png"));
        let lab = out.join("labels").join(split).join(format!("{id}.txt"));
        for (src, dst) in [(fdir.join("color.png"), &img), (fdir.join("labels.txt"), &lab)] {
            if let Some(d) = dst.parent() {
                std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
            }
            link_or_copy(&src, dst)?;
        }
        let k = (split == "val") as usize;
        if k == 0 {
            summary.train += 1
        } else {
            summary.val += 1
        }
        let image_id = i as u64 + 1;
        coco[k].0.push(json!({"id": image_id, "file_name": format!("{id}.png"), "width": cw, "height": ch}));
        for p in &frame.polygons {
            let m = rasterize(&p.points, cw, ch, LABEL_CONVENTION);
            let Some(b) = m.bbox() else { continue };
            let ann_id = image_id * 10 + p.class_id as u64;
            coco[k].1.push(json!({
                "id": ann_id, "image_id": image_id, "category_id": p.class_id + 1,
                "segmentation": m.to_rle(), "area": m.area(),
                "bbox": [b[0], b[1], b[2] - b[0], b[3] - b[1]], "iscrowd": 0
            }));
        }
        manifest.push(json!({"id": id, "split": split, "scene": frame.truth.scene, "style": frame.scene.style}));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let cats: Vec<_> =
        crate::detect::CLASS_NAMES.iter().enumerate().map(|(i, n)| json!({"id": i + 1, "name": n})).collect();
    for (k, split) in ["train", "val"].iter().enumerate() {
        let doc = json!({"images": coco[k].0, "annotations": coco[k].1, "categories": cats});
        write_file(out.join("annotations").join(format!("instances_{split}.json")), doc.to_string().as_bytes())?;
        std::fs::create_dir_all(out.join("images").join(split)).map_err(|e| Error::io(out, e))?;
        std::fs::create_dir_all(out.join("labels").join(split)).map_err(|e| Error::io(out, e))?;
    }
    write_file(out.join("data.yaml"), DATA_YAML.as_bytes())?;
    let m = json!({
        "seed": opts.seed, "count": opts.count, "color_size": [cw, ch],
        "styles": opts.ranges.styles.label(), "frames": manifest
    });
    write_file(out.join("manifest.json"), serde_json::to_string_pretty(&m).unwrap_or_default().as_bytes())?;
    Ok(summary)
}
