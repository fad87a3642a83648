//! GPU registration against a direct CPU computation (f64, the camera model of camera.rs), the
//! depth-in-colour splat against a CPU z-buffer, and the depth PNG contract.
use tapvision::geometry::registration::{class_bit, pack_class_bits, register, FLAG_IN_COLOR, FLAG_VALID};
use tapvision::geometry::{DepthImage, Rig};
use tapvision::gpu::Gpu;

/// A rig with a rotated, shifted colour camera and distortion on both cameras, small images.
fn test_rig() -> Rig {
    let mut rig = Rig::kinect_v2().with_color_size(480, 270);
    rig.depth.pinhole.width = 128;
    rig.depth.pinhole.height = 106;
    rig.depth.pinhole.fx /= 4.0;
    rig.depth.pinhole.fy /= 4.0;
    rig.depth.pinhole.cx = (rig.depth.pinhole.cx + 0.5) / 4.0 - 0.5;
    rig.depth.pinhole.cy = (rig.depth.pinhole.cy + 0.5) / 4.0 - 0.5;
    rig.depth.pinhole.distortion = Some([0.09, -0.27, 0.001, -0.002, 0.095].into());
    rig.color.distortion = Some([0.02, -0.05, 0.0005, 0.0003, 0.01].into());
    let (a, b) = (0.03f64, -0.02f64); // small rotations about y and x
    rig.depth_to_color.rotation = [
        a.cos(),
        0.0,
        a.sin(),
        b.sin() * a.sin(),
        b.cos(),
        -b.sin() * a.cos(),
        -b.cos() * a.sin(),
        b.sin(),
        b.cos() * a.cos(),
    ];
    rig.depth_to_color.translation_mm = [52.0, -3.0, 4.0];
    rig.depth.depth_unit_mm = 0.5;
    rig
}

fn test_depth(rig: &Rig) -> DepthImage {
    let d = &rig.depth.pinhole;
    let mut img = DepthImage::new(d.width, d.height);
    for v in 0..d.height {
        for u in 0..d.width {
            // A slanted, wavy surface with a hole and a near object; units of 0.5 mm.
            let z_mm = 900.0 + 2.0 * u as f64 + 30.0 * ((v as f64) / 9.0).sin();
            let z_mm = if (40..60).contains(&u) && (30..50).contains(&v) { 600.0 } else { z_mm };
            let val = if (u + 3 * v) % 37 == 0 { 0 } else { (z_mm / 0.5).round() as u16 };
            img.data[(v * d.width + u) as usize] = val;
        }
    }
    img
}

/// The test rig with the rational model on both cameras: colour coefficients of the magnitude an
/// Azure Kinect's colour camera reports (k1..k3 and k4..k6 nearly cancelling), depth ones like
/// its depth camera's (large, all positive).
fn rational_rig() -> Rig {
    let mut rig = test_rig();
    rig.color.distortion = Some([0.5, -2.6, 1e-3, -5e-4, 1.5, 0.4, -2.4, 1.4].into());
    rig.depth.pinhole.distortion = Some([5.62, 3.52, 2.8e-5, -7.4e-5, 0.17, 5.95, 5.33, 0.92].into());
    rig.validate().unwrap();
    rig
}

#[test]
fn registration_matches_direct_cpu_computation() {
    check_registration(&test_rig());
}

/// The rational model's projection on the GPU (f32) against camera.rs's (f64); a colour model
/// without its k4..k6 lands elsewhere (the comparison would catch a kernel ignoring them).
#[test]
fn rational_registration_matches_direct_cpu_computation() {
    let rig = rational_rig();
    check_registration(&rig);
    let mut brown = rig.clone();
    let d = rig.color.distortion.unwrap().rational();
    brown.color.distortion = Some([d[0], d[1], d[2], d[3], d[4]].into());
    let p = rig.depth.pinhole.unproject(20.0, 15.0, 900.0);
    let (a, b) = (
        rig.color.project(rig.depth_to_color.apply(p)).unwrap(),
        brown.color.project(brown.depth_to_color.apply(p)).unwrap(),
    );
    assert!((a[0] - b[0]).abs() + (a[1] - b[1]).abs() > 5.0, "k4..k6 move a corner point: {a:?} vs {b:?}");
}

