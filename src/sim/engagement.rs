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
//! sweeps in program order; [`Meter::measure`] is called for a sweep in a tile just before
//! the tile applies it, so it sees that tile exactly as it is at that moment. Every
//! sampled point lies in one tile, so a sample's engaged angle is a sum over tiles of
//! integer point counts: the result does not depend on the thread count or tile order.
//! A sample on a flat arc that circles inside the cutter (radius below R) leaves out
//! the points its own earlier part of the arc has already cut.

use super::dexel::{Grid, Tile};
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

/// Ring points visited together: the box of their arc is tested against the tile first,
/// so a circle that straddles tiles has each tile look only at its own points.
const CHUNK: usize = 8;

/// Slack on every box test against a tile's edges (in the test's units, cells or mm),
/// far above the rounding of the point arithmetic: a point this close to an edge is
/// decided by its cell test.
const EDGE_SLACK: f64 = 1e-7;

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
    /// How far the arc through one chunk's points reaches beyond the box of its first
    /// and last point (its sagitta), in cells, plus [`EDGE_SLACK`].
    bulge: f64,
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
        let half_span = 0.5 * (CHUNK - 1) as f64 * step;
        Ring {
            radius,
            edge: tool.cutter.height_at(radius).unwrap_or(0.0),
            flute: tool.cutter.flute_length,
            cells: units.iter().map(|&u| in_cells * u).collect(),
            units,
            bulge: in_cells * (1.0 - half_span.cos()) + EDGE_SLACK,
        }
    }
    fn degrees_per_point(&self) -> f64 {
        360.0 / self.units.len() as f64
    }
}

/// Where one sample of a sweep is: tool tip, XY direction of travel (zero for a plunge),
/// and for flat arcs inside the cutter the part of the arc already run.
struct Pose {
    tip: DVec3,
    dir: DVec2,
    own: Option<(DVec2, f64, f64, f64)>,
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

fn pose(geo: &Geo, i: usize, n: usize, radius: f64) -> Pose {
    // A move without horizontal travel has one sample, at its end (the deepest point of
    // a plunge).
    let t = if n > 1 {
        i as f64 / (n - 1) as f64
    } else {
        1.0
    };
    match *geo {
        Geo::Line { a, b } => Pose {
            tip: a.lerp(b, t),
            dir: (b - a).truncate().normalize_or_zero(),
            own: None,
        },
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
            let flat = (za - zb).abs() <= ENGAGED_EPS;
            let own = (flat && r < radius).then_some((c, r, a0, sweep * t));
            Pose {
                tip: (c + r * u).extend(za + (zb - za) * t),
                dir: if r * sweep.abs() > 1e-9 {
                    dir
                } else {
                    DVec2::ZERO
                },
                own,
            }
        }
    }
}

