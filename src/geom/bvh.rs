//! A bounding-volume hierarchy over a mesh's triangles, for queries from above: which
//! triangles lie under a disk (a cutter seen along Z), and how high can they reach.
//!
//! Triangles are ordered by size class, then along a Morton (Z-order) curve of their XY box
//! centres, and split at the middle of each range, so the tree's shape depends only on the
//! mesh. A triangle whose XY box is many times wider than a leaf of the mesh's density
//! would have (a fan across a flat bottom, a long sliver of a CAD face) is put in a class
//! of its own size: mixed into the leaves of small triangles, it would widen every box
//! above it to its own, and a query would have to open all of them. Nodes hold the
//! XY box and the Z range of their triangles in `f32`, rounded outwards, so a node's box
//! always contains its triangles and pruning on it is exact. The build runs in parallel
//! (rayon) and gives the same tree for any number of threads.
//!
//! Memory: 32 bytes per node plus 4 per triangle; with leaves of up to [`LEAF_SIZE`]
//! triangles that is about 20 bytes per triangle, less than the mesh itself.

use super::{radix, DVec2, DVec3, Mesh};
use rayon::prelude::*;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Most triangles in a leaf.
pub const LEAF_SIZE: usize = 4;

/// Below this many triangles a subtree is built on the current thread.
const PARALLEL_CUTOFF: usize = 8192;

/// The bounds of a node as a query sees them (exact outward roundings of the `f32` store).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeBounds {
    pub min: DVec2,
    pub max: DVec2,
    pub zmin: f64,
    pub zmax: f64,
}

impl NodeBounds {
    /// Distance in XY from `p` to the box (0 inside).
    #[inline]
    pub fn distance_xy(&self, p: DVec2) -> f64 {
        self.distance2_xy(p).sqrt()
    }

    /// The square of [`NodeBounds::distance_xy`] (its root is that distance, bit for bit).
    #[inline]
    pub fn distance2_xy(&self, p: DVec2) -> f64 {
        let dx = (self.min.x - p.x).max(p.x - self.max.x).max(0.0);
        let dy = (self.min.y - p.y).max(p.y - self.max.y).max(0.0);
        dx * dx + dy * dy
    }
}

#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
struct Node {
    min: [f32; 2],
    max: [f32; 2],
    zmin: f32,
    zmax: f32,
    /// Leaf: offset of the first triangle in `order`. Inner: index of the right child
    /// (the left child follows its parent).
    first: u32,
    /// Triangles in a leaf; 0 for an inner node.
    count: u32,
}

impl Node {
    /// The inner node over children `l` and `r` (the right one at index `right`): the
    /// `f32` union of their bounds. Rounding outwards is monotone (`f32_down(min(a, b))` =
    /// `min(f32_down(a), f32_down(b))`, the same for `f32_up` and `max`), so this is the
    /// rounding of the union of the children's exact boxes, bit for bit, without
    /// carrying the `f64` boxes up the tree.
    #[inline]
    fn parent(l: &Node, r: &Node, right: u32) -> Node {
        Node {
            min: [l.min[0].min(r.min[0]), l.min[1].min(r.min[1])],
            max: [l.max[0].max(r.max[0]), l.max[1].max(r.max[1])],
            zmin: l.zmin.min(r.zmin),
            zmax: l.zmax.max(r.zmax),
            first: right,
            count: 0,
        }
    }

    #[inline]
    fn bounds(&self) -> NodeBounds {
        NodeBounds {
            min: DVec2::new(self.min[0] as f64, self.min[1] as f64),
            max: DVec2::new(self.max[0] as f64, self.max[1] as f64),
            zmin: self.zmin as f64,
            zmax: self.zmax as f64,
        }
    }
}

/// What a traversal does at each node and triangle.
pub trait Visitor {
    /// `None` to skip the node and everything under it, or a priority: among the children
    /// of a node, the one with the higher priority is visited first.
    fn node(&mut self, bounds: &NodeBounds) -> Option<f64>;
    /// Called for each triangle in a visited leaf; return `true` to stop the traversal.
    fn triangle(&mut self, index: u32) -> bool;
    /// Asked when a node that [`Visitor::node`] gave `priority` is taken from the queue,
    /// after the triangles visited since may have raised the bar: `false` skips it. For
    /// [`Bvh::traverse_best_first`] the priority must be an upper bound of what the
    /// subtree can give and this test monotone in it (a node not worth it means no
    /// lower priority is). Yes by default.
    #[inline]
    fn still_worth(&mut self, _priority: f64) -> bool {
        true
    }
}

/// A node waiting in a best-first traversal: its priority rounded up to `f32` in the high
/// half, in an order-preserving form, and the complement of its index in the low half, so
/// comparing keys compares priorities, equal ones the node earlier in the tree first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Queued(u64);

impl Queued {
    #[inline]
    fn new(priority: f64, node: u32) -> Queued {
        let bits = f32_up(priority).to_bits();
        let ordered = if bits >> 31 == 1 {
            !bits
        } else {
            bits | 1 << 31
        };
        Queued((ordered as u64) << 32 | (u32::MAX - node) as u64)
    }
    /// The priority (rounded up: never below the one given).
    #[inline]
    fn priority(self) -> f64 {
        let ordered = (self.0 >> 32) as u32;
        let bits = if ordered >> 31 == 1 {
            ordered & !(1 << 31)
        } else {
            !ordered
        };
        f32::from_bits(bits) as f64
    }
    #[inline]
    fn node(self) -> u32 {
        u32::MAX - self.0 as u32
    }
}

/// What opening a node gives a walk.
enum Opened {
    /// A leaf, its triangles visited; `stopped` when the visitor ended the walk.
    Leaf { stopped: bool },
    /// An inner node's children and their priorities (`None`: not worth opening).
    Inner([(u32, Option<f64>); 2]),
}

/// The reusable queue of [`Bvh::traverse_best_first`] (so a loop of queries allocates
/// once).
#[derive(Debug, Clone, Default)]
pub struct TraversalQueue(std::collections::BinaryHeap<Queued>);

/// The triangle index of a mesh (see the module documentation).
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

