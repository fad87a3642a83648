// Depthwise convolution (groups == c_in == c_out), stride 1, square kernels K and dilation whose
// halo (k-1)·dilation is at most 18 — FocalNextBlock's 7x7 and 7x7 dilation-3 — with the same
// fused epilogue as conv.wgsl (bias, activation, residual after the activation, slice offsets).
//
// Work split: a workgroup computes an 8-row x 64-column output tile of one channel (workgroup
// y = channel, so the 49 weights are uniform loads). It first stages the input tile with its
// halo in workgroup memory, writing zeros for the padding, so the inner loop is a plain sliding
// window with no bounds checks: each staged value is reused by up to k·k outputs instead of
// being re-read (and re-checked) from the storage buffer for every tap. One invocation = 8
// consecutive outputs of one row: per kernel row it loads the 8 + (K-1)·DIL staged values once
// into registers and slides the window over them (K·8 FMAs per 8 + (K-1)·DIL loads, instead
// of one load per FMA). Workgroup size 64.
// Measured against the general kernel in docs/kernels.md.
// `dwconv` runs in both storage precisions (it is the gpu table's depthwise kernel: loads through
// f32(..), stores through Store(..), the tile and accumulators f32); `dwconv_q` is lavapipe-only
// and f32-only (its quad views are vec4<f32>).
//#include "include/activations"

struct Params {
    c: u32, h: u32, w: u32, x_off: u32,
    kh: u32, kw: u32, dil: u32, pad: u32,
    act: u32, has_res: u32, r_off: u32, y_off: u32,
    tiles_x: u32, oh: u32, ow: u32, _p0: u32,
}

alias Store = f32;
//#include "include/conv_bindings"

// Kernel size and dilation are pipeline constants (one pipeline per shape, compiled once), so
// the tap loops unroll into straight-line FMAs with constant workgroup-memory offsets; with
// them as uniforms the loop overhead dominated (measured, docs/kernels.md).
override K: u32 = 7u;
override DIL: u32 = 1u;

const TH: u32 = 8u;
const TW: u32 = 64u;
const HALO: u32 = 18u;
const SW: u32 = TW + HALO; // staged row length
const PX: u32 = 8u; // consecutive outputs per invocation (the sliding window)
var<workgroup> tile: array<f32, 2132>; // (TH + HALO) * (TW + HALO)

@compute @workgroup_size(64)
fn dwconv(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid3: vec3<u32>) {
    let lid = lid3.x;
    let ch = wid.y;
    let ty = wid.x / p.tiles_x;
    let tx = wid.x % p.tiles_x;
    let oy0 = ty * TH;
    let ox0 = tx * TW;
    let rows = TH + (K - 1u) * DIL; // halo actually needed
    let cols = TW + (K - 1u) * DIL;
    let cb = p.x_off + ch * p.h * p.w;
    // stage input rows oy0-pad .. oy0-pad+rows, cols ox0-pad .. ox0-pad+cols (zeros outside);
    // row by row so there is no integer division (vector division is scalarised on the CPU)
    for (var r = 0u; r < rows; r++) {
        let iy = i32(oy0 + r) - i32(p.pad);
        let row_ok = iy >= 0 && iy < i32(p.h);
        for (var c = lid; c < cols; c += 64u) {
            let ix = i32(ox0 + c) - i32(p.pad);
            let inside = row_ok && ix >= 0 && ix < i32(p.w);
            let idx = select(cb, cb + u32(iy) * p.w + u32(ix), inside);
            tile[r * SW + c] = select(0.0, f32(x[idx]), inside);
        }
    }
    workgroupBarrier();
    let row = lid / PX;        // 0..7
    let c0 = (lid % PX) * PX;  // 0, 8, .., 56
    let b = bias[ch / 4u][ch % 4u];
    var acc: array<f32, 8>;
    for (var j = 0u; j < PX; j++) {
        acc[j] = b;
    }
    let wb = ch / 4u * K * K; // conv.wgsl packing with cin_pg = 1
    let lane = ch % 4u;
    for (var ky = 0u; ky < K; ky++) {
        // one row of the window in registers: PX + (K-1)·DIL values, each reused by up to K outputs
        let rb = (row + ky * DIL) * SW + c0;
        var win: array<f32, 26>;
        for (var t = 0u; t < PX + (K - 1u) * DIL; t++) {
            win[t] = tile[rb + t];
        }
        for (var kx = 0u; kx < K; kx++) {
            let wv = f32(wts[wb + ky * K + kx][lane]);
            for (var j = 0u; j < PX; j++) {
                acc[j] = fma(wv, win[kx * DIL + j], acc[j]);
            }
        }
    }
    let oy = oy0 + row;
    if (oy >= p.oh) {
        return;
    }
    for (var j = 0u; j < PX; j++) {
        let ox = ox0 + c0 + j;
        if (ox < p.ow) {
            let o = ch * p.oh * p.ow + oy * p.ow + ox;
            var v = apply_act(acc[j], p.act);
            if (p.has_res != 0u) {
                v += f32(res[p.r_off + o]);
            }
            y[p.y_off + o] = Store(v);
        }
    }
}

