//! YOLO-seg label files: one instance per line, `class x1 y1 x2 y2 ...` with coordinates
//! normalised to the image size. Read into [`Detection`]s (score 1) with rasterised masks, so
//! the pose pipeline and the evaluator treat ground truth exactly like network output.
//!
//! The format does not say where a pixel lies under a vertex; tools differ by half a pixel
//! ([`LabelConvention`]). The default is the one ultralytics trains with.
use super::types::{Detection, Mask, CLASS_NAMES};
use crate::error::{Error, Result};
use std::path::Path;

/// Accepted normalised coordinates: the image is 0..1 and a polygon may reach beyond it (it is
/// clipped when rasterised), but NaN, infinity or a thousand image sizes away is no coordinate.
pub const COORDINATES: std::ops::RangeInclusive<f64> = -1000.0..=1000.0;

/// Polygon points of one label file, all lines together: rasterising costs points × image
/// rows, so this bounds the time a file can take (COCO polygons have hundreds of points).
pub const MAX_POINTS: usize = 1_000_000;

/// One labelled polygon, coordinates in pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelPolygon {
    pub class_id: u32,
    pub points: Vec<[f64; 2]>,
}

/// Parse YOLO-seg text for an image of `width`×`height`.
pub fn parse_yolo_seg(text: &str, width: u32, height: u32) -> Result<Vec<LabelPolygon>> {
    let mut out = Vec::new();
    let mut points = 0usize;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let mut it = line.split_whitespace();
        let class_id: u32 = it
            .next()
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| Error::input(format!("label line {}: bad class id", n + 1)))?;
        let vals: Vec<f64> = it
            .map(|v| v.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| Error::input(format!("label line {}: non-numeric coordinate", n + 1)))?;
        if let Some((v, m)) = vals.iter().find_map(|&v| crate::check::range_message(v, &COORDINATES).map(|m| (v, m))) {
            return Err(Error::input(format!(
                "label line {}: coordinate {v} {m} (normalised to the image size)",
                n + 1
            )));
        }
        if vals.len() < 6 || !vals.len().is_multiple_of(2) {
            return Err(Error::input(format!(
                "label line {}: a polygon needs ≥ 3 x y pairs, got {} numbers",
                n + 1,
                vals.len()
            )));
        }
        points += vals.len() / 2;
        if points > MAX_POINTS {
            return Err(Error::input(format!(
                "label line {}: the file has more than {MAX_POINTS} polygon points",
                n + 1
            )));
        }
        let points = vals.chunks(2).map(|p| [p[0] * width as f64, p[1] * height as f64]).collect();
        out.push(LabelPolygon { class_id, points });
    }
    Ok(out)
}

/// Format polygons (pixels) as YOLO-seg text for an image of `width`×`height`.
pub fn format_yolo_seg(polys: &[LabelPolygon], width: u32, height: u32) -> String {
    let mut s = String::new();
    for p in polys {
        s.push_str(&p.class_id.to_string());
        for q in &p.points {
            s.push_str(&format!(" {:.6} {:.6}", q[0] / width as f64, q[1] / height as f64));
        }
        s.push('\n');
    }
    s
}

/// How a label polygon's coordinates relate to the image's pixels. Both kinds of file look
/// alike (normalised coordinates); read with the wrong convention a mask grows or shrinks by
/// one pixel on its right and bottom sides.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LabelConvention {
    /// Vertices are pixel indices (x = a column, whose centre is at x) and the pixels on the
    /// outline belong to the mask: the traced boundary of a pixel mask (cv2.findContours), what
    /// an annotator clicking on pixels gives, and how cv2.fillPoly (ultralytics' training
    /// masks) and PIL's ImageDraw.polygon with an outline (Labelme) rasterise polygons.
    #[default]
    Pixels,
    /// Continuous coordinates over pixel edges: pixel (x, y) covers [x, x + 1] × [y, y + 1] and
    /// belongs to the mask when its centre (x + 0.5, y + 0.5) lies inside (pycocotools' COCO
    /// polygons, CVAT's image coordinates, which run from 0 to the width).
    Edges,
}

/// Rasterise a polygon (pixel coordinates) by `convention`.
pub fn rasterize(points: &[[f64; 2]], width: u32, height: u32, convention: LabelConvention) -> Mask {
    match convention {
        LabelConvention::Pixels => rasterize_pixels(points, width, height),
        LabelConvention::Edges => rasterize_edges(points, width, height),
    }
}

/// Where the line `coordinate[axis] = c` crosses the polygon's edges (half-open along `axis`,
/// so a vertex on the line counts once): the other coordinate of each crossing, sorted.
fn crossings(points: &[[f64; 2]], axis: usize, c: f64, out: &mut Vec<f64>) {
    out.clear();
    let other = 1 - axis;
    let n = points.len();
    for i in 0..n {
        let (a, b) = (points[i], points[(i + 1) % n]);
        if (a[axis] <= c) != (b[axis] <= c) {
            out.push(a[other] + (c - a[axis]) / (b[axis] - a[axis]) * (b[other] - a[other]));
        }
    }
    out.sort_by(f64::total_cmp);
}

/// Set pixels `x0..=x1` of row `y`, clipped to the mask.
fn fill_row(m: &mut Mask, y: u32, x0: f64, x1: f64) {
    if !(x0 <= x1) {
        return;
    }
    let lo = x0.max(0.0) as u32;
    let hi = x1.min(m.width as f64 - 1.0);
    if hi < lo as f64 {
        return;
    }
    let row = (y * m.width) as usize;
    m.data[row + lo as usize..=row + hi as usize].fill(1);
}

