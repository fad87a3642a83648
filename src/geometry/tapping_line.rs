//! The new tapping line (docs/design.md §5 step 4), the paper's method in image space, then lifted to
//! 3D: A and B from the start/end boxes, the tapped area's lower boundary every `step` px from
//! A to B, cubic Q, edge lines C1C2 and D1D2, centre line E1E2 (Eq. 6), QN = Q moved by m1
//! along E1E2 (Eq. 7), QN lifted to 3D, cubic space curve TN, cut points every `cut_mm` mm.
//!
//! Pixel convention: integer indices are pixel centres (docs/design.md §5). A mask's boundary lies
//! between the last set and the first clear pixel centre, so a lower boundary found at row y
//! is at y + 0.5 (and a right edge at x + 0.5, a left edge at x − 0.5).
use super::camera::Rig;
use super::depth::DepthImage;
use super::fit::Poly;
use super::registration::DepthInColor;
use super::skeleton::{norm, sub};
use crate::detect::Mask;

/// The current line in the image and the paper's construction points.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CurrentLine {
    pub a: [f64; 2],
    pub b: [f64; 2],
    /// Key points of Q, from A to B: A, the lower boundary, B.
    pub key_points: Vec<[f64; 2]>,
    /// The lower boundary in the open columns, from A to B, with A or B only where the mask gave
    /// them (no mark): what [`LineSource::Surface`](super::LineSource) fits.
    #[serde(skip)]
    pub open_boundary: Vec<[f64; 2]>,
    /// The weight of each `open_boundary` point in the fit: 1 for a mask alone, less between
    /// the vertices of a label's outline ([`super::outline::lower_boundary_weights`]).
    #[serde(skip)]
    pub open_weights: Vec<f64>,
    pub c1: [f64; 2],
    pub c2: [f64; 2],
    pub d1: [f64; 2],
    pub d2: [f64; 2],
    pub e1: [f64; 2],
    pub e2: [f64; 2],
    #[serde(skip)]
    pub q: Poly,
    /// Column ranges [x_lo, x_hi] (pixel centres) under the detected start and end areas,
    /// where the marks hide the tapped area's lower boundary.
    #[serde(skip)]
    pub hidden: Vec<[f64; 2]>,
    /// Where A and B came from: "start_area" / "end_area" (the box centres) or
    /// "tapped_area_mask" (see [`current_line_ends`]).
    pub a_source: &'static str,
    pub b_source: &'static str,
}

/// What the detector found at the two ends of the cut.
#[derive(Clone, Copy, Debug, Default)]
pub struct Ends<'a> {
    /// Start-area box [x1, y1, x2, y2] (pixel edges), None when not detected.
    pub start: Option<[f32; 4]>,
    /// End-area box, None when not detected.
    pub end: Option<[f32; 4]>,
    /// The start and end areas' masks, when known: where the tapped area runs on into a mark
    /// (a label outlining the panel under it), its lower boundary there is still the cut.
    pub masks: [Option<&'a Mask>; 2],
}

/// Rows the tapped area must run on into a mark's mask for its lower boundary there to count as
/// the cut: more than the pixel or two by which two masks along one edge overlap.
const OVERLAP_ROWS: u32 = 3;

fn lowest_in_column(m: &Mask, x: i64) -> Option<f64> {
    if x < 0 || x >= m.width as i64 {
        return None;
    }
    (0..m.height).rev().find(|&y| m.get(x as u32, y)).map(|y| y as f64 + 0.5)
}

/// The lowest set pixel + 0.5 of every column in `x0..=x1` that has one.
fn lower_boundary(m: &Mask, x0: i64, x1: i64) -> Vec<(i64, f64)> {
    (x0..=x1).filter_map(|x| lowest_in_column(m, x).map(|y| (x, y))).collect()
}

/// Whether the tapped area's lowest pixel in column `x` lies [`OVERLAP_ROWS`] or more below the
/// top of `mark` there.
fn runs_into(tapped: &Mask, mark: &Mask, x: u32) -> bool {
    let low = (0..tapped.height).rev().find(|&y| tapped.get(x, y));
    let top = (0..mark.height).find(|&y| mark.get(x, y));
    matches!((low, top), (Some(l), Some(t)) if l >= t + OVERLAP_ROWS)
}

