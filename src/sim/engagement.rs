//! The engagement certificate: for every feed move, the cutter's radial engagement (the
//! angle of its circle that meets material) and axial depth, measured against the dexel
//! stock as it is just before the move cuts.
//!
//! **The measure.** Along each feed sweep, at samples no further apart than the
//! resolution, the cutter's circle of full radius R is sampled at points about one cell
//! apart (bin centres, so a half circle is exactly 180°). A point meets material when the
//! stock top there is above the cutting edge's lowest point at radius R
//! (tip + `height_at(R)`: the flat bottom of an end mill) by more than [`ENGAGED_EPS`].
//! Only the front half of the circle (within 90° of the direction of travel) counts: the
//! back half is where the tool has just been. The engagement of a sample is the summed
//! angle of the engaged points; a move's engagement is the largest over its samples. A
//! move with no horizontal travel (a plunge) is measured over the whole circle, so a
//! plunge into solid stock reads 360°. The axial depth is how far the engaged material
//! reaches above the tip, up to the flute length.
//!
//! For a straight cut at step-over s beside a cleared area this reads acos(1 − s/R); a
//! full-width slot reads 180°; air reads 0.
//!
//! **How it runs.** The stock is cut tile by tile in parallel, each tile applying its
//! sweeps in program order. The meter has no pass of its own: [`super::sweep::apply`]
//! shows each cell it visits (out to half a cell's diagonal beyond the cutter's radius)
//! to the sweep's [`Probe`] with the cell's top as it is before the cut, and the probe
//! asks which samples' ring points that cell holds — by the cell's place across and
//! along the travel for a line, by walking the samples whose ring passes the cell for an
//! arc or a plunge — and counts each such point exactly as a walk round every ring
//! would (the same offsets, the same arithmetic). Cells with no material above the
//! sweep's cutting edge, nearly all of them behind an adaptive path, cost nothing more.
//! Most cells with material hold no ring point, and cheap bounds turn them away before
//! any per-sample work: for a line, the cell's place across the travel bounds where
//! along it the front points can be; for an arc, a cell beyond both ends of its turn
//! farther than R from both end samples, or behind the first and last samples of a turn
//! of at most half a circle, holds none. Samples are placed (and an own arc made) only
//! when a cell needs them. Every sampled point lies in one tile, so a sample's engaged angle is a sum over tiles
//! of integer point counts: the result does not depend on the thread count or tile
//! order. A sample on a flat arc that circles inside the cutter (radius below R) leaves
//! out the points its own earlier part of the arc has already cut.

use super::dexel::{ceil_i, floor_i, Grid};
use super::sweep::{Geo, Sweep, ToolModel};
use super::{MoveRef, Simulation};
use crate::geom::{DVec2, DVec3};
use serde::Serialize;
use std::f64::consts::TAU;

/// Material thinner than this above the cutting edge (mm) does not count as engaged.
pub const ENGAGED_EPS: f64 = 1e-3;

/// Width of the report's histogram bins (degrees).
pub const BIN_DEG: f64 = 10.0;

/// One sample's share from one tile: global sample index, engaged points, axial depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    sample: u32,
    points: u32,
    depth: f32,
}

/// Half a cell's diagonal (in cells) and room for rounding: a ring point lies within this
/// of the centre of the cell that holds it.
const HALF_DIAG: f64 = 0.5 * std::f64::consts::SQRT_2 + 1e-6;

/// Half the extent of a cell along (and across) the unit direction `u`, with room for
/// rounding: a point in a cell is within this of its centre in both.
fn half_width(u: DVec2) -> f64 {
    0.5 * (u.x.abs() + u.y.abs()) + 1e-6
}

/// Spacing of the lateral offsets [`Ring::front_within`] looks up (cells).
const LAT_BIN: f64 = 1.0 / 16.0;

/// The sampled circle of one tool: unit offsets at bin centres, starting 90° to the
/// right of the direction of travel, counter-clockwise.
#[derive(Debug, Clone)]
struct Ring {
    radius: f64,
    /// Lowest point of the cutting edge at the full radius, above the tip.
    edge: f64,
    flute: f64,
    units: Vec<DVec2>,
    /// The same offsets scaled to the radius in cells (radius / resolution).
    cells: Vec<DVec2>,
    /// At lateral offsets `lat0 + b · LAT_BIN` (cells, left of travel): the first front
    /// point at or beyond it (lateral offsets rise with j over the front half).
    first_at: Vec<u32>,
    lat0: f64,
}

impl Ring {
    fn new(tool: &ToolModel, resolution: f64) -> Ring {
        let radius = tool.radius();
        let n = ((TAU * radius / resolution).ceil() as usize).clamp(72, 4096);
        let n = n + n % 2;
        let step = TAU / n as f64;
        let units: Vec<DVec2> = (0..n)
            .map(|j| DVec2::from_angle(-0.25 * TAU + (j as f64 + 0.5) * step))
            .collect();
        let in_cells = radius / resolution;
        let cells: Vec<DVec2> = units.iter().map(|&u| in_cells * u).collect();
        let front = &cells[..n / 2];
        let lat0 = -(in_cells + 1.0);
        let edges = (2.0 * (in_cells + 1.0) / LAT_BIN).ceil() as usize + 2;
        let first_at = (0..edges)
            .map(|b| front.partition_point(|w| w.y < lat0 + b as f64 * LAT_BIN) as u32)
            .collect();
        Ring {
            radius,
            edge: tool.cutter.height_at(radius).unwrap_or(0.0),
            flute: tool.cutter.flute_length,
            cells,
            units,
            first_at,
            lat0,
        }
    }
    /// The front points whose lateral offset may lie in [lo, hi] (cells), as a range of
    /// indices (a few more at the ends).
    #[inline]
    fn front_within(&self, lo: f64, hi: f64) -> (usize, usize) {
        let last = self.first_at.len() as i64 - 1;
        let b0 = floor_i((lo - self.lat0) / LAT_BIN).clamp(0, last);
        let b1 = floor_i((hi - self.lat0) / LAT_BIN).clamp(-1, last - 1) + 1;
        (
            self.first_at[b0 as usize] as usize,
            self.first_at[b1 as usize] as usize,
        )
    }
    fn degrees_per_point(&self) -> f64 {
        360.0 / self.units.len() as f64
    }
}

