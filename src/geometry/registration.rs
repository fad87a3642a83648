//! Depth → colour registration on the GPU (docs/design.md §5 step 1): every valid depth pixel is
//! back-projected, moved into the colour camera, projected and rounded to the nearest colour
//! pixel, where the instance masks give it class bits. The same pass builds the depth-in-colour
//! map (z-buffered splat) used to lift colour pixels (the tapping line) to 3D.
use super::camera::Rig;
use super::depth::DepthImage;
use crate::detect::Detection;
use crate::error::{Error, Result};
use crate::gpu::{groups_1d, Gpu, Kernel};

/// Flag bit: the depth pixel has depth.
pub const FLAG_VALID: u32 = 0x8000_0000;
/// Flag bit: the depth pixel lands inside the colour image.
pub const FLAG_IN_COLOR: u32 = 0x4000_0000;
/// Flag bit of class `c` (0..3) at the pixel the depth point lands on.
pub const fn class_bit(c: u32) -> u32 {
    1 << c
}

/// Bins of the 1-mm depth histogram (depths ≥ 8.192 m are not trunk candidates).
pub const HIST_BINS: u32 = 8192;

/// Class bits are stored 4 per pixel, 8 pixels per word (pixel i in bits 4·(i mod 8) ..).
pub const PIXELS_PER_WORD: usize = 8;

/// Per colour pixel the class bits of the given detections (the caller's chosen instance per
/// class: one tree per frame), packed ([`PIXELS_PER_WORD`]); a detection without a mask adds
/// nothing. Only each detection's box is visited (masks are cropped to their boxes; labels'
/// boxes are their masks' tight boxes).
pub fn class_bits(detections: &[&Detection], width: u32, height: u32) -> Result<Vec<u32>> {
    let mut words = vec![0u32; (width as usize * height as usize).div_ceil(PIXELS_PER_WORD)];
    for det in detections {
        let (Some(m), class) = (det.mask.as_ref(), det.class_id) else { continue };
        if class >= 4 {
            continue;
        }
        if m.width != width || m.height != height {
            return Err(Error::input(format!(
                "{} mask is {}x{}, the colour image is {}x{}",
                det.class_name, m.width, m.height, width, height
            )));
        }
        let [x0, y0, x1, y1] = det.box_xyxy;
        let cols = x0.floor().max(0.0) as usize..(x1.ceil().max(0.0) as usize).min(width as usize);
        for y in y0.floor().max(0.0) as usize..(y1.ceil().max(0.0) as usize).min(height as usize) {
            let row = y * width as usize;
            for i in row + cols.start..row + cols.end {
                words[i / PIXELS_PER_WORD] |= ((m.data[i] != 0) as u32) << (class + 4 * (i % PIXELS_PER_WORD) as u32);
            }
        }
    }
    Ok(words)
}

/// Per-pixel class bits (one word per pixel) packed as [`class_bits`] packs them.
pub fn pack_class_bits(bits: &[u32]) -> Vec<u32> {
    bits.chunks(PIXELS_PER_WORD).map(|c| c.iter().enumerate().fold(0, |w, (k, &b)| w | (b & 0xf) << (4 * k))).collect()
}

/// Packed class bits with class `from` also set as class `to` wherever it is set.
pub fn merge_class_into(words: &mut [u32], from: u32, to: u32) {
    let every_pixel = 0x1111_1111u32;
    for w in words.iter_mut() {
        let set = (*w >> from) & every_pixel;
        *w |= set << to;
    }
}

pub(crate) use crate::gpu::shader_types::registration::Params;

/// The registration outputs, resident on the GPU (the cloud stage reads them there).
pub struct Registration {
    /// vec4 per depth pixel: depth-frame point in mm, w = 1 valid / 0 no depth.
    pub points: wgpu::Buffer,
    /// u32 per depth pixel: [`FLAG_VALID`], [`FLAG_IN_COLOR`], class bits.
    pub flags: wgpu::Buffer,
    /// u32 per colour pixel: the complemented f32 bits of the colour-frame z, 0 where empty
    /// ([`zmap_depth`]).
    pub zmap: wgpu::Buffer,
    pub depth_w: u32,
    pub depth_h: u32,
    pub color_w: u32,
    pub color_h: u32,
    params: Params,
}

