// General direct 2-D convolution (any kernel, stride, padding, dilation, groups) with a fused
// epilogue: bias, activation, optional residual add (after the activation, as ultralytics'
// Bottleneck), written into a channel slice of a larger output (Concat costs nothing).
//
// Layouts: x, res, y are CHW views in the storage precision (`Store`, include/conv_bindings:
// f32, or f16 on the gpu kernel table; accumulation is f32 either way), element offsets in the
// uniform, whole buffers bound.
// Weights are repacked at upload into blocks of 4 output channels:
//   wts[((cob * cin_pg + ci) * kh + ky) * kw + kx] = vec4(W[4cob+0..4cob+3, ci, ky, kx])
// (zero-padded past c_out), bias[cob] = vec4(b[4cob..4cob+3]).
//
// Work split: one invocation = 4 consecutive output pixels of one row x 4 output channels
// (`conv_block4`, 4 vec4 accumulators) or x 1 channel (`conv_single`, for grouped convs whose
// groups are not multiples of 4 channels, e.g. depthwise). The channel block is the workgroup's
// y index, so every weight load is uniform across the workgroup: lavapipe runs a workgroup as
// SIMD lanes of one loop, and a uniform load is one scalar load broadcast to all lanes.
// Workgroup size 64: 8 iterations of lavapipe's 8-lane (256-bit) loop, small enough that the
// 20x20 maps of P5 still fill a workgroup with useful lanes.
//#include "include/activations"

//#include "include/conv_shape"

struct Params {
    shape: ConvShape,
    kh: u32, kw: u32, stride: u32, pad: u32,
    dil: u32, cin_pg: u32, cout_pg: u32, act: u32,
    r_off: u32, has_res: u32, tiles_x: u32, n_tiles: u32,
}

alias Store = f32;
//#include "include/conv_bindings"

// x[row_base + ix], or 0 outside [0, w): the index is clamped so nothing is read out of range.
fn ldx(row_base: u32, ix: i32) -> f32 {
    let inside = ix >= 0 && ix < i32(p.shape.w);
    let v = f32(x[row_base + u32(clamp(ix, 0, i32(p.shape.w) - 1))]);
    return select(0.0, v, inside);
}

// Epilogue for one output value.
fn store(co: u32, oy: u32, ox: u32, v: f32) {
    if (co >= p.shape.c_out || ox >= p.shape.ow) {
        return;
    }
    let pix = co * p.shape.oh * p.shape.ow + oy * p.shape.ow + ox;
    var r = apply_act(v, p.act);
    if (p.has_res != 0u) {
        r += f32(res[p.r_off + pix]);
    }
    y[p.shape.y_off + pix] = Store(r);
}

@compute @workgroup_size(64)
fn conv_block4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = gid.x;
    if (t >= p.n_tiles) {
        return;
    }
    let oy = t / p.tiles_x;
    let ox0 = (t % p.tiles_x) * 4u;
    let cob = wid.y;
    let co0 = cob * 4u;
    // All 4 channels of the block are in one group (groups == 1, or c_out/groups % 4 == 0).
    let ci0 = (co0 / p.cout_pg) * p.cin_pg;
    let b = bias[cob];
    var a0 = b;
    var a1 = b;
    var a2 = b;
    var a3 = b;
    let plane = p.shape.h * p.shape.w;
    let s = i32(p.stride);
    let ix_base = i32(ox0 * p.stride) - i32(p.pad);
    let iy_base = i32(oy * p.stride) - i32(p.pad);
    for (var ci = 0u; ci < p.cin_pg; ci++) {
        let xb = p.shape.x_off + (ci0 + ci) * plane;
        let wb = (cob * p.cin_pg + ci) * p.kh * p.kw;
        for (var ky = 0u; ky < p.kh; ky++) {
            let iy = iy_base + i32(ky * p.dil);
            if (iy < 0 || iy >= i32(p.shape.h)) {
                continue;
            }
            let rb = xb + u32(iy) * p.shape.w;
            for (var kx = 0u; kx < p.kw; kx++) {
                let wv = vec4<f32>(wts[wb + ky * p.kw + kx]);
                let ix = ix_base + i32(kx * p.dil);
                a0 = fma(wv, vec4<f32>(ldx(rb, ix)), a0);
                a1 = fma(wv, vec4<f32>(ldx(rb, ix + s)), a1);
                a2 = fma(wv, vec4<f32>(ldx(rb, ix + 2 * s)), a2);
                a3 = fma(wv, vec4<f32>(ldx(rb, ix + 3 * s)), a3);
            }
        }
    }
    store(co0, oy, ox0, a0.x); store(co0 + 1u, oy, ox0, a0.y); store(co0 + 2u, oy, ox0, a0.z); store(co0 + 3u, oy, ox0, a0.w);
    store(co0, oy, ox0 + 1u, a1.x); store(co0 + 1u, oy, ox0 + 1u, a1.y); store(co0 + 2u, oy, ox0 + 1u, a1.z); store(co0 + 3u, oy, ox0 + 1u, a1.w);
    store(co0, oy, ox0 + 2u, a2.x); store(co0 + 1u, oy, ox0 + 2u, a2.y); store(co0 + 2u, oy, ox0 + 2u, a2.z); store(co0 + 3u, oy, ox0 + 2u, a2.w);
    store(co0, oy, ox0 + 3u, a3.x); store(co0 + 1u, oy, ox0 + 3u, a3.y); store(co0 + 2u, oy, ox0 + 3u, a3.z); store(co0 + 3u, oy, ox0 + 3u, a3.w);
}

@compute @workgroup_size(64)
fn conv_single(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = gid.x;
    if (t >= p.n_tiles) {
        return;
    }
    let oy = t / p.tiles_x;
    let ox0 = (t % p.tiles_x) * 4u;
    let co = wid.y;
    let cob = co / 4u;
    let lane = co % 4u;
    let ci0 = (co / p.cout_pg) * p.cin_pg;
    let b = bias[cob][lane];
    var a0 = b;
    var a1 = b;
    var a2 = b;
    var a3 = b;
    let plane = p.shape.h * p.shape.w;
    let s = i32(p.stride);
    let ix_base = i32(ox0 * p.stride) - i32(p.pad);
    let iy_base = i32(oy * p.stride) - i32(p.pad);
    for (var ci = 0u; ci < p.cin_pg; ci++) {
        let xb = p.shape.x_off + (ci0 + ci) * plane;
        let wb = (cob * p.cin_pg + ci) * p.kh * p.kw;
        for (var ky = 0u; ky < p.kh; ky++) {
            let iy = iy_base + i32(ky * p.dil);
            if (iy < 0 || iy >= i32(p.shape.h)) {
                continue;
            }
            let rb = xb + u32(iy) * p.shape.w;
            for (var kx = 0u; kx < p.kw; kx++) {
                let wv = f32(wts[wb + ky * p.kw + kx][lane]);
                let ix = ix_base + i32(kx * p.dil);
                a0 = fma(wv, ldx(rb, ix), a0);
                a1 = fma(wv, ldx(rb, ix + s), a1);
                a2 = fma(wv, ldx(rb, ix + 2 * s), a2);
                a3 = fma(wv, ldx(rb, ix + 3 * s), a3);
            }
        }
    }
    store(co, oy, ox0, a0);
    store(co, oy, ox0 + 1u, a1);
    store(co, oy, ox0 + 2u, a2);
    store(co, oy, ox0 + 3u, a3);
}
