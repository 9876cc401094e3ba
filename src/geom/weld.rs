//! Vertex welding: corners that lie within a tolerance of each other become one vertex.
//!
//! The rule, which both welders here follow exactly: the corners are taken in order
//! (three per triangle); a corner joins the lowest-numbered vertex within the tolerance
//! of it, or becomes the next vertex if there is none. So vertices are numbered in the
//! order they first appear, and the mesh does not depend on how the work is split.
//!
//! [`MeshBuilder`] applies the rule one corner at a time. [`ParallelWelder`] gives the same
//! mesh (same vertices in the same order, same triangles) for any number of threads:
//! first every distinct point is found once, concurrently, with the first corner it
//! appears at; then the points are ranked by that corner and the few that have another
//! point within the tolerance are resolved in rank order.
//!
//! Both index points by cubic cells [`CELL_TOLERANCES`] tolerances wide, in an
//! open-addressed table keyed by a well-mixed hash of the cell (regular grids of vertices
//! do not cluster in it). A slot holds a 32-bit fingerprint of the cell's hash and the
//! newest point of the cell; the cell's other points hang off it. Probing looks at a
//! slot's point only when the fingerprint matches.
//!
//! The table is far bigger than the caches, so a probe is a wait for memory. The parallel
//! weld keeps them few and overlapped: each pool thread answers the exact repeats it met
//! recently from a small cache of its own (a vertex comes back within a row or two of
//! triangles; see `RecentPoints` for why an answer from it is the table's), and starts the
//! probes of the rest of a block of triangles together before resolving any.

use super::{floor_i, DVec3, Mesh};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Width of a cell in tolerances. A point within tolerance of another lies in the same
/// cell or in an adjacent one across a face, edge or corner that it is within tolerance
/// of; with 8-tolerance cells a point is that close to a face on a quarter of each axis.
pub const CELL_TOLERANCES: f64 = 8.0;

const NONE: u32 = u32::MAX;
const EMPTY_SLOT: u64 = u64::MAX;

/// Triangles one parallel task welds.
const TASK_TRIANGLES: usize = 16384;
/// Triangles welded in one parallel pass (the node pool is reserved for a pass at a time).
const RESERVE_TRIANGLES: usize = 1 << 16;
/// Point records a task takes from the shared pool at a time.
const NODE_BLOCK: usize = 128;

/// A 64-bit finaliser (MurmurHash3's): every input bit affects every output bit.
#[inline]
fn mix(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}

/// The odd constants that weight a cell key's coordinates (distinct, so no pattern of a
/// regular grid cancels out).
const WEIGHTS: [u64; 3] = [
    0x9e37_79b9_7f4a_7c15,
    0xc2b2_ae3d_27d4_eb4f,
    0x1656_67b1_9e37_79f9,
];

/// Coordinate `k` of axis `a` of a cell key, weighted.
#[inline]
fn weighted(a: usize, k: i64) -> u64 {
    (k as u64).wrapping_mul(WEIGHTS[a])
}

/// The weighted coordinates of a cell key, xored: what [`cell_hash`] mixes.
#[inline]
fn cell_word(k: [i64; 3]) -> u64 {
    weighted(0, k[0]) ^ weighted(1, k[1]) ^ weighted(2, k[2])
}

/// The hash of a cell key: its [`cell_word`], mixed once.
#[inline]
fn cell_hash(k: [i64; 3]) -> u64 {
    mix(cell_word(k))
}

/// The cell geometry for one tolerance.
#[derive(Debug, Clone, Copy)]
struct Cells {
    tolerance: f64,
    inv_cell: f64,
}

impl Cells {
    fn new(tolerance: f64) -> Self {
        let tolerance = if tolerance.is_finite() {
            tolerance.max(0.0)
        } else {
            0.0
        };
        let cell = if tolerance > 0.0 {
            CELL_TOLERANCES * tolerance
        } else {
            1e-9
        };
        Cells {
            tolerance,
            inv_cell: 1.0 / cell,
        }
    }

    #[inline]
    fn key(&self, p: DVec3) -> [i64; 3] {
        let q = p * self.inv_cell;
        [floor_i(q.x), floor_i(q.y), floor_i(q.z)]
    }

    #[inline]
    fn near(&self, a: DVec3, b: DVec3) -> bool {
        a.distance_squared(b) <= self.tolerance * self.tolerance
    }

    /// Calls `f` with every cell other than `key` (the cell of `p`) that may hold a point
    /// within tolerance of `p`, and the cell's [`cell_word`] (made from coordinates
    /// weighted once for all the cells).
    fn for_each_neighbour(&self, p: DVec3, key: [i64; 3], mut f: impl FnMut([i64; 3], u64)) {
        if self.tolerance <= 0.0 {
            return;
        }
        let q = p * self.inv_cell;
        let mut step = [0i64; 3];
        // The axes along which `p` is within reach of its cell's side.
        let mut axes = 0u8;
        for a in 0..3 {
            let f = q[a] - key[a] as f64;
            // Slack for the rounding of q (a few units in its last place).
            let reach = 1.0 + 1e-6 + CELL_TOLERANCES * q[a].abs() * f64::EPSILON * 4.0;
            if f * CELL_TOLERANCES <= reach {
                step[a] = -1;
                axes |= 1 << a;
            } else if (1.0 - f) * CELL_TOLERANCES <= reach {
                step[a] = 1;
                axes |= 1 << a;
            }
        }
        if axes == 0 {
            return;
        }
        // Keys of huge coordinates saturate at the i64 range; stepping past it wraps to a
        // cell no finite point of the mesh is in.
        let stepped: [i64; 3] = std::array::from_fn(|a| key[a].wrapping_add(step[a]));
        let here: [u64; 3] = std::array::from_fn(|a| weighted(a, key[a]));
        let there: [u64; 3] = std::array::from_fn(|a| weighted(a, stepped[a]));
        // Every non-empty subset of those axes: a face, edge or corner neighbour.
        let mut mask = axes;
        while mask != 0 {
            let mut k = key;
            let mut word = 0;
            for a in 0..3 {
                let moved = mask & (1 << a) != 0;
                k[a] = if moved { stepped[a] } else { key[a] };
                word ^= if moved { there[a] } else { here[a] };
            }
            f(k, word);
            mask = (mask - 1) & axes;
        }
    }
}

