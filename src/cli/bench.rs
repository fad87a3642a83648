//! `tapvision bench --weights W --imgsz 640[,384] --runs N [--json [PATH]]`: forward-pass
//! timing on the available adapter (design.md §8).
//!
//! Warm-up runs first (pipeline compilation happens on first use), then N timed forward passes
//! (upload of a fixed random input, the whole pass, read-back of the outputs: what `forward`
//! costs a caller), then one profiled pass for the per-layer table (GPU timestamps, or
//! per-dispatch CPU timing when the adapter has none). Reports median/min/max ms, effective
//! GFLOP/s (useful FLOPs of the model ÷ median time), the memory plan, the GPU memory made
//! through the context, and the buffers created during the timed runs (0: the steady state
//! allocates nothing).
use super::info::parse_imgsz;
use super::values::int_in;
use crate::gpu::profiler::Profiler;
use crate::nn::Network;
use crate::{Error, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
// A negative number is a value (and then a range error naming its option), not a flag.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Weights file (.safetensors, design.md §3.3).
    #[arg(long)]
    pub weights: PathBuf,
    /// Input size: `640` (square) or `H,W` (`384,640` is a 16:9 landscape frame).
    #[arg(long, default_value = "640")]
    pub imgsz: String,
    /// Timed forward passes.
    #[arg(long, default_value_t = 10, value_parser = int_in::<u32>(1..=100_000))]
    pub runs: u32,
    /// Untimed warm-up passes before the timed ones.
    #[arg(long, default_value_t = 2, value_parser = int_in::<u32>(0..=100_000))]
    pub warmup: u32,
    /// Write the results as JSON to PATH (`-` or no value: standard output, instead of the text report).
    #[arg(long, num_args = 0..=1, default_missing_value = "-")]
    pub json: Option<PathBuf>,
    /// Rows of the per-layer table in the text report (slowest first; 0 = all).
    #[arg(long, default_value_t = 15)]
    pub top: usize,
    #[command(flatten)]
    pub device: super::values::DeviceArgs,
}

#[derive(serde::Serialize)]
struct LayerTime {
    index: usize,
    module: String,
    ms: f64,
    gflops: f64,
    gflop_per_s: f64,
    gb_per_s: f64,
    dispatches: usize,
}

/// One dispatch of the profiled pass (the kernel-level view under the per-layer table).
#[derive(serde::Serialize)]
struct KernelTime {
    layer: usize,
    label: String,
    ms: f64,
    gflop_per_s: f64,
}

#[derive(serde::Serialize)]
struct Report {
    adapter: String,
    /// The kernel table (`lavapipe`, `gpu`) and the storage precision (`f32`, `f16`).
    kernel_table: &'static str,
    precision: &'static str,
    weights: String,
    imgsz: [u32; 2],
    runs: u32,
    median_ms: f64,
    min_ms: f64,
    max_ms: f64,
    /// Effective GFLOP/s: model FLOPs / median time.
    gflops: f64,
    model_gflop: f64,
    timing: crate::gpu::profiler::TimingSource,
    profiled_total_ms: f64,
    layers: Vec<LayerTime>,
    /// Every dispatch of the profiled pass, in execution order.
    kernels: Vec<KernelTime>,
    activation_bytes_with_reuse: u64,
    activation_bytes_without_reuse: u64,
    pooled_buffers: usize,
    weight_bytes: u64,
    /// GPU bytes of the uploaded weights (the kernels' layouts, some weights in two).
    weight_bytes_uploaded: u64,
    gpu_bytes_allocated: u64,
    buffers_created_during_timed_runs: u64,
}

