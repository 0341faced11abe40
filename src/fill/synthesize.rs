//! Example-based relief synthesis (DESIGN §2.7).
//!
//! Every vertex has a *signature*: the tangent-space relief sampled on an n×n grid around it
//! (centre excluded), one world-space `unit` apart along its T and B axes, mapped into the
//! (u, v) square through the local Jacobian of the parameterization. Each sample interpolates
//! its k nearest vertices in (u, v) with inverse-squared-distance weights, averaging the
//! signed magnitude H = ±|R| (sign of the normal component) and the unit direction (flipped
//! to the normal side) separately. Hole vertices are visited from the boundary inward; each
//! copies the relief of the exemplar whose signature is nearest over the samples known so far.
//!
//! Search: `Exact` compares every exemplar (the thesis' brute force, parallel over exemplars).
//! `Fast` compares every exemplar only for the first ring of hole vertices (whose windows are
//! mostly surrounding surface), then k-coherence candidates — the sources of already
//! synthesized neighbours shifted by the neighbour's offset, mapped between the two places
//! through their Jacobians — plus a fixed stride of global candidates. A final coherence pass
//! re-matches every hole vertex with its now complete window.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix2, Vector2};
use rayon::prelude::*;

use super::params::{Metric, Search, Signature};
use crate::mesh::topology::Topology;
use crate::mesh::Vec3;

/// What is known about a vertex's relief.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReliefState {
    /// Valid surrounding relief (exemplar data).
    Known,
    /// A hole vertex, not yet synthesized.
    Unknown,
    /// One-sided Laplacian (hole loop, rim of the region): never used as data (DESIGN §2.5).
    Invalid,
}

/// Inputs of the synthesis, per domain vertex.
pub struct SynthesisInput<'a> {
    pub topo: &'a Topology,
    pub uv: &'a [[f64; 2]],
    /// Columns: the (u, v) step of a unit world step along T and along B.
    pub jacobians: &'a [Matrix2<f64>],
    /// Tangent-space relief; meaningful where `state` is `Known`.
    pub relief: Vec<Vec3>,
    pub state: Vec<ReliefState>,
    /// World-space sample spacing.
    pub unit: f64,
}

