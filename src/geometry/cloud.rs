//! Point-cloud filters (docs/design.md §5 step 2): pass-through and voxel down-sampling on the GPU,
//! the radius outlier filter on a uniform grid or by brute force on the GPU.
//!
//! Semantics, chosen to match Open3D's tensor API and PCL (docs/reference-semantics.md §point-cloud-filters):
//! - pass-through keeps lo ≤ p ≤ hi on every axis, inclusive, in input order;
//! - voxel keys are world-anchored, key = floor(p / v); each occupied voxel gives the centroid
//!   of its points; output sorted by key (kx, then ky, then kz); sums are integer fixed point on
//!   the GPU, so the output does not depend on invocation order;
//! - the radius filter keeps a point with ≥ `min_others` *other* points at distance ≤ r
//!   (Open3D tensor `remove_radius_outliers(nb_points = min_others + 1, r)`, PCL `setMinNeighborsInRadius`).
use crate::error::{Error, Result};
use crate::gpu::{groups_1d, Gpu, Kernel};

/// One occupied voxel.
#[derive(Clone, Debug, PartialEq)]
pub struct Voxel {
    pub key: [i32; 3],
    pub count: u32,
    /// Mean of the voxel's points (f64: key·v plus the GPU's mean offset inside the voxel).
    pub centroid: [f64; 3],
}

pub(crate) use crate::gpu::shader_types::cloud::Params;

/// A cloud resident on the GPU: vec4 points, u32 flags, `n` points.
pub struct GpuCloud<'a> {
    pub points: &'a wgpu::Buffer,
    pub flags: &'a wgpu::Buffer,
    pub n: u32,
}

fn upload(gpu: &Gpu, pts: &[[f32; 3]]) -> (wgpu::Buffer, wgpu::Buffer) {
    let v4: Vec<[f32; 4]> = pts.iter().map(|p| [p[0], p[1], p[2], 1.0]).collect();
    (gpu.storage_init("cloud", &v4), gpu.storage_init("flags", &vec![0u32; pts.len().max(1)]))
}

/// Per-point keep flags (u32 0/1) of the inclusive box [lo, hi] for points whose flags carry
/// `need_bits`, left on the GPU.
pub fn pass_through_flags(
    gpu: &Gpu,
    cloud: &GpuCloud,
    need_bits: u32,
    lo: [f32; 3],
    hi: [f32; 3],
) -> Result<wgpu::Buffer> {
    let p = Params {
        n: cloud.n,
        need_bits,
        lo: [lo[0], lo[1], lo[2], 0.0],
        hi: [hi[0], hi[1], hi[2], 0.0],
        ..Default::default()
    };
    let keep = gpu.storage("keep", cloud.n as u64 * 4);
    let d = Kernel::new(gpu, "cloud", "passthrough")
        .uniform(&p)
        .bindings(&[(1, cloud.points), (2, cloud.flags), (3, &keep)])
        .groups(groups_1d(cloud.n, 256))
        .build()?;
    let mut enc = gpu.encoder();
    d.encode(&mut enc);
    gpu.submit_wait(enc)?;
    Ok(keep)
}

/// Indices (ascending) of the points inside the inclusive box [lo, hi].
pub fn pass_through(gpu: &Gpu, pts: &[[f32; 3]], lo: [f32; 3], hi: [f32; 3]) -> Result<Vec<usize>> {
    if pts.is_empty() {
        return Ok(Vec::new());
    }
    let (points, flags) = upload(gpu, pts);
    let cloud = GpuCloud { points: &points, flags: &flags, n: pts.len() as u32 };
    let keep = pass_through_flags(gpu, &cloud, 0, lo, hi)?;
    let k = gpu.read_u32(&keep, 0, pts.len())?;
    Ok(k.iter().enumerate().filter(|(_, &f)| f != 0).map(|(i, _)| i).collect())
}

/// Voxel down-sampling of all points (see the module notes).
pub fn voxel_down_sample(gpu: &Gpu, pts: &[[f32; 3]], voxel: f32) -> Result<Vec<Voxel>> {
    if pts.is_empty() {
        return Ok(Vec::new());
    }
    let (points, flags) = upload(gpu, pts);
    let cloud = GpuCloud { points: &points, flags: &flags, n: pts.len() as u32 };
    let keep = gpu.storage_init("keep", &vec![1u32; pts.len()]);
    voxel_down_sample_kept(gpu, &cloud, &keep, voxel)
}

/// Largest dense grid the voxel pass allocates (16 bytes per cell; lavapipe binds ≤ 128 MiB).
pub const MAX_VOXEL_CELLS: u64 = 8 << 20;

