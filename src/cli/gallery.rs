//! `tapvision gallery`: a contact sheet of a few frames of a `tapvision synth` data set, each with
//! its label masks, the true current (white) and new (yellow) tapping lines, the true cut points
//! and their a (red), o (green), n (blue) axes drawn, and the depth image beside it.
use super::values::int_in;
use crate::detect::labels::load_labels;
use crate::draw::{class_color, Canvas, BLACK, BLUE, GREEN, RED, WHITE, YELLOW};
use crate::geometry::Rig;
use crate::synth::Truth;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
// A negative number is a value (and then a range error naming its option), not a flag.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// A data set written by `tapvision synth` (repeat for several: their frames follow each
    /// other on the sheet).
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Number of frames of each data set (the first ones in id order).
    #[arg(long, default_value_t = 6, value_parser = int_in::<usize>(1..=64))]
    pub count: usize,
    /// Frames per row.
    #[arg(long, default_value_t = 2, value_parser = int_in::<usize>(1..=16))]
    pub cols: usize,
    /// Width of each colour tile in pixels.
    #[arg(long, default_value_t = 640, value_parser = int_in::<u32>(32..=2048))]
    pub tile: u32,
    /// Output image (PNG, or JPEG for a .jpg name).
    #[arg(long, default_value = "gallery.png")]
    pub out: PathBuf,
    /// Colour only, no labels or depth, captioned with the data set's style set and each
    /// family's drawn kind (docs/synth-styles.jpg is made so).
    #[arg(long)]
    pub plain: bool,
}

/// Draw one frame folder as its colour image at width `tile`, captioned with `styles` (the data
/// set's style set) and the kinds its truth.json records per family.
pub fn plain_tile(dir: &Path, tile: u32, styles: &str) -> Result<image::RgbImage> {
    let color = image::open(dir.join("color.png")).map_err(|e| Error::io(dir.join("color.png"), e))?.to_rgb8();
    let truth: serde_json::Value = serde_json::from_slice(&crate::files::read_file(dir.join("truth.json"))?)
        .map_err(|e| Error::io(dir.join("truth.json"), format!("not a truth.json: {e}")))?;
    let (w, h) = color.dimensions();
    let th = (h as f32 * tile as f32 / w as f32).round() as u32;
    let mut c = Canvas::new(image::imageops::resize(&color, tile, th, image::imageops::FilterType::Triangle));
    let mut parts = Vec::new();
    if let Some(st) = truth.get("style").and_then(|v| v.as_object()) {
        for (family, v) in st {
            if let Some(k) = v.get("kind").and_then(|k| k.as_str()) {
                parts.push(format!("{family}:{k}"));
            }
        }
    }
    let (_, lh) = crate::draw::text_size("X", 2);
    c.label(4.0, 4.0, styles, WHITE, BLACK, 2);
    // The kinds, wrapped to the tile's width.
    let mut lines: Vec<String> = Vec::new();
    for p in parts {
        match lines.last_mut() {
            Some(l) if crate::draw::text_size(&format!("{l} {p}"), 1).0 + 8 < tile => {
                l.push(' ');
                l.push_str(&p);
            }
            _ => lines.push(p),
        }
    }
    let (_, sh) = crate::draw::text_size("X", 1);
    for (i, l) in lines.iter().enumerate() {
        c.label(4.0, (8 + lh + i as u32 * (sh + 3)) as f32, l, WHITE, BLACK, 1);
    }
    Ok(c.into_image())
}