/// Column ranges [x_lo, x_hi] (pixel centres) under the detected marks where a mark hides the
/// tapped area's lower boundary: the mark's box, less the columns where the tapped area runs on
/// into the mark's mask.
fn hidden_columns(tapped: &Mask, ends: Ends) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    for (b, mark) in [(ends.start, ends.masks[0]), (ends.end, ends.masks[1])] {
        let Some(b) = b else { continue };
        let mut last: Option<u32> = None;
        for x in (b[0].max(0.0) as u32)..(b[2].max(0.0) as u32) {
            if mark.is_some_and(|m| runs_into(tapped, m, x)) {
                continue;
            }
            match out.last_mut() {
                Some(r) if last == Some(x.wrapping_sub(1)) => r[1] = x as f64,
                _ => out.push([x as f64, x as f64]),
            }
            last = Some(x);
        }
    }
    out
}

fn is_hidden(hidden: &[[f64; 2]], x: f64) -> bool {
    hidden.iter().any(|h| x >= h[0] && x <= h[1])
}

fn row_extent(m: &Mask, y: i64) -> Option<(f64, f64)> {
    if y < 0 || y >= m.height as i64 {
        return None;
    }
    let y = y as u32;
    let first = (0..m.width).find(|&x| m.get(x, y))?;
    let last = (0..m.width).rev().find(|&x| m.get(x, y))?;
    Some((first as f64 - 0.5, last as f64 + 0.5))
}

/// The current tapping line Q from the tapped-area mask and the start/end area boxes
/// ([x1, y1, x2, y2], pixel edges). `Err(reason)` when it cannot be found.
pub fn current_line(
    tapped: &Mask,
    start_box: [f32; 4],
    end_box: [f32; 4],
    step_px: u32,
) -> Result<CurrentLine, String> {
    current_line_ends(tapped, Ends { start: Some(start_box), end: Some(end_box), masks: [None, None] }, step_px)
}

