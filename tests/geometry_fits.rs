//! Fits on synthetic primitives with known answers: circle and conic centres on full and half
//! arcs with noise (the conic's half-arc bias against the circle's is printed), cubic fits,
//! the smoothing spline, PCA, and the pose construction of docs/design.md §5 step 5.
use tapvision::geometry::fit::{
    circle_geometric, circle_taubin, conic_paper, ellipse_sampson, solve, sym_eigen3, Poly, SmoothingSpline,
};
use tapvision::geometry::pose::poses_with;
use tapvision::geometry::skeleton::{fit_skeleton, FitMethod, SkeletonOptions};

#[path = "common/xorshift.rs"]
mod xorshift;
use xorshift::Xorshift as Rng;

/// Points on an ellipse (semi-axes ax along x, az along y = depth) centred at (0, c), over
/// `arc` degrees facing the camera (−y), with lateral noise sx and depth noise sz.
fn arc(rng: &mut Rng, n: usize, [ax, az]: [f64; 2], c: f64, arc_deg: f64, [sx, sz]: [f64; 2]) -> Vec<[f64; 2]> {
    (0..n)
        .map(|_| {
            let t = (rng.unit() - 0.5) * arc_deg.to_radians();
            [ax * t.sin() + sx * rng.normal(), c - az * t.cos() + sz * rng.normal()]
        })
        .collect()
}

#[test]
fn exact_circles_and_ellipses_are_recovered() {
    let mut rng = Rng(7);
    let pts = arc(&mut rng, 200, [150.0, 150.0], 1000.0, 360.0, [0.0, 0.0]);
    for f in [
        circle_taubin(&pts).unwrap(),
        circle_geometric(&pts).unwrap(),
        conic_paper(&pts).unwrap(),
        ellipse_sampson(&pts).unwrap(),
    ] {
        assert!((f.center[0]).abs() < 1e-6 && (f.center[1] - 1000.0).abs() < 1e-6, "{f:?}");
        assert!((f.radius - 150.0).abs() < 1e-6, "{f:?}");
    }
    // A noiseless half ellipse: the conic is exact, a circle cannot be.
    let pts = arc(&mut rng, 200, [160.0, 140.0], 1000.0, 150.0, [0.0, 0.0]);
    for c in [conic_paper(&pts).unwrap(), ellipse_sampson(&pts).unwrap()] {
        assert!((c.center[1] - 1000.0).abs() < 1e-6 && c.center[0].abs() < 1e-6, "{c:?}");
        assert!((c.axes[0] - 160.0).abs() < 1e-6 && (c.axes[1] - 140.0).abs() < 1e-6, "{c:?}");
    }
    // The letter-mapping trap: with a tilted ellipse the centre still comes out right.
    let rot = 0.4f64;
    let tilted: Vec<[f64; 2]> = pts
        .iter()
        .map(|p| {
            let (x, y) = (p[0], p[1] - 1000.0);
            [x * rot.cos() - y * rot.sin() + 30.0, x * rot.sin() + y * rot.cos() + 900.0]
        })
        .collect();
    for c in [conic_paper(&tilted).unwrap(), ellipse_sampson(&tilted).unwrap()] {
        assert!((c.center[0] - 30.0).abs() < 1e-6 && (c.center[1] - 900.0).abs() < 1e-6, "{c:?}");
    }
}

