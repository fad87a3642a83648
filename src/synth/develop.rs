//! The `camera` style family's development of the colour image (docs/synth-eval.md, "Style
//! families"): exposure and white-balance error, defocus and motion blur, vignetting, signal-
//! dependent sensor noise, a gamma error, the sRGB curve, and a JPEG round trip. Only the colour
//! image: the depth image keeps its ToF model. Every random number is a hash of (seed, pixel), so
//! the result does not depend on the number of threads.
use super::render::to_srgb8;
use super::rng::hash_normal;
use super::style::CameraStyle;
use rayon::prelude::*;

/// Develop a linear radiance image (row-major, `w`×`h`) to 8-bit sRGB RGB.
pub fn develop(
    img: Vec<[f32; 3]>,
    w: usize,
    h: usize,
    cs: &CameraStyle,
    exposure: f64,
    seed: u64,
    night: bool,
) -> Vec<u8> {
    // Pixel sizes are at 1920 px width.
    let px = w as f64 / 1920.0;
    let gain: [f32; 3] = std::array::from_fn(|j| (exposure * cs.exposure * cs.white_balance[j]) as f32);
    let mut img: Vec<[f32; 3]> = img.into_iter().map(|p| [p[0] * gain[0], p[1] * gain[1], p[2] * gain[2]]).collect();
    let sigma = cs.defocus_px * px;
    if sigma > 0.05 {
        img = gaussian(&img, w, h, sigma);
    }
    let len = cs.motion_px * px;
    if len > 0.5 {
        img = motion(&img, w, h, len, cs.motion_angle_deg.to_radians());
    }
    let noise = cs.noise * if night { 2.0 } else { 1.0 };
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let r2max = (cx * cx + cy * cy).max(1.0);
    let mut rgb = vec![0u8; w * h * 3];
    rgb.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            let r2 = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / r2max;
            let v = 1.0 - cs.vignette * r2;
            for j in 0..3 {
                let c = img[y * w + x][j] as f64 * v;
                let s = noise * (0.4 + 0.6 * c.clamp(0.0, 1.0).sqrt());
                let c = (c + s * hash_normal(seed, x as i64, y as i64, j as i64)).clamp(0.0, 1.0);
                row[3 * x + j] = to_srgb8(c.powf(cs.gamma));
            }
        }
    });
    match cs.jpeg_quality {
        Some(q) => jpeg_round_trip(rgb, w as u32, h as u32, q),
        None => rgb,
    }
}

/// Separable Gaussian blur, edges clamped.
fn gaussian(img: &[[f32; 3]], w: usize, h: usize, sigma: f64) -> Vec<[f32; 3]> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let norm: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / norm).collect();
    let pass = |src: &[[f32; 3]], horizontal: bool| -> Vec<[f32; 3]> {
        let mut out = vec![[0.0f32; 3]; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let mut acc = [0.0f32; 3];
                for (t, kv) in (-r..=r).zip(&k) {
                    let (xx, yy) = if horizontal {
                        ((x as i64 + t).clamp(0, w as i64 - 1) as usize, y)
                    } else {
                        (x, (y as i64 + t).clamp(0, h as i64 - 1) as usize)
                    };
                    let p = src[yy * w + xx];
                    for j in 0..3 {
                        acc[j] += kv * p[j];
                    }
                }
                *o = acc;
            }
        });
        out
    };
    let tmp = pass(img, true);
    pass(&tmp, false)
}

/// Linear motion blur of length `len` px along `angle`, bilinear taps, edges clamped.
fn motion(img: &[[f32; 3]], w: usize, h: usize, len: f64, angle: f64) -> Vec<[f32; 3]> {
    let n = len.ceil() as usize + 1;
    let (dy, dx) = angle.sin_cos();
    let sample = |x: f64, y: f64| -> [f32; 3] {
        let x = x.clamp(0.0, w as f64 - 1.0);
        let y = y.clamp(0.0, h as f64 - 1.0);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let p = |xx: usize, yy: usize| img[yy * w + xx];
        std::array::from_fn(|j| {
            let a = p(x0, y0)[j] + (p(x1, y0)[j] - p(x0, y0)[j]) * fx;
            let b = p(x0, y1)[j] + (p(x1, y1)[j] - p(x0, y1)[j]) * fx;
            a + (b - a) * fy
        })
    };
    let mut out = vec![[0.0f32; 3]; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let mut acc = [0.0f32; 3];
            for i in 0..n {
                let t = (i as f64 / (n - 1) as f64 - 0.5) * len;
                let p = sample(x as f64 + t * dx, y as f64 + t * dy);
                for j in 0..3 {
                    acc[j] += p[j] / n as f32;
                }
            }
            *o = acc;
        }
    });
    out
}

/// Encode as JPEG at `quality` and decode again (what a camera or a data pipeline that stores
/// JPEGs delivers). Should either step fail, the image is kept as it was.
fn jpeg_round_trip(rgb: Vec<u8>, w: u32, h: u32, quality: u8) -> Vec<u8> {
    let mut buf = Vec::new();
    let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, quality.clamp(1, 100));
    if enc.encode(&rgb, w, h, image::ExtendedColorType::Rgb8).is_err() {
        return rgb;
    }
    match image::load_from_memory_with_format(&buf, image::ImageFormat::Jpeg) {
        Ok(img) => {
            let out = img.to_rgb8().into_raw();
            if out.len() == rgb.len() {
                out
            } else {
                rgb
            }
        }
        Err(_) => rgb,
    }
}
