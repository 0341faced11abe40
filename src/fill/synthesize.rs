//! Example-based relief synthesis (DESIGN §2.7).
//!
//! Every vertex has a *signature*: the tangent-space relief sampled on an n×n grid around it
//! (centre excluded), one world-space `unit` apart along its T and B axes, mapped into the
//! (u, v) square through the local Jacobian of the parameterization. Each sample interpolates
//! its k nearest vertices in (u, v) with inverse-squared-distance weights, averaging the
//! signed magnitude H = ±|R| (sign of the normal component) and the unit direction (flipped
//! to the normal side) separately. Hole vertices are visited in the thesis' rings from the
//! boundary inward (or most-known-context first, `Order::Context`); each copies the relief of
//! the exemplar whose signature is nearest over the samples known so far.
//!
//! Search: `Exact` compares every exemplar (the thesis' brute force, parallel over exemplars).
//! `Fast` compares exemplars exhaustively only for the first ring of hole vertices (whose
//! windows are mostly surrounding surface; at most the [`EXACT_RING_EXEMPLARS`] nearest in
//! (u, v)), then k-coherence candidates — the sources of already
//! synthesized neighbours shifted by the neighbour's offset, mapped between the two places
//! through their Jacobians — plus a fixed stride of global candidates. A final coherence pass
//! re-matches every hole vertex with its now complete window; after a spiral first pass it
//! visits the core (beyond half a window from the loop) from the centre out, then the outer
//! rings from the loop in ([`core_first`]). Last, each core vertex's relief becomes the mean
//! of what the windows around it propose for it ([`vote_core_relief`]).

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix2, Vector2};
use rayon::prelude::*;

use super::params::{Metric, Order, Search, Signature};
use crate::mesh::Vec3;
use crate::mesh::topology::Topology;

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
    /// Each vertex's edge distance from the hole loop through the hole (0 on the loop,
    /// `usize::MAX` in the region); orders the coherence pass.
    pub ring: &'a [usize],
    /// World-space sample spacing.
    pub unit: f64,
    /// Hole rings whose windows still reach the loop: half a window's extent, in rings (n / 2
    /// with samples one mean edge apart; more where the spacing is wider, fill/scale.rs).
    pub rim_rings: usize,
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

/// A vertex's signature window: per sample, its `k` nearest vertices with their weights, in
/// one flat array (`k` entries per sample). A sample that falls outside D has the vertex
/// `OUTSIDE` in its first entry.
struct Window {
    entries: Vec<(u32, f32)>,
    k: usize,
}

const OUTSIDE: u32 = u32::MAX;

impl Window {
    /// Each sample's neighbours, `None` outside D.
    fn samples(&self) -> impl Iterator<Item = Option<&[(u32, f32)]>> + '_ {
        self.entries.chunks_exact(self.k).map(|c| (c[0].0 != OUTSIDE).then_some(c))
    }
}

/// Lanes of the distance kernel. Sums run in this many independent accumulators, added in a
/// fixed order at the end, so that the compiler can vectorize the loop while the result stays
/// the same on every instruction set (no reassociation is left to the hardware).
const LANES: usize = 8;

/// Signatures laid out for the distance kernel: per signature `stride` slots (the window's
/// samples, padded to a multiple of [`LANES`]) of H, then of the direction's x, y and z.
struct SignatureTable {
    stride: usize,
    data: Vec<f32>,
}

impl SignatureTable {
    fn new(ns: usize) -> Self {
        SignatureTable {
            stride: ns.div_ceil(LANES) * LANES,
            data: Vec::new(),
        }
    }

    /// Appends one signature (`None`: an unknown sample, stored as zeros).
    fn push(&mut self, samples: impl IntoIterator<Item = Option<Sample>>) {
        let (st, at) = (self.stride, self.data.len());
        self.data.resize(at + 4 * st, 0.0);
        for (i, smp) in samples.into_iter().enumerate() {
            if let Some(smp) = smp {
                self.data[at + i] = smp.h;
                for c in 0..3 {
                    self.data[at + (c + 1) * st + i] = smp.d[c];
                }
            }
        }
    }

    fn get(&self, e: usize) -> &[f32] {
        &self.data[e * 4 * self.stride..(e + 1) * 4 * self.stride]
    }
}

/// A hole vertex's window as a query: its samples in the table layout, a 0/1 mask of the known
/// ones, and their count.
struct Query {
    table: SignatureTable,
    mask: Vec<f32>,
    known: usize,
}

impl Query {
    fn set(&mut self, samples: &[Option<Sample>]) {
        self.table.data.clear();
        self.table.push(samples.iter().copied());
        self.mask.clear();
        self.mask.extend(samples.iter().map(|s| if s.is_some() { 1.0 } else { 0.0 }));
        self.mask.resize(self.table.stride, 0.0);
        self.known = samples.iter().filter(|s| s.is_some()).count();
    }
}

