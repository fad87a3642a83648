//! `tapvision eval`: the paper's detection/segmentation metrics against labels and pose metrics
//! against truth (docs/design.md §6), per scene group, as tables (Tables 3 and 4), JSON and PNG plots.
use super::values::{f64_in, int_in};
use super::Outcome;
use crate::detect::nms::MAX_NMS;
use crate::detect::{labels::load_labels_as, Detection, LabelConvention};
use crate::eval::{self, io, IouKind};
use crate::synth::Truth;
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
// A negative number is a value (and then a range error naming its option), not a flag.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// A data set written by `tapvision synth` (labels, images and frames/<id>/truth.json).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Which split of --data: val, train or all.
    #[arg(long, default_value = "val")]
    pub split: String,
    /// Instead of --data: a folder of YOLO-seg label files (<stem>.txt)...
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// ...and the folder of their images (for the image sizes; default: the detections' sizes).
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// How the label polygons sit on the pixels (as `tapvision pose --label-convention`).
    #[arg(long, value_enum, default_value = "pixels")]
    pub label_convention: LabelConvention,
    /// Folder of detections JSON (<stem>.json, the format of `tapvision detect`).
    #[arg(long)]
    pub detections: Option<PathBuf>,
    /// Run the detector with these weights instead of reading --detections.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Folder of pose results: <stem>/poses.json or <stem>.json (the format of `tapvision pose`).
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// Output folder for metrics.json and the plots.
    #[arg(long, default_value = "eval-out")]
    pub out: PathBuf,
    /// Confidence threshold for P, R and F1 (default: the one maximising mean F1).
    #[arg(long, value_parser = f64_in(0.0..=1.0))]
    pub conf: Option<f64>,
    /// Detections kept per image and class (COCO maxDets).
    #[arg(long, default_value_t = 100, value_parser = int_in::<usize>(0..=MAX_NMS as u64))]
    pub max_det: usize,
    /// Print the JSON instead of the tables.
    #[arg(long)]
    pub json: bool,
}

/// One evaluated frame.
struct FrameRef {
    stem: String,
    labels: PathBuf,
    /// The frame's image, when an images folder is known (needed by --weights).
    image: Option<PathBuf>,
    size: Option<(u32, u32)>,
    truth: Option<Truth>,
    /// `family:kind` of each randomised style family of the frame (truth.json's `style`).
    styles: Vec<String>,
}

/// The style groups of a frame, `family:kind` for each family its truth.json records under
/// `style` (frames of `tapvision synth --styles ...`; none for classic frames).
fn style_groups(truth_json: &Path) -> Result<Vec<String>> {
    let text = crate::files::read_file(truth_json)?;
    let v: serde_json::Value =
        serde_json::from_slice(&text).map_err(|e| Error::input(format!("{}: {e}", truth_json.display())))?;
    let Some(style) = v.get("style").and_then(|s| s.as_object()) else { return Ok(Vec::new()) };
    Ok(style
        .iter()
        .filter_map(|(family, choice)| choice.get("kind").and_then(|k| k.as_str()).map(|k| format!("{family}:{k}")))
        .collect())
}

