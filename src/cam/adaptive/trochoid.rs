//! Trochoidal passes along the straight and arc-shaped slots the tool-centre domain's
//! corner rounding takes out whole (a tool-centre strip narrower than the rounding,
//! [`super::CORNER_ROUND`]): the tool circles on loops as wide as the strip, each loop a
//! little further in, so that it meets only the crescent the last loop left.
//!
//! A strip is taken when it is long (at least 3 R) and runs along a straight line (its
//! principal axis) or an arc (a least-squares circle, at least 2 R in radius), its area
//! at least [`STRAIGHT`] of that length times its width away from its ends. Along an arc
//! the advance shrinks by the ratio of the axis radius to that of the cutter's outer
//! reach.
//!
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

/// Least share of its length times its width a strip must fill to be looped.
pub const STRAIGHT: f64 = 0.85;

/// Least share of its width a strip may narrow to and still be looped.
pub const EVEN: f64 = 0.9;

/// Degrees the loops are planned below the planner's own target: a loop's crescent is a
/// fifth of a millimetre thick, where the loop model's sampling and the simulator's grid
/// tell most.
pub const LOOP_MARGIN_DEG: f64 = 1.0;

/// The middle line of a strip, from its mouth: straight, or an arc about `centre` of
/// radius `radius` from angle `a0` through `sweep` (radians, counter-clockwise positive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Axis {
    Line {
        from: DVec2,
        to: DVec2,
    },
    Arc {
        centre: DVec2,
        radius: f64,
        a0: f64,
        sweep: f64,
    },
}

impl Axis {
    /// Length along the axis.
    pub fn length(&self) -> f64 {
        match *self {
            Axis::Line { from, to } => from.distance(to),
            Axis::Arc { radius, sweep, .. } => radius * sweep.abs(),
        }
    }

    /// The point `s` along the axis (s may run past either end, along its tangent for a
    /// line, round its circle for an arc) and the unit tangent there.
    pub fn at(&self, s: f64) -> (DVec2, DVec2) {
        match *self {
            Axis::Line { from, to } => {
                let u = (to - from).normalize();
                (from + s * u, u)
            }
            Axis::Arc {
                centre,
                radius,
                a0,
                sweep,
            } => {
                let sign = sweep.signum();
                let e = DVec2::from_angle(a0 + sign * s / radius);
                (centre + radius * e, sign * e.perp())
            }
        }
    }

    /// How much a loop's advance along the axis must shrink so that no point of its
    /// swept circle (`reach` from the axis) advances more: 1 on a line.
    fn advance_scale(&self, reach: f64) -> f64 {
        match *self {
            Axis::Line { .. } => 1.0,
            Axis::Arc { radius, .. } => radius / (radius + reach),
        }
    }
}

/// One strip to loop: its axis from the mouth, the loop radius (no more than the least
/// distance from the loops' centres to the strip's edge), the span of
/// the axis the loops' centres run over (checked against that edge), and whether the axis
/// starts on the domain (`open`; else the loops start from a helix at its start).
#[derive(Debug, Clone, PartialEq)]
pub struct Slot {
    pub axis: Axis,
    pub radius: f64,
    pub span: (f64, f64),
    pub open: bool,
}

