//! The mesh validity report, in the spirit of a B-rep check: watertightness, non-manifold
//! and boundary edges, orientation, degenerate and duplicate triangles, shells, Euler
//! characteristic and genus.

use super::mesh::Mesh;
use super::radix;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};

/// What [`report`] finds in a mesh. `warnings` says in words what is wrong, if anything.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshReport {
    pub triangles: usize,
    pub vertices: usize,
    /// `[[xmin,ymin,zmin],[xmax,ymax,zmax]]`.
    pub bbox: [[f64; 3]; 2],
    pub volume_mm3: f64,
    pub area_mm2: f64,
    /// Every edge shared by exactly two triangles with opposite directions.
    pub watertight: bool,
    pub edges: usize,
    /// Edges of only one triangle.
    pub boundary_edges: usize,
    /// Closed chains of boundary edges (holes in the surface).
    pub boundary_loops: usize,
    /// Edges of three or more triangles.
    pub non_manifold_edges: usize,
    /// Edges whose two triangles run the same way along them (flipped neighbours).
    pub inconsistent_edges: usize,
    pub degenerate_triangles: usize,
    pub duplicate_triangles: usize,
    /// Edge-connected pieces.
    pub shells: usize,
    /// V − E + F over the whole mesh.
    pub euler_characteristic: i64,
    /// Sum of the genera of the closed shells ((2 − χ) / 2 each).
    pub genus: i64,
    /// Per shell: triangles, Euler characteristic, genus (None for an open shell).
    pub shell_details: Vec<ShellReport>,
    pub warnings: Vec<String>,
}

/// One edge-connected piece of a mesh.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShellReport {
    pub triangles: usize,
    pub euler_characteristic: i64,
    pub closed: bool,
    pub genus: Option<i64>,
    pub volume_mm3: f64,
}

struct UnionFind(Vec<u32>);

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind((0..n as u32).collect())
    }
    fn find(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            let p = self.0[i as usize];
            self.0[i as usize] = self.0[p as usize];
            i = p;
        }
        i
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// What an undirected edge of a mesh is, by the triangles along it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EdgeKind {
    /// Two triangles running opposite ways along it.
    Manifold,
    /// One triangle.
    Boundary,
    /// Two triangles running the same way.
    Inconsistent,
    /// Three or more triangles.
    NonManifold,
}

/// Triangles whose three indices differ: those the topology is made of.
fn distinct_indices(mesh: &Mesh) -> Vec<bool> {
    mesh.triangles
        .par_iter()
        .map(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect()
}

/// Whether a mesh is closed, without the rest of the report: what a CAM operation warns
/// about. The same figures as [`report`]'s `watertight` and `boundary_edges`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Closure {
    pub watertight: bool,
    pub boundary_edges: usize,
}

/// The [`Closure`] of `mesh`: its edges sorted and classified in parallel (no shells,
/// genus, volume or duplicates).
pub fn closure(mesh: &Mesh) -> Closure {
    let valid = distinct_indices(mesh);
    let edges = Edges::sorted(mesh, &valid, true);
    // A chunk at a time, each taking the edges that start in it (running past its end).
    let n = edges.len();
    let (boundary, other) = (0..n.div_ceil(radix::CHUNK))
        .into_par_iter()
        .map(|c| {
            let end = ((c + 1) * radix::CHUNK).min(n);
            let mut i = c * radix::CHUNK;
            if i > 0 {
                let before = edges.get(i - 1).0;
                while i < end && edges.get(i).0 == before {
                    i += 1;
                }
            }
            let mut counts = (0usize, 0usize);
            while i < end {
                let j = edges.end(i);
                match edges.kind(i, j) {
                    EdgeKind::Manifold => {}
                    EdgeKind::Boundary => counts.0 += 1,
                    EdgeKind::Inconsistent | EdgeKind::NonManifold => counts.1 += 1,
                }
                i = j;
            }
            counts
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    Closure {
        watertight: boundary == 0 && other == 0 && !mesh.triangles.is_empty(),
        boundary_edges: boundary,
    }
}

/// Bits that hold any number below `n`.
fn bits_below(n: usize) -> u32 {
    u64::BITS - (n.max(1) as u64 - 1).leading_zeros()
}

/// The valid triangles' corners, each triangle's indices sorted ascending.
fn sorted_corners<'a>(
    mesh: &'a Mesh,
    valid: &'a [bool],
) -> impl ParallelIterator<Item = [u32; 3]> + 'a {
    mesh.triangles
        .par_iter()
        .zip(valid)
        .filter(|(_, &v)| v)
        .map(|(t, _)| {
            let mut s = *t;
            s.sort_unstable();
            s
        })
}

