//! How well a labelled mask's lower boundary is known, column by column.
//!
//! A label polygon's vertices are where its author put the boundary (an annotator's clicks, a
//! traced contour's points): on the boundary within the pixel. Between two vertices the outline
//! is a straight chord, an interpolation, and a curved boundary (the tapping cut seen on a round
//! trunk) departs from a chord the further it is from either end: a chord of length L under a
//! curve of image radius R lies d·(L − d)/(2R) off it at a distance d from one end. An annotator's
//! polygon with a handful of vertices on the cut is 1–2.5 px off it in the middle of its chords.
//! Network masks have no outline: every column is a measurement.
//!
//! The weight of a boundary sample is therefore 1 / (1 + (d / [`VERTEX_SUPPORT_PX`])²), d the
//! column distance to the nearer end of the outline edge that forms the lower boundary there. A
//! traced outline (a vertex every few pixels) keeps nearly uniform weights; on a sparse polygon
//! the fit goes through the vertices and the chords only decide what the vertices leave open.

/// Distance from a vertex, px, over which an outline's chord is trusted as much as a vertex
/// (half the weight at this distance). A few pixels: the chord's sagitta d·(L − d)/(2R) stays
/// under the pixel's own half-pixel quantisation within about this distance of a vertex for the
/// image radii a tapping cut has (hundreds of pixels).
pub const VERTEX_SUPPORT_PX: f64 = 4.0;

/// The edge of `outline` that is the lowest (largest y) at column `x`, as the column distance
/// from `x` to its nearer end; None where no edge spans the column.
fn distance_to_vertex_below(outline: &[[f64; 2]], x: f64) -> Option<f64> {
    let n = outline.len();
    let mut best: Option<(f64, f64)> = None;
    for i in 0..n {
        let (p, q) = (outline[i], outline[(i + 1) % n]);
        let (lo, hi) = if p[0] <= q[0] { (p, q) } else { (q, p) };
        if x < lo[0] - 0.5 || x > hi[0] + 0.5 {
            continue;
        }
        // The edge's y at the column (its lower end for a vertical edge).
        let y = if hi[0] - lo[0] < 1e-9 {
            lo[1].max(hi[1])
        } else {
            let t = ((x - lo[0]) / (hi[0] - lo[0])).clamp(0.0, 1.0);
            lo[1] + t * (hi[1] - lo[1])
        };
        let d = (x - lo[0]).abs().min((hi[0] - x).abs());
        if best.is_none_or(|(by, _)| y > by) {
            best = Some((y, d));
        }
    }
    best.map(|(_, d)| d)
}

/// The weight of each lower-boundary sample `boundary` (colour px, pixel-centre coordinates) of
/// a mask rasterised from `outline` (the same coordinates); all 1 without an outline.
pub fn lower_boundary_weights(outline: Option<&[[f64; 2]]>, boundary: &[[f64; 2]]) -> Vec<f64> {
    match outline {
        Some(o) if o.len() >= 3 => boundary
            .iter()
            .map(|p| distance_to_vertex_below(o, p[0]).map_or(1.0, |d| 1.0 / (1.0 + (d / VERTEX_SUPPORT_PX).powi(2))))
            .collect(),
        _ => vec![1.0; boundary.len()],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertices_weigh_one_and_chord_middles_less() {
        // A panel whose lower boundary is one chord from (0, 10) to (100, 30), plus a top.
        let outline = [[0.0, 0.0], [100.0, 0.0], [100.0, 30.0], [0.0, 10.0]];
        let b = [[0.0, 10.0], [4.0, 10.8], [50.0, 20.0], [96.0, 29.2], [100.0, 30.0]];
        let w = lower_boundary_weights(Some(&outline), &b);
        assert!((w[0] - 1.0).abs() < 1e-12 && (w[4] - 1.0).abs() < 1e-12, "{w:?}");
        assert!((w[1] - 0.5).abs() < 1e-12 && (w[3] - 0.5).abs() < 1e-12, "{w:?}");
        let mid = 1.0 / (1.0 + (50.0f64 / VERTEX_SUPPORT_PX).powi(2));
        assert!((w[2] - mid).abs() < 1e-12, "{w:?}");
        // The top edge (y 0) spans the same columns but is not the lower boundary.
        assert!(w[2] < 0.01);
    }

    #[test]
    fn no_outline_means_uniform_weights() {
        assert_eq!(lower_boundary_weights(None, &[[1.0, 2.0], [3.0, 4.0]]), vec![1.0, 1.0]);
    }
}
