//! The 3D view's geometry as plain data: shaded triangles of the model and stock, line
//! vertices of the toolpath grouped by move kind and section, and a bounding-volume index
//! of the toolpath's segments for picking. Built on a worker thread once per change
//! ([`Part`]), never per frame, and uploaded to the GPU by `gui::gl`.

use super::view::{section_color, Camera, MoveRef, RAPID};
use crate::geom::{Aabb3, DVec3, Mesh};
use crate::toolpath::{sample_move, Move, Toolpath};
use egui::{Color32, Pos2, Rect};
use glam::Vec3;
use std::ops::Range;
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::sync::Arc;

/// A vertex of the line and point buffers (24 bytes, the layout `gui::gl` uploads).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineVertex {
    /// Work coordinates (mm).
    pub position: [f32; 3],
    /// Distance along the move from its start (mm): rapids are dashed by it.
    pub distance: f32,
    /// The move's index in the whole program (walk order): playback dims by it.
    pub ordinal: f32,
    /// Colour, RGBA.
    pub color: [u8; 4],
}

/// How a piece of the toolpath moves; each kind is one draw call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MoveKind {
    /// Cutting feed (lines, arcs, helices, shallow ramps).
    Feed,
    /// A feed going down steeper than 45°.
    Plunge,
    /// G0 and the rapid parts of drilling cycles, drawn dashed.
    Rapid,
}

impl MoveKind {
    /// All kinds, in the order of [`MoveKind::index`].
    pub const ALL: [MoveKind; 3] = [MoveKind::Feed, MoveKind::Plunge, MoveKind::Rapid];

    /// Position in [`MoveKind::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The kind of a straight piece from `a` to `b` reached by a rapid or not; `arc` for
    /// pieces of an arc, which never count as plunges.
    pub fn of_piece(a: DVec3, b: DVec3, rapid: bool, arc: bool) -> MoveKind {
        if rapid {
            return MoveKind::Rapid;
        }
        let d = b - a;
        if !arc && d.z < 0.0 && -d.z > d.truncate().length() {
            MoveKind::Plunge
        } else {
            MoveKind::Feed
        }
    }

    /// The colour of this kind of move in section `section`.
    pub fn color(self, section: usize) -> Color32 {
        match self {
            MoveKind::Feed => section_color(section),
            MoveKind::Plunge => blend(section_color(section), PLUNGE_TINT, 0.55),
            MoveKind::Rapid => RAPID.color,
        }
    }
}

/// Plunges take the section's colour mixed with this.
const PLUNGE_TINT: Color32 = Color32::from_rgb(255, 238, 88);

/// `a` moved towards `b` by `t` in [0, 1].
fn blend(a: Color32, b: Color32, t: f32) -> Color32 {
    let mix = |x: u8, y: u8| (x as f32 + (y as f32 - x as f32) * t).round() as u8;
    Color32::from_rgb(mix(a.r(), b.r()), mix(a.g(), b.g()), mix(a.b(), b.b()))
}

fn f32x3(p: DVec3) -> [f32; 3] {
    p.as_vec3().to_array()
}

/// Triangles ready to shade: shared vertex positions and three indices a triangle. The
/// shader finds each face's normal itself, so vertices stay shared.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ShadedMesh {
    pub positions: Vec<[f32; 3]>,
    pub indices: Vec<u32>,
    pub bounds: Aabb3,
}

impl ShadedMesh {
    /// The triangles of `mesh` (those with an index out of range are left out).
    pub fn new(mesh: &Mesh) -> ShadedMesh {
        let n = mesh.vertices.len() as u32;
        ShadedMesh {
            positions: mesh.vertices.iter().map(|&p| f32x3(p)).collect(),
            indices: mesh
                .triangles
                .iter()
                .filter(|t| t.iter().all(|&i| i < n))
                .flatten()
                .copied()
                .collect(),
            bounds: mesh.bounds(),
        }
    }
}

/// What stands for the stock in the view.
#[derive(Debug, Clone, PartialEq)]
pub enum StockShape {
    /// The blank as a box, drawn as its edges.
    Box(Aabb3),
    /// The stock as a mesh (the simulated stock at a playback moment), shaded.
    Mesh(Arc<Mesh>),
}

/// The stock's geometry for the GPU.
#[derive(Debug, Clone, PartialEq)]
pub enum StockGeometry {
    /// Line pairs of the box's twelve edges.
    Edges(Vec<LineVertex>),
    /// Shaded triangles.
    Shaded(ShadedMesh),
}

/// Colour of the stock box edges.
pub const STOCK_EDGE: Color32 = Color32::from_gray(120);

impl StockGeometry {
    /// The geometry of `shape`.
    pub fn new(shape: &StockShape) -> StockGeometry {
        match shape {
            StockShape::Box(b) => StockGeometry::Edges(
                super::view::box_edges(b)
                    .into_iter()
                    .flatten()
                    .map(|p| LineVertex {
                        position: f32x3(p),
                        color: STOCK_EDGE.to_array(),
                        ..Default::default()
                    })
                    .collect(),
            ),
            StockShape::Mesh(m) => StockGeometry::Shaded(ShadedMesh::new(m)),
        }
    }

