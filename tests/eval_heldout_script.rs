//! scripts/eval-heldout.sh end to end on a tiny set: a model that solves no frame (the random
//! weights of the rubber fixture) still gets both tables printed, and the script succeeds: pose and
//! eval report failed frames with exit status 2, which the script takes as a result.
use std::path::PathBuf;
use std::process::Command;

#[test]
fn failing_frames_are_counted_not_fatal() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("tapvision-eval-heldout-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new("bash")
        .arg(repo.join("scripts/eval-heldout.sh"))
        .arg(repo.join("tests/fixtures/nn/rubber_nc4.safetensors"))
        .arg(&out)
        .env("TAPVISION", env!("CARGO_BIN_EXE_tapvision"))
        .env("COUNT", "2")
        .env("SIZE", "320x192")
        .env("SEED", "7")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "status {:?}\n{stdout}\n{stderr}", run.status);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("poses/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["frames"], 2, "{summary}");
    assert!(summary["ok"].as_u64().unwrap() < 2, "the random weights solved every frame: {summary}");
    assert_eq!(stdout.matches("Table 4").count(), 2, "{stdout}");
    assert!(stdout.contains("Same frames from ground-truth masks"), "{stdout}");
    let _ = std::fs::remove_dir_all(&out);
}
