//! Waterline finishing: closed loops of the cutter around the part at constant Z.
//!
//! At level `z` the cutter's axis may stand wherever the drop-cutter height is at most
//! `z`; the loops are the boundary of the region where it is higher (where the cutter at
//! `z` would cut into the part). That region is sampled on a grid of `sample` spacing
//! with an early-exit index query ([`DropSurface::cuts_at`]), only over the part of the
//! model that reaches above `z`, and there only next to its boundary ([`cut_grid`]
//! settles the rest block by block, coarse to fine, with proof); the boundary is traced
//! by marching squares (saddles resolved at the cell's centre) and each crossing is placed
//! on its grid edge to the tolerance by walking the triangles' cut intervals along it
//! (see `crossing`), a loop's crossings in runs that share the triangles they found.
//! Loops keep the material on the cutter's right (climb milling with a clockwise spindle)
//! unless `direction = "conventional"`.
//!
//! Levels run top-down from `top_z` to `bottom_z`, `stepdown` apart, or, with
//! `scallop`, as far apart as keeps the step along the wall within the scallop height of
//! the cutter's corner radius.
//!
//! Job keys: `stepdown` or `scallop` (mm), `top_z`, `bottom_z`, `sample` (mm), `tolerance`
//! (mm, default: the job's chordal tolerance), `stock_to_leave` (mm), `direction`
//! ("climb" | "conventional"), `min_stepdown` (mm, with `scallop`).

use super::dropcutter::DropSurface;
use super::linking::Pass;
use super::raster::{link, prepare, LineSampler};
use super::{CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::bvh::{NodeBounds, Visitor};
use crate::geom::region::SegmentGrid;
use crate::geom::{Aabb2, DVec2, DVec3};
use crate::toolpath::Move;
use rayon::prelude::*;
use serde::Deserialize;
use std::collections::HashMap;

/// Cutting direction around the material.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Material on the right of the cutter (clockwise around an outside wall).
    #[default]
    Climb,
    /// Material on the left.
    Conventional,
}

/// Parameters of a waterline operation.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaterlineParams {
    pub stepdown: Option<f64>,
    pub scallop: Option<f64>,
    pub min_stepdown: Option<f64>,
    pub top_z: Option<f64>,
    pub bottom_z: Option<f64>,
    pub sample: Option<f64>,
    pub tolerance: Option<f64>,
    #[serde(default)]
    pub stock_to_leave: f64,
    #[serde(default)]
    pub direction: Direction,
}

/// Closed loops of the cutter's tip at one level (each as points; the last connects back
/// to the first), the material on their left.
pub fn level_loops(surface: &DropSurface, z: f64, sample: f64, tolerance: f64) -> Vec<Vec<DVec2>> {
    let Some(area) = area_above(surface, z) else {
        return Vec::new();
    };
    let area = area.expanded(surface.cutter.radius + 2.0 * sample);
    let nx = ((area.size().x / sample).ceil() as usize + 1).max(2);
    let ny = ((area.size().y / sample).ceil() as usize + 1).max(2);
    let inside = cut_grid(surface, z, area.min, nx, ny, sample);
    let grid = Grid {
        origin: area.min,
        nx,
        ny,
        sample,
    };
    trace_loops(surface, z, &grid, &inside, tolerance)
}

/// A grid of `nx` × `ny` points from `origin`, `sample` apart.
#[derive(Debug, Clone, Copy)]
struct Grid {
    origin: DVec2,
    nx: usize,
    ny: usize,
    sample: f64,
}

