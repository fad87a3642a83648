//! What start-up costs: every shader module and compute pipeline a [`super::Gpu`] created, with
//! its wall time, so the CLI (`TAPVISION_STARTUP_TRACE=1`) and benchmarks can show where the
//! seconds go. The library only records; it never prints.
use std::sync::Mutex;
use std::time::Duration;

/// One shader module or pipeline creation.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CreateEvent {
    /// `conv_oct` for a module, `conv_oct::conv3x3o` plus its constants for a pipeline.
    pub name: String,
    pub kind: CreateKind,
    /// Wall time of the creation call (WGSL parse and validation for a module; naga's
    /// SPIR-V output and the driver's pipeline creation for a pipeline).
    pub ms: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum CreateKind {
    Module,
    Pipeline,
}

/// Totals over [`CreateEvent`]s plus the lookups answered from memory.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StartupStats {
    pub modules: usize,
    pub module_ms: f64,
    pub pipelines: usize,
    /// Summed over threads: with parallel creation this exceeds the wall time.
    pub pipeline_ms: f64,
    /// `Gpu::pipeline` calls answered by a pipeline made earlier in this process.
    pub pipeline_reuses: u64,
    pub events: Vec<CreateEvent>,
    /// Every [`super::Gpu::compile_ahead`] that compiled something or could not run.
    pub compile_ahead: Vec<super::CompileAhead>,
}

#[derive(Default)]
pub(super) struct Recorder {
    events: Mutex<Vec<CreateEvent>>,
    reuses: std::sync::atomic::AtomicU64,
    compile_ahead: Mutex<Vec<super::CompileAhead>>,
}

impl Recorder {
    pub(super) fn record(&self, name: String, kind: CreateKind, took: Duration) {
        let ev = CreateEvent { name, kind, ms: took.as_secs_f64() * 1e3 };
        // A poisoned lock only means another thread panicked mid-push; the list is still valid.
        self.events.lock().unwrap_or_else(|e| e.into_inner()).push(ev);
    }

    pub(super) fn compiled_ahead(&self, report: super::CompileAhead) {
        self.compile_ahead.lock().unwrap_or_else(|e| e.into_inner()).push(report);
    }

    pub(super) fn reused(&self) {
        self.reuses.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }

    pub(super) fn stats(&self) -> StartupStats {
        let events = self.events.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let sum = |k: CreateKind| events.iter().filter(|e| e.kind == k).map(|e| e.ms).sum::<f64>();
        let count = |k: CreateKind| events.iter().filter(|e| e.kind == k).count();
        StartupStats {
            modules: count(CreateKind::Module),
            module_ms: sum(CreateKind::Module),
            pipelines: count(CreateKind::Pipeline),
            pipeline_ms: sum(CreateKind::Pipeline),
            pipeline_reuses: self.reuses.load(std::sync::atomic::Ordering::Relaxed),
            events,
            compile_ahead: self.compile_ahead.lock().unwrap_or_else(|e| e.into_inner()).clone(),
        }
    }
}
