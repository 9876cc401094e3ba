//! Dexel stock: for every XY cell of a regular grid, the sorted list of solid Z intervals.
//!
//! Exact along Z, one cell wide in XY, so undercut stock (a casting, an earlier job's
//! result) is representable. Cells are stored in square tiles that are processed in
//! parallel; a cell's first interval is stored inline (8 bytes) and only cells holding more
//! than one interval use the tile's overflow map.

use crate::error::{Error, Result};
use crate::geom::mesh::FxHashMap;
use crate::geom::{Aabb3, DVec2, DVec3, Mesh, Stock};
use rayon::prelude::*;

/// One solid interval of a column (mm, `lo ≤ hi`); `lo` NaN marks a cell whose intervals
/// live in the tile's overflow map, `lo > hi` an empty cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    pub lo: f32,
    pub hi: f32,
}

impl Span {
    /// The empty cell.
    pub const EMPTY: Span = Span {
        lo: f32::INFINITY,
        hi: f32::NEG_INFINITY,
    };
    const MULTI: Span = Span {
        lo: f32::NAN,
        hi: 0.0,
    };
    fn is_empty(&self) -> bool {
        use std::cmp::Ordering::{Equal, Less};
        !matches!(self.lo.partial_cmp(&self.hi), Some(Less | Equal))
    }
    fn is_multi(&self) -> bool {
        self.lo.is_nan()
    }
    fn len(&self) -> f64 {
        if self.lo <= self.hi {
            self.hi as f64 - self.lo as f64
        } else {
            0.0
        }
    }
}

/// The XY grid: cell (i, j) has its centre at `origin + ((i + ½)·res, (j + ½)·res)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub origin: DVec2,
    pub resolution: f64,
    pub nx: usize,
    pub ny: usize,
    /// Tile edge in cells.
    pub tile: usize,
}

impl Grid {
    /// The grid covering `bounds` (XY) at `resolution`, in tiles of `tile` cells.
    pub fn covering(bounds: &Aabb3, resolution: f64, tile: usize) -> Grid {
        let size = bounds.size();
        Grid {
            origin: bounds.min.truncate(),
            resolution,
            nx: ((size.x / resolution).ceil() as usize).max(1),
            ny: ((size.y / resolution).ceil() as usize).max(1),
            tile: tile.max(1),
        }
    }
    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.nx * self.ny
    }
    /// Tiles along X and Y.
    pub fn tiles(&self) -> (usize, usize) {
        (self.nx.div_ceil(self.tile), self.ny.div_ceil(self.tile))
    }
    /// Centre of cell (i, j).
    #[inline]
    pub fn center(&self, i: usize, j: usize) -> DVec2 {
        self.origin + DVec2::new(i as f64 + 0.5, j as f64 + 0.5) * self.resolution
    }
    /// Cell area (mm²).
    pub fn cell_area(&self) -> f64 {
        self.resolution * self.resolution
    }
    /// Index range of cells whose centres lie in [lo, hi] along X (clamped to the grid),
    /// empty as `(a, b)` with `a ≥ b`.
    #[inline]
    pub fn x_range(&self, lo: f64, hi: f64) -> (usize, usize) {
        axis_range(self.origin.x, self.resolution, self.nx, lo, hi)
    }
    /// Likewise along Y.
    #[inline]
    pub fn y_range(&self, lo: f64, hi: f64) -> (usize, usize) {
        axis_range(self.origin.y, self.resolution, self.ny, lo, hi)
    }
}

pub(super) use crate::geom::{ceil_i, floor_i};

/// The cells from ⌈a⌉ to ⌊b⌋ + 1 (a, b in cells from the first centre) clamped to
/// [0, n); bounds are clamped to a little beyond the grid first, which leaves that range
/// as it is, and a NaN bound is no bound (as `f64::max` and `min` take it).
#[inline]
fn axis_range(origin: f64, res: f64, n: usize, lo: f64, hi: f64) -> (usize, usize) {
    let (a, b) = ((lo - origin) / res - 0.5, (hi - origin) / res - 0.5);
    let top = n as f64 + 1.0;
    let a = if a.is_nan() {
        0
    } else {
        ceil_i(a.clamp(-1.0, top)).max(0)
    };
    let b = if b.is_nan() {
        n as i64
    } else {
        (floor_i(b.clamp(-2.0, top)) + 1).min(n as i64)
    };
    if a >= b {
        return (0, 0);
    }
    (a as usize, b as usize)
}