    /// Bounds of the stock.
    pub fn bounds(&self) -> Aabb3 {
        match self {
            StockGeometry::Edges(v) => Aabb3::from_points(v.iter().map(|v| {
                DVec3::new(
                    v.position[0] as f64,
                    v.position[1] as f64,
                    v.position[2] as f64,
                )
            })),
            StockGeometry::Shaded(m) => m.bounds,
        }
    }
}

/// One straight piece of the toolpath as the tool tip travels it (arcs are several).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSegment {
    pub a: Vec3,
    pub b: Vec3,
    /// The move's index in walk order.
    pub ordinal: u32,
    pub kind: MoveKind,
}

/// The toolpath for the GPU and for picking.
#[derive(Debug, Clone, Default)]
pub struct PathGeometry {
    /// Line pairs (two vertices a segment) of every level, each level grouped by kind,
    /// then by section.
    pub vertices: Vec<LineVertex>,
    /// The full path first, then copies simplified to [`LEVEL_TOLERANCES`].
    pub levels: Vec<Level>,
    /// The ordinal of each section's first move, and the move count at the end.
    pub section_starts: Vec<u32>,
    /// Every segment in program order.
    pub segments: Vec<PathSegment>,
    /// `segments[move_segments[o]..move_segments[o + 1]]` belong to the move of ordinal `o`.
    pub move_segments: Vec<u32>,
    /// Index of `segments` for picking.
    pub index: SegmentIndex,
    pub bounds: Aabb3,
}

impl PathGeometry {
    /// Samples every move of `tp` (arcs and helices within `tolerance` mm), classifies each
    /// piece and builds the vertex groups and the pick index.
    pub fn new(tp: &Toolpath, tolerance: f64) -> PathGeometry {
        let sections = tp.sections.len();
        let mut groups: Vec<Vec<LineVertex>> = vec![Vec::new(); 3 * sections];
        let mut segments = Vec::with_capacity(tp.len());
        let mut move_segments = Vec::with_capacity(tp.len() + 1);
        let mut section_starts = Vec::with_capacity(sections + 1);
        let mut bounds = Aabb3::EMPTY;
        let mut samples = Vec::new();
        let mut ordinal = 0u32;
        for st in tp.walk(None) {
            if st.index == 0 {
                section_starts.push(ordinal);
            }
            move_segments.push(segments.len() as u32);
            samples.clear();
            sample_move(st.from, st.mv, tolerance, &mut samples);
            let arc = matches!(st.mv, Move::Arc { .. });
            let mut from = st.from;
            let mut distance = 0.0f64;
            for &(to, rapid) in &samples {
                let length = from.distance(to);
                if length > 0.0 {
                    let kind = MoveKind::of_piece(from, to, rapid, arc);
                    let color = kind.color(st.section).to_array();
                    let group = &mut groups[kind.index() * sections + st.section];
                    let ord = ordinal as f32;
                    group.push(LineVertex {
                        position: f32x3(from),
                        distance: distance as f32,
                        ordinal: ord,
                        color,
                    });
                    distance += length;
                    group.push(LineVertex {
                        position: f32x3(to),
                        distance: distance as f32,
                        ordinal: ord,
                        color,
                    });
                    segments.push(PathSegment {
                        a: from.as_vec3(),
                        b: to.as_vec3(),
                        ordinal,
                        kind,
                    });
                    bounds.grow(from);
                    bounds.grow(to);
                }
                from = to;
            }
            ordinal += 1;
        }
        // Sections without moves still get a start.
        while section_starts.len() < sections {
            section_starts.push(ordinal);
        }
        section_starts.push(ordinal);
        move_segments.push(segments.len() as u32);
        let mut vertices: Vec<LineVertex> =
            Vec::with_capacity(groups.iter().map(Vec::len).sum::<usize>() * 11 / 10);
        let mut levels: Vec<Level> = Vec::with_capacity(LEVEL_TOLERANCES.len() + 1);
        for tolerance in std::iter::once(0.0).chain(LEVEL_TOLERANCES) {
            let mut ranges: [Vec<Range<u32>>; 3] = Default::default();
            for (g, group) in groups.iter().enumerate() {
                let (kind, section) = (g / sections, g % sections);
                let start = vertices.len() as u32;
                if tolerance == 0.0 {
                    vertices.extend_from_slice(group);
                } else if kind == MoveKind::Rapid.index() {
                    // Rapids are few and dashed by their own length: always in full.
                    ranges[kind].push(levels[0].ranges[kind][section].clone());
                    continue;
                } else {
                    simplify_pairs(group, tolerance, &mut vertices);
                }
                ranges[kind].push(start..vertices.len() as u32);
            }
            levels.push(Level { tolerance, ranges });
        }
        let index = SegmentIndex::new(&segments);
        PathGeometry {
            vertices,
            levels,
            section_starts,
            segments,
            move_segments,
            index,
            bounds,
        }
    }

