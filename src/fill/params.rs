//! Fill parameters (DESIGN §3): JSON, every field optional, unknown fields rejected.

use serde::{Deserialize, Serialize};

use crate::mesh::io::Format;

/// What a fill produces.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Coarse fill plus relief synthesis (DESIGN §2).
    #[default]
    Relief,
    /// The smooth Liepa fill alone (DESIGN §2.4).
    Smooth,
}

/// Which boundary loops to fill.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum HoleSelection {
    /// `"auto"`: every loop not classified as an outer boundary.
    #[default]
    Auto,
    /// `{"near": [[x, y, z], …]}`: for each point, the loop nearest to it.
    Near(Vec<[f64; 3]>),
    /// `{"loops": [i, …]}`: loop indices as `meshmend holes` lists them.
    Loops(Vec<usize>),
    /// `{"max_boundary_edges": N}`: every non-outer loop with at most N boundary edges.
    MaxBoundaryEdges(usize),
}

impl Serialize for HoleSelection {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        if let HoleSelection::Auto = self {
            return s.serialize_str("auto");
        }
        let mut m = s.serialize_map(Some(1))?;
        match self {
            HoleSelection::Auto => unreachable!(),
            HoleSelection::Near(p) => m.serialize_entry("near", p)?,
            HoleSelection::Loops(l) => m.serialize_entry("loops", l)?,
            HoleSelection::MaxBoundaryEdges(n) => m.serialize_entry("max_boundary_edges", n)?,
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for HoleSelection {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        const EXPECTED: &str = r#"expected "auto", {"near": [[x,y,z],…]}, {"loops": [i,…]} or {"max_boundary_edges": N}"#;
        let v = serde_json::Value::deserialize(d)?;
        match v {
            serde_json::Value::String(s) if s == "auto" => Ok(HoleSelection::Auto),
            serde_json::Value::Object(m) if m.len() == 1 => {
                let (k, v) = m.into_iter().next().expect("one entry");
                let field = |e: serde_json::Error| D::Error::custom(format!("holes.{k}: {e}"));
                match k.as_str() {
                    "near" => Ok(HoleSelection::Near(serde_json::from_value(v).map_err(field)?)),
                    "loops" => Ok(HoleSelection::Loops(serde_json::from_value(v).map_err(field)?)),
                    "max_boundary_edges" => Ok(HoleSelection::MaxBoundaryEdges(serde_json::from_value(v).map_err(field)?)),
                    _ => Err(D::Error::custom(format!("holes: unknown key `{k}`; {EXPECTED}"))),
                }
            }
            other => Err(D::Error::custom(format!("holes: got {other}; {EXPECTED}"))),
        }
    }
}

/// How the coarse surface S is smoothed (DESIGN §2.3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SmoothingMethod {
    /// `implicit` where the surroundings' relief has a pattern scale, `explicit` where it is
    /// broadband, as a scan's is ([`super::scale::ScaleEstimate::broadband`]; implicit when
    /// `signature.spacing` is set to other than 1): a low-pass at
    /// the window's scale removes a scan's shape as well as its relief. Default: on 30 scored
    /// scan holes (bench/other_scans.py, cut_holes.py --scans, the public scans) the relief
    /// fills more than 0.1 above the smooth fill's drift_rms go from 4 to 1 and the mean
    /// drift_rms falls in each set; none of 88 synthetic cases is broadband (README,
    /// Decisions "Coarse smoothing of broadband relief").
    #[default]
    Auto,
    /// One implicit step `(I + t·L)P' = P` whose strength `t` is tied to the signature window,
    /// so that relief at the pattern scale is fully removed from S.
    Implicit,
    /// The thesis' explicit curvature flow, `iterations` steps of size `lambda`.
    Explicit,
}

/// Coarse smoothing of the working domain (DESIGN §2.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Smoothing {
    pub method: SmoothingMethod,
    /// Explicit curvature-flow iterations (thesis: 15).
    pub iterations: usize,
    /// Step size λ of `P ← P + λ·L̂(P)`, in (0, 1].
    pub lambda: f64,
    /// Tangential relaxation iterations after smoothing and after reconstruction.
    pub relax_iterations: usize,
}

impl Default for Smoothing {
    fn default() -> Self {
        Smoothing {
            method: SmoothingMethod::Auto,
            iterations: 15,
            lambda: 0.5,
            relax_iterations: 5,
        }
    }
}