/// The loops around the points of `grid` where `inside` holds (row by row), by marching
/// squares with saddles resolved at the cell's centre; each crossing placed on its grid
/// edge to `tolerance`.
fn trace_loops(
    surface: &DropSurface,
    z: f64,
    grid: &Grid,
    inside: &[bool],
    tolerance: f64,
) -> Vec<Vec<DVec2>> {
    let Grid {
        origin,
        nx,
        ny,
        sample,
    } = *grid;
    let at = |i: usize, j: usize| origin + DVec2::new(i as f64 * sample, j as f64 * sample);
    let val = |i: usize, j: usize| inside[j * nx + i];
    // Edge ids: horizontal (i,j)-(i+1,j) → 2(j·nx+i), vertical (i,j)-(i,j+1) → 2(j·nx+i)+1.
    let h = |i: usize, j: usize| 2 * (j * nx + i);
    let v = |i: usize, j: usize| 2 * (j * nx + i) + 1;
    // Directed segments (from edge, to edge) with the inside on the left.
    let segs: Vec<(usize, usize)> = (0..ny - 1)
        .into_par_iter()
        .flat_map_iter(|j| {
            let mut out = Vec::new();
            for i in 0..nx - 1 {
                let c = [val(i, j), val(i + 1, j), val(i + 1, j + 1), val(i, j + 1)];
                if c.iter().all(|&b| b) || c.iter().all(|&b| !b) {
                    continue;
                }
                // Counter-clockwise edges: bottom, right, top, left.
                let e = [h(i, j), v(i + 1, j), h(i, j + 1), v(i, j)];
                let exits: Vec<usize> = (0..4).filter(|&k| c[k] && !c[(k + 1) % 4]).collect();
                let entries: Vec<usize> = (0..4).filter(|&k| !c[k] && c[(k + 1) % 4]).collect();
                if exits.len() == 1 {
                    out.push((e[exits[0]], e[entries[0]]));
                } else {
                    let centre = surface.cuts_at(at(i, j) + DVec2::splat(0.5 * sample), z);
                    for &x in &exits {
                        // Centre inside: to the next entry counter-clockwise; else clockwise.
                        let to = if centre { (x + 1) % 4 } else { (x + 3) % 4 };
                        out.push((e[x], e[to]));
                    }
                }
            }
            out
        })
        .collect();
    if segs.is_empty() {
        return Vec::new();
    }
    // The loops as their edges, then each edge's crossing placed.
    let next: HashMap<usize, usize> = segs.iter().copied().collect();
    let mut used: HashMap<usize, bool> = HashMap::with_capacity(segs.len());
    let mut loops: Vec<Vec<usize>> = Vec::new();
    for &(start, _) in &segs {
        if used.contains_key(&start) {
            continue;
        }
        let mut lp = Vec::new();
        let mut e = start;
        loop {
            used.insert(e, true);
            lp.push(e);
            match next.get(&e) {
                Some(&n) if n != start && !used.contains_key(&n) => e = n,
                _ => break,
            }
        }
        if lp.len() >= 3 {
            loops.push(lp);
        }
    }
    let ends = |e: usize| {
        let k = e / 2;
        (k, if e.is_multiple_of(2) { k + 1 } else { k + nx })
    };
    // Runs of edges along a loop, each placed in order on one thread so that a crossing
    // can start from the triangles that placed the ones before it (the runs are the
    // same for any number of threads, so the points are too).
    let runs: Vec<&[usize]> = loops.iter().flat_map(|lp| lp.chunks(RUN)).collect();
    let placed: Vec<Vec<DVec2>> = runs
        .par_iter()
        .map(|run| {
            let mut recent = Recent::default();
            run.iter()
                .map(|&e| {
                    let (p, q) = ends(e);
                    let (p, q) = if inside[p] { (p, q) } else { (q, p) };
                    let node = |n: usize| at(n % nx, n / nx);
                    let width = 0.5 * tolerance.max(1e-9);
                    crossing(surface, z, node(p), node(q), width, &mut recent)
                })
                .collect()
        })
        .collect();
    let mut placed = placed.into_iter();
    loops
        .iter()
        .map(|lp| {
            lp.chunks(RUN)
                .flat_map(|_| placed.next().expect("a run per chunk"))
                .collect()
        })
        .collect()
}

/// Edges placed in order on one thread, sharing the triangles they found.
const RUN: usize = 32;

/// The last few triangles that a crossing's walk went by (newest first): along a loop the
/// next crossing is a sample away, and its walk most often goes by some of them again.
#[derive(Default)]
struct Recent {
    tris: Vec<u32>,
}

impl Recent {
    /// How many are kept.
    const KEEP: usize = 8;

    /// A triangle the cutter cuts into at `c`: a recent one if any cuts (newest first),
    /// else the index's answer.
    fn cutting(&self, surface: &DropSurface, c: DVec2, z: f64) -> Option<u32> {
        self.tris
            .iter()
            .copied()
            .find(|&t| surface.triangle_cuts(c, t, z))
            .or_else(|| surface.cutting_triangle(c, z))
    }

    /// Keeps `t` as the newest.
    fn note(&mut self, t: u32) {
        if let Some(k) = self.tris.iter().position(|&u| u == t) {
            self.tris.remove(k);
        }
        self.tris.insert(0, t);
        self.tris.truncate(Self::KEEP);
    }
}

