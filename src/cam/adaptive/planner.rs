//! The engagement-controlled stepper behind adaptive clearing: the tool is advanced in
//! short steps, each step's direction found by bisection on the turning angle so that
//! the front half of the cutter's circle meets at most the target angle of material,
//! measured as the simulator's certificate measures it.
//!
//! **The model.** A grid over the tool-centre domain (grown by the tool radius R) holds,
//! at each node, the distance to the nearest tool-centre position cut so far (filled in
//! as segments are cut, within R + 2 cells of them) and the signed distance to the
//! domain's boundary (positive inside). A point meets material when it lies in the
//! stock's XY box and its distance to the cut path exceeds R (bilinear between the nodes,
//! exact to the nodes' nearest segments where the interpolation's bound at the point, at
//! most h / √2, does not settle it and a crease between two passes would read an uncut
//! cusp as cut):
//! the cut region is the union of the cutter's discs along the path, as in the dexel
//! stock. A pose's engagement is the angle of the front half of the circle of radius R
//! (within 90° of the direction of travel) whose points meet material; the circle is
//! sampled every 3° and each change between material and cleared refined by bisection,
//! so the figure does not carry the sampling's quantisation.
//!
//! **A step** from centre c heading d: the turn α towards the material side (right of
//! travel when climbing) is the largest for which the step end stays in the domain
//! and both the pose at c heading the new way and the pose at the step end meet at most
//! the target (bisection between a feasible and an infeasible turn); after a step of
//! the same pass the pose at c is not measured again, since the step before held the
//! target there and what the turn adds lies where that step cut. Where the engagement
//! can peak between the ends (the end meets a second run of material, or the turn is
//! sharp), poses along the step are asked too ([`Planner::best_turn`]). A pass ends when
//! no turn is feasible, or after 2 R of travel (R before it has cut) or half a turn
//! meeting (almost) nothing.
//! Stamping a step visits only the nodes it can bring nearer (ahead of its start,
//! within reach per row); the boundary distances the helix search needs are computed
//! once per node.
//!
//! **Passes.** Where the domain runs past the stock (an open side), a pass starts in air
//! at a node just beyond the stock's edge that no path has come near, beside material
//! still uncut, heading along the edge with the stock on the cutting side; only a region
//! no open side and no front reaches starts on a helix bored where it is widest. Each
//! next pass starts at the cut-path point nearest to material still left (a node
//! farther than R + `LEFT_EPS` R from the path, within reach of the domain) nearest the
//! tool, heading along the cleared boundary. The link to it stays at feed when the
//! planner's own measure keeps it within the target, else the linker lifts. Material
//! that no centre in the domain reaches and starts that cut nothing are given up and
//! reported; a region no front reaches gets its own helix. A pass that has cut nothing
//! yet stops after R of air (2 R once it has cut), and the nodes that would start the
//! same futile pass again (the same start point, much the same direction) are given up
//! with it until the retries. Material beyond the domain's boundary, which only the
//! cutter's side reaches from a centre on the boundary, is not started from while
//! other material is: the fronts touch the walls only at the nodes they clear and leave
//! scallops between them, and started from one by one those cost thousands of short
//! passes. When the fronts are done, every loop of the domain is followed once with the
//! walls on the cutting side, where each step holds the target; what that leaves is
//! started from as any other material, and the walls are followed again at the end if
//! anything was cut after them.

use super::frontier::Frontier;
use crate::geom::region::{segment_distance, segment_nearest, Region};
use crate::geom::{ceil_i, floor_i, Aabb2, DVec2};
use std::cell::RefCell;
use std::f64::consts::FRAC_PI_2;

/// Material thinner than this fraction of R beside the cut path counts as cleared.
pub const LEFT_EPS: f64 = 0.01;

/// Material given up thinner than this fraction of R beside the cut path is not
/// reported (slivers on the walls beside the rounded corners).
pub const REPORT_EPS: f64 = 0.05;

/// Chord tolerance of the domain's boundary, in tool radii. Chords cut into an island's
/// rounding (an arc bulging into the domain) by up to this, so a centre on the boundary
/// cuts that deep into the island: 0.003 mm at R = 3. The arcs fitted to the path may
/// stray up to 1.6 times the fitting tolerance from its chords (0.016 mm at 0.01), so
/// together they keep within a verification's 0.02 mm gouge tolerance (0.02 R took
/// 0.05 mm off an island's corner, and 0.002 R with a stray arc 0.021 mm).
const CHORD: f64 = 0.001;

/// A wall run starts only where the path came within this fraction of R: the tool
/// goes straight down there, into cleared material.
const ENTRY_EPS: f64 = 0.02;

/// Path points apart within which the nodes of a cell see one stretch of one pass, whose
/// distance interpolates well (no crease between passes).
const CREASE_SPAN: u32 = 4;

/// Rounds of retrying the starts given up.
const RETRIES: usize = 3;

/// Samples of the front half circle.
const RING: usize = 60;

/// A disc where no point meets material. It stays so: the cut path only grows, so the
/// distances to it only fall.
#[derive(Debug, Clone, Copy)]
struct Clear {
    at: DVec2,
    /// Squared radius; negative for none.
    r2: f64,
}

impl Clear {
    const NONE: Clear = Clear {
        at: DVec2::ZERO,
        r2: -1.0,
    };

    #[inline]
    fn holds(&self, q: DVec2) -> bool {
        q.distance_squared(self.at) <= self.r2
    }
}

/// The poses a step tries: where the step ends, at its start heading the new way, and
/// along it (see [`Planner::best_turn`]).
#[derive(Debug, Clone, Copy)]
enum Pose {
    End = 0,
    Start = 1,
    Along = 2,
}

/// Where along a step (fractions of it) its poses are asked when its end meets more
/// than one run of material ([`Planner::best_turn`]).
const ALONG: [f64; 4] = [0.125, 0.25, 0.5, 0.75];

/// Where along a step its poses are asked when it turns by more than 30° ([`TURN_COS`])
/// and its end meets one run ([`Planner::best_turn`]).
const ALONG_TURNED: [f64; 2] = [0.25, 0.5];

/// Cosine of the turn (30°) beyond which a step's poses [`ALONG_TURNED`] are asked.
const TURN_COS: f64 = 0.866_025_403_784_438_6;

/// Nodes of the grid: origin, spacing and size.
#[derive(Debug, Clone, Copy)]
struct Grid {
    origin: DVec2,
    h: f64,
    nx: usize,
    ny: usize,
}

impl Grid {
    fn node(&self, k: usize) -> DVec2 {
        self.at(k % self.nx, k / self.nx)
    }

    /// The node in column `i`, row `j`.
    #[inline]
    fn at(&self, i: usize, j: usize) -> DVec2 {
        self.origin + DVec2::new(i as f64, j as f64) * self.h
    }

    /// The cell holding `p`: its lower left node and `p`'s place in it (0..1 each way),
    /// if the cell lies on the grid.
    #[inline]
    fn cell(&self, p: DVec2) -> Option<(usize, f64, f64)> {
        let q = (p - self.origin) / self.h;
        if !(q.x >= 0.0 && q.y >= 0.0) {
            return None;
        }
        // Truncation is the floor here (non-negative), without a libm call; through i32,
        // whose conversion is one instruction (beyond it saturates, off the grid).
        let (i, j) = (q.x as i32 as usize, q.y as i32 as usize);
        if i + 1 >= self.nx || j + 1 >= self.ny {
            return None;
        }
        Some((j * self.nx + i, q.x - i as f64, q.y - j as f64))
    }

    /// Bilinear value of `f` in the cell `(k, tx, ty)` ([`Grid::cell`]); `outside` where
    /// a corner node is infinite.
    #[inline]
    fn bilinear(&self, f: &[f32], (k, tx, ty): (usize, f64, f64), outside: f64) -> f64 {
        let v = [f[k], f[k + 1], f[k + self.nx], f[k + self.nx + 1]];
        if !(v[0] + v[1] + v[2] + v[3]).is_finite() {
            return outside;
        }
        let a = v[0] as f64 * (1.0 - tx) + v[1] as f64 * tx;
        let b = v[2] as f64 * (1.0 - tx) + v[3] as f64 * tx;
        a * (1.0 - ty) + b * ty
    }