#[test]
fn sampson_ellipse_removes_the_conics_partial_arc_bias() {
    // Elliptic trunk sections like the synthetic scenes' (semi-axes 110 × 100 mm, tilted), seen
    // over 120–180° from 1.3 m with 1 mm lateral and 3 mm depth noise, 150 points per slice.
    let trials = 200;
    for (arc_deg, tilt) in [(180.0f64, 0.3f64), (150.0, 1.0), (120.0, 0.0)] {
        let mut rng = Rng(99 + arc_deg as u64);
        let (mut conic, mut samp) = (Vec::new(), Vec::new());
        for _ in 0..trials {
            let pts: Vec<[f64; 2]> = (0..150)
                .map(|_| {
                    let t = (rng.unit() - 0.5) * arc_deg.to_radians();
                    // A point of the tilted ellipse at the angle t from the camera's side.
                    let (ex, ez) = (110.0 * (t + tilt).sin(), -100.0 * (t + tilt).cos());
                    let (x, z) = (ex * tilt.cos() - ez * tilt.sin(), ex * tilt.sin() + ez * tilt.cos());
                    [x + rng.normal(), 1300.0 + z + 3.0 * rng.normal()]
                })
                .collect();
            if let Some(c) = conic_paper(&pts) {
                conic.push(c.center[1] - 1300.0);
            }
            samp.push(ellipse_sampson(&pts).expect("an ellipse").center[1] - 1300.0);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (cm, sm) = (mean(&conic), mean(&samp));
        eprintln!("arc {arc_deg}°: centre-depth bias conic {cm:+.2} mm, Sampson ellipse {sm:+.2} mm");
        assert!(sm.abs() < 2.0, "Sampson ellipse bias {sm:+.2} mm on a {arc_deg}° arc");
        assert!(cm.abs() > 3.0 * sm.abs(), "conic {cm:+.2} vs Sampson {sm:+.2} on a {arc_deg}° arc");
    }
}

#[test]
fn partial_arc_bias_conic_vs_circle() {
    // docs/reference-semantics.md §partial-arc setting: r = 150 at 1 m, σ 1 mm lateral, 3 mm depth, 200 points.
    let trials = 200;
    let mut lines = Vec::new();
    for arc_deg in [360.0, 180.0, 150.0, 120.0] {
        let mut rng = Rng(1234 + arc_deg as u64);
        let (mut taubin, mut geo, mut conic, mut conic_ok) = (Vec::new(), Vec::new(), Vec::new(), 0);
        for _ in 0..trials {
            let pts = arc(&mut rng, 200, [150.0, 150.0], 1000.0, arc_deg, [1.0, 3.0]);
            taubin.push(circle_taubin(&pts).unwrap().center[1] - 1000.0);
            geo.push(circle_geometric(&pts).unwrap().center[1] - 1000.0);
            if let Some(c) = conic_paper(&pts) {
                conic.push(c.center[1] - 1000.0);
                conic_ok += 1;
            }
        }
        let stats = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (m, (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt())
        };
        let (tm, ts) = stats(&taubin);
        let (gm, gs) = stats(&geo);
        let (cm, cs) = stats(&conic);
        lines.push(format!(
            "arc {arc_deg:>3}°: centre-depth bias Taubin {tm:+.2} ± {ts:.2}, geometric {gm:+.2} ± {gs:.2}, conic {cm:+.2} ± {cs:.2} mm ({conic_ok}/{trials} ellipses)"
        ));
        // Circle fits stay within ~1 mm on every arc; the free conic drifts on short arcs.
        assert!(tm.abs() < 1.0 && gm.abs() < 1.0, "{}", lines.last().unwrap());
        if arc_deg == 360.0 {
            assert!(cm.abs() < 0.3);
        }
        if arc_deg == 120.0 {
            assert!(
                cm > 5.0 * tm.abs().max(0.5),
                "the conic's half-arc bias should exceed the circle's: {}",
                lines.last().unwrap()
            );
        }
    }
    for l in lines {
        eprintln!("{l}");
    }
}

#[test]
fn cubic_fit_recovers_a_cubic_and_is_conditioned_in_pixels() {
    // y = 2 + 0.3 x − 1e-3 x² + 2e-6 x³ over image columns 900..1700.
    let f = |x: f64| 2.0 + 0.3 * x - 1e-3 * x * x + 2e-6 * x * x * x;
    let xs: Vec<f64> = (0..81).map(|i| 900.0 + 10.0 * i as f64).collect();
    let ys: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
    let p = Poly::fit(&xs, &ys, 3).unwrap();
    for x in [900.0, 1234.5, 1700.0] {
        assert!((p.eval(x) - f(x)).abs() < 1e-6, "{x}: {} vs {}", p.eval(x), f(x));
        let d = 0.3 - 2e-3 * x + 6e-6 * x * x;
        assert!((p.derivative(x) - d).abs() < 1e-8);
    }
    assert!(Poly::fit(&xs[..3], &ys[..3], 3).is_none(), "a cubic needs 4 points");
}

#[test]
fn smoothing_spline_limits_and_noise_target() {
    let xs: Vec<f64> = (0..30).map(|i| i as f64 * 20.0 + (i % 3) as f64).collect();
    let truth = |x: f64| 5.0 + 0.02 * x + 8.0 * (x / 200.0).sin();
    let y: Vec<f64> = xs.iter().map(|&x| truth(x)).collect();
    // λ → 0 interpolates the knots.
    let s = SmoothingSpline::fit(&xs, std::slice::from_ref(&y), 1e-9).unwrap();
    for (i, &x) in xs.iter().enumerate() {
        assert!((s.eval(0, x) - y[i]).abs() < 1e-6);
    }
    // λ → ∞ is the least-squares straight line.
    let line = Poly::fit(&xs, &y, 1).unwrap();
    let s = SmoothingSpline::fit(&xs, std::slice::from_ref(&y), 1e16).unwrap();
    for &x in &[0.0, 250.0, 581.0] {
        assert!((s.eval(0, x) - line.eval(x)).abs() < 1e-3, "{x}: {} vs {}", s.eval(0, x), line.eval(x));
    }
    // With noise σ = 2, fitting to the noise level gets closer to the truth than the data.
    let mut rng = Rng(99);
    let noisy: Vec<f64> = y.iter().map(|v| v + 2.0 * rng.normal()).collect();
    let s = SmoothingSpline::fit_to_noise(&xs, std::slice::from_ref(&noisy), 2.0).unwrap();
    let rss: f64 = xs.iter().zip(&noisy).map(|(&x, v)| (s.eval(0, x) - v).powi(2)).sum();
    assert!((rss / xs.len() as f64 - 4.0).abs() < 0.05, "residual RMS² {}", rss / xs.len() as f64);
    let err_fit: f64 = xs.iter().map(|&x| (s.eval(0, x) - truth(x)).powi(2)).sum::<f64>().sqrt();
    let err_data: f64 = xs.iter().zip(&noisy).map(|(&x, v)| (v - truth(x)).powi(2)).sum::<f64>().sqrt();
    eprintln!("spline: |fit − truth| {err_fit:.2} vs |data − truth| {err_data:.2} (λ = {:.3e})", s.lambda);
    assert!(err_fit < 0.7 * err_data);
    // Second derivative continuity: the spline is C² at an interior knot.
    let k = xs[10];
    let d2 = |x: f64, h: f64| (s.eval(0, x + h) - 2.0 * s.eval(0, x) + s.eval(0, x - h)) / (h * h);
    assert!((d2(k - 0.5, 0.1) - d2(k + 0.5, 0.1)).abs() < 1e-3);
}

#[test]
fn dense_solver_and_eigen() {
    let x = solve(vec![2.0, 1.0, 1.0, 3.0], vec![3.0, 5.0]).unwrap();
    assert!((x[0] - 0.8).abs() < 1e-12 && (x[1] - 1.4).abs() < 1e-12);
    assert!(solve(vec![1.0, 2.0, 2.0, 4.0], vec![1.0, 2.0]).is_none(), "singular");
    let (vals, vecs) = sym_eigen3([[4.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 1.0]]);
    let l0 = 3.5 + 0.5 * 5f64.sqrt();
    assert!((vals[0] - l0).abs() < 1e-12 && (vals[2] - 1.0).abs() < 1e-12);
    // A v = λ v
    let a = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 1.0]];
    for k in 0..3 {
        for r in 0..3 {
            let av: f64 = (0..3).map(|c| a[r][c] * vecs[k][c]).sum();
            assert!((av - vals[k] * vecs[k][r]).abs() < 1e-10);
        }
    }
}