/// Signature distance metric (DESIGN §2.7).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Metric {
    /// Relief direction only (the thesis' default).
    Normal,
    /// Signed relief magnitude only.
    Curvature,
    /// `weight`·direction + (1 − weight)·magnitude (magnitude scaled by the exemplars' RMS).
    /// Default: on the public cases it continues patterns better than `normal` on 4 of 5
    /// (bench/cases.py, closing note of the relief issue).
    #[default]
    Mixed,
}

/// Relief signatures (DESIGN §2.7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Signature {
    /// Window size n (odd, 3…31; thesis 11, 13 for near-regular patterns). Default 13: with
    /// copied heights, on 35 patterned holes it raises the mean pattern ratio from 0.822 (11)
    /// to 0.848 (15: 0.824) and keeps the scans' shape (15 scan holes' mean drift_rms 0.461,
    /// 2 above smooth + 0.1; 11: 0.464, 3); README, Decisions.
    pub size: usize,
    /// Nearest vertices interpolated per sample.
    pub k: usize,
    pub metric: Metric,
    /// Weight w of the normal term in the mixed metric, in [0, 1].
    pub weight: f64,
    /// Strength λ ≥ 0 of the histogram term, which penalizes candidates whose relief value
    /// the hole already holds more of than the exemplars do (0 = off). Default 0.75: on 35
    /// holes of the public patterned cases (bench/cut_holes.py --four) it raises the mean
    /// pattern ratio from 0.764 to 0.786 and detail_ratio_hp from 0.750 to 0.806, and ends a
    /// flat fill on a random-domes hole; on 15 scan holes the fills' shape stays where it was
    /// (mean drift_rms 0.447 → 0.454, smooth fills 0.491). README, Decisions.
    pub histogram: f64,
    /// Distance between a window's samples, in mean edge lengths of the surroundings, in
    /// [0.25, 8]. `None` (default): 1, or more where the surroundings' relief has a clear
    /// period longer than one window ([`super::scale`]). Whatever is tied to the window
    /// follows: the implicit smoothing of S, the minimum radius of an automatic exemplar ring,
    /// the high-pass and drift cut-offs, and the copy's and the height match's ramps.
    pub spacing: Option<f64>,
}

impl Default for Signature {
    fn default() -> Self {
        Signature {
            size: 13,
            k: 3,
            metric: Metric::Mixed,
            weight: 0.5,
            histogram: 0.75,
            spacing: None,
        }
    }
}

/// Exemplar search strategy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Search {
    /// k-coherence plus global candidates.
    #[default]
    Fast,
    /// Brute force over every exemplar (the thesis' reference).
    Exact,
}

/// The order in which hole vertices are synthesized (DESIGN §2.7).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// Breadth-first rings from the loop inward (the thesis' spiral). Default: `context` was
    /// not better across the board (closing note of the relief issue, session 3).
    #[default]
    Spiral,
    /// Most known context first: the next vertex is the one whose window has the most samples
    /// on known relief. Not the default: on 21 holes (the public patterned cases plus two more
    /// cut from each truth) it leaves the mean pattern ratio where it is (0.773 → 0.777) and
    /// sinks the bunny scan's fill (drift_rms 0.93 → 1.03, its smooth fill 0.84); README,
    /// Decisions.
    Context,
}

/// Where the hole loop's relief (the target of the seam rows, DESIGN §2.8) comes from. The
/// loop's own Laplacian is one-sided, so it is no data (§2.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LoopRelief {
    /// The mean of its neighbours' relief (the surface's on one side, the synthesized on the
    /// other). Default: it keeps the scans' shape.
    #[default]
    Neighbours,
    /// Synthesized like a hole vertex, first. On 35 patterned holes (window 11, height
    /// matching, no copied heights) it raises the mean pattern
    /// ratio from 0.799 to 0.817 and lowers the mean drift_ratio from 0.303 to 0.262, but on
    /// 15 scan holes the mean drift_rms rises from 0.460 to 0.476 (smooth fills 0.491) and 4
    /// holes instead of 2 lie above smooth + 0.1; README, Decisions.
    Synthesized,
}

/// Output file options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Output format; `None` keeps the input's (or the output path's extension).
    pub format: Option<Format>,
    pub binary: bool,
}

impl Default for Output {
    fn default() -> Self {
        Output {
            format: None,
            binary: true,
        }
    }
}

