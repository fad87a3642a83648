//! camera.json's distortion models: OpenCV's Brown–Conrady (5 coefficients) and rational (8)
//! against the OpenCV formula written out here, undistortion as the exact inverse over the
//! image, and the checks of camera.json (lengths, a model that cannot be inverted in the image).
use serde_json::{json, Value};
use tapvision::geometry::{Distortion, Intrinsics, Rig};

/// Rational coefficients of the magnitude an Azure Kinect colour camera reports
/// [k1, k2, p1, p2, k3, k4, k5, k6].
const AZURE_COLOR: [f64; 8] = [0.5, -2.6, 1e-3, -5e-4, 1.5, 0.4, -2.4, 1.4];

/// Azure-Kinect-like depth coefficients (wide angle: large, all positive).
const AZURE_DEPTH: [f64; 8] = [5.62, 3.52, 2.8e-5, -7.4e-5, 0.17, 5.95, 5.33, 0.92];

/// A 720p colour camera with these coefficients.
fn azure_color(d: [f64; 8]) -> Intrinsics {
    Intrinsics { width: 1280, height: 720, fx: 608.4, fy: 608.2, cx: 637.9, cy: 366.1, distortion: Some(d.into()) }
}

/// OpenCV's `projectPoints` distortion, written out term by term from its documentation.
fn opencv_distort(k: [f64; 8], x: f64, y: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3, k4, k5, k6] = k;
    let r2 = x * x + y * y;
    let r4 = r2 * r2;
    let r6 = r4 * r2;
    let ratio = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6);
    let xd = x * ratio + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * ratio + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    (xd, yd)
}

#[test]
fn distort_is_opencvs_rational_formula() {
    let points = [(0.0, 0.0), (0.3, -0.2), (-0.9, 0.5), (1.05, 0.6), (-0.01, 0.7)];
    for k in [AZURE_COLOR, AZURE_DEPTH, [0.1, -0.2, 0.001, 0.002, 0.03, 0.0, 0.0, 0.0]] {
        let d = Distortion::Rational(k);
        for (x, y) in points {
            let (a, b) = d.distort(x, y);
            let (u, v) = opencv_distort(k, x, y);
            assert!((a - u).abs() < 1e-14 && (b - v).abs() < 1e-14, "{k:?} at ({x}, {y}): ({a}, {b}) vs ({u}, {v})");
        }
    }
    // Brown–Conrady is the rational model with k4 = k5 = k6 = 0.
    let brown = Distortion::BrownConrady([0.1, -0.2, 0.001, 0.002, 0.03]);
    for (x, y) in points {
        let (a, b) = brown.distort(x, y);
        let (u, v) = opencv_distort([0.1, -0.2, 0.001, 0.002, 0.03, 0.0, 0.0, 0.0], x, y);
        assert!((a - u).abs() < 1e-14 && (b - v).abs() < 1e-14);
    }
    // And the camera's projection is the pinhole of the distorted point.
    let c = azure_color(AZURE_COLOR);
    let (u, v) = opencv_distort(AZURE_COLOR, 0.4 / 1.1, -0.3 / 1.1);
    let px = c.project([400.0, -300.0, 1100.0]).unwrap();
    assert!((px[0] - (c.fx * u + c.cx)).abs() < 1e-9 && (px[1] - (c.fy * v + c.cy)).abs() < 1e-9);
}

/// Largest residual (pixels) of undistort∘distort and distort∘undistort over a grid of the
/// camera's image, border included.
fn round_trip_px(c: &Intrinsics) -> (f64, f64) {
    let d = c.distortion.unwrap();
    let (mut back, mut forth) = (0.0f64, 0.0f64);
    let (w, h) = (c.width as f64, c.height as f64);
    let steps = 64;
    for i in 0..=steps {
        for j in 0..=steps {
            let (u, v) = (-0.5 + w * i as f64 / steps as f64, -0.5 + h * j as f64 / steps as f64);
            let (xd, yd) = ((u - c.cx) / c.fx, (v - c.cy) / c.fy);
            // Pixel → ray → pixel.
            let (x, y) = d.undistort(xd, yd);
            let (a, b) = d.distort(x, y);
            back = back.max(((a - xd) * c.fx).abs()).max(((b - yd) * c.fy).abs());
            // Ray → pixel → ray, for a ray through a point near this pixel.
            let (x, y) = (x * 0.97 + 1e-3, y * 0.97 - 1e-3);
            let (a, b) = d.distort(x, y);
            let (p, q) = d.undistort(a, b);
            forth = forth.max(((p - x) * c.fx).abs()).max(((q - y) * c.fy).abs());
        }
    }
    (back, forth)
}