/// The `f32` one step below `f` (towards −∞) for `f` finite or +∞: a positive value's
/// bits one down, a negative one's one up, either zero's the least negative subnormal;
/// anything for −∞ or NaN, which the callers never take. Branch-free: the build rounds
/// six bounds a leaf, and which way each goes is a coin toss.
#[inline]
fn step_down(f: f32) -> f32 {
    let bits = match f.to_bits() {
        0 => 0x8000_0000,
        b => b,
    };
    // +1 with the sign bit set, −1 without.
    f32::from_bits(bits.wrapping_add(((bits >> 31) << 1).wrapping_sub(1)))
}

/// The `f32` one step above `f` (towards +∞) for `f` finite or −∞; anything for +∞ or
/// NaN, which the callers never take. Negation is exact (a sign flip), so this is
/// [`step_down`] mirrored.
#[inline]
fn step_up(f: f32) -> f32 {
    -step_down(-f)
}

/// Largest `f32` not above `x` (NaN for NaN).
#[inline]
fn f32_down(x: f64) -> f32 {
    let f = x as f32;
    std::hint::select_unpredictable((f as f64) > x, step_down(f), f)
}

/// Smallest `f32` not below `x` (NaN for NaN).
#[inline]
fn f32_up(x: f64) -> f32 {
    let f = x as f32;
    std::hint::select_unpredictable((f as f64) < x, step_up(f), f)
}

/// Spreads the low 16 bits of `v` to the even bits.
#[inline]
fn spread(v: u32) -> u32 {
    let mut x = v & 0xffff;
    x = (x | (x << 8)) & 0x00ff_00ff;
    x = (x | (x << 4)) & 0x0f0f_0f0f;
    x = (x | (x << 2)) & 0x3333_3333;
    x = (x | (x << 1)) & 0x5555_5555;
    x
}

/// Number of nodes of a subtree over `n` triangles. Halving keeps at most two sizes
/// (m and m + 1) at each depth, so the tree is counted a level at a time.
fn node_count(n: usize) -> usize {
    // (size, how many ranges of it) for the two sizes of the current depth.
    let mut level = [(n, 1usize), (n + 1, 0usize)];
    let mut total = 0;
    while level[0].1 + level[1].1 > 0 {
        let mut next = [(level[0].0 / 2, 0usize), (level[0].0 / 2 + 1, 0usize)];
        for (size, count) in level {
            if count == 0 {
                continue;
            }
            total += count;
            if size > LEAF_SIZE {
                for half in [size / 2, size - size / 2] {
                    let k = usize::from(half != next[0].0);
                    debug_assert_eq!(next[k].0, half);
                    next[k].1 += count;
                }
            }
        }
        level = next;
    }
    total
}

/// The node counts of the ranges a tree over `n` triangles is split into, by depth: all
/// ranges at depth `d` hold `m` or `m + 1` triangles (`m` = ⌊n / 2^d⌋), so the build looks
/// a subtree's size up instead of counting it at every node.
struct SubtreeSizes(Vec<(usize, [usize; 2])>);

impl SubtreeSizes {
    fn new(n: usize) -> Self {
        let mut sizes = vec![n];
        while *sizes.last().unwrap() >= LEAF_SIZE {
            sizes.push(sizes.last().unwrap() / 2);
        }
        let mut levels = vec![(0, [0, 0]); sizes.len()];
        for d in (0..sizes.len()).rev() {
            let m = sizes[d];
            let count = |size: usize| {
                if size <= LEAF_SIZE {
                    1
                } else {
                    let below = |s: usize| levels[d + 1].1[s - levels[d + 1].0];
                    1 + below(size / 2) + below(size - size / 2)
                }
            };
            levels[d] = (m, [count(m), count(m + 1)]);
        }
        SubtreeSizes(levels)
    }

    /// Nodes of a subtree over `size` triangles at depth `depth`.
    #[inline]
    fn nodes(&self, depth: usize, size: usize) -> usize {
        let (m, counts) = self.0[depth];
        counts[size - m]
    }
}

/// Per-triangle box used while building: xy min/max, z min/max.
#[derive(Clone, Copy)]
struct TriBox {
    min: [f64; 3],
    max: [f64; 3],
}

impl TriBox {
    const EMPTY: TriBox = TriBox {
        min: [f64::INFINITY; 3],
        max: [f64::NEG_INFINITY; 3],
    };
    fn union(&self, o: &TriBox) -> TriBox {
        let mut b = *self;
        for a in 0..3 {
            b.min[a] = b.min[a].min(o.min[a]);
            b.max[a] = b.max[a].max(o.max[a]);
        }
        b
    }
    fn node(&self, first: u32, count: u32) -> Node {
        Node {
            min: [f32_down(self.min[0]), f32_down(self.min[1])],
            max: [f32_up(self.max[0]), f32_up(self.max[1])],
            zmin: f32_down(self.min[2]),
            zmax: f32_up(self.max[2]),
            first,
            count,
        }
    }
}

fn tri_box(c: [DVec3; 3]) -> TriBox {
    let mn = c[0].min(c[1]).min(c[2]);
    let mx = c[0].max(c[1]).max(c[2]);
    TriBox {
        min: mn.to_array(),
        max: mx.to_array(),
    }
}

/// Builds the subtree over `order[..]` (whose global offset is `offset`) into `nodes`
/// (exactly `node_count(order.len())` long, the subtree root at `nodes[0]`, whose global
/// index is `base`), writing every one of them. Returns the subtree's root; a leaf's box
/// comes from its corners, an inner node's from its children's ([`Node::parent`]).
fn build_range(
    mesh: &Mesh,
    sizes: &SubtreeSizes,
    depth: usize,
    order: &[u32],
    offset: usize,
    nodes: &mut [MaybeUninit<Node>],
    base: usize,
) -> Node {
    let n = order.len();
    debug_assert_eq!(nodes.len(), sizes.nodes(depth, n));
    if n <= LEAF_SIZE {
        let b = order.iter().fold(TriBox::EMPTY, |acc, &t| {
            acc.union(&tri_box(mesh.corners(t as usize)))
        });
        return *nodes[0].write(b.node(offset as u32, n as u32));
    }
    let half = n / 2;
    let left_count = sizes.nodes(depth + 1, half);
    let (root, rest) = nodes.split_at_mut(1);
    let (left_nodes, right_nodes) = rest.split_at_mut(left_count);
    let (lo, hi) = order.split_at(half);
    let right_index = base + 1 + left_count;
    let left = |nodes: &mut [MaybeUninit<Node>]| {
        build_range(mesh, sizes, depth + 1, lo, offset, nodes, base + 1)
    };
    let right = |nodes: &mut [MaybeUninit<Node>]| {
        build_range(
            mesh,
            sizes,
            depth + 1,
            hi,
            offset + half,
            nodes,
            right_index,
        )
    };
    let (l, r) = if n >= PARALLEL_CUTOFF {
        rayon::join(|| left(left_nodes), || right(right_nodes))
    } else {
        (left(left_nodes), right(right_nodes))
    };
    *root[0].write(Node::parent(&l, &r, right_index as u32))
}

