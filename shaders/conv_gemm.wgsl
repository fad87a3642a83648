// Convolution as implicit GEMM, for the gpu kernel table (SIMT GPUs: NVIDIA desktop and
// Jetson class): per group g, Y[m][n] = sum_k W[m][k] * X_col[k][n] with
//   M = output channels of the group (cout_pg), N = output pixels (oh * ow),
//   K = cin_pg * KH * KW, k = (ci * KH + ky) * KW + kx (the OIHW order of the weights),
//   X_col[k][n] = x[g * cin_pg + ci][oy * stride - pad + ky * dil][ox * stride - pad + kx * dil]
// (zero outside the image); the im2col matrix is never stored, each K tile of it is gathered
// into workgroup memory. The epilogue is the one of conv.wgsl: bias, activation, residual added
// after the activation, written into a channel slice (element offsets in the uniform).
//
// Tiles: a 16x16 workgroup (256 invocations) computes a BM x BN = 64 x 64 output tile, each
// invocation a 4 x 4 block (channels m0 + 4 ty .. + 3, pixels n0 + tx + 16 j for j = 0..3);
// K advances BK = 16 at a time. Per K step an invocation does 16 x 16 FMAs against 1 vec4 + 4
// scalar workgroup-memory loads per k, and 2 global loads to stage the step (one weight vec4,
// four gathered input values, below).
// - 64 x 64 x 16: the two f32 tiles are 4 KiB each, 8 KiB per workgroup (half of the 16 KiB
//   the gpu table requires, so two or more workgroups fit an SM next to each other), and 256
//   invocations stage each tile with exactly one vec4 (weights) and four scalars (input) each,
//   no remainder loop. 16 accumulators per invocation keep register pressure low enough for
//   full occupancy on sm_87 (Orin) and desktop parts. BK = 16 halves the barriers of BK = 8
//   for the same tile memory a 32 would double.
// - Pixels n = tx + 16 j, not 4 tx + j: along a warp (32 invocations: two ty rows of 16 tx)
//   every b_tile read, every input gather and every output store is 16 consecutive
//   addresses, so b_tile reads are conflict-free (consecutive words, different banks) and
//   stores coalesce. The 4 channels of an invocation are consecutive, so its A operand is one
//   vec4 read that all 16 invocations of a ty row share (a broadcast).
// - The tiles hold f32 in both precisions (loads convert once, when staging): the inner loop
//   and the workgroup-memory budget do not depend on the storage precision.
//
// Weight layout (`ConvWeights::gemm`, uploaded for the gpu table only, in the storage
// precision): wts[(g * KP + k) * MP / 4 + m / 4][m % 4] = W[g * cout_pg + m][k], with K padded
// with zeros to KP = BK * k_tiles and M to MP = BM * ceil(cout_pg / BM). A weight tile is BK
// rows of BM / 4 = 16 consecutive vec4: invocation lid stages row lid / 16, vec4 lid % 16, so
// consecutive invocations read consecutive 16-byte words and the padding means no load is ever
// out of range or needs a condition.
//
// Input staging: invocation lid gathers pixel column bn = lid % 64 of K rows lid / 64 + 4 i; its
// pixel (oy, ox) is decoded once, before the K loop, and consecutive invocations read
// consecutive pixels (consecutive addresses at stride 1). KH and KW are pipeline constants, so
// the decode of k into (ci, ky, kx) is a multiply by constants, and 1x1 convs need none.
//#include "include/activations"

//#include "include/conv_shape"

struct Params {
    shape: ConvShape,
    stride: u32, pad: u32, dil: u32, act: u32,
    cin_pg: u32, cout_pg: u32, k_len: u32, k_tiles: u32,
    m_vec4: u32, n_len: u32, has_res: u32, r_off: u32,
}

alias Store = f32;
//#include "include/conv_bindings"

override KH: u32 = 3u;
override KW: u32 = 3u;