/// The point where the cutter at `z` stops cutting between `inside` (a point where it cuts)
/// and `outside` (one where it does not): the middle of a bracket of the change no wider
/// than `width`, its inner end cut into by some triangle and its outer end by none.
///
/// Each triangle's cut along the edge is one interval (the cutter and the triangle are
/// convex, so the axis positions where they meet at `z` are too). So the walk takes a
/// triangle the cutter cuts into at the inner end, finds where its interval ends by
/// bisection on that triangle alone, and asks the whole part just beyond: where nothing
/// cuts there, that is the bracket; else the triangle found there carries the walk on
/// (one it has passed never comes back). A cutting triangle is looked for first among
/// those of the crossings just placed (`recent`), so on a smooth part a crossing most
/// often takes one index query, the one that finds nothing; bisection on
/// [`DropSurface::cuts_at`] stays as the fallback.
fn crossing(
    surface: &DropSurface,
    z: f64,
    inside: DVec2,
    outside: DVec2,
    width: f64,
    recent: &mut Recent,
) -> DVec2 {
    let len = inside.distance(outside);
    let at = |s: f64| inside.lerp(outside, s);
    // Parameters along the edge: the cut at `lo` (by `by`), none at `hi`.
    let (mut lo, hi) = (0.0, 1.0);
    let mut by = recent.cutting(surface, inside, z);
    for _ in 0..64 {
        let Some(t) = by else { break };
        recent.note(t);
        let (mut a, mut b) = (lo, hi);
        while (b - a) * len > width {
            let m = 0.5 * (a + b);
            if surface.triangle_cuts(at(m), t, z) {
                a = m;
            } else {
                b = m;
            }
        }
        match recent.cutting(surface, at(b), z) {
            None => return at(0.5 * (a + b)),
            // Only a point short of `hi` moves the walk on (`hi` itself cuts nothing).
            Some(next) if b < hi => (lo, by) = (b, Some(next)),
            Some(_) => break,
        }
    }
    let (mut lo, mut hi) = (at(lo), outside);
    while lo.distance(hi) > width {
        let m = 0.5 * (lo + hi);
        if surface.cuts_at(m, z) {
            lo = m;
        } else {
            hi = m;
        }
    }
    0.5 * (lo + hi)
}

/// Largest block of grid cells (per side) that [`cut_grid`] tries to settle at once.
const BLOCK: usize = 16;

/// Whether the cutter with its tip at `z` cuts into the part at each point of the
/// `nx` × `ny` grid from `origin`, `sample` apart (row by row): the answers of asking at
/// every point, asked only near the level's boundary. Blocks of cells are settled whole,
/// coarse to fine: where the cutter grown by the block's half-diagonal does not cut at its
/// centre, no point of the block cuts; where the cutter shrunk by it cuts, every point does
/// ([`super::dropcutter::DropCutter::grown`], [`super::dropcutter::DropCutter::shrunk`]).
/// A block neither settles is split in four and each quarter tried the same way, down to
/// blocks of two cells a side; only the points of those left unsettled are asked one by
/// one. Every answer is proven for its own point, so no feature of the part, however thin
/// or small, is lost to the coarse blocks: they only skip asking where the answer is known.
pub fn cut_grid(
    surface: &DropSurface,
    z: f64,
    origin: DVec2,
    nx: usize,
    ny: usize,
    sample: f64,
) -> Vec<bool> {
    let at = |i: usize, j: usize| origin + DVec2::new(i as f64 * sample, j as f64 * sample);
    // The half-diagonal stays within half the radius so the shrunk cutter is a real one
    // and the grown one still misses most of the part.
    let mut k = BLOCK;
    while k > 1 && k as f64 * sample * std::f64::consts::FRAC_1_SQRT_2 > 0.5 * surface.cutter.radius
    {
        k /= 2;
    }
    const UNKNOWN: u8 = 2;
    let mut state = vec![UNKNOWN; nx * ny];
    // The block of `size` cells a side from point (i0, j0), clipped to the grid: its last
    // point indices.
    let end =
        |i0: usize, j0: usize, size: usize| ((i0 + size).min(nx - 1), (j0 + size).min(ny - 1));
    let settle = |(i0, j0): (usize, usize), size: usize| -> Option<u8> {
        let (i1, j1) = end(i0, j0, size);
        let centre = 0.5 * (at(i0, j0) + at(i1, j1));
        let h = 0.5 * sample * ((i1 - i0) as f64).hypot((j1 - j0) as f64);
        let grown = DropSurface {
            cutter: surface.cutter.grown(h),
            ..*surface
        };
        if !grown.cuts_at(centre, z) {
            return Some(0);
        }
        let (cutter, lift) = surface.cutter.shrunk(h)?;
        let shrunk = DropSurface { cutter, ..*surface };
        shrunk.cuts_at(centre, z + lift).then_some(1)
    };
    let mut size = k;
    let mut blocks: Vec<(usize, usize)> = if size >= 2 {
        let (bx, by) = ((nx - 1).div_ceil(size), (ny - 1).div_ceil(size));
        (0..bx * by)
            .map(|b| ((b % bx) * size, (b / bx) * size))
            .collect()
    } else {
        Vec::new()
    };
    while !blocks.is_empty() {
        let verdicts: Vec<Option<u8>> = blocks.par_iter().map(|&b| settle(b, size)).collect();
        let half = size / 2;
        let mut next = Vec::new();
        for (&(i0, j0), v) in blocks.iter().zip(verdicts) {
            let (i1, j1) = end(i0, j0, size);
            match v {
                Some(v) => {
                    for j in j0..=j1 {
                        state[j * nx + i0..=j * nx + i1].fill(v);
                    }
                }
                None if half >= 2 => {
                    for (di, dj) in [(0, 0), (half, 0), (0, half), (half, half)] {
                        if i0 + di < i1 && j0 + dj < j1 {
                            next.push((i0 + di, j0 + dj));
                        }
                    }
                }
                None => {}
            }
        }
        blocks = next;
        size = half;
    }
    state
        .par_iter_mut()
        .enumerate()
        .with_min_len(256)
        .for_each(|(n, v)| {
            if *v == UNKNOWN {
                *v = u8::from(surface.cuts_at(at(n % nx, n / nx), z));
            }
        });
    state.into_iter().map(|v| v == 1).collect()
}

