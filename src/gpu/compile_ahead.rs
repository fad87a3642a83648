//! Compile-ahead: the driver's machine-code compile of a session's pipelines, spread over
//! several devices of the same adapter before the first forward pass, on drivers that compile
//! at first dispatch.
//!
//! Lavapipe (Mesa 22.3) turns a pipeline into machine code (LLVM) not when it is created but at
//! its first dispatch, on its device's one queue thread: with an empty shader cache the first
//! forward pass compiles the session's pipelines one after another on one core, 1–4 s each for
//! the row-octet convolutions. Every device has a queue thread of its own, and Mesa's on-disk
//! shader cache is shared by all devices and processes. So [`Gpu::compile_ahead`] dispatches
//! each pipeline once over zeroed buffers, on this device and on helper devices (one per spare
//! CPU core, at most [`MAX_HELPERS`]), the slowest to create first; the forward pass then finds
//! every pipeline compiled. The zeroed uniform makes every kernel return at once (each leaves
//! invocations past its item count), so what runs is the compile.
//!
//! It runs only where it pays: a CPU adapter, Mesa's shader cache on, and pipelines this
//! driver and shader cache folder have not compiled before. A record in tapvision's cache
//! folder (`compiled-<adapter, driver and build>-<shader cache folder>.txt`) lists the
//! pipelines compiled ahead so far, so a warm start skips it (and is ignored when Mesa's cache
//! folder holds no shader: emptied since); without a tapvision cache folder it is off. `TAPVISION_COMPILE_AHEAD=off` turns it off, `=N` sets the helper devices.
//!
//! Measured in docs/benchmarks.md ("Start-up"); why in docs/engine.md.
use super::pipeline_cache::{cache_key, fnv64, user_cache_dir};
use super::{Gpu, GpuOptions, PipelineKey};
use crate::error::{Error, Result};
use std::collections::{HashSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Helper devices at most: each holds a copy of every pipeline it compiles.
pub const MAX_HELPERS: usize = 3;

/// What [`Gpu::compile_ahead`] did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CompileAhead {
    /// Pipelines compiled ahead (0: none needed it, or it is off here).
    pub pipelines: usize,
    /// Helper devices that took part (besides this one).
    pub helpers: usize,
    /// Wall time, ms.
    pub ms: f64,
    /// Why it did not run, or what went wrong (the forward pass then compiles what is left).
    pub note: Option<String>,
}

/// The helper devices `TAPVISION_COMPILE_AHEAD` asks for: `None` when it is off.
fn helpers_from_env() -> Option<usize> {
    let spare = std::thread::available_parallelism().map_or(1, |n| n.get()).saturating_sub(1).min(MAX_HELPERS);
    match std::env::var("TAPVISION_COMPILE_AHEAD").map(|v| v.to_lowercase()).as_deref() {
        Ok("off") | Ok("0") | Ok("false") | Ok("no") => None,
        // A count sets the helpers; anything else (`on`, empty) means the default.
        Ok(v) => Some(v.parse::<usize>().map_or(spare, |n| n.min(MAX_HELPERS))),
        Err(_) => Some(spare),
    }
}

/// Whether Mesa keeps compiled shaders on disk (its `MESA_SHADER_CACHE_DISABLE` boolean).
fn mesa_cache_on() -> bool {
    let off = std::env::var("MESA_SHADER_CACHE_DISABLE").map(|v| v.to_lowercase());
    !matches!(off.as_deref(), Ok("1") | Ok("true") | Ok("y") | Ok("yes"))
}

/// Mesa's shader cache folder: `$MESA_SHADER_CACHE_DIR/mesa_shader_cache` (or the older
/// `MESA_GLSL_CACHE_DIR`), else `mesa_shader_cache` in the user's cache folder.
fn mesa_cache_dir() -> Option<PathBuf> {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    let base = var("MESA_SHADER_CACHE_DIR").or_else(|| var("MESA_GLSL_CACHE_DIR")).or_else(user_cache_dir)?;
    Some(base.join("mesa_shader_cache"))
}