/// The straight or arc-shaped strips among the parts of the sharp tool-centre domain
/// `sharp` that `domain` left out, each from its mouth on `domain` where an end meets it;
/// the others are left to the report. The loops' radius is the least distance from the
/// axis to the edge of `sharp` (so no loop leaves it), sampled every 0.01 R, less half
/// that and 1 µm; a strip narrower
/// somewhere than [`EVEN`] of its width is left to the report too (loops that narrow
/// would leave its wider parts' walls).
pub fn slots(sharp: &Region, domain: &Region, r: f64) -> Vec<(Slot, Region)> {
    let mut out = Vec::new();
    for face in sharp.difference(domain).faces() {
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
        let Some((axis, width)) =
            straight(&pts, face.area(), r).or_else(|| arc(&pts, face.area(), r))
        else {
            continue;
        };
        let len = axis.length();
        let near = |p: DVec2| domain.contains(p) || domain.boundary_distance(p) < width;
        let (start, end) = (axis.at(0.0).0, axis.at(len).0);
        let (axis, open) = match (near(start), near(end)) {
            (false, true) => (reversed(axis), true),
            (open, _) => (axis, open),
        };
        // Over the loops' centres: from a loop behind the mouth, or one inside the start,
        // to one short of the end. The distance to the edge changes by no more than the
        // distance moved, so half the samples' spacing is taken off as well.
        let half = 0.5 * width;
        let (s0, s1) = (if open { -half } else { half }, len - half);
        let samples = ((s1 - s0) / (0.01 * r)).ceil().max(1.0) as usize;
        let spacing = (s1 - s0) / samples as f64;
        let radius = (0..=samples)
            .map(|k| axis.at(s0 + (s1 - s0) * k as f64 / samples as f64).0)
            .map(|p| match sharp.contains(p) {
                true => sharp.boundary_distance(p),
                false => 0.0,
            })
            .fold(f64::INFINITY, f64::min)
            - 0.5 * spacing
            - 1e-3;
        if radius < EVEN * half {
            continue;
        }
        out.push((
            Slot {
                axis,
                radius,
                span: (s0, s1),
                open,
            },
            face,
        ));
    }
    out
}

/// The same axis run from its other end.
fn reversed(axis: Axis) -> Axis {
    match axis {
        Axis::Line { from, to } => Axis::Line { from: to, to: from },
        Axis::Arc {
            centre,
            radius,
            a0,
            sweep,
        } => Axis::Arc {
            centre,
            radius,
            a0: a0 + sweep,
            sweep: -sweep,
        },
    }
}

/// A strip's axis and width when its boundary points `pts` lie along a straight band:
/// at least 3 R long on the principal axis, its width (measured away from its ends, as
/// a mouth flares where it meets the domain) under R, its `area` at least [`STRAIGHT`]
/// of length times width.
fn straight(pts: &[DVec2], area: f64, r: f64) -> Option<(Axis, f64)> {
    let c = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let d = *p - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let u = DVec2::from_angle(0.5 * (2.0 * sxy).atan2(sxx - syy));
    let v = u.perp();
    let along = |p: &DVec2| (*p - c).dot(u);
    let (a0, a1) = extent(pts.iter().map(along));
    let len = a1 - a0;
    let inner = pts.iter().filter(|p| (a0 + r..a1 - r).contains(&along(p)));
    let (b0, b1) = extent(inner.map(|p| (*p - c).dot(v)));
    let width = b1 - b0;
    let mid = 0.5 * (b0 + b1);
    let ok = len >= 3.0 * r && width > 0.0 && width < r && area >= STRAIGHT * len * width;
    // The ends where the middle line crosses them (a slanted end's corners lie beyond).
    let band = pts
        .iter()
        .filter(|p| ((*p - c).dot(v) - mid).abs() <= 0.25 * width);
    let (e0, e1) = extent(band.map(along));
    (ok && e0 < e1).then(|| {
        let end = |a: f64| c + a * u + mid * v;
        (
            Axis::Line {
                from: end(e0),
                to: end(e1),
            },
            width,
        )
    })
}