    /// Number of moves (of every kind, including those that do not move).
    pub fn move_count(&self) -> u32 {
        self.section_starts.last().copied().unwrap_or(0)
    }

    /// The move of walk-order `ordinal`.
    pub fn move_ref(&self, ordinal: u32) -> Option<MoveRef> {
        if ordinal >= self.move_count() {
            return None;
        }
        let section = self.section_starts.partition_point(|&s| s <= ordinal) - 1;
        Some(MoveRef {
            section,
            index: (ordinal - self.section_starts[section]) as usize,
        })
    }

    /// The walk-order ordinal of `m`, if the toolpath has it.
    pub fn ordinal(&self, m: MoveRef) -> Option<u32> {
        let start = *self.section_starts.get(m.section)?;
        let end = *self.section_starts.get(m.section + 1)?;
        let o = start as usize + m.index;
        (o < end as usize).then_some(o as u32)
    }

    /// The segments of the move of `ordinal` (empty for moves that do not move).
    pub fn segments_of(&self, ordinal: u32) -> &[PathSegment] {
        let o = ordinal as usize;
        match (self.move_segments.get(o), self.move_segments.get(o + 1)) {
            (Some(&a), Some(&b)) => &self.segments[a as usize..b as usize],
            _ => &[],
        }
    }

    /// The section of the move of `ordinal`.
    pub fn section_of(&self, ordinal: u32) -> usize {
        self.section_starts
            .partition_point(|&s| s <= ordinal)
            .saturating_sub(1)
    }

    /// The coarsest level whose simplification stays within `max_error` points on screen
    /// at `points_per_mm`.
    pub fn level_for(&self, points_per_mm: f64, max_error: f64) -> usize {
        self.levels
            .iter()
            .rposition(|l| l.tolerance * points_per_mm <= max_error)
            .unwrap_or(0)
    }

    /// The vertex ranges of `level` to draw for `kind`: the visible sections' groups, with
    /// adjacent ones merged (all sections visible is one range).
    pub fn draw_ranges(
        &self,
        kind: MoveKind,
        level: usize,
        visible: impl Fn(usize) -> bool,
    ) -> Vec<Range<u32>> {
        let mut out: Vec<Range<u32>> = Vec::new();
        let Some(level) = self.levels.get(level) else {
            return out;
        };
        for (section, r) in level.ranges[kind.index()].iter().enumerate() {
            if r.is_empty() || !visible(section) {
                continue;
            }
            match out.last_mut() {
                Some(last) if last.end == r.start => last.end = r.end,
                _ => out.push(r.clone()),
            }
        }
        out
    }

    /// The move whose segment passes nearest to screen point `at` in a view of `rect` by
    /// `camera`, within `radius` points, among the segments `eligible` accepts; ties go to
    /// the segment nearer the viewer.
    pub fn pick(
        &self,
        camera: &Camera,
        rect: Rect,
        at: Pos2,
        radius: f32,
        eligible: impl Fn(&PathSegment) -> bool,
    ) -> Option<u32> {
        let (origin, towards) = camera.ray(at, rect);
        let reach = radius as f64 / camera.scale;
        let mut best: Option<(f32, f64, u32)> = None;
        self.index.along_line(origin, towards, reach, |i| {
            let s = &self.segments[i as usize];
            if !eligible(s) {
                return;
            }
            let (a, b) = (s.a.as_dvec3(), s.b.as_dvec3());
            let (pa, pb) = (camera.project(a, rect), camera.project(b, rect));
            let (d, t) = distance_to_segment(at, pa, pb);
            if d > radius {
                return;
            }
            let depth = camera.to_view(a.lerp(b, t as f64)).z;
            let better = match best {
                None => true,
                Some((bd, bz, _)) => d < bd - 0.5 || (d <= bd + 0.5 && depth > bz),
            };
            if better {
                best = Some((d, depth, s.ordinal));
            }
        });
        best.map(|(_, _, o)| o)
    }
}

/// Chord tolerances (mm) of the simplified copies of the feeds and plunges, drawn when
/// the full path has many segments to a pixel.
pub const LEVEL_TOLERANCES: [f64; 7] = [0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.28];

/// One level of detail of the path.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Level {
    /// How far (mm) the simplified lines may leave the path; 0 for the full path.
    pub tolerance: f64,
    /// `ranges[kind.index()][section]`: that group's vertices in `PathGeometry::vertices`.
    pub ranges: [Vec<Range<u32>>; 3],
}