/// Whether Mesa's cache holds any compiled shader (a file in one of its hash folders; its
/// `index` file alone is what a new, empty cache has).
fn mesa_cache_has_entries(dir: &Path) -> bool {
    let Ok(rd) = std::fs::read_dir(dir) else { return false };
    rd.flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .any(|d| std::fs::read_dir(d.path()).is_ok_and(|mut files| files.next().is_some()))
}

/// The identity of Mesa's shader cache folder, for the record's name.
fn mesa_cache_identity() -> u64 {
    let dir = mesa_cache_dir().unwrap_or_default();
    fnv64(&[dir.as_os_str().as_encoded_bytes()])
}

fn key_hash(k: &PipelineKey) -> u64 {
    let mut parts: Vec<Vec<u8>> = vec![k.family.as_bytes().to_vec(), k.entry.as_bytes().to_vec()];
    for (name, bits) in &k.constants {
        parts.push(name.as_bytes().to_vec());
        parts.push(bits.to_le_bytes().to_vec());
    }
    fnv64(&parts.iter().map(|p| p.as_slice()).collect::<Vec<_>>())
}

/// The record of pipelines compiled ahead for one adapter, driver, build and shader cache.
struct Record {
    path: PathBuf,
    done: HashSet<u64>,
}

impl Record {
    fn open(dir: &Path, info: &wgpu::AdapterInfo) -> Record {
        let path = dir.join(format!("compiled-{}-{:016x}.txt", cache_key(info), mesa_cache_identity()));
        // A missing or unreadable record only means compiling ahead again; so does an emptied
        // Mesa cache (what the record lists is no longer there).
        let emptied = mesa_cache_dir().is_some_and(|d| !mesa_cache_has_entries(&d));
        let text = if emptied { String::new() } else { std::fs::read_to_string(&path).unwrap_or_default() };
        let done = text.lines().filter_map(|l| u64::from_str_radix(l.trim(), 16).ok()).collect();
        Record { path, done }
    }

    /// Add `keys` and write the record (atomically: a temporary file renamed over it).
    fn save(&mut self, keys: impl Iterator<Item = u64>) -> std::io::Result<()> {
        self.done.extend(keys);
        let mut lines: Vec<String> = self.done.iter().map(|h| format!("{h:016x}")).collect();
        lines.sort();
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let tmp = self.path.with_extension(format!("tmp{}", std::process::id()));
        std::fs::write(&tmp, lines.join("\n") + "\n")?;
        std::fs::rename(&tmp, &self.path).inspect_err(|_| {
            let _ = std::fs::remove_file(&tmp);
        })
    }
}

/// The `(group, binding, is uniform)` of every buffer `entry` of the WGSL `src` uses: what its
/// automatic bind group layout holds.
fn entry_buffers(src: &str, entry: &str) -> std::result::Result<Vec<(u32, u32, bool)>, String> {
    let module = naga::front::wgsl::parse_str(src).map_err(|e| e.message().to_string())?;
    let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| e.to_string())?;
    let index = module.entry_points.iter().position(|e| e.name == entry).ok_or(format!("no entry point {entry}"))?;
    let used = info.get_entry_point(index);
    let mut out = Vec::new();
    for (handle, var) in module.global_variables.iter() {
        let (Some(b), false) = (&var.binding, used[handle].is_empty()) else { continue };
        match var.space {
            naga::AddressSpace::Uniform => out.push((b.group, b.binding, true)),
            naga::AddressSpace::Storage { .. } => out.push((b.group, b.binding, false)),
            _ => {}
        }
    }
    Ok(out)
}

/// Bytes of every zeroed stand-in buffer: above any uniform or fixed-size storage struct of
/// the shaders, and at the uniform binding limit WebGPU guarantees.
const STAND_IN_BYTES: u64 = 64 * 1024;