/// The XY box of the triangles that reach above `z`.
fn area_above(surface: &DropSurface, z: f64) -> Option<Aabb2> {
    struct Above<'a> {
        s: &'a DropSurface<'a>,
        z: f64,
        b: Aabb2,
    }
    impl Visitor for Above<'_> {
        fn node(&mut self, b: &NodeBounds) -> Option<f64> {
            (b.zmax > self.z).then_some(0.0)
        }
        fn triangle(&mut self, t: u32) -> bool {
            let p = self.s.mesh.corners(t as usize);
            if p.iter().any(|q| q.z > self.z) {
                for q in p {
                    self.b.grow(q.truncate());
                }
            }
            false
        }
    }
    let mut v = Above {
        s: surface,
        z,
        b: Aabb2::EMPTY,
    };
    surface.bvh.traverse(&mut v);
    (!v.b.is_empty()).then_some(v.b)
}

/// The waterline finishing strategy (`kind = "waterline"`).
pub fn waterline(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: WaterlineParams = super::params(table)?;
    for (name, v) in [
        ("stepdown", p.stepdown),
        ("scallop", p.scallop),
        ("min_stepdown", p.min_stepdown),
        ("sample", p.sample),
        ("tolerance", p.tolerance),
    ] {
        if let Some(x) = v {
            if !(x.is_finite() && x > 0.0) {
                return Err(Error::invalid(format!(
                    "`{name}` must be a positive number of mm, not {x}"
                )));
            }
        }
    }
    let prep = prepare(ctx, p.stock_to_leave)?;
    let surface = DropSurface::new(prep.mesh, &prep.bvh, prep.cutter)?;
    let r = ctx.tool.cutter.radius();
    let tol = p.tolerance.unwrap_or(ctx.tolerances.chordal);
    let sample = p.sample.unwrap_or((r / 6.0).min(0.5));
    let mb = prep.mesh.bounds();
    let top = p.top_z.unwrap_or(mb.max.z);
    let bottom = p.bottom_z.unwrap_or(mb.min.z);
    if bottom > top {
        return Err(Error::invalid(format!(
            "bottom_z {bottom} is above top_z {top}"
        )));
    }
    let (fixed, scallop_step) = match (p.stepdown, p.scallop) {
        (Some(s), None) => (s, None),
        (None, Some(h)) => {
            let rc = ctx.tool.cutter.corner_radius() + p.stock_to_leave;
            if rc <= 0.0 {
                return Err(Error::invalid(
                    "a sharp-cornered cutter leaves no scallop to size the step-down by",
                )
                .hint("give `stepdown` in mm instead"));
            }
            let h = h.min(rc);
            let s = 2.0 * (2.0 * rc * h - h * h).sqrt();
            (s, Some(s))
        }
        (Some(_), Some(_)) => {
            return Err(Error::invalid(
                "give either `stepdown` or `scallop`, not both",
            ))
        }
        (None, None) => (ctx.tool.cutting.stepdown, None),
    };
    let min_step = p.min_stepdown.unwrap_or(fixed / 16.0).min(fixed);
    let lift = prep.lift;
    let loops_at = |z: f64| level_loops(&surface, z - lift, sample, tol);
    let plan = LevelPlan {
        first: if top - bottom <= 1e-9 {
            bottom
        } else {
            top - fixed.min(top - bottom)
        },
        bottom,
        fixed,
        scallop_step,
        min_step,
        cap: 4.0 * r,
    };
    let levels = plan_levels(&plan, &loops_at, &|_| true, ctx.progress)?;
    let start = DVec2::new(mb.min.x, mb.min.y);
    let (passes, n_loops) = level_passes(&levels, p.direction, start, &|_| true);
    let sampler = LineSampler {
        surface,
        lift,
        floor_z: f64::NEG_INFINITY,
        tolerance: tol,
        min_segment: sample,
    };
    let mut report = OperationReport {
        warnings: prep.warnings,
        ..Default::default()
    };
    let mut section = link(
        ctx,
        &sampler,
        &passes,
        2.0 * r,
        ctx.tolerances.arc_fit,
        &mut report,
    );
    section.moves.insert(
        0,
        Move::Comment(format!(
            "waterline {} levels {top:.3}..{bottom:.3}, {n_loops} loops, sample {sample} mm",
            levels.len()
        )),
    );
    if n_loops == 0 {
        report
            .warnings
            .push(format!("no waterline loop between z {bottom} and {top}"));
    }
    Ok(OperationOutput { section, report })
}

