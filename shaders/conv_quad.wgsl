// Row-quad convolutions: 1x1 stride 1 (`conv1x1q`) and 3x3 pad 1 stride 1 / 2 (`conv3x3q`,
// `conv3x3s2q`), groups == 1, for planes whose width is a multiple of 4 (every YOLOv8 level
// at 640 and 384; conv_tiled.wgsl covers the other widths). Same fused epilogue as the other
// conv families: bias, activation, residual after the activation, channel-slice offsets (all
// multiples of 4 here, which the Rust side checks).
//
// Why this layout (measured, docs/kernels.md). On lavapipe every storage-buffer load is a loop
// over the SIMD lanes with a bounds check per component, so a kernel pays per load per lane,
// nearly independent of the load's width: a vec4 load costs about half of four scalar loads
// (`cargo run --release --example lavapipe_probe`: 0.50 vs 1.06 ns per float). So:
//   - activations are read as vec4 "quads" = 4 consecutive pixels of one row;
//   - one invocation computes 4 quads (16 pixels) of one output row for 8 output channels;
//   - a 3x3 stride-1 row of taps over 4 quads needs 6 input quads (3 x 6 loads per input
//     channel instead of 9 x 16 scalar loads), the shifted taps are register shuffles (free:
//     lavapipe keeps each vec4 component in its own SIMD register);
//   - every weight vec4 (4 output channels of one tap) feeds 16 pixels, every input quad
//     feeds 8 output channels.
// The accumulators are 8 mat4x4 (column k = output channel k of a block of 4, one quad): 128
// floats, written as named variables passed by value. The same tile kept in
// `array<vec4<f32>, N>` variables indexed in loops over pipeline-constant counts ran 2-2.5x
// slower (the arrays were not all promoted to registers), and `mat4x4` keeps the code short.
// Measured: 13-17 GFLOP/s on the 3x3 layers of yolov8n-seg/rubber, 1.5-2.9x conv_tiled.wgsl.
//
// Weights use conv.wgsl's packing: `[cob4][c_in][kh*kw]` vec4 over 4 output channels, padded
// at upload to an even number of blocks, so blocks 2 cb and 2 cb + 1 of every 8-channel
// group cb always exist.
//
// Work items: invocation g computes item `inv` = g mod n_inv of the plane for the 8-channel
// group cb = g / n_inv, so the groups of one conv share workgroups. With one workgroup row per
// channel group (as conv_tiled.wgsl) a 20x20 P5 map filled 13 of 64 lanes of its workgroups;
// flattening made those layers 2-4x faster.
//#include "include/activations"

struct Params {
    c_in: u32, h: u32, w: u32, x_off: u32,
    c_out: u32, oh: u32, ow: u32, y_off: u32,
    segs: u32, n_inv: u32, _act: u32, _has_res: u32,
    r_off: u32, n_cb: u32, _p1: u32, _p2: u32,
}

// Bindings as include/conv_bindings.wgsl, with the activations typed as quads; the element
// offsets in `p` are in floats.
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> wts: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> x: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> res: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> y: array<vec4<f32>>;

// The epilogue is chosen by pipeline constants, not uniforms: ACT as `Act::code()`, HAS_RES
// for a residual added after the activation. Lavapipe recompiled these kernels at every
// dispatch while the activation was a uniform (see runtime_count), and the constant lets the
// compiler drop the unused activations.
override ACT: u32 = 1u;
override HAS_RES: bool = false;

// The input-channel count as a runtime value. Lavapipe specialises a compute shader on the
// uniform values that decide its top-level loop trip counts and branches (NIR uniform
// inlining) and re-specialises it whenever they change: every layer, and every submit in a
// benchmark loop. That recompiled the 4-quad kernels at each dispatch (about 40 ms from Mesa's
// shader disk cache, over a second without it: `MESA_SHADER_CACHE_DISABLE=true` shows it).
// A count that also depends on the invocation id is not a uniform-only value, so the shader
// is compiled once.
fn runtime_count(n: u32, g: u32) -> u32 {
    return select(n, 0u, g == 0xffffffffu);
}

