//! Every network kernel against a straightforward CPU implementation (f64 accumulation) written
//! here, over shapes that hit the edges: odd sizes, stride 2 with odd input, groups = channels,
//! dilation 3, channel counts that are not multiples of 4, channel-slice reads and writes
//! (checking that nothing outside the slice changes), and input/output in one buffer.
use tapvision::gpu::{Gpu, Tensor};
use tapvision::nn::ops::{self, Act, ConvParams};
use tapvision::Error;

// ---------- helpers ----------

#[path = "common/xorshift.rs"]
mod xorshift;

#[path = "common/conv_ref.rs"]
mod conv_ref;
use conv_ref::conv_ref;

#[path = "common/harness.rs"]
mod harness;
use harness::{assert_close, read, run, Rng};

#[path = "common/op_refs.rs"]
mod op_refs;
use op_refs::{convt_ref, ema_ref, ema_tensors, focal_ref, head_ref, maxpool_ref, random_ema, values, Rounding};

fn gpu() -> Gpu {
    Gpu::new().expect("a Vulkan adapter (install mesa-vulkan-drivers)")
}

/// One conv case: random x, weights, optional residual; x and y as fresh tensors. Returns the
/// label of the dispatch the automatic path made (it names the kernel).
fn conv_case(gpu: &Gpu, seed: u64, [c_in, c_out]: [u32; 2], [h, w]: [u32; 2], p: ConvParams, with_res: bool) -> String {
    let mut rng = Rng::new(seed);
    let cin_pg = c_in / p.groups;
    let x = rng.vec((c_in * h * w) as usize, -1.0, 1.0);
    let wt = rng.vec((c_out * cin_pg * p.kh * p.kw) as usize, -0.5, 0.5);
    let b = rng.vec(c_out as usize, -0.5, 0.5);
    let (oh, ow) = p.out_size(h, w).unwrap();
    let res = rng.vec((c_out * oh * ow) as usize, -1.0, 1.0);
    let (want, rh, rw) =
        conv_ref(&x, c_in as usize, h as usize, w as usize, &wt, &b, c_out as usize, p, with_res.then_some(&res[..]));
    assert_eq!((rh as u32, rw as u32), (oh, ow));
    let cw = ops::upload_conv(gpu, "t", &wt, &b, c_out, c_in, p).unwrap();
    let xt = Tensor::new(gpu.storage_init("x", &x), 0, [c_in, h, w]);
    let rt = Tensor::new(gpu.storage_init("r", &res), 0, [c_out, oh, ow]);
    // Every table on the same data: the device's (row-octet where the device and shape allow),
    // the row-quad choice, the tiled choice and the general kernel; each must run the family
    // the documented rules (expected_family) name.
    let mut auto_label = String::new();
    for (i, names) in TABLES.iter().enumerate() {
        let table = ops::conv_kernels_named(names).unwrap();
        let yt = Tensor::new(gpu.storage("y", (c_out * oh * ow * 4) as u64), 0, [c_out, oh, ow]);
        let ds = ops::conv2d_with(gpu, "t", &xt, &cw, with_res.then_some(&rt), &yt, &table).unwrap();
        assert_eq!(ds.len(), 1);
        let chosen = ops::conv_kernel_choice(&table, "t", &xt, &cw, with_res.then_some(&rt), &yt).unwrap();
        let want_family = expected_family(gpu, names, &p, c_in, c_out, h, w, 0);
        assert_eq!(chosen, Some(want_family), "{c_in}->{c_out} {h}x{w} {p:?} with {names:?}");
        let named = label_family(&ds[0].label);
        assert!(
            named == want_family || named == "tiled_or_general" && ["tiled", "general"].contains(&want_family),
            "{} should be {want_family}",
            ds[0].label
        );
        let macs = c_out as u64 * (oh * ow) as u64 * (cin_pg * p.kh * p.kw) as u64;
        assert_eq!(ds.iter().map(|d| d.flops).sum::<u64>(), 2 * macs, "flops count");
        run(gpu, &ds);
        assert_close(
            &format!("conv[{}] {c_in}->{c_out} {h}x{w} {p:?} res={with_res}", ds[0].label),
            &read(gpu, &yt.buffer, want.len()),
            &want,
            1e-5,
        );
        if i == 0 {
            auto_label = ds[0].label.clone();
        }
    }
    auto_label
}

/// The tables [`conv_case`] runs: every family (what the device runs), then without the
/// row-octet family (devices without 64-bit shader integers), without either row family, and
/// the general kernel alone.
const TABLES: [&[&str]; 4] = [
    &["row_octet", "row_quad", "depthwise_row_quad", "depthwise", "tiled", "general"],
    &["row_quad", "depthwise_row_quad", "depthwise", "tiled", "general"],
    &["depthwise", "tiled", "general"],
    &["general"],
];

/// The family a dispatch label names: its kernel token (`conv3x3o8`, `conv1x1q8`,
/// `dwconv7x7d3q5`, `dwconv7x7d1`, `conv3x3s2`); the tiled and general kernels share one label
/// form.
fn label_family(label: &str) -> &'static str {
    let token = label.rsplit(' ').next().unwrap();
    let before_digits = token.trim_end_matches(|c: char| c.is_ascii_digit()).chars().last();
    match (token.starts_with("dwconv"), before_digits) {
        (true, Some('q')) => "depthwise_row_quad",
        (true, _) => "depthwise",
        (false, Some('o')) => "row_octet",
        (false, Some('q')) => "row_quad",
        _ => "tiled_or_general",
    }
}

/// The family that should run a conv of `p` on a `c_in`-channel `h`x`w` input at element offset
/// `x_off` into `c_out` channels, by the rules docs/kernels.md states, restated here rather than
/// asked of the library: the first of `names` (table order) whose conditions hold.
#[allow(clippy::too_many_arguments)]
fn expected_family(
    gpu: &Gpu,
    names: &[&str],
    p: &ConvParams,
    c_in: u32,
    c_out: u32,
    h: u32,
    w: u32,
    x_off: u32,
) -> &'static str {
    let (_, ow) = p.out_size(h, w).unwrap();
    let dense = p.groups == 1 && p.dilation == 1;
    let depthwise = p.groups > 1 && p.groups == c_in && p.groups == c_out;
    let one = p.kh == 1 && p.kw == 1 && p.stride == 1 && p.pad == 0;
    let three = p.kh == 3
        && p.kw == 3
        && p.dilation == 1
        && p.pad == 1
        && w.is_multiple_of(4)
        && ow % 4 == 0
        && (p.stride == 1 || (p.stride == 2 && h.is_multiple_of(2)));
    let quad_1x1 = one && dense && (h * w).is_multiple_of(4);
    let cout_pg = c_out / p.groups;
    let aligned = x_off.is_multiple_of(4);
    let octet_dense = dense
        && ((quad_1x1 && (h * w).is_multiple_of(8) && c_in.is_multiple_of(4) && x_off.is_multiple_of(8)) || three);
    let octet_grouped = p.groups > 1 && !depthwise && three && cout_pg.is_multiple_of(8);
    let staged_dw = depthwise && p.kh == p.kw && p.stride == 1 && (p.kh - 1) * p.dilation <= 18 && p.pad <= 18;
    let same_pad = p.pad * 2 == (p.kw - 1) * p.dilation && p.pad <= 12;
    let rules: [(&'static str, bool); 6] = [
        ("row_octet", gpu.has_int64() && aligned && (octet_dense || octet_grouped)),
        ("row_quad", aligned && dense && (quad_1x1 || three)),
        ("depthwise_row_quad", staged_dw && aligned && same_pad && w.is_multiple_of(4) && p.kw <= 8),
        ("depthwise", staged_dw),
        ("tiled", dense && (one || (p.kh == 3 && p.kw == 3 && (p.stride == 1 || p.stride == 2)))),
        ("general", true),
    ];
    rules.iter().find(|(n, ok)| *ok && names.contains(n)).map(|(n, _)| *n).unwrap()
}

