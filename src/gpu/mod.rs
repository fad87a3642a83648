//! The GPU context every stage shares: adapter choice, device and queue, the WGSL pipeline
//! cache, buffer helpers, dispatch recording and read-back.
//!
//! Public API, in the order a stage uses it:
//! - [`Gpu::new`] picks an adapter (a real GPU first, lavapipe as fallback; `TAPVISION_ADAPTER`
//!   selects by name substring) and opens the device with the adapter's own limits.
//! - [`Gpu::pipeline`] compiles a kernel (`shaders/<family>.wgsl`, entry point, override
//!   constants) once per process and returns it from the cache afterwards.
//! - [`Gpu::storage`], [`Gpu::storage_init`], [`Gpu::uniform`] make buffers;
//!   [`Gpu::write`] uploads into an existing one (no allocation).
//! - [`Kernel`] describes and builds one prepared [`Dispatch`] (pipeline, uniform, bindings,
//!   workgroups); [`Gpu::bind`] builds a bare bind group; [`dispatch`] records one compute pass
//!   into an encoder, so a whole forward pass is one submit.
//! - [`Gpu::read_f32`] / [`Gpu::read_u32`] copy a buffer back (tests, CLI); hot paths keep their
//!   own persistent staging buffers through [`Readback`].
mod compile_ahead;
mod device_table;
mod kernel;
pub mod pipeline_cache;
pub mod profiler;
pub mod shader_types;
mod shaders;
pub mod startup;
mod tensor;
mod wgsl_include;

pub use compile_ahead::CompileAhead;
pub use device_table::{
    choose_table, has_f16_variant, load_store_bytes, store_bytes, store_variant, GpuOptions, KernelTable, Precision,
    STORE_F32,
};
pub use kernel::Kernel;
pub use shader_types::{FieldLayout, ShaderOverrides, StructLayout};
pub use shaders::{shader_names, shader_source, shader_source_for, SHADER_FLAGS};
pub use tensor::{Dispatch, Tensor};

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// What a user must do when there is no Vulkan adapter at all.
pub const NO_ADAPTER_HINT: &str = "no GPU adapter found: install a Vulkan driver; on Debian/Ubuntu \
    without a GPU, `sudo apt-get install mesa-vulkan-drivers` gives the lavapipe software adapter";

/// The shared GPU context. Cheap to clone (everything inside is reference counted).
#[derive(Clone)]
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub features: wgpu::Features,
    pub limits: wgpu::Limits,
    /// The kernel families this device runs ([`choose_table`], or as asked).
    kernels: KernelTable,
    /// Storage precision of activations and convolution weights.
    precision: Precision,
    pipelines: Arc<Mutex<HashMap<PipelineKey, Slot<wgpu::ComputePipeline>>>>,
    modules: Arc<Mutex<HashMap<String, Slot<wgpu::ShaderModule>>>>,
    allocated: Arc<AllocCounter>,
    startup: Arc<startup::Recorder>,
    disk_cache: Option<Arc<pipeline_cache::DiskPipelineCache>>,
    /// What this context was opened with (a helper device for [`Gpu::compile_ahead`] opens the
    /// same adapter the same way).
    opts: GpuOptions,
    /// Every pipeline created, in creation order, with its creation time in ms.
    created: Arc<Mutex<Vec<(PipelineKey, f64)>>>,
}

/// One cache entry, filled by the first thread that asks for it; the others wait on its lock
/// instead of compiling the same pipeline again (sessions create their pipelines in parallel).
type Slot<T> = Arc<Mutex<Option<T>>>;

/// The entry of `map` for `key`, made empty if missing. The map's lock is held only for the
/// lookup, so different keys are created concurrently.
fn slot<K: std::hash::Hash + Eq, T>(map: &Mutex<HashMap<K, Slot<T>>>, key: K) -> Slot<T> {
    map.lock().unwrap_or_else(|e| e.into_inner()).entry(key).or_default().clone()
}

/// Buffers made through this context's helpers (`storage*`, `uniform`, [`Readback`]), so a
/// benchmark can show that the steady state allocates nothing and report GPU memory.
#[derive(Default)]
struct AllocCounter {
    buffers: std::sync::atomic::AtomicU64,
    bytes: std::sync::atomic::AtomicU64,
}

/// What [`Gpu::allocated`] reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct AllocStats {
    /// Buffers created so far.
    pub buffers: u64,
    /// Their total size in bytes (buffers are never counted down: this is the peak as long as
    /// the owner keeps them, which networks and sessions do).
    pub bytes: u64,
}

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct PipelineKey {
    family: String,
    entry: String,
    constants: Vec<(String, u64)>,
}

