// FocalNextBlock's LayerNorm over channels (channels-last LayerNorm applied to a CHW tensor:
// each pixel is normalised over its c values, biased variance, eps from the uniform).
// Only the normalisation is done here: the LayerNorm's affine weight and bias are folded into
// pwconv1 at upload time (W1·(γ⊙n + β) + b1 = (W1·diag γ)·n + (W1·β + b1)), so the MLP is two
// plain 1x1 convs (conv.wgsl) with GELU and the residual fused into their epilogues.
//
// One invocation = one pixel, two passes over its c channels (mean, then centred variance, for
// accuracy); consecutive lanes read consecutive pixels of a channel plane. Workgroup size 64.
struct Params {
    c: u32, plane: u32, x_off: u32, y_off: u32,
    eps: f32, _p0: u32, _p1: u32, _p2: u32,
}

// Activations in the storage precision (src/gpu/device_table.rs).
alias Store = f32;

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> x: array<Store>;
@group(0) @binding(2) var<storage, read_write> y: array<Store>;

@compute @workgroup_size(64)
fn ln_channels(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if (i >= p.plane) {
        return;
    }
    let base = p.x_off + i;
    var s = 0.0;
    for (var c = 0u; c < p.c; c++) {
        s += f32(x[base + c * p.plane]);
    }
    let mean = s / f32(p.c);
    var v = 0.0;
    for (var c = 0u; c < p.c; c++) {
        let d = f32(x[base + c * p.plane]) - mean;
        v += d * d;
    }
    let rstd = inverseSqrt(v / f32(p.c) + p.eps);
    for (var c = 0u; c < p.c; c++) {
        y[p.y_off + i + c * p.plane] = Store((f32(x[base + c * p.plane]) - mean) * rstd);
    }
}