/// A square block of cells, the unit of parallel work.
#[derive(Debug, Clone)]
pub struct Tile {
    /// First cell (i, j) of the tile and its size in cells.
    pub i0: usize,
    pub j0: usize,
    pub w: usize,
    pub h: usize,
    cells: Vec<Span>,
    multi: FxHashMap<u32, Vec<Span>>,
    /// Per cell, 1 + the index of the last canon move that removed material (0: none).
    last_cut: Vec<u32>,
}

impl Tile {
    fn new(i0: usize, j0: usize, w: usize, h: usize) -> Tile {
        Tile {
            i0,
            j0,
            w,
            h,
            cells: vec![Span::EMPTY; w * h],
            multi: FxHashMap::default(),
            last_cut: vec![0; w * h],
        }
    }

    /// Local index of cell (i, j) (global indices inside the tile).
    #[inline]
    pub fn local(&self, i: usize, j: usize) -> usize {
        (j - self.j0) * self.w + (i - self.i0)
    }

    /// The intervals of local cell `k`, lowest first.
    #[inline]
    pub fn spans(&self, k: usize) -> &[Span] {
        let s = &self.cells[k];
        if s.is_multi() {
            self.multi.get(&(k as u32)).map(|v| &v[..]).unwrap_or(&[])
        } else if s.is_empty() {
            &[]
        } else {
            std::slice::from_ref(s)
        }
    }

    /// Top of the material in local cell `k`.
    #[inline(always)]
    pub fn top(&self, k: usize) -> Option<f32> {
        let s = self.cells[k];
        if s.lo <= s.hi {
            // One interval, the common case, without the overflow map.
            Some(s.hi)
        } else {
            self.spans(k).last().map(|s| s.hi)
        }
    }

    /// Total solid length of local cell `k` (mm).
    pub fn thickness(&self, k: usize) -> f64 {
        self.spans(k).iter().map(Span::len).sum()
    }

    /// 1 + the index of the move that last removed material from local cell `k` (0: none).
    pub fn last_cut(&self, k: usize) -> u32 {
        self.last_cut[k]
    }

    pub(crate) fn mark_cut(&mut self, k: usize, move_index: usize) {
        self.last_cut[k] = move_index as u32 + 1;
    }

    fn set_spans(&mut self, k: usize, spans: &[Span]) {
        match spans.len() {
            0 => {
                self.cells[k] = Span::EMPTY;
                self.multi.remove(&(k as u32));
            }
            1 => {
                self.cells[k] = spans[0];
                self.multi.remove(&(k as u32));
            }
            _ => {
                self.cells[k] = Span::MULTI;
                self.multi.insert(k as u32, spans.to_vec());
            }
        }
    }

    /// Removes [lo, hi] from local cell `k`; returns the length removed (mm).
    #[inline]
    pub fn remove(&mut self, k: usize, lo: f64, hi: f64) -> f64 {
        if lo.is_nan() || hi.is_nan() || lo >= hi {
            return 0.0;
        }
        let s = self.cells[k];
        if !s.is_multi() {
            // Fast path: one interval or none.
            if s.is_empty() || hi <= s.lo as f64 || lo >= s.hi as f64 {
                return 0.0;
            }
            let (slo, shi) = (s.lo as f64, s.hi as f64);
            if lo <= slo && hi >= shi {
                self.cells[k] = Span::EMPTY;
                return shi - slo;
            }
            if lo <= slo {
                let new = Span {
                    lo: hi as f32,
                    hi: s.hi,
                };
                self.cells[k] = if new.lo < new.hi { new } else { Span::EMPTY };
                return (new.lo as f64 - slo).max(0.0);
            }
            if hi >= shi {
                let new = Span {
                    lo: s.lo,
                    hi: lo as f32,
                };
                self.cells[k] = if new.lo < new.hi { new } else { Span::EMPTY };
                return (shi - new.hi as f64).max(0.0);
            }
            // Splits the interval in two.
            let a = Span {
                lo: s.lo,
                hi: lo as f32,
            };
            let b = Span {
                lo: hi as f32,
                hi: s.hi,
            };
            self.set_spans(k, &[a, b]);
            return (b.lo - a.hi) as f64;
        }
        let old: Vec<Span> = self.spans(k).to_vec();
        let before: f64 = old.iter().map(Span::len).sum();
        let mut out = Vec::with_capacity(old.len() + 1);
        for s in old {
            let (slo, shi) = (s.lo as f64, s.hi as f64);
            if hi <= slo || lo >= shi {
                out.push(s);
                continue;
            }
            if lo > slo {
                out.push(Span {
                    lo: s.lo,
                    hi: lo as f32,
                });
            }
            if hi < shi {
                out.push(Span {
                    lo: hi as f32,
                    hi: s.hi,
                });
            }
        }
        out.retain(|s| s.lo < s.hi);
        let after: f64 = out.iter().map(Span::len).sum();
        self.set_spans(k, &out);
        (before - after).max(0.0)
    }