/// True when `q` is within `radius` of the arc about `c` of radius `r` from angle `a0`
/// through `sweep` (already cut by the cutter's earlier positions on it).
fn on_own_arc(q: DVec2, (c, r, a0, sweep): (DVec2, f64, f64, f64), radius: f64) -> bool {
    let d = q - c;
    let rel = (d.to_angle() - a0).rem_euclid(TAU);
    let within = if sweep >= 0.0 {
        rel <= sweep
    } else {
        rel == 0.0 || rel >= TAU + sweep
    };
    let inside = radius * (1.0 - 1e-9);
    if within && (d.length() - r).abs() < inside {
        return true;
    }
    let end = c + r * DVec2::from_angle(a0 + sweep);
    let start = c + r * DVec2::from_angle(a0);
    q.distance(start) < inside || q.distance(end) < inside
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

    /// Measures sweep `si` in `tile` before the tile applies it, appending to `hits`.
    ///
    /// Only the tile's own share is visited: samples whose circle lies beyond the tile
    /// are passed over (with those that cannot have come back within it, given how far
    /// the tip moves per sample), and of a circle that straddles tiles only the chunks
    /// of ring points whose arc reaches into this tile are looked at. A point is placed
    /// in its cell from the centre and the ring's offsets in cells (no division per
    /// point); of a circle wholly inside the tile no point is tested against its edges.
    pub fn measure(&self, tile: &Tile, grid: &Grid, si: usize, sweep: &Sweep, hits: &mut Vec<Hit>) {
        let (lo, hi) = (self.first[si], self.first[si + 1]);
        if lo == hi {
            return;
        }
        let ring = &self.rings[sweep.tool as usize];
        let res = grid.resolution;
        let x0 = grid.origin.x + tile.i0 as f64 * res;
        let y0 = grid.origin.y + tile.j0 as f64 * res;
        let (x1, y1) = (x0 + tile.w as f64 * res, y0 + tile.h as f64 * res);
        let n = (hi - lo) as usize;
        let rad = ring.radius;
        let ds = tip_spacing(&sweep.geo, n);
        let mut i = 0;
        while i < n {
            let p = pose(&sweep.geo, i, n, rad);
            let bottom = p.tip.z + ring.edge;
            let c = p.tip.truncate();
            let beyond = c.x + rad < x0 || c.x - rad >= x1 || c.y + rad < y0 || c.y - rad >= y1;
            if beyond {
                // The tip moves at most `ds` per sample: the next `skip` samples' circles
                // are beyond the tile on the same side.
                let gap = (x0 - (c.x + rad))
                    .max(c.x - rad - x1)
                    .max(y0 - (c.y + rad))
                    .max(c.y - rad - y1);
                let skip = ((gap - EDGE_SLACK) / ds).floor();
                i += 1 + if skip >= 1.0 {
                    (skip as usize).min(n)
                } else {
                    0
                };
                continue;
            }
            if bottom + ENGAGED_EPS >= self.z_max {
                i += 1;
                continue;
            }
            let half = if p.dir == DVec2::ZERO {
                ring.cells.len()
            } else {
                ring.cells.len() / 2
            };
            let dir = if p.dir == DVec2::ZERO {
                DVec2::X
            } else {
                p.dir
            };
            // Everything in cells from here: the centre, the tile's cell range, the
            // offsets of the ring (rotated to the direction of travel).
            let g = (c - grid.origin) / res;
            let (ti0, ti1) = (tile.i0 as f64, (tile.i0 + tile.w) as f64);
            let (tj0, tj1) = (tile.j0 as f64, (tile.j0 + tile.h) as f64);
            let at = |w: DVec2| g + dir.rotate(w);
            let rc = rad / res;
            let whole = g.x - rc >= ti0 + EDGE_SLACK
                && g.x + rc < ti1 - EDGE_SLACK
                && g.y - rc >= tj0 + EDGE_SLACK
                && g.y + rc < tj1 - EDGE_SLACK;
            let mut count = 0u32;
            let mut top_max = f64::NEG_INFINITY;
            // Per chunk: the ring index and local cell of each of its points in the tile.
            let mut inside = [(0usize, 0usize); CHUNK];
            for (k, chunk) in ring.cells[..half].chunks(CHUNK).enumerate() {
                let mut m = 0;
                if whole {
                    // Every point of the circle is in this tile.
                    for (j, &w) in chunk.iter().enumerate() {
                        let f = at(w);
                        inside[j] = (j, tile.local(f.x as usize, f.y as usize));
                    }
                    m = chunk.len();
                } else {
                    let (fa, fb) = (at(chunk[0]), at(chunk[chunk.len() - 1]));
                    let (bl, bh) = (
                        fa.min(fb) - DVec2::splat(ring.bulge),
                        fa.max(fb) + DVec2::splat(ring.bulge),
                    );
                    if bh.x < ti0 || bl.x >= ti1 || bh.y < tj0 || bl.y >= tj1 {
                        continue;
                    }
                    for (j, &w) in chunk.iter().enumerate() {
                        let f = at(w);
                        if f.x < 0.0 || f.y < 0.0 {
                            continue;
                        }
                        let (ci, cj) = (f.x as usize, f.y as usize);
                        if ci < tile.i0
                            || ci >= tile.i0 + tile.w
                            || cj < tile.j0
                            || cj >= tile.j0 + tile.h
                        {
                            continue;
                        }
                        inside[m] = (j, tile.local(ci, cj));
                        m += 1;
                    }
                }
                for &(j, cell) in &inside[..m] {
                    let Some(top) = tile.top(cell) else {
                        continue;
                    };
                    let top = top as f64;
                    if top <= bottom + ENGAGED_EPS {
                        continue;
                    }
                    if let Some(arc) = p.own {
                        let u = ring.units[k * CHUNK + j];
                        if on_own_arc(c + rad * dir.rotate(u), arc, rad) {
                            continue;
                        }
                    }
                    count += 1;
                    top_max = top_max.max(top);
                }
            }
            let depth = (top_max - p.tip.z).min(ring.flute).max(0.0);
            if count > 0 {
                hits.push(Hit {
                    sample: lo + i as u32,
                    points: count,
                    depth: depth as f32,
                });
            }
            i += 1;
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

    #[test]
    fn own_arc_covers_its_run_and_nothing_beyond() {
        let arc = (DVec2::ZERO, 1.0, 0.0, 1.0);
        assert!(on_own_arc(DVec2::from_angle(0.5) * 1.5, arc, 1.0));
        assert!(!on_own_arc(DVec2::from_angle(3.0) * 3.5, arc, 1.0));
        let cw = (DVec2::ZERO, 1.0, 0.0, -1.0);
        assert!(on_own_arc(DVec2::from_angle(-0.5) * 1.5, cw, 1.0));
        assert!(!on_own_arc(DVec2::from_angle(2.0) * 2.5, cw, 1.0));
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