fn check_registration(rig: &Rig) {
    let gpu = Gpu::new().unwrap();
    let rig = rig.clone();
    let depth = test_depth(&rig);
    let (cw, ch) = (rig.color.width, rig.color.height);
    // Class bits: a checkerboard of trunk / tapped-area blocks so every wrong pixel shows.
    let labels: Vec<u32> = (0..ch)
        .flat_map(|y| {
            (0..cw).map(move |x| if (x / 7 + y / 5) % 2 == 0 { class_bit(1) } else { class_bit(0) | class_bit(2) })
        })
        .collect();
    let reg = register(&gpu, &rig, &depth, &pack_class_bits(&labels)).unwrap();
    let (pts, flags) = reg.read(&gpu).unwrap();
    let d = &rig.depth.pinhole;
    let (mut compared, mut ties, mut worst) = (0, 0, 0.0f64);
    for v in 0..d.height {
        for u in 0..d.width {
            let i = (v * d.width + u) as usize;
            let raw = depth.get(u, v);
            if raw == 0 {
                assert_eq!(flags[i], 0);
                assert_eq!(pts[i][3], 0.0);
                continue;
            }
            let z = raw as f64 * rig.depth.depth_unit_mm;
            let p = d.unproject(u as f64, v as f64, z);
            for k in 0..3 {
                worst = worst.max((pts[i][k] as f64 - p[k]).abs());
            }
            let Some(uv) = rig.color.project(rig.depth_to_color.apply(p)) else {
                assert_eq!(flags[i], FLAG_VALID, "pixel ({u}, {v}): the colour model folds there");
                continue;
            };
            let (fu, fv) = ((uv[0] + 0.5).floor(), (uv[1] + 0.5).floor());
            // f32 on the GPU: skip the pixels whose projection lies within 1e-3 px of a rounding edge.
            let near_edge = |x: f64| ((x + 0.5) - (x + 0.5).round()).abs() < 1e-3;
            if near_edge(uv[0]) || near_edge(uv[1]) {
                ties += 1;
                continue;
            }
            let mut want = FLAG_VALID;
            if fu >= 0.0 && fv >= 0.0 && fu < cw as f64 && fv < ch as f64 {
                want |= FLAG_IN_COLOR | labels[(fv as u32 * cw + fu as u32) as usize];
            }
            assert_eq!(flags[i], want, "pixel ({u}, {v}) → colour ({:.3}, {:.3})", uv[0], uv[1]);
            compared += 1;
        }
    }
    eprintln!(
        "registration: {compared} pixels identical, {ties} rounding ties skipped, max point error {worst:.2e} mm"
    );
    assert!(compared > 10_000 && ties * 100 < compared, "{ties} ties");
    assert!(worst < 2e-3, "points differ by {worst} mm");
}

#[test]
fn depth_in_color_splat_is_a_z_buffer() {
    let gpu = Gpu::new().unwrap();
    let mut rig = test_rig();
    rig.color.distortion = None; // the CPU footprint below ignores distortion as the kernel does
    let depth = test_depth(&rig);
    let (cw, ch) = (rig.color.width, rig.color.height);
    let labels = pack_class_bits(&vec![0u32; (cw * ch) as usize]);
    let reg = register(&gpu, &rig, &depth, &labels).unwrap();
    let map = reg.read_depth_in_color(&gpu).unwrap();
    // CPU z-buffer with the kernel's footprint: a depth pixel covers the colour pixel centres
    // within ±(fx_c/fx_d)·(z/z_c)/2 of its projection.
    let d = &rig.depth.pinhole;
    let mut zbuf = vec![f64::INFINITY; (cw * ch) as usize];
    for v in 0..d.height {
        for u in 0..d.width {
            let raw = depth.get(u, v);
            if raw == 0 {
                continue;
            }
            let p = d.unproject(u as f64, v as f64, raw as f64 * rig.depth.depth_unit_mm);
            let c = rig.depth_to_color.apply(p);
            let uv = rig.color.project(c).unwrap();
            let hx = 0.5 * rig.color.fx / d.fx * p[2] / c[2];
            let hy = 0.5 * rig.color.fy / d.fy * p[2] / c[2];
            let (x0, x1) = ((uv[0] - hx).ceil().max(0.0) as i64, (uv[0] + hx).floor().min(cw as f64 - 1.0) as i64);
            let (y0, y1) = ((uv[1] - hy).ceil().max(0.0) as i64, (uv[1] + hy).floor().min(ch as f64 - 1.0) as i64);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let k = (y as u32 * cw + x as u32) as usize;
                    zbuf[k] = zbuf[k].min(c[2]);
                }
            }
        }
    }
    let (mut same, mut differ, mut filled) = (0, 0, 0);
    for (k, &z) in zbuf.iter().enumerate() {
        let g = map.z[k] as f64;
        if z.is_finite() {
            filled += 1;
        }
        if (z.is_finite() && (g - z).abs() < 1e-2) || (!z.is_finite() && g == 0.0) {
            same += 1;
        } else {
            differ += 1;
        }
    }
    eprintln!("splat: {same} colour pixels agree, {differ} differ (footprint-edge ties), {filled} filled");
    assert!(filled > 20_000);
    assert!(differ * 1000 < same, "{differ} of {} differ", same + differ);
}

#[test]
fn depth_png_round_trip_and_errors() {
    let dir = std::env::temp_dir().join(format!("tapvision-geometry-depth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut img = DepthImage::new(7, 5);
    for (i, v) in img.data.iter_mut().enumerate() {
        *v = (i as u16) * 1000 + 3;
    }
    let p = dir.join("d.png");
    img.save(&p).unwrap();
    assert_eq!(DepthImage::load(&p).unwrap(), img);
    let p8 = dir.join("eight.png");
    image::GrayImage::new(4, 4).save(&p8).unwrap();
    let e = DepthImage::load(&p8).unwrap_err().to_string();
    assert!(e.contains("16-bit") && e.contains("eight.png"), "{e}");
    assert!(DepthImage::load(dir.join("missing.png")).is_err());
    // A depth image whose size disagrees with camera.json is an input error.
    let gpu = Gpu::new().unwrap();
    let rig = test_rig();
    let e = register(&gpu, &rig, &img, &pack_class_bits(&vec![0; (rig.color.width * rig.color.height) as usize]))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("7x5"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
