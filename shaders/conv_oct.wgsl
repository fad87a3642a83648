// Row-octet convolutions: the row-quad kernels of conv_quad.wgsl (same work split, same
// accumulators and epilogue, include/quad_acc.wgsl) with every activation and weight load
// twice as wide. Needs 64-bit integers in shaders (wgpu's SHADER_INT64); conv_quad.wgsl is
// the path without them.
//
// Why. On lavapipe a storage-buffer load is a loop over the SIMD lanes whose cost is per load
// and per component, not per byte (docs/kernels.md, fact 1). A `vec4<u64>` is one load of
// four components that carries 8 floats, where `vec4<f32>` carries 4: the kernels load
// "octets" (8 consecutive floats: two quads of a row, or 2 blocks of 4 output channels of one
// weight tap) and split them with `bitcast`, which moves no data (the halves of a u64 are
// the two f32 bit patterns, little-endian). Per input channel the 3x3 kernel at QN = 8,
// CB = 4 loads 18 + 18 octets where conv3x3q loads 30 quads + 36 weight vec4.
// The values are the same f32 bits, so results are identical to conv_quad.wgsl.
//
// Layouts (the Rust side checks them): the 3x3 kernels take any row of whole quads (a row may
// start mid-octet) and pick quads by parity; the 1x1 kernel takes planes of whole octets at
// octet-aligned offsets and a multiple of 4 input channels. Buffers are allocated in whole
// octets (`Gpu::storage`), so the octet holding a tensor's last quad exists. Outputs are
// stored as octets where rows and views are octet-aligned and QN is even (OUT8), else as
// quads. The weights are `ConvWeights::grouped`, `[c_out / 4CB][c_in][kh*kw][4 CB]` floats,
// so one tap of one channel group is CB / 2 aligned octets.
//#include "include/quad_acc"

@group(0) @binding(1) var<storage, read> wts: array<vec4<u64>>;
@group(0) @binding(3) var<storage, read_write> x: array<vec4<u64>>;
// The residual and output bindings again (same buffers as bindings 4 and 5), as octets.
@group(0) @binding(6) var<storage, read_write> res8: array<vec4<u64>>;
@group(0) @binding(7) var<storage, read_write> y8: array<vec4<u64>>;

// Whether outputs (and residuals) are stored as octets: output rows (3x3) or the plane (1x1)
// of a multiple of 8 pixels and octet-aligned view offsets; else as quads (store_acc).
override OUT8: bool = false;

// Two quads: the floats 0..3 and 4..7 of an octet.
struct Oct {
    a: vec4<f32>,
    b: vec4<f32>,
}

fn unpack_oct(v: vec4<u64>) -> Oct {
    let lo = vec4<u32>(u32(v.x), u32(v.x >> 32u), u32(v.y), u32(v.y >> 32u));
    let hi = vec4<u32>(u32(v.z), u32(v.z >> 32u), u32(v.w), u32(v.w >> 32u));
    return Oct(bitcast<vec4<f32>>(lo), bitcast<vec4<f32>>(hi));
}

fn pack_oct(a: vec4<f32>, b: vec4<f32>) -> vec4<u64> {
    let ua = vec4<u64>(bitcast<vec4<u32>>(a));
    let ub = vec4<u64>(bitcast<vec4<u32>>(b));
    return vec4<u64>(ua.x | (ua.y << 32u), ua.z | (ua.w << 32u), ub.x | (ub.y << 32u), ub.z | (ub.w << 32u));
}

// Output octet `o` (counted in octets of the output plane) of channel co, with the epilogue.
fn store_oct(co: u32, o: u32, a: vec4<f32>, b: vec4<f32>) {
    if (co >= p.shape.c_out) {
        return;
    }
    let i = co * ((p.shape.oh * p.shape.ow) >> 3u) + o;
    var ra = apply_act4(a, ACT);
    var rb = apply_act4(b, ACT);
    if (HAS_RES) {
        let r = unpack_oct(res8[(p.r_off >> 3u) + i]);
        ra += r.a;
        rb += r.b;
    }
    y8[(p.shape.y_off >> 3u) + i] = pack_oct(ra, rb);
}

fn store_mats(cb: u32, o: u32, m0: mat4x4<f32>, m1: mat4x4<f32>) {
    store_oct(4u * cb, o, m0[0], m1[0]);
    store_oct(4u * cb + 1u, o, m0[1], m1[1]);
    store_oct(4u * cb + 2u, o, m0[2], m1[2]);
    store_oct(4u * cb + 3u, o, m0[3], m1[3]);
}

