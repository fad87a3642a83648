//! What detection returns, and the label format of the data sets: shared by `detect`,
//! `pose` (which consumes detections or ground-truth labels), `synth` and `eval`.
use serde::{Deserialize, Serialize};

/// The four classes of YOLOv8n-rubber, in class-id order.
pub const CLASS_NAMES: [&str; 4] = ["tapped_area", "trunk", "start_area", "end_area"];
pub const TAPPED_AREA: u32 = 0;
pub const TRUNK: u32 = 1;
pub const START_AREA: u32 = 2;
pub const END_AREA: u32 = 3;

/// A binary mask at a given image resolution, row-major, one byte per pixel (0 or 1).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

/// COCO uncompressed RLE: `size` = [h, w], counts over the column-major pixel order,
/// starting with a run of zeros (possibly of length 0).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rle {
    pub size: [u32; 2],
    pub counts: Vec<u32>,
}

impl Mask {
    /// An empty mask. Sizes from files go through [`crate::check::image_pixels`] first; the
    /// product is taken in usize so that no size wraps around u32.
    pub fn new(width: u32, height: u32) -> Mask {
        Mask { width, height, data: vec![0; width as usize * height as usize] }
    }

    #[inline]
    fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height && self.data[self.index(x, y)] != 0
    }

    pub fn area(&self) -> u64 {
        self.data.iter().filter(|&&v| v != 0).count() as u64
    }

    /// Tight box [x1, y1, x2, y2] of the set pixels (pixel edges), None when empty.
    pub fn bbox(&self) -> Option<[f32; 4]> {
        let (mut x1, mut y1, mut x2, mut y2) = (usize::MAX, usize::MAX, 0, 0);
        if self.width == 0 {
            return None;
        }
        for (y, row) in self.data.chunks_exact(self.width as usize).enumerate() {
            // Rows are scanned eight bytes at a time: most of a frame's rows hold no pixel of
            // the mask, and a byte-by-byte scan of a 1920×1080 mask took a millisecond or two.
            let Some(first) = first_set(row) else { continue };
            let last = last_set(row).unwrap_or(first);
            x1 = x1.min(first);
            x2 = x2.max(last + 1);
            y1 = y1.min(y);
            y2 = y + 1;
        }
        (x1 != usize::MAX).then_some([x1 as f32, y1 as f32, x2 as f32, y2 as f32])
    }

    pub fn to_rle(&self) -> Rle {
        let mut counts = Vec::new();
        let mut current = 0u8;
        let mut run = 0u32;
        for x in 0..self.width {
            for y in 0..self.height {
                let v = (self.data[self.index(x, y)] != 0) as u8;
                if v != current {
                    counts.push(run);
                    run = 0;
                    current = v;
                }
                run += 1;
            }
        }
        counts.push(run);
        Rle { size: [self.height, self.width], counts }
    }

    /// Decode COCO RLE; the size is checked ([`crate::check::image_pixels`]) before anything
    /// is allocated.
    pub fn from_rle(rle: &Rle) -> crate::Result<Mask> {
        let [h, w] = rle.size;
        crate::check::image_pixels("RLE mask", w, h)?;
        let total: u64 = rle.counts.iter().map(|&c| c as u64).sum();
        if total != h as u64 * w as u64 {
            return Err(crate::Error::input(format!("RLE counts sum to {total}, expected {h}×{w}")));
        }
        let mut m = Mask::new(w, h);
        let mut i = 0u64;
        for (k, &c) in rle.counts.iter().enumerate() {
            if k % 2 == 1 {
                for j in i..i + c as u64 {
                    let (x, y) = ((j / h as u64) as u32, (j % h as u64) as u32);
                    let at = m.index(x, y);
                    m.data[at] = 1;
                }
            }
            i += c as u64;
        }
        Ok(m)
    }

    /// Intersection over union with another mask of the same size.
    pub fn iou(&self, other: &Mask) -> f64 {
        let (mut inter, mut uni) = (0u64, 0u64);
        for (a, b) in self.data.iter().zip(&other.data) {
            let (a, b) = (*a != 0, *b != 0);
            inter += (a && b) as u64;
            uni += (a || b) as u64;
        }
        if uni == 0 {
            1.0
        } else {
            inter as f64 / uni as f64
        }
    }
}

/// One detected (or labelled) instance in original-image pixels.
#[derive(Clone, Debug)]
pub struct Detection {
    pub class_id: u32,
    pub class_name: String,
    pub score: f32,
    /// [x1, y1, x2, y2] in original-image pixels.
    pub box_xyxy: [f32; 4],
    /// Instance mask at the original image's resolution (None for a boxes-only model).
    pub mask: Option<Mask>,
    /// The label polygon the mask was rasterised from, in pixel-centre coordinates (integer
    /// values are pixel centres): labels only, None for the network's masks. Its vertices are
    /// measured boundary points, its edges interpolation (geometry::outline).
    pub outline: Option<Vec<[f64; 2]>>,
}

/// Index of the first nonzero byte, comparing eight at a time.
fn first_set(row: &[u8]) -> Option<usize> {
    let words = row.chunks_exact(8);
    let tail = words.remainder().len();
    for (k, w) in words.enumerate() {
        if u64::from_ne_bytes(w.try_into().unwrap()) != 0 {
            return w.iter().position(|&v| v != 0).map(|i| k * 8 + i);
        }
    }
    row[row.len() - tail..].iter().position(|&v| v != 0).map(|i| row.len() - tail + i)
}

/// Index of the last nonzero byte, comparing eight at a time.
fn last_set(row: &[u8]) -> Option<usize> {
    let words = row.rchunks_exact(8);
    let head = words.remainder().len();
    for (k, w) in words.enumerate() {
        if u64::from_ne_bytes(w.try_into().unwrap()) != 0 {
            let start = row.len() - (k + 1) * 8;
            return w.iter().rposition(|&v| v != 0).map(|i| start + i);
        }
    }
    row[..head].iter().rposition(|&v| v != 0)
}

#[cfg(test)]
mod tests {
    use super::Mask;
    use proptest::prelude::*;

    /// The box by the definition: every pixel looked at.
    fn bbox_by_pixels(m: &Mask) -> Option<[f32; 4]> {
        let set: Vec<(u32, u32)> =
            (0..m.height).flat_map(|y| (0..m.width).map(move |x| (x, y))).filter(|&(x, y)| m.get(x, y)).collect();
        let (xs, ys): (Vec<u32>, Vec<u32>) = set.iter().copied().unzip();
        Some([
            *xs.iter().min()? as f32,
            *ys.iter().min()? as f32,
            (xs.iter().max()? + 1) as f32,
            (ys.iter().max()? + 1) as f32,
        ])
    }

    proptest! {
        #[test]
        fn bbox_matches_a_pixel_by_pixel_scan(
            width in 1u32..40,
            height in 1u32..8,
            set in proptest::collection::vec((0u32..40, 0u32..8), 0..5),
        ) {
            let mut m = Mask::new(width, height);
            for (x, y) in set {
                if x < width && y < height {
                    m.data[(y * width + x) as usize] = 1;
                }
            }
            prop_assert_eq!(m.bbox(), bbox_by_pixels(&m));
        }
    }
}
