//! The hole-filling pipeline (DESIGN §2), one step per file; [`fill_holes`] orchestrates.

pub mod coarse;
pub mod fair;
pub mod heights;
pub mod offset;
pub mod params;
pub mod reconstruct;
pub mod refine;
pub mod relief_fill;
pub mod scale;
pub mod seam;
pub mod select;
pub mod smooth_fill;
pub mod synthesize;
pub mod triangulate;

use std::borrow::Cow;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use crate::mesh::holes::{DEFAULT_OUTER_AREA_FRACTION, boundary_loops, classify_outer_by_component, pieces_in_holes};
use fair::FairError;
use smooth_fill::{Continuity, HolePatch, SmoothFillParams, rim_folds, smooth_fill};

use crate::mesh::Mesh;
use crate::mesh::holes::BoundaryLoop;
use crate::mesh::validate::Prepared;
pub use params::{FillParams, ParamError};

/// Pipeline stages, reported through [`Control::progress`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Select,
    Triangulate,
    Refine,
    Fair,
    Offset,
    Smooth,
    CoarseFill,
    Laplacian,
    Parameterize,
    Synthesize,
    Highpass,
    Reconstruct,
    Heights,
    Relax,
    Seam,
    Assemble,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Select => "select",
            Stage::Triangulate => "triangulate",
            Stage::Refine => "refine",
            Stage::Fair => "fair",
            Stage::Offset => "offset",
            Stage::Smooth => "smooth",
            Stage::CoarseFill => "coarse_fill",
            Stage::Laplacian => "laplacian",
            Stage::Parameterize => "parameterize",
            Stage::Synthesize => "synthesize",
            Stage::Highpass => "highpass",
            Stage::Reconstruct => "reconstruct",
            Stage::Heights => "heights",
            Stage::Relax => "relax",
            Stage::Seam => "seam",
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
    /// Offset region area over the hole's (relief mode).
    pub exemplar_area_ratio: Option<f64>,
    /// Exemplar vertices with a complete signature window (relief mode).
    pub exemplars: Option<usize>,
    /// Signature sample spacing in mean edge lengths (relief mode): `signature.spacing` when
    /// given; else 1, or more where the surroundings' relief has a period longer than one
    /// window ([`scale`]).
    pub sample_spacing: Option<f64>,
    /// How the coarse surface S was smoothed (relief mode; `auto` resolved).
    pub coarse_smoothing: Option<params::SmoothingMethod>,
    /// Whether the hole received synthesized relief (false in smooth mode, or when relief
    /// synthesis was impossible for this hole: see its warnings).
    pub relief: bool,
    /// How the finished rim compares with the surface around it (relief mode).
    pub rim: Option<RimReport>,
    pub vertices_added: usize,
    pub faces_added: usize,
    pub stage_times: Vec<StageTime>,
    /// What needs a look: this hole's fill is worse for it, or may be.
    pub warnings: Vec<String>,
    /// What the fill did on its own that needs no action (a long loop split by chords, surface
    /// edges across the loop avoided).
    pub notes: Vec<String>,
}

/// The hole's rim against the surface's own edges near it (relief mode; `fill/seam.rs`): a
/// visible seam shows as a rim angle far from the surroundings'.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RimReport {
    /// 95th percentile of the dihedral angles (degrees, 0 = flat) of the original surface's
    /// edges within three rings of the hole.
    pub surroundings_deg: f64,
    /// The same percentile over the hole's rim edges (one face original, one new), as output.
    pub rim_deg: f64,
    /// Share (0–1) of the first fill ring's withheld copied heights added back because the
    /// rim was smoother than its surroundings (0: not needed, or `seam_repair` off).
    pub sharpened: f64,
    /// Rim edges sharper than the surroundings' percentile that were faired.
    pub faired_edges: usize,
}

/// A selected hole left open because its fill failed.
#[derive(Clone, Debug, Serialize)]
pub struct FailedHole {
    pub loop_index: usize,
    pub reason: String,
}

/// The report of a whole fill.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FillReport {
    pub mode: params::Mode,
    /// Every boundary loop found, with its outer classification.
    pub loops: Vec<BoundaryLoop>,
    pub holes: Vec<HoleReport>,
    /// Selected holes that could not be filled (left open), with the reason.
    pub failed: Vec<FailedHole>,
    /// What needs a look (the input's repairs, a selected outer boundary, a piece of surface
    /// inside a hole, …).
    pub warnings: Vec<String>,
    /// What needs no action: outer boundaries left open, as `auto` intends.
    pub notes: Vec<String>,
    /// Whole-call stages: `select` (loops, classification, selection), `holes` (all holes,
    /// in parallel), `assemble` (copying the output).
    pub stage_times: Vec<StageTime>,
    pub seconds: f64,
}

/// A filled mesh and its report.
#[derive(Clone, Debug)]
pub struct FillOutcome {
    pub mesh: Mesh,
    pub report: FillReport,
    /// Per hole (loop index), the intermediate meshes when `debug_intermediates` is set.
    pub intermediates: Vec<(usize, relief_fill::ReliefDebug)>,
}

