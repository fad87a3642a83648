//! `tapvision forward --weights W.safetensors --input IN.safetensors --output OUT.safetensors`
//! (design.md §3.4): raw network outputs for a preprocessed tensor. Reads `images`
//! (f32 [1,3,H,W], 0..1, H and W multiples of 32), writes `output0` (f32 [1, 4+nc+nm, A]) and,
//! for segmentation models, `output1` (f32 protos [1, nm, H/s, W/s]) — ultralytics' export-mode
//! outputs.
use crate::nn::{Network, WeightFile};
use crate::{Error, Result};
use safetensors::{Dtype, SafeTensors};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Weights file (.safetensors with the model YAML in its metadata, design.md §3.3).
    #[arg(long)]
    pub weights: PathBuf,
    /// Input safetensors holding `images`: f32 [1, 3, H, W], H and W multiples of 32.
    #[arg(long)]
    pub input: PathBuf,
    /// Output safetensors to write (`output0`, and `output1` for segmentation models).
    #[arg(long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub device: super::values::DeviceArgs,
}

/// Read tensor `images` [1,3,H,W] (f32, or f16 widened) from a safetensors file.
pub fn read_images(path: &std::path::Path) -> Result<(Vec<f32>, u32, u32)> {
    let name = path.display().to_string();
    let bytes = crate::files::read_file(path)?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| Error::input(format!("{name}: not a valid safetensors file ({e})")))?;
    let t = st.tensor("images").map_err(|_| Error::input(format!("{name}: no tensor `images`")))?;
    let shape = t.shape();
    if shape.len() != 4 || shape[0] != 1 || shape[1] != 3 {
        return Err(Error::input(format!("{name}: `images` has shape {shape:?}, expected [1, 3, H, W]")));
    }
    let sizes = crate::nn::IMGSZ;
    let side = |v: usize| u32::try_from(v).ok().filter(|v| sizes.contains(v));
    let (Some(h), Some(w)) = (side(shape[2]), side(shape[3])) else {
        return Err(Error::input(format!(
            "{name}: `images` is {}×{} (h×w); each side must be in {}..={}",
            shape[2],
            shape[3],
            sizes.start(),
            sizes.end()
        )));
    };
    let data: Vec<f32> = match t.dtype() {
        Dtype::F32 => t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
        Dtype::F16 => t.data().chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
        d => return Err(Error::input(format!("{name}: `images` has dtype {d:?}, expected F32"))),
    };
    Ok((data, h, w))
}

/// Write f32 tensors to a safetensors file.
pub fn write_tensors(path: &std::path::Path, tensors: &[(&str, Vec<usize>, &[f32])]) -> Result<()> {
    let bytes: Vec<Vec<u8>> = tensors.iter().map(|(_, _, d)| bytemuck::cast_slice(d).to_vec()).collect();
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .zip(&bytes)
        .map(|((n, s, _), b)| {
            safetensors::tensor::TensorView::new(Dtype::F32, s.clone(), b)
                .map(|v| (n.to_string(), v))
                .map_err(|e| Error::input(format!("tensor {n}: {e}")))
        })
        .collect::<Result<_>>()?;
    let out = safetensors::serialize(views, None).map_err(|e| Error::io(path, e))?;
    crate::files::write_file(path, &out)
}

pub fn run(args: Args) -> Result<()> {
    super::outputs::refuse_overwriting_inputs(
        &[args.input.clone(), args.weights.clone()],
        std::slice::from_ref(&args.output),
    )?;
    let (images, h, w) = read_images(&args.input)?;
    if h % 32 != 0 || w % 32 != 0 {
        return Err(Error::input(format!(
            "{}: `images` is {h}×{w} (h×w); both must be multiples of 32",
            args.input.display()
        )));
    }
    // Check the weights before opening the GPU: bad files fail fast and say why.
    let name = args.weights.display().to_string();
    let file = WeightFile::parse(&crate::files::read_file(&args.weights)?, &name)?;
    crate::nn::check_file(&file, &name)?;
    let gpu = args.device.open()?;
    let mut net = Network::from_weights(&gpu, &file, &name)?;
    drop(file);
    let out = net.forward(&images, h, w)?;
    let mut tensors: Vec<(&str, Vec<usize>, &[f32])> = vec![("output0", out.output0_shape.to_vec(), &out.output0)];
    if let Some(p) = &out.output1 {
        tensors.push(("output1", out.output1_shape.to_vec(), p));
    }
    write_tensors(&args.output, &tensors)?;
    eprintln!(
        "forward: {}×{} → output0 {:?}{} ({})",
        h,
        w,
        out.output0_shape,
        out.output1.as_ref().map_or(String::new(), |_| format!(", output1 {:?}", out.output1_shape)),
        args.output.display()
    );
    Ok(())
}