// (item, 8-channel group) of invocation g.
fn work_item(g: u32) -> vec2<u32> {
    let cb = g / p.n_inv;
    return vec2<u32>(g - cb * p.n_inv, cb);
}

// Output quad `q` (counted in quads of the output plane) of channel co, with the epilogue.
fn store_quad(co: u32, q: u32, v: vec4<f32>) {
    if (co >= p.c_out) {
        return;
    }
    let o = co * ((p.oh * p.ow) >> 2u) + q;
    var r = apply_act4(v, ACT);
    if (HAS_RES) {
        r += res[(p.r_off >> 2u) + o];
    }
    y[(p.y_off >> 2u) + o] = r;
}

// One input quad: row base `rb` (in quads), quad column qx, which may be -1 or past the row
// end (zero padding), as may the whole row (`row_ok` false).
fn load_quad(rb: u32, row_ok: bool, qx: i32, wq: i32) -> vec4<f32> {
    let ok = row_ok && qx >= 0 && qx < wq;
    let v = x[rb + u32(clamp(qx, 0, wq - 1))];
    return select(vec4<f32>(0.0), v, ok);
}

fn mac(a: mat4x4<f32>, w: vec4<f32>, v: vec4<f32>) -> mat4x4<f32> {
    return mat4x4<f32>(fma(vec4<f32>(w.x), v, a[0]), fma(vec4<f32>(w.y), v, a[1]),
                       fma(vec4<f32>(w.z), v, a[2]), fma(vec4<f32>(w.w), v, a[3]));
}

// The three taps of one kernel row for one output quad, stride 1: `a`, `c`, `d` are the input
// quads left of, under and right of the output quad.
fn taps_s1(m: mat4x4<f32>, wl: vec4<f32>, wm: vec4<f32>, wr: vec4<f32>, a: vec4<f32>, c: vec4<f32>, d: vec4<f32>) -> mat4x4<f32> {
    let l = vec4<f32>(a.w, c.x, c.y, c.z);
    let r = vec4<f32>(c.y, c.z, c.w, d.x);
    return mac(mac(mac(m, wl, l), wm, c), wr, r);
}

fn bias_mat(b: vec4<f32>) -> mat4x4<f32> {
    return mat4x4<f32>(vec4<f32>(b.x), vec4<f32>(b.y), vec4<f32>(b.z), vec4<f32>(b.w));
}

fn store_mat(cb: u32, q: u32, m: mat4x4<f32>) {
    store_quad(4u * cb, q, m[0]);
    store_quad(4u * cb + 1u, q, m[1]);
    store_quad(4u * cb + 2u, q, m[2]);
    store_quad(4u * cb + 3u, q, m[3]);
}

