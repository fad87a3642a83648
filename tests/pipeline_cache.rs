//! The disk pipeline cache (src/gpu/pipeline_cache.rs): a second context loads what the first
//! saved; a damaged or foreign file is ignored with a warning, never an error; the file is
//! named by adapter, driver and build. Every test uses its own temporary folder, never the
//! user's cache.
use std::path::{Path, PathBuf};
use tapvision::gpu::Gpu;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tapvision-pcache-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A context with its cache in `dir`, or `None` where the backend has no pipeline cache.
fn open(dir: &Path) -> Option<Gpu> {
    let gpu = Gpu::with_options(&tapvision::gpu::GpuOptions {
        pipeline_cache: Some(dir.to_path_buf()),
        ..Default::default()
    })
    .expect("a Vulkan adapter (install mesa-vulkan-drivers)");
    gpu.pipeline_cache().is_some().then_some(gpu)
}

#[test]
fn second_context_loads_the_saved_cache() {
    let dir = temp_dir("reload");
    let Some(gpu) = open(&dir) else { return };
    let c = gpu.pipeline_cache().unwrap();
    assert_eq!(c.loaded_bytes, 0, "empty folder");
    assert!(c.warning.is_none());
    gpu.pipeline("fill", "main", &[]).unwrap();
    let written = gpu.save_pipeline_cache().unwrap();
    let path = c.path().to_path_buf();
    assert!(path.starts_with(&dir) && path.exists());
    assert_eq!(std::fs::metadata(&path).unwrap().len() as usize, written);
    // The key names the adapter's backend, vendor and device; no temporary file is left.
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    let info = &gpu.info;
    assert!(name.contains(&format!("{:04x}-{:04x}", info.vendor, info.device)), "{name}");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    drop(gpu);

    let gpu = open(&dir).unwrap();
    let c = gpu.pipeline_cache().unwrap();
    assert!(c.warning.is_none(), "{:?}", c.warning);
    assert!(c.loaded_bytes > 0, "loads what the first context saved");
    assert_eq!(c.path(), path);
    gpu.pipeline("fill", "main", &[]).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn damaged_or_foreign_files_are_ignored() {
    let dir = temp_dir("bad");
    let Some(gpu) = open(&dir) else { return };
    gpu.pipeline("fill", "main", &[]).unwrap();
    gpu.save_pipeline_cache().unwrap();
    let path = gpu.pipeline_cache().unwrap().path().to_path_buf();
    drop(gpu);
    let good = std::fs::read(&path).unwrap();

    let mut foreign = good.clone();
    foreign[20] ^= 0x20; // a byte of the key in the header: another adapter, driver or build
    let mut flipped = good.clone();
    *flipped.last_mut().unwrap() ^= 1; // the driver's data no longer matches its checksum
    let cases: [(&str, Vec<u8>); 4] = [
        ("garbage", b"not a cache at all".to_vec()),
        ("truncated", good[..good.len() / 2].to_vec()),
        ("foreign", foreign),
        ("flipped", flipped),
    ];
    for (what, bytes) in cases {
        std::fs::write(&path, &bytes).unwrap();
        let gpu = open(&dir).unwrap();
        let c = gpu.pipeline_cache().unwrap();
        assert_eq!(c.loaded_bytes, 0, "{what}");
        assert!(c.warning.as_deref().is_some_and(|w| w.contains("ignored")), "{what}: {:?}", c.warning);
        // Pipelines still build, and the next save replaces the bad file.
        gpu.pipeline("fill", "main", &[]).unwrap();
        gpu.save_pipeline_cache().unwrap();
        drop(gpu);
        let gpu = open(&dir).unwrap();
        assert!(gpu.pipeline_cache().unwrap().warning.is_none(), "{what}: replaced");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn no_folder_means_no_cache() {
    let gpu = Gpu::with_options(&tapvision::gpu::GpuOptions::default()).expect("a Vulkan adapter");
    assert!(gpu.pipeline_cache().is_none());
    assert_eq!(gpu.save_pipeline_cache().unwrap(), 0);
}