/// `Σ mask_i · (wn·|d_i − d'_i|² + wh·|h_i − h'_i|)` between a query and one table signature,
/// or `None` as soon as the partial sum exceeds `limit` (every term is ≥ 0 and rounding is
/// monotone, so the full sum would exceed it too).
fn masked_distance(q: &Query, ex: &[f32], wn: f32, wh: f32, limit: f32) -> Option<f32> {
    let st = q.table.stride;
    let qd = q.table.get(0);
    let (qh, qx, qy, qz) = (&qd[..st], &qd[st..2 * st], &qd[2 * st..3 * st], &qd[3 * st..4 * st]);
    let (eh, ex_, ey, ez) = (&ex[..st], &ex[st..2 * st], &ex[2 * st..3 * st], &ex[3 * st..4 * st]);
    let mut acc = [0.0f32; LANES];
    let lanes_sum = |acc: &[f32; LANES]| acc.iter().fold(0.0f32, |s, &x| s + x);
    for (chunk, start) in (0..st).step_by(LANES).enumerate() {
        let r = start..start + LANES;
        let (m, a, b, c, d) = (&q.mask[r.clone()], &qh[r.clone()], &qx[r.clone()], &qy[r.clone()], &qz[r.clone()]);
        let (a2, b2, c2, d2) = (&eh[r.clone()], &ex_[r.clone()], &ey[r.clone()], &ez[r]);
        for l in 0..LANES {
            let (dx, dy, dz) = (b[l] - b2[l], c[l] - c2[l], d[l] - d2[l]);
            acc[l] += m[l] * (wn * (dx * dx + dy * dy + dz * dz) + wh * (a[l] - a2[l]).abs());
        }
        if chunk % 4 == 3 && lanes_sum(&acc) > limit {
            return None;
        }
    }
    Some(lanes_sum(&acc))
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

/// Quantile bins of the histogram term.
const HISTOGRAM_BINS: usize = 16;

/// Number of global candidates per vertex in fast search.
const GLOBAL_CANDIDATES: usize = 24;

/// Fast search matches the hole's first ring exactly, but over at most this many exemplars:
/// those nearest to the vertex in (u, v) (ties by index). Every public case (3,074 at most)
/// and benchmark hole of `bench/cut_holes.py` (3,294) has fewer, so their output is unchanged
/// (the test `large_hole_fast_search_continues_the_domes` has 5,010); on large holes the exact ring read the
/// whole exemplar table per vertex and grew as domain^1.5 (101k-vertex domain: 3.6 of the
/// synthesis' 5.5 s, bound by memory bandwidth).
const EXACT_RING_EXEMPLARS: usize = 4096;

pub fn synthesize(
    input: SynthesisInput<'_>,
    params: &Signature,
    search: Search,
    order: Order,
    hole_order: &[u32],
    canceled: &(dyn Fn() -> bool + Sync),
) -> Result<Synthesis, SynthesisError> {
    let n = params.size;
    let half = (n / 2) as i32;
    let k = params.k;
    let nv = input.uv.len();
    let tree: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(input.uv).map_err(|e| SynthesisError::Tree(format!("{e:?}")))?;
    let offsets: Vec<(f64, f64)> = (-half..=half)
        .flat_map(|b| (-half..=half).map(move |a| (a, b)))
        .filter(|&(a, b)| a != 0 || b != 0)
        .map(|(a, b)| (a as f64 * input.unit, b as f64 * input.unit))
        .collect();
    let ns = offsets.len();
    let kq = NonZero::new(k).expect("k ≥ 1");
    let known_at_start: Vec<bool> = input.state.iter().map(|&s| s == ReliefState::Known).collect();
    // Appends exactly k entries (a domain of fewer than k vertices repeats its last one with
    // weight 0, which changes no average).
    let knn_tree = |p: Vector2<f64>, out: &mut Vec<(u32, f32)>| {
        let res = tree.query(&[p.x, p.y]).nearest_n::<SquaredEuclidean<f64>>(kq).execute();
        let start = out.len();
        out.extend(res.iter().map(|r| (r.item, (1.0 / r.distance.max(1e-24)) as f32)));
        let last = out.last().map_or(0, |x| x.0);
        out.resize(start + k, (last, 0.0));
    };
    // k nearest vertices of a (u, v) point: a uniform grid over the unit square (about one
    // vertex per cell); the 3×3 block of cells around the point, else the 5×5 block, is exact
    // whenever the k-th distance is within the block's inradius, else the tree answers. Same
    // neighbours as the tree (ties broken by vertex index), several times cheaper for the n²
    // samples per vertex. (The former two vertices per cell with the 3×3 block alone took
    // 152 ms of the cylinder's synthesis against 137, the whole relief fill about 5 % more.)
    let grid = UvGrid::new(input.uv);
    let knn = |p: Vector2<f64>, out: &mut Vec<(u32, f32)>| {
        let mut best = [(f64::INFINITY, u32::MAX); UvGrid::MAX_K];
        if grid.nearest([p.x, p.y], k, &mut best) {
            out.extend(best[..k].iter().map(|&(d, u)| (u, (1.0 / d.max(1e-24)) as f32)));
        } else {
            knn_tree(p, out);
        }
    };
    // `complete_only`: an exemplar candidate, abandoned (None) at its first sample that falls
    // outside D or whose nearest vertex is not known.
    let window_of = |v: usize, complete_only: bool| -> Option<Window> {
        let c = Vector2::new(input.uv[v][0], input.uv[v][1]);
        let j = &input.jacobians[v];
        let inside = |p: &Vector2<f64>| (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y);
        if complete_only {
            // the corners leave D first
            let h = half as f64 * input.unit;
            for (a, b) in [(-h, -h), (h, -h), (-h, h), (h, h)] {
                if !inside(&(c + j * Vector2::new(a, b))) {
                    return None;
                }
            }
        }
        let mut entries = Vec::with_capacity(offsets.len() * k);
        for &(a, b) in &offsets {
            let p = c + j * Vector2::new(a, b);
            if !inside(&p) {
                if complete_only {
                    return None;
                }
                entries.resize(entries.len() + k, (OUTSIDE, 0.0));
                continue;
            }
            let first = entries.len();
            knn(p, &mut entries);
            if complete_only && !known_at_start[entries[first].0 as usize] {
                return None;
            }
        }
        Some(Window { entries, k })
    };
    let mut relief = input.relief;
    let mut state = input.state;
    let split: Vec<(f64, Vec3)> = relief.iter().map(split_relief).collect();
    let mut hs: Vec<f32> = split.iter().map(|x| x.0 as f32).collect();
    let mut ds: Vec<[f32; 3]> = split.iter().map(|x| [x.1.x as f32, x.1.y as f32, x.1.z as f32]).collect();

    let eval = |w: &Window, state: &[ReliefState], hs: &[f32], ds: &[[f32; 3]], out: &mut Vec<Option<Sample>>| {
        out.clear();
        for s in w.samples() {
            let Some(s) = s.filter(|s| state[s[0].0 as usize] == ReliefState::Known) else {
                out.push(None);
                continue;
            };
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
            out.push(Some(Sample {
                h: h / ws,
                d: [d[0] / len, d[1] / len, d[2] / len],
            }));
        }
    };

    // Exemplars: Known vertices whose every sample is present.
    let known_windows: Vec<(u32, Vec<Sample>)> = (0..nv)
        .into_par_iter()
        .filter(|&v| state[v] == ReliefState::Known)
        .filter_map(|v| {
            let w = window_of(v, true)?;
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
    // scale for the curvature term: RMS of exemplar H
    let h_scale = {
        let s: f64 = known_windows.iter().flat_map(|x| &x.1).map(|x| (x.h as f64).powi(2)).sum::<f64>() / (known_windows.len() * ns) as f64;
        (s.sqrt().max(1e-30)) as f32
    };
    let mut ex_sig = SignatureTable::new(ns);
    for (_, w) in &known_windows {
        ex_sig.push(w.iter().copied().map(Some));
    }
    drop(known_windows);
    let ne = ex_vertex.len();
    let ex_uv: Vec<[f64; 2]> = ex_vertex.iter().map(|&v| input.uv[v as usize]).collect();
    let ex_tree: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(&ex_uv).map_err(|e| SynthesisError::Tree(format!("{e:?}")))?;
    let (wn, wh) = match params.metric {
        Metric::Normal => (1.0f32, 0.0f32),
        Metric::Curvature => (0.0, 1.0),
        Metric::Mixed => (params.weight as f32, 1.0 - params.weight as f32),
    };
    // The distance of exemplar `e` to the query, times `factor`; or ∞ as soon as the partial
    // sum proves it above `bound` (every term is ≥ 0, and rounding is monotone, so a skipped
    // candidate could not have won: the search's result is that of the full comparison).
    let wh_scaled = wh / h_scale;
    let distance_within = |e: usize, q: &Query, factor: f32, bound: f32| -> f32 {
        if q.known == 0 {
            return f32::INFINITY;
        }
        let cnt = q.known as f32;
        // (sum / cnt)·factor > bound ⇔ sum > bound·cnt / factor, up to rounding: the limit is
        // widened by a relative 1e-5 so that no candidate that could win is cut short.
        let limit = if bound.is_finite() {
            bound / factor * cnt * (1.0 + 1e-5)
        } else {
            f32::INFINITY
        };
        let Some(sum) = masked_distance(q, ex_sig.get(e), wn, wh_scaled, limit) else {
            return f32::INFINITY;
        };
        // A NaN (never expected from finite relief) compares false with everything and would
        // leave no best candidate: rank it last instead.
        let d = sum / cnt;
        (if d.is_nan() { f32::INFINITY } else { d }) * factor
    };
    // Histogram term (`signature.histogram` = λ): the exemplars' H split into NB quantile bins
    // (each holds 1/NB of them); a candidate is penalized by `1 + λ·max(0, p − 1)`, p = the
    // share of the hole's copies so far in its bin over 1/NB, so that the hole's distribution
    // of relief values follows the exemplars'. Greedy growth otherwise collapses to the most
    // common content: on a hole whose rim cut no dome, random-domes filled flat.
    const NB: usize = HISTOGRAM_BINS;
    let hist_lambda = params.histogram as f32;
    let ex_bin: Vec<u8> = if hist_lambda == 0.0 {
        vec![0; ne] // every factor stays 1
    } else {
        let mut hv: Vec<f32> = ex_vertex.iter().map(|&v| hs[v as usize]).collect();
        hv.sort_unstable_by(|a, b| a.total_cmp(b));
        let edges: Vec<f32> = (1..NB).map(|i| hv[(i * hv.len() / NB).min(hv.len() - 1)]).collect();
        ex_vertex
            .iter()
            .map(|&v| edges.partition_point(|&e| e <= hs[v as usize]) as u8)
            .collect()
    };
    let mut syn_count = [0u32; NB];
    let mut syn_total = 0u32;
    let mut bin_factor = [1.0f32; NB];
    // Ties go to the lower exemplar index, whatever the order of evaluation.
    let better = |a: (f32, usize), b: (f32, usize)| if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) { b } else { a };
    // The best of a candidate list and its distance ((∞, usize::MAX) for an empty list).
    let best_of = |cands: &[usize], q: &Query, bin_factor: &[f32; NB]| -> (f32, usize) {
        let mut best = (f32::INFINITY, usize::MAX);
        for &e in cands {
            best = better(best, (distance_within(e, q, bin_factor[ex_bin[e] as usize], best.0), e));
        }
        best
    };
    // The best of a candidate list by full comparison (`better` is order-independent), every
    // chunk's bound starting from `seed`, a candidate of the list with its distance, or
    // (∞, usize::MAX) when there is none: a seed
    // close to the answer lets most candidates stop at their first partial sum. The seed is
    // one of the candidates and a pruned candidate is provably worse than a found one, so the
    // answer is that of the unseeded search.
    let best_exact = |cands: &[usize], q: &Query, bin_factor: &[f32; NB], seed: (f32, usize)| -> usize {
        cands
            .par_iter()
            .fold(
                || seed,
                |best, &e| better(best, (distance_within(e, q, bin_factor[ex_bin[e] as usize], best.0), e)),
            )
            .reduce(|| seed, better)
            .1
    };
    let all_exemplars: Vec<usize> = (0..ne).collect();
    // The EXACT_RING_EXEMPLARS exemplars nearest to vertex v in (u, v), by (distance, index).
    let mut near_buf: Vec<(f64, usize)> = Vec::new();
    let mut near_exemplars = |v: u32, out: &mut Vec<usize>| {
        let p = input.uv[v as usize];
        near_buf.clear();
        near_buf.extend(ex_vertex.iter().enumerate().map(|(e, &x)| {
            let q = input.uv[x as usize];
            ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2), e)
        }));
        let by = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        near_buf.select_nth_unstable_by(EXACT_RING_EXEMPLARS - 1, by);
        out.clear();
        out.extend(near_buf[..EXACT_RING_EXEMPLARS].iter().map(|x| x.1));
        out.sort_unstable();
    };
    let mut sources = vec![u32::MAX; nv];
    let mut evaluations = 0u64;
    let hole_windows: Vec<Window> = hole_order
        .par_iter()
        .map(|&v| window_of(v as usize, false).expect("incomplete windows are kept"))
        .collect();
    let is_hole_first_ring: Vec<bool> = hole_order
        .iter()
        .map(|&v| input.topo.neighbors(v).iter().any(|&u| state[u as usize] != ReliefState::Unknown))
        .collect();
    let mut sig = Vec::with_capacity(ns);
    let mut query = Query {
        table: SignatureTable::new(ns),
        mask: Vec::new(),
        known: 0,
    };
    let mut cands: Vec<usize> = Vec::new();
    let mut seeds: Vec<usize> = Vec::new();
    let stride = (ne / GLOBAL_CANDIDATES).max(1);
    // Coherence candidate for v from a neighbour w with source s: s shifted by (v − w).
    let coherent = |v: u32, w: u32, s: u32| -> Option<usize> {
        let target = shifted_source(input.uv, input.jacobians, v, w, s)?;
        let r = ex_tree
            .query(&[target.x, target.y])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        Some(r.item as usize)
    };
    let exemplar_index_of = |v: u32| -> Option<usize> { ex_vertex.binary_search(&v).ok() };
    let visit: Vec<usize> = match order {
        Order::Context => most_context_first(&hole_windows, hole_order, &state, nv),
        Order::Spiral => (0..hole_order.len()).collect(),
    };
    let coherence_visit: Vec<usize> = match order {
        Order::Context => visit.clone(),
        Order::Spiral => core_first(input.ring, hole_order, input.rim_rings),
    };
    for pass in 0..2 {
        let visit = if pass == 0 { &visit } else { &coherence_visit };
        for (step, &oi) in visit.iter().enumerate() {
            let v = hole_order[oi];
            if step % 64 == 0 && canceled() {
                return Err(SynthesisError::Canceled);
            }
            eval(&hole_windows[oi], &state, &hs, &ds, &mut sig);
            query.set(&sig);
            if hist_lambda > 0.0 {
                let prev = sources[v as usize];
                if prev != u32::MAX {
                    // re-matching: v's current copy does not count against its own choice
                    if let Some(pe) = exemplar_index_of(prev) {
                        syn_count[ex_bin[pe] as usize] -= 1;
                        syn_total -= 1;
                    }
                }
                for b in 0..NB {
                    let ratio = NB as f32 * (syn_count[b] + 1) as f32 / (syn_total + NB as u32) as f32;
                    bin_factor[b] = 1.0 + hist_lambda * (ratio - 1.0).max(0.0);
                }
            }
            let exact = search == Search::Exact || (pass == 0 && is_hole_first_ring[oi]);
            // k-coherence candidates: the sources of v's known neighbours shifted by the step
            // from them to v, the sources themselves, and v's own earlier source.
            let coherence_candidates = |out: &mut Vec<usize>| {
                out.clear();
                for u in input.topo.neighbors(v) {
                    let src = if state[u as usize] != ReliefState::Known {
                        continue;
                    } else if sources[u as usize] != u32::MAX {
                        sources[u as usize]
                    } else {
                        u
                    };
                    if let Some(c) = coherent(v, u, src) {
                        out.push(c);
                    }
                    if let Some(c) = exemplar_index_of(src) {
                        out.push(c);
                    }
                }
                if sources[v as usize] != u32::MAX
                    && let Some(c) = exemplar_index_of(sources[v as usize])
                {
                    out.push(c);
                }
            };
            let e = if exact {
                let pool: &[usize] = if search == Search::Exact || ne <= EXACT_RING_EXEMPLARS {
                    &all_exemplars
                } else {
                    near_exemplars(v, &mut cands);
                    &cands
                };
                // the bound's seed: the best coherence candidate that the pool holds (both
                // pools are sorted)
                coherence_candidates(&mut seeds);
                seeds.retain(|e| pool.binary_search(e).is_ok());
                seeds.sort_unstable();
                seeds.dedup();
                evaluations += (seeds.len() + pool.len()) as u64;
                let seed = best_of(&seeds, &query, &bin_factor);
                best_exact(pool, &query, &bin_factor, seed)
            } else {
                coherence_candidates(&mut cands);
                cands.extend((0..GLOBAL_CANDIDATES).map(|g| (g * stride + (v as usize % stride)) % ne));
                cands.sort_unstable();
                cands.dedup();
                evaluations += cands.len() as u64;
                best_of(&cands, &query, &bin_factor).1
            };
            let src = ex_vertex[e];
            if hist_lambda > 0.0 {
                syn_count[ex_bin[e] as usize] += 1;
                syn_total += 1;
            }
            sources[v as usize] = src;
            relief[v as usize] = relief[src as usize];
            hs[v as usize] = hs[src as usize];
            ds[v as usize] = ds[src as usize];
            state[v as usize] = ReliefState::Known;
        }
    }
    let votes = vote_core_relief(
        &VoteDomain {
            topo: input.topo,
            uv: input.uv,
            jacobians: input.jacobians,
            ring: input.ring,
            known: &known_at_start,
            relief: &relief,
        },
        hole_order,
        &sources,
        input.rim_rings,
        &knn,
    );
    for (v, r) in votes {
        relief[v as usize] = r;
    }
    Ok(Synthesis {
        relief,
        sources,
        exemplars: ne,
        distance_evaluations: evaluations,
    })
}