fn cp(k: u32, stride: u32, pad: u32, dilation: u32, groups: u32, act: Act) -> ConvParams {
    ConvParams { kh: k, kw: k, stride, pad, dilation, groups, act }
}

// ---------- conv ----------

#[test]
fn conv3x3_stride1_odd_sizes_and_channels() {
    let g = gpu();
    conv_case(&g, 1, [5, 6], [7, 9], cp(3, 1, 1, 1, 1, Act::Silu), false);
    conv_case(&g, 2, [16, 32], [13, 5], cp(3, 1, 1, 1, 1, Act::Silu), true);
    conv_case(&g, 3, [3, 16], [1, 1], cp(3, 1, 1, 1, 1, Act::Silu), false); // 1x1 image
}

#[test]
fn conv3x3_stride2_odd_input() {
    let g = gpu();
    conv_case(&g, 4, [8, 16], [9, 11], cp(3, 2, 1, 1, 1, Act::Silu), false);
    conv_case(&g, 5, [3, 7], [15, 6], cp(3, 2, 1, 1, 1, Act::Silu), false);
    conv_case(&g, 6, [4, 4], [8, 8], cp(3, 2, 0, 1, 1, Act::None), false); // no padding
}

#[test]
fn tiled_kernels_over_several_strips_and_partial_blocks() {
    // more than one 256-pixel strip, c_out not a multiple of 8, odd sizes, stride 2 odd input
    let g = gpu();
    conv_case(&g, 100, [20, 12], [33, 35], cp(3, 2, 1, 1, 1, Act::Silu), false);
    conv_case(&g, 101, [9, 13], [21, 19], cp(3, 1, 1, 1, 1, Act::Silu), true);
    conv_case(&g, 102, [40, 13], [17, 19], cp(1, 1, 0, 1, 1, Act::Silu), true);
    conv_case(&g, 103, [3, 16], [31, 30], cp(3, 2, 1, 1, 1, Act::Silu), false); // the stem: 3 input channels
    conv_case(&g, 104, [8, 8], [12, 12], cp(3, 1, 0, 1, 1, Act::None), false); // 3x3 without padding
    conv_case(&g, 105, [6, 17], [25, 23], cp(3, 1, 1, 1, 1, Act::Silu), true); // 575 px: two 512-px strips
    conv_case(&g, 106, [7, 9], [24, 25], cp(1, 1, 0, 1, 1, Act::Silu), false); // 600 px
}

#[test]
fn row_quad_kernels_on_widths_of_multiples_of_4() {
    // conv_quad.wgsl: widths a multiple of 4 but not of the 8-pixel segment (a half segment at
    // the row end), odd heights, one-quad rows, c_out not a multiple of 8, residuals, the stem
    let g = gpu();
    conv_case(&g, 120, [5, 6], [7, 12], cp(3, 1, 1, 1, 1, Act::Silu), true); // 3 quads: 1.5 segments
    conv_case(&g, 121, [16, 13], [9, 8], cp(3, 1, 1, 1, 1, Act::Sigmoid), false);
    conv_case(&g, 122, [3, 16], [5, 4], cp(3, 1, 1, 1, 1, Act::None), true); // one quad per row
    conv_case(&g, 123, [3, 16], [10, 24], cp(3, 2, 1, 1, 1, Act::Silu), false); // stem: 24 -> 12 wide
    conv_case(&g, 124, [12, 20], [6, 8], cp(3, 2, 1, 1, 1, Act::Silu), true); // 8 -> 4 wide
    conv_case(&g, 125, [9, 4], [14, 40], cp(3, 2, 1, 1, 1, Act::Gelu), false); // 40 -> 20: 2.5 segments
    conv_case(&g, 126, [17, 12], [5, 12], cp(1, 1, 0, 1, 1, Act::Silu), true); // 15 quads: a half segment
    conv_case(&g, 127, [64, 4], [3, 4], cp(1, 1, 0, 1, 1, Act::None), false); // the rubber class conv: 4 channels
    conv_case(&g, 128, [7, 33], [2, 2], cp(1, 1, 0, 1, 1, Act::Silu), true); // one quad in all
    conv_case(&g, 129, [8, 8], [36, 36], cp(3, 1, 1, 1, 1, Act::Silu), true); // several workgroups
                                                                              // 8 or 5 quads per invocation (rows of 12 quads and more, of 5 and 10), partial last segments
    conv_case(&g, 130, [6, 9], [5, 52], cp(3, 1, 1, 1, 1, Act::Silu), true); // 13 quads: 1 + 5/8 segments
    conv_case(&g, 131, [5, 16], [9, 96], cp(3, 2, 1, 1, 1, Act::Silu), true); // 96 -> 48 wide: 12 quads
    conv_case(&g, 132, [3, 12], [7, 120], cp(3, 2, 1, 1, 1, Act::None), false); // 120 -> 60 wide: 15 quads
    conv_case(&g, 133, [16, 8], [3, 64], cp(3, 1, 1, 1, 1, Act::Silu), false); // exactly 2 segments
    conv_case(&g, 134, [7, 10], [6, 20], cp(3, 1, 1, 1, 1, Act::Silu), true); // 5 quads: one 5-quad segment
    conv_case(&g, 135, [5, 9], [5, 36], cp(3, 1, 1, 1, 1, Act::Silu), true); // 9 quads: 5 + 4 of 5
    conv_case(&g, 136, [4, 12], [6, 72], cp(3, 2, 1, 1, 1, Act::Silu), false); // 72 -> 36: 5 + 4 of 5
                                                                               // 16 channels per invocation (c_out a multiple of 16): several groups, residuals
    conv_case(&g, 137, [16, 32], [6, 40], cp(3, 1, 1, 1, 1, Act::Silu), true);
    conv_case(&g, 138, [8, 48], [7, 20], cp(1, 1, 0, 1, 1, Act::Silu), true);
    conv_case(&g, 139, [6, 32], [8, 80], cp(3, 2, 1, 1, 1, Act::Silu), true);
}