/// One distinct point: its coordinates, the first corner it was seen at, and the next
/// point of its cell.
#[derive(Default)]
struct Node {
    p: [AtomicU64; 3],
    first: AtomicU32,
    next: AtomicU32,
}

impl Node {
    #[inline]
    fn point(&self) -> DVec3 {
        let c = |a: usize| f64::from_bits(self.p[a].load(Ordering::Relaxed));
        DVec3::new(c(0), c(1), c(2))
    }

    fn set(&self, p: DVec3, first: u32, next: u32) {
        for a in 0..3 {
            self.p[a].store(p[a].to_bits(), Ordering::Relaxed);
        }
        self.first.store(first, Ordering::Relaxed);
        self.next.store(next, Ordering::Relaxed);
    }
}

/// The cell table and the points in it, safe to insert into from many threads. A node is
/// written before the slot that publishes it (release), and read after the slot (acquire).
struct Grid {
    cells: Cells,
    slots: Vec<AtomicU64>,
    nodes: Vec<Node>,
    /// Nodes handed out so far (some may be unused at the end of a task's block).
    issued: AtomicUsize,
    /// Cells in the table.
    occupied: AtomicUsize,
}

#[inline]
fn pack(fingerprint: u32, head: u32) -> u64 {
    ((fingerprint as u64) << 32) | head as u64
}

impl Grid {
    fn new(tolerance: f64) -> Self {
        Grid {
            cells: Cells::new(tolerance),
            slots: Vec::new(),
            nodes: Vec::new(),
            issued: AtomicUsize::new(0),
            occupied: AtomicUsize::new(0),
        }
    }

    /// Makes room for `more` new nodes and as many new cells.
    fn reserve(&mut self, more: usize) {
        let need = *self.issued.get_mut() + more;
        if self.nodes.len() < need {
            let grown = need.max(self.nodes.len() + self.nodes.len() / 2);
            self.nodes.reserve_exact(grown - self.nodes.len());
            super::bulk::advise_spare(&mut self.nodes);
            // Filled in parallel: the pool is the weld's largest array.
            let more = grown - self.nodes.len();
            self.nodes
                .par_extend((0..more).into_par_iter().map(|_| Node::default()));
        }
        // At most 80 % of the slots in use keeps probing short and always ends.
        let cells = *self.occupied.get_mut() + more;
        if cells + cells / 4 >= self.slots.len() {
            self.rehash((cells + cells / 4 + 1).next_power_of_two().max(1024));
        }
    }

    fn rehash(&mut self, len: usize) {
        let old = std::mem::take(&mut self.slots);
        self.slots =
            super::bulk::collect((0..len).into_par_iter().map(|_| AtomicU64::new(EMPTY_SLOT)));
        let mask = len - 1;
        for s in old.into_iter().map(AtomicU64::into_inner) {
            if s == EMPTY_SLOT {
                continue;
            }
            let h = cell_hash(self.cells.key(self.nodes[s as u32 as usize].point()));
            let mut i = h as usize & mask;
            while *self.slots[i].get_mut() != EMPTY_SLOT {
                i = (i + 1) & mask;
            }
            *self.slots[i].get_mut() = s;
        }
    }

    /// The slot of cell `key` (of hash `h`): the one holding it, or the empty one where it
    /// would go, with the slot's value. Only a slot whose fingerprint matches costs a look
    /// at its point.
    #[inline]
    fn find(&self, key: [i64; 3], h: u64) -> (usize, u64) {
        let mask = self.slots.len() - 1;
        let fingerprint = (h >> 32) as u32;
        let mut i = h as usize & mask;
        loop {
            let s = self.slots[i].load(Ordering::Acquire);
            if s == EMPTY_SLOT
                || (s >> 32) as u32 == fingerprint
                    && self.cells.key(self.nodes[s as u32 as usize].point()) == key
            {
                return (i, s);
            }
            i = (i + 1) & mask;
        }
    }

    /// Starts fetching what [`Grid::find`] of a cell of hash `h` reads first, its home
    /// slot, and returns that slot's value as it is now (a hint, which may be stale by the
    /// time the cell is looked up). Probes of a block of corners issued this way wait for
    /// memory together instead of one after another.
    #[inline]
    fn touch_slot(&self, h: u64) -> u64 {
        self.slots[h as usize & (self.slots.len() - 1)].load(Ordering::Relaxed)
    }

    /// Starts fetching the point [`Grid::find`] compares next for a home slot whose value
    /// was `s` (nothing when the slot is empty or holds another cell's fingerprint);
    /// returns a word of it, to be kept from being optimised away.
    #[inline]
    fn touch_head(&self, h: u64, s: u64) -> u64 {
        if s == EMPTY_SLOT || (s >> 32) as u32 != (h >> 32) as u32 {
            return 0;
        }
        self.nodes[s as u32 as usize].p[0].load(Ordering::Relaxed)
    }

    /// Iterates over the nodes of the chain starting at slot value `s`.
    fn chain(&self, s: u64) -> impl Iterator<Item = u32> + '_ {
        let head = if s == EMPTY_SLOT { NONE } else { s as u32 };
        std::iter::successors((head != NONE).then_some(head), |&n| {
            let next = self.nodes[n as usize].next.load(Ordering::Relaxed);
            (next != NONE).then_some(next)
        })
    }

    /// Calls `f` with every node within tolerance of `p`.
    fn for_each_near(&self, p: DVec3, mut f: impl FnMut(u32)) {
        let key = self.cells.key(p);
        let mut visit = |k: [i64; 3], word: u64| {
            let (_, s) = self.find(k, mix(word));
            for n in self.chain(s) {
                if self.cells.near(self.nodes[n as usize].point(), p) {
                    f(n);
                }
            }
        };
        visit(key, cell_word(key));
        self.cells.for_each_neighbour(p, key, visit);
    }

    /// The node of point `p` (equal coordinates), lowering its first corner to `corner`;
    /// or, if there is none, node `fresh` filled with `p` and published. Returns the node
    /// and whether `fresh` was used.
    fn insert_exact(&self, p: DVec3, corner: u32, fresh: u32) -> (u32, bool) {
        let key = self.cells.key(p);
        self.insert_exact_hashed(p, key, cell_hash(key), corner, fresh)
    }

    /// [`Grid::insert_exact`] for a point whose cell `key` and its hash `h` are known.
    fn insert_exact_hashed(
        &self,
        p: DVec3,
        key: [i64; 3],
        h: u64,
        corner: u32,
        fresh: u32,
    ) -> (u32, bool) {
        let fingerprint = (h >> 32) as u32;
        let node = &self.nodes[fresh as usize];
        loop {
            let (i, s) = self.find(key, h);
            if let Some(n) = self.chain(s).find(|&n| self.nodes[n as usize].point() == p) {
                self.nodes[n as usize]
                    .first
                    .fetch_min(corner, Ordering::Relaxed);
                return (n, false);
            }
            let next = if s == EMPTY_SLOT { NONE } else { s as u32 };
            node.set(p, corner, next);
            let new = pack(fingerprint, fresh);
            if self.slots[i]
                .compare_exchange(s, new, Ordering::AcqRel, Ordering::Acquire)
                .is_ok()
            {
                if s == EMPTY_SLOT {
                    self.occupied.fetch_add(1, Ordering::Relaxed);
                }
                return (fresh, true);
            }
            // Another thread filled the slot or grew the chain first: look again.
        }
    }
}

