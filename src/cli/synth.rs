//! `tapvision synth`: render a synthetic RGB-D data set with exact truth (docs/design.md §7).
use super::values::{fraction_or_ratio, int_in, min_max_in, wxh_in};
use crate::synth::dataset::{remove_dataset, COLOR_SIDE, MAX_FRAMES};
use crate::synth::scene::DISTANCE_MM;
use crate::synth::{write_dataset, Lighting, SceneRanges, StyleSet, SynthOptions};
use crate::{Error, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
// A negative number is a value (and then a range error naming its option), not a flag.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Output folder (created); see docs/synth-eval.md for the layout.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the data set already in --out: its frames, images, labels, annotations and
    /// manifest are removed first (without it, synth refuses to write into a data set).
    #[arg(long)]
    pub overwrite: bool,
    /// Number of frames.
    #[arg(long, default_value_t = 10, value_parser = int_in::<usize>(1..=MAX_FRAMES))]
    pub count: usize,
    /// Data-set seed: the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Train/val split: a train fraction (0.8) or a ratio (80/20).
    #[arg(long, default_value = "0.8", value_parser = fraction_or_ratio)]
    pub split: f64,
    /// Colour image size WxH (the depth image is 512x424, or this size with --registered).
    #[arg(long, default_value = "1920x1080", value_parser = wxh_in(COLOR_SIDE))]
    pub size: (u32, u32),
    /// Force one lighting mode (sunny, cloudy, night); default: drawn per frame.
    #[arg(long)]
    pub lighting: Option<String>,
    /// Force one tapping age in years (1, 2, 3 = three and more); default: drawn per frame.
    #[arg(long, value_parser = int_in::<u32>(1..=3))]
    pub age: Option<u32>,
    /// Camera distance range to the tapping line, mm, as MIN-MAX.
    #[arg(long, default_value = "500-1500", value_parser = min_max_in(DISTANCE_MM))]
    pub distance: [f64; 2],
    /// Depth registered to colour, as a driver that aligns depth to colour writes it: depth.png
    /// at the colour image's size, seen by the colour camera, and camera.json `registered: true`
    /// (truth and poses in the colour camera's frame).
    #[arg(long)]
    pub registered: bool,
    /// Style families to randomise (docs/synth-eval.md, "Style families"): a comma list of
    /// bark, panel, marks, background, light, camera, geometry; `all` (every family) or
    /// `classic` (none: the look of sets written before the families, same seed, same bytes).
    #[arg(long, default_value = "all", value_parser = styles_arg)]
    pub styles: StyleSet,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long, value_parser = int_in::<usize>(1..=1024))]
    pub threads: Option<usize>,
}

fn styles_arg(s: &str) -> std::result::Result<StyleSet, String> {
    StyleSet::parse(s).map_err(|e| e.to_string())
}

pub fn run(args: Args) -> Result<()> {
    let lighting = match args.lighting.as_deref() {
        None => None,
        Some(s) => Some(
            Lighting::ALL
                .into_iter()
                .find(|l| l.name() == s.to_lowercase())
                .ok_or_else(|| Error::input(format!("--lighting {s:?}: expected sunny, cloudy or night")))?,
        ),
    };
    let opts = SynthOptions {
        out: args.out.clone(),
        count: args.count,
        seed: args.seed,
        train_fraction: args.split,
        color_size: args.size,
        lighting,
        age: args.age,
        ranges: SceneRanges { distance_mm: args.distance, styles: args.styles, ..SceneRanges::default() },
        progress: true,
        registered: args.registered,
    };
    if args.overwrite {
        remove_dataset(&args.out)?;
    }
    let go = || write_dataset(&opts);
    let summary = match args.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .map_err(|e| Error::input(format!("--threads: {e}")))?
            .install(go)?,
        None => go()?,
    };
    let mut ms = summary.render_ms.clone();
    ms.sort_by(f64::total_cmp);
    println!(
        "wrote {} frames ({} train, {} val) to {}; render time per frame median {:.0} ms (min {:.0}, max {:.0})",
        args.count,
        summary.train,
        summary.val,
        args.out.display(),
        ms[ms.len() / 2],
        ms[0],
        ms[ms.len() - 1]
    );
    Ok(())
}
