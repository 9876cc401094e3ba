//! Boolean operations on regions (union, difference, intersection, xor) with i_overlay.
//!
//! i_overlay works on polygons, so arcs are flattened first with chords that stay within
//! the given tolerance of the true arc ([`DEFAULT_BOOLEAN_TOLERANCE`] for the short-hand
//! methods); results are line-only regions (run them through `geom::arcfit` to recover
//! arcs). Inputs are filled by the non-zero rule, so a self-intersecting or overlapping
//! input is read as the union of what it encloses. Zero-area loops are dropped.

use super::{Contour, Region, MIN_LOOP_AREA};
use crate::geom::DVec2;
use i_overlay::core::fill_rule::FillRule;
use i_overlay::core::overlay_rule::OverlayRule;
use i_overlay::float::single::SingleFloatOverlay;

/// Chordal tolerance (mm) used to flatten arcs by [`Region::union`] and friends.
pub const DEFAULT_BOOLEAN_TOLERANCE: f64 = 1e-3;

/// Which boolean operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BooleanOp {
    /// Points in either.
    Union,
    /// Points in the first and not in the second.
    Difference,
    /// Points in both.
    Intersection,
    /// Points in exactly one.
    Xor,
}

fn to_paths(r: &Region, tolerance: f64) -> Vec<Vec<[f64; 2]>> {
    r.loops()
        .iter()
        .map(|c| {
            c.to_polyline(tolerance)
                .into_iter()
                .map(|p| [p.x, p.y])
                .collect::<Vec<_>>()
        })
        .filter(|p: &Vec<[f64; 2]>| p.len() >= 3)
        .collect()
}

/// `a op b`, arcs flattened within `tolerance`.
pub fn boolean(a: &Region, b: &Region, op: BooleanOp, tolerance: f64) -> Region {
    let pa = to_paths(a, tolerance);
    let pb = to_paths(b, tolerance);
    let rule = match op {
        BooleanOp::Union => OverlayRule::Union,
        BooleanOp::Difference => OverlayRule::Difference,
        BooleanOp::Intersection => OverlayRule::Intersect,
        BooleanOp::Xor => OverlayRule::Xor,
    };
    let shapes = pa.overlay(&pb, rule, FillRule::NonZero);
    from_shapes(shapes)
}

/// The union of all `paths` (any orientation, overlapping allowed) by the non-zero rule.
pub fn union_polylines(paths: &[Vec<DVec2>]) -> Region {
    let p: Vec<Vec<[f64; 2]>> = paths
        .iter()
        .filter(|p| p.len() >= 3)
        .map(|p| p.iter().map(|q| [q.x, q.y]).collect())
        .collect();
    let empty: Vec<Vec<[f64; 2]>> = Vec::new();
    from_shapes(p.overlay(&empty, OverlayRule::Subject, FillRule::NonZero))
}

/// Converts i_overlay shapes (outer first, then its holes) into a region, orienting each
/// loop and dropping degenerate ones.
fn from_shapes(shapes: Vec<Vec<Vec<[f64; 2]>>>) -> Region {
    let mut loops = Vec::new();
    for shape in shapes {
        for (k, path) in shape.into_iter().enumerate() {
            let c = Contour::from_points(path.into_iter().map(|p| DVec2::new(p[0], p[1])));
            let a = c.signed_area();
            if a.abs() <= MIN_LOOP_AREA || c.len() < 3 {
                continue;
            }
            let want_ccw = k == 0;
            loops.push(if (a > 0.0) == want_ccw {
                c
            } else {
                c.reversed()
            });
        }
    }
    Region::from_oriented_loops(loops)
}

impl Region {
    /// Points in `self` or `other`.
    pub fn union(&self, other: &Region) -> Region {
        boolean(self, other, BooleanOp::Union, DEFAULT_BOOLEAN_TOLERANCE)
    }
    /// Points in `self` and not in `other`.
    pub fn difference(&self, other: &Region) -> Region {
        boolean(
            self,
            other,
            BooleanOp::Difference,
            DEFAULT_BOOLEAN_TOLERANCE,
        )
    }
    /// Points in both.
    pub fn intersection(&self, other: &Region) -> Region {
        boolean(
            self,
            other,
            BooleanOp::Intersection,
            DEFAULT_BOOLEAN_TOLERANCE,
        )
    }
    /// Points in exactly one.
    pub fn xor(&self, other: &Region) -> Region {
        boolean(self, other, BooleanOp::Xor, DEFAULT_BOOLEAN_TOLERANCE)
    }
    /// The region re-read by the non-zero rule: overlapping or self-intersecting loops
    /// become a clean region (arcs flattened within `tolerance`).
    pub fn normalized(&self, tolerance: f64) -> Region {
        boolean(self, &Region::new(), BooleanOp::Union, tolerance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_squares() {
        let a = Region::rectangle(DVec2::ZERO, DVec2::splat(10.0));
        let b = Region::rectangle(DVec2::splat(5.0), DVec2::splat(15.0));
        assert!((a.union(&b).area() - 175.0).abs() < 1e-6);
        assert!((a.intersection(&b).area() - 25.0).abs() < 1e-6);
        assert!((a.difference(&b).area() - 75.0).abs() < 1e-6);
        assert!((a.xor(&b).area() - 150.0).abs() < 1e-6);
        let hole = Region::rectangle(DVec2::splat(2.0), DVec2::splat(8.0));
        let ring = a.difference(&hole);
        assert_eq!(ring.outers().count(), 1);
        assert_eq!(ring.holes().count(), 1);
        assert!((ring.area() - 64.0).abs() < 1e-6);
    }
}
