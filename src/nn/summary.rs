//! The layer table of `tapvision info`, like ultralytics' model summary: index, from, repeats,
//! params, module, arguments, plus output shape and GFLOPs at a given input size.
use super::spec::ModelSpec;
use crate::Result;

#[derive(Clone, Debug, serde::Serialize)]
pub struct LayerRow {
    pub index: usize,
    pub from: String,
    pub repeats: u32,
    pub params: u64,
    pub module: String,
    pub args: String,
    /// [c, h, w] ([rows, 1, anchors] for the head).
    pub out_shape: [u32; 3],
    pub gflops: f64,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub layers: Vec<LayerRow>,
    pub params: u64,
    /// 2 × multiply-accumulates of every conv, linear and transposed conv (BatchNorm folded).
    pub gflops: f64,
    pub input: [u32; 2],
    /// Activation bytes of the memory plan at this size, with and without buffer reuse.
    pub activation_bytes: u64,
    pub activation_bytes_without_reuse: u64,
}

/// Parameters of a layer: every expected key that is a parameter (not BatchNorm running
/// statistics), present in the file when one is given (an optional `gamma` only counts if present).
pub fn layer_params(spec: &ModelSpec, i: usize, present: &dyn Fn(&str) -> bool) -> u64 {
    let mut keys = Vec::new();
    spec.layers[i].module.keys(&format!("model.{i}"), &mut keys);
    keys.iter()
        .filter(|k| k.param && (!k.optional || present(&k.name)))
        .map(|k| k.shape.iter().product::<usize>() as u64)
        .sum()
}

pub fn summarize(spec: &ModelSpec, h: u32, w: u32, present: &dyn Fn(&str) -> bool) -> Result<Summary> {
    let g = super::lower(spec, h, w)?;
    let macs = g.layer_macs();
    let layers: Vec<LayerRow> = spec
        .layers
        .iter()
        .map(|l| LayerRow {
            index: l.index,
            from: l.from_text.clone(),
            repeats: l.repeats,
            params: layer_params(spec, l.index, present),
            module: l.module.name().to_string(),
            args: l.module.args_text(),
            out_shape: g.layer_shapes[l.index],
            gflops: 2.0 * macs[l.index] as f64 / 1e9,
        })
        .collect();
    let params = layers.iter().map(|l| l.params).sum();
    let plan = super::plan::Plan::new(&g, 4);
    Ok(Summary {
        params,
        gflops: 2.0 * g.macs() as f64 / 1e9,
        layers,
        input: [h, w],
        activation_bytes: plan.bytes_with_reuse,
        activation_bytes_without_reuse: plan.bytes_without_reuse,
    })
}

impl Summary {
    /// The table as text.
    pub fn render(&self) -> String {
        let mut s = format!(
            "{:>3} {:>16} {:>3} {:>10}  {:<12} {:<32} {:>18} {:>8}\n",
            "", "from", "n", "params", "module", "arguments", "output", "GFLOPs"
        );
        for l in &self.layers {
            let shape = format!("{}×{}×{}", l.out_shape[0], l.out_shape[1], l.out_shape[2]);
            s += &format!(
                "{:>3} {:>16} {:>3} {:>10}  {:<12} {:<32} {:>18} {:>8.3}\n",
                l.index, l.from, l.repeats, l.params, l.module, l.args, shape, l.gflops
            );
        }
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        s += &format!(
            "memory plan: {:.1} MiB of activations in pooled buffers ({:.1} MiB without reuse)\n",
            mib(self.activation_bytes),
            mib(self.activation_bytes_without_reuse)
        );
        s += &format!(
            "summary: {} layers, {} parameters, {:.1} GFLOPs at {}×{} (h×w)\n",
            self.layers.len(),
            self.params,
            self.gflops,
            self.input[0],
            self.input[1]
        );
        s
    }
}