@compute @workgroup_size(64)
fn conv3x3q(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Invocations past the last item leave at once. This also puts everything below inside a
    // per-invocation branch, so no loop or branch of the kernel is "top-level and uniform-only"
    // (see runtime_count).
    if (gid.x >= p.n_inv * p.n_cb) {
        return;
    }
    let it = work_item(gid.x);
    let inv = it.x;
    let oy = inv / p.segs;
    let seg = inv - oy * p.segs;
    let cb0 = 2u * it.y;
    var m00 = bias_mat(bias[cb0]);
    var m01 = m00; var m02 = m00; var m03 = m00;
    var m10 = bias_mat(bias[cb0 + 1u]);
    var m11 = m10; var m12 = m10; var m13 = m10;
    let wq = i32(p.w >> 2u);
    let quads = (p.h * p.w) >> 2u;
    let qx0 = i32(seg * 4u) - 1;
    var wb0 = cb0 * p.c_in * 9u;
    var wb1 = wb0 + p.c_in * 9u;
    let c_in = runtime_count(p.c_in, gid.x);
    for (var ci = 0u; ci < c_in; ci++) {
        let plane_base = (p.x_off >> 2u) + ci * quads;
        for (var ky = 0u; ky < 3u; ky++) {
            let iy = i32(oy) + i32(ky) - 1;
            let row_ok = iy >= 0 && iy < i32(p.h);
            let rb = plane_base + u32(clamp(iy, 0, i32(p.h) - 1)) * u32(wq);
            let q0 = load_quad(rb, row_ok, qx0, wq);
            let q1 = load_quad(rb, row_ok, qx0 + 1, wq);
            let q2 = load_quad(rb, row_ok, qx0 + 2, wq);
            let q3 = load_quad(rb, row_ok, qx0 + 3, wq);
            let q4 = load_quad(rb, row_ok, qx0 + 4, wq);
            let q5 = load_quad(rb, row_ok, qx0 + 5, wq);
            let a0 = wts[wb0]; let a1 = wts[wb0 + 1u]; let a2 = wts[wb0 + 2u];
            let b0 = wts[wb1]; let b1 = wts[wb1 + 1u]; let b2 = wts[wb1 + 2u];
            m00 = taps_s1(m00, a0, a1, a2, q0, q1, q2);
            m01 = taps_s1(m01, a0, a1, a2, q1, q2, q3);
            m02 = taps_s1(m02, a0, a1, a2, q2, q3, q4);
            m03 = taps_s1(m03, a0, a1, a2, q3, q4, q5);
            m10 = taps_s1(m10, b0, b1, b2, q0, q1, q2);
            m11 = taps_s1(m11, b0, b1, b2, q1, q2, q3);
            m12 = taps_s1(m12, b0, b1, b2, q2, q3, q4);
            m13 = taps_s1(m13, b0, b1, b2, q3, q4, q5);
            wb0 += 3u;
            wb1 += 3u;
        }
    }
    store_row(cb0, oy, seg, m00, m01, m02, m03, m10, m11, m12, m13);
}

// The three taps of one kernel row for one output quad, stride 2: output pixel 4j+m reads
// input pixels 8j+2m-1 .. 8j+2m+1, i.e. the input quads `a` (8j-4..8j-1), `b` (8j..8j+3) and
// `c` (8j+4..8j+7).
fn taps_s2(m: mat4x4<f32>, wl: vec4<f32>, wm: vec4<f32>, wr: vec4<f32>, a: vec4<f32>, b: vec4<f32>, c: vec4<f32>) -> mat4x4<f32> {
    let l = vec4<f32>(a.w, b.y, b.w, c.y);
    let e = vec4<f32>(b.x, b.z, c.x, c.z);
    let r = vec4<f32>(b.y, b.w, c.y, c.w);
    return mac(mac(mac(m, wl, l), wm, e), wr, r);
}