/// The result: relief for every vertex (hole vertices filled) and, per hole vertex, its
/// source exemplar.
pub struct Synthesis {
    pub relief: Vec<Vec3>,
    pub sources: Vec<u32>,
    pub exemplars: usize,
    pub distance_evaluations: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum SynthesisError {
    #[error("no exemplar: no vertex of the offset region has a complete signature window (the region is too narrow for a {0}×{0} window)")]
    NoExemplar(usize),
    #[error("parameterization tree: {0}")]
    Tree(String),
    #[error("canceled")]
    Canceled,
}

/// One signature sample: `(k nearest vertex, weight)` lists, or empty when it falls outside D.
struct Window {
    samples: Vec<Vec<(u32, f32)>>,
}

/// Sample value: signed magnitude and unit direction (normal side).
#[derive(Clone, Copy, Default)]
struct Sample {
    h: f32,
    d: [f32; 3],
}

fn split_relief(r: &Vec3) -> (f64, Vec3) {
    let mag = r.norm();
    if mag <= 1e-300 {
        return (0.0, Vec3::new(0.0, 1.0, 0.0));
    }
    let dir = r / mag;
    if dir.y >= 0.0 { (mag, dir) } else { (-mag, -dir) }
}

/// Number of global candidates per vertex in fast search.
const GLOBAL_CANDIDATES: usize = 24;

pub fn synthesize(
    input: SynthesisInput<'_>,
    params: &Signature,
    search: Search,
    hole_order: &[u32],
    canceled: &(dyn Fn() -> bool + Sync),
) -> Result<Synthesis, SynthesisError> {
    let n = params.size;
    let half = (n / 2) as i32;
    let k = params.k;
    let nv = input.uv.len();
    let tree: ImmutableKdTree<f64, 2> =
        ImmutableKdTree::new_from_slice(input.uv).map_err(|e| SynthesisError::Tree(format!("{e:?}")))?;
    let offsets: Vec<(f64, f64)> = (-half..=half)
        .flat_map(|b| (-half..=half).map(move |a| (a, b)))
        .filter(|&(a, b)| a != 0 || b != 0)
        .map(|(a, b)| (a as f64 * input.unit, b as f64 * input.unit))
        .collect();
    let ns = offsets.len();
    let window_of = |v: usize| -> Window {
        let c = Vector2::new(input.uv[v][0], input.uv[v][1]);
        let j = &input.jacobians[v];
        let samples = offsets
            .iter()
            .map(|&(a, b)| {
                let p = c + j * Vector2::new(a, b);
                if !(0.0..=1.0).contains(&p.x) || !(0.0..=1.0).contains(&p.y) {
                    return Vec::new();
                }
                let res = tree.query(&[p.x, p.y]).nearest_n::<SquaredEuclidean<f64>>(NonZero::new(k).expect("k ≥ 1")).execute();
                res.iter().map(|r| (r.item as u32, (1.0 / r.distance.max(1e-24)) as f32)).collect()
            })
            .collect();
        Window { samples }
    };
    let mut relief = input.relief;
    let mut state = input.state;
    let split: Vec<(f64, Vec3)> = relief.iter().map(split_relief).collect();
    let mut hs: Vec<f32> = split.iter().map(|x| x.0 as f32).collect();
    let mut ds: Vec<[f32; 3]> = split.iter().map(|x| [x.1.x as f32, x.1.y as f32, x.1.z as f32]).collect();

    let eval = |w: &Window, state: &[ReliefState], hs: &[f32], ds: &[[f32; 3]], out: &mut Vec<Option<Sample>>| {
        out.clear();
        for s in &w.samples {
            if s.is_empty() || state[s[0].0 as usize] != ReliefState::Known {
                out.push(None);
                continue;
            }
            let (mut h, mut d, mut ws) = (0.0f32, [0.0f32; 3], 0.0f32);
            for &(v, wt) in s {
                if state[v as usize] == ReliefState::Known {
                    h += hs[v as usize] * wt;
                    for c in 0..3 {
                        d[c] += ds[v as usize][c] * wt;
                    }
                    ws += wt;
                }
            }
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-30);
            out.push(Some(Sample { h: h / ws, d: [d[0] / len, d[1] / len, d[2] / len] }));
        }
    };