/// How the levels of a waterline are spaced (absolute tip Z, mm).
pub(crate) struct LevelPlan {
    /// The first (highest) level.
    pub first: f64,
    /// The last level.
    pub bottom: f64,
    /// The step between levels, or with a scallop the wall step.
    pub fixed: f64,
    /// With a scallop: the largest step along the wall between two levels.
    pub scallop_step: Option<f64>,
    /// The smallest level step with a scallop.
    pub min_step: f64,
    /// Loop points farther than this from the previous level's loops start new features
    /// and are not measured.
    pub cap: f64,
}

/// The levels of `plan` top-down with their loops (`loops_at`). With a scallop, each step
/// is the largest (up to 4× the wall step) whose loops stay within the wall step of the
/// previous level's, measured along the wall at the loop points where `keep` holds.
pub(crate) fn plan_levels(
    plan: &LevelPlan,
    loops_at: &dyn Fn(f64) -> Vec<Vec<DVec2>>,
    keep: &dyn Fn(DVec2) -> bool,
    progress: &crate::progress::Progress,
) -> Result<Vec<(f64, Vec<Vec<DVec2>>)>> {
    let (fixed, bottom) = (plan.fixed, plan.bottom);
    let mut levels: Vec<(f64, Vec<Vec<DVec2>>)> = Vec::new();
    let mut z = plan.first.max(bottom);
    progress.start(((z - bottom) / plan.min_step).ceil().max(1.0) as u64);
    loop {
        progress.check()?;
        let mut loops = loops_at(z);
        if let (Some(s), Some((prev_z, prev))) = (plan.scallop_step, levels.last()) {
            let mut dz = (prev_z - z).max(plan.min_step);
            // The wall step grows about linearly with dz: scale dz down until it fits.
            for _ in 0..8 {
                let ws = wall_step(prev, &loops, dz, plan.cap, keep);
                if dz <= plan.min_step + 1e-12 || ws <= s {
                    break;
                }
                dz = (dz * 0.97 * s / ws).clamp(plan.min_step, 0.7 * dz);
                z = prev_z - dz;
                loops = loops_at(z);
            }
        }
        progress.advance(1);
        levels.push((z, loops));
        if z <= bottom + 1e-9 {
            break;
        }
        let step = if plan.scallop_step.is_some() {
            4.0 * fixed
        } else {
            fixed
        };
        z = (z - step).max(bottom);
    }
    Ok(levels)
}