@compute @workgroup_size(64)
fn conv3x3s2q(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Invocations past the last item leave at once. This also puts everything below inside a
    // per-invocation branch, so no loop or branch of the kernel is "top-level and uniform-only"
    // (see runtime_count).
    if (gid.x >= p.n_inv * p.n_cb) {
        return;
    }
    let it = work_item(gid.x);
    let inv = it.x;
    let oy = inv / p.segs;
    let seg = inv - oy * p.segs;
    let cb0 = 2u * it.y;
    var m00 = bias_mat(bias[cb0]);
    var m01 = m00; var m02 = m00; var m03 = m00;
    var m10 = bias_mat(bias[cb0 + 1u]);
    var m11 = m10; var m12 = m10; var m13 = m10;
    let wq = i32(p.w >> 2u);
    let quads = (p.h * p.w) >> 2u;
    let qx0 = i32(seg * 8u) - 1; // 4 output quads read input quads qx0 .. qx0 + 8
    var wb0 = cb0 * p.c_in * 9u;
    var wb1 = wb0 + p.c_in * 9u;
    let c_in = runtime_count(p.c_in, gid.x);
    for (var ci = 0u; ci < c_in; ci++) {
        let plane_base = (p.x_off >> 2u) + ci * quads;
        for (var ky = 0u; ky < 3u; ky++) {
            let iy = 2 * i32(oy) + i32(ky) - 1;
            let row_ok = iy >= 0 && iy < i32(p.h);
            let rb = plane_base + u32(clamp(iy, 0, i32(p.h) - 1)) * u32(wq);
            let q0 = load_quad(rb, row_ok, qx0, wq);
            let q1 = load_quad(rb, row_ok, qx0 + 1, wq);
            let q2 = load_quad(rb, row_ok, qx0 + 2, wq);
            let q3 = load_quad(rb, row_ok, qx0 + 3, wq);
            let q4 = load_quad(rb, row_ok, qx0 + 4, wq);
            let q5 = load_quad(rb, row_ok, qx0 + 5, wq);
            let q6 = load_quad(rb, row_ok, qx0 + 6, wq);
            let q7 = load_quad(rb, row_ok, qx0 + 7, wq);
            let q8 = load_quad(rb, row_ok, qx0 + 8, wq);
            let a0 = wts[wb0]; let a1 = wts[wb0 + 1u]; let a2 = wts[wb0 + 2u];
            let b0 = wts[wb1]; let b1 = wts[wb1 + 1u]; let b2 = wts[wb1 + 2u];
            m00 = taps_s2(m00, a0, a1, a2, q0, q1, q2);
            m01 = taps_s2(m01, a0, a1, a2, q2, q3, q4);
            m02 = taps_s2(m02, a0, a1, a2, q4, q5, q6);
            m03 = taps_s2(m03, a0, a1, a2, q6, q7, q8);
            m10 = taps_s2(m10, b0, b1, b2, q0, q1, q2);
            m11 = taps_s2(m11, b0, b1, b2, q2, q3, q4);
            m12 = taps_s2(m12, b0, b1, b2, q4, q5, q6);
            m13 = taps_s2(m13, b0, b1, b2, q6, q7, q8);
            wb0 += 3u;
            wb1 += 3u;
        }
    }
    store_row(cb0, oy, seg, m00, m01, m02, m03, m10, m11, m12, m13);
}

// The 4 quads x 8 channels of one invocation of the 3x3 kernels: row oy, quads 4 seg .. 4 seg + 3
// (those past the row end are not stored).
fn store_row(cb0: u32, oy: u32, seg: u32, m00: mat4x4<f32>, m01: mat4x4<f32>, m02: mat4x4<f32>, m03: mat4x4<f32>,
             m10: mat4x4<f32>, m11: mat4x4<f32>, m12: mat4x4<f32>, m13: mat4x4<f32>) {
    let owq = p.ow >> 2u;
    let qx = seg * 4u;
    let qo = oy * owq + qx;
    store_mat(cb0, qo, m00);
    store_mat(cb0 + 1u, qo, m10);
    if (qx + 1u < owq) {
        store_mat(cb0, qo + 1u, m01);
        store_mat(cb0 + 1u, qo + 1u, m11);
    }
    if (qx + 2u < owq) {
        store_mat(cb0, qo + 2u, m02);
        store_mat(cb0 + 1u, qo + 2u, m12);
    }
    if (qx + 3u < owq) {
        store_mat(cb0, qo + 3u, m03);
        store_mat(cb0 + 1u, qo + 3u, m13);
    }
}

