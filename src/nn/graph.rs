//! The op graph of one model at one input size, before any GPU work: a list of ops in
//! execution order over symbolic tensors (channel slices of logical CHW tensors). A plain IR:
//! it knows nothing of model specs or blocks. The lowering (`lower.rs`) walks a spec and lets
//! each block emit its ops through a [`Builder`]; the memory plan (`plan.rs`) then gives every
//! pooled tensor a buffer from the lifetimes the op order implies, and the network
//! (`network.rs`) turns each op into GPU dispatches.
use crate::{Error, Result};

/// A channel slice [c0, c0 + c) of logical tensor `id`, whose planes are h×w.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TRef {
    pub id: usize,
    pub c0: u32,
    pub c: u32,
    pub h: u32,
    pub w: u32,
}

impl TRef {
    /// Channels [c0, c0 + n) of this view.
    pub fn slice(&self, c0: u32, n: u32) -> TRef {
        debug_assert!(c0 + n <= self.c);
        TRef { c0: self.c0 + c0, c: n, ..*self }
    }
    pub fn shape(&self) -> [u32; 3] {
        [self.c, self.h, self.w]
    }
}

/// What a logical tensor is for: pooled ones share buffers by lifetime; the others are
/// dedicated because the caller writes or reads them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Input,
    Output0,
    Protos,
    Pooled,
}

#[derive(Clone, Debug)]
pub struct TensorInfo {
    pub label: String,
    pub shape: [u32; 3],
    pub role: Role,
}

impl TensorInfo {
    pub fn elements(&self) -> u64 {
        self.shape.iter().map(|&x| x as u64).product::<u64>()
    }
    /// Bytes as f32.
    pub fn bytes(&self) -> u64 {
        self.elements() * 4
    }
}

/// Convolution hyper-parameters of one op (square kernel, symmetric padding).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvDesc {
    pub k: u32,
    pub s: u32,
    pub p: u32,
    pub d: u32,
    pub g: u32,
    /// SiLU after bias (ultralytics `Conv`), or none (plain `nn.Conv2d`).
    pub act: bool,
    /// Weights are an ultralytics `Conv` (`.conv.weight` + `.bn.*`, folded) rather than a
    /// plain biased `nn.Conv2d` (`.weight` + `.bias`).
    pub bn: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub enum OpKind {
    /// Weights under `key` (the module prefix, e.g. `model.2.cv1`).
    Conv {
        key: String,
        desc: ConvDesc,
    },
    /// ConvTranspose2d k=2 s=2 (Proto's upsample).
    ConvT2x2 {
        key: String,
    },
    MaxPool {
        k: u32,
        s: u32,
        p: u32,
    },
    Upsample {
        scale: u32,
    },
    Copy,
    /// inputs: box logits, class logits, (mask coefficients); output: output0.
    HeadDecode {
        reg_max: u32,
        stride: u32,
        a0: u32,
    },
    Focal {
        key: String,
    },
    Ema {
        key: String,
    },
}

#[derive(Clone, Debug)]
pub struct Op {
    pub layer: usize,
    pub label: String,
    pub kind: OpKind,
    pub inputs: Vec<TRef>,
    pub residual: Option<TRef>,
    pub output: TRef,
    /// Multiply-accumulates (for GFLOPs = 2·MACs).
    pub macs: u64,
}

/// The ops of one model at one input size.
#[derive(Clone, Debug)]
pub struct Graph {
    pub tensors: Vec<TensorInfo>,
    pub ops: Vec<Op>,
    pub input: TRef,
    pub output0: TRef,
    pub protos: Option<TRef>,
    /// Output shape of every layer ([rows, 1, anchors] for the head).
    pub layer_shapes: Vec<[u32; 3]>,
}

/// Tensor planes may be at most this many pixels a side: with [`crate::nn::limits`] every
/// size and multiply-accumulate count of one op then fits in u32 / u64.
pub const MAX_SIDE: u32 = crate::check::MAX_IMAGE_SIDE;

pub(crate) fn check_side(what: &str, h: u32, w: u32) -> Result<()> {
    if h > MAX_SIDE || w > MAX_SIDE {
        return Err(Error::Model(format!("{what} is {h}×{w}: each side must be at most {MAX_SIDE}")));
    }
    Ok(())
}

/// What blocks use to emit ops (see `Block::emit`).
pub struct Builder {
    tensors: Vec<TensorInfo>,
    ops: Vec<Op>,
    layer: usize,
    input: TRef,
    output0: Option<TRef>,
    protos: Option<TRef>,
}

impl Builder {
    pub(crate) fn new(h: u32, w: u32) -> Builder {
        let mut b = Builder {
            tensors: vec![],
            ops: vec![],
            layer: 0,
            input: TRef { id: 0, c0: 0, c: 3, h, w },
            output0: None,
            protos: None,
        };
        b.input = b.tensor("images", 3, h, w, Role::Input);
        b
    }