/// A strip's axis and width when its boundary points `pts` lie along an arc-shaped band:
/// its middle radius at least 2 R, at least 3 R long along it and less than a full turn,
/// its width across (away from its ends) under R, its `area` at least [`STRAIGHT`] of
/// length times width. The centre is fitted by least squares twice: one circle through
/// all the points, then two concentric ones through the points of its two sides away
/// from the ends (whose caps would pull a single circle off).
fn arc(pts: &[DVec2], area: f64, r: f64) -> Option<(Axis, f64)> {
    use std::f64::consts::PI;
    // Coordinates about the points' centroid, for conditioning.
    let c0 = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
    // x² + y² + D x + E y + F = 0 through all of them.
    let (mut m, mut b) = (glam::DMat3::ZERO, glam::DVec3::ZERO);
    for p in pts {
        let d = *p - c0;
        let row = glam::DVec3::new(d.x, d.y, 1.0);
        m += glam::DMat3::from_cols(row * d.x, row * d.y, row);
        b -= row * d.length_squared();
    }
    if m.determinant().abs() < 1e-12 {
        return None;
    }
    let s = m.inverse() * b;
    let mut centre = c0 - 0.5 * DVec2::new(s.x, s.y);
    // Angles about the centre, from the strip's middle (no wrap below a full turn).
    let mid = (c0 - centre).to_angle();
    let angle = |centre: DVec2, p: &DVec2| {
        let a = (*p - centre).to_angle() - mid;
        (a + PI).rem_euclid(2.0 * PI) - PI
    };
    let sides = |centre: DVec2| {
        let (t0, t1) = extent(pts.iter().map(|p| angle(centre, p)));
        let away = move |p: &&DVec2| {
            let (a, d) = (angle(centre, p), p.distance(centre));
            a > t0 + r / d.max(r) && a < t1 - r / d.max(r)
        };
        (t0, t1, pts.iter().filter(away))
    };
    // x² + y² + D x + E y + F₁ = 0 through the inner side, … + F₂ = 0 the outer.
    let (_, _, away) = sides(centre);
    let (sum, n) = away
        .clone()
        .fold((0.0, 0), |(sum, n), p| (sum + p.distance(centre), n + 1));
    let split = sum / f64::from(n.max(1));
    let (mut m, mut b) = (glam::DMat4::ZERO, glam::DVec4::ZERO);
    for p in away {
        let d = *p - c0;
        let outer = p.distance(centre) > split;
        let row = glam::DVec4::new(
            d.x,
            d.y,
            f64::from(u8::from(!outer)),
            f64::from(u8::from(outer)),
        );
        m += glam::DMat4::from_cols(row * d.x, row * d.y, row * row.z, row * row.w);
        b -= row * d.length_squared();
    }
    if m.determinant().abs() < 1e-12 {
        return None;
    }
    let s = m.inverse() * b;
    centre = c0 - 0.5 * DVec2::new(s.x, s.y);
    let (t0, t1, away) = sides(centre);
    let (d0, d1) = extent(away.map(|p| p.distance(centre)));
    let (width, radius) = (d1 - d0, 0.5 * (d0 + d1));
    let len = radius * (t1 - t0);
    // The ends where the middle circle crosses them (an end square to the strip's sides
    // is not on a radius: its corners lie beyond).
    let band = pts
        .iter()
        .filter(|p| (p.distance(centre) - radius).abs() <= 0.25 * width);
    let (e0, e1) = extent(band.map(|p| angle(centre, p)));
    let ok = e0 < e1
        && width > 0.0
        && width < r
        && radius >= 2.0 * r
        && t1 - t0 < 1.9 * PI
        && len >= 3.0 * r
        && area >= STRAIGHT * len * width;
    ok.then_some((
        Axis::Arc {
            centre,
            radius,
            a0: mid + e0,
            sweep: e1 - e0,
        },
        width,
    ))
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
/// (two half arcs each) about centres over the slot's span, from half its width behind
/// the mouth (an open slot's) or inside its start (a closed one's, bored by a helix about
/// that centre, returned with the pass) to half its width short of the far end, each
/// entered from its back along the axis.
pub fn pass(slot: &Slot, s: &Settings) -> Option<(Option<DVec2>, Pass)> {
    let len = slot.axis.length();
    if len < 1e-6 {
        return None;
    }
    let rho = slot.radius;
    let p = advance(rho, s.r, s.target_deg - LOOP_MARGIN_DEG) * slot.axis.advance_scale(rho + s.r);
    if p < 1e-3 {
        return None;
    }
    let dir = if s.climb { ArcDir::Ccw } else { ArcDir::Cw };
    let (first, last) = slot.span;
    let loops = ((last - first) / p).ceil().max(1.0) as usize;
    let loop_at = |a: f64| {
        let (c, u) = slot.axis.at(a);
        (c, c - rho * u, c + rho * u)
    };
    let mut pass = Pass::new(loop_at(first).1.extend(0.0));
    for k in 0..=loops {
        let (c, rear, front) = loop_at(first + (last - first) * k as f64 / loops as f64);
        pass.line_to(rear.extend(0.0));
        pass.arc_to(front.extend(0.0), c, dir);
        pass.arc_to(rear.extend(0.0), c, dir);
    }
    Some(((!slot.open).then(|| loop_at(first).0), pass))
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

    /// An annular sector's strip (middle radius 20 about (40, 10), 1 wide, 30° to 150°)
    /// is an arc slot about its centre, from one end to the other, closed.
    #[test]
    fn an_arc_shaped_strip_is_an_arc_slot_about_its_centre() {
        let c = DVec2::new(40.0, 10.0);
        let side = |r: f64| {
            (0..=60).map(move |k| c + r * DVec2::from_angle((30.0 + 2.0 * k as f64).to_radians()))
        };
        let mut pts: Vec<DVec2> = side(20.5).collect();
        pts.extend(side(19.5).collect::<Vec<_>>().into_iter().rev());
        let strip = Region::from_polylines([pts]);
        let far = Region::rectangle(DVec2::new(-40.0, 0.0), DVec2::new(-30.0, 20.0));
        let found = slots(&strip, &far, 3.0);
        let [(slot, _)] = &found[..] else {
            panic!("{found:?}")
        };
        let Axis::Arc {
            centre,
            radius,
            sweep,
            ..
        } = slot.axis
        else {
            panic!("{slot:?}")
        };
        assert!(centre.distance(c) < 0.01, "{slot:?}");
        assert!((radius - 20.0).abs() < 0.01, "{slot:?}");
        assert!((sweep.abs().to_degrees() - 120.0).abs() < 0.5, "{slot:?}");
        assert!((slot.radius - 0.484).abs() < 0.01 && !slot.open, "{slot:?}");
    }

    /// A strip 1 wide whose one wall closes in over a fifth of its length to 0.3 of its
    /// axis (0.6 of its half width) is not looped: loops that narrow would leave the other
    /// walls, loops as wide as the rest would cut into the waist. One whose wall closes in
    /// by 5 % is looped, no wider than the waist allows.
    #[test]
    fn a_strip_with_a_waist_is_looped_only_if_it_narrows_a_little() {
        let domain = Region::rectangle(DVec2::new(0.0, 0.0), DVec2::new(20.0, 20.0));
        let waisted = |w: f64| {
            Region::from_polylines([vec![
                DVec2::new(20.0, 9.5),
                DVec2::new(28.0, 9.5),
                DVec2::new(28.0, 10.0 - 0.5 * w),
                DVec2::new(32.0, 10.0 - 0.5 * w),
                DVec2::new(32.0, 9.5),
                DVec2::new(40.0, 9.5),
                DVec2::new(40.0, 10.5),
                DVec2::new(20.0, 10.5),
            ]])
            .union(&domain)
        };
        assert!(slots(&waisted(0.6), &domain, 3.0).is_empty());
        let found = slots(&waisted(0.95), &domain, 3.0);
        let [(slot, _)] = &found[..] else {
            panic!("{found:?}")
        };
        assert!((slot.radius - 0.459).abs() < 0.002, "{slot:?}");
    }

    /// A straight strip off a wide area is found with its mouth on the area and its far
    /// end at the strip's end; a bent strip is not.
    #[test]
    fn a_straight_strip_is_a_slot_with_its_mouth_on_the_domain() {
        let domain = Region::rectangle(DVec2::new(0.0, 0.0), DVec2::new(20.0, 20.0));
        let strip = Region::rectangle(DVec2::new(20.0, 9.5), DVec2::new(40.0, 10.5));
        assert!(
            slots(&strip.union(&domain), &domain, 7.0).is_empty(),
            "shorter than 3 R"
        );
        let found = slots(&strip.union(&domain), &domain, 3.0);
        assert_eq!(found.len(), 1);
        let s = &found[0].0;
        let Axis::Line { from, to } = s.axis else {
            panic!("{s:?}")
        };
        assert!(from.distance(DVec2::new(20.0, 10.0)) < 1e-6, "{s:?}");
        assert!(to.distance(DVec2::new(40.0, 10.0)) < 1e-6, "{s:?}");
        // Half the width less half the samples' spacing (0.015) and 1 µm.
        assert!((s.radius - 0.484).abs() < 1e-3, "{s:?}");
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
        assert!(slots(&bent.union(&domain), &domain, 3.0).is_empty());
    }
}