/// Depth-frame ray (x/z, y/z) of every depth pixel, undistorted on the CPU once.
pub fn depth_rays(rig: &Rig) -> Vec<[f32; 2]> {
    let d = &rig.depth.pinhole;
    let mut rays = Vec::with_capacity((d.width * d.height) as usize);
    for v in 0..d.height {
        for u in 0..d.width {
            let p = d.unproject(u as f64, v as f64, 1.0);
            rays.push([p[0] as f32, p[1] as f32]);
        }
    }
    rays
}

pub(crate) fn params(rig: &Rig) -> Params {
    let c = &rig.color;
    let d = &rig.depth.pinhole;
    let r = &rig.depth_to_color.rotation;
    let t = &rig.depth_to_color.translation_mm;
    // [k1, k2, p1, p2, k3, k4, k5, k6], zeros for Brown–Conrady's k4..k6 and no distortion.
    let dist = c.distortion.map(|d| d.rational()).unwrap_or([0.0; 8]);
    Params {
        depth_w: d.width,
        depth_h: d.height,
        color_w: c.width,
        color_h: c.height,
        depth_unit_mm: rig.depth.depth_unit_mm as f32,
        has_distortion: c.distortion.is_some() as u32,
        need_bits: 0,
        hist_bins: HIST_BINS,
        fx: c.fx as f32,
        fy: c.fy as f32,
        cx: c.cx as f32,
        cy: c.cy as f32,
        dist: [dist[0] as f32, dist[1] as f32, dist[2] as f32, dist[3] as f32],
        k3: dist[4] as f32,
        depth_fx: d.fx as f32,
        depth_fy: d.fy as f32,
        registered: rig.is_registered() as u32,
        rational: [dist[5] as f32, dist[6] as f32, dist[7] as f32, 0.0],
        r0: [r[0] as f32, r[1] as f32, r[2] as f32, t[0] as f32],
        r1: [r[3] as f32, r[4] as f32, r[5] as f32, t[1] as f32],
        r2: [r[6] as f32, r[7] as f32, r[8] as f32, t[2] as f32],
        splat_rows: [0, c.height.saturating_sub(1)],
        ..Default::default()
    }
}

/// Register `depth` to the colour image whose packed per-pixel class bits are `labels`
/// (see [`class_bits`]); builds the depth-in-colour map too. One submit.
pub fn register(gpu: &Gpu, rig: &Rig, depth: &DepthImage, labels: &[u32]) -> Result<Registration> {
    let d = &rig.depth.pinhole;
    if depth.width != d.width || depth.height != d.height {
        return Err(Error::input(format!(
            "depth image is {}x{}, camera.json says {}x{}",
            depth.width, depth.height, d.width, d.height
        )));
    }
    let (cw, ch) = (rig.color.width, rig.color.height);
    if labels.len() != (cw as usize * ch as usize).div_ceil(PIXELS_PER_WORD) {
        return Err(Error::input("class-bit map does not match the colour image size"));
    }
    let n = d.width * d.height;
    let params = params(rig);
    let depth_u32: Vec<u32> = depth.data.iter().map(|&v| v as u32).collect();
    let depth_buf = gpu.storage_init("depth", &depth_u32);
    let rays = gpu.storage_init("rays", &depth_rays(rig));
    let label_buf = gpu.storage_init("labels", labels);
    let points = gpu.storage("points", n as u64 * 16);
    let flags = gpu.storage("flags", n as u64 * 4);
    let zmap = gpu.storage("zmap", (cw * ch) as u64 * 4);
    let ubuf = gpu.uniform("registration", &params);

    // Both passes read one uniform buffer.
    let reg = Kernel::new(gpu, "registration", "register_depth")
        .bindings(&[(0, &ubuf), (1, &depth_buf), (2, &rays), (3, &label_buf), (4, &points), (5, &flags)])
        .groups(groups_1d(n, 256))
        .build()?;
    let splat = Kernel::new(gpu, "registration", "splat")
        .bindings(&[(0, &ubuf), (1, &depth_buf), (2, &rays), (6, &zmap)])
        .groups(groups_1d(n, 256))
        .build()?;
    let mut enc = gpu.encoder();
    reg.encode(&mut enc);
    splat.encode(&mut enc);
    gpu.submit_wait(enc)?;
    Ok(Registration { points, flags, zmap, depth_w: d.width, depth_h: d.height, color_w: cw, color_h: ch, params })
}