/// Where vertex `v` lies as seen from its neighbour `w` copied from `s`: `s`'s (u, v) plus the
/// step from `w` to `v`, taken to the world (T, B) step through `w`'s Jacobian and back to
/// (u, v) through `s`'s. `None` when `w`'s Jacobian is singular. The coherence candidates
/// and the core vote both read it.
fn shifted_source(uv: &[[f64; 2]], jacobians: &[Matrix2<f64>], v: u32, w: u32, s: u32) -> Option<Vector2<f64>> {
    let duv = Vector2::new(uv[v as usize][0] - uv[w as usize][0], uv[v as usize][1] - uv[w as usize][1]);
    let step = jacobians[w as usize].try_inverse()? * duv; // world (T, B) step at w
    Some(Vector2::new(uv[s as usize][0], uv[s as usize][1]) + jacobians[s as usize] * step)
}

/// Rings of hole vertices around a core vertex whose copies vote on its relief
/// ([`vote_core_relief`]). On the public cases and 54 holes of `bench/cut_holes.py` (28
/// patterned, 14 small, 12 scans; README, Decisions): 2 rings raised the public bricks hole's
/// pattern ratio from 0.84 to 0.91 and the 28 patterned holes' mean from 0.859 to 0.865; 3
/// rings gave the same means.
const VOTE_RINGS: usize = 2;