/// Unit vectors of a section perpendicular to `axis`: u = camera x made perpendicular to the
/// axis, w = the other, towards the camera (−z).
fn section_basis(axis: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let x = [1.0 - axis[0] * axis[0], -axis[0] * axis[1], -axis[0] * axis[2]];
    let n = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
    let u = [x[0] / n, x[1] / n, x[2] / n];
    let w = [axis[1] * u[2] - axis[2] * u[1], axis[2] * u[0] - axis[0] * u[2], axis[0] * u[1] - axis[1] * u[0]];
    (u, if w[2] < 0.0 { w } else { [-w[0], -w[1], -w[2]] })
}

#[test]
fn skeleton_of_a_tilted_half_cylinder() {
    // Visible half of a cylinder r = 140 around a tilted axis; the skeleton must be the axis.
    let mut rng = Rng(5);
    let axis = {
        let a = [0.08, -1.0, 0.05];
        let n: f64 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
        [a[0] / n.sqrt(), a[1] / n.sqrt(), a[2] / n.sqrt()]
    };
    let c0 = [20.0, 0.0, 1000.0];
    let (u, w) = section_basis(axis);
    let pts: Vec<[f64; 3]> = (0..8000)
        .map(|_| {
            let t = (rng.unit() - 0.5) * 150f64.to_radians();
            let h = (rng.unit() - 0.5) * 500.0;
            let r = 140.0 + 0.5 * rng.normal();
            [0, 1, 2].map(|i| c0[i] + h * axis[i] + r * (t.sin() * u[i] + t.cos() * w[i]))
        })
        .collect();
    for fit in [FitMethod::Circle, FitMethod::Geometric, FitMethod::Conic] {
        let opts = SkeletonOptions { fit, ..Default::default() };
        let sk = fit_skeleton(&pts, &opts).unwrap();
        let dot: f64 = (0..3).map(|i| sk.axis[i] * axis[i]).sum();
        assert!(dot > 0.9999, "{fit:?}: axis {:?}", sk.axis);
        let mut worst = 0.0f64;
        for h in [-200.0, -100.0, 0.0, 100.0, 200.0] {
            let p = sk.at_height(h);
            // distance from the true axis line
            let d = [p[0] - c0[0], p[1] - c0[1], p[2] - c0[2]];
            let along: f64 = (0..3).map(|i| d[i] * axis[i]).sum();
            let perp: f64 = (0..3).map(|i| (d[i] - along * axis[i]).powi(2)).sum::<f64>().sqrt();
            worst = worst.max(perp);
        }
        eprintln!("{fit:?}: skeleton within {worst:.2} mm of the axis, radius {:.2}", sk.radius_mm);
        assert!(worst < 1.5, "{fit:?}: {worst}");
        assert!((sk.radius_mm - 140.0).abs() < 1.5);
    }
    // Too few points fails with a reason, not a panic.
    assert!(fit_skeleton(&pts[..30], &SkeletonOptions::default()).is_err());
}

