//! Truth consistency: labels agree with the rendered trunk and panel in the depth image, truth
//! points land on depth pixels whose depth matches within the noise model, truth poses satisfy
//! docs/design.md §5's definitions.
use glam::DVec3;
use tapvision::detect::labels::rasterize;
use tapvision::geometry::Rig;
use tapvision::synth::contour::LABEL_CONVENTION;
use tapvision::synth::render::tof_sigma_mm;
use tapvision::synth::{class_mask, frame_seed, render_frame, Frame, Lighting, SceneRanges, StyleSet};

fn frames() -> Vec<Frame> {
    let rig = Rig::kinect_v2().with_color_size(480, 270);
    let mut out = Vec::new();
    for (i, l) in [Lighting::Sunny, Lighting::Cloudy, Lighting::Night].into_iter().enumerate() {
        for age in [1u32, 3] {
            out.push(render_frame(
                frame_seed(7, (i * 10 + age as usize) as u64),
                &rig,
                &SceneRanges::default(),
                Some(l),
                Some(age),
            ));
        }
    }
    // Every style family on: `geometry` changes the trunk's section and lean (up to 15°), the
    // backdrop, cup and near trunks add surfaces; the truth must follow.
    let styled = SceneRanges { styles: StyleSet::ALL, ..SceneRanges::default() };
    for k in 0..4u64 {
        out.push(render_frame(frame_seed(8, k), &rig, &styled, None, None));
    }
    out
}