/// Every fill parameter. Unknown fields are rejected.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FillParams {
    pub mode: Mode,
    pub holes: HoleSelection,
    /// Geodesic radius of the exemplar ring around each hole; `None` grows it until the ring
    /// has 4–5× the hole's area (DESIGN §2.2).
    pub offset_radius: Option<f64>,
    pub smoothing: Smoothing,
    pub signature: Signature,
    pub search: Search,
    pub order: Order,
    pub output: Output,
    /// Give each hole vertex the height above S of the exemplar vertex it was synthesized from,
    /// after the reconstruction (relief mode; centred and ramped in, [`super::heights`]).
    /// Default on: with `height_match` (window 11), on 35 patterned holes the mean pattern ratio rises
    /// from 0.799 to 0.822 and detail_ratio_hp from 0.841 to 0.890 (holes below 0.85 / 0.8:
    /// 18 / 10 → 15 / 4); on 15 scan holes the mean drift_rms goes from 0.460 to 0.464
    /// (smooth fills 0.491), above smooth + 0.1: 2 → 3. README, Decisions.
    pub copy_heights: bool,
    /// Quantile-match the fill's relief heights above S to the surroundings' after the
    /// reconstruction (relief mode; [`super::heights`]). Default on: on 35 patterned
    /// holes (window 11, no copied heights) it raises the mean detail_ratio_hp from 0.806 to 0.841 (holes below 0.8: 19 →
    /// 10) and the mean pattern ratio from 0.786 to 0.799; README, Decisions.
    pub height_match: bool,
    /// Where the seam rows' loop relief comes from (relief mode; [`LoopRelief`]).
    pub loop_relief: LoopRelief,
    /// Make the hole's rim look like the surface's own edges near the hole (relief mode, after
    /// the relaxation; [`super::seam`]): a rim smoother than them takes back part of its first
    /// ring's copied heights, rim edges sharper than them are faired. Default on: on 50 holes,
    /// seams more than 3° above the truth's 6 → 2 (the fairing); on 65, seams more than 3°
    /// below it 16 → 9 and above it 6 → 7 (the sharpening); pattern, detail and drift
    /// unchanged.
    pub seam_repair: bool,
    /// Keep the intermediate meshes (coarse S with its fill, relief per vertex) for inspection.
    pub debug_intermediates: bool,
    /// Continuity of the smooth (Liepa) fill with the surface, as CGAL's
    /// `fairing_continuity`: `1` (default, DESIGN §2.4) fairs with Δ²x = 0, the loop and its
    /// outer ring fixed (tangent continuity); `2` with Δ³x = 0 over two outer rings (curvature
    /// continuity). `2` follows a smooth curved base much more closely (public cases,
    /// dist_rms: bunny scan 0.94 → 0.33, cylinder 0.88 → 0.61) but carries a textured rim's
    /// curvature into the hole: on 35 patterned holes the mean dist_rms rises 0.475 → 0.825, on
    /// 15 scan holes it is unchanged (0.656 → 0.653, better on 8). Used by `mode: smooth` and
    /// by the relief mode's initial fill; the relief mode's coarse surface stays
    /// tangent-continuous. README, Decisions.
    pub fairing_continuity: u8,
}

impl Default for FillParams {
    fn default() -> Self {
        FillParams {
            mode: Mode::default(),
            holes: HoleSelection::default(),
            offset_radius: None,
            smoothing: Smoothing::default(),
            signature: Signature::default(),
            search: Search::default(),
            order: Order::default(),
            output: Output::default(),
            copy_heights: true,
            height_match: true,
            loop_relief: LoopRelief::default(),
            seam_repair: true,
            debug_intermediates: false,
            fairing_continuity: 1,
        }
    }
}

/// A parameter value outside its documented range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid parameter `{field}`: {reason}")]
pub struct ParamError {
    /// The parameter's path, e.g. `signature.size` (`params` for the document as a whole).
    pub field: String,
    pub reason: String,
}

impl FillParams {
    /// Parses JSON parameters: unknown fields and wrong types are errors naming the field
    /// (its path, through `serde_path_to_error`).
    pub fn from_json(text: &str) -> Result<FillParams, ParamError> {
        let mut de = serde_json::Deserializer::from_str(text);
        let parsed: Result<FillParams, _> = serde_path_to_error::deserialize(&mut de);
        let p = parsed.map_err(|e| {
            let path = e.path().to_string();
            ParamError {
                field: if path == "." { "params".into() } else { path },
                reason: e.into_inner().to_string(),
            }
        })?;
        // Trailing characters after the object are an error, as in `serde_json::from_str`.
        de.end().map_err(|e| ParamError {
            field: "params".into(),
            reason: e.to_string(),
        })?;
        p.validate()?;
        Ok(p)
    }