#[test]
fn rational_undistort_inverts_distort_over_the_image() {
    for (what, c) in [
        ("Azure-Kinect-like colour, 720p", azure_color(AZURE_COLOR)),
        (
            "Azure-Kinect-like depth, NFOV unbinned",
            Intrinsics {
                width: 640,
                height: 576,
                fx: 504.0,
                fy: 504.1,
                cx: 320.2,
                cy: 335.9,
                distortion: Some(AZURE_DEPTH.into()),
            },
        ),
        (
            "Brown–Conrady",
            Intrinsics {
                width: 512,
                height: 424,
                fx: 365.5,
                fy: 365.5,
                cx: 254.9,
                cy: 205.4,
                distortion: Some([0.09, -0.27, 0.001, -0.002, 0.095].into()),
            },
        ),
    ] {
        let (back, forth) = round_trip_px(&c);
        eprintln!("{what}: pixel → ray → pixel {back:.1e} px, ray → pixel → ray {forth:.1e} px");
        assert!(back < 1e-6 && forth < 1e-6, "{what}: {back} px, {forth} px");
        // unproject / project, the camera's own round trip.
        let p = c.unproject(-0.5, -0.5, 1000.0);
        let q = c.project(p).unwrap();
        assert!((q[0] + 0.5).abs() < 1e-6 && (q[1] + 0.5).abs() < 1e-6, "{what}: corner {q:?}");
    }
}

fn camera_json(distortion: Value) -> Value {
    let color = json!({"width": 1280, "height": 720, "fx": 608.4, "fy": 608.2, "cx": 637.9, "cy": 366.1,
                       "distortion": distortion});
    json!({"registered": true, "color": color, "depth": {"depth_unit_mm": 1}})
}

fn parse(v: &Value) -> Result<Rig, String> {
    Rig::from_json(v.to_string().as_bytes(), "camera.json").map_err(|e| e.to_string())
}

#[test]
fn camera_json_keeps_5_or_8_coefficients() {
    for coeffs in [
        json!([0.1, -0.05, 0.001, 0.002, 0.01]),
        json!(AZURE_COLOR),
        json!([0.1, -0.05, 0.001, 0.002, 0.01, 0.0, 0.0, 0.0]),
    ] {
        let rig = parse(&camera_json(coeffs.clone())).unwrap();
        let n = coeffs.as_array().unwrap().len();
        assert_eq!(rig.color.distortion.unwrap().coefficients().len(), n);
        let written: Value = serde_json::to_value(&rig).unwrap();
        assert_eq!(written["color"]["distortion"], coeffs, "written back as read");
        assert_eq!(written["depth"]["distortion"], coeffs, "registered depth camera is the colour camera");
        assert_eq!(parse(&written).unwrap(), rig);
    }
}

#[test]
fn bad_distortion_lengths_are_one_line_errors() {
    for n in [0, 4, 6, 9] {
        let e = parse(&camera_json(json!(vec![0.01; n]))).unwrap_err();
        assert!(!e.contains('\n'), "{e}");
        assert!(
            e.contains("`color.distortion`")
                && e.contains(&format!("holds {n} numbers"))
                && e.contains("5")
                && e.contains("8"),
            "{n}: {e}"
        );
    }
    let mut v = camera_json(json!(AZURE_COLOR));
    v["registered"] = json!(false);
    v["depth"] = json!({"width": 320, "height": 288, "fx": 252.0, "fy": 252.0, "cx": 160.0, "cy": 144.0,
                        "distortion": vec![0.1; 9]});
    v["depth_to_color"] = json!({"rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "translation_mm": [-32, 0, 0]});
    let e = parse(&v).unwrap_err();
    assert!(e.contains("`depth.distortion` holds 9 numbers"), "{e}");
}

#[test]
fn non_invertible_rational_models_are_one_line_errors() {
    // 1 − 2r² is zero at r = 0.71, inside a 720p image at fx 608 (corner radius 1.2).
    let e = parse(&camera_json(json!([0.0, 0.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0]))).unwrap_err();
    assert!(!e.contains('\n'), "{e}");
    assert!(e.contains("`color.distortion`") && e.contains("denominator") && e.contains("cannot be inverted"), "{e}");
    // A numerator that reaches zero folds the image over.
    let e = parse(&camera_json(json!([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))).unwrap_err();
    assert!(e.contains("numerator") && e.contains("cannot be inverted"), "{e}");
    // The same denominator with a pole beyond the image is fine: 1 − 0.2r² vanishes at r = 2.2.
    parse(&camera_json(json!([0.0, 0.0, 0.0, 0.0, 0.0, -0.2, 0.0, 0.0]))).unwrap();
    // Brown–Conrady too: [0.1, -0.2, .., 0.03] bends no ray further out than r = 0.98, short of
    // this image's corners (r = 1.2).
    let e = parse(&camera_json(json!([0.1, -0.2, 0.001, 0.002, 0.03]))).unwrap_err();
    assert!(e.contains("cannot be inverted at pixel (-0.5, -0.5)"), "{e}");
    // And the import path checks it as camera.json does.
    let mut rig = Rig::kinect_v2();
    rig.color.distortion = Some([0.0, 0.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0].into());
    assert!(rig.validate().unwrap_err().to_string().contains("denominator"));
}

/// Points the model folds over (radial factor ≤ 0, far outside the image) do not project.
#[test]
fn projection_refuses_where_the_model_folds() {
    let c = azure_color([0.0, 0.0, 0.0, 0.0, 0.0, -0.2, 0.0, 0.0]);
    assert!(c.project([100.0, 0.0, 1000.0]).is_some());
    assert!(c.project([3000.0, 0.0, 1000.0]).is_none(), "1 − 0.2·9 < 0");
}