impl Registration {
    pub fn len(&self) -> u32 {
        self.depth_w * self.depth_h
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// 1-mm histogram of the depths of valid points whose flags contain `need_bits`.
    pub fn depth_histogram(&self, gpu: &Gpu, need_bits: u32) -> Result<Vec<u32>> {
        let mut p = self.params;
        p.need_bits = need_bits;
        let hist = gpu.storage("hist", HIST_BINS as u64 * 4);
        let d = Kernel::new(gpu, "registration", "histogram")
            .uniform(&p)
            .bindings(&[(4, &self.points), (5, &self.flags), (7, &hist)])
            .groups(groups_1d(self.len(), 256))
            .build()?;
        let mut enc = gpu.encoder();
        d.encode(&mut enc);
        gpu.submit_wait(enc)?;
        gpu.read_u32(&hist, 0, HIST_BINS as usize)
    }

    /// The registered points (xyz, w) and flags, read back (tests, debugging, the full cloud).
    pub fn read(&self, gpu: &Gpu) -> Result<(Vec<[f32; 4]>, Vec<u32>)> {
        let raw = gpu.read_f32(&self.points, 0, self.len() as usize * 4)?;
        let pts = raw.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        let flags = gpu.read_u32(&self.flags, 0, self.len() as usize)?;
        Ok((pts, flags))
    }

    /// The depth-in-colour map, read back.
    pub fn read_depth_in_color(&self, gpu: &Gpu) -> Result<DepthInColor> {
        let raw = gpu.read_u32(&self.zmap, 0, (self.color_w * self.color_h) as usize)?;
        let z = raw.into_iter().map(zmap_depth).collect();
        Ok(DepthInColor { width: self.color_w, height: self.color_h, first_row: 0, z })
    }
}

/// The colour-frame depth (mm) a depth-in-colour map word holds, 0 where empty.
pub fn zmap_depth(word: u32) -> f32 {
    if word == 0 {
        0.0
    } else {
        f32::from_bits(!word)
    }
}

/// Colour-frame depth (mm) per colour pixel, 0 where no depth pixel landed, over the rows
/// `first_row ..` that `z` holds (a frame reads back only the rows its tapping line needs).
#[derive(Clone, Debug)]
pub struct DepthInColor {
    pub width: u32,
    pub height: u32,
    pub first_row: u32,
    pub z: Vec<f32>,
}

impl DepthInColor {
    pub fn get(&self, u: i64, v: i64) -> Option<f32> {
        let row = v - self.first_row as i64;
        if u < 0 || row < 0 || u >= self.width as i64 || v >= self.height as i64 {
            return None;
        }
        let z = *self.z.get(row as usize * self.width as usize + u as usize)?;
        (z > 0.0).then_some(z)
    }

    /// The nearest valid depth to pixel (u, v) within `radius` pixels (ring by ring).
    pub fn nearest(&self, u: f64, v: f64, radius: i64) -> Option<f32> {
        let (ui, vi) = (u.round() as i64, v.round() as i64);
        for r in 0..=radius {
            let mut best: Option<(f64, f32)> = None;
            for dv in -r..=r {
                for du in -r..=r {
                    if dv.abs() != r && du.abs() != r {
                        continue;
                    }
                    if let Some(z) = self.get(ui + du, vi + dv) {
                        let d2 = ((ui + du) as f64 - u).powi(2) + ((vi + dv) as f64 - v).powi(2);
                        if best.is_none_or(|(b, _)| d2 < b) {
                            best = Some((d2, z));
                        }
                    }
                }
            }
            if let Some((_, z)) = best {
                return Some(z);
            }
        }
        None
    }
}
