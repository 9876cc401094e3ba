//! Slicing a mesh with horizontal planes into regions.
//!
//! # The rule at a plane through vertices, edges and flat faces
//! A vertex exactly at the plane's height counts as **above** it (symbolic perturbation:
//! the plane is taken an infinitesimal distance below `z`). So a slice at `z` is the
//! section of the solid just below `z`: at a pocket floor it shows the material under the
//! floor (the floor is not a cut), at the top face of a block it shows the whole block,
//! at the bottom face it is empty. Every triangle then has either no crossing or exactly
//! one crossing segment, and on a closed, consistently oriented mesh the segments chain
//! into closed loops by shared edges alone (no floating-point matching). Crossing points
//! are computed from the edge's two vertices in index order, so both triangles sharing
//! an edge produce the bit-identical point.
//!
//! # Gaps
//! On a mesh that is not watertight, chains stay open. Their ends are joined greedily,
//! nearest first, when closer than [`SliceOptions::gap_tolerance`]; each join is counted
//! in [`SliceLevel::gaps_closed`] (with the largest in [`SliceLevel::max_gap`]), and chains
//! that cannot be closed are dropped and counted in [`SliceLevel::open_chains`].
//!
//! # Index and parallelism
//! [`SliceIndex`] buckets the triangles by their z-range once, so a level touches only
//! the triangles of one bucket; [`SliceIndex::slice_many`] runs the levels in parallel
//! (rayon), with progress and cancellation; results come back in input order and do not
//! depend on the number of threads.
//!
//! Loops come out as a [`Region`] (outers counter-clockwise, holes clockwise, oriented by
//! nesting, so an inside-out mesh slices the same), lines only, collinear points merged.

use super::region::{Contour, Region};
use super::{DVec2, Mesh};
use crate::progress::Progress;
use rayon::prelude::*;

/// Options of a slice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceOptions {
    /// Open chain ends closer than this (mm) are joined into loops.
    pub gap_tolerance: f64,
    /// Points closer than this (mm) merge, and points within it of the line through their
    /// neighbours are dropped.
    pub merge_tolerance: f64,
}

impl Default for SliceOptions {
    fn default() -> Self {
        SliceOptions {
            gap_tolerance: 0.01,
            merge_tolerance: 1e-7,
        }
    }
}

/// The section of a mesh at one height.
#[derive(Debug, Clone, PartialEq)]
pub struct SliceLevel {
    /// The height (mm).
    pub z: f64,
    /// The section.
    pub region: Region,
    /// Number of triangles the plane crossed.
    pub segments: usize,
    /// Number of gaps closed between open chain ends.
    pub gaps_closed: usize,
    /// Largest gap closed (mm), 0 when none.
    pub max_gap: f64,
    /// Open chains that could not be closed and were dropped.
    pub open_chains: usize,
}

/// Triangles bucketed by z-range for fast repeated slicing: buckets about as tall as the
/// median triangle, each triangle listed in every bucket its z-range touches, and
/// triangles spanning more than [`TALL_SPAN`] buckets (long walls) kept in one extra
/// list that every level scans, so the index stays O(triangles) in size.
#[derive(Debug, Clone)]
pub struct SliceIndex<'a> {
    mesh: &'a Mesh,
    z0: f64,
    dz: f64,
    /// `bucket_start[k]..bucket_start[k+1]` indexes `items` for bucket k.
    bucket_start: Vec<u32>,
    items: Vec<u32>,
    tall: Vec<u32>,
}

/// Triangles spanning more buckets than this go to the index's list of tall triangles.
pub const TALL_SPAN: usize = 8;

impl<'a> SliceIndex<'a> {
    /// Builds the index (O(triangles)).
    pub fn new(mesh: &'a Mesh) -> Self {
        let b = mesh.bounds();
        let (z0, z1) = if b.is_empty() {
            (0.0, 1.0)
        } else {
            (b.min.z, b.max.z)
        };
        let zr = |t: &[u32; 3]| {
            let z = [
                mesh.vertices[t[0] as usize].z,
                mesh.vertices[t[1] as usize].z,
                mesh.vertices[t[2] as usize].z,
            ];
            (z[0].min(z[1]).min(z[2]), z[0].max(z[1]).max(z[2]))
        };
        let ok: Vec<u32> = (0..mesh.triangles.len() as u32)
            .filter(|&i| valid(mesh, &mesh.triangles[i as usize]))
            .collect();
        // bucket height: the median z-extent of a sample of triangles
        let mut ext: Vec<f64> = ok
            .iter()
            .step_by((ok.len() / 4096).max(1))
            .map(|&i| {
                let (lo, hi) = zr(&mesh.triangles[i as usize]);
                hi - lo
            })
            .collect();
        let range = (z1 - z0).max(1e-12);
        let median = if ext.is_empty() {
            range
        } else {
            let m = ext.len() / 2;
            *ext.select_nth_unstable_by(m, |a, b| a.total_cmp(b)).1
        };
        let buckets = ((range / median.max(range / 4096.0)).ceil() as usize).clamp(1, 4096);
        let dz = range / buckets as f64;
        let bucket_of = |z: f64| (((z - z0) / dz).floor().max(0.0) as usize).min(buckets - 1);
        let mut count = vec![0u32; buckets + 1];
        let mut tall = Vec::new();
        for &i in &ok {
            let (lo, hi) = zr(&mesh.triangles[i as usize]);
            let (k0, k1) = (bucket_of(lo), bucket_of(hi));
            if k1 - k0 + 1 > TALL_SPAN {
                tall.push(i);
                continue;
            }
            for c in &mut count[k0..=k1] {
                *c += 1;
            }
        }
        let mut bucket_start = vec![0u32; buckets + 1];
        for k in 0..buckets {
            bucket_start[k + 1] = bucket_start[k] + count[k];
        }
        let mut fill = bucket_start.clone();
        let mut items = vec![0u32; bucket_start[buckets] as usize];
        for &i in &ok {
            let (lo, hi) = zr(&mesh.triangles[i as usize]);
            let (k0, k1) = (bucket_of(lo), bucket_of(hi));
            if k1 - k0 + 1 > TALL_SPAN {
                continue;
            }
            for k in k0..=k1 {
                items[fill[k] as usize] = i;
                fill[k] += 1;
            }
        }
        SliceIndex {
            mesh,
            z0,
            dz,
            bucket_start,
            items,
            tall,
        }
    }

