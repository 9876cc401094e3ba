//! Measures of a pocket's area: the smallest concave corner radius, the narrowest
//! width, whether it is a slot, and a point well inside a loop.

use crate::geom::{Contour, DVec2, Region, Segment};

/// A turn at least this sharp (degrees) at a vertex that is not part of an arc is a
/// sharp corner; smaller lone turns are taken as tessellation noise.
const SHARP_TURN_DEG: f64 = 5.0;
/// Turns above this (degrees) are corners even between equal chords.
const MAX_ARC_TURN_DEG: f64 = 50.0;

/// Smallest radius of the corners a tool cannot go round in `region`, read on its
/// loops as polylines: where the boundary turns left (the region is on the left, so these
/// are concave corners of the material around it) between two chords of nearly equal
/// length c by θ, the vertices lie on an arc of radius c / (2 sin(θ/2)) (exact for a
/// circle drawn with chords, however few); a left turn of at least
/// [`SHARP_TURN_DEG`] that is neither such a vertex nor an arc's end (half the turn of
/// its arc neighbour) is a sharp corner, radius 0. Infinite when the region has none.
pub fn corner_radius(region: &Region, tolerance: f64) -> f64 {
    let mut r = f64::INFINITY;
    for c in region.loops() {
        let l = LoopTurns::new(&c.to_polyline(tolerance * 0.1));
        let n = l.turn.len();
        for i in 0..n {
            let t = l.turn[i];
            if t <= 0.0 {
                continue;
            }
            if let Some(ri) = l.arc[i] {
                r = r.min(ri);
            } else if !l.arc_end(i) && t >= SHARP_TURN_DEG.to_radians() {
                return 0.0;
            }
        }
    }
    r
}

/// Turns and chords of one closed polyline.
struct LoopTurns {
    /// Left turn at each vertex, radians (negative: right).
    turn: Vec<f64>,
    /// Length of the segment from each vertex to the next.
    len: Vec<f64>,
    /// The arc radius at vertices between two nearly equal chords turning left.
    arc: Vec<Option<f64>>,
}

impl LoopTurns {
    fn new(p: &[DVec2]) -> Self {
        let n = p.len();
        let len: Vec<f64> = (0..n).map(|i| p[i].distance(p[(i + 1) % n])).collect();
        let turn: Vec<f64> = (0..n)
            .map(|i| {
                let a = p[i] - p[(i + n - 1) % n];
                let b = p[(i + 1) % n] - p[i];
                a.perp_dot(b).atan2(a.dot(b))
            })
            .collect();
        let max_arc = MAX_ARC_TURN_DEG.to_radians();
        let arc = (0..n)
            .map(|i| {
                let (a, b) = (len[(i + n - 1) % n], len[i]);
                let t = turn[i];
                (t > 1e-3 && t <= max_arc && (a - b).abs() <= 0.1 * a.max(b))
                    .then(|| 0.5 * (a + b) / (2.0 * (0.5 * t).sin()))
            })
            .collect();
        LoopTurns { turn, len, arc }
    }

    /// Whether vertex `i` ends an arc: across its shorter chord an arc vertex turning
    /// about twice as much.
    fn arc_end(&self, i: usize) -> bool {
        let n = self.turn.len();
        let prev = (i + n - 1) % n;
        let nb = if self.len[i] < self.len[prev] {
            (i + 1) % n
        } else {
            prev
        };
        let t = self.turn[i];
        t > 0.0
            && t <= MAX_ARC_TURN_DEG.to_radians()
            && self.arc[nb].is_some()
            && (t - 0.5 * self.turn[nb]).abs() <= 0.3 * self.turn[nb]
    }

    /// Whether segment `i` (vertex i to i+1) is a chord of a concave arc.
    fn chord(&self, i: usize) -> bool {
        self.arc[i].is_some() || self.arc[(i + 1) % self.arc.len()].is_some()
    }
}

