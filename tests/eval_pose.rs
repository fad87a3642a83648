//! Pose metrics (Eqs. 10–12) on hand-built truth with known errors.
use tapvision::eval::{evaluate_sample, summarize, PosesFile};
use tapvision::synth::truth::{EndTruth, LineTruth, PoseT, SceneTags, TrunkTruth, Truth};

/// A straight true new line along x at z = 1000 mm, 1 mm spacing, frame a = +z, o = +x, n = +y.
fn truth(lighting: &str) -> Truth {
    let pts: Vec<[f64; 3]> = (0..=100).map(|i| [i as f64, 0.0, 1000.0]).collect();
    let frames = pts
        .iter()
        .map(|&p| PoseT { position: p, a: [0.0, 0.0, 1.0], o: [1.0, 0.0, 0.0], n: [0.0, 1.0, 0.0] })
        .collect();
    Truth {
        units: "mm".into(),
        frame: "depth_camera".into(),
        scene: SceneTags {
            seed: 0,
            lighting: lighting.into(),
            age_years: 2,
            age_group: "2".into(),
            camera_distance_mm: 1000.0,
            panel_span_deg: 150.0,
            panel_height_mm: 300.0,
        },
        trunk: TrunkTruth {
            axis_point: [0.0, 0.0, 1100.0],
            axis: [0.0, -1.0, 0.0],
            lean_deg: 0.0,
            taper_per_m: 0.0,
            profile: vec![],
        },
        tapping_line: LineTruth {
            spacing_mm: 1.0,
            shift_mm: 2.0,
            slope_deg: 30.0,
            current_3d: vec![],
            current_px: vec![],
            new_3d: pts.clone(),
            new_px: vec![],
            new_frames: frames,
            length_mm: 100.0,
        },
        start_area: EndTruth { point_3d: pts[0], px: [0.0, 0.0] },
        end_area: EndTruth { point_3d: pts[100], px: [0.0, 0.0] },
        poses: vec![],
    }
}

fn estimate(offset: [f64; 3], tilt_deg: f64) -> PosesFile {
    let (s, c) = tilt_deg.to_radians().sin_cos();
    let poses: Vec<serde_json::Value> = (0..10)
        .map(|i| {
            let x = 5.0 + 10.0 * i as f64;
            // a tilted about o (= x) by tilt_deg; n = a × o.
            serde_json::json!({"position": [x + offset[0], offset[1], 1000.0 + offset[2]],
                "a": [0.0, -s, c], "o": [1.0, 0.0, 0.0], "n": [0.0, c, s]})
        })
        .collect();
    serde_json::from_value(serde_json::json!({"status": "ok", "reason": null, "poses": poses})).unwrap()
}

