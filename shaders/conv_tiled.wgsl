// Register-tiled convolutions for the shapes that carry almost all of YOLOv8's FLOPs: 1x1
// stride 1 (`conv1x1`) and 3x3 stride 1 or 2, dilation 1 (`conv3x3`), both with groups == 1.
// Same fused epilogue as conv.wgsl: bias, activation, residual after the activation, any
// channel-slice offsets for input, residual and output.
//
// Work split (tuned for lavapipe, where a workgroup is a JIT-compiled loop whose SIMD lanes
// are invocations): one invocation = 8 output channels x PXN (8) output pixels, the pixels
// strided by the workgroup size (p, p+64, ..., p+448 of a 512-pixel strip). So
//   - every input load is contiguous across the lanes (one vector load, not a gather),
//   - every weight load is uniform across the workgroup (a scalar load broadcast), and
//   - each input value feeds 8 FMAs and each weight vec4 pair feeds 8 pixels: 64 accumulators.
// Workgroup y = block of 8 output channels. Weights use conv.wgsl's packing (blocks of 4
// channels), padded at upload to an even number of blocks so the second vec4 always exists.
// Faster than the general kernel on these shapes (docs/kernels.md).
// Workgroup size 64: 32, 64 and 128 were measured (as a pipeline constant, same runs) and did
// not differ beyond the noise of the shared machine; 64 keeps a 20x20 P5 map in one strip.
//#include "include/activations"

//#include "include/conv_shape"

struct Params {
    shape: ConvShape,
    stride: u32, pad: u32, act: u32, has_res: u32,
    r_off: u32, _p0: u32, _p1: u32, _p2: u32,
}

alias Store = f32; // lavapipe table only: no f16 variant
//#include "include/conv_bindings"

const WG: u32 = 64u;

fn store1(co: u32, pix: u32, v: f32) {
    let n = p.shape.oh * p.shape.ow;
    if (co >= p.shape.c_out || pix >= n) {
        return;
    }
    let o = co * n + pix;
    var r = apply_act(v, p.act);
    if (p.has_res != 0u) {
        r += res[p.r_off + o];
    }
    y[p.shape.y_off + o] = r;
}

fn store8(cob8: u32, pix: u32, lo: vec4<f32>, hi: vec4<f32>) {
    let c0 = cob8 * 8u;
    store1(c0, pix, lo.x);
    store1(c0 + 1u, pix, lo.y);
    store1(c0 + 2u, pix, lo.z);
    store1(c0 + 3u, pix, lo.w);
    store1(c0 + 4u, pix, hi.x);
    store1(c0 + 5u, pix, hi.y);
    store1(c0 + 6u, pix, hi.z);
    store1(c0 + 7u, pix, hi.w);
}

// Pixels per invocation (strided by the workgroup size), for both kernels; a pipeline constant
// so the pixel loops unroll and the accumulator arrays live in registers; 8 ran faster than 4
// on lavapipe (docs/kernels.md).
override PXN: u32 = 8u; // at most 8: the per-pixel arrays below hold 8

@compute @workgroup_size(64)
fn conv1x1(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let n = p.shape.h * p.shape.w;
    let base = wid.x * (PXN * WG) + lid.x;
    let cob8 = wid.y;
    // clamped pixel indices: lanes past the end compute on the last pixel and store nothing
    var idx: array<u32, 8>;
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    let blo = bias[2u * cob8];
    let bhi = bias[2u * cob8 + 1u];
    for (var j = 0u; j < PXN; j++) {
        idx[j] = min(base + j * WG, n - 1u);
        lo[j] = blo;
        hi[j] = bhi;
    }
    let wlo = 2u * cob8 * p.shape.c_in;
    let whi = wlo + p.shape.c_in;
    var xb = p.shape.x_off;
    for (var ci = 0u; ci < p.shape.c_in; ci++) {
        let a = wts[wlo + ci];
        let b = wts[whi + ci];
        for (var j = 0u; j < PXN; j++) {
            let v = vec4<f32>(x[xb + idx[j]]);
            lo[j] = fma(a, v, lo[j]);
            hi[j] = fma(b, v, hi[j]);
        }
        xb += n;
    }
    for (var j = 0u; j < PXN; j++) {
        store8(cob8, base + j * WG, lo[j], hi[j]);
    }
}

// Per output pixel: the top-left input address of its 3x3 window and a 9-bit mask of the taps
// that fall inside the image (bit ky*3+kx). Computed once, reused for every input channel.
struct Win {
    addr: i32,
    mask: u32,
}

fn window(pix: u32) -> Win {
    let n = p.shape.oh * p.shape.ow;
    let q = min(pix, n - 1u);
    let oy = q / p.shape.ow;
    let ox = q % p.shape.ow;
    let iy = i32(oy * p.stride) - i32(p.pad);
    let ix = i32(ox * p.stride) - i32(p.pad);
    var m = 0u;
    for (var ky = 0; ky < 3; ky++) {
        for (var kx = 0; kx < 3; kx++) {
            let yy = iy + ky;
            let xx = ix + kx;
            if (yy >= 0 && yy < i32(p.shape.h) && xx >= 0 && xx < i32(p.shape.w)) {
                m |= 1u << u32(ky * 3 + kx);
            }
        }
    }
    return Win(iy * i32(p.shape.w) + ix, m);
}

// x at channel base cb + window address + tap offset, or 0 for taps outside the image (the
// address is replaced by cb so nothing outside the tensor is read).
fn tap(cb: u32, win: Win, t: u32, off: i32) -> f32 {
    let ok = (win.mask & (1u << t)) != 0u;
    let idx = select(cb, u32(i32(cb) + win.addr + off), ok);
    return select(0.0, x[idx], ok);
}

@compute @workgroup_size(64)
fn conv3x3(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let base = wid.x * (PXN * WG) + lid.x;
    let cob8 = wid.y;
    var win: array<Win, 8>;
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    let blo = bias[2u * cob8];
    let bhi = bias[2u * cob8 + 1u];
    for (var j = 0u; j < PXN; j++) {
        win[j] = window(base + j * WG);
        lo[j] = blo;
        hi[j] = bhi;
    }
    let plane = p.shape.h * p.shape.w;
    let wrow = i32(p.shape.w);
    for (var ci = 0u; ci < p.shape.c_in; ci++) {
        let cb = p.shape.x_off + ci * plane;
        let wlo = (2u * cob8 * p.shape.c_in + ci) * 9u;
        let whi = wlo + p.shape.c_in * 9u;
        for (var ky = 0u; ky < 3u; ky++) {
            for (var kx = 0u; kx < 3u; kx++) {
                let t = ky * 3u + kx;
                let off = i32(ky) * wrow + i32(kx);
                let a = wts[wlo + t];
                let b = wts[whi + t];
                for (var j = 0u; j < PXN; j++) {
                    let v = vec4<f32>(tap(cb, win[j], t, off));
                    lo[j] = fma(a, v, lo[j]);
                    hi[j] = fma(b, v, hi[j]);
                }
            }
        }
    }
    for (var j = 0u; j < PXN; j++) {
        store8(cob8, base + j * WG, lo[j], hi[j]);
    }
}
