//! A written data set as files in memory, for comparing two runs of `tapvision synth`.
#![allow(dead_code)] // each test uses the part it needs
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// An empty temporary folder `tapvision-<prefix>-<pid>-<name>` (removed first if left over).
pub fn tmp(prefix: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tapvision-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Every file below `root`, by its path relative to `root`.
pub fn files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(root).unwrap().display().to_string(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}