fn v(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

#[test]
fn truth_poses_follow_design_5() {
    for f in frames() {
        let t = &f.truth;
        let (c0, ax) = (v(t.trunk.axis_point), v(t.trunk.axis));
        assert!((ax.length() - 1.0).abs() < 1e-9 && ax.y < 0.0, "axis must be unit and point up the image");
        assert!(t.poses.len() >= 10, "only {} cut points", t.poses.len());
        for (i, p) in t.poses.iter().enumerate() {
            let (pos, a, o, n) = (v(p.position), v(p.a), v(p.o), v(p.n));
            for (name, u) in [("a", a), ("o", o), ("n", n)] {
                assert!((u.length() - 1.0).abs() < 1e-9, "{name} not unit");
            }
            assert!(a.dot(o).abs() < 1e-9 && a.dot(n).abs() < 1e-9 && o.dot(n).abs() < 1e-9, "not orthogonal");
            assert!((a.cross(o) - n).length() < 1e-9, "n != a × o");
            if i + 1 < t.poses.len() {
                // a points to the axis point at the same height.
                let g = c0 + ax * (pos - c0).dot(ax);
                assert!(((g - pos).normalize() - a).length() < 1e-9, "a does not point to the axis");
                let next = v(t.poses[i + 1].position);
                let d = next - pos;
                // o: toward the next point, ⟂ a.
                assert!(((d - a * d.dot(a)).normalize() - o).length() < 1e-9, "o is not the ⟂ part of the chord");
                assert!(d.length() <= 10.0 + 1e-6 && d.length() > 9.0, "cut spacing {}", d.length());
            } else {
                assert_eq!(p.a, t.poses[i - 1].a, "last point takes the previous orientation");
            }
        }
        // New line = current moved 2 mm down the trunk (heights along the axis) at A and B.
        let l = &t.tapping_line;
        let h = |p: [f64; 3]| (v(p) - c0).dot(ax);
        for (c, n) in [(l.current_3d[0], l.new_3d[0]), (*l.current_3d.last().unwrap(), *l.new_3d.last().unwrap())] {
            assert!((h(c) - h(n) - 2.0).abs() < 0.01, "shift {}", h(c) - h(n));
        }
        // The line rises from A to B at 25–35°, and A is the image-right end.
        assert!(h(*l.new_3d.last().unwrap()) > h(l.new_3d[0]) + 50.0);
        assert!((25.0..=35.0).contains(&l.slope_deg));
        assert!(t.start_area.px[0] > t.end_area.px[0]);
        assert_eq!(l.new_frames.len(), l.new_3d.len());
    }
}

#[test]
fn truth_lines_land_on_matching_depth() {
    for f in frames() {
        let rig = &f.rig;
        let depth = &f.rendered.depth;
        let t = &f.truth;
        let (mut valid, mut good, mut total) = (0, 0, 0);
        for p in t.tapping_line.new_3d.iter().chain(&t.tapping_line.current_3d).step_by(3) {
            let Some([u, vv]) = rig.depth.pinhole.project(*p) else { continue };
            let (ui, vi) = (u.round() as i64, vv.round() as i64);
            if ui < 0 || vi < 0 || ui >= depth.width() as i64 || vi >= depth.height() as i64 {
                continue;
            }
            total += 1;
            let z = depth.get_pixel(ui as u32, vi as u32).0[0] as f64 * rig.depth.depth_unit_mm;
            if z == 0.0 {
                continue;
            }
            valid += 1;
            // Half a pixel of projection offset on a surface inclined up to ~60° to the ray
            // changes z by ≲ 3 mm at these distances; plus 4σ of the noise model and rounding.
            if (z - p[2]).abs() <= 4.0 * tof_sigma_mm(p[2], 0.5) + 3.5 {
                good += 1;
            }
        }
        let tag = format!("seed {} {:?}", t.scene.seed, t.scene.lighting);
        assert!(total > 100, "{tag}: line not in the depth image");
        assert!(valid as f64 >= 0.7 * total as f64, "{tag}: {valid}/{total} line pixels have depth");
        assert!(good as f64 >= 0.9 * valid as f64, "{tag}: only {good}/{valid} within the noise model");
    }
}

#[test]
fn label_polygons_match_render_and_depth() {
    for f in frames() {
        let (w, h) = f.rendered.color.dimensions();
        let t = &f.truth;
        let tag = format!("seed {} {:?}", t.scene.seed, t.scene.lighting);
        let classes: Vec<u32> = f.polygons.iter().map(|p| p.class_id).collect();
        let areas: Vec<u64> = (0..4).map(|c| class_mask(&f.rendered, c).area()).collect();
        eprintln!("{tag}: rendered class areas {areas:?}, distance {:.0} mm", t.scene.camera_distance_mm);
        assert_eq!(classes, vec![0, 1, 2, 3], "{tag}: every class labelled once");
        for p in &f.polygons {
            let m = rasterize(&p.points, w, h, LABEL_CONVENTION);
            let iou = m.iou(&class_mask(&f.rendered, p.class_id));
            assert!(iou > 0.9, "{tag}: class {} polygon IoU {iou:.3} with its rendered mask", p.class_id);
        }
        // Depth pixels registered into the trunk polygon are on the trunk: distance to the
        // axis within the profile's semi-axes (±12 mm for noise and flying pixels at the rim).
        let trunk = rasterize(&f.polygons[1].points, w, h, LABEL_CONVENTION);
        let tapped = rasterize(&f.polygons[0].points, w, h, LABEL_CONVENTION);
        let (c0, ax) = (v(t.trunk.axis_point), v(t.trunk.axis));
        let rmin = t.trunk.profile.iter().map(|s| s.semi_axes_mm[1]).fold(f64::MAX, f64::min);
        let rmax = t.trunk.profile.iter().map(|s| s.semi_axes_mm[0]).fold(0.0, f64::max);
        let rig = &f.rig;
        let (mut on, mut n, mut tap_on, mut tap_n) = (0, 0, 0, 0);
        for (u, vv, px) in f.rendered.depth.enumerate_pixels() {
            let z = px.0[0] as f64;
            if z == 0.0 {
                continue;
            }
            let p = rig.depth.pinhole.unproject(u as f64, vv as f64, z);
            let Some([cu, cv]) = rig.color.project(rig.depth_to_color.apply(p)) else { continue };
            let (cu, cv) = (cu.round() as i64, cv.round() as i64);
            if cu < 0 || cv < 0 || cu >= w as i64 || cv >= h as i64 || !trunk.get(cu as u32, cv as u32) {
                continue;
            }
            let q = v(p) - c0;
            let r = (q - ax * q.dot(ax)).length();
            // A backdrop or trunk close behind (background style family) has depth where the
            // colour camera, 52 mm to the side, still sees the trunk's rim (registration
            // parallax): points well behind the axis are that background, not a label error.
            let behind = p[2] - (c0 + ax * q.dot(ax)).z;
            if f.scene.style.background.is_some() && behind > rmax + 30.0 {
                continue;
            }
            let ok = r > rmin * 0.97 - 12.0 && r < rmax + 12.0;
            n += 1;
            on += ok as usize;
            if tapped.get(cu as u32, cv as u32) {
                tap_n += 1;
                tap_on += ok as usize;
            }
        }
        assert!(n > 500, "{tag}: {n} trunk depth pixels");
        assert!(on as f64 >= 0.9 * n as f64, "{tag}: {on}/{n} trunk-label depth points on the trunk");
        assert!(tap_n > 30 && tap_on as f64 >= 0.93 * tap_n as f64, "{tag}: tapped {tap_on}/{tap_n}");
        // The tapped area's lower boundary is the current line: just above it is inside the
        // label, a few pixels below is not.
        let (mut above, mut below, mut m) = (0, 0, 0);
        for q in t.tapping_line.current_px.iter().step_by(4) {
            let (x, y) = (q[0].round() as i64, q[1].round() as i64);
            if x < 2 || y < 5 || x >= w as i64 - 2 || y >= h as i64 - 5 {
                continue;
            }
            m += 1;
            above += tapped.get(x as u32, (y - 2) as u32) as usize;
            below += !tapped.get(x as u32, (y + 2) as u32) as usize;
        }
        assert!(m > 20, "{tag}: line inside the image");
        assert!(
            above as f64 >= 0.85 * m as f64 && below as f64 >= 0.85 * m as f64,
            "{tag}: above {above}/{m}, below {below}/{m}"
        );
    }
}