#[test]
fn poses_follow_design_definitions() {
    // Cut points on a horizontal circle of radius 100 around the y axis: a points to the axis,
    // o along the circle toward the next point, n = a × o = ±y; the last copies the previous.
    let cut: Vec<[f64; 3]> = (0..5)
        .map(|i| {
            let t = i as f64 * 0.1;
            [100.0 * t.sin(), 50.0, 1000.0 - 100.0 * t.cos()]
        })
        .collect();
    let poses = poses_with(&cut, |p| [0.0, p[1], 1000.0]);
    assert_eq!(poses.len(), 5);
    for (i, p) in poses.iter().enumerate().take(4) {
        let t = i as f64 * 0.1;
        let a = [-t.sin(), 0.0, t.cos()];
        for k in 0..3 {
            assert!((p.a[k] - a[k]).abs() < 1e-12);
        }
        let dot: f64 = (0..3).map(|k| p.a[k] * p.o[k]).sum();
        assert!(dot.abs() < 1e-12, "o ⟂ a");
        assert!(p.o[0] > 0.0, "o points toward the next cut point");
        assert!((p.n[1].abs() - 1.0).abs() < 1e-12);
    }
    assert_eq!(poses[4].a, poses[3].a);
    assert_eq!(poses[4].position, cut[4]);
    assert!(poses_with(&cut[..1], |p| p).is_empty());
}

/// A trunk cloud seen from the camera (−z) over `arc_deg` of its section: semi-axes `ax` ×
/// `az` (along camera x and depth), tapering by 4 % per metre, axis tilted, 1 mm lateral and
/// 3 mm depth noise, 6000 points over 500 mm of height. Returns the points and the true axis
/// (point at height 0, unit direction).
fn trunk_cloud(rng: &mut Rng, arc_deg: f64, ax: f64, az: f64) -> (Vec<[f64; 3]>, [f64; 3], [f64; 3]) {
    let axis = {
        let a = [0.06f64, -1.0, 0.04];
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        [a[0] / n, a[1] / n, a[2] / n]
    };
    let c0 = [30.0, 20.0, 1100.0];
    let (u, w) = section_basis(axis);
    let pts = (0..6000)
        .map(|_| {
            let t = (rng.unit() - 0.5) * arc_deg.to_radians();
            let h = (rng.unit() - 0.5) * 500.0;
            let s = 1.0 - 0.04 * h / 1000.0;
            let p = [0, 1, 2].map(|i| c0[i] + h * axis[i] + s * (ax * t.sin() * u[i] + az * t.cos() * w[i]));
            [p[0] + rng.normal(), p[1], p[2] + 3.0 * rng.normal()]
        })
        .collect();
    (pts, c0, axis)
}

/// Distance of the skeleton from the true axis at heights −150 … 150 mm: (mean depth offset,
/// largest distance).
fn skeleton_error(sk: &tapvision::geometry::skeleton::Skeleton, c0: [f64; 3], axis: [f64; 3]) -> (f64, f64) {
    let (mut dz, mut worst) = (0.0, 0.0f64);
    let hs = [-150.0, -75.0, 0.0, 75.0, 150.0];
    for h in hs {
        let q = [0, 1, 2].map(|i| c0[i] + h * axis[i]);
        let p = sk.at_height(sk.height_of(q));
        let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        let along: f64 = (0..3).map(|i| d[i] * axis[i]).sum();
        let perp = [0, 1, 2].map(|i| d[i] - along * axis[i]);
        dz += perp[2] / hs.len() as f64;
        worst = worst.max((perp[0] * perp[0] + perp[1] * perp[1] + perp[2] * perp[2]).sqrt());
    }
    (dz, worst)
}

