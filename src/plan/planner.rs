//! The process plan: a part's features turned into the operations of an editable job,
//! in the order a machinist cuts them — face, rough, finish, holes, 3D finishing, and the
//! outline with its tabs last — each with the tool chosen for it and a comment saying why.
//!
//! Tools come from the job's library: the largest end mill that fits a feature (its
//! narrowest place and its depth) roughs it, leaving `stock_to_leave`; a rest pass then
//! finishes walls and floor with the same tool where its radius fits the corners, or with
//! the largest one that does. Through holes take a drill of their size; blind flat-bottomed
//! holes, and holes no drill matches, are helix-milled. Feeds and speeds are left to the
//! job's material (or the tools' own data), so each operation's report states them.

use super::features::{hole_groups, Features, Hole, Pocket, Slot, Step, Surface3d, SurfaceKind};
use crate::geom::region::{Contour, Region};
use crate::job::spec::OperationSpec;
use crate::tool::{CutterShape, Tool, ToolLibrary};
use toml::Value;

/// What the planner needs to know besides the features.
#[derive(Debug, Clone)]
pub struct PlanContext<'a> {
    pub tools: &'a ToolLibrary,
    /// Z of the stock's top and bottom (work coordinates).
    pub stock_top: f64,
    pub stock_bottom: f64,
    /// Radial and axial stock the roughing passes leave for the finishing ones (mm).
    pub stock_to_leave: f64,
    /// Holding tabs on the outline.
    pub tabs: u32,
    /// The job's chordal tolerance (mm).
    pub tolerance: f64,
    /// True when the job has the part's model, so that pockets and holes can be taken
    /// from it (`within`, a drill's diameter search); else every area is written out.
    pub from_model: bool,
}

/// The planned operations and what the planner could not plan, or chose, and why.
#[derive(Debug, Clone, Default)]
pub struct Planned {
    pub operations: Vec<OperationSpec>,
    pub notes: Vec<String>,
}

/// Holes within this of each other in diameter (mm) are one size.
const HOLE_SIZE_TOLERANCE: f64 = 0.02;
/// A drill is the hole's size when within this of its diameter (mm).
const DRILL_MATCH: f64 = 0.05;
/// Clearance between a tool and the narrowest place it must pass (mm).
const PASS_CLEARANCE: f64 = 0.1;
/// How far a `within` area reaches past a feature's mouth (mm).
const WITHIN_MARGIN: f64 = 0.5;
/// Depth cut below the part's bottom by the outline so that the part comes free (mm).
const BREAKTHROUGH: f64 = 0.5;
/// A hole is helix-milled by a tool of at most this fraction of its diameter, leaving
/// the helix a radius of a tenth of the hole's or more.
const HELIX_TOOL_FRACTION: f64 = 0.8;
/// A tool of the corner's radius finishes it; a corner read from a mesh's chords may come
/// out this much smaller (mm).
const CORNER_TOLERANCE: f64 = 0.05;
/// Scallop height of 3D finishing (mm).
const SCALLOP: f64 = 0.01;

/// Plans every feature. Operations come in cutting order; features nothing in the
/// library can cut are left out with a note naming them.
pub fn plan_operations(f: &Features, ctx: &PlanContext) -> Planned {
    let mut p = Planner {
        ctx,
        out: Planned::default(),
    };
    p.face(f);
    for (i, pocket) in f.pockets.iter().enumerate() {
        if pocket.parent.is_none() {
            p.pocket(f, i);
        }
    }
    for slot in &f.slots {
        p.slot(f, slot);
    }
    for step in &f.steps {
        p.step(f, step);
    }
    for group in hole_groups(&f.holes, HOLE_SIZE_TOLERANCE) {
        p.holes(&group);
    }
    for s in &f.surfaces {
        p.surface(s);
    }
    p.outline(f);
    p.out
}

