//! [`Network`]: a model loaded once (spec, checked weights, folded and uploaded), and its
//! [`Session`]s: one prepared forward pass per input size.
use super::graph::{Graph, OpKind, Role, TRef};
use super::ops::{self, Act, ConvParams};
use super::plan::Plan;
use super::spec::ModelSpec;
use super::weights::WeightFile;
use super::{check_file, ModelMeta};
use crate::gpu::{Dispatch, Gpu, Precision, Readback, Tensor};
use crate::{Error, Result};
use std::collections::HashMap;
use std::path::Path;

enum Uploaded {
    Conv(ops::ConvWeights),
    ConvT(ops::ConvTWeights),
    // Boxed: these hold many more buffers than a conv, the common case.
    Focal(Box<ops::FocalWeights>),
    Ema(Box<ops::EmaWeights>),
}

/// A loaded model.
pub struct Network {
    gpu: Gpu,
    spec: ModelSpec,
    meta: ModelMeta,
    weights: HashMap<String, Uploaded>,
    sessions: HashMap<(u32, u32), Session>,
}

/// The forward pass for one input size: buffers, memory plan and prepared dispatches,
/// built once; recording it allocates nothing.
pub struct Session {
    pub graph: Graph,
    pub plan: Plan,
    input: Tensor,
    output0: Tensor,
    protos: Option<Tensor>,
    dispatches: Vec<Dispatch>,
    /// Layer index of each dispatch (for per-layer profiles).
    dispatch_layers: Vec<usize>,
    readback0: Readback,
    readback1: Option<Readback>,
    /// Bytes of the session's own buffers (input, outputs, pooled activations).
    pub buffer_bytes: u64,
}

/// Host copies of the network outputs, shaped as ultralytics returns them in export mode.
#[derive(Clone, Debug)]
pub struct ForwardOutput {
    /// [1, 4+nc+nm, A]
    pub output0: Vec<f32>,
    pub output0_shape: [usize; 3],
    /// [1, nm, H/s, W/s] (Segment only).
    pub output1: Option<Vec<f32>>,
    pub output1_shape: [usize; 4],
}

impl Network {
    /// Load a weights file (design.md §3.3).
    pub fn load(gpu: &Gpu, path: &Path) -> Result<Network> {
        let bytes = crate::files::read_file(path)?;
        Self::from_bytes_named(gpu, &bytes, &path.display().to_string())
    }

    pub fn from_bytes(gpu: &Gpu, bytes: &[u8]) -> Result<Network> {
        Self::from_bytes_named(gpu, bytes, "weights")
    }

    /// Parse, resolve, check every key and shape, then fold and upload.
    pub fn from_bytes_named(gpu: &Gpu, bytes: &[u8], name: &str) -> Result<Network> {
        Self::from_weights(gpu, &WeightFile::parse(bytes, name)?, name)
    }