#[test]
fn row_quad_kernels_pick_the_segment_length_by_row_width() {
    // QN (output quads per invocation) splits rows with the fewest loads: 5 for the P5/P4 rows
    // at 640 (5 and 10 quads), 8 for long rows, 4 for 3-quad rows; 8 for every 1x1.
    let g = gpu();
    for (w, stride, k, want) in [
        (20u32, 1u32, 3u32, "conv3x3q5"),
        (40, 1, 3, "conv3x3q5"),
        (80, 1, 3, "conv3x3q8"),
        (12, 1, 3, "conv3x3q4"),
        (40, 2, 3, "conv3x3s2q5"),
        (320, 2, 3, "conv3x3s2q8"),
        (20, 1, 1, "conv1x1q8"),
    ] {
        let label = chosen_kernel(&g, 4, w, stride, k, 0, TABLES[1]);
        assert!(label.ends_with(want), "width {w} stride {stride} k {k}: {label} should end with {want}");
    }
}

/// The label of the dispatch `path` prepares for a k x k conv (pad k / 2) of a `c_in`-channel
/// 4 x `w` input at element offset `x_off` into 8 channels.
fn chosen_kernel(g: &Gpu, c_in: u32, w: u32, stride: u32, k: u32, x_off: u32, names: &[&str]) -> String {
    let p = cp(k, stride, k / 2, 1, 1, Act::Silu);
    let cw = ops::upload_conv(g, "m", &vec![0.0; 8 * c_in as usize * (k * k) as usize], &[0.0; 8], 8, c_in, p).unwrap();
    let x = Tensor::new(g.storage("x", ((c_in * 4 * w + x_off) * 4) as u64), x_off, [c_in, 4, w]);
    let (oh, ow) = p.out_size(4, w).unwrap();
    let y = Tensor::new(g.storage("y", (8 * oh * ow * 4) as u64), 0, [8, oh, ow]);
    let ds = ops::conv2d_with(g, "m", &x, &cw, None, &y, &ops::conv_kernels_named(names).unwrap()).unwrap();
    ds[0].label.clone()
}

#[test]
fn row_octet_kernels_pick_their_shapes_and_segment_lengths() {
    // conv_oct.wgsl where the device has 64-bit shader integers: every 3x3 on rows of whole
    // quads (QN 8, 5 or 4), 1x1 on planes of a multiple of 8 pixels and 4 channels at octet
    // offsets; the row-quad 1x1 elsewhere (odd channel counts, unaligned views).
    let g = gpu();
    for (c_in, w, stride, k, x_off, want) in [
        (4u32, 160u32, 1u32, 3u32, 0u32, "conv3x3o8"),
        (4, 80, 1, 3, 0, "conv3x3o5"),
        (4, 16, 1, 3, 0, "conv3x3o4"),
        (4, 40, 1, 3, 0, "conv3x3o5"),
        (4, 20, 1, 3, 0, "conv3x3o5"),
        (3, 12, 1, 3, 4, "conv3x3o4"),
        (4, 320, 2, 3, 0, "conv3x3s2o8"),
        (4, 80, 2, 3, 0, "conv3x3s2o5"),
        (4, 20, 1, 1, 0, "conv1x1o8"),
        (6, 20, 1, 1, 0, "conv1x1q8"),
        (4, 20, 1, 1, 4, "conv1x1q8"),
    ] {
        let auto = chosen_kernel(&g, c_in, w, stride, k, x_off, TABLES[0]);
        if g.has_int64() {
            assert!(
                auto.ends_with(want),
                "c_in {c_in} width {w} stride {stride} k {k} x_off {x_off}: {auto} should end with {want}"
            );
        } else {
            // without 64-bit integers (TAPVISION_NO_INT64=1) Auto is the row-quad choice
            assert_eq!(auto, chosen_kernel(&g, c_in, w, stride, k, x_off, TABLES[1]));
        }
    }
}

#[test]
fn row_octet_kernels_match_the_reference() {
    // conv_oct.wgsl (conv_case checks Auto, Quads, Tiled and General): 8 and 16 channels per
    // invocation, QN 8 with a partial last segment (12 quads), QN 4, stride 2, residuals,
    // every activation, 1x1 with c_in a multiple of 4 and partial last runs.
    let g = gpu();
    conv_case(&g, 140, [8, 16], [5, 48], cp(3, 1, 1, 1, 1, Act::Silu), true); // 12 quads: 1.5 segments
    conv_case(&g, 141, [12, 8], [4, 16], cp(3, 1, 1, 1, 1, Act::Sigmoid), false); // QN 4, CB 2
    conv_case(&g, 142, [6, 20], [7, 32], cp(3, 1, 1, 1, 1, Act::Gelu), true); // 20 channels: a partial group
    conv_case(&g, 143, [4, 32], [6, 64], cp(3, 2, 1, 1, 1, Act::Silu), true); // stride 2, 64 -> 32
    conv_case(&g, 144, [5, 12], [3, 96], cp(3, 2, 1, 1, 1, Act::None), false); // stride 2, 96 -> 48
    conv_case(&g, 145, [16, 32], [5, 8], cp(1, 1, 0, 1, 1, Act::Silu), true); // 40 pixels: 5 quads
    conv_case(&g, 146, [8, 12], [9, 24], cp(1, 1, 0, 1, 1, Act::Gelu), false); // 54 quads: partial run
    conv_case(&g, 147, [32, 16], [12, 16], cp(1, 1, 0, 1, 1, Act::None), true);
}

#[test]
fn row_octet_kernels_store_quads_into_views_off_the_octet_grid() {
    // An output (and residual) view whose offset is a multiple of 4 but not of 8 floats: the
    // octet kernel loads octets and stores quads (OUT8 false); nothing outside the view changes.
    let g = gpu();
    let mut rng = Rng::new(33);
    let (h, w) = (2u32, 4u32); // 8-pixel planes
    let plane = (h * w) as usize;
    let x = rng.vec(8 * plane, -1.0, 1.0);
    let p = cp(1, 1, 0, 1, 1, Act::Silu);
    let wt = rng.vec(6 * 8, -0.5, 0.5);
    let bias = rng.vec(6, -0.5, 0.5);
    let res = rng.vec(6 * plane + 4, -1.0, 1.0);
    let cw = ops::upload_conv(&g, "off", &wt, &bias, 6, 8, p).unwrap();
    let xt = Tensor::new(g.storage_init("x", &x), 0, [8, h, w]);
    let rt = Tensor::new(g.storage_init("r", &res), 4, [6, h, w]);
    let sentinel = 99.0f32;
    let ybuf = g.storage_init("y", &vec![sentinel; 6 * plane + 8]);
    let yt = Tensor::new(ybuf.clone(), 4, [6, h, w]);
    let ds = ops::conv2d(&g, "off", &xt, &cw, Some(&rt), &yt).unwrap();
    // 8 channels on an 8-pixel plane: octet loads where the device has 64-bit integers
    let want_kernel = if g.has_int64() { "conv1x1o" } else { "conv1x1q" };
    assert!(ds[0].label.contains(want_kernel), "{} should use {want_kernel}", ds[0].label);
    run(&g, &ds);
    let (want, _, _) = conv_ref(&x, 8, 2, 4, &wt, &bias, 6, p, Some(&res[4..]));
    let out = read(&g, &ybuf, 6 * plane + 8);
    assert_close("octet loads, quad stores", &out[4..4 + 6 * plane], &want, 1e-5);
    assert!(out[..4].iter().chain(&out[4 + 6 * plane..]).all(|&v| v == sentinel), "wrote outside the view");
}

