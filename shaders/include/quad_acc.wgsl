// What the row-quad (conv_quad.wgsl) and row-octet (conv_oct.wgsl) convolutions share: the
// uniform, the output bindings, the pipeline constants, the accumulators (CB blocks of 4
// output channels x QN quads as mat4x4) and the fused epilogue that stores them. The two
// families differ only in how they load activations and weights; see conv_quad.wgsl for the
// design and the measurements behind it.
//#include "include/activations"

//#include "include/conv_shape"

struct Params {
    shape: ConvShape,
    segs: u32, n_inv: u32, r_off: u32, n_cb: u32,
    // input and output channels per group (c_in and c_out when dense); only conv3x3o reads
    // them (EMA's grouped 3x3), the other kernels are dense
    cin_pg: u32, cout_pg: u32, _p0: u32, _p1: u32,
}

// Bindings as include/conv_bindings.wgsl; each family declares its own `wts` (binding 1) and
// `x` (binding 3) with the type it loads them as. The element offsets in `p` are in floats.
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> res: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> y: array<vec4<f32>>;

// The epilogue is chosen by pipeline constants, not uniforms: ACT as `Act::code()`, HAS_RES
// for a residual added after the activation. Lavapipe recompiled these kernels at every
// dispatch while the activation was a uniform (see runtime_count), and the constant lets the
// compiler drop the unused activations.
override ACT: u32 = 1u;
override HAS_RES: bool = false;
// Output quads per invocation, 1 ..= 8 (the accumulator arrays hold 8), and blocks of 4
// output channels per invocation, 2 or 4 (the upload pads the blocks to a multiple of 4).
override QN: u32 = 8u;
override CB: u32 = 2u;
// Invocations per workgroup: ROW_WORKGROUP_SIZE (8) from the Rust side, one lavapipe SIMD row,
// so that small layers still give lavapipe's worker threads enough workgroups to share.
override WG: u32 = 64u;
// Stride of the 3x3 kernels (1 or 2).
override STRIDE: u32 = 1u;

// The input-channel count as a runtime value. Lavapipe specialises a compute shader on the
// uniform values that decide its top-level loop trip counts and branches (NIR uniform
// inlining) and re-specialises it whenever they change: every layer, and every submit in a
// benchmark loop. That recompiled the 4-quad kernels at each dispatch, slow even from Mesa's
// shader disk cache and far slower without it (`MESA_SHADER_CACHE_DISABLE=true` shows it;
// docs/kernels.md).
// A count that also depends on the invocation id is not a uniform-only value, so the shader
// is compiled once.
fn runtime_count(n: u32, g: u32) -> u32 {
    return select(n, 0u, g == 0xffffffffu);
}

// (item, channel group) of invocation g.
fn work_item(g: u32) -> vec2<u32> {
    let it = g / p.n_cb;
    return vec2<u32>(it, g - it * p.n_cb);
}

// Output quad `q` (counted in quads of the output plane) of channel co, with the epilogue.
fn store_quad(co: u32, q: u32, v: vec4<f32>) {
    if (co >= p.shape.c_out) {
        return;
    }
    let o = co * ((p.shape.oh * p.shape.ow) >> 2u) + q;
    var r = apply_act4(v, ACT);
    if (HAS_RES) {
        r += res[(p.r_off >> 2u) + o];
    }
    y[(p.shape.y_off >> 2u) + o] = r;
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


// The accumulators of one invocation: output channel blocks cb0 (a), cb0 + 1 (b) and, when
// CB is 4, cb0 + 2 (c) and cb0 + 3 (d); QN quads each.
// A kernel holds one `var m: Acc` per invocation and hands it to its helpers by pointer. Passed
// and returned by value, every call copied all 128 vec4, and lavapipe's pipeline creation
// (the NIR passes, which run on every process start) took 2-4x longer for the same final code
// (docs/benchmarks.md, "Start-up").
struct Acc {
    a: array<mat4x4<f32>, 8>,
    b: array<mat4x4<f32>, 8>,
    c: array<mat4x4<f32>, 8>,
    d: array<mat4x4<f32>, 8>,
}

fn init_acc(m: ptr<function, Acc>, cb0: u32) {
    let ba = bias_mat(bias[cb0]);
    let bb = bias_mat(bias[cb0 + 1u]);
    let bc = bias_mat(bias[cb0 + min(2u, CB - 1u)]);
    let bd = bias_mat(bias[cb0 + CB - 1u]);
    for (var j = 0u; j < 8u; j++) {
        if (j < QN) {
            (*m).a[j] = ba;
            (*m).b[j] = bb;
            if (CB > 2u) {
                (*m).c[j] = bc;
                (*m).d[j] = bd;
            }
        }
    }
}

// Quads q0 .. q0 + QN - 1 of the output plane, of which the first n_valid exist (a 3x3
// segment may pass its row's end, a 1x1 run the plane's).
fn store_acc(m: ptr<function, Acc>, cb0: u32, q0: u32, n_valid: u32) {
    for (var j = 0u; j < 8u; j++) {
        if (j < QN && j < n_valid) {
            store_mat(cb0, q0 + j, (*m).a[j]);
            store_mat(cb0 + 1u, q0 + j, (*m).b[j]);
            if (CB > 2u) {
                store_mat(cb0 + 2u, q0 + j, (*m).c[j]);
                store_mat(cb0 + 3u, q0 + j, (*m).d[j]);
            }
        }
    }
}

// Whether invocation g is past the last work item (it leaves at once; this also keeps every
// branch after it per-invocation, see runtime_count).
fn past_end(g: u32) -> bool {
    return g >= p.n_inv * p.n_cb;
}

// Position of invocation g for the 1x1 kernels: the first output channel block and the first
// quad of its run of QN quads.
struct PlaneItem {
    cb0: u32,
    q0: u32,
}

fn plane_item(g: u32) -> PlaneItem {
    let it = work_item(g);
    return PlaneItem(CB * it.y, it.x * QN);
}

// Position of invocation g for the 3x3 kernels: (channel group, output row, segment).
struct RowItem {
    cb0: u32,
    oy: u32,
    seg: u32,
}

fn row_item(g: u32) -> RowItem {
    let it = work_item(g);
    let oy = it.x / p.segs;
    return RowItem(CB * it.y, oy, it.x - oy * p.segs);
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

// The three weight vec4 (taps kx = 0, 1, 2) of one kernel row of one channel block.
struct Row3 {
    l: vec4<f32>,
    m: vec4<f32>,
    r: vec4<f32>,
}

// One kernel row for one output quad at stride s (1 or 2, a constant after inlining): the
// input quads a, b, c are q[s j], q[s j + 1], q[s j + 2] of the row's loaded quads.
fn taps(m: mat4x4<f32>, w: Row3, a: vec4<f32>, b: vec4<f32>, c: vec4<f32>, s: u32) -> mat4x4<f32> {
    if (s == 2u) {
        return taps_s2(m, w.l, w.m, w.r, a, b, c);
    }
    return taps_s1(m, w.l, w.m, w.r, a, b, c);
}
