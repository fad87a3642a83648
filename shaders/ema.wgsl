// EMA (Efficient Multi-Scale Attention, docs/reference-semantics.md §ema): the kernels that are not
// convolutions. With G groups of Cg = C/G channels (group k = channels [k·Cg, (k+1)·Cg)), g = x:
//   ema_pool     pools[c, j]  = mean over x of g[c, j, :] (j < h), mean over y of g[c, :, j-h] (j >= h)
//   (conv.wgsl)  gates = sigmoid(conv1x1(pools)) as a grouped 1x1 conv over a [C, 1, h+w] "image"
//   ema_gn_stats per channel: mean and 1/sqrt(var + eps) over h·w of t = g·gate_h·gate_w
//                (GroupNorm with num_groups == num_channels = per-channel normalisation)
//   (conv.wgsl)  x2 = conv3x3(g), grouped, weights shared across groups
//   ema_softmax2 per group: s2 = softmax over its Cg channels of mean_hw(x2)
//   ema_out      w = Σ_c s1[c]·x2[c] + s2[c]·x1[c] with x1 = GN(t) recomputed on the fly;
//                out = g·sigmoid(w)
// s1 = softmax over channels of mean_hw(x1). mean_hw(GN(t))[c] is exactly the GroupNorm bias
// β[c], so s1 = softmax(β) is computed once at upload time.
//
// The small per-channel data live in one scratch buffer `sm`:
//   [pool_off ..) pools [C, h+w], [gate_off ..) gates [C, h+w], [stat_off ..) (mean, rstd) × C,
//   [s2_off ..) s2 [C].
// `consts` = [γ (Cg), β (Cg), s1 (Cg)].
//#include "include/activations"

struct Params {
    c: u32, h: u32, w: u32, cg: u32,
    x_off: u32, y_off: u32, pool_off: u32, gate_off: u32,
    stat_off: u32, s2_off: u32, eps: f32, _p0: u32,
}

// x, y, x2 and sm hold activations in the storage precision (src/gpu/device_table.rs): the
// convolutions read the pools from sm and write the gates into it, and write x2.
alias Store = f32;

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> consts: array<f32>;
@group(0) @binding(2) var<storage, read_write> x: array<Store>;
@group(0) @binding(3) var<storage, read_write> sm: array<Store>;
@group(0) @binding(4) var<storage, read_write> x2: array<Store>;
@group(0) @binding(5) var<storage, read_write> y: array<Store>;

// Directional average pools: one invocation per (channel, row-or-column). Workgroup size 64.
@compute @workgroup_size(64)
fn ema_pool(@builtin(global_invocation_id) gid: vec3<u32>) {
    let hw1 = p.h + p.w;
    let i = gid.x;
    if (i >= p.c * hw1) {
        return;
    }
    let c = i / hw1;
    let j = i % hw1;
    let base = p.x_off + c * p.h * p.w;
    var s = 0.0;
    if (j < p.h) {
        for (var xx = 0u; xx < p.w; xx++) {
            s += f32(x[base + j * p.w + xx]);
        }
        s /= f32(p.w);
    } else {
        let xx = j - p.h;
        for (var yy = 0u; yy < p.h; yy++) {
            s += f32(x[base + yy * p.w + xx]);
        }
        s /= f32(p.h);
    }
    sm[p.pool_off + i] = Store(s);
}

// (i / d, i % d) without integer division: lavapipe scalarises vector integer division
// (one scalar divide per lane), which dominated the GroupNorm statistics pass. The float
// quotient is off by at most one for i < 2^24 and is corrected exactly.
fn div_mod(i: u32, d: u32) -> vec2<u32> {
    var q = u32(f32(i) / f32(d));
    if (q * d > i) {
        q -= 1u;
    }
    if ((q + 1u) * d <= i) {
        q += 1u;
    }
    return vec2<u32>(q, i - q * d);
}

