//! Arc fitting: polylines to lines and tangent arcs within a tolerance, by biarcs.
//!
//! At every input point a tangent is estimated (the tangent of the circle through the
//! point and its two neighbours, which is exact for points sampled on a circle; the
//! segment direction at corners and open ends). Points where the polyline turns by more
//! than [`ArcFitOptions::corner_angle`] are corners and are kept sharp. Between corners,
//! the longest stretch of points that one biarc (two arcs meeting tangentially, with the
//! given end tangents — the equal-distance construction) reproduces within the
//! tolerance is taken greedily (exponential then binary search), so consecutive arcs
//! share tangents: the fitted path is G1 except at corners and where a stretch of just
//! one input segment is kept as that line. Adjacent arcs of the same circle are merged,
//! and arcs flat enough to be lines within a small part of the tolerance become lines.
//! Every input point lies within the tolerance of the output.
//!
//! Entry points: [`fit_path`] (open or closed 2D point lists → [`Segment`]s),
//! [`fit_contour`] / [`fit_region`] (loops with arcs recovered). The canon side —
//! turning a 3D polyline lying in the XY, XZ or YZ plane into `Move::Linear` and
//! `Move::Arc` — is `toolpath::fit_moves`, built on [`fit_path`].

use super::region::{Contour, Region, Segment, Vertex};
use super::{DVec2, EPS};

/// Options of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArcFitOptions {
    /// Largest distance (mm) of any input point from the fitted path.
    pub tolerance: f64,
    /// Turns sharper than this (radians) are corners, kept as they are.
    pub corner_angle: f64,
    /// Arcs of larger radius than this (mm) are written as lines.
    pub max_radius: f64,
    /// Arcs of smaller radius than this (mm) are not used.
    pub min_radius: f64,
}

impl ArcFitOptions {
    /// Defaults with the given tolerance: corners above 30°, radii 0.01 mm to 10 m.
    pub fn new(tolerance: f64) -> Self {
        ArcFitOptions {
            tolerance,
            corner_angle: 30f64.to_radians(),
            max_radius: 10_000.0,
            min_radius: 0.01,
        }
    }
}

/// Fits lines and arcs to `points` (for `closed`, the last point connects back to the
/// first; a repeated first point at the end is ignored). The segments are contiguous
/// and start at `points[0]`.
pub fn fit_path(points: &[DVec2], closed: bool, opts: &ArcFitOptions) -> Vec<Segment> {
    let mut pts: Vec<DVec2> = Vec::with_capacity(points.len() + 1);
    for &p in points {
        if pts.last().is_none_or(|q: &DVec2| (*q - p).length() > EPS) {
            pts.push(p);
        }
    }
    if closed && pts.len() > 1 && (pts[0] - pts[pts.len() - 1]).length() <= EPS {
        pts.pop();
    }
    if pts.len() < 2 {
        return Vec::new();
    }
    let tol = opts.tolerance.max(1e-9);
    let n = pts.len();
    let corner = corners(&pts, closed, opts.corner_angle);
    // work on an open sequence: a closed loop is cut at point 0 (its seam is a break
    // for the fit, but keeps its smooth tangent unless it is a corner)
    let (seq, tangent_corner, seq_corner): (Vec<DVec2>, Vec<bool>, Vec<bool>) = if closed {
        let s: Vec<DVec2> = (0..=n).map(|k| pts[k % n]).collect();
        let c: Vec<bool> = (0..=n).map(|k| corner[k % n]).collect();
        let mut brk = c.clone();
        brk[0] = true;
        brk[n] = true;
        (s, c, brk)
    } else {
        (pts.clone(), corner.clone(), corner)
    };
    let tangents = estimate_tangents(&seq, &tangent_corner, closed);
    let mut out = Vec::new();
    let m = seq.len();
    let mut i = 0;
    while i + 1 < m {
        // the stretch may not run through a corner
        let mut limit = i + 1;
        while limit + 1 < m && !seq_corner[limit] {
            limit += 1;
        }
        let fits = |j: usize| biarc_fits(&seq, &tangents, i, j, tol * 0.8, opts).is_some();
        // exponential search for a failing length, then binary search
        let mut good = i + 1;
        let mut step = 1;
        let mut bad = None;
        while good < limit {
            let j = (i + 2 * step).min(limit);
            if fits(j) {
                good = j;
                step *= 2;
            } else {
                bad = Some(j);
                break;
            }
        }
        if let Some(mut hi) = bad {
            while hi - good > 1 {
                let mid = (good + hi) / 2;
                if fits(mid) {
                    good = mid;
                } else {
                    hi = mid;
                }
            }
        }
        match biarc_fits(&seq, &tangents, i, good, tol * 0.8, opts) {
            Some(segs) if good > i + 1 || segs.iter().all(|s| matches!(s, Segment::Arc { .. })) => {
                out.extend(segs)
            }
            _ => out.push(Segment::Line {
                a: seq[i],
                b: seq[good],
            }),
        }
        i = good;
    }
    merge(out, tol)
}

