//! The relief completion of one hole (DESIGN §2): given the smooth fill's connectivity, build
//! the working domain, the coarse surface S, the relief R = frames(S)ᵀ·(δO − δS), synthesize R
//! into the hole, and reconstruct the hole's positions from δS + frames(S)·R; then the
//! heights (heights.rs), the tangential relaxation and the seam kink repair (seam.rs).

use std::collections::VecDeque;
use std::time::Instant;

use nalgebra::Matrix2;

use super::coarse::coarse_surface;
use super::heights::{HeightFrame, copy_source_heights, match_relief_heights};
use super::offset::{Domain, offset_domain};
use super::params::{FillParams, LoopRelief, Smoothing, SmoothingMethod};
use super::reconstruct::{BilaplacianLowpass, ExtraRow, Reconstruction, drift_weight};
use super::scale::estimate_spacing;
use super::seam::{SeamDomain, reference_dihedral, repair_seam_kinks, rim_percentile, sharpen_rim};
use super::smooth_fill::HolePatch;
use super::synthesize::{ReliefState, SynthesisError, SynthesisInput, synthesize};
use super::{RimReport, Stage, StageTime};
use crate::geometry::laplacian::{cotan_dirichlet_system, cotan_weights, laplacian_coordinates_guarded, vertex_areas};
use crate::geometry::{jacobian_in_frame, jacobian_world_to_uv, mean_value_unit_square, tangent_frames_with_normals, vertex_normals};
use crate::mesh::topology::Topology;
use crate::mesh::{Mesh, Vec3};

/// Cut-off wavelength of the reconstruction's pull toward the coarse fill, in windows.
const DRIFT_CUTOFF_WINDOWS: f64 = 3.0;
/// Cut-off wavelength of the high-pass on the synthesized relief, in windows. Measured on the
/// public cases: 2 windows removed a quarter of the relief's amplitude (detail_ratio_hp
/// 0.70–0.81), 4 let the bricks sink (drift_ratio 0.52); 3 keeps both.
const RELIEF_HIGHPASS_WINDOWS: f64 = 3.0;

/// What the relief step adds to a hole's report.
#[derive(Clone, Debug, Default)]
pub struct ReliefInfo {
    pub offset_radius: f64,
    pub area_ratio: f64,
    pub exemplars: usize,
    /// Signature sample spacing used, in mean edges (fill/scale.rs).
    pub sample_spacing: f64,
    /// How S was smoothed (`auto` resolved).
    pub smoothing: SmoothingMethod,
    pub domain_vertices: usize,
    pub rim: Option<RimReport>,
}

/// Intermediate meshes for inspection (coarse S with its fill, relief magnitude per vertex).
#[derive(Clone, Debug)]
pub struct ReliefDebug {
    pub coarse: Mesh,
    pub relief: Vec<Vec3>,
}

