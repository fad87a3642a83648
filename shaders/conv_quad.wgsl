// Row-quad convolutions: 1x1 stride 1 (`conv1x1q`) and 3x3 pad 1 stride 1 / 2 (`conv3x3q`,
// the stride the pipeline constant STRIDE; labelled conv3x3q / conv3x3s2q), groups == 1, for planes whose width is a multiple of 4 (every YOLOv8 level
// at 640 and 384; conv_tiled.wgsl covers the other widths). Same fused epilogue as the other
// conv families: bias, activation, residual after the activation, channel-slice offsets (all
// multiples of 4 here, which the Rust side checks).
//
// Why this layout (measured, docs/kernels.md). On lavapipe every storage-buffer load is a loop
// over the SIMD lanes with a bounds check per component, so a kernel pays per load per lane,
// nearly independent of the load's width: a vec4 load costs about half of four scalar loads
// (`cargo run --release --example lavapipe_probe`: 0.50 vs 1.06 ns per float). So:
//   - activations are read as vec4 "quads" = 4 consecutive pixels of one row;
//   - one invocation computes QN quads (4 QN pixels) of one output row for 4 CB output
//     channels (CB = 2 or 4 blocks of 4);
//   - a 3x3 stride-1 row of taps over QN quads needs QN + 2 input quads (3 (QN + 2) loads per
//     input channel instead of 9 x 4 QN scalar loads), the shifted taps are register shuffles
//     (free: lavapipe keeps each vec4 component in its own SIMD register);
//   - every weight vec4 (4 output channels of one tap) feeds 4 QN pixels, every input quad
//     feeds 4 CB output channels.
// The accumulators are CB x QN mat4x4 (column k = output channel k of a block of 4, one
// quad): 512 floats at QN = 8, CB = 4, most of them spilled to the stack, which on this
// driver still costs far less than the loads they save. QN (4, 5 or 8) is a pipeline constant the Rust side picks per layer
// so that the row splits into segments with little waste (20 = 4 x 5 quads, 40 = 5 x 8, ...).
//
// Loops over QN. The arrays only become registers when lavapipe unrolls the loops that index
// them, and it does so when the trip count equals the array length: every such loop runs to
// the array length (8, 10, 17) and skips the iterations at or past QN with a branch on the
// constant, which the compiler removes. Loops of QN iterations over arrays of 8 left the
// arrays in memory and ran several times slower at QN = 4 and 5 (8 was as fast as
// hand-unrolled code). The figures, and this kernel against conv_tiled.wgsl, are in
// docs/kernels.md ("Measurements behind the kernel choices").
//
// Weights use conv.wgsl's packing: `[cob4][c_in][kh*kw]` vec4 over 4 output channels, padded
// at upload to a multiple of 4 blocks, so all CB blocks of every channel group exist.
//
// Work items: invocation g computes item `inv` = g mod n_inv of the plane for the channel
// group cb = g / n_inv (4 CB channels), so the groups of one conv share workgroups. With one workgroup row per
// channel group (as conv_tiled.wgsl) a 20x20 P5 map filled 13 of 64 lanes of its workgroups;
// flattening keeps the lanes busy (docs/kernels.md).
//#include "include/quad_acc"

@group(0) @binding(1) var<storage, read> wts: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> x: array<vec4<f32>>;

// One input quad: row base `rb` (in quads), quad column qx, which may be -1 or past the row
// end (zero padding), as may the whole row (`row_ok` false).
fn load_quad(rb: u32, row_ok: bool, qx: i32, wq: i32) -> vec4<f32> {
    let ok = row_ok && qx >= 0 && qx < wq;
    let v = x[rb + u32(clamp(qx, 0, wq - 1))];
    return select(vec4<f32>(0.0), v, ok);
}

fn row3(i: u32) -> Row3 {
    return Row3(wts[i], wts[i + 1u], wts[i + 2u]);
}