// (row, column) of pixel pix of a plane.
fn row_col(pix: u32) -> vec2<u32> {
    return div_mod(pix, p.w);
}

fn gated(c: u32, pix: u32) -> f32 {
    let hw1 = p.h + p.w;
    let rc = row_col(pix);
    let gy = f32(sm[p.gate_off + c * hw1 + rc.x]);
    let gx = f32(sm[p.gate_off + c * hw1 + p.h + rc.y]);
    return f32(x[p.x_off + c * p.h * p.w + pix]) * gy * gx;
}

// Workgroup-wide sum of 256 partial values. With subgroup operations (gpu table, `subgroups`):
// each subgroup adds its lanes in registers, one barrier, then every invocation adds the few
// subgroup partials; without them a tree in workgroup memory (8 barriers).
var<workgroup> red: array<f32, 256>;

//#if subgroups
// The subgroup builtins of an entry point that reduces; it stores them in `subgroup`.
struct Subgroup {
    @builtin(subgroup_invocation_id) lane: u32,
    @builtin(subgroup_id) id: u32,
    @builtin(num_subgroups) count: u32,
}
var<private> subgroup: Subgroup;

fn wg_sum(v: f32, lid: u32) -> f32 {
    let part = subgroupAdd(v);
    if (subgroup.lane == 0u) {
        red[subgroup.id] = part;
    }
    workgroupBarrier();
    var t = 0.0;
    for (var i = 0u; i < subgroup.count; i++) {
        t += red[i];
    }
    workgroupBarrier();
    return t;
}
//#else
fn wg_sum(v: f32, lid: u32) -> f32 {
    red[lid] = v;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if (lid < s) {
            red[lid] += red[lid + s];
        }
        workgroupBarrier();
    }
    let r = red[0];
    workgroupBarrier();
    return r;
}
//#endif

// Per-channel GroupNorm statistics of the gated tensor: one workgroup per channel, 256 lanes
// striding over h·w (the reductions are long: up to 160·160 = 25600 values at P2 for 640).
@compute @workgroup_size(256)
fn ema_gn_stats(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid3: vec3<u32>,
//#if subgroups
    sg: Subgroup,
//#endif
) {
//#if subgroups
    subgroup = sg;
//#endif
    let c = wid.x;
    let lid = lid3.x;
    let n = p.h * p.w;
    var s = 0.0;
    for (var i = lid; i < n; i += 256u) {
        s += gated(c, i);
    }
    let mean = wg_sum(s, lid) / f32(n);
    var v = 0.0;
    for (var i = lid; i < n; i += 256u) {
        let d = gated(c, i) - mean;
        v += d * d;
    }
    let var_ = wg_sum(v, lid) / f32(n);
    if (lid == 0u) {
        sm[p.stat_off + 2u * c] = Store(mean);
        sm[p.stat_off + 2u * c + 1u] = Store(inverseSqrt(var_ + p.eps));
    }
}

// Per group: the channel means of x2, then their softmax. One workgroup per group.
@compute @workgroup_size(256)
fn ema_softmax2(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid3: vec3<u32>,
//#if subgroups
    sg: Subgroup,
//#endif
) {
//#if subgroups
    subgroup = sg;
//#endif
    let k = wid.x;
    let lid = lid3.x;
    let n = p.h * p.w;
    for (var j = 0u; j < p.cg; j++) {
        let c = k * p.cg + j;
        var s = 0.0;
        for (var i = lid; i < n; i += 256u) {
            s += f32(x2[c * n + i]);
        }
        let m = wg_sum(s, lid) / f32(n);
        if (lid == 0u) {
            sm[p.s2_off + c] = Store(m);
        }
    }
    if (lid == 0u) {
        group_softmax(k);
    }
}

