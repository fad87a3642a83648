//! `tapvision gallery` draws a contact sheet of a small synthetic data set.
use tapvision::synth::{write_dataset, Family, SceneRanges, StyleSet, SynthOptions};

#[test]
fn gallery_of_two_frames() {
    let dir = std::env::temp_dir().join(format!("tapvision-gallery-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = SynthOptions {
        out: dir.clone(),
        count: 2,
        seed: 9,
        train_fraction: 0.5,
        color_size: (240, 135),
        lighting: None,
        age: None,
        ranges: SceneRanges::default(),
        progress: false,
        registered: false,
    };
    write_dataset(&opts).unwrap();
    let out = dir.join("gallery.png");
    tapvision::cli::gallery::run(tapvision::cli::gallery::Args {
        data: vec![dir.clone()],
        count: 2,
        cols: 2,
        tile: 240,
        out: out.clone(),
        plain: false,
    })
    .unwrap();
    let img = image::open(&out).unwrap().to_rgb8();
    // Two tiles side by side: 240 colour + 4 + 163 depth (424 → 135 rows) + 6 gap each.
    assert_eq!(img.height(), 135 + 6);
    assert!(img.width() > 2 * (240 + 100));
    // The labels are drawn: the trunk outline (drawn in the full class colour) shows.
    assert!(img.pixels().filter(|p| p.0 == tapvision::draw::class_color(1)).count() > 100, "trunk outline not drawn");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plain_style_sheet_of_two_data_sets() {
    let root = std::env::temp_dir().join(format!("tapvision-gallery-plain-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let mut dirs = Vec::new();
    for (name, styles) in [("classic", StyleSet::CLASSIC), ("bark", StyleSet::of(&[Family::Bark]))] {
        let dir = root.join(name);
        let opts = SynthOptions {
            out: dir.clone(),
            count: 1,
            seed: 5,
            train_fraction: 1.0,
            color_size: (160, 90),
            lighting: None,
            age: None,
            ranges: SceneRanges { styles, ..SceneRanges::default() },
            progress: false,
            registered: false,
        };
        write_dataset(&opts).unwrap();
        dirs.push(dir);
    }
    let out = root.join("sheet.jpg");
    tapvision::cli::gallery::run(tapvision::cli::gallery::Args {
        data: dirs,
        count: 1,
        cols: 2,
        tile: 160,
        out: out.clone(),
        plain: true,
    })
    .unwrap();
    let img = image::open(&out).unwrap().to_rgb8();
    // Two colour tiles, no depth: 2 × (160 + 6) wide, 90 + 6 high.
    assert_eq!(img.dimensions(), (2 * 166, 96));
    let _ = std::fs::remove_dir_all(&root);
}