// store_acc with octet stores when OUT8 (q0 and n_valid are then even).
fn store_acc_oct(m: ptr<function, Acc>, cb0: u32, q0: u32, n_valid: u32) {
    if (!OUT8) {
        store_acc(m, cb0, q0, n_valid);
        return;
    }
    for (var j = 0u; j < 8u; j++) {
        if (j % 2u == 0u && j < QN && j < n_valid) {
            let o = (q0 + j) >> 1u;
            store_mats(cb0, o, (*m).a[j], (*m).a[j + 1u]);
            store_mats(cb0 + 1u, o, (*m).b[j], (*m).b[j + 1u]);
            if (CB > 2u) {
                store_mats(cb0 + 2u, o, (*m).c[j], (*m).c[j + 1u]);
                store_mats(cb0 + 3u, o, (*m).d[j], (*m).d[j + 1u]);
            }
        }
    }
}

// The weight vec4 of the CB blocks of one tap (c and d repeat a and b when CB is 2).
struct Tap {
    a: vec4<f32>,
    b: vec4<f32>,
    c: vec4<f32>,
    d: vec4<f32>,
}

// The tap whose weights start at octet i.
fn load_tap(i: u32) -> Tap {
    let ab = unpack_oct(wts[i]);
    if (CB > 2u) {
        let cd = unpack_oct(wts[i + 1u]);
        return Tap(ab.a, ab.b, cd.a, cd.b);
    }
    return Tap(ab.a, ab.b, ab.a, ab.b);
}

// Four input channels' MACs into one accumulator quad.
fn mac4(m: mat4x4<f32>, w0: vec4<f32>, w1: vec4<f32>, w2: vec4<f32>, w3: vec4<f32>, v0: vec4<f32>, v1: vec4<f32>, v2: vec4<f32>, v3: vec4<f32>) -> mat4x4<f32> {
    return mac(mac(mac(mac(m, w0, v0), w1, v1), w2, v2), w3, v3);
}

// Quad n (counted from the segment's first input quad) out of the octets loaded from the octet
// holding that quad, whose parity `par` says which half it is.
// (n is a constant after unrolling, so both candidates index the array by constants.)
fn quad_of(q: array<Oct, 9>, n: u32, par: u32) -> vec4<f32> {
    let even = select(q[n >> 1u].a, q[n >> 1u].b, (n & 1u) == 1u);
    let n1 = n + 1u;
    let odd = select(q[n1 >> 1u].a, q[n1 >> 1u].b, (n1 & 1u) == 1u);
    return select(even, odd, par == 1u);
}

// Where one invocation's segment reads its input rows.
struct Segment {
    qx0: i32,     // the first input quad, in row coordinates (-1: the left padding)
    n_quads: u32, // input quads per row: QN + 2 at stride 1, 2 QN + 1 at stride 2
    wq: i32,      // quads per input row
    last: i32,    // the last octet of x
}

// The n_quads input quads of row iy of the plane starting at buffer quad `plane`, from the
// octets holding them (a row may start mid-octet: the parity of the first quad's place in the
// buffer picks the halves); quads left of or past the row, and rows outside the plane, are
// the zero padding.
fn load_row(row: ptr<function, array<vec4<f32>, 18>>, sg: Segment, plane: u32, iy: i32) {
    let row_ok = iy >= 0 && iy < i32(p.shape.h);
    let a = i32(plane) + clamp(iy, 0, i32(p.shape.h) - 1) * sg.wq + sg.qx0;
    let par = u32(a) & 1u;
    let o0 = (a - i32(par)) >> 1u;
    let n_load = (sg.n_quads + 2u) >> 1u;
    var q: array<Oct, 9>;
    for (var k = 0u; k < 9u; k++) {
        if (k < n_load) {
            q[k] = unpack_oct(x[u32(clamp(o0 + i32(k), 0, sg.last))]);
        }
    }
    for (var n = 0u; n < 18u; n++) {
        if (n < sg.n_quads) {
            let qx = sg.qx0 + i32(n);
            let inside = row_ok && qx >= 0 && qx < sg.wq;
            (*row)[n] = select(vec4<f32>(0.0), quad_of(q, n, par), inside);
        }
    }
}

// The three taps (kx = 0, 1, 2) of one kernel row, from octet i.
struct Taps3 {
    l: Tap,
    m: Tap,
    r: Tap,
}

fn load_taps3(i: u32) -> Taps3 {
    let step = CB >> 1u; // octets per tap
    return Taps3(load_tap(i), load_tap(i + step), load_tap(i + 2u * step));
}