/// Rank adapters: discrete GPU, integrated GPU, virtual, then CPU (lavapipe) last.
fn adapter_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl Gpu {
    /// Open the best adapter with the options of the environment ([`GpuOptions::from_env`]):
    /// `TAPVISION_ADAPTER=<substring>` picks one by name, `TAPVISION_KERNELS` the kernel table,
    /// `TAPVISION_PRECISION` the storage precision.
    pub fn new() -> Result<Gpu> {
        Self::with_options(&GpuOptions::from_env()?)
    }

    /// Open the adapter whose name contains `name` (case-insensitive), or the best one; the
    /// other options (kernel table, precision, pipeline cache) from the environment.
    pub fn with_adapter(name: Option<&str>) -> Result<Gpu> {
        let opts = GpuOptions { adapter: name.map(str::to_string), ..GpuOptions::from_env()? };
        Self::with_options(&opts)
    }

    /// Open a device as `opts` asks. f16 needs the GPU table and `SHADER_F16`.
    pub fn with_options(opts: &GpuOptions) -> Result<Gpu> {
        let name = opts.adapter.as_deref();
        let cache_dir = opts.pipeline_cache.as_deref();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        // Deployment is Vulkan (a Jetson, or lavapipe in CI); probing GL/EGL only adds noise.
        // `WGPU_BACKEND` still overrides this.
        if std::env::var_os("WGPU_BACKEND").is_none() {
            desc.backends = wgpu::Backends::VULKAN;
        }
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        let mut adapters: Vec<wgpu::Adapter> = adapters
            .into_iter()
            .filter(|a| a.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS))
            .collect();
        if adapters.is_empty() {
            return Err(Error::NoAdapter(NO_ADAPTER_HINT.to_string()));
        }
        let adapter = match name {
            Some(n) => {
                let n = n.to_lowercase();
                let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
                let pos =
                    adapters.iter().position(|a| a.get_info().name.to_lowercase().contains(&n)).ok_or_else(|| {
                        Error::NoAdapter(format!(
                            "TAPVISION_ADAPTER={n:?} matches no adapter; available: {}",
                            names.join(", ")
                        ))
                    })?;
                adapters.swap_remove(pos)
            }
            None => {
                adapters.sort_by_key(|a| {
                    let i = a.get_info();
                    (adapter_rank(i.device_type), i.backend != wgpu::Backend::Vulkan)
                });
                adapters.swap_remove(0)
            }
        };
        let info = adapter.get_info();
        // Ask for the adapter's own limits: lavapipe offers 32 KiB of workgroup memory and
        // 128 MiB storage bindings, above wgpu's conservative defaults.
        let limits = adapter.limits();
        // Only optional features we know how to use; every kernel keeps a path without them.
        let optional = wgpu::Features::TIMESTAMP_QUERY
            | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS
            | wgpu::Features::SHADER_F16
            | wgpu::Features::SUBGROUP
            | wgpu::Features::SHADER_INT64;
        let mut features = adapter.features() & optional;
        // The disk pipeline cache where the backend has one (Vulkan).
        let cache_dir = cache_dir.filter(|_| adapter.features().contains(wgpu::Features::PIPELINE_CACHE));
        if cache_dir.is_some() {
            features |= wgpu::Features::PIPELINE_CACHE;
        }
        // TAPVISION_NO_INT64=1 runs the kernels a device without 64-bit shader integers runs
        // (the row-quad convolutions instead of the row-octet ones): before/after benchmarks.
        if std::env::var("TAPVISION_NO_INT64").is_ok_and(|v| v == "1") {
            features.remove(wgpu::Features::SHADER_INT64);
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("tapvision"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::Gpu(format!("cannot open {}: {e}", info.name)))?;
        let kernels = opts.kernels.unwrap_or_else(|| choose_table(info.device_type, &limits));
        if opts.precision == Precision::F16 {
            if !features.contains(wgpu::Features::SHADER_F16) {
                return Err(Error::input(format!(
                    "precision f16 needs 16-bit shader floats (SHADER_F16), which {} does not offer; use f32",
                    info.name
                )));
            }
            if kernels != KernelTable::Gpu {
                return Err(Error::input(
                    "precision f16 runs on the gpu kernel table only (TAPVISION_KERNELS=lavapipe was asked)",
                ));
            }
        }
        let disk_cache = cache_dir.map(|dir| Arc::new(pipeline_cache::DiskPipelineCache::open(&device, &info, dir)));
        Ok(Gpu {
            device,
            queue,
            info,
            features,
            limits,
            kernels,
            precision: opts.precision,
            pipelines: Default::default(),
            modules: Default::default(),
            allocated: Default::default(),
            startup: Default::default(),
            disk_cache,
            opts: opts.clone(),
            created: Default::default(),
        })
    }

    /// One line naming the adapter, for logs and benchmark reports.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?}; {} kernels, {})",
            self.info.name,
            self.info.device_type,
            self.info.backend,
            self.kernels.name(),
            self.precision.name()
        )
    }

    /// The preprocessor flags of this device's shaders (`//#if FLAG`): `subgroups` where the
    /// gpu table runs on a device with subgroup operations.
    pub fn shader_flags(&self) -> Vec<&'static str> {
        let subgroups = self.kernels == KernelTable::Gpu && self.features.contains(wgpu::Features::SUBGROUP);
        if subgroups {
            vec!["subgroups"]
        } else {
            vec![]
        }
    }

    /// The kernel table this device runs.
    pub fn kernel_table(&self) -> KernelTable {
        self.kernels
    }

    /// Storage precision of activations and convolution weights.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Bytes of `elements` stored activations or weights.
    pub fn store_len(&self, elements: u64) -> u64 {
        elements * self.precision.bytes()
    }

    /// A storage buffer holding `data` in the storage precision (weights and activations that
    /// the `Store`-typed bindings of the shaders read).
    pub fn storage_store(&self, label: &str, data: &[f32]) -> wgpu::Buffer {
        let bytes = store_bytes(data, self.precision);
        let buf = self.storage(label, bytes.len() as u64);
        self.write(&buf, 0, &bytes);
        buf
    }

    /// Read `len` stored elements (storage precision) from element `offset` as f32.
    pub fn read_store(&self, buf: &wgpu::Buffer, offset: u64, len: usize) -> Result<Vec<f32>> {
        let b = self.precision.bytes();
        let (start, end) = (offset * b, (offset + len as u64) * b);
        // read whole words: copies need 4-byte aligned offsets and sizes
        let (a, z) = (start / 4 * 4, end.div_ceil(4) * 4);
        let words = self.read_u32(buf, a / 4, ((z - a) / 4) as usize)?;
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let skip = (start - a) as usize;
        Ok(load_store_bytes(&bytes[skip..skip + (end - start) as usize], self.precision))
    }

    /// Buffers (and bytes) created through this context's helpers so far.
    pub fn allocated(&self) -> AllocStats {
        use std::sync::atomic::Ordering::Relaxed;
        AllocStats { buffers: self.allocated.buffers.load(Relaxed), bytes: self.allocated.bytes.load(Relaxed) }
    }

    fn count_alloc(&self, bytes: u64) {
        use std::sync::atomic::Ordering::Relaxed;
        self.allocated.buffers.fetch_add(1, Relaxed);
        self.allocated.bytes.fetch_add(bytes, Relaxed);
    }

    pub fn has_timestamps(&self) -> bool {
        self.features.contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// Whether shaders may use 64-bit integers (the row-octet conv kernels, `conv_oct.wgsl`).
    pub fn has_int64(&self) -> bool {
        self.features.contains(wgpu::Features::SHADER_INT64)
    }

    /// Every shader module and pipeline this context created so far, with its wall time.
    pub fn startup_stats(&self) -> startup::StartupStats {
        self.startup.stats()
    }

    /// The disk pipeline cache in use, if any (its file, what it loaded, why it ignored a file).
    pub fn pipeline_cache(&self) -> Option<&pipeline_cache::DiskPipelineCache> {
        self.disk_cache.as_deref()
    }

    /// Write the pipeline cache to disk (after start-up, once the pipelines exist). Returns
    /// the bytes written; 0 without a cache or when the driver gives no data.
    pub fn save_pipeline_cache(&self) -> Result<usize> {
        self.disk_cache.as_ref().map_or(Ok(0), |c| c.save())
    }

    /// The WGSL this device compiles for `shaders/<family>.wgsl`: includes expanded, its
    /// preprocessor flags applied, in the storage precision.
    fn module_source(&self, family: &str) -> Result<String> {
        store_variant(family, shader_source_for(family, &self.shader_flags())?, self.precision)
    }

    fn module(&self, family: &str) -> Result<wgpu::ShaderModule> {
        let slot = slot(&self.modules, family.to_string());
        let mut entry = slot.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = entry.as_ref() {
            return Ok(m.clone());
        }
        let t0 = std::time::Instant::now();
        let src = self.module_source(family)?;
        // Every kernel guards its own indices; naga's extra bounds checks cost a lot on lavapipe.
        // TAPVISION_CHECKED_SHADERS=1 turns them back on for debugging.
        let checked = std::env::var("TAPVISION_CHECKED_SHADERS").is_ok_and(|v| v == "1");
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let desc = wgpu::ShaderModuleDescriptor { label: Some(family), source: wgpu::ShaderSource::Wgsl(src.into()) };
        let module = if checked {
            self.device.create_shader_module(desc)
        } else {
            // SAFETY: the kernels index only inside the bounds they compute and check.
            unsafe { self.device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("shader {family}.wgsl: {e}")));
        }
        self.startup.record(family.to_string(), startup::CreateKind::Module, t0.elapsed());
        *entry = Some(module.clone());
        Ok(module)
    }

    /// The compute pipeline for `entry` in `shaders/<family>.wgsl` with the given override
    /// constants, compiled once per process (bind group layout taken from the shader). Safe to
    /// call from several threads: different pipelines compile concurrently, and a second
    /// request for one being compiled waits for it.
    pub fn pipeline(&self, family: &str, entry: &str, constants: &[(&str, f64)]) -> Result<wgpu::ComputePipeline> {
        let key = PipelineKey {
            family: family.into(),
            entry: entry.into(),
            constants: constants.iter().map(|(k, v)| (k.to_string(), v.to_bits())).collect(),
        };
        let slot = slot(&self.pipelines, key.clone());
        let mut cached = slot.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = cached.as_ref() {
            self.startup.reused();
            return Ok(p.clone());
        }
        let module = self.module(family)?;
        let t0 = std::time::Instant::now();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&format!("{family}::{entry}")),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                zero_initialize_workgroup_memory: false,
            },
            cache: self.disk_cache.as_ref().map(|c| &c.cache),
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("pipeline {family}::{entry}: {e}")));
        }
        let consts: Vec<String> = constants.iter().map(|(k, v)| format!("{k}={v}")).collect();
        self.startup.record(
            format!("{family}::{entry}[{}]", consts.join(",")),
            startup::CreateKind::Pipeline,
            t0.elapsed(),
        );
        self.created.lock().unwrap_or_else(|e| e.into_inner()).push((key, t0.elapsed().as_secs_f64() * 1e3));
        *cached = Some(pipeline.clone());
        Ok(pipeline)
    }

    /// A zeroed storage buffer of `bytes` rounded up to 32 (whole octets: the row-octet conv
    /// kernels read 8 floats at a time), usable as copy source and target.
    pub fn storage(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        self.counted_buffer(label, bytes.max(4).div_ceil(32) * 32, usage)
    }

    /// A storage buffer the GPU writes workgroup counts into for indirect dispatches.
    pub fn indirect(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.counted_buffer(
            label,
            bytes.max(12).div_ceil(4) * 4,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
        )
    }

    fn counted_buffer(&self, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.count_alloc(size);
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage,
            mapped_at_creation: false,
        })
    }

    /// A storage buffer holding `data`.
    pub fn storage_init<T: bytemuck::Pod>(&self, label: &str, data: &[T]) -> wgpu::Buffer {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let buf = self.storage(label, bytes.len() as u64);
        self.write(&buf, 0, data);
        buf
    }

    /// A uniform buffer holding `value` (a generated `shader_types` struct).
    pub fn uniform<T: bytemuck::Pod>(&self, label: &str, value: &T) -> wgpu::Buffer {
        self.uniform_bytes(label, bytemuck::bytes_of(value))
    }

    /// A uniform buffer holding `bytes` (padded to 16).
    pub fn uniform_bytes(&self, label: &str, bytes: &[u8]) -> wgpu::Buffer {
        self.count_alloc((bytes.len() as u64).div_ceil(16) * 16);
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (bytes.len() as u64).div_ceil(16) * 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buf, 0, bytes);
        buf
    }

    /// Upload `data` into `buf` at byte `offset` (padded to a multiple of 4 bytes).
    pub fn write<T: bytemuck::Pod>(&self, buf: &wgpu::Buffer, offset: u64, data: &[T]) {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if bytes.len().is_multiple_of(4) {
            self.queue.write_buffer(buf, offset, bytes);
        } else {
            let mut padded = bytes.to_vec();
            padded.resize(bytes.len().div_ceil(4) * 4, 0);
            self.queue.write_buffer(buf, offset, &padded);
        }
    }

    /// A bind group for `pipeline`'s group 0 with `buffers` at bindings 0, 1, 2, ...
    pub fn bind(&self, pipeline: &wgpu::ComputePipeline, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// A bind group with explicit (buffer, byte offset, byte size) ranges, for views into a
    /// larger buffer. Offsets must respect `min_storage_buffer_offset_alignment`.
    pub fn bind_ranges(
        &self,
        pipeline: &wgpu::ComputePipeline,
        ranges: &[(&wgpu::Buffer, u64, Option<u64>)],
    ) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = ranges
            .iter()
            .enumerate()
            .map(|(i, (b, off, size))| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: b,
                    offset: *off,
                    size: size.and_then(wgpu::BufferSize::new),
                }),
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    pub fn encoder(&self) -> wgpu::CommandEncoder {
        self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None })
    }

    /// Submit and wait until the GPU is idle, surfacing device errors.
    pub fn submit_wait(&self, encoder: wgpu::CommandEncoder) -> Result<()> {
        self.queue.submit([encoder.finish()]);
        self.wait()
    }

    pub fn wait(&self) -> Result<()> {
        self.device.poll(wgpu::PollType::wait_indefinitely()).map(|_| ()).map_err(|e| Error::Gpu(format!("poll: {e}")))
    }

    /// Copy `len` elements of 4 bytes from `buf` (starting at element `offset`) back to the CPU.
    /// Allocates a staging buffer: for tests and one-off CLI work, not per-frame hot paths.
    pub fn read_u32(&self, buf: &wgpu::Buffer, offset: u64, len: usize) -> Result<Vec<u32>> {
        let rb = Readback::new(self, (len * 4) as u64);
        let mut enc = self.encoder();
        rb.copy_from(&mut enc, buf, offset * 4, (len * 4) as u64);
        self.queue.submit([enc.finish()]);
        rb.read(self, len)
    }

    pub fn read_f32(&self, buf: &wgpu::Buffer, offset: u64, len: usize) -> Result<Vec<f32>> {
        Ok(self.read_u32(buf, offset, len)?.into_iter().map(f32::from_bits).collect())
    }
}

