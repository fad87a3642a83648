//! Start-up feedback for the subcommands that open the GPU and a model: one progress line on
//! stderr once start-up has taken a second (a first run on a machine compiles every GPU
//! pipeline, which takes a minute on lavapipe), and with `TAPVISION_STARTUP_TRACE=1` a table
//! of where the time went (phases, then the slowest pipeline creations).
use crate::gpu::Gpu;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// After this long without being finished, start-up says what it is doing.
const PROGRESS_AFTER: Duration = Duration::from_secs(1);

pub struct Startup {
    t0: Instant,
    last: Instant,
    phases: Vec<(&'static str, f64)>,
    /// `TAPVISION_STARTUP_TRACE`: 0 off, else how many of the slowest pipelines to list.
    trace: usize,
    stop: Option<mpsc::Sender<()>>,
    waiter: Option<std::thread::JoinHandle<bool>>,
}

impl Startup {
    /// Start the clock (and the progress timer).
    pub fn begin() -> Startup {
        let trace = match std::env::var("TAPVISION_STARTUP_TRACE").as_deref() {
            Ok("1") => 10,
            Ok("all") => usize::MAX,
            _ => 0,
        };
        let (tx, rx) = mpsc::channel::<()>();
        let waiter = std::thread::spawn(move || {
            if rx.recv_timeout(PROGRESS_AFTER) == Err(mpsc::RecvTimeoutError::Timeout) {
                eprint!("tapvision: starting up (preparing GPU pipelines; the first run on a machine takes longest)…");
                true
            } else {
                false
            }
        });
        let now = Instant::now();
        Startup { t0: now, last: now, phases: Vec::new(), trace, stop: Some(tx), waiter: Some(waiter) }
    }

    /// Stop the progress timer; if its line is out, end it with `tail`.
    fn end_progress(&mut self, tail: &str) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if self.waiter.take().and_then(|w| w.join().ok()).unwrap_or(false) {
            eprintln!("{tail}");
        }
    }

    /// Close one phase of start-up (for the trace).
    pub fn phase(&mut self, name: &'static str) {
        let now = Instant::now();
        self.phases.push((name, (now - self.last).as_secs_f64() * 1e3));
        self.last = now;
    }

    /// Start-up is over: end the progress line, save the pipeline cache, print the trace.
    pub fn finish(mut self, gpu: &Gpu) {
        let total = self.t0.elapsed().as_secs_f64();
        self.end_progress(&format!(" ready after {total:.1} s"));
        if let Some(w) = gpu.pipeline_cache().and_then(|c| c.warning.as_deref()) {
            eprintln!("warning: {w}");
        }
        let t = Instant::now();
        let saved = gpu.save_pipeline_cache();
        if let Err(e) = &saved {
            eprintln!("warning: pipeline cache not saved: {e}");
        }
        if self.trace == 0 {
            return;
        }
        let save_ms = t.elapsed().as_secs_f64() * 1e3;
        let st = gpu.startup_stats();
        eprintln!("start-up trace ({}):", gpu.describe());
        for (name, ms) in &self.phases {
            eprintln!("  {ms:9.1} ms  {name}");
        }
        eprintln!(
            "  {:9.1} ms  total; {} pipelines created ({:.1} ms summed over threads), {} reused, {} shader modules ({:.1} ms)",
            total * 1e3,
            st.pipelines,
            st.pipeline_ms,
            st.pipeline_reuses,
            st.modules,
            st.module_ms
        );
        match gpu.pipeline_cache() {
            Some(c) => eprintln!(
                "  pipeline cache {}: loaded {} bytes, saved {} bytes in {save_ms:.1} ms",
                c.path().display(),
                c.loaded_bytes,
                saved.unwrap_or(0)
            ),
            None => eprintln!("  pipeline cache: off"),
        }
        for c in &st.compile_ahead {
            eprintln!(
                "  {:9.1} ms  compile ahead: {} pipelines on this device and {} helper device{}{}",
                c.ms,
                c.pipelines,
                c.helpers,
                if c.helpers == 1 { "" } else { "s" },
                c.note.as_deref().map(|n| format!(" ({n})")).unwrap_or_default()
            );
        }
        let mut ev = st.events;
        ev.sort_by(|a, b| b.ms.total_cmp(&a.ms));
        for e in ev.iter().take(self.trace) {
            eprintln!("  {:9.1} ms  create {}", e.ms, e.name);
        }
    }
}

impl Drop for Startup {
    /// Start-up failed (an error is on its way to stderr): end the progress line first.
    fn drop(&mut self) {
        self.end_progress("");
    }
}
