//! Pose metrics (docs/design.md §6, the paper's Eqs. 10–12): each estimated cut point is paired with the
//! nearest point of the dense true new line; per axis |Δx|, |Δy|, |Δz| and the angles between the
//! estimated and true a, o, n (true frame at that dense point); the per-sample mean of each
//! (Eq. 11); over samples the mean and population σ (Eq. 12); a sample succeeds (Eq. 10) when it
//! returned poses and its mean errors are ≤ 2 mm on every axis and ≤ 4° on every vector.
//! Beside those absolute errors, the signed offset of the cut points along the true trunk axis
//! says whether a model draws the line too high or too low: a bias the absolute errors hide.
use crate::geometry::skeleton::{dot, sub, unit};
use crate::synth::Truth;
use serde::Serialize;

/// Success thresholds (Eq. 10 as docs/design.md §6 fixes them).
pub const MAX_POS_ERR_MM: f64 = 2.0;
pub const MAX_ANGLE_ERR_DEG: f64 = 4.0;
/// Names of the six error components, in order.
pub const COMPONENTS: [&str; 6] = ["x", "y", "z", "a", "o", "n"];

/// An estimated pose as `poses.json` lists them.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct EstPose {
    pub position: [f64; 3],
    pub a: [f64; 3],
    pub o: [f64; 3],
    pub n: [f64; 3],
}

/// The parts of `poses.json` (docs/design.md §5) the evaluator reads.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct PosesFile {
    pub status: String,
    #[serde(default)]
    pub reason: Option<String>,
    #[serde(default)]
    pub poses: Vec<EstPose>,
}

#[derive(Clone, Debug, Serialize)]
pub struct SampleResult {
    pub id: String,
    pub lighting: String,
    pub age_group: String,
    /// The estimator returned status "ok" with at least one pose.
    pub returned: bool,
    pub reason: Option<String>,
    pub n_points: usize,
    /// Per-sample mean errors: |Δx|, |Δy|, |Δz| (mm), angles a, o, n (degrees). Eq. 11.
    pub mean_err: [f64; 6],
    /// Mean signed offset of the cut points from their paired true points along the true trunk
    /// axis, mm, positive up the trunk (the estimated line above the true one). NaN when no
    /// poses were returned.
    pub axis_offset_mm: f64,
    pub success: bool,
}