/// Appends `pairs` (line pairs in path order) simplified to `tolerance`: runs of pairs
/// that join end to start become polylines thinned by Douglas–Peucker. A simplified
/// line's ends keep the ordinals of the first and last moves it stands for.
fn simplify_pairs(pairs: &[LineVertex], tolerance: f64, out: &mut Vec<LineVertex>) {
    let n = pairs.len() / 2;
    let start_of = |k: usize| &pairs[2 * k];
    let end_of = |k: usize| &pairs[2 * k + 1];
    let mut keep = Vec::new();
    let mut stack = Vec::new();
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && start_of(j).position == end_of(j - 1).position {
            j += 1;
        }
        // Points 0..=j-i: the run's start, then the end of each of its segments.
        let point = |m: usize| {
            let v = if m == 0 {
                start_of(i)
            } else {
                end_of(i + m - 1)
            };
            Vec3::from_array(v.position)
        };
        let last = j - i;
        keep.clear();
        keep.resize(last + 1, false);
        keep[0] = true;
        keep[last] = true;
        stack.clear();
        stack.push((0, last));
        while let Some((a, b)) = stack.pop() {
            let (pa, pb) = (point(a), point(b));
            let mut worst = (0.0f32, a);
            for m in a + 1..b {
                let d = distance_to_line_segment(point(m), pa, pb);
                if d > worst.0 {
                    worst = (d, m);
                }
            }
            if worst.0 as f64 > tolerance {
                keep[worst.1] = true;
                stack.push((a, worst.1));
                stack.push((worst.1, b));
            }
        }
        let mut from = 0;
        for (to, &kept) in keep.iter().enumerate().skip(1) {
            if kept {
                out.push(LineVertex {
                    distance: 0.0,
                    ..*start_of(i + from)
                });
                out.push(LineVertex {
                    distance: 0.0,
                    ..*end_of(i + to - 1)
                });
                from = to;
            }
        }
        i = j;
    }
}

/// Distance from `p` to the segment `a`–`b` in space.
fn distance_to_line_segment(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t).distance(p)
}

/// Distance from `p` to the segment `a`–`b` on screen, and the parameter of the nearest point.
fn distance_to_segment(p: Pos2, a: Pos2, b: Pos2) -> (f32, f32) {
    let ab = b - a;
    let len2 = ab.length_sq();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((a + ab * t).distance(p), t)
}

/// A node of [`SegmentIndex`]: bounds and either two children or a run of segments.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first entry in `order`; inner: index of the first child (the second follows).
    first: u32,
    /// Leaf: number of segments; inner: 0.
    count: u32,
}

/// A bounding-volume hierarchy over segments, built once per toolpath, that finds the
/// segments passing near a line of sight without looking at the others.
#[derive(Debug, Clone, Default)]
pub struct SegmentIndex {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

/// Segments per leaf.
const LEAF_SIZE: usize = 8;

impl SegmentIndex {
    /// The index of `segments` (by position in the slice).
    pub fn new(segments: &[PathSegment]) -> SegmentIndex {
        let mut index = SegmentIndex {
            nodes: Vec::with_capacity(2 * segments.len() / LEAF_SIZE + 1),
            order: (0..segments.len() as u32).collect(),
        };
        if !segments.is_empty() {
            index.nodes.push(Node {
                min: Vec3::ZERO,
                max: Vec3::ZERO,
                first: 0,
                count: 0,
            });
            let centres: Vec<Vec3> = segments.iter().map(|s| (s.a + s.b) * 0.5).collect();
            index.build(0, 0, segments.len(), segments, &centres);
        }
        index
    }

    fn build(
        &mut self,
        node: usize,
        start: usize,
        end: usize,
        segments: &[PathSegment],
        centres: &[Vec3],
    ) {
        let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let (mut cmin, mut cmax) = (min, max);
        for &i in &self.order[start..end] {
            let s = &segments[i as usize];
            min = min.min(s.a).min(s.b);
            max = max.max(s.a).max(s.b);
            cmin = cmin.min(centres[i as usize]);
            cmax = cmax.max(centres[i as usize]);
        }
        self.nodes[node].min = min;
        self.nodes[node].max = max;
        if end - start <= LEAF_SIZE {
            self.nodes[node].first = start as u32;
            self.nodes[node].count = (end - start) as u32;
            return;
        }
        let extent = cmax - cmin;
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        let mid = (start + end) / 2;
        self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            centres[a as usize][axis].total_cmp(&centres[b as usize][axis])
        });
        let first = self.nodes.len();
        let blank = self.nodes[node];
        self.nodes.push(blank);
        self.nodes.push(blank);
        self.nodes[node].first = first as u32;
        self.nodes[node].count = 0;
        self.build(first, start, mid, segments, centres);
        self.build(first + 1, mid, end, segments, centres);
    }

    /// Calls `visit` with every segment whose box comes within `reach` of the infinite line
    /// through `origin` along `direction` (and possibly a few more).
    pub fn along_line(
        &self,
        origin: DVec3,
        direction: DVec3,
        reach: f64,
        mut visit: impl FnMut(u32),
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n];
            if !line_meets_box(origin, direction, node.min, node.max, reach) {
                continue;
            }
            if node.count > 0 {
                let run = node.first as usize..(node.first + node.count) as usize;
                for &i in &self.order[run] {
                    visit(i);
                }
            } else {
                stack.push(node.first as usize);
                stack.push(node.first as usize + 1);
            }
        }
    }
}