/// Where one sample of a sweep is: tool tip, XY direction of travel (zero for a plunge),
/// and for flat arcs inside the cutter the part of the arc already run.
#[cfg(test)]
struct Pose {
    tip: DVec3,
    dir: DVec2,
    own: Option<OwnArc>,
}

/// Samples of a sweep at spacing `step`: the count and the pose of sample `i`.
fn sample_count(geo: &Geo, step: f64) -> usize {
    let len = match *geo {
        Geo::Line { a, b } => a.truncate().distance(b.truncate()),
        Geo::Arc { r, sweep, .. } => r * sweep.abs(),
    };
    (len / step).ceil() as usize + 1
}

/// An upper bound on the XY distance the tip moves between consecutive samples of `n`
/// (infinite for a single sample, which has no next one).
fn tip_spacing(geo: &Geo, n: usize) -> f64 {
    if n < 2 {
        return f64::INFINITY;
    }
    let len = match *geo {
        Geo::Line { a, b } => a.truncate().distance(b.truncate()),
        // The arc length bounds the chord.
        Geo::Arc { r, sweep, .. } => r * sweep.abs(),
    };
    len * (1.0 + 1e-9) / (n - 1) as f64
}

/// The parameter of sample `i` of `n` along its sweep. A move without horizontal travel
/// has one sample, at its end (the deepest point of a plunge).
fn sample_t(i: usize, n: usize) -> f64 {
    if n > 1 {
        i as f64 / (n - 1) as f64
    } else {
        1.0
    }
}

/// True when the samples of a sweep on `geo` leave out their own arc's earlier part (a
/// flat arc circling inside a cutter of `radius`).
fn has_own_arc(geo: &Geo, radius: f64) -> bool {
    match *geo {
        Geo::Line { .. } => false,
        Geo::Arc { r, za, zb, .. } => (za - zb).abs() <= ENGAGED_EPS && r < radius,
    }
}

/// The part of its own arc sample `i` of `n` has run, where [`has_own_arc`] says it has
/// one, worked out from the angles alone (the reference form; the probe builds the same
/// arc from its samples' directions).
#[cfg(test)]
fn own_arc(geo: &Geo, i: usize, n: usize, radius: f64) -> Option<OwnArc> {
    match *geo {
        Geo::Arc {
            c, r, a0, sweep, ..
        } if has_own_arc(geo, radius) => Some(OwnArc::new(c, r, a0, sweep * sample_t(i, n))),
        _ => None,
    }
}

/// Tip, direction of travel and (on an arc) unit direction from the arc's centre of
/// sample `i` of `n` (its own arc is made apart, [`OwnArc::from_units`]).
fn place(geo: &Geo, i: usize, n: usize) -> (DVec3, DVec2, DVec2) {
    let t = sample_t(i, n);
    match *geo {
        Geo::Line { a, b } => (
            a.lerp(b, t),
            (b - a).truncate().normalize_or_zero(),
            DVec2::ZERO,
        ),
        Geo::Arc {
            c,
            r,
            a0,
            sweep,
            za,
            zb,
        } => {
            let ang = a0 + sweep * t;
            let u = DVec2::from_angle(ang);
            let dir = if sweep >= 0.0 { u.perp() } else { -u.perp() };
            let dir = if r * sweep.abs() > 1e-9 {
                dir
            } else {
                DVec2::ZERO
            };
            ((c + r * u).extend(za + (zb - za) * t), dir, u)
        }
    }
}

#[cfg(test)]
fn pose(geo: &Geo, i: usize, n: usize, radius: f64) -> Pose {
    let (tip, dir, _) = place(geo, i, n);
    Pose {
        tip,
        dir,
        own: own_arc(geo, i, n, radius),
    }
}

/// The part of a flat arc inside the cutter that a sample has already run: about `c`
/// of radius `r` from angle `a0` through `sweep`, with its end points.
#[derive(Debug, Clone, Copy)]
struct OwnArc {
    c: DVec2,
    r: f64,
    a0: f64,
    sweep: f64,
    start: DVec2,
    end: DVec2,
    /// Unit directions from `c` to the start and the end.
    u0: DVec2,
    u1: DVec2,
}

impl OwnArc {
    #[cfg(test)]
    fn new(c: DVec2, r: f64, a0: f64, sweep: f64) -> OwnArc {
        OwnArc::from_units(
            c,
            r,
            a0,
            sweep,
            DVec2::from_angle(a0),
            DVec2::from_angle(a0 + sweep),
        )
    }

    /// [`OwnArc::new`] given the unit directions of the start and the end (a sample's
    /// own, from [`place`]: the same angle, so the same values).
    fn from_units(c: DVec2, r: f64, a0: f64, sweep: f64, u0: DVec2, u1: DVec2) -> OwnArc {
        OwnArc {
            c,
            r,
            a0,
            sweep,
            start: c + r * u0,
            end: c + r * u1,
            u0,
            u1,
        }
    }

    /// Whether the direction `d` (of length `len`) from the centre lies within the run's
    /// angles, where the sides of the start and end directions tell it by a margin (10⁻⁹
    /// of a radian) far beyond the rounding of the angles the exact test works out;
    /// `None` near those directions. A run of a full turn or more holds every angle.
    #[inline]
    fn within_clearly(&self, d: DVec2, len: f64) -> Option<bool> {
        if self.sweep.abs() >= TAU {
            return Some(true);
        }
        let sign = if self.sweep >= 0.0 { 1.0 } else { -1.0 };
        let m = 1e-9 * len;
        let (a, b) = (sign * self.u0.perp_dot(d), sign * d.perp_dot(self.u1));
        if self.sweep.abs() <= 0.5 * TAU {
            if a > m && b > m {
                Some(true)
            } else if a < -m || b < -m {
                Some(false)
            } else {
                None
            }
        } else if a > m || b > m {
            Some(true)
        } else if a < -m && b < -m {
            Some(false)
        } else {
            None
        }
    }

