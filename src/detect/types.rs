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
        let (mut x1, mut y1, mut x2, mut y2) = (u32::MAX, u32::MAX, 0, 0);
        for y in 0..self.height {
            for x in 0..self.width {
                if self.data[self.index(x, y)] != 0 {
                    x1 = x1.min(x);
                    y1 = y1.min(y);
                    x2 = x2.max(x + 1);
                    y2 = y2.max(y + 1);
                }
            }
        }
        (x1 != u32::MAX).then_some([x1 as f32, y1 as f32, x2 as f32, y2 as f32])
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
