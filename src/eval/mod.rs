//! The paper's metrics (docs/design.md §6): detection/segmentation (P, R, F1, mAP@0.5, mAP@0.5:0.95 for
//! boxes and masks, COCO 101-point AP) and tapping-pose accuracy (Eqs. 10–12), per scene group,
//! as tables in the form of the paper's Tables 3 and 4 and as JSON.
pub mod coco;
pub mod io;
pub mod plots;
pub mod pose;
pub mod report;

pub use coco::{evaluate, DetectionMetrics, ImagePair, IouKind};
pub use pose::{evaluate_sample, summarize, FailureKinds, PoseSummary, PosesFile, SampleResult};
