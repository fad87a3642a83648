//! The on-disk pipeline cache: the driver's compiled pipelines (wgpu's [`wgpu::PipelineCache`],
//! a Vulkan `VkPipelineCache`) kept between processes, so a second start skips what the driver
//! can reuse.
//!
//! - Where: `TAPVISION_PIPELINE_CACHE=<folder>`, else `$XDG_CACHE_HOME/tapvision`, else
//!   `~/.cache/tapvision`. `TAPVISION_PIPELINE_CACHE=off` (or `0`) turns it off.
//! - Key: one file per adapter (vendor, device, name), driver (name, version, driver info) and
//!   tapvision build (version and a hash of every WGSL source), in the file name and again in
//!   the file's header, so a stale or foreign file is never handed to the driver.
//! - A file that does not match its key or checksum is ignored (and replaced at the next save);
//!   [`DiskPipelineCache::warning`] says why. Writes go to a temporary file renamed over the old
//!   one, so a reader never sees half a file.
//!
//! What it saves depends on the driver: see docs/engine.md ("Pipeline cache").
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"TVPCACH1";

/// Where the cache lives, from the environment; `None` when it is turned off or no home
/// folder is known.
pub fn cache_dir_from_env() -> Option<PathBuf> {
    match std::env::var_os("TAPVISION_PIPELINE_CACHE") {
        Some(v) if v == "off" || v == "0" => None,
        Some(v) if !v.is_empty() => Some(PathBuf::from(v)),
        _ => user_cache_dir().map(|d| d.join("tapvision")),
    }
}

/// The user's cache folder: `$XDG_CACHE_HOME`, else `~/.cache` (also where Mesa keeps its
/// shader cache by default).
pub(super) fn user_cache_dir() -> Option<PathBuf> {
    std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| Path::new(&h).join(".cache")))
}