const BM: u32 = 64u;
const BN: u32 = 64u;
const BK: u32 = 16u;

var<workgroup> a_tile: array<vec4<f32>, 256>; // [BK][BM / 4]
var<workgroup> b_tile: array<f32, 1024>; // [BK][BN]

@compute @workgroup_size(16, 16)
fn conv_gemm(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let tx = lid % 16u;
    let ty = lid / 16u;
    let g = wid.z;
    let n0 = wid.x * BN;
    let m0 = wid.y * BM;

    // the pixel this invocation gathers (clamped into the image; masked below)
    let bn = lid % BN;
    let bk0 = lid / BN;
    let n_ok = n0 + bn < p.n_len;
    let nc = min(n0 + bn, p.n_len - 1u);
    let oy = nc / p.shape.ow;
    let ox = nc - oy * p.shape.ow;
    let iy0 = i32(oy * p.stride) - i32(p.pad);
    let ix0 = i32(ox * p.stride) - i32(p.pad);
    let plane = p.shape.h * p.shape.w;
    let xg = p.shape.x_off + g * p.cin_pg * plane;
    let h = i32(p.shape.h);
    let w = i32(p.shape.w);

    // the weight vec4 this invocation stages: row lid / 16, vec4 lid % 16 of the tile
    let a_base = (g * p.k_tiles * BK + lid / 16u) * p.m_vec4 + m0 / 4u + lid % 16u;
    let a_step = BK * p.m_vec4;

    var acc: array<vec4<f32>, 4>;
    for (var j = 0u; j < 4u; j++) {
        acc[j] = vec4<f32>(0.0);
    }
    for (var kt = 0u; kt < p.k_tiles; kt++) {
        a_tile[lid] = vec4<f32>(wts[a_base + kt * a_step]);
        for (var i = 0u; i < 4u; i++) {
            let kk = bk0 + 4u * i;
            let k = kt * BK + kk;
            let ci = k / (KH * KW);
            let r = k - ci * (KH * KW);
            let ky = r / KW;
            let kx = r - ky * KW;
            let iy = iy0 + i32(ky * p.dil);
            let ix = ix0 + i32(kx * p.dil);
            let inside = n_ok && k < p.k_len && iy >= 0 && iy < h && ix >= 0 && ix < w;
            // outside: read the view's first element instead (never out of range), use 0
            let idx = select(p.shape.x_off, xg + ci * plane + u32(iy) * p.shape.w + u32(ix), inside);
            b_tile[kk * BN + bn] = select(0.0, f32(x[idx]), inside);
        }
        workgroupBarrier();
        for (var kk = 0u; kk < BK; kk++) {
            let a = a_tile[kk * (BM / 4u) + ty];
            let bb = kk * BN + tx;
            acc[0] = fma(a, vec4<f32>(b_tile[bb]), acc[0]);
            acc[1] = fma(a, vec4<f32>(b_tile[bb + 16u]), acc[1]);
            acc[2] = fma(a, vec4<f32>(b_tile[bb + 32u]), acc[2]);
            acc[3] = fma(a, vec4<f32>(b_tile[bb + 48u]), acc[3]);
        }
        workgroupBarrier();
    }

    for (var i = 0u; i < 4u; i++) {
        let m = m0 + 4u * ty + i;
        if (m >= p.cout_pg) {
            break;
        }
        let co = g * p.cout_pg + m;
        let b = bias[co / 4u][co % 4u];
        let plane_off = co * p.n_len;
        for (var j = 0u; j < 4u; j++) {
            let n = n0 + tx + 16u * j;
            if (n < p.n_len) {
                var v = apply_act(acc[j][i] + b, p.act);
                if (p.has_res != 0u) {
                    v += f32(res[p.r_off + plane_off + n]);
                }
                y[p.shape.y_off + plane_off + n] = Store(v);
            }
        }
    }
}