/// Voxel down-sampling of the points of `cloud` whose `keep` flag is set. Two submits: the key
/// bounds (to size the dense grid), then accumulate → scan → compact.
pub fn voxel_down_sample_kept(gpu: &Gpu, cloud: &GpuCloud, keep: &wgpu::Buffer, voxel: f32) -> Result<Vec<Voxel>> {
    if !(voxel > 0.0 && voxel.is_finite()) {
        return Err(Error::input(format!("voxel size must be positive, got {voxel}")));
    }
    let n = cloud.n;
    let mut p = Params { n, voxel, ..Default::default() };
    // 1. Key bounds.
    let bounds = gpu.storage_init("bounds", &[i32::MAX, i32::MAX, i32::MAX, i32::MIN, i32::MIN, i32::MIN]);
    let d = Kernel::new(gpu, "cloud", "voxel_bounds")
        .uniform(&p)
        .bindings(&[(1, cloud.points), (3, keep), (4, &bounds)])
        .groups(groups_1d(n, 256))
        .build()?;
    let mut enc = gpu.encoder();
    d.encode(&mut enc);
    gpu.submit_wait(enc)?;
    let b: Vec<i32> = gpu.read_u32(&bounds, 0, 6)?.into_iter().map(|v| v as i32).collect();
    if b[0] > b[3] {
        return Ok(Vec::new()); // nothing kept
    }
    let dims = [(b[3] - b[0]) as u64 + 1, (b[4] - b[1]) as u64 + 1, (b[5] - b[2]) as u64 + 1];
    let ncells = dims[0] * dims[1] * dims[2];
    if ncells > MAX_VOXEL_CELLS {
        return Err(Error::input(format!(
            "voxel grid of {}x{}x{} cells at {voxel} mm is too large (max {MAX_VOXEL_CELLS}): raise the voxel size or narrow the pass-through",
            dims[0], dims[1], dims[2]
        )));
    }
    let ncells = ncells as u32;
    let nblocks = ncells.div_ceil(256);
    p.nx = dims[0] as u32;
    p.ny = dims[1] as u32;
    p.nz = dims[2] as u32;
    p.key0 = [b[0], b[1], b[2], 0];
    p.nblocks = nblocks;
    let acc_u = gpu.uniform("voxel-acc", &p);
    let cells_p = Params { n: ncells, ..p };
    let cell_u = gpu.uniform("voxel-cells", &cells_p);
    let cells = gpu.storage("cells", ncells as u64 * 16);
    let local = gpu.storage("local-prefix", ncells as u64 * 4);
    let sums = gpu.storage("block-sums", (nblocks as u64 + 1) * 4);
    let out_keys = gpu.storage("voxel-keys", ncells.min(n) as u64 * 16);
    let out_mean = gpu.storage("voxel-mean", ncells.min(n) as u64 * 16);

    // The three passes over the cells share one uniform buffer.
    let cells_pass = |entry: &str, binds: &[(u32, &wgpu::Buffer)], groups: [u32; 3]| {
        Kernel::new(gpu, "cloud", entry).bind(0, &cell_u).bindings(binds).groups(groups).build()
    };
    let passes = [
        Kernel::new(gpu, "cloud", "voxel_accumulate")
            .bindings(&[(0, &acc_u), (1, cloud.points), (3, keep), (5, &cells)])
            .groups(groups_1d(n, 256))
            .build()?,
        cells_pass("scan_blocks", &[(5, &cells), (6, &local), (7, &sums)], groups_1d(ncells, 256))?,
        cells_pass("scan_sums", &[(7, &sums)], [1, 1, 1])?,
        cells_pass(
            "compact",
            &[(5, &cells), (6, &local), (7, &sums), (8, &out_keys), (9, &out_mean)],
            groups_1d(ncells, 256),
        )?,
    ];
    let mut enc = gpu.encoder();
    enc.clear_buffer(&cells, 0, None);
    for d in &passes {
        d.encode(&mut enc);
    }
    gpu.submit_wait(enc)?;
    let total = gpu.read_u32(&sums, nblocks as u64, 1)?[0] as usize;
    if total == 0 {
        return Ok(Vec::new());
    }
    let keys = gpu.read_u32(&out_keys, 0, total * 4)?;
    let mean = gpu.read_u32(&out_mean, 0, total * 4)?;
    Ok(voxels_from(&keys, &mean, voxel))
}

/// Voxels from the GPU's output words: per voxel (kx, ky, kz, count) and the f32 bits of the
/// mean offset inside the voxel (x, y, z, unused).
pub(crate) fn voxels_from(keys: &[u32], mean: &[u32], voxel: f32) -> Vec<Voxel> {
    let v = voxel as f64;
    let off = |w: u32| f32::from_bits(w) as f64;
    keys.chunks_exact(4)
        .zip(mean.chunks_exact(4))
        .map(|(k, m)| {
            let key = [k[0] as i32, k[1] as i32, k[2] as i32];
            Voxel {
                key,
                count: k[3],
                centroid: [key[0] as f64 * v + off(m[0]), key[1] as f64 * v + off(m[1]), key[2] as f64 * v + off(m[2])],
            }
        })
        .collect()
}