/// Replaces the smooth positions of `patch`'s new vertices with relief-carrying ones.
pub fn relief_fill(
    mesh: &Mesh,
    topo: &Topology,
    loop_vertices: &[u32],
    patch: &mut HolePatch,
    params: &FillParams,
    canceled: &(dyn Fn() -> bool + Sync),
    stage: &dyn Fn(Stage),
) -> Result<(ReliefInfo, Option<ReliefDebug>), String> {
    let mut times = Vec::new();
    // Each stage starts by saying so and by checking for cancel.
    let begin = |s: Stage| -> Result<Instant, String> {
        if canceled() {
            return Err("canceled".into());
        }
        stage(s);
        Ok(Instant::now())
    };
    let fill_area: f64 = patch
        .faces
        .iter()
        .map(|f| {
            let p = f.map(|v| {
                if v >= patch.base {
                    patch.new_positions[(v - patch.base) as usize]
                } else {
                    mesh.positions[v as usize]
                }
            });
            0.5 * (p[1] - p[0]).cross(&(p[2] - p[0])).norm()
        })
        .sum();
    let t = begin(Stage::Offset)?;
    // The exemplar band must hold whole signature windows between the hole and the rim.
    let loop_unit = {
        let n = loop_vertices.len();
        (0..n)
            .map(|i| (mesh.positions[loop_vertices[(i + 1) % n] as usize] - mesh.positions[loop_vertices[i] as usize]).norm())
            .sum::<f64>()
            / n as f64
    };
    // The offset region and S for a given sample spacing (in mean edges): the band must hold
    // whole windows between the hole and the rim, and S's low-pass follows the window.
    let region = |spacing: f64| -> Result<(Domain, Vec<String>), String> {
        let min_radius = 2.0 * (params.signature.size - 1) as f64 * loop_unit * spacing;
        offset_domain(
            mesh,
            topo,
            loop_vertices,
            &patch.new_positions,
            &patch.faces,
            fill_area,
            params.offset_radius,
            min_radius,
        )
        .map_err(|e| e.to_string())
    };
    // `auto` smoothing starts implicit; broadband relief (a scan's) switches it to explicit.
    // The estimate's thresholds hold for S at the default window: with another spacing set by
    // hand, `auto` stays implicit.
    let auto_smoothing = params.smoothing.method == SmoothingMethod::Auto && params.signature.spacing.is_none_or(|sp| sp == 1.0);
    let mut smoothing = params.smoothing.clone();
    if smoothing.method == SmoothingMethod::Auto {
        smoothing.method = SmoothingMethod::Implicit;
    }
    let coarse = |dom: &Domain, region_topo: &Topology, edge: f64, spacing: f64, smoothing: &Smoothing| {
        let window = (params.signature.size - 1) as f64 * edge * spacing;
        coarse_surface(dom, region_topo, smoothing, window).map_err(|e| e.to_string())
    };
    let mut spacing = params.signature.spacing.unwrap_or(1.0);
    let (mut dom, mut warns) = region(spacing)?;
    // The spacing is counted in this first region's mean edges, also where a wider one follows.
    let edge = Mesh::new(dom.positions[..dom.n_region].to_vec(), dom.faces[..dom.n_region_faces].to_vec()).mean_edge_length();
    times.push(StageTime {
        stage: Stage::Offset.name(),
        seconds: t.elapsed().as_secs_f64(),
    });
    // Automatic spacing (fill/scale.rs): read the surroundings' relief against S at the
    // default window; a clear period longer than the window spreads the samples, and the
    // region and S are built again at that scale (timed with the smoothing).
    let t = begin(Stage::Smooth)?;
    // The region's own topology (S's smoothing, the scale estimate and δO read it).
    let topology_of = |dom: &Domain| Topology::build(dom.n_region, &dom.faces[..dom.n_region_faces]).map_err(|e| e.to_string());
    let mut region_topo = topology_of(&dom)?;
    let mut s = coarse(&dom, &region_topo, edge, spacing, &smoothing)?;
    if params.signature.spacing.is_none() || auto_smoothing {
        let nr = dom.n_region;
        let normals = vertex_normals(&s[..nr], &region_topo);
        let estimate = estimate_spacing(&dom.positions[..nr], &s[..nr], &normals, edge);
        if auto_smoothing && estimate.broadband {
            // No pattern scale to separate: the window-scale low-pass would take the shape
            // with the relief (README, Decisions "Coarse smoothing of broadband relief").
            if canceled() {
                return Err("canceled".into());
            }
            smoothing.method = SmoothingMethod::Explicit;
            s = coarse(&dom, &region_topo, edge, spacing, &smoothing)?;
        } else if params.signature.spacing.is_none() && estimate.spacing > 1.0 {
            if canceled() {
                return Err("canceled".into());
            }
            // A wider region of a scan may have another mean edge; the spacing stays in the
            // first's. If no wider region fits, the first stays.
            match region(estimate.spacing) {
                Ok((wide, wide_warns)) => {
                    spacing = estimate.spacing;
                    (dom, warns) = (wide, wide_warns);
                    region_topo = topology_of(&dom)?;
                    s = coarse(&dom, &region_topo, edge, spacing, &smoothing)?;
                }
                Err(e) => warns.push(format!(
                    "the surroundings' relief asks for signature samples {:.2} mean edges apart, but no wider exemplar region fits ({e}); kept 1",
                    estimate.spacing
                )),
            }
        }
    }
    patch.warnings.extend(warns);
    times.push(StageTime {
        stage: Stage::Smooth.name(),
        seconds: t.elapsed().as_secs_f64(),
    });
    let nr = dom.n_region;
    let nd = dom.positions.len();
    let unit = edge * spacing;
    let window = (params.signature.size - 1) as f64 * unit;

    let t = begin(Stage::Laplacian)?;
    let (delta_o, g1) = laplacian_coordinates_guarded(&dom.positions[..nr], &region_topo);
    let (delta_s, g2) = laplacian_coordinates_guarded(&s, &dom.topology);
    if g1 + g2 > 0 {
        patch
            .warnings
            .push(format!("{} near-degenerate triangle(s) guarded in the Laplacians", g1 + g2));
    }
    times.push(StageTime {
        stage: Stage::Laplacian.name(),
        seconds: t.elapsed().as_secs_f64(),
    });

    // The high-pass and the reconstruction solve systems that depend on S alone: they are
    // factored on a second thread while the parameterization and the synthesis run (their
    // stages' times then show the solves only).
    let kc = 2.0 * std::f64::consts::PI / (RELIEF_HIGHPASS_WINDOWS * window);
    let free: Vec<bool> = (0..nd).map(|v| v >= nr).collect();
    // Seam rows: each loop vertex's full-ring Laplacian (fixed loop and outer ring, free first
    // fill ring), with the loop vertex and its area.
    let (seam_rows, seam_loop): (Vec<ExtraRow>, Vec<(u32, f64)>) = {
        let (hw, _) = cotan_weights(&s, &dom.topology);
        let areas = vertex_areas(&s, &dom.topology);
        dom.hole_loop
            .iter()
            .filter(|&&l| areas[l as usize] > 0.0)
            .map(|&l| {
                let mut entries = vec![(l, 0.0)];
                for h in dom.topology.outgoing(l) {
                    let o = dom.topology.opposite(h);
                    let w = hw[h as usize] + if o == crate::mesh::topology::NONE { 0.0 } else { hw[o as usize] };
                    entries.push((dom.topology.to(h), -w));
                    entries[0].1 += w;
                }
                let a = areas[l as usize];
                (ExtraRow { entries, weight: 1.0 / a }, (l, a))
            })
            .unzip()
    };
    let mu = drift_weight(DRIFT_CUTOFF_WINDOWS * window);
    let (normals, ring, mut x, synth, state) = std::thread::scope(|scope| -> Result<_, String> {
        let factoring = {
            let (s, topo) = (&s, &dom.topology);
            let sys = cotan_dirichlet_system(s, topo, &free);
            std::thread::Builder::new()
                .name("meshmend-factor".into())
                .spawn_scoped(scope, move || {
                    (
                        BilaplacianLowpass::new(s, topo, 1.0 / kc.powi(4)),
                        Reconstruction::new(sys, mu, seam_rows),
                    )
                })
                .map_err(|e| format!("could not start the factorization thread: {e}"))?
        };
        let t = begin(Stage::Parameterize)?;
        let uv = mean_value_unit_square(&s, &dom.topology, &dom.rim).map_err(|e| format!("parameterization: {e}"))?;
        let normals = vertex_normals(&s, &dom.topology);
        let frames = tangent_frames_with_normals(&normals, &s, &dom.topology, &uv);
        let jac = jacobian_world_to_uv(&normals, &s, &dom.topology, &uv);
        let jac2: Vec<Matrix2<f64>> = frames.iter().zip(&jac).map(|(f, j)| jacobian_in_frame(f, j)).collect();
        times.push(StageTime {
            stage: Stage::Parameterize.name(),
            seconds: t.elapsed().as_secs_f64(),
        });

        let t = begin(Stage::Synthesize)?;
        let mut state = vec![ReliefState::Known; nd];
        state[nr..].fill(ReliefState::Unknown);
        // One-sided Laplacians (the loop's, the rim's) are no data (DESIGN §2.5).
        for &v in dom.hole_loop.iter().chain(&dom.rim) {
            state[v as usize] = ReliefState::Invalid;
        }
        // Where S has collapsed (a thin feature smoothed to a point), δS divides by a vanishing
        // area: its relief is no data either (§2.5's guard against degenerate triangles).
        let collapsed = collapsed_vertices(&dom.positions[..nr], &region_topo, &s, &dom.topology);
        let mut dropped = 0;
        for &v in &collapsed {
            if state[v] == ReliefState::Known {
                state[v] = ReliefState::Invalid;
                dropped += 1;
            }
        }
        if dropped > 0 {
            patch.warnings.push(format!(
                "{dropped} surrounding vertex(es) where the coarse surface collapsed (a feature thinner than the signature window) are not used as exemplars"
            ));
        }
        // Or, with `loop_relief: synthesized`, the loop's full-ring relief is synthesized first.
        let loop_syn = params.loop_relief == LoopRelief::Synthesized;
        if loop_syn {
            for &v in &dom.hole_loop {
                state[v as usize] = ReliefState::Unknown;
            }
        }
        let relief: Vec<Vec3> = (0..nd)
            .map(|v| {
                if state[v] == ReliefState::Known {
                    frames[v] * (delta_o[v] - delta_s[v])
                } else {
                    Vec3::zeros()
                }
            })
            .collect();
        let (spiral, ring) = hole_rings(&dom);
        let order = if loop_syn {
            dom.hole_loop.iter().copied().chain(spiral).collect()
        } else {
            spiral
        };
        // A narrow region (a small hole, a surface that runs out) may hold no complete window of
        // the requested size: shrink the window, and say so.
        let mut signature = params.signature.clone();
        let synth = loop {
            let input = SynthesisInput {
                topo: &dom.topology,
                uv: &uv,
                jacobians: &jac2,
                relief: relief.clone(),
                state: state.clone(),
                ring: &ring,
                unit,
                rim_rings: ((signature.size / 2) as f64 * spacing).round() as usize,
            };
            match synthesize(input, &signature, params.search, params.order, &order, canceled) {
                Err(SynthesisError::NoExemplar(n)) if n > 3 => {
                    signature.size = n - 2;
                    patch.warnings.push(format!(
                        "no complete {n}×{n} signature window around the hole; using {0}×{0}",
                        signature.size
                    ));
                }
                other => break other.map_err(|e| e.to_string())?,
            }
        };
        times.push(StageTime {
            stage: Stage::Synthesize.name(),
            seconds: t.elapsed().as_secs_f64(),
        });

        // Net sources in the synthesized relief (half a dome copied next to the other half of
        // another) integrate into a broad bulge or dip: remove the relief's low-pass deviation
        // from the exemplars' mean inside the hole. A complete feature's Laplacian integrates to
        // ≈ 0 and passes untouched. (The stage includes any wait for the factorizations.)
        let t = begin(Stage::Highpass)?;
        let (lowpass, reconstruction) = factoring.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        let lowpass = lowpass.map_err(|e| format!("relief low-pass: {e}"))?;
        let reconstruction = reconstruction.map_err(|e| format!("reconstruction: {e}"))?;
        let mut synth_relief = synth.relief.clone();
        {
            let (sum, count) = (0..nd)
                .filter(|&v| state[v] == ReliefState::Known)
                .fold((Vec3::zeros(), 0usize), |(a, c), v| (a + synth_relief[v], c + 1));
            let mean = if count > 0 { sum / count as f64 } else { Vec3::zeros() };
            let dev: Vec<Vec3> = (0..nd)
                .map(|v| {
                    if state[v] == ReliefState::Invalid {
                        Vec3::zeros()
                    } else {
                        synth_relief[v] - mean
                    }
                })
                .collect();
            let low = lowpass.apply(&dev).map_err(|e| format!("relief low-pass: {e}"))?;
            for v in nr..nd {
                synth_relief[v] -= low[v];
            }
            if loop_syn {
                for &l in &dom.hole_loop {
                    synth_relief[l as usize] -= low[l as usize];
                }
            } else {
                // The loop's relief (the target of the seam rows): the mean of its neighbours',
                // the surface's on one side and the synthesized on the other.
                for &l in &dom.hole_loop {
                    let nb: Vec<u32> = dom
                        .topology
                        .neighbors(l)
                        .into_iter()
                        .filter(|&u| state[u as usize] != ReliefState::Invalid)
                        .collect();
                    if !nb.is_empty() {
                        synth_relief[l as usize] = nb.iter().map(|&u| synth_relief[u as usize]).sum::<Vec3>() / nb.len() as f64;
                    }
                }
            }
        }
        times.push(StageTime {
            stage: Stage::Highpass.name(),
            seconds: t.elapsed().as_secs_f64(),
        });
        // Reconstruction (DESIGN §2.8): δ = δS + Mᵀ·R on the hole, O's region fixed, weights from S.
        let t = begin(Stage::Reconstruct)?;
        let delta: Vec<Vec3> = (0..nd)
            .map(|v| {
                if v >= nr {
                    delta_s[v] + frames[v].transpose() * synth_relief[v]
                } else {
                    Vec3::zeros()
                }
            })
            .collect();
        // Reference low-pass surface: the coarse fill itself. (Carrying it to O's boundary with
        // the harmonic extension of O − S would spread the loop's mean relief over the whole hole:
        // a loop that runs between sparse domes would sink the fill to the domes' base.) Near
        // the loop the solution blends from O's anchors to S within ≈ one cut-off length.
        let reference = &s;
        // Seam rows: each loop vertex's full-ring Laplacian should be δS plus its synthesized
        // relief, like any hole vertex's.
        let seam_targets: Vec<Vec3> = seam_loop
            .iter()
            .map(|&(l, a)| (delta_s[l as usize] + frames[l as usize].transpose() * synth_relief[l as usize]) * a)
            .collect();
        let mut x = dom.positions.clone();
        reconstruction
            .solve(&delta, reference, &seam_targets, &mut x)
            .map_err(|e| format!("reconstruction: {e}"))?;
        times.push(StageTime {
            stage: Stage::Reconstruct.name(),
            seconds: t.elapsed().as_secs_f64(),
        });
        Ok((normals, ring, x, synth, state))
    })?;

    // The integrated relief is blurred, lower than the surroundings' and may spike: give the
    // hole vertices their sources' heights, then match the heights' distribution to the
    // exemplars' (heights.rs); both centred and ramped in over one window.
    let mut withheld = Vec::new();
    if params.copy_heights || params.height_match {
        let t = begin(Stage::Heights)?;
        let frame = HeightFrame {
            s: &s,
            o: &dom.positions,
            normals: &normals,
            topo: &dom.topology,
            n_region: nr,
            ring: &ring,
            // One window's extent, in rings.
            ramp_rings: ((params.signature.size - 1) as f64 * spacing).round() as usize,
        };
        if params.copy_heights {
            withheld = copy_source_heights(&frame, &mut x, &synth.sources).1;
        }
        if params.height_match {
            let exemplar: Vec<bool> = state.iter().map(|&st| st == ReliefState::Known).collect();
            match_relief_heights(&frame, &mut x, &exemplar);
        }
        times.push(StageTime {
            stage: Stage::Heights.name(),
            seconds: t.elapsed().as_secs_f64(),
        });
    }

    let t = begin(Stage::Relax)?;
    relax_tangential(&mut x, &dom.topology, nr, params.smoothing.relax_iterations);
    times.push(StageTime {
        stage: Stage::Relax.name(),
        seconds: t.elapsed().as_secs_f64(),
    });

    // A rim smoother than the surface's own edges near the hole takes back part of its first
    // ring's copied heights; rim edges sharper than them are faired toward it.
    let seam_domain = SeamDomain {
        faces: &dom.faces,
        n_region_faces: dom.n_region_faces,
        topo: &dom.topology,
        n_region: nr,
        hole_loop: &dom.hole_loop,
        ring: &ring,
    };
    let (mut sharpened, mut faired_edges) = (0.0, 0);
    // The region never moves: one reference for both steps and the report.
    let reference = reference_dihedral(&seam_domain, &x);
    if let (true, Some(limit)) = (params.seam_repair, reference) {
        let t = begin(Stage::Seam)?;
        if !withheld.is_empty() {
            sharpened = sharpen_rim(&seam_domain, &mut x, &withheld, limit);
        }
        faired_edges = repair_seam_kinks(&seam_domain, &mut x, limit).map_err(|e| format!("seam repair: {e}"))?;
        times.push(StageTime {
            stage: Stage::Seam.name(),
            seconds: t.elapsed().as_secs_f64(),
        });
    }
    let rim = reference
        .zip(rim_percentile(&seam_domain, &x))
        .map(|(surroundings_deg, rim_deg)| RimReport {
            surroundings_deg,
            rim_deg,
            sharpened,
            faired_edges,
        });

    patch.new_positions.copy_from_slice(&x[nr..]);
    patch.stage_times.extend(times);
    let debug = params.debug_intermediates.then(|| ReliefDebug {
        coarse: Mesh::new(s.clone(), dom.faces.clone()),
        relief: synth.relief.clone(),
    });
    Ok((
        ReliefInfo {
            offset_radius: dom.radius,
            area_ratio: dom.area_ratio,
            exemplars: synth.exemplars,
            sample_spacing: spacing,
            smoothing: smoothing.method,
            domain_vertices: nd,
            rim,
        },
        debug,
    ))
}