    /// True when `q` is within `radius` of the arc (already cut by the cutter's earlier
    /// positions on it); the angle is worked out only for points beside the arc.
    fn covers(&self, q: DVec2, radius: f64) -> bool {
        let inside = radius * (1.0 - 1e-9);
        if q.distance(self.start) < inside || q.distance(self.end) < inside {
            return true;
        }
        let d = q - self.c;
        let len = d.length();
        if (len - self.r).abs() >= inside {
            return false;
        }
        self.within_clearly(d, len)
            .unwrap_or_else(|| self.within(d))
    }

    /// Whether the direction `d` from the centre lies within the run's angles, by the
    /// angles themselves.
    fn within(&self, d: DVec2) -> bool {
        let rel = (d.to_angle() - self.a0).rem_euclid(TAU);
        if self.sweep >= 0.0 {
            rel <= self.sweep
        } else {
            rel == 0.0 || rel >= TAU + self.sweep
        }
    }
}

/// Accumulates the engagement of every feed sweep of a simulation.
#[derive(Debug, Clone)]
pub struct Meter {
    /// First sample of each sweep (one more entry at the end: the total).
    first: Vec<u32>,
    rings: Vec<Ring>,
    step: f64,
    /// Highest stock Z: samples with the cutting edge above it meet nothing.
    z_max: f64,
    points: Vec<u32>,
    depth: Vec<f32>,
}

impl Meter {
    /// A meter for `sweeps` of `tools` on a grid of `grid` with stock up to `z_max`;
    /// rapids are not measured (material they touch is a collision).
    pub fn new(sweeps: &[Sweep], tools: &[ToolModel], grid: &Grid, z_max: f64) -> Meter {
        let step = grid.resolution;
        let mut first = Vec::with_capacity(sweeps.len() + 1);
        let mut total = 0u32;
        for s in sweeps {
            first.push(total);
            if !s.rapid {
                total = total.saturating_add(sample_count(&s.geo, step) as u32);
            }
        }
        first.push(total);
        Meter {
            first,
            rings: tools.iter().map(|t| Ring::new(t, step)).collect(),
            step,
            z_max,
            points: vec![0; total as usize],
            depth: vec![0.0; total as usize],
        }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.first.capacity() * 4 + self.points.capacity() * 4 + self.depth.capacity() * 4
    }

    /// The measure of sweep `si` (`None` for a rapid), to be shown the cells of one tile
    /// as [`super::sweep::apply`] visits them, before it cuts them.
    pub fn probe<'a>(
        &'a self,
        grid: &Grid,
        si: usize,
        sweep: &Sweep,
        scratch: &'a mut Scratch,
    ) -> Option<Probe<'a>> {
        let (lo, hi) = (self.first[si], self.first[si + 1]);
        if lo == hi {
            return None;
        }
        let ring = &self.rings[sweep.tool as usize];
        let n = (hi - lo) as usize;
        let res = grid.resolution;
        let z_low = match sweep.geo {
            Geo::Line { a, b } => a.z.min(b.z),
            Geo::Arc { za, zb, .. } => za.min(zb),
        };
        Some(Probe {
            ring,
            geo: sweep.geo,
            origin: grid.origin,
            res,
            rc: ring.radius / res,
            z_max: self.z_max,
            lo,
            n,
            floor: z_low + ring.edge - 1e-9,
            per_spacing: 1.0 / (tip_spacing(&sweep.geo, n) / res + 1e-9),
            line: None,
            ends: None,
            own: has_own_arc(&sweep.geo, ring.radius),
            own_u0: match sweep.geo {
                Geo::Arc { a0, .. } if has_own_arc(&sweep.geo, ring.radius) => {
                    DVec2::from_angle(a0)
                }
                _ => DVec2::ZERO,
            },
            ready: false,
            scratch,
        })
    }

    /// Adds the hits of one tile.
    pub fn merge(&mut self, hits: &[Hit]) {
        for h in hits {
            let k = h.sample as usize;
            self.points[k] += h.points;
            self.depth[k] = self.depth[k].max(h.depth);
        }
    }

    /// Forgets what sweeps from `applied` on measured (the stock went back to before them).
    pub fn forget_from(&mut self, applied: usize) {
        let k = self.first[applied.min(self.first.len() - 1)] as usize;
        self.points[k..].fill(0);
        self.depth[k..].fill(0.0);
    }

    /// The engagement of each of `moves` moves (the largest over its sweeps' samples).
    pub fn per_move(&self, sweeps: &[Sweep], moves: usize) -> Vec<MoveEngagement> {
        let mut out = vec![MoveEngagement::default(); moves];
        for (si, s) in sweeps.iter().enumerate() {
            let (lo, hi) = (self.first[si] as usize, self.first[si + 1] as usize);
            if lo == hi {
                continue;
            }
            let per = self.rings[s.tool as usize].degrees_per_point();
            let m = &mut out[s.mv as usize];
            m.measured = true;
            for k in lo..hi {
                m.engagement_deg = m.engagement_deg.max(self.points[k] as f64 * per);
                m.axial_mm = m.axial_mm.max(self.depth[k] as f64);
            }
        }
        out
    }

    /// Sample spacing along a move (mm).
    pub fn step(&self) -> f64 {
        self.step
    }
}

/// One sample of a sweep, ready for the cell test.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    /// Tip centre in cells from the grid's origin.
    g: DVec2,
    /// On an arc, the unit direction from its centre to the tip.
    u: DVec2,
    /// Tip centre (mm), for the own-arc test.
    c: DVec2,
    /// Direction the ring is turned to (X for a plunge).
    dir: DVec2,
    /// A plunge: the whole ring counts, not only its front half.
    plunge: bool,
    /// Half the cell's extent along and across `dir`: a point in a cell is within this
    /// of its centre in both.
    hw: f64,
    bottom: f64,
    tip_z: f64,
    /// The cutting edge is above all the stock: it meets nothing.
    clear: bool,
}