/// Appends the k nearest vertices of a (u, v) point with their inverse-squared-distance weights.
type KnnFn<'a> = dyn Fn(Vector2<f64>, &mut Vec<(u32, f32)>) + Sync + 'a;

/// What [`vote_core_relief`] reads: the domain's (u, v) chart, the Jacobians (columns: the
/// (u, v) step of a unit world step along T and B), each vertex's hole ring, which vertices
/// were known before synthesis, and the relief (read only where known).
struct VoteDomain<'a> {
    topo: &'a Topology,
    uv: &'a [[f64; 2]],
    jacobians: &'a [Matrix2<f64>],
    ring: &'a [usize],
    known: &'a [bool],
    relief: &'a [Vec3],
}

/// Relief voting in the hole's core, an addition to DESIGN §2.7 after the averaging step of
/// texture optimization (Kwatra et al. 2005). A hole vertex copies one exemplar's relief; its
/// neighbours copied theirs from other places when the synthesis switched patches, and the
/// reconstruction integrates the mismatch into blur and dents (lumpy brick tops). Here each
/// hole vertex `v` within [`VOTE_RINGS`] rings of a core vertex `u` (ring > `rim_rings`)
/// proposes the relief found at its source shifted by the offset from `v` to `u` (mapped
/// through both Jacobians, like a coherence candidate; the known relief interpolated there
/// with `knn`'s weights), and `u` takes the proposals' mean: where the copies are coherent they
/// all propose the same value and nothing changes, an isolated stray copy is outvoted. The
/// rings within half a window of the loop keep their copies: their windows were matched
/// against the original surface next to them, and voting them too moved the public scans'
/// seams by 1–1.5° (bunny −2.7° → −4.2°, igea +2.9° → +3.6° from the truth's). Returns the
/// voted relief of every core vertex with at least one proposal.
fn vote_core_relief(d: &VoteDomain<'_>, hole_order: &[u32], sources: &[u32], rim_rings: usize, knn: &KnnFn<'_>) -> Vec<(u32, Vec3)> {
    let inside = |p: &Vector2<f64>| (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y);
    let copied = |v: u32| sources[v as usize] != u32::MAX;
    hole_order
        .par_iter()
        .filter(|&&u| d.ring[u as usize] != usize::MAX && d.ring[u as usize] > rim_rings && copied(u))
        .filter_map(|&u| {
            // the hole vertices within VOTE_RINGS rings of u, u first
            let mut near = vec![u];
            let mut frontier = 0;
            for _ in 0..VOTE_RINGS {
                let end = near.len();
                for i in frontier..end {
                    for w in d.topo.neighbors(near[i]) {
                        if copied(w) && !near.contains(&w) {
                            near.push(w);
                        }
                    }
                }
                frontier = end;
            }
            let (mut sum, mut count) = (Vec3::zeros(), 0usize);
            let mut nb = Vec::new();
            for &v in &near {
                let Some(at) = shifted_source(d.uv, d.jacobians, u, v, sources[v as usize]) else {
                    continue;
                };
                if !inside(&at) {
                    continue;
                }
                nb.clear();
                knn(at, &mut nb);
                if !d.known[nb[0].0 as usize] {
                    continue; // the shifted source falls into the hole
                }
                let (mut r, mut wsum) = (Vec3::zeros(), 0.0f64);
                for &(x, w) in &nb {
                    if d.known[x as usize] {
                        r += d.relief[x as usize] * w as f64;
                        wsum += w as f64;
                    }
                }
                sum += r / wsum;
                count += 1;
            }
            (count > 0).then(|| (u, sum / count as f64))
        })
        .collect()
}

