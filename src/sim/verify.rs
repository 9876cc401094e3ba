//! Verification of the cut stock against the design model: a deviation map, gouges
//! (part material removed deeper than a tolerance) and leftovers (material above the part
//! thicker than the stock to leave plus tolerance).
//!
//! Both the part and the stock are sampled at the same cell centres, so the comparison
//! carries no XY discretisation error of its own. Per cell the deviation is the stock
//! top minus the part top (clamped to the original stock); where part material is
//! missing it is minus the thickness of part material above the cut. A gouge's depth is
//! the distance from the cut surface point to the part surface (so a 0.5 mm cut into a
//! wall is 0.5 mm deep, though the missing column is tall); its cause is the canon move
//! that last cut the deepest cell. A leftover's thickness is measured the same way, from
//! the stock's top point to the part surface, so that material left on a steep wall
//! counts by its thickness across the wall, as a stock to leave is meant.

use super::dexel::ColumnCaster;
use super::{MoveRef, Simulation};
use crate::geom::{DVec3, Mesh};
use rayon::prelude::*;
use serde::Serialize;

/// Bytes per cell of a verification (deviation map and flags).
pub const BYTES_PER_CELL: usize = 5;

/// Tolerances of the check (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VerifyConfig {
    /// Removal deeper than this into the part is a gouge.
    pub gouge_tolerance: f64,
    /// Material the program is meant to leave on the part.
    pub stock_to_leave: f64,
    /// Material above `stock_to_leave` thicker than this is a leftover.
    pub leftover_tolerance: f64,
    /// Regions listed at most (the largest first); counts cover all.
    pub max_listed: usize,
}

impl Default for VerifyConfig {
    fn default() -> Self {
        VerifyConfig {
            gouge_tolerance: 0.02,
            stock_to_leave: 0.0,
            leftover_tolerance: 0.05,
            max_listed: 100,
        }
    }
}

/// One gouged region.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gouge {
    /// The deepest point: cell centre at the cut surface.
    pub position: [f64; 3],
    /// Distance from that point to the part surface (mm).
    pub depth_mm: f64,
    /// Missing part material along Z at that cell (mm).
    pub vertical_mm: f64,
    pub area_mm2: f64,
    /// The move that last cut the deepest cell.
    pub cause: Option<MoveRef>,
}

/// One region of material left above the part.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Leftover {
    /// The thickest point (cell centre at the stock top).
    pub position: [f64; 3],
    /// Distance from that point to the part surface (mm): a corner 5 mm tall left 0.9 mm
    /// from its walls is 0.9 thick.
    pub thickness_mm: f64,
    /// Material above the part along Z at that cell (mm).
    pub vertical_mm: f64,
    pub area_mm2: f64,
}

/// The result of a check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    pub config: VerifyConfig,
    pub gouge_count: usize,
    pub gouge_cells: usize,
    pub max_gouge_mm: f64,
    pub gouges: Vec<Gouge>,
    pub leftover_count: usize,
    pub leftover_cells: usize,
    pub max_leftover_mm: f64,
    pub leftovers: Vec<Leftover>,
    /// Per cell (row by row) stock top − part top: positive is material left, negative a
    /// gouge; NaN where neither part nor stock is.
    #[serde(skip)]
    pub deviation: Vec<f32>,
}

impl Verification {
    /// True when cell `k` (row-major) is gouged.
    pub fn is_gouge(&self, k: usize) -> bool {
        self.deviation
            .get(k)
            .is_some_and(|d| (*d as f64) < -self.config.gouge_tolerance)
    }
    /// True when cell `k` holds leftover material.
    pub fn is_leftover(&self, k: usize) -> bool {
        self.deviation.get(k).is_some_and(|d| {
            (*d as f64) > self.config.stock_to_leave + self.config.leftover_tolerance
        })
    }
}

