//! The same seed gives byte-identical files whatever the number of threads; different seeds
//! give different frames.
use std::path::PathBuf;
use tapvision::synth::{write_dataset, SceneRanges, SynthOptions};

#[path = "common/dataset_files.rs"]
mod dataset_files;
use dataset_files::files;

fn tmp(name: &str) -> PathBuf {
    dataset_files::tmp("synth", name)
}

fn opts(out: PathBuf, seed: u64) -> SynthOptions {
    SynthOptions {
        out,
        count: 3,
        seed,
        train_fraction: 0.67,
        color_size: (192, 108),
        lighting: None,
        age: None,
        ranges: SceneRanges::default(),
        progress: false,
        registered: false,
    }
}

#[test]
fn same_seed_same_bytes_any_thread_count() {
    let (a, b, c) = (tmp("a"), tmp("b"), tmp("c"));
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    one.install(|| write_dataset(&opts(a.clone(), 42))).unwrap();
    let three = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
    three.install(|| write_dataset(&opts(b.clone(), 42))).unwrap();
    write_dataset(&opts(c.clone(), 43)).unwrap();
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    // 3 frames × (5 per-frame files + image + label) + data.yaml + manifest + 2 COCO files.
    assert_eq!(fa.len(), 3 * 7 + 4, "{:?}", fa.keys().collect::<Vec<_>>());
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(v == &fb[k], "{k} differs between 1 and 3 threads");
    }
    for f in
        ["frames/000000/color.png", "frames/000000/depth.png", "frames/000000/truth.json", "frames/000001/labels.txt"]
    {
        assert_ne!(fa[f], fc[f], "{f} is the same for seeds 42 and 43");
    }
    assert_eq!(fa["data.yaml"], fc["data.yaml"]);
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}
