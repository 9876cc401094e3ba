//! Simulation: material removal on dexel stock, verification against the part, cycle time,
//! pictures, stock meshes and the report.
//!
//! - [`planner`]: the one planner model (Grbl-like look-ahead, junction deviation,
//!   trapezoids), used for cycle time here and by the controller emulator.
//! - [`dexel`]: the stock as per-cell lists of solid Z intervals, in tiles.
//! - [`sweep`]: a cutter's swept volume along lines, arcs and helices, from the tool
//!   profile the CAM uses ([`crate::tool::Cutter::height_at`]).
//! - [`Simulation`]: canon → sweeps → removal, tile by tile in parallel (deterministic:
//!   each tile applies its sweeps in program order, per-move results are merged in tile
//!   order), per-move records, events and checkpoints for playback.
//! - [`verify`]: gouges and leftovers against the part mesh.
//! - [`render`]: CPU-shaded PNG pictures; [`output`]: stock STL and the JSON report.
//!
//! `sim` reads canon, tools, machines and meshes; it never reads G-code text.

pub mod dexel;
pub mod engagement;
pub mod output;
pub mod planner;
pub mod render;
pub mod sweep;
pub mod verify;

pub use dexel::{DexelStock, Grid};
pub use planner::{estimate, Estimator, ExecutedBlock, Planner, PlannerConfig, TimeEstimate};
pub use sweep::{Effect, Sweep, ToolModel};

use crate::error::{Error, Result};
use crate::geom::{Aabb2, DVec2, DVec3, Stock};
use crate::progress::Progress;
use crate::tool::{Cutter, ToolLibrary};
use crate::toolpath::{expand_cycle, ArcGeometry, Move, Plane, Toolpath};
use rayon::prelude::*;
use serde::Serialize;
use sweep::Geo;

/// The cutters a program uses: one for a one-tool program, or T numbers to cutters.
#[derive(Debug, Clone, Default)]
pub struct SimTools {
    /// Used before any tool change and when a tool number is not listed.
    pub default: Option<Cutter>,
    pub numbered: Vec<(u32, Cutter)>,
}

impl SimTools {
    /// One cutter for the whole program.
    pub fn one(cutter: Cutter) -> Self {
        SimTools {
            default: Some(cutter),
            numbered: Vec::new(),
        }
    }
    /// The cutters of a tool library by number.
    pub fn library(lib: &ToolLibrary) -> Self {
        SimTools {
            default: None,
            numbered: lib
                .tools
                .iter()
                .map(|t| (t.number, t.cutter.clone()))
                .collect(),
        }
    }
}

/// Parameters of a simulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimConfig {
    /// Cell size (mm).
    pub resolution: f64,
    /// Memory the simulation may use (bytes).
    pub memory_budget: usize,
    /// Coarsen the resolution to fit the budget instead of refusing.
    pub coarsen: bool,
    /// Tile edge in cells.
    pub tile: usize,
    /// A feed move descending steeper than this (degrees from horizontal) with a tool
    /// that cannot plunge, cutting under its centre, is a plunge.
    pub plunge_angle_deg: f64,
    /// Where the tool is before the program (`None`: at the first motion target).
    pub start: Option<DVec3>,
    /// Keep a checkpoint every this many sweeps for playback (0: none).
    pub checkpoint_every: usize,
    /// Chord tolerance for arcs outside the XY plane (`None`: resolution / 20).
    pub off_plane_arc_tolerance: Option<f64>,
    /// Reserve memory for a verification deviation map.
    pub with_verification: bool,
    /// Runs of feed lines merged into one sweep when the chord from the run's start to its
    /// end stays within this of every vertex in Z (and a fifth of it across in XY), the
    /// vertices met in order (`None`: resolution / 20; 0: never). Each column's cut is
    /// then the original's moved by at most that, and the run's removal is recorded on
    /// its first move. A run is at most 64 moves and two cutter diameters long.
    pub coalesce_tolerance: Option<f64>,
    /// Moves (or sweeps) a streamed simulation gathers before it cuts them.
    pub stream_batch: usize,
    /// Measure every feed move's engagement ([`engagement`]) as the stock is cut.
    pub measure_engagement: bool,
    /// Per section: the operation's engagement limit (degrees) the report checks; when
    /// empty, each section's own [`crate::toolpath::Section::engagement_limit_deg`].
    pub engagement_limits_deg: Vec<Option<f64>>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            resolution: 0.25,
            memory_budget: 2 << 30,
            coarsen: true,
            tile: 64,
            plunge_angle_deg: 30.0,
            start: None,
            checkpoint_every: 0,
            off_plane_arc_tolerance: None,
            with_verification: false,
            coalesce_tolerance: None,
            stream_batch: STREAM_BATCH,
            measure_engagement: true,
            engagement_limits_deg: Vec::new(),
        }
    }
}

/// Where a canon move came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MoveRef {
    /// Global index of the move in program order.
    pub index: usize,
    pub section: usize,
    /// Index within the section.
    pub section_index: usize,
    /// G-code line, when the canon came from a file.
    pub line: Option<u32>,
    /// Where the move started.
    pub from: [f64; 3],
}

/// Per-move totals (mm³).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MoveRecord {
    pub removed_mm3: f64,
    pub shank_mm3: f64,
    pub holder_mm3: f64,
    /// Material cut under the centre of a tool that cannot plunge, on a steep descent.
    pub plunge_mm3: f64,
    /// Material touched (flutes, shank or holder) by rapid motion.
    pub rapid_mm3: f64,
}

/// What went wrong on one move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    RapidCollision,
    Plunge,
    ShankContact,
    HolderContact,
}

/// One notable move.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    pub kind: EventKind,
    #[serde(flatten)]
    pub at: MoveRef,
    pub volume_mm3: f64,
}

/// Events below this volume (mm³) are rounding.
pub const EVENT_VOLUME_EPS: f64 = 1e-3;

/// The memory a simulation needs, worked out before anything is allocated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MemoryPlan {
    pub resolution: f64,
    pub cells: usize,
    pub bytes: usize,
    /// Set when the resolution was coarsened to fit the budget.
    pub message: Option<String>,
}

