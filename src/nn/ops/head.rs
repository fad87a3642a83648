//! Detect/Segment head decode for one level (`shaders/head.wgsl`).
use super::{check_view, check_view_in, model_err};
use crate::error::Result;
use crate::gpu::{Dispatch, Gpu, Kernel, Tensor};

use crate::gpu::shader_types::head::Params as HeadUniform;

/// Decode one level into anchors `[a0, a0 + h*w)` of `output0` (`[4+nc+nm, 1, A_total]`):
/// xywh in input pixels (DFL, cell-centre anchors, dist2bbox, ×stride), sigmoid class scores,
/// raw mask coefficients — ultralytics' export-mode `output0`.
#[allow(clippy::too_many_arguments)]
pub fn head_decode(
    gpu: &Gpu,
    label: &str,
    box_: &Tensor,
    cls: &Tensor,
    mc: Option<&Tensor>,
    reg_max: u32,
    stride: u32,
    a0: u32,
    output0: &Tensor,
) -> Result<Vec<Dispatch>> {
    let (h, w) = (box_.h(), box_.w());
    if reg_max == 0 || box_.c() != 4 * reg_max {
        return Err(model_err(
            label,
            format!("box logits have {} channels, expected 4*reg_max = {}", box_.c(), 4 * reg_max),
        ));
    }
    if cls.h() != h || cls.w() != w {
        return Err(model_err(label, format!("class logits {:?} do not match box logits {:?}", cls.shape, box_.shape)));
    }
    if let Some(m) = mc {
        if m.h() != h || m.w() != w {
            return Err(model_err(
                label,
                format!("mask coefficients {:?} do not match box logits {:?}", m.shape, box_.shape),
            ));
        }
        check_view(gpu, label, "mask coefficients", m)?;
    }
    check_view(gpu, label, "box logits", box_)?;
    check_view(gpu, label, "class logits", cls)?;
    // output0 is f32 in every precision
    check_view_in(label, "output0", output0, 4)?;
    let nc = cls.c();
    let nm = mc.map_or(0, |m| m.c());
    if output0.c() != 4 + nc + nm || output0.h() != 1 {
        return Err(model_err(
            label,
            format!("output0 has shape {:?}, expected [4+nc+nm = {}, 1, A]", output0.shape, 4 + nc + nm),
        ));
    }
    let a_total = output0.w();
    if a0 + h * w > a_total {
        return Err(model_err(label, format!("anchors {a0}..{} exceed output0's {a_total}", a0 + h * w)));
    }
    let u = HeadUniform {
        h,
        w,
        stride: stride as f32,
        reg_max,
        nc,
        nm,
        a0,
        a_total,
        box_off: box_.offset,
        cls_off: cls.offset,
        mc_off: mc.map_or(0, |m| m.offset),
        out_off: output0.offset,
    };
    let mc_buf = mc.map_or(&cls.buffer, |m| &m.buffer);
    let n = (h * w) as u64;
    let d = Kernel::new(gpu, "head", "decode")
        .label(format!("{label} head_decode"))
        .uniform(&u)
        .buffers(&[&box_.buffer, &cls.buffer, mc_buf, &output0.buffer])
        .groups([(h * w).div_ceil(64), 1, 1])
        .cost(
            n * (4 * reg_max as u64 * 4 + nc as u64 * 4),
            gpu.store_len(n * (4 * reg_max + nc + nm) as u64) + 4 * n * (4 + nc + nm) as u64,
        )
        .build()?;
    Ok(vec![d])
}