// In place: the softmax of group k's channel means in sm[s2_off + k cg ..][..cg].
fn group_softmax(k: u32) {
    var mx = -3.4028235e38;
    for (var j = 0u; j < p.cg; j++) {
        mx = max(mx, f32(sm[p.s2_off + k * p.cg + j]));
    }
    var tot = 0.0;
    for (var j = 0u; j < p.cg; j++) {
        let e = exp(f32(sm[p.s2_off + k * p.cg + j]) - mx);
        sm[p.s2_off + k * p.cg + j] = Store(e);
        tot += e;
    }
    for (var j = 0u; j < p.cg; j++) {
        sm[p.s2_off + k * p.cg + j] = Store(f32(sm[p.s2_off + k * p.cg + j]) / tot);
    }
}

// One invocation per (group, pixel): the cross-spatial weight and the final gating of the
// group's Cg channels. Workgroup size 64.
@compute @workgroup_size(64)
fn ema_out(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let n = p.h * p.w;
    let i = gid.x + gid.y * nwg.x * 64u;
    let groups = p.c / p.cg;
    if (i >= groups * n) {
        return;
    }
    let k = i / n;
    let pix = i % n;
    var wm = 0.0;
    for (var j = 0u; j < p.cg; j++) {
        let c = k * p.cg + j;
        let x1 = (gated(c, pix) - f32(sm[p.stat_off + 2u * c])) * f32(sm[p.stat_off + 2u * c + 1u]) * consts[j] + consts[p.cg + j];
        wm += consts[2u * p.cg + j] * f32(x2[c * n + pix]) + f32(sm[p.s2_off + c]) * x1;
    }
    let gate = sigmoid(wm);
    for (var j = 0u; j < p.cg; j++) {
        let c = k * p.cg + j;
        y[p.y_off + c * n + pix] = Store(f32(x[p.x_off + c * n + pix]) * gate);
    }
}

// ---------- the quad variants: h and w multiples of 4, x and y views at quad offsets ----------
// The same passes on quads (4 pixels of a row as one vec4): lavapipe pays per load, not per byte
// (conv_quad.wgsl), so each pass loads about a quarter as often. The small buffer's gate rows
// start on quads because h + w is a multiple of 4 (the Rust side checks the layout).
@group(0) @binding(2) var<storage, read_write> xq: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> smq: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> x2q: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> yq: array<vec4<f32>>;

// A quad kernel binds the small buffer only as quads (one binding, one type per entry point):
// its scalars are components.
fn sm_get(j: u32) -> f32 {
    return smq[j >> 2u][j & 3u];
}

fn sm_set(j: u32, v: f32) {
    smq[j >> 2u][j & 3u] = v;
}

// (row, quad column) of quad i of a plane.
fn quad_row_col(i: u32) -> vec2<u32> {
    return div_mod(i, p.w >> 2u);
}

fn sum4(v: vec4<f32>) -> f32 {
    return (v.x + v.y) + (v.z + v.w);
}

// gated() for quad i of channel c.
fn gated_q(c: u32, i: u32) -> vec4<f32> {
    let hw1 = p.h + p.w;
    let rc = quad_row_col(i);
    let gy = sm_get(p.gate_off + c * hw1 + rc.x);
    let gx = smq[((p.gate_off + c * hw1 + p.h) >> 2u) + rc.y];
    return xq[((p.x_off + c * p.h * p.w) >> 2u) + i] * gy * gx;
}

// Directional pools: invocations [0, c h) pool one row each over its w / 4 quads; invocations
// [c h, c h + c w / 4) pool 4 columns each over h quads and store them as one quad.
@compute @workgroup_size(64)
fn ema_pool_q(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let wq = p.w >> 2u;
    let hw1 = p.h + p.w;
    let rows = p.c * p.h;
    if (i >= rows + p.c * wq) {
        return;
    }
    if (i < rows) {
        let c = i / p.h;
        let r = i - c * p.h;
        let base = ((p.x_off + c * p.h * p.w) >> 2u) + r * wq;
        var s = vec4<f32>(0.0);
        for (var q = 0u; q < wq; q++) {
            s += xq[base + q];
        }
        sm_set(p.pool_off + c * hw1 + r, sum4(s) / f32(p.w));
    } else {
        let j = i - rows;
        let c = j / wq;
        let q = j - c * wq;
        let base = ((p.x_off + c * p.h * p.w) >> 2u) + q;
        var s = vec4<f32>(0.0);
        for (var r = 0u; r < p.h; r++) {
            s += xq[base + r * wq];
        }
        smq[((p.pool_off + c * hw1 + p.h) >> 2u) + q] = s / f32(p.h);
    }
}

