//! Rendered frames that the pose pipeline once failed with their true masks, re-rendered from
//! their data set's seed and frame index (`synth::frame_seed`), run through `tapvision pose` as a
//! user runs it, and scored as `tapvision eval` scores them (docs/design.md §6: a frame succeeds
//! when its mean errors are ≤ 2 mm per axis and ≤ 4° per vector). Each entry says what went wrong.
use std::process::Command;
use tapvision::eval::pose::evaluate_sample;
use tapvision::geometry::Rig;
use tapvision::synth::{frame_seed, render_frame, SceneRanges};

struct Once {
    /// `tapvision synth --seed` of the set, and the frame's index in it.
    set_seed: u64,
    index: u64,
    size: (u32, u32),
    what_went_wrong: &'static str,
}

const FRAMES: &[Once] = &[
    Once {
        set_seed: 6102,
        index: 13,
        size: (640, 360),
        what_went_wrong: "elliptic trunk 1.35 m away: two background points in the lowest slice (41 \
                          points) pulled that slice's own centre, stayed in the cylinder fit, and turned \
                          the shared ellipse's long axis towards the camera (radius 139 mm for 112): a off \
                          by 9.9°",
    },
    Once { set_seed: 6104, index: 4, size: (640, 360), what_went_wrong: "the same: radius 193 mm for 104" },
    Once { set_seed: 6104, index: 15, size: (640, 360), what_went_wrong: "the same: radius 207 mm for 118" },
];

#[test]
fn frames_that_once_failed_are_solved() {
    let mut failed = Vec::new();
    for f in FRAMES {
        // `tapvision synth --styles classic --size WxH` (the default distances), frame f.index
        let rig = Rig::kinect_v2().with_color_size(f.size.0, f.size.1);
        let frame = render_frame(frame_seed(f.set_seed, f.index), &rig, &SceneRanges::default(), None, None);
        let root =
            std::env::temp_dir().join(format!("tapvision-solved-{}-{}-{}", f.set_seed, f.index, std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let dir = root.join("frame");
        tapvision::synth::dataset::write_frame_files(&frame, &dir).unwrap();
        let out = root.join("out");
        let st = Command::new(env!("CARGO_BIN_EXE_tapvision"))
            .args(["pose", "--frames"])
            .arg(&dir)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        let poses = tapvision::eval::io::load_poses(&out.join("frame").join("poses.json")).unwrap();
        let r = evaluate_sample("frame", &frame.truth, Some(&poses));
        eprintln!(
            "set {} frame {}: success {}, mean |dx| |dy| |dz| a o n = {:?}",
            f.set_seed,
            f.index,
            r.success,
            r.mean_err.map(|v| (v * 100.0).round() / 100.0)
        );
        if !r.success {
            failed.push(format!("set {} frame {} ({}): {:?}", f.set_seed, f.index, f.what_went_wrong, r.mean_err));
        }
        let _ = std::fs::remove_dir_all(&root);
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