/// The style set a data set's manifest records (`classic` for sets written before the styles).
fn manifest_styles(data: &Path) -> String {
    crate::files::read_file(data.join("manifest.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|m| m.get("styles").and_then(|s| s.as_str()).map(String::from))
        .unwrap_or_else(|| "classic".into())
}

/// What [`frame_tile`] reads from a frame folder.
const FRAME_FILES: [&str; 5] = ["color.png", "depth.png", "labels.txt", "camera.json", "truth.json"];

/// Draw one frame folder (color.png, depth.png, labels.txt, camera.json, truth.json) as a tile of
/// width `tile` (colour) plus its depth image at the same height.
pub fn frame_tile(dir: &Path, tile: u32) -> Result<image::RgbImage> {
    let color = image::open(dir.join("color.png")).map_err(|e| Error::io(dir.join("color.png"), e))?.to_rgb8();
    let depth = image::open(dir.join("depth.png")).map_err(|e| Error::io(dir.join("depth.png"), e))?.to_luma16();
    let rig = Rig::load(dir.join("camera.json"))?;
    let truth = Truth::load(dir.join("truth.json"))?;
    let (w, h) = color.dimensions();
    let s = tile as f32 / w as f32;
    let th = (h as f32 * s).round() as u32;
    let mut c = Canvas::new(image::imageops::resize(&color, tile, th, image::imageops::FilterType::Triangle));
    for d in load_labels(dir.join("labels.txt"), tile, th)? {
        if let Some(m) = &d.mask {
            c.mask([m.width, m.height], &m.data, class_color(d.class_id), 0.28);
        }
    }
    let line = |c: &mut Canvas, pts: &[[f64; 2]], col| {
        let p: Vec<[f32; 2]> =
            pts.iter().filter(|q| q[0].is_finite()).map(|q| [q[0] as f32 * s, q[1] as f32 * s]).collect();
        c.polyline(&p, col, 1.5);
    };
    line(&mut c, &truth.tapping_line.current_px, WHITE);
    line(&mut c, &truth.tapping_line.new_px, YELLOW);
    let proj = |p: [f64; 3]| rig.color.project(rig.depth_to_color.apply(p)).map(|q| [q[0] as f32 * s, q[1] as f32 * s]);
    for (i, pose) in truth.poses.iter().enumerate() {
        if i % 3 != 0 && i + 1 != truth.poses.len() {
            continue;
        }
        let Some(p0) = proj(pose.position) else { continue };
        for (v, col) in [(pose.a, RED), (pose.o, GREEN), (pose.n, BLUE)] {
            let tip = [pose.position[0] + 30.0 * v[0], pose.position[1] + 30.0 * v[1], pose.position[2] + 30.0 * v[2]];
            if let Some(p1) = proj(tip) {
                c.arrow([p0[0], p0[1]], [p1[0], p1[1]], col, 1.5, 5.0);
            }
        }
        c.disc(p0[0], p0[1], 2.5, YELLOW);
    }
    let t = &truth.scene;
    c.label(
        4.0,
        4.0,
        &format!(
            "{} {} age {} d={:.0}mm",
            dir.file_name().and_then(|n| n.to_str()).unwrap_or(""),
            t.lighting,
            t.age_group,
            t.camera_distance_mm
        ),
        WHITE,
        BLACK,
        1,
    );
    // Depth beside it, scaled to the tile height, 0.4–2.5 m mapped dark→bright, no data black.
    let (dw, dh) = depth.dimensions();
    let dwid = (dw as f32 * th as f32 / dh as f32).round() as u32;
    let mut d8 = image::RgbImage::new(dw, dh);
    for (x, y, p) in depth.enumerate_pixels() {
        let z = p.0[0] as f32 * rig.depth.depth_unit_mm as f32;
        let v = if z <= 0.0 { 0 } else { (255.0 * (1.0 - ((z - 400.0) / 2100.0).clamp(0.0, 1.0))).max(30.0) as u8 };
        d8.put_pixel(x, y, image::Rgb(if z <= 0.0 { [0, 0, 0] } else { [v, v, (v as f32 * 0.8) as u8] }));
    }
    let d8 = image::imageops::resize(&d8, dwid, th, image::imageops::FilterType::Nearest);
    let mut out = image::RgbImage::from_pixel(tile + dwid + 4, th, image::Rgb(WHITE));
    image::imageops::overlay(&mut out, &c.into_image(), 0, 0);
    image::imageops::overlay(&mut out, &d8, (tile + 4) as i64, 0);
    Ok(out)
}

pub fn run(args: Args) -> Result<()> {
    let mut ids: Vec<(PathBuf, String)> = Vec::new();
    for data in &args.data {
        let frames = data.join("frames");
        let rd = std::fs::read_dir(&frames).map_err(|e| Error::io(&frames, e))?;
        let mut these: Vec<PathBuf> =
            rd.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.join("truth.json").exists()).collect();
        these.sort();
        these.truncate(args.count.max(1));
        if these.is_empty() {
            return Err(Error::io(&frames, "no frames with truth.json"));
        }
        let styles = manifest_styles(data);
        ids.extend(these.into_iter().map(|d| (d, styles.clone())));
    }
    let inputs: Vec<PathBuf> = ids.iter().flat_map(|(d, _)| FRAME_FILES.map(|n| d.join(n))).collect();
    super::outputs::refuse_overwriting_inputs(&inputs, std::slice::from_ref(&args.out))?;
    let tiles: Vec<image::RgbImage> = ids
        .iter()
        .map(|(d, styles)| if args.plain { plain_tile(d, args.tile, styles) } else { frame_tile(d, args.tile) })
        .collect::<Result<_>>()?;
    let cols = args.cols.clamp(1, tiles.len());
    let rows = tiles.len().div_ceil(cols);
    let (tw, th) =
        (tiles.iter().map(|t| t.width()).max().unwrap_or(1), tiles.iter().map(|t| t.height()).max().unwrap_or(1));
    let gap = 6;
    let mut sheet = image::RgbImage::from_pixel(cols as u32 * (tw + gap), rows as u32 * (th + gap), image::Rgb(WHITE));
    for (i, t) in tiles.iter().enumerate() {
        let (cx, cy) = ((i % cols) as u32 * (tw + gap), (i / cols) as u32 * (th + gap));
        image::imageops::overlay(&mut sheet, t, cx as i64, cy as i64);
    }
    sheet.save(&args.out).map_err(|e| Error::io(&args.out, e))?;
    println!("wrote {} ({} frames)", args.out.display(), tiles.len());
    Ok(())
}
