//! Trochoidal passes along the slots the tool-centre domain's corner rounding takes out
//! whole (a tool-centre strip narrower than the rounding, [`super::CORNER_ROUND`]):
//! the tool circles on loops as wide as the strip, each loop a little further in, so
//! that it meets only the crescent the last loop left.
//!
//! A strip is taken when it is long (at least 3 R) and runs along a straight line (its
//! principal axis), an arc (a least-squares circle, at least 2 R in radius), or a path
//! of straight legs bent at corners (an L or an S) or a smooth curve (a cam track): its
//! middle line found between the two sides of its core, the legs' lines met at the
//! corners and each corner rounded about the strip's inner corner. Its area must be at
//! least [`STRAIGHT`] of that length times its width away from its ends. A strip that
//! branches (a T) has no one middle line and is left to the report. Along an arc, and
//! round a path's corners, the advance shrinks by the ratio of the axis radius to that
//! of the cutter's outer reach.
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
use crate::geom::polyline::resampled;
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

/// The middle line of a strip, from its mouth: straight, an arc about `centre` of
/// radius `radius` from angle `a0` through `sweep` (radians, counter-clockwise positive),
/// or a path of lines and arcs, each running on from the last in its direction (a slot
/// bent at corners, its middle line's corners rounded, or curved).
#[derive(Debug, Clone, PartialEq)]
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
    Path(Vec<Axis>),
}

impl Axis {
    /// Length along the axis.
    pub fn length(&self) -> f64 {
        match self {
            Axis::Line { from, to } => from.distance(*to),
            Axis::Arc { radius, sweep, .. } => radius * sweep.abs(),
            Axis::Path(pieces) => pieces.iter().map(Axis::length).sum(),
        }
    }