/// Buffers one tile reuses from sweep to sweep.
#[derive(Debug, Default)]
pub struct Scratch {
    /// The samples, each placed when a cell first needs it (`placed`).
    samples: Vec<Sample>,
    placed: Vec<bool>,
    /// Each sample's own arc, made when a point first needs it.
    own: Vec<Option<OwnArc>>,
    points: Vec<u32>,
    tops: Vec<f64>,
}

/// What bounds the cells an arc's rings can reach: its centre (cells), the first and last
/// sample centres from it, and its turn (sign and whether it is at most half a turn);
/// arcs of a full turn or more have none. For an arc with travel of at most half a turn,
/// also the first and last samples' directions of travel.
#[derive(Debug, Clone, Copy)]
struct ArcEnds {
    c: DVec2,
    d0: DVec2,
    d1: DVec2,
    g0: DVec2,
    g1: DVec2,
    sign: f64,
    half: bool,
    dirs: Option<(DVec2, DVec2)>,
}

impl ArcEnds {
    /// True when `q` (cells) lies beyond both ends of the arc's turn as seen from its
    /// centre, where the nearest point of the arc, and so of any sample centre, is an end.
    #[inline]
    fn beyond(&self, q: DVec2) -> bool {
        let d = q - self.c;
        let (a, b) = (
            self.sign * self.d0.perp_dot(d),
            self.sign * d.perp_dot(self.d1),
        );
        if self.half {
            a < 0.0 || b < 0.0
        } else {
            a < 0.0 && b < 0.0
        }
    }

    /// True when `q` (cells) lies behind the first and the last sample by more than
    /// [`HALF_DIAG`], so behind every sample: sample k's offset along its travel is
    /// |q − c| sin(angle from it to q), a sinusoid in the sample's angle, and where one is
    /// below a negative level at both ends of a stretch of at most half a turn it is below
    /// it all along (the stretch where it is below is shorter than half a turn and the rest
    /// longer). No front point of any sample lies in the cell then.
    #[inline]
    fn behind(&self, q: DVec2) -> bool {
        const BEHIND: f64 = -(HALF_DIAG + 1e-6);
        self.dirs
            .is_some_and(|(t0, t1)| t0.dot(q - self.g0) < BEHIND && t1.dot(q - self.g1) < BEHIND)
    }
}

/// The measure of one sweep in one tile, made from the cells the removal visits: each
/// cell with material above the sweep's lowest cutting edge is asked which samples'
/// ring points it holds. Cells the sweep does not reach above its edge (most of them, in
/// cleared stock) cost nothing beyond the removal's own look at them. The points counted
/// are those a sample-by-sample walk round the ring counts: the same ring offsets, placed
/// by the same arithmetic, tested against the same top.
pub struct Probe<'a> {
    ring: &'a Ring,
    geo: Geo,
    origin: DVec2,
    res: f64,
    /// The ring's radius in cells.
    rc: f64,
    z_max: f64,
    lo: u32,
    n: usize,
    /// Below every sample's cutting edge: material at or under it meets nothing.
    floor: f64,
    /// The inverse of an upper bound on the distance between consecutive samples'
    /// centres (cells).
    per_spacing: f64,
    /// A straight sweep of two samples or more: its first centre, unit direction, step
    /// between samples (cells) and [`half_width`] of the direction.
    line: Option<(DVec2, DVec2, f64, f64)>,
    /// An arc of less than a full turn: its ends.
    ends: Option<ArcEnds>,
    /// The samples leave out their own arc (see [`has_own_arc`]), which starts in this
    /// direction from the arc's centre.
    own: bool,
    own_u0: DVec2,
    /// The samples are placed (on the first cell that might meet one).
    ready: bool,
    scratch: &'a mut Scratch,
}