    /// Checks value ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |field: &str, reason: String| {
            Err(ParamError {
                field: field.into(),
                reason,
            })
        };
        if let Some(r) = self.offset_radius
            && !(r.is_finite() && r > 0.0)
        {
            return bad("offset_radius", format!("must be a positive finite number, got {r:?}"));
        }
        let s = &self.smoothing;
        if s.iterations > 1000 {
            return bad("smoothing.iterations", format!("must be at most 1000, got {}", s.iterations));
        }
        if !(s.lambda > 0.0 && s.lambda <= 1.0) {
            return bad("smoothing.lambda", format!("must be in (0, 1], got {:?}", s.lambda));
        }
        if s.relax_iterations > 100 {
            return bad(
                "smoothing.relax_iterations",
                format!("must be at most 100, got {}", s.relax_iterations),
            );
        }
        if !(1..=2).contains(&self.fairing_continuity) {
            return bad(
                "fairing_continuity",
                format!("must be 1 (tangent) or 2 (curvature), got {}", self.fairing_continuity),
            );
        }
        let g = &self.signature;
        if g.size.is_multiple_of(2) || !(3..=31).contains(&g.size) {
            return bad("signature.size", format!("must be odd and in 3..=31, got {}", g.size));
        }
        if !(1..=16).contains(&g.k) {
            return bad("signature.k", format!("must be in 1..=16, got {}", g.k));
        }
        if !(0.0..=1.0).contains(&g.weight) {
            return bad("signature.weight", format!("must be in [0, 1], got {:?}", g.weight));
        }
        if !(0.0..=10.0).contains(&g.histogram) {
            return bad("signature.histogram", format!("must be in [0, 10], got {:?}", g.histogram));
        }
        if let Some(sp) = g.spacing
            && !(0.25..=8.0).contains(&sp)
        {
            return bad("signature.spacing", format!("must be in [0.25, 8] mean edges, got {sp:?}"));
        }
        match &self.holes {
            HoleSelection::Near(near) => {
                if near.is_empty() {
                    return bad("holes.near", "needs at least one point".into());
                }
                if near.iter().flatten().any(|c| !c.is_finite()) {
                    return bad("holes.near", "points must have finite coordinates".into());
                }
            }
            HoleSelection::Loops(loops) if loops.is_empty() => {
                return bad("holes.loops", "needs at least one loop index".into());
            }
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signature_spacing_is_automatic_by_default_and_checked_when_given() {
        assert_eq!(FillParams::default().signature.spacing, None);
        let p = FillParams::from_json(r#"{"signature": {"spacing": null}}"#).unwrap();
        assert_eq!(p.signature.spacing, None);
        let p = FillParams::from_json(r#"{"signature": {"spacing": 2.5}}"#).unwrap();
        assert_eq!(p.signature.spacing, Some(2.5));
        for bad in ["0.1", "9", "-1", "0"] {
            let e = FillParams::from_json(&format!(r#"{{"signature": {{"spacing": {bad}}}}}"#)).unwrap_err();
            assert_eq!(e.field, "signature.spacing", "{bad}: {e}");
        }
        // Type errors name the parameter's path too, and trailing text is still an error.
        let e = FillParams::from_json(r#"{"signature": {"spacing": "wide"}}"#).unwrap_err();
        assert_eq!(e.field, "signature.spacing", "{e}");
        let e = FillParams::from_json(r#"{"signature": {"size": 13, "sizes": 3}}"#).unwrap_err();
        assert_eq!(e.field, "signature.sizes", "{e}");
        let e = FillParams::from_json(r#"{"mode": "relief"} x"#).unwrap_err();
        assert_eq!(e.field, "params", "{e}");
    }

    #[test]
    fn a_rejected_number_is_echoed_in_its_shortest_form() {
        // 1e300 was echoed as 301 digits
        let e = FillParams::from_json(r#"{"signature": {"spacing": 1e300}}"#).unwrap_err();
        assert!(e.reason.ends_with("got 1e300"), "{e}");
        let e = FillParams::from_json(r#"{"offset_radius": -3}"#).unwrap_err();
        assert!(e.reason.ends_with("got -3.0"), "{e}");
    }
}