/// A task's share of the node pool: a block of node indices taken at once.
#[derive(Default)]
struct NodeBlock {
    next: usize,
    end: usize,
}

impl NodeBlock {
    /// The next unused node index (not yet taken: see [`NodeBlock::take`]).
    #[inline]
    fn peek(&mut self, grid: &Grid) -> u32 {
        if self.next == self.end {
            self.next = grid.issued.fetch_add(NODE_BLOCK, Ordering::Relaxed);
            self.end = self.next + NODE_BLOCK;
            debug_assert!(self.end <= grid.nodes.len(), "weld pool reserved too small");
        }
        self.next as u32
    }

    #[inline]
    fn take(&mut self) {
        self.next += 1;
    }

    /// Marks the block's unused nodes as not in the table (a first corner of `NONE`).
    fn retire(self, grid: &Grid) {
        for n in &grid.nodes[self.next..self.end] {
            n.first.store(NONE, Ordering::Relaxed);
        }
    }
}

/// Most entries of a thread's cache of recent points (a power of two): 128 KiB of 32-byte
/// entries, an eighth of a core's L2, which the table's probes and the records stream
/// through. A row of 1000 grid cells brings its 1001 vertices back about 2000 triangles
/// later, with some 1200 other points cached in between, of which 4096 direct-mapped
/// entries keep about three quarters. A bigger cache keeps more, but the probes it saves
/// find the table's lines still near (they were probed a row ago) while its own lines
/// then miss: on a 206,600-triangle grid of 1000-cell rows, one thread, a 1 MiB last
/// level simulated, the weld passes make 143k probes and 366k read misses with 4096
/// entries, 116k probes and 428k misses with 16384.
const RECENT: usize = 1 << 12;

/// Fewest entries of a cache of recent points.
const RECENT_MIN: usize = 256;

/// One cached point: its coordinates, its node, and a corner at or above the node's first
/// corner.
#[derive(Clone, Copy)]
struct Recent {
    p: DVec3,
    node: u32,
    corner: u32,
}

/// A thread's direct-mapped cache of the exact points it has welded, with their nodes.
/// Meshes list each vertex in several nearby triangles, so most corners are answered here
/// without touching the shared table, whose size puts every probe out of cache. Points
/// compare by `==` as in the table (so -0 = +0, and a point merely within tolerance of a
/// cached one, or a NaN, is never answered here).
///
/// Why a hit answers exactly as the table would: an entry (p, n, c) is written only after
/// the table gave node n for p at corner c, by inserting n with first corner c or lowering
/// n's first corner to at most c, and a first corner only ever goes down. The table holds
/// one node per exact point, so it would give n again; and for a corner c' ≥ c of p (in a
/// task corners rise, so every later corner of p in the same task) its `fetch_min(c')`
/// would change nothing: n's first corner, hence the point's rank and the lowest vertex
/// within tolerance that `finish` resolves from the ranks, are what the table would leave.
/// The cache outlives a task (a thread's next task often begins where its last one ended),
/// so a corner c' < c can come, from an earlier task welded later: that hit lowers n's
/// first corner itself, the table's `fetch_min` without the probe, and the entry's corner
/// with it. Every corner thus leaves the table as if it had been inserted, in any order:
/// the nodes' points and first corners do not depend on which corners hit.
struct RecentPoints {
    entries: Vec<Recent>,
}

impl RecentPoints {
    /// An empty cache of `len` entries (a power of two).
    fn new(len: usize) -> Self {
        let empty = Recent {
            p: DVec3::ZERO,
            node: NONE,
            corner: NONE,
        };
        RecentPoints {
            entries: vec![empty; len],
        }
    }

    #[inline]
    fn slot(&self, p: DVec3) -> usize {
        // + 0.0 turns -0 into +0, so equal points share a slot.
        let b = |x: f64| (x + 0.0).to_bits();
        let h = b(p.x) ^ b(p.y).rotate_left(21) ^ b(p.z).rotate_left(42);
        (mix(h) as usize) & (self.entries.len() - 1)
    }

    /// The node of `p` met at `corner`, if cached; lowers its first corner to `corner`
    /// when that is below the cached one (see the type's documentation).
    #[inline]
    fn hit(&mut self, grid: &Grid, p: DVec3, corner: u32) -> Option<u32> {
        let i = self.slot(p);
        let e = &mut self.entries[i];
        if e.node == NONE || e.p != p {
            return None;
        }
        if corner < e.corner {
            grid.nodes[e.node as usize]
                .first
                .fetch_min(corner, Ordering::Relaxed);
            e.corner = corner;
        }
        Some(e.node)
    }

    /// Records that the table gave `node` for `p` at `corner`.
    #[inline]
    fn put(&mut self, p: DVec3, node: u32, corner: u32) {
        let i = self.slot(p);
        self.entries[i] = Recent { p, node, corner };
    }
}

/// Each pool thread's cache of recent points for one welder (by the thread's index in its
/// pool), kept from task to task and pass to pass.
#[derive(Default)]
struct RecentCaches(Vec<Mutex<Option<RecentPoints>>>);