impl Gpu {
    /// Dispatch the pipeline of `entry` in `shaders/<family>.wgsl` with `constants` once (one
    /// workgroup over zeroed stand-in buffers) and wait: on lavapipe that is when the driver
    /// compiles it to machine code, or loads that from its shader cache.
    pub fn compile_pipeline(&self, family: &str, entry: &str, constants: &[(&str, f64)]) -> Result<()> {
        let pipeline = self.pipeline(family, entry, constants)?;
        let bindings = entry_buffers(&self.module_source(family)?, entry)
            .map_err(|e| Error::Gpu(format!("{family}::{entry}: {e}")))?;
        let buffers: Vec<wgpu::Buffer> = bindings
            .iter()
            .map(|b| {
                let usage = if b.2 { wgpu::BufferUsages::UNIFORM } else { wgpu::BufferUsages::STORAGE };
                self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("compile-ahead stand-in"),
                    size: STAND_IN_BYTES,
                    usage,
                    mapped_at_creation: false,
                })
            })
            .collect();
        let mut groups: Vec<u32> = bindings.iter().map(|b| b.0).collect();
        groups.sort_unstable();
        groups.dedup();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let binds: Vec<(u32, wgpu::BindGroup)> = groups
            .iter()
            .map(|&g| {
                let entries: Vec<wgpu::BindGroupEntry> = bindings
                    .iter()
                    .zip(&buffers)
                    .filter(|(b, _)| b.0 == g)
                    .map(|(b, buf)| wgpu::BindGroupEntry { binding: b.1, resource: buf.as_entire_binding() })
                    .collect();
                let layout = pipeline.get_bind_group_layout(g);
                let desc = wgpu::BindGroupDescriptor { label: None, layout: &layout, entries: &entries };
                (g, self.device.create_bind_group(&desc))
            })
            .collect();
        let mut encoder = self.encoder();
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipeline);
            for (g, bind) in &binds {
                pass.set_bind_group(*g, bind, &[]);
            }
            pass.dispatch_workgroups(1, 1, 1);
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("{family}::{entry}: {e}")));
        }
        self.submit_wait(encoder)
    }

    /// Compile every pipeline created so far that this driver and shader cache have not
    /// compiled before, spread over helper devices (see the module docs). Does nothing on
    /// GPUs, where a pipeline is compiled when it is created. Never fails: what it could not
    /// compile, the forward pass compiles as it would have; [`CompileAhead::note`] says why.
    pub fn compile_ahead(&self) -> CompileAhead {
        let report = self.compile_ahead_inner();
        if report.ms > 0.0 {
            self.startup.compiled_ahead(report.clone());
        }
        report
    }

    fn compile_ahead_inner(&self) -> CompileAhead {
        let skip = |why: &str| CompileAhead { note: Some(why.to_string()), ..Default::default() };
        if self.info.device_type != wgpu::DeviceType::Cpu {
            return skip("not a CPU adapter");
        }
        let Some(helpers) = helpers_from_env() else { return skip("off (TAPVISION_COMPILE_AHEAD)") };
        if !mesa_cache_on() {
            return skip("off: the driver's shader cache is disabled");
        }
        let Some(dir) = self.opts.pipeline_cache.as_deref() else { return skip("off: no tapvision cache folder") };
        let mut record = Record::open(dir, &self.info);
        let mut todo: Vec<(PipelineKey, f64)> = {
            let created = self.created.lock().unwrap_or_else(|e| e.into_inner());
            created.iter().filter(|(k, _)| !record.done.contains(&key_hash(k))).cloned().collect()
        };
        if todo.is_empty() {
            return CompileAhead::default();
        }
        // The slowest to create first: creation time follows the shader's size, and so does
        // the compile.
        todo.sort_by(|a, b| b.1.total_cmp(&a.1));
        let t0 = Instant::now();
        let queue: Mutex<VecDeque<PipelineKey>> = Mutex::new(todo.iter().map(|(k, _)| k.clone()).collect());
        let done: Mutex<Vec<u64>> = Mutex::new(Vec::new());
        let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
        let helper_opts =
            GpuOptions { adapter: Some(self.info.name.clone()), pipeline_cache: None, ..self.opts.clone() };
        let joined = std::sync::atomic::AtomicUsize::new(0);
        std::thread::scope(|s| {
            for w in 0..=helpers {
                let (queue, done, errors, joined, helper_opts) = (&queue, &done, &errors, &joined, &helper_opts);
                s.spawn(move || {
                    let gpu = if w == 0 {
                        std::borrow::Cow::Borrowed(self)
                    } else {
                        match Gpu::with_options(helper_opts) {
                            Ok(g) => std::borrow::Cow::Owned(g),
                            Err(e) => {
                                errors.lock().unwrap_or_else(|e| e.into_inner()).push(format!("helper device: {e}"));
                                return;
                            }
                        }
                    };
                    if w > 0 {
                        joined.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    loop {
                        let Some(key) = queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front() else { break };
                        let constants: Vec<(&str, f64)> =
                            key.constants.iter().map(|(k, v)| (k.as_str(), f64::from_bits(*v))).collect();
                        match gpu.compile_pipeline(&key.family, &key.entry, &constants) {
                            Ok(()) => done.lock().unwrap_or_else(|e| e.into_inner()).push(key_hash(&key)),
                            Err(e) => errors.lock().unwrap_or_else(|e| e.into_inner()).push(e.to_string()),
                        }
                    }
                });
            }
        });
        let done = done.into_inner().unwrap_or_else(|e| e.into_inner());
        let mut errors = errors.into_inner().unwrap_or_else(|e| e.into_inner());
        let compiled = done.len();
        if let Err(e) = record.save(done.into_iter()) {
            errors.push(format!("record {}: {e}", record.path.display()));
        }
        CompileAhead {
            pipelines: compiled,
            helpers: joined.into_inner(),
            ms: t0.elapsed().as_secs_f64() * 1e3,
            note: (!errors.is_empty()).then(|| errors.join("; ")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stand_ins_cover_exactly_the_bindings_an_entry_point_uses() {
        let src = crate::gpu::shader_source_for("conv_oct", &[]).unwrap();
        // The transposed conv reads weights, bias and input and writes octets: 5 of the 8
        // bindings the file declares (an automatic layout holds only those).
        let t = entry_buffers(&src, "convt2x2o").unwrap();
        let all = entry_buffers(&src, "conv3x3o").unwrap();
        assert!(t.len() < all.len(), "{t:?} vs {all:?}");
        assert!(t.contains(&(0, 0, true)) && t.iter().filter(|b| b.2).count() == 1, "{t:?}");
        assert!(all.iter().all(|b| b.0 == 0));
        assert!(entry_buffers(&src, "no_such_entry").is_err());
    }

    #[test]
    fn pipeline_keys_hash_every_part() {
        let k = |f: &str, e: &str, c: &[(&str, f64)]| PipelineKey {
            family: f.into(),
            entry: e.into(),
            constants: c.iter().map(|(n, v)| (n.to_string(), v.to_bits())).collect(),
        };
        let base = key_hash(&k("conv_oct", "conv3x3o", &[("QN", 8.0), ("CB", 4.0)]));
        assert_eq!(base, key_hash(&k("conv_oct", "conv3x3o", &[("QN", 8.0), ("CB", 4.0)])));
        for other in [
            k("conv_quad", "conv3x3o", &[("QN", 8.0), ("CB", 4.0)]),
            k("conv_oct", "conv1x1o", &[("QN", 8.0), ("CB", 4.0)]),
            k("conv_oct", "conv3x3o", &[("QN", 5.0), ("CB", 4.0)]),
            k("conv_oct", "conv3x3o", &[("QN", 8.0)]),
        ] {
            assert_ne!(base, key_hash(&other), "{other:?}");
        }
    }
}
