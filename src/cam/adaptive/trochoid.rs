//! Trochoidal passes along the straight slots the tool-centre domain's corner rounding
//! takes out whole (a tool-centre strip narrower than the rounding,
//! [`super::CORNER_ROUND`]): the tool circles on loops as wide as the strip, each loop a
//! little further in, so that it meets only the crescent the last loop left.
//!
//! A strip is taken when it is straight and long (at least 3 R along its principal axis,
//! its area at least [`STRAIGHT`] of that length times its width away from its ends).
//! Where one end touches the domain (the mouth, cleared by the face's plan), the loops
//! start a loop's width behind it, in cleared material; where none does (a keyway, a
//! face that is all slot), from a helix a loop's radius inside one end. They advance by
//! the largest step whose engagement, in the certificate's own measure (the front half
//! of the cutter's circle, less what the loop has already swept), stays at the target
//! less [`LOOP_MARGIN_DEG`]: worked out on the loop geometry against the crescent the
//! loop before left and the slot's walls.

use super::planner::Settings;
use crate::cam::linking::Pass;
use crate::geom::region::Region;
use crate::geom::DVec2;
use crate::toolpath::ArcDir;

/// Least share of its principal box a strip must fill to be cut as a straight slot.
pub const STRAIGHT: f64 = 0.85;

/// Degrees the loops are planned below the planner's own target: a loop's crescent is a
/// fifth of a millimetre thick, where the loop model's sampling and the simulator's grid
/// tell most.
pub const LOOP_MARGIN_DEG: f64 = 1.0;

/// One straight strip: its axis from the mouth `from` to the far end `to`, the loop
/// radius (half the strip's width, a hair inside it), and whether `from` is on the
/// domain (`open`; else the loops start from a helix at `from`).
#[derive(Debug, Clone, PartialEq)]
pub struct Slot {
    pub from: DVec2,
    pub to: DVec2,
    pub radius: f64,
    pub open: bool,
}

/// The straight strips among the components of `strips` (tool-centre areas the domain
/// left out), each from its mouth on `domain` where an end meets it; the others are left
/// to the report.
pub fn slots(strips: &Region, domain: &Region, r: f64) -> Vec<(Slot, Region)> {
    let mut out = Vec::new();
    for face in strips.faces() {
        let face = face.to_region();
        // The boundary at points no further apart than 0.1 R.
        let mut pts = Vec::new();
        for pl in face.to_polylines(0.01 * r) {
            for (i, &a) in pl.iter().enumerate() {
                let b = pl[(i + 1) % pl.len()];
                let n = (a.distance(b) / (0.1 * r)).ceil().max(1.0) as usize;
                pts.extend((0..n).map(|k| a.lerp(b, k as f64 / n as f64)));
            }
        }
        if pts.len() < 3 {
            continue;
        }
        let c = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in &pts {
            let d = *p - c;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        let u = DVec2::from_angle(0.5 * (2.0 * sxy).atan2(sxx - syy));
        let v = u.perp();
        let along = |p: &DVec2| (*p - c).dot(u);
        let across = |p: &DVec2| (*p - c).dot(v);
        let (a0, a1) = extent(pts.iter().map(along));
        let len = a1 - a0;
        if len < 3.0 * r {
            continue;
        }
        // Across the strip away from its ends (a mouth flares where it meets the domain).
        let inner = pts.iter().filter(|p| (a0 + r..a1 - r).contains(&along(p)));
        let (b0, b1) = extent(inner.map(across));
        let width = b1 - b0;
        if !(width > 0.0 && face.area() >= STRAIGHT * len * width && width < r) {
            continue;
        }
        let mid = 0.5 * (b0 + b1);
        let end = |a: f64| c + a * u + mid * v;
        let near = |p: DVec2| domain.contains(p) || domain.boundary_distance(p) < width;
        let (from, to, open) = match (near(end(a0)), near(end(a1))) {
            (false, true) => (end(a1), end(a0), true),
            (open, _) => (end(a0), end(a1), open),
        };
        let radius = 0.5 * width - 1e-3;
        if radius <= 0.0 {
            continue;
        }
        out.push((
            Slot {
                from,
                to,
                radius,
                open,
            },
            face,
        ));
    }
    out
}

fn extent(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    })
}

