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
//! sweeps in program order. Before a tile applies a sweep, [`Meter::walk`] walks the
//! front ring points of each sample whose ring can reach the tile (for a line, an interval
//! of samples worked out from the tile's box; for an arc, a box test per sample) and reads
//! the top of the cell under each point in the tile; [`super::sweep::apply`] then cuts,
//! unaware of the meter. Most points behind an adaptive path land on stock already cut,
//! and cheap bounds pass over them unread: a per-tile [`Scratch`] keeps, per block of 4 ×
//! 4 cells, an upper bound on the top, and per cell a bit, clear where the top is known to
//! be at or below the edge height a level is being cut at (removal only lowers tops, so a
//! bound or a clear bit stays true however stale; the blocks where a sweep met material
//! are worked out again, bound and bits, when a test next meets them after it cuts). A
//! whole sweep, or a run of 16 ring points, whose box lies outside the tile or holds no
//! set bit (at or above the level; the blocks' bounds below it) is skipped; so is a run
//! whose box swept along a whole line does. A run's box is worked out from its first and
//! last points alone (reaching out to the circle on each axis the run passes), so only
//! runs that may meet material are turned: a line's once (its samples share one
//! direction), an arc's sample by sample. Points are placed in fixed point (a sample's
//! centre plus an offset, each rounded to 2⁻²⁴ cell), so a read is integer arithmetic,
//! and the points read are exactly those of the definition (the same offsets, placed by
//! the same arithmetic).
//! Every sampled point lies in one tile, so a sample's engaged angle is a sum over tiles
//! of integer point counts: the result does not depend on the thread count or tile
//! order. A sample on a flat arc that circles inside the cutter (radius below R) leaves
//! out the points its own earlier part of the arc has already cut.

use super::dexel::{ceil_i, floor_i, Grid, Tile};
use super::sweep::{Geo, Sweep, ToolModel};
use super::{MoveRef, Simulation};
use crate::geom::{DVec2, DVec3};
use glam::I64Vec2;
use serde::Serialize;
use std::f64::consts::TAU;

/// Material thinner than this above the cutting edge (mm) does not count as engaged.
pub const ENGAGED_EPS: f64 = 1e-3;

/// Ring points are placed in fixed point, in units of 2⁻²⁴ cell: a point is its sample's
/// centre plus its offset, each rounded to that grid ([`fixed`]), and lies in the cell its
/// integer part names. Integer sums are exact, so the walk and its reference place every
/// point alike, and a read is a shift and a compare per axis.
const FIX_BITS: u32 = 24;

/// `v` (cells) in the walk's fixed point, rounded to the nearest (ties to even). Adding
/// 1.5 · 2⁵² rounds a double below 2⁵¹ in magnitude to an integer in its low mantissa
/// bits, without the range checks of a cast; cell coordinates lie far below 2²⁷, where
/// the scaled value stays under 2⁵¹ (beyond it the point lands in no tile's cell).
#[inline(always)]
fn fixed(v: DVec2) -> I64Vec2 {
    const SCALE: f64 = (1u64 << FIX_BITS) as f64;
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let int = |x: f64| ((x * SCALE + MAGIC).to_bits() as i64).wrapping_sub(MAGIC.to_bits() as i64);
    I64Vec2::new(int(v.x), int(v.y))
}

/// Width of the report's histogram bins (degrees).
pub const BIN_DEG: f64 = 10.0;

