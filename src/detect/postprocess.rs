//! From the network's outputs to [`Detection`]s, as ultralytics' segmentation predictor does
//! with `retina_masks=True`: candidate filter (GPU) → NMS (CPU) → boxes to original pixels →
//! native-resolution masks (GPU) → drop detections whose mask is empty.
use super::letterbox::scale_boxes;
use super::nms::{nms, NmsParams};
use super::post_kernels::{CandidateFilter, MaskAssembler};
use super::types::{Detection, Mask};
use crate::gpu::{Gpu, Tensor};
use crate::{Error, Result};

/// Post-processing settings (ultralytics predict defaults).
#[derive(Clone, Debug)]
pub struct PostOptions {
    /// Confidence threshold (strict >).
    pub conf: f32,
    /// NMS IoU threshold (IoU > iou suppresses).
    pub iou: f32,
    pub max_det: usize,
    /// Only these class ids (None = all).
    pub classes: Option<Vec<u32>>,
    /// Class-agnostic NMS.
    pub agnostic: bool,
    /// Compute masks (needs a Segment head).
    pub masks: bool,
}

impl Default for PostOptions {
    fn default() -> Self {
        PostOptions { conf: 0.25, iou: 0.7, max_det: 300, classes: None, agnostic: false, masks: true }
    }
}

/// Timings of the post-processing stages, milliseconds.
#[derive(Clone, Copy, Debug, Default)]
pub struct PostTimings {
    pub decode_nms_ms: f64,
    pub masks_ms: f64,
}

/// Post-processing prepared for one network input size (one output0 / protos pair).
pub struct PostProcessor {
    filter: CandidateFilter,
    masks: Option<MaskAssembler>,
    names: Vec<String>,
    input_hw: (u32, u32),
    opts: PostOptions,
}

impl PostProcessor {
    /// `output0` [4+nc+nm, 1, A], `protos` [nm, mh, mw] (None for a Detect head), class
    /// `names` (nc = names.len()), network input size (h, w).
    pub fn new(
        gpu: &Gpu,
        output0: &Tensor,
        protos: Option<&Tensor>,
        names: &[String],
        input_hw: (u32, u32),
        opts: &PostOptions,
    ) -> Result<PostProcessor> {
        let nc = names.len() as u32;
        if !(opts.conf >= 0.0 && opts.conf <= 1.0) {
            return Err(Error::input(format!("conf {} is outside 0..1", opts.conf)));
        }
        if !(opts.iou >= 0.0 && opts.iou <= 1.0) {
            return Err(Error::input(format!("iou {} is outside 0..1", opts.iou)));
        }
        let allowed: Vec<bool> = match &opts.classes {
            None => Vec::new(),
            Some(cs) => {
                if let Some(bad) = cs.iter().find(|&&c| c >= nc) {
                    return Err(Error::input(format!(
                        "class {bad} does not exist: the model has {nc} classes ({})",
                        names.join(", ")
                    )));
                }
                (0..nc).map(|c| cs.contains(&c)).collect()
            }
        };
        if opts.classes.as_ref().is_some_and(|c| c.is_empty()) {
            return Err(Error::input("--classes is empty"));
        }
        let filter = CandidateFilter::new(gpu, output0, nc, opts.conf, &allowed)?;
        let masks = match (opts.masks, protos) {
            (false, _) => None,
            (true, Some(p)) => Some(MaskAssembler::new(gpu, output0, p, nc)?),
            (true, None) => {
                return Err(Error::Model(
                    "masks were asked for but the weights have a Detect head (no Segment head, no protos); \
                     turn masks off for a boxes-only model"
                        .into(),
                ))
            }
        };
        Ok(PostProcessor { filter, masks, names: names.to_vec(), input_hw, opts: opts.clone() })
    }

    /// Record the candidate filter after the forward pass in `enc`.
    pub fn record(&self, enc: &mut wgpu::CommandEncoder) {
        self.filter.record(enc);
    }

    /// After the recorded work was submitted: detections for an original image of `w0`×`h0`.
    pub fn finish(&mut self, gpu: &Gpu, w0: u32, h0: u32) -> Result<(Vec<Detection>, PostTimings)> {
        let t0 = std::time::Instant::now();
        let cands = self.filter.read(gpu)?;
        let params = NmsParams {
            iou: self.opts.iou,
            max_det: self.opts.max_det,
            agnostic: self.opts.agnostic,
            max_nms: super::nms::MAX_NMS,
        };
        let kept = nms(cands, &params);
        let mut boxes: Vec<[f32; 4]> = kept.iter().map(|c| c.box_xyxy).collect();
        scale_boxes(self.input_hw, (h0, w0), &mut boxes);
        let t1 = std::time::Instant::now();
        let masks: Vec<Option<Mask>> = match &mut self.masks {
            Some(ma) => {
                crate::check::masks_within("detection", kept.len(), w0, h0, crate::check::MAX_MASK_BYTES_PER_IMAGE)?;
                let dets: Vec<(u32, [f32; 4])> = kept.iter().zip(&boxes).map(|(c, b)| (c.anchor, *b)).collect();
                ma.masks(gpu, &dets, w0, h0)?.into_iter().map(Some).collect()
            }
            None => vec![None; kept.len()],
        };
        let t2 = std::time::Instant::now();
        let dets = kept
            .iter()
            .zip(boxes)
            .zip(masks)
            // ultralytics drops detections whose native mask is empty.
            .filter(|(_, m)| m.as_ref().is_none_or(|m| m.data.iter().any(|&v| v != 0)))
            .map(|((c, b), m)| Detection {
                class_id: c.class_id,
                class_name: self.names.get(c.class_id as usize).cloned().unwrap_or_else(|| c.class_id.to_string()),
                score: c.score,
                box_xyxy: b,
                mask: m,
                outline: None,
            })
            .collect();
        let timings =
            PostTimings { decode_nms_ms: (t1 - t0).as_secs_f64() * 1e3, masks_ms: (t2 - t1).as_secs_f64() * 1e3 };
        Ok((dets, timings))
    }
}