#[derive(Debug, Clone)]
struct Checkpoint {
    applied: usize,
    tiles: Vec<dexel::Tile>,
    records: Vec<MoveRecord>,
}

/// Most canon moves one coalesced sweep stands for; it is also at most two cutter
/// diameters long (both bound the playback step).
const MAX_RUN: usize = 64;

/// Moves a streamed simulation gathers before it cuts them, by default.
pub const STREAM_BATCH: usize = 1 << 15;

/// True when the chord from `a` to `c` meets `vertices` (the polyline's inner vertices and
/// end, ending just before `c`) in order along it, each within `tol_xy` across it in XY
/// and `tol_z` of it in Z. Both paths are then linear in the chord parameter between
/// vertices, so every point of the polyline is within those tolerances of the chord point
/// at the same parameter and the other way round.
fn chord_holds(a: DVec3, vertices: &[DVec3], c: DVec3, tol_xy: f64, tol_z: f64) -> bool {
    let d = (c - a).truncate();
    let l2 = d.length_squared();
    if l2 <= 1e-18 {
        return false;
    }
    let inv_len = 1.0 / l2.sqrt();
    let mut t_prev = 0.0;
    for v in vertices {
        let r = (*v - a).truncate();
        let t = r.dot(d) / l2;
        if t <= t_prev
            || t >= 1.0
            || (r.perp_dot(d) * inv_len).abs() > tol_xy
            || (v.z - (a.z + t * (c.z - a.z))).abs() > tol_z
        {
            return false;
        }
        t_prev = t;
    }
    true
}

/// Canon → sweeps, one move at a time: tool changes, cycles expanded, arcs outside XY cut
/// into chords, runs of feed lines that stay within the coalescing tolerance of one chord
/// merged into one sweep (see [`SimConfig::coalesce_tolerance`]).
#[derive(Debug, Clone)]
struct Sweeper {
    tools: SimTools,
    models: Vec<(Option<u32>, ToolModel)>,
    tool: Option<u16>,
    chord_tol: f64,
    plunge_tan: f64,
    tol_z: f64,
    tol_xy: f64,
    /// The tool and end of the last sweep (for continuity).
    last: Option<(u16, DVec3)>,
    sweeps: Vec<Sweep>,
    /// When the last sweep is an open run of feed lines: its vertices after the start, its
    /// end last; empty otherwise.
    run: Vec<DVec3>,
}

impl Sweeper {
    fn new(tools: &SimTools, first_tool: Option<u32>, cfg: &SimConfig) -> Sweeper {
        let tol = cfg
            .coalesce_tolerance
            .unwrap_or(cfg.resolution / 20.0)
            .max(0.0);
        let mut s = Sweeper {
            tools: tools.clone(),
            models: Vec::new(),
            tool: None,
            chord_tol: cfg
                .off_plane_arc_tolerance
                .unwrap_or(cfg.resolution / 20.0)
                .max(1e-6),
            plunge_tan: cfg.plunge_angle_deg.to_radians().tan(),
            tol_z: tol,
            tol_xy: tol / 5.0,
            last: None,
            sweeps: Vec::new(),
            run: Vec::new(),
        };
        s.tool = tool_index(&s.tools, &mut s.models, first_tool);
        s
    }

    /// The tool models by index.
    fn models(&self) -> Vec<ToolModel> {
        self.models.iter().map(|m| m.1.clone()).collect()
    }

    /// Sweeps that no later move can extend.
    fn closed(&self) -> usize {
        self.sweeps.len() - usize::from(!self.run.is_empty())
    }

    /// Adds the sweeps of move `gi` (`mv`, from `from`); `locate` names the move in errors.
    fn step(
        &mut self,
        gi: u32,
        from: DVec3,
        mv: &Move,
        locate: &dyn Fn(Error) -> Error,
    ) -> Result<()> {
        match mv {
            Move::ToolChange { number } => {
                self.tool = tool_index(&self.tools, &mut self.models, Some(*number));
                if self.tool.is_none() {
                    return Err(locate(
                        Error::invalid(format!("tool T{number} is not in the tool list"))
                            .hint("add it to the tool library given with --tools"),
                    ));
                }
                Ok(())
            }
            Move::Cycle(c) => {
                let mut p = from;
                for m in expand_cycle(c, from) {
                    self.motion(gi, p, &m, locate)?;
                    if let Some(t) = m.target() {
                        p = t;
                    }
                }
                Ok(())
            }
            m => self.motion(gi, from, m, locate),
        }
    }

