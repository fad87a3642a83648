//! Where start-up goes, one phase at a time: `cargo run --release --example startup_probe --
//! [WEIGHTS] [H W]`. Opens the device, loads the weights, builds the session (every pipeline
//! it needs) and then submits the first forward pass one dispatch at a time, so the driver's
//! compile on first use of a pipeline (lavapipe compiles at the first dispatch) shows per
//! dispatch. Run it with `MESA_SHADER_CACHE_DIR` pointed at an empty folder for a cold start.
use std::time::Instant;
use tapvision::gpu::Gpu;
use tapvision::nn::Network;

fn main() -> tapvision::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let weights = args.first().cloned().unwrap_or_else(|| "models/yolov8n-rubber.safetensors".into());
    let h: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(384);
    let w: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(640);
    let t = Instant::now();
    let gpu = Gpu::new()?;
    eprintln!("device open      {:8.1} ms  {}", t.elapsed().as_secs_f64() * 1e3, gpu.describe());
    let t = Instant::now();
    let mut net = Network::load(&gpu, std::path::Path::new(&weights))?;
    eprintln!("weights upload   {:8.1} ms", t.elapsed().as_secs_f64() * 1e3);
    let t = Instant::now();
    let n = net.session(h, w)?.dispatches().len();
    let st = gpu.startup_stats();
    eprintln!(
        "session build    {:8.1} ms  {n} dispatches, {} pipelines ({:.1} ms summed), {} reuses, {} modules ({:.1} ms)",
        t.elapsed().as_secs_f64() * 1e3,
        st.pipelines,
        st.pipeline_ms,
        st.pipeline_reuses,
        st.modules,
        st.module_ms
    );
    let mut ev = st.events.clone();
    ev.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    for e in &ev {
        eprintln!("  create {:8.1} ms  {}", e.ms, e.name);
    }
    let s = net.session(h, w)?;
    let t = Instant::now();
    let mut first = Vec::new();
    for d in s.dispatches() {
        let t1 = Instant::now();
        let mut enc = gpu.encoder();
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
            d.record(&mut pass);
        }
        gpu.submit_wait(enc)?;
        first.push((t1.elapsed().as_secs_f64() * 1e3, d.label.clone()));
    }
    eprintln!("first forward    {:8.1} ms  (one submit per dispatch)", t.elapsed().as_secs_f64() * 1e3);
    let t = Instant::now();
    let mut enc = gpu.encoder();
    s.record(&mut enc);
    gpu.submit_wait(enc)?;
    eprintln!("second forward   {:8.1} ms  (one submit)", t.elapsed().as_secs_f64() * 1e3);
    if let Some(c) = gpu.pipeline_cache() {
        let n = gpu.save_pipeline_cache()?;
        eprintln!(
            "pipeline cache   {}: loaded {} bytes, saved {n} bytes{}",
            c.path().display(),
            c.loaded_bytes,
            c.warning.as_deref().map(|w| format!(" ({w})")).unwrap_or_default()
        );
    }
    first.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (ms, l) in first.iter().take(25) {
        eprintln!("  first dispatch {ms:8.1} ms  {l}");
    }
    Ok(())
}