/// Valid triangles with the same three vertices as another, counted once per repeat: the
/// sorted index triples sorted, equal neighbours counted. The triples are radix-sorted
/// packed in a 64-bit value when the vertex indices fit (up to 2²¹ vertices).
fn duplicate_count(mesh: &Mesh, valid: &[bool], pack: bool) -> usize {
    let vb = bits_below(mesh.vertices.len());
    if pack && 3 * vb <= 64 {
        let packed: Vec<AtomicU64> = sorted_corners(mesh, valid)
            .map(|s| {
                let v = ((s[0] as u64) << vb | s[1] as u64) << vb | s[2] as u64;
                AtomicU64::new(v)
            })
            .collect();
        let sorted = radix::sorted_by_bits(packed, 0, 3 * vb);
        return sorted
            .par_windows(2)
            .filter(|w| w[0].load(Ordering::Relaxed) == w[1].load(Ordering::Relaxed))
            .count();
    }
    let mut sorted: Vec<[u32; 3]> = sorted_corners(mesh, valid).collect();
    sorted.par_sort_unstable();
    sorted.par_windows(2).filter(|w| w[0] == w[1]).count()
}

/// The directed edges of the valid triangles as (undirected key `min << 32 | max`,
/// triangle, forward?), sorted by key and triangle (a valid triangle has each edge once,
/// so the order is total).
enum Edges {
    /// Packed as `min, max, triangle, forward` in `vb`, `vb`, `tb` and 1 bits and
    /// radix-sorted on the key's bits (the edges are made in triangle order, and the sort
    /// is stable), when that fits in 64 bits.
    Packed {
        values: Vec<AtomicU64>,
        vb: u32,
        tb: u32,
    },
    /// Otherwise, sorted by comparison.
    Tuples(Vec<(u64, u32, bool)>),
}

impl Edges {
    /// The sorted edges, `pack`ed when they fit.
    fn sorted(mesh: &Mesh, valid: &[bool], pack: bool) -> Edges {
        let directed = || {
            mesh.triangles
                .par_iter()
                .zip(valid)
                .enumerate()
                .filter(|(_, (_, &v))| v)
                .flat_map_iter(|(i, (t, _))| {
                    (0..3).map(move |k| {
                        let (a, b) = (t[k], t[(k + 1) % 3]);
                        (a.min(b), a.max(b), i as u32, a < b)
                    })
                })
        };
        let vb = bits_below(mesh.vertices.len());
        let tb = bits_below(mesh.triangles.len());
        if pack && 2 * vb + tb < 64 {
            let values: Vec<AtomicU64> = directed()
                .map(|(a, b, t, forward)| {
                    let key = (a as u64) << vb | b as u64;
                    AtomicU64::new((key << tb | t as u64) << 1 | forward as u64)
                })
                .collect();
            let values = radix::sorted_by_bits(values, tb + 1, 2 * vb + tb + 1);
            return Edges::Packed { values, vb, tb };
        }
        let mut edges: Vec<(u64, u32, bool)> = directed()
            .map(|(a, b, t, forward)| (((a as u64) << 32) | b as u64, t, forward))
            .collect();
        edges.par_sort_unstable_by_key(|e| (e.0, e.1));
        Edges::Tuples(edges)
    }