// 1x1: the plane is a flat run of quads; one invocation = quads 8i .. 8i + 7 x 8 channels
// (16 mat4x4 accumulators: per input channel 8 + 2 loads feed 256 MACs; 4 quads per
// invocation measured 1.2-1.5x slower).
@compute @workgroup_size(64)
fn conv1x1q(@builtin(global_invocation_id) gid: vec3<u32>) {
    let quads = (p.h * p.w) >> 2u;
    // Invocations past the last item leave at once. This also puts everything below inside a
    // per-invocation branch, so no loop or branch of the kernel is "top-level and uniform-only"
    // (see runtime_count).
    if (gid.x >= p.n_inv * p.n_cb) {
        return;
    }
    let it = work_item(gid.x);
    let inv = it.x;
    let q0 = inv * 8u;
    let cb0 = 2u * it.y;
    var m00 = bias_mat(bias[cb0]);
    var m10 = bias_mat(bias[cb0 + 1u]);
    var m01 = m00; var m02 = m00; var m03 = m00; var m04 = m00; var m05 = m00; var m06 = m00; var m07 = m00;
    var m11 = m10; var m12 = m10; var m13 = m10; var m14 = m10; var m15 = m10; var m16 = m10; var m17 = m10;
    // quads past the end of the plane read the last quad and are not stored
    var x0 = (p.x_off >> 2u) + min(q0 + 0u, quads - 1u);
    var x1 = (p.x_off >> 2u) + min(q0 + 1u, quads - 1u);
    var x2 = (p.x_off >> 2u) + min(q0 + 2u, quads - 1u);
    var x3 = (p.x_off >> 2u) + min(q0 + 3u, quads - 1u);
    var x4 = (p.x_off >> 2u) + min(q0 + 4u, quads - 1u);
    var x5 = (p.x_off >> 2u) + min(q0 + 5u, quads - 1u);
    var x6 = (p.x_off >> 2u) + min(q0 + 6u, quads - 1u);
    var x7 = (p.x_off >> 2u) + min(q0 + 7u, quads - 1u);
    var wa = cb0 * p.c_in;
    var wb = wa + p.c_in;
    let c_in = runtime_count(p.c_in, gid.x);
    for (var ci = 0u; ci < c_in; ci++) {
        let v0 = x[x0]; let v1 = x[x1]; let v2 = x[x2]; let v3 = x[x3]; let v4 = x[x4]; let v5 = x[x5]; let v6 = x[x6]; let v7 = x[x7];
        let a = wts[wa];
        let b = wts[wb];
        m00 = mac(m00, a, v0); m01 = mac(m01, a, v1); m02 = mac(m02, a, v2); m03 = mac(m03, a, v3);
        m04 = mac(m04, a, v4); m05 = mac(m05, a, v5); m06 = mac(m06, a, v6); m07 = mac(m07, a, v7);
        m10 = mac(m10, b, v0); m11 = mac(m11, b, v1); m12 = mac(m12, b, v2); m13 = mac(m13, b, v3);
        m14 = mac(m14, b, v4); m15 = mac(m15, b, v5); m16 = mac(m16, b, v6); m17 = mac(m17, b, v7);
        x0 += quads; x1 += quads; x2 += quads; x3 += quads; x4 += quads; x5 += quads; x6 += quads; x7 += quads;
        wa += 1u;
        wb += 1u;
    }
    if (q0 + 0u < quads) { store_mat(cb0, q0 + 0u, m00); store_mat(cb0 + 1u, q0 + 0u, m10); }
    if (q0 + 1u < quads) { store_mat(cb0, q0 + 1u, m01); store_mat(cb0 + 1u, q0 + 1u, m11); }
    if (q0 + 2u < quads) { store_mat(cb0, q0 + 2u, m02); store_mat(cb0 + 1u, q0 + 2u, m12); }
    if (q0 + 3u < quads) { store_mat(cb0, q0 + 3u, m03); store_mat(cb0 + 1u, q0 + 3u, m13); }
    if (q0 + 4u < quads) { store_mat(cb0, q0 + 4u, m04); store_mat(cb0 + 1u, q0 + 4u, m14); }
    if (q0 + 5u < quads) { store_mat(cb0, q0 + 5u, m05); store_mat(cb0 + 1u, q0 + 5u, m15); }
    if (q0 + 6u < quads) { store_mat(cb0, q0 + 6u, m06); store_mat(cb0 + 1u, q0 + 6u, m16); }
    if (q0 + 7u < quads) { store_mat(cb0, q0 + 7u, m07); store_mat(cb0 + 1u, q0 + 7u, m17); }
}