    /// The point `s` along the axis (s may run past either end, along its tangent for a
    /// line or a path, round its circle for an arc) and the unit tangent there.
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
            Axis::Path(ref pieces) => {
                let (piece, along) = self.piece_at(s);
                let Some(piece) = pieces.get(piece) else {
                    return (DVec2::ZERO, DVec2::X);
                };
                // Past either end: straight on along the end's tangent.
                let on = along.clamp(0.0, piece.length());
                let (p, u) = piece.at(on);
                (p + (along - on) * u, u)
            }
        }
    }

    /// For a path, the piece `s` lies on (the first or the last beyond the ends) and how
    /// far along it; (0, s) for a line or an arc.
    fn piece_at(&self, s: f64) -> (usize, f64) {
        let Axis::Path(pieces) = self else {
            return (0, s);
        };
        let mut start = 0.0;
        for (i, piece) in pieces.iter().enumerate() {
            let len = piece.length();
            if s < start + len || i + 1 == pieces.len() {
                return (i, s - start);
            }
            start += len;
        }
        (0, s)
    }

    /// How much a loop's advance along the axis at `s` must shrink so that no point of
    /// its swept circle (`reach` from the axis) advances more: 1 on a line.
    fn advance_scale(&self, s: f64, reach: f64) -> f64 {
        match self {
            Axis::Line { .. } => 1.0,
            Axis::Arc { radius, .. } => radius / (radius + reach),
            Axis::Path(pieces) => pieces
                .get(self.piece_at(s).0)
                .map_or(1.0, |piece| piece.advance_scale(0.0, reach)),
        }
    }

    /// The same axis run from its other end.
    fn reversed(&self) -> Axis {
        match *self {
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
            Axis::Path(ref pieces) => Axis::Path(pieces.iter().rev().map(Axis::reversed).collect()),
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

/// The straight, arc-shaped, bent and curved strips among the parts of the sharp
/// tool-centre domain `sharp` that `domain` left out, each from its mouth on `domain`
/// where an end meets it; the others are left to the report. The loops' radius is the
/// least distance from the axis to the edge of `sharp` (so no loop leaves it), sampled
/// every 0.01 R, less half that and 1 µm; a strip narrower somewhere than [`EVEN`] of its
/// width is left to the report too (loops that narrow would leave its wider parts'
/// walls).
pub fn slots(sharp: &Region, domain: &Region, r: f64) -> Vec<(Slot, Region)> {
    let mut out = Vec::new();
    for face in sharp.difference(domain).faces() {
        let face = face.to_region();
        // The boundary at points no further apart than 0.1 R.
        let pts: Vec<DVec2> = (face.to_polylines(0.01 * r).iter())
            .flat_map(|pl| resampled(pl, 0.1 * r))
            .collect();
        if pts.len() < 3 {
            continue;
        }
        let Some((axis, width)) = straight(&pts, face.area(), r)
            .or_else(|| arc(&pts, face.area(), r))
            .or_else(|| bent(&face, r))
        else {
            continue;
        };
        let len = axis.length();
        let near = |p: DVec2| domain.contains(p) || domain.boundary_distance(p) < width;
        let (start, end) = (axis.at(0.0).0, axis.at(len).0);
        let (axis, open) = match (near(start), near(end)) {
            (false, true) => (axis.reversed(), true),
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

/// A strip's axis and width when its boundary points `pts` lie along a straight band:
/// at least 3 R long on the principal axis, its width (measured away from its ends, as
/// a mouth flares where it meets the domain) under R, its `area` at least [`STRAIGHT`]
/// of length times width.
fn straight(pts: &[DVec2], area: f64, r: f64) -> Option<(Axis, f64)> {
    let (c, u) = principal(pts);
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

/// The centroid of `pts` and the unit direction of their principal axis (the line through
/// the centroid they lie nearest to in least squares).
fn principal(pts: &[DVec2]) -> (DVec2, DVec2) {
    let c = pts.iter().copied().sum::<DVec2>() / pts.len().max(1) as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let d = *p - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    (c, DVec2::from_angle(0.5 * (2.0 * sxy).atan2(sxx - syy)))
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
    let reach = rho + s.r;
    let p = advance(rho, s.r, s.target_deg - LOOP_MARGIN_DEG);
    if p * slot.axis.advance_scale(slot.span.0, reach) < 1e-3 {
        return None;
    }
    let dir = if s.climb { ArcDir::Ccw } else { ArcDir::Cw };
    let loop_at = |a: f64| {
        let (c, u) = slot.axis.at(a);
        (c, c - rho * u, c + rho * u)
    };
    let stations = stations(&slot.axis, slot.span, p, reach);
    let mut pass = Pass::new(loop_at(stations[0]).1.extend(0.0));
    for a in stations.iter().copied() {
        let (c, rear, front) = loop_at(a);
        pass.line_to(rear.extend(0.0));
        pass.arc_to(front.extend(0.0), c, dir);
        pass.arc_to(rear.extend(0.0), c, dir);
    }
    Some(((!slot.open).then(|| loop_at(stations[0]).0), pass))
}

/// Where along `axis` the loops' centres go over `span`, advancing at most `p` (shrunk
/// where the axis bends, [`Axis::advance_scale`] for the loops' `reach`): evenly along a
/// line or an arc, piece by piece along a path, the smaller scale of a step's two ends
/// taken (a step never runs onto a tighter bend at the larger advance), and the last at
/// the span's end.
fn stations(axis: &Axis, (first, last): (f64, f64), p: f64, reach: f64) -> Vec<f64> {
    if !matches!(axis, Axis::Path(_)) {
        let p = p * axis.advance_scale(first, reach);
        let loops = ((last - first) / p).ceil().max(1.0) as usize;
        return (0..=loops)
            .map(|k| first + (last - first) * k as f64 / loops as f64)
            .collect();
    }
    let scale = |a: f64| axis.advance_scale(a, reach);
    let mut out = vec![first];
    let mut a = first;
    while a < last {
        let step = p * scale(a).min(scale(a + p * scale(a)));
        a = (a + step).min(last);
        out.push(a);
    }
    out
}

/// A strip's middle line and width when it runs along a path of straight stretches and
/// bends (an L- or S-shaped slot) or along a smooth curve (a cam track): its width `w`
/// from its area and perimeter (a band of length L and width w has area L w and
/// perimeter 2 L + 2 w), under R; its core (the strip shrunk by 0.4 w, a thin band about
/// the middle line) one loop with exactly two ends, where it turns back on itself (a
/// branching strip has more); the middle line halfway between the core's two sides (its
/// legs met at corners, [`corners`], else the line itself within 0.02 w), its corners
/// rounded by w / 2 (the middle of the strip round an inner corner is the arc of that
/// radius about it), run on to the strip's ends; at least 3 R long, the strip's area at
/// least [`STRAIGHT`] of its length times its width.
fn bent(face: &Region, r: f64) -> Option<(Axis, f64)> {
    use std::f64::consts::PI;
    let (area, perimeter) = (face.area(), face.perimeter());
    // The smaller root of w² − (P / 2) w + A = 0 (none: fatter than any band).
    let disc = 0.25 * perimeter * perimeter - 4.0 * area;
    let root = (disc >= 0.0).then(|| disc.sqrt())?;
    let w = 2.0 * area / (0.5 * perimeter + root);
    // Too thin to loop in, too short, or not a band.
    if !(w > 0.1 * r && w < r && 0.5 * perimeter - w >= 3.0 * r && face.loops().len() == 1) {
        return None;
    }
    let core = face.offset(-0.4 * w);
    let [ring] = &core.to_polylines(0.01 * w)[..] else {
        return None;
    };
    // The core's loop at points 0.05 w apart.
    let step = 0.05 * w;
    let pts = resampled(ring, step);
    let n = pts.len();
    if n < 16 {
        return None;
    }
    // The turn at each point, and over a window of w about it: the core's two ends
    // turn it back through 180°, a bend turns it no more than the bend does.
    let turn = |i: usize| {
        let (a, b, c) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
        (b - a).angle_to(c - b).abs()
    };
    let turns: Vec<f64> = (0..n).map(turn).collect();
    let half = ((0.5 * w / step).round() as usize).max(1);
    let window = |i: usize| {
        (0..=2 * half)
            .map(|k| turns[(i + n - half + k) % n])
            .sum::<f64>()
    };
    let windows: Vec<f64> = (0..n).map(window).collect();
    let tip = 0.8 * PI;
    // Runs of points turning as an end does: there must be two, the ends.
    let mut ends = Vec::new();
    let start = (0..n).find(|&i| windows[i] < tip)?;
    let mut best: Option<usize> = None;
    for i in (0..n).map(|k| (start + k) % n) {
        if windows[i] >= tip {
            best = Some(best.map_or(i, |b| if windows[i] > windows[b] { i } else { b }));
        } else if let Some(b) = best.take() {
            ends.push(b);
        }
    }
    ends.extend(best);
    let [e0, e1] = ends[..] else {
        return None;
    };
    // The middle line: each point of one side moved halfway to the nearest point of the
    // other. Both sides run from the first end to the second, so that nearest point
    // moves on along the other side: it is looked for within 4 w of the last one.
    let side = |from: usize, to: usize| -> Vec<DVec2> {
        let len = (to + n - from) % n;
        (0..=len).map(|k| pts[(from + k) % n]).collect()
    };
    let one = side(e0, e1);
    let mut other = side(e1, e0);
    other.reverse();
    let reach = ((4.0 * w / step).ceil() as usize).max(2);
    // Within a width of the ends the other side is the end itself (or a mouth slanted
    // or flared where the strip meets the domain): those points are left out, and the
    // line is run on to the strip's ends below.
    let (t0, t1) = (pts[e0], pts[e1]);
    let mut j = 0usize;
    let mut middle = Vec::new();
    for &q in one.iter() {
        if q.distance(t0).min(q.distance(t1)) <= w {
            continue;
        }
        let lo = j.saturating_sub(reach);
        let hi = (j + reach).min(other.len() - 1);
        let mut best = (f64::INFINITY, q, j);
        for k in lo..hi {
            let (d2, t) = crate::geom::region::segment_nearest(q, other[k], other[k + 1]);
            if d2 < best.0 {
                best = (d2, other[k].lerp(other[k + 1], t), k);
            }
        }
        j = best.2;
        middle.push(0.5 * (q + best.1));
    }
    let pts3: Vec<_> = middle.iter().map(|p| p.extend(0.0)).collect();
    let kept = crate::geom::polyline::kept(&pts3, 0.02 * w);
    // Straight legs met at corners, run on along the end legs; else (a smooth curve, a
    // cam track) the middle line itself within 0.02 w, run on along its last 0.5 w
    // (its last chord may be a millimetre long and turn on a curve).
    let (mut line, u0, u1) = match corners(&middle, &kept, w) {
        Some(line) => {
            let k = line.len();
            let (u0, u1) = (line[0] - line[1], line[k - 1] - line[k - 2]);
            (line, u0, u1)
        }
        None if kept.len() >= 2 && middle.len() >= 2 => {
            let m = ((0.5 * w / step).round() as usize).clamp(1, middle.len() - 1);
            let k = middle.len();
            let (u0, u1) = (middle[0] - middle[m], middle[k - 1] - middle[k - 1 - m]);
            (kept.iter().map(|&i| middle[i]).collect::<Vec<_>>(), u0, u1)
        }
        None => return None,
    };
    // Run on along each end's direction to where it leaves the strip.
    let k = line.len();
    let run_on = |p: DVec2, u: DVec2| {
        let u = u.normalize_or_zero();
        let steps = (0..=400).map(|i| i as f64 * 0.01 * w);
        let inside = steps.take_while(|&d| face.contains(p + d * u)).last();
        p + inside.unwrap_or(0.0) * u
    };
    line[0] = run_on(line[0], u0);
    line[k - 1] = run_on(line[k - 1], u1);
    let axis = rounded(&line, 0.5 * w)?;
    let len = axis.length();
    (len >= 3.0 * r && area >= STRAIGHT * len * w).then_some((axis, w))
}

/// The corners of a strip's middle line through the points `middle` (in order along it,
/// `w` the strip's width): its straight legs (the stretches between the points `kept`
/// by Douglas–Peucker within 0.02 w that are at least 1.5 w long, each a least-squares
/// line through its points away from its ends) met where their lines cross. The wiggle
/// a bend leaves between two legs (at most 8 w long, the corner within 4 w of the
/// first's end) is dropped, and legs within 5° of each other are one. From the first
/// leg's first point to the last leg's last; `None` without a leg or where two legs'
/// lines cross far from where they meet.
fn corners(middle: &[DVec2], kept: &[usize], w: f64) -> Option<Vec<DVec2>> {
    // Each leg: a point on its line, its direction, and its first and last points.
    let mut legs: Vec<(DVec2, DVec2, usize, usize)> = Vec::new();
    for s in kept.windows(2) {
        let (a, b) = (s[0], s[1]);
        if middle[a].distance(middle[b]) < 1.5 * w {
            continue;
        }
        let away = (a..=b).filter(|&i| {
            middle[i]
                .distance(middle[a])
                .min(middle[i].distance(middle[b]))
                >= 0.5 * w
        });
        let fit: Vec<DVec2> = away.map(|i| middle[i]).collect();
        if fit.len() < 2 {
            continue;
        }
        let (c, mut u) = principal(&fit);
        if u.dot(middle[b] - middle[a]) < 0.0 {
            u = -u;
        }
        match legs.last_mut() {
            // Within 5° of the leg before: the same leg, on to here.
            Some(last) if last.1.angle_to(u).abs() < 5f64.to_radians() => last.3 = b,
            _ => legs.push((c, u, a, b)),
        }
    }
    let (first, last) = (legs.first()?, legs.last()?);
    let on = |(c, u, _, _): &(DVec2, DVec2, usize, usize), p: DVec2| *c + (p - *c).dot(*u) * *u;
    let mut line = vec![on(first, middle[first.2])];
    for pair in legs.windows(2) {
        let ((c0, u0, _, b0), (c1, u1, a1, _)) = (pair[0], pair[1]);
        // Between them at most a bend's wiggle.
        let gap: f64 = middle[b0..=a1]
            .windows(2)
            .map(|s| s[0].distance(s[1]))
            .sum();
        let cross = u0.perp_dot(u1);
        if gap > 8.0 * w || cross.abs() < 1e-9 {
            return None;
        }
        let t = (c1 - c0).perp_dot(u1) / cross;
        let corner = c0 + t * u0;
        if corner.distance(middle[b0]) > 4.0 * w {
            return None;
        }
        line.push(corner);
    }
    line.push(on(last, middle[last.3]));
    Some(line)
}

/// The polyline `line` as lines and arcs, each corner rounded by an arc of radius `f`
/// (less where the corner's two sides are too short for it, sharing each side between
/// its two ends' corners); `None` when a side has no length.
fn rounded(line: &[DVec2], f: f64) -> Option<Axis> {
    let k = line.len();
    let dirs: Vec<DVec2> = line
        .windows(2)
        .map(|s| (s[1] - s[0]).normalize_or_zero())
        .collect();
    if dirs.contains(&DVec2::ZERO) {
        return None;
    }
    let lens: Vec<f64> = line.windows(2).map(|s| s[0].distance(s[1])).collect();
    // At each inner corner: the turn, and the radius and cut back along each side.
    let corners: Vec<(f64, f64, f64)> = (1..k - 1)
        .map(|i| {
            let turn = dirs[i - 1].angle_to(dirs[i]);
            let t = (0.5 * turn.abs()).tan();
            let room = 0.5 * lens[i - 1].min(lens[i]);
            let radius = if t > 1e-9 { f.min(room / t) } else { 0.0 };
            (turn, radius, radius * t)
        })
        .collect();
    let mut pieces = Vec::new();
    let mut from = line[0];
    for i in 1..k {
        let back = if i < k - 1 { corners[i - 1].2 } else { 0.0 };
        let to = line[i] - back * dirs[i - 1];
        if from.distance(to) > 1e-9 {
            pieces.push(Axis::Line { from, to });
        }
        from = to;
        if i < k - 1 {
            let (turn, radius, cut) = corners[i - 1];
            if radius > 1e-9 {
                let left = if turn > 0.0 { 1.0 } else { -1.0 };
                let centre = to + left * radius * dirs[i - 1].perp();
                pieces.push(Axis::Arc {
                    centre,
                    radius,
                    a0: (to - centre).to_angle(),
                    sweep: turn,
                });
                from = line[i] + cut * dirs[i];
            }
        }
    }
    (!pieces.is_empty()).then_some(Axis::Path(pieces))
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
    /// end at the strip's end.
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
    }

    /// The sides of a strip `w` wide whose middle runs from `a` along `d1` for `l1`, then
    /// along `d2` for `l2` (the sides' corners where each side of one leg meets the same
    /// side of the other), as one closed polyline.
    fn bent_strip(a: DVec2, d1: DVec2, l1: f64, d2: DVec2, l2: f64, w: f64) -> Vec<DVec2> {
        let (n1, n2) = (d1.perp(), d2.perp());
        let v = a + l1 * d1;
        let meet = |side: f64| {
            let (p, q) = (a + side * 0.5 * w * n1, v + side * 0.5 * w * n2);
            p + d1 * ((q - p).perp_dot(d2) / d1.perp_dot(d2))
        };
        let end = v + l2 * d2;
        vec![
            a - 0.5 * w * n1,
            meet(-1.0),
            end - 0.5 * w * n2,
            end + 0.5 * w * n2,
            meet(1.0),
            a + 0.5 * w * n1,
        ]
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// A strip off a wide area, bent once through any angle from 20° to 100° either
        /// way, of any width from 0.3 R to 0.95 R and legs of 5 to 15 widths and more than
        /// 3 R in all, is a slot along a path as long as its middle line (less what
        /// rounding its corner by w / 2 takes: (2 tan(θ/2) − θ) w / 2), open at the
        /// area, its loops no narrower than the strip lets them be.
        #[test]
        fn every_strip_bent_once_is_a_slot_along_its_middle(
            turn in 20.0f64..100.0,
            left in proptest::prelude::any::<bool>(),
            w in 0.3f64..0.95,
            l1 in 5.0f64..15.0,
            l2 in 5.0f64..15.0,
        ) {
            let r = 1.0;
            let domain = Region::rectangle(DVec2::new(0.0, 0.0), DVec2::new(20.0, 20.0));
            let theta = turn.to_radians() * if left { 1.0 } else { -1.0 };
            let (d1, d2) = (DVec2::X, DVec2::from_angle(theta));
            let (l1, l2) = (l1 * w + 0.5, l2 * w);
            proptest::prop_assume!(l1 + l2 > 3.5 * r);
            let strip = bent_strip(DVec2::new(19.5, 10.0), d1, l1, d2, l2, w);
            let found = slots(&Region::from_polylines([strip]).union(&domain), &domain, r);
            let [(slot, _)] = &found[..] else {
                return Err(proptest::test_runner::TestCaseError::fail(format!("{found:?}")));
            };
            proptest::prop_assert!(matches!(slot.axis, Axis::Path(_)), "{slot:?}");
            proptest::prop_assert!(slot.open, "{slot:?}");
            let t = theta.abs();
            let want = (l1 - 0.5) + l2 - (2.0 * (0.5 * t).tan() - t) * 0.5 * w;
            let got = slot.axis.length();
            proptest::prop_assert!((got - want).abs() < 0.05 * w + 0.01, "{got} {want}");
            proptest::prop_assert!(slot.radius >= EVEN * 0.5 * w, "{slot:?}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]
        /// Whatever the slot off a square (one to three legs at random turns and lengths,
        /// its bends rounded, 2.05 R to 2.95 R wide, crossing itself or not), finding the
        /// slots and planning their loops never panics, and every loop's centre stays in
        /// the sharp tool-centre domain by the loop's radius.
        #[test]
        fn any_slot_gives_loops_that_stay_in_the_domain(
            legs in proptest::collection::vec((-100.0f64..100.0, 5.0f64..15.0), 1..4),
            width in 2.05f64..2.95,
            r in 1.0f64..2.0,
        ) {
            let width = width * r;
            let mut face = Region::rectangle(DVec2::ZERO, DVec2::splat(20.0));
            let (mut at, mut heading) = (DVec2::new(19.0, 10.0), 0.0f64);
            for (turn, len) in legs {
                heading += turn.to_radians();
                let d = DVec2::from_angle(heading);
                let (n, to) = (0.5 * width * d.perp(), at + len * d);
                let leg = Region::from_polylines([vec![at - n, to - n, to + n, at + n]]);
                face = face.union(&leg).union(&Region::circle(to, 0.5 * width));
                at = to;
            }
            let sharp = face.offset(-r);
            let domain = sharp.offset(-0.5 * r).offset(0.5 * r);
            let settings = Settings { r, target_deg: 59.0, helix_radius: 0.8 * r, climb: true };
            let found = slots(&sharp, &domain, r);
            for (slot, _) in found {
                let Some((_, pass)) = pass(&slot, &settings) else {
                    continue;
                };
                for seg in &pass.segs {
                    if let crate::cam::linking::Seg::Arc { center: c, .. } = *seg {
                        let room = sharp.contains(c).then(|| sharp.boundary_distance(c));
                        proptest::prop_assert!(
                            room.is_some_and(|d| d >= slot.radius),
                            "{c:?} {room:?} {slot:?}"
                        );
                    }
                }
            }
        }
    }

    /// A strip bent through a right angle (15 mm along X off the area, then 10 mm down,
    /// 1 wide) is a path: a line along its middle to 0.5 short of the corner, a quarter
    /// circle of 0.5 about the strip's inner corner, a line down to its end; 15 + π/4 +
    /// 9.5 long. One bent twice (an S) is a path with two rounded corners; one with a
    /// branch (a T) is none.
    #[test]
    fn a_bent_strip_is_a_path_along_its_middle_with_its_corners_rounded() {
        let domain = Region::rectangle(DVec2::new(0.0, 0.0), DVec2::new(20.0, 20.0));
        let strip = |pts: &[(f64, f64)]| {
            let pts = pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
            Region::from_polylines([pts]).union(&domain)
        };
        let found = slots(
            &strip(&[
                (20.0, 9.5),
                (35.0, 9.5),
                (35.0, 0.0),
                (36.0, 0.0),
                (36.0, 10.5),
                (20.0, 10.5),
            ]),
            &domain,
            3.0,
        );
        let [(slot, _)] = &found[..] else {
            panic!("{found:?}")
        };
        let Axis::Path(pieces) = &slot.axis else {
            panic!("{slot:?}")
        };
        let [Axis::Line { from, to }, Axis::Arc {
            centre,
            radius,
            sweep,
            ..
        }, Axis::Line { from: f2, to: t2 }] = pieces[..]
        else {
            panic!("{pieces:?}")
        };
        let near = |p: DVec2, x: f64, y: f64| p.distance(DVec2::new(x, y)) < 0.02;
        assert!(near(from, 20.0, 10.0) && near(to, 35.0, 10.0), "{pieces:?}");
        assert!(
            near(centre, 35.0, 9.5) && (radius - 0.5).abs() < 0.02,
            "{pieces:?}"
        );
        assert!(
            (sweep + std::f64::consts::FRAC_PI_2).abs() < 0.01,
            "{pieces:?}"
        );
        assert!(near(f2, 35.5, 9.5) && near(t2, 35.5, 0.0), "{pieces:?}");
        let length = 15.0 + 9.5 + std::f64::consts::FRAC_PI_4;
        assert!(
            (slot.axis.length() - length).abs() < 0.05,
            "{}",
            slot.axis.length()
        );
        assert!(slot.open && (slot.radius - 0.484).abs() < 0.01, "{slot:?}");
        let s_shaped = strip(&[
            (20.0, 9.5),
            (30.0, 9.5),
            (30.0, 0.5),
            (40.0, 0.5),
            (40.0, 1.5),
            (31.0, 1.5),
            (31.0, 10.5),
            (20.0, 10.5),
        ]);
        let found = slots(&s_shaped, &domain, 3.0);
        let [(slot, _)] = &found[..] else {
            panic!("{found:?}")
        };
        let Axis::Path(pieces) = &slot.axis else {
            panic!("{slot:?}")
        };
        let arcs = pieces
            .iter()
            .filter(|p| matches!(p, Axis::Arc { .. }))
            .count();
        assert_eq!((pieces.len(), arcs), (5, 2), "{pieces:?}");
        let tee = strip(&[
            (20.0, 9.5),
            (40.0, 9.5),
            (40.0, 10.5),
            (30.5, 10.5),
            (30.5, 20.0),
            (29.5, 20.0),
            (29.5, 10.5),
            (20.0, 10.5),
        ]);
        assert!(slots(&tee, &domain, 3.0).is_empty());
    }
}
