//! The hole-filling pipeline (DESIGN §2), one step per file; [`fill_holes`] orchestrates.

pub mod params;

use serde::Serialize;

use crate::mesh::holes::BoundaryLoop;
use crate::mesh::validate::Prepared;
use crate::mesh::Mesh;
pub use params::{FillParams, ParamError};

/// Pipeline stages, reported through [`Control::progress`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Select,
    Offset,
    Smooth,
    CoarseFill,
    Laplacian,
    Parameterize,
    Synthesize,
    Reconstruct,
    Relax,
    Assemble,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Select => "select",
            Stage::Offset => "offset",
            Stage::Smooth => "smooth",
            Stage::CoarseFill => "coarse_fill",
            Stage::Laplacian => "laplacian",
            Stage::Parameterize => "parameterize",
            Stage::Synthesize => "synthesize",
            Stage::Reconstruct => "reconstruct",
            Stage::Relax => "relax",
            Stage::Assemble => "assemble",
        }
    }
}

/// How a caller follows and stops a running fill. Called from worker threads.
pub trait Control: Sync {
    /// Overall progress in 0…1 and the stage being worked on. May be called often: throttle.
    fn progress(&self, _stage: Stage, _fraction: f64) {}
    /// Checked between stages and inside long loops; `true` stops the fill with
    /// [`FillError::Canceled`].
    fn is_canceled(&self) -> bool {
        false
    }
}

/// A [`Control`] that ignores progress and never cancels.
pub struct NoControl;
impl Control for NoControl {}

#[derive(Debug, thiserror::Error)]
pub enum FillError {
    #[error("the fill was canceled")]
    Canceled,
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error("hole selection: {0}")]
    Selection(String),
    #[error("hole {hole}: {reason}")]
    Hole { hole: usize, reason: String },
}

/// Time spent in one stage, seconds.
#[derive(Clone, Debug, Default, Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// What happened to one filled loop.
#[derive(Clone, Debug, Default, Serialize)]
pub struct HoleReport {
    /// Index in the loop list.
    pub loop_index: usize,
    pub boundary_edges: usize,
    pub area: f64,
    pub offset_radius: Option<f64>,
    pub vertices_added: usize,
    pub faces_added: usize,
    pub stage_times: Vec<StageTime>,
    pub warnings: Vec<String>,
}

/// The report of a whole fill.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FillReport {
    pub mode: params::Mode,
    /// Every boundary loop found, with its outer classification.
    pub loops: Vec<BoundaryLoop>,
    pub holes: Vec<HoleReport>,
    pub warnings: Vec<String>,
    pub seconds: f64,
}

/// A filled mesh and its report.
#[derive(Clone, Debug)]
pub struct FillOutcome {
    pub mesh: Mesh,
    pub report: FillReport,
}

/// Fills the selected holes of a validated mesh. Original vertices and faces are copied
/// unchanged and in order; new ones are appended (DESIGN §2.9).
pub fn fill_holes(input: &Prepared, params: &FillParams, ctl: &dyn Control) -> Result<FillOutcome, FillError> {
    params.validate()?;
    if ctl.is_canceled() {
        return Err(FillError::Canceled);
    }
    let _ = input;
    Err(FillError::Selection("not implemented yet".into()))
}
