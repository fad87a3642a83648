//! Which kernels a device runs, and in which storage precision.
//!
//! Two kernel tables exist. [`KernelTable::Lavapipe`] is shaped for Mesa's CPU Vulkan driver
//! (each invocation walks a row segment for 8–16 channels with wide 64-bit loads, workgroups
//! sized so a few CPU threads stay busy). [`KernelTable::Gpu`] is shaped for SIMT hardware:
//! convolutions as workgroup-tiled implicit GEMM, every other layer one output per invocation
//! with neighbouring invocations on neighbouring addresses. [`choose_table`] picks one from the
//! adapter's type and limits; `TAPVISION_KERNELS=lavapipe|gpu` overrides it (tests force the GPU
//! table on lavapipe, so CI proves it correct without a GPU).
//!
//! [`Precision`] is the storage type of activations and convolution weights. `f16` halves the
//! bytes every layer moves and accumulates in f32; it needs the GPU table and the device's
//! `SHADER_F16`. A shader takes part by declaring `alias Store = f32;` and loading through
//! `f32(..)` / storing through `Store(..)`: the f16 variant of its module is the same text with
//! that one line changed and `enable f16;` in front ([`store_variant`]).
use crate::error::{Error, Result};

/// The storage precision of activations and convolution weights.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Precision {
    #[default]
    F32,
    F16,
}

impl Precision {
    pub fn parse(s: &str) -> Result<Precision> {
        match s {
            "f32" | "fp32" => Ok(Precision::F32),
            "f16" | "fp16" => Ok(Precision::F16),
            _ => Err(Error::input(format!("precision {s:?}: expected f32 or f16"))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
        }
    }

    /// Bytes of one stored element.
    pub fn bytes(self) -> u64 {
        match self {
            Precision::F32 => 4,
            Precision::F16 => 2,
        }
    }
}

/// The kernel families a device runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KernelTable {
    /// Row-segment kernels for Mesa lavapipe (and other CPU drivers).
    Lavapipe,
    /// Workgroup-tiled kernels for GPUs.
    Gpu,
}