/// The coherence pass's order after a spiral first pass (indices into `hole_order`, which is
/// breadth-first from the loop): the core, the vertices more than `rim_rings` rings inside the
/// hole (`ring`), from the centre out; then the outer rings in the spiral order. The spiral's fronts
/// meet in the core with conflicting phases (a junction shaded renders show on voronoi and
/// noise-band): re-matched first, the centre settles on one phase and spreads it outward,
/// while the rings whose windows still reach the original surface (`rim_rings` = half a
/// window) are re-matched last, toward the rim's phase. Reversing the whole pass broke that
/// continuity (public bricks 0.90 → 0.83); README, Decisions.
fn core_first(ring: &[usize], hole_order: &[u32], rim_rings: usize) -> Vec<usize> {
    let in_core = |oi: usize| ring[hole_order[oi] as usize] > rim_rings;
    let mut order: Vec<usize> = (0..hole_order.len()).rev().filter(|&oi| in_core(oi)).collect();
    order.extend((0..hole_order.len()).filter(|&oi| !in_core(oi)));
    order
}

/// Visiting order by most known context first: the next hole vertex is the one whose window
/// has the most samples on known relief (ties: the earlier in `hole_order`). Whether a sample
/// is known depends only on which vertices were visited, not on what they copied, so the
/// order is fixed before synthesis.
fn most_context_first(windows: &[Window], hole_order: &[u32], state: &[ReliefState], nv: usize) -> Vec<usize> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    // for each vertex, the windows (with multiplicity) whose sample it is the nearest of
    let mut refs_start = vec![0u32; nv + 1];
    for w in windows {
        for smp in w.samples().flatten() {
            refs_start[smp[0].0 as usize + 1] += 1;
        }
    }
    for i in 0..nv {
        refs_start[i + 1] += refs_start[i];
    }
    let mut fill = refs_start.clone();
    let mut refs = vec![0u32; refs_start[nv] as usize];
    let mut count = vec![0u32; windows.len()];
    for (oi, w) in windows.iter().enumerate() {
        for smp in w.samples().flatten() {
            let u = smp[0].0;
            refs[fill[u as usize] as usize] = oi as u32;
            fill[u as usize] += 1;
            count[oi] += (state[u as usize] == ReliefState::Known) as u32;
        }
    }
    let mut heap: BinaryHeap<(u32, Reverse<usize>)> = (0..windows.len()).map(|oi| (count[oi], Reverse(oi))).collect();
    let mut done = vec![false; windows.len()];
    let mut order = Vec::with_capacity(windows.len());
    while let Some((c, Reverse(oi))) = heap.pop() {
        if done[oi] || c != count[oi] {
            continue;
        }
        done[oi] = true;
        order.push(oi);
        let v = hole_order[oi] as usize;
        for &r in &refs[refs_start[v] as usize..refs_start[v + 1] as usize] {
            let r = r as usize;
            if !done[r] {
                count[r] += 1;
                heap.push((count[r], Reverse(r)));
            }
        }
    }
    order
}

