//! Text tables in the form of the paper's Table 3 (detection and segmentation per scene) and
//! Table 4 (tapping-pose estimation per scene).
use super::coco::DetectionMetrics;
use super::pose::{PoseSummary, MAX_ANGLE_ERR_DEG, MAX_POS_ERR_MM, NEAR_MISS_FACTOR};
use crate::detect::CLASS_NAMES;

fn pct(v: f64) -> String {
    if v < 0.0 || v.is_nan() {
        "   -".into()
    } else {
        format!("{:5.1}", 100.0 * v)
    }
}

/// Table 3: one row per scene group, box (detection) and mask (segmentation) P, R, mAP50, mAP50-95.
pub fn table3(rows: &[(String, usize, DetectionMetrics, DetectionMetrics)]) -> String {
    let mut s = String::new();
    s.push_str("Table 3  Detection and segmentation results in different scenes (%)\n");
    s.push_str(&format!(
        "{:<10} {:>6} | {:>5} {:>5} {:>5} {:>6} {:>9} | {:>5} {:>5} {:>5} {:>6} {:>9}\n",
        "scene", "images", "P", "R", "F1", "mAP50", "mAP50-95", "P", "R", "F1", "mAP50", "mAP50-95"
    ));
    s.push_str(&format!("{:<10} {:>6} | {:^37} | {:^37}\n", "", "", "detection (box)", "segmentation (mask)"));
    for (g, n, b, m) in rows {
        s.push_str(&format!(
            "{:<10} {:>6} | {} {} {} {:>6} {:>9} | {} {} {} {:>6} {:>9}\n",
            g,
            n,
            pct(b.precision),
            pct(b.recall),
            pct(b.f1),
            pct(b.map50),
            pct(b.map50_95),
            pct(m.precision),
            pct(m.recall),
            pct(m.f1),
            pct(m.map50),
            pct(m.map50_95)
        ));
    }
    s
}

/// Per-class breakdown of one evaluation (all images).
pub fn class_table(b: &DetectionMetrics, m: &DetectionMetrics) -> String {
    let mut s = String::new();
    s.push_str(&format!("Per class (all images; P/R/F1 at conf {:.3} box, {:.3} mask)\n", b.conf, m.conf));
    s.push_str(&format!(
        "{:<12} {:>5} | {:>5} {:>5} {:>6} {:>9} | {:>5} {:>5} {:>6} {:>9}\n",
        "class", "inst", "P", "R", "AP50", "AP50-95", "P", "R", "AP50", "AP50-95"
    ));
    for (cb, cm) in b.classes.iter().zip(&m.classes) {
        let name = CLASS_NAMES.get(cb.class_id as usize).copied().unwrap_or("?");
        s.push_str(&format!(
            "{:<12} {:>5} | {} {} {:>6} {:>9} | {} {} {:>6} {:>9}\n",
            name,
            cb.n_gt,
            pct(cb.precision),
            pct(cb.recall),
            pct(cb.ap50),
            pct(cb.ap50_95),
            pct(cm.precision),
            pct(cm.recall),
            pct(cm.ap50),
            pct(cm.ap50_95)
        ));
    }
    s
}

fn pm(m: f64, s: f64) -> String {
    if m.is_nan() {
        "      -     ".into()
    } else {
        format!("{:5.2}±{:<5.2}", m, s)
    }
}

/// Table 4: one row per scene group: TA, TS, S (%), then mean ± σ of the errors.
pub fn table4(rows: &[PoseSummary]) -> String {
    let mut s = String::new();
    s.push_str("Table 4  Rubber-tapping pose estimation results in different scenes\n");
    s.push_str(&format!(
        "{:<10} {:>4} {:>4} {:>6} | {:^11} {:^11} {:^11} | {:^11} {:^11} {:^11} | {:>7}\n",
        "scene", "TA", "TS", "S(%)", "ex (mm)", "ey (mm)", "ez (mm)", "ea (°)", "eo (°)", "en (°)", "dh (mm)"
    ));
    for r in rows {
        s.push_str(&format!(
            "{:<10} {:>4} {:>4} {:>6} | {} {} {} | {} {} {} | {:>7}\n",
            r.group,
            r.ta,
            r.ts,
            if r.success_percent.is_nan() { "-".into() } else { format!("{:.2}", r.success_percent) },
            pm(r.mean[0], r.std[0]),
            pm(r.mean[1], r.std[1]),
            pm(r.mean[2], r.std[2]),
            pm(r.mean[3], r.std[3]),
            pm(r.mean[4], r.std[4]),
            pm(r.mean[5], r.std[5]),
            if r.median_axis_offset_mm.is_nan() { "-".into() } else { format!("{:+.2}", r.median_axis_offset_mm) },
        ));
    }
    if let Some(r) = rows.first() {
        let f = r.failures;
        s.push_str(&format!(
            "failures ({}): {} no result, {} near misses (every error within {}× its limit: {} mm, {}°), {} gross\n",
            r.group,
            f.no_result,
            f.near_miss,
            NEAR_MISS_FACTOR,
            NEAR_MISS_FACTOR * MAX_POS_ERR_MM,
            NEAR_MISS_FACTOR * MAX_ANGLE_ERR_DEG,
            f.gross
        ));
    }
    s.push_str("(errors: mean ± population σ of the per-sample means over the successful samples;\n");
    s.push_str(" dh: median over the samples that returned poses of the line's mean offset along the true\n");
    s.push_str(" trunk axis, + up: a model that draws the line too high or too low)\n");
    s
}