// One kernel row's MACs for output quad j (input quads s j .. s j + 2 of `row`), all blocks.
fn row_macs(m: ptr<function, Acc>, j: u32, t: ptr<function, Taps3>, row: ptr<function, array<vec4<f32>, 18>>, s: u32) {
    let i = s * j;
    let qa = (*row)[i];
    let qb = (*row)[i + 1u];
    let qc = (*row)[i + 2u];
    (*m).a[j] = taps((*m).a[j], Row3((*t).l.a, (*t).m.a, (*t).r.a), qa, qb, qc, s);
    (*m).b[j] = taps((*m).b[j], Row3((*t).l.b, (*t).m.b, (*t).r.b), qa, qb, qc, s);
    if (CB > 2u) {
        (*m).c[j] = taps((*m).c[j], Row3((*t).l.c, (*t).m.c, (*t).r.c), qa, qb, qc, s);
        (*m).d[j] = taps((*m).d[j], Row3((*t).l.d, (*t).m.d, (*t).r.d), qa, qb, qc, s);
    }
}

// The 3x3 pad-1 kernels at stride s: the work split of conv3x3_rows of conv_quad.wgsl, loading
// octets.
fn conv3x3_octets(g: u32, s: u32) {
    if (past_end(g)) {
        return;
    }
    let r = row_item(g);
    var m: Acc;
    init_acc(&m, r.cb0);
    let sg = Segment(i32(s * r.seg * QN) - 1, select(QN + 2u, 2u * QN + 1u, s == 2u), i32(p.shape.w >> 2u), i32(arrayLength(&x)) - 1);
    let quads = (p.shape.h * p.shape.w) >> 2u;
    let tap_step = CB >> 1u;
    // Grouped convs (EMA's shared 3x3): the 4 CB output channels of an invocation lie in one
    // group (the Rust side checks that 4 CB divides cout_pg), which reads input channels
    // ci0 .. ci0 + cin_pg; dense convs are one group.
    let ci0 = (4u * r.cb0 / p.cout_pg) * p.cin_pg;
    var wi = (r.cb0 / CB) * p.cin_pg * 9u * tap_step;
    let iy0 = i32(s * r.oy) - 1;
    let c_in = runtime_count(p.cin_pg, g);
    for (var ci = 0u; ci < c_in; ci++) {
        let plane = (p.shape.x_off >> 2u) + (ci0 + ci) * quads;
        // All nine taps of the input channel before the accumulators are written back: in a
        // loop lavapipe writes every accumulator update back through a masked blend and (they
        // are spilled) a stack round trip, so once per nine MACs beats once per three (one
        // kernel row per iteration), at the price of holding three rows. Same-run kernels
        // bench: 1.0-1.35x on the 3x3 layers of yolov8n-seg and rubber, none slower.
        var r0: array<vec4<f32>, 18>;
        load_row(&r0, sg, plane, iy0);
        var r1: array<vec4<f32>, 18>;
        load_row(&r1, sg, plane, iy0 + 1);
        var r2: array<vec4<f32>, 18>;
        load_row(&r2, sg, plane, iy0 + 2);
        var t0 = load_taps3(wi);
        var t1 = load_taps3(wi + 3u * tap_step);
        var t2 = load_taps3(wi + 6u * tap_step);
        for (var j = 0u; j < 8u; j++) {
            if (j < QN) {
                row_macs(&m, j, &t0, &r0, s);
                row_macs(&m, j, &t1, &r1, s);
                row_macs(&m, j, &t2, &r2, s);
            }
        }
        wi += 9u * tap_step;
    }
    let owq = p.shape.ow >> 2u;
    store_acc_oct(&m, r.cb0, r.oy * owq + r.seg * QN, owq - r.seg * QN);
}

@compute @workgroup_size(WG)
fn conv3x3o(@builtin(global_invocation_id) gid: vec3<u32>) {
    conv3x3_octets(gid.x, STRIDE);
}

