// Depth → colour registration (docs/design.md §5 step 1). One invocation per depth pixel.
//
// `register_depth`: back-project the depth pixel along its ray (a per-pixel ray table computed on the
//   CPU, so depth-camera undistortion costs nothing here), move it into the colour camera
//   (p_c = R·p + t), project it (OpenCV distortion optional: Brown–Conrady or rational), round to the nearest colour pixel
//   (floor(x + 0.5), as the Kinect SDK users do) and read the instance-mask class bits there.
//   Outputs: the 3D point in the depth frame (w = 1 valid, 0 no depth) and a flag word:
//   bit 31 valid depth, bit 30 inside the colour image, bits 0..3 the class bits of the chosen
//   instance masks at that colour pixel (packed: 4 bits per pixel, 8 pixels per word).
// `splat`: the depth-in-colour map. Each depth pixel covers a (fx_c/fx_d)·(z/z_c)-pixel square
//   of the colour image; every colour pixel centre inside that square takes the smallest
//   colour-frame z: atomicMax of the complemented f32 bit pattern (for positive floats the
//   unsigned order of the bits is the numeric order), so a zeroed map means no depth anywhere
//   and any part of it can be cleared with a buffer clear. Only the rows `splat_rows` are
//   written: a frame reads the map back only around its tapping line.
// `histogram`: 1-mm depth histogram of the points carrying `need_bits` (the median depth of the
//   trunk for the pass-through window, without reading the cloud back).
// `register_frame`: the three at once per depth pixel, and the list of the pixels carrying
//   `need_bits` (the trunk cloud's passes in cloud.wgsl run over that list only).
//
// Workgroup size 256: one depth pixel per invocation, a full SIMD batch on lavapipe and a
// multiple of every desktop/Jetson warp size.

struct Params {
    depth_w: u32,
    depth_h: u32,
    color_w: u32,
    color_h: u32,
    depth_unit_mm: f32,
    has_distortion: u32,
    need_bits: u32,
    hist_bins: u32,
    // colour intrinsics
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    // colour distortion k1 k2 p1 p2, then k3 and the depth focal lengths
    dist: vec4<f32>,
    k3: f32,
    depth_fx: f32,
    depth_fy: f32,
    // 1: depth pixel i is colour pixel i (depth registered to colour by the driver)
    registered: u32,
    // rational colour distortion k4 k5 k6 (0 for Brown–Conrady), w unused
    rational: vec4<f32>,
    // rows of [R | t]
    r0: vec4<f32>,
    r1: vec4<f32>,
    r2: vec4<f32>,
    // colour rows [first, last] the splat writes
    splat_rows: vec2<u32>,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> depth: array<u32>;
@group(0) @binding(2) var<storage, read> rays: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read> labels: array<u32>;   // 4 class bits per pixel, 8 per word
@group(0) @binding(4) var<storage, read_write> points: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> flags: array<u32>;
@group(0) @binding(6) var<storage, read_write> zmap: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> hist: array<atomic<u32>>;
@group(0) @binding(8) var<storage, read_write> selected: array<u32>;
@group(0) @binding(9) var<storage, read_write> selected_count: atomic<u32>;

const VALID: u32 = 0x80000000u;
const IN_COLOR: u32 = 0x40000000u;

fn pixel_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 256u;
}

// Depth-frame point of depth pixel i (z = 0 when there is no depth).
fn depth_point(i: u32) -> vec3<f32> {
    let z = f32(depth[i]) * p.depth_unit_mm;
    let r = rays[i];
    return vec3<f32>(r.x * z, r.y * z, z);
}

fn to_color(q: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(p.r0.xyz, q) + p.r0.w, dot(p.r1.xyz, q) + p.r1.w, dot(p.r2.xyz, q) + p.r2.w);
}

// Far outside every image: where the distortion model folds over (see `project`).
const NOWHERE: vec2<f32> = vec2<f32>(-1e9, -1e9);

// Colour pixel coordinates (continuous, pixel centres at integers) of a colour-frame point, as
// OpenCV's projectPoints with the rational model (k4 = k5 = k6 = 0 is Brown–Conrady); NOWHERE
// where the radial numerator or denominator is not positive (Intrinsics::project's None).
fn project(c: vec3<f32>) -> vec2<f32> {
    var x = c.x / c.z;
    var y = c.y / c.z;
    if (p.has_distortion != 0u) {
        let r2 = x * x + y * y;
        let num = 1.0 + r2 * (p.dist.x + r2 * (p.dist.y + r2 * p.k3));
        let den = 1.0 + r2 * (p.rational.x + r2 * (p.rational.y + r2 * p.rational.z));
        if (!(num > 0.0 && den > 0.0)) {
            return NOWHERE;
        }
        let radial = num / den;
        let k1p = p.dist.z;
        let k2p = p.dist.w;
        let xd = x * radial + 2.0 * k1p * x * y + k2p * (r2 + 2.0 * x * x);
        let yd = y * radial + k1p * (r2 + 2.0 * y * y) + 2.0 * k2p * x * y;
        x = xd;
        y = yd;
    }
    return vec2<f32>(p.fx * x + p.cx, p.fy * y + p.cy);
}

