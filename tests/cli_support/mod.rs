//! Running the `tapvision` binary from tests: bad input must give exactly one `error: ` line
//! on stderr, exit status 1 and no panic.
#![allow(dead_code)] // each test crate uses its own part
use std::ffi::OsStr;
use std::path::PathBuf;
use std::process::{Command, Output};

/// A scratch folder for test `group` under cargo's per-target temporary dir.
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(group);
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Run the binary with `args`.
pub fn run<S: AsRef<OsStr>>(args: &[S]) -> Output {
    // A Vulkan loader without XDG_RUNTIME_DIR prints a warning of its own; give it a directory.
    let xdg = tmp("xdg", "runtime");
    std::fs::create_dir_all(&xdg).unwrap();
    // No pipeline cache: tests never write into the user's cache folder.
    Command::new(env!("CARGO_BIN_EXE_tapvision"))
        .env("XDG_RUNTIME_DIR", &xdg)
        .env("TAPVISION_PIPELINE_CACHE", "off")
        .args(args)
        .output()
        .unwrap()
}

/// Run the binary; it must fail with exactly one line on stderr, naming every `needles`.
pub fn fails<S: AsRef<OsStr> + std::fmt::Debug>(args: &[S], needles: &[&str]) -> String {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "succeeded on bad input: {args:?}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "{err:?} does not mention {n:?}");
    }
    err
}
