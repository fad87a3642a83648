// Detect/Segment head decode for one pyramid level, writing anchors [a0, a0 + h*w) of output0
// in ultralytics' export layout: output0 is [4 + nc + nm, A_total] (row r at r * A_total):
//   rows 0..4   cx, cy, w, h in input pixels: DFL (softmax over reg_max bins, expectation of the
//               bin index) gives l, t, r, b in cells; anchor at the cell centre (x+0.5, y+0.5);
//               dist2bbox to xywh; times the level's stride.
//   rows 4..4+nc   sigmoid(class logits)
//   rows 4+nc..    mask coefficients, unchanged.
// One invocation = one anchor (a short serial loop over 4*reg_max + nc + nm channels); the
// kernel is memory-bound and tiny next to the convs. Workgroup size 64.
//#include "include/activations"

struct Params {
    h: u32, w: u32, stride: f32, reg_max: u32,
    nc: u32, nm: u32, a0: u32, a_total: u32,
    box_off: u32, cls_off: u32, mc_off: u32, out_off: u32,
}

// The inputs are activations in the storage precision; output0 is f32 in every precision.
alias Store = f32;

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> box: array<Store>;
@group(0) @binding(2) var<storage, read_write> cls: array<Store>;
@group(0) @binding(3) var<storage, read_write> mc: array<Store>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;

// Expected bin index under softmax over the reg_max logits of one side (max-subtracted).
fn dfl(side: u32, i: u32, plane: u32) -> f32 {
    let base = p.box_off + side * p.reg_max * plane + i;
    var m = -3.4028235e38;
    for (var k = 0u; k < p.reg_max; k++) {
        m = max(m, f32(box[base + k * plane]));
    }
    var s = 0.0;
    var e = 0.0;
    for (var k = 0u; k < p.reg_max; k++) {
        let z = exp(f32(box[base + k * plane]) - m);
        s += z;
        e += z * f32(k);
    }
    return e / s;
}

@compute @workgroup_size(64)
fn decode(@builtin(global_invocation_id) gid: vec3<u32>) {
    let plane = p.h * p.w;
    let i = gid.x;
    if (i >= plane) {
        return;
    }
    let ax = f32(i % p.w) + 0.5;
    let ay = f32(i / p.w) + 0.5;
    let l = dfl(0u, i, plane);
    let t = dfl(1u, i, plane);
    let r = dfl(2u, i, plane);
    let b = dfl(3u, i, plane);
    let x1 = ax - l;
    let y1 = ay - t;
    let x2 = ax + r;
    let y2 = ay + b;
    let o = p.out_off + p.a0 + i;
    let at = p.a_total;
    out[o] = (x1 + x2) * 0.5 * p.stride;
    out[o + at] = (y1 + y2) * 0.5 * p.stride;
    out[o + 2u * at] = (x2 - x1) * p.stride;
    out[o + 3u * at] = (y2 - y1) * p.stride;
    for (var c = 0u; c < p.nc; c++) {
        out[o + (4u + c) * at] = sigmoid(f32(cls[p.cls_off + c * plane + i]));
    }
    for (var c = 0u; c < p.nm; c++) {
        out[o + (4u + p.nc + c) * at] = f32(mc[p.mc_off + c * plane + i]);
    }
}