/// Fills the selected holes of a validated mesh. Original vertices and faces are copied
/// unchanged and in order; new ones are appended (DESIGN §2.9). Holes are filled in parallel;
/// the output does not depend on the number of threads.
pub fn fill_holes(input: &Prepared, params: &FillParams, ctl: &dyn Control) -> Result<FillOutcome, FillError> {
    fill(Cow::Borrowed(&input.mesh), &input.topology, &input.warnings, params, ctl)
}

/// [`fill_holes`] taking the input by value: the output grows from the input's own storage
/// instead of a copy of it (a reallocation that the allocator can often do in place).
pub fn fill_holes_owned(input: Prepared, params: &FillParams, ctl: &dyn Control) -> Result<FillOutcome, FillError> {
    let Prepared {
        mesh, topology, warnings, ..
    } = input;
    fill(Cow::Owned(mesh), &topology, &warnings, params, ctl)
}

fn fill(
    source: Cow<'_, Mesh>,
    topo: &crate::mesh::topology::Topology,
    input_warnings: &[String],
    params: &FillParams,
    ctl: &dyn Control,
) -> Result<FillOutcome, FillError> {
    let start = Instant::now();
    params.validate()?;
    let mesh: &Mesh = &source;
    let mut warnings = input_warnings.to_vec();
    let mut notes = Vec::new();
    let mut loops = boundary_loops(mesh, topo);
    classify_outer_by_component(mesh, &mut loops, DEFAULT_OUTER_AREA_FRACTION);
    for (i, l) in loops.iter().enumerate() {
        if l.outer {
            notes.push(format!(
                "loop {i} ({} edges) is an outer boundary and is left open",
                l.boundary_edges
            ));
        }
    }
    let selected = select::select_holes(&loops, &params.holes, &mesh.positions).map_err(FillError::Selection)?;
    for &i in &selected {
        if loops[i].outer {
            warnings.push(format!("loop {i} is classified as outer but was selected explicitly: filling it"));
        }
    }
    for (hole, piece) in pieces_in_holes(mesh, &loops) {
        if selected.contains(&hole) && !selected.contains(&piece) {
            warnings.push(format!(
                "loop {hole}'s hole holds a separate piece of surface (the one rimmed by loop {piece}); the fill does not \
                 use it and may pass through it"
            ));
        }
    }
    ctl.progress(Stage::Select, 0.0);
    check_canceled(ctl)?;
    let select_s = start.elapsed().as_secs_f64();
    let t_holes = Instant::now();

    let done = AtomicUsize::new(0);
    let total = selected.len().max(1);
    let continuity = if params.fairing_continuity == 2 {
        Continuity::Curvature
    } else {
        Continuity::Tangent
    };
    let smooth_params = match params.mode {
        params::Mode::Relief => SmoothFillParams::relief_patch(continuity),
        params::Mode::Smooth => SmoothFillParams {
            continuity,
            ..SmoothFillParams::default()
        },
    };
    type HoleResult = (HolePatch, Option<relief_fill::ReliefInfo>, Option<relief_fill::ReliefDebug>);
    let patches: Vec<Result<HoleResult, FillError>> = selected
        .par_iter()
        .map(|&li| {
            check_canceled(ctl)?;
            let l = &loops[li];
            let canceled = || ctl.is_canceled();
            // Stage names while a hole is worked on; the fraction moves when a hole is done.
            let stage = |s: Stage| ctl.progress(s, done.load(Ordering::Relaxed) as f64 / total as f64);
            let mut patch =
                smooth_fill(&mesh.positions, topo, &l.vertices, &l.half_edges, &smooth_params, &canceled, &stage).map_err(|e| match e {
                    FairError::Canceled => FillError::Canceled,
                    e => FillError::Hole {
                        hole: li,
                        reason: e.to_string(),
                    },
                })?;
            let mut info = None;
            let mut dbg = None;
            if params.mode == params::Mode::Relief && !patch.new_positions.is_empty() {
                // relief_fill leaves the smooth patch intact when it fails
                let mut attempt = patch.clone();
                match relief_fill::relief_fill(mesh, topo, &l.vertices, &mut attempt, params, &canceled, &stage) {
                    Ok((ri, debug)) => {
                        patch = attempt;
                        info = Some(ri);
                        dbg = debug;
                    }
                    Err(_) if ctl.is_canceled() => return Err(FillError::Canceled),
                    Err(reason) => {
                        // Reported, not hidden: the hole is closed, without relief, and says why.
                        patch
                            .warnings
                            .push(format!("relief not synthesized ({reason}); this hole has the smooth fill"));
                    }
                }
            }
            let (folds, worst) = rim_folds(&mesh.positions, topo, &l.half_edges, &patch);
            if folds > 0 {
                patch.warnings.push(format!(
                    "the fill folds back against the surface at {folds} rim edge(s) (up to {worst:.0}°): the hole likely cuts across a feature only a few edges thick"
                ));
            }
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            ctl.progress(Stage::CoarseFill, k as f64 / total as f64);
            Ok((patch, info, dbg))
        })
        .collect();

    ctl.progress(Stage::Assemble, 1.0);
    let holes_s = t_holes.elapsed().as_secs_f64();
    let t_assemble = Instant::now();
    // The input's storage with room for what the holes add: reserved in place when owned,
    // else one copy (a clone would copy again when the appended vertices outgrow it).
    let added_vertices: usize = patches.iter().flatten().map(|p| p.0.new_positions.len()).sum();
    let added_faces: usize = patches.iter().flatten().map(|p| p.0.faces.len()).sum();
    let has_props = !mesh.vertex_props.is_empty();
    let mut out = match source {
        Cow::Borrowed(m) => Mesh::with_capacity_from(m, added_vertices, added_faces),
        Cow::Owned(mut m) => {
            m.positions.reserve_exact(added_vertices);
            m.faces.reserve_exact(added_faces);
            for p in &mut m.vertex_props {
                p.values.reserve_exact(added_vertices);
            }
            m
        }
    };
    let mut holes = Vec::with_capacity(selected.len());
    let mut intermediates = Vec::new();
    let mut failed = Vec::new();
    for (&li, patch) in selected.iter().zip(patches) {
        // A hole that cannot be filled stays open and is reported; the others are kept.
        let (patch, info, dbg) = match patch {
            Ok(x) => x,
            Err(FillError::Canceled) => return Err(FillError::Canceled),
            Err(e) => {
                // The loop index has its own field (and the error's message would repeat it).
                let reason = match e {
                    FillError::Hole { reason, .. } => reason,
                    e => e.to_string(),
                };
                failed.push(FailedHole { loop_index: li, reason });
                continue;
            }
        };
        if let Some(d) = dbg {
            intermediates.push((li, d));
        }
        let l = &loops[li];
        let offset = out.positions.len() as u32;
        for &p in &patch.new_positions {
            // Interpolation weights matter only when there are extra properties to carry.
            // (the originals keep their indices in `out`)
            let weights = if has_props {
                nearest_loop_weights(&out.positions, &l.vertices, p)
            } else {
                Vec::new()
            };
            out.push_interpolated_vertex(p, &weights);
        }
        let remap = |v: u32| if v >= patch.base { offset + (v - patch.base) } else { v };
        out.faces.extend(patch.faces.iter().map(|f| f.map(remap)));
        holes.push(HoleReport {
            loop_index: li,
            boundary_edges: l.boundary_edges,
            area: l.area,
            offset_radius: info.as_ref().map(|i| i.offset_radius),
            exemplar_area_ratio: info.as_ref().map(|i| i.area_ratio),
            exemplars: info.as_ref().map(|i| i.exemplars),
            sample_spacing: info.as_ref().map(|i| i.sample_spacing),
            coarse_smoothing: info.as_ref().map(|i| i.smoothing),
            relief: info.is_some(),
            rim: info.as_ref().and_then(|i| i.rim.clone()),
            vertices_added: patch.new_positions.len(),
            faces_added: patch.faces.len(),
            stage_times: patch.stage_times,
            warnings: patch.warnings,
            notes: patch.notes,
        });
    }
    let stage_times = vec![
        StageTime {
            stage: "select",
            seconds: select_s,
        },
        StageTime {
            stage: "holes",
            seconds: holes_s,
        },
        StageTime {
            stage: "assemble",
            seconds: t_assemble.elapsed().as_secs_f64(),
        },
    ];
    if holes.is_empty()
        && let Some(f) = failed.first()
    {
        // nothing could be filled: that is a failure, not an empty success
        return Err(FillError::Hole {
            hole: f.loop_index,
            reason: f.reason.clone(),
        });
    }
    let report = FillReport {
        mode: params.mode,
        loops,
        holes,
        failed,
        warnings,
        notes,
        stage_times,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok(FillOutcome {
        mesh: out,
        report,
        intermediates,
    })
}

fn check_canceled(ctl: &dyn Control) -> Result<(), FillError> {
    if ctl.is_canceled() { Err(FillError::Canceled) } else { Ok(()) }
}

/// Inverse-squared-distance weights of the (up to) four loop vertices nearest to `p`, used to
/// interpolate extra vertex properties (colour, confidence, …) onto a new vertex.
fn nearest_loop_weights(positions: &[crate::mesh::Vec3], loop_vertices: &[u32], p: crate::mesh::Vec3) -> Vec<(u32, f64)> {
    let mut best: Vec<(f64, u32)> = Vec::with_capacity(5);
    for &v in loop_vertices {
        let d = (positions[v as usize] - p).norm_squared();
        if best.len() < 4 || d < best[best.len() - 1].0 {
            let at = best.partition_point(|&(e, u)| (e, u) < (d, v));
            best.insert(at, (d, v));
            best.truncate(4);
        }
    }
    best.into_iter().map(|(d, v)| (v, 1.0 / d.max(1e-300))).collect()
}