    /// The mesh this index is built on.
    pub fn mesh(&self) -> &Mesh {
        self.mesh
    }

    /// Triangles that may cross height `z`.
    fn candidates(&self, z: f64) -> &[u32] {
        let buckets = self.bucket_start.len() - 1;
        let k = (z - self.z0) / self.dz;
        if k.is_nan() || k < 0.0 || k > buckets as f64 + 1.0 {
            return &[];
        }
        let k = (k.floor() as usize).min(buckets - 1);
        &self.items[self.bucket_start[k] as usize..self.bucket_start[k + 1] as usize]
    }

    /// The section at height `z`.
    pub fn slice(&self, z: f64, opts: &SliceOptions) -> SliceLevel {
        let segs = self.segments_at(z);
        let n = segs.len();
        let (loops, gaps_closed, max_gap, open_chains) = chain(segs, opts);
        let loops: Vec<Contour> = loops
            .into_iter()
            .map(|pts| Contour::from_points(pts).cleaned(opts.merge_tolerance))
            .filter(|c| c.len() >= 3)
            .collect();
        SliceLevel {
            z,
            region: Region::from_loops(loops),
            segments: n,
            gaps_closed,
            max_gap,
            open_chains,
        }
    }

    /// The sections at all `zs` in parallel, in input order; cancellable through
    /// `progress` (one step per level).
    pub fn slice_many(
        &self,
        zs: &[f64],
        opts: &SliceOptions,
        progress: &Progress,
    ) -> crate::Result<Vec<SliceLevel>> {
        progress.start(zs.len() as u64);
        let out: Vec<Option<SliceLevel>> = zs
            .par_iter()
            .map(|&z| {
                if progress.is_cancelled() {
                    return None;
                }
                let s = self.slice(z, opts);
                progress.advance(1);
                Some(s)
            })
            .collect();
        progress.check()?;
        Ok(out.into_iter().flatten().collect())
    }

    /// The oriented crossing segments at `z`: (start edge, end edge, start, end).
    fn segments_at(&self, h: f64) -> Vec<Seg> {
        let m = self.mesh;
        let mut out = Vec::new();
        for &ti in self.candidates(h).iter().chain(&self.tall) {
            let t = m.triangles[ti as usize];
            let p = [
                m.vertices[t[0] as usize],
                m.vertices[t[1] as usize],
                m.vertices[t[2] as usize],
            ];
            let above = [p[0].z >= h, p[1].z >= h, p[2].z >= h];
            if above[0] == above[1] && above[1] == above[2] {
                continue;
            }
            let mut up = None; // edge going below → above
            let mut down = None; // edge going above → below
            for k in 0..3 {
                let k1 = (k + 1) % 3;
                if above[k] != above[k1] {
                    let e = (t[k], t[k1]);
                    if above[k1] {
                        up = Some(e);
                    } else {
                        down = Some(e);
                    }
                }
            }
            let (Some(up), Some(down)) = (up, down) else {
                continue;
            };
            let (ks, ps) = crossing(m, down, h);
            let (ke, pe) = crossing(m, up, h);
            out.push(Seg {
                start: ks,
                end: ke,
                a: ps,
                b: pe,
            });
        }
        out
    }
}

/// Whether a triangle's indices are in range and distinct.
fn valid(m: &Mesh, t: &[u32; 3]) -> bool {
    let n = m.vertices.len() as u32;
    t[0] < n && t[1] < n && t[2] < n && t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
}