/// A persistent staging buffer for reading results back every frame without allocating.
pub struct Readback {
    pub buffer: wgpu::Buffer,
}

impl Readback {
    pub fn new(gpu: &Gpu, bytes: u64) -> Readback {
        gpu.count_alloc(bytes.max(4).div_ceil(4) * 4);
        let buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes.max(4).div_ceil(4) * 4,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Readback { buffer }
    }

    /// Record a copy of `bytes` from `src` (at byte `src_offset`) into the staging buffer.
    pub fn copy_from(&self, enc: &mut wgpu::CommandEncoder, src: &wgpu::Buffer, src_offset: u64, bytes: u64) {
        enc.copy_buffer_to_buffer(src, src_offset, &self.buffer, 0, bytes.div_ceil(4) * 4);
    }

    /// Wait for submitted work and return the first `len` u32 words.
    pub fn read(&self, gpu: &Gpu, len: usize) -> Result<Vec<u32>> {
        let bytes = (len * 4) as u64;
        let slice = self.buffer.slice(0..bytes.max(4));
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        gpu.wait()?;
        rx.recv().map_err(|e| Error::Gpu(format!("map: {e}")))?.map_err(|e| Error::Gpu(format!("map: {e}")))?;
        let out = {
            let view = slice.get_mapped_range().map_err(|e| Error::Gpu(format!("map: {e}")))?;
            bytemuck::cast_slice::<u8, u32>(&view[..len * 4]).to_vec()
        };
        self.buffer.unmap();
        Ok(out)
    }
}

/// Record one compute dispatch (its own pass) into `enc`.
pub fn dispatch(
    enc: &mut wgpu::CommandEncoder,
    pipeline: &wgpu::ComputePipeline,
    bind: &wgpu::BindGroup,
    workgroups: [u32; 3],
) {
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind, &[]);
    pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
}

/// Workgroup count covering `n` items with groups of `size`, split over x and y when `n`
/// exceeds the 65 535 per-dimension limit.
pub fn groups_1d(n: u32, size: u32) -> [u32; 3] {
    let g = n.div_ceil(size).max(1);
    if g <= 65535 {
        [g, 1, 1]
    } else {
        let y = g.div_ceil(65535);
        [g.div_ceil(y), y, 1]
    }
}
