//! `tapvision detect --weights W IMAGE... --out DIR` (docs/design.md §4): per image `<stem>.json`
//! (detections, masks as COCO RLE) and `<stem>.overlay.png`; several images run as a batch
//! with a progress bar and a one-line summary.
use super::outputs;
use super::values::{f32_in, imgsz_range, int_in};
use crate::detect::nms::MAX_NMS;
use crate::detect::{overlay, DetectOptions, DetectionsJson, Detector, PostOptions, StageTimings};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
// A negative number is a value (and then a range error naming its option), not a flag.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Weights file (safetensors with the model YAML in its metadata, docs/design.md §3.3).
    #[arg(long)]
    pub weights: PathBuf,
    /// Images (PNG/JPEG), folders of images, or glob patterns such as 'frames/*.png'.
    #[arg(required = true)]
    pub images: Vec<String>,
    /// Output folder for <stem>.json and <stem>.overlay.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Letterbox size [default: the weights' imgsz metadata, else 640].
    #[arg(long, value_parser = int_in::<u32>(imgsz_range()))]
    pub imgsz: Option<u32>,
    /// Pad to imgsz×imgsz instead of the minimal stride-32 rectangle.
    #[arg(long)]
    pub square: bool,
    /// Confidence threshold (a detection needs score > conf).
    #[arg(long, default_value_t = 0.25, value_parser = f32_in(0.0..=1.0))]
    pub conf: f32,
    /// NMS IoU threshold (IoU > iou suppresses the lower score).
    #[arg(long, default_value_t = 0.7, value_parser = f32_in(0.0..=1.0))]
    pub iou: f32,
    /// Keep at most this many detections per image.
    #[arg(long, default_value_t = 300, value_parser = int_in::<usize>(0..=MAX_NMS as u64))]
    pub max_det: usize,
    /// Only these class ids, e.g. `--classes 0,1` [default: all].
    #[arg(long, value_delimiter = ',')]
    pub classes: Option<Vec<u32>>,
    /// Class-agnostic NMS (boxes of different classes suppress each other).
    #[arg(long)]
    pub agnostic: bool,
    /// Boxes only: skip instance masks (needed for weights with a Detect head).
    #[arg(long)]
    pub no_masks: bool,
    /// Don't write overlay pictures.
    #[arg(long)]
    pub no_overlay: bool,
    #[command(flatten)]
    pub device: super::values::DeviceArgs,
}

/// Image files named by the arguments: files as given, folders expanded to their PNG/JPEG
/// files (sorted), and '*' / '?' patterns in the file-name part matched in their folder.
pub fn collect_images(args: &[String]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for a in args {
        let p = Path::new(a);
        let name = p.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        if name.contains('*') || name.contains('?') {
            let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
            let mut found: Vec<PathBuf> = read_dir(dir)?
                .into_iter()
                .filter(|f| f.file_name().is_some_and(|n| wildcard(&name, &n.to_string_lossy())))
                .collect();
            if found.is_empty() {
                return Err(Error::input(format!("{a}: no file matches")));
            }
            found.sort();
            out.extend(found);
        } else if p.is_dir() {
            let mut found: Vec<PathBuf> = read_dir(p)?.into_iter().filter(|f| is_image(f)).collect();
            if found.is_empty() {
                return Err(Error::input(format!("{a}: folder holds no .png/.jpg/.jpeg images")));
            }
            found.sort();
            out.extend(found);
        } else {
            out.push(p.to_path_buf());
        }
    }
    Ok(out)
}

fn read_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    Ok(rd.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_file()).collect())
}

fn is_image(p: &Path) -> bool {
    p.extension().is_some_and(|e| matches!(e.to_string_lossy().to_lowercase().as_str(), "png" | "jpg" | "jpeg"))
}

/// Shell-style '*' and '?' matching of one file name.
fn wildcard(pat: &str, s: &str) -> bool {
    let (p, s): (Vec<char>, Vec<char>) = (pat.chars().collect(), s.chars().collect());
    let (mut pi, mut si, mut star, mut mark) = (0, 0, None, 0);
    while si < s.len() {
        if pi < p.len() && (p[pi] == '?' || p[pi] == s[si]) {
            pi += 1;
            si += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some(pi);
            pi += 1;
            mark = si;
        } else if let Some(st) = star {
            pi = st + 1;
            mark += 1;
            si = mark;
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == '*')
}

/// Load an image as RGB8. Gray, gray+alpha and RGBA files are converted to RGB (alpha
/// dropped), as `cv2.imread` does for ultralytics.
pub fn load_rgb(path: &Path) -> Result<image::RgbImage> {
    let img = image::ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?
        .decode()
        .map_err(|e| Error::io(path, format!("unreadable image: {e}")))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(Error::io(path, format!("image is {}×{}: zero-size", img.width(), img.height())));
    }
    Ok(img.to_rgb8())
}