/// A uniform grid of the (u, v) points over the unit square, for exact small-k nearest
/// neighbours (see `synthesize`).
struct UvGrid {
    n: usize,
    h: f64,
    start: Vec<u32>,
    items: Vec<u32>,
    /// `uv` of `items`, in the same (cell) order.
    points: Vec<[f64; 2]>,
}

impl UvGrid {
    fn new(uv: &[[f64; 2]]) -> UvGrid {
        let n = ((uv.len() as f64).sqrt().ceil() as usize).clamp(1, 4096);
        let h = 1.0 / n as f64;
        let cell = |p: &[f64; 2]| {
            let (i, j) = (
                (p[0] / h).floor().clamp(0.0, (n - 1) as f64) as usize,
                (p[1] / h).floor().clamp(0.0, (n - 1) as f64) as usize,
            );
            i + n * j
        };
        let mut count = vec![0u32; n * n + 1];
        for p in uv {
            count[cell(p) + 1] += 1;
        }
        for c in 0..n * n {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; uv.len()];
        let mut points = vec![[0.0; 2]; uv.len()];
        for (v, p) in uv.iter().enumerate() {
            let c = cell(p);
            items[fill[c] as usize] = v as u32;
            points[fill[c] as usize] = *p;
            fill[c] += 1;
        }
        UvGrid {
            n,
            h,
            start: count,
            items,
            points,
        }
    }

    /// Largest k the grid answers.
    const MAX_K: usize = 8;

    /// Writes the k nearest points by (squared distance, index) into `best[..k]`; false when
    /// neither the 3×3 nor the 5×5 block of cells around the point can prove them (too few
    /// points in it, or the k-th farther than the block's inradius).
    fn nearest(&self, p: [f64; 2], k: usize, best: &mut [(f64, u32); UvGrid::MAX_K]) -> bool {
        self.nearest_in_block(p, k, 1, best) || self.nearest_in_block(p, k, 2, best)
    }