    // Exemplars: Known vertices whose every sample is present.
    let known_windows: Vec<(u32, Vec<Sample>)> = (0..nv)
        .into_par_iter()
        .filter(|&v| state[v] == ReliefState::Known)
        .filter_map(|v| {
            let w = window_of(v);
            let mut vals = Vec::with_capacity(ns);
            eval(&w, &state, &hs, &ds, &mut vals);
            let all: Option<Vec<Sample>> = vals.into_iter().collect();
            all.map(|s| (v as u32, s))
        })
        .collect();
    if known_windows.is_empty() {
        return Err(SynthesisError::NoExemplar(n));
    }
    let ex_vertex: Vec<u32> = known_windows.iter().map(|x| x.0).collect();
    let ex_sig: Vec<Sample> = known_windows.into_iter().flat_map(|x| x.1).collect();
    let ne = ex_vertex.len();
    let ex_uv: Vec<[f64; 2]> = ex_vertex.iter().map(|&v| input.uv[v as usize]).collect();
    let ex_tree: ImmutableKdTree<f64, 2> =
        ImmutableKdTree::new_from_slice(&ex_uv).map_err(|e| SynthesisError::Tree(format!("{e:?}")))?;
    // scale for the curvature term: RMS of exemplar H
    let h_scale = {
        let s: f64 = ex_sig.iter().map(|x| (x.h as f64).powi(2)).sum::<f64>() / ex_sig.len() as f64;
        (s.sqrt().max(1e-30)) as f32
    };
    let (wn, wh) = match params.metric {
        Metric::Normal => (1.0f32, 0.0f32),
        Metric::Curvature => (0.0, 1.0),
        Metric::Mixed => (params.weight as f32, 1.0 - params.weight as f32),
    };
    let distance = |e: usize, sig: &[Option<Sample>]| -> f32 {
        let base = e * ns;
        let (mut sum, mut cnt) = (0.0f32, 0u32);
        for (i, s) in sig.iter().enumerate() {
            if let Some(s) = s {
                let x = &ex_sig[base + i];
                let mut t = 0.0;
                if wn > 0.0 {
                    let dd = [s.d[0] - x.d[0], s.d[1] - x.d[1], s.d[2] - x.d[2]];
                    t += wn * (dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]);
                }
                if wh > 0.0 {
                    t += wh * (s.h - x.h).abs() / h_scale;
                }
                sum += t;
                cnt += 1;
            }
        }
        if cnt == 0 { f32::INFINITY } else { sum / cnt as f32 }
    };
    let best_of = |cands: &[usize], sig: &[Option<Sample>]| -> usize {
        let mut best = (f32::INFINITY, usize::MAX);
        for &e in cands {
            let d = distance(e, sig);
            if d < best.0 || (d == best.0 && e < best.1) {
                best = (d, e);
            }
        }
        best.1
    };
    let best_exact = |sig: &[Option<Sample>]| -> usize {
        (0..ne)
            .into_par_iter()
            .map(|e| (distance(e, sig), e))
            .reduce(|| (f32::INFINITY, usize::MAX), |a, b| if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) { b } else { a })
            .1
    };
    let mut sources = vec![u32::MAX; nv];
    let mut evaluations = 0u64;
    let hole_windows: Vec<Window> = hole_order.par_iter().map(|&v| window_of(v as usize)).collect();
    let is_hole_first_ring: Vec<bool> = hole_order
        .iter()
        .map(|&v| input.topo.neighbors(v).iter().any(|&u| state[u as usize] != ReliefState::Unknown))
        .collect();
    let mut sig = Vec::with_capacity(ns);
    let mut cands: Vec<usize> = Vec::new();
    let stride = (ne / GLOBAL_CANDIDATES).max(1);
    // Coherence candidate for v from a neighbour w with source s: s shifted by (v − w).
    let coherent = |v: u32, w: u32, s: u32| -> Option<usize> {
        let jw = input.jacobians[w as usize];
        let js = input.jacobians[s as usize];
        let duv = Vector2::new(input.uv[v as usize][0] - input.uv[w as usize][0], input.uv[v as usize][1] - input.uv[w as usize][1]);
        let step = jw.try_inverse()? * duv; // world (T, B) step at w
        let target = Vector2::new(input.uv[s as usize][0], input.uv[s as usize][1]) + js * step;
        let r = ex_tree.query(&[target.x, target.y]).nearest_one::<SquaredEuclidean<f64>>().execute();
        Some(r.item as usize)
    };
    let exemplar_index_of = |v: u32| -> Option<usize> { ex_vertex.binary_search(&v).ok() };
    for pass in 0..2 {
        for (oi, &v) in hole_order.iter().enumerate() {
            if oi % 64 == 0 && canceled() {
                return Err(SynthesisError::Canceled);
            }
            eval(&hole_windows[oi], &state, &hs, &ds, &mut sig);
            let exact = search == Search::Exact || (pass == 0 && is_hole_first_ring[oi]);
            let e = if exact {
                evaluations += ne as u64;
                best_exact(&sig)
            } else {
                cands.clear();
                for u in input.topo.neighbors(v) {
                    let src = if state[u as usize] != ReliefState::Known {
                        continue;
                    } else if sources[u as usize] != u32::MAX {
                        sources[u as usize]
                    } else {
                        u
                    };
                    if let Some(c) = coherent(v, u, src) {
                        cands.push(c);
                    }
                    if let Some(c) = exemplar_index_of(src) {
                        cands.push(c);
                    }
                }
                if sources[v as usize] != u32::MAX {
                    if let Some(c) = exemplar_index_of(sources[v as usize]) {
                        cands.push(c);
                    }
                }
                cands.extend((0..GLOBAL_CANDIDATES).map(|g| (g * stride + (v as usize % stride)) % ne));
                cands.sort_unstable();
                cands.dedup();
                evaluations += cands.len() as u64;
                best_of(&cands, &sig)
            };
            let src = ex_vertex[e];
            sources[v as usize] = src;
            relief[v as usize] = relief[src as usize];
            hs[v as usize] = hs[src as usize];
            ds[v as usize] = ds[src as usize];
            state[v as usize] = ReliefState::Known;
        }
    }
    Ok(Synthesis { relief, sources, exemplars: ne, distance_evaluations: evaluations })
}