#[test]
fn row_quad_kernels_read_and_write_slices_of_one_buffer() {
    // The C2f pattern on a quad-aligned plane: input, residual and output are slices of one
    // buffer; channels outside the output slice must not change.
    let g = gpu();
    let mut rng = Rng::new(32);
    let (h, w) = (6u32, 8u32);
    let plane = (h * w) as usize;
    let init = rng.vec(14 * plane, -1.0, 1.0);
    for (k, kernel) in [(3u32, "conv3x3q"), (1, "conv1x1q")] {
        let buf = g.storage_init("cat", &init);
        let all = Tensor::new(buf.clone(), 0, [14, h, w]);
        let p = cp(k, 1, k / 2, 1, 1, Act::Silu);
        let wt = rng.vec(5 * 4 * (k * k) as usize, -0.5, 0.5);
        let bias = rng.vec(5, -0.5, 0.5);
        let cw = ops::upload_conv(&g, "alias", &wt, &bias, 5, 4, p).unwrap();
        // 4 channels, 48-pixel planes: the row-octet twin where the device has 64-bit integers
        let kernel = if g.has_int64() { kernel.replace('q', "o") } else { kernel.to_string() };
        let ds =
            ops::conv2d(&g, "alias", &all.channels(0, 4), &cw, Some(&all.channels(4, 5)), &all.channels(9, 5)).unwrap();
        assert!(ds[0].label.contains(&kernel), "{} should use {kernel}", ds[0].label);
        run(&g, &ds);
        let (want, _, _) = conv_ref(&init[..4 * plane], 4, 6, 8, &wt, &bias, 5, p, Some(&init[4 * plane..9 * plane]));
        let out = read(&g, &buf, init.len());
        assert_close(&format!("aliased {kernel}"), &out[9 * plane..], &want, 1e-5);
        assert_eq!(&out[..9 * plane], &init[..9 * plane], "{kernel}: inputs changed");
    }
}

#[test]
fn depthwise_tiled_kernel_over_several_tiles() {
    // more than one 8x32 tile in each direction, partial edge tiles, both FocalNext shapes,
    // a 3x3 depthwise with SiLU, and a window larger than the image
    let g = gpu();
    conv_case(&g, 110, [5, 5], [19, 70], cp(7, 1, 3, 1, 5, Act::None), true);
    conv_case(&g, 111, [3, 3], [17, 33], cp(7, 1, 9, 3, 3, Act::None), true);
    conv_case(&g, 112, [4, 4], [9, 40], cp(3, 1, 1, 1, 4, Act::Silu), false);
    conv_case(&g, 113, [2, 2], [4, 5], cp(7, 1, 9, 3, 2, Act::None), false);
    // the row-quad depthwise kernel (widths a multiple of 4, "same" padding): both FocalNext
    // shapes, partial segments, an image narrower than the dilated halo, a 3x3 with SiLU
    conv_case(&g, 114, [6, 6], [12, 40], cp(7, 1, 3, 1, 6, Act::None), true);
    conv_case(&g, 115, [5, 5], [10, 52], cp(7, 1, 9, 3, 5, Act::None), true);
    conv_case(&g, 116, [3, 3], [7, 4], cp(7, 1, 9, 3, 3, Act::None), true);
    conv_case(&g, 117, [4, 4], [9, 20], cp(3, 1, 1, 1, 4, Act::Silu), false);
    conv_case(&g, 118, [9, 9], [5, 16], cp(7, 1, 3, 1, 9, Act::Gelu), true);
}

#[test]
fn conv1x1_and_rectangular_kernels() {
    let g = gpu();
    conv_case(&g, 7, [24, 12], [5, 7], cp(1, 1, 0, 1, 1, Act::Silu), true);
    conv_case(&g, 8, [33, 5], [6, 10], cp(1, 1, 0, 1, 1, Act::None), false);
    let p = ConvParams { kh: 1, kw: 3, stride: 1, pad: 1, dilation: 1, groups: 1, act: Act::Silu };
    conv_case(&g, 9, [4, 8], [5, 6], p, false);
    conv_case(&g, 10, [4, 8], [9, 9], cp(5, 3, 2, 1, 1, Act::Silu), false); // stride 3, k 5
}

#[test]
fn conv_depthwise_and_dilation3() {
    let g = gpu();
    // groups = channels, 7x7, the two FocalNext depthwise shapes (dilation 1 pad 3; dilation 3 pad 9)
    conv_case(&g, 11, [6, 6], [11, 13], cp(7, 1, 3, 1, 6, Act::None), true);
    conv_case(&g, 12, [6, 6], [11, 13], cp(7, 1, 9, 3, 6, Act::None), true);
    // dilation 3 on a dense conv, and a depthwise multiplier 2 (c_out = 2 c_in)
    conv_case(&g, 13, [4, 8], [10, 9], cp(3, 1, 3, 3, 1, Act::Silu), false);
    conv_case(&g, 14, [5, 10], [7, 7], cp(3, 2, 1, 1, 5, Act::Silu), false);
}

#[test]
fn conv_grouped_both_paths() {
    let g = gpu();
    conv_case(&g, 15, [8, 8], [7, 5], cp(3, 1, 1, 1, 2, Act::Silu), false); // 4 out channels per group: block path
    conv_case(&g, 16, [9, 6], [7, 5], cp(3, 1, 1, 1, 3, Act::Silu), true); // 2 per group: per-channel path
}

#[test]
fn grouped_3x3_on_the_row_octet_kernel() {
    // EMA's shared 3x3 is a grouped conv; with 64-bit integers the row-octet 3x3 runs it where
    // 8 or 16 output channels per group make whole channel blocks per invocation (CB 2 or 4),
    // at stride 1 and 2, with the input channels of each group read from their own offset
    let g = gpu();
    let octet = |k: &str| if g.has_int64() { k.to_string() } else { "conv3x3s".to_string() };
    // (seed, c_in, c_out, h, w, stride, groups, residual, kernel of the automatic path)
    let cases = [
        (140u64, 32u32, 32u32, 8u32, 12u32, 1u32, 4u32, false, octet("conv3x3o")), // 8 per group: CB 2
        (141, 64, 64, 10, 16, 1, 4, true, octet("conv3x3o")),                      // 16 per group: CB 4
        (142, 64, 64, 12, 16, 2, 2, false, octet("conv3x3s2o")),                   // 32 per group, stride 2
        (143, 16, 32, 6, 8, 1, 2, false, octet("conv3x3o")),                       // 8 in, 16 out per group
        (144, 32, 32, 8, 8, 1, 8, false, "conv3x3s".to_string()),                  // 4 per group: the general kernel
        (145, 32, 32, 7, 10, 1, 4, false, "conv3x3s".to_string()),                 // width off the quad grid
    ];
    for (seed, c_in, c_out, h, w, s, groups, res, kernel) in cases {
        let label = conv_case(&g, seed, [c_in, c_out], [h, w], cp(3, s, 1, 1, groups, Act::None), res);
        assert!(label.contains(&kernel), "{label} should use {kernel}");
    }
}