/// [`current_line`] where either mark may be missing: a missing end of the cut is taken from
/// the tapped-area mask's lower boundary (A: the panel's lowest point; B: where the boundary,
/// followed leftwards, leaves the cut) and reported in `a_source` / `b_source`.
pub fn current_line_ends(tapped: &Mask, ends: Ends, step_px: u32) -> Result<CurrentLine, String> {
    let bbox = tapped.bbox().ok_or("the tapped-area mask is empty")?;
    // First and last set columns, moved 2 px inward: the extreme columns of a mask hold the
    // corner where the side edge meets the cut, whose lowest pixel is not on the cut.
    let (mx0, mx1) = (bbox[0] as i64 + 2, bbox[2] as i64 - 3);
    if mx1 <= mx0 {
        return Err("the tapped-area mask is too narrow".into());
    }
    // A mark's centre in pixel-centre coordinates, and its column.
    let anchor = |b: [f32; 4]| [(b[0] + b[2]) as f64 / 2.0 - 0.5, (b[1] + b[3]) as f64 / 2.0 - 0.5];
    let centre = |b: [f32; 4]| anchor(b)[0].round() as i64;
    // The lower boundary over the mask's columns, needed only to place a missing end.
    let profile =
        if ends.start.is_none() || ends.end.is_none() { lower_boundary(tapped, mx0, mx1) } else { Vec::new() };
    // Without a start area, A is the panel's lowest point (the cut descends to A), rightmost
    // among equals: the extreme right column can be the top corner of a slanted right edge.
    let lowest_column = || {
        profile
            .iter()
            .fold(None, |best: Option<(i64, f64)>, &(x, y)| match best {
                Some((_, by)) if y < by => best,
                _ => Some((x, y)),
            })
            .map_or(mx1, |(x, _)| x)
    };
    let xa = ends.start.map_or_else(lowest_column, centre).clamp(mx0, mx1);
    // Without an end area, B is where the lower boundary, followed leftwards, leaves the cut:
    // a quadratic fitted to the middle 60 % of the columns, and the first column more than
    // 3 px off it (the left edge rising from B) ends the cut. mx0 when it never leaves.
    let cut_left_end = || {
        let cols = &profile;
        let n = cols.len();
        if n < 10 {
            return mx0;
        }
        let mid = &cols[n / 5..n - n / 5];
        let xs: Vec<f64> = mid.iter().map(|c| c.0 as f64).collect();
        let ys: Vec<f64> = mid.iter().map(|c| c.1).collect();
        let Some(fit) = Poly::fit(&xs, &ys, 2) else { return mx0 };
        let mut b = mid[0].0;
        for &(x, y) in cols[..n / 5].iter().rev() {
            if (y - fit.eval(x as f64)).abs() > 3.0 {
                break;
            }
            b = x;
        }
        b
    };
    let xb = ends.end.map_or_else(cut_left_end, centre).clamp(mx0, mx1);
    if xa <= xb {
        return Err(format!(
            "start area (x {xa}) is not to the right of the end area (x {xb}): the paper's layout has A right of B"
        ));
    }
    // A and B themselves: the centres of the start and end areas (pixel-centre coordinates),
    // where the current cut begins and ends. They are key points of Q, and the mask columns
    // under the two areas are not: the marks hide the panel's corners there, so the tapped
    // area's lowest pixel in those columns is the top of the mark, 5-8 px above the cut (on 50
    // synthetic frames with ground-truth masks that lifted the first cut points by up to 25 mm
    // and failed 2 of them; with A and B as key points all 50 succeed). Without a mark, the
    // end comes from the mask itself.
    let column = |x: i64| lowest_in_column(tapped, x).map(|y| [x as f64, y]);
    let anchor_a = match ends.start {
        Some(b) => anchor(b),
        None => column(xa).ok_or("no tapped-area pixels at the start end")?,
    };
    let anchor_b = match ends.end {
        Some(b) => anchor(b),
        None => column(xb).ok_or("no tapped-area pixels at the end end")?,
    };
    let hidden = hidden_columns(tapped, ends);
    let step = step_px.max(1) as i64;
    let count = 1 + (xa - xb + step - 1) / step;
    let all: Vec<i64> = (0..count).map(|k| (xa - k * step).max(xb)).collect();
    let open: Vec<[f64; 2]> =
        all.iter().filter(|&&x| !is_hidden(&hidden, x as f64)).filter_map(|&x| column(x)).collect();
    // Marks wider than the panel (a bad detection) leave no open columns: use them all then.
    let boundary_keys = if open.len() >= 2 { open } else { all.iter().filter_map(|&x| column(x)).collect() };
    let mut key_points = Vec::with_capacity(boundary_keys.len() + 2);
    key_points.push(anchor_a);
    key_points.extend(boundary_keys.iter().copied());
    key_points.push(anchor_b);
    // The boundary as the mask shows it, for a line that is not tied to the marks' centres: the
    // key points less the marks' centres (a mask end of the cut is a boundary point).
    let mut open_boundary = boundary_keys;
    if ends.start.is_none() {
        open_boundary.insert(0, anchor_a);
    }
    if ends.end.is_none() {
        open_boundary.push(anchor_b);
    }
    if key_points.len() < 4 {
        return Err(format!("only {} tapping-line key points (need 4 for a cubic)", key_points.len()));
    }
    // Cubic Q, trimmed: drop the worst mask key point while it is more than 1.5 px off the fit
    // (corner pixels, mask spurs; a clean boundary is within its ±0.5 px quantisation). The
    // anchors A and B are never dropped.
    let mut used = key_points.clone();
    let q = loop {
        let xs: Vec<f64> = used.iter().map(|p| p[0]).collect();
        let ys: Vec<f64> = used.iter().map(|p| p[1]).collect();
        let q = Poly::fit(&xs, &ys, 3).ok_or("cubic fit of the tapping line failed")?;
        let last = used.len() - 1;
        let (worst, err) = used
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != 0 && i != last)
            .map(|(i, p)| (i, (q.eval(p[0]) - p[1]).abs()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        if err <= 1.5 || used.len() <= 5 {
            break q;
        }
        used.remove(worst);
    };
    let a = [anchor_a[0], q.eval(anchor_a[0])];
    let b = [anchor_b[0], q.eval(anchor_b[0])];
    // The edge lines are measured where the mask is: from its lower boundary at the
    // mask-limited ends (Q itself bends to the anchors there).
    let edge_end = |x: i64| [x as f64, lowest_in_column(tapped, x).unwrap_or_else(|| q.eval(x as f64))];
    let (ea, eb) = (edge_end(xa), edge_end(xb));
    // Rows of A and B: the mask row holding the boundary (y − 0.5), then 2 and 15 rows up.
    let row_a = (ea[1] - 0.5).round() as i64;
    let row_b = (eb[1] - 0.5).round() as i64;
    let right = |row: i64| row_extent(tapped, row).map(|(_, r)| [r, row as f64]);
    let left = |row: i64| row_extent(tapped, row).map(|(l, _)| [l, row as f64]);
    let c1 = right(row_a - 2).ok_or("no tapped area 2 rows above A (right edge C1)")?;
    let c2 = right(row_a - 15).ok_or("no tapped area 15 rows above A (right edge C2)")?;
    let d1 = left(row_b - 2).ok_or("no tapped area 2 rows above B (left edge D1)")?;
    let d2 = left(row_b - 15).ok_or("no tapped area 15 rows above B (left edge D2)")?;
    let mid = |d: [f64; 2], c: [f64; 2]| [d[0] + (c[0] - d[0]) / 2.0, d[1] + (c[1] - d[1]) / 2.0];
    let e1 = mid(d1, c1);
    let e2 = mid(d2, c2);
    let a_source = if ends.start.is_some() { "start_area" } else { "tapped_area_mask" };
    let b_source = if ends.end.is_some() { "end_area" } else { "tapped_area_mask" };
    let open_weights = vec![1.0; open_boundary.len()];
    Ok(CurrentLine {
        a,
        b,
        key_points,
        open_boundary,
        open_weights,
        c1,
        c2,
        d1,
        d2,
        e1,
        e2,
        q,
        hidden,
        a_source,
        b_source,
    })
}

impl CurrentLine {
    /// Unit direction along the centre line, downwards (from E2 to E1).
    pub fn down(&self) -> [f64; 2] {
        let d = [self.e1[0] - self.e2[0], self.e1[1] - self.e2[1]];
        let n = d[0].hypot(d[1]);
        if n > 0.0 && d[1] > 0.0 {
            [d[0] / n, d[1] / n]
        } else {
            [0.0, 1.0] // degenerate edges: straight down the image
        }
    }

    /// Q sampled every `step` px from A to B.
    pub fn sample(&self, step: f64) -> Vec<[f64; 2]> {
        let n = ((self.a[0] - self.b[0]) / step).ceil().max(1.0) as usize;
        (0..=n)
            .map(|k| {
                let x = (self.a[0] - k as f64 * step).max(self.b[0]);
                [x, self.q.eval(x)]
            })
            .collect()
    }

    /// The mask's lower boundary itself (lowest set pixel + 0.5) every `step` px from A to B,
    /// skipping columns without mask pixels and those under the start and end areas, with A
    /// and B (on Q) as its ends.
    pub fn boundary(&self, mask: &Mask, step: f64) -> Vec<[f64; 2]> {
        let n = ((self.a[0] - self.b[0]) / step).ceil().max(1.0) as usize;
        let mut out = vec![self.a];
        out.extend((0..=n).filter_map(|k| {
            let x = (self.a[0] - k as f64 * step).max(self.b[0]).round();
            if is_hidden(&self.hidden, x) {
                return None;
            }
            lowest_in_column(mask, x as i64).map(|y| [x, y])
        }));
        out.push(self.b);
        out
    }

    /// QN = Q moved by `m1` pixels along E1E2 (Eq. 7), sampled every `step` px of Q.
    pub fn shifted(&self, m1: f64, step: f64) -> Vec<[f64; 2]> {
        let d = self.down();
        self.sample(step).into_iter().map(|p| [p[0] + m1 * d[0], p[1] + m1 * d[1]]).collect()
    }
}

fn depth_bilinear(depth: &DepthImage, unit_mm: f64, u: f64, v: f64) -> Option<f64> {
    let (u0, v0) = (u.floor(), v.floor());
    if u0 < 0.0 || v0 < 0.0 || u0 + 1.0 >= depth.width as f64 || v0 + 1.0 >= depth.height as f64 {
        return None;
    }
    let (iu, iv) = (u0 as u32, v0 as u32);
    let z = [depth.get(iu, iv), depth.get(iu + 1, iv), depth.get(iu, iv + 1), depth.get(iu + 1, iv + 1)];
    if z.contains(&0) {
        return None;
    }
    let zf = z.map(|v| v as f64 * unit_mm);
    let (lo, hi) = zf.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
    if hi - lo > 30.0 {
        return None; // a depth edge: do not blend across it
    }
    let (fu, fv) = (u - u0, v - v0);
    Some((zf[0] * (1.0 - fu) + zf[1] * fu) * (1.0 - fv) + (zf[2] * (1.0 - fu) + zf[3] * fu) * fv)
}

/// Lift a colour pixel to the depth frame: start from the depth-in-colour map (z-buffered
/// splat), then move along the colour ray until it meets the bilinearly interpolated depth
/// surface (a few fixed-point steps), which removes the splat's footprint error.
pub fn lift(rig: &Rig, zmap: &DepthInColor, depth: &DepthImage, u: f64, v: f64) -> Option<[f64; 3]> {
    let z0 = zmap.nearest(u, v, 3)? as f64;
    let ray = rig.color.unproject(u, v, 1.0);
    let r = &rig.depth_to_color.rotation;
    let t = &rig.depth_to_color.translation_mm;
    // p_d = Rᵀ (s·ray − t)
    let to_depth = |s: f64| -> [f64; 3] {
        let q = [s * ray[0] - t[0], s * ray[1] - t[1], s * ray[2] - t[2]];
        [
            r[0] * q[0] + r[3] * q[1] + r[6] * q[2],
            r[1] * q[0] + r[4] * q[1] + r[7] * q[2],
            r[2] * q[0] + r[5] * q[1] + r[8] * q[2],
        ]
    };
    let k = to_depth(1.0)[2] - to_depth(0.0)[2]; // d(p_d.z)/ds
    let m = -to_depth(0.0)[2];
    let mut s = z0;
    if k.abs() < 1e-9 {
        return Some(to_depth(s));
    }
    for _ in 0..6 {
        let p = to_depth(s);
        let Some(uv) = rig.depth.pinhole.project(p) else { break };
        let Some(d) = depth_bilinear(depth, rig.depth.depth_unit_mm, uv[0], uv[1]) else { break };
        let ns = (d + m) / k;
        if (ns - z0).abs() > 50.0 {
            break; // wandered off the splat's surface: keep the last estimate
        }
        let done = (ns - s).abs() < 1e-4;
        s = ns;
        if done {
            break;
        }
    }
    Some(to_depth(s))
}

/// A cubic space curve through ordered 3D points: x, y, z as cubics of the chord-length
/// parameter (the paper's TN).
#[derive(Clone, Debug)]
pub struct SpaceCurve {
    pub x: Poly,
    pub y: Poly,
    pub z: Poly,
    pub t_end: f64,
}

impl SpaceCurve {
    pub fn fit(points: &[[f64; 3]]) -> Option<SpaceCurve> {
        if points.len() < 4 {
            return None;
        }
        let mut t = vec![0.0];
        for w in points.windows(2) {
            t.push(t.last().unwrap() + norm(sub(w[1], w[0])));
        }
        let col = |i: usize| points.iter().map(|p| p[i]).collect::<Vec<f64>>();
        Some(SpaceCurve {
            x: Poly::fit(&t, &col(0), 3)?,
            y: Poly::fit(&t, &col(1), 3)?,
            z: Poly::fit(&t, &col(2), 3)?,
            t_end: *t.last().unwrap(),
        })
    }

    pub fn eval(&self, t: f64) -> [f64; 3] {
        [self.x.eval(t), self.y.eval(t), self.z.eval(t)]
    }

    /// Points every `spacing` of arc length from t = 0 (the A end) to the far end.
    pub fn cut_points(&self, spacing: f64) -> Vec<[f64; 3]> {
        arc_length_points(|s| self.eval(self.t_end * s), spacing)
    }
}

/// Points every `spacing` of arc length along the curve `eval(s)`, s from 0 to 1 (polyline of
/// 4000 segments), starting at `eval(0)`.
pub fn arc_length_points(eval: impl Fn(f64) -> [f64; 3], spacing: f64) -> Vec<[f64; 3]> {
    let n = 4000;
    let mut out = vec![eval(0.0)];
    let mut prev = eval(0.0);
    let mut acc = 0.0;
    let mut next = spacing;
    for i in 1..=n {
        let p = eval(i as f64 / n as f64);
        let seg = norm(sub(p, prev));
        while seg > 0.0 && acc + seg >= next {
            let f = (next - acc) / seg;
            out.push([prev[0] + f * (p[0] - prev[0]), prev[1] + f * (p[1] - prev[1]), prev[2] + f * (p[2] - prev[2])]);
            next += spacing;
        }
        acc += seg;
        prev = p;
    }
    out
}
