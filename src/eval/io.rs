//! Reading what the evaluator compares: detections JSON (docs/design.md §4), label files, poses.json
//! (docs/design.md §5) and truth.json, with errors that name the file.
use super::pose::PosesFile;
use crate::detect::{Detection, Mask, Rle, CLASS_NAMES};
use crate::error::{Error, Result};
use crate::files::read_file;
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
struct ImageSize {
    width: u32,
    height: u32,
}

#[derive(Deserialize)]
struct DetJson {
    class_id: u32,
    #[serde(default)]
    class_name: Option<String>,
    score: f32,
    box_xyxy: [f32; 4],
    #[serde(default)]
    mask: Option<Rle>,
    #[serde(default)]
    outline: Option<Vec<[f64; 2]>>,
}

#[derive(Deserialize)]
struct DetFile {
    image: ImageSize,
    detections: Vec<DetJson>,
}

/// Read `<stem>.json` of `tapvision detect`: image size and detections with decoded masks.
pub fn load_detections(path: &Path) -> Result<((u32, u32), Vec<Detection>)> {
    parse_detections(&read_file(path)?).map_err(|e| Error::io(path, e))
}

/// A detections JSON document, checked: the image size, every score (0..1) and box (finite),
/// mask sizes against the image, and the masks' memory before any is decoded.
pub fn parse_detections(bytes: &[u8]) -> Result<((u32, u32), Vec<Detection>)> {
    let f: DetFile = serde_json::from_slice(bytes).map_err(|e| Error::input(format!("not a detections JSON: {e}")))?;
    let (w, h) = (f.image.width, f.image.height);
    if w == 0 || h == 0 {
        return Err(Error::input(format!("image is {w}x{h}: zero-size")));
    }
    let n_masks = f.detections.iter().filter(|d| d.mask.is_some()).count();
    crate::check::masks_fit("detections", n_masks, w, h)?;
    let mut out = Vec::with_capacity(f.detections.len());
    let mut outline_points = 0usize;
    for (i, d) in f.detections.into_iter().enumerate() {
        let at = |e: Error| Error::input(format!("detection {i}: {e}"));
        crate::check::finite_in("score", d.score as f64, &(0.0..=1.0)).map_err(at)?;
        if let Some(v) = d.box_xyxy.iter().find(|v| !v.is_finite()) {
            return Err(Error::input(format!("detection {i}: box_xyxy holds {v}, a box needs finite coordinates")));
        }
        if let Some(o) = &d.outline {
            outline_points += o.len();
            if outline_points > crate::detect::labels::MAX_POINTS {
                return Err(Error::input(format!(
                    "detection {i}: the outlines hold more than {} points",
                    crate::detect::labels::MAX_POINTS
                )));
            }
            if o.len() < 3 {
                return Err(Error::input(format!("detection {i}: an outline needs ≥ 3 points, got {}", o.len())));
            }
            // The label reader's bound on coordinates (normalised there), in this image's pixels.
            let size = w.max(h) as f64;
            let coords = crate::detect::labels::COORDINATES;
            let range = coords.start() * size..=coords.end() * size;
            if let Some((v, m)) =
                o.iter().flatten().find_map(|&v| crate::check::range_message(v, &range).map(|m| (v, m)))
            {
                return Err(Error::input(format!("detection {i}: outline coordinate {v} {m} (pixels)")));
            }
        }
        let mask = match d.mask {
            Some(rle) => {
                if rle.size != [h, w] {
                    return Err(Error::input(format!(
                        "detection {i}: mask size {:?} differs from the image [{h}, {w}]",
                        rle.size
                    )));
                }
                Some(Mask::from_rle(&rle).map_err(at)?)
            }
            None => None,
        };
        out.push(Detection {
            class_id: d.class_id,
            class_name: d
                .class_name
                .unwrap_or_else(|| CLASS_NAMES.get(d.class_id as usize).copied().unwrap_or("?").to_string()),
            score: d.score,
            box_xyxy: d.box_xyxy,
            mask,
            outline: d.outline,
        });
    }
    Ok(((w, h), out))
}

/// Read a `poses.json`.
pub fn load_poses(path: &Path) -> Result<PosesFile> {
    let bytes = read_file(path)?;
    serde_json::from_slice(&bytes).map_err(|e| Error::io(path, format!("not a poses.json: {e}")))
}

/// Image size from the header of `<dir>/<stem>.{png,jpg,jpeg}`.
pub fn image_size(dir: &Path, stem: &str) -> Option<(u32, u32)> {
    ["png", "jpg", "jpeg"].iter().find_map(|ext| image::image_dimensions(dir.join(format!("{stem}.{ext}"))).ok())
}