/// Classes of triangle size: 0 for the triangles that fit the mesh's leaves, then one class
/// per doubling of the width beyond [`LARGE_WIDTH`] leaves.
const SIZE_CLASSES: u8 = 16;

/// A triangle is large when its XY box is wider than this many leaf widths.
const LARGE_WIDTH: f64 = 8.0;

/// The size class of a triangle whose XY box spans the fractions `fx`, `fy` of the mesh's
/// XY box, in a mesh of `n` triangles: 0 when the box is at most [`LARGE_WIDTH`] times the
/// side of a square holding [`LEAF_SIZE`] triangles at the mesh's mean density
/// (√(LEAF_SIZE / n) of the mesh's box), else 1 + ⌊log₂(width / that)⌋, at most
/// `SIZE_CLASSES − 1`. It depends only on the triangle and `n`, not on thread count.
#[cfg(test)]
fn size_class(fx: f64, fy: f64, n: usize) -> u8 {
    size_class_beyond(fx, fy, large_limit(n))
}

/// The width (a fraction of the mesh's box) beyond which a triangle of a mesh of `n` is
/// large: [`LARGE_WIDTH`] times √(LEAF_SIZE / n).
fn large_limit(n: usize) -> f64 {
    LARGE_WIDTH * (LEAF_SIZE as f64 / n.max(1) as f64).sqrt()
}

/// [`size_class`] with its limit, [`large_limit`], worked out once for all triangles.
#[inline]
fn size_class_beyond(fx: f64, fy: f64, limit: f64) -> u8 {
    let ratio = fx.max(fy) / limit;
    if ratio.is_nan() || ratio <= 1.0 {
        return 0;
    }
    (1.0 + ratio.log2().floor()).min((SIZE_CLASSES - 1) as f64) as u8
}

/// Triangles of each size class in `classes`, counted in parallel.
fn class_totals(classes: &[u8]) -> [usize; SIZE_CLASSES as usize] {
    let add = |mut a: [usize; SIZE_CLASSES as usize], b: [usize; SIZE_CLASSES as usize]| {
        for (x, y) in a.iter_mut().zip(b) {
            *x += y;
        }
        a
    };
    classes
        .par_chunks(radix::CHUNK)
        .map(|chunk| {
            let mut totals = [0usize; SIZE_CLASSES as usize];
            for &c in chunk {
                totals[c as usize] += 1;
            }
            totals
        })
        .reduce(|| [0; SIZE_CLASSES as usize], add)
}

/// The triangle order of `(key << 32) | index` values, given with indices ascending: by
/// the size class of their index, then by key, ties by index. The class split comes first
/// (a stable counting pass), then each class's range is radix-sorted on the key, 11 bits
/// a pass, and the indices are read from whichever buffer each range ended in (no copy
/// back). Every pass runs in parallel and the result is the same for any number of
/// threads.
fn order_by_class_then_key(values: Vec<AtomicU64>, classes: Vec<u8>) -> Vec<u32> {
    let mut a = values;
    let mut b = radix::zeros(a.len());
    let class = |v: u64| classes[v as u32 as usize] as usize;
    // The classes' ranges, in order after the split (none when all are of one class).
    let totals = class_totals(&classes);
    if !totals.contains(&a.len()) && radix::counting_pass(&a, &b, SIZE_CLASSES as usize, class) {
        std::mem::swap(&mut a, &mut b);
    }
    drop(classes);
    let mut order = super::bulk::with_capacity(a.len());
    let mut start = 0;
    for total in totals {
        let range = start..start + total;
        start += total;
        let sorted = if total >= 2 && radix::sort_bits(&a[range.clone()], &b[range.clone()], 32, 64)
        {
            &b
        } else {
            &a
        };
        order.par_extend(
            sorted[range]
                .par_iter()
                .map(|k| k.load(Ordering::Relaxed) as u32),
        );
    }
    order
}

/// An XY box: min x, min y, max x, max y.
type XyBox = [f64; 4];

/// The XY box of `mesh`'s vertices (those of no triangle too).
fn vertex_xy_box(mesh: &Mesh) -> XyBox {
    let empty = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let join = |a: XyBox, b: XyBox| {
        [
            a[0].min(b[0]),
            a[1].min(b[1]),
            a[2].max(b[2]),
            a[3].max(b[3]),
        ]
    };
    mesh.vertices
        .par_iter()
        .fold(|| empty, |a, p| join(a, [p.x, p.y, p.x, p.y]))
        .reduce(|| empty, join)
}

/// The XY box of the union of `mesh`'s triangle boxes.
fn triangle_xy_box(mesh: &Mesh) -> XyBox {
    let all = (0..mesh.triangles.len())
        .into_par_iter()
        .fold(
            || TriBox::EMPTY,
            |acc, i| acc.union(&tri_box(mesh.corners(i))),
        )
        .reduce(|| TriBox::EMPTY, |a, b| a.union(&b));
    [all.min[0], all.min[1], all.max[0], all.max[1]]
}