fn stem_of(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "image".into())
}

/// What one image writes: `<stem>.json` and, unless turned off, `<stem>.overlay.png`.
fn outputs_of(args: &Args, image: &Path) -> Vec<PathBuf> {
    let stem = stem_of(image);
    let mut out = vec![args.out.join(format!("{stem}.json"))];
    if !args.no_overlay {
        out.push(args.out.join(format!("{stem}.overlay.png")));
    }
    out
}

pub fn run(args: Args) -> Result<()> {
    let images = collect_images(&args.images)?;
    outputs::refuse_shared_outputs(images.iter().map(|p| (stem_of(p), p.as_path())), "image stem")?;
    // `detect --out ov ov` would replace ov/a.overlay.png (an input too) before reading it.
    let inputs: Vec<PathBuf> = images.iter().cloned().chain([args.weights.clone()]).collect();
    let writes: Vec<PathBuf> = images.iter().flat_map(|p| outputs_of(&args, p)).collect();
    outputs::refuse_overwriting_inputs(&inputs, &writes)?;
    let mut startup = super::startup::Startup::begin();
    let gpu = args.device.open()?;
    startup.phase("device open");
    let opts = DetectOptions {
        imgsz: args.imgsz,
        square: args.square,
        post: PostOptions {
            conf: args.conf,
            iou: args.iou,
            max_det: args.max_det,
            classes: args.classes.clone(),
            agnostic: args.agnostic,
            masks: !args.no_masks,
        },
    };
    let mut det = Detector::new(&gpu, &args.weights, opts)?;
    startup.phase("weights load and upload");
    let mut startup = Some(startup);
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let bar = (images.len() > 1).then(|| {
        // Hidden until start-up has ended, so the bar does not draw over its progress line.
        let b = indicatif::ProgressBar::with_draw_target(
            Some(images.len() as u64),
            indicatif::ProgressDrawTarget::hidden(),
        );
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} {msg} [{elapsed} < {eta}]")
                .expect("static template"),
        );
        b
    });
    let mut times: Vec<StageTimings> = Vec::new();
    let mut n_dets = 0usize;
    for path in &images {
        if let Some(b) = &bar {
            b.set_message(path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default());
        }
        let img = load_rgb(path)?;
        let (dets, t) = det.detect_timed(&img).map_err(|e| match e {
            Error::Input(m) => Error::input(format!("{}: {m}", path.display())),
            e => e,
        })?;
        let doc = DetectionsJson::new(img.width(), img.height(), &dets);
        let json = serde_json::to_vec(&doc).map_err(|e| Error::input(format!("json: {e}")))?;
        let files = outputs_of(&args, path);
        crate::files::write_file(&files[0], &json)?;
        if let Some(p) = files.get(1) {
            overlay(&img, &dets).save(p).map_err(|e| Error::io(p, e))?;
        }
        n_dets += dets.len();
        times.push(t);
        // Start-up ends with the first image: on lavapipe the driver compiles each pipeline
        // at its first dispatch, so the first forward pass is part of it.
        if let Some(mut s) = startup.take() {
            s.phase("first image (session and pipelines, first forward pass, post-processing, files)");
            s.finish(&gpu);
            if let Some(b) = &bar {
                b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
            }
        }
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let col =
        |f: fn(&StageTimings) -> f64| crate::stats::median(&mut times.iter().map(f).collect::<Vec<_>>()).unwrap_or(0.0);
    println!(
        "{} images, {} detections; median ms per stage: pre-process {:.1}, forward {:.1}, decode+NMS {:.1}, masks {:.1} (total {:.1}) → {}",
        images.len(),
        n_dets,
        col(|t| t.preprocess_ms),
        col(|t| t.forward_ms),
        col(|t| t.decode_nms_ms),
        col(|t| t.masks_ms),
        col(|t| t.total_ms()),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::wildcard;

    #[test]
    fn wildcards() {
        assert!(wildcard("*.png", "a.png"));
        assert!(wildcard("f?.png", "f1.png"));
        assert!(!wildcard("*.png", "a.jpg"));
        assert!(wildcard("a*b*c", "axxbyyc"));
        assert!(!wildcard("a*b*c", "axxbyy"));
    }
}