impl KernelTable {
    pub fn parse(s: &str) -> Result<KernelTable> {
        match s {
            "lavapipe" | "cpu" => Ok(KernelTable::Lavapipe),
            "gpu" => Ok(KernelTable::Gpu),
            _ => Err(Error::input(format!("kernel table {s:?}: expected lavapipe or gpu"))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            KernelTable::Lavapipe => "lavapipe",
            KernelTable::Gpu => "gpu",
        }
    }
}

/// Workgroup limits the GPU table's kernels need: 256 invocations (16×16 tiles) and 16 KiB of
/// workgroup memory (two f32 operand tiles with room to spare).
const GPU_TABLE_INVOCATIONS: u32 = 256;
const GPU_TABLE_WORKGROUP_BYTES: u32 = 16 * 1024;

/// The table for an adapter of type `kind` with `limits`:
///
/// | adapter | table |
/// |---|---|
/// | CPU (lavapipe, SwiftShader) | `lavapipe` |
/// | discrete, integrated or virtual GPU with 256 invocations and 16 KiB of workgroup memory | `gpu` |
/// | anything else | `lavapipe` (its kernels ask least of the device) |
pub fn choose_table(kind: wgpu::DeviceType, limits: &wgpu::Limits) -> KernelTable {
    let gpu_like =
        matches!(kind, wgpu::DeviceType::DiscreteGpu | wgpu::DeviceType::IntegratedGpu | wgpu::DeviceType::VirtualGpu);
    let fits = limits.max_compute_invocations_per_workgroup >= GPU_TABLE_INVOCATIONS
        && limits.max_compute_workgroup_size_x >= 16
        && limits.max_compute_workgroup_size_y >= 16
        && limits.max_compute_workgroup_storage_size >= GPU_TABLE_WORKGROUP_BYTES;
    if gpu_like && fits {
        KernelTable::Gpu
    } else {
        KernelTable::Lavapipe
    }
}

/// The line (alone on its line) a shader that has an f16 variant declares. A shader that uses
/// `Store` but runs in f32 only (lavapipe's table) adds a comment to the line, so it is not this
/// line.
pub const STORE_F32: &str = "alias Store = f32;";
const STORE_F16: &str = "alias Store = f16;";

/// Whether `src` (an expanded shader) declares [`STORE_F32`] on a line of its own: it has an
/// f16 variant.
pub fn has_f16_variant(src: &str) -> bool {
    src.lines().any(|l| l.trim() == STORE_F32)
}

/// The source of `family` for `precision`: unchanged for f32; for f16 the [`STORE_F32`] line
/// becomes `alias Store = f16;` with `enable f16;` in front. A shader without the line has no
/// f16 variant.
pub fn store_variant(family: &str, src: String, precision: Precision) -> Result<String> {
    match precision {
        Precision::F32 => Ok(src),
        Precision::F16 => {
            if src.lines().filter(|l| l.trim() == STORE_F32).count() != 1 {
                return Err(Error::Gpu(format!(
                    "shader {family}.wgsl has no f16 variant (it does not declare `{STORE_F32}` once, alone on its line)"
                )));
            }
            let body: Vec<&str> = src.lines().map(|l| if l.trim() == STORE_F32 { STORE_F16 } else { l }).collect();
            Ok(format!("enable f16;\n{}\n", body.join("\n")))
        }
    }
}

/// `data` as the bytes of `precision` (f16: rounded to nearest even).
pub fn store_bytes(data: &[f32], precision: Precision) -> Vec<u8> {
    match precision {
        Precision::F32 => bytemuck::cast_slice(data).to_vec(),
        Precision::F16 => data.iter().flat_map(|&v| half::f16::from_f32(v).to_le_bytes()).collect(),
    }
}

/// The f32 values of `bytes` stored in `precision`.
pub fn load_store_bytes(bytes: &[u8], precision: Precision) -> Vec<f32> {
    match precision {
        Precision::F32 => bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
        Precision::F16 => bytes.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
    }
}

/// What a user asked for (CLI flags, environment), resolved against the adapter by
/// [`super::Gpu::with_options`].
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Substring of the adapter name (`TAPVISION_ADAPTER`).
    pub adapter: Option<String>,
    /// The kernel table; `None` chooses by [`choose_table`] (`TAPVISION_KERNELS`).
    pub kernels: Option<KernelTable>,
    /// Storage precision (`TAPVISION_PRECISION`, `--precision`).
    pub precision: Precision,
    /// Folder of the disk pipeline cache (`TAPVISION_PIPELINE_CACHE`, else the user's cache
    /// folder; `None`: no disk cache, the default for library users and tests).
    pub pipeline_cache: Option<std::path::PathBuf>,
}

impl GpuOptions {
    /// `TAPVISION_ADAPTER`, `TAPVISION_KERNELS`, `TAPVISION_PRECISION` and
    /// `TAPVISION_PIPELINE_CACHE`; unset or empty means the default.
    pub fn from_env() -> Result<GpuOptions> {
        let var = |k: &str| std::env::var(k).ok().filter(|s| !s.is_empty());
        let kernels = var("TAPVISION_KERNELS")
            .map(|s| KernelTable::parse(&s).map_err(|e| Error::input(format!("TAPVISION_KERNELS: {e}"))))
            .transpose()?;
        let precision = var("TAPVISION_PRECISION")
            .map(|s| Precision::parse(&s).map_err(|e| Error::input(format!("TAPVISION_PRECISION: {e}"))))
            .transpose()?
            .unwrap_or_default();
        Ok(GpuOptions {
            adapter: var("TAPVISION_ADAPTER"),
            kernels,
            precision,
            pipeline_cache: super::pipeline_cache::cache_dir_from_env(),
        })
    }

    /// The same options with `precision` where it is given (a CLI flag over the environment).
    pub fn with_precision(mut self, precision: Option<Precision>) -> GpuOptions {
        if let Some(p) = precision {
            self.precision = p;
        }
        self
    }
}