/// Every triangle's sort key, `(Morton code of its box's XY centre in `all`) << 32 |
/// index`, and its size class, `all` being the XY box of all triangle boxes. With
/// `touched`, each of its flags is set when some triangle's box reaches that side of `all`
/// (in [`XyBox`] order), which tells whether `all` was that box.
fn sort_keys(
    mesh: &Mesh,
    all: XyBox,
    touched: Option<&[AtomicBool; 4]>,
) -> (Vec<AtomicU64>, Vec<u8>) {
    let n = mesh.triangles.len();
    let span = DVec2::new((all[2] - all[0]).max(1e-300), (all[3] - all[1]).max(1e-300));
    let scale = 65535.0;
    let limit = large_limit(n);
    let (mut keyed, mut classes) = (super::bulk::with_capacity(n), super::bulk::with_capacity(n));
    (0..n)
        .into_par_iter()
        .map(|i| {
            let b = tri_box(mesh.corners(i));
            let sides = [b.min[0], b.min[1], b.max[0], b.max[1]];
            let on_side = |k: usize| sides[k] == all[k];
            // Rare (only triangles on the edge of the box), so one test in the common case.
            if let Some(flags) =
                touched.filter(|_| on_side(0) | on_side(1) | on_side(2) | on_side(3))
            {
                for (k, flag) in flags.iter().enumerate() {
                    if on_side(k) {
                        flag.store(true, Ordering::Relaxed);
                    }
                }
            }
            let cx = 0.5 * (b.min[0] + b.max[0]);
            let cy = 0.5 * (b.min[1] + b.max[1]);
            let qx = (((cx - all[0]) / span.x) * scale).clamp(0.0, scale) as u32;
            let qy = (((cy - all[1]) / span.y) * scale).clamp(0.0, scale) as u32;
            let class = size_class_beyond(
                (b.max[0] - b.min[0]) / span.x,
                (b.max[1] - b.min[1]) / span.y,
                limit,
            );
            let code = (spread(qx) | (spread(qy) << 1)) as u64;
            (AtomicU64::new(code << 32 | i as u64), class)
        })
        .unzip_into_vecs(&mut keyed, &mut classes);
    (keyed, classes)
}

impl Bvh {
    /// Builds the index of `mesh`'s triangles (in parallel).
    pub fn build(mesh: &Mesh) -> Bvh {
        let n = mesh.triangles.len();
        if n == 0 {
            return Bvh::default();
        }
        // The triangles' corners are vertices, so their boxes lie in the vertices' box and
        // fill it when some triangle reaches each of its four sides: then one pass over the
        // triangles makes the keys, the box coming from the vertex array read in order.
        // Otherwise (a vertex outside every triangle's box) the keys are made again with
        // the triangles' own box, which the keys must depend on.
        let touched: [AtomicBool; 4] = Default::default();
        let (mut keyed, mut classes) = sort_keys(mesh, vertex_xy_box(mesh), Some(&touched));
        if !touched.iter().all(|t| t.load(Ordering::Relaxed)) {
            drop((keyed, classes));
            (keyed, classes) = sort_keys(mesh, triangle_xy_box(mesh), None);
        }
        let order = order_by_class_then_key(keyed, classes);
        // Built straight into the allocation: the 32 bytes a node of fresh memory would
        // cost to fill first are written once, by the build.
        let count = node_count(n);
        let mut nodes: Vec<Node> = super::bulk::with_capacity(count);
        let sizes = SubtreeSizes::new(n);
        build_range(
            mesh,
            &sizes,
            0,
            &order,
            0,
            &mut nodes.spare_capacity_mut()[..count],
            0,
        );
        // SAFETY: `build_range` wrote all `count` nodes. Each call writes its root at index
        // 0 of its slice and gives the rest to its two subtrees, the left exactly its node
        // count (`sizes`) and the right the remainder, which is exactly the right subtree's
        // count because the slice was its own subtree's count (`node_count(n)` at the
        // top, `sizes` below: they agree, as `node_count_by_levels_is_the_recursive_count`
        // checks); a leaf's slice is its one node. The `debug_assert` at its entry checks
        // every slice length in debug builds.
        unsafe { nodes.set_len(count) };
        Bvh { nodes, order }
    }

    /// Number of triangles indexed.
    pub fn triangle_count(&self) -> usize {
        self.order.len()
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bytes of memory held by the index.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.order.capacity() * std::mem::size_of::<u32>()
    }

    /// Bounds of everything indexed (`None` for an empty index).
    pub fn bounds(&self) -> Option<NodeBounds> {
        self.nodes.first().map(Node::bounds)
    }

    /// Walks the tree depth first, as the visitor directs.
    pub fn traverse<V: Visitor>(&self, v: &mut V) {
        if self.nodes.is_empty() {
            return;
        }
        // (node, its priority); the tree is at most ~32 deep, so two entries a level fit.
        let mut stack: [(u32, f64); 64] = [(0, 0.0); 64];
        let mut top = 0usize;
        let Some(p) = v.node(&self.nodes[0].bounds()) else {
            return;
        };
        stack[0] = (0, p);
        top += 1;
        while top > 0 {
            top -= 1;
            let (index, priority) = stack[top];
            if !v.still_worth(priority) {
                continue;
            }
            let [(li, pl), (ri, pr)] = match self.open(index, v) {
                Opened::Leaf { stopped: true } => return,
                Opened::Leaf { stopped: false } => continue,
                Opened::Inner(children) => children,
            };
            match (pl, pr) {
                (Some(a), Some(b)) => {
                    // Push the lower priority first so the higher one is popped first.
                    let (first, second) = if a >= b {
                        ((ri, b), (li, a))
                    } else {
                        ((li, a), (ri, b))
                    };
                    stack[top] = first;
                    stack[top + 1] = second;
                    top += 2;
                }
                (Some(a), None) => {
                    stack[top] = (li, a);
                    top += 1;
                }
                (None, Some(b)) => {
                    stack[top] = (ri, b);
                    top += 1;
                }
                (None, None) => {}
            }
        }
    }

    /// Opens node `index` for both walks: a leaf's triangles are visited, an inner node's
    /// children are given with the visitor's priorities (left child first).
    #[inline]
    fn open<V: Visitor>(&self, index: u32, v: &mut V) -> Opened {
        let node = &self.nodes[index as usize];
        if node.count > 0 {
            return Opened::Leaf {
                stopped: self.leaf(node, v),
            };
        }
        let (li, ri) = (index + 1, node.first);
        Opened::Inner([
            (li, v.node(&self.nodes[li as usize].bounds())),
            (ri, v.node(&self.nodes[ri as usize].bounds())),
        ])
    }