/// A region vertex whose area on S is below this share of its area on O lies where the
/// smoothing collapsed the surface. Measured on the interior region vertices: the public
/// cases' smallest ratio is 0.12 (the dragon scan; the synthetic cases 0.69–1.0), a thin
/// feature smoothed to a point reaches 1e-5 (bench/other_scans.py, README).
const COLLAPSED_AREA_RATIO: f64 = 0.1;

/// Region vertices (local indices below `o.len()`) whose one-ring area on S has shrunk below
/// [`COLLAPSED_AREA_RATIO`] of their area on O.
fn collapsed_vertices(o: &[Vec3], region_topo: &Topology, s: &[Vec3], topo: &Topology) -> Vec<usize> {
    let area_o = vertex_areas(o, region_topo);
    let area_s = vertex_areas(s, topo);
    (0..o.len()).filter(|&v| area_s[v] < COLLAPSED_AREA_RATIO * area_o[v]).collect()
}

/// Hole vertices breadth-first from the loop inward (the thesis' spiral), and each domain
/// vertex's ring: its edge distance from the loop through the hole (0 on the loop,
/// `usize::MAX` in the region and for hole vertices the walk does not reach).
fn hole_rings(dom: &Domain) -> (Vec<u32>, Vec<usize>) {
    let nr = dom.n_region as u32;
    let mut ring = vec![usize::MAX; dom.positions.len()];
    let mut queue: VecDeque<u32> = VecDeque::new();
    for &v in &dom.hole_loop {
        ring[v as usize] = 0;
        queue.push_back(v);
    }
    let mut order = Vec::new();
    while let Some(v) = queue.pop_front() {
        for u in dom.topology.neighbors(v) {
            if u >= nr && ring[u as usize] == usize::MAX {
                ring[u as usize] = ring[v as usize] + 1;
                order.push(u);
                queue.push_back(u);
            }
        }
    }
    // vertices not reached through the loop (should not happen in a disk) go last
    for v in nr..dom.positions.len() as u32 {
        if ring[v as usize] == usize::MAX {
            order.push(v);
        }
    }
    (order, ring)
}