/// What a roughing pass and the rest pass finishing after it share: the name, the key
/// naming the area (`within` or `region`) with its value, the heights, and keys such as
/// the pattern and the entry.
struct Clearing {
    label: String,
    area: (&'static str, Value),
    top: f64,
    floor: f64,
    shared: Vec<(&'static str, Value)>,
}

/// "`what` W × H at (x, y)" for an area's bounds.
fn area_label(what: &str, b: crate::geom::Aabb2) -> String {
    format!(
        "{what} {:.0} × {:.0} at ({:.1}, {:.1})",
        b.max.x - b.min.x,
        b.max.y - b.min.y,
        (b.min.x + b.max.x) / 2.0,
        (b.min.y + b.max.y) / 2.0
    )
}

/// An area cut down from a side: its plan region, heights, and the largest tool for it.
struct OpenArea<'r> {
    region: &'r Region,
    top: f64,
    floor: f64,
    max_d: f64,
}

struct Planner<'a> {
    ctx: &'a PlanContext<'a>,
    out: Planned,
}

/// End mills (flat or bull-nose), largest first.
fn end_mills(tools: &ToolLibrary) -> Vec<&Tool> {
    let mut v: Vec<&Tool> = tools
        .tools
        .iter()
        .filter(|t| {
            matches!(
                t.cutter.shape,
                CutterShape::Flat | CutterShape::BullNose { .. }
            )
        })
        .collect();
    v.sort_by(|a, b| {
        b.cutter
            .diameter
            .total_cmp(&a.cutter.diameter)
            .then(a.number.cmp(&b.number))
    });
    v
}

/// The largest end mill of diameter at most `max_d` whose flutes reach `depth`.
fn largest_end_mill(tools: &ToolLibrary, max_d: f64, depth: f64) -> Option<&Tool> {
    end_mills(tools)
        .into_iter()
        .find(|t| t.cutter.diameter <= max_d + 1e-9 && t.cutter.flute_length >= depth - 1e-9)
}

fn describe(t: &Tool) -> String {
    format!("T{} ({})", t.number, t.name)
}

fn mm(v: f64) -> String {
    format!("{v:.3}")
}

/// `v` to the thousandth of a millimetre the planned job is written in.
pub(super) fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// `[x, y, r]` of a circle, as region tables write it.
fn circle_value(c: glam::DVec2, r: f64) -> Value {
    Value::Array(vec![
        round3(c.x).into(),
        round3(c.y).into(),
        round3(r).into(),
    ])
}

/// A region table naming one circle.
fn circle_table(c: glam::DVec2, r: f64) -> toml::Table {
    let mut t = toml::Table::new();
    t.insert("circle".into(), circle_value(c, r));
    t
}

/// A closed loop as a region table: a circle when it is one, else a polygon within `tol`
/// (a region polygon may run either way round).
fn loop_table(c: &Contour, tol: f64) -> toml::Table {
    if let Some((centre, r)) = as_circle(c) {
        return circle_table(centre, r);
    }
    let mut t = toml::Table::new();
    t.insert("polygon".into(), points(&c.to_polyline(tol)));
    t
}

fn points(pts: &[glam::DVec2]) -> Value {
    Value::Array(
        pts.iter()
            .map(|p| Value::Array(vec![round3(p.x).into(), round3(p.y).into()]))
            .collect(),
    )
}

/// The centre and radius of a loop that is one full circle of arcs.
fn as_circle(c: &Contour) -> Option<(glam::DVec2, f64)> {
    let b = c.bounds();
    let centre = (b.min + b.max) / 2.0;
    let r = (b.max.x - b.min.x) / 2.0;
    if r <= 0.0 || ((b.max.y - b.min.y) / 2.0 - r).abs() > 1e-6 * r.max(1.0) {
        return None;
    }
    let mut sweep = 0.0;
    for s in c.segments() {
        if s.bulge() == 0.0 || (s.radius() - r).abs() > 1e-6 * r.max(1.0) {
            return None;
        }
        if (s.start() - centre).length() - r > 1e-6 * r.max(1.0) {
            return None;
        }
        sweep += s.sweep().abs();
    }
    ((sweep - std::f64::consts::TAU).abs() < 1e-6).then_some((centre, r))
}