    /// [`UvGrid::nearest`] over the (2r + 1)² cells around the point's cell.
    fn nearest_in_block(&self, p: [f64; 2], k: usize, r: i64, best: &mut [(f64, u32); UvGrid::MAX_K]) -> bool {
        if k == 0 || k > UvGrid::MAX_K {
            return false;
        }
        let n = self.n as i64;
        let (ci, cj) = ((p[0] / self.h).floor() as i64, (p[1] / self.h).floor() as i64);
        *best = [(f64::INFINITY, u32::MAX); UvGrid::MAX_K];
        for j in (cj - r).max(0)..=(cj + r).min(n - 1) {
            // the block's cells of a row are contiguous in the cell order
            let (i0, i1) = ((ci - r).max(0), (ci + r).min(n - 1));
            if i0 > i1 {
                continue;
            }
            let (a, b) = (
                self.start[(i0 + n * j) as usize] as usize,
                self.start[(i1 + n * j) as usize + 1] as usize,
            );
            for (&u, q) in self.items[a..b].iter().zip(&self.points[a..b]) {
                let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
                // most points are farther than the current k-th: one comparison rejects them
                if d > best[k - 1].0 {
                    continue;
                }
                if (d, u) < best[k - 1] {
                    let mut t = k - 1;
                    while t > 0 && (d, u) < best[t - 1] {
                        best[t] = best[t - 1];
                        t -= 1;
                    }
                    best[t] = (d, u);
                }
            }
        }
        // distance from p to the block's boundary (sides at the square's edge hold no points
        // beyond, so they do not bound)
        let x0 = (ci - r) as f64 * self.h;
        let x1 = (ci + r + 1) as f64 * self.h;
        let y0 = (cj - r) as f64 * self.h;
        let y1 = (cj + r + 1) as f64 * self.h;
        let mut rad = f64::INFINITY;
        if ci - r > 0 {
            rad = rad.min(p[0] - x0);
        }
        if ci + r < n - 1 {
            rad = rad.min(x1 - p[0]);
        }
        if cj - r > 0 {
            rad = rad.min(p[1] - y0);
        }
        if cj + r < n - 1 {
            rad = rad.min(y1 - p[1]);
        }
        best[k - 1].0 <= rad * rad
    }
}

#[cfg(test)]
mod tests {
    use super::{ReliefState, UvGrid, VoteDomain, Window, most_context_first, vote_core_relief};
    use crate::mesh::Vec3;
    use crate::mesh::generate::square_grid;
    use crate::mesh::topology::Topology;
    use nalgebra::{Matrix2, Vector2};

    /// A 60 × 40 grid (unit step) with a hole of radius 8 around (15, 20) whose vertices
    /// copied the relief 25 steps to their right, a smooth analytic field; returns the pieces
    /// of a vote: topology, (u, v) = position / 60, Jacobians, rings, known flags, relief
    /// (copies in the hole), the hole's vertices and their sources.
    #[allow(clippy::type_complexity)]
    fn shifted_hole() -> (
        Topology,
        Vec<[f64; 2]>,
        Vec<Matrix2<f64>>,
        Vec<usize>,
        Vec<bool>,
        Vec<Vec3>,
        Vec<u32>,
        Vec<u32>,
    ) {
        let (nx, ny) = (60usize, 40usize);
        let m = square_grid(nx, ny, 1.0);
        let topo = Topology::build(m.positions.len(), &m.faces).unwrap();
        let uv: Vec<[f64; 2]> = m.positions.iter().map(|p| [p.x / 60.0, p.y / 60.0]).collect();
        let jac = vec![Matrix2::identity() / 60.0; uv.len()];
        let field = |p: &Vec3| Vec3::new((0.7 * p.x).sin(), (0.5 * p.y).cos(), 0.2 * p.x);
        let known: Vec<bool> = m
            .positions
            .iter()
            .map(|p| ((p.x - 15.0).powi(2) + (p.y - 20.0).powi(2)).sqrt() > 8.0)
            .collect();
        let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
        let mut sources = vec![u32::MAX; uv.len()];
        let mut hole = Vec::new();
        for j in 0..=ny {
            for i in 0..=nx {
                if !known[id(i, j) as usize] {
                    sources[id(i, j) as usize] = id(i + 25, j);
                    hole.push(id(i, j));
                }
            }
        }
        let relief: Vec<Vec3> = (0..uv.len())
            .map(|v| {
                if known[v] {
                    field(&m.positions[v])
                } else {
                    field(&m.positions[sources[v] as usize])
                }
            })
            .collect();
        // rings: edge distance from the known vertices through the hole
        let mut ring: Vec<usize> = known.iter().map(|&k| if k { usize::MAX } else { 0 }).collect();
        let mut front: Vec<u32> = (0..uv.len() as u32).filter(|&v| known[v as usize]).collect();
        let mut r = 0;
        while !front.is_empty() {
            r += 1;
            let mut next = Vec::new();
            for &a in &front {
                for b in topo.neighbors(a) {
                    if ring[b as usize] == 0 {
                        ring[b as usize] = r;
                        next.push(b);
                    }
                }
            }
            front = next;
        }
        (topo, uv, jac, ring, known, relief, hole, sources)
    }