/// Distance from `p` to triangle `abc`.
pub fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    // Ericson, closest point on triangle, by Voronoi regions.
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return p.distance(a);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return p.distance(b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return p.distance(a + ab * v);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return p.distance(c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return p.distance(a + ac * w);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return p.distance(b + (c - b) * w);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    p.distance(a + ab * v + ac * w)
}

/// Distance from `p` to the mesh surface, or `limit` if nothing is nearer; the search
/// stops at the first triangle within `enough` (a distance that would change nothing).
fn surface_distance(caster: &ColumnCaster, p: DVec3, limit: f64, enough: f64) -> f64 {
    let mesh = caster.mesh();
    let mut best = limit;
    caster.visit_nearest(p.truncate(), limit, |t| {
        let [a, b, c] = mesh.corners(t as usize);
        best = best.min(point_triangle_distance(p, a, b, c));
        if best <= enough {
            -1.0
        } else {
            best
        }
    });
    best
}

/// The greatest surface distance over a region's cells (at most `SAMPLED` of them, evenly
/// spread), each cell's point at `point(k)` and capped by its vertical deviation
/// `vertical(k)`, which bounds it: (distance, cell, vertical). Cells are taken tallest
/// first, so the walk ends at the first whose vertical cannot beat the best.
fn deepest_by_distance(
    caster: &ColumnCaster,
    cells: &[usize],
    slack: f64,
    point: impl Fn(usize) -> DVec3,
    vertical: impl Fn(usize) -> f64,
) -> (f64, usize, f64) {
    const SAMPLED: usize = 4000;
    let step = (cells.len() / SAMPLED).max(1);
    let mut order: Vec<(f64, usize)> = cells
        .iter()
        .step_by(step)
        .map(|&k| (vertical(k), k))
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut best = (f64::NEG_INFINITY, order[0].1, order[0].0);
    for &(v, k) in &order {
        if v <= best.0 {
            break;
        }
        let d = surface_distance(caster, point(k), v + slack, best.0).min(v);
        if d > best.0 {
            best = (d, k, v);
        }
    }
    best
}

/// Checks the simulated stock against `part` (in work coordinates).
pub fn verify(sim: &Simulation, part: &Mesh, cfg: &VerifyConfig) -> Verification {
    let stock = sim.stock();
    let grid = stock.grid;
    let caster = ColumnCaster::new(part, grid.resolution);
    let pb = part.bounds();
    let base = pb.min.z;
    let stock_top = stock.z_max;
    let nx = grid.nx;
    // Deviation per cell, rows in parallel.
    let rows: Vec<Vec<f32>> = (0..grid.ny)
        .into_par_iter()
        .map(|j| {
            (0..nx)
                .map(|i| {
                    let c = grid.center(i, j);
                    let top = stock.top(i, j);
                    let part_iv =
                        if c.x >= pb.min.x && c.x <= pb.max.x && c.y >= pb.min.y && c.y <= pb.max.y
                        {
                            caster.intervals(c)
                        } else {
                            Vec::new()
                        };
                    match part_iv.last() {
                        Some(&(_, ptop)) => {
                            let ptop = ptop.min(stock_top);
                            let cut = top.unwrap_or(stock.z_min);
                            if cut >= ptop {
                                (cut - ptop) as f32
                            } else {
                                let missing: f64 = part_iv
                                    .iter()
                                    .map(|&(lo, hi)| (hi.min(ptop) - lo.max(cut)).max(0.0))
                                    .sum();
                                -(missing as f32)
                            }
                        }
                        None => match top {
                            Some(t) => (t - base).max(0.0) as f32,
                            None => f32::NAN,
                        },
                    }
                })
                .collect()
        })
        .collect();
    let deviation: Vec<f32> = rows.into_iter().flatten().collect();
    let mut v = Verification {
        config: *cfg,
        gouge_count: 0,
        gouge_cells: 0,
        max_gouge_mm: 0.0,
        gouges: Vec::new(),
        leftover_count: 0,
        leftover_cells: 0,
        max_leftover_mm: 0.0,
        leftovers: Vec::new(),
        deviation,
    };
    let area = grid.cell_area();
    // Regions by flood fill (4-connected), in row-major order of their first cell.
    let regions = |pred: &dyn Fn(usize) -> bool| -> Vec<Vec<usize>> {
        let mut seen = vec![false; grid.cells()];
        let mut out = Vec::new();
        for start in 0..grid.cells() {
            if seen[start] || !pred(start) {
                continue;
            }
            let mut region = Vec::new();
            let mut stack = vec![start];
            seen[start] = true;
            while let Some(k) = stack.pop() {
                region.push(k);
                let (i, j) = (k % nx, k / nx);
                let mut visit = |n: usize| {
                    if !seen[n] && pred(n) {
                        seen[n] = true;
                        stack.push(n);
                    }
                };
                if i > 0 {
                    visit(k - 1);
                }
                if i + 1 < nx {
                    visit(k + 1);
                }
                if j > 0 {
                    visit(k - nx);
                }
                if j + 1 < grid.ny {
                    visit(k + nx);
                }
            }
            out.push(region);
        }
        out
    };
    // The cut (or uncut) surface's point over cell `k`.
    let cut_point = |k: usize| {
        let (i, j) = (k % nx, k / nx);
        grid.center(i, j)
            .extend(stock.top(i, j).unwrap_or(stock.z_min))
    };
    let gouge_regions = regions(&|k| v.is_gouge(k));
    let mut gouges: Vec<Gouge> = gouge_regions
        .par_iter()
        .map(|cells| {
            let (depth, k, vertical) =
                deepest_by_distance(&caster, cells, grid.resolution, cut_point, |k| {
                    -(v.deviation[k] as f64)
                });
            let cause = match stock.last_cut(k % nx, k / nx) {
                0 => None,
                m => sim.move_ref(m as usize - 1),
            };
            Gouge {
                position: cut_point(k).to_array(),
                depth_mm: depth,
                vertical_mm: vertical,
                area_mm2: cells.len() as f64 * area,
                cause,
            }
        })
        .collect();
    v.gouge_cells = gouge_regions.iter().map(Vec::len).sum();
    v.max_gouge_mm = gouges.iter().map(|g| g.depth_mm).fold(0.0, f64::max);
    // Gouges shallower than the tolerance by surface distance are discretisation on walls.
    gouges.retain(|g| g.depth_mm > cfg.gouge_tolerance);
    v.gouge_count = gouges.len();
    gouges.sort_by(|a, b| b.depth_mm.total_cmp(&a.depth_mm));
    gouges.truncate(cfg.max_listed);
    v.gouges = gouges;

    let left_regions = regions(&|k| v.is_leftover(k));
    v.leftover_cells = left_regions.iter().map(Vec::len).sum();
    let mut leftovers: Vec<Leftover> = left_regions
        .par_iter()
        .map(|cells| {
            let (thickness, k, vertical) =
                deepest_by_distance(&caster, cells, grid.resolution, cut_point, |k| {
                    v.deviation[k] as f64
                });
            let p = cut_point(k);
            Leftover {
                position: p.to_array(),
                thickness_mm: thickness,
                vertical_mm: vertical,
                area_mm2: cells.len() as f64 * area,
            }
        })
        .collect();
    // Leftovers no thicker than the stock to leave by surface distance are the vertical
    // cells' reading of steep walls: a cut a hundredth off sideways reads as a tenth there.
    leftovers.retain(|l| l.thickness_mm > cfg.stock_to_leave + cfg.leftover_tolerance);
    v.leftover_count = leftovers.len();
    v.max_leftover_mm = leftovers.iter().map(|l| l.thickness_mm).fold(0.0, f64::max);
    leftovers.sort_by(|a, b| b.thickness_mm.total_cmp(&a.thickness_mm));
    leftovers.truncate(cfg.max_listed);
    v.leftovers = leftovers;
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_distance_regions() {
        let a = DVec3::ZERO;
        let b = DVec3::X;
        let c = DVec3::Y;
        assert!((point_triangle_distance(DVec3::new(0.2, 0.2, 3.0), a, b, c) - 3.0).abs() < 1e-12);
        assert!(
            (point_triangle_distance(DVec3::new(-1.0, -1.0, 0.0), a, b, c) - 2f64.sqrt()).abs()
                < 1e-12
        );
        assert!(
            (point_triangle_distance(DVec3::new(1.0, 1.0, 0.0), a, b, c) - 0.5f64.sqrt()).abs()
                < 1e-12
        );
    }

    #[test]
    fn the_ring_search_finds_the_nearest_triangle_of_all() {
        // Two spheres (one small, so buckets are uneven), points inside, outside and far
        // off the grid on every side: the ring walk must give the brute-force minimum.
        let mut mesh = crate::geom::mesh::sphere_mesh(DVec3::new(10.0, 5.0, 0.0), 8.0, 24);
        mesh.append(&crate::geom::mesh::sphere_mesh(
            DVec3::new(-6.0, -2.0, 3.0),
            1.5,
            12,
        ));
        let caster = ColumnCaster::new(&mesh, 0.5);
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..3000 {
            // Anywhere, or near the big sphere's surface, inside or out.
            let p = match k % 2 {
                0 => DVec3::new(
                    -30.0 + 70.0 * next(),
                    -30.0 + 60.0 * next(),
                    -12.0 + 24.0 * next(),
                ),
                _ => {
                    let (a, z) = (std::f64::consts::TAU * next(), 2.0 * next() - 1.0);
                    let u = DVec3::new(
                        (1.0 - z * z).sqrt() * a.cos(),
                        (1.0 - z * z).sqrt() * a.sin(),
                        z,
                    );
                    DVec3::new(10.0, 5.0, 0.0) + (6.0 + 4.0 * next()) * u
                }
            };
            let limit = 40.0 * next();
            let brute = mesh
                .triangle_corners()
                .map(|[a, b, c]| point_triangle_distance(p, a, b, c))
                .fold(limit, f64::min);
            let ring = surface_distance(&caster, p, limit, f64::NEG_INFINITY);
            assert!((ring - brute).abs() < 1e-12, "{p}: {ring} against {brute}");
            // Told that a distance of `enough` changes nothing, it stops at or below it
            // or finds the true value above it.
            let enough = brute * (0.5 + next());
            let early = surface_distance(&caster, p, limit, enough);
            assert!(early <= enough || (early - brute).abs() < 1e-12);
        }
    }
}