impl Probe<'_> {
    /// How far from the path (mm) the cells to be shown reach: a ring point's cell
    /// centre is within half a diagonal of it.
    pub fn reach(&self) -> f64 {
        self.ring.radius + HALF_DIAG * self.res
    }

    fn prepare(&mut self) {
        let n = self.n;
        let sc = &mut *self.scratch;
        sc.samples.clear();
        sc.samples.resize(n, Sample::default());
        sc.placed.clear();
        sc.placed.resize(n, false);
        sc.own.clear();
        if self.own {
            sc.own.resize(n, None);
        }
        self.place(0);
        self.place(n - 1);
        let sc = &mut *self.scratch;
        if let Geo::Arc { c, sweep, .. } = self.geo {
            if sweep.abs() < TAU {
                let c = (c - self.origin) / self.res;
                let (s0, s1) = (sc.samples[0], sc.samples[n - 1]);
                let (g0, g1) = (s0.g, s1.g);
                let half = sweep.abs() <= 0.5 * TAU;
                self.ends = Some(ArcEnds {
                    c,
                    d0: g0 - c,
                    d1: g1 - c,
                    g0,
                    g1,
                    sign: if sweep >= 0.0 { 1.0 } else { -1.0 },
                    half,
                    dirs: (half && !s0.plunge).then_some((s0.dir, s1.dir)),
                });
            }
        }
        sc.points.clear();
        sc.points.resize(n, 0);
        sc.tops.clear();
        sc.tops.resize(n, f64::NEG_INFINITY);
        if let (Geo::Line { .. }, true) = (self.geo, n >= 2) {
            let (g0, g1) = (sc.samples[0].g, sc.samples[n - 1].g);
            let len = g0.distance(g1);
            if len > 1e-6 {
                let u = (g1 - g0) / len;
                self.line = Some((g0, u, len / (n - 1) as f64, half_width(u)));
            }
        }
        self.ready = true;
    }

    /// Places sample `k` if it is not yet.
    #[inline]
    fn place(&mut self, k: usize) {
        if !self.scratch.placed[k] {
            self.place_now(k);
        }
    }

    fn place_now(&mut self, k: usize) {
        let (tip, dir, u) = place(&self.geo, k, self.n);
        let bottom = tip.z + self.ring.edge;
        let c = tip.truncate();
        let plunge = dir == DVec2::ZERO;
        self.scratch.samples[k] = Sample {
            g: (c - self.origin) / self.res,
            u,
            c,
            dir: if plunge { DVec2::X } else { dir },
            plunge,
            hw: half_width(if plunge { DVec2::X } else { dir }),
            bottom,
            tip_z: tip.z,
            clear: bottom + ENGAGED_EPS >= self.z_max,
        };
        self.scratch.placed[k] = true;
    }

    /// Cell (i, j) of the tile, whose material reaches up to `top` before the sweep.
    #[inline]
    pub fn cell(&mut self, i: usize, j: usize, top: f64) {
        if top <= self.floor + ENGAGED_EPS {
            return;
        }
        if !self.ready {
            self.prepare();
        }
        let q = DVec2::new(i as f64 + 0.5, j as f64 + 0.5);
        match self.line {
            Some(frame) => self.line_cell(frame, q, (i, j), top),
            None => self.any_cell(q, (i, j), top),
        }
    }

    /// A straight sweep: ring point j of sample k lies at (s_k + x_j, y_j) in the frame
    /// of travel (x along, y to the left, s_k = k · step), with (x_j, y_j) the ring's
    /// offsets in cells. A point in the cell is within [`half_width`] of its centre in both, so
    /// the cell's lateral place picks the ring points and its place along them the
    /// samples, with no angle worked out.
    fn line_cell(
        &mut self,
        (g0, u, step, hw): (DVec2, DVec2, f64, f64),
        q: DVec2,
        cell: (usize, usize),
        top: f64,
    ) {
        let rel = q - g0;
        let (along, lat) = (rel.dot(u), u.perp_dot(rel));
        // A front point in the cell lies within hw of it across the travel, so at
        // |y| in [|lat| − hw, |lat| + hw] on the ring, where its offset along the travel is
        // between √(rc² − y²) at the two bounds; and it is one of the samples', from the
        // first (0) to the last (len) along. Cells outside that cannot hold one.
        let (rc, alat) = (self.rc, lat.abs());
        if alat - hw > rc + 1e-6 {
            return;
        }
        let (ylo, yhi) = ((alat - hw).max(0.0), (alat + hw).min(rc));
        let x_min = (rc * rc - yhi * yhi).max(0.0).sqrt();
        let x_max = (rc * rc - ylo * ylo).max(0.0).sqrt();
        let len = step * (self.n - 1) as f64;
        if along + hw < x_min - 1e-6 || along - hw > len + x_max + 1e-6 {
            return;
        }
        let ring = self.ring;
        let (j0, j1) = ring.front_within(lat - hw, lat + hw);
        let (last, per) = (self.n as i64 - 1, 1.0 / step);
        for j in j0..j1 {
            let x = along - ring.cells[j].x;
            let k0 = ceil_i((x - hw) * per - 1e-6).max(0);
            let k1 = floor_i((x + hw) * per + 1e-6).min(last);
            for k in k0..=k1 {
                self.count(k as usize, j, cell, top);
            }
        }
    }

    /// Any other sweep (arcs, plunges): the samples whose ring passes within HALF_DIAG
    /// of the cell's centre, walked with skips, and of each the ring points beside the
    /// cell's lateral place in its frame of travel (round its angle, for a plunge).
    fn any_cell(&mut self, q: DVec2, cell: (usize, usize), top: f64) {
        let rc = self.rc;
        if let Some(e) = &self.ends {
            // Beyond the ends every sample centre is at least as far as the nearer end.
            let far = (rc + HALF_DIAG + 1e-6).powi(2);
            if e.beyond(q) && q.distance_squared(e.g0) > far && q.distance_squared(e.g1) > far {
                return;
            }
            if e.behind(q) {
                return;
            }
        }
        let (n, per_spacing) = (self.n, self.per_spacing);
        let mut k = 0;
        while k < n {
            self.place(k);
            let s = &self.scratch.samples[k];
            let d = q - s.g;
            let dist = d.length();
            let gap = (dist - rc).abs() - HALF_DIAG;
            if gap > 0.0 {
                // Centres move at most 1 / `per_spacing` per sample: the next ones are no
                // nearer.
                k += 1 + (gap * per_spacing).min(n as f64) as usize;
                continue;
            }
            if !(s.clear || top <= s.bottom + ENGAGED_EPS) {
                let (dir, hw) = (s.dir, s.hw);
                if s.plunge {
                    self.plunge_points(k, dir, d, dist, cell, top);
                } else {
                    // Front points have a positive offset along the travel; a point in
                    // the cell is within HALF_DIAG of its centre along and across it.
                    let (along, lat) = (dir.dot(d), dir.perp_dot(d));
                    if along > -hw {
                        let (j0, j1) = self.ring.front_within(lat - hw, lat + hw);
                        for j in j0..j1 {
                            if (self.ring.cells[j].x - along).abs() <= hw {
                                self.count_placed(k, j, cell, top);
                            }
                        }
                    }
                }
            }
            k += 1;
        }
    }

    /// Counts the ring points of plunging sample `k` (`d` from its centre to the cell's
    /// centre, `dist` long) that fall in `cell`: point j sits at −90° + (j + ½) step from
    /// X, and the cell is seen from the centre within asin(HALF_DIAG / dist) of its own
    /// centre's angle.
    fn plunge_points(
        &mut self,
        k: usize,
        dir: DVec2,
        d: DVec2,
        dist: f64,
        cell: (usize, usize),
        top: f64,
    ) {
        let count = self.ring.cells.len();
        let step = TAU / count as f64;
        let (ja, jb) = if dist > HALF_DIAG {
            let theta = dir.perp_dot(d).atan2(dir.dot(d));
            let jc = (theta + 0.25 * TAU) / step - 0.5;
            let spread = (HALF_DIAG / dist).min(1.0).asin() / step + 1e-6;
            ((jc - spread).floor() as i64, (jc + spread).ceil() as i64)
        } else {
            (0, count as i64 - 1)
        };
        let (ja, jb) = if jb - ja + 1 >= count as i64 {
            (0, count as i64 - 1)
        } else {
            (ja, jb)
        };
        for jj in ja..=jb {
            self.count_placed(k, jj.rem_euclid(count as i64) as usize, cell, top);
        }
    }

    /// Counts ring point j of sample k if it falls in `cell` (whose material reaches up
    /// to `top`), meets material there and is not on the sample's own arc.
    #[inline]
    fn count(&mut self, k: usize, j: usize, cell: (usize, usize), top: f64) {
        self.place(k);
        let s = &self.scratch.samples[k];
        if s.clear || top <= s.bottom + ENGAGED_EPS {
            return;
        }
        self.count_placed(k, j, cell, top);
    }

    /// [`Probe::count`] for a sample already placed whose edge the material is above.
    #[inline]
    fn count_placed(&mut self, k: usize, j: usize, cell: (usize, usize), top: f64) {
        let s = &self.scratch.samples[k];
        let ring = self.ring;
        let f = s.g + s.dir.rotate(ring.cells[j]);
        if f.x < 0.0 || f.y < 0.0 || (f.x as usize, f.y as usize) != cell {
            return;
        }
        if self.own {
            let at = s.c + ring.radius * s.dir.rotate(ring.units[j]);
            if self.scratch.own[k].is_none() {
                if let Geo::Arc {
                    c, r, a0, sweep, ..
                } = self.geo
                {
                    let run = sweep * sample_t(k, self.n);
                    let arc = OwnArc::from_units(c, r, a0, run, self.own_u0, s.u);
                    self.scratch.own[k] = Some(arc);
                }
            }
            if self.scratch.own[k].is_some_and(|arc| arc.covers(at, ring.radius)) {
                return;
            }
        }
        self.scratch.points[k] += 1;
        self.scratch.tops[k] = self.scratch.tops[k].max(top);
    }

    /// Appends the sweep's hits in this tile, by sample.
    pub fn finish(self, hits: &mut Vec<Hit>) {
        if !self.ready {
            return;
        }
        let sc = &*self.scratch;
        for (k, s) in sc.samples.iter().enumerate() {
            if sc.points[k] > 0 {
                hits.push(Hit {
                    sample: self.lo + k as u32,
                    points: sc.points[k],
                    depth: (sc.tops[k] - s.tip_z).min(self.ring.flute).max(0.0) as f32,
                });
            }
        }
    }
}