    /// Build from a parsed weights file (checked here, before anything is uploaded).
    pub fn from_weights(gpu: &Gpu, file: &WeightFile, name: &str) -> Result<Network> {
        let (spec, meta) = check_file(file, name)?;
        let mut net = Network { gpu: gpu.clone(), spec, meta, weights: HashMap::new(), sessions: HashMap::new() };
        net.upload(file)?;
        Ok(net)
    }

    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }

    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// Upload the weights of every op once. The ops and their parameters come from the graph
    /// at a probe size, so emission (`blocks/`) is the single source of truth.
    fn upload(&mut self, file: &WeightFile) -> Result<()> {
        let g = super::lower(&self.spec, 256, 256)?;
        let mut bytes = 0u64;
        for op in &g.ops {
            let (key, up) = match &op.kind {
                OpKind::Conv { key, desc } => {
                    if self.weights.contains_key(key) {
                        continue;
                    }
                    let (w, b) = if desc.bn { file.conv_bn(key)? } else { file.conv_bias(key)? };
                    let p = ConvParams {
                        kh: desc.k,
                        kw: desc.k,
                        stride: desc.s,
                        pad: desc.p,
                        dilation: desc.d,
                        groups: desc.g,
                        act: if desc.act { Act::Silu } else { Act::None },
                    };
                    bytes += 4 * (w.len() + b.len()) as u64;
                    (key, Uploaded::Conv(ops::upload_conv(&self.gpu, key, &w, &b, op.output.c, op.inputs[0].c, p)?))
                }
                OpKind::ConvT2x2 { key } => {
                    let (w, b) = file.conv_bias(key)?;
                    bytes += 4 * (w.len() + b.len()) as u64;
                    (key, Uploaded::ConvT(ops::upload_convt2x2(&self.gpu, key, &w, &b, op.inputs[0].c, op.output.c)?))
                }
                OpKind::Focal { key } => {
                    let get = |s: &str| file.get(&format!("{key}.{s}"));
                    let gamma_key = format!("{key}.gamma");
                    let gamma = if file.shape(&gamma_key).is_some() { Some(file.get(&gamma_key)?) } else { None };
                    let t = ops::FocalTensors {
                        c: op.inputs[0].c,
                        dw_w: get("dwconv.weight")?,
                        dw_b: get("dwconv.bias")?,
                        dw3_w: get("dwconv_3.weight")?,
                        dw3_b: get("dwconv_3.bias")?,
                        norm_w: get("norm.weight")?,
                        norm_b: get("norm.bias")?,
                        pw1_w: get("pwconv1.weight")?,
                        pw1_b: get("pwconv1.bias")?,
                        pw2_w: get("pwconv2.weight")?,
                        pw2_b: get("pwconv2.bias")?,
                        gamma,
                    };
                    let c = op.inputs[0].c as u64;
                    bytes += 4 * (2 * 49 * c + 8 * c * c + 9 * c);
                    (key, Uploaded::Focal(Box::new(ops::upload_focal(&self.gpu, key, &t)?)))
                }
                OpKind::Ema { key } => {
                    let get = |s: &str| file.get(&format!("{key}.{s}"));
                    let c = op.inputs[0].c;
                    let cg = get("gn.weight")?.len() as u32;
                    let t = ops::EmaTensors {
                        c,
                        gn_w: get("gn.weight")?,
                        gn_b: get("gn.bias")?,
                        conv1x1_w: get("conv1x1.weight")?,
                        conv1x1_b: get("conv1x1.bias")?,
                        conv3x3_w: get("conv3x3.weight")?,
                        conv3x3_b: get("conv3x3.bias")?,
                    };
                    bytes += 4 * (10 * cg as u64 * cg as u64 + 4 * cg as u64);
                    (key, Uploaded::Ema(Box::new(ops::upload_ema(&self.gpu, key, &t)?)))
                }
                _ => continue,
            };
            self.weights.insert(key.clone(), up);
        }
        self.meta.weight_bytes = bytes;
        Ok(())
    }

    /// The prepared forward pass for an h×w input (multiples of 32), built on first use.
    pub fn session(&mut self, h: u32, w: u32) -> Result<&Session> {
        let sizes = super::IMGSZ;
        if !sizes.contains(&h) || !sizes.contains(&w) || !h.is_multiple_of(32) || !w.is_multiple_of(32) {
            return Err(Error::input(format!(
                "input size {h}×{w} (h×w): both must be multiples of 32 in {}..={}",
                sizes.start(),
                sizes.end()
            )));
        }
        if !self.sessions.contains_key(&(h, w)) {
            let s = self.build_session(h, w)?;
            // On lavapipe the pipelines are compiled at their first dispatch, one after
            // another; compiled ahead, the first forward pass finds them ready.
            self.gpu.compile_ahead();
            self.sessions.insert((h, w), s);
        }
        Ok(&self.sessions[&(h, w)])
    }

    fn build_session(&self, h: u32, w: u32) -> Result<Session> {
        let gpu = &self.gpu;
        let graph = super::lower(&self.spec, h, w)?;
        let store = gpu.precision();
        let plan = Plan::new(&graph, store.bytes());
        let max_bind = gpu.limits.max_storage_buffer_binding_size;
        // One buffer per pooled slot, one per dedicated tensor.
        let mut pooled = Vec::with_capacity(plan.buffers.len());
        for (i, &b) in plan.buffers.iter().enumerate() {
            if b > max_bind {
                return Err(Error::input(format!(
                    "input {h}×{w} is too large for this adapter: an activation needs {b} bytes, the binding limit is {max_bind}"
                )));
            }
            pooled.push(gpu.storage(&format!("act{i}"), b));
        }
        let mut buffer_bytes: u64 = plan.bytes_with_reuse;
        let mut dedicated: HashMap<usize, wgpu::Buffer> = HashMap::new();
        let mut add_buffer = |label: &str, bytes: u64| -> Result<wgpu::Buffer> {
            if bytes > max_bind {
                return Err(Error::input(format!("input {h}×{w} is too large: {label} needs {bytes} bytes")));
            }
            buffer_bytes += bytes;
            Ok(gpu.storage(label, bytes))
        };
        for (id, t) in graph.tensors.iter().enumerate() {
            if t.role != Role::Pooled {
                // output0 is written in f32 by the head in every precision
                let bytes = if id == graph.output0.id { t.bytes() } else { gpu.store_len(t.elements()) };
                dedicated.insert(id, add_buffer(&t.label, bytes)?);
            }
        }
        // The network's boundary is f32 in every precision: with f16 storage the image is
        // narrowed into the stored input first and the protos widened into f32 last.
        let stored = store != Precision::F32;
        let mut f32_boundary = |r: &TRef, label: &str| -> Result<Tensor> {
            let bytes = 4 * r.c as u64 * r.h as u64 * r.w as u64;
            Ok(Tensor::new(add_buffer(label, bytes)?, 0, [r.c, r.h, r.w]))
        };
        let input_f32 = if stored { Some(f32_boundary(&graph.input, "input.f32")?) } else { None };
        let protos_f32 = match (&graph.protos, stored) {
            (Some(p), true) => Some(f32_boundary(p, "protos.f32")?),
            _ => None,
        };
        let view = |r: &TRef| -> Tensor {
            let buf = match plan.assign[r.id] {
                Some(b) => pooled[b].clone(),
                None => dedicated[&r.id].clone(),
            };
            Tensor::new(buf, r.c0 * r.h * r.w, [r.c, r.h, r.w])
        };
        // The ops prepare their dispatches in parallel: each creates the pipelines it needs,
        // and the driver's per-pipeline work (lavapipe: SPIR-V to NIR and its optimisation,
        // about a second for a row-octet 3×3) is what start-up waits for. The order of the
        // dispatches stays the graph's.
        use rayon::prelude::*;
        let per_op: Vec<Vec<Dispatch>> = graph
            .ops
            .par_iter()
            .map(|op| -> Result<Vec<Dispatch>> {
                let x = view(&op.inputs[0]);
                let y = view(&op.output);
                let label = op.label.as_str();
                let ds = match &op.kind {
                    OpKind::Conv { key, .. } => {
                        let res = op.residual.as_ref().map(view);
                        ops::conv2d(gpu, label, &x, self.conv(key)?, res.as_ref(), &y)?
                    }
                    OpKind::ConvT2x2 { key } => match self.weights.get(key) {
                        Some(Uploaded::ConvT(wt)) => ops::conv_transpose2x2(gpu, label, &x, wt, &y)?,
                        _ => return Err(Error::Model(format!("{key}: weights not uploaded"))),
                    },
                    OpKind::MaxPool { k, s, p } => ops::maxpool(gpu, label, &x, *k, *s, *p, &y)?,
                    OpKind::Upsample { scale } => ops::upsample_nearest(gpu, label, &x, *scale, &y)?,
                    OpKind::Copy => ops::copy(gpu, label, &x, &y)?,
                    OpKind::HeadDecode { reg_max, stride, a0 } => {
                        let cls = view(&op.inputs[1]);
                        let mc = op.inputs.get(2).map(view);
                        ops::head_decode(gpu, label, &x, &cls, mc.as_ref(), *reg_max, *stride, *a0, &y)?
                    }
                    OpKind::Focal { key } => match self.weights.get(key) {
                        Some(Uploaded::Focal(wt)) => ops::focal_next(gpu, label, &x, wt, &y)?,
                        _ => return Err(Error::Model(format!("{key}: weights not uploaded"))),
                    },
                    OpKind::Ema { key } => match self.weights.get(key) {
                        Some(Uploaded::Ema(wt)) => ops::ema(gpu, label, &x, wt, &y)?,
                        _ => return Err(Error::Model(format!("{key}: weights not uploaded"))),
                    },
                };
                Ok(ds)
            })
            .collect::<Result<_>>()?;
        let mut dispatches = Vec::new();
        let mut dispatch_layers = Vec::new();
        if let Some(x) = &input_f32 {
            dispatches.extend(ops::convert_precision(gpu, "input", x, &view(&graph.input), true)?);
            dispatch_layers.push(0);
        }
        for (op, ds) in graph.ops.iter().zip(per_op) {
            dispatch_layers.extend(std::iter::repeat_n(op.layer, ds.len()));
            dispatches.extend(ds);
        }
        if let (Some(p), Some(y)) = (&graph.protos, &protos_f32) {
            let last = graph.ops.last().map_or(0, |op| op.layer);
            dispatches.extend(ops::convert_precision(gpu, "protos", &view(p), y, false)?);
            dispatch_layers.push(last);
        }
        let input = input_f32.unwrap_or_else(|| view(&graph.input));
        let output0 = view(&graph.output0);
        let protos = protos_f32.or_else(|| graph.protos.as_ref().map(view));
        let readback0 = Readback::new(gpu, output0.len() as u64 * 4);
        let readback1 = protos.as_ref().map(|p| Readback::new(gpu, p.len() as u64 * 4));
        buffer_bytes += readback0.buffer.size() + readback1.as_ref().map_or(0, |r| r.buffer.size());
        Ok(Session {
            graph,
            plan,
            input,
            output0,
            protos,
            dispatches,
            dispatch_layers,
            readback0,
            readback1,
            buffer_bytes,
        })
    }

    fn conv(&self, key: &str) -> Result<&ops::ConvWeights> {
        match self.weights.get(key) {
            Some(Uploaded::Conv(w)) => Ok(w),
            _ => Err(Error::Model(format!("{key}: weights not uploaded"))),
        }
    }

    /// Convenience: upload `images` (CHW f32, 3×h×w, values 0..1), run one submit, read
    /// output0 and the protos back.
    pub fn forward(&mut self, images: &[f32], h: u32, w: u32) -> Result<ForwardOutput> {
        let want = 3 * h as usize * w as usize;
        if images.len() != want {
            return Err(Error::input(format!("images has {} values, a 3×{h}×{w} input needs {want}", images.len())));
        }
        let gpu = self.gpu.clone();
        let s = self.session(h, w)?;
        gpu.write(&s.input.buffer, 0, images);
        let mut enc = gpu.encoder();
        s.record(&mut enc);
        s.readback0.copy_from(&mut enc, &s.output0.buffer, 0, s.output0.len() as u64 * 4);
        if let (Some(p), Some(rb)) = (&s.protos, &s.readback1) {
            rb.copy_from(&mut enc, &p.buffer, 0, p.len() as u64 * 4);
        }
        gpu.queue.submit([enc.finish()]);
        let out0: Vec<f32> =
            s.readback0.read(&gpu, s.output0.len() as usize)?.into_iter().map(f32::from_bits).collect();
        let out1 = match (&s.protos, &s.readback1) {
            (Some(p), Some(rb)) => Some(rb.read(&gpu, p.len() as usize)?.into_iter().map(f32::from_bits).collect()),
            _ => None,
        };
        let o = s.output0.shape;
        let p = s.protos.as_ref().map_or([0; 3], |p| p.shape);
        Ok(ForwardOutput {
            output0: out0,
            output0_shape: [1, o[0] as usize, o[2] as usize],
            output1: out1,
            output1_shape: [1, p[0] as usize, p[1] as usize, p[2] as usize],
        })
    }
}

impl Session {
    /// [3, h, w] f32 — write the preprocessed image here.
    pub fn input(&self) -> &Tensor {
        &self.input
    }
    /// [4+nc+nm, 1, A]
    pub fn output0(&self) -> &Tensor {
        &self.output0
    }
    /// [nm, h/s, w/s]
    pub fn protos(&self) -> Option<&Tensor> {
        self.protos.as_ref()
    }
    pub fn dispatches(&self) -> &[Dispatch] {
        &self.dispatches
    }
    /// The layer index of each dispatch.
    pub fn dispatch_layers(&self) -> &[usize] {
        &self.dispatch_layers
    }
    /// Record the whole forward pass into `enc` (one compute pass; wgpu orders the
    /// dispatches, each reads what the previous ones wrote).
    pub fn record(&self, enc: &mut wgpu::CommandEncoder) {
        let mut pass =
            enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("forward"), timestamp_writes: None });
        for d in &self.dispatches {
            d.record(&mut pass);
        }
    }
    /// Useful floating-point operations of one forward pass.
    pub fn flops(&self) -> u64 {
        2 * self.graph.macs()
    }
}