/// The largest advance per loop (mm) at which loops of radius `rho` in a slot with walls
/// `rho + r` either side of the axis meet at most `target_deg`, by bisection on
/// [`loop_engagement`]; at most r / 2.
pub fn advance(rho: f64, r: f64, target_deg: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 0.5 * r);
    if loop_engagement(rho, r, hi) <= target_deg {
        return hi;
    }
    for _ in 0..20 {
        let mid = 0.5 * (lo + hi);
        if loop_engagement(rho, r, mid) <= target_deg {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The largest engagement (degrees) of a loop of radius `rho` about the origin, run
/// counter-clockwise from its back (−X), after a loop about (−`p`, 0): the front half of
/// the cutter's circle of radius `r` (1° samples, at 2° steps round the loop) meets
/// material where it lies outside
/// the last loop's swept circle (radius `rho + r` about (−p, 0)), between the walls
/// (|y| < rho + r), and farther than `r` from the part of this loop already run.
pub fn loop_engagement(rho: f64, r: f64, p: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    const LOOP: usize = 180;
    const RING: usize = 180;
    let wall = rho + r;
    let back = DVec2::new(-p, 0.0);
    let start = DVec2::new(-rho, 0.0);
    let mut worst: f64 = 0.0;
    for k in 1..=LOOP {
        let run = TAU * k as f64 / LOOP as f64;
        let u = DVec2::from_angle(PI + run);
        let (t, d) = (rho * u, u.perp());
        // Distance from q to the loop's arc from its start through `run`.
        let to_run = |q: DVec2| {
            let a = (q.to_angle() - PI).rem_euclid(TAU);
            if a <= run {
                (q.length() - rho).abs()
            } else {
                q.distance(start).min(q.distance(t))
            }
        };
        let mut met = 0;
        for j in 0..RING {
            let beta =
                (j as f64 + 0.5) / RING as f64 * std::f64::consts::PI - std::f64::consts::FRAC_PI_2;
            let q = t + r * d.rotate(DVec2::from_angle(beta));
            // Behind the last loop's centre, between the walls, every loop before swept.
            if q.x <= -p || q.distance(back) <= wall || q.y.abs() >= wall {
                continue;
            }
            if to_run(q) < r - 1e-9 {
                continue;
            }
            met += 1;
        }
        worst = worst.max(met as f64 * 180.0 / RING as f64);
    }
    worst
}

/// The trochoidal pass along `slot` for the settings' tool and target: full loops
/// (two half arcs each) about centres from a loop's radius behind the mouth (an open
/// slot's) or a loop's radius inside its end (a closed one's, bored by a helix about that
/// centre, returned with the pass) to a loop's radius short of the far end, each entered
/// from its back along the axis.
pub fn pass(slot: &Slot, s: &Settings) -> Option<(Option<DVec2>, Pass)> {
    let axis = slot.to - slot.from;
    let len = axis.length();
    if len < 1e-6 {
        return None;
    }
    let u = axis / len;
    let rho = slot.radius;
    let p = advance(rho, s.r, s.target_deg - LOOP_MARGIN_DEG);
    if p < 1e-3 {
        return None;
    }
    let dir = if s.climb { ArcDir::Ccw } else { ArcDir::Cw };
    let first = if slot.open { -rho } else { rho };
    let last = (len - rho).max(first);
    let loops = ((last - first) / p).ceil().max(1.0) as usize;
    let at = |a: f64| slot.from + a * u;
    let mut pass = Pass::new((at(first) - rho * u).extend(0.0));
    for k in 0..=loops {
        let c = at(first + (last - first) * k as f64 / loops as f64);
        let (rear, front) = (c - rho * u, c + rho * u);
        pass.line_to(rear.extend(0.0));
        pass.arc_to(front.extend(0.0), c, dir);
        pass.arc_to(rear.extend(0.0), c, dir);
    }
    Some(((!slot.open).then(|| at(first)), pass))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A loop that advances nothing meets nothing; the engagement grows with the advance,
    /// and the advance found holds the target it was asked for.
    #[test]
    fn loops_meet_more_as_they_advance_and_the_advance_holds_its_target() {
        let (rho, r) = (0.48, 3.0);
        assert_eq!(loop_engagement(rho, r, 0.0), 0.0);
        let (a, b) = (loop_engagement(rho, r, 0.1), loop_engagement(rho, r, 0.4));
        assert!(0.0 < a && a < b, "{a} {b}");
        let p = advance(rho, r, 59.0);
        assert!(p > 0.05, "{p}");
        assert!(loop_engagement(rho, r, p) <= 59.0);
        assert!(loop_engagement(rho, r, p * 1.1) > 59.0);
    }

    /// A straight strip off a wide area is found with its mouth on the area and its far
    /// end at the strip's end; a bent strip is not.
    #[test]
    fn a_straight_strip_is_a_slot_with_its_mouth_on_the_domain() {
        let domain = Region::rectangle(DVec2::new(0.0, 0.0), DVec2::new(20.0, 20.0));
        let strip = Region::rectangle(DVec2::new(20.0, 9.5), DVec2::new(40.0, 10.5));
        assert!(slots(&strip, &domain, 7.0).is_empty(), "shorter than 3 R");
        let found = slots(&strip, &domain, 3.0);
        assert_eq!(found.len(), 1);
        let s = &found[0].0;
        assert!(s.from.distance(DVec2::new(20.0, 10.0)) < 1e-6, "{s:?}");
        assert!(s.to.distance(DVec2::new(40.0, 10.0)) < 1e-6, "{s:?}");
        assert!((s.radius - 0.499).abs() < 1e-9, "{s:?}");
        assert!(s.open, "{s:?}");
        let far = Region::rectangle(DVec2::new(-40.0, 0.0), DVec2::new(-30.0, 20.0));
        let closed = &slots(&strip, &far, 3.0)[0].0;
        assert!(!closed.open, "{closed:?}");
        let bent = Region::from_polylines([vec![
            DVec2::new(20.0, 9.5),
            DVec2::new(35.0, 9.5),
            DVec2::new(35.0, 0.0),
            DVec2::new(36.0, 0.0),
            DVec2::new(36.0, 10.5),
            DVec2::new(20.0, 10.5),
        ]]);
        assert!(slots(&bent, &domain, 3.0).is_empty());
    }
}
