//! How long one compute pipeline takes to create (the driver's per-process work, which no disk
//! cache holds on lavapipe 22.3): `cargo run --release --example pipeline_probe -- SHADER ENTRY
//! [K=V,K=V ...]...`. SHADER is a family of `shaders/` (`conv_oct`, includes expanded as the
//! engine does) or a path to a `.wgsl` file, e.g. one written with `--dump FILE` and edited, to
//! try a change without rebuilding. Each constant set is created in turn (`--repeat N` times).
//! `--dispatch` (families only) also times the first dispatch, where lavapipe compiles the
//! machine code: run it with `MESA_SHADER_CACHE_DISABLE=true` to time that compile.
use std::time::Instant;
use tapvision::gpu::{shader_source_for, Gpu};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let take_opt = |args: &mut Vec<String>, name: &str| -> Option<String> {
        let i = args.iter().position(|a| a == name)?;
        let v = args.get(i + 1).cloned();
        args.drain(i..(i + 2).min(args.len()));
        v
    };
    let dump = take_opt(&mut args, "--dump");
    let repeat: usize = take_opt(&mut args, "--repeat").map(|v| v.parse()).transpose()?.unwrap_or(1);
    let dispatch = match args.iter().position(|a| a == "--dispatch") {
        Some(i) => {
            args.remove(i);
            true
        }
        None => false,
    };
    let [shader, entry, sets @ ..] = args.as_slice() else {
        return Err("usage: pipeline_probe SHADER ENTRY [K=V,...]... [--repeat N] [--dump FILE] [--dispatch]".into());
    };
    if dispatch && shader.ends_with(".wgsl") {
        return Err("--dispatch takes a family of shaders/, not a .wgsl file".into());
    }
    let gpu = Gpu::new()?;
    let src = if shader.ends_with(".wgsl") {
        std::fs::read_to_string(shader)?
    } else {
        shader_source_for(shader, &gpu.shader_flags())?
    };
    if let Some(path) = dump {
        std::fs::write(&path, &src)?;
        eprintln!("wrote {path}");
    }
    let t = Instant::now();
    let desc = wgpu::ShaderModuleDescriptor { label: None, source: wgpu::ShaderSource::Wgsl(src.into()) };
    // SAFETY: as `Gpu`'s own modules (the kernels check their indices).
    let module = unsafe { gpu.device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) };
    eprintln!("module {:8.1} ms  {}", t.elapsed().as_secs_f64() * 1e3, gpu.describe());
    let sets: Vec<&str> = if sets.is_empty() { vec![""] } else { sets.iter().map(String::as_str).collect() };
    for set in sets {
        let mut constants = Vec::new();
        for kv in set.split(',').filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| format!("constant `{kv}` is not K=V"))?;
            constants.push((k, v.parse::<f64>()?));
        }
        for _ in 0..repeat {
            let t = Instant::now();
            let _pipeline = gpu.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: None,
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    zero_initialize_workgroup_memory: false,
                },
                cache: None,
            });
            eprintln!("create {:8.1} ms  {entry}[{set}]", t.elapsed().as_secs_f64() * 1e3);
            if dispatch {
                // The engine's own pipeline (created again, through its cache), then its
                // first dispatch: the machine-code compile, or a shader cache hit.
                gpu.pipeline(shader, entry, &constants)?;
                let t = Instant::now();
                gpu.compile_pipeline(shader, entry, &constants)?;
                eprintln!("first dispatch {:8.1} ms  {entry}[{set}]", t.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    Ok(())
}
