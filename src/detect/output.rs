//! What `tapvision detect` writes: the JSON of docs/design.md §4 (masks as COCO uncompressed RLE) and
//! the overlay picture (class-coloured translucent masks, boxes, "name 0.87" labels).
use super::types::{Detection, Rle};
use crate::draw::{class_color, Canvas, BLACK, WHITE};
use image::RgbImage;
use serde::{Deserialize, Serialize};

#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ImageSize {
    pub width: u32,
    pub height: u32,
}

#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct DetectionJson {
    pub class_id: u32,
    pub class_name: String,
    pub score: f32,
    pub box_xyxy: [f32; 4],
    /// COCO RLE; absent for a boxes-only model.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mask: Option<Rle>,
    /// The label polygon of a labelled instance (pixel-centre coordinates); absent for the
    /// network's detections.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub outline: Option<Vec<[f64; 2]>>,
}

/// The `<stem>.json` document.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct DetectionsJson {
    pub image: ImageSize,
    pub detections: Vec<DetectionJson>,
}

impl DetectionsJson {
    pub fn new(width: u32, height: u32, dets: &[Detection]) -> DetectionsJson {
        DetectionsJson {
            image: ImageSize { width, height },
            detections: dets
                .iter()
                .map(|d| DetectionJson {
                    class_id: d.class_id,
                    class_name: d.class_name.clone(),
                    score: d.score,
                    box_xyxy: d.box_xyxy,
                    mask: d.mask.as_ref().map(|m| m.to_rle()),
                    outline: d.outline.clone(),
                })
                .collect(),
        }
    }
}

/// Draw detections over a copy of the image: masks (alpha 0.4) first, then boxes and labels,
/// in ascending score so the best detection is drawn last (on top).
pub fn overlay(image: &RgbImage, dets: &[Detection]) -> RgbImage {
    let mut canvas = Canvas::new(image.clone());
    let mut order: Vec<&Detection> = dets.iter().collect();
    order.sort_by(|a, b| a.score.total_cmp(&b.score));
    for d in &order {
        if let Some(m) = &d.mask {
            canvas.mask([m.width, m.height], &m.data, class_color(d.class_id), 0.4);
        }
    }
    // Thickness and font scale grow with the image so labels stay readable on 1080p frames.
    let side = image.width().max(image.height()) as f32;
    let thick = (side / 500.0).clamp(1.0, 4.0);
    let scale = ((side / 640.0).round() as u32).clamp(1, 4);
    for d in &order {
        let c = class_color(d.class_id);
        let [x1, y1, x2, y2] = d.box_xyxy;
        canvas.rect(x1, y1, x2, y2, c, thick);
        let text = format!("{} {:.2}", d.class_name, d.score);
        let (_, th) = crate::draw::text_size(&text, scale);
        let fg = if (c[0] as u32 * 299 + c[1] as u32 * 587 + c[2] as u32 * 114) / 1000 > 140 { BLACK } else { WHITE };
        canvas.label(x1, y1 - th as f32 - 2.0, &text, fg, c, scale);
    }
    canvas.into_image()
}