@compute @workgroup_size(64)
fn conv3x3q8(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Invocations past the last item leave at once. This also puts everything below inside a
    // per-invocation branch, so no loop or branch of the kernel is "top-level and uniform-only"
    // (see runtime_count).
    if (gid.x >= p.n_inv * p.n_cb) {
        return;
    }
    let it = work_item(gid.x);
    let inv = it.x;
    let oy = inv / p.segs;
    let seg = inv - oy * p.segs;
    let cb0 = 2u * it.y;
    var m00 = bias_mat(bias[cb0]);
    var m10 = bias_mat(bias[cb0 + 1u]);
    var m01 = m00; var m02 = m00; var m03 = m00; var m04 = m00; var m05 = m00; var m06 = m00; var m07 = m00;
    var m11 = m10; var m12 = m10; var m13 = m10; var m14 = m10; var m15 = m10; var m16 = m10; var m17 = m10;
    let wq = i32(p.w >> 2u);
    let quads = (p.h * p.w) >> 2u;
    let qx0 = i32(seg * 8u) - 1;
    var wb0 = cb0 * p.c_in * 9u;
    var wb1 = wb0 + p.c_in * 9u;
    let c_in = runtime_count(p.c_in, gid.x);
    for (var ci = 0u; ci < c_in; ci++) {
        let plane_base = (p.x_off >> 2u) + ci * quads;
        for (var ky = 0u; ky < 3u; ky++) {
            let iy = i32(oy) + i32(ky) - 1;
            let row_ok = iy >= 0 && iy < i32(p.h);
            let rb = plane_base + u32(clamp(iy, 0, i32(p.h) - 1)) * u32(wq);
            let q0 = load_quad(rb, row_ok, qx0, wq);
            let q1 = load_quad(rb, row_ok, qx0 + 1, wq);
            let q2 = load_quad(rb, row_ok, qx0 + 2, wq);
            let q3 = load_quad(rb, row_ok, qx0 + 3, wq);
            let q4 = load_quad(rb, row_ok, qx0 + 4, wq);
            let q5 = load_quad(rb, row_ok, qx0 + 5, wq);
            let q6 = load_quad(rb, row_ok, qx0 + 6, wq);
            let q7 = load_quad(rb, row_ok, qx0 + 7, wq);
            let q8 = load_quad(rb, row_ok, qx0 + 8, wq);
            let q9 = load_quad(rb, row_ok, qx0 + 9, wq);
            let a0 = wts[wb0]; let a1 = wts[wb0 + 1u]; let a2 = wts[wb0 + 2u];
            let b0 = wts[wb1]; let b1 = wts[wb1 + 1u]; let b2 = wts[wb1 + 2u];
            m00 = taps_s1(m00, a0, a1, a2, q0, q1, q2);
            m01 = taps_s1(m01, a0, a1, a2, q1, q2, q3);
            m02 = taps_s1(m02, a0, a1, a2, q2, q3, q4);
            m03 = taps_s1(m03, a0, a1, a2, q3, q4, q5);
            m04 = taps_s1(m04, a0, a1, a2, q4, q5, q6);
            m05 = taps_s1(m05, a0, a1, a2, q5, q6, q7);
            m06 = taps_s1(m06, a0, a1, a2, q6, q7, q8);
            m07 = taps_s1(m07, a0, a1, a2, q7, q8, q9);
            m10 = taps_s1(m10, b0, b1, b2, q0, q1, q2);
            m11 = taps_s1(m11, b0, b1, b2, q1, q2, q3);
            m12 = taps_s1(m12, b0, b1, b2, q2, q3, q4);
            m13 = taps_s1(m13, b0, b1, b2, q3, q4, q5);
            m14 = taps_s1(m14, b0, b1, b2, q4, q5, q6);
            m15 = taps_s1(m15, b0, b1, b2, q5, q6, q7);
            m16 = taps_s1(m16, b0, b1, b2, q6, q7, q8);
            m17 = taps_s1(m17, b0, b1, b2, q7, q8, q9);
            wb0 += 3u;
            wb1 += 3u;
        }
    }
    store_row8(cb0, oy, seg, m00, m01, m02, m03, m04, m05, m06, m07, m10, m11, m12, m13, m14, m15, m16, m17);
}