#[test]
fn conv_every_activation() {
    let g = gpu();
    for (i, act) in [Act::None, Act::Silu, Act::Sigmoid, Act::Gelu].into_iter().enumerate() {
        conv_case(&g, 20 + i as u64, [6, 5], [5, 6], cp(3, 1, 1, 1, 1, act), i % 2 == 0);
    }
}

#[test]
fn conv_reads_and_writes_channel_slices_only() {
    let g = gpu();
    let mut rng = Rng::new(30);
    let (h, w) = (6u32, 7u32);
    let plane = (h * w) as usize;
    // Input: channels 2..7 of a 10-channel buffer. Output: channels 3..9 of a 12-channel buffer
    // pre-filled with a sentinel. Residual: channels 1..7 of the input buffer.
    let src = rng.vec(10 * plane, -1.0, 1.0);
    let sentinel = 1234.5f32;
    let a = g.storage_init("a", &src);
    let bbuf = g.storage_init("b", &vec![sentinel; 12 * plane]);
    let p = cp(3, 1, 1, 1, 1, Act::Silu);
    let wt = rng.vec(6 * 5 * 9, -0.5, 0.5);
    let bias = rng.vec(6, -0.5, 0.5);
    let cw = ops::upload_conv(&g, "slice", &wt, &bias, 6, 5, p).unwrap();
    let x = Tensor::new(a.clone(), 0, [10, h, w]).channels(2, 5);
    let r = Tensor::new(a.clone(), 0, [10, h, w]).channels(1, 6);
    let y = Tensor::new(bbuf.clone(), 0, [12, h, w]).channels(3, 6);
    run(&g, &ops::conv2d(&g, "slice", &x, &cw, Some(&r), &y).unwrap());
    let (want, _, _) = conv_ref(&src[2 * plane..7 * plane], 5, 6, 7, &wt, &bias, 6, p, Some(&src[plane..7 * plane]));
    let out = read(&g, &bbuf, 12 * plane);
    assert_close("slice conv", &out[3 * plane..9 * plane], &want, 1e-5);
    assert!(out[..3 * plane].iter().chain(&out[9 * plane..]).all(|&v| v == sentinel), "wrote outside the slice");
    assert_eq!(read(&g, &a, src.len()), src, "input buffer changed");
}

#[test]
fn conv_with_input_output_and_residual_in_one_buffer() {
    // The C2f pattern: a bottleneck reads one slice of the concat buffer and writes another,
    // with its residual a third slice of the same buffer.
    let g = gpu();
    let mut rng = Rng::new(31);
    let (h, w) = (5u32, 9u32);
    let plane = (h * w) as usize;
    let init = rng.vec(12 * plane, -1.0, 1.0);
    let buf = g.storage_init("cat", &init);
    let all = Tensor::new(buf.clone(), 0, [12, h, w]);
    let p = cp(3, 1, 1, 1, 1, Act::Silu);
    let wt = rng.vec(4 * 4 * 9, -0.5, 0.5);
    let bias = rng.vec(4, -0.5, 0.5);
    let cw = ops::upload_conv(&g, "alias", &wt, &bias, 4, 4, p).unwrap();
    run(
        &g,
        &ops::conv2d(&g, "alias", &all.channels(0, 4), &cw, Some(&all.channels(4, 4)), &all.channels(8, 4)).unwrap(),
    );
    let (want, _, _) = conv_ref(&init[..4 * plane], 4, 5, 9, &wt, &bias, 4, p, Some(&init[4 * plane..8 * plane]));
    let out = read(&g, &buf, init.len());
    assert_close("aliased conv", &out[8 * plane..], &want, 1e-5);
    assert_eq!(&out[..8 * plane], &init[..8 * plane], "inputs changed");
}

#[test]
fn conv_shape_errors_name_the_op() {
    let g = gpu();
    let cw = ops::upload_conv(&g, "m.3", &[0.0; 4 * 2 * 9], &[0.0; 4], 4, 2, cp(3, 1, 1, 1, 1, Act::Silu)).unwrap();
    let x = Tensor::new(g.storage("x", 3 * 25 * 4), 0, [3, 5, 5]);
    let y = Tensor::new(g.storage("y", 4 * 25 * 4), 0, [4, 5, 5]);
    let e = ops::conv2d(&g, "m.3", &x, &cw, None, &y).err().expect("must fail");
    assert!(matches!(e, Error::Model(_)) && e.to_string().contains("m.3"), "{e}");
    let x = Tensor::new(g.storage("x", 2 * 25 * 4), 0, [2, 5, 5]);
    let y_bad = Tensor::new(g.storage("y", 4 * 16 * 4), 0, [4, 4, 4]);
    let e = ops::conv2d(&g, "m.3", &x, &cw, None, &y_bad).err().expect("must fail");
    assert!(e.to_string().contains("output"), "{e}");
    // a view past the end of its buffer
    let y_short = Tensor::new(g.storage("y", 4 * 25 * 4), 10, [4, 5, 5]);
    assert!(ops::conv2d(&g, "m.3", &x, &cw, None, &y_short).is_err());
    // wrong weight count, groups that do not divide
    assert!(ops::upload_conv(&g, "m.4", &[0.0; 5], &[0.0; 4], 4, 2, cp(3, 1, 1, 1, 1, Act::Silu)).is_err());
    assert!(ops::upload_conv(&g, "m.4", &[0.0; 36], &[0.0; 4], 4, 3, cp(3, 1, 1, 1, 2, Act::Silu)).is_err());
}

// ---------- transposed conv ----------

/// ConvTranspose2d k2 s2 into channels 1..=co of a (co + 2)-channel buffer, against the reference;
/// `kernel` is the entry point that must run with `kernels`.
fn convt_case(seed: u64, ci: usize, co: usize, h: usize, w: usize, kernel: &str) {
    convt_case_on(seed, ci, co, h, w, ops::CONVT_KERNELS, kernel);
}

/// [`convt_case`] for a shape the row-octet kernel takes: `convt2x2o` on the automatic path
/// where the device has 64-bit shader integers, and `convt2x2q` without the row-octet kernel.
fn convt_octet_case(seed: u64, ci: usize, co: usize, h: usize, w: usize) {
    let auto = if gpu().has_int64() { "convt2x2o" } else { "convt2x2q" };
    convt_case_on(seed, ci, co, h, w, ops::CONVT_KERNELS, auto);
    convt_case_on(seed, ci, co, h, w, &[&ops::ConvTRowQuad, &ops::ConvTPixel], "convt2x2q");
}