/// Radius outlier filter on a uniform grid (f64, inclusive radius): indices (ascending) of the
/// points with ≥ `min_others` other points within `radius` (Open3D's `remove_radius_outliers`
/// with nb_points = min_others + 1).
/// Cells are a little wider than the radius, so every neighbour of a point lies in the 3×3×3
/// cells around its own; the points are sorted by cell, so the cells of one (x, y) column are
/// contiguous and each cell finds its 9 neighbouring column ranges once, by binary search, for
/// all its points. A point stops counting at `min_others` (the answer only needs that many).
pub fn radius_filter(pts: &[[f64; 3]], radius: f64, min_others: usize) -> Vec<usize> {
    use rayon::prelude::*;
    if pts.is_empty() || min_others == 0 {
        return (0..pts.len()).collect();
    }
    if !(radius >= 0.0 && radius.is_finite()) {
        return Vec::new();
    }
    // Any cell at least as wide as the radius works (a radius of 0 still counts duplicates).
    let inv = 1.0 / if radius > 0.0 { radius * (1.0 + 1e-9) } else { 1.0 };
    let cell = |p: &[f64; 3]| -> [i64; 3] { [0, 1, 2].map(|k| (p[k] * inv).floor() as i64) };
    let mut order: Vec<([i64; 3], u32)> = pts.iter().enumerate().map(|(i, p)| (cell(p), i as u32)).collect();
    order.sort_unstable();
    // Runs of one cell: (cell, start, end) into `order`.
    let mut cells: Vec<([i64; 3], usize, usize)> = Vec::new();
    for (k, (c, _)) in order.iter().enumerate() {
        match cells.last_mut() {
            Some(last) if last.0 == *c => last.2 = k + 1,
            _ => cells.push((*c, k, k + 1)),
        }
    }
    let r2 = radius * radius;
    let mut kept: Vec<usize> = cells
        .par_iter()
        .flat_map_iter(|&(c, start, end)| {
            // The points of the cells (c.x+dx, c.y+dy, c.z-1..=c.z+1): one contiguous range each.
            // The point's own column first, then the edge neighbours, then the corners: most
            // points reach `min_others` inside their own column and stop scanning there.
            const COLUMNS: [(i64, i64); 9] =
                [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)];
            let mut ranges = [(0usize, 0usize); 9];
            let mut n = 0;
            for (dx, dy) in COLUMNS {
                let (x, y) = (c[0] + dx, c[1] + dy);
                let lo = order.partition_point(|(q, _)| (q[0], q[1], q[2]) < (x, y, c[2] - 1));
                let hi = order.partition_point(|(q, _)| (q[0], q[1], q[2]) <= (x, y, c[2] + 1));
                if lo < hi {
                    ranges[n] = (lo, hi);
                    n += 1;
                }
            }
            let (order, ranges) = (&order, ranges);
            (start..end).filter_map(move |k| {
                let i = order[k].1 as usize;
                let p = pts[i];
                let mut others = 0;
                'scan: for &(lo, hi) in &ranges[..n] {
                    for &(_, j) in &order[lo..hi] {
                        let q = pts[j as usize];
                        let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
                        if j as usize != i && dx * dx + dy * dy + dz * dz <= r2 {
                            others += 1;
                            if others >= min_others {
                                break 'scan;
                            }
                        }
                    }
                }
                (others >= min_others).then_some(i)
            })
        })
        .collect();
    kept.sort_unstable();
    kept
}

/// The same filter by brute force on the GPU (O(n²), f32 relative to the cloud's first point).
pub fn radius_filter_gpu(gpu: &Gpu, pts: &[[f64; 3]], radius: f64, min_others: usize) -> Result<Vec<usize>> {
    if pts.is_empty() {
        return Ok(Vec::new());
    }
    let o = pts[0];
    let local: Vec<[f32; 4]> =
        pts.iter().map(|p| [(p[0] - o[0]) as f32, (p[1] - o[1]) as f32, (p[2] - o[2]) as f32, 1.0]).collect();
    let n = pts.len() as u32;
    let points = gpu.storage_init("radius-points", &local);
    let keep = gpu.storage("radius-keep", n as u64 * 4);
    let p = Params { n, need_bits: min_others as u32, radius2: (radius * radius) as f32, ..Default::default() };
    let d = Kernel::new(gpu, "cloud", "radius_count")
        .uniform(&p)
        .bindings(&[(1, &points), (3, &keep)])
        .groups(groups_1d(n, 256))
        .build()?;
    let mut enc = gpu.encoder();
    d.encode(&mut enc);
    gpu.submit_wait(enc)?;
    let k = gpu.read_u32(&keep, 0, pts.len())?;
    Ok(k.iter().enumerate().filter(|(_, &f)| f != 0).map(|(i, _)| i).collect())
}