/// The passes of the levels' loops, level by level: each loop turned to the cutting
/// direction and cut into the runs of its points where `keep` holds (a loop kept whole
/// stays closed), each level's runs taken nearest first from where the cutter is
/// (starting at `start`). Also the number of runs.
pub(crate) fn level_passes(
    levels: &[(f64, Vec<Vec<DVec2>>)],
    direction: Direction,
    start: DVec2,
    keep: &dyn Fn(DVec2) -> bool,
) -> (Vec<Pass>, usize) {
    let mut passes = Vec::new();
    let mut here = start;
    for (z, loops) in levels {
        let mut closed: Vec<Vec<DVec2>> = Vec::new();
        let mut open: Vec<Vec<DVec2>> = Vec::new();
        for lp in loops {
            let mut lp = lp.clone();
            if direction == Direction::Climb {
                lp[1..].reverse();
            }
            let kept: Vec<bool> = lp.iter().map(|&q| keep(q)).collect();
            let Some(out) = kept.iter().position(|k| !k) else {
                closed.push(lp);
                continue;
            };
            // From the first point left out, runs follow one another round the loop.
            let n = lp.len();
            let mut run: Vec<DVec2> = Vec::new();
            for k in 1..=n {
                let i = (out + k) % n;
                if kept[i] {
                    run.push(lp[i]);
                } else if !run.is_empty() {
                    open.push(std::mem::take(&mut run));
                }
            }
            if !run.is_empty() {
                open.push(run);
            }
        }
        open.retain(|r| r.len() >= 2);
        while !closed.is_empty() || !open.is_empty() {
            let near = |v: &[Vec<DVec2>], all: bool| -> (f64, usize, usize) {
                let mut best = (f64::INFINITY, 0, 0);
                for (k, lp) in v.iter().enumerate() {
                    let pts = if all { &lp[..] } else { &lp[..1] };
                    for (i, q) in pts.iter().enumerate() {
                        let d = q.distance_squared(here);
                        if d < best.0 {
                            best = (d, k, i);
                        }
                    }
                }
                best
            };
            let (dc, kc, sc) = near(&closed, true);
            let (dopen, ko, _) = near(&open, false);
            let pts: Vec<DVec3> = if dc <= dopen {
                let mut lp = closed.swap_remove(kc);
                lp.rotate_left(sc);
                lp.push(lp[0]);
                lp.iter().map(|q| q.extend(*z)).collect()
            } else {
                open.swap_remove(ko).iter().map(|q| q.extend(*z)).collect()
            };
            here = pts.last().expect("runs have points").truncate();
            passes.push(Pass::polyline(&pts));
        }
    }
    let n = passes.len();
    (passes, n)
}