/// The narrowest place of `region` as a diameter: for each wall (segment of its loops
/// as polylines), the largest disc inside the region that touches the wall at its
/// middle; the smallest of these, doubled. Chords of concave corner arcs are left out
/// (their limit is [`corner_radius`]) unless the region has nothing else (a round
/// pocket). At most `max_samples` walls are asked (evenly spread). Arcs are read as the
/// polylines within a tenth of `tolerance`.
pub fn min_width(region: &Region, tolerance: f64, max_samples: usize) -> f64 {
    // The discs are measured against the polylines themselves: a chord's middle lies
    // inside a true arc, so against the arc no disc would fit there.
    let region = &Region::from_polylines(region.to_polylines(tolerance * 0.1));
    let mut all: Vec<(DVec2, DVec2)> = Vec::new();
    let mut walls: Vec<(DVec2, DVec2)> = Vec::new();
    for c in region.loops() {
        let p = c.to_polyline(tolerance * 0.1);
        let l = LoopTurns::new(&p);
        for i in 0..p.len() {
            let s = (p[i], p[(i + 1) % p.len()]);
            all.push(s);
            if !l.chord(i) {
                walls.push(s);
            }
        }
    }
    let segs = if walls.is_empty() { all } else { walls };
    if segs.is_empty() {
        return 0.0;
    }
    let diag = region.bounds().size().length();
    let step = segs.len().div_ceil(max_samples.max(1)).max(1);
    let mut w = f64::INFINITY;
    for &(a, b) in segs.iter().step_by(step) {
        if a.distance(b) < 1e-9 {
            continue;
        }
        let q = 0.5 * (a + b);
        let n = (b - a).perp().normalize_or_zero();
        let fits = |r: f64| {
            let c = q + n * r;
            region.contains(c) && region.boundary_distance(c) >= r - 1e-9 * (1.0 + r)
        };
        let (mut lo, mut hi) = (0.0, diag);
        for _ in 0..48 {
            let mid = 0.5 * (lo + hi);
            if fits(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        w = w.min(2.0 * lo);
    }
    w
}

/// A slot's shape: centre line (from the middle of one end to the other: the end arc's
/// centre for a round end, half the width in from a square end) and width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotShape {
    pub start: DVec2,
    pub end: DVec2,
    pub width: f64,
    /// The two square ends' middles (the ends of the area itself), start side first.
    pub ends: [DVec2; 2],
    /// Axis and the long sides' middle points, for telling a slot from a step.
    pub sides: [DVec2; 2],
    pub axis: DVec2,
}

/// Whether `region` (one loop, arcs fitted) is a slot at least `ratio` times as long as
/// wide: inside the box along its longest straight wall, with the area and perimeter of
/// that box with square or half-round ends (within `tol` × perimeter).
pub fn slot_shape(region: &Region, ratio: f64, tol: f64) -> Option<SlotShape> {
    if region.loops().len() != 1 {
        return None;
    }
    let c = &region.loops()[0];
    let axis = c
        .segments()
        .filter(|s| matches!(s, Segment::Line { .. }))
        .max_by(|a, b| a.length().total_cmp(&b.length()))
        .map(|s| (s.end() - s.start()).normalize())?;
    let v = axis.perp();
    let pts = c.to_polyline(tol * 0.1);
    let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &pts {
        let (a, b) = (p.dot(axis), p.dot(v));
        (u0, u1, v0, v1) = (u0.min(a), u1.max(a), v0.min(b), v1.max(b));
    }
    let (w, len) = (v1 - v0, u1 - u0);
    if w.is_nan() || w <= 0.0 || len < ratio * w {
        return None;
    }
    let at = |a: f64, b: f64| axis * a + v * b;
    let vm = 0.5 * (v0 + v1);
    // a round end leaves the box's corners empty
    let round =
        |u_end: f64, inward: f64| !region.contains(at(u_end + inward * 0.05 * w, v0 + 0.05 * w));
    let (r0, r1) = (round(u0, 1.0), round(u1, -1.0));
    let nround = r0 as usize + r1 as usize;
    let half_disc = std::f64::consts::PI * w * w / 8.0;
    let want_area = w * len - nround as f64 * (w * w / 2.0 - half_disc);
    let want_perim =
        2.0 * len + 2.0 * w - nround as f64 * (2.0 * w - std::f64::consts::PI * w / 2.0);
    let perim = region.perimeter();
    let area_ok = (region.area() - want_area).abs() <= 2.0 * tol * perim;
    let perim_ok = (perim - want_perim).abs() <= 0.005 * want_perim + 8.0 * tol;
    if !(area_ok && perim_ok) {
        return None;
    }
    Some(SlotShape {
        start: at(u0 + w / 2.0, vm),
        end: at(u1 - w / 2.0, vm),
        width: w,
        ends: [at(u0, vm), at(u1, vm)],
        sides: [at(0.5 * (u0 + u1), v0), at(0.5 * (u0 + u1), v1)],
        axis,
    })
}

/// A point inside loop `c` far from its boundary: the best of a 16 × 16 grid over its
/// box (or its centre), then improved by a local search of shrinking steps.
pub fn interior_point(c: &Contour) -> DVec2 {
    let b = c.bounds();
    let inside = |p: DVec2| c.winding_number(p) != 0;
    let mut best = (f64::NEG_INFINITY, (b.min + b.max) * 0.5);
    if inside(best.1) {
        best.0 = c.distance_to(best.1);
    }
    for i in 0..16 {
        for j in 0..16 {
            let p = b.min
                + (b.max - b.min) * DVec2::new((i as f64 + 0.5) / 16.0, (j as f64 + 0.5) / 16.0);
            if inside(p) {
                let d = c.distance_to(p);
                if d > best.0 {
                    best = (d, p);
                }
            }
        }
    }
    let mut step = (b.max - b.min) / 16.0;
    for _ in 0..12 {
        let centre = best.1;
        for i in -2..=2 {
            for j in -2..=2 {
                let p = centre + step * DVec2::new(i as f64, j as f64) / 2.0;
                if inside(p) {
                    let d = c.distance_to(p);
                    if d > best.0 {
                        best = (d, p);
                    }
                }
            }
        }
        step *= 0.5;
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_and_widths_of_known_shapes() {
        // 40 x 30 with R5 corners: radius 5, narrowest 30 (by hand: the disc touching a
        // long wall's middle grows until it meets the other long wall).
        let r = Region::from_contour(Contour::rounded_rectangle(
            DVec2::ZERO,
            DVec2::new(40.0, 30.0),
            5.0,
        ));
        assert!((corner_radius(&r, 0.01) - 5.0).abs() < 1e-9);
        assert!(
            (min_width(&r, 0.01, 64) - 30.0).abs() < 1e-6,
            "{}",
            min_width(&r, 0.01, 64)
        );
        // a sharp rectangle with a square island leaving a 4 mm gap on one side
        let r = Region::from_loops(vec![
            Contour::rectangle(DVec2::ZERO, DVec2::new(40.0, 30.0)),
            Contour::rectangle(DVec2::new(10.0, 4.0), DVec2::new(30.0, 20.0)),
        ]);
        assert_eq!(corner_radius(&r, 0.01), 0.0);
        assert!(
            (min_width(&r, 0.01, 64) - 4.0).abs() < 1e-6,
            "{}",
            min_width(&r, 0.01, 64)
        );
        // R4 corners drawn with 2 and 8 chords a quarter: exact from the chords
        for k in [2, 8] {
            let c = crate::geom::extrude::polygon_rounded_rectangle(
                DVec2::ZERO,
                DVec2::new(30.0, 20.0),
                4.0,
                k,
            );
            let reg = Region::from_contour(c);
            let r = corner_radius(&reg, 0.01);
            assert!((r - 4.0).abs() < 1e-9, "{k}: {r}");
            assert!((min_width(&reg, 0.01, 64) - 20.0).abs() < 1e-6);
        }
        // a circle: no concave corner but its own radius
        let r = Region::circle(DVec2::ZERO, 3.0);
        assert!((corner_radius(&r, 0.01) - 3.0).abs() < 1e-9);
    }

    #[test]
    fn slots_and_non_slots() {
        // stadium 60 long overall, 10 wide, along a 30° axis
        let a = DVec2::from_angle(30f64.to_radians());
        let (p, q) = (DVec2::new(5.0, 5.0), DVec2::new(5.0, 5.0) + a * 50.0);
        let n = a.perp() * 5.0;
        let stadium = Contour::from_vertices(vec![
            crate::geom::Vertex {
                p: p - n,
                bulge: 0.0,
            },
            crate::geom::Vertex {
                p: q - n,
                bulge: 1.0,
            },
            crate::geom::Vertex {
                p: q + n,
                bulge: 0.0,
            },
            crate::geom::Vertex {
                p: p + n,
                bulge: 1.0,
            },
        ]);
        let s = slot_shape(&Region::from_contour(stadium), 2.0, 0.01).unwrap();
        assert!((s.width - 10.0).abs() < 2e-3);
        let ends = [s.start, s.end];
        // the ends' arcs are flattened within a tenth of the tolerance to measure them
        assert!(ends.iter().any(|e| (*e - p).length() < 2e-3), "{s:?}");
        assert!(ends.iter().any(|e| (*e - q).length() < 2e-3), "{s:?}");
        // a square-ended slot: centre line half the width in from each end
        let r = Region::rectangle(DVec2::ZERO, DVec2::new(8.0, 40.0));
        let s = slot_shape(&r, 2.0, 0.01).unwrap();
        assert!((s.width - 8.0).abs() < 1e-9 && ((s.end - s.start).length() - 32.0).abs() < 1e-9);
        // too short, and an L shape inside a long box
        assert!(slot_shape(
            &Region::rectangle(DVec2::ZERO, DVec2::new(40.0, 30.0)),
            2.0,
            0.01
        )
        .is_none());
        let l = Region::from_polylines([vec![
            DVec2::ZERO,
            DVec2::new(40.0, 0.0),
            DVec2::new(40.0, 10.0),
            DVec2::new(5.0, 10.0),
            DVec2::new(5.0, 5.0),
            DVec2::new(0.0, 5.0),
        ]]);
        assert!(slot_shape(&l, 2.0, 0.01).is_none());
    }

    #[test]
    fn interior_point_of_an_l_is_inside() {
        let c = Contour::from_points([
            DVec2::ZERO,
            DVec2::new(40.0, 0.0),
            DVec2::new(40.0, 4.0),
            DVec2::new(4.0, 4.0),
            DVec2::new(4.0, 40.0),
            DVec2::new(0.0, 40.0),
        ]);
        let p = interior_point(&c);
        assert!(c.winding_number(p) != 0 && c.distance_to(p) > 1.5);
    }
}