/// One sample's share from one tile: global sample index, engaged points, axial depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    sample: u32,
    points: u32,
    depth: f32,
}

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
    /// The radius in cells, with room for rounding: no offset is longer.
    reach: f64,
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
        Ring {
            reach: in_cells * (1.0 + 1e-9) + 1e-6,
            radius,
            edge: tool.cutter.height_at(radius).unwrap_or(0.0),
            flute: tool.cutter.flute_length,
            cells,
            units,
        }
    }
    /// The direction the ring is turned to for a sample travelling along `dir`, and how
    /// many of its points count: the front half, or for a plunge (no travel) the whole
    /// ring, turned to X.
    #[inline]
    fn facing(&self, dir: DVec2) -> (DVec2, usize) {
        if dir == DVec2::ZERO {
            (DVec2::X, self.cells.len())
        } else {
            (dir, self.cells.len() / 2)
        }
    }

    /// The first `all` offsets turned to `dir` for a line: per run of [`CHUNK`], its box
    /// ([`Ring::run_box`]) into `boxes` and whether `live(box)` into `lives`, and the
    /// offsets of the live runs turned, in fixed point ([`fixed`]), into their places in
    /// `turned` (those of the other runs are left as they were, never to be read).
    fn turn_live(
        &self,
        dir: DVec2,
        all: usize,
        scratch: (
            &mut Vec<I64Vec2>,
            &mut Vec<(I64Vec2, I64Vec2)>,
            &mut Vec<bool>,
        ),
        mut live: impl FnMut((I64Vec2, I64Vec2)) -> bool,
    ) {
        let (turned, boxes, lives) = scratch;
        turned.resize(all, I64Vec2::ZERO);
        boxes.clear();
        lives.clear();
        for (run, out) in self.cells[..all]
            .chunks(CHUNK)
            .zip(turned.chunks_mut(CHUNK))
        {
            let bx = self.run_box(dir, run);
            let on = live(bx);
            if on {
                for (t, &w) in out.iter_mut().zip(run) {
                    *t = fixed(dir.rotate(w));
                }
            }
            boxes.push(bx);
            lives.push(on);
        }
    }

    /// A box (fixed point, [`fixed`], from the centre) holding the offsets of `run` (a run
    /// of at most [`CHUNK`] consecutive ones, counter-clockwise, spanning less than a half
    /// turn) turned to `dir`: the box of its first and last, reaching out to the circle
    /// on each axis direction the run passes.
    #[inline(always)]
    fn run_box(&self, dir: DVec2, run: &[DVec2]) -> (I64Vec2, I64Vec2) {
        let (a, b) = (dir.rotate(run[0]), dir.rotate(run[run.len() - 1]));
        let (mut lo, mut hi) = (a.min(b), a.max(b));
        let rc = self.reach;
        if a.y <= 0.0 && b.y >= 0.0 {
            hi.x = rc;
        }
        if a.x >= 0.0 && b.x <= 0.0 {
            hi.y = rc;
        }
        if a.y >= 0.0 && b.y <= 0.0 {
            lo.x = -rc;
        }
        if a.x <= 0.0 && b.x >= 0.0 {
            lo.y = -rc;
        }
        let slack = DVec2::splat(1e-6);
        (fixed(lo - slack), fixed(hi + slack))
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

    /// Measures sweep `si` (nothing for a rapid) in `tile` as the stock is before the
    /// sweep cuts it: walks the front ring points of each sample whose ring can reach the
    /// tile, reads the top of the cell under each point that lies in the tile, and appends
    /// the samples that meet material there to `hits`.
    pub fn walk(
        &self,
        tile: &Tile,
        grid: &Grid,
        si: usize,
        sweep: &Sweep,
        scratch: &mut Scratch,
        hits: &mut Vec<Hit>,
    ) {
        let Scratch {
            tops,
            turned,
            boxes,
            live,
        } = scratch;
        let (lo, hi) = (self.first[si], self.first[si + 1]);
        if lo == hi {
            return;
        }
        let ring = &self.rings[sweep.tool as usize];
        let n = (hi - lo) as usize;
        let geo = sweep.geo;
        let z_low = match geo {
            Geo::Line { a, b } => a.z.min(b.z),
            Geo::Arc { za, zb, .. } => za.min(zb),
        };
        // Every sample's tip is at or above the sweep's lowest end (to rounding far below
        // the margin): all of them clear the stock. A level sweep's samples all have
        // that edge height exactly.
        let level = match geo {
            Geo::Line { a, b } => a.z == b.z,
            Geo::Arc { za, zb, .. } => za == zb,
        };
        let lowest = z_low + ring.edge + ENGAGED_EPS - if level { 0.0 } else { 1e-9 };
        if lowest >= self.z_max {
            return;
        }
        if level && lowest != tops.level {
            tops.set_level(lowest);
        }
        let res = grid.resolution;
        // Every ring point lies within the sweep's bounds (expanded by the reach, at least
        // the radius), to rounding; nothing there above the lowest edge: nothing to meet.
        let (blo, bhi) = (
            (sweep.bounds.min - grid.origin) / res - DVec2::splat(1e-3),
            (sweep.bounds.max - grid.origin) / res + DVec2::splat(1e-3),
        );
        if !tops.any_above(tile, fixed(blo), fixed(bhi), lowest) {
            return;
        }
        // A ring point lies within `m` cells of its sample's centre (the offsets' length,
        // with room for rounding), so in the tile only if the centre is within `m` of it.
        let m = ring.radius / res * (1.0 + 1e-9) + 1e-6;
        let tb = TileBox::of(tile);
        let (k0, k1) = match geo {
            Geo::Line { a, b } if n >= 2 => {
                let ga = (a.truncate() - grid.origin) / res;
                let gb = (b.truncate() - grid.origin) / res;
                tb.line_samples(ga, gb, m + 1.0, n)
            }
            _ => (0, n),
        };
        let own = has_own_arc(&geo, ring.radius);
        let u0 = match geo {
            Geo::Arc { a0, .. } if own => DVec2::from_angle(a0),
            _ => DVec2::ZERO,
        };
        let above = |tip: DVec3| tip.z + ring.edge + ENGAGED_EPS;
        let mut hit = |k: usize, tip: DVec3, (count, top_max): (u32, f64)| {
            if count > 0 {
                hits.push(Hit {
                    sample: lo + k as u32,
                    points: count,
                    depth: (top_max - tip.z).min(ring.flute).max(0.0) as f32,
                });
            }
        };
        if let Geo::Line { a, b } = geo {
            // A line's samples all turn the ring the same way: its offsets turned once.
            if k0 >= k1 {
                return;
            }
            let (_, dir, _) = place(&geo, k0, n);
            let (dir, all) = ring.facing(dir);
            // A run whose box, swept from the first sample to the last, meets no block
            // above the lowest edge is passed over for all of them (and left unturned).
            let centre =
                |k: usize| fixed((a.lerp(b, sample_t(k, n)).truncate() - grid.origin) / res);
            let (ga, gb) = (centre(k0), centre(k1 - 1));
            let slack = I64Vec2::splat(1 << (FIX_BITS / 2));
            let (glo, ghi) = (ga.min(gb) - slack, ga.max(gb) + slack);
            ring.turn_live(dir, all, (turned, boxes, live), |(lo, hi)| {
                tops.any_above(tile, glo + lo, ghi + hi, lowest)
            });
            if !live.contains(&true) {
                return;
            }
            for k in k0..k1 {
                let tip = a.lerp(b, sample_t(k, n));
                let g = (tip.truncate() - grid.origin) / res;
                let spot = Spot {
                    g: fixed(g),
                    above: above(tip),
                };
                if spot.above >= self.z_max || !tb.meets(g, m) {
                    continue;
                }
                hit(k, tip, spot.count_line(tile, tops, turned, boxes, live));
            }
            return;
        }
        for k in k0..k1 {
            let (tip, dir, u) = place(&geo, k, n);
            let c = tip.truncate();
            let g = (c - grid.origin) / res;
            let spot = Spot {
                g: fixed(g),
                above: above(tip),
            };
            if spot.above >= self.z_max || !tb.meets(g, m) {
                continue;
            }
            let (dir, all) = ring.facing(dir);
            let counted = match geo {
                Geo::Arc {
                    c: centre,
                    r,
                    a0,
                    sweep: turn,
                    ..
                } if own => {
                    let run = turn * sample_t(k, n);
                    let arc = OwnArc::from_units(centre, r, a0, run, u0, u);
                    spot.count_turning(tile, tops, ring, dir, all, |j| {
                        !arc.covers(c + ring.radius * dir.rotate(ring.units[j]), ring.radius)
                    })
                }
                _ => spot.count_turning(tile, tops, ring, dir, all, |_| true),
            };
            hit(k, tip, counted);
        }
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

/// What the walk keeps for one tile from sweep to sweep: the blocks' bounds on the top,
/// and a line's ring offsets turned to its direction (the same for all its samples).
#[derive(Debug, Clone)]
pub struct Scratch {
    tops: Tops,
    turned: Vec<I64Vec2>,
    /// Per run of [`CHUNK`] turned offsets, the box holding them.
    boxes: Vec<(I64Vec2, I64Vec2)>,
    /// Per run, whether it may meet material anywhere along the line being walked.
    live: Vec<bool>,
}

impl Scratch {
    /// The walk's state for `tile` at the start of a run of sweeps.
    pub fn new(tile: &Tile) -> Scratch {
        Scratch {
            tops: Tops::new(tile),
            turned: Vec::new(),
            boxes: Vec::new(),
            live: Vec::new(),
        }
    }

    /// After the sweep just walked was applied to the tile (see [`Tops::swept`]).
    pub fn swept(&mut self, removed: bool) {
        self.tops.swept(removed);
    }
}

/// Side of the blocks whose highest top [`Tops`] keeps (cells).
const BLOCK: usize = 4;

/// Ring points the walk reads at a time, after the cell bits (or the blocks' bounds) under
/// their box say material may be there.
const CHUNK: usize = 16;

/// For one tile, what the walk knows of the stock's top, to skip a sample (or a whole
/// sweep) whose ring meets nothing above its cutting edge, which is most of them behind an
/// adaptive path: per block of [`BLOCK`] × [`BLOCK`] cells an upper bound on the top, and
/// per cell a bit, clear where the top is known to be at or below the height a level is
/// being cut at (`level`). Removal only lowers tops, so a bound once worked out stays one
/// and a clear bit stays clear (also for any height above the level), whatever is marked
/// stale: marking decides only how tight they are, never what the walk counts. A box test
/// at or above the level ANDs a row word per row of cells; one below it visits the blocks.
/// A sweep that removed material in the tile marks the blocks where its rings met
/// material (where it cut) stale; a stale block is worked out again (bound and bits) when
/// a test meets it: in a bit test, when one of its set bits is in the box. A level sweep
/// at a new height sets every bit and marks every block stale. Made afresh for each run
/// of sweeps (the stock may have gone back).
#[derive(Debug, Clone)]
struct Tops {
    /// Blocks across.
    bw: usize,
    max: Vec<f32>,
    stale: Vec<bool>,
    /// The blocks where the sweep being walked met material, to be made stale once it
    /// has cut them (listed, and flagged to list each once).
    met: Vec<u32>,
    pending: Vec<bool>,
    /// The height the cell bits are for (+∞ until a level sweep sets it: no test is at or
    /// above it).
    level: f64,
    /// Words of cell bits per row of cells.
    words: usize,
    /// Per row of cells, `words` words: bit i of word k is cell 64 k + i of the row, set
    /// where its top may be above `level`.
    maybe: Vec<u64>,
}

impl Tops {
    /// Bounds for `tile`, all to be worked out.
    fn new(tile: &Tile) -> Tops {
        let (bw, bh) = (tile.w.div_ceil(BLOCK), tile.h.div_ceil(BLOCK));
        let words = tile.w.div_ceil(64);
        Tops {
            bw,
            max: vec![f32::INFINITY; bw * bh],
            stale: vec![true; bw * bh],
            met: Vec::new(),
            pending: vec![false; bw * bh],
            level: f64::INFINITY,
            words,
            maybe: vec![0; words * tile.h],
        }
    }

    /// The cell bits to be for `level` from now on: all set, every block stale.
    fn set_level(&mut self, level: f64) {
        self.level = level;
        self.maybe.fill(!0);
        self.stale.fill(true);
    }

    /// After the sweep just walked was applied to the tile: if it `removed` material
    /// there, the blocks where its rings met material (where it cut) are worked out again
    /// when next met.
    fn swept(&mut self, removed: bool) {
        for &b in &self.met {
            self.pending[b as usize] = false;
            if removed {
                self.stale[b as usize] = true;
            }
        }
        self.met.clear();
    }

    /// Notes the block of the tile's cell (i, j) (local) as met by the sweep being walked.
    #[inline(always)]
    fn meet_cell(&mut self, i: usize, j: usize) {
        let b = (j / BLOCK) * self.bw + i / BLOCK;
        if !self.pending[b] {
            self.pending[b] = true;
            self.met.push(b as u32);
        }
    }

    /// Whether some cell of the tile in the box [lo, hi] (fixed point, [`fixed`], from the
    /// grid's origin) may hold material above `above`.
    #[inline(always)]
    fn any_above(&mut self, tile: &Tile, lo: I64Vec2, hi: I64Vec2, above: f64) -> bool {
        let cells = |lo: i64, hi: i64, first: usize, len: usize| {
            let a = ((lo >> FIX_BITS) - first as i64).max(0);
            let b = ((hi >> FIX_BITS) - first as i64).min(len as i64 - 1);
            (a as usize, b as usize, a <= b)
        };
        let (x0, x1, in_x) = cells(lo.x, hi.x, tile.i0, tile.w);
        let (y0, y1, in_y) = cells(lo.y, hi.y, tile.j0, tile.h);
        if !(in_x && in_y) {
            return false;
        }
        if above >= self.level {
            return self.bits_in(tile, x0, x1, y0, y1);
        }
        for y in y0 / BLOCK..y1 / BLOCK + 1 {
            for x in x0 / BLOCK..x1 / BLOCK + 1 {
                let b = y * self.bw + x;
                if self.stale[b] {
                    self.refresh(tile, x, y);
                }
                if f64::from(self.max[b]) > above {
                    return true;
                }
            }
        }
        false
    }

    /// Whether a cell in [x0, x1] × [y0, y1] (local, inclusive) has its bit set once the
    /// stale blocks holding the set bits met are worked out again.
    #[inline(always)]
    fn bits_in(&mut self, tile: &Tile, x0: usize, x1: usize, y0: usize, y1: usize) -> bool {
        let words = self.words;
        for k in x0 / 64..x1 / 64 + 1 {
            let from = if k == x0 / 64 { x0 % 64 } else { 0 };
            let to = if k == x1 / 64 { x1 % 64 } else { 63 };
            let mask = (!0u64 << from) & (!0u64 >> (63 - to));
            let mut w = y0 * words + k;
            for y in y0..y1 + 1 {
                if self.maybe[w] & mask != 0 && self.settle(tile, y, k, mask) {
                    return true;
                }
                w += words;
            }
        }
        false
    }

    /// Whether word `k` of row `y` of the bits has a bit of `mask` set once the stale
    /// blocks holding its set bits are worked out again (first to last, until one is
    /// fresh).
    #[inline(never)]
    fn settle(&mut self, tile: &Tile, y: usize, k: usize, mask: u64) -> bool {
        let w = y * self.words + k;
        let mut set = self.maybe[w] & mask;
        while set != 0 {
            let first = set.trailing_zeros() as usize;
            let x = (64 * k + first) / BLOCK;
            if !self.stale[(y / BLOCK) * self.bw + x] {
                return true;
            }
            self.refresh(tile, x, y / BLOCK);
            // The block's bits again (a set one is now fresh), and those after it.
            set = self.maybe[w] & mask & (!0u64 << (first - first % BLOCK));
        }
        false
    }

    /// Works block (x, y) out again from the tile's tops: its bound and its cells' bits.
    #[inline(never)]
    fn refresh(&mut self, tile: &Tile, x: usize, y: usize) {
        let b = y * self.bw + x;
        let (i0, j0) = (x * BLOCK, y * BLOCK);
        let (i1, j1) = ((i0 + BLOCK).min(tile.w), (j0 + BLOCK).min(tile.h));
        let mut top = f32::NEG_INFINITY;
        for j in j0..j1 {
            let mut bits = 0u64;
            for i in i0..i1 {
                let t = tile.top(j * tile.w + i).unwrap_or(f32::NEG_INFINITY);
                // Tops are never NaN: a plain compare is the max.
                if t > top {
                    top = t;
                }
                bits |= u64::from(f64::from(t) > self.level) << (i - i0);
            }
            // A block lies in one word (64 is a multiple of BLOCK).
            let (word, shift) = (&mut self.maybe[j * self.words + i0 / 64], i0 % 64);
            *word = (*word & !(((1u64 << BLOCK) - 1) << shift)) | (bits << shift);
        }
        self.max[b] = top;
        self.stale[b] = false;
    }
}

/// A tile's cells as a box in cell units from the grid's origin: a point f lies in cell
/// (⌊f.x⌋, ⌊f.y⌋), which is in the tile exactly when f is in [x0, x1) × [y0, y1).
#[derive(Debug, Clone, Copy)]
struct TileBox {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl TileBox {
    fn of(tile: &Tile) -> TileBox {
        TileBox {
            x0: tile.i0 as f64,
            x1: (tile.i0 + tile.w) as f64,
            y0: tile.j0 as f64,
            y1: (tile.j0 + tile.h) as f64,
        }
    }

    /// Some point within `m` of `g` (per axis) may lie in the tile.
    #[inline]
    fn meets(&self, g: DVec2, m: f64) -> bool {
        g.x + m >= self.x0 && g.x - m < self.x1 && g.y + m >= self.y0 && g.y - m < self.y1
    }

    /// The samples k in [k0, k1) of `n` spread evenly from `ga` to `gb` (cells) whose
    /// centres may lie within `m` of the tile: the parameter interval where the segment
    /// is within `m` on both axes, widened by a sample at each end (so rounding in where
    /// the samples are placed cannot leave one out).
    fn line_samples(&self, ga: DVec2, gb: DVec2, m: f64, n: usize) -> (usize, usize) {
        let axis = |p: f64, d: f64, lo: f64, hi: f64| -> (f64, f64) {
            if d.abs() < 1e-9 {
                if p >= lo - 1e-6 && p <= hi + 1e-6 {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (f64::INFINITY, f64::NEG_INFINITY)
                }
            } else {
                let (a, b) = ((lo - p) / d, (hi - p) / d);
                (a.min(b), a.max(b))
            }
        };
        let d = gb - ga;
        let (ax, bx) = axis(ga.x, d.x, self.x0 - m, self.x1 + m);
        let (ay, by) = axis(ga.y, d.y, self.y0 - m, self.y1 + m);
        let (t0, t1) = (ax.max(ay).max(0.0), bx.min(by).min(1.0));
        if t0 > t1 {
            return (0, 0);
        }
        let last = (n - 1) as f64;
        let k0 = floor_i(t0 * last) - 1;
        let k1 = ceil_i(t1 * last) + 2;
        (k0.max(0) as usize, k1.min(n as i64) as usize)
    }
}

/// One sample ready to walk: its centre (fixed point, [`fixed`]) and the height the
/// material must be above to meet the cutting edge.
struct Spot {
    g: I64Vec2,
    above: f64,
}

impl Spot {
    /// Reads one run of ring points (index and fixed-point offset from the centre) whose
    /// box may meet material, adding the engaged ones (where `keep(j)`, asked of points on
    /// material alone) to `acc` (count, highest top) and noting their blocks as met.
    #[inline(always)]
    fn read_run(
        &self,
        tile: &Tile,
        tops: &mut Tops,
        acc: &mut (u32, f64),
        points: impl Iterator<Item = (usize, I64Vec2)>,
        keep: &impl Fn(usize) -> bool,
    ) {
        let (i0, j0) = (tile.i0 as i64, tile.j0 as i64);
        for (j, t) in points {
            let f = self.g + t;
            // The cell's place in the tile; one unsigned compare per axis.
            let (ci, cj) = ((f.x >> FIX_BITS) - i0, (f.y >> FIX_BITS) - j0);
            if ci as u64 >= tile.w as u64 || cj as u64 >= tile.h as u64 {
                continue;
            }
            let (ci, cj) = (ci as usize, cj as usize);
            let top = tile
                .top(cj * tile.w + ci)
                .map_or(f64::NEG_INFINITY, f64::from);
            if top > self.above && keep(j) {
                acc.0 += 1;
                acc.1 = acc.1.max(top);
                tops.meet_cell(ci, cj);
            }
        }
    }

    /// The engaged points and the highest top among them for a line's ring, turned once
    /// ([`Ring::turn_live`]): a run of [`CHUNK`] whose box lies outside the tile or over
    /// blocks with nothing above the edge is passed over; each other point is one read.
    #[inline(always)]
    fn count_line(
        &self,
        tile: &Tile,
        tops: &mut Tops,
        turned: &[I64Vec2],
        boxes: &[(I64Vec2, I64Vec2)],
        live: &[bool],
    ) -> (u32, f64) {
        let mut acc = (0u32, f64::NEG_INFINITY);
        for ((run, &(lo, hi)), _) in turned.chunks(CHUNK).zip(boxes).zip(live).filter(|r| *r.1) {
            if tops.any_above(tile, self.g + lo, self.g + hi, self.above) {
                let points = run.iter().map(|&t| (0, t));
                self.read_run(tile, tops, &mut acc, points, &|_| true);
            }
        }
        acc
    }

    /// [`Spot::count_line`] for a sample that turns the ring its own way (to `dir`, the
    /// first `all` points): a run's points are turned only if its box ([`Ring::run_box`])
    /// may meet material.
    #[inline(always)]
    fn count_turning(
        &self,
        tile: &Tile,
        tops: &mut Tops,
        ring: &Ring,
        dir: DVec2,
        all: usize,
        keep: impl Fn(usize) -> bool,
    ) -> (u32, f64) {
        let mut acc = (0u32, f64::NEG_INFINITY);
        for (r, run) in ring.cells[..all].chunks(CHUNK).enumerate() {
            let (lo, hi) = ring.run_box(dir, run);
            if tops.any_above(tile, self.g + lo, self.g + hi, self.above) {
                let points = run
                    .iter()
                    .enumerate()
                    .map(|(i, &w)| (r * CHUNK + i, fixed(dir.rotate(w))));
                self.read_run(tile, tops, &mut acc, points, &keep);
            }
        }
        acc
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
            let g = fixed((c - grid.origin) / grid.resolution);
            let (mut count, mut top_max) = (0, f64::NEG_INFINITY);
            for j in 0..all {
                let f = g + fixed(dir.rotate(ring.cells[j]));
                let (ci, cj) = (f.x >> FIX_BITS, f.y >> FIX_BITS);
                let inside = (tile.i0 as i64..(tile.i0 + tile.w) as i64).contains(&ci)
                    && (tile.j0 as i64..(tile.j0 + tile.h) as i64).contains(&cj);
                let cell = || tile.top(tile.local(ci as usize, cj as usize));
                let Some(top) = inside.then(cell).flatten() else {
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

    /// [`random_program`] cut in levels, as an adaptive path is: most moves stay at the
    /// height of the one before (lines and arcs at one Z, full circles included), some
    /// ramp or plunge to another of four levels.
    fn levelled_program(seed: u64, moves: usize) -> Toolpath {
        let mut tp = random_program(seed, moves);
        let mut rng = Lcg(seed ^ 0x5eed);
        let levels = [-0.5, -1.5, -2.5, -3.5];
        let mut z = levels[0];
        for mv in tp.sections[0].moves.iter_mut().skip(1) {
            if rng.unit() < 0.15 {
                z = levels[(rng.unit() * 4.0) as usize % 4];
            }
            match mv {
                Move::Linear { to, .. } | Move::Arc { to, .. } => to.z = z,
                _ => {}
            }
        }
        tp
    }

    /// The highest top in block (x, y) of `tile` (−∞ when it holds no material).
    fn highest(tile: &Tile, x: usize, y: usize) -> f32 {
        let (i0, j0) = (x * BLOCK, y * BLOCK);
        let (i1, j1) = ((i0 + BLOCK).min(tile.w), (j0 + BLOCK).min(tile.h));
        let mut top = f32::NEG_INFINITY;
        for j in j0..j1 {
            for i in i0..i1 {
                if let Some(t) = tile.top(j * tile.w + i) {
                    top = top.max(t);
                }
            }
        }
        top
    }

    /// Cuts `tp` with `cutter` out of [`probe_stock`] on tiles of `tile` cells at `res`, as
    /// the simulation does: per sweep, per tile, the meter walks, `walked(meter, grid, si,
    /// sweep, tile, hits)` sees the tile as the walk read it, the sweep cuts, and
    /// `cut(si, tile, scratch)` sees the tile and the walk's state after.
    fn replay(
        tp: &Toolpath,
        cutter: Cutter,
        res: f64,
        tile: usize,
        mut walked: impl FnMut(&Meter, &Grid, usize, &Sweep, &Tile, &[Hit]),
        mut cut: impl FnMut(usize, &Tile, &Scratch),
    ) {
        let stock = probe_stock();
        let cfg = SimConfig {
            resolution: res,
            tile,
            ..Default::default()
        };
        let (sweeps, _, models) = build_sweeps(tp, &SimTools::one(cutter), &cfg).unwrap();
        let grid = Grid::covering(&stock.bounds(), res, cfg.tile);
        let mut ds = DexelStock::from_stock(&stock, grid).unwrap();
        let meter = Meter::new(&sweeps, &models, &grid, ds.z_max);
        let mut scratch: Vec<Scratch> = ds.tiles.iter().map(Scratch::new).collect();
        let mut hits = Vec::new();
        for (si, s) in sweeps.iter().enumerate() {
            for (tile, w) in ds.tiles.iter_mut().zip(&mut scratch) {
                hits.clear();
                meter.walk(tile, &grid, si, s, w, &mut hits);
                walked(&meter, &grid, si, s, tile, &hits);
                let e = sweep::apply(tile, &grid, s, &models[s.tool as usize], 1.0);
                w.swept(e != sweep::Effect::default());
                cut(si, tile, w);
            }
        }
    }

    /// The 20 × 16 × 5 block the walk tests cut.
    fn probe_stock() -> Stock {
        Stock::Box(Aabb3::new(
            DVec3::new(0.0, 0.0, -5.0),
            DVec3::new(20.0, 16.0, 0.0),
        ))
    }

    /// The meter's walk, with its skips (samples whose ring misses the tile, samples
    /// above the stock) and its clipping to the tile, counts exactly the points the walk
    /// round every sample's whole ring counts, tile by tile (every tile, also those the
    /// sweep does not reach), sweep after sweep as the stock is cut: flat, ball and a
    /// cutter smaller than two cells, on tiles of 8 cells so that most circles straddle
    /// tiles.
    #[test]
    fn the_meters_walk_counts_what_walking_every_ring_counts() {
        let cases = [
            (Cutter::flat(6.0), 0.25),
            (Cutter::ball(4.0), 0.2),
            (Cutter::flat(0.4), 0.25),
        ];
        let mut hits_seen = 0;
        let programs = [random_program, levelled_program];
        for (seed, (cutter, res)) in cases.into_iter().enumerate() {
            for program in programs {
                let tp = program(seed as u64 + 1, 120);
                let check =
                    |meter: &Meter, grid: &Grid, si, s: &Sweep, tile: &Tile, got: &[Hit]| {
                        let want = walked(meter, tile, grid, si, s);
                        let at = (tile.i0, tile.j0);
                        assert_eq!(got, want, "sweep {si} {:?} in the tile at {at:?}", s.geo);
                        hits_seen += want.len();
                    };
                replay(&tp, cutter.clone(), res, 8, check, |_, _, _| {});
            }
        }
        assert!(hits_seen > 2000, "{hits_seen}");
    }

    /// A clear cell bit is a top at or below the level while sweeps cut the stock and
    /// levels change (bits of stale blocks included), and the bits follow the cut: most
    /// cells cleared below the level end up clear. A flat cutter cutting in levels on
    /// tiles of 64 cells and of 40 (a row of one word, not all of it used) and of 100 (two
    /// words, the second in part).
    #[test]
    fn cell_bits_are_clear_only_at_or_below_the_level_and_follow_the_cut() {
        for tile_cells in [64, 40, 100] {
            let tp = levelled_program(22, 80);
            let (mut below, mut clear) = (0, 0);
            let check = |si, tile: &Tile, w: &Scratch| {
                let t = &w.tops;
                if t.level == f64::INFINITY {
                    return;
                }
                for j in 0..tile.h {
                    for i in 0..tile.w {
                        let set = t.maybe[j * t.words + i / 64] >> (i % 64) & 1 == 1;
                        let top = tile
                            .top(j * tile.w + i)
                            .map_or(f64::NEG_INFINITY, f64::from);
                        assert!(set || top <= t.level, "sweep {si} cell {i},{j}");
                        if top <= t.level && top > -5.0 {
                            below += 1;
                            clear += usize::from(!set);
                        }
                    }
                }
            };
            replay(
                &tp,
                Cutter::flat(6.0),
                0.25,
                tile_cells,
                |_, _, _, _, _, _| {},
                check,
            );
            assert!(
                below > 100_000 && clear * 2 > below,
                "tiles of {tile_cells}: {clear} of {below} clear"
            );
        }
    }

    /// The blocks' bounds stay at or above every top in their block while sweeps cut the
    /// stock (stale ones included), and many are brought down below the stock's top by
    /// the blocks a sweep met: a flat cutter on tiles of 64 cells (16 × 16 blocks of 4),
    /// sweep after sweep.
    #[test]
    fn block_bounds_stay_at_or_above_every_top_and_follow_the_cut() {
        let tp = random_program(21, 80);
        let (mut fresh, mut lowered) = (0, 0);
        let check = |si, tile: &Tile, w: &Scratch| {
            let t = &w.tops;
            for y in 0..t.max.len() / t.bw {
                for x in 0..t.bw {
                    let (b, truth) = (y * t.bw + x, highest(tile, x, y));
                    assert!(t.max[b] >= truth, "sweep {si} block {x},{y}");
                    if !t.stale[b] {
                        fresh += 1;
                        lowered += usize::from(t.max[b] < 0.0);
                    }
                }
            }
        };
        replay(
            &tp,
            Cutter::flat(6.0),
            0.25,
            64,
            |_, _, _, _, _, _| {},
            check,
        );
        assert!(
            fresh > 1000 && lowered > 100,
            "{fresh} fresh, {lowered} lowered"
        );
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
                    sweep::apply(tile, &grid, s, model, 1.0);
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

    /// A run's box, worked out from its first and last points, holds every point of the
    /// run turned to any direction (the walk skips a run on its box alone), on rings from
    /// the smallest (72 points) to a fine one, and for the whole ring of a plunge.
    #[test]
    fn a_runs_box_holds_all_its_points_in_every_direction() {
        for (d, res) in [(0.4, 0.25), (6.0, 0.25), (10.0, 0.05), (3.0, 0.1)] {
            let ring = Ring::new(&ToolModel::new(&Cutter::flat(d)), res);
            for step in 0..720 {
                let dir = DVec2::from_angle(step as f64 * TAU / 720.0 + 1e-3);
                for (dir, all) in [ring.facing(dir), ring.facing(DVec2::ZERO)] {
                    for run in ring.cells[..all].chunks(CHUNK) {
                        let (lo, hi) = ring.run_box(dir, run);
                        for &w in run {
                            let p = fixed(dir.rotate(w));
                            assert!(
                                p.cmpge(lo).all() && p.cmple(hi).all(),
                                "D{d} at {res}: {p:?} outside {lo:?}..{hi:?} turned to {dir:?}"
                            );
                        }
                    }
                }
            }
        }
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