    /// What the edge held at `i..j` (one undirected edge's directed copies) is.
    fn kind(&self, i: usize, j: usize) -> EdgeKind {
        match j - i {
            1 => EdgeKind::Boundary,
            2 if self.get(i).2 == self.get(i + 1).2 => EdgeKind::Inconsistent,
            2 => EdgeKind::Manifold,
            _ => EdgeKind::NonManifold,
        }
    }

    /// The end of the edge that starts at `i`.
    fn end(&self, i: usize) -> usize {
        let key = self.get(i).0;
        (i + 1..self.len())
            .find(|&j| self.get(j).0 != key)
            .unwrap_or(self.len())
    }

    fn len(&self) -> usize {
        match self {
            Edges::Packed { values, .. } => values.len(),
            Edges::Tuples(e) => e.len(),
        }
    }

    /// Edge `i` in order: (key `min << 32 | max`, triangle, forward?).
    #[inline]
    fn get(&self, i: usize) -> (u64, u32, bool) {
        match self {
            Edges::Packed { values, vb, tb } => {
                let v = values[i].load(Ordering::Relaxed);
                let t = (v >> 1) & ((1u64 << tb) - 1);
                let key = v >> (tb + 1);
                let (a, b) = (key >> vb, key & ((1u64 << vb) - 1));
                (a << 32 | b, t as u32, v & 1 == 1)
            }
            Edges::Tuples(e) => e[i],
        }
    }
}