    /// Bilinear value of `f` at `p`; `outside` off the grid, and where a corner node is
    /// infinite.
    #[inline]
    fn sample(&self, f: &[f32], p: DVec2, outside: f64) -> f64 {
        self.cell(p)
            .map_or(outside, |c| self.bilinear(f, c, outside))
    }

    /// The four nodes of the cell whose lower left node is `k` (row-major: lower left,
    /// lower right, upper left, upper right).
    fn corners(&self, k: usize) -> [usize; 4] {
        [k, k + 1, k + self.nx, k + self.nx + 1]
    }

    /// Node index range of the box `lo..hi`, clamped to the grid.
    fn span(&self, lo: DVec2, hi: DVec2) -> (usize, usize, usize, usize) {
        let (i0, i1) = self.columns(lo.x, hi.x);
        let (j0, j1) = axis_range(
            (lo.y - self.origin.y) / self.h,
            (hi.y - self.origin.y) / self.h,
            self.ny,
        );
        (i0, i1, j0, j1)
    }

    /// Column range of the nodes with x in `lo..hi`, clamped to the grid.
    #[inline]
    fn columns(&self, lo: f64, hi: f64) -> (usize, usize) {
        axis_range(
            (lo - self.origin.x) / self.h,
            (hi - self.origin.x) / self.h,
            self.nx,
        )
    }
}

/// The most material-ward turn within ± `span` that `allowed` allows, with what it
/// answered: a turn allowed with one not allowed at most `span` / 128 beyond it (or
/// `span` itself). `guess` (the turn of the step before: the boundary moves little from
/// step to step) is tried first and the bracket grown from it by doubling from 4/128 of
/// the span; with none (the pass's first step), the bracket is found at fixed fractions
/// of the span.
fn search_turn<T: Copy>(
    span: f64,
    guess: Option<f64>,
    allowed: impl Fn(f64) -> Option<T>,
) -> Option<(f64, T)> {
    let tol = span / 128.0;
    let try_at = |a: f64| allowed(a).map(|t| (a, t));
    let (mut lo, mut a_hi) = match guess {
        Some(g) => {
            let g = g.clamp(-span, span);
            let mut delta = 4.0 * tol;
            match try_at(g) {
                Some(mut lo) => loop {
                    if lo.0 >= span {
                        return Some(lo);
                    }
                    let a = (lo.0 + delta).min(span);
                    match try_at(a) {
                        Some(t) => lo = t,
                        None => break (lo, a),
                    }
                    delta *= 2.0;
                },
                None => {
                    let mut hi = g;
                    loop {
                        if hi <= -span {
                            return None;
                        }
                        let a = (hi - delta).max(-span);
                        if let Some(t) = try_at(a) {
                            break (t, hi);
                        }
                        hi = a;
                        delta *= 2.0;
                    }
                }
            }
        }
        None => {
            let lo = [-1.0, -0.5, 0.0, 0.5]
                .into_iter()
                .find_map(|f| try_at(f * span))?;
            if let Some(t) = try_at(span) {
                return Some(t);
            }
            (lo, span)
        }
    };
    while a_hi - lo.0 > tol {
        let m = 0.5 * (lo.0 + a_hi);
        match try_at(m) {
            Some(t) => lo = t,
            None => a_hi = m,
        }
    }
    Some(lo)
}

/// The nodes ⌈lo⌉ to ⌊hi⌋ (in node steps from the first) of an axis of `n`, clamped to it.
#[inline]
fn axis_range(lo: f64, hi: f64, n: usize) -> (usize, usize) {
    let n = n as i64;
    (
        ceil_i(lo).clamp(0, n) as usize,
        floor_i(hi).saturating_add(1).clamp(0, n) as usize,
    )
}

/// Whether a node at distance `cut` from the cut path, `reachable` by a centre in the
/// domain, holds material still to cut by a tool of radius `r`.
#[inline]
fn holds_material(cut: f32, reachable: bool, r: f64) -> bool {
    cut as f64 > r * (1.0 + LEFT_EPS) && reachable
}

/// Ends the piece being built: `path` is kept as a piece when it has a move, and left
/// empty.
fn end_piece(pieces: &mut Vec<Piece>, path: &mut Vec<DVec2>) {
    if path.len() > 1 {
        pieces.push(Piece::Path(std::mem::take(path)));
    }
    path.clear();
}

/// Hands the finished `pieces` on to `finished`, each with its place (`handed` counts
/// those handed on before).
fn hand_on(pieces: &mut Vec<Piece>, handed: &mut usize, finished: &mut impl FnMut(usize, Piece)) {
    for piece in pieces.drain(..) {
        finished(*handed, piece);
        *handed += 1;
    }
}

/// Distance from `p` to the box `b` (0 inside).
fn box_distance(p: DVec2, b: Aabb2) -> f64 {
    p.distance(p.clamp(b.min, b.max))
}

/// What the planner is asked for.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// Tool radius.
    pub r: f64,
    /// Engagement the steps hold (degrees).
    pub target_deg: f64,
    /// Largest helix radius.
    pub helix_radius: f64,
    /// Material on the right of travel (climb milling).
    pub climb: bool,
}

/// One planned piece of a face's clearing, in XY.
#[derive(Debug, Clone, PartialEq)]
pub enum Piece {
    /// Bore a helix of radius `radius` about `center`; the next path starts at
    /// `center + (radius, 0)`, heading +Y.
    Helix { center: DVec2, radius: f64 },
    /// A path at feed, entered straight down at its first point (inside cleared
    /// material).
    Path(Vec<DVec2>),
}

/// The outcome of planning one face (its pieces are handed on as they are finished:
/// [`Planner::plan_with`]).
#[derive(Debug)]
pub struct Planned {
    /// What could not be cut, said for the report.
    pub uncut: Vec<String>,
    /// Where the planned path's cutter swept.
    pub swept: Swept,
}

/// Where a face's planned path swept the cutter: its distance field, kept after planning
/// so that a level below can ask whether a place was cleared above it.
#[derive(Debug)]
pub struct Swept {
    grid: Grid,
    cut: Vec<f32>,
    r: f64,
}

impl Swept {
    /// True when the cutter's disc surely swept `p`: the path within R of it by a cell's
    /// margin (the interpolated distance may be off by that much), so a place at the
    /// edge of what was swept does not count.
    pub fn cleared(&self, p: DVec2) -> bool {
        self.grid.sample(&self.cut, p, f64::INFINITY) <= self.r - self.grid.h
    }
}

/// The stepper's state for one face.
pub struct Planner<'a> {
    s: Settings,
    domain: &'a Region,
    grid: Grid,
    stock: Aabb2,
    step: f64,
    /// Distance to the cut path (infinite beyond R + 2 cells).
    cut: Vec<f32>,
    /// Index into `pts` of the nearest cut-path point.
    near: Vec<u32>,
    /// Signed distance to the domain boundary, clamped to ± `band`.
    sdf: Vec<f32>,
    /// Per node: stock that a centre in the domain reaches (on the stock, nearer the
    /// domain than R).
    reachable: Vec<bool>,
    band: f64,
    /// Nodes given up.
    given_up: Vec<bool>,
    /// Nodes stamped at least once (candidates for the next start).
    frontier: Frontier,
    /// The longest segment of the cut path.
    longest: f64,
    pts: Vec<DVec2>,
    /// Per point of `pts`: whether the segment from the point before it was cut (a pass
    /// or helix starts with a point of its own).
    joined: Vec<bool>,
    /// Index in `pts` of the end of the segment stamped last.
    last_stamped: Option<u32>,
    /// Distance to the domain boundary at every fourth node of every fourth row
    /// (NaN: not computed yet).
    deep: Vec<f64>,
    /// Unit offsets of the front half circle in the frame (forward, left).
    ring: [DVec2; RING],
    /// Per kind of pose and ring sample, the last clear disc that covered the sample:
    /// the poses a step tries lie close together, and so do the steps, so a sample
    /// inside it needs no reading (speed only: every disc is clear for good).
    clear: [RefCell<[Clear; RING]>; 3],
    target: f64,
}