fn convt_case_on(seed: u64, ci: usize, co: usize, h: usize, w: usize, kernels: &[&dyn ops::ConvTKernel], kernel: &str) {
    let g = gpu();
    let mut rng = Rng::new(seed);
    let x = rng.vec(ci * h * w, -1.0, 1.0);
    let wt = rng.vec(ci * co * 4, -0.5, 0.5);
    let b = rng.vec(co, -0.5, 0.5);
    let (oh, ow) = (2 * h, 2 * w);
    let want = convt_ref(&x, ci, h, w, &wt, &b, co);
    let cw = ops::upload_convt2x2(&g, "proto.up", &wt, &b, ci as u32, co as u32).unwrap();
    let xt = Tensor::new(g.storage_init("x", &x), 0, [ci as u32, h as u32, w as u32]);
    let plane = oh * ow;
    let sentinel = -77.0f32;
    let ybuf = g.storage_init("y", &vec![sentinel; (co + 2) * plane]);
    let yt = Tensor::new(ybuf.clone(), 0, [co as u32 + 2, oh as u32, ow as u32]).channels(1, co as u32);
    let ds = ops::conv_transpose2x2_with(&g, "proto.up", &xt, &cw, &yt, kernels).unwrap();
    assert!(ds[0].label.ends_with(kernel), "{} should use {kernel}", ds[0].label);
    run(&g, &ds);
    let out = read(&g, &ybuf, (co + 2) * plane);
    assert_close(&format!("{kernel} {h}x{w}"), &out[plane..(1 + co) * plane], &want, 1e-5);
    assert!(out[..plane].iter().chain(&out[(1 + co) * plane..]).all(|&v| v == sentinel));
    let bad = Tensor::new(ybuf, 0, [co as u32, oh as u32, ow as u32 + 1]);
    assert!(ops::conv_transpose2x2(&g, "proto.up", &xt, &cw, &bad).is_err());
}

#[test]
fn convt2x2_matches_reference_into_a_slice() {
    convt_case(40, 5, 6, 3, 5, "convt2x2"); // width not a multiple of 4: the per-pixel kernel
    convt_case(41, 5, 6, 3, 8, "convt2x2q"); // 6 quads: 3 invocations
    convt_case(42, 9, 7, 5, 12, "convt2x2q"); // 15 quads: the last invocation has one
                                              // row-octet (64-bit integers) and row-quad kernels on the shapes both take
    convt_octet_case(43, 16, 8, 20, 20); // several workgroups, 50 runs of 8 quads
    convt_octet_case(44, 12, 6, 4, 12); // 12 quads: a partial run; 6 channels: a partial block
    convt_octet_case(45, 4, 5, 2, 4); // one run of 8 with 6 quads past the plane
    convt_octet_case(46, 32, 20, 10, 16); // 40 quads, 5 channel blocks
}

// ---------- pooling, upsample, copy ----------

#[test]
fn maxpool_sppf_and_strided() {
    let g = gpu();
    let mut rng = Rng::new(50);
    // (c, h, w, k, stride, pad, kernel): the per-element kernel, and the quad kernel for
    // "same" stride-1 pools on rows of whole quads (k up to 9, windows wider than the row)
    for &(c, h, w, k, s, pad, entry) in &[
        (3usize, 7usize, 9usize, 5usize, 1usize, 2usize, "maxpool5"),
        (2, 9, 6, 3, 2, 1, "maxpool3"),
        (2, 2, 3, 5, 1, 2, "maxpool5"),
        (3, 7, 12, 5, 1, 2, "maxpool5q"),
        (2, 5, 8, 3, 1, 1, "maxpool3q"),
        (2, 6, 4, 9, 1, 4, "maxpool9q"),
        (1, 3, 20, 7, 1, 3, "maxpool7q"),
        (2, 4, 8, 5, 1, 1, "maxpool5"),
    ] {
        // all-negative values: a padded cell treated as 0 instead of -inf would win
        let x = rng.vec(c * h * w, -3.0, -0.1);
        let (want, oh, ow) = maxpool_ref(&x, c, h, w, k, s, pad);
        let xt = Tensor::new(g.storage_init("x", &x), 0, [c as u32, h as u32, w as u32]);
        let yt = Tensor::new(g.storage("y", (want.len() * 4) as u64), 0, [c as u32, oh as u32, ow as u32]);
        let ds = ops::maxpool(&g, "sppf.m", &xt, k as u32, s as u32, pad as u32, &yt).unwrap();
        assert!(ds[0].label.ends_with(entry), "{} should use {entry}", ds[0].label);
        run(&g, &ds);
        assert_close(&format!("maxpool k{k} s{s} p{pad} on {h}x{w}"), &read(&g, &yt.buffer, want.len()), &want, 0.0);
    }
}

#[test]
fn sppf_chain_writes_concat_slices() {
    sppf_chain_case(51, 7, "maxpool5"); // per element
    sppf_chain_case(52, 8, "maxpool5q"); // rows of whole quads, slices at quad offsets
}

fn sppf_chain_case(seed: u64, w: usize, entry: &str) {
    // SPPF: a -> pool -> pool -> pool, each written into its slice of one concat buffer.
    let g = gpu();
    let mut rng = Rng::new(seed);
    let (c, h) = (3usize, 5usize);
    let plane = h * w;
    let a = rng.vec(c * plane, -2.0, 2.0);
    let mut init = a.clone();
    init.extend(vec![0.0; 3 * c * plane]);
    let buf = g.storage_init("cat", &init);
    let cat = Tensor::new(buf.clone(), 0, [4 * c as u32, h as u32, w as u32]);
    let mut ds = Vec::new();
    for i in 0..3u32 {
        ds.extend(
            ops::maxpool(
                &g,
                "sppf",
                &cat.channels(i * c as u32, c as u32),
                5,
                1,
                2,
                &cat.channels((i + 1) * c as u32, c as u32),
            )
            .unwrap(),
        );
    }
    assert!(ds.iter().all(|d| d.label.ends_with(entry)), "{} should use {entry}", ds[0].label);
    run(&g, &ds);
    let out = read(&g, &buf, init.len());
    let mut cur = a.clone();
    for i in 1..4 {
        let (want, _, _) = maxpool_ref(&cur, c, h, w, 5, 1, 2);
        assert_close(&format!("sppf pool {i}"), &out[i * c * plane..(i + 1) * c * plane], &want, 0.0);
        cur = want.iter().map(|&v| v as f32).collect();
    }
}

#[test]
fn upsample_nearest_and_copy_into_slices() {
    upsample_copy_case(60, 5, "upsample2x"); // per element
    upsample_copy_case(62, 8, "upsample2xq"); // rows of whole quads
    upsample_copy_case(63, 1028, "upsample2xq"); // 257 quads: two workgroups per row
}

fn upsample_copy_case(seed: u64, w: usize, entry: &str) {
    let g = gpu();
    let mut rng = Rng::new(seed);
    let (c, h) = (3usize, 3usize);
    let x = rng.vec(c * h * w, -1.0, 1.0);
    let xt = Tensor::new(g.storage_init("x", &x), 0, [c as u32, h as u32, w as u32]);
    let (oh, ow) = (2 * h, 2 * w);
    let plane = oh * ow;
    let sentinel = 9.0f32;
    let cat = g.storage_init("cat", &vec![sentinel; 7 * plane]);
    let catt = Tensor::new(cat.clone(), 0, [7, oh as u32, ow as u32]);
    let mut ds = ops::upsample_nearest(&g, "up", &xt, 2, &catt.channels(2, 3)).unwrap();
    assert!(ds[0].label.ends_with(entry), "{} should use {entry}", ds[0].label);
    // and a copy of those upsampled channels into channels 5..7 (2 of them: a sub-slice)
    ds.extend(ops::copy(&g, "cp", &catt.channels(3, 2), &catt.channels(5, 2)).unwrap());
    run(&g, &ds);
    let out = read(&g, &cat, 7 * plane);
    let mut want = vec![0f64; c * plane];
    for ch in 0..c {
        for yy in 0..oh {
            for xx in 0..ow {
                want[(ch * oh + yy) * ow + xx] = x[(ch * h + yy / 2) * w + xx / 2] as f64;
            }
        }
    }
    assert_close("upsample", &out[2 * plane..5 * plane], &want, 0.0);
    assert_close("copy", &out[5 * plane..7 * plane], &want[plane..], 0.0);
    assert!(out[..2 * plane].iter().all(|&v| v == sentinel));
    let e = ops::upsample_nearest(&g, "up", &xt, 2, &catt.channels(0, 2)).err().expect("must fail");
    assert!(e.to_string().contains("up"), "{e}");
    assert!(ops::copy(&g, "cp", &catt.channels(0, 2), &catt.channels(2, 3)).is_err());
}