impl RecentCaches {
    /// Makes room for a cache per thread of the current pool.
    fn prepare(&mut self) {
        let threads = rayon::current_num_threads();
        if self.0.len() < threads {
            self.0.resize_with(threads, || Mutex::new(None));
        }
    }

    /// Runs `f` with this thread's cache of at least `len` entries (a new one, dropped
    /// after, when the thread has none to lend).
    fn with<R>(&self, len: usize, f: impl FnOnce(&mut RecentPoints) -> R) -> R {
        let lent = rayon::current_thread_index()
            .and_then(|i| self.0.get(i))
            .and_then(|m| m.try_lock().ok());
        match lent {
            Some(mut cache) => {
                let c = match cache.take() {
                    Some(c) if c.entries.len() >= len => c,
                    _ => RecentPoints::new(len),
                };
                f(cache.insert(c))
            }
            None => f(&mut RecentPoints::new(len)),
        }
    }
}

/// Triangles whose corners' table probes are started together, before any is resolved.
const PROBE_BLOCK: usize = 8;

/// A corner the cache did not answer, waiting for its probe of the table.
#[derive(Clone, Copy)]
struct Probe {
    p: DVec3,
    key: [i64; 3],
    h: u64,
    corner: u32,
    /// Its place in the block: triangle × 3 + corner.
    at: u8,
    /// Its home slot's value when fetched (a hint).
    slot: u64,
}

/// Welds triangles added in batches, in parallel; [`ParallelWelder::finish`] gives the
/// same mesh as [`MeshBuilder`] fed the same corners (see the module documentation).
pub struct ParallelWelder {
    grid: Grid,
    /// Triangles given one at a time by [`ParallelWelder::push`], not yet welded.
    pending: Vec<[DVec3; 3]>,
    /// Per corner, its node until [`ParallelWelder::finish`] turns it into a vertex.
    triangles: Vec<[u32; 3]>,
    /// The pool threads' caches of the points they welded.
    recent: RecentCaches,
}

/// Triangles [`ParallelWelder::push`] gathers before welding them.
pub const PUSH_BATCH: usize = 1 << 16;

/// Most triangles a welder takes: corner numbers are 32-bit.
pub const MAX_TRIANGLES: usize = (u32::MAX / 3) as usize;

impl ParallelWelder {
    /// A welder within `tolerance` mm (0 welds only identical points) expecting about
    /// `triangles` triangles.
    pub fn new(tolerance: f64, triangles: usize) -> Self {
        let mut grid = Grid::new(tolerance);
        // A closed mesh has about half as many vertices as triangles.
        grid.reserve(triangles.min(MAX_TRIANGLES) * 3 / 5 + 1024);
        ParallelWelder {
            grid,
            pending: Vec::new(),
            triangles: super::bulk::with_capacity(triangles.min(MAX_TRIANGLES)),
            recent: RecentCaches::default(),
        }
    }

    /// Number of triangles added so far.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len() + self.pending.len()
    }

    /// Adds one triangle by its corners; triangles are welded [`PUSH_BATCH`] at a time.
    pub fn push(&mut self, corners: [DVec3; 3]) {
        self.pending.push(corners);
        if self.pending.len() >= PUSH_BATCH {
            self.flush();
        }
    }

    fn flush(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        self.add(&pending);
        self.pending = pending;
        self.pending.clear();
    }

    /// Adds triangles by their corners, after any pushed before. Panics past
    /// [`MAX_TRIANGLES`] in all (loaders check the count first).
    pub fn add(&mut self, triangles: &[[DVec3; 3]]) {
        self.add_with(triangles.len(), |i| triangles[i]);
    }

    /// Adds `count` triangles, the corners of the `i`-th given by `corners(i)` (called
    /// once per triangle, from any thread, in no particular order), after any added
    /// before: a loader welds records straight from its buffer this way. Panics past
    /// [`MAX_TRIANGLES`] in all.
    pub fn add_with(&mut self, count: usize, corners: impl Fn(usize) -> [DVec3; 3] + Sync) {
        if !self.pending.is_empty() {
            self.flush();
        }
        assert!(
            self.triangles.len() + count <= MAX_TRIANGLES,
            "a welded mesh holds at most {MAX_TRIANGLES} triangles"
        );
        // The node pool is reserved for the worst case (every corner new) before each
        // parallel pass, so passes of a bounded size keep that reserve small.
        for start in (0..count).step_by(RESERVE_TRIANGLES) {
            let n = (count - start).min(RESERVE_TRIANGLES);
            self.weld_pass(n, |i| corners(start + i));
        }
    }

    /// Welds `count` more triangles in parallel tasks of [`TASK_TRIANGLES`]. A task takes
    /// its triangles [`PROBE_BLOCK`] at a time: the corners its thread's cache of recent
    /// points does not answer have their cells hashed and their home slots, then the
    /// points those slots lead to, fetched together; then they are inserted in order.
    fn weld_pass(&mut self, count: usize, corners: impl Fn(usize) -> [DVec3; 3] + Sync) {
        let base = self.triangles.len();
        let tasks = count.div_ceil(TASK_TRIANGLES);
        self.grid.reserve(count * 3 + tasks * NODE_BLOCK);
        // Filled in parallel: the first touch of the pages is the costly part.
        self.triangles
            .par_extend(rayon::iter::repeat_n([NONE; 3], count));
        self.recent.prepare();
        let recent_len = (count * 3).next_power_of_two().clamp(RECENT_MIN, RECENT);
        let (grid, recent) = (&self.grid, &self.recent);
        self.triangles[base..]
            .par_chunks_mut(TASK_TRIANGLES)
            .enumerate()
            .for_each(|(task, out)| {
                recent.with(recent_len, |seen| {
                    let mut block = NodeBlock::default();
                    let mut probes = Vec::with_capacity(3 * PROBE_BLOCK);
                    let first = base + task * TASK_TRIANGLES;
                    for (b, out) in out.chunks_mut(PROBE_BLOCK).enumerate() {
                        let at = first + b * PROBE_BLOCK;
                        weld_block(grid, seen, &mut block, &mut probes, at, out, |t| {
                            corners(t - base)
                        });
                    }
                    block.retire(grid);
                });
            });
    }

    /// The welded mesh.
    pub fn finish(mut self) -> Mesh {
        self.flush();
        let ParallelWelder {
            grid,
            mut triangles,
            ..
        } = self;
        // Distinct points in the order they first appear. Every node handed out is sorted
        // (written straight into place) and the retired ones, whose first corner is
        // `NONE`, above every corner, end up last and are cut off.
        let issued = grid.issued.load(Ordering::Relaxed) as u32;
        let occupancy = Occupancy::new(&grid, issued as usize);
        let mut order: Vec<u64> = super::bulk::collect((0..issued).into_par_iter().map(|n| {
            let first = grid.nodes[n as usize].first.load(Ordering::Relaxed);
            if let (true, Some(o)) = (first != NONE, &occupancy) {
                o.note(&grid, n);
            }
            ((first as u64) << 32) | n as u64
        }));
        order.par_sort_unstable();
        order.truncate(order.partition_point(|&o| (o >> 32) as u32 != NONE));
        let node_of = |r: usize| order[r] as u32;
        // Node → rank, and later node → vertex.
        let map: Vec<AtomicU32> = super::bulk::collect(
            (0..grid.nodes.len())
                .into_par_iter()
                .map(|_| AtomicU32::new(NONE)),
        );
        order
            .par_iter()
            .enumerate()
            .for_each(|(r, &o)| map[o as u32 as usize].store(r as u32, Ordering::Relaxed));
        let crowded = crowded_ranks(&grid, &order, occupancy.as_ref());
        drop(occupancy);
        // By rank: the rank itself for a point that stays a vertex, else the rank of the
        // vertex it joins. Only crowded points can join, so with none it is not built.
        let joins = (!crowded.is_empty()).then(|| {
            let mut joins: Vec<u32> = (0..order.len() as u32).into_par_iter().collect();
            for &r in &crowded {
                let mut best = NONE;
                grid.for_each_near(grid.nodes[node_of(r) as usize].point(), |m| {
                    let rm = map[m as usize].load(Ordering::Relaxed);
                    if (rm as usize) < r && joins[rm as usize] == rm {
                        best = best.min(rm);
                    }
                });
                if best != NONE {
                    joins[r] = best;
                }
            }
            joins
        });
        let point_of = |r: usize| grid.nodes[node_of(r) as usize].point();
        let vertices: Vec<DVec3> = match joins {
            Some(mut joins) if crowded.iter().any(|&r| joins[r] != r as u32) => {
                let mut vertices = super::bulk::with_capacity(order.len());
                vertices.par_extend(
                    (0..order.len())
                        .into_par_iter()
                        .filter(|&r| joins[r] == r as u32)
                        .map(point_of),
                );
                number_vertices(&mut joins, &crowded);
                order
                    .par_iter()
                    .zip(&joins)
                    .for_each(|(&o, &v)| map[o as u32 as usize].store(v, Ordering::Relaxed));
                vertices
            }
            // Nothing joined (the common case: a mesh without near-duplicate points): the
            // ranks are the vertex numbers, and `map` already takes nodes to them.
            _ => super::bulk::collect((0..order.len()).into_par_iter().map(point_of)),
        };
        drop(order);
        triangles.par_iter_mut().for_each(|t| {
            for v in t {
                *v = map[*v as usize].load(Ordering::Relaxed);
            }
        });
        Mesh::new(vertices, triangles)
    }
}