/// Tangential relaxation of vertices `first..`: each moves half-way toward its neighbours'
/// centroid, projected onto its tangent plane (DESIGN §2.8), so that faces compressed next to
/// the anchors even out without flattening the relief.
fn relax_tangential(x: &mut [Vec3], topo: &Topology, first: usize, iterations: usize) {
    for _ in 0..iterations {
        let normals = vertex_normals(x, topo);
        let prev = x.to_vec();
        for v in first..x.len() {
            let nb = topo.neighbors(v as u32);
            if nb.is_empty() {
                continue;
            }
            let c = nb.iter().map(|&u| prev[u as usize]).sum::<Vec3>() / nb.len() as f64;
            let d = c - prev[v];
            let n = normals[v];
            x[v] = prev[v] + (d - n * n.dot(&d)) * 0.5;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::square_grid;

    #[test]
    fn collapsed_vertices_are_where_s_shrank_to_a_point() {
        let o = square_grid(9, 9, 1.0);
        let topo = Topology::build(o.positions.len(), &o.faces).unwrap();
        // An untouched S, and one shrunk uniformly by half (areas ×0.25): nothing collapsed.
        assert!(collapsed_vertices(&o.positions, &topo, &o.positions, &topo).is_empty());
        let half: Vec<Vec3> = o.positions.iter().map(|p| p * 0.5).collect();
        assert!(collapsed_vertices(&o.positions, &topo, &half, &topo).is_empty());
        // A 5 × 5 block pulled to within 1e-3 of its centre: the 3 × 3 inside it, whose rings
        // lie in the block, collapse; vertices outside the block do not.
        let centre = o.positions[4 * 10 + 4];
        let mut s = o.positions.clone();
        let block = |i: usize, j: usize| (2..7).contains(&i) && (2..7).contains(&j);
        for j in 0..10 {
            for i in 0..10 {
                if block(i, j) {
                    s[j * 10 + i] = centre + (s[j * 10 + i] - centre) * 1e-3;
                }
            }
        }
        let c = collapsed_vertices(&o.positions, &topo, &s, &topo);
        for j in 0..10 {
            for i in 0..10 {
                let inner = (3..6).contains(&i) && (3..6).contains(&j);
                if inner {
                    assert!(c.contains(&(j * 10 + i)), "({i}, {j}) is collapsed");
                }
                if !block(i, j) {
                    assert!(!c.contains(&(j * 10 + i)), "({i}, {j}) outside the block is not");
                }
            }
        }
    }
}