#[test]
fn default_skeleton_holds_on_full_and_partial_arcs() {
    // Round (150 mm) and elliptic (150 × 130 mm) trunks over 360° down to 120° of arc, ten clouds
    // each with ToF-like noise (1 mm lateral, 3 mm in depth): the worst distance of the skeleton
    // from the axis and the mean depth offset, for the default and for the per-slice fits.
    let methods = [FitMethod::Cylinder, FitMethod::Ellipse, FitMethod::Geometric, FitMethod::Conic];
    for (ax, az) in [(150.0, 150.0), (150.0, 130.0)] {
        for arc_deg in [360.0, 180.0, 150.0, 120.0] {
            let mut rng = Rng(77 + arc_deg as u64 + az as u64);
            let mut stats = [(0.0f64, 0.0f64); 4];
            for _ in 0..10 {
                let (pts, c0, axis) = trunk_cloud(&mut rng, arc_deg, ax, az);
                for (m, st) in methods.iter().zip(stats.iter_mut()) {
                    let (dz, w) = fit_skeleton(&pts, &SkeletonOptions { fit: *m, ..Default::default() })
                        .map(|sk| skeleton_error(&sk, c0, axis))
                        .unwrap_or((f64::NAN, f64::INFINITY));
                    st.0 += dz / 10.0;
                    st.1 = st.1.max(w);
                }
            }
            let line: Vec<String> =
                methods.iter().zip(&stats).map(|(m, (b, w))| format!("{m:?} {b:+.2}/{w:.2}")).collect();
            let tag = format!("{ax}×{az} mm, {arc_deg}° of arc (depth offset/worst, mm): {}", line.join(", "));
            eprintln!("{tag}");
            // The default is never worse than the other ellipse models (per slice, algebraic),
            // holds within 3.5 mm from 150° of arc up, and within 10 mm at 120°, where a circle
            // is 33 mm off on the elliptic trunk; on the round trunk it holds within 1 mm over
            // every arc, as the geometric circle does (the shape it keeps when the ellipse's
            // extra parameters do not pay).
            let (cyl, ell, conic) = (stats[0].1, stats[1].1, stats[3].1);
            assert!(cyl <= ell + 0.2 && cyl <= conic + 0.2, "{tag}");
            assert!(cyl < if arc_deg >= 150.0 { 3.5 } else { 10.0 }, "{tag}");
            if az == ax {
                assert!(cyl < 1.0 && stats[0].0.abs() < 0.5, "{tag}");
            }
            if az < ax && arc_deg < 360.0 {
                assert!(stats[2].1 > 3.0 * cyl, "{tag}");
            }
        }
    }
}

#[test]
fn default_skeleton_ignores_a_few_points_off_the_trunk() {
    // 2 % of the cloud 30-80 mm outside a round trunk's surface (the clusters of background
    // and flying pixels a radius filter keeps), over 180° and 150° of arc: the shared shape is
    // fitted to the points near the surface, so the skeleton holds as on a clean cloud.
    for arc_deg in [180.0, 150.0] {
        let mut rng = Rng(5 + arc_deg as u64);
        let mut worst = 0.0f64;
        for _ in 0..5 {
            let (mut pts, c0, axis) = trunk_cloud(&mut rng, arc_deg, 150.0, 150.0);
            let (u, w) = section_basis(axis);
            for _ in 0..pts.len() / 50 {
                let t = (rng.unit() - 0.5) * f64::to_radians(arc_deg);
                let h = (rng.unit() - 0.5) * 500.0;
                let r = 150.0 + 30.0 + 50.0 * rng.unit();
                pts.push([0, 1, 2].map(|i| c0[i] + h * axis[i] + r * (t.sin() * u[i] + t.cos() * w[i])));
            }
            let sk = fit_skeleton(&pts, &SkeletonOptions::default()).expect("a skeleton");
            worst = worst.max(skeleton_error(&sk, c0, axis).1);
        }
        eprintln!("{arc_deg}° of arc, 2 % outliers: worst distance from the axis {worst:.2} mm");
        assert!(worst < 1.0, "{arc_deg}°: {worst:.2} mm");
    }
}