    /// Visits a leaf's triangles; `true` when the visitor stopped the traversal.
    #[inline]
    fn leaf<V: Visitor>(&self, node: &Node, v: &mut V) -> bool {
        let s = node.first as usize;
        self.order[s..s + node.count as usize]
            .iter()
            .any(|&t| v.triangle(t))
    }

    /// Walks the tree best first: always opens the waiting node of highest priority, and
    /// stops when that one is no longer [`Visitor::still_worth`] it (so the priority must
    /// bound what a subtree can give). Queued priorities are rounded up to `f32`, so a node
    /// is opened only when its bound is within that rounding of beating the answer,
    /// however the tree is shaped. `queue` is scratch space.
    pub fn traverse_best_first<V: Visitor>(&self, v: &mut V, queue: &mut TraversalQueue) {
        let heap = &mut queue.0;
        heap.clear();
        if self.nodes.is_empty() {
            return;
        }
        let Some(p) = v.node(&self.nodes[0].bounds()) else {
            return;
        };
        // The node to open next, when it is known to beat everything queued.
        let mut next = Some(Queued::new(p, 0));
        loop {
            let q = match next.take() {
                Some(q) => q,
                None => match heap.pop() {
                    Some(q) if v.still_worth(q.priority()) => q,
                    _ => return,
                },
            };
            let children = match self.open(q.node(), v) {
                Opened::Leaf { stopped: true } => return,
                Opened::Leaf { stopped: false } => continue,
                Opened::Inner(children) => children,
            };
            let queued = children
                .into_iter()
                .filter_map(|(i, p)| p.map(|p| Queued::new(p, i)));
            for c in queued {
                // Keep the better child in hand while it beats the queue's top.
                let c = match next {
                    Some(n) if n < c => {
                        next = Some(c);
                        n
                    }
                    None if heap.peek().is_none_or(|top| *top < c) => {
                        next = Some(c);
                        continue;
                    }
                    _ => c,
                };
                heap.push(c);
            }
        }
    }