    /// Bytes held by the tile.
    pub fn memory_bytes(&self) -> usize {
        self.cells.capacity() * std::mem::size_of::<Span>()
            + self.last_cut.capacity() * 4
            + self.multi.capacity() * (std::mem::size_of::<(u32, Vec<Span>)>() + 1)
            + self
                .multi
                .values()
                .map(|v| v.capacity() * std::mem::size_of::<Span>())
                .sum::<usize>()
            + std::mem::size_of::<Tile>()
    }
}

/// Bytes per cell of the dexel stock (inline interval + last-cut move).
pub const BYTES_PER_CELL: usize = std::mem::size_of::<Span>() + 4;

/// The stock as dexels.
#[derive(Debug, Clone)]
pub struct DexelStock {
    pub grid: Grid,
    pub tiles: Vec<Tile>,
    /// Bottom of the stock's bounds (for pictures and meshes).
    pub z_min: f64,
    pub z_max: f64,
}

impl DexelStock {
    /// Bytes the stock of `grid` needs (cells and tile overhead; overflow intervals of
    /// undercut mesh stock come on top).
    pub fn estimate_bytes(grid: &Grid) -> usize {
        let (tx, ty) = grid.tiles();
        grid.cells() * BYTES_PER_CELL + tx * ty * (std::mem::size_of::<Tile>() + 64)
    }

    /// Builds the dexels of `stock` on `grid` (cells whose centre lies inside).
    pub fn from_stock(stock: &Stock, grid: Grid) -> Result<DexelStock> {
        let b = stock.bounds();
        if b.is_empty() || !b.min.is_finite() || !b.max.is_finite() {
            return Err(Error::invalid("the stock is empty or not finite"));
        }
        let mut ds = DexelStock::empty(grid, b.min.z, b.max.z);
        match stock {
            Stock::Box(bx) => {
                let (zlo, zhi) = (bx.min.z as f32, bx.max.z as f32);
                ds.fill(|p| {
                    (p.x >= bx.min.x && p.x <= bx.max.x && p.y >= bx.min.y && p.y <= bx.max.y)
                        .then_some(vec![Span { lo: zlo, hi: zhi }])
                        .unwrap_or_default()
                });
            }
            Stock::Cylinder {
                center,
                radius,
                z_min,
                z_max,
            } => {
                let span = Span {
                    lo: *z_min as f32,
                    hi: *z_max as f32,
                };
                ds.fill(|p| {
                    if p.distance_squared(*center) <= radius * radius {
                        vec![span]
                    } else {
                        Vec::new()
                    }
                });
            }
            Stock::Mesh(m) => {
                let caster = ColumnCaster::new(m, grid.resolution);
                ds.fill(|p| {
                    caster
                        .intervals(p)
                        .into_iter()
                        .map(|(lo, hi)| Span {
                            lo: lo as f32,
                            hi: hi as f32,
                        })
                        .collect()
                });
            }
        }
        Ok(ds)
    }

    fn empty(grid: Grid, z_min: f64, z_max: f64) -> DexelStock {
        let (tx, ty) = grid.tiles();
        let mut tiles = Vec::with_capacity(tx * ty);
        for tj in 0..ty {
            for ti in 0..tx {
                let i0 = ti * grid.tile;
                let j0 = tj * grid.tile;
                tiles.push(Tile::new(
                    i0,
                    j0,
                    grid.tile.min(grid.nx - i0),
                    grid.tile.min(grid.ny - j0),
                ));
            }
        }
        DexelStock {
            grid,
            tiles,
            z_min,
            z_max,
        }
    }

    fn fill(&mut self, column: impl Fn(DVec2) -> Vec<Span> + Sync) {
        let grid = self.grid;
        self.tiles.par_iter_mut().for_each(|t| {
            for j in t.j0..t.j0 + t.h {
                for i in t.i0..t.i0 + t.w {
                    let k = t.local(i, j);
                    let spans = column(grid.center(i, j));
                    t.set_spans(k, &spans);
                }
            }
        });
    }