// ---------- head decode ----------

#[test]
fn head_decode_two_levels_segment_and_detect() {
    let g = gpu();
    let mut rng = Rng::new(70);
    let reg = 16usize;
    for &nm in &[5usize, 0] {
        let nc = 3usize;
        let levels = [(6usize, 5usize, 8u32), (3, 3, 16)]; // odd sizes
        let a_total: usize = levels.iter().map(|(h, w, _)| h * w).sum();
        let rows = 4 + nc + nm;
        let obuf = g.storage("out0", (rows * a_total * 4) as u64);
        let out0 = Tensor::new(obuf.clone(), 0, [rows as u32, 1, a_total as u32]);
        let mut want = vec![0f64; rows * a_total];
        let mut ds = Vec::new();
        let mut a0 = 0usize;
        for &(h, w, s) in &levels {
            let plane = h * w;
            // logits spread over [-8, 8] so the softmax is far from uniform
            let bx = rng.vec(4 * reg * plane, -8.0, 8.0);
            let cl = rng.vec(nc * plane, -6.0, 6.0);
            let mc = rng.vec(nm * plane, -3.0, 3.0);
            head_ref(&mut want, a_total, a0, &bx, &cl, (nm > 0).then_some(&mc[..]), nc, nm, h, w, reg, s as f64);
            // the three branches as slices of one buffer, as a network would lay them out
            let mut all = bx.clone();
            all.extend(&cl);
            all.extend(&mc);
            let buf = g.storage_init("lvl", &all);
            let t = Tensor::new(buf, 0, [(4 * reg + nc + nm) as u32, h as u32, w as u32]);
            let mct = t.channels((4 * reg + nc) as u32, nm as u32);
            ds.extend(
                ops::head_decode(
                    &g,
                    "head",
                    &t.channels(0, 4 * reg as u32),
                    &t.channels(4 * reg as u32, nc as u32),
                    (nm > 0).then_some(&mct),
                    reg as u32,
                    s,
                    a0 as u32,
                    &out0,
                )
                .unwrap(),
            );
            a0 += plane;
        }
        run(&g, &ds);
        // boxes are in pixels (up to ~300 here): 1e-5 relative to max(1, |v|)
        assert_close(&format!("head decode nm={nm}"), &read(&g, &obuf, want.len()), &want, 1e-5);
    }
}

#[test]
fn head_decode_rejects_bad_shapes() {
    let g = gpu();
    let b = Tensor::new(g.storage("b", 60 * 4 * 4), 0, [60, 2, 2]);
    let c = Tensor::new(g.storage("c", 3 * 4 * 4), 0, [3, 2, 2]);
    let o = Tensor::new(g.storage("o", 7 * 4 * 4), 0, [7, 1, 4]);
    let e = ops::head_decode(&g, "m.22", &b, &c, None, 16, 8, 0, &o).err().expect("must fail");
    assert!(e.to_string().contains("m.22") && e.to_string().contains("box"), "{e}");
    let b = Tensor::new(g.storage("b", 64 * 4 * 4), 0, [64, 2, 2]);
    assert!(ops::head_decode(&g, "m.22", &b, &c, None, 16, 8, 1, &o).is_err(), "anchors past A");
    assert!(ops::head_decode(&g, "m.22", &b, &c, None, 16, 8, 0, &o).is_ok());
}

// ---------- CPU helpers ----------

#[test]
fn cpu_erf_is_accurate() {
    // reference values from the definition (tabulated to 16 digits)
    for &(x, e) in &[
        (0.5, 0.5204998778130465),
        (1.0, 0.8427007929497149),
        (2.0, 0.9953222650189527),
        (3.0, 0.9999779095030014),
        (-1.5, -0.9661051464753108),
    ] {
        assert!((ops::erf(x) - e).abs() < 1e-14, "erf({x}) = {} != {e}", ops::erf(x));
    }
}

// ---------- FocalNextBlock ----------

fn focal_case(g: &Gpu, seed: u64, c: usize, h: usize, w: usize, with_gamma: bool) {
    let mut rng = Rng::new(seed);
    let x = rng.vec(c * h * w, -1.0, 1.0);
    let v: Vec<Vec<f32>> = vec![
        rng.vec(c * 49, -0.2, 0.2),
        rng.vec(c, -0.3, 0.3),
        rng.vec(c * 49, -0.2, 0.2),
        rng.vec(c, -0.3, 0.3),
        rng.vec(c, 0.5, 1.5),
        rng.vec(c, -0.3, 0.3),
        rng.vec(4 * c * c, -0.5, 0.5),
        rng.vec(4 * c, -0.5, 0.5),
        rng.vec(4 * c * c, -0.3, 0.3),
        rng.vec(c, -0.3, 0.3),
        rng.vec(c, -1.0, 1.0),
    ];
    let t = ops::FocalTensors {
        c: c as u32,
        dw_w: &v[0],
        dw_b: &v[1],
        dw3_w: &v[2],
        dw3_b: &v[3],
        norm_w: &v[4],
        norm_b: &v[5],
        pw1_w: &v[6],
        pw1_b: &v[7],
        pw2_w: &v[8],
        pw2_b: &v[9],
        gamma: with_gamma.then_some(&v[10][..]),
    };
    let want = values(&focal_ref(&x, c, h, w, &t, &Rounding::EXACT));
    let fw = ops::upload_focal(g, "m.2.m.0", &t).unwrap();
    // input and output as slices of one concat buffer, as inside a CFB
    let plane = h * w;
    let mut init = vec![0f32; plane];
    init.extend(&x);
    init.extend(vec![0.5f32; c * plane + plane]);
    let buf = g.storage_init("cat", &init);
    let all = Tensor::new(buf.clone(), 0, [2 * c as u32 + 2, h as u32, w as u32]);
    let ds =
        ops::focal_next(g, "m.2.m.0", &all.channels(1, c as u32), &fw, &all.channels(1 + c as u32, c as u32)).unwrap();
    run(g, &ds);
    let out = read(g, &buf, init.len());
    assert_close(
        &format!("focal c={c} {h}x{w} gamma={with_gamma}"),
        &out[(1 + c) * plane..(1 + 2 * c) * plane],
        &want,
        1e-5,
    );
    assert!(out[(1 + 2 * c) * plane..].iter().all(|&v| v == 0.5), "wrote past the output slice");
    assert_eq!(&out[plane..(1 + c) * plane], &x[..], "input changed");
}