/// Key and point of the crossing of edge (a, b) with the plane at `h`, computed from the
/// vertices in index order so both triangles of the edge get the same bits.
fn crossing(m: &Mesh, (a, b): (u32, u32), h: f64) -> (u64, DVec2) {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    let (p, q) = (m.vertices[lo as usize], m.vertices[hi as usize]);
    // p and q are on opposite sides (one "below" z < h, one "above" z >= h)
    let pt = if p.z == h {
        p.truncate()
    } else if q.z == h {
        q.truncate()
    } else {
        let t = (h - p.z) / (q.z - p.z);
        p.truncate() + (q.truncate() - p.truncate()) * t
    };
    (((lo as u64) << 32) | hi as u64, pt)
}

#[derive(Debug, Clone, Copy)]
struct Seg {
    start: u64,
    end: u64,
    a: DVec2,
    b: DVec2,
}

/// Chains segments into loops by edge keys, then closes gaps between open chains.
/// Returns (loops, gaps closed, largest gap, open chains dropped).
fn chain(mut segs: Vec<Seg>, opts: &SliceOptions) -> (Vec<Vec<DVec2>>, usize, f64, usize) {
    segs.sort_unstable_by_key(|s| s.start);
    let n = segs.len();
    let find = |key: u64| -> Option<usize> {
        let i = segs.partition_point(|s| s.start < key);
        (i < n && segs[i].start == key).then_some(i)
    };
    // segments with a predecessor
    let mut has_pred = vec![false; n];
    for s in &segs {
        if let Some(j) = find(s.end) {
            has_pred[j] = true;
        }
    }
    let mut used = vec![false; n];
    let mut loops = Vec::new();
    let mut open: Vec<Vec<DVec2>> = Vec::new();
    let walk = |i0: usize, used: &mut Vec<bool>| -> (Vec<DVec2>, bool) {
        let mut pts = Vec::new();
        let mut i = i0;
        loop {
            used[i] = true;
            pts.push(segs[i].a);
            match find(segs[i].end) {
                Some(j) if j == i0 => return (pts, true),
                Some(j) if !used[j] => i = j,
                _ => {
                    pts.push(segs[i].b);
                    return (pts, false);
                }
            }
        }
    };
    // open chains first, from their heads, then the cycles
    for i in 0..n {
        if !has_pred[i] && !used[i] {
            let (pts, closed) = walk(i, &mut used);
            if closed {
                loops.push(pts)
            } else {
                open.push(pts)
            }
        }
    }
    for i in 0..n {
        if !used[i] {
            let (pts, closed) = walk(i, &mut used);
            if closed {
                loops.push(pts)
            } else {
                open.push(pts)
            }
        }
    }
    let (closed, gaps, max_gap, dropped) = close_gaps(open, opts.gap_tolerance);
    loops.extend(closed);
    (loops, gaps, max_gap, dropped)
}

/// Joins open chains end to start, nearest first, within `tol`.
fn close_gaps(mut open: Vec<Vec<DVec2>>, tol: f64) -> (Vec<Vec<DVec2>>, usize, f64, usize) {
    let mut loops = Vec::new();
    let mut gaps = 0;
    let mut max_gap: f64 = 0.0;
    loop {
        // the best join from the end of chain i to the start of chain j
        let mut best: Option<(f64, usize, usize)> = None;
        for (i, a) in open.iter().enumerate() {
            let end = a[a.len() - 1];
            for (j, b) in open.iter().enumerate() {
                let d = (b[0] - end).length();
                if d <= tol && best.is_none_or(|(bd, _, _)| d < bd) {
                    best = Some((d, i, j));
                }
            }
        }
        let Some((d, i, j)) = best else { break };
        gaps += 1;
        max_gap = max_gap.max(d);
        if i == j {
            let mut c = open.swap_remove(i);
            if d == 0.0 {
                c.pop();
            }
            loops.push(c);
        } else {
            let b = open[j].clone();
            let a = &mut open[i];
            if d == 0.0 {
                a.pop();
            }
            a.extend(b);
            open.swap_remove(j);
        }
    }
    let dropped = open.len();
    (loops, gaps, max_gap, dropped)
}

/// Slices `mesh` at each of `zs` (see the module docs for the rules), in parallel.
pub fn slice(mesh: &Mesh, zs: &[f64], opts: &SliceOptions) -> Vec<SliceLevel> {
    SliceIndex::new(mesh)
        .slice_many(zs, opts, &Progress::none())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::mesh::box_mesh;
    use crate::geom::DVec3;

    #[test]
    fn box_slices_including_faces() {
        let m = box_mesh(DVec3::ZERO, DVec3::new(4.0, 3.0, 2.0));
        let s = slice(&m, &[-1.0, 0.0, 1.0, 2.0, 3.0], &SliceOptions::default());
        let areas: Vec<f64> = s.iter().map(|l| l.region.area()).collect();
        assert_eq!(areas, vec![0.0, 0.0, 12.0, 12.0, 0.0]);
        assert_eq!(s[2].region.loops().len(), 1);
        assert_eq!(s[2].region.loops()[0].len(), 4);
        assert!((s[2].region.perimeter() - 14.0).abs() < 1e-12);
        assert_eq!(s[2].open_chains + s[2].gaps_closed, 0);
    }
}