impl<'a> Planner<'a> {
    /// A planner over `domain` (the tool-centre region) for stock whose XY extent is
    /// `stock`; `None` when the grid would not fit in memory.
    pub fn new(s: Settings, domain: &'a Region, stock: Aabb2) -> Option<Planner<'a>> {
        let r = s.r;
        let b = domain.bounds();
        let mut h = r / 8.0;
        let margin = r + 3.0 * h;
        let span = b.max - b.min + DVec2::splat(2.0 * margin);
        while (span.x / h + 2.0) * (span.y / h + 2.0) > 2.0e7 {
            h *= 1.25;
        }
        if (span.x / h + 2.0) * (span.y / h + 2.0) > 2.0e7 || !h.is_finite() {
            return None;
        }
        let margin = r + 3.0 * h;
        let grid = Grid {
            origin: b.min - DVec2::splat(margin),
            h,
            nx: ((b.max.x - b.min.x + 2.0 * margin) / h).ceil() as usize + 2,
            ny: ((b.max.y - b.min.y + 2.0 * margin) / h).ceil() as usize + 2,
        };
        let n = grid.nx * grid.ny;
        let band = r + 3.0 * h;
        let step = r / 8.0;
        let ring = std::array::from_fn(|j| {
            DVec2::from_angle(-FRAC_PI_2 + (j as f64 + 0.5) * (2.0 * FRAC_PI_2 / RING as f64))
        });
        let mut p = Planner {
            s,
            domain,
            grid,
            stock,
            step,
            cut: vec![f32::INFINITY; n],
            near: vec![u32::MAX; n],
            sdf: Vec::new(),
            reachable: Vec::new(),
            band,
            given_up: vec![false; n],
            frontier: Frontier::new(grid.nx, grid.ny),
            longest: 0.0,
            pts: Vec::new(),
            joined: Vec::new(),
            last_stamped: None,
            deep: vec![f64::NAN; grid.nx.div_ceil(4) * grid.ny.div_ceil(4)],
            ring,
            clear: std::array::from_fn(|_| RefCell::new([Clear::NONE; RING])),
            target: s.target_deg,
        };
        p.sdf = p.signed_distance();
        p.reachable = (0..n)
            .map(|k| {
                let q = grid.node(k);
                -(p.sdf[k] as f64) < r * (1.0 - LEFT_EPS)
                    && q.x >= stock.min.x
                    && q.y >= stock.min.y
                    && q.x <= stock.max.x
                    && q.y <= stock.max.y
            })
            .collect();
        Some(p)
    }

    /// Signed distance to the domain boundary at every node, within ± `band`.
    fn signed_distance(&self) -> Vec<f32> {
        let g = self.grid;
        let inside = super::rasterise(self.domain, g.origin, g.h, g.nx, g.ny);
        let mut d = vec![self.band as f32; g.nx * g.ny];
        for pl in self.domain.to_polylines(CHORD * self.s.r) {
            for k in 0..pl.len() {
                let (a, b) = (pl[k], pl[(k + 1) % pl.len()]);
                let (i0, i1, j0, j1) = g.span(
                    a.min(b) - DVec2::splat(self.band),
                    a.max(b) + DVec2::splat(self.band),
                );
                for j in j0..j1 {
                    for i in i0..i1 {
                        let q = j * g.nx + i;
                        let dist = segment_distance(g.node(q), a, b);
                        if (dist as f32) < d[q] {
                            d[q] = dist as f32;
                        }
                    }
                }
            }
        }
        for (v, &inn) in d.iter_mut().zip(&inside) {
            if !inn {
                *v = -*v;
            }
        }
        d
    }

    /// True when `p` lies in the domain (as its boundary's chords bound it: [`CHORD`]).
    fn inside(&self, p: DVec2) -> bool {
        self.grid.sample(&self.sdf, p, -self.band) >= 0.0
    }

    /// True when `q` meets material: when its distance from the cut path is above R.
    ///
    /// The grid's bilinear distance f at `q` is a weighted mean of its cell's node
    /// values, each a true distance, and the true distance D is 1-Lipschitz, so
    /// |f − D| ≤ Σ wₖ |q − nₖ| ≤ h √(tx (1 − tx) + ty (1 − ty)) (by Jensen: the weighted
    /// squares sum to that), at most h / √2 at a cell's centre and nothing at a node.
    /// Where f is farther from R than that, it answers; nearer, where the nodes' nearest
    /// path points disagree (the crease between two passes, where interpolation reads the
    /// uncut cusp as cut), the distance is taken exactly to the segments at the cell's
    /// nodes' nearest points.
    fn material(&self, q: DVec2) -> bool {
        self.reading(q).0
    }

    /// [`Planner::material`] at `q`, and a radius round `q` within which no point meets
    /// material (0 when the reading does not bound it).
    ///
    /// Where the bilinear distance f reads below R − h / √2 (so that `material` answers
    /// from it alone), no point within (R − h / √2 − f) / √2 meets material: within the
    /// cells whose nodes are all finite, f is √2-Lipschitz (its node values are true
    /// distances, so each cell's edge differences are at most h, and |∂x f| + |∂y f| ≤ 2
    /// bounds the slope by √2); and a straight line from q cannot reach a cell with an
    /// infinite node first, since where it would (within √2 h of a node farther than
    /// R + 2 h, so at a true distance of at least R + 2 h − √2 h) the interpolation reads
    /// at least R + 2 h − √2 h − h / √2 > R − h / √2.
    #[inline]
    fn reading(&self, q: DVec2) -> (bool, f64) {
        if !(q.x >= self.stock.min.x
            && q.y >= self.stock.min.y
            && q.x <= self.stock.max.x
            && q.y <= self.stock.max.y)
        {
            return (false, 0.0);
        }
        let r = self.s.r;
        let h = self.grid.h;
        let Some(cell) = self.grid.cell(q) else {
            return (true, 0.0);
        };
        let d = self.grid.bilinear(&self.cut, cell, f64::INFINITY);
        // How far f lies from R, less the f32 node values' rounding (far below the
        // bounds' own slack).
        let off = (d - r).abs() - 1e-6 * r;
        let loose = std::f64::consts::FRAC_1_SQRT_2 * h;
        if off > loose {
            let reach = if d < r {
                (off - loose) * std::f64::consts::FRAC_1_SQRT_2
            } else {
                0.0
            };
            return (d > r, reach);
        }
        // The interpolation's own bound at q.
        let (_, tx, ty) = cell;
        if off > 0.0 && off * off > h * h * (tx * (1.0 - tx) + ty * (1.0 - ty)) {
            return (d > r, 0.0);
        }
        (self.exactly_beyond_r(q, cell.0).unwrap_or(d > r), 0.0)
    }

    /// Whether `q` is farther than R from the cut path's segments at the nearest points of
    /// the nodes round it (`None` where the nodes see one stretch of one pass, or one
    /// has none).
    ///
    /// The answer is that of comparing the least distance with R; the walk stops at a
    /// squared distance below R² less a margin far beyond its rounding, where the root
    /// of the least square could not be above R.
    fn exactly_beyond_r(&self, q: DVec2, cell: usize) -> Option<bool> {
        let nodes = self.grid.corners(cell);
        let near = nodes.map(|k| self.near[k]);
        if near.contains(&u32::MAX) {
            return None;
        }
        // Nodes that see one stretch of a pass interpolate well; a crease is where they
        // see different passes.
        let (lo, hi) = (near.iter().min()?, near.iter().max()?);
        if hi - lo <= CREASE_SPAN {
            return None;
        }
        let r = self.s.r;
        let surely_within = r * r * (1.0 - 1e-9);
        // On squares, each nearest point once (nodes often share one), one root at the
        // end: the root of the least square is the least root.
        let mut best = f64::INFINITY;
        // The latest pass first: it is the likeliest to be within R.
        let mut near = near;
        near.sort_unstable_by(|a, b| b.cmp(a));
        for (n, &i) in near.iter().enumerate() {
            if n > 0 && near[n - 1] == i {
                continue;
            }
            let i = i as usize;
            best = best.min(q.distance_squared(self.pts[i]));
            if self.joined[i] {
                best = best.min(segment_nearest(q, self.pts[i - 1], self.pts[i]).0);
            }
            if self.joined.get(i + 1) == Some(&true) {
                best = best.min(segment_nearest(q, self.pts[i], self.pts[i + 1]).0);
            }
            if best < surely_within {
                return Some(false);
            }
        }
        Some(best.sqrt() > r)
    }

    /// The engagement (degrees) of the pose at `c` heading `d` (unit); the planner
    /// itself only asks [`Planner::within_target`].
    #[cfg(test)]
    fn engagement(&self, c: DVec2, d: DVec2) -> f64 {
        let r = self.s.r;
        let left = d.perp();
        let mut flags = [false; RING];
        for (f, &u) in flags.iter_mut().zip(&self.ring) {
            *f = self.material(c + r * (d * u.x + left * u.y));
        }
        self.refined(c, d, &flags)
    }

    /// The engagement of the pose at `c` heading `d` from its samples' `flags`: each
    /// change between material and cleared refined by bisection.
    fn refined(&self, c: DVec2, d: DVec2, flags: &[bool; RING]) -> f64 {
        let r = self.s.r;
        let left = d.perp();
        let at = |u: DVec2| c + r * (d * u.x + left * u.y);
        let dth = 180.0 / RING as f64;
        let count = flags.iter().filter(|&&f| f).count();
        if count == 0 {
            return 0.0;
        }
        if count == RING {
            return 180.0;
        }
        // Angle of sample j (degrees from −90).
        let ang = |j: usize| (j as f64 + 0.5) * dth;
        let point = |deg: f64| {
            let a = (deg - 90.0).to_radians();
            at(DVec2::from_angle(a))
        };
        let mut total = 0.0;
        let mut start = if flags[0] { Some(0.0) } else { None };
        for j in 0..RING - 1 {
            if flags[j] == flags[j + 1] {
                continue;
            }
            // Refine the change between samples j and j + 1.
            let (mut lo, mut hi) = (ang(j), ang(j + 1));
            for _ in 0..5 {
                let m = 0.5 * (lo + hi);
                if self.material(point(m)) == flags[j] {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            let x = 0.5 * (lo + hi);
            match start.take() {
                Some(s0) => total += x - s0,
                None => start = Some(x),
            }
        }
        if let Some(s0) = start {
            total += 180.0 - s0;
        }
        total
    }

    /// Whether the engagement of the pose at `c` heading `d` is at most the target: the
    /// answer of `engagement(c, d) <= target`, read from the 3° samples alone where they
    /// settle it. Each refined change lies between its two samples, so a run of material
    /// samples bounds its arc within a sample each side; the samples stop as soon as the
    /// runs seen already exceed the target, and only where the bounds straddle the target
    /// are the changes refined. A sample inside a clear disc (see [`Planner::reading`])
    /// is cleared without a reading: the disc of this pose's last reading, or the one that
    /// covered the same sample when a pose of kind `pose` was asked before.
    fn within_target(&self, c: DVec2, d: DVec2, pose: Pose) -> bool {
        self.runs_within_target(c, d, pose).is_some()
    }

    /// [`Planner::within_target`], and when the pose holds the target how many runs of
    /// material samples it meets.
    fn runs_within_target(&self, c: DVec2, d: DVec2, pose: Pose) -> Option<u32> {
        let r = self.s.r;
        let left = d.perp();
        let dth = 180.0 / RING as f64;
        let ang = |j: usize| (j as f64 + 0.5) * dth;
        // Where a run starting at sample s begins, and one ending at sample e ends.
        let start = |s: usize| {
            if s == 0 {
                (0.0, 0.0)
            } else {
                (ang(s - 1), ang(s))
            }
        };
        let end = |e: usize| {
            if e == RING - 1 {
                (180.0, 180.0)
            } else {
                (ang(e), ang(e + 1))
            }
        };
        // Far above the rounding of the refined sum.
        let slack = 1e-9;
        let (mut lo, mut hi) = (0.0, 0.0);
        let mut open: Option<usize> = None;
        let mut runs = 0;
        let mut flags = [false; RING];
        // Samples inside a clear disc, this pose's last or the one that covered the
        // sample in a pose of this kind before, are cleared without a reading.
        let mut memo = self.clear[pose as usize].borrow_mut();
        let mut cur = Clear::NONE;
        for (j, &u) in self.ring.iter().enumerate() {
            let q = c + r * (d * u.x + left * u.y);
            let m = if cur.holds(q) {
                memo[j] = cur;
                false
            } else if memo[j].holds(q) {
                cur = memo[j];
                false
            } else {
                let (m, reach) = self.reading(q);
                cur = if reach > 0.0 {
                    Clear {
                        at: q,
                        r2: reach * reach,
                    }
                } else {
                    Clear::NONE
                };
                memo[j] = cur;
                m
            };
            flags[j] = m;
            // The least the runs seen so far can measure grows only while one is open.
            match (m, open) {
                (true, None) => {
                    open = Some(j);
                    runs += 1;
                }
                (false, Some(s)) => {
                    lo += end(j - 1).0 - start(s).1;
                    hi += end(j - 1).1 - start(s).0;
                    open = None;
                }
                _ => {}
            }
            if let Some(s) = open {
                if lo + end(j).0 - start(s).1 > self.target + slack {
                    return None;
                }
            }
        }
        if let Some(s) = open {
            lo += 180.0 - start(s).1;
            hi += 180.0 - start(s).0;
        }
        if lo > self.target + slack {
            return None;
        }
        if hi > self.target - slack && self.refined(c, d, &flags) > self.target {
            return None;
        }
        Some(runs)
    }

    /// Records the cut segment `a`–`b` (`ib` is the index of `b` in `pts`); returns
    /// how many nodes of material left it clears.
    ///
    /// Only the nodes that can come nearer are visited: per row, the span within
    /// `reach` of the segment's box, and when `a` ends the segment stamped just before,
    /// only the side ahead of `a` (behind it the nearest point is `a` itself, already
    /// recorded), less a node's margin.
    fn stamp(&mut self, a: DVec2, b: DVec2, ia: u32, ib: u32) -> usize {
        let g = self.grid;
        let r = self.s.r;
        let reach = r + 2.0 * g.h;
        let reach2 = reach * reach * (1.0 + 1e-12);
        let mut cleared = 0;
        let (_, _, j0, j1) = g.span(
            a.min(b) - DVec2::splat(reach),
            a.max(b) + DVec2::splat(reach),
        );
        let ab = b - a;
        let l2 = ab.length_squared();
        let inv_l2 = if l2 > 0.0 { 1.0 / l2 } else { 0.0 };
        let ahead = self.last_stamped == Some(ia) && ab.length() > 1e-9 * r;
        self.last_stamped = Some(ib);
        let (ylo, yhi) = (a.y.min(b.y), a.y.max(b.y));
        let (xlo, xhi) = (a.x.min(b.x), a.x.max(b.x));
        for j in j0..j1 {
            let y = g.origin.y + j as f64 * g.h;
            let dy = (ylo - y).max(y - yhi).max(0.0);
            if dy > reach {
                continue;
            }
            let w = (reach * reach - dy * dy).sqrt();
            let (mut lo, mut hi) = (xlo - w, xhi + w);
            if ahead {
                // (x − a.x) ab.x + (y − a.y) ab.y ≥ −h |ab|, solved for x.
                let rhs = -g.h * ab.length() - (y - a.y) * ab.y;
                if ab.x.abs() > 1e-12 {
                    let xb = a.x + rhs / ab.x;
                    if ab.x > 0.0 {
                        lo = lo.max(xb);
                    } else {
                        hi = hi.min(xb);
                    }
                } else if rhs > 0.0 {
                    continue;
                }
            }
            if lo > hi {
                continue;
            }
            let (i0, i1) = g.columns(lo, hi);
            // The segment's parameter is linear along the row: one product a node.
            let py = y - a.y;
            let row_dot = py * ab.y;
            for i in i0..i1 {
                let k = j * g.nx + i;
                let px = g.origin.x + i as f64 * g.h - a.x;
                let t = ((px * ab.x + row_dot) * inv_l2).clamp(0.0, 1.0);
                let (ex, ey) = (px - ab.x * t, py - ab.y * t);
                let d2 = ex * ex + ey * ey;
                // Most nodes are farther than their recorded distance: settled on the
                // square, with room for the rounding of the root and of f32.
                let old = self.cut[k] as f64 * (1.0 + 1e-6);
                if d2 > reach2 || d2 > old * old {
                    continue;
                }
                let d = d2.sqrt();
                if d <= reach && (d as f32) < self.cut[k] {
                    if !self.cut[k].is_finite() {
                        self.frontier.push(k as u32, i, j);
                    }
                    if d <= r && self.left_at(k) {
                        cleared += 1;
                    }
                    self.cut[k] = d as f32;
                    self.near[k] = if t < 0.5 { ia } else { ib };
                }
            }
        }
        cleared
    }

    /// Cuts from the last path point to `p`; returns the nodes of material it clears.
    fn push_point(&mut self, p: DVec2) -> usize {
        let ib = self.pts.len() as u32;
        let n = match self.pts.last().copied() {
            Some(a) => {
                self.longest = self.longest.max(a.distance(p));
                self.stamp(a, p, ib - 1, ib)
            }
            None => self.stamp(p, p, ib, ib),
        };
        self.joined.push(!self.pts.is_empty());
        self.pts.push(p);
        n
    }

    /// Ends the piece being built (`path`, kept when it has a move) and starts the next
    /// at `p` ([`Planner::start_at`]).
    fn begin_piece(&mut self, pieces: &mut Vec<Piece>, path: &mut Vec<DVec2>, p: DVec2) {
        end_piece(pieces, path);
        self.start_at(p);
        path.push(p);
    }

    /// Starts a new piece of path at `p` (the tool goes down there): a point of its own,
    /// not joined to the point before.
    fn start_at(&mut self, p: DVec2) {
        let ib = self.pts.len() as u32;
        self.stamp(p, p, ib, ib);
        self.joined.push(false);
        self.pts.push(p);
    }

    /// The new heading for a turn of `alpha` radians towards the material side, when
    /// that step is allowed: its end pose holds the target, and so does its start (at `c`
    /// heading the new way) unless `after_step`; with it, how many runs of material the
    /// end pose meets.
    ///
    /// After a step of the same pass (`after_step`: the pass reached `c` heading `d`, and
    /// that step's end pose held the target), the start holds it too: what the turn adds
    /// to the front half circle lies behind `d`, where the step just cut (a point of the
    /// circle at angle θ from `d` with cos θ < 0 lies within R |sin θ| < R of that step's
    /// segment, or nearer R than that of its start, the step being R / 8), and what is
    /// left of the front half is no more engaged than it was at the step's end, since the
    /// step itself only took material away.
    fn try_turn(&self, c: DVec2, d: DVec2, alpha: f64, after_step: bool) -> Option<(DVec2, u32)> {
        let side = if self.s.climb { -1.0 } else { 1.0 };
        let dn = d.rotate(DVec2::from_angle(side * alpha));
        let p = c + self.step * dn;
        if !self.inside(p) {
            return None;
        }
        let runs = self.runs_within_target(p, dn, Pose::End)?;
        // The sweep starts at c already heading the new way.
        (after_step || self.within_target(c, dn, Pose::Start)).then_some((dn, runs))
    }

    /// Whether the poses at the fractions `poses` of the step from `c` heading `dn` hold
    /// the target.
    fn along_holds(&self, c: DVec2, dn: DVec2, poses: &[f64]) -> bool {
        poses
            .iter()
            .all(|&t| self.within_target(c + t * self.step * dn, dn, Pose::Along))
    }

    /// The most material-ward allowed turn from `c` within ± `span` of `d`, and its
    /// heading: the turn's step holds the target at its ends ([`Planner::try_turn`]) and,
    /// where it must be asked, along it ([`Planner::along_holds`]).
    ///
    /// The engagement along a step need not be greatest at its ends. Leaving material on
    /// one side while meeting other material ahead at a grazing angle (a cusp left between
    /// two passes, a sliver beside an island), the arcs sum to most in between: beside two
    /// islands 9 mm apart the planner's own measure read 75.7° five eighths of the way
    /// along a step whose ends held 59°, and the simulator 74.3° on its move. A sharp turn
    /// into the material does the same (54.8° three eighths along a step turned 43° whose
    /// end read 34°, for 35.9°). So the ends are searched alone ([`search_turn`]), and of
    /// the turn found the poses [`ALONG`] it are asked when its end meets more than one
    /// run of material, or [`ALONG_TURNED`] when it turns by more than 30°; where they
    /// fail, the search is run again with the same poses asked of every turn tried
    /// (whatever its end meets: a smaller turn's end may have left the second run
    /// behind). On the half-size bench pocket a quarter of the steps turn by more than
    /// 10°, and asking four poses of each of those cost 14 % more planning; these few cost
    /// under 1 %. A step after a step of the same pass, one given a `guess`, does not test
    /// its start again.
    fn best_turn(&self, c: DVec2, d: DVec2, span: f64, guess: Option<f64>) -> Option<(f64, DVec2)> {
        let after_step = guess.is_some();
        let ends = |a: f64| self.try_turn(c, d, a, after_step);
        let (a, (dn, runs)) = search_turn(span, guess, ends)?;
        let poses: &[f64] = if runs >= 2 {
            &ALONG
        } else if d.dot(dn) < TURN_COS {
            &ALONG_TURNED
        } else {
            &[]
        };
        if self.along_holds(c, dn, poses) {
            return Some((a, dn));
        }
        let whole = |a: f64| ends(a).filter(|&(dn, _)| self.along_holds(c, dn, poses));
        search_turn(span, Some(a), whole).map(|(a, (dn, _))| (a, dn))
    }

    /// True when node `k` holds material still to cut that a centre in the domain
    /// reaches.
    #[inline]
    fn left_at(&self, k: usize) -> bool {
        holds_material(self.cut[k], self.reachable[k], self.s.r)
    }

    /// The domain's nodes just outside the stock: the cutter there clears the stock's
    /// edge by at most three cells, in air (an open side). Nearer than that a pass
    /// turning towards the material meets it at once; farther, in air, it would circle.
    fn air_band(&self) -> Vec<u32> {
        let r = self.s.r;
        let (lo, hi) = (r * (1.0 + LEFT_EPS), r + 3.0 * self.grid.h);
        (0..self.cut.len())
            .filter(|&k| {
                let d = box_distance(self.grid.node(k), self.stock);
                self.sdf[k] > 0.0 && d >= lo && d <= hi
            })
            .map(|k| k as u32)
            .collect()
    }

    /// An open-side start: the untouched node of `band` nearest `here` (the first when
    /// there is no `here`) beside material still uncut at the stock's edge, and the
    /// direction to the stock. The tool goes down there in air and enters the material
    /// sideways, so no helix is needed.
    fn air_start(&self, band: &mut Vec<u32>, here: Option<DVec2>) -> Option<(usize, DVec2)> {
        band.retain(|&k| !self.cut[k as usize].is_finite() && !self.given_up[k as usize]);
        let h = self.grid.h;
        let mut best: Option<(f64, usize, DVec2)> = None;
        for &k in band.iter() {
            let k = k as usize;
            let p = self.grid.node(k);
            let score = here.map_or(k as f64, |q| p.distance_squared(q));
            if best.is_some_and(|(s, _, _)| s <= score) {
                continue;
            }
            let q = p.clamp(self.stock.min, self.stock.max);
            let u = (q - p).normalize_or_zero();
            if self.material(q + 0.5 * h * u) {
                best = Some((score, k, u));
            }
        }
        best.map(|(_, k, u)| (k, u))
    }

    /// From an open-side start `c`, straight towards the stock (`u`) while the pose holds
    /// the target (head on, the cutter meets the edge symmetrically); appends to `path`
    /// and returns where it stopped. A pass that turned towards the stock from the start
    /// instead would, in air, turn round in a circle.
    fn approach(&mut self, mut c: DVec2, u: DVec2, path: &mut Vec<DVec2>) -> DVec2 {
        let most = (4.0 * self.s.r / self.step).ceil() as usize;
        for _ in 0..most {
            let q = c + self.step * u;
            if !self.inside(q) || !self.within_target(q, u, Pose::End) {
                break;
            }
            self.push_point(q);
            path.push(q);
            c = q;
        }
        c
    }

    /// The frontier node with material left whose nearest path point is nearest `here`
    /// (then the lowest), among those beyond the domain only when `defer_walls` is off.
    fn next_start(&mut self, here: DVec2, defer_walls: bool) -> Option<usize> {
        let g = self.grid;
        let q = ((here - g.origin) / g.h).max(DVec2::ZERO);
        // A node r buckets away lies at least r − 1 buckets from `here` (or from `here`
        // brought onto the grid, which is no farther from any node), and its nearest
        // path point within the stamp's reach of it and half the longest segment.
        let span = Frontier::SPAN as f64 * g.h;
        let slack = self.s.r + 2.0 * g.h + 0.5 * self.longest + 1e-6;
        let lower = |r: usize| {
            let d = (r as f64 - 1.0) * span - slack;
            if d > 0.0 {
                d * d
            } else {
                0.0
            }
        };
        let (given_up, sdf, pts, near) = (&self.given_up, &self.sdf, &self.pts, &self.near);
        let (cut, reachable, r) = (&self.cut, &self.reachable, self.s.r);
        let left = |k: usize| holds_material(cut[k], reachable[k], r);
        self.frontier
            .nearest(
                (q.x as usize, q.y as usize),
                |k| !given_up[k as usize] && left(k as usize),
                |k| {
                    let k = k as usize;
                    (!defer_walls || sdf[k] >= 0.0)
                        .then(|| pts[near[k] as usize].distance_squared(here))
                },
                lower,
            )
            .map(|(_, k)| k as usize)
    }

    /// True when the straight link `a`–`b` stays in the domain and within the target.
    fn link_ok(&self, a: DVec2, b: DVec2) -> bool {
        let d = (b - a).normalize_or_zero();
        let n = (a.distance(b) / self.step).ceil().max(1.0) as usize;
        (0..=n).all(|i| {
            let p = a.lerp(b, i as f64 / n as f64);
            self.inside(p) && self.within_target(p, d, Pose::End)
        })
    }

    /// Steps from `c` heading `d` until no step is allowed or the tool runs in air;
    /// appends to `path`. True when some step met material.
    fn run_pass(
        &mut self,
        mut c: DVec2,
        mut d: DVec2,
        path: &mut Vec<DVec2>,
        budget: &mut usize,
    ) -> bool {
        let mut air = 0.0;
        let mut air_turn = 0.0;
        let mut engaged = false;
        let mut span = FRAC_PI_2;
        let mut turn = None;
        while *budget > 0 {
            *budget -= 1;
            let Some((alpha, dn)) = self.best_turn(c, d, span, turn) else {
                break;
            };
            turn = Some(alpha);
            span = 50f64.to_radians();
            let p = c + self.step * dn;
            let cleared = self.push_point(p);
            path.push(p);
            if cleared == 0 {
                air += self.step;
                // Turning towards material that never comes, the pass would circle in air.
                air_turn += d.angle_to(dn).abs();
                // A pass that has cut nothing yet is headed away from the material
                // it was started for: it gets R of air, not 2 R.
                let allowance = if engaged { 2.0 } else { 1.0 } * self.s.r;
                if air > allowance || air_turn > std::f64::consts::PI {
                    break;
                }
            } else {
                air = 0.0;
                air_turn = 0.0;
                engaged = true;
            }
            c = p;
            d = dn;
        }
        engaged
    }

    /// The widest untouched place in the domain (largest boundary distance among nodes
    /// no path has come near) and the material there, if any is left.
    fn helix_site(&mut self) -> Option<(usize, bool)> {
        let mut best: Option<usize> = None;
        let mut any_left = false;
        for k in 0..self.cut.len() {
            if self.cut[k].is_finite() || self.given_up[k] || !self.left_at(k) {
                continue;
            }
            any_left = true;
            if self.sdf[k] > 0.0 && best.is_none_or(|b| self.sdf[k] > self.sdf[b]) {
                best = Some(k);
            }
        }
        if !any_left {
            return None;
        }
        // Beyond the band the clamped distance ties: among those nodes (every fourth),
        // the one farthest from the boundary.
        let deep = best.filter(|&b| self.sdf[b] as f64 >= self.band);
        if deep.is_some() {
            let g = self.grid;
            let mut far = 0.0;
            for j in (0..g.ny).step_by(4) {
                for i in (0..g.nx).step_by(4) {
                    let k = j * g.nx + i;
                    if self.cut[k].is_finite() || (self.sdf[k] as f64) < self.band {
                        continue;
                    }
                    let d = self.deep_distance(i, j);
                    if d > far {
                        far = d;
                        best = Some(k);
                    }
                }
            }
        }
        Some((best.unwrap_or(usize::MAX), best.is_some()))
    }

    /// The boundary distance at node (`i`, `j`), both multiples of 4, computed once.
    fn deep_distance(&mut self, i: usize, j: usize) -> f64 {
        let q = (j / 4) * self.grid.nx.div_ceil(4) + i / 4;
        if self.deep[q].is_nan() {
            let k = j * self.grid.nx + i;
            self.deep[q] = self.domain.boundary_distance(self.grid.node(k));
        }
        self.deep[q]
    }

    /// The room for a helix at node `k`: its distance to the domain boundary.
    fn room(&self, k: usize) -> f64 {
        if self.sdf[k] as f64 >= self.band {
            self.domain.boundary_distance(self.grid.node(k))
        } else {
            self.sdf[k] as f64
        }
    }

    /// Puts the given-up frontier nodes with material left back on the frontier; true
    /// when there were some.
    fn retry_given_up(&mut self) -> bool {
        let mut any = false;
        for k in 0..self.cut.len() {
            if self.given_up[k] && self.cut[k].is_finite() && self.left_at(k) {
                self.given_up[k] = false;
                self.frontier
                    .push(k as u32, k % self.grid.nx, k / self.grid.nx);
                any = true;
            }
        }
        any
    }

    /// Gives up node `m`, whose pass from `p` heading across `u` (from `p` towards
    /// `m`) cut nothing, and every node with material left that would start the same
    /// pass: its nearest cut-path point within a step of `p`, and its direction from
    /// there within 30° of `u`. (They are tried again when no start is left.)
    fn give_up_alike(&mut self, m: usize, p: DVec2, u: DVec2) {
        self.given_up[m] = true;
        let g = self.grid;
        let reach = self.s.r + 2.0 * g.h + self.step;
        let (i0, i1, j0, j1) = g.span(p - DVec2::splat(reach), p + DVec2::splat(reach));
        let cos_max = 30f64.to_radians().cos();
        for j in j0..j1 {
            for i in i0..i1 {
                let k = j * g.nx + i;
                let near = self.near[k];
                if near == u32::MAX || self.given_up[k] || !self.left_at(k) {
                    continue;
                }
                let q = self.pts[near as usize];
                if q.distance(p) <= self.step
                    && (g.at(i, j) - q).normalize_or_zero().dot(u) >= cos_max
                {
                    self.given_up[k] = true;
                }
            }
        }
    }

    /// Gives up every node with material left (after a region could not be entered).
    fn give_up_untouched(&mut self) -> (usize, DVec2) {
        let mut n = 0;
        let mut at = DVec2::ZERO;
        for k in 0..self.cut.len() {
            if !self.given_up[k] && !self.cut[k].is_finite() && self.left_at(k) {
                self.given_up[k] = true;
                n += 1;
                at += self.grid.node(k);
            }
        }
        (n, at / n.max(1) as f64)
    }

    /// The walls' pass: every loop of the domain followed with the walls on the cutting
    /// side, wherever the model holds each step within the target. The fronts reach the
    /// walls only at the nodes they clear, and leave scallops between them (0.25 mm on
    /// an island's straight side at R = 3); this takes them off. Each run starts where
    /// the path already ran on the boundary, so it is entered straight down in cleared
    /// material, and ends where a step would exceed the target. A run's first point is
    /// recorded as cut only with its first step (a run of one point is not cut).
    fn finish_walls(&mut self, pieces: &mut Vec<Piece>) {
        let r = self.s.r;
        for pl in self.domain.to_polylines(CHORD * r) {
            let mut pts = crate::geom::polyline::resampled(&pl, self.step);
            if !self.s.climb {
                pts.reverse();
            }
            let entered =
                |p: &Planner, q: DVec2| p.grid.sample(&p.cut, q, f64::INFINITY) <= ENTRY_EPS * r;
            let Some(first) = (0..pts.len()).find(|&i| entered(self, pts[i])) else {
                continue;
            };
            pts.rotate_left(first);
            let closing = pts[0];
            pts.push(closing);
            let mut run: Vec<DVec2> = Vec::new();
            for p in pts {
                let ok = match run.last().copied() {
                    None => entered(self, p),
                    Some(a) => {
                        let d = (p - a).normalize_or_zero();
                        self.within_target(a, d, Pose::Start) && self.within_target(p, d, Pose::End)
                    }
                };
                match (ok, run.len()) {
                    (true, 0) => run.push(p),
                    (true, n) => {
                        if n == 1 {
                            self.start_at(run[0]);
                        }
                        self.push_point(p);
                        run.push(p);
                    }
                    (false, _) => {
                        end_piece(pieces, &mut run);
                        if entered(self, p) {
                            run.push(p);
                        }
                    }
                }
            }
            end_piece(pieces, &mut run);
        }
    }

    /// Plans the whole face: what [`Planner::plan_with`] hands on, in order.
    #[cfg(test)]
    fn plan(self) -> (Planned, Vec<Piece>) {
        let mut pieces = Vec::new();
        let planned = self.plan_with(|_, piece| pieces.push(piece));
        (planned, pieces)
    }

    /// Plans the whole face, handing each piece to `finished` (with its place among the
    /// plan's pieces) as soon as it is finished, while planning goes on.
    pub fn plan_with(mut self, mut finished: impl FnMut(usize, Piece)) -> Planned {
        let mut pieces: Vec<Piece> = Vec::new();
        let mut handed = 0;
        let mut uncut: Vec<String> = Vec::new();
        let r = self.s.r;
        let g = self.grid;
        let cell_area = g.h * g.h;
        // A generous bound on the steps: forty times the area over the straight
        // step-over (the wake of an island is cut by many short passes, each ending in
        // up to 2 R of air).
        let s_straight = r * (1.0 - self.target.to_radians().cos());
        let mut budget = (40.0 * self.domain.area().max(1.0)
            / (s_straight.max(1e-3 * r) * self.step)) as usize
            + 10_000;
        let mut path: Vec<DVec2> = Vec::new();
        let mut here: Option<DVec2> = None;
        let mut retries = 0;
        let mut band = self.air_band();
        // Material beyond the domain's boundary (reached by the cutter's side from a
        // centre on the boundary) is not started from until the walls have had their
        // pass: most of it is the cusps between fronts that met the wall.
        let mut defer_walls = true;
        let mut walls_at = usize::MAX;
        loop {
            hand_on(&mut pieces, &mut handed, &mut finished);
            if budget == 0 {
                uncut.push("adaptive clearing stopped at its step budget; material is left".into());
                break;
            }
            let next = here.and_then(|h| self.next_start(h, defer_walls));
            let Some(m) = next else {
                if defer_walls && here.is_some() {
                    // The cusps the fronts left on the walls: the walls' own pass
                    // takes them, and what it cannot take within the target is
                    // started from as any other material.
                    defer_walls = false;
                    end_piece(&mut pieces, &mut path);
                    self.finish_walls(&mut pieces);
                    walls_at = self.pts.len();
                    here = self.pts.last().copied();
                    continue;
                }
                // A region no front reaches: entered from an open side if one is beside
                // it, else by a new helix, or given up.
                if let Some((k, u)) = self.air_start(&mut band, here) {
                    let p = g.node(k);
                    self.begin_piece(&mut pieces, &mut path, p);
                    let c = self.approach(p, u, &mut path);
                    // Along the edge with the stock on the cutting side.
                    let d0 = if self.s.climb { u.perp() } else { -u.perp() };
                    if !self.run_pass(c, d0, &mut path, &mut budget) {
                        self.given_up[k] = true;
                    }
                    here = path.last().copied();
                    continue;
                }
                let Some((site, room)) = self.helix_site() else {
                    // Starts given up may work now that more is cut round them.
                    if retries < RETRIES && self.retry_given_up() {
                        retries += 1;
                        continue;
                    }
                    break;
                };
                let radius = if room {
                    self.s.helix_radius.min(self.room(site) - 0.05 * r)
                } else {
                    0.0
                };
                if !room || radius < 0.25 * r {
                    let (n, at) = self.give_up_untouched();
                    uncut.push(format!(
                        "no room for a helix into an area of about {:.1} mm² near ({:.3}, {:.3}); it is not cut",
                        n as f64 * cell_area,
                        at.x,
                        at.y
                    ));
                    continue;
                }
                let center = g.node(site);
                let n =
                    ((std::f64::consts::TAU * radius / (0.5 * self.step)).ceil() as usize).max(8);
                let first = center + DVec2::new(radius, 0.0);
                // The helix is its own piece: not joined to where the last pass ended
                // (the linker lifts between them).
                self.begin_piece(&mut pieces, &mut path, first);
                pieces.push(Piece::Helix { center, radius });
                for i in 1..=n {
                    let a = std::f64::consts::TAU * i as f64 / n as f64;
                    self.push_point(center + radius * DVec2::from_angle(a));
                }
                self.run_pass(first, DVec2::Y, &mut path, &mut budget);
                here = path.last().copied();
                continue;
            };
            let p = self.pts[self.near[m] as usize];
            let u = (g.node(m) - p).normalize_or_zero();
            let d0 = if self.s.climb { u.perp() } else { -u.perp() };
            let cur = here.expect("a start follows a pass");
            if path.len() > 1 && cur.distance(p) <= 10.0 * r && self.link_ok(cur, p) {
                if cur.distance(p) > 1e-9 {
                    self.push_point(p);
                    path.push(p);
                }
            } else {
                self.begin_piece(&mut pieces, &mut path, p);
            }
            if !self.run_pass(p, d0, &mut path, &mut budget) {
                // Nothing cut from here: give up this node, and the nodes that would
                // start the same pass.
                self.give_up_alike(m, p, u);
            }
            here = path.last().copied().or(Some(p));
        }
        end_piece(&mut pieces, &mut path);
        if self.pts.len() != walls_at {
            // Cut since the walls' pass: the walls again.
            self.finish_walls(&mut pieces);
        }
        hand_on(&mut pieces, &mut handed, &mut finished);
        // What was given up and is still there, thicker than the tolerance.
        let left: Vec<usize> = (0..self.cut.len())
            .filter(|&k| {
                self.given_up[k]
                    && self.left_at(k)
                    && self.cut[k] as f64 > r * (1.0 + REPORT_EPS)
                    && self.cut[k].is_finite()
            })
            .collect();
        if !left.is_empty() {
            let at = left.iter().map(|&k| g.node(k)).sum::<DVec2>() / left.len() as f64;
            uncut.push(format!(
                "about {:.1} mm² could not be reached within the engagement limit (near ({:.3}, {:.3}))",
                left.len() as f64 * cell_area,
                at.x,
                at.y
            ));
        }
        Planned {
            uncut,
            swept: Swept {
                grid: g,
                cut: self.cut,
                r,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(target_deg: f64) -> Settings {
        Settings {
            r: 3.0,
            target_deg,
            helix_radius: 2.4,
            climb: true,
        }
    }

    #[test]
    fn engagement_beside_a_straight_cut_is_acos_of_one_minus_s_over_r() {
        let domain = Region::rectangle(DVec2::ZERO, DVec2::new(30.0, 20.0));
        let stock = Aabb2::new(DVec2::splat(-5.0), DVec2::new(35.0, 25.0));
        let mut p = Planner::new(settings(60.0), &domain, stock).unwrap();
        // Untouched stock: a full-width slot meets the whole front half.
        assert_eq!(p.engagement(DVec2::new(5.0, 10.0), DVec2::X), 180.0);
        p.push_point(DVec2::new(0.0, 10.0));
        p.push_point(DVec2::new(30.0, 10.0));
        // Along the cut itself: nothing in front.
        assert!(p.engagement(DVec2::new(15.0, 10.0), DVec2::X) < 0.5);
        for s in [0.6, 1.5, 2.4] {
            // Heading +X with the material on the right (below): the classic figure.
            let e = p.engagement(DVec2::new(15.0, 10.0 - s), DVec2::X);
            let expect = (1.0 - s / 3.0).acos().to_degrees();
            assert!((e - expect).abs() < 0.3, "s = {s}: {e} against {expect}");
        }
        // Outside the stock there is nothing to meet.
        assert_eq!(p.engagement(DVec2::new(-15.0, 10.0), DVec2::X), 0.0);
    }

    #[test]
    fn the_bounded_test_answers_as_the_refined_engagement_does() {
        // A curved cut, then poses all round it at every heading and several targets
        // (one at a refined figure itself): the bounded test must agree every time.
        let domain = Region::rectangle(DVec2::ZERO, DVec2::new(30.0, 20.0));
        let stock = Aabb2::new(DVec2::splat(-5.0), DVec2::new(35.0, 25.0));
        let mut p = Planner::new(settings(40.0), &domain, stock).unwrap();
        for i in 0..100 {
            let t = i as f64 * 0.25;
            p.push_point(DVec2::new(3.0 + t, 10.0 + 3.0 * (0.3 * t).sin()));
        }
        let mut seen = [0usize; 2];
        let probe = p.engagement(DVec2::new(12.0, 7.5), DVec2::X);
        for target in [0.0, 20.0, 36.87, 60.0, 90.0, 179.0, 180.0, probe] {
            p.target = target;
            for k in 0..400 {
                let c = DVec2::new(1.0 + (k % 20) as f64 * 1.4, 2.0 + (k / 20) as f64 * 0.8);
                let d = DVec2::from_angle(k as f64 * 0.7);
                let exact = p.engagement(c, d) <= target;
                assert_eq!(
                    p.within_target(c, d, Pose::End),
                    exact,
                    "{c} {d} at {target}°"
                );
                seen[exact as usize] += 1;
            }
        }
        assert!(seen[0] > 100 && seen[1] > 100, "{seen:?}");
    }

    #[test]
    fn no_point_within_a_readings_clear_radius_meets_material() {
        // Three passes side by side (creases between them), a restart, and untouched
        // stock round them: every point within the clear radius of a reading, on a dense
        // pattern of directions and distances, must read cleared, and some radii must be
        // large enough to skip ring samples.
        let domain = Region::rectangle(DVec2::ZERO, DVec2::new(30.0, 20.0));
        let stock = Aabb2::new(DVec2::splat(-5.0), DVec2::new(35.0, 25.0));
        let mut p = Planner::new(settings(40.0), &domain, stock).unwrap();
        for (k, y) in [6.0, 8.4, 10.8].into_iter().enumerate() {
            p.start_at(DVec2::new(4.0, y));
            for i in 1..60 {
                let t = i as f64 * 0.3;
                p.push_point(DVec2::new(4.0 + t, y + 0.4 * (0.5 * t + k as f64).sin()));
            }
        }
        p.start_at(DVec2::new(22.0, 4.0));
        p.push_point(DVec2::new(26.0, 9.0));
        let (mut checked, mut wide) = (0, 0);
        for k in 0..2000 {
            let q = DVec2::new(0.5 + (k % 50) as f64 * 0.61, 0.3 + (k / 50) as f64 * 0.53);
            let (m, reach) = p.reading(q);
            assert_eq!(m, p.material(q));
            if reach <= 0.0 {
                continue;
            }
            assert!(!m, "{q}");
            if reach > 2.0 * p.s.r * FRAC_PI_2 / RING as f64 {
                wide += 1;
            }
            for a in 0..24 {
                for f in [0.25, 0.5, 0.75, 0.999] {
                    let o = q + f * reach * DVec2::from_angle(a as f64 * 0.2618);
                    assert!(!p.material(o), "{o} within {reach} of {q}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 10_000 && wide > 100, "{checked} {wide}");
    }

    #[test]
    fn narrowed_stamping_records_the_distance_to_the_whole_path() {
        // A path that turns both ways, doubles back and restarts: every node within
        // reach of it must hold its exact distance, every other node none.
        let domain = Region::rectangle(DVec2::ZERO, DVec2::new(30.0, 20.0));
        let stock = Aabb2::new(DVec2::splat(-5.0), DVec2::new(35.0, 25.0));
        let mut p = Planner::new(settings(40.0), &domain, stock).unwrap();
        let mut path = Vec::new();
        for i in 0..120 {
            let t = i as f64 * 0.2;
            path.push(DVec2::new(5.0 + 0.8 * t, 10.0 + 4.0 * (0.7 * t).sin()));
        }
        for i in 0..40 {
            path.push(DVec2::new(24.0 - 0.37 * i as f64, 14.0 - 0.05 * i as f64));
        }
        let mut segs = Vec::new();
        for (i, &q) in path.iter().enumerate() {
            if let Some(&a) = path.get(i.wrapping_sub(1)) {
                segs.push((a, q));
            }
            p.push_point(q);
        }
        // A new start not joined to the path before it.
        let restart = [
            DVec2::new(8.0, 3.0),
            DVec2::new(9.0, 3.2),
            DVec2::new(10.0, 3.0),
        ];
        p.start_at(restart[0]);
        for w in restart.windows(2) {
            segs.push((w[0], w[1]));
            p.push_point(w[1]);
        }
        let reach = 3.0 + 2.0 * p.grid.h;
        for k in 0..p.cut.len() {
            let q = p.grid.node(k);
            let d = segs
                .iter()
                .map(|&(a, b)| segment_distance(q, a, b))
                .fold(f64::INFINITY, f64::min);
            if d <= reach - 1e-6 {
                assert!(
                    (p.cut[k] as f64 - d).abs() < 1e-5,
                    "node {q}: {} against {d}",
                    p.cut[k]
                );
            } else if d > reach + 1e-6 {
                assert!(
                    p.cut[k].is_infinite(),
                    "node {q}: {} beyond reach",
                    p.cut[k]
                );
            }
        }
    }

    #[test]
    fn every_step_of_a_planned_square_holds_the_target_in_the_planners_measure() {
        // The strategy's domain: convex corners rounded (see `CORNER_ROUND`).
        let domain = Region::rectangle(DVec2::ZERO, DVec2::new(14.0, 14.0))
            .offset(-1.5)
            .offset(1.5);
        let stock = Aabb2::new(DVec2::splat(-3.0), DVec2::splat(17.0));
        let p = Planner::new(settings(40.0), &domain, stock).unwrap();
        let (planned, pieces) = p.plan();
        assert!(planned.uncut.is_empty(), "{:?}", planned.uncut);
        assert!(matches!(pieces[0], Piece::Helix { .. }));
        // Replay: every step measured against the material the steps before it left.
        let mut q = Planner::new(settings(40.0), &domain, stock).unwrap();
        let mut worst: f64 = 0.0;
        for piece in &pieces {
            match piece {
                Piece::Helix { center, radius } => {
                    // The planner's own sampling of the bore.
                    let n =
                        ((std::f64::consts::TAU * radius / (0.5 * q.step)).ceil() as usize).max(8);
                    q.start_at(*center + DVec2::new(*radius, 0.0));
                    for i in 1..=n {
                        let a = std::f64::consts::TAU * i as f64 / n as f64;
                        q.push_point(*center + *radius * DVec2::from_angle(a));
                    }
                }
                Piece::Path(pl) => {
                    q.start_at(pl[0]);
                    for w in pl.windows(2) {
                        let d = (w[1] - w[0]).normalize_or_zero();
                        worst = worst.max(q.engagement(w[1], d)).max(q.engagement(w[0], d));
                        q.push_point(w[1]);
                    }
                }
            }
        }
        assert!(worst <= 40.0 + 1e-9, "{worst}");
        // And the square is cleared: no node within reach holds more than the sliver the
        // report lets pass.
        let thick = (0..q.cut.len())
            .filter(|&k| q.left_at(k) && q.cut[k] as f64 > 3.0 * (1.0 + REPORT_EPS))
            .count();
        assert_eq!(thick, 0);
    }
}