#[test]
fn focal_next_block_matches_reference() {
    let g = gpu();
    focal_case(&g, 80, 8, 7, 9, false);
    focal_case(&g, 81, 5, 11, 6, true); // c not a multiple of 4; image smaller than the dilated window
}

#[test]
fn focal_rejects_bad_tensors() {
    let g = gpu();
    let z = vec![0f32; 256];
    let t = ops::FocalTensors {
        c: 4,
        dw_w: &z[..4 * 49 - 1],
        dw_b: &z[..4],
        dw3_w: &z[..4],
        dw3_b: &z[..4],
        norm_w: &z[..4],
        norm_b: &z[..4],
        pw1_w: &z[..64],
        pw1_b: &z[..16],
        pw2_w: &z[..64],
        pw2_b: &z[..4],
        gamma: None,
    };
    let e = ops::upload_focal(&g, "m.4.m.1", &t).err().expect("must fail");
    assert!(e.to_string().contains("m.4.m.1"), "{e}");
}

// ---------- EMA ----------

fn ema_case(g: &Gpu, seed: u64, c: usize, cg: usize, h: usize, w: usize) {
    ema_case_at(g, seed, c, cg, h, w, 2);
}

/// An EMA case with the input at channel `x_ch` of a larger buffer; checks that the quad kernels
/// run where the rows are whole quads at quad offsets, the per-element ones elsewhere.
fn ema_case_at(g: &Gpu, seed: u64, c: usize, cg: usize, h: usize, w: usize, x_ch: usize) {
    let (x, v) = random_ema(&mut Rng::new(seed), c, cg, h, w, |v| v);
    let t = ema_tensors(c, &v);
    let want = values(&ema_ref(&x, c, h, w, &t, &Rounding::EXACT));
    let ew = ops::upload_ema(g, "m.21", &t).unwrap();
    assert_eq!((ew.groups as usize, ew.cg as usize), (c / cg, cg));
    // input as a slice at a non-zero offset, output as a slice of another buffer
    let plane = h * w;
    let mut init = vec![7f32; x_ch * plane];
    init.extend(&x);
    let xb = g.storage_init("x", &init);
    let xt = Tensor::new(xb, 0, [(c + x_ch) as u32, h as u32, w as u32]).channels(x_ch as u32, c as u32);
    let yb = g.storage_init("y", &vec![-5f32; (c + 1) * plane]);
    let yt = Tensor::new(yb.clone(), 0, [c as u32 + 1, h as u32, w as u32]).channels(0, c as u32);
    let ds = ops::ema(g, "m.21", &xt, &ew, &yt).unwrap();
    let quads = h.is_multiple_of(4) && w.is_multiple_of(4) && (x_ch * plane).is_multiple_of(4);
    let out = ds.iter().find(|d| d.label.contains("ema_out")).expect("an ema_out dispatch");
    assert_eq!(out.label.ends_with("_q"), quads, "{}: quad kernels only on rows of whole quads", out.label);
    run(g, &ds);
    let out = read(g, &yb, (c + 1) * plane);
    assert_close(&format!("ema c={c} cg={cg} {h}x{w}"), &out[..c * plane], &want, 1e-5);
    assert!(out[c * plane..].iter().all(|&v| v == -5.0), "wrote past the output slice");
}

#[test]
fn ema_matches_reference() {
    let g = gpu();
    ema_case(&g, 90, 16, 4, 7, 9); // G = 4 groups of 4 (block conv path)
    ema_case(&g, 91, 8, 8, 5, 11); // one group
    ema_case(&g, 92, 6, 2, 6, 5); // groups of 2 (per-channel conv path)
    ema_case(&g, 93, 4, 1, 3, 4); // Cg = 1: both softmaxes are 1
    ema_case(&g, 94, 8, 4, 40, 33); // long reductions (over 1000 pixels per channel)
                                    // the quad kernels: rows of whole quads at quad offsets
    ema_case(&g, 95, 16, 8, 8, 12); // 2 groups of 8 (the row-octet grouped 3x3 where it exists)
    ema_case(&g, 96, 32, 4, 40, 36); // long reductions, 8 groups of 4
    ema_case(&g, 97, 8, 2, 4, 4); // one quad per row
    ema_case(&g, 98, 4, 1, 12, 8); // Cg = 1
    ema_case_at(&g, 99, 8, 4, 5, 4, 1); // 5 rows: the gate rows are off the quad grid
}

#[test]
fn ema_rejects_bad_group_split() {
    let g = gpu();
    let z = vec![0f32; 64];
    let t = ops::EmaTensors {
        c: 10,
        gn_w: &z[..4],
        gn_b: &z[..4],
        conv1x1_w: &z[..16],
        conv1x1_b: &z[..4],
        conv3x3_w: &z[..36],
        conv3x3_b: &z[..4],
    };
    let e = ops::upload_ema(&g, "m.25", &t).err().expect("must fail");
    assert!(e.to_string().contains("m.25"), "{e}");
}

#[test]
fn upsample_and_maxpool_rows_wider_than_a_workgroup() {
    // output rows of 300 columns span two 256-wide workgroups of the (column, row, channel) grid
    let g = gpu();
    let mut rng = Rng::new(61);
    let (c, h, w) = (2usize, 3usize, 150usize);
    let x = rng.vec(c * h * w, -1.0, 1.0);
    let xt = Tensor::new(g.storage_init("x", &x), 0, [c as u32, h as u32, w as u32]);
    let yt = Tensor::new(g.storage("y", (c * 4 * h * w * 4) as u64), 0, [c as u32, 2 * h as u32, 2 * w as u32]);
    run(&g, &ops::upsample_nearest(&g, "up", &xt, 2, &yt).unwrap());
    let want: Vec<f64> = (0..c * 4 * h * w)
        .map(|i| {
            let (ch, yy, xx) = (i / (4 * h * w), (i / (2 * w)) % (2 * h), i % (2 * w));
            x[(ch * h + yy / 2) * w + xx / 2] as f64
        })
        .collect();
    assert_close("wide upsample", &read(&g, &yt.buffer, want.len()), &want, 0.0);
    // 302 columns: the per-element kernel's grid; 300: the quad kernel's flat grid
    for (w, entry) in [(302usize, "maxpool5"), (300, "maxpool5q")] {
        let wide = rng.vec(c * 4 * w, -2.0, 2.0);
        let (want, oh, ow) = maxpool_ref(&wide, c, 4, w, 5, 1, 2);
        let xt = Tensor::new(g.storage_init("x", &wide), 0, [c as u32, 4, w as u32]);
        let yt = Tensor::new(g.storage("y", (want.len() * 4) as u64), 0, [c as u32, oh as u32, ow as u32]);
        let ds = ops::maxpool(&g, "pool", &xt, 5, 1, 2, &yt).unwrap();
        assert!(ds[0].label.ends_with(entry), "{} should use {entry}", ds[0].label);
        run(&g, &ds);
        assert_close(&format!("wide maxpool {w}"), &read(&g, &yt.buffer, want.len()), &want, 0.0);
    }
}
