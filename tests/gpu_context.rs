//! The shared GPU context: adapter, pipeline cache, upload, dispatch, read-back.
use tapvision::gpu::shader_types::fill::Params as FillParams;
use tapvision::gpu::{dispatch, groups_1d, Gpu};

#[test]
fn fill_kernel_round_trip() {
    let gpu = Gpu::new().expect("a Vulkan adapter (install mesa-vulkan-drivers)");
    let n = 70_001u32; // not a multiple of the workgroup size
    let buf = gpu.storage_init("dst", &vec![7u32; n as usize + 5]);
    let params = gpu.uniform("p", &FillParams { n, value: 0xdead_beef, ..Default::default() });
    let pipe = gpu.pipeline("fill", "main", &[]).unwrap();
    // Compiled once per process: the second request is the cached pipeline.
    let again = gpu.pipeline("fill", "main", &[]).unwrap();
    assert_eq!(pipe, again);
    let bind = gpu.bind(&pipe, &[&params, &buf]);
    let mut enc = gpu.encoder();
    dispatch(&mut enc, &pipe, &bind, groups_1d(n, 256));
    gpu.submit_wait(enc).unwrap();
    let out = gpu.read_u32(&buf, 0, n as usize + 5).unwrap();
    assert!(out[..n as usize].iter().all(|&v| v == 0xdead_beef));
    assert!(out[n as usize..].iter().all(|&v| v == 7), "wrote past n");
}

#[test]
fn unknown_shader_is_a_clear_error() {
    let gpu = Gpu::new().unwrap();
    let err = gpu.pipeline("no_such_family", "main", &[]).unwrap_err().to_string();
    assert!(err.contains("no_such_family"), "{err}");
}

#[test]
fn adapter_selection_by_name_reports_choices() {
    let err = Gpu::with_adapter(Some("surely-no-such-adapter-xyz")).err().expect("must fail").to_string();
    assert!(err.contains("available"), "{err}");
}

#[test]
fn lavapipe_runs_its_own_table_unless_the_gpu_table_is_forced() {
    use tapvision::gpu::{GpuOptions, KernelTable, Precision};
    let forced = |kernels, precision| Gpu::with_options(&GpuOptions { kernels, precision, ..Default::default() });
    let gpu = forced(None, Precision::F32).unwrap();
    if gpu.info.device_type == wgpu::DeviceType::Cpu {
        assert_eq!(gpu.kernel_table(), KernelTable::Lavapipe);
        assert!(gpu.shader_flags().is_empty(), "lavapipe's table keeps today's kernels: no subgroup variants");
    }
    let g = forced(Some(KernelTable::Gpu), Precision::F32).unwrap();
    assert_eq!(g.kernel_table(), KernelTable::Gpu);
    assert!(g.describe().contains("gpu kernels, f32"), "{}", g.describe());
    // f16 on the lavapipe table is refused with a reason, not run with f32 kernels
    let e = forced(Some(KernelTable::Lavapipe), Precision::F16).err().expect("must refuse").to_string();
    assert!(e.contains("f16") && e.contains("gpu kernel table"), "{e}");
}

#[test]
fn the_table_follows_the_adapter_type_and_limits() {
    use tapvision::gpu::{choose_table, KernelTable};
    use wgpu::DeviceType::*;
    let roomy = wgpu::Limits::default(); // 256 invocations, 16 KiB of workgroup memory
    assert_eq!(choose_table(Cpu, &roomy), KernelTable::Lavapipe);
    for t in [DiscreteGpu, IntegratedGpu, VirtualGpu] {
        assert_eq!(choose_table(t, &roomy), KernelTable::Gpu, "{t:?}");
    }
    assert_eq!(choose_table(Other, &roomy), KernelTable::Lavapipe);
    let small = wgpu::Limits { max_compute_workgroup_storage_size: 8192, ..wgpu::Limits::default() };
    assert_eq!(choose_table(DiscreteGpu, &small), KernelTable::Lavapipe, "too little workgroup memory");
    let narrow = wgpu::Limits { max_compute_invocations_per_workgroup: 128, ..wgpu::Limits::default() };
    assert_eq!(choose_table(IntegratedGpu, &narrow), KernelTable::Lavapipe);
}

#[test]
fn precision_and_table_names_parse_and_bad_ones_are_named() {
    use tapvision::gpu::{KernelTable, Precision};
    assert_eq!(Precision::parse("f16").unwrap(), Precision::F16);
    assert_eq!(Precision::parse("fp32").unwrap(), Precision::F32);
    assert!(Precision::parse("bf16").unwrap_err().to_string().contains("f32 or f16"));
    assert_eq!(KernelTable::parse("gpu").unwrap(), KernelTable::Gpu);
    assert!(KernelTable::parse("cuda").unwrap_err().to_string().contains("lavapipe or gpu"));
}

#[test]
fn f16_storage_round_trips_through_a_buffer() {
    use tapvision::gpu::{GpuOptions, KernelTable, Precision};
    let g = Gpu::with_options(&GpuOptions {
        kernels: Some(KernelTable::Gpu),
        precision: Precision::F16,
        ..Default::default()
    })
    .expect("lavapipe offers SHADER_F16");
    let v: Vec<f32> = (0..1001).map(|i| i as f32 * 0.37 - 90.0).collect();
    let buf = g.storage_store("v", &v);
    assert_eq!(buf.size(), 2016, "1001 halves, rounded up to 32 bytes");
    let back = g.read_store(&buf, 3, 997).unwrap();
    for (i, (&a, &b)) in v[3..1000].iter().zip(&back).enumerate() {
        assert!((a - b).abs() <= a.abs() * 4.9e-4 + 1e-7, "element {}: {a} stored as {b}", i + 3);
    }
}