// This lane's part of the sum over channel c's quads of the gated values (`squares` false) or of
// their squared deviations from `mean` (true).
fn gated_part_q(c: u32, lid: u32, mean: f32, squares: bool) -> f32 {
    let nq = (p.h * p.w) >> 2u;
    var s = 0.0;
    for (var i = lid; i < nq; i += 256u) {
        let d = gated_q(c, i) - vec4<f32>(mean);
        s += sum4(select(d, d * d, squares));
    }
    return s;
}

// ema_gn_stats on quads: one workgroup per channel, 256 lanes striding over its quads.
@compute @workgroup_size(256)
fn ema_gn_stats_q(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid3: vec3<u32>,
//#if subgroups
    sg: Subgroup,
//#endif
) {
//#if subgroups
    subgroup = sg;
//#endif
    let c = wid.x;
    let lid = lid3.x;
    let n = f32(p.h * p.w);
    let mean = wg_sum(gated_part_q(c, lid, 0.0, false), lid) / n;
    let var_ = wg_sum(gated_part_q(c, lid, mean, true), lid) / n;
    if (lid == 0u) {
        sm_set(p.stat_off + 2u * c, mean);
        sm_set(p.stat_off + 2u * c + 1u, inverseSqrt(var_ + p.eps));
    }
}

// ema_softmax2 with the channel means of x2 summed over quads.
@compute @workgroup_size(256)
fn ema_softmax2_q(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid3: vec3<u32>,
//#if subgroups
    sg: Subgroup,
//#endif
) {
//#if subgroups
    subgroup = sg;
//#endif
    let k = wid.x;
    let lid = lid3.x;
    let nq = (p.h * p.w) >> 2u;
    for (var j = 0u; j < p.cg; j++) {
        let c = k * p.cg + j;
        var s = 0.0;
        for (var i = lid; i < nq; i += 256u) {
            s += sum4(x2q[c * nq + i]);
        }
        let m = wg_sum(s, lid) / f32(4u * nq);
        if (lid == 0u) {
            sm[p.s2_off + c] = Store(m);
        }
    }
    if (lid == 0u) {
        group_softmax(k);
    }
}

// One invocation per (group, quad): ema_out for 4 pixels.
@compute @workgroup_size(64)
fn ema_out_q(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let nq = (p.h * p.w) >> 2u;
    let i = gid.x + gid.y * nwg.x * 64u;
    let groups = p.c / p.cg;
    if (i >= groups * nq) {
        return;
    }
    let k = i / nq;
    let qi = i - k * nq;
    var wm = vec4<f32>(0.0);
    for (var j = 0u; j < p.cg; j++) {
        let c = k * p.cg + j;
        let x1 = (gated_q(c, qi) - vec4<f32>(sm_get(p.stat_off + 2u * c))) * sm_get(p.stat_off + 2u * c + 1u) * consts[j] + vec4<f32>(consts[p.cg + j]);
        wm += consts[2u * p.cg + j] * x2q[c * nq + qi] + sm_get(p.s2_off + c) * x1;
    }
    let gate = vec4<f32>(1.0) / (vec4<f32>(1.0) + exp(-wm));
    for (var j = 0u; j < p.cg; j++) {
        let c = k * p.cg + j;
        yq[((p.y_off + c * p.h * p.w) >> 2u) + qi] = xq[((p.x_off + c * p.h * p.w) >> 2u) + qi] * gate;
    }
}