/// Run the detector over `images` (stem, path) with evaluation settings: a low confidence
/// threshold (0.001, as ultralytics' validator) so the precision–recall curve is complete.
pub fn run_detector(weights: &Path, images: &[(String, PathBuf)]) -> Result<BTreeMap<String, Vec<Detection>>> {
    let gpu = crate::gpu::Gpu::new()?;
    let options = crate::detect::DetectOptions {
        post: crate::detect::PostOptions { conf: 0.001, ..Default::default() },
        ..Default::default()
    };
    let mut detector = crate::detect::Detector::new(&gpu, weights, options)?;
    let bar = indicatif::ProgressBar::new(images.len() as u64);
    let mut out = BTreeMap::new();
    for (stem, path) in images {
        let img = image::open(path).map_err(|e| Error::io(path, e))?.to_rgb8();
        out.insert(stem.clone(), detector.detect(&img)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

fn list_frames(args: &Args) -> Result<Vec<FrameRef>> {
    let mut frames = Vec::new();
    let mut add_dir = |labels_dir: &Path, images_dir: Option<&Path>, frames_dir: Option<&Path>| -> Result<()> {
        let rd = std::fs::read_dir(labels_dir).map_err(|e| Error::io(labels_dir, e))?;
        let mut stems: Vec<String> = rd
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(".txt").map(str::to_string)))
            .collect();
        stems.sort();
        for stem in stems {
            let truth_path = frames_dir.map(|f| f.join(&stem).join("truth.json"));
            let (truth, styles) = match truth_path {
                Some(p) if p.exists() => (Some(Truth::load(&p)?), style_groups(&p)?),
                _ => (None, Vec::new()),
            };
            frames.push(FrameRef {
                labels: labels_dir.join(format!("{stem}.txt")),
                image: images_dir.and_then(|d| {
                    ["png", "jpg", "jpeg"].iter().map(|e| d.join(format!("{stem}.{e}"))).find(|p| p.exists())
                }),
                size: images_dir.and_then(|d| io::image_size(d, &stem)),
                stem,
                truth,
                styles,
            });
        }
        Ok(())
    };
    if let Some(data) = &args.data {
        let splits: &[&str] = match args.split.as_str() {
            "all" => &["train", "val"],
            "train" => &["train"],
            "val" => &["val"],
            s => return Err(Error::input(format!("--split {s:?}: expected val, train or all"))),
        };
        for s in splits {
            let ld = data.join("labels").join(s);
            if !ld.is_dir() {
                return Err(Error::io(&ld, "no such labels folder (is --data a `tapvision synth` data set?)"));
            }
            add_dir(&ld, Some(&data.join("images").join(s)), Some(&data.join("frames")))?;
        }
    } else if let Some(l) = &args.labels {
        add_dir(l, args.images.as_deref(), None)?;
    } else {
        return Err(Error::input("eval needs --data DIR or --labels DIR"));
    }
    if frames.is_empty() {
        return Err(Error::input("no label files found"));
    }
    Ok(frames)
}

/// What eval writes into --out.
const OUTPUTS: [&str; 4] = ["metrics.json", "pr_box.png", "pr_mask.png", "pose_errors.png"];

/// Refuse an --out where eval's outputs would replace one of the files it reads.
fn check_outputs(args: &Args, frames: &[FrameRef]) -> Result<()> {
    let mut inputs: Vec<PathBuf> = args.weights.iter().cloned().collect();
    for f in frames {
        inputs.push(f.labels.clone());
        inputs.extend(f.image.clone());
        if let Some(d) = &args.detections {
            inputs.push(d.join(format!("{}.json", f.stem)));
        }
        if let Some(d) = &args.poses {
            inputs.extend([d.join(&f.stem).join("poses.json"), d.join(format!("{}.json", f.stem))]);
        }
    }
    super::outputs::refuse_overwriting_inputs(&inputs, &OUTPUTS.map(|n| args.out.join(n)))
}

/// Scene groups of a frame: "all", its lighting and its age group (when truth tags exist),
/// and `family:kind` of each style family it was rendered with (the held-out-style protocol:
/// a family's rows show how a model does on each of its kinds).
fn groups_of(f: &FrameRef) -> Vec<String> {
    let mut g = vec!["all".to_string()];
    if let Some(t) = &f.truth {
        g.push(t.scene.lighting.clone());
        g.push(format!("age {}", t.scene.age_group));
    }
    g.extend(f.styles.iter().cloned());
    g
}

fn group_order(g: &str) -> usize {
    ["all", "sunny", "cloudy", "night", "age 1", "age 2", "age >=3"].iter().position(|x| *x == g).unwrap_or(99)
}

/// Exit status 2 ([`Outcome::SomeFramesFailed`]) when a frame had nothing to score: no
/// detections file, or no poses (missing or failed poses.json).
pub fn run(args: Args) -> Result<Outcome> {
    if args.detections.is_some() && args.weights.is_some() {
        return Err(Error::input("give --detections or --weights, not both"));
    }
    if args.detections.is_none() && args.weights.is_none() && args.poses.is_none() {
        return Err(Error::input("nothing to evaluate: give --detections DIR (or --weights W) and/or --poses DIR"));
    }
    let frames = list_frames(&args)?;
    check_outputs(&args, &frames)?;
    let mut report = serde_json::Map::new();
    let mut text = String::new();

    // Detection and segmentation.
    let mut dets: Option<BTreeMap<String, Vec<Detection>>> = None;
    let mut sizes: BTreeMap<String, (u32, u32)> = BTreeMap::new();
    if let Some(w) = &args.weights {
        let mut imgs = Vec::new();
        for f in &frames {
            let img = f.image.clone().ok_or_else(|| {
                Error::input(format!(
                    "eval --weights: no image found for frame {} (give --data, or --labels with --images)",
                    f.stem
                ))
            })?;
            if let Some(d) = io::image_size(img.parent().unwrap_or(Path::new(".")), &f.stem) {
                sizes.insert(f.stem.clone(), d);
            }
            imgs.push((f.stem.clone(), img));
        }
        dets = Some(run_detector(w, &imgs)?);
    } else if let Some(dir) = &args.detections {
        let mut m = BTreeMap::new();
        for f in &frames {
            let p = dir.join(format!("{}.json", f.stem));
            if p.exists() {
                let (size, d) = io::load_detections(&p)?;
                sizes.insert(f.stem.clone(), size);
                m.insert(f.stem.clone(), d);
            }
        }
        dets = Some(m);
    }
    let mut det_plot = None;
    let mut unscored = 0usize;
    if let Some(dets) = &dets {
        let missing = frames.iter().filter(|f| !dets.contains_key(&f.stem)).count();
        unscored += missing;
        let mut gts = Vec::new();
        for f in &frames {
            let (w, h) = f.size.or_else(|| sizes.get(&f.stem).copied()).ok_or_else(|| {
                Error::input(format!("{}: image size unknown (no image and no detections file)", f.stem))
            })?;
            if let Some(s) = sizes.get(&f.stem) {
                if *s != (w, h) {
                    return Err(Error::input(format!(
                        "{}: detections are for {}x{}, the image is {w}x{h}",
                        f.stem, s.0, s.1
                    )));
                }
            }
            gts.push(load_labels_as(&f.labels, w, h, args.label_convention)?);
        }
        let empty = Vec::new();
        let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for (i, f) in frames.iter().enumerate() {
            for g in groups_of(f) {
                groups.entry(g).or_default().push(i);
            }
        }
        let mut names: Vec<String> = groups.keys().cloned().collect();
        names.sort_by_key(|g| (group_order(g), g.clone()));
        let mut rows = Vec::new();
        let mut jgroups = Vec::new();
        for g in &names {
            let idx = &groups[g];
            let pairs: Vec<eval::ImagePair> = idx
                .iter()
                .map(|&i| eval::ImagePair { gts: &gts[i], dts: dets.get(&frames[i].stem).unwrap_or(&empty) })
                .collect();
            let b = eval::evaluate(&pairs, 4, IouKind::Box, args.max_det, args.conf);
            let m = eval::evaluate(&pairs, 4, IouKind::Mask, args.max_det, args.conf);
            jgroups.push(serde_json::json!({"group": g, "images": idx.len(), "box": b, "mask": m}));
            rows.push((g.clone(), idx.len(), b, m));
        }
        text.push_str(&eval::report::table3(&rows));
        text.push('\n');
        text.push_str(&eval::report::class_table(&rows[0].2, &rows[0].3));
        if missing > 0 {
            text.push_str(&format!(
                "({missing} frames had no detections file and count as frames with no detections)\n"
            ));
        }
        text.push('\n');
        report.insert("detection".into(), serde_json::json!({"groups": jgroups, "frames_without_detections": missing}));
        det_plot = Some((rows[0].2.clone(), rows[0].3.clone()));
    }

    // Poses.
    let mut pose_plot = None;
    if let Some(dir) = &args.poses {
        let mut samples = Vec::new();
        let mut sample_groups = Vec::new();
        for f in &frames {
            let Some(t) = &f.truth else { continue };
            sample_groups.push(groups_of(f));
            let cands = [dir.join(&f.stem).join("poses.json"), dir.join(format!("{}.json", f.stem))];
            let est = match cands.iter().find(|p| p.exists()) {
                Some(p) => Some(io::load_poses(p)?),
                None => None,
            };
            samples.push(eval::evaluate_sample(&f.stem, t, est.as_ref()));
        }
        if samples.is_empty() {
            return Err(Error::input("--poses needs frames with truth.json (a `tapvision synth` data set via --data)"));
        }
        unscored += samples.iter().filter(|s| !s.returned).count();
        let mut groups: BTreeMap<String, Vec<&eval::SampleResult>> = BTreeMap::new();
        for (s, gs) in samples.iter().zip(&sample_groups) {
            for g in gs {
                groups.entry(g.clone()).or_default().push(s);
            }
        }
        let mut names: Vec<String> = groups.keys().cloned().collect();
        names.sort_by_key(|g| (group_order(g), g.clone()));
        let rows: Vec<eval::PoseSummary> = names.iter().map(|g| eval::summarize(g, &groups[g])).collect();
        text.push_str(&eval::report::table4(&rows));
        report.insert("pose".into(), serde_json::json!({"groups": rows, "samples": samples}));
        pose_plot = Some(samples);
    }

    let json = serde_json::Value::Object(report);
    crate::files::write_file(
        args.out.join("metrics.json"),
        serde_json::to_string_pretty(&json).unwrap_or_default().as_bytes(),
    )?;
    let mut plots = Vec::new();
    if let Some((b, m)) = &det_plot {
        for (name, d) in [("pr_box.png", b), ("pr_mask.png", m)] {
            let p = args.out.join(name);
            crate::eval::plots::pr_curves(d, &p)?;
            plots.push(p);
        }
    }
    if let Some(samples) = &pose_plot {
        let p = args.out.join("pose_errors.png");
        crate::eval::plots::error_histograms(samples, &p)?;
        plots.push(p);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json).unwrap_or_default());
    } else {
        print!("{text}");
        println!(
            "wrote {}{}",
            args.out.join("metrics.json").display(),
            plots.iter().map(|p| format!(", {}", p.display())).collect::<String>()
        );
    }
    Ok(Outcome::from_failures(unscored > 0))
}