// conv3x3s2q for wide rows: 8 output quads per invocation (input quads qx0 .. qx0 + 16).
@compute @workgroup_size(64)
fn conv3x3s2q8(@builtin(global_invocation_id) gid: vec3<u32>) {
    // Invocations past the last item leave at once. This also puts everything below inside a
    // per-invocation branch, so no loop or branch of the kernel is "top-level and uniform-only"
    // (see runtime_count).
    if (gid.x >= p.n_inv * p.n_cb) {
        return;
    }
    let it = work_item(gid.x);
    let inv = it.x;
    let oy = inv / p.segs;
    let seg = inv - oy * p.segs;
    let cb0 = 2u * it.y;
    var m00 = bias_mat(bias[cb0]);
    var m10 = bias_mat(bias[cb0 + 1u]);
    var m01 = m00; var m02 = m00; var m03 = m00; var m04 = m00; var m05 = m00; var m06 = m00; var m07 = m00;
    var m11 = m10; var m12 = m10; var m13 = m10; var m14 = m10; var m15 = m10; var m16 = m10; var m17 = m10;
    let wq = i32(p.w >> 2u);
    let quads = (p.h * p.w) >> 2u;
    let qx0 = i32(seg * 16u) - 1;
    var wb0 = cb0 * p.c_in * 9u;
    var wb1 = wb0 + p.c_in * 9u;
    let c_in = runtime_count(p.c_in, gid.x);
    for (var ci = 0u; ci < c_in; ci++) {
        let plane_base = (p.x_off >> 2u) + ci * quads;
        for (var ky = 0u; ky < 3u; ky++) {
            let iy = 2 * i32(oy) + i32(ky) - 1;
            let row_ok = iy >= 0 && iy < i32(p.h);
            let rb = plane_base + u32(clamp(iy, 0, i32(p.h) - 1)) * u32(wq);
            let q0 = load_quad(rb, row_ok, qx0, wq);
            let q1 = load_quad(rb, row_ok, qx0 + 1, wq);
            let q2 = load_quad(rb, row_ok, qx0 + 2, wq);
            let q3 = load_quad(rb, row_ok, qx0 + 3, wq);
            let q4 = load_quad(rb, row_ok, qx0 + 4, wq);
            let q5 = load_quad(rb, row_ok, qx0 + 5, wq);
            let q6 = load_quad(rb, row_ok, qx0 + 6, wq);
            let q7 = load_quad(rb, row_ok, qx0 + 7, wq);
            let q8 = load_quad(rb, row_ok, qx0 + 8, wq);
            let q9 = load_quad(rb, row_ok, qx0 + 9, wq);
            let q10 = load_quad(rb, row_ok, qx0 + 10, wq);
            let q11 = load_quad(rb, row_ok, qx0 + 11, wq);
            let q12 = load_quad(rb, row_ok, qx0 + 12, wq);
            let q13 = load_quad(rb, row_ok, qx0 + 13, wq);
            let q14 = load_quad(rb, row_ok, qx0 + 14, wq);
            let q15 = load_quad(rb, row_ok, qx0 + 15, wq);
            let q16 = load_quad(rb, row_ok, qx0 + 16, wq);
            let a0 = wts[wb0]; let a1 = wts[wb0 + 1u]; let a2 = wts[wb0 + 2u];
            let b0 = wts[wb1]; let b1 = wts[wb1 + 1u]; let b2 = wts[wb1 + 2u];
            m00 = taps_s2(m00, a0, a1, a2, q0, q1, q2);
            m01 = taps_s2(m01, a0, a1, a2, q2, q3, q4);
            m02 = taps_s2(m02, a0, a1, a2, q4, q5, q6);
            m03 = taps_s2(m03, a0, a1, a2, q6, q7, q8);
            m04 = taps_s2(m04, a0, a1, a2, q8, q9, q10);
            m05 = taps_s2(m05, a0, a1, a2, q10, q11, q12);
            m06 = taps_s2(m06, a0, a1, a2, q12, q13, q14);
            m07 = taps_s2(m07, a0, a1, a2, q14, q15, q16);
            m10 = taps_s2(m10, b0, b1, b2, q0, q1, q2);
            m11 = taps_s2(m11, b0, b1, b2, q2, q3, q4);
            m12 = taps_s2(m12, b0, b1, b2, q4, q5, q6);
            m13 = taps_s2(m13, b0, b1, b2, q6, q7, q8);
            m14 = taps_s2(m14, b0, b1, b2, q8, q9, q10);
            m15 = taps_s2(m15, b0, b1, b2, q10, q11, q12);
            m16 = taps_s2(m16, b0, b1, b2, q12, q13, q14);
            m17 = taps_s2(m17, b0, b1, b2, q14, q15, q16);
            wb0 += 3u;
            wb1 += 3u;
        }
    }
    store_row8(cb0, oy, seg, m00, m01, m02, m03, m04, m05, m06, m07, m10, m11, m12, m13, m14, m15, m16, m17);
}