// ---- row-quad variant: rows of whole quads (width a multiple of 4, offsets multiples of 4) ----
//
// For the reason and layout of conv_quad.wgsl (on lavapipe a kernel pays per load per lane,
// whatever the load's width): one invocation = QN output quads (4 QN pixels) of one row of one
// channel, read straight from the storage buffer as quads, no workgroup memory. Per kernel row
// it loads the QN + 2 HQ input quads under the segment (HQ = ceil(pad / 4) quads of halo on
// each side, zeros outside the image) and the row's K weights as two vec4 (`wrow`, packed at
// upload as [c][ky][8]); each tap is then a constant shuffle of two neighbouring quads.
// Per kernel row: QN + 2 HQ + 2 loads for 4 QN K MACs (QN = 8, 7x7: 12 loads for 224 MACs at
// dilation 1, 16 at dilation 3), where the staged kernel above does a workgroup-memory load
// per tap position plus the staging. The arrays are indexed in loops that run to their length
// (conv_quad.wgsl says why).
// The padding is a pipeline constant here ("same" padding, (K - 1) DIL / 2), so every tap's
// quad and shift are constants; so are the epilogue's activation and residual (a uniform
// branch in them made lavapipe re-specialise the conv kernels at every dispatch,
// conv_quad.wgsl).
override QN: u32 = 8u;
override PAD: u32 = 3u;
override HQ: u32 = 1u; // halo quads per side: ceil(PAD / 4), at most 3
override ACT: u32 = 0u;
override HAS_RES: bool = false;

@group(0) @binding(1) var<storage, read> wrow: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> xq: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> rq: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> yq: array<vec4<f32>>;

// 4 consecutive values starting `s` (0..3) into quad a, continuing into b.
fn shifted(a: vec4<f32>, b: vec4<f32>, s: u32) -> vec4<f32> {
    switch s {
        case 1u: { return vec4<f32>(a.y, a.z, a.w, b.x); }
        case 2u: { return vec4<f32>(a.z, a.w, b.x, b.y); }
        case 3u: { return vec4<f32>(a.w, b.x, b.y, b.z); }
        default: { return a; }
    }
}

@compute @workgroup_size(64)
fn dwconv_q(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = p.tiles_x * p.oh * p.c; // tiles_x = segments per row
    if (gid.x >= n) {
        return;
    }
    let row = gid.x / p.tiles_x; // channel * oh + oy
    let seg = gid.x - row * p.tiles_x;
    let ch = row / p.oh;
    let oy = row - ch * p.oh;
    let wq = i32(p.w >> 2u);
    let planeq = (p.x_off >> 2u) + ch * ((p.h * p.w) >> 2u);
    let qx0 = i32(seg * QN) - i32(HQ); // first input quad read
    let b = bias[ch / 4u][ch % 4u];
    var acc: array<vec4<f32>, 8>;
    for (var j = 0u; j < 8u; j++) {
        acc[j] = vec4<f32>(b);
    }
    for (var ky = 0u; ky < K; ky++) {
        let iy = i32(oy + ky * DIL) - i32(PAD);
        let row_ok = iy >= 0 && iy < i32(p.h);
        let rb = planeq + u32(clamp(iy, 0, i32(p.h) - 1)) * u32(wq);
        var q: array<vec4<f32>, 14>;
        for (var k = 0u; k < 14u; k++) {
            if (k < QN + 2u * HQ) {
                let qx = qx0 + i32(k);
                let ok = row_ok && qx >= 0 && qx < wq;
                q[k] = select(vec4<f32>(0.0), xq[rb + u32(clamp(qx, 0, wq - 1))], ok);
            }
        }
        let w0 = wrow[(ch * K + ky) * 2u];
        let w1 = wrow[(ch * K + ky) * 2u + 1u];
        let wk = array<f32, 8>(w0.x, w0.y, w0.z, w0.w, w1.x, w1.y, w1.z, w1.w);
        for (var kx = 0u; kx < 8u; kx++) {
            if (kx < K) {
                // input pixel of output pixel 4j + m: 4j + m + kx DIL - pad, i.e. offset
                // 4 HQ + kx DIL - pad from the first quad read
                let o = 4u * HQ + kx * DIL - PAD;
                for (var j = 0u; j < 8u; j++) {
                    if (j < QN) {
                        let t = 4u * j + o;
                        let v = shifted(q[min(t >> 2u, 12u)], q[min((t >> 2u) + 1u, 13u)], t & 3u);
                        acc[j] = fma(vec4<f32>(wk[kx]), v, acc[j]);
                    }
                }
            }
        }
    }
    let owq = p.ow >> 2u;
    let ob = ch * ((p.oh * p.ow) >> 2u) + oy * owq + seg * QN;
    for (var j = 0u; j < 8u; j++) {
        if (j < QN && seg * QN + j < owq) {
            var v = apply_act4(acc[j], ACT);
            if (HAS_RES) {
                v += rq[(p.r_off >> 2u) + ob + j];
            }
            yq[(p.y_off >> 2u) + ob + j] = v;
        }
    }
}
