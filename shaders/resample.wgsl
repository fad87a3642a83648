// Data-movement kernels: max-pool (SPPF), nearest-neighbour upsample, and copy into a slice.
// (The quad kernels at the end: rows of whole quads, flat grids.)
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

// Activations in the storage precision (f32, or f16 on the gpu table: src/gpu/device_table.rs).
alias Store = f32;

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> x: array<Store>;
@group(0) @binding(2) var<storage, read_write> y: array<Store>;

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
            m = max(m, f32(x[base + yy * p.w + xx]));
        }
    }
    y[p.y_off + i] = Store(m);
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

// The network's f32 boundary when activations are stored in f16: `narrow` copies the f32
// input image into the stored input, `widen` the stored protos into the f32 output.
@group(0) @binding(1) var<storage, read_write> xf: array<f32>;
@group(0) @binding(2) var<storage, read_write> yf: array<f32>;

@compute @workgroup_size(256)
fn narrow(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat(gid, nwg);
    if (i >= p.n) {
        return;
    }
    y[p.y_off + i] = Store(xf[p.x_off + i]);
}

@compute @workgroup_size(256)
fn widen(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat(gid, nwg);
    if (i >= p.n) {
        return;
    }
    yf[p.y_off + i] = f32(x[p.x_off + i]);
}

// upsample_nearest by 2 for rows of whole quads (input width a multiple of 4, offsets
// multiples of 4): one invocation = one input quad, written as 4 output quads. On lavapipe a
// load or store costs per lane whatever its width (conv_quad.wgsl), so this is 1 load and 4
// stores where the per-element kernel does 16 of each. The grid is flat over the input quads
// of all channels (`groups_1d`): with a (column, row, channel) grid a 20-wide map (5 quads)
// kept 5 lanes of each 256-lane workgroup alive (docs/kernels.md).
@group(0) @binding(1) var<storage, read_write> xq: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> yq: array<vec4<f32>>;

// Quad i of a flat run of rows of whole quads (all channels' rows one after another): its row
// (counted over all channels) and its quad column.
fn quad_row_col(i: u32) -> vec2<u32> {
    let wq = p.w >> 2u;
    let r = i / wq;
    return vec2<u32>(r, i - r * wq);
}

@compute @workgroup_size(256)
fn upsample2x_quad(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat(gid, nwg);
    if (i >= p.n) {
        return;
    }
    let wq = p.w >> 2u;
    let rc = quad_row_col(i);
    let r = rc.x;
    let col = rc.y;
    let v = xq[(p.x_off >> 2u) + i];
    let lo = vec4<f32>(v.x, v.x, v.y, v.y);
    let hi = vec4<f32>(v.z, v.z, v.w, v.w);
    // output rows 2 (r mod h) and 2 (r mod h) + 1 of channel r / h start at quad 4 wq r of the
    // output view (oh = 2h, ow = 2w)
    let o = (p.y_off >> 2u) + 4u * wq * r + 2u * col;
    yq[o] = lo;
    yq[o + 1u] = hi;
    yq[o + 2u * wq] = lo;
    yq[o + 2u * wq + 1u] = hi;
}

// maxpool for stride 1, "same" padding (k odd, pad (k - 1) / 2, k <= 9) on rows of whole
// quads: one invocation = one output quad, from the three input quads around it in each of the
// k rows (the window of output 4q + m spans 4q + m - pad .. 4q + m + pad, inside quads q - 1 ..
// q + 1 for pad <= 4). That is 3 k quad loads for 4 outputs where `maxpool` does 4 k k scalar
// loads (lavapipe pays per load, not per byte). POOL_K is a pipeline constant so the window
// loops unroll and index the 12 row values by constants. Flat grid over all output quads.
override POOL_K: u32 = 5u;

fn neg_inf4() -> vec4<f32> {
    return vec4<f32>(-3.4028235e38);
}

@compute @workgroup_size(256)
fn maxpool_quad(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat(gid, nwg);
    if (i >= p.n) {
        return;
    }
    let wq = p.w >> 2u;
    let rc = quad_row_col(i); // output row over all channels (oh = h), quad column
    let r = rc.x;
    let col = rc.y;
    let ch = r / p.h;
    let row = r - ch * p.h;
    let pad = i32(POOL_K / 2u);
    let plane = (p.x_off >> 2u) + ch * p.h * wq;
    var m = neg_inf4();
    for (var t = 0u; t < POOL_K; t++) {
        let iy = i32(row) + i32(t) - pad;
        if (iy >= 0 && iy < i32(p.h)) {
            let base = plane + u32(iy) * wq + col;
            var v: array<f32, 12>;
            let left = select(neg_inf4(), xq[max(base, 1u) - 1u], col > 0u);
            let mid = xq[base];
            let right = select(neg_inf4(), xq[min(base + 1u, arrayLength(&xq) - 1u)], col + 1u < wq);
            v[0] = left.x; v[1] = left.y; v[2] = left.z; v[3] = left.w;
            v[4] = mid.x; v[5] = mid.y; v[6] = mid.z; v[7] = mid.w;
            v[8] = right.x; v[9] = right.y; v[10] = right.z; v[11] = right.w;
            var rm = neg_inf4();
            for (var k = 0u; k < POOL_K; k++) {
                // output m's k-th window column is row value 4 + m - pad + k
                let j = 4u + k - POOL_K / 2u;
                rm = max(rm, vec4<f32>(v[j], v[j + 1u], v[j + 2u], v[j + 3u]));
            }
            m = max(m, rm);
        }
    }
    yq[(p.y_off >> 2u) + i] = m;
}
