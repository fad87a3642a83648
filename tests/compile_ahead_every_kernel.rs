//! Compile-ahead dispatches a pipeline over zeroed stand-in buffers (src/gpu/compile_ahead.rs),
//! which is safe only if every kernel, given an all-zero uniform, returns instead of looping
//! or faulting. This dispatches every compute entry point of every shader family that way, with
//! its default constants, and fails naming the first that does not finish in time.
use std::sync::mpsc;
use std::time::Duration;
use tapvision::gpu::{shader_names, shader_source, Gpu};

/// Far above any kernel's compile on lavapipe (seconds), so only a hang reaches it.
const PER_KERNEL: Duration = Duration::from_secs(180);

#[test]
fn every_kernel_returns_on_a_zero_uniform() {
    let gpu = Gpu::new().expect("a Vulkan adapter (install mesa-vulkan-drivers)");
    let mut kernels = Vec::new();
    for family in shader_names().filter(|n| !n.starts_with("include/")) {
        let module = naga::front::wgsl::parse_str(&shader_source(family).unwrap()).unwrap();
        for e in module.entry_points.iter().filter(|e| e.stage == naga::ShaderStage::Compute) {
            // The row-octet family needs 64-bit shader integers (every lavapipe has them).
            if family == "conv_oct" && !gpu.has_int64() {
                continue;
            }
            kernels.push((family.to_string(), e.name.clone()));
        }
    }
    assert!(kernels.len() > 40, "{} entry points found", kernels.len());
    for (family, entry) in kernels {
        let (tx, rx) = mpsc::channel();
        let g = gpu.clone();
        let (f, e) = (family.clone(), entry.clone());
        std::thread::spawn(move || {
            let _ = tx.send(g.compile_pipeline(&f, &e, &[]));
        });
        match rx.recv_timeout(PER_KERNEL) {
            Ok(r) => r.unwrap_or_else(|e| panic!("{family}::{entry}: {e}")),
            Err(_) => panic!("{family}::{entry} did not return within {PER_KERNEL:?} on a zero uniform"),
        }
    }
}