/// Welds the triangles from `first` (in the whole welder's numbering) into `out`, their
/// corners given by `corners`: first the cache of recent points, then the table for the
/// rest, whose probes are started together (see [`Grid::touch_slot`]) so that their
/// misses overlap. The table is updated in corner order within the block, as by one
/// corner at a time, and a point met twice in the block is found in the cache the second
/// time.
fn weld_block(
    grid: &Grid,
    seen: &mut RecentPoints,
    block: &mut NodeBlock,
    probes: &mut Vec<Probe>,
    first: usize,
    out: &mut [[u32; 3]],
    corners: impl Fn(usize) -> [DVec3; 3],
) {
    probes.clear();
    for (k, o) in out.iter_mut().enumerate() {
        let c = corners(first + k);
        for a in 0..3 {
            let corner = ((first + k) * 3 + a) as u32;
            if let Some(n) = seen.hit(grid, c[a], corner) {
                o[a] = n;
                continue;
            }
            let key = grid.cells.key(c[a]);
            probes.push(Probe {
                p: c[a],
                key,
                h: cell_hash(key),
                corner,
                at: (k * 3 + a) as u8,
                slot: EMPTY_SLOT,
            });
        }
    }
    // Tight loops of independent loads, so that many are in flight at once: the home
    // slots, then the points they lead to.
    for q in probes.iter_mut() {
        q.slot = grid.touch_slot(q.h);
    }
    let mut heads = 0;
    for q in probes.iter() {
        heads ^= grid.touch_head(q.h, q.slot);
    }
    std::hint::black_box(heads);
    for q in probes.iter() {
        let n = match seen.hit(grid, q.p, q.corner) {
            Some(n) => n,
            None => {
                let (n, used) =
                    grid.insert_exact_hashed(q.p, q.key, q.h, q.corner, block.peek(grid));
                if used {
                    block.take();
                }
                seen.put(q.p, n, q.corner);
                n
            }
        };
        out[q.at as usize / 3][q.at as usize % 3] = n;
    }
}

/// Points numbered per parallel chunk when turning ranks into vertices.
const NUMBER_CHUNK: usize = 1 << 16;

/// Turns `joins` (by rank: the rank itself for a point that stays a vertex, else the
/// earlier rank of the vertex it joined, one that stays; only `crowded` ranks join) into
/// rank → vertex, in place. Vertices are numbered in rank order: a point that stays is
/// numbered by how many stay before it, counted a chunk at a time in parallel.
fn number_vertices(joins: &mut [u32], crowded: &[usize]) {
    let stays = |c: usize, k: usize, j: u32| j as usize == c * NUMBER_CHUNK + k;
    let joined: Vec<usize> = crowded
        .iter()
        .copied()
        .filter(|&r| joins[r] as usize != r)
        .collect();
    let mut before: Vec<u32> = joins
        .par_chunks(NUMBER_CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let n = chunk.iter().enumerate().filter(|&(k, &j)| stays(c, k, j));
            n.count() as u32
        })
        .collect();
    let mut sum = 0;
    for b in &mut before {
        let k = *b;
        *b = sum;
        sum += k;
    }
    // Each entry is read before it is written, and only those that stay are written, so a
    // joined point still holds the rank it joined.
    joins
        .par_chunks_mut(NUMBER_CHUNK)
        .enumerate()
        .for_each(|(c, chunk)| {
            let mut next = before[c];
            for (k, j) in chunk.iter_mut().enumerate() {
                if stays(c, k, *j) {
                    *j = next;
                    next += 1;
                }
            }
        });
    for r in joined {
        joins[r] = joins[joins[r] as usize];
    }
}

