//! Style families of `tapvision synth` (docs/synth-eval.md, "Style families"): `classic` is
//! byte-identical to the output before the families existed; each style set is reproducible from
//! the seed; each family changes what it should and nothing else.
use std::collections::BTreeMap;
use std::path::PathBuf;
use tapvision::geometry::Rig;
use tapvision::synth::render::{BIT_END, BIT_START, BIT_TAPPED, BIT_TRUNK};
use tapvision::synth::{
    render_frame, write_dataset, Family, Frame, Lighting, SceneRanges, Style, StyleSet, SynthOptions,
};

#[path = "common/dataset_files.rs"]
mod dataset_files;
use dataset_files::files;

fn tmp(name: &str) -> PathBuf {
    dataset_files::tmp("styles", name)
}

/// FNV-1a 64 over (name, bytes) of every file but the manifest (which gained a `styles` key).
fn hash(files: &BTreeMap<String, Vec<u8>>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (k, v) in files {
        if k == "manifest.json" {
            continue;
        }
        for b in k.as_bytes().iter().chain([0u8].iter()).chain(v.iter()) {
            h = (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

fn opts(out: PathBuf, seed: u64, ranges: SceneRanges) -> SynthOptions {
    SynthOptions {
        out,
        count: 2,
        seed,
        train_fraction: 0.5,
        color_size: (320, 180),
        lighting: None,
        age: None,
        ranges,
        progress: false,
        registered: false,
    }
}

/// The hash of [`hash`] for seed 2024 before the style families existed (commit c4050d0): `classic` must keep it.
const CLASSIC_HASH: u64 = 0x2ea0_2c03_a92a_e7d4;

#[test]
fn classic_keeps_the_pre_style_bytes() {
    let d = tmp("classic2");
    let ranges = SceneRanges { styles: StyleSet::parse("classic").unwrap(), ..SceneRanges::default() };
    write_dataset(&opts(d.clone(), 2024, ranges)).unwrap();
    let f = files(&d);
    assert_eq!(hash(&f), CLASSIC_HASH, "classic output changed");
    let m: serde_json::Value = serde_json::from_slice(&f["manifest.json"]).unwrap();
    assert_eq!(m["styles"], "classic");
    let t: serde_json::Value = serde_json::from_slice(&f["frames/000000/truth.json"]).unwrap();
    assert!(t.get("style").is_none(), "classic truth.json has no style key");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn style_sets_are_reproducible_from_the_seed() {
    for (name, set) in [("all", StyleSet::ALL), ("bb", StyleSet::parse("bark,background").unwrap())] {
        let (a, b, c) = (tmp(&format!("{name}-a")), tmp(&format!("{name}-b")), tmp(&format!("{name}-c")));
        let ranges = SceneRanges { styles: set, ..SceneRanges::default() };
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        one.install(|| write_dataset(&opts(a.clone(), 42, ranges.clone()))).unwrap();
        write_dataset(&opts(b.clone(), 42, ranges.clone())).unwrap();
        write_dataset(&opts(c.clone(), 43, ranges)).unwrap();
        let (fa, fb, fc) = (files(&a), files(&b), files(&c));
        assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
        for (k, v) in &fa {
            assert!(v == &fb[k], "{name}: {k} differs for the same seed");
        }
        for f in ["frames/000000/color.png", "frames/000001/color.png", "frames/000000/truth.json"] {
            assert_ne!(fa[f], fc[f], "{name}: {f} is the same for seeds 42 and 43");
        }
        let m: serde_json::Value = serde_json::from_slice(&fa["manifest.json"]).unwrap();
        assert_eq!(m["styles"], set.label());
        let t: serde_json::Value = serde_json::from_slice(&fa["frames/000000/truth.json"]).unwrap();
        assert!(t["style"]["bark"]["kind"].is_string(), "truth.json records the drawn style");
        assert_eq!(m["frames"][0]["style"], t["style"], "manifest and truth agree");
        if set != StyleSet::ALL {
            assert!(t["style"].get("camera").is_none(), "only the listed families are drawn");
        }
        for d in [a, b, c] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

#[test]
fn styles_option_parses_and_names_the_valid_ones() {
    assert_eq!(StyleSet::parse("all").unwrap(), StyleSet::ALL);
    assert_eq!(StyleSet::parse("classic").unwrap(), StyleSet::CLASSIC);
    let s = StyleSet::parse("bark, Background").unwrap();
    assert_eq!(s, StyleSet::of(&[Family::Bark, Family::Background]));
    assert_eq!(s.label(), "bark,background");
    let e = StyleSet::parse("bark,forest").unwrap_err().to_string();
    assert!(!e.contains('\n') && e.contains("\"forest\""), "{e}");
    for f in Family::ALL {
        assert!(e.contains(f.name()), "{e} lacks {}", f.name());
        assert_eq!(StyleSet::parse(f.name()).unwrap().families(), vec![f]);
    }
}

#[test]
fn a_familys_choice_does_not_depend_on_the_others() {
    for seed in [1u64, 99, 12345] {
        let all = serde_json::to_value(Style::draw(seed, StyleSet::ALL, Lighting::Sunny)).unwrap();
        for f in Family::ALL {
            let one = serde_json::to_value(Style::draw(seed, StyleSet::of(&[f]), Lighting::Sunny)).unwrap();
            assert_eq!(one[f.name()], all[f.name()], "{}", f.name());
            assert_eq!(one.as_object().unwrap().len(), 1);
        }
    }
}

fn rig() -> Rig {
    Rig::kinect_v2().with_color_size(320, 180)
}

fn frame(seed: u64, set: StyleSet, lighting: Option<Lighting>) -> Frame {
    render_frame(seed, &rig(), &SceneRanges { styles: set, ..SceneRanges::default() }, lighting, None)
}

/// Mean absolute colour difference over the pixels where `keep(i)`, and how many there are.
fn mean_diff(a: &Frame, b: &Frame, keep: impl Fn(usize) -> bool) -> (f64, usize) {
    let (ca, cb) = (a.rendered.color.as_raw(), b.rendered.color.as_raw());
    let (mut sum, mut n) = (0u64, 0usize);
    for i in 0..a.rendered.classes.len() {
        if keep(i) {
            n += 1;
            sum += (0..3).map(|j| (ca[3 * i + j] as i64 - cb[3 * i + j] as i64).unsigned_abs()).sum::<u64>();
        }
    }
    (sum as f64 / (3 * n.max(1)) as f64, n)
}

const SEEDS: [u64; 3] = [11, 12, 13];

#[test]
fn appearance_families_keep_truth_labels_and_depth() {
    for f in [Family::Bark, Family::Marks, Family::Light, Family::Camera] {
        for seed in SEEDS {
            let (c, s) = (frame(seed, StyleSet::CLASSIC, None), frame(seed, StyleSet::of(&[f]), None));
            let tag = format!("{} seed {seed}", f.name());
            assert!(c.truth == s.truth, "{tag}: truth changed");
            assert!(c.rendered.classes == s.rendered.classes, "{tag}: labels changed");
            assert!(c.polygons == s.polygons, "{tag}: label polygons changed");
            assert!(c.rendered.depth.as_raw() == s.rendered.depth.as_raw(), "{tag}: depth changed");
            assert!(c.rendered.color.as_raw() != s.rendered.color.as_raw(), "{tag}: colour unchanged");
        }
    }
}

#[test]
fn bark_changes_the_bark() {
    for seed in SEEDS {
        let (c, s) = (frame(seed, StyleSet::CLASSIC, None), frame(seed, StyleSet::of(&[Family::Bark]), None));
        let (d, n) = mean_diff(&c, &s, |i| c.rendered.classes[i] == BIT_TRUNK);
        assert!(n > 1000 && d > 3.0, "seed {seed}: bark pixels differ by {d:.2} on {n}");
    }
}

#[test]
fn marks_change_only_the_marks() {
    let mut changed = 0;
    for seed in SEEDS {
        let (c, s) = (frame(seed, StyleSet::CLASSIC, None), frame(seed, StyleSet::of(&[Family::Marks]), None));
        let marks = |i: usize| c.rendered.classes[i] & (BIT_START | BIT_END) != 0;
        // Outside the marks and their 1-px rim (silhouette pixels there average sub-pixel rays
        // that may hit a mark) nothing changes.
        let w = c.rendered.color.width() as i64;
        let n_px = c.rendered.classes.len() as i64;
        let near = |i: usize| {
            let i = i as i64;
            [-w - 1, -w, -w + 1, -1, 0, 1, w - 1, w, w + 1]
                .iter()
                .any(|o| (0..n_px).contains(&(i + o)) && marks((i + o) as usize))
        };
        let (outside, _) = mean_diff(&c, &s, |i| !near(i));
        assert_eq!(outside, 0.0, "seed {seed}: pixels away from the marks changed");
        let (inside, n) = mean_diff(&c, &s, marks);
        assert!(n > 20, "seed {seed}: marks of {n} px");
        changed += (inside > 5.0) as usize;
    }
    assert!(changed >= 2, "marks changed in {changed} of {} frames", SEEDS.len());
}

#[test]
fn light_and_camera_change_the_whole_image() {
    for f in [Family::Light, Family::Camera] {
        for seed in SEEDS {
            let (c, s) = (frame(seed, StyleSet::CLASSIC, None), frame(seed, StyleSet::of(&[f]), None));
            let (d, _) = mean_diff(&c, &s, |_| true);
            assert!(d > 1.5, "{} seed {seed}: mean difference {d:.2}", f.name());
        }
    }
}

#[test]
fn panel_changes_the_panel_and_adds_at_most_an_occluding_cup() {
    for seed in SEEDS {
        let (c, s) = (frame(seed, StyleSet::CLASSIC, None), frame(seed, StyleSet::of(&[Family::Panel]), None));
        assert!(c.truth == s.truth, "seed {seed}: truth changed");
        let (cc, sc) = (&c.rendered.classes, &s.rendered.classes);
        for bit in [BIT_TAPPED, BIT_START, BIT_END] {
            assert!(cc.iter().zip(sc).all(|(a, b)| a & bit == b & bit), "seed {seed}: class bit {bit} changed");
        }
        // The cup hides trunk pixels (it is not labelled); it never adds trunk.
        assert!(cc.iter().zip(sc).all(|(a, b)| b & BIT_TRUNK == 0 || a & BIT_TRUNK != 0), "seed {seed}");
        let (d, n) = mean_diff(&c, &s, |i| cc[i] & BIT_TAPPED != 0);
        assert!(n > 200 && d > 3.0, "seed {seed}: tapped pixels differ by {d:.2} on {n}");
    }
}

#[test]
fn background_changes_the_background_not_the_panel() {
    let mut changed = 0;
    for seed in [11u64, 12, 13, 14] {
        // Cloudy: no hard shadows, so neighbours removed or added cannot change the panel's light.
        let cl = Some(Lighting::Cloudy);
        let (c, s) = (frame(seed, StyleSet::CLASSIC, cl), frame(seed, StyleSet::of(&[Family::Background]), cl));
        assert!(c.truth == s.truth, "seed {seed}: truth changed");
        let (cc, sc) = (&c.rendered.classes, &s.rendered.classes);
        for bit in [BIT_TAPPED, BIT_START, BIT_END] {
            assert!(cc.iter().zip(sc).all(|(a, b)| a & bit == b & bit), "seed {seed}: class bit {bit} changed");
        }
        let (tapped, _) = mean_diff(&c, &s, |i| cc[i] & BIT_TAPPED != 0);
        assert_eq!(tapped, 0.0, "seed {seed}: the tapped area's colour changed");
        let (bg, n) = mean_diff(&c, &s, |i| cc[i] == 0 && sc[i] == 0);
        changed += (n > 1000 && bg > 5.0) as usize;
    }
    assert!(changed >= 2, "background changed in {changed} of 4 frames");
}

#[test]
fn geometry_changes_the_trunk_and_the_truth_follows() {
    for seed in SEEDS {
        let s = frame(seed, StyleSet::of(&[Family::Geometry]), None);
        let g = s.scene.style.geometry.clone().unwrap();
        let t = &s.truth.trunk;
        assert!((t.lean_deg - g.lean_deg).abs() < 1e-6, "lean {} vs {}", t.lean_deg, g.lean_deg);
        let sec = &t.profile[0];
        assert!((sec.semi_axes_mm[1] / sec.semi_axes_mm[0] - g.ratio).abs() < 1e-9);
        assert!((80.0..=180.0).contains(&g.radius_mm));
        let c = frame(seed, StyleSet::CLASSIC, None);
        assert!(c.truth != s.truth, "seed {seed}: geometry left the truth as it was");
        // Every class is still labelled (tests/synth_truth.rs checks labels against truth).
        assert_eq!(s.polygons.iter().map(|p| p.class_id).collect::<Vec<_>>(), vec![0, 1, 2, 3]);
    }
}