/// Analyses `mesh`. Triangles with a repeated vertex index are counted as degenerate and
/// left out of the topology; zero-area triangles with distinct indices are counted as
/// degenerate but kept (they still join their neighbours).
pub fn report(mesh: &Mesh) -> MeshReport {
    let nt = mesh.triangles.len();
    let bounds = mesh.bounds();
    let diag = bounds.size().length().max(1e-9);
    let area_eps = 1e-14 * diag * diag;

    // Triangles with a repeated index are left out; zero-area ones are only counted.
    let kinds: Vec<(bool, bool)> = (0..nt)
        .into_par_iter()
        .map(|i| {
            let t = mesh.triangles[i];
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                (false, true)
            } else {
                let [a, b, c] = mesh.corners(i);
                (true, (b - a).cross(c - a).length() * 0.5 <= area_eps)
            }
        })
        .collect();
    let degenerate = kinds.par_iter().filter(|k| k.1).count();
    let valid: Vec<bool> = kinds.into_par_iter().map(|k| k.0).collect();

    let duplicates = duplicate_count(mesh, &valid, true);

    let edges = Edges::sorted(mesh, &valid, true);
    let mut tri_sets = UnionFind::new(nt);
    let mut vert_sets = UnionFind::new(mesh.vertices.len());
    let mut boundary = 0;
    let mut non_manifold = 0;
    let mut inconsistent = 0;
    let mut unique_edges = 0;
    let mut edge_owner: Vec<u32> = Vec::new(); // a triangle of each unique edge
    let mut boundary_vertices: Vec<u32> = Vec::new();
    let mut i = 0;
    while i < edges.len() {
        let first = edges.get(i);
        let mut j = i + 1;
        while j < edges.len() && edges.get(j).0 == first.0 {
            j += 1;
        }
        unique_edges += 1;
        edge_owner.push(first.1);
        for k in i + 1..j {
            tri_sets.union(first.1, edges.get(k).1);
        }
        match edges.kind(i, j) {
            EdgeKind::Boundary => {
                boundary += 1;
                let (a, b) = ((first.0 >> 32) as u32, first.0 as u32);
                vert_sets.union(a, b);
                boundary_vertices.push(a);
            }
            EdgeKind::Inconsistent => inconsistent += 1,
            EdgeKind::NonManifold => non_manifold += 1,
            EdgeKind::Manifold => {}
        }
        i = j;
    }
    drop(edges);
    let mut loop_roots: Vec<u32> = boundary_vertices
        .iter()
        .map(|&v| vert_sets.find(v))
        .collect();
    loop_roots.sort_unstable();
    loop_roots.dedup();

    // Shells: count V, E, F per edge-connected component.
    let mut shell_of_tri = vec![u32::MAX; nt];
    let mut shell_ids: Vec<u32> = Vec::new();
    for t in 0..nt {
        if valid[t] {
            let r = tri_sets.find(t as u32);
            shell_of_tri[t] = r;
            shell_ids.push(r);
        }
    }
    shell_ids.sort_unstable();
    shell_ids.dedup();
    let index_of = |r: u32| shell_ids.binary_search(&r).unwrap();
    let ns = shell_ids.len();
    let mut f = vec![0i64; ns];
    let mut e = vec![0i64; ns];
    let mut v = vec![0i64; ns];
    let mut open = vec![false; ns];
    let mut vol = vec![0.0f64; ns];
    let o = bounds.center();
    for t in 0..nt {
        if valid[t] {
            let s = index_of(shell_of_tri[t]);
            f[s] += 1;
            let [a, b, c] = mesh.corners(t);
            vol[s] += (a - o).dot((b - o).cross(c - o)) / 6.0;
        }
    }
    for &t in &edge_owner {
        e[index_of(shell_of_tri[t as usize])] += 1;
    }
    let mut vertex_shell = vec![u32::MAX; mesh.vertices.len()];
    for t in 0..nt {
        if valid[t] {
            for &vi in &mesh.triangles[t] {
                vertex_shell[vi as usize] = shell_of_tri[t];
            }
        }
    }
    for &s in &vertex_shell {
        if s != u32::MAX {
            v[index_of(s)] += 1;
        }
    }
    for &bv in &boundary_vertices {
        if vertex_shell[bv as usize] != u32::MAX {
            open[index_of(vertex_shell[bv as usize])] = true;
        }
    }
    let used_vertices = vertex_shell.iter().filter(|&&s| s != u32::MAX).count();
    let mut shell_details = Vec::with_capacity(ns);
    let mut genus = 0;
    for s in 0..ns {
        let chi = v[s] - e[s] + f[s];
        let closed = !open[s];
        let g = if closed { Some((2 - chi) / 2) } else { None };
        if let Some(g) = g {
            genus += g;
        }
        shell_details.push(ShellReport {
            triangles: f[s] as usize,
            euler_characteristic: chi,
            closed,
            genus: g,
            volume_mm3: vol[s],
        });
    }
    let chi = used_vertices as i64 - unique_edges as i64 + f.iter().sum::<i64>();
    let watertight = boundary == 0 && non_manifold == 0 && inconsistent == 0 && nt > 0;

    let volume = mesh.volume();
    let mut warnings = Vec::new();
    if nt == 0 {
        warnings.push("the mesh has no triangles".to_string());
    }
    if boundary > 0 {
        warnings.push(format!(
            "the mesh is open: {boundary} boundary edges in {} loops; slices may not close",
            loop_roots.len()
        ));
    }
    if non_manifold > 0 {
        warnings.push(format!(
            "{non_manifold} edges are shared by more than two triangles (non-manifold)"
        ));
    }
    if inconsistent > 0 {
        warnings.push(format!(
            "{inconsistent} edges join triangles of opposite orientation (flipped normals)"
        ));
    }
    if degenerate > 0 {
        warnings.push(format!("{degenerate} triangles are degenerate (zero area)"));
    }
    if duplicates > 0 {
        warnings.push(format!("{duplicates} triangles are duplicates of others"));
    }
    if watertight && volume < 0.0 {
        warnings.push("the volume is negative: the triangles face inwards".to_string());
    }
    if mesh.vertices.len() > used_vertices {
        warnings.push(format!(
            "{} vertices are not used by any triangle",
            mesh.vertices.len() - used_vertices
        ));
    }

    MeshReport {
        triangles: nt,
        vertices: mesh.vertices.len(),
        bbox: bounds.to_array(),
        volume_mm3: volume,
        area_mm2: mesh.area(),
        watertight,
        edges: unique_edges,
        boundary_edges: boundary,
        boundary_loops: loop_roots.len(),
        non_manifold_edges: non_manifold,
        inconsistent_edges: inconsistent,
        degenerate_triangles: degenerate,
        duplicate_triangles: duplicates,
        shells: ns,
        euler_characteristic: chi,
        genus,
        shell_details,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::mesh::sphere_mesh;
    use crate::geom::DVec3;

    #[test]
    fn packed_sorts_give_the_comparison_sorts() {
        // A sphere with two triangles repeated (one three times, one flipped), a fin on
        // an existing edge (non-manifold) and a degenerate triangle left out.
        let mut m = sphere_mesh(DVec3::ZERO, 3.0, 40);
        let (t0, t5) = (m.triangles[0], m.triangles[5]);
        m.triangles.push(t0);
        m.triangles.push(t0);
        m.triangles.push([t5[0], t5[2], t5[1]]);
        m.vertices.push(DVec3::new(0.0, 0.0, 9.0));
        let apex = (m.vertices.len() - 1) as u32;
        m.triangles.push([t0[0], t0[1], apex]);
        m.triangles.push([t0[0], t0[0], apex]);
        let valid = distinct_indices(&m);
        assert_eq!(duplicate_count(&m, &valid, true), 3);
        assert_eq!(duplicate_count(&m, &valid, false), 3);
        let (packed, tuples) = (
            Edges::sorted(&m, &valid, true),
            Edges::sorted(&m, &valid, false),
        );
        assert!(matches!(packed, Edges::Packed { .. }));
        assert!(matches!(tuples, Edges::Tuples(_)));
        assert_eq!(packed.len(), 3 * (m.triangles.len() - 1));
        let all = |e: &Edges| (0..e.len()).map(|i| e.get(i)).collect::<Vec<_>>();
        assert_eq!(all(&packed), all(&tuples));
    }

    #[test]
    fn closure_is_the_reports_watertightness_and_open_edges() {
        let closed = sphere_mesh(DVec3::ZERO, 3.0, 24);
        let mut open = closed.clone();
        open.triangles.truncate(open.triangles.len() - 3);
        let mut flipped = closed.clone();
        flipped.triangles[7].swap(1, 2);
        let mut fin = closed.clone();
        fin.vertices.push(DVec3::new(0.0, 0.0, 9.0));
        let t = fin.triangles[0];
        fin.triangles
            .push([t[0], t[1], (fin.vertices.len() - 1) as u32]);
        let mut degenerate = closed.clone();
        degenerate.triangles.push([0, 0, 1]);
        let empty = Mesh::default();
        // Edges over several chunks, holes and flips scattered across them.
        let mut big = sphere_mesh(DVec3::ZERO, 3.0, 300);
        assert!(3 * big.triangles.len() > 2 * radix::CHUNK);
        for t in (0..big.triangles.len()).step_by(997) {
            big.triangles[t].swap(0, 1);
        }
        big.triangles.retain(|t| t[0] % 1009 != 5);
        for (k, m) in [closed, open, flipped, fin, degenerate, empty, big]
            .iter()
            .enumerate()
        {
            let r = report(m);
            let c = closure(m);
            assert_eq!(
                (c.watertight, c.boundary_edges),
                (r.watertight, r.boundary_edges),
                "{k}"
            );
            assert_eq!(c.watertight, k == 0 || k == 4, "{k}");
            assert!(k != 6 || c.boundary_edges > 100, "{c:?}");
        }
    }
}