#[test]
fn known_errors_and_success_rule() {
    let t = truth("cloudy");
    let good = evaluate_sample("good", &t, Some(&estimate([0.0, 0.5, 1.0], 3.0)));
    let want = [0.0, 0.5, 1.0, 3.0, 0.0, 3.0];
    for k in 0..6 {
        assert!((good.mean_err[k] - want[k]).abs() < 1e-9, "component {k}: {} vs {}", good.mean_err[k], want[k]);
    }
    assert!(good.returned && good.success && good.n_points == 10);

    let far = evaluate_sample("far", &t, Some(&estimate([0.0, 0.5, 3.0], 3.0)));
    assert!(far.returned && !far.success, "ez 3 mm > 2 mm must fail");
    let tilted = evaluate_sample("tilted", &t, Some(&estimate([0.0, 0.0, 0.0], 4.5)));
    assert!(tilted.returned && !tilted.success, "4.5° > 4° must fail");

    let failed: PosesFile = serde_json::from_str(r#"{"status":"failed","reason":"no trunk","poses":[]}"#).unwrap();
    let failed = evaluate_sample("failed", &t, Some(&failed));
    assert!(!failed.returned && !failed.success && failed.reason.as_deref() == Some("no trunk"));
    let missing = evaluate_sample("missing", &t, None);
    assert!(!missing.returned && !missing.success);

    let all = [&good, &far, &failed];
    let s = summarize("all", &all);
    assert_eq!((s.ta, s.ts, s.returned), (3, 1, 2));
    assert!((s.success_percent - 100.0 / 3.0).abs() < 1e-9);
    for k in 0..6 {
        assert!((s.mean[k] - want[k]).abs() < 1e-9 && s.std[k].abs() < 1e-9);
    }
    // Over the two samples that returned poses: ez = 1 and 3 ⇒ mean 2, population σ 1.
    assert!((s.mean_returned[2] - 2.0).abs() < 1e-9 && (s.std_returned[2] - 1.0).abs() < 1e-9);

    // How the failures fail: ez 3 mm and a 4.5° tilt are near misses (within 4 mm, 8°), ez 4.5 mm
    // and a 9° tilt gross, a failed status and a missing file no result; the successes not at all.
    let gross_z = evaluate_sample("gross z", &t, Some(&estimate([0.0, 0.0, 4.5], 0.0)));
    let gross_a = evaluate_sample("gross a", &t, Some(&estimate([0.0, 0.0, 0.0], 9.0)));
    let all = [&good, &far, &tilted, &gross_z, &gross_a, &failed, &missing];
    let f = summarize("all", &all).failures;
    assert_eq!((f.no_result, f.near_miss, f.gross), (2, 2, 2), "{f:?}");
    assert!(good.near() && far.near() && tilted.near() && !gross_z.near() && !gross_a.near() && !failed.near());
}

#[test]
fn pairs_with_the_nearest_dense_point() {
    // Shifted along the line by 0.4 mm: the nearest dense point is the same one, |Δx| = 0.4;
    // shifted by 0.6 mm it is the next one, |Δx| = 0.4 again.
    let t = truth("night");
    for (dx, want) in [(0.4, 0.4), (0.6, 0.4)] {
        let r = evaluate_sample("s", &t, Some(&estimate([dx, 0.0, 0.0], 0.0)));
        assert!((r.mean_err[0] - want).abs() < 1e-9, "dx {dx}: {}", r.mean_err[0]);
        assert!(r.success);
    }
}

#[test]
fn signed_offset_along_the_trunk_axis() {
    // The axis points up (−y): a line 0.7 mm higher in the image (y − 0.7) is +0.7 mm along it,
    // one 0.5 mm lower −0.5; the absolute y error is the same sign-blind figure for both.
    let t = truth("sunny");
    let high = evaluate_sample("high", &t, Some(&estimate([0.0, -0.7, 0.0], 0.0)));
    let low = evaluate_sample("low", &t, Some(&estimate([0.0, 0.5, 0.0], 0.0)));
    let lower = evaluate_sample("lower", &t, Some(&estimate([0.0, 1.5, 0.0], 0.0)));
    assert!((high.axis_offset_mm - 0.7).abs() < 1e-9, "{}", high.axis_offset_mm);
    assert!((low.axis_offset_mm + 0.5).abs() < 1e-9, "{}", low.axis_offset_mm);
    assert!((high.mean_err[1] - 0.7).abs() < 1e-9 && (low.mean_err[1] - 0.5).abs() < 1e-9);
    let failed: PosesFile = serde_json::from_str(r#"{"status":"failed","reason":"no trunk","poses":[]}"#).unwrap();
    let failed = evaluate_sample("failed", &t, Some(&failed));
    assert!(failed.axis_offset_mm.is_nan());
    // The median over the returned samples (−0.5, +0.7, −1.5 → −0.5); a failed one does not count.
    let s = summarize("all", &[&high, &low, &lower, &failed]);
    assert!((s.median_axis_offset_mm + 0.5).abs() < 1e-9, "{}", s.median_axis_offset_mm);
    assert!((summarize("two", &[&high, &low]).median_axis_offset_mm - 0.1).abs() < 1e-9);
    assert!(summarize("none", &[&failed]).median_axis_offset_mm.is_nan());
}