    fn tensor(&mut self, label: &str, c: u32, h: u32, w: u32, role: Role) -> TRef {
        self.tensors.push(TensorInfo { label: label.to_string(), shape: [c, h, w], role });
        TRef { id: self.tensors.len() - 1, c0: 0, c, h, w }
    }

    /// Ops emitted from now on belong to model layer `layer`.
    pub(crate) fn set_layer(&mut self, layer: usize) {
        self.layer = layer;
    }

    /// The network's input tensor.
    pub fn input(&self) -> TRef {
        self.input
    }

    /// The graph, once every layer has emitted (the head must have made output0).
    pub(crate) fn finish(self, layer_shapes: impl FnOnce(&TRef) -> Vec<[u32; 3]>) -> Result<Graph> {
        let output0 = self.output0.ok_or_else(|| Error::Model("the model has no head".into()))?;
        let layer_shapes = layer_shapes(&output0);
        Ok(Graph {
            tensors: self.tensors,
            ops: self.ops,
            input: self.input,
            output0,
            protos: self.protos,
            layer_shapes,
        })
    }

    pub fn input_hw(&self) -> (u32, u32) {
        (self.input.h, self.input.w)
    }

    /// A new pooled tensor.
    pub fn temp(&mut self, label: &str, c: u32, h: u32, w: u32) -> TRef {
        self.tensor(label, c, h, w, Role::Pooled)
    }

    /// The network's output0 tensor, [rows, 1, anchors].
    pub fn output0(&mut self, rows: u32, anchors: u32) -> TRef {
        let t = self.tensor("output0", rows, 1, anchors, Role::Output0);
        self.output0 = Some(t);
        t
    }

    /// The network's protos tensor (output1).
    pub fn protos(&mut self, c: u32, h: u32, w: u32) -> TRef {
        let t = self.tensor("output1", c, h, w, Role::Protos);
        self.protos = Some(t);
        t
    }

    /// A convolution `y = act(conv(x) + b) (+ residual)`, weights under `key`.
    pub fn conv(&mut self, key: &str, x: &TRef, d: ConvDesc, residual: Option<&TRef>, y: &TRef) -> Result<()> {
        let e = d.d * (d.k - 1) + 1;
        let ok = x.h + 2 * d.p >= e && x.w + 2 * d.p >= e;
        let (oh, ow) = if ok { ((x.h + 2 * d.p - e) / d.s + 1, (x.w + 2 * d.p - e) / d.s + 1) } else { (0, 0) };
        if !ok || (oh, ow) != (y.h, y.w) {
            return Err(Error::Model(format!(
                "{key}: a {k}×{k}/s{s} conv of a {}×{} input does not give the {}×{} output",
                x.h,
                x.w,
                y.h,
                y.w,
                k = d.k,
                s = d.s
            )));
        }
        if let Some(r) = residual {
            if r.shape() != y.shape() {
                return Err(Error::Model(format!(
                    "{key}: residual {:?} does not match output {:?}",
                    r.shape(),
                    y.shape()
                )));
            }
        }
        let macs = y.c as u64 * (oh * ow) as u64 * (x.c / d.g) as u64 * (d.k * d.k) as u64;
        self.op(key, OpKind::Conv { key: key.to_string(), desc: d }, &[x], residual, y, macs)
    }

    /// Any other op.
    pub fn op(
        &mut self,
        label: &str,
        kind: OpKind,
        inputs: &[&TRef],
        residual: Option<&TRef>,
        output: &TRef,
        macs: u64,
    ) -> Result<()> {
        self.ops.push(Op {
            layer: self.layer,
            label: label.to_string(),
            kind,
            inputs: inputs.iter().map(|t| **t).collect(),
            residual: residual.copied(),
            output: *output,
            macs,
        });
        Ok(())
    }
}

impl Graph {
    /// [first, last] op index touching each tensor (None for tensors no op uses).
    pub fn lifetimes(&self) -> Vec<Option<(usize, usize)>> {
        let mut life: Vec<Option<(usize, usize)>> = vec![None; self.tensors.len()];
        for (k, op) in self.ops.iter().enumerate() {
            for t in op.inputs.iter().chain(op.residual.iter()).chain(std::iter::once(&op.output)) {
                let e = &mut life[t.id];
                *e = Some(match *e {
                    None => (k, k),
                    Some((a, _)) => (a, k),
                });
            }
        }
        life
    }

    /// Multiply-accumulates of the whole graph (saturating: a huge model reads as u64::MAX
    /// rather than wrapping to a small number).
    pub fn macs(&self) -> u64 {
        self.ops.iter().fold(0, |a, o| a.saturating_add(o.macs))
    }

    /// Multiply-accumulates per layer.
    pub fn layer_macs(&self) -> Vec<u64> {
        let mut m = vec![0u64; self.layer_shapes.len()];
        for o in &self.ops {
            m[o.layer] = m[o.layer].saturating_add(o.macs);
        }
        m
    }
}