/// True when the infinite line through `o` along `d` meets the box grown by `reach`.
fn line_meets_box(o: DVec3, d: DVec3, min: Vec3, max: Vec3, reach: f64) -> bool {
    let lo = min.as_dvec3() - DVec3::splat(reach);
    let hi = max.as_dvec3() + DVec3::splat(reach);
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return false;
            }
        } else {
            let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// A marked point: a gouge, a leftover, a rapid collision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    pub position: DVec3,
    pub color: Color32,
}

/// The point vertices of `markers`.
pub fn marker_vertices(markers: &[Marker]) -> Vec<LineVertex> {
    markers
        .iter()
        .map(|m| LineVertex {
            position: f32x3(m.position),
            color: m.color.to_array(),
            ..Default::default()
        })
        .collect()
}

/// Colour of the selected move.
pub const SELECTED: Color32 = Color32::from_rgb(255, 255, 255);

/// Line pairs drawing the selected move of `ordinal` on top of everything.
pub fn highlight_vertices(path: &PathGeometry, ordinal: u32) -> Vec<LineVertex> {
    let mut out = Vec::new();
    for s in path.segments_of(ordinal) {
        for p in [s.a, s.b] {
            out.push(LineVertex {
                position: p.to_array(),
                color: SELECTED.to_array(),
                ..Default::default()
            });
        }
    }
    out
}

