//! The start-up budget of the lavapipe kernel table: every compute pipeline a session needs is
//! created again in every process (lavapipe caches none of that work) and compiled at every
//! cold start, so the number of distinct pipelines is what start-up costs (docs/engine.md,
//! "Start-up and the pipeline cache"). The bundled model's session must stay within that budget,
//! and the row kernels must make one pipeline per kernel variant, not one per layer size.
use tapvision::gpu::startup::CreateKind;
use tapvision::gpu::{Gpu, GpuOptions, KernelTable};
use tapvision::nn::Network;

/// Pipelines of YOLOv8n-rubber's session at 384x640 on the lavapipe table: 25 in the build of
/// 2026-12-21, 43 when the row kernels' workgroup size was picked per layer.
const PIPELINE_BUDGET: usize = 27;

#[test]
fn bundled_model_session_stays_within_the_pipeline_budget() {
    let gpu = Gpu::with_options(&GpuOptions { kernels: Some(KernelTable::Lavapipe), ..Default::default() })
        .expect("a Vulkan adapter (install mesa-vulkan-drivers)");
    let weights = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/yolov8n-rubber.safetensors");
    let mut net = Network::load(&gpu, &weights).unwrap();
    let dispatches = net.session(384, 640).unwrap().dispatches().len();
    let st = gpu.startup_stats();
    let names: Vec<&str> =
        st.events.iter().filter(|e| e.kind == CreateKind::Pipeline).map(|e| e.name.as_str()).collect();
    assert_eq!(names.len(), st.pipelines, "every pipeline is recorded once");
    assert!(
        st.pipelines <= PIPELINE_BUDGET,
        "{} pipelines for {dispatches} dispatches (budget {PIPELINE_BUDGET}):\n{}",
        st.pipelines,
        names.join("\n")
    );
    // Row kernels: the same kernel variant never appears with two workgroup sizes.
    let mut variants: Vec<String> = names
        .iter()
        .filter(|n| n.contains("WG="))
        .map(|n| n.split(',').filter(|kv| !kv.starts_with("WG=")).collect::<Vec<_>>().join(","))
        .collect();
    let n = variants.len();
    variants.sort();
    variants.dedup();
    assert_eq!(variants.len(), n, "row kernel variants created for several workgroup sizes:\n{}", names.join("\n"));
    assert!(dispatches > 3 * st.pipelines, "pipelines are shared by layers ({dispatches} dispatches)");
}