    /// The 3 nearest (u, v) points by brute force, with inverse-squared-distance weights.
    fn brute_knn(uv: &[[f64; 2]]) -> impl Fn(Vector2<f64>, &mut Vec<(u32, f32)>) + Sync + '_ {
        move |p, out| {
            let mut all: Vec<(f64, u32)> = uv
                .iter()
                .enumerate()
                .map(|(i, q)| ((q[0] - p.x).powi(2) + (q[1] - p.y).powi(2), i as u32))
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            out.extend(all[..3].iter().map(|&(d, i)| (i, (1.0 / d.max(1e-24)) as f32)));
        }
    }

    /// Coherent copies (one shift for the whole hole) all propose what the vertex already
    /// has: the vote changes nothing, and only core vertices (beyond the rim rings) vote.
    #[test]
    fn coherent_copies_pass_the_vote_unchanged() {
        let (topo, uv, jac, ring, known, relief, hole, sources) = shifted_hole();
        let d = VoteDomain {
            topo: &topo,
            uv: &uv,
            jacobians: &jac,
            ring: &ring,
            known: &known,
            relief: &relief,
        };
        let votes = vote_core_relief(&d, &hole, &sources, 3, &brute_knn(&uv));
        let core = hole.iter().filter(|&&v| ring[v as usize] > 3).count();
        assert!(core > 20, "{core} core vertices");
        assert_eq!(votes.len(), core);
        for (v, r) in votes {
            assert!(ring[v as usize] > 3);
            assert!(
                (r - relief[v as usize]).norm() < 1e-9,
                "vertex {v}: {r:?} vs {:?}",
                relief[v as usize]
            );
        }
    }

    /// One core vertex copied from the wrong place: its neighbours' copies outvote it (its
    /// voted relief is within a tenth of the error of the coherent value), and its stray
    /// proposal moves its neighbours by less than that.
    #[test]
    fn a_stray_copy_is_outvoted() {
        let (topo, uv, jac, ring, known, mut relief, hole, mut sources) = shifted_hole();
        let u0 = *hole.iter().find(|&&v| ring[v as usize] == 6).unwrap();
        let right = relief[u0 as usize];
        // 10 rows up and 5 columns right of the coherent source: different relief
        let stray = sources[u0 as usize] + 10 * 61 + 5;
        assert!(known[stray as usize]);
        sources[u0 as usize] = stray;
        relief[u0 as usize] = relief[stray as usize];
        let wrong = relief[u0 as usize];
        let error = (wrong - right).norm();
        assert!(error > 0.5, "the stray copy differs: {error}");
        let d = VoteDomain {
            topo: &topo,
            uv: &uv,
            jacobians: &jac,
            ring: &ring,
            known: &known,
            relief: &relief,
        };
        let votes = vote_core_relief(&d, &hole, &sources, 3, &brute_knn(&uv));
        let voted = votes.iter().find(|x| x.0 == u0).unwrap().1;
        assert!(
            (voted - right).norm() < 0.1 * error,
            "voted {voted:?}, coherent {right:?}, stray {wrong:?}"
        );
        for &(v, r) in &votes {
            if v != u0 {
                assert!(
                    (r - relief[v as usize]).norm() < 0.1 * error,
                    "neighbour {v} moved by {}",
                    (r - relief[v as usize]).norm()
                );
            }
        }
    }

    /// The vertex with the most known samples goes first, ties go to the earlier one in the
    /// ring order, and visiting a vertex makes it known context for the windows that sample it.
    #[test]
    fn most_context_first_follows_the_known_samples() {
        use ReliefState::{Known, Unknown};
        let state = [Known, Known, Unknown, Unknown, Unknown];
        let w = |vs: &[u32]| Window {
            entries: vs.iter().map(|&v| (v, 1.0f32)).collect(),
            k: 1,
        };
        // ring order: vertices 2, 3, 4
        let windows = [w(&[3, 4]), w(&[0, 2]), w(&[0, 1])];
        let order = most_context_first(&windows, &[2, 3, 4], &state, 5);
        // 4 has two known samples; then 2 (one, via 4) ties with 3 (one) and is earlier; then 3
        assert_eq!(order, vec![2, 0, 1]);
        // with nothing known the ring order stands
        let none = [Unknown; 5];
        assert_eq!(most_context_first(&windows, &[2, 3, 4], &none, 5), vec![0, 1, 2]);
    }

    /// The grid's k nearest equal a brute-force sort by (squared distance, index) whenever it
    /// answers, and it answers for most queries on evenly spread points.
    #[test]
    fn uv_grid_nearest_matches_brute_force() {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        // a jittered lattice plus a dense cluster and a few duplicates
        let mut uv: Vec<[f64; 2]> = Vec::new();
        for j in 0..40 {
            for i in 0..40 {
                uv.push([
                    (i as f64 + 0.5 + 0.3 * (rnd() - 0.5)) / 40.0,
                    (j as f64 + 0.5 + 0.3 * (rnd() - 0.5)) / 40.0,
                ]);
            }
        }
        for _ in 0..200 {
            uv.push([0.3 + 0.01 * rnd(), 0.6 + 0.01 * rnd()]);
        }
        uv.push(uv[10]);
        uv.push([0.0, 1.0]);
        let grid = UvGrid::new(&uv);
        let (mut answered, mut wider) = (0, 0);
        for q in 0..2000 {
            let p = if q % 10 == 0 { uv[q % uv.len()] } else { [rnd(), rnd()] };
            for k in [1, 3, 5] {
                let mut brute: Vec<(f64, u32)> = uv
                    .iter()
                    .enumerate()
                    .map(|(i, u)| ((u[0] - p[0]).powi(2) + (u[1] - p[1]).powi(2), i as u32))
                    .collect();
                brute.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut g = [(0.0, 0); UvGrid::MAX_K];
                if grid.nearest(p, k, &mut g) {
                    answered += 1;
                    assert_eq!(g[..k].to_vec(), brute[..k].to_vec(), "query {p:?}, k = {k}");
                    if !grid.nearest_in_block(p, k, 1, &mut g) {
                        wider += 1;
                    }
                }
            }
        }
        assert!(answered > 5000, "the grid answered only {answered} of 6000 queries");
        // the 5×5 block is tested too: it answered some of the queries the 3×3 could not
        assert!(wider > 0, "no query needed the 5×5 block");
    }
}
