//! The WGSL sources embedded by `build.rs`, with a tiny preprocessor (`wgsl_include.rs`, which
//! `build.rs` compiles too): a line `//#include "name"` is replaced by `shaders/name.wgsl` (once
//! per file), so kernel families share helpers such as `include/activations` without copying
//! them, and `//#if FLAG` blocks are kept where the device has FLAG (`subgroups`).
use crate::error::{Error, Result};

include!(concat!(env!("OUT_DIR"), "/shader_sources.rs"));

/// Names of every embedded shader file (without `.wgsl`), e.g. `conv`, `include/common`.
pub fn shader_names() -> impl Iterator<Item = &'static str> {
    SHADER_SOURCES.iter().map(|(n, _)| *n)
}

fn raw(name: &str) -> Result<&'static str> {
    SHADER_SOURCES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| *s)
        .ok_or_else(|| Error::Gpu(format!("no shader named {name:?} in shaders/")))
}

/// The full source of `shaders/<name>.wgsl` with its includes expanded, for a device without
/// optional flags (what `build.rs` generates the shader structs from).
pub fn shader_source(name: &str) -> Result<String> {
    shader_source_for(name, &[])
}

/// The source of `shaders/<name>.wgsl` for a device with `flags` (e.g. `["subgroups"]`).
pub fn shader_source_for(name: &str, flags: &[&str]) -> Result<String> {
    let mut out = String::new();
    let lookup = |n: &str| raw(n).ok();
    super::wgsl_include::expand(name, flags, &lookup, &mut out, &mut Vec::new(), &mut Vec::new())
        .map_err(Error::Gpu)?;
    Ok(out)
}

/// The preprocessor flags a shader source is tested under (the subsets of these that a device
/// can have).
pub const SHADER_FLAGS: &[&str] = &["subgroups"];
