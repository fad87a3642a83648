//! Compile-ahead (src/gpu/compile_ahead.rs): on lavapipe every pipeline created is compiled to
//! machine code by one dispatch over stand-in buffers, on this device and a helper device, so
//! Mesa's shader cache holds it before the first real dispatch; the record in tapvision's
//! cache folder makes a second call compile only what is new. One test in this binary: Mesa
//! reads its cache folder from the environment when the driver loads.
use std::path::Path;
use std::time::{Duration, Instant};
use tapvision::gpu::{Gpu, GpuOptions};

/// Files under `dir` (Mesa's cache keeps one file per compiled shader, in sub-folders).
fn files_under(dir: &Path) -> usize {
    let Ok(rd) = std::fs::read_dir(dir) else { return 0 };
    rd.flatten().map(|e| if e.path().is_dir() { files_under(&e.path()) } else { 1 }).sum()
}

#[test]
fn compiles_each_new_pipeline_once_into_the_drivers_cache() {
    let root = std::env::temp_dir().join(format!("tapvision-compile-ahead-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (mesa, ours) = (root.join("mesa"), root.join("tapvision"));
    std::fs::create_dir_all(&mesa).unwrap();
    // Before any device exists, so the driver uses this empty folder.
    std::env::set_var("MESA_SHADER_CACHE_DIR", &mesa);
    std::env::remove_var("MESA_SHADER_CACHE_DISABLE");
    std::env::set_var("TAPVISION_COMPILE_AHEAD", "1");
    let gpu = Gpu::with_options(&GpuOptions { pipeline_cache: Some(ours.clone()), ..Default::default() })
        .expect("a Vulkan adapter (install mesa-vulkan-drivers)");
    if gpu.info.device_type != wgpu::DeviceType::Cpu {
        // A GPU compiles when it creates: nothing to do, and it says so.
        gpu.pipeline("fill", "main", &[]).unwrap();
        let r = gpu.compile_ahead();
        assert_eq!(r.pipelines, 0);
        assert_eq!(r.note.as_deref(), Some("not a CPU adapter"));
        return;
    }
    gpu.pipeline("fill", "main", &[]).unwrap();
    gpu.pipeline("resample", "maxpool_quad", &[("POOL_K", 5.0)]).unwrap();
    // An entry point that uses only some of its file's bindings.
    gpu.pipeline("convt", "convt2x2q", &[]).unwrap();
    let before = files_under(&mesa);

    let r = gpu.compile_ahead();
    assert_eq!(r.note, None);
    assert_eq!((r.pipelines, r.helpers), (3, 1), "{r:?}");
    // Mesa writes its cache from a thread of its own: wait for the three compiled shaders.
    let t0 = Instant::now();
    while files_under(&mesa) < before + 3 && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(files_under(&mesa) >= before + 3, "{} files before, {} after", before, files_under(&mesa));
    let record: Vec<_> = std::fs::read_dir(&ours)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("compiled-"))
        .collect();
    assert_eq!(record.len(), 1);
    assert_eq!(std::fs::read_to_string(record[0].path()).unwrap().lines().count(), 3);

    // Nothing new: nothing to compile. One new pipeline: that one, also in a new context.
    assert_eq!(gpu.compile_ahead().pipelines, 0);
    drop(gpu);
    let gpu = Gpu::with_options(&GpuOptions { pipeline_cache: Some(ours.clone()), ..Default::default() }).unwrap();
    gpu.pipeline("fill", "main", &[]).unwrap();
    assert_eq!(gpu.compile_ahead().pipelines, 0, "the record outlives the context");
    gpu.pipeline("resample", "maxpool_quad", &[("POOL_K", 3.0)]).unwrap();
    let r = gpu.compile_ahead();
    assert_eq!((r.pipelines, r.note), (1, None));

    // Mesa's cache emptied (its folder removed): the record no longer holds, so everything
    // this context created is compiled again.
    let created = 2;
    std::fs::remove_dir_all(&mesa).unwrap();
    std::fs::create_dir_all(&mesa).unwrap();
    let r = gpu.compile_ahead();
    assert_eq!((r.pipelines, r.note), (created, None));

    // Off when asked.
    std::env::set_var("TAPVISION_COMPILE_AHEAD", "off");
    gpu.pipeline("resample", "maxpool_quad", &[("POOL_K", 9.0)]).unwrap();
    let r = gpu.compile_ahead();
    assert_eq!(r.pipelines, 0);
    assert!(r.note.is_some_and(|n| n.contains("TAPVISION_COMPILE_AHEAD")));
    let _ = std::fs::remove_dir_all(&root);
}