    /// The tile holding cell (i, j) and the cell's local index.
    #[inline]
    pub fn locate(&self, i: usize, j: usize) -> (usize, usize) {
        let (tx, _) = self.grid.tiles();
        let t = (j / self.grid.tile) * tx + i / self.grid.tile;
        (t, self.tiles[t].local(i, j))
    }

    /// Intervals of cell (i, j).
    pub fn spans(&self, i: usize, j: usize) -> &[Span] {
        let (t, k) = self.locate(i, j);
        self.tiles[t].spans(k)
    }

    /// Top of the material at cell (i, j).
    pub fn top(&self, i: usize, j: usize) -> Option<f64> {
        let (t, k) = self.locate(i, j);
        self.tiles[t].top(k).map(|z| z as f64)
    }

    /// 1 + index of the move that last cut cell (i, j), 0 if none.
    pub fn last_cut(&self, i: usize, j: usize) -> u32 {
        let (t, k) = self.locate(i, j);
        self.tiles[t].last_cut(k)
    }

    /// The top heights of every cell, row by row (`None` where the column is empty).
    pub fn heights(&self) -> Vec<Option<f32>> {
        let g = self.grid;
        let mut out = vec![None; g.cells()];
        for t in &self.tiles {
            for j in t.j0..t.j0 + t.h {
                for i in t.i0..t.i0 + t.w {
                    out[j * g.nx + i] = t.top(t.local(i, j));
                }
            }
        }
        out
    }

    /// Volume of material (mm³).
    pub fn volume(&self) -> f64 {
        let a = self.grid.cell_area();
        self.tiles
            .iter()
            .map(|t| (0..t.w * t.h).map(|k| t.thickness(k)).sum::<f64>())
            .sum::<f64>()
            * a
    }

    /// Bytes held by the stock.
    pub fn memory_bytes(&self) -> usize {
        self.tiles.iter().map(Tile::memory_bytes).sum::<usize>() + std::mem::size_of::<DexelStock>()
    }

    /// Cells with more than one interval (undercuts).
    pub fn multi_cells(&self) -> usize {
        self.tiles.iter().map(|t| t.multi.len()).sum()
    }
}

/// Vertical rays through a closed mesh: the solid intervals of any XY column.
pub struct ColumnCaster<'a> {
    mesh: &'a Mesh,
    origin: DVec2,
    bucket: f64,
    nx: usize,
    ny: usize,
    /// CSR lists of triangle indices per bucket.
    offsets: Vec<u32>,
    items: Vec<u32>,
}