/// A region (one outer loop and its holes) as a region table: islands as polygons, or
/// `island_circles` where they are circles. Regions with several outer loops give one
/// table per outer.
fn region_tables(r: &Region, tol: f64) -> Vec<toml::Table> {
    let mut out = Vec::new();
    for face in r.faces() {
        let mut t = loop_table(&face.outer, tol);
        let mut polys = Vec::new();
        let mut circles = Vec::new();
        for h in &face.holes {
            match as_circle(h) {
                Some((c, rad)) => circles.push(circle_value(c, rad)),
                None => polys.push(points(&h.to_polyline(tol))),
            }
        }
        if !polys.is_empty() {
            t.insert("islands".into(), Value::Array(polys));
        }
        if !circles.is_empty() {
            t.insert("island_circles".into(), Value::Array(circles));
        }
        out.push(t);
    }
    out
}

/// The areas a `within` key names: each outer loop of `r`, grown by `margin`.
fn within_value(r: &Region, margin: f64) -> Value {
    let outers = Region::from_loops(r.outers().cloned().collect()).offset(margin);
    let tables: Vec<Value> = outers
        .outers()
        .map(|o| Value::Table(loop_table(o, 0.02)))
        .collect();
    Value::Array(tables)
}

fn op(kind: &str, tool: &Tool, name: String, comment: String) -> OperationSpec {
    let mut o = OperationSpec::new(kind, tool.number);
    o.name = Some(name);
    o.comment = Some(comment);
    o
}

fn set(o: &mut OperationSpec, key: &str, v: impl Into<Value>) {
    o.params.insert(key.into(), v.into());
}

