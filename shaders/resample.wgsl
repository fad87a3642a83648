// Data-movement kernels: max-pool (SPPF), nearest-neighbour upsample, and copy into a slice.
// One invocation = one output element; these are bandwidth-bound, so the only concern is that
// consecutive lanes touch consecutive addresses (x is the fastest index). Workgroup size 256 (the
// fill kernel's). maxpool and upsample use a 3-D grid (x: column, y: row, z: channel) so no
// lane divides integers (lavapipe scalarises vector integer division); copy is flat, split over
// x and y of the grid (`groups_1d` on the Rust side).
struct Params {
    c: u32, h: u32, w: u32, x_off: u32,
    oh: u32, ow: u32, y_off: u32, n: u32,
    k: u32, stride: u32, pad: u32, scale: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;

fn flat(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 256u;
}

// Max over the k x k window; padded cells are -inf, so they never win (border windows are
// simply truncated). A window entirely in the padding cannot happen when pad < k.
@compute @workgroup_size(256)
fn maxpool(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ox = gid.x;
    let oy = gid.y;
    let c = gid.z;
    if (ox >= p.ow) {
        return;
    }
    let i = (c * p.oh + oy) * p.ow + ox;
    let y0 = i32(oy * p.stride) - i32(p.pad);
    let x0 = i32(ox * p.stride) - i32(p.pad);
    let ylo = u32(max(y0, 0));
    let yhi = u32(min(y0 + i32(p.k), i32(p.h)));
    let xlo = u32(max(x0, 0));
    let xhi = u32(min(x0 + i32(p.k), i32(p.w)));
    let base = p.x_off + c * p.h * p.w;
    var m = -3.4028235e38;
    for (var yy = ylo; yy < yhi; yy++) {
        for (var xx = xlo; xx < xhi; xx++) {
            m = max(m, x[base + yy * p.w + xx]);
        }
    }
    y[p.y_off + i] = m;
}

// out[c, y, x] = in[c, y / scale, x / scale].
@compute @workgroup_size(256)
fn upsample_nearest(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ox = gid.x;
    let oy = gid.y;
    let c = gid.z;
    if (ox >= p.ow) {
        return;
    }
    let i = (c * p.oh + oy) * p.ow + ox;
    y[p.y_off + i] = x[p.x_off + c * p.h * p.w + (oy / p.scale) * p.w + ox / p.scale];
}

// Same-shape copy (views are contiguous, so this is a flat copy between offsets).
@compute @workgroup_size(256)
fn copy(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat(gid, nwg);
    if (i >= p.n) {
        return;
    }
    y[p.y_off + i] = x[p.x_off + i];
}

// upsample_nearest by 2 for rows of whole quads (input width a multiple of 4, offsets
// multiples of 4): one invocation = one input quad, written as 4 output quads. On lavapipe a
// load or store costs per lane whatever its width (conv_quad.wgsl), so this is 1 load and 4
// stores where the per-element kernel does 16 of each. Grid: (quad column, row, channel).
@group(0) @binding(1) var<storage, read_write> xq: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> yq: array<vec4<f32>>;

@compute @workgroup_size(256)
fn upsample2x_quad(@builtin(global_invocation_id) gid: vec3<u32>) {
    let wq = p.w >> 2u;
    if (gid.x >= wq) {
        return;
    }
    let v = xq[((p.x_off + gid.z * p.h * p.w) >> 2u) + gid.y * wq + gid.x];
    let lo = vec4<f32>(v.x, v.x, v.y, v.y);
    let hi = vec4<f32>(v.z, v.z, v.w, v.w);
    let owq = p.ow >> 2u;
    let o = ((p.y_off + gid.z * p.oh * p.ow) >> 2u) + 2u * gid.y * owq + 2u * gid.x;
    yq[o] = lo;
    yq[o + 1u] = hi;
    yq[o + owq] = lo;
    yq[o + owq + 1u] = hi;
}