// The 1x1 work split over the plane, a flat run of octets (as conv1x1q): the accumulators of
// QN quads from quad it.q0 for the CB channel blocks from it.cb0. Per input channel QN / 2
// activation octets and CB / 2 weight octets feed 16 CB QN MACs.
fn plane_macs(m: ptr<function, Acc>, g: u32, it: PlaneItem) {
    init_acc(m, it.cb0);
    let quads = (p.shape.h * p.shape.w) >> 2u;
    let octs = quads >> 1u;
    // octets past the end of the plane read the last one and are not stored
    var xi: array<u32, 4>;
    for (var j = 0u; j < 4u; j++) {
        if (2u * j < QN) {
            xi[j] = (p.shape.x_off >> 3u) + min((it.q0 >> 1u) + j, octs - 1u);
        }
    }
    let tap_step = CB >> 1u;
    var wi = (it.cb0 / CB) * p.shape.c_in * tap_step;
    // four input channels per iteration (c_in is a multiple of 4): each accumulator update
    // in the loop costs lavapipe a masked blend and a spill round trip, now once per 4 MACs
    let c4 = runtime_count(p.shape.c_in >> 2u, g);
    for (var c = 0u; c < c4; c++) {
        let t0 = load_tap(wi);
        let t1 = load_tap(wi + tap_step);
        let t2 = load_tap(wi + 2u * tap_step);
        let t3 = load_tap(wi + 3u * tap_step);
        let plane = 4u * c * octs;
        for (var j = 0u; j < 4u; j++) {
            if (2u * j < QN) {
                let v0 = unpack_oct(x[xi[j] + plane]);
                let v1 = unpack_oct(x[xi[j] + plane + octs]);
                let v2 = unpack_oct(x[xi[j] + plane + 2u * octs]);
                let v3 = unpack_oct(x[xi[j] + plane + 3u * octs]);
                (*m).a[2u * j] = mac4((*m).a[2u * j], t0.a, t1.a, t2.a, t3.a, v0.a, v1.a, v2.a, v3.a);
                (*m).a[2u * j + 1u] = mac4((*m).a[2u * j + 1u], t0.a, t1.a, t2.a, t3.a, v0.b, v1.b, v2.b, v3.b);
                (*m).b[2u * j] = mac4((*m).b[2u * j], t0.b, t1.b, t2.b, t3.b, v0.a, v1.a, v2.a, v3.a);
                (*m).b[2u * j + 1u] = mac4((*m).b[2u * j + 1u], t0.b, t1.b, t2.b, t3.b, v0.b, v1.b, v2.b, v3.b);
                if (CB > 2u) {
                    (*m).c[2u * j] = mac4((*m).c[2u * j], t0.c, t1.c, t2.c, t3.c, v0.a, v1.a, v2.a, v3.a);
                    (*m).c[2u * j + 1u] = mac4((*m).c[2u * j + 1u], t0.c, t1.c, t2.c, t3.c, v0.b, v1.b, v2.b, v3.b);
                    (*m).d[2u * j] = mac4((*m).d[2u * j], t0.d, t1.d, t2.d, t3.d, v0.a, v1.a, v2.a, v3.a);
                    (*m).d[2u * j + 1u] = mac4((*m).d[2u * j + 1u], t0.d, t1.d, t2.d, t3.d, v0.b, v1.b, v2.b, v3.b);
                }
            }
        }
        wi += 4u * tap_step;
    }
}

@compute @workgroup_size(WG)
fn conv1x1o(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (past_end(gid.x)) {
        return;
    }
    let it = plane_item(gid.x);
    var m: Acc;
    plane_macs(&m, gid.x, it);
    store_acc_oct(&m, it.cb0, it.q0, ((p.shape.h * p.shape.w) >> 2u) - it.q0);
}

// ConvTranspose2d k2 s2 p0 (the Proto upsample) as the 1x1 work split. Its weights are read
// as a 1x1 conv with 16 "channels" per block of 4 output channels, ordered (tap, channel) with
// tap = 2 ky + kx outer, so at CB = 4 the accumulator blocks a, b, c, d of an invocation are
// the taps (0,0), (0,1), (1,0), (1,1) of the same 4 output channels, and the epilogue
// interleaves them into 2x2 output patches: input quad q (row iy, quad column qx) gives output
// octet qx of rows 2 iy (a, b) and 2 iy + 1 (c, d). Outputs are stored as octets (the Rust
// side checks the alignment); no activation, no residual.
fn zip_lo(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(a.x, b.x, a.y, b.y);
}

fn zip_hi(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(a.z, b.z, a.w, b.w);
}

@compute @workgroup_size(WG)
fn convt2x2o(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (past_end(gid.x)) {
        return;
    }
    let it = plane_item(gid.x);
    var m: Acc;
    plane_macs(&m, gid.x, it);
    let quads = (p.shape.h * p.shape.w) >> 2u;
    let wq = p.shape.w >> 2u;
    // block it.cb0 / 4 of 4 output channels (4 taps each): its first channel is it.cb0
    let co0 = it.cb0;
    let octs = (p.shape.oh * p.shape.ow) >> 3u;
    for (var j = 0u; j < 8u; j++) {
        let q = it.q0 + j;
        if (j < QN && q < quads) {
            let iy = q / wq;
            let o = (p.shape.y_off >> 3u) + 2u * iy * wq + (q - iy * wq);
            for (var k = 0u; k < 4u; k++) {
                if (co0 + k < p.shape.c_out) {
                    let i = (co0 + k) * octs + o;
                    y8[i] = pack_oct(zip_lo(m.a[j][k], m.b[j][k]), zip_hi(m.a[j][k], m.b[j][k]));
                    y8[i + wq] = pack_oct(zip_lo(m.c[j][k], m.d[j][k]), zip_hi(m.c[j][k], m.d[j][k]));
                }
            }
        }
    }
}