fn angle_deg(p: [f64; 3], q: [f64; 3]) -> f64 {
    let dot = p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
    let np = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    let nq = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
    if np == 0.0 || nq == 0.0 {
        return 180.0;
    }
    (dot / (np * nq)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Score one sample (a missing poses file is passed as None: a failure).
pub fn evaluate_sample(id: &str, truth: &Truth, est: Option<&PosesFile>) -> SampleResult {
    let mut r = SampleResult {
        id: id.to_string(),
        lighting: truth.scene.lighting.clone(),
        age_group: truth.scene.age_group.clone(),
        returned: false,
        reason: None,
        n_points: 0,
        mean_err: [f64::NAN; 6],
        axis_offset_mm: f64::NAN,
        success: false,
    };
    let Some(est) = est else {
        r.reason = Some("no poses.json".into());
        return r;
    };
    r.reason = est.reason.clone();
    if est.status != "ok" || est.poses.is_empty() {
        if r.reason.is_none() {
            r.reason = Some(format!("status {:?} with {} poses", est.status, est.poses.len()));
        }
        return r;
    }
    let dense = &truth.tapping_line.new_frames;
    if dense.is_empty() {
        r.reason = Some("truth has no new line".into());
        return r;
    }
    let up = unit(truth.trunk.axis);
    let mut sum = [0.0; 6];
    let mut along = 0.0;
    for p in &est.poses {
        let t = dense
            .iter()
            .min_by(|a, b| dist2(a.position, p.position).total_cmp(&dist2(b.position, p.position)))
            .expect("non-empty");
        for k in 0..3 {
            sum[k] += (p.position[k] - t.position[k]).abs();
        }
        sum[3] += angle_deg(p.a, t.a);
        sum[4] += angle_deg(p.o, t.o);
        sum[5] += angle_deg(p.n, t.n);
        along += dot(sub(p.position, t.position), up);
    }
    let n = est.poses.len() as f64;
    for k in 0..6 {
        r.mean_err[k] = sum[k] / n;
    }
    r.axis_offset_mm = along / n;
    r.returned = true;
    r.n_points = est.poses.len();
    r.success = r.within_limits(1.0);
    r
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// Table 4 row: success rate and error statistics over a group of samples.
#[derive(Clone, Debug, Serialize)]
pub struct PoseSummary {
    pub group: String,
    /// TA: samples attempted; TS: successful (Eq. 10); S = TS/TA in %.
    pub ta: usize,
    pub ts: usize,
    pub success_percent: f64,
    /// Mean and population σ (Eq. 12) of the per-sample errors over the successful samples
    /// (as the paper's error analysis), x y z mm, a o n degrees. NaN when there are none.
    pub mean: [f64; 6],
    pub std: [f64; 6],
    /// The same over every sample that returned poses (successful or not).
    pub returned: usize,
    pub mean_returned: [f64; 6],
    pub std_returned: [f64; 6],
    /// Median of the samples' `axis_offset_mm` over those that returned poses (the median, so
    /// that a few lines on the wrong trunk do not hide the bias of the rest). NaN when none did.
    pub median_axis_offset_mm: f64,
    /// How the TA − TS failures fail.
    pub failures: FailureKinds,
}

/// The failed samples of a group by how far they are from success: where training has to gain.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FailureKinds {
    /// No poses: a failed status (no trunk or tapped area detected, too few points…) or no file.
    pub no_result: usize,
    /// Poses whose every mean error is within twice its limit (4 mm, 8°): a line a little off.
    pub near_miss: usize,
    /// Poses with some mean error beyond twice its limit: a line on the wrong trunk, a broken
    /// panel mask, a misplaced mark.
    pub gross: usize,
}

/// A near miss is within this many times each success limit.
pub const NEAR_MISS_FACTOR: f64 = 2.0;

impl SampleResult {
    /// Every mean error within `factor` × its limit (1: the success rule, Eq. 10); false for a
    /// sample without poses.
    fn within_limits(&self, factor: f64) -> bool {
        self.returned
            && self.mean_err[..3].iter().all(|&e| e <= factor * MAX_POS_ERR_MM)
            && self.mean_err[3..].iter().all(|&e| e <= factor * MAX_ANGLE_ERR_DEG)
    }

    /// Within [`NEAR_MISS_FACTOR`] × the success limits on every error (not necessarily a failure).
    pub fn near(&self) -> bool {
        self.within_limits(NEAR_MISS_FACTOR)
    }
}

fn mean_std(rows: &[&SampleResult]) -> ([f64; 6], [f64; 6]) {
    let mut m = [f64::NAN; 6];
    let mut s = [f64::NAN; 6];
    if rows.is_empty() {
        return (m, s);
    }
    let n = rows.len() as f64;
    for k in 0..6 {
        let mu = rows.iter().map(|r| r.mean_err[k]).sum::<f64>() / n;
        let var = rows.iter().map(|r| (r.mean_err[k] - mu).powi(2)).sum::<f64>() / n;
        m[k] = mu;
        s[k] = var.sqrt();
    }
    (m, s)
}

pub fn summarize(group: &str, samples: &[&SampleResult]) -> PoseSummary {
    let ok: Vec<&SampleResult> = samples.iter().copied().filter(|r| r.success).collect();
    let ret: Vec<&SampleResult> = samples.iter().copied().filter(|r| r.returned).collect();
    let (mean, std) = mean_std(&ok);
    let (mean_returned, std_returned) = mean_std(&ret);
    let mut offsets: Vec<f64> = ret.iter().map(|r| r.axis_offset_mm).filter(|v| v.is_finite()).collect();
    let median_axis_offset_mm = crate::stats::median(&mut offsets).unwrap_or(f64::NAN);
    let failed = samples.iter().filter(|r| !r.success);
    let failures = failed.fold(FailureKinds::default(), |mut f, r| {
        match (r.returned, r.near()) {
            (false, _) => f.no_result += 1,
            (true, true) => f.near_miss += 1,
            (true, false) => f.gross += 1,
        }
        f
    });
    let ta = samples.len();
    PoseSummary {
        group: group.to_string(),
        ta,
        ts: ok.len(),
        success_percent: if ta == 0 { f64::NAN } else { 100.0 * ok.len() as f64 / ta as f64 },
        mean,
        std,
        returned: ret.len(),
        mean_returned,
        std_returned,
        median_axis_offset_mm,
        failures,
    }
}
