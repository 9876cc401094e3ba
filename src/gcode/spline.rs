//! LinuxCNC's splines and NURBS in the XY plane (`docs/src/gcode/g-code.adoc`, "G5 Cubic
//! Spline", "G5.1 Quadratic Spline", "G5.2 G5.3 NURBS Block"): the curves evaluated
//! exactly (de Casteljau for the Bézier splines, de Boor in homogeneous coordinates for
//! NURBS), sampled so that no chord strays further than half the tolerance from the curve,
//! and the samples fitted with lines and arcs by `toolpath::fit_moves` within the other
//! half.
//!
//! - `G5 X Y I J P Q`: a cubic Bézier from the current point to X Y; the first control
//!   point is the start plus (I, J), the second the end plus (P, Q). A G5 without I and J
//!   continues the previous G5 smoothly: (I, J) is the previous (−P, −Q).
//! - `G5.1 X Y I J`: a quadratic Bézier whose control point is the start plus (I, J).
//! - `G5.2 … G5.3`: control points with weights P (default 1) and the order L (default
//!   3) of a NURBS with a clamped uniform knot vector, starting at the current point
//!   (whose weight a `G5.2 P` without X Y sets).

use crate::geom::region::segment_distance;
use crate::toolpath::{fit_moves, Move};
use glam::{DVec2, DVec3};

/// Deepest halving of a parameter interval while sampling (2⁻²⁴ of a span).
const MAX_DEPTH: u32 = 24;

/// Spans each knot span (or the whole Bézier) is first cut into before the chords are
/// checked, so that no bend between three checked points goes unseen.
const FIRST_CUTS: usize = 4;

/// Most points one curve is sampled into (16 MiB of them). A curve needs this many only
/// when it is vast beside the tolerance or its numbers overflow (then no chord ever
/// looks flat); past it the block is refused instead of filling memory.
pub const MAX_SAMPLES: usize = 1 << 20;

/// Spline state carried between blocks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SplineState {
    /// (P, Q) of the G5 just run (mm): the next G5 without I J starts along −(P, Q).
    pub last_g5_pq: Option<DVec2>,
    /// An open G5.2 block.
    pub nurbs: Option<NurbsBlock>,
}

/// The control points of a G5.2 block read so far.
#[derive(Debug, Clone, PartialEq)]
pub struct NurbsBlock {
    /// Control points (mm, canon XY); the first is where the block started.
    pub points: Vec<DVec2>,
    pub weights: Vec<f64>,
    /// Order (degree + 1), L of the G5.2 line.
    pub order: usize,
    /// Line of the G5.2 that opened the block.
    pub line: u32,
}

/// A point of the Bézier curve with control points `ctrl` (any degree) at `t` ∈ [0, 1],
/// by de Casteljau's algorithm.
pub fn bezier(ctrl: &[DVec2], t: f64) -> DVec2 {
    let mut p: [DVec2; 4] = [DVec2::ZERO; 4];
    let n = ctrl.len().min(4);
    p[..n].copy_from_slice(&ctrl[..n]);
    for k in (1..n).rev() {
        for i in 0..k {
            p[i] = p[i].lerp(p[i + 1], t);
        }
    }
    p[0]
}

/// The clamped uniform knot vector of `n` control points and order `order`: `order`
/// zeros, the inner knots 1, 2, …, and `order` copies of the last, divided by it so the
/// parameter runs over [0, 1].
pub fn clamped_knots(n: usize, order: usize) -> Vec<f64> {
    let last = (n - order + 1) as f64;
    (0..n + order)
        .map(|i| {
            let k = if i < order {
                0.0
            } else if i >= n {
                last
            } else {
                (i + 1 - order) as f64
            };
            k / last
        })
        .collect()
}

/// A point of the NURBS curve at `u` ∈ [0, 1]: de Boor's algorithm on the weighted
/// points (x·w, y·w, w), divided by the weight at the end.
pub fn nurbs_point(
    points: &[DVec2],
    weights: &[f64],
    knots: &[f64],
    order: usize,
    u: f64,
) -> DVec2 {
    let n = points.len();
    let p = order - 1;
    // The span: knots[k] <= u < knots[k + 1], p <= k < n (the last span includes u = 1).
    let mut k = p;
    while k + 1 < n && knots[k + 1] <= u {
        k += 1;
    }
    let mut d: Vec<DVec3> = (0..=p)
        .map(|j| {
            let i = j + k - p;
            DVec3::new(
                points[i].x * weights[i],
                points[i].y * weights[i],
                weights[i],
            )
        })
        .collect();
    for r in 1..=p {
        for j in (r..=p).rev() {
            let i = j + k - p;
            let den = knots[i + p + 1 - r] - knots[i];
            let a = if den > 0.0 { (u - knots[i]) / den } else { 0.0 };
            d[j] = d[j - 1].lerp(d[j], a);
        }
    }
    let h = d[p];
    DVec2::new(h.x / h.z, h.y / h.z)
}

/// Why a curve could not be sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleError {
    /// A point of the curve is NaN or infinite (its numbers overflow).
    NotFinite,
    /// It needs more than [`MAX_SAMPLES`] points within the tolerance.
    TooManyPoints,
}

impl std::fmt::Display for SampleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SampleError::NotFinite => {
                write!(f, "the curve's numbers overflow (a point is not finite)")
            }
            SampleError::TooManyPoints => write!(
                f,
                "the curve needs more than {MAX_SAMPLES} points within the spline tolerance"
            ),
        }
    }
}