/// What [`crowded_ranks`] needs to know of the cells, noted node by node in the pass that
/// ranks the distinct points (so the nodes are read once for both): the nodes that share
/// their cell with another (a node or the one before it in its cell's chain has a
/// successor), and a filter of occupied cells, a bit per cell word, 16 bits a point.
struct Occupancy {
    shares_cell: Vec<AtomicBool>,
    filter: Vec<AtomicU64>,
    bits: usize,
}

impl Occupancy {
    /// Room for the first `issued` nodes; none when the tolerance is 0 (equal points are
    /// one node already, so no point has another near it).
    fn new(grid: &Grid, issued: usize) -> Option<Self> {
        if grid.cells.tolerance <= 0.0 {
            return None;
        }
        let bits = (issued * 16).next_power_of_two().max(64);
        Some(Occupancy {
            shares_cell: (0..issued)
                .into_par_iter()
                .map(|_| AtomicBool::new(false))
                .collect(),
            filter: (0..bits / 64)
                .into_par_iter()
                .map(|_| AtomicU64::new(0))
                .collect(),
            bits,
        })
    }

    /// Notes node `n`, one in the table.
    #[inline]
    fn note(&self, grid: &Grid, n: u32) {
        let node = &grid.nodes[n as usize];
        let next = node.next.load(Ordering::Relaxed);
        if next != NONE {
            self.shares_cell[n as usize].store(true, Ordering::Relaxed);
            self.shares_cell[next as usize].store(true, Ordering::Relaxed);
        }
        let b = self.bit(cell_word(grid.cells.key(node.point())));
        self.filter[b / 64].fetch_or(1 << (b % 64), Ordering::Relaxed);
    }

    /// The filter's bit for a cell of [`cell_word`] `word`: its top bits (a multiplicative
    /// hash, which spreads the cells of a regular grid well enough for a filter, and costs
    /// no mixing for the several neighbours a point looks at).
    #[inline]
    fn bit(&self, word: u64) -> usize {
        (word >> (64 - self.bits.trailing_zeros())) as usize
    }

    /// False when no noted node lies in the cell of [`cell_word`] `word`.
    #[inline]
    fn may_hold(&self, word: u64) -> bool {
        let b = self.bit(word);
        self.filter[b / 64].load(Ordering::Relaxed) & (1 << (b % 64)) != 0
    }
}

/// The ranks, ascending, of the points that have another point within tolerance.
/// `order` holds (first corner, node) by rank, every node of which `occupancy` noted. A
/// point shares its cell with another when `occupancy` says so; a neighbouring cell is
/// looked up only when the filter says it may hold a point.
fn crowded_ranks(grid: &Grid, order: &[u64], occupancy: Option<&Occupancy>) -> Vec<usize> {
    let Some(occupancy) = occupancy else {
        return Vec::new();
    };
    let point = |n: u32| grid.nodes[n as usize].point();
    (0..order.len())
        .into_par_iter()
        .filter(|&r| {
            let n = order[r] as u32;
            let p = point(n);
            let mut other = false;
            if occupancy.shares_cell[n as usize].load(Ordering::Relaxed) {
                grid.for_each_near(p, |m| other |= m != n);
                return other;
            }
            grid.cells
                .for_each_neighbour(p, grid.cells.key(p), |k, word| {
                    if !other && occupancy.may_hold(word) {
                        let (_, s) = grid.find(k, mix(word));
                        other = grid.chain(s).any(|m| grid.cells.near(point(m), p));
                    }
                });
            other
        })
        .collect()
}

/// Builds a mesh from triangles given by their corners, one corner at a time, welding by
/// the rule of the module documentation.
pub struct MeshBuilder {
    grid: Grid,
    triangles: Vec<[u32; 3]>,
}

impl MeshBuilder {
    /// A builder welding within `tolerance` mm (0 welds only identical points).
    pub fn new(tolerance: f64) -> Self {
        Self::with_capacity(tolerance, 0)
    }

    /// A builder with room for `triangles` triangles.
    pub fn with_capacity(tolerance: f64, triangles: usize) -> Self {
        let mut grid = Grid::new(tolerance);
        grid.reserve(triangles / 2 + triangles / 32 + 16);
        MeshBuilder {
            grid,
            triangles: Vec::with_capacity(triangles),
        }
    }

    /// The index of the vertex at `p`: the lowest-numbered vertex within tolerance, or a
    /// new one.
    pub fn vertex(&mut self, p: DVec3) -> u32 {
        let mut best = NONE;
        self.grid.for_each_near(p, |n| best = best.min(n));
        if best != NONE {
            return best;
        }
        self.grid.reserve(1);
        let fresh = self.grid.issued.fetch_add(1, Ordering::Relaxed) as u32;
        let (n, used) = self.grid.insert_exact(p, fresh, fresh);
        debug_assert!(used && n == fresh);
        n
    }

    /// Adds a triangle by its corners.
    pub fn add_triangle(&mut self, a: DVec3, b: DVec3, c: DVec3) {
        let t = [self.vertex(a), self.vertex(b), self.vertex(c)];
        self.triangles.push(t);
    }