// Flags of the depth point q (depth-frame, z > 0): valid, in colour, the class bits there.
fn point_flags(q: vec3<f32>, c: vec3<f32>) -> u32 {
    var f = VALID;
    if (c.z > 0.0) {
        let uv = floor(project(c) + vec2<f32>(0.5));
        if (uv.x >= 0.0 && uv.y >= 0.0 && uv.x < f32(p.color_w) && uv.y < f32(p.color_h)) {
            let px = u32(uv.y) * p.color_w + u32(uv.x);
            f = f | IN_COLOR | ((labels[px >> 3u] >> ((px & 7u) * 4u)) & 0xfu);
        }
    }
    return f;
}

// Depth pixel i's point and flags (zero where it has no depth); its colour-frame point.
// A registered rig's depth pixel i is colour pixel i: no re-projection.
fn register_pixel(i: u32) -> vec3<f32> {
    let q = depth_point(i);
    if (q.z <= 0.0) {
        points[i] = vec4<f32>(0.0);
        flags[i] = 0u;
        return vec3<f32>(0.0);
    }
    points[i] = vec4<f32>(q, 1.0);
    if (p.registered != 0u) {
        flags[i] = VALID | IN_COLOR | ((labels[i >> 3u] >> ((i & 7u) * 4u)) & 0xfu);
        return q;
    }
    let c = to_color(q);
    flags[i] = point_flags(q, c);
    return c;
}

// Splat depth point q of depth pixel i (colour-frame c) over its footprint in the rows
// `splat_rows` (a registered rig's footprint is colour pixel i).
fn splat_point(i: u32, q: vec3<f32>, c: vec3<f32>) {
    if (q.z <= 0.0 || c.z <= 0.0) {
        return;
    }
    if (p.registered != 0u) {
        let row = i / p.color_w;
        if (row >= p.splat_rows.x && row <= p.splat_rows.y) {
            atomicMax(&zmap[i], ~bitcast<u32>(q.z));
        }
        return;
    }
    let uv = project(c);
    // Footprint of one depth pixel in colour pixels (distortion ignored for the size only).
    let half = 0.5 * vec2<f32>(p.fx / p.depth_fx, p.fy / p.depth_fy) * (q.z / c.z);
    let lo = max(ceil(uv - half), vec2<f32>(0.0, f32(p.splat_rows.x)));
    let hi = min(floor(uv + half), vec2<f32>(f32(p.color_w) - 1.0, f32(p.splat_rows.y)));
    if (hi.x < lo.x || hi.y < lo.y) {
        return;
    }
    let zbits = ~bitcast<u32>(c.z);
    for (var y = u32(lo.y); y <= u32(hi.y); y = y + 1u) {
        for (var x = u32(lo.x); x <= u32(hi.x); x = x + 1u) {
            atomicMax(&zmap[y * p.color_w + x], zbits);
        }
    }
}

// Whether flags f carry `need_bits` of a valid point; then its depth counts in the histogram.
fn count_depth(f: u32, z: f32) -> bool {
    if ((f & p.need_bits) != p.need_bits || (f & VALID) == 0u) {
        return false;
    }
    let bin = u32(z);
    if (bin < p.hist_bins) {
        atomicAdd(&hist[bin], 1u);
    }
    return true;
}

@compute @workgroup_size(256)
fn register_depth(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = pixel_index(gid, nwg);
    if (i < p.depth_w * p.depth_h) {
        register_pixel(i);
    }
}

@compute @workgroup_size(256)
fn splat(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = pixel_index(gid, nwg);
    if (i < p.depth_w * p.depth_h) {
        let q = depth_point(i);
        splat_point(i, q, select(to_color(q), q, p.registered != 0u));
    }
}

@compute @workgroup_size(256)
fn histogram(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = pixel_index(gid, nwg);
    if (i < p.depth_w * p.depth_h) {
        count_depth(flags[i], points[i].z);
    }
}

// All three for one pixel at once (`TrunkCloud`), and the pixel's index appended to `selected`
// when it carries `need_bits` (the later passes visit only those).
@compute @workgroup_size(256)
fn register_frame(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = pixel_index(gid, nwg);
    if (i >= p.depth_w * p.depth_h) {
        return;
    }
    let c = register_pixel(i);
    let q = points[i].xyz;
    splat_point(i, q, c);
    if (count_depth(flags[i], q.z)) {
        selected[atomicAdd(&selected_count, 1u)] = i;
    }
}