/// Whether each point is a corner (a turn sharper than `angle`; open ends are not).
fn corners(p: &[DVec2], closed: bool, angle: f64) -> Vec<bool> {
    let n = p.len();
    (0..n)
        .map(|i| {
            if !closed && (i == 0 || i == n - 1) {
                return false;
            }
            let a = p[(i + n - 1) % n];
            let b = p[(i + 1) % n];
            let (u, v) = (
                (p[i] - a).normalize_or_zero(),
                (b - p[i]).normalize_or_zero(),
            );
            u.dot(v).clamp(-1.0, 1.0).acos() > angle
        })
        .collect()
}

/// Unit tangent at each point of an open sequence (closed loops have their seam point
/// twice; `closed` lets smooth seams use the wrap-around neighbours).
fn estimate_tangents(p: &[DVec2], corner: &[bool], closed: bool) -> Vec<(DVec2, DVec2)> {
    // (tangent arriving, tangent leaving): they differ only at corners
    let m = p.len();
    (0..m)
        .map(|i| {
            let prev = if i > 0 {
                Some(p[i - 1])
            } else if closed && m > 2 {
                Some(p[m - 2])
            } else {
                None
            };
            let next = if i + 1 < m {
                Some(p[i + 1])
            } else if closed && m > 2 {
                Some(p[1])
            } else {
                None
            };
            let din = prev.map(|a| (p[i] - a).normalize_or_zero());
            let dout = next.map(|b| (b - p[i]).normalize_or_zero());
            if corner[i] {
                let tin = din.or(dout).unwrap_or(DVec2::X);
                let tout = dout.or(din).unwrap_or(DVec2::X);
                return (tin, tout);
            }
            let (Some(a), Some(b)) = (prev, next) else {
                // an open end: the tangent there of the circle through it and its two
                // neighbours (the neighbour's tangent mirrored about the end chord)
                let t = match (din, dout) {
                    (None, Some(d)) if m >= 3 && !corner[1] => {
                        let t1 = circle_tangent(p[0], p[1], p[2]);
                        2.0 * d.dot(t1) * d - t1
                    }
                    (Some(d), None) if m >= 3 && !corner[m - 2] => {
                        let t1 = circle_tangent(p[m - 3], p[m - 2], p[m - 1]);
                        2.0 * d.dot(t1) * d - t1
                    }
                    _ => din.or(dout).unwrap_or(DVec2::X),
                };
                return (t, t);
            };
            let t = circle_tangent(a, p[i], b);
            (t, t)
        })
        .collect()
}

/// Tangent at `q` of the circle through `a`, `q`, `b` (direction of travel a → b).
fn circle_tangent(a: DVec2, q: DVec2, b: DVec2) -> DVec2 {
    let (u, v) = (q - a, b - q);
    let (lu, lv) = (u.length(), v.length());
    if lu < EPS || lv < EPS {
        return (b - a).normalize_or_zero();
    }
    // a long chord next to a short one is a line meeting a tangent arc: keep the line's
    // direction
    if lu > 4.0 * lv {
        return u / lu;
    }
    if lv > 4.0 * lu {
        return v / lv;
    }
    // the tangent bisects the chords weighted by the opposite chord lengths
    (u / lu * lv + v / lv * lu).normalize_or_zero()
}