// The 3x3 pad-1 kernels at stride s: invocation g computes QN output quads of one row for 4 CB
// channels. Per input channel and kernel row it loads the row's input quads under the
// segment (QN + 2 at stride 1, 2 QN + 1 at stride 2: a quad of halo on each side) and 3 CB
// weight vec4.
fn conv3x3_rows(g: u32, s: u32) {
    if (past_end(g)) {
        return;
    }
    let r = row_item(g);
    var m: Acc;
    init_acc(&m, r.cb0);
    let wq = i32(p.shape.w >> 2u);
    let quads = (p.shape.h * p.shape.w) >> 2u;
    let qx0 = i32(s * r.seg * QN) - 1; // the input quad left of the segment
    let n_load = select(QN + 2u, 2u * QN + 1u, s == 2u);
    let blk = p.shape.c_in * 9u; // one channel block's weights
    // blocks c and d exist only at CB = 4: otherwise they alias b (loaded, never used)
    let extra = select(0u, blk, CB > 2u);
    var wa = r.cb0 * blk;
    let c_in = runtime_count(p.shape.c_in, g);
    for (var ci = 0u; ci < c_in; ci++) {
        let plane = (p.shape.x_off >> 2u) + ci * quads;
        for (var ky = 0u; ky < 3u; ky++) {
            let iy = i32(s * r.oy) + i32(ky) - 1;
            let row_ok = iy >= 0 && iy < i32(p.shape.h);
            let rb = plane + u32(clamp(iy, 0, i32(p.shape.h) - 1)) * u32(wq);
            var q: array<vec4<f32>, 17>;
            for (var k = 0u; k < 17u; k++) {
                if (k < n_load) {
                    q[k] = load_quad(rb, row_ok, qx0 + i32(k), wq);
                }
            }
            let wb = wa + blk;
            let wa_ = row3(wa);
            let wb_ = row3(wb);
            let wc_ = row3(wb + extra);
            let wd_ = row3(wb + 2u * extra);
            for (var j = 0u; j < 8u; j++) {
                if (j < QN) {
                    let i = s * j;
                    m.a[j] = taps(m.a[j], wa_, q[i], q[i + 1u], q[i + 2u], s);
                    m.b[j] = taps(m.b[j], wb_, q[i], q[i + 1u], q[i + 2u], s);
                    if (CB > 2u) {
                        m.c[j] = taps(m.c[j], wc_, q[i], q[i + 1u], q[i + 2u], s);
                        m.d[j] = taps(m.d[j], wd_, q[i], q[i + 1u], q[i + 2u], s);
                    }
                }
            }
            wa += 3u;
        }
    }
    let owq = p.shape.ow >> 2u;
    store_acc(&m, r.cb0, r.oy * owq + r.seg * QN, owq - r.seg * QN);
}

@compute @workgroup_size(WG)
fn conv3x3q(@builtin(global_invocation_id) gid: vec3<u32>) {
    conv3x3_rows(gid.x, STRIDE);
}

// 1x1: the plane is a flat run of quads; invocation = quads QN i .. QN i + QN - 1 x 8 channels
// (per input channel QN + 2 loads feed 32 QN MACs).
@compute @workgroup_size(WG)
fn conv1x1q(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (past_end(gid.x)) {
        return;
    }
    let it = plane_item(gid.x);
    let quads = (p.shape.h * p.shape.w) >> 2u;
    var m: Acc;
    init_acc(&m, it.cb0);
    // quads past the end of the plane read the last quad and are not stored
    var xi: array<u32, 8>;
    for (var j = 0u; j < 8u; j++) {
        if (j < QN) {
            xi[j] = (p.shape.x_off >> 2u) + min(it.q0 + j, quads - 1u);
        }
    }
    var wa = it.cb0 * p.shape.c_in;
    var wb = wa + p.shape.c_in;
    let c_in = runtime_count(p.shape.c_in, gid.x);
    let step = select(0u, p.shape.c_in, CB > 2u);
    for (var ci = 0u; ci < c_in; ci++) {
        let a = wts[wa];
        let b = wts[wb];
        let c = wts[wb + step];
        let d = wts[wb + 2u * step];
        for (var j = 0u; j < 8u; j++) {
            if (j < QN) {
                let v = x[xi[j] + ci * quads];
                m.a[j] = mac(m.a[j], a, v);
                m.b[j] = mac(m.b[j], b, v);
                if (CB > 2u) {
                    m.c[j] = mac(m.c[j], c, v);
                    m.d[j] = mac(m.d[j], d, v);
                }
            }
        }
        wa += 1u;
        wb += 1u;
    }
    store_acc(&m, it.cb0, it.q0, quads - it.q0);
}