impl<'a> ColumnCaster<'a> {
    /// Indexes `mesh` in XY buckets of about `hint` mm or more.
    pub fn new(mesh: &'a Mesh, hint: f64) -> Self {
        let b = mesh.bounds();
        let size = b.size();
        let n = mesh.triangles.len().max(1) as f64;
        let bucket = ((size.x * size.y / n).sqrt() * 2.0)
            .max(hint)
            .max(1e-3)
            .max(size.x.max(size.y) / 2048.0);
        let nx = ((size.x / bucket).floor() as usize + 1).max(1);
        let ny = ((size.y / bucket).floor() as usize + 1).max(1);
        let origin = b.min.truncate();
        let range = |tri: [DVec3; 3]| {
            let lo = tri[0].min(tri[1]).min(tri[2]);
            let hi = tri[0].max(tri[1]).max(tri[2]);
            let c = |v: f64, o: f64, n: usize| {
                (((v - o) / bucket).floor().max(0.0) as usize).min(n - 1)
            };
            (
                c(lo.x, origin.x, nx),
                c(hi.x, origin.x, nx),
                c(lo.y, origin.y, ny),
                c(hi.y, origin.y, ny),
            )
        };
        let mut counts = vec![0u32; nx * ny + 1];
        for tri in mesh.triangle_corners() {
            if !tri.iter().all(|p| p.is_finite()) {
                continue;
            }
            let (x0, x1, y0, y1) = range(tri);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    counts[y * nx + x + 1] += 1;
                }
            }
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; *counts.last().unwrap_or(&0) as usize];
        for (ti, tri) in mesh.triangle_corners().enumerate() {
            if !tri.iter().all(|p| p.is_finite()) {
                continue;
            }
            let (x0, x1, y0, y1) = range(tri);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let slot = &mut fill[y * nx + x];
                    items[*slot as usize] = ti as u32;
                    *slot += 1;
                }
            }
        }
        ColumnCaster {
            mesh,
            origin,
            bucket,
            nx,
            ny,
            offsets: counts,
            items,
        }
    }

    /// The triangle indices whose XY bounds may hold `p`.
    pub fn candidates(&self, p: DVec2) -> &[u32] {
        let fx = ((p.x - self.origin.x) / self.bucket).floor();
        let fy = ((p.y - self.origin.y) / self.bucket).floor();
        if fx < 0.0 || fy < 0.0 || fx >= self.nx as f64 || fy >= self.ny as f64 {
            return &[];
        }
        let b = fy as usize * self.nx + fx as usize;
        &self.items[self.offsets[b] as usize..self.offsets[b + 1] as usize]
    }

    /// Walks the triangles within `limit` (XY) of `p` in square rings of buckets, nearest
    /// first. `visit` sees each triangle (possibly more than once) and returns the XY
    /// distance beyond which nothing more is wanted (negative: stop now); the walk ends
    /// when every bucket not yet visited lies beyond it, or none is left.
    pub fn visit_nearest(&self, p: DVec2, limit: f64, mut visit: impl FnMut(u32) -> f64) {
        let b = self.bucket;
        let index = |v: f64, o: f64, n: usize| (((v - o) / b).floor().max(0.0) as usize).min(n - 1);
        let (cx, cy) = (
            index(p.x, self.origin.x, self.nx),
            index(p.y, self.origin.y, self.ny),
        );
        let mut wanted = limit;
        for k in 0.. {
            let (x0, x1) = (cx.saturating_sub(k), (cx + k).min(self.nx - 1));
            let (y0, y1) = (cy.saturating_sub(k), (cy + k).min(self.ny - 1));
            for y in y0..=y1 {
                let whole_row = y.abs_diff(cy) == k;
                for x in x0..=x1 {
                    if !whole_row && x.abs_diff(cx) != k {
                        continue;
                    }
                    let bucket = y * self.nx + x;
                    for &t in &self.items
                        [self.offsets[bucket] as usize..self.offsets[bucket + 1] as usize]
                    {
                        wanted = visit(t);
                        if wanted < 0.0 {
                            return;
                        }
                    }
                }
            }
            // Every triangle not yet seen lies outside the block's sides that are not the
            // grid's own.
            let mut outside = f64::INFINITY;
            if x0 > 0 {
                outside = outside.min(p.x - (self.origin.x + x0 as f64 * b));
            }
            if x1 + 1 < self.nx {
                outside = outside.min(self.origin.x + (x1 + 1) as f64 * b - p.x);
            }
            if y0 > 0 {
                outside = outside.min(p.y - (self.origin.y + y0 as f64 * b));
            }
            if y1 + 1 < self.ny {
                outside = outside.min(self.origin.y + (y1 + 1) as f64 * b - p.y);
            }
            if outside == f64::INFINITY || outside >= wanted {
                return;
            }
        }
    }

    /// Z and upward-ness of every crossing of the vertical line through `p`, sorted by Z.
    pub fn crossings(&self, p: DVec2) -> Vec<(f64, bool)> {
        // A tiny irrational nudge keeps the ray off shared edges and vertices.
        let p = p + DVec2::new(1.234_567e-7, 2.345_678e-7) * self.bucket.max(1.0);
        let mut hits = Vec::new();
        for &t in self.candidates(p) {
            let [a, b, c] = self.mesh.corners(t as usize);
            let d = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
            if d.abs() < 1e-18 {
                continue; // vertical triangle
            }
            let w1 = ((p.x - a.x) * (c.y - a.y) - (c.x - a.x) * (p.y - a.y)) / d;
            let w2 = ((b.x - a.x) * (p.y - a.y) - (p.x - a.x) * (b.y - a.y)) / d;
            let w0 = 1.0 - w1 - w2;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let z = w0 * a.z + w1 * b.z + w2 * c.z;
            hits.push((z, d > 0.0)); // counter-clockwise seen from above: faces up
        }
        hits.sort_by(|x, y| x.0.total_cmp(&y.0));
        hits
    }

    /// Solid intervals of the column through `p`, lowest first.
    pub fn intervals(&self, p: DVec2) -> Vec<(f64, f64)> {
        let hits = self.crossings(p);
        let mut out: Vec<(f64, f64)> = Vec::new();
        let mut depth = 0i32;
        let mut start = 0.0;
        let mut consistent = true;
        for &(z, up) in &hits {
            let before = depth;
            depth += if up { -1 } else { 1 };
            if depth < 0 {
                consistent = false;
                break;
            }
            if before == 0 && depth > 0 {
                start = z;
            } else if before > 0 && depth == 0 && z > start {
                out.push((start, z));
            }
        }
        if !consistent || depth != 0 {
            // Inconsistent orientation: fall back to even-odd pairing.
            out = hits
                .chunks_exact(2)
                .filter(|c| c[1].0 > c[0].0)
                .map(|c| (c[0].0, c[1].0))
                .collect();
        }
        out
    }

    /// The mesh.
    pub fn mesh(&self) -> &Mesh {
        self.mesh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ranges as the library's floor and ceiling give them, for bounds inside,
    /// astride, beyond and far beyond a grid of 10 cells, infinite and NaN.
    #[test]
    fn axis_ranges_are_those_of_floor_and_ceil() {
        let by_library = |lo: f64, hi: f64| {
            let a = ((lo - 1.0) / 0.5 - 0.5).ceil().max(0.0);
            let b = (((hi - 1.0) / 0.5 - 0.5).floor() + 1.0).min(10.0);
            if a.is_nan() || b.is_nan() || a >= b {
                (0, 0)
            } else {
                (a as usize, b as usize)
            }
        };
        let xs = [
            f64::NEG_INFINITY,
            -1e300,
            -3.0,
            0.0,
            0.99,
            1.0,
            1.25,
            1.3,
            2.75,
            3.0,
            5.9,
            6.0,
            6.25,
            9.0,
            1e300,
            f64::INFINITY,
            f64::NAN,
        ];
        for lo in xs {
            for hi in xs {
                assert_eq!(
                    axis_range(1.0, 0.5, 10, lo, hi),
                    by_library(lo, hi),
                    "{lo} {hi}"
                );
            }
        }
    }
    use crate::geom::mesh::{box_mesh, sphere_mesh};

    #[test]
    fn remove_cases() {
        let mut t = Tile::new(0, 0, 1, 1);
        t.set_spans(0, &[Span { lo: 0.0, hi: 10.0 }]);
        assert_eq!(t.remove(0, 8.0, 20.0), 2.0);
        assert_eq!(t.remove(0, 3.0, 4.0), 1.0);
        assert_eq!(t.spans(0).len(), 2);
        assert_eq!(t.remove(0, -1.0, 1.0), 1.0);
        assert_eq!(t.thickness(0), 6.0);
        assert_eq!(t.remove(0, 0.0, 100.0), 6.0);
        assert!(t.spans(0).is_empty());
        assert_eq!(t.remove(0, 0.0, 100.0), 0.0);
    }

    #[test]
    fn box_and_cylinder_volumes() {
        let b = Aabb3::new(DVec3::ZERO, DVec3::new(10.0, 20.0, 5.0));
        let g = Grid::covering(&b, 0.5, 8);
        let ds = DexelStock::from_stock(&Stock::Box(b), g).unwrap();
        assert!((ds.volume() - 1000.0).abs() < 1e-6);
        let cyl = Stock::Cylinder {
            center: DVec2::new(0.0, 0.0),
            radius: 10.0,
            z_min: 0.0,
            z_max: 2.0,
        };
        let g = Grid::covering(&cyl.bounds(), 0.1, 64);
        let ds = DexelStock::from_stock(&cyl, g).unwrap();
        let v = std::f64::consts::PI * 200.0;
        assert!((ds.volume() - v).abs() / v < 0.005, "{}", ds.volume());
    }

    #[test]
    fn mesh_stock_matches_mesh_volume_and_undercuts() {
        let s = sphere_mesh(DVec3::new(5.0, 5.0, 5.0), 4.0, 48);
        let g = Grid::covering(&s.bounds(), 0.1, 32);
        let ds = DexelStock::from_stock(&Stock::Mesh(s.clone()), g).unwrap();
        assert!((ds.volume() - s.volume()).abs() / s.volume() < 0.01);
        // Two boxes stacked with a gap: two intervals per column.
        let mut m = box_mesh(DVec3::ZERO, DVec3::new(4.0, 4.0, 1.0));
        m.append(&box_mesh(
            DVec3::new(0.0, 0.0, 2.0),
            DVec3::new(4.0, 4.0, 3.0),
        ));
        let g = Grid::covering(&m.bounds(), 0.5, 8);
        let ds = DexelStock::from_stock(&Stock::Mesh(m), g).unwrap();
        assert_eq!(ds.multi_cells(), 64);
        assert!((ds.volume() - 32.0).abs() < 1e-6);
        assert_eq!(ds.spans(3, 3).len(), 2);
    }
}
