//! tapvision: from one RGB-D frame of a rubber tree to a 6-DoF tapping pose per cut point.
//!
//! Stages, one module each (see `README.md` and docs/design.md):
//! - [`gpu`]: wgpu device, buffers, the WGSL pipeline cache, dispatch recording, profiling.
//! - [`nn`]: the YOLOv8 / YOLOv8n-rubber network built from its YAML, weights, memory plan, forward.
//! - [`detect`]: letterbox, decode, NMS and native-resolution masks (`tapvision detect`).
//! - [`geometry`]: camera model, RGB-D registration, trunk cloud, skeleton, tapping line, poses.
//! - [`synth`]: synthetic RGB-D rubber-tree scenes with exact truth.
//! - [`eval`]: the paper's detection and pose metrics.
pub mod check;
pub mod cli;
pub mod detect;
pub mod draw;
pub mod error;
pub mod eval;
pub mod files;
pub mod geometry;
pub mod gpu;
pub mod nn;
pub mod stats;
pub mod synth;

pub use error::{Error, Result};