    /// Number of triangles added so far.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// The welded mesh.
    pub fn finish(self) -> Mesh {
        let issued = self.grid.issued.into_inner();
        let vertices = self.grid.nodes[..issued].iter().map(Node::point).collect();
        Mesh::new(vertices, self.triangles)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// An open n × n height field on a grid of `step`, offset by `origin`, as a soup.
    fn height_field(n: usize, step: f64, origin: DVec3) -> Vec<[DVec3; 3]> {
        let p = |i: usize, j: usize| {
            let (x, y) = (i as f64 * step, j as f64 * step);
            origin + DVec3::new(x, y, (x * 0.3).sin() + (y * 0.2).cos())
        };
        let mut soup = Vec::new();
        for j in 0..n {
            for i in 0..n {
                soup.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                soup.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        soup
    }

    fn sequential(soup: &[[DVec3; 3]], tol: f64) -> Mesh {
        let mut b = MeshBuilder::new(tol);
        for t in soup {
            b.add_triangle(t[0], t[1], t[2]);
        }
        b.finish()
    }

    fn parallel_in(threads: usize, soup: &[[DVec3; 3]], tol: f64, batch: usize) -> Mesh {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut w = ParallelWelder::new(tol, 0);
            for b in soup.chunks(batch) {
                w.add(b);
            }
            w.finish()
        })
    }

    /// Clusters of points around centres, some straddling cell borders: each centre is a
    /// cell corner nudged by less than the tolerance, and its copies lie within
    /// `spread` × tolerance of it.
    fn clustered_soup(seed: u64, triangles: usize, tol: f64, spread: f64) -> Vec<[DVec3; 3]> {
        let mut rnd = rng(seed);
        let cell = CELL_TOLERANCES * tol;
        let centres: Vec<DVec3> = (0..triangles)
            .map(|_| {
                let c = DVec3::new(rnd(), rnd(), rnd()) * 40.0;
                let snapped = (c / cell).round() * cell;
                snapped + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * tol
            })
            .collect();
        let mut corner = || {
            let c = centres[(rnd() * centres.len() as f64) as usize];
            c + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * spread * tol
        };
        (0..triangles)
            .map(|_| [corner(), corner(), corner()])
            .collect()
    }

    #[test]
    fn parallel_weld_equals_sequential_for_1_2_and_4_threads() {
        let tol = 1e-3;
        let sphere: Vec<[DVec3; 3]> = crate::geom::mesh::sphere_mesh(DVec3::ZERO, 5.0, 90)
            .triangle_corners()
            .collect();
        // Corners drawn from a few random points: shared vertices with no locality, more
        // distinct points than a task's cache of recent points holds.
        let mut rnd = rng(3);
        let points: Vec<DVec3> = (0..9000)
            .map(|_| DVec3::new(rnd(), rnd(), rnd()) * 10.0)
            .collect();
        let mut pick = || points[(rnd() * points.len() as f64) as usize];
        let random: Vec<[DVec3; 3]> = (0..20_000).map(|_| [pick(), pick(), pick()]).collect();
        let cases = [
            height_field(40, 0.1, DVec3::ZERO),
            // Rows longer than the cache of recent points, over more than one task.
            height_field(190, 0.1, DVec3::ZERO),
            sphere,
            random,
            clustered_soup(1, 3000, tol, 0.5),
            // Spread wider than the tolerance: chains of near points, resolved in order.
            clustered_soup(2, 3000, tol, 3.0),
        ];
        for (k, soup) in cases.iter().enumerate() {
            let expected = sequential(soup, tol);
            for threads in [1, 2, 4] {
                for batch in [soup.len(), 777] {
                    let got = parallel_in(threads, soup, tol, batch);
                    assert_eq!(got, expected, "case {k}, {threads} threads, batch {batch}");
                }
            }
        }
    }

    /// An `nx` × `ny` height field on a 0.1 mm grid, rows of `nx` cells written one after
    /// another as exporters do, corners rounded to `f32`; with `jitter` > 0, a third of
    /// the corners moved by up to `jitter` in each coordinate (near their vertex, not on it).
    fn wide_rows(nx: usize, ny: usize, jitter: f64, seed: u64) -> Vec<[DVec3; 3]> {
        let mut rnd = rng(seed);
        let p = |i: usize, j: usize| {
            let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
            DVec3::new(x, y, (x * 0.3).sin() + (y * 0.2).cos())
                .as_vec3()
                .as_dvec3()
        };
        let mut corner = |q: DVec3| {
            if jitter > 0.0 && rnd() < 1.0 / 3.0 {
                q + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 2.0 * jitter
            } else {
                q
            }
        };
        let mut soup = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
                soup.push([corner(a), corner(b), corner(c)]);
                soup.push([corner(a), corner(c), corner(d)]);
            }
        }
        soup
    }

    #[test]
    fn the_cache_of_recent_points_changes_no_answer_on_wide_rows_near_points_and_shuffles() {
        // Rows of 600 cells (their vertices come back 1200 triangles later, across task
        // borders), exact repeats mixed with repeats within the tolerance but not equal
        // (which the cache must leave to the table), and the same shuffled (no locality).
        let tol = 1e-3;
        let exact = wide_rows(600, 12, 0.0, 1);
        let near = wide_rows(600, 12, 0.4 * tol / 3f64.sqrt(), 2);
        let mut shuffled = near.clone();
        let mut rnd = rng(4);
        for i in (1..shuffled.len()).rev() {
            shuffled.swap(i, (rnd() * (i + 1) as f64) as usize);
        }
        let cases = [(&exact, tol), (&exact, 0.0), (&near, tol), (&shuffled, tol)];
        for (k, &(soup, tol)) in cases.iter().enumerate() {
            let expected = sequential(soup, tol);
            if k < 2 {
                assert_eq!(expected.vertices.len(), 601 * 13, "case {k}");
            }
            for threads in [1, 2, 4] {
                for batch in [soup.len(), 5000] {
                    let got = parallel_in(threads, soup, tol, batch);
                    assert_eq!(got, expected, "case {k}, {threads} threads, batch {batch}");
                }
            }
        }
    }

    #[test]
    fn a_cache_hit_at_an_earlier_corner_lowers_the_first_corner_as_the_table_would() {
        // One thread welding the second half of a soup before the first (work stealing may
        // order a thread's tasks so): the points the first half shares with the second are
        // answered by the cache, and their first corners must still come down to the
        // first half's corners, as inserting each corner into the table would leave them.
        let soup = wide_rows(40, 20, 0.0, 0);
        let grid = {
            let mut g = Grid::new(1e-5);
            g.reserve(soup.len() * 3 + 2 * NODE_BLOCK);
            g
        };
        let mut seen = RecentPoints::new(RECENT);
        let mut block = NodeBlock::default();
        let mut probes = Vec::new();
        let mut out = vec![[NONE; 3]; soup.len()];
        let half = soup.len() / 2 + 3;
        for range in [half..soup.len(), 0..half] {
            let mut start = range.start;
            while start < range.end {
                let end = (start + PROBE_BLOCK).min(range.end);
                weld_block(
                    &grid,
                    &mut seen,
                    &mut block,
                    &mut probes,
                    start,
                    &mut out[start..end],
                    |t| soup[t],
                );
                start = end;
            }
        }
        block.retire(&grid);
        let bits = |p: DVec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let mut lowest = std::collections::HashMap::new();
        for (t, c) in soup.iter().enumerate() {
            for (a, &p) in c.iter().enumerate() {
                let corner = (t * 3 + a) as u32;
                lowest.entry(bits(p)).or_insert(corner);
            }
        }
        let mut nodes = std::collections::HashSet::new();
        for (t, c) in soup.iter().enumerate() {
            for (a, &p) in c.iter().enumerate() {
                let node = &grid.nodes[out[t][a] as usize];
                assert_eq!(node.point(), p, "corner {t}.{a}");
                let first = node.first.load(Ordering::Relaxed);
                assert_eq!(first, lowest[&bits(p)], "corner {t}.{a}");
                nodes.insert(out[t][a]);
            }
        }
        assert_eq!(nodes.len(), lowest.len());
        assert_eq!(lowest.len(), 41 * 21);
    }

    #[test]
    fn joined_points_are_numbered_alike_across_numbering_chunks_for_1_and_2_threads() {
        // About 180k distinct corners, most joined to others: ranks span several
        // numbering chunks, and joins reach back across chunk borders.
        let tol = 1e-3;
        let soup = clustered_soup(5, 60_000, tol, 2.0);
        let expected = sequential(&soup, tol);
        assert!(
            expected.vertices.len() > NUMBER_CHUNK,
            "{}",
            expected.vertices.len()
        );
        assert!(
            expected.vertices.len() < 150_000,
            "{}",
            expected.vertices.len()
        );
        for threads in [1, 2] {
            assert_eq!(
                parallel_in(threads, &soup, tol, soup.len()),
                expected,
                "{threads}"
            );
        }
    }

    #[test]
    fn height_fields_weld_to_the_analytic_vertex_count_on_and_off_the_grid() {
        // An n × n field has (n + 1)² vertices and 2n² triangles, wherever the grid lies
        // relative to the weld cells.
        let n = 50;
        for origin in [
            DVec3::ZERO,
            DVec3::new(0.0123456, -3.21e-5, 7.7e-6),
            DVec3::new(-1234.5678, 987.654321, -0.5),
        ] {
            for step in [0.1, 1.0 / 3.0, 8e-5] {
                let m = Mesh::from_soup(&height_field(n, step, origin), 1e-5);
                assert_eq!(m.vertices.len(), (n + 1) * (n + 1), "{origin} {step}");
                assert_eq!(m.triangles.len(), 2 * n * n);
            }
        }
    }

    #[test]
    fn points_within_tolerance_across_every_face_edge_and_corner_of_a_cell_weld() {
        let tol = 1e-3;
        let cell = CELL_TOLERANCES * tol;
        let origin = DVec3::new(3.0, -5.0, 7.0) * cell;
        for dir in 0..27 {
            let d = DVec3::new(
                (dir % 3) as f64 - 1.0,
                ((dir / 3) % 3) as f64 - 1.0,
                (dir / 9) as f64 - 1.0,
            );
            if d == DVec3::ZERO {
                continue;
            }
            // The centre of the cell's face, edge or corner in direction d; a point just
            // inside the cell and one just beyond, 0.9 tolerance apart, and one 1.1
            // tolerance from the first.
            let border = origin + (d * 0.5 + 0.5) * cell;
            let u = d.normalize();
            let inside = border - u * 0.45 * tol;
            let outside = border + u * 0.45 * tol;
            let far = inside + u * 1.1 * tol;
            let mut b = MeshBuilder::new(tol);
            let i = b.vertex(inside);
            assert_eq!(b.vertex(outside), i, "direction {d}");
            assert_ne!(b.vertex(far), i, "direction {d}");
            let m = Mesh::from_soup(&[[inside, outside, far]], tol);
            assert_eq!(m.triangles[0], [0, 0, 1], "direction {d}");
        }
    }

    #[test]
    fn a_corner_joins_the_lowest_numbered_vertex_within_tolerance() {
        let tol = 1.0;
        let mut b = MeshBuilder::new(tol);
        let a = b.vertex(DVec3::new(0.0, 0.0, 0.0));
        let c = b.vertex(DVec3::new(1.8, 0.0, 0.0));
        // Within tolerance of both: the older one wins, even though c is nearer.
        assert_eq!(b.vertex(DVec3::new(0.9, 0.0, 0.0)), a);
        assert_eq!(b.vertex(DVec3::new(1.5, 0.0, 0.0)), c);
        let soup = [[
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.8, 0.0, 0.0),
            DVec3::new(0.9, 0.0, 0.0),
        ]];
        assert_eq!(Mesh::from_soup(&soup, tol).triangles[0], [0, 1, 0]);
    }

    #[test]
    fn zero_tolerance_welds_equal_points_only_and_signed_zeros_are_equal() {
        let soup = [
            [DVec3::ZERO, DVec3::X, DVec3::Y],
            [
                DVec3::new(-0.0, 0.0, -0.0),
                DVec3::X,
                DVec3::new(0.0, 1.0 + 1e-15, 0.0),
            ],
        ];
        let m = Mesh::from_soup(&soup, 0.0);
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 1, 3]]);
        assert_eq!(m, sequential(&soup, 0.0));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// The parallel weld is the sequential rule, for any batching and thread count.
        #[test]
        fn parallel_weld_is_the_sequential_rule(
            seed in any::<u64>(),
            n in 1usize..400,
            spread in 0.1f64..4.0,
            batch in 1usize..300,
            threads in 1usize..5,
        ) {
            let tol = 1e-2;
            let soup = clustered_soup(seed, n, tol, spread);
            prop_assert_eq!(parallel_in(threads, &soup, tol, batch), sequential(&soup, tol));
        }
    }
}
