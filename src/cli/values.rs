//! clap value parsers for numeric options: a value outside its range fails while the command
//! line is parsed, with clap naming the option (`invalid value 'nan' for '--conf <CONF>': ...`),
//! before any file is read or any GPU work starts. The ranges come from [`crate::check`] and
//! the library's own option checks, so the CLI and the library accept the same values.
use std::ops::RangeInclusive;

/// A finite f64 in `range`.
pub fn f64_in(range: RangeInclusive<f64>) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        // A word that is no number at all gets the same message as NaN: what is accepted.
        let v: f64 = s.trim().parse().unwrap_or(f64::NAN);
        crate::check::range_message(v, &range).map_or(Ok(v), Err)
    }
}

/// A finite f32 in `range`.
pub fn f32_in(range: RangeInclusive<f64>) -> impl Fn(&str) -> Result<f32, String> + Clone + Send + Sync + 'static {
    let parse = f64_in(range);
    move |s: &str| parse(s).map(|v| v as f32)
}

/// An unsigned integer of type `T` in `range` (a negative or non-integer value gets the same
/// message: what is accepted).
pub fn int_in<T>(range: RangeInclusive<u64>) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static
where
    T: TryFrom<u64> + Clone + Send + Sync + 'static,
{
    move |s: &str| {
        let expected = || format!("must be an integer in {}..={}", range.start(), range.end());
        let v: u64 = s.trim().parse().map_err(|_| expected())?;
        if !range.contains(&v) {
            return Err(expected());
        }
        T::try_from(v).map_err(|_| expected())
    }
}

/// `--imgsz` values as the integer parser's range ([`crate::nn::IMGSZ`]).
pub fn imgsz_range() -> RangeInclusive<u64> {
    *crate::nn::IMGSZ.start() as u64..=*crate::nn::IMGSZ.end() as u64
}

/// `WxH` (`1920x1080`), each side an integer in `range`.
pub fn wxh_in(
    range: RangeInclusive<u32>,
) -> impl Fn(&str) -> Result<(u32, u32), String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let expected = || format!("expected WxH such as 640x360, each side in {}..={}", range.start(), range.end());
        let (w, h) = s.split_once(['x', 'X']).ok_or_else(expected)?;
        let side = |v: &str| v.trim().parse::<u32>().ok().filter(|v| range.contains(v)).ok_or_else(expected);
        Ok((side(w)?, side(h)?))
    }
}

/// `MIN-MAX` (`500-1500`): two finite numbers in `range`, MIN ≤ MAX.
pub fn min_max_in(
    range: RangeInclusive<f64>,
) -> impl Fn(&str) -> Result<[f64; 2], String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let expected = || {
            format!(
                "expected MIN-MAX such as 500-1500, MIN <= MAX, each a finite number in {}..={}",
                range.start(),
                range.end()
            )
        };
        let (a, b) = s.split_once('-').ok_or_else(expected)?;
        let num = |v: &str| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| crate::check::range_message(*v, &range).is_none())
                .ok_or_else(expected)
        };
        let (a, b) = (num(a)?, num(b)?);
        if a > b {
            return Err(expected());
        }
        Ok([a, b])
    }
}

/// A train fraction (`0.8`) or a train/val ratio (`80/20`), as the fraction in 0..=1.
pub fn fraction_or_ratio(s: &str) -> Result<f64, String> {
    let expected = || "expected a fraction in 0..=1 (0.8) or a ratio of two non-negative numbers (80/20)".to_string();
    let num = |v: &str| v.trim().parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0).ok_or_else(expected);
    let f = match s.split_once('/') {
        Some((a, b)) => {
            let (a, b) = (num(a)?, num(b)?);
            a / (a + b)
        }
        None => num(s)?,
    };
    // 0/0 is NaN, and a fraction above 1 is no fraction.
    if !(0.0..=1.0).contains(&f) {
        return Err(expected());
    }
    Ok(f)
}

/// The device options every command that runs the network takes.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct DeviceArgs {
    /// Storage precision of activations and weights on the GPU: `f32`, or `f16` (f32
    /// accumulation; needs 16-bit shader floats and the gpu kernel table). Default:
    /// TAPVISION_PRECISION, else f32.
    #[arg(long, value_parser = parse_precision)]
    pub precision: Option<crate::gpu::Precision>,
}

fn parse_precision(s: &str) -> Result<crate::gpu::Precision, String> {
    crate::gpu::Precision::parse(s).map_err(|e| e.to_string())
}

impl DeviceArgs {
    /// Open the adapter with these options over the environment's (`TAPVISION_ADAPTER`,
    /// `TAPVISION_KERNELS`, `TAPVISION_PRECISION`).
    pub fn open(&self) -> crate::Result<crate::gpu::Gpu> {
        crate::gpu::Gpu::with_options(&crate::gpu::GpuOptions::from_env()?.with_precision(self.precision))
    }
}