    fn motion(
        &mut self,
        gi: u32,
        from: DVec3,
        m: &Move,
        locate: &dyn Fn(Error) -> Error,
    ) -> Result<()> {
        match m {
            Move::Rapid { to } => self.push(gi, Geo::Line { a: from, b: *to }, true, locate),
            Move::Linear { to, .. } | Move::Probe { to, .. } => {
                self.push(gi, Geo::Line { a: from, b: *to }, false, locate)
            }
            Move::Arc {
                to,
                center,
                plane,
                dir,
                extra_turns,
                ..
            } => {
                let g = ArcGeometry::new(from, *to, *center, *plane, *dir, *extra_turns);
                if *plane == Plane::XY && g.radius > 1e-9 {
                    let arc = Geo::Arc {
                        c: g.center,
                        r: 0.5 * (g.radius + g.end_radius),
                        a0: g.start_angle,
                        sweep: g.sweep,
                        za: g.axis_start,
                        zb: g.axis_end,
                    };
                    self.push(gi, arc, false, locate)?;
                    if g.point_at(1.0).distance(*to) > 1e-9 {
                        let a = g.point_at(1.0);
                        self.push(gi, Geo::Line { a, b: *to }, false, locate)?;
                    }
                    Ok(())
                } else {
                    let n = g.segments_for(self.chord_tol);
                    let mut p = from;
                    for i in 1..=n {
                        let q = if i == n {
                            *to
                        } else {
                            g.point_at(i as f64 / n as f64)
                        };
                        self.push(gi, Geo::Line { a: p, b: q }, false, locate)?;
                        p = q;
                    }
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    fn push(
        &mut self,
        gi: u32,
        geo: Geo,
        rapid: bool,
        locate: &dyn Fn(Error) -> Error,
    ) -> Result<()> {
        let t = self.tool.ok_or_else(|| {
            locate(
                Error::invalid("a motion before any tool is known")
                    .hint("give --tool KIND:DIAMETER or a tool change before the first move"),
            )
        })?;
        let model = &self.models[t as usize].1;
        let reach = model.reach;
        let (bounds, start, end, descent) = match geo {
            Geo::Line { a, b } => {
                let xy = a.truncate().distance(b.truncate());
                let steep = b.z < a.z && (a.z - b.z) > xy * self.plunge_tan;
                (
                    Aabb2::from_points([a.truncate(), b.truncate()]).expanded(reach),
                    a,
                    b,
                    steep,
                )
            }
            Geo::Arc {
                c,
                r,
                a0,
                sweep,
                za,
                zb,
            } => {
                let g = ArcGeometry {
                    plane: Plane::XY,
                    center: c,
                    radius: r,
                    end_radius: r,
                    start_angle: a0,
                    sweep,
                    axis_start: za,
                    axis_end: zb,
                };
                let steep = zb < za && (za - zb) > sweep.abs() * r * self.plunge_tan;
                (
                    g.bounds().xy().expanded(reach),
                    g.point_at(0.0),
                    g.point_at(1.0),
                    steep,
                )
            }
        };
        let finite = match geo {
            Geo::Line { a, b } => a.is_finite() && b.is_finite(),
            Geo::Arc {
                c,
                r,
                a0,
                sweep,
                za,
                zb,
            } => c.is_finite() && [r, a0, sweep, za, zb].iter().all(|v| v.is_finite()),
        };
        if !(finite && bounds.min.is_finite() && bounds.max.is_finite()) {
            return Err(locate(Error::invalid(
                "a motion to a point that is not finite",
            )));
        }
        let continues = matches!(self.last, Some((lt, e)) if lt == t && e.distance(start) < 1e-6);
        self.last = Some((t, end));
        let plunge_check = !rapid && descent && !model.cutter.can_plunge();
        let line_end = match geo {
            Geo::Line { a, b } if !rapid && a.truncate().distance_squared(b.truncate()) > 1e-18 => {
                Some(b)
            }
            _ => None,
        };
        if let (Some(c), true, Some(prev)) = (line_end, continues, self.sweeps.last_mut()) {
            if let Geo::Line { a, .. } = prev.geo {
                if !self.run.is_empty()
                    && self.run.len() < MAX_RUN
                    && a.truncate().distance(c.truncate()) <= 4.0 * model.radius()
                    && prev.tool == t
                    && prev.plunge_check == plunge_check
                    && chord_holds(a, &self.run, c, self.tol_xy, self.tol_z)
                {
                    prev.geo = Geo::Line { a, b: c };
                    prev.bounds = Aabb2::from_points([a.truncate(), c.truncate()]).expanded(reach);
                    prev.last_mv = gi;
                    self.run.push(c);
                    return Ok(());
                }
            }
        }
        self.run.clear();
        if let (Some(b), true) = (line_end, self.tol_z > 0.0 || self.tol_xy > 0.0) {
            self.run.push(b);
        }
        self.sweeps.push(Sweep {
            geo,
            bounds,
            mv: gi,
            last_mv: gi,
            tool: t,
            rapid,
            continues,
            plunge_check,
        });
        Ok(())
    }
}

/// What a streamed simulation keeps instead of the program.
#[derive(Debug, Clone)]
struct Stream {
    sweeper: Sweeper,
    /// Moves not yet cut (their sweeps are pending), lowest index first.
    pending: Vec<MoveRef>,
    totals: MoveRecord,
    events: Vec<Event>,
    /// Moves that some cell may have been last cut by, by index (kept for verification
    /// only).
    causes: Vec<MoveRef>,
    /// Size of `causes` after its last pruning.
    causes_kept: usize,
    moves: usize,
    sweeps: usize,
    /// Section of the next move and its index there (a new section at each tool change,
    /// as the G-code interpreter splits them).
    section: usize,
    section_index: usize,
}

/// A material-removal simulation of one program on one stock: either of a whole program
/// in memory ([`Simulation::new`], playback with checkpoints) or of canon streamed in
/// ([`Simulation::streaming`], memory bounded by the stock).
#[derive(Debug, Clone)]
pub struct Simulation {
    pub config: SimConfig,
    pub plan: MemoryPlan,
    stock_shape: Stock,
    stock: DexelStock,
    initial_volume: f64,
    tools: Vec<ToolModel>,
    sweeps: Vec<Sweep>,
    bins: Vec<Vec<u32>>,
    moves: Vec<MoveRef>,
    records: Vec<MoveRecord>,
    applied: usize,
    dirty: bool,
    checkpoints: Vec<Checkpoint>,
    stream: Option<Box<Stream>>,
    meter: Option<engagement::Meter>,
    section_names: Vec<String>,
}

fn tool_index(
    tools: &SimTools,
    models: &mut Vec<(Option<u32>, ToolModel)>,
    number: Option<u32>,
) -> Option<u16> {
    if let Some(i) = models.iter().position(|(n, _)| *n == number) {
        return Some(i as u16);
    }
    let cutter = match number {
        Some(n) => tools
            .numbered
            .iter()
            .find(|(m, _)| *m == n)
            .map(|(_, c)| c)
            .or(tools.default.as_ref())?,
        None => tools
            .default
            .as_ref()
            .or(tools.numbered.first().map(|t| &t.1))?,
    };
    models.push((number, ToolModel::new(cutter)));
    Some((models.len() - 1) as u16)
}

/// Canon → sweeps, with the move table.
fn build_sweeps(
    toolpath: &Toolpath,
    tools: &SimTools,
    cfg: &SimConfig,
) -> Result<(Vec<Sweep>, Vec<MoveRef>, Vec<ToolModel>)> {
    let mut sweeper = Sweeper::new(tools, toolpath.sections.iter().find_map(|s| s.tool), cfg);
    let mut moves = Vec::with_capacity(toolpath.len());
    for (gi, st) in toolpath.walk(cfg.start).into_iter().enumerate() {
        let section = &toolpath.sections[st.section];
        let line = section.source_lines.get(st.index).copied();
        let at = MoveRef {
            index: gi,
            section: st.section,
            section_index: st.index,
            line,
            from: st.from.to_array(),
        };
        moves.push(at);
        sweeper.step(gi as u32, st.from, st.mv, &|e| {
            locate(e, &at, Some(&section.name))
        })?;
    }
    let models = sweeper.models();
    Ok((sweeper.sweeps, moves, models))
}

/// `e` placed at move `at`: its G-code line, else its place in its section.
fn locate(e: Error, at: &MoveRef, section_name: Option<&str>) -> Error {
    match at.line {
        Some(l) => e.at_line(l as usize),
        None => e.context(format!(
            "move {} of section `{}`",
            at.section_index + 1,
            section_name.unwrap_or("?")
        )),
    }
}

/// Tile indices a sweep's bounds touch.
fn tiles_of(grid: &Grid, b: &Aabb2) -> Option<(usize, usize, usize, usize)> {
    let (tx, ty) = grid.tiles();
    let span = grid.tile as f64 * grid.resolution;
    let f = |v: f64, o: f64, n: usize| ((v - o) / span).floor().clamp(-1.0, n as f64) as i64;
    let x0 = f(b.min.x, grid.origin.x, tx).max(0);
    let x1 = f(b.max.x, grid.origin.x, tx).min(tx as i64 - 1);
    let y0 = f(b.min.y, grid.origin.y, ty).max(0);
    let y1 = f(b.max.y, grid.origin.y, ty).min(ty as i64 - 1);
    (x0 <= x1 && y0 <= y1).then_some((x0 as usize, x1 as usize, y0 as usize, y1 as usize))
}

fn bin_entries(grid: &Grid, sweeps: &[Sweep]) -> usize {
    sweeps
        .iter()
        .filter_map(|s| tiles_of(grid, &s.bounds))
        .map(|(x0, x1, y0, y1)| (x1 - x0 + 1) * (y1 - y0 + 1))
        .sum()
}

/// Fills `bins` (one list per tile, cleared first) with the indices of the sweeps whose
/// bounds touch each tile, in program order, each list reserved to its size.
fn bin_sweeps(grid: &Grid, sweeps: &[Sweep], bins: &mut Vec<Vec<u32>>) {
    let (tx, ty) = grid.tiles();
    bins.resize_with(tx * ty, Vec::new);
    let spans: Vec<_> = sweeps.iter().map(|s| tiles_of(grid, &s.bounds)).collect();
    let mut counts = vec![0usize; tx * ty];
    for &(x0, x1, y0, y1) in spans.iter().flatten() {
        for y in y0..=y1 {
            for c in &mut counts[y * tx + x0..=y * tx + x1] {
                *c += 1;
            }
        }
    }
    for (b, c) in bins.iter_mut().zip(&counts) {
        b.clear();
        b.reserve_exact(*c);
    }
    for (si, span) in spans.iter().enumerate() {
        let Some((x0, x1, y0, y1)) = *span else {
            continue;
        };
        for y in y0..=y1 {
            for b in &mut bins[y * tx + x0..=y * tx + x1] {
                b.push(si as u32);
            }
        }
    }
}

/// Bytes a simulation at `grid` needs (stock, sweeps, tile lists, records, checkpoints,
/// the verification map when asked for).
fn estimate_bytes(grid: &Grid, sweeps: &[Sweep], moves: usize, cfg: &SimConfig) -> usize {
    let stock = DexelStock::estimate_bytes(grid);
    let (tx, ty) = grid.tiles();
    let bins = bin_entries(grid, sweeps) * 4 + tx * ty * std::mem::size_of::<Vec<u32>>();
    let per_move = std::mem::size_of::<MoveRef>() + std::mem::size_of::<MoveRecord>();
    let checkpoints = sweeps.len().checked_div(cfg.checkpoint_every).unwrap_or(0)
        * (stock + moves * std::mem::size_of::<MoveRecord>());
    stock
        + std::mem::size_of_val(sweeps)
        + bins
        + moves * per_move
        + checkpoints
        + verify_bytes(grid, cfg)
}

fn verify_bytes(grid: &Grid, cfg: &SimConfig) -> usize {
    if cfg.with_verification {
        grid.cells() * verify::BYTES_PER_CELL
    } else {
        0
    }
}

/// Bytes a streamed simulation at `grid` needs: the stock, one batch of sweeps (about four
/// tiles each), moves and records, and with verification the moves cells were last cut
/// by (at most one per cell).
fn estimate_stream_bytes(grid: &Grid, cfg: &SimConfig) -> usize {
    let (tx, ty) = grid.tiles();
    let batch = cfg.stream_batch.max(1)
        * (2 * std::mem::size_of::<Sweep>()
            + 16
            + std::mem::size_of::<MoveRef>()
            + std::mem::size_of::<MoveRecord>());
    let causes = if cfg.with_verification {
        grid.cells() * std::mem::size_of::<MoveRef>()
    } else {
        0
    };
    DexelStock::estimate_bytes(grid)
        + tx * ty * std::mem::size_of::<Vec<u32>>()
        + batch
        + causes
        + verify_bytes(grid, cfg)
}

/// Adds a sweep's effect (lengths × cells) to a move's record.
fn add_effect(r: &mut MoveRecord, e: &Effect, rapid: bool, area: f64) {
    r.removed_mm3 += e.removed * area;
    r.shank_mm3 += e.shank * area;
    r.holder_mm3 += e.holder * area;
    r.plunge_mm3 += e.centre * area;
    if rapid {
        r.rapid_mm3 += (e.removed + e.shank + e.holder) * area;
    }
}

fn add_record(total: &mut MoveRecord, r: &MoveRecord) {
    total.removed_mm3 += r.removed_mm3;
    total.shank_mm3 += r.shank_mm3;
    total.holder_mm3 += r.holder_mm3;
    total.plunge_mm3 += r.plunge_mm3;
    total.rapid_mm3 += r.rapid_mm3;
}

/// The notable things of one move's record, in a fixed order.
fn push_events(out: &mut Vec<Event>, at: MoveRef, r: &MoveRecord) {
    for (kind, volume_mm3) in [
        (EventKind::RapidCollision, r.rapid_mm3),
        (EventKind::Plunge, r.plunge_mm3),
        (EventKind::ShankContact, r.shank_mm3),
        (EventKind::HolderContact, r.holder_mm3),
    ] {
        if volume_mm3 > EVENT_VOLUME_EPS {
            out.push(Event {
                kind,
                at,
                volume_mm3,
            });
        }
    }
}

/// Checks the configuration, then picks the grid: at the resolution asked for when
/// `bytes(grid)` fits the budget, else coarsened (or refused); returns the grid, the bytes
/// and the coarsening message, with `cfg.resolution` updated.
fn plan_grid(
    stock: &Stock,
    cfg: &mut SimConfig,
    bytes_of: impl Fn(&Grid) -> usize,
) -> Result<(Grid, usize, Option<String>)> {
    if !(cfg.resolution.is_finite() && cfg.resolution > 0.0) {
        return Err(Error::invalid(format!(
            "the resolution must be a positive number of mm, not {}",
            cfg.resolution
        )));
    }
    let bounds = stock.bounds();
    if bounds.is_empty() || !bounds.min.is_finite() || !bounds.max.is_finite() {
        return Err(Error::invalid("the stock is empty or not finite"));
    }
    let mut grid = Grid::covering(&bounds, cfg.resolution, cfg.tile);
    let mut bytes = bytes_of(&grid);
    if bytes <= cfg.memory_budget {
        return Ok((grid, bytes, None));
    }
    if !cfg.coarsen {
        return Err(Error::invalid(format!(
            "a {} mm resolution needs about {} MB, over the budget of {} MB",
            cfg.resolution,
            bytes >> 20,
            cfg.memory_budget >> 20
        ))
        .hint("choose a coarser --resolution or a larger memory budget"));
    }
    let requested = cfg.resolution;
    let mut res = requested;
    for _ in 0..64 {
        res *= ((bytes as f64 / cfg.memory_budget as f64).sqrt() * 1.02).max(1.05);
        grid = Grid::covering(&bounds, res, cfg.tile);
        bytes = bytes_of(&grid);
        if bytes <= cfg.memory_budget {
            break;
        }
    }
    if bytes > cfg.memory_budget {
        return Err(Error::invalid(format!(
            "even at {res:.3} mm the simulation needs about {} MB, over the budget of {} MB",
            bytes >> 20,
            cfg.memory_budget >> 20
        ))
        .hint("raise the memory budget or simulate a shorter program"));
    }
    cfg.resolution = res;
    let message = format!(
        "resolution coarsened from {requested} mm to {res:.4} mm to stay within {} MB (needs about {} MB)",
        cfg.memory_budget >> 20,
        bytes >> 20
    );
    Ok((grid, bytes, Some(message)))
}

impl Simulation {
    /// Prepares the simulation of `toolpath` with `tools` on `stock`: works out the memory
    /// needed, refuses or coarsens a resolution that would exceed the budget, builds the
    /// dexels. Nothing is cut until [`Simulation::run`].
    pub fn new(
        toolpath: &Toolpath,
        tools: &SimTools,
        stock: &Stock,
        config: &SimConfig,
    ) -> Result<Simulation> {
        let mut cfg = config.clone();
        // Arc chords and coalescing follow the resolution asked for, even if coarsened.
        let (sweeps, moves, tools_used) = build_sweeps(toolpath, tools, config)?;
        let (grid, bytes, message) = plan_grid(stock, &mut cfg, |g| {
            estimate_bytes(g, &sweeps, moves.len(), config)
        })?;
        let mut sim = Simulation::with_stock(stock, cfg, grid, bytes, message, tools_used)?;
        bin_sweeps(&grid, &sweeps, &mut sim.bins);
        sim.records = vec![MoveRecord::default(); moves.len()];
        sim.meter = sim
            .config
            .measure_engagement
            .then(|| engagement::Meter::new(&sweeps, &sim.tools, &grid, sim.stock.z_max));
        sim.section_names = toolpath.sections.iter().map(|s| s.name.clone()).collect();
        if sim.config.engagement_limits_deg.is_empty() {
            sim.config.engagement_limits_deg = toolpath
                .sections
                .iter()
                .map(|s| s.engagement_limit_deg)
                .collect();
        }
        sim.sweeps = sweeps;
        sim.moves = moves;
        Ok(sim)
    }

    /// Prepares a simulation that is fed the program move by move ([`Simulation::feed`],
    /// then [`Simulation::finish`]) and holds the stock, not the program: sweeps are cut in
    /// batches of [`SimConfig::stream_batch`], per-move records are reduced to totals and events as
    /// each batch is done, and with verification only the moves that some cell was last
    /// cut by are kept. It cannot rewind ([`Simulation::run_to`] an earlier move).
    /// Sections are counted as the G-code interpreter splits them: a new one at each tool
    /// change; before the first tool change the default tool cuts.
    pub fn streaming(tools: &SimTools, stock: &Stock, config: &SimConfig) -> Result<Simulation> {
        let mut cfg = config.clone();
        let (grid, bytes, message) =
            plan_grid(stock, &mut cfg, |g| estimate_stream_bytes(g, config))?;
        let sweeper = Sweeper::new(tools, None, config);
        let mut sim = Simulation::with_stock(stock, cfg, grid, bytes, message, Vec::new())?;
        sim.stream = Some(Box::new(Stream {
            sweeper,
            pending: Vec::new(),
            totals: MoveRecord::default(),
            events: Vec::new(),
            causes: Vec::new(),
            causes_kept: 0,
            moves: 0,
            sweeps: 0,
            section: 0,
            section_index: 0,
        }));
        Ok(sim)
    }

    fn with_stock(
        stock: &Stock,
        cfg: SimConfig,
        grid: Grid,
        bytes: usize,
        message: Option<String>,
        tools: Vec<ToolModel>,
    ) -> Result<Simulation> {
        let stock_dexels = DexelStock::from_stock(stock, grid)?;
        Ok(Simulation {
            plan: MemoryPlan {
                resolution: cfg.resolution,
                cells: grid.cells(),
                bytes,
                message,
            },
            config: cfg,
            stock_shape: stock.clone(),
            initial_volume: stock_dexels.volume(),
            stock: stock_dexels,
            tools,
            sweeps: Vec::new(),
            bins: Vec::new(),
            moves: Vec::new(),
            records: Vec::new(),
            applied: 0,
            dirty: false,
            checkpoints: Vec::new(),
            stream: None,
            meter: None,
            section_names: Vec::new(),
        })
    }

    /// Simulates the next move of a streamed program: `mv` from `from`, read from G-code
    /// line `line` when it came from a file. Does nothing to a simulation of a program in
    /// memory but return an error.
    pub fn feed(
        &mut self,
        mv: &Move,
        from: DVec3,
        line: Option<u32>,
        progress: &Progress,
    ) -> Result<()> {
        let Some(st) = self.stream.as_mut() else {
            return Err(Error::invalid(
                "moves are fed only to a streamed simulation (Simulation::streaming)",
            ));
        };
        if matches!(mv, Move::ToolChange { .. }) && st.section_index > 0 {
            st.section += 1;
            st.section_index = 0;
        }
        let at = MoveRef {
            index: st.moves,
            section: st.section,
            section_index: st.section_index,
            line,
            from: from.to_array(),
        };
        st.moves += 1;
        st.section_index += 1;
        st.pending.push(at);
        st.sweeper
            .step(at.index as u32, from, mv, &|e| locate(e, &at, None))?;
        let batch = self.config.stream_batch.max(1);
        if st.pending.len() >= batch || st.sweeper.closed() >= batch {
            self.cut_stream(false, progress)?;
        }
        Ok(())
    }

    /// Cuts what is still pending of a streamed program.
    pub fn finish(&mut self, progress: &Progress) -> Result<()> {
        if self.stream.is_some() {
            self.cut_stream(true, progress)?;
        }
        Ok(())
    }

    /// Cuts the closed sweeps of the stream (all of them when `all`), then reduces the
    /// records of the moves done to totals and events.
    fn cut_stream(&mut self, all: bool, progress: &Progress) -> Result<()> {
        let Some(mut st) = self.stream.take() else {
            return Ok(());
        };
        let result = self.cut_batch(&mut st, all, progress);
        self.stream = Some(st);
        result
    }

    fn cut_batch(&mut self, st: &mut Stream, all: bool, progress: &Progress) -> Result<()> {
        let n = if all {
            st.sweeper.run.clear();
            st.sweeper.sweeps.len()
        } else {
            st.sweeper.closed()
        };
        self.tools = st.sweeper.models();
        self.sweeps.clear();
        self.sweeps.extend(st.sweeper.sweeps.drain(..n));
        let grid = self.stock.grid;
        bin_sweeps(&grid, &self.sweeps, &mut self.bins);
        let effects = self.cut(0, self.sweeps.len(), progress)?;
        let base = st.pending.first().map_or(st.moves, |m| m.index);
        let done = st
            .sweeper
            .sweeps
            .first()
            .map_or(st.moves, |s| s.mv as usize)
            - base;
        let mut records = vec![MoveRecord::default(); done];
        let area = grid.cell_area();
        for (si, e) in effects {
            let s = &self.sweeps[si as usize];
            add_effect(&mut records[s.mv as usize - base], &e, s.rapid, area);
        }
        for (at, r) in st.pending.drain(..done).zip(&records) {
            add_record(&mut st.totals, r);
            push_events(&mut st.events, at, r);
            if self.config.with_verification && *r != MoveRecord::default() {
                st.causes.push(at);
            }
        }
        st.sweeps += n;
        self.sweeps.clear();
        progress.advance(done as u64);
        // Pruned each time it has grown by a stock's worth of cells (or a batch), so it
        // stays within a few times the cells, whatever the program's length.
        let slack = grid.cells().max(self.config.stream_batch);
        if st.causes.len() >= st.causes_kept + slack {
            let mut cut_by: Vec<u32> = self
                .stock
                .tiles
                .iter()
                .flat_map(|t| (0..t.w * t.h).map(|k| t.last_cut(k)))
                .filter(|&m| m > 0)
                .collect();
            cut_by.sort_unstable();
            cut_by.dedup();
            st.causes
                .retain(|m| cut_by.binary_search(&(m.index as u32 + 1)).is_ok());
            st.causes_kept = st.causes.len();
        }
        Ok(())
    }

    /// The stock as it is now.
    pub fn stock(&self) -> &DexelStock {
        &self.stock
    }

    /// Volume of the stock before any cut (mm³, as the dexels hold it).
    pub fn initial_volume(&self) -> f64 {
        self.initial_volume
    }

    /// The moves of a program in memory (empty for a streamed one: see
    /// [`Simulation::move_ref`]).
    pub fn moves(&self) -> &[MoveRef] {
        &self.moves
    }

    /// Number of moves of the program (fed so far, when streamed).
    pub fn move_count(&self) -> usize {
        match &self.stream {
            Some(st) => st.moves,
            None => self.moves.len(),
        }
    }

    /// Number of sweeps (primitive motions, after coalescing) of the program (cut so far,
    /// when streamed).
    pub fn sweep_count(&self) -> usize {
        match &self.stream {
            Some(st) => st.sweeps,
            None => self.sweeps.len(),
        }
    }

    /// Where move `index` came from: any move of a program in memory; of a streamed one,
    /// a move not yet cut, one that some cell was last cut by (with verification), or one
    /// of an event.
    pub fn move_ref(&self, index: usize) -> Option<MoveRef> {
        let Some(st) = &self.stream else {
            return self.moves.get(index).copied();
        };
        let find = |list: &[MoveRef]| {
            list.binary_search_by_key(&index, |m| m.index)
                .ok()
                .map(|k| list[k])
        };
        find(&st.causes)
            .or_else(|| find(&st.pending))
            .or_else(|| st.events.iter().find(|e| e.at.index == index).map(|e| e.at))
    }

    /// Per-move totals of a program in memory (moves not yet simulated are zero; empty
    /// for a streamed program, whose totals and events are kept instead).
    pub fn records(&self) -> &[MoveRecord] {
        &self.records
    }

    /// The sweeps (primitive motions) of a program in memory.
    pub fn sweeps(&self) -> &[Sweep] {
        &self.sweeps
    }

    /// Moves simulated so far: the next move to simulate.
    pub fn position(&self) -> usize {
        if let Some(st) = &self.stream {
            return st.pending.first().map_or(st.moves, |m| m.index);
        }
        self.sweeps
            .get(self.applied)
            .map(|s| s.mv as usize)
            .unwrap_or(self.moves.len())
    }

    /// Bytes held now (stock, sweeps, tile lists, records, checkpoints, the stream's
    /// batch and kept moves).
    pub fn memory_bytes(&self) -> usize {
        let stream = self.stream.as_ref().map_or(0, |st| {
            st.sweeper.sweeps.capacity() * std::mem::size_of::<Sweep>()
                + (st.pending.capacity() + st.causes.capacity()) * std::mem::size_of::<MoveRef>()
                + st.events.capacity() * std::mem::size_of::<Event>()
        });
        self.stock.memory_bytes()
            + stream
            + self.meter.as_ref().map_or(0, |m| m.memory_bytes())
            + self.sweeps.capacity() * std::mem::size_of::<Sweep>()
            + self
                .bins
                .iter()
                .map(|b| b.capacity() * 4 + std::mem::size_of::<Vec<u32>>())
                .sum::<usize>()
            + self.moves.capacity() * std::mem::size_of::<MoveRef>()
            + self.records.capacity() * std::mem::size_of::<MoveRecord>()
            + self
                .checkpoints
                .iter()
                .map(|c| {
                    c.tiles.iter().map(|t| t.memory_bytes()).sum::<usize>()
                        + c.records.capacity() * std::mem::size_of::<MoveRecord>()
                })
                .sum::<usize>()
    }

    /// Simulates the whole program (for a streamed one: what is still pending).
    pub fn run(&mut self, progress: &Progress) -> Result<()> {
        if self.stream.is_some() {
            return self.finish(progress);
        }
        self.run_to(self.moves.len(), progress)
    }

    /// Plays the program up to (not including) move `target`: from the nearest checkpoint
    /// at or before it when that is further on than the stock is (always for an earlier
    /// move), else forward from where it is. A coalesced run of moves is played whole, so
    /// the stock stops before the run that holds `target`.
    pub fn run_to(&mut self, target: usize, progress: &Progress) -> Result<()> {
        if self.stream.is_some() {
            return Err(Error::invalid(
                "a streamed simulation does not keep the program to play it back",
            ));
        }
        let target_sweep = self
            .sweeps
            .partition_point(|s| (s.last_mv as usize) < target);
        let checkpoint_ahead = self
            .checkpoints
            .iter()
            .any(|c| c.applied > self.applied && c.applied <= target_sweep);
        if target_sweep < self.applied || self.dirty || checkpoint_ahead {
            self.restore(target_sweep);
        }
        progress.start((target_sweep - self.applied) as u64);
        let every = self.config.checkpoint_every;
        while self.applied < target_sweep {
            let end = match self.applied.checked_div(every) {
                Some(q) => ((q + 1) * every).min(target_sweep),
                None => target_sweep,
            };
            self.apply_range(self.applied, end, progress)?;
            if every > 0 && end % every == 0 && !self.checkpoints.iter().any(|c| c.applied == end) {
                self.checkpoints.push(Checkpoint {
                    applied: end,
                    tiles: self.stock.tiles.clone(),
                    records: self.records.clone(),
                });
            }
        }
        Ok(())
    }

    /// Brings the stock back to the state after `applied` sweeps or earlier.
    fn restore(&mut self, applied: usize) {
        let best = self
            .checkpoints
            .iter()
            .filter(|c| c.applied <= applied)
            .max_by_key(|c| c.applied);
        match best {
            Some(c) => {
                self.stock.tiles = c.tiles.clone();
                self.records = c.records.clone();
                self.applied = c.applied;
            }
            None => {
                self.stock = DexelStock::from_stock(&self.stock_shape, self.stock.grid)
                    .expect("rebuilding stock that was built before");
                self.records = vec![MoveRecord::default(); self.moves.len()];
                self.applied = 0;
            }
        }
        self.dirty = false;
        if let Some(m) = &mut self.meter {
            m.forget_from(self.applied);
        }
    }

    fn apply_range(&mut self, from: usize, to: usize, progress: &Progress) -> Result<()> {
        let effects = self.cut(from, to, progress)?;
        let area = self.stock.grid.cell_area();
        for (si, e) in effects {
            let s = &self.sweeps[si as usize];
            add_effect(&mut self.records[s.mv as usize], &e, s.rapid, area);
        }
        progress.advance((to - from) as u64);
        self.applied = to;
        Ok(())
    }

    /// Cuts sweeps `from..to` tile by tile in parallel; returns what each did, merged in
    /// tile order (so the same for every thread count).
    fn cut(&mut self, from: usize, to: usize, progress: &Progress) -> Result<Vec<(u32, Effect)>> {
        let grid = self.stock.grid;
        let sweeps = &self.sweeps;
        let tools = &self.tools;
        let centre: Vec<f64> = tools
            .iter()
            .map(|t| (0.25 * t.radius()).max(0.75 * grid.resolution))
            .collect();
        let meter = self.meter.as_ref();
        type TileOut = (Vec<(u32, Effect)>, Vec<engagement::Hit>);
        let per_tile: Vec<Option<TileOut>> = self
            .stock
            .tiles
            .par_iter_mut()
            .zip(self.bins.par_iter())
            .map(|(tile, bin)| {
                let lo = bin.partition_point(|&s| (s as usize) < from);
                let hi = bin.partition_point(|&s| (s as usize) < to);
                let (mut out, mut hits) = (Vec::new(), Vec::new());
                let mut walk = meter.map(|_| engagement::Scratch::new(tile));
                for (n, &si) in bin[lo..hi].iter().enumerate() {
                    if n % 1024 == 1023 && progress.is_cancelled() {
                        return None;
                    }
                    let s = &sweeps[si as usize];
                    let (tool, centre) = (&tools[s.tool as usize], centre[s.tool as usize]);
                    // The meter reads the tile as the sweep finds it, before the cut.
                    if let (Some(m), Some(w)) = (meter, walk.as_mut()) {
                        m.walk(tile, &grid, si as usize, s, w, &mut hits);
                    }
                    let e = sweep::apply(tile, &grid, s, tool, centre);
                    if let Some(w) = walk.as_mut() {
                        w.swept(e != Effect::default());
                    }
                    if e != Effect::default() {
                        out.push((si, e));
                    }
                }
                Some((out, hits))
            })
            .collect();
        if per_tile.iter().any(|t| t.is_none()) {
            self.dirty = true;
            return Err(Error::cancelled());
        }
        let mut all = Vec::new();
        for (effects, hits) in per_tile.into_iter().flatten() {
            if let Some(m) = &mut self.meter {
                m.merge(&hits);
            }
            all.extend(effects);
        }
        Ok(all)
    }

    /// Total volume removed by the flutes (mm³).
    pub fn removed_volume(&self) -> f64 {
        match &self.stream {
            Some(st) => st.totals.removed_mm3,
            None => self.records.iter().map(|r| r.removed_mm3).sum(),
        }
    }

    /// The notable moves: rapids into material, plunges, shank and holder contact.
    pub fn events(&self) -> Vec<Event> {
        if let Some(st) = &self.stream {
            return st.events.clone();
        }
        let mut out = Vec::new();
        for (at, r) in self.moves.iter().zip(&self.records) {
            push_events(&mut out, *at, r);
        }
        out
    }

    /// Each move's engagement so far, when the simulation measures it.
    pub fn engagement(&self) -> Option<Vec<engagement::MoveEngagement>> {
        let m = self.meter.as_ref()?;
        Some(m.per_move(&self.sweeps, self.moves.len()))
    }

    /// The name of section `k` of the program.
    pub fn section_name(&self, k: usize) -> &str {
        self.section_names.get(k).map_or("", |s| s.as_str())
    }

    /// The cell grid.
    pub fn grid(&self) -> Grid {
        self.stock.grid
    }

    /// Centre of cell (i, j) at the top of its material, if any.
    pub fn surface_point(&self, i: usize, j: usize) -> Option<DVec3> {
        let c: DVec2 = self.stock.grid.center(i, j);
        self.stock.top(i, j).map(|z| c.extend(z))
    }
}

/// Everything one simulation run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub sim: Simulation,
    pub verification: Option<verify::Verification>,
    pub time: Option<TimeEstimate>,
    pub report: output::SimReport,
}

/// Simulates `toolpath` on `stock` with `tools`: removal, then verification against
/// `part` and the cycle time on `machine` when given, and the report.
#[allow(clippy::too_many_arguments)]
pub fn run_program(
    name: &str,
    toolpath: &Toolpath,
    tools: &SimTools,
    stock: &Stock,
    machine: Option<&crate::machine::Machine>,
    part: Option<&crate::geom::Mesh>,
    config: &SimConfig,
    check: &verify::VerifyConfig,
    progress: &Progress,
) -> Result<Outcome> {
    let started = std::time::Instant::now();
    let mut cfg = config.clone();
    cfg.with_verification |= part.is_some();
    let mut sim = Simulation::new(toolpath, tools, stock, &cfg)?;
    sim.run(progress)?;
    let time = machine
        .map(|m| planner::estimate_with(toolpath, &PlannerConfig::from_machine(m), cfg.start));
    Ok(outcome(name, config, sim, part, check, time, started))
}

/// Simulates a program streamed in by `read`, which calls the function it is given with
/// each move in program order (the move, where the tool was before it, its G-code line):
/// the simulation holds the stock, not the program ([`Simulation::streaming`]), and the
/// cycle time on `machine` is planned as the moves come. Otherwise as [`run_program`].
#[allow(clippy::too_many_arguments)]
pub fn run_streamed(
    name: &str,
    tools: &SimTools,
    stock: &Stock,
    machine: Option<&crate::machine::Machine>,
    part: Option<&crate::geom::Mesh>,
    config: &SimConfig,
    check: &verify::VerifyConfig,
    progress: &Progress,
    read: impl FnOnce(&mut dyn FnMut(&Move, DVec3, Option<u32>)) -> Result<()>,
) -> Result<Outcome> {
    let started = std::time::Instant::now();
    let mut cfg = config.clone();
    cfg.with_verification |= part.is_some();
    let mut sim = Simulation::streaming(tools, stock, &cfg)?;
    let start = cfg.start.unwrap_or(DVec3::ZERO);
    let mut estimator =
        machine.map(|m| planner::Estimator::new(&PlannerConfig::from_machine(m), start));
    let mut failed = None;
    read(&mut |mv, from, line| {
        if failed.is_none() {
            failed = sim.feed(mv, from, line, progress).err();
        }
        if let Some(e) = estimator.as_mut() {
            e.push(mv);
        }
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    sim.finish(progress)?;
    let time = estimator.map(planner::Estimator::finish);
    Ok(outcome(name, config, sim, part, check, time, started))
}

/// Verification and the report of a finished simulation.
fn outcome(
    name: &str,
    config: &SimConfig,
    sim: Simulation,
    part: Option<&crate::geom::Mesh>,
    check: &verify::VerifyConfig,
    time: Option<TimeEstimate>,
    started: std::time::Instant,
) -> Outcome {
    let verification = part.map(|p| verify::verify(&sim, p, check));
    let report = output::report(
        name,
        config.resolution,
        &sim,
        verification.as_ref(),
        time.as_ref(),
        started.elapsed().as_secs_f64(),
    );
    Outcome {
        sim,
        verification,
        time,
        report,
    }
}