// The 8 quads x 8 channels of one invocation of the wide 3x3 kernels: row oy, quads
// 8 seg .. 8 seg + 7 (those past the row end are not stored).
fn store_row8(cb0: u32, oy: u32, seg: u32,
              m00: mat4x4<f32>, m01: mat4x4<f32>, m02: mat4x4<f32>, m03: mat4x4<f32>,
              m04: mat4x4<f32>, m05: mat4x4<f32>, m06: mat4x4<f32>, m07: mat4x4<f32>,
              m10: mat4x4<f32>, m11: mat4x4<f32>, m12: mat4x4<f32>, m13: mat4x4<f32>,
              m14: mat4x4<f32>, m15: mat4x4<f32>, m16: mat4x4<f32>, m17: mat4x4<f32>) {
    let owq = p.ow >> 2u;
    let qx = seg * 8u;
    let qo = oy * owq + qx;
    if (qx + 0u < owq) { store_mat(cb0, qo + 0u, m00); store_mat(cb0 + 1u, qo + 0u, m10); }
    if (qx + 1u < owq) { store_mat(cb0, qo + 1u, m01); store_mat(cb0 + 1u, qo + 1u, m11); }
    if (qx + 2u < owq) { store_mat(cb0, qo + 2u, m02); store_mat(cb0 + 1u, qo + 2u, m12); }
    if (qx + 3u < owq) { store_mat(cb0, qo + 3u, m03); store_mat(cb0 + 1u, qo + 3u, m13); }
    if (qx + 4u < owq) { store_mat(cb0, qo + 4u, m04); store_mat(cb0 + 1u, qo + 4u, m14); }
    if (qx + 5u < owq) { store_mat(cb0, qo + 5u, m05); store_mat(cb0 + 1u, qo + 5u, m15); }
    if (qx + 6u < owq) { store_mat(cb0, qo + 6u, m06); store_mat(cb0 + 1u, qo + 6u, m16); }
    if (qx + 7u < owq) { store_mat(cb0, qo + 7u, m07); store_mat(cb0 + 1u, qo + 7u, m17); }
}

