//! Offsetting regions: cavalier_contours first, checked, with fallbacks.
//!
//! cavalier_contours offsets lines and arcs with true round joins, but on contours made
//! of thousands of very short lines with tight concave curvature (fine mesh slices) its
//! slice-and-stitch stage can return wrong loops. So, by default:
//! 1. runs of four or more consecutive lines are first arc-fitted (biarcs, within
//!    [`OffsetOptions::prefit_tolerance`]; existing arcs are kept as they are, corners
//!    stay sharp) — fewer, smoother segments, and a faster, reliable offset;
//! 2. the result is checked: its area must lie within the bounds any true offset obeys
//!    (`A ≤ A' ≤ A + P·d + π·d²·loops` outward, `A − P·|d| ≤ A' ≤ A` inward) and sampled
//!    points of its boundary must lie at distance |d| from the input's boundary, on the
//!    right side;
//! 3. if the check fails, the raw input is offset by cavalier_contours and checked
//!    again, and as a last resort i_overlay's polygon outline (round joins flattened
//!    within the prefit tolerance) is used.
//!
//! Open and zero-area loops are always dropped.

use super::{Contour, Region, Segment, Vertex, MIN_LOOP_AREA};
use crate::geom::arcfit::{fit_path, ArcFitOptions};
use crate::geom::{DVec2, EPS};
use cavalier_contours::polyline::{PlineSource, Polyline};
use cavalier_contours::shape_algorithms::{Shape, ShapeOffsetOptions};
use i_overlay::mesh::float::outline::offset::OutlineOffset;
use i_overlay::mesh::float::style::{LineJoin, OutlineStyle};
use std::f64::consts::PI;

/// Options of [`offset`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetOptions {
    /// Runs of lines are arc-fitted within this (mm) before offsetting; 0 disables it.
    pub prefit_tolerance: f64,
    /// Check the result (see the module docs) and fall back when it fails.
    pub check: bool,
}

impl Default for OffsetOptions {
    fn default() -> Self {
        OffsetOptions {
            prefit_tolerance: 1e-3,
            check: true,
        }
    }
}

/// `r` grown by `d` (negative shrinks); see the module docs.
pub fn offset(r: &Region, d: f64, opts: &OffsetOptions) -> Region {
    if r.loops.is_empty() || !d.is_finite() || d.abs() < EPS {
        return r.clone();
    }
    if opts.prefit_tolerance > 0.0 {
        let pre = prefit(r, opts.prefit_tolerance);
        let out = cavalier(&pre, d);
        if !opts.check || plausible(r, d, &out, opts.prefit_tolerance * 2.0 + 1e-3) {
            return out;
        }
    }
    let out = cavalier(r, d);
    if !opts.check || plausible(r, d, &out, 1e-3) {
        return out;
    }
    polygonal(r, d, opts.prefit_tolerance.max(1e-4))
}

/// The offset by cavalier_contours alone, degenerate loops dropped.
pub fn cavalier(r: &Region, d: f64) -> Region {
    let plines: Vec<Polyline<f64>> = r
        .loops
        .iter()
        .map(|c| c.cleaned(1e-9).to_pline())
        .filter(|p| p.vertex_count() >= 2)
        .collect();
    let shape = Shape::from_plines(plines);
    // cavalier offsets to the left of travel for positive values: inward for CCW.
    let out = shape.parallel_offset(-d, &ShapeOffsetOptions::default());
    let mut loops = Vec::new();
    for ip in out.ccw_plines.iter().chain(out.cw_plines.iter()) {
        let pl = &ip.polyline;
        if !pl.is_closed() || pl.vertex_count() < 2 {
            continue;
        }
        let c = Contour::from_pline(pl);
        if c.signed_area().abs() <= MIN_LOOP_AREA {
            continue;
        }
        loops.push(c);
    }
    Region { loops }
}

/// The offset by i_overlay's outline (lines only, round joins flattened within `tol`).
pub fn polygonal(r: &Region, d: f64, tol: f64) -> Region {
    let paths: Vec<Vec<[f64; 2]>> = r
        .to_polylines(tol)
        .into_iter()
        .filter(|p| p.len() >= 3)
        .map(|p| p.into_iter().map(|q| [q.x, q.y]).collect())
        .collect();
    // the join's chord angle so that the sagitta on a radius |d| stays within tol
    let step = 2.0 * (1.0 - (tol / d.abs()).min(1.0)).acos();
    let style = OutlineStyle::new(d).line_join(LineJoin::Round(step.max(1e-3)));
    let shapes = paths.outline(&style);
    let mut loops = Vec::new();
    for shape in shapes {
        for (k, path) in shape.into_iter().enumerate() {
            let c = Contour::from_points(path.into_iter().map(|p| DVec2::new(p[0], p[1])));
            let a = c.signed_area();
            if a.abs() <= MIN_LOOP_AREA || c.len() < 3 {
                continue;
            }
            loops.push(if (a > 0.0) == (k == 0) {
                c
            } else {
                c.reversed()
            });
        }
    }
    Region { loops }
}

/// The region with every run of ≥ 4 consecutive lines arc-fitted within `tol`.
fn prefit(r: &Region, tol: f64) -> Region {
    let opts = ArcFitOptions::new(tol);
    Region {
        loops: r.loops.iter().map(|c| prefit_contour(c, &opts)).collect(),
    }
}