/// Pixel centres at (x + 0.5, y + 0.5) inside by the even-odd rule (the area convention).
fn rasterize_edges(points: &[[f64; 2]], width: u32, height: u32) -> Mask {
    let mut m = Mask::new(width, height);
    if points.len() < 3 {
        return m;
    }
    let mut xs = Vec::new();
    for y in 0..height {
        crossings(points, 1, y as f64 + 0.5, &mut xs);
        // Pixels whose centres lie in [x0, x1).
        for pair in xs.chunks_exact(2) {
            fill_row(&mut m, y, (pair[0] - 0.5).ceil(), (pair[1] - 0.5).ceil() - 1.0);
        }
    }
    m
}

/// Pixel indices within half a pixel, along their row or their column, of the polygon's inside
/// (even-odd rule), and the vertices' own pixels. On a traced pixel boundary (every vertex a
/// boundary pixel, edges along rows, columns or diagonals) that is exactly the traced mask, as
/// cv2.fillPoly fills it. A simplified polygon cuts between the boundary pixels' centres; a pixel
/// whose centre lies less than half a pixel outside a slanted edge (along the column on a shallow
/// edge, along the row on a steep one) is kept, which is what cv2.fillPoly's edge pixels do too.
fn rasterize_pixels(points: &[[f64; 2]], width: u32, height: u32) -> Mask {
    let mut m = Mask::new(width, height);
    if points.len() < 3 {
        return m;
    }
    let mut cuts = Vec::new();
    for y in 0..height {
        crossings(points, 1, y as f64, &mut cuts);
        for pair in cuts.chunks_exact(2) {
            fill_row(&mut m, y, (pair[0] - 0.5).ceil(), (pair[1] + 0.5).floor());
        }
    }
    for x in 0..width {
        crossings(points, 0, x as f64, &mut cuts);
        for pair in cuts.chunks_exact(2) {
            let (y0, y1) = ((pair[0] - 0.5).ceil().max(0.0), (pair[1] + 0.5).floor().min(height as f64 - 1.0));
            let mut y = y0;
            while y <= y1 {
                m.data[(y as u32 * width + x) as usize] = 1;
                y += 1.0;
            }
        }
    }
    // The vertices' own pixels: a tip whose two edges leave on the same side of its row and of
    // its column crosses neither line above.
    for v in points {
        let (x, y) = (v[0].round(), v[1].round());
        if x >= 0.0 && y >= 0.0 && x < width as f64 && y < height as f64 {
            m.data[(y as u32 * width + x as u32) as usize] = 1;
        }
    }
    m
}

/// A polygon's vertices in pixel-centre coordinates (integer values are pixel centres).
fn pixel_centre_outline(points: &[[f64; 2]], convention: LabelConvention) -> Vec<[f64; 2]> {
    let offset = match convention {
        LabelConvention::Pixels => 0.0,
        LabelConvention::Edges => 0.5,
    };
    points.iter().map(|p| [p[0] - offset, p[1] - offset]).collect()
}

/// Polygons → detections with masks, tight boxes (score 1.0) and their outlines.
pub fn polygons_to_detections(
    polys: &[LabelPolygon],
    width: u32,
    height: u32,
    convention: LabelConvention,
) -> Vec<Detection> {
    polys
        .iter()
        .filter_map(|p| {
            let mask = rasterize(&p.points, width, height, convention);
            let box_xyxy = mask.bbox()?;
            Some(Detection {
                class_id: p.class_id,
                class_name: CLASS_NAMES
                    .get(p.class_id as usize)
                    .map_or_else(|| format!("class{}", p.class_id), |s| s.to_string()),
                score: 1.0,
                box_xyxy,
                mask: Some(mask),
                outline: Some(pixel_centre_outline(&p.points, convention)),
            })
        })
        .collect()
}

/// YOLO-seg text for an image of `width`×`height` as detections with masks, in the default
/// convention ([`LabelConvention::Pixels`]); the masks' memory is checked before any is made.
pub fn parse_labels(text: &str, width: u32, height: u32) -> Result<Vec<Detection>> {
    parse_labels_as(text, width, height, LabelConvention::default())
}

/// [`parse_labels`] with an explicit [`LabelConvention`].
pub fn parse_labels_as(text: &str, width: u32, height: u32, convention: LabelConvention) -> Result<Vec<Detection>> {
    let polys = parse_yolo_seg(text, width, height)?;
    crate::check::masks_fit("labels", polys.len(), width, height)?;
    Ok(polygons_to_detections(&polys, width, height, convention))
}

/// Read a YOLO-seg label file for an image of `width`×`height` as detections, in the default
/// convention ([`LabelConvention::Pixels`]).
pub fn load_labels(path: impl AsRef<Path>, width: u32, height: u32) -> Result<Vec<Detection>> {
    load_labels_as(path, width, height, LabelConvention::default())
}

/// [`load_labels`] with an explicit [`LabelConvention`].
pub fn load_labels_as(
    path: impl AsRef<Path>,
    width: u32,
    height: u32,
    convention: LabelConvention,
) -> Result<Vec<Detection>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_labels_as(&text, width, height, convention).map_err(|e| Error::io(path, e))
}
