// ConvTranspose2d with kernel 2, stride 2, padding 0 (ultralytics Proto's upsample). The
// windows do not overlap: out[co, 2y+ky, 2x+kx] = b[co] + sum_ci in[ci, y, x] * W[ci, co, ky, kx].
//
// One invocation = one input pixel x 4 output channels, producing its 2x2 output patch for all
// 4 channels (4 vec4 accumulators, one per (ky, kx)). The channel block is the workgroup's y
// index so weight loads are uniform. Weights repacked at upload:
//   wts[(cob * c_in + ci) * 4 + ky * 2 + kx] = vec4(W[ci, 4cob..4cob+3, ky, kx]).
// Workgroup size 64 for the same reason as conv.wgsl.
struct Params {
    c_in: u32, h: u32, w: u32, x_off: u32,
    c_out: u32, y_off: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> wts: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
// Activations in the storage precision (src/gpu/device_table.rs); weights stay f32 (one small layer).
alias Store = f32;
@group(0) @binding(3) var<storage, read_write> x: array<Store>;
@group(0) @binding(4) var<storage, read_write> y: array<Store>;

fn put(v: vec4<f32>, co0: u32, oy: u32, ox: u32) {
    let ow = 2u * p.w;
    let plane = 4u * p.h * p.w;
    let base = p.y_off + oy * ow + ox;
    for (var j = 0u; j < 4u; j++) {
        if (co0 + j < p.c_out) {
            y[base + (co0 + j) * plane] = Store(v[j]);
        }
    }
}

@compute @workgroup_size(64)
fn convt2x2(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let i = gid.x;
    let plane = p.h * p.w;
    if (i >= plane) {
        return;
    }
    let iy = i / p.w;
    let ix = i % p.w;
    let cob = wid.y;
    let b = bias[cob];
    var a00 = b;
    var a01 = b;
    var a10 = b;
    var a11 = b;
    for (var ci = 0u; ci < p.c_in; ci++) {
        let v = vec4<f32>(f32(x[p.x_off + ci * plane + i]));
        let wb = (cob * p.c_in + ci) * 4u;
        a00 = fma(wts[wb], v, a00);
        a01 = fma(wts[wb + 1u], v, a01);
        a10 = fma(wts[wb + 2u], v, a10);
        a11 = fma(wts[wb + 3u], v, a11);
    }
    let co0 = cob * 4u;
    put(a00, co0, 2u * iy, 2u * ix);
    put(a01, co0, 2u * iy, 2u * ix + 1u);
    put(a10, co0, 2u * iy + 1u, 2u * ix);
    put(a11, co0, 2u * iy + 1u, 2u * ix + 1u);
}

// The row-quad variant (input width a multiple of 4, offsets multiples of 4), for the reason
// and layout of conv_quad.wgsl: one invocation = 2 input quads (8 pixels) x 4 output
// channels; per input channel 2 vec4 input loads and 4 weight vec4 feed 128 MACs (the
// per-pixel kernel above: 1 scalar and 4 vec4 loads for 16). Accumulators: 8 mat4x4, column k
// = output channel k, one output quad each: input quad j -> output rows 2iy + ky, output
// quads 2qx and 2qx + 1.
@group(0) @binding(3) var<storage, read_write> xq: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> yq: array<vec4<f32>>;

// Output quad (a0 a0 a1 a1) x (w0 w1 w0 w1) per channel: the two kx taps of input pixels a0, a1.
fn up2(m: mat4x4<f32>, w0: vec4<f32>, w1: vec4<f32>, a0: f32, a1: f32) -> mat4x4<f32> {
    let v = vec4<f32>(a0, a0, a1, a1);
    return mat4x4<f32>(fma(v, vec4<f32>(w0.x, w1.x, w0.x, w1.x), m[0]), fma(v, vec4<f32>(w0.y, w1.y, w0.y, w1.y), m[1]),
                       fma(v, vec4<f32>(w0.z, w1.z, w0.z, w1.z), m[2]), fma(v, vec4<f32>(w0.w, w1.w, w0.w, w1.w), m[3]));
}

fn put_quad(m: mat4x4<f32>, co0: u32, oy: u32, oq: u32) {
    let owq = p.w >> 1u; // output quads per row: 2w / 4
    let planeq = p.h * p.w; // output plane in quads: 4hw / 4
    let base = (p.y_off >> 2u) + oy * owq + oq;
    for (var k = 0u; k < 4u; k++) {
        if (co0 + k < p.c_out) {
            yq[base + (co0 + k) * planeq] = m[k];
        }
    }
}

@compute @workgroup_size(64)
fn convt2x2q(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let wq = p.w >> 2u;
    let quads = p.h * wq;
    let n_inv = (quads + 1u) >> 1u;
    let live = gid.x < n_inv;
    let qa = min(2u * gid.x, quads - 1u);
    let qb = min(2u * gid.x + 1u, quads - 1u);
    let cob = wid.y;
    let bv = bias[cob];
    var a00 = mat4x4<f32>(vec4<f32>(bv.x), vec4<f32>(bv.y), vec4<f32>(bv.z), vec4<f32>(bv.w));
    var a01 = a00; var a10 = a00; var a11 = a00;
    var b00 = a00; var b01 = a00; var b10 = a00; var b11 = a00;
    var ia = (p.x_off >> 2u) + qa;
    var ib = (p.x_off >> 2u) + qb;
    var wb = cob * p.c_in * 4u;
    // a per-invocation trip count, so lavapipe does not re-specialise the kernel per layer
    // (conv_quad.wgsl, runtime_count)
    let c_in = select(p.c_in, 0u, gid.x == 0xffffffffu);
    for (var ci = 0u; ci < c_in; ci++) {
        let va = xq[ia];
        let vb = xq[ib];
        let w00 = wts[wb];
        let w01 = wts[wb + 1u];
        let w10 = wts[wb + 2u];
        let w11 = wts[wb + 3u];
        // aRQ: input quad a, output row offset R (= ky), output quad Q of the pair
        a00 = up2(a00, w00, w01, va.x, va.y);
        a01 = up2(a01, w00, w01, va.z, va.w);
        a10 = up2(a10, w10, w11, va.x, va.y);
        a11 = up2(a11, w10, w11, va.z, va.w);
        b00 = up2(b00, w00, w01, vb.x, vb.y);
        b01 = up2(b01, w00, w01, vb.z, vb.w);
        b10 = up2(b10, w10, w11, vb.x, vb.y);
        b11 = up2(b11, w10, w11, vb.z, vb.w);
        ia += quads;
        ib += quads;
        wb += 4u;
    }
    if (!live) {
        return;
    }
    let co0 = cob * 4u;
    put_patch(a00, a01, a10, a11, co0, qa, wq);
    if (2u * gid.x + 1u < quads) {
        put_patch(b00, b01, b10, b11, co0, qb, wq);
    }
}

// The 2 x 2 output quads of input quad q (row q / wq, quad column q mod wq).
fn put_patch(m00: mat4x4<f32>, m01: mat4x4<f32>, m10: mat4x4<f32>, m11: mat4x4<f32>, co0: u32, q: u32, wq: u32) {
    let iy = q / wq;
    let ix = q - iy * wq;
    put_quad(m00, co0, 2u * iy, 2u * ix);
    put_quad(m01, co0, 2u * iy, 2u * ix + 1u);
    put_quad(m10, co0, 2u * iy + 1u, 2u * ix);
    put_quad(m11, co0, 2u * iy + 1u, 2u * ix + 1u);
}