/// The engagement of one move.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MoveEngagement {
    /// Largest radial engagement along the move (degrees).
    pub engagement_deg: f64,
    /// Largest axial depth of the engaged material (mm).
    pub axial_mm: f64,
    /// A feed move (rapids are not measured).
    pub measured: bool,
}

/// A move above its operation's engagement limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverLimit {
    #[serde(flatten)]
    pub at: MoveRef,
    pub engagement_deg: f64,
}

/// The certificate of one operation (section): largest engagement, its distribution and
/// the moves above the limit, if the operation has one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Certificate {
    pub section: usize,
    pub name: String,
    pub engagement_max_deg: f64,
    /// The move with the largest engagement.
    pub engagement_max_at: Option<MoveRef>,
    pub axial_max_mm: f64,
    /// Feed moves per 10° bin of engagement (0–10°, 10–20°, …; a full-width slot, 180°,
    /// falls in the 180–190° bin; plunges can reach 360°), trailing empty bins left off.
    pub histogram_10deg: Vec<usize>,
    pub limit_deg: Option<f64>,
    pub over_limit: Vec<OverLimit>,
}

/// The certificates of every section of a simulated program; `limits[section]` is the
/// operation's limit in degrees, where it has one.
pub fn certificates(sim: &Simulation, limits: &[Option<f64>]) -> Vec<Certificate> {
    let Some(per) = sim.engagement() else {
        return Vec::new();
    };
    let mut out: Vec<Certificate> = Vec::new();
    for (m, e) in sim.moves().iter().zip(&per) {
        if !e.measured {
            continue;
        }
        let k = match out.iter().position(|c| c.section == m.section) {
            Some(k) => k,
            None => {
                out.push(Certificate {
                    section: m.section,
                    name: sim.section_name(m.section).to_string(),
                    engagement_max_deg: 0.0,
                    engagement_max_at: None,
                    axial_max_mm: 0.0,
                    histogram_10deg: Vec::new(),
                    limit_deg: limits.get(m.section).copied().flatten(),
                    over_limit: Vec::new(),
                });
                out.len() - 1
            }
        };
        let c = &mut out[k];
        if c.engagement_max_at.is_none() || e.engagement_deg > c.engagement_max_deg {
            c.engagement_max_deg = e.engagement_deg;
            c.engagement_max_at = Some(*m);
        }
        c.axial_max_mm = c.axial_max_mm.max(e.axial_mm);
        let bin = (e.engagement_deg / BIN_DEG).floor() as usize;
        if c.histogram_10deg.len() <= bin {
            c.histogram_10deg.resize(bin + 1, 0);
        }
        c.histogram_10deg[bin] += 1;
        if c.limit_deg.is_some_and(|l| e.engagement_deg > l) {
            c.over_limit.push(OverLimit {
                at: *m,
                engagement_deg: e.engagement_deg,
            });
        }
    }
    out.sort_by_key(|c| c.section);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Aabb3, Stock};
    use crate::sim::dexel::Tile;
    use crate::sim::{build_sweeps, sweep, DexelStock, SimConfig, SimTools, Simulation};
    use crate::tool::Cutter;
    use crate::toolpath::{ArcDir, Move, Plane, Section, Toolpath};

    /// The measure by its definition: every sample's ring walked point by point, each
    /// point in this tile tested against the stock as it is.
    fn walked(meter: &Meter, tile: &Tile, grid: &Grid, si: usize, s: &Sweep) -> Vec<Hit> {
        let (lo, hi) = (meter.first[si], meter.first[si + 1]);
        let ring = &meter.rings[s.tool as usize];
        let n = (hi - lo) as usize;
        let mut out = Vec::new();
        for i in 0..n {
            let p = pose(&s.geo, i, n, ring.radius);
            let bottom = p.tip.z + ring.edge;
            if bottom + ENGAGED_EPS >= meter.z_max {
                continue;
            }
            let c = p.tip.truncate();
            let (dir, all) = if p.dir == DVec2::ZERO {
                (DVec2::X, ring.cells.len())
            } else {
                (p.dir, ring.cells.len() / 2)
            };
            let g = (c - grid.origin) / grid.resolution;
            let (mut count, mut top_max) = (0, f64::NEG_INFINITY);
            for j in 0..all {
                let f = g + dir.rotate(ring.cells[j]);
                if f.x < 0.0 || f.y < 0.0 {
                    continue;
                }
                let (ci, cj) = (f.x as usize, f.y as usize);
                let inside = (tile.i0..tile.i0 + tile.w).contains(&ci)
                    && (tile.j0..tile.j0 + tile.h).contains(&cj);
                let Some(top) = inside.then(|| tile.top(tile.local(ci, cj))).flatten() else {
                    continue;
                };
                let top = top as f64;
                if top <= bottom + ENGAGED_EPS {
                    continue;
                }
                if let Some(arc) = p.own {
                    let q = c + ring.radius * dir.rotate(ring.units[j]);
                    if arc.covers(q, ring.radius) {
                        continue;
                    }
                }
                count += 1;
                top_max = top_max.max(top);
            }
            if count > 0 {
                out.push(Hit {
                    sample: lo + i as u32,
                    points: count,
                    depth: (top_max - p.tip.z).min(ring.flute).max(0.0) as f32,
                });
            }
        }
        out
    }

    /// A small deterministic generator (64-bit LCG) for the random programs.
    struct Lcg(u64);
    impl Lcg {
        fn unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.unit()
        }
    }

    /// A random program over a 20 × 16 block: lines (level, ramps, plunges, short
    /// hops), arcs both ways inside and outside the cutter's radius, helices of up to
    /// two extra turns; a move that starts off the block heads back towards it.
    fn random_program(seed: u64, moves: usize) -> Toolpath {
        let mut rng = Lcg(seed);
        let mut at = DVec3::new(
            rng.range(0.0, 20.0),
            rng.range(0.0, 16.0),
            rng.range(-3.0, 0.5),
        );
        let mut section = Section::new("random");
        section.moves.push(Move::Rapid { to: at });
        for _ in 0..moves {
            let z = (at.z + rng.range(-1.5, 1.0)).clamp(-4.0, 0.5);
            let kind = rng.unit();
            // Headed back towards the block once off it.
            let off = at.x < 0.0 || at.x > 20.0 || at.y < 0.0 || at.y > 16.0;
            let home = (DVec2::new(10.0, 8.0) - at.truncate()).to_angle();
            let heading = |rng: &mut Lcg| {
                if off {
                    home + rng.range(-1.0, 1.0)
                } else {
                    rng.range(0.0, TAU)
                }
            };
            let mv = if kind < 0.1 {
                Move::Linear {
                    to: DVec3::new(at.x, at.y, z),
                    feed: 300.0,
                }
            } else if kind < 0.5 {
                let len = if rng.unit() < 0.2 {
                    rng.range(0.0, 0.3)
                } else {
                    rng.range(0.3, 14.0)
                };
                let a = heading(&mut rng);
                let to = DVec3::new(at.x + len * a.cos(), at.y + len * a.sin(), z);
                Move::Linear { to, feed: 600.0 }
            } else {
                let r = if rng.unit() < 0.4 {
                    rng.range(0.1, 2.9)
                } else {
                    rng.range(3.0, 9.0)
                };
                let a = heading(&mut rng);
                let center = DVec3::new(at.x + r * a.cos(), at.y + r * a.sin(), 0.0);
                let b = a + std::f64::consts::PI + rng.range(-2.5, 2.5);
                let to = DVec3::new(center.x + r * b.cos(), center.y + r * b.sin(), z);
                let helix = rng.unit() < 0.25;
                Move::Arc {
                    to: if helix { DVec3::new(at.x, at.y, z) } else { to },
                    center,
                    plane: Plane::XY,
                    dir: if rng.unit() < 0.5 {
                        ArcDir::Cw
                    } else {
                        ArcDir::Ccw
                    },
                    extra_turns: if helix {
                        1 + (rng.unit() * 2.0) as u32
                    } else {
                        0
                    },
                    feed: 600.0,
                }
            };
            if let Some(t) = mv.target() {
                at = t;
            }
            section.moves.push(mv);
        }
        Toolpath {
            name: "random".into(),
            sections: vec![section],
        }
    }

    /// The 20 × 16 × 5 block the probe tests cut.
    fn probe_stock() -> Stock {
        Stock::Box(Aabb3::new(
            DVec3::new(0.0, 0.0, -5.0),
            DVec3::new(20.0, 16.0, 0.0),
        ))
    }

    /// The probe, fed the cells the removal visits, counts exactly the points the walk
    /// round every sample's ring counts, tile by tile, sweep after sweep as the stock is
    /// cut: flat, ball and a cutter smaller than two cells, on tiles of 8 cells so that
    /// most circles straddle tiles.
    #[test]
    fn the_probe_counts_what_walking_every_ring_counts() {
        let stock = probe_stock();
        let cases = [
            (Cutter::flat(6.0), 0.25),
            (Cutter::ball(4.0), 0.2),
            (Cutter::flat(0.4), 0.25),
        ];
        let mut hits_seen = 0;
        for (seed, (cutter, res)) in cases.into_iter().enumerate() {
            let cfg = SimConfig {
                resolution: res,
                tile: 8,
                ..Default::default()
            };
            let tp = random_program(seed as u64 + 1, 120);
            let (sweeps, _, models) = build_sweeps(&tp, &SimTools::one(cutter), &cfg).unwrap();
            let grid = Grid::covering(&stock.bounds(), res, cfg.tile);
            let mut ds = DexelStock::from_stock(&stock, grid).unwrap();
            let meter = Meter::new(&sweeps, &models, &grid, ds.z_max);
            let mut scratch = Scratch::default();
            for (si, s) in sweeps.iter().enumerate() {
                let model = &models[s.tool as usize];
                for tile in ds.tiles.iter_mut() {
                    let want = walked(&meter, tile, &grid, si, s);
                    let mut got = Vec::new();
                    match meter.probe(&grid, si, s, &mut scratch) {
                        Some(mut p) => {
                            sweep::apply(tile, &grid, s, model, 1.0, p.reach(), |i, j, top| {
                                p.cell(i, j, top)
                            });
                            p.finish(&mut got);
                        }
                        None => {
                            sweep::apply(tile, &grid, s, model, 1.0, 0.0, |_, _, _| {});
                        }
                    }
                    let at = (tile.i0, tile.j0);
                    assert_eq!(got, want, "sweep {si} {:?} in the tile at {at:?}", s.geo);
                    hits_seen += want.len();
                }
            }
        }
        assert!(hits_seen > 1000, "{hits_seen}");
    }

    /// The whole simulation's certificate, move by move, is the ring walk's: random
    /// programs of lines, plunges, arcs both ways in and outside the cutter's radius and
    /// helices, on tiles of 8 cells, simulated on one thread and on two, against every
    /// sample's ring walked over the stock as each sweep in turn finds it (the
    /// definition in the module doc, with no cell skipped).
    #[test]
    fn the_simulations_certificate_is_the_ring_walk_on_one_thread_and_on_two() {
        let stock = probe_stock();
        let cases = [
            (11, Cutter::flat(6.0), 0.25),
            (12, Cutter::ball(4.0), 0.2),
            (13, Cutter::flat(2.0), 0.1),
        ];
        for (seed, cutter, res) in cases {
            let cfg = SimConfig {
                resolution: res,
                tile: 8,
                measure_engagement: true,
                ..Default::default()
            };
            let tp = random_program(seed, 150);
            let tools = SimTools::one(cutter);
            let fresh = Simulation::new(&tp, &tools, &stock, &cfg).unwrap();
            let (sweeps, models, grid) = (&fresh.sweeps, &fresh.tools, fresh.stock.grid);
            let mut ds = DexelStock::from_stock(&stock, grid).unwrap();
            let mut meter = Meter::new(sweeps, models, &grid, ds.z_max);
            for (si, s) in sweeps.iter().enumerate() {
                let mut hits = Vec::new();
                for tile in ds.tiles.iter_mut() {
                    hits.extend(walked(&meter, tile, &grid, si, s));
                    let model = &models[s.tool as usize];
                    sweep::apply(tile, &grid, s, model, 1.0, 0.0, |_, _, _| {});
                }
                meter.merge(&hits);
            }
            let want = meter.per_move(sweeps, fresh.moves.len());
            let engaged = want.iter().filter(|m| m.engagement_deg > 0.0).count();
            assert!(engaged > 40, "seed {seed}: {engaged} moves engaged");
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got = pool.install(|| {
                    let mut sim = Simulation::new(&tp, &tools, &stock, &cfg).unwrap();
                    sim.run(&crate::progress::Progress::none()).unwrap();
                    sim.engagement().unwrap()
                });
                for (m, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(g, w, "seed {seed}, {threads} threads, move {m}");
                }
                assert_eq!(got.len(), want.len());
            }
        }
    }

    /// The sides of the start and end directions tell the same as the angles wherever
    /// they tell at all: runs of either sign, short, long, half a turn, none and a full
    /// turn, and directions all round (some exactly along the ends).
    #[test]
    fn own_arc_sides_agree_with_its_angles() {
        let mut rng = Lcg(5);
        let pi = 0.5 * TAU;
        let mut told = 0;
        for n in 0..4000 {
            let sweep = match n % 8 {
                0 => 0.0,
                1 => pi,
                2 => -pi,
                3 => TAU,
                4 => -TAU * 1.5,
                _ => rng.range(-1.2 * TAU, 1.2 * TAU),
            };
            let arc = OwnArc::new(DVec2::new(1.0, -2.0), 0.7, rng.range(-7.0, 7.0), sweep);
            for m in 0..50 {
                let d = match m {
                    0 => arc.u0 * 0.8,
                    1 => arc.u1 * 1.3,
                    2 => -arc.u1,
                    _ => DVec2::from_angle(rng.range(0.0, TAU)) * rng.range(0.01, 3.0),
                };
                if let Some(w) = arc.within_clearly(d, d.length()) {
                    assert_eq!(w, arc.within(d), "sweep {sweep} a0 {} d {d}", arc.a0);
                    told += 1;
                }
            }
        }
        assert!(told > 190_000, "{told}");
    }

    #[test]
    fn own_arc_covers_its_run_and_nothing_beyond() {
        let arc = OwnArc::new(DVec2::ZERO, 1.0, 0.0, 1.0);
        assert!(arc.covers(DVec2::from_angle(0.5) * 1.5, 1.0));
        assert!(!arc.covers(DVec2::from_angle(3.0) * 3.5, 1.0));
        // Near its start, beyond the angles it ran.
        assert!(arc.covers(DVec2::new(1.2, -0.5), 1.0));
        let cw = OwnArc::new(DVec2::ZERO, 1.0, 0.0, -1.0);
        assert!(cw.covers(DVec2::from_angle(-0.5) * 1.5, 1.0));
        assert!(!cw.covers(DVec2::from_angle(2.0) * 2.5, 1.0));
    }

    #[test]
    fn samples_reach_both_ends() {
        let geo = Geo::Line {
            a: DVec3::ZERO,
            b: DVec3::new(1.0, 0.0, 0.0),
        };
        let n = sample_count(&geo, 0.25);
        assert_eq!(n, 5);
        assert_eq!(pose(&geo, n - 1, n, 3.0).tip, DVec3::new(1.0, 0.0, 0.0));
        assert_eq!(pose(&geo, 0, n, 3.0).dir, DVec2::X);
    }
}