/// The largest step along the wall between two levels `dz` apart: for each point of the
/// new loops, the hypotenuse of `dz` and its horizontal distance to the old loops.
/// Points farther than `cap` from every old loop start new features, not walls, and are
/// left out.
fn wall_step(
    old: &[Vec<DVec2>],
    new: &[Vec<DVec2>],
    dz: f64,
    cap: f64,
    keep: &dyn Fn(DVec2) -> bool,
) -> f64 {
    let grid = SegmentGrid::new(old.iter().map(Vec::as_slice), cap);
    let mut worst: f64 = dz;
    for q in new.iter().flatten().filter(|q| keep(**q)) {
        let best = grid.near_distance(*q);
        if best <= cap {
            worst = worst.max(best.hypot(dz));
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cam::dropcutter::{DropCutter, Profile};
    use crate::geom::bvh::Bvh;
    use crate::geom::generate::hemisphere_on_base;
    use crate::geom::mesh::box_mesh;
    use crate::geom::region::segment_distance;
    use crate::geom::{DVec3, Mesh};
    use crate::tool::Cutter;

    /// The loops as the waterline made them before the coarse blocks: every grid point
    /// asked, then the same tracing.
    fn reference_loops(s: &DropSurface, z: f64, sample: f64, tol: f64) -> Vec<Vec<DVec2>> {
        let Some(area) = area_above(s, z) else {
            return Vec::new();
        };
        let area = area.expanded(s.cutter.radius + 2.0 * sample);
        let nx = ((area.size().x / sample).ceil() as usize + 1).max(2);
        let ny = ((area.size().y / sample).ceil() as usize + 1).max(2);
        let grid = Grid {
            origin: area.min,
            nx,
            ny,
            sample,
        };
        let inside: Vec<bool> = (0..nx * ny)
            .map(|n| {
                let p = area.min + DVec2::new((n % nx) as f64, (n / nx) as f64) * sample;
                s.cuts_at(p, z)
            })
            .collect();
        trace_loops(s, z, &grid, &inside, tol)
    }

    /// The largest distance from a point of one set of loops to the other's segments,
    /// both ways.
    fn loop_distance(a: &[Vec<DVec2>], b: &[Vec<DVec2>]) -> f64 {
        let one_way = |a: &[Vec<DVec2>], b: &[Vec<DVec2>]| {
            a.iter()
                .flatten()
                .map(|&q| {
                    b.iter()
                        .flat_map(|l| (0..l.len()).map(move |k| (l[k], l[(k + 1) % l.len()])))
                        .map(|(p0, p1)| segment_distance(q, p0, p1))
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(0.0, f64::max)
        };
        one_way(a, b).max(one_way(b, a))
    }

    fn boxes(list: &[([f64; 3], [f64; 3])]) -> Mesh {
        let mut m = Mesh::new(Vec::new(), Vec::new());
        for (lo, hi) in list {
            m.append(&box_mesh(DVec3::from(*lo), DVec3::from(*hi)));
        }
        m
    }

    /// A 60 × 40 × 5 base with two blocks and a 0.3 mm rib (thinner than the sample)
    /// standing on it, all far enough apart that their loops stay apart.
    fn islands_and_rib() -> Mesh {
        boxes(&[
            ([0.0, 0.0, 0.0], [60.0, 40.0, 5.0]),
            ([10.0, 10.0, 5.0], [20.0, 20.0, 15.0]),
            ([40.0, 8.0, 5.0], [50.0, 14.0, 12.0]),
            ([30.0, 5.0, 5.0], [30.3, 35.0, 14.0]),
        ])
    }

    /// Two walls on a base with a slot of width `gap` between them, open at both ends.
    fn slot(gap: f64) -> Mesh {
        boxes(&[
            ([0.0, 0.0, 0.0], [50.0, 40.0, 5.0]),
            ([10.0, 5.0, 5.0], [20.0, 35.0, 14.0]),
            ([20.0 + gap, 5.0, 5.0], [30.0 + gap, 35.0, 14.0]),
        ])
    }

    fn cutters() -> Vec<DropCutter> {
        [Cutter::flat(6.0), Cutter::ball(6.0), Cutter::bull(6.0, 1.0)]
            .iter()
            .map(|c| DropCutter::new(c).unwrap())
            .collect()
    }

    /// Loops of the coarse-to-fine grid against asking every point: the same count, and
    /// within the tolerance of each other (the grids are the same, so the loops are too).
    fn check_same(m: &Mesh, z: f64, sample: f64, tol: f64, want_loops: Option<usize>) {
        let bvh = Bvh::build(m);
        for c in cutters() {
            let s = DropSurface::new(m, &bvh, c).unwrap();
            let got = level_loops(&s, z, sample, tol);
            let want = reference_loops(&s, z, sample, tol);
            assert_eq!(got.len(), want.len(), "{c:?} z {z} sample {sample}");
            if let Some(n) = want_loops {
                assert_eq!(got.len(), n, "{c:?} z {z} sample {sample}");
            }
            let d = loop_distance(&got, &want);
            assert!(d <= tol, "{c:?} z {z}: loops {d} apart");
            // Each crossing is the middle of a bracket of the change no wider than half the
            // tolerance along its grid edge: a quarter of it either way along x or y
            // crosses the boundary.
            let r = 0.25 * tol + 1e-9;
            for &q in got.iter().flatten() {
                let a = [DVec2::X, DVec2::Y, -DVec2::X, -DVec2::Y].map(|u| s.cuts_at(q + r * u, z));
                assert!(
                    a.contains(&true) && a.contains(&false),
                    "{c:?} z {z}: {q} is not within {r} of the boundary"
                );
            }
        }
    }

    /// A closed prism on the regular `n`-gon of circumradius `r` about the origin, from
    /// z 0 to `top`, and the polygon's corners.
    fn prism(n: usize, r: f64, top: f64) -> (Mesh, Vec<DVec2>) {
        let ring: Vec<DVec2> = (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                r * DVec2::new(a.cos(), a.sin())
            })
            .collect();
        let mut v: Vec<DVec3> = ring.iter().map(|q| q.extend(0.0)).collect();
        v.extend(ring.iter().map(|q| q.extend(top)));
        v.push(DVec3::ZERO);
        v.push(DVec3::new(0.0, 0.0, top));
        let (n32, bc, tc) = (n as u32, 2 * n as u32, 2 * n as u32 + 1);
        let mut t = Vec::new();
        for k in 0..n32 {
            let k1 = (k + 1) % n32;
            t.push([k, k1, n32 + k1]);
            t.push([k, n32 + k1, n32 + k]);
            t.push([bc, k1, k]);
            t.push([tc, n32 + k, n32 + k1]);
        }
        (Mesh::new(v, t), ring)
    }

    /// Distance from `q` to the closed polygon `ring`'s sides.
    fn polygon_distance(q: DVec2, ring: &[DVec2]) -> f64 {
        (0..ring.len())
            .map(|k| segment_distance(q, ring[k], ring[(k + 1) % ring.len()]))
            .fold(f64::INFINITY, f64::min)
    }

    /// Known answers: round a prism standing higher than the cutter's widest point every
    /// cutter's axis keeps exactly its radius from the walls; round one whose top is 1 mm
    /// under a ball's centre the ball rests on the top's rim, so the axis keeps
    /// √(R² − 1) from it, flat and bull-nose still R (their full width reaches below the
    /// top), a 90° V-bit 2 mm (its cone's radius 2 mm above the tip, at the top). A
    /// crossing is the middle of a bracket of half the tolerance along its grid edge, and
    /// the distance to the polygon changes no faster than the point moves: each is within
    /// a quarter of the tolerance of the answer. Asked on one thread and on two, the
    /// loops are the same to the bit.
    #[test]
    fn crossings_round_a_prism_lie_at_the_known_distance() {
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let (z, tol) = (5.0, 0.001);
        let vbit = DropCutter::new(&Cutter::vbit(6.0, 90.0)).unwrap();
        for (top, ball, cone) in [(20.0, 3.0, 3.0), (7.0, 8f64.sqrt(), 2.0)] {
            let (m, ring) = prism(64, 10.0, top);
            let bvh = Bvh::build(&m);
            for c in cutters().into_iter().chain([vbit]) {
                let want = match c.profile {
                    Profile::Torus { rf: 0.0, .. } => ball,
                    Profile::Cone { .. } => cone,
                    _ => 3.0,
                };
                let s = DropSurface::new(&m, &bvh, c).unwrap();
                let loops = one.install(|| level_loops(&s, z, 0.1, tol));
                assert_eq!(loops, two.install(|| level_loops(&s, z, 0.1, tol)));
                assert_eq!(loops.len(), 1, "{c:?} top {top}");
                assert!(loops[0].len() > 900, "{c:?}: {} points", loops[0].len());
                for &q in &loops[0] {
                    let d = polygon_distance(q, &ring);
                    assert!(
                        (d - want).abs() <= 0.25 * tol + 1e-9,
                        "{c:?} top {top}: {q} is {d} from the walls, not {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn coarse_blocks_keep_the_hemisphere_loops() {
        let m = hemisphere_on_base(20.0, 5.0, 30.0, 48);
        for z in [7.0, 15.0, 24.0] {
            check_same(&m, z, 0.25, 0.005, Some(1));
        }
    }

    #[test]
    fn coarse_blocks_keep_a_box_loop_at_the_cutter_radius() {
        let m = boxes(&[([0.0, 0.0, 0.0], [20.0, 10.0, 10.0])]);
        check_same(&m, 5.0, 0.2, 0.002, Some(1));
        // Below the box's top a flat or ball cutter of radius 3 stops where its side meets
        // a wall: the axis keeps 3 mm from the box's XY rectangle.
        let bvh = Bvh::build(&m);
        let s = DropSurface::new(&m, &bvh, DropCutter::new(&Cutter::ball(6.0)).unwrap()).unwrap();
        let loops = level_loops(&s, 5.0, 0.2, 0.002);
        for q in &loops[0] {
            let out = (q - q.clamp(DVec2::ZERO, DVec2::new(20.0, 10.0))).length();
            assert!((out - 3.0).abs() <= 0.002, "{q} is {out} from the box");
        }
    }

    #[test]
    fn coarse_blocks_keep_islands_and_a_rib_thinner_than_the_sample() {
        // Three features standing above z 8: each its own loop, the 0.3 mm rib included
        // though a sample of 0.5 mm could step over the rib itself (not over its
        // 6.3 mm-wide offset).
        check_same(&islands_and_rib(), 8.0, 0.5, 0.005, Some(3));
        check_same(&islands_and_rib(), 8.0, 0.25, 0.005, Some(3));
    }

    #[test]
    fn coarse_blocks_keep_a_narrow_slot() {
        // A 6 mm cutter fits a 6.5 mm slot: the axis may run on a 0.5 mm strip between the
        // walls' offsets, which stay two loops; in a 5.9 mm slot the offsets join as one.
        check_same(&slot(6.5), 8.0, 0.2, 0.005, Some(2));
        check_same(&slot(5.9), 8.0, 0.2, 0.005, Some(1));
    }

    #[test]
    fn coarse_blocks_answer_as_every_point_asked_on_thin_features() {
        for m in [islands_and_rib(), slot(6.5), slot(6.02)] {
            let bvh = Bvh::build(&m);
            for c in cutters() {
                let s = DropSurface::new(&m, &bvh, c).unwrap();
                for (z, sample) in [(8.0, 0.1), (8.0, 0.37), (13.9, 0.2)] {
                    let origin = DVec2::new(-4.0, -4.0);
                    let (nx, ny) = ((68.0 / sample) as usize, (48.0 / sample) as usize);
                    let got = cut_grid(&s, z, origin, nx, ny, sample);
                    let wrong = (0..nx * ny)
                        .filter(|&n| {
                            let p = origin + DVec2::new((n % nx) as f64, (n / nx) as f64) * sample;
                            got[n] != s.cuts_at(p, z)
                        })
                        .count();
                    assert_eq!(wrong, 0, "{c:?} z {z} sample {sample}");
                }
            }
        }
    }
}