pub fn run(args: Args) -> Result<()> {
    let (h, w) = parse_imgsz(&args.imgsz)?;
    if let Some(p) = args.json.as_ref().filter(|p| p.as_os_str() != "-") {
        super::outputs::refuse_overwriting_inputs(std::slice::from_ref(&args.weights), std::slice::from_ref(p))?;
    }
    let gpu = args.device.open()?;
    let mut net = Network::load(&gpu, &args.weights)?;
    // Everything allocated so far is the uploaded weights, in every layout the kernels read.
    let weights_uploaded = gpu.allocated().bytes;
    // A fixed pseudo-random image in 0..1 (timing does not depend on the values).
    let n = 3 * h as usize * w as usize;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let images: Vec<f32> = (0..n)
        .map(|_| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 40) as f32 / (1u64 << 24) as f32
        })
        .collect();
    for _ in 0..args.warmup.max(1) {
        net.forward(&images, h, w)?;
    }
    let before = gpu.allocated();
    let mut times = Vec::with_capacity(args.runs as usize);
    for _ in 0..args.runs {
        let t = std::time::Instant::now();
        net.forward(&images, h, w)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let after = gpu.allocated();
    let modules: Vec<String> = net.spec().layers.iter().map(|l| l.module.name().to_string()).collect();
    let weight_bytes = net.meta().weight_bytes;
    let s = net.session(h, w)?;
    let flops = s.flops() as f64;
    let mut sorted = times.clone();
    // sorts `sorted` too, for the min and max below
    let median = crate::stats::median(&mut sorted).unwrap_or(f64::NAN);
    // Per-layer table from one profiled pass (after a warm profiled pass).
    let prof = Profiler::new(&gpu, s.dispatches().len());
    prof.run(s.dispatches())?;
    let per = prof.run(s.dispatches())?;
    let nl = modules.len();
    let mut layers: Vec<LayerTime> = (0..nl)
        .map(|i| LayerTime {
            index: i,
            module: modules[i].clone(),
            ms: 0.0,
            gflops: 0.0,
            gflop_per_s: 0.0,
            gb_per_s: 0.0,
            dispatches: 0,
        })
        .collect();
    let mut bytes = vec![0u64; nl];
    let mut kernels = Vec::with_capacity(per.len());
    for ((d, &l), &ms) in s.dispatches().iter().zip(s.dispatch_layers()).zip(&per) {
        kernels.push(KernelTime {
            layer: l,
            label: d.label.clone(),
            ms,
            gflop_per_s: if ms > 0.0 { d.flops as f64 / 1e6 / ms } else { 0.0 },
        });
        layers[l].ms += ms;
        layers[l].gflops += d.flops as f64 / 1e9;
        layers[l].dispatches += 1;
        bytes[l] += d.bytes;
    }
    for (l, b) in layers.iter_mut().zip(&bytes) {
        if l.ms > 0.0 {
            l.gflop_per_s = l.gflops / (l.ms / 1e3);
            l.gb_per_s = *b as f64 / 1e9 / (l.ms / 1e3);
        }
    }
    let report = Report {
        adapter: gpu.describe(),
        kernel_table: gpu.kernel_table().name(),
        precision: gpu.precision().name(),
        weights: args.weights.display().to_string(),
        imgsz: [h, w],
        runs: args.runs,
        median_ms: median,
        min_ms: sorted[0],
        max_ms: *sorted.last().unwrap(),
        gflops: flops / 1e9 / (median / 1e3),
        model_gflop: flops / 1e9,
        timing: prof.source(),
        profiled_total_ms: per.iter().sum(),
        kernels,
        activation_bytes_with_reuse: s.plan.bytes_with_reuse,
        activation_bytes_without_reuse: s.plan.bytes_without_reuse,
        pooled_buffers: s.plan.buffers.len(),
        weight_bytes,
        weight_bytes_uploaded: weights_uploaded,
        gpu_bytes_allocated: after.bytes,
        buffers_created_during_timed_runs: after.buffers - before.buffers,
        layers,
    };
    match &args.json {
        Some(p) => {
            let text = serde_json::to_string_pretty(&report).map_err(|e| Error::input(e.to_string()))?;
            if p.as_os_str() == "-" {
                println!("{text}");
            } else {
                crate::files::write_file(p, text.as_bytes())?;
                print_text(&report, args.top);
            }
        }
        None => print_text(&report, args.top),
    }
    Ok(())
}

fn mib(b: u64) -> f64 {
    b as f64 / (1024.0 * 1024.0)
}

fn print_text(r: &Report, top: usize) {
    println!("adapter: {}", r.adapter);
    println!("model: {} at {}×{} (h×w), {:.2} GFLOP per pass", r.weights, r.imgsz[0], r.imgsz[1], r.model_gflop);
    println!(
        "forward ({} runs): median {:.2} ms, min {:.2} ms, max {:.2} ms, {:.2} GFLOP/s effective",
        r.runs, r.median_ms, r.min_ms, r.max_ms, r.gflops
    );
    println!(
        "memory: activations {:.1} MiB in {} pooled buffers ({:.1} MiB without reuse), weights {:.1} MiB \
         ({:.1} MiB uploaded), {:.1} MiB of GPU buffers in all; {} buffers created during the timed runs",
        mib(r.activation_bytes_with_reuse),
        r.pooled_buffers,
        mib(r.activation_bytes_without_reuse),
        mib(r.weight_bytes),
        mib(r.weight_bytes_uploaded),
        mib(r.gpu_bytes_allocated),
        r.buffers_created_during_timed_runs
    );
    println!("per layer ({:?}, profiled pass {:.2} ms):", r.timing, r.profiled_total_ms);
    println!("{:>4} {:<12} {:>10} {:>8} {:>10} {:>8} {:>5}", "idx", "module", "ms", "GFLOP", "GFLOP/s", "GB/s", "disp");
    let mut order: Vec<&LayerTime> = r.layers.iter().collect();
    order.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    let n = if top == 0 { order.len() } else { top.min(order.len()) };
    for l in &order[..n] {
        println!(
            "{:>4} {:<12} {:>10.3} {:>8.3} {:>10.2} {:>8.2} {:>5}",
            l.index, l.module, l.ms, l.gflops, l.gflop_per_s, l.gb_per_s, l.dispatches
        );
    }
}