    /// Calls `f` for every triangle whose XY box comes within `radius` of `center`
    /// (a superset: boxes, not triangles, are tested).
    pub fn for_each_near(&self, center: DVec2, radius: f64, mut f: impl FnMut(u32)) {
        struct Near<'a, F> {
            c: DVec2,
            r: f64,
            f: &'a mut F,
        }
        impl<F: FnMut(u32)> Visitor for Near<'_, F> {
            fn node(&mut self, b: &NodeBounds) -> Option<f64> {
                (b.distance_xy(self.c) <= self.r).then_some(0.0)
            }
            fn triangle(&mut self, t: u32) -> bool {
                (self.f)(t);
                false
            }
        }
        self.traverse(&mut Near {
            c: center,
            r: radius,
            f: &mut f,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::mesh::sphere_mesh;

    /// The roundings are `next_down` / `next_up` of the nearest `f32` when that one lies
    /// on the wrong side, bit for bit: at zeros of both signs, subnormals, the ends of the
    /// `f32` range, infinities, NaN, and values of every scale with both signs.
    #[test]
    fn f32_rounding_is_std_next_down_and_next_up() {
        let down = |x: f64| {
            let f = x as f32;
            if (f as f64) > x {
                f.next_down()
            } else {
                f
            }
        };
        let up = |x: f64| {
            let f = x as f32;
            if (f as f64) < x {
                f.next_up()
            } else {
                f
            }
        };
        let tiny = f32::from_bits(1) as f64;
        let mut xs = vec![
            0.0,
            -0.0,
            tiny,
            -tiny,
            tiny / 3.0,
            -tiny / 3.0,
            1e-300,
            -1e-300,
            f32::MIN_POSITIVE as f64,
            f32::MAX as f64,
            -(f32::MAX as f64),
            f32::MAX as f64 * (1.0 + 1e-12),
            -(f32::MAX as f64) * (1.0 + 1e-12),
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1.0,
            -1.0,
            0.1,
            -0.1,
        ];
        let mut s = 3u64;
        for _ in 0..20_000 {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            // Any sign, mantissa and an exponent within ±140 binades of 1.
            let e = ((s >> 1) % 281) as i32 - 140;
            let m = 1.0 + (s >> 11) as f64 / (1u64 << 53) as f64;
            xs.push(if s & 1 == 0 { m } else { -m } * 2f64.powi(e));
        }
        for x in xs {
            assert_eq!(f32_down(x).to_bits(), down(x).to_bits(), "{x:e}");
            assert_eq!(f32_up(x).to_bits(), up(x).to_bits(), "{x:e}");
        }
    }

    #[test]
    fn f32_rounding_is_outward() {
        for x in [0.1f64, -0.1, 1.0 / 3.0, -7.77777777, 12345.678901, 0.0] {
            assert!((f32_down(x) as f64) <= x);
            assert!((f32_up(x) as f64) >= x);
        }
    }

    #[test]
    fn every_triangle_is_in_one_leaf_inside_its_box() {
        let m = sphere_mesh(DVec3::new(1.0, -2.0, 3.0), 10.0, 96);
        let bvh = Bvh::build(&m);
        assert_eq!(bvh.node_count(), node_count(m.triangles.len()));
        let mut seen = vec![0u32; m.triangles.len()];
        for node in &bvh.nodes {
            if node.count == 0 {
                continue;
            }
            let b = node.bounds();
            for &t in &bvh.order[node.first as usize..(node.first + node.count) as usize] {
                seen[t as usize] += 1;
                for p in m.corners(t as usize) {
                    assert!(p.x >= b.min.x && p.x <= b.max.x && p.y >= b.min.y && p.y <= b.max.y);
                    assert!(p.z >= b.zmin && p.z <= b.zmax);
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
    }

    #[test]
    fn near_query_finds_what_brute_force_finds() {
        let m = sphere_mesh(DVec3::ZERO, 10.0, 64);
        let bvh = Bvh::build(&m);
        for (cx, cy, r) in [
            (0.0, 0.0, 1.0),
            (5.0, -3.0, 2.5),
            (12.0, 0.0, 1.0),
            (30.0, 0.0, 1.0),
        ] {
            let c = DVec2::new(cx, cy);
            let mut got = Vec::new();
            bvh.for_each_near(c, r, |t| got.push(t));
            got.sort();
            let want: Vec<u32> = (0..m.triangles.len() as u32)
                .filter(|&t| {
                    let b = tri_box(m.corners(t as usize));
                    let nb = NodeBounds {
                        min: DVec2::new(b.min[0], b.min[1]),
                        max: DVec2::new(b.max[0], b.max[1]),
                        zmin: b.min[2],
                        zmax: b.max[2],
                    };
                    nb.distance_xy(c) <= r
                })
                .collect();
            // The query may return more (whole leaves), never fewer; and far fewer than all.
            for w in &want {
                assert!(got.binary_search(w).is_ok());
            }
            assert!(got.len() <= 4 * want.len() + 8 && got.len() < m.triangles.len() / 4);
        }
    }

    #[test]
    fn node_count_by_levels_is_the_recursive_count() {
        fn recursive(n: usize) -> usize {
            if n <= LEAF_SIZE {
                1
            } else {
                1 + recursive(n / 2) + recursive(n - n / 2)
            }
        }
        for n in (0..3000).chain([65_535, 65_536, 65_537, 1_000_001]) {
            assert_eq!(node_count(n), recursive(n), "{n}");
        }
        // Every range the halving meets, at every depth, looked up.
        fn check(sizes: &SubtreeSizes, depth: usize, n: usize) {
            assert_eq!(sizes.nodes(depth, n), node_count(n), "{n} at depth {depth}");
            if n > LEAF_SIZE {
                check(sizes, depth + 1, n / 2);
                check(sizes, depth + 1, n - n / 2);
            }
        }
        for n in (1..3000).chain([65_535, 65_537, 1_000_001]) {
            check(&SubtreeSizes::new(n), 0, n);
        }
    }

    #[test]
    fn radix_sort_is_the_comparison_sort_of_class_key_then_index_for_1_and_2_threads() {
        let mut s = 99u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s
        };
        // More values than several sort chunks, so chunks meet in every bucket.
        let n = 3 * radix::CHUNK + 1234;
        let mut keys = Vec::new();
        for i in 0..n as u64 {
            let r = next();
            // Few distinct keys (ties) in half of them, any 32-bit key in the rest.
            let key = if i % 2 == 0 {
                (r >> 60) as u32
            } else {
                (r >> 32) as u32
            };
            keys.push((key as u64) << 32 | i);
        }
        let one_class = vec![0u8; n];
        // Mostly class 0, a few in each higher class (one class with a single value).
        let mut classes: Vec<u8> = (0..n)
            .map(|_| {
                let r = next() >> 40;
                if r % 10 < 8 {
                    0
                } else {
                    (r % (SIZE_CLASSES as u64 - 2)) as u8 + 2
                }
            })
            .collect();
        classes[777] = 1;
        for classes in [one_class, classes] {
            let mut want = keys.clone();
            want.sort_unstable_by_key(|&v| (classes[v as u32 as usize], v));
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got: Vec<u32> = pool.install(|| {
                    let values = keys.iter().map(|&v| AtomicU64::new(v)).collect();
                    order_by_class_then_key(values, classes.clone())
                });
                let want: Vec<u32> = want.iter().map(|&v| v as u32).collect();
                assert_eq!(got, want, "{threads} threads");
            }
        }
    }

    #[test]
    fn order_is_the_comparison_sort_of_morton_codes_of_box_centres() {
        let m = sphere_mesh(DVec3::new(3.0, -1.0, 0.5), 10.0, 200);
        let boxes: Vec<TriBox> = m.triangle_corners().map(tri_box).collect();
        let all = boxes.iter().fold(TriBox::EMPTY, |a, b| a.union(b));
        let q = |c: f64, a: usize| {
            (((c - all.min[a]) / (all.max[a] - all.min[a])) * 65535.0).clamp(0.0, 65535.0) as u32
        };
        let mut want: Vec<(u32, u32)> = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let (cx, cy) = (0.5 * (b.min[0] + b.max[0]), 0.5 * (b.min[1] + b.max[1]));
                (spread(q(cx, 0)) | (spread(q(cy, 1)) << 1), i as u32)
            })
            .collect();
        want.sort_unstable();
        let bvh = Bvh::build(&m);
        let got: Vec<u32> = bvh.order.clone();
        assert_eq!(got, want.iter().map(|w| w.1).collect::<Vec<_>>());
        // The root's box is the outward rounding of the union of all triangle boxes.
        assert_eq!(bvh.nodes[0].zmax, f32_up(all.max[2]));
        assert_eq!(
            bvh.nodes[0].min,
            [f32_down(all.min[0]), f32_down(all.min[1])]
        );
    }

    /// A 0.1 mm terrain of `n` × `n` cells with a fan of long triangles from the centre
    /// to its edge below it (the bottom of a closed height-field solid).
    fn terrain_with_fan(n: usize) -> Mesh {
        let h = 0.1;
        let z = |i: usize, j: usize| 5.0 + (i as f64 * 0.3).sin() + (j as f64 * 0.2).cos();
        let mut vertices = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                vertices.push(DVec3::new(i as f64 * h, j as f64 * h, z(i, j)));
            }
        }
        let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
        let mut triangles = Vec::new();
        for j in 0..n {
            for i in 0..n {
                triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        let centre = vertices.len() as u32;
        vertices.push(DVec3::new(n as f64 * h / 2.0, n as f64 * h / 2.0, 0.0));
        let first_floor = vertices.len() as u32;
        for i in 0..=n {
            vertices.push(DVec3::new(i as f64 * h, 0.0, 0.0));
        }
        for i in 0..n as u32 {
            triangles.push([centre, first_floor + i + 1, first_floor + i]);
        }
        Mesh::new(vertices, triangles)
    }

    /// The rule by hand: the limit is 8 leaf widths, √(4 / n) of the box each; one class
    /// per doubling beyond it.
    #[test]
    fn size_classes_double_beyond_eight_leaf_widths() {
        // n = 40,000: a leaf is 0.01 of the box, the limit 0.08.
        assert_eq!(size_class(0.08, 0.0, 40_000), 0);
        assert_eq!(size_class(0.01, 0.08, 40_000), 0);
        assert_eq!(size_class(0.0801, 0.0, 40_000), 1);
        assert_eq!(size_class(0.159, 0.1, 40_000), 1);
        assert_eq!(size_class(0.0, 0.161, 40_000), 2);
        assert_eq!(size_class(0.5, 0.2, 40_000), 3); // 6.25 limits
        assert_eq!(size_class(1.0, 1.0, 40_000), 4); // 12.5 limits
                                                     // Four triangles: a leaf is the whole box, nothing is large.
        assert_eq!(size_class(1.0, 1.0, 4), 0);
        // Capped at the last class.
        assert_eq!(size_class(1.0, 0.0, usize::MAX), SIZE_CLASSES - 1);
    }

    /// The fan under a terrain gets classes of its own, after every small triangle, so the
    /// leaves and subtrees of the terrain keep boxes of their own size.
    #[test]
    fn large_triangles_are_ordered_after_the_small_ones() {
        let m = terrain_with_fan(60);
        let n = m.triangles.len();
        let small = 2 * 60 * 60;
        let bvh = Bvh::build(&m);
        let pos: Vec<usize> = {
            let mut p = vec![0; n];
            for (k, &t) in bvh.order.iter().enumerate() {
                p[t as usize] = k;
            }
            p
        };
        assert!(
            (0..small).all(|t| pos[t] < small),
            "a terrain triangle after the fan"
        );
        // The comparison sort of (class, Morton code, index).
        let boxes: Vec<TriBox> = m.triangle_corners().map(tri_box).collect();
        let all = boxes.iter().fold(TriBox::EMPTY, |a, b| a.union(b));
        let span = |a: usize| all.max[a] - all.min[a];
        let q = |c: f64, a: usize| (((c - all.min[a]) / span(a)) * 65535.0) as u32;
        let mut want: Vec<(u8, u32, u32)> = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let (cx, cy) = (0.5 * (b.min[0] + b.max[0]), 0.5 * (b.min[1] + b.max[1]));
                let class = size_class(
                    (b.max[0] - b.min[0]) / span(0),
                    (b.max[1] - b.min[1]) / span(1),
                    n,
                );
                (class, spread(q(cx, 0)) | (spread(q(cy, 1)) << 1), i as u32)
            })
            .collect();
        assert!(want[..small].iter().all(|w| w.0 == 0));
        assert!(want[small..].iter().all(|w| w.0 > 0));
        want.sort_unstable();
        assert_eq!(bvh.order, want.iter().map(|w| w.2).collect::<Vec<_>>());
        // At most the one leaf where the classes meet mixes them, so no leaf of the
        // terrain takes a fan triangle's box.
        let mixed = bvh
            .nodes
            .iter()
            .filter(|n| n.count > 0)
            .filter(|n| {
                let ts = &bvh.order[n.first as usize..(n.first + n.count) as usize];
                let fan = ts.iter().filter(|&&t| t as usize >= small).count();
                fan > 0 && fan < ts.len()
            })
            .count();
        assert!(mixed <= 1, "{mixed} leaves mix the classes");
    }

    /// The highest triangle corner: a visitor whose node bound is the box's top.
    struct Highest<'a> {
        mesh: &'a Mesh,
        best: f64,
        opened: Vec<u32>,
    }
    impl Visitor for Highest<'_> {
        fn node(&mut self, b: &NodeBounds) -> Option<f64> {
            (b.zmax > self.best).then_some(b.zmax)
        }
        fn triangle(&mut self, t: u32) -> bool {
            self.opened.push(t);
            for p in self.mesh.corners(t as usize) {
                self.best = self.best.max(p.z);
            }
            false
        }
        fn still_worth(&mut self, bound: f64) -> bool {
            bound > self.best
        }
    }

    /// Best first finds the same answer as depth first, and opens only leaves whose
    /// bound reaches the answer: nodes come out of the queue highest first, so until the
    /// answer's own leaf is open every opened bound is at least its bound.
    #[test]
    fn best_first_opens_only_leaves_that_reach_the_answer() {
        let m = terrain_with_fan(40);
        let bvh = Bvh::build(&m);
        let want = m
            .vertices
            .iter()
            .map(|p| p.z)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut queue = TraversalQueue::default();
        let mut bf = Highest {
            mesh: &m,
            best: f64::NEG_INFINITY,
            opened: Vec::new(),
        };
        bvh.traverse_best_first(&mut bf, &mut queue);
        let mut df = Highest {
            mesh: &m,
            best: f64::NEG_INFINITY,
            opened: Vec::new(),
        };
        bvh.traverse(&mut df);
        assert_eq!(bf.best, want);
        assert_eq!(df.best, want);
        let leaf_top: std::collections::HashMap<u32, f64> = bvh
            .nodes
            .iter()
            .filter(|n| n.count > 0)
            .flat_map(|n| {
                bvh.order[n.first as usize..(n.first + n.count) as usize]
                    .iter()
                    .map(move |&t| (t, n.zmax as f64))
            })
            .collect();
        assert!(bf.opened.iter().all(|t| leaf_top[t] >= want));
        assert!(bf.opened.len() <= df.opened.len());
        assert!(
            bf.opened.len() < m.triangles.len() / 20,
            "{}",
            bf.opened.len()
        );
        // The queue is reusable: a second walk gives the same visits.
        let mut again = Highest {
            mesh: &m,
            best: f64::NEG_INFINITY,
            opened: Vec::new(),
        };
        bvh.traverse_best_first(&mut again, &mut queue);
        assert_eq!(again.opened, bf.opened);
    }

    /// Queue keys order as their priorities do (ties: the lower node first) and never
    /// round a priority down.
    #[test]
    fn queue_keys_order_as_priorities() {
        let ps = [
            f64::NEG_INFINITY,
            -1e30,
            -12.5,
            -0.1,
            -1e-40,
            -0.0,
            0.0,
            1e-40,
            0.1,
            1.0 / 3.0,
            12.5,
            1e30,
            f64::INFINITY,
        ];
        for (i, &a) in ps.iter().enumerate() {
            let ka = Queued::new(a, 7);
            assert!(ka.priority() >= a, "{a}");
            assert_eq!(ka.node(), 7);
            assert_eq!(ka.priority(), f32_up(a) as f64);
            for &b in &ps[i + 1..] {
                let kb = Queued::new(b, 3);
                if f32_up(a) < f32_up(b) {
                    assert!(ka < kb, "{a} {b}");
                }
            }
            assert!(Queued::new(a, 3) > Queued::new(a, 4));
        }
    }

    /// The build as first written, serial and by comparison sort, for the tree the fast
    /// build must give bit for bit: the order by (size class, Morton code of the box
    /// centre, index), halved at the middle, each inner node the outward rounding of the
    /// `f64` union of its triangles' boxes, the left child after its parent.
    fn reference_build(m: &Mesh) -> Bvh {
        let n = m.triangles.len();
        let boxes: Vec<TriBox> = m.triangle_corners().map(tri_box).collect();
        let all = boxes.iter().fold(TriBox::EMPTY, |a, b| a.union(b));
        let span = |a: usize| (all.max[a] - all.min[a]).max(1e-300);
        let q =
            |c: f64, a: usize| (((c - all.min[a]) / span(a)) * 65535.0).clamp(0.0, 65535.0) as u32;
        let mut keyed: Vec<(u8, u32, u32)> = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let (cx, cy) = (0.5 * (b.min[0] + b.max[0]), 0.5 * (b.min[1] + b.max[1]));
                let class = size_class(
                    (b.max[0] - b.min[0]) / span(0),
                    (b.max[1] - b.min[1]) / span(1),
                    n,
                );
                (class, spread(q(cx, 0)) | (spread(q(cy, 1)) << 1), i as u32)
            })
            .collect();
        keyed.sort_unstable();
        let order: Vec<u32> = keyed.iter().map(|k| k.2).collect();
        fn build(boxes: &[TriBox], order: &[u32], first: usize, nodes: &mut Vec<Node>) -> TriBox {
            let at = nodes.len();
            nodes.push(Node::default());
            let range = &order[first..];
            if range.len() <= LEAF_SIZE {
                let b = range
                    .iter()
                    .fold(TriBox::EMPTY, |a, &t| a.union(&boxes[t as usize]));
                nodes[at] = b.node(first as u32, range.len() as u32);
                return b;
            }
            let half = range.len() / 2;
            let l = build(boxes, &order[..first + half], first, nodes);
            let right = nodes.len() as u32;
            let r = build(boxes, order, first + half, nodes);
            let b = l.union(&r);
            nodes[at] = b.node(right, 0);
            b
        }
        let mut nodes = Vec::new();
        if n > 0 {
            build(&boxes, &order, 0, &mut nodes);
        }
        Bvh { nodes, order }
    }

    /// The bits of a node, so that equal nodes compare equal and -0.0 is not 0.0.
    fn node_bits(n: &Node) -> (u32, u32, [u32; 6]) {
        let f = [n.min[0], n.min[1], n.max[0], n.max[1], n.zmin, n.zmax];
        (n.first, n.count, f.map(f32::to_bits))
    }

    /// A soup of `n` random triangles in a 100 mm cube, some of them long slivers (so
    /// several size classes), with shared vertices and one used by no triangle outside
    /// them all (so the build cannot take the vertices' box for the triangles').
    fn random_soup(n: usize, seed: u64) -> Mesh {
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for i in 0..n {
            let c = DVec3::new(100.0 * next(), 100.0 * next(), 100.0 * next() - 50.0);
            let size = if i % 37 == 0 { 60.0 } else { 0.5 };
            let base = vertices.len() as u32;
            for _ in 0..3 {
                let d = DVec3::new(next() - 0.5, next() - 0.5, next() - 0.5);
                vertices.push(c + size * d);
            }
            triangles.push([base, base + 1, base + 2]);
            if i % 5 == 0 && base > 0 {
                // One that shares two corners with the previous triangle.
                triangles.push([base - 1, base, base + 2]);
            }
        }
        vertices.push(DVec3::new(-1e3, 1e3, 0.0)); // used by no triangle
        Mesh::new(vertices, triangles)
    }

    /// The fast build gives the reference build's tree, bit for bit, on a grid, a sphere
    /// and a random soup, for 1 and 2 threads.
    #[test]
    fn build_is_the_reference_build_bit_for_bit() {
        let grid =
            crate::geom::generate::terrain(120, 50.0, |x, y| (0.3 * x).sin() + (0.2 * y).cos());
        let meshes = [
            grid,
            sphere_mesh(DVec3::new(-3.0, 7.0, 1.0), 12.0, 150),
            random_soup(40_000, 17),
            random_soup(3, 5),
            random_soup(1, 9),
        ];
        for m in &meshes {
            let want = reference_build(m);
            for threads in [1, 2] {
                let got = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| Bvh::build(m));
                assert_eq!(got.order, want.order, "{threads} threads");
                assert_eq!(got.nodes.len(), want.nodes.len());
                for (i, (x, y)) in got.nodes.iter().zip(&want.nodes).enumerate() {
                    assert_eq!(node_bits(x), node_bits(y), "node {i}, {threads} threads");
                }
            }
        }
    }

    #[test]
    fn build_is_the_same_for_1_and_2_threads() {
        // A sphere, and a terrain whose fan bottom puts triangles in several size classes
        // (more of them than a sort chunk, so the parallel passes meet).
        let terrain = terrain_with_fan(200);
        assert!(terrain.triangles.len() > radix::CHUNK);
        for m in [sphere_mesh(DVec3::ZERO, 10.0, 256), terrain] {
            let in_pool = |threads: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| Bvh::build(&m))
            };
            let (a, b) = (in_pool(1), in_pool(2));
            assert_eq!(a.order, b.order);
            assert_eq!(a.nodes.len(), b.nodes.len());
            for (x, y) in a.nodes.iter().zip(&b.nodes) {
                assert_eq!(node_bits(x), node_bits(y));
            }
        }
    }
}