/// Points along `curve` over the parameter `breaks` (increasing, first and last the ends
/// of the curve) such that every chord is within `tolerance` of the curve at its quarter,
/// middle and three-quarter parameters; an error when a point is not finite or more than
/// [`MAX_SAMPLES`] are needed.
pub fn sample(
    curve: &dyn Fn(f64) -> DVec2,
    breaks: &[f64],
    tolerance: f64,
) -> Result<Vec<DVec2>, SampleError> {
    let first = curve(breaks[0]);
    if !first.is_finite() {
        return Err(SampleError::NotFinite);
    }
    let mut out = vec![first];
    for w in breaks.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        let mut t0 = a;
        let mut p0 = *out.last().expect("the start point");
        for c in 1..=FIRST_CUTS {
            let t1 = a + (b - a) * c as f64 / FIRST_CUTS as f64;
            let p1 = curve(t1);
            refine(curve, (t0, p0), (t1, p1), tolerance, 0, &mut out)?;
            t0 = t1;
            p0 = p1;
        }
    }
    Ok(out)
}

fn refine(
    curve: &dyn Fn(f64) -> DVec2,
    (t0, p0): (f64, DVec2),
    (t1, p1): (f64, DVec2),
    tolerance: f64,
    depth: u32,
    out: &mut Vec<DVec2>,
) -> Result<(), SampleError> {
    if !p1.is_finite() {
        return Err(SampleError::NotFinite);
    }
    let mid = 0.5 * (t0 + t1);
    let pm = curve(mid);
    let flat = depth >= MAX_DEPTH
        || [0.25, 0.75]
            .iter()
            .map(|f| curve(t0 + (t1 - t0) * f))
            .chain(std::iter::once(pm))
            .all(|q| segment_distance(q, p0, p1) <= tolerance);
    if flat {
        if out.len() >= MAX_SAMPLES {
            return Err(SampleError::TooManyPoints);
        }
        out.push(p1);
        Ok(())
    } else {
        refine(curve, (t0, p0), (mid, pm), tolerance, depth + 1, out)?;
        refine(curve, (mid, pm), (t1, p1), tolerance, depth + 1, out)
    }
}

/// A curve in the XY plane ready to be cut into canon.
pub enum Curve<'a> {
    /// Bézier control points (3 for G5.1, 4 for G5).
    Bezier(&'a [DVec2]),
    /// A G5.2 block's control points, weights and order.
    Nurbs {
        points: &'a [DVec2],
        weights: &'a [f64],
        order: usize,
    },
}

impl Curve<'_> {
    /// The curve as points within `tolerance / 2` of it.
    pub fn points(&self, tolerance: f64) -> Result<Vec<DVec2>, SampleError> {
        match *self {
            Curve::Bezier(ctrl) => sample(&|t| bezier(ctrl, t), &[0.0, 1.0], tolerance / 2.0),
            Curve::Nurbs {
                points,
                weights,
                order,
            } => {
                let knots = clamped_knots(points.len(), order);
                let mut breaks: Vec<f64> = knots[order - 1..=points.len()].to_vec();
                breaks.dedup();
                sample(
                    &|u| nurbs_point(points, weights, &knots, order, u),
                    &breaks,
                    tolerance / 2.0,
                )
            }
        }
    }

    /// Feed moves along the curve at height `z` within `tolerance` (samples within half
    /// of it, lines and arcs fitted to them within the other half); `feed` gives the
    /// feed for the curve's length (as sampled), `refused` the error for a curve that
    /// cannot be sampled.
    pub fn moves<E>(
        &self,
        z: f64,
        tolerance: f64,
        feed: impl FnOnce(f64) -> Result<f64, E>,
        refused: impl FnOnce(SampleError) -> E,
    ) -> Result<Vec<Move>, E> {
        let pts = self.points(tolerance).map_err(refused)?;
        let length: f64 = pts.windows(2).map(|w| w[0].distance(w[1])).sum();
        let feed = feed(length)?;
        let p3: Vec<DVec3> = pts.iter().map(|p| p.extend(z)).collect();
        Ok(fit_moves(&p3, tolerance / 2.0, feed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn knots_of_three_points_of_order_three_are_a_bezier() {
        assert_eq!(clamped_knots(3, 3), vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        assert_eq!(clamped_knots(4, 3), vec![0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0]);
    }

    #[test]
    fn nurbs_with_unit_weights_and_order_four_is_the_cubic_bezier() {
        let c = [
            DVec2::ZERO,
            DVec2::new(1.0, 2.0),
            DVec2::new(3.0, 2.0),
            DVec2::new(4.0, 0.0),
        ];
        let k = clamped_knots(4, 4);
        for i in 0..=10 {
            let t = i as f64 / 10.0;
            let a = nurbs_point(&c, &[1.0; 4], &k, 4, t);
            assert!(a.distance(bezier(&c, t)) < 1e-12, "t = {t}");
        }
    }

    #[test]
    fn bezier_midpoint_is_de_casteljau_by_hand() {
        // (P0 + 3 P1 + 3 P2 + P3) / 8 at t = 1/2.
        let c = [
            DVec2::ZERO,
            DVec2::new(0.0, 8.0),
            DVec2::new(8.0, 8.0),
            DVec2::new(8.0, 0.0),
        ];
        assert_eq!(bezier(&c, 0.5), DVec2::new(4.0, 6.0));
    }
}
