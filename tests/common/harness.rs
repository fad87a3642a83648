//! What the kernel tests share: seeded test values, running dispatches and reading buffers
//! back, the relative-error check, and the gpu kernel table forced in a storage precision.
//! (Needs `mod xorshift` from common/xorshift.rs next to it.)
#![allow(dead_code)] // each test uses the part it needs

use tapvision::gpu::{Dispatch, Gpu, GpuOptions, KernelTable, Precision};

/// Uniform test values in [lo, hi).
pub struct Rng(pub crate::xorshift::Xorshift);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(crate::xorshift::Xorshift(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1))
    }

    pub fn vec(&mut self, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| lo + (hi - lo) * self.0.unit_f32()).collect()
    }
}

/// lavapipe (or whatever adapter there is) running the gpu kernel table in `precision`.
pub fn gpu_table(precision: Precision) -> Gpu {
    Gpu::with_options(&GpuOptions { kernels: Some(KernelTable::Gpu), precision, ..Default::default() })
        .expect("a Vulkan adapter with SHADER_F16 (lavapipe has it)")
}

/// Record `ds` in one compute pass, submit and wait.
pub fn run(gpu: &Gpu, ds: &[Dispatch]) {
    let mut enc = gpu.encoder();
    {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
        for d in ds {
            d.record(&mut pass);
        }
    }
    gpu.submit_wait(enc).unwrap();
}

/// The first `len` floats of the f32 buffer `buf` (buffers are allocated in whole octets, so
/// may be longer).
pub fn read(gpu: &Gpu, buf: &wgpu::Buffer, len: usize) -> Vec<f32> {
    gpu.read_f32(buf, 0, len).unwrap()
}

/// What a kernel reads of `v` stored in `precision` (f16: rounded to nearest even).
pub fn stored(v: &[f32], precision: Precision) -> Vec<f32> {
    tapvision::gpu::load_store_bytes(&tapvision::gpu::store_bytes(v, precision), precision)
}

/// Max error relative to max(1, |ref|), asserted below `tol` (NaN counts as the worst).
pub fn assert_close(what: &str, got: &[f32], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let mut worst = (0.0f64, 0usize);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let e = (*g as f64 - w).abs() / w.abs().max(1.0);
        if !(e <= worst.0) {
            worst = (e, i);
        }
    }
    assert!(
        worst.0 <= tol,
        "{what}: worst relative error {:.3e} at {} (got {}, want {})",
        worst.0,
        worst.1,
        got[worst.1],
        want[worst.1]
    );
}