/// FNV-1a, 64 bit: stable across Rust versions and builds (unlike `DefaultHasher`), which a
/// key written to disk needs.
pub(super) fn fnv64(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.iter() {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        // Separate the parts, so ("ab", "c") and ("a", "bc") differ.
        h ^= 0xff;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The identity a cache file must carry: adapter, driver and tapvision build.
pub fn cache_key(info: &wgpu::AdapterInfo) -> String {
    let backend = format!("{:?}", info.backend);
    key_from(&backend, info.vendor, info.device, &info.name, &info.driver, &info.driver_info)
}

fn key_from(backend: &str, vendor: u32, device: u32, name: &str, driver: &str, driver_info: &str) -> String {
    // Every embedded source with its includes expanded: any shader edit is a new build.
    let sources: Vec<String> =
        super::shader_names().map(|n| format!("{n}\n{}", super::shader_source(n).unwrap_or_default())).collect();
    let parts: Vec<&[u8]> = sources.iter().map(|s| s.as_bytes()).collect();
    let build = fnv64(&[env!("CARGO_PKG_VERSION").as_bytes(), &fnv64(&parts).to_le_bytes()]);
    let driver = fnv64(&[name.as_bytes(), driver.as_bytes(), driver_info.as_bytes()]);
    format!("{backend}-{vendor:04x}-{device:04x}-{driver:016x}-{build:016x}").to_lowercase()
}

/// A `wgpu::PipelineCache` tied to its file.
pub struct DiskPipelineCache {
    pub cache: wgpu::PipelineCache,
    path: PathBuf,
    key: String,
    /// Bytes of driver data loaded from the file (0: none, or ignored).
    pub loaded_bytes: usize,
    /// Why an existing file was not used, for the caller to show.
    pub warning: Option<String>,
}

impl DiskPipelineCache {
    /// Open the cache for `device` in `dir`, seeded from its file when that file is valid.
    /// Needs `Features::PIPELINE_CACHE`.
    pub fn open(device: &wgpu::Device, info: &wgpu::AdapterInfo, dir: &Path) -> DiskPipelineCache {
        let key = cache_key(info);
        let path = dir.join(format!("pipelines-{key}.bin"));
        let (data, warning) = match std::fs::read(&path) {
            Ok(bytes) => match decode(&bytes, &key) {
                Ok(d) => (Some(d.to_vec()), None),
                Err(why) => (None, Some(format!("pipeline cache {}: {why}; ignored", path.display()))),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => (None, None),
            Err(e) => (None, Some(format!("pipeline cache {}: {e}; ignored", path.display()))),
        };
        let make = |data: Option<&[u8]>| {
            // SAFETY: `data` is only ever bytes that `get_data` returned for this key (adapter,
            // driver and build), checked by the checksum in `decode`; wgpu checks its own header
            // (adapter and driver version) again and falls back to an empty cache on mismatch.
            unsafe {
                device.create_pipeline_cache(&wgpu::PipelineCacheDescriptor {
                    label: Some("tapvision"),
                    data,
                    fallback: true,
                })
            }
        };
        let loaded_bytes = data.as_ref().map_or(0, |d| d.len());
        let cache = make(data.as_deref());
        DiskPipelineCache { cache, path, key, loaded_bytes, warning }
    }

    /// The file this cache reads and writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write the cache's current contents (atomically). Returns the bytes written, or 0 when
    /// the driver has nothing to give.
    pub fn save(&self) -> Result<usize> {
        let Some(data) = self.cache.get_data() else { return Ok(0) };
        let dir = self.path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let bytes = encode(&data, &self.key);
        // A unique temporary name, so two processes saving at once never interleave writes.
        let tmp = self.path.with_extension(format!("tmp{}", std::process::id()));
        std::fs::write(&tmp, &bytes).map_err(|e| Error::io(&tmp, e))?;
        std::fs::rename(&tmp, &self.path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            Error::io(&self.path, e)
        })?;
        Ok(bytes.len())
    }
}

/// `MAGIC`, key length (u32 LE), key, payload checksum (u64 LE), payload.
fn encode(payload: &[u8], key: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + key.len() + 24);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(key.len() as u32).to_le_bytes());
    out.extend_from_slice(key.as_bytes());
    out.extend_from_slice(&fnv64(&[payload]).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The payload of a file written by `encode` for `key`, or why it cannot be used.
fn decode<'a>(bytes: &'a [u8], key: &str) -> std::result::Result<&'a [u8], &'static str> {
    let rest = bytes.strip_prefix(MAGIC.as_slice()).ok_or("not a tapvision pipeline cache")?;
    let (len, rest) = rest.split_first_chunk::<4>().ok_or("truncated")?;
    let len = u32::from_le_bytes(*len) as usize;
    if rest.len() < len {
        return Err("truncated");
    }
    let (k, rest) = rest.split_at(len);
    if k != key.as_bytes() {
        return Err("made for another adapter, driver or build");
    }
    let (sum, payload) = rest.split_first_chunk::<8>().ok_or("truncated")?;
    if u64::from_le_bytes(*sum) != fnv64(&[payload]) {
        return Err("checksum mismatch (damaged file)");
    }
    Ok(payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_rejections() {
        let f = encode(b"driver bytes", "k1");
        assert_eq!(decode(&f, "k1"), Ok(&b"driver bytes"[..]));
        assert!(decode(&f, "k2").is_err(), "another key");
        for cut in 0..f.len() {
            assert!(decode(&f[..cut], "k1").is_err(), "truncated at {cut}");
        }
        let mut bad = f.clone();
        *bad.last_mut().unwrap() ^= 1;
        assert!(decode(&bad, "k1").is_err(), "flipped payload bit");
        assert!(decode(b"garbage", "k1").is_err());
    }

    #[test]
    fn key_names_adapter_driver_and_build() {
        let k = key_from("Vulkan", 0x10005, 0, "llvmpipe", "llvmpipe", "Mesa 22.3.6");
        assert_eq!(k, key_from("Vulkan", 0x10005, 0, "llvmpipe", "llvmpipe", "Mesa 22.3.6"));
        assert_ne!(k, key_from("Vulkan", 0x10005, 0, "llvmpipe", "llvmpipe", "Mesa 23.0.0"), "driver version");
        assert_ne!(k, key_from("Vulkan", 0x10005, 0, "other", "llvmpipe", "Mesa 22.3.6"), "adapter name");
        assert_ne!(k, key_from("Vulkan", 0x10de, 0, "llvmpipe", "llvmpipe", "Mesa 22.3.6"), "vendor");
        assert!(k.starts_with("vulkan-10005-0000-"), "{k}");
    }
}