impl Planner<'_> {
    /// What names a closed feature's area in its operations: `within` its mouth grown by
    /// `margin` when the job has the model (which gives the walls at every level), else
    /// the area itself.
    fn area_key(&self, r: &Region, margin: f64) -> (&'static str, Value) {
        match self.ctx.from_model {
            true => ("within", within_value(r, margin)),
            false => {
                let tables = region_tables(r, self.ctx.tolerance / 2.0);
                (
                    "region",
                    Value::Table(tables.into_iter().next().unwrap_or_default()),
                )
            }
        }
    }

    /// A pocket operation of `c` for `stage` ("rough" or "finish").
    fn clearing_op(c: &Clearing, stage: &str, t: &Tool, comment: String) -> OperationSpec {
        let mut o = op("pocket", t, format!("{stage} {}", c.label), comment);
        set(&mut o, c.area.0, c.area.1.clone());
        set(&mut o, "top", round3(c.top));
        set(&mut o, "bottom", round3(c.floor));
        for (k, v) in &c.shared {
            set(&mut o, k, v.clone());
        }
        o
    }

    /// Roughs `c` with `t`, leaving the stock to leave on walls and floor.
    fn rough(&mut self, c: &Clearing, t: &Tool, comment: String) {
        let mut o = Self::clearing_op(c, "rough", t, comment);
        set(&mut o, "stock_to_leave", self.ctx.stock_to_leave);
        set(&mut o, "axial_stock_to_leave", self.ctx.stock_to_leave);
        self.push(o);
    }

    /// Finishes `c` with `t` where the operations before left stock (a rest pass).
    fn finish(&mut self, c: &Clearing, t: &Tool, comment: String) {
        let mut o = Self::clearing_op(c, "finish", t, comment);
        set(&mut o, "rest", "previous");
        self.push(o);
    }

    fn note(&mut self, s: String) {
        self.out.notes.push(s);
    }

    fn push(&mut self, o: OperationSpec) {
        self.out.operations.push(o);
    }

    fn part_top(&self, f: &Features) -> f64 {
        match (&f.top, &f.bounds) {
            (Some(t), _) => t.z,
            (None, Some(b)) => b.max.z,
            (None, None) => self.ctx.stock_top,
        }
    }

    fn face(&mut self, f: &Features) {
        let top = self.part_top(f);
        let depth = self.ctx.stock_top - top;
        if depth <= 0.01 {
            return;
        }
        let Some(t) = end_mills(self.ctx.tools).into_iter().next() else {
            self.note("facing: the library has no end mill".into());
            return;
        };
        let mut o = op(
            "face",
            t,
            "face top".into(),
            format!(
                "the stock stands {} mm above the part's top at Z {}; {} is the largest end mill",
                mm(depth),
                mm(top),
                describe(t)
            ),
        );
        set(&mut o, "depth", round3(depth));
        set(&mut o, "pattern", "zigzag");
        self.push(o);
    }

    /// A pocket and the pockets that open from its floor: one roughing and one finishing
    /// operation over all of them.
    fn pocket(&mut self, f: &Features, root: usize) {
        let mut tree = vec![root];
        let mut i = 0;
        while i < tree.len() {
            let at = tree[i];
            tree.extend((0..f.pockets.len()).filter(|&k| f.pockets[k].parent == Some(at)));
            i += 1;
        }
        let ps: Vec<&Pocket> = tree.iter().map(|&k| &f.pockets[k]).collect();
        let top = ps[0].top;
        let floor = ps.iter().map(|p| p.floor).fold(f64::INFINITY, f64::min);
        let width = ps.iter().map(|p| p.min_width).fold(f64::INFINITY, f64::min);
        let corner = ps
            .iter()
            .map(|p| p.corner_radius)
            .fold(f64::INFINITY, f64::min);
        let label = area_label("pocket", ps[0].region.bounds());
        let depth = top - floor;
        let reach = self.ctx.stock_top - floor;
        let Some(rough) = largest_end_mill(self.ctx.tools, width - PASS_CLEARANCE, reach) else {
            self.note(format!(
                "{label}: no end mill narrower than its {} mm width reaches its floor {} mm down; not planned",
                mm(width),
                mm(reach)
            ));
            return;
        };
        let s = self.ctx.stock_to_leave;
        let c = Clearing {
            label: label.clone(),
            area: self.area_key(&ps[0].region, WITHIN_MARGIN),
            top,
            floor,
            shared: vec![("pattern", "contour".into()), ("entry", "helix".into())],
        };
        let steps = if ps.len() > 1 {
            format!(", with {} stepped pocket(s) in its floor", ps.len() - 1)
        } else {
            String::new()
        };
        let islands: usize = ps.iter().map(|p| p.islands.len()).sum();
        let isl = if islands > 0 {
            format!(" around {islands} island(s)")
        } else {
            String::new()
        };
        self.rough(
            &c,
            rough,
            format!(
                "{label}, {} mm deep{steps}{isl}, narrowest {} mm: {} is the largest end mill that passes and reaches; {} mm left for finishing",
                mm(depth),
                mm(width),
                describe(rough),
                mm(s)
            ),
        );
        let fits = |t: &Tool| corner > 0.0 && t.cutter.radius() <= corner + CORNER_TOLERANCE;
        let finish = if fits(rough) {
            Some((rough, "its radius fits the corners".to_string()))
        } else if corner > 0.0 {
            largest_end_mill(self.ctx.tools, 2.0 * (corner + CORNER_TOLERANCE), reach).map(|t| {
                (
                    t,
                    format!(
                        "the corners' {} mm radius needs a tool no larger",
                        mm(corner)
                    ),
                )
            })
        } else {
            end_mills(self.ctx.tools)
                .into_iter()
                .rfind(|t| t.cutter.flute_length >= reach)
                .map(|t| {
                    (
                        t,
                        "the corners are sharp: the smallest end mill leaves the least".into(),
                    )
                })
        };
        let Some((t, why)) = finish else {
            self.note(format!(
                "{label}: no end mill fits its {} mm corners; the roughing tool's radius stays there",
                mm(corner)
            ));
            return;
        };
        if corner == 0.0 {
            self.note(format!(
                "{label}: its corners are sharp; {} leaves a {} mm radius in them",
                describe(t),
                mm(t.cutter.radius())
            ));
        }
        self.finish(
            &c,
            t,
            format!(
                "walls and floor to size where the roughing left stock: {}, {why}",
                describe(t)
            ),
        );
    }

    /// An area open to a side: the region grown past the outline (where there is no part)
    /// so that the tool clears to the edge, roughed and finished.
    fn open_area(&mut self, f: &Features, label: String, what: String, a: OpenArea) {
        let OpenArea {
            region: area,
            top,
            floor,
            max_d,
        } = a;
        let reach = self.ctx.stock_top - floor;
        let Some(t) = largest_end_mill(self.ctx.tools, max_d, reach) else {
            self.note(format!(
                "{label}: no end mill of at most {} mm reaches {} mm down; not planned",
                mm(max_d),
                mm(reach)
            ));
            return;
        };
        let grow = t.cutter.radius() + 1.0;
        let region = match &f.outline {
            Some(out) => area.union(&area.offset(grow).difference(&out.region)),
            None => area.clone(),
        };
        let tables = region_tables(&region, self.ctx.tolerance / 2.0);
        for (k, table) in tables.into_iter().enumerate() {
            let c = Clearing {
                label: match k {
                    0 => label.clone(),
                    _ => format!("{label} ({})", k + 1),
                },
                area: ("region", Value::Table(table)),
                top,
                floor,
                shared: Vec::new(),
            };
            self.rough(
                &c,
                t,
                format!("{what}: {} is the largest end mill that fits and reaches; the area runs past the outline so the tool clears to the edge", describe(t)),
            );
            self.finish(
                &c,
                t,
                "walls and floor to size where the roughing left stock".into(),
            );
        }
    }

    fn slot(&mut self, f: &Features, s: &Slot) {
        let label = format!(
            "slot {} wide from ({:.1}, {:.1}) to ({:.1}, {:.1})",
            mm(s.width),
            s.start.x,
            s.start.y,
            s.end.x,
            s.end.y
        );
        let what = format!("{label}, {} mm deep", mm(s.top - s.floor));
        let max_d = s.width - PASS_CLEARANCE;
        if s.open {
            let a = OpenArea {
                region: &s.region,
                top: s.top,
                floor: s.floor,
                max_d,
            };
            self.open_area(f, label, what, a);
            return;
        }
        let reach = self.ctx.stock_top - s.floor;
        let Some(t) = largest_end_mill(self.ctx.tools, max_d, reach) else {
            self.note(format!(
                "{label}: no end mill narrower than the slot reaches its floor; not planned"
            ));
            return;
        };
        let c = Clearing {
            label: label.clone(),
            area: self.area_key(&s.region, WITHIN_MARGIN),
            top: s.top,
            floor: s.floor,
            shared: vec![("entry", "ramp".into())],
        };
        self.rough(
            &c,
            t,
            format!(
                "{what}: {} is the largest end mill narrower than the slot",
                describe(t)
            ),
        );
        self.finish(
            &c,
            t,
            "walls and floor to size where the roughing left stock".into(),
        );
    }

    fn step(&mut self, f: &Features, s: &Step) {
        let label = area_label("step", s.region.bounds());
        let what = format!(
            "{label}, {} mm down to Z {}",
            mm(s.top - s.floor),
            mm(s.floor)
        );
        let a = OpenArea {
            region: &s.region,
            top: s.top,
            floor: s.floor,
            max_d: f64::INFINITY,
        };
        self.open_area(f, label, what, a);
    }

    /// One size of hole: drilled when a drill of the size reaches through, else milled.
    fn holes(&mut self, group: &[Hole]) {
        let h0 = group[0];
        let d = h0.diameter;
        let deepest = group.iter().map(|h| h.bottom).fold(f64::INFINITY, f64::min);
        let top = group
            .iter()
            .map(|h| h.top)
            .fold(f64::NEG_INFINITY, f64::max);
        let kind = if h0.through { "through" } else { "blind" };
        let label = format!("{} × D{} {kind}", group.len(), mm(d));
        let depth = top - deepest;
        let drill = self.ctx.tools.tools.iter().find(|t| {
            matches!(t.cutter.shape, CutterShape::Drill { .. })
                && (t.cutter.diameter - d).abs() <= DRILL_MATCH
                && t.cutter.flute_length >= self.ctx.stock_top - deepest
        });
        if let (true, Some(t)) = (h0.through, drill) {
            let mut o = op(
                "drill",
                t,
                format!("drill {label}"),
                format!(
                    "{label} holes, {} mm deep: {} is their size; {}",
                    mm(depth),
                    describe(t),
                    if depth > 3.0 * d {
                        "pecked, deeper than 3 diameters"
                    } else {
                        "one feed, no deeper than 3 diameters"
                    }
                ),
            );
            if self.ctx.from_model {
                set(&mut o, "diameter_min", round3(d - 0.1));
                set(&mut o, "diameter_max", round3(d + 0.1));
            } else {
                let pts: Vec<glam::DVec2> = group.iter().map(|h| h.center).collect();
                set(&mut o, "points", points(&pts));
                set(&mut o, "top", round3(top));
                // The tip goes below the hole by the drill's point and the breakthrough.
                let point = t.cutter.profile_height();
                set(&mut o, "bottom", round3(deepest - point - BREAKTHROUGH));
            }
            if depth > 3.0 * d {
                set(&mut o, "cycle", "peck");
                set(&mut o, "peck", round3(d));
            }
            self.push(o);
            return;
        }
        let why = match h0.through {
            false => "a flat-bottomed blind hole: a drill's point would leave its floor uncut",
            true => "no drill of this size in the library",
        };
        let reach = self.ctx.stock_top - deepest;
        let Some(t) = largest_end_mill(self.ctx.tools, HELIX_TOOL_FRACTION * d, reach) else {
            self.note(format!(
                "{label} holes: {why}, and no end mill of at most {} mm reaches {} mm down; not planned",
                mm(HELIX_TOOL_FRACTION * d),
                mm(reach)
            ));
            return;
        };
        let circle =
            |h: &Hole, grow: f64| Value::Table(circle_table(h.center, h.diameter / 2.0 + grow));
        let comment = format!(
            "{label} holes, {} mm deep, helix-milled: {why}; {} fits with room for a helix",
            mm(depth),
            describe(t)
        );
        // With the model, one operation takes every hole of the size from it; without,
        // each hole is its own area (a pocket stops at the stock's bottom).
        let areas: Vec<(Value, f64)> = match self.ctx.from_model {
            true => vec![(
                Value::Array(group.iter().map(|h| circle(h, WITHIN_MARGIN)).collect()),
                deepest,
            )],
            false => group.iter().map(|h| (circle(h, 0.0), h.bottom)).collect(),
        };
        let n = areas.len();
        for (k, (area, bottom)) in areas.into_iter().enumerate() {
            let mut o = op(
                "pocket",
                t,
                match n {
                    1 => format!("mill {label}"),
                    _ => format!("mill {label} ({})", k + 1),
                },
                comment.clone(),
            );
            match self.ctx.from_model {
                true => {
                    set(&mut o, "within", area);
                    set(&mut o, "skip_through_holes", false);
                }
                false => set(&mut o, "region", area),
            }
            set(&mut o, "top", round3(top));
            set(&mut o, "bottom", round3(bottom));
            set(&mut o, "entry", "helix");
            self.push(o);
        }
    }

    fn surface(&mut self, s: &Surface3d) {
        let balls: Vec<&Tool> = {
            let mut v: Vec<&Tool> = self
                .ctx
                .tools
                .tools
                .iter()
                .filter(|t| matches!(t.cutter.shape, CutterShape::Ball))
                .collect();
            v.sort_by(|a, b| b.cutter.diameter.total_cmp(&a.cutter.diameter));
            v
        };
        let reach = self.ctx.stock_top - s.z_min;
        let pick = match (s.kind, s.radius) {
            (SurfaceKind::Fillet, Some(r)) => balls
                .iter()
                .copied()
                .find(|t| t.cutter.radius() <= r + 1e-6 && t.cutter.flute_length >= reach),
            _ => balls
                .iter()
                .copied()
                .rfind(|t| t.cutter.flute_length >= reach),
        };
        let what = match s.kind {
            SurfaceKind::Fillet => "fillet",
            SurfaceKind::Chamfer => "slope",
            SurfaceKind::Freeform => "3D surface",
        };
        let label = area_label(what, s.region.bounds());
        let Some(t) = pick else {
            self.note(format!("{label}: no ball end mill fits it; not planned"));
            return;
        };
        let why = match (s.kind, s.radius) {
            (SurfaceKind::Fillet, Some(r)) => format!(
                "its {} mm radius takes a ball no larger: {}",
                mm(r),
                describe(t)
            ),
            _ => format!("{} is the smallest ball end mill", describe(t)),
        };
        self.finish_3d(s, t, &label, &why);
    }

    /// A 3D area finished by steep-and-shallow with the ball `t` over its bounds
    /// (waterlines where it is steep, as a fillet is where it meets its wall); a freeform
    /// one first roughed by z-level with the largest end mill that reaches, where its
    /// relief is more than the ball should take at once.
    fn finish_3d(&mut self, s: &Surface3d, t: &Tool, label: &str, why: &str) {
        let b = s.region.bounds();
        let grow = t.cutter.radius();
        let bounds = Value::Array(
            [
                b.min.x - grow,
                b.min.y - grow,
                b.max.x + grow,
                b.max.y + grow,
            ]
            .iter()
            .map(|v| round3(*v).into())
            .collect(),
        );
        let relief = self.ctx.stock_top - s.z_min;
        if s.kind == SurfaceKind::Freeform && relief > t.cutter.radius() {
            let reach = relief;
            match largest_end_mill(self.ctx.tools, f64::INFINITY, reach) {
                Some(r) => {
                    let mut o = op(
                        "zlevel",
                        r,
                        format!("rough {label}"),
                        format!(
                            "{label}: {} mm of relief is too much for the ball at once; {} is the largest end mill that reaches; {} mm left for finishing",
                            mm(relief),
                            describe(r),
                            mm(self.ctx.stock_to_leave)
                        ),
                    );
                    set(&mut o, "bottom", round3(s.z_min));
                    set(&mut o, "stock_to_leave", self.ctx.stock_to_leave);
                    set(&mut o, "axial_stock_to_leave", self.ctx.stock_to_leave);
                    self.push(o);
                }
                None => self.note(format!(
                    "{label}: no end mill reaches {} mm down to rough it; the ball takes it all",
                    mm(reach)
                )),
            }
        }
        let mut o = op(
            "steep_shallow",
            t,
            format!("finish {label}"),
            format!(
                "{label} from Z {} to {}: {why}; waterlines on the steep parts, raster lines on the shallow, spaced for a {} mm scallop",
                mm(s.z_min),
                mm(s.z_max),
                mm(SCALLOP)
            ),
        );
        set(&mut o, "bounds", bounds);
        set(&mut o, "scallop_height", SCALLOP);
        self.push(o);
    }

    fn outline(&mut self, f: &Features) {
        let Some(out) = &f.outline else {
            return;
        };
        let bottom = out.bottom.min(self.ctx.stock_bottom) - BREAKTHROUGH;
        let reach = self.ctx.stock_top - bottom;
        let Some(t) = largest_end_mill(self.ctx.tools, f64::INFINITY, reach) else {
            self.note(format!(
                "outline: no end mill's flutes reach {} mm down; not planned",
                mm(reach)
            ));
            return;
        };
        let tabs = self.ctx.tabs;
        let tab_height = (0.25 * (out.top - out.bottom)).clamp(0.5, 2.0);
        // A drawing names each separate part's outline; a model's profile follows the
        // model's own section, all parts at once.
        let parts: Vec<Option<toml::Table>> = match self.ctx.from_model {
            true => vec![None],
            false => region_tables(&out.region, self.ctx.tolerance / 2.0)
                .into_iter()
                .map(Some)
                .collect(),
        };
        let count = parts.len();
        for (k, region) in parts.into_iter().enumerate() {
            let name = match count {
                1 => "outside profile".to_string(),
                _ => format!("outside profile {} of {count}", k + 1),
            };
            let mut o = op(
                "profile",
                t,
                name,
                format!(
                    "the outline last, {} mm deep to {} mm below the part so it comes free; {} is the largest end mill whose flutes reach; {tabs} tabs hold the part",
                    mm(out.top - bottom),
                    mm(BREAKTHROUGH),
                    describe(t)
                ),
            );
            set(&mut o, "side", "outside");
            if let Some(region) = region {
                set(&mut o, "region", Value::Table(region));
            }
            set(&mut o, "top", round3(out.top));
            set(&mut o, "bottom", round3(bottom));
            set(&mut o, "stock_to_leave", self.ctx.stock_to_leave);
            set(&mut o, "finish", true);
            set(&mut o, "lead_radius", round3(t.cutter.radius()));
            if tabs > 0 {
                set(&mut o, "tabs", i64::from(tabs));
                set(
                    &mut o,
                    "tab_width",
                    round3((1.5 * t.cutter.diameter).max(4.0)),
                );
                set(&mut o, "tab_height", round3(tab_height));
            }
            self.push(o);
        }
    }
}