/// The biarc from point i (leaving tangent) to point j (arriving tangent) if every point
/// between is within `tol` of it.
fn biarc_fits(
    p: &[DVec2],
    t: &[(DVec2, DVec2)],
    i: usize,
    j: usize,
    tol: f64,
    opts: &ArcFitOptions,
) -> Option<Vec<Segment>> {
    let segs = biarc(p[i], t[i].1, p[j], t[j].0, tol, opts)?;
    for q in &p[i + 1..j] {
        let d = segs
            .iter()
            .map(|s| s.distance_to(*q))
            .fold(f64::INFINITY, f64::min);
        if d > tol {
            return None;
        }
    }
    // and the biarc must stay near the input chords (no bulges or loops between the
    // points): the input is taken as within the tolerance of the true curve, so the fit
    // may be twice the tolerance from the chords
    let slack = 2.0 * tol;
    for s in &segs {
        for k in 1..8 {
            let q = s.point_at(k as f64 / 8.0);
            let near = (i..j).any(|m| {
                Segment::Line {
                    a: p[m],
                    b: p[m + 1],
                }
                .distance_to(q)
                    <= slack
            });
            if !near {
                return None;
            }
        }
    }
    Some(segs)
}

/// Biarc from `p0` leaving along `t0` to `p1` arriving along `t1` (equal-distance
/// construction); None when degenerate or outside the radius limits.
fn biarc(
    p0: DVec2,
    t0: DVec2,
    p1: DVec2,
    t1: DVec2,
    tol: f64,
    opts: &ArcFitOptions,
) -> Option<Vec<Segment>> {
    let v = p1 - p0;
    let vv = v.length_squared();
    if vv < EPS * EPS {
        return None;
    }
    let t = t0 + t1;
    let vt = v.dot(t);
    let denom = 2.0 * (1.0 - t0.dot(t1));
    let d = if denom.abs() < 1e-12 {
        let vt1 = v.dot(t1);
        if vt1.abs() < 1e-12 {
            return None;
        }
        vv / (4.0 * vt1)
    } else {
        let disc = vt * vt + denom * vv;
        (-vt + disc.max(0.0).sqrt()) / denom
    };
    if !d.is_finite() || d <= 0.0 {
        return None;
    }
    let q0 = p0 + t0 * d;
    let q1 = p1 - t1 * d;
    let pm = (q0 + q1) * 0.5;
    let a = arc_from_tangent(p0, t0, pm, tol, opts)?;
    let tm = (q1 - q0).normalize_or_zero();
    let b = arc_from_tangent(pm, tm, p1, tol, opts)?;
    Some(vec![a, b])
}

/// The arc from `a` leaving along `t` that ends at `b` (a line when nearly straight).
fn arc_from_tangent(
    a: DVec2,
    t: DVec2,
    b: DVec2,
    tol: f64,
    opts: &ArcFitOptions,
) -> Option<Segment> {
    let c = b - a;
    let cc = c.length_squared();
    if cc < EPS * EPS {
        return None;
    }
    let k = 2.0 * t.perp_dot(c) / cc; // signed curvature
    let straight = Segment::Line { a, b };
    if k.abs() < 1e-12 {
        return (t.dot(c) > 0.0).then_some(straight);
    }
    let r = 1.0 / k.abs();
    // sagitta of the arc over its chord
    let half = cc.sqrt() / 2.0;
    let sag = if half < r {
        r - (r * r - half * half).sqrt()
    } else {
        r
    };
    if sag <= tol * 0.2 && t.dot(c) > 0.0 {
        return Some(straight);
    }
    if r > opts.max_radius {
        return None;
    }
    if r < opts.min_radius {
        return None;
    }
    let center = a + DVec2::new(-t.y, t.x) / k;
    Some(Segment::Arc {
        a,
        b,
        center,
        ccw: k > 0.0,
    })
}