/// A closed cylinder of radius 1 from z = 0 to z = 1 about the Z axis: the cutter glyph,
/// scaled and placed by a model matrix.
pub fn unit_cylinder(sides: usize) -> ShadedMesh {
    let sides = sides.max(3);
    let rim = |k: usize| {
        let a = std::f64::consts::TAU * k as f64 / sides as f64;
        DVec3::new(a.cos(), a.sin(), 0.0)
    };
    let mut tris: Vec<[DVec3; 3]> = Vec::with_capacity(sides * 4);
    let up = DVec3::Z;
    for k in 0..sides {
        let (p, q) = (rim(k), rim(k + 1));
        tris.push([p, q, q + up]);
        tris.push([p, q + up, p + up]);
        tris.push([DVec3::ZERO, q, p]);
        tris.push([up, p + up, q + up]);
    }
    let vertices = tris.iter().flatten().copied().collect::<Vec<_>>();
    let triangles = (0..tris.len() as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    ShadedMesh::new(&Mesh::new(vertices, triangles))
}

/// One piece of the scene rebuilt on a worker thread when its input changes.
///
/// `revision` counts the input's changes; a result is taken only if it was built from the
/// current revision, so a slow build of an older input never replaces a newer one.
pub struct Part<T> {
    revision: u64,
    built: Option<Arc<T>>,
    built_revision: u64,
    job: Option<BuildJob<T>>,
    pending: Option<(u64, Receiver<Option<T>>)>,
}

type BuildJob<T> = Box<dyn FnOnce() -> Option<T> + Send>;

impl<T> Default for Part<T> {
    fn default() -> Self {
        Part {
            revision: 0,
            built: None,
            built_revision: 0,
            job: None,
            pending: None,
        }
    }
}

impl<T: Send + Sync + 'static> Part<T> {
    /// Marks the input changed: `build` makes the new result (`None`: nothing to draw).
    pub fn change(&mut self, build: impl FnOnce() -> Option<T> + Send + 'static) {
        self.revision += 1;
        self.job = Some(Box::new(build));
    }

    /// Collects a finished build and starts the next one if the input changed; true when
    /// a new result was taken.
    pub fn update(&mut self) -> bool {
        let mut taken = false;
        if let Some((revision, rx)) = &self.pending {
            match rx.try_recv() {
                Ok(result) => {
                    if *revision == self.revision {
                        self.built = result.map(Arc::new);
                        self.built_revision = *revision;
                        taken = true;
                    }
                    self.pending = None;
                }
                Err(TryRecvError::Empty) => {}
                Err(TryRecvError::Disconnected) => self.pending = None,
            }
        }
        if self.pending.is_none() {
            if let Some(job) = self.job.take() {
                let (tx, rx) = channel();
                std::thread::spawn(move || {
                    let _ = tx.send(job());
                });
                self.pending = Some((self.revision, rx));
            }
        }
        taken
    }

    /// True while the current input is not yet built.
    pub fn building(&self) -> bool {
        self.built_revision != self.revision
    }

    /// The result for the current input (or the last one while a new one is built), with
    /// the revision it was built from: the GPU side re-uploads when that changes.
    pub fn get(&self) -> Option<(u64, &Arc<T>)> {
        self.built.as_ref().map(|b| (self.built_revision, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toolpath::{ArcDir, ArcGeometry, Plane, Section};
    use egui::Vec2;

    fn square_path() -> Toolpath {
        let mut s = Section::new("square");
        s.rapid(DVec3::new(0.0, 0.0, 5.0));
        s.linear(DVec3::new(0.0, 0.0, -1.0), 100.0);
        for p in [[40.0, 0.0], [40.0, 30.0], [0.0, 30.0], [0.0, 0.0]] {
            s.linear(DVec3::new(p[0], p[1], -1.0), 500.0);
        }
        s.rapid(DVec3::new(0.0, 0.0, 5.0));
        let mut t = Section::new("circle");
        t.rapid(DVec3::new(10.0, 0.0, 5.0));
        t.linear(DVec3::new(10.0, 0.0, -2.0), 100.0);
        t.push(Move::Arc {
            to: DVec3::new(10.0, 0.0, -2.0),
            center: DVec3::ZERO,
            plane: Plane::XY,
            dir: ArcDir::Ccw,
            extra_turns: 0,
            feed: 300.0,
        });
        Toolpath {
            name: "t".into(),
            sections: vec![s, t],
        }
    }

    fn count(path: &PathGeometry, kind: MoveKind) -> u32 {
        path.levels[0].ranges[kind.index()]
            .iter()
            .map(|r| r.len() as u32)
            .sum()
    }

    #[test]
    fn vertices_are_grouped_by_kind_and_section_with_their_colours() {
        let tp = square_path();
        let path = PathGeometry::new(&tp, 0.01);
        // The first rapid starts where it ends (no length); the second goes up 6 mm; the
        // circle section's rapid comes from the square's end.
        assert_eq!(count(&path, MoveKind::Rapid), 2 * 2);
        assert_eq!(count(&path, MoveKind::Plunge), 2 * 2);
        let arc_chords = ArcGeometry::new(
            DVec3::new(10.0, 0.0, -2.0),
            DVec3::new(10.0, 0.0, -2.0),
            DVec3::ZERO,
            Plane::XY,
            ArcDir::Ccw,
            0,
        )
        .segments_for(0.01) as u32;
        assert_eq!(count(&path, MoveKind::Feed), 2 * (4 + arc_chords));
        assert_eq!(path.segments.len() as u32, 2 + 2 + 4 + arc_chords);
        // The full level comes first; the simplified ones follow in the same buffer.
        let full_end = path.levels[0].ranges[2].last().unwrap().end;
        assert_eq!(full_end, 2 * (2 + 2 + 4 + arc_chords));
        assert!(path.vertices.len() as u32 > full_end);
        for (kind, level) in MoveKind::ALL
            .into_iter()
            .flat_map(|k| path.levels.iter().map(move |l| (k, l)))
        {
            for (section, r) in level.ranges[kind.index()].iter().enumerate() {
                for v in &path.vertices[r.start as usize..r.end as usize] {
                    assert_eq!(
                        v.color,
                        kind.color(section).to_array(),
                        "{kind:?} {section}"
                    );
                }
            }
        }
        assert_ne!(
            MoveKind::Plunge.color(0),
            MoveKind::Feed.color(0),
            "plunges stand out from feeds"
        );
        assert_eq!(path.move_count(), 10);
        assert_eq!(path.section_starts, vec![0, 7, 10]);
    }

    #[test]
    fn rapids_carry_the_distance_along_the_move_for_dashing() {
        let mut s = Section::new("r");
        s.rapid(DVec3::new(0.0, 0.0, 0.0));
        s.rapid(DVec3::new(30.0, 40.0, 0.0));
        s.rapid(DVec3::new(30.0, 40.0, 10.0));
        let tp = Toolpath {
            name: "t".into(),
            sections: vec![s],
        };
        let path = PathGeometry::new(&tp, 0.01);
        let r = path.levels[0].ranges[MoveKind::Rapid.index()][0].clone();
        let d: Vec<(f32, f32)> = path.vertices[r.start as usize..r.end as usize]
            .iter()
            .map(|v| (v.distance, v.ordinal))
            .collect();
        // Each move starts its dashes afresh at 0.
        assert_eq!(d, vec![(0.0, 1.0), (50.0, 1.0), (0.0, 2.0), (10.0, 2.0)]);
    }

    #[test]
    fn arcs_and_helices_are_sampled_within_the_tolerance() {
        let mut s = Section::new("helix");
        s.rapid(DVec3::new(20.0, 0.0, 0.0));
        s.push(Move::Arc {
            to: DVec3::new(20.0, 0.0, -6.0),
            center: DVec3::ZERO,
            plane: Plane::XY,
            dir: ArcDir::Cw,
            extra_turns: 2,
            feed: 300.0,
        });
        let tp = Toolpath {
            name: "t".into(),
            sections: vec![s],
        };
        let tolerance = 0.005;
        let path = PathGeometry::new(&tp, tolerance);
        let segs = path.segments_of(1);
        assert!(segs.len() > 100);
        for s in segs {
            // Every chord's ends are on the helix and its middle within the tolerance.
            for p in [s.a, s.b] {
                assert!((p.truncate().length() - 20.0).abs() < 1e-4);
            }
            let mid = ((s.a + s.b) * 0.5).truncate().length();
            assert!(
                20.0 - mid <= tolerance as f32 + 1e-4,
                "sagitta {}",
                20.0 - mid
            );
        }
        assert!((segs[0].a.z - 0.0).abs() < 1e-6 && (segs.last().unwrap().b.z + 6.0).abs() < 1e-5);
        assert!(segs.iter().all(|s| s.kind == MoveKind::Feed));
    }

    #[test]
    fn move_refs_and_ordinals_convert_both_ways() {
        let path = PathGeometry::new(&square_path(), 0.01);
        assert_eq!(
            path.move_ref(0),
            Some(MoveRef {
                section: 0,
                index: 0
            })
        );
        assert_eq!(
            path.move_ref(8),
            Some(MoveRef {
                section: 1,
                index: 1
            })
        );
        assert_eq!(path.move_ref(10), None);
        for o in 0..10 {
            assert_eq!(path.ordinal(path.move_ref(o).unwrap()), Some(o));
        }
        assert_eq!(
            path.ordinal(MoveRef {
                section: 0,
                index: 7
            }),
            None
        );
        assert_eq!(
            path.ordinal(MoveRef {
                section: 2,
                index: 0
            }),
            None
        );
    }

    #[test]
    fn hidden_sections_leave_their_ranges_out() {
        let path = PathGeometry::new(&square_path(), 0.01);
        let all = path.draw_ranges(MoveKind::Feed, 0, |_| true);
        assert_eq!(all.len(), 1, "one draw call when everything shows");
        let second = path.draw_ranges(MoveKind::Feed, 0, |s| s == 1);
        assert_eq!(
            second,
            vec![path.levels[0].ranges[MoveKind::Feed.index()][1].clone()]
        );
        assert!(path.draw_ranges(MoveKind::Feed, 0, |_| false).is_empty());
    }

    fn view() -> (Camera, Rect) {
        let cam = Camera {
            scale: 5.0,
            target: DVec3::new(20.0, 15.0, 0.0),
            ..Camera::top()
        };
        (
            cam,
            Rect::from_min_size(Pos2::ZERO, Vec2::new(400.0, 300.0)),
        )
    }

    #[test]
    fn a_click_on_a_segment_picks_its_move_and_far_away_picks_nothing() {
        let path = PathGeometry::new(&square_path(), 0.01);
        let (cam, rect) = view();
        // The middle of the square's second side (40,0)→(40,30) is move 3 of section 0.
        let at = cam.project(DVec3::new(40.0, 15.0, -1.0), rect) + Vec2::new(2.0, 0.0);
        let o = path.pick(&cam, rect, at, 4.0, |_| true).expect("picked");
        assert_eq!(
            path.move_ref(o),
            Some(MoveRef {
                section: 0,
                index: 3
            })
        );
        let far = cam.project(DVec3::new(20.0, 15.0, 0.0), rect);
        assert_eq!(path.pick(&cam, rect, far, 4.0, |_| true), None);
        // Leaving that section out finds nothing there either.
        assert_eq!(
            path.pick(&cam, rect, at, 4.0, |s| path.section_of(s.ordinal) != 0),
            None
        );
    }

    #[test]
    fn where_moves_cross_on_screen_the_one_nearer_the_viewer_wins() {
        let path = PathGeometry::new(&square_path(), 0.01);
        let (cam, rect) = view();
        let at = cam.project(DVec3::new(0.0, 30.0, 0.0), rect);
        // (0,30) is a corner: moves 4 and 5 meet there at the same depth, either is right.
        let o = path.pick(&cam, rect, at, 3.0, |_| true).unwrap();
        assert!(matches!(o, 4 | 5), "{o}");
        let side = Camera {
            pitch: std::f64::consts::FRAC_PI_2,
            ..cam
        };
        // From the front, the square's near side (y = 0) hides the far one (y = 30).
        let at = side.project(DVec3::new(20.0, 0.0, -1.0), rect);
        let o = path
            .pick(&side, rect, at, 3.0, |s| s.kind == MoveKind::Feed)
            .unwrap();
        assert_eq!(
            path.move_ref(o),
            Some(MoveRef {
                section: 0,
                index: 2
            })
        );
    }

    /// A raster of `rows` × `per_row` feed moves over a wave, with rapids between rows.
    pub(crate) fn wave_raster(rows: usize, per_row: usize) -> Toolpath {
        let z = |x: f64, y: f64| -2.0 + (x / 7.0).sin() * (y / 9.0).cos();
        let mut s = Section::new("raster");
        s.moves.reserve(rows * (per_row + 3));
        for row in 0..rows {
            let y = row as f64 * 0.2;
            s.rapid(DVec3::new(0.0, y, 5.0));
            for k in 0..per_row {
                let x = k as f64 * 0.2;
                s.linear(DVec3::new(x, y, z(x, y)), 2000.0);
            }
            s.rapid(DVec3::new((per_row - 1) as f64 * 0.2, y, 5.0));
        }
        Toolpath {
            name: "wave".into(),
            sections: vec![s],
        }
    }

    #[test]
    fn picking_among_half_a_million_moves_finds_the_one_under_the_cursor() {
        let tp = wave_raster(500, 1000);
        let path = PathGeometry::new(&tp, 0.01);
        assert!(path.segments.len() > 500_000);
        let cam = Camera {
            scale: 8.0,
            target: DVec3::new(100.0, 50.0, 0.0),
            ..Camera::top()
        };
        let rect = Rect::from_min_size(Pos2::ZERO, Vec2::new(1600.0, 900.0));
        // Row 250 (y = 50), the feed ending at k = 400 (x = 80) is move 2 + 400 of that row.
        let target = MoveRef {
            section: 0,
            index: 250 * 1002 + 1 + 400,
        };
        let seg = path.segments_of(path.ordinal(target).unwrap())[0];
        let mid = ((seg.a + seg.b) * 0.5).as_dvec3();
        let at = cam.project(mid, rect);
        let started = std::time::Instant::now();
        let mut picked = None;
        for _ in 0..100 {
            picked = path.pick(&cam, rect, at, 3.0, |s| s.kind != MoveKind::Rapid);
        }
        let per_pick = started.elapsed() / 100;
        assert_eq!(picked.and_then(|o| path.move_ref(o)), Some(target));
        assert!(
            per_pick < std::time::Duration::from_millis(20),
            "a pick took {per_pick:?}"
        );
    }

    #[test]
    fn simplified_levels_stay_within_their_tolerance_and_keep_ordinals() {
        let tp = wave_raster(12, 300);
        let path = PathGeometry::new(&tp, 0.01);
        let full = &path.levels[0].ranges[MoveKind::Feed.index()][0];
        for level in &path.levels[1..] {
            let r = level.ranges[MoveKind::Feed.index()][0].clone();
            let lines = &path.vertices[r.start as usize..r.end as usize];
            assert!(lines.len() < full.len() / 4, "{} lines", lines.len());
            let pieces: Vec<(Vec3, Vec3, f32, f32)> = lines
                .chunks(2)
                .map(|p| {
                    (
                        Vec3::from_array(p[0].position),
                        Vec3::from_array(p[1].position),
                        p[0].ordinal,
                        p[1].ordinal,
                    )
                })
                .collect();
            for s in path.segments.iter().filter(|s| s.kind == MoveKind::Feed) {
                // Some simplified line standing for this move passes within the tolerance.
                let o = s.ordinal as f32;
                let near = pieces
                    .iter()
                    .filter(|p| p.2 <= o && o <= p.3)
                    .map(|p| distance_to_line_segment(s.b, p.0, p.1))
                    .fold(f32::INFINITY, f32::min);
                assert!(
                    near <= level.tolerance as f32 + 1e-5,
                    "{near} > {}",
                    level.tolerance
                );
            }
        }
        // The coarsest level that errs by at most a point: 0.08 mm at 10 points per mm.
        assert_eq!(path.levels[path.level_for(10.0, 1.0)].tolerance, 0.08);
        assert_eq!(path.levels[path.level_for(5.0, 1.0)].tolerance, 0.16);
        assert_eq!(path.level_for(1000.0, 1.0), 0, "close up, the full path");
    }

    #[test]
    fn shaded_meshes_share_vertices_and_drop_bad_triangles() {
        let m = crate::geom::mesh::box_mesh(DVec3::ZERO, DVec3::new(2.0, 3.0, 4.0));
        let s = ShadedMesh::new(&m);
        assert_eq!((s.positions.len(), s.indices.len()), (8, 36));
        let bad = Mesh::new(m.vertices.clone(), vec![[0, 1, 2], [0, 1, 99]]);
        assert_eq!(ShadedMesh::new(&bad).indices, vec![0, 1, 2]);
        let c = unit_cylinder(16);
        assert_eq!(c.indices.len(), 16 * 4 * 3);
        assert!((c.bounds.max.z - 1.0).abs() < 1e-12 && (c.bounds.max.x - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_part_takes_only_the_build_of_its_latest_input() {
        let mut part: Part<u32> = Part::default();
        part.change(|| {
            std::thread::sleep(std::time::Duration::from_millis(50));
            Some(1)
        });
        part.update();
        part.change(|| Some(2));
        let started = std::time::Instant::now();
        while part.building() {
            part.update();
            assert!(started.elapsed().as_secs() < 10, "the part never finished");
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        assert_eq!(part.get().map(|(_, v)| **v), Some(2));
        assert!(!part.update(), "nothing more to take");
    }
}