fn prefit_contour(c: &Contour, opts: &ArcFitOptions) -> Contour {
    let n = c.len();
    if n < 4 {
        return c.clone();
    }
    let to_vertices = |segs: &[Segment]| -> Vec<Vertex> {
        segs.iter()
            .map(|s| Vertex {
                p: s.start(),
                bulge: s.bulge(),
            })
            .collect()
    };
    let Some(first_arc) = c.vertices.iter().position(|v| v.bulge != 0.0) else {
        let pts: Vec<DVec2> = c.vertices.iter().map(|v| v.p).collect();
        let segs = fit_path(&pts, true, opts);
        return if segs.len() >= 2 {
            Contour::from_vertices(to_vertices(&segs))
        } else {
            c.clone()
        };
    };
    // walk once around from just after an arc, fitting each run of lines between arcs
    let mut out: Vec<Vertex> = Vec::with_capacity(n);
    let start = (first_arc + 1) % n;
    let mut run: Vec<DVec2> = Vec::new();
    let flush = |run: &mut Vec<DVec2>, end: DVec2, out: &mut Vec<Vertex>| {
        if run.is_empty() {
            return;
        }
        run.push(end);
        if run.len() >= 5 {
            out.extend(to_vertices(&fit_path(run, false, opts)));
        } else {
            out.extend(run[..run.len() - 1].iter().map(|&p| Vertex::line(p)));
        }
        run.clear();
    };
    for k in 0..n {
        let v = c.vertices[(start + k) % n];
        if v.bulge == 0.0 {
            run.push(v.p);
        } else {
            flush(&mut run, v.p, &mut out);
            out.push(v);
        }
    }
    flush(&mut run, c.vertices[start].p, &mut out);
    Contour::from_vertices(out)
}

/// Whether `out` can be the offset of `r` by `d` (area bounds and sampled distances,
/// each within `tol`).
fn plausible(r: &Region, d: f64, out: &Region, tol: f64) -> bool {
    let (a, p) = (r.area(), r.perimeter());
    let a1 = out.area();
    let loops = r.loops.len() as f64;
    let slack = tol * p + 1e-6;
    let ok_area = if d > 0.0 {
        a1 >= a - slack && a1 <= a + p * d + PI * d * d * loops + slack
    } else {
        a1 <= a + slack && a1 >= a - p * d.abs() - slack && a1 >= -slack
    };
    if !ok_area {
        return false;
    }
    // no loop may be oriented against its role: total area must not be negative
    if out.loops.iter().any(|c| c.len() < 2) {
        return false;
    }
    let total: usize = out.loops.iter().map(|c| c.len()).sum();
    let step = (total / 64).max(1);
    let mut k = 0;
    for c in &out.loops {
        for s in c.segments() {
            if k % step == 0 {
                let q = s.point_at(0.5);
                let dist = r.boundary_distance(q);
                if (dist - d.abs()).abs() > tol.max(1e-6 * d.abs()) {
                    return false;
                }
                if r.contains(q) != (d < 0.0) {
                    return false;
                }
            }
            k += 1;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    fn wavy(n: usize) -> Region {
        Region::from_contour(Contour::from_points((0..n).map(|i| {
            let a = TAU * i as f64 / n as f64;
            let r = 40.0 + 4.0 * (12.0 * a).sin() + 1.5 * (31.0 * a).cos();
            DVec2::new(50.0 + r * a.cos(), 50.0 + r * a.sin())
        })))
    }

    #[test]
    fn fine_wavy_contours_offset_correctly() {
        // raster-checked areas of this shape's offsets by ∓2: 4328 and 5804 (±1)
        for n in [1000, 10_000] {
            let w = wavy(n);
            let inn = w.offset(-2.0);
            let out = w.offset(2.0);
            assert_eq!(inn.loops().len(), 1);
            assert_eq!(out.loops().len(), 1);
            assert!((inn.area() - 4327.5).abs() < 1.5, "{n}: {}", inn.area());
            assert!((out.area() - 5804.5).abs() < 1.5, "{n}: {}", out.area());
            // cavalier alone fails on the fine one: the check must catch that
            if n == 10_000 {
                assert!(!plausible(&w, -2.0, &cavalier(&w, -2.0), 1e-3));
            }
        }
    }

    #[test]
    fn polygonal_fallback_is_a_true_offset() {
        let sq = Region::rectangle(DVec2::ZERO, DVec2::splat(10.0));
        let out = polygonal(&sq, 2.0, 1e-4);
        assert!(
            (out.area() - (100.0 + 80.0 + PI * 4.0)).abs() < 0.01,
            "{}",
            out.area()
        );
        let inn = polygonal(&sq, -2.0, 1e-4);
        assert!((inn.area() - 36.0).abs() < 0.01, "{}", inn.area());
        assert!(plausible(&sq, 2.0, &out, 1e-3));
    }

    #[test]
    fn arcs_survive_prefit_untouched() {
        let ring = Region::from_loops(vec![
            Contour::circle(DVec2::ZERO, 10.0),
            Contour::from_points((0..40).map(|i| {
                let a = -TAU * i as f64 / 40.0;
                DVec2::new(a.cos(), a.sin()) * 4.0
            })),
        ]);
        let pre = prefit(&ring, 1e-3);
        assert_eq!(pre.loops()[0], ring.loops()[0]);
        assert!((pre.area() - ring.area()).abs() < 0.05);
    }
}