/// Merges consecutive arcs of the same circle and consecutive collinear lines.
fn merge(segs: Vec<Segment>, tol: f64) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::with_capacity(segs.len());
    for s in segs {
        if let Some(last) = out.last_mut() {
            match (*last, s) {
                (
                    Segment::Arc {
                        a,
                        center: c0,
                        ccw: d0,
                        ..
                    },
                    Segment::Arc {
                        b,
                        center: c1,
                        ccw: d1,
                        ..
                    },
                ) if d0 == d1
                    && (c0 - c1).length() <= tol * 0.1
                    && (last.radius() - s.radius()).abs() <= tol * 0.1
                    && (last.sweep() + s.sweep()).abs() < 1.9 * std::f64::consts::PI =>
                {
                    let center = (c0 + c1) * 0.5;
                    *last = Segment::Arc {
                        a,
                        b,
                        center,
                        ccw: d0,
                    };
                    continue;
                }
                (Segment::Line { a, b: m }, Segment::Line { b, .. }) => {
                    let d = b - a;
                    let l = d.length();
                    if l > EPS
                        && (d.perp_dot(m - a) / l).abs() <= tol * 0.05
                        && (m - a).dot(d) > 0.0
                    {
                        *last = Segment::Line { a, b };
                        continue;
                    }
                }
                _ => {}
            }
        }
        out.push(s);
    }
    out
}

/// A loop refitted with lines and arcs within `opts.tolerance` (arcs flattened first at a
/// tenth of the tolerance).
pub fn fit_contour(c: &Contour, opts: &ArcFitOptions) -> Contour {
    let pts = c.to_polyline(opts.tolerance * 0.1);
    let segs = fit_path(&pts, true, opts);
    Contour::from_vertices(
        segs.iter()
            .map(|s| Vertex {
                p: s.start(),
                bulge: s.bulge(),
            })
            .collect(),
    )
}

/// A region with every loop refitted (see [`fit_contour`]); orientation is kept.
pub fn fit_region(r: &Region, opts: &ArcFitOptions) -> Region {
    Region::from_oriented_loops(
        r.loops()
            .iter()
            .map(|c| fit_contour(c, opts))
            .filter(|c| c.len() >= 2)
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{PI, TAU};

    fn circle_pts(c: DVec2, r: f64, n: usize) -> Vec<DVec2> {
        (0..n)
            .map(|i| {
                let a = TAU * i as f64 / n as f64;
                c + DVec2::new(a.cos(), a.sin()) * r
            })
            .collect()
    }

    #[test]
    fn polygonal_circle_becomes_few_arcs() {
        let pts = circle_pts(DVec2::new(5.0, 5.0), 10.0, 200);
        let segs = fit_path(&pts, true, &ArcFitOptions::new(0.001));
        assert!(segs.len() <= 4, "{}", segs.len());
        for s in &segs {
            let Segment::Arc { center, ccw, .. } = *s else {
                panic!("line in a circle fit")
            };
            assert!(ccw);
            assert!((center - DVec2::new(5.0, 5.0)).length() < 1e-3);
            assert!((s.radius() - 10.0).abs() < 1e-3);
        }
        let total: f64 = segs.iter().map(|s| s.sweep()).sum();
        assert!((total - TAU).abs() < 1e-9);
    }

    #[test]
    fn square_stays_four_lines() {
        let pts = vec![
            DVec2::ZERO,
            DVec2::new(1.0, 0.0),
            DVec2::new(2.0, 0.0),
            DVec2::new(2.0, 2.0),
            DVec2::new(0.0, 2.0),
        ];
        let segs = fit_path(&pts, true, &ArcFitOptions::new(0.01));
        assert_eq!(segs.len(), 4);
        assert!(segs.iter().all(|s| matches!(s, Segment::Line { .. })));
        assert_eq!(segs[0].start(), DVec2::ZERO);
    }

    #[test]
    fn rounded_rectangle_recovers_its_arcs() {
        let c = Contour::rounded_rectangle(DVec2::ZERO, DVec2::new(40.0, 30.0), 5.0);
        let f = fit_contour(&c, &ArcFitOptions::new(0.001));
        assert!((f.signed_area() - c.signed_area()).abs() < 0.05);
        let arcs = f.vertices.iter().filter(|v| v.bulge != 0.0).count();
        assert!((4..=8).contains(&arcs), "{arcs} arcs in {:?}", f);
        assert!(f.len() <= 12);
        let quarter: f64 = f
            .segments()
            .filter(|s| matches!(s, Segment::Arc { .. }))
            .map(|s| s.sweep())
            .sum();
        assert!((quarter - 2.0 * PI).abs() < 0.01);
    }
}
