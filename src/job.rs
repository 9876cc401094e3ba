//! Job files: the model and its units, the setup transform and work origin, the stock,
//! the machine, the tools and an ordered list of operations. The runner loads and checks
//! it all, hands each operation to its strategy and assembles one program of canon.

pub mod spec;

pub use spec::{
    HeightsSpec, JobSpec, OperationSpec, OriginSpec, RotateSpec, SetupSpec, StockSpec,
    TolerancesSpec,
};

use crate::cam::{self, CamContext, Heights, OperationOutput, OperationReport, Tolerances};
use crate::error::{from_toml, Error, Result};
use crate::feeds::{self, Cut, CuttingConditions, Material};
use crate::geom::drawing::{Drawing, LoadOptions};
use crate::geom::transform::{anchor_to_origin, Anchor};
use crate::geom::{self, Aabb3, DVec2, DVec3, Mesh, Stock, Transform};
use crate::machine::Machine;
use crate::progress::Progress;
use crate::tool::{Tool, ToolLibrary};
use crate::toolpath::{Coolant, Move, Section, SpindleDir, Toolpath};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One operation of a job, with the keys every operation shares taken out.
#[derive(Debug, Clone)]
pub struct Operation {
    pub kind: String,
    pub name: String,
    pub tool: u32,
    pub feed: Option<f64>,
    pub plunge_feed: Option<f64>,
    pub spindle_rpm: Option<f64>,
    pub coolant: Coolant,
    /// A disabled operation is skipped by [`Job::run`].
    pub enabled: bool,
    /// The strategy's own parameters.
    pub params: toml::Table,
    /// 1-based line of the `[[operation]]` table in the job file (0 for a job built from
    /// a spec rather than text).
    pub line: usize,
}

/// A loaded, checked job.
#[derive(Debug, Clone)]
pub struct Job {
    pub name: String,
    pub path: PathBuf,
    /// The model in work coordinates, if the job has one.
    pub model: Option<Mesh>,
    pub model_path: Option<PathBuf>,
    /// The drawing in work coordinates, if the job has one.
    pub drawing: Option<Drawing>,
    pub drawing_path: Option<PathBuf>,
    /// Model coordinates (mm) to work coordinates.
    pub setup: Transform,
    /// Stock in work coordinates.
    pub stock: Stock,
    pub machine: Machine,
    pub post: Option<String>,
    pub tools: ToolLibrary,
    /// The stock's material, for computed feeds and speeds.
    pub material: Option<Material>,
    pub heights: Heights,
    pub tolerances: Tolerances,
    pub operations: Vec<Operation>,
    /// The spec the job was built from.
    pub spec: JobSpec,
}

/// The result of running a job.
#[derive(Debug, Clone)]
pub struct JobOutput {
    pub toolpath: Toolpath,
    pub reports: Vec<OperationReport>,
}

/// The tolerances a spec asks for, defaults where it is silent.
fn tolerances_of(spec: &JobSpec) -> Tolerances {
    let d = Tolerances::default();
    Tolerances {
        chordal: spec.tolerances.chordal.unwrap_or(d.chordal),
        arc_fit: spec.tolerances.arc_fit.unwrap_or(d.arc_fit),
    }
}

/// A drawing (in mm) placed by the setup: its rotations about Z, mirror and translation
/// in XY (the drawing lies in the XY plane, so a rotation about X or Y is refused).
fn place_drawing(d: &Drawing, setup: &Transform, scale: f64, tolerance: f64) -> Result<Drawing> {
    let m = setup.matrix;
    let z = m.z_axis.truncate();
    if (z.x.abs() + z.y.abs()) > 1e-9 * scale.max(1.0)
        || m.x_axis.z.abs() + m.y_axis.z.abs() > 1e-9 * scale.max(1.0)
    {
        return Err(Error::invalid(
            "a drawing lies in the XY plane: the setup may rotate it about z only",
        ));
    }
    // The setup scales model units to mm; the drawing is in mm already.
    let a = glam::DAffine2::from_cols(
        m.x_axis.truncate().truncate() / scale,
        m.y_axis.truncate().truncate() / scale,
        m.w_axis.truncate().truncate(),
    );
    Ok(d.transformed(&a, tolerance))
}

fn relative(base: &Path, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.parent().unwrap_or(Path::new(".")).join(p)
    }
}

impl Job {
    /// Loads a job file and everything it names.
    pub fn load(path: &Path) -> Result<Job> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
        Self::parse(&text, path)
    }

    /// Parses job text; `path` locates errors and relative file names.
    pub fn parse(text: &str, path: &Path) -> Result<Job> {
        let (spec, source) = parse_located(text, path)?;
        Self::build(&spec, path, Some(&source))
    }

    /// Builds a job from its spec, loading the files it names relative to `path` (the
    /// job file's own path, which need not exist yet). Errors name `path` but no line.
    pub fn from_spec(spec: &JobSpec, path: &Path) -> Result<Job> {
        Self::build(spec, path, None)
    }

    fn build(spec: &JobSpec, path: &Path, src: Option<&Source>) -> Result<Job> {
        let at = |e: Error, offset: Option<usize>| {
            let e = match (src, offset) {
                (Some(s), Some(o)) => e.at_span(s.text, o),
                _ => e,
            };
            e.in_file(path)
        };
        let key = |k: &str| src.and_then(|s| s.text.find(k));

        let scale = match spec.units.to_ascii_lowercase().as_str() {
            "mm" | "millimetre" | "millimeter" => 1.0,
            "inch" | "in" | "inches" => 25.4,
            other => {
                return Err(at(
                    Error::invalid(format!("units = `{other}` is not mm or inch")),
                    key("units"),
                ))
            }
        };
        let machine =
            Machine::load(&spec.machine).map_err(|e| at(e.context("machine"), key("machine")))?;

        // Tools: a library file and inline [[tool]] tables, numbers unique across both.
        let mut tools = match &spec.tools {
            Some(file) => ToolLibrary::load(&relative(path, file))?,
            None => ToolLibrary::default(),
        };
        let from_library = tools.tools.len();
        for (i, ts) in spec.tool.iter().enumerate() {
            let offset = src.and_then(|s| s.tools.get(i).copied());
            let locate = |e: Error| at(e.context(format!("tool {}", ts.number)), offset);
            let t = ts.build().map_err(locate)?;
            if let Some(pos) = tools.tools.iter().position(|o| o.number == t.number) {
                return Err(if pos < from_library {
                    at(
                        Error::invalid(format!(
                            "tool {} is defined here and in the tool library too",
                            t.number
                        )),
                        offset,
                    )
                } else {
                    locate(Error::invalid("this tool number is used twice"))
                }
                .hint("give every tool its own number"));
            }
            tools.tools.push(t);
        }

        let material = match &spec.material {
            Some(name) => Some(
                Material::load(name)
                    .or_else(|e| {
                        let p = relative(path, name);
                        match p.is_file() {
                            true => Material::load(&p.to_string_lossy()),
                            false => Err(e),
                        }
                    })
                    .map_err(|e| at(e.context("material"), key("material")))?,
            ),
            None => None,
        };

        // Model and setup.
        let mut setup = Transform::scale(scale);
        for r in &spec.setup.rotate {
            setup = setup.then(&Transform::rotation(r.axis, r.degrees));
        }
        if let Some(axis) = spec.setup.mirror {
            setup = setup.then(&Transform::mirror(axis));
        }
        if let Some(t) = spec.setup.translate {
            setup = setup.then(&Transform::translation(DVec3::from_array(t)));
        }
        let (mut model, model_path) = match &spec.model {
            Some(file) => {
                let p = relative(path, file);
                let mut m = geom::load_mesh(&p, 1.0)?;
                m.transform(&setup.matrix);
                (Some(m), Some(p))
            }
            None => (None, None),
        };
        let (mut drawing, drawing_path) = match &spec.drawing {
            Some(file) => {
                let p = relative(path, file);
                let opts = LoadOptions {
                    tolerance: spec
                        .tolerances
                        .arc_fit
                        .unwrap_or(Tolerances::default().arc_fit),
                    join_tolerance: spec.tolerances.join.unwrap_or(0.01),
                    unitless_scale: scale,
                    ..Default::default()
                };
                if !(opts.tolerance > 0.0 && opts.join_tolerance > 0.0) {
                    return Err(at(
                        Error::invalid("tolerances must be positive"),
                        Some(key("[tolerances]").unwrap_or(0)),
                    ));
                }
                let d = geom::drawing::load(&p, &opts)?;
                let d = place_drawing(&d, &setup, scale, opts.tolerance)
                    .map_err(|e| at(e, key("[setup]")))?;
                (Some(d), Some(p))
            }
            None => (None, None),
        };

        let stock_offset = src.and_then(|s| s.stock);
        let stock_err = |m: String| at(Error::invalid(m), stock_offset);
        let mut stock = build_stock(
            spec.stock.as_ref(),
            model.as_ref().map(|m| m.bounds()),
            &setup,
            path,
        )
        .map_err(stock_err)?;

        // Work origin on the stock.
        let anchor = |s: &str, axis: &str| {
            Anchor::parse(s).ok_or_else(|| {
                at(
                    Error::invalid(format!("origin.{axis} = `{s}` is not a side of the stock")),
                    Some(key("[origin]").unwrap_or(0)),
                )
                .hint(
                    "use left/center/right for x, front/center/back for y, bottom/center/top for z",
                )
            })
        };
        let anchors = [
            anchor(&spec.origin.x, "x")?,
            anchor(&spec.origin.y, "y")?,
            anchor(&spec.origin.z, "z")?,
        ];
        let sb = stock.bounds();
        let to_origin = anchor_to_origin(sb.min, sb.max, anchors);
        let shift = to_origin.apply(DVec3::ZERO);
        stock.translate(shift);
        if let Some(m) = &mut model {
            m.transform(&to_origin.matrix);
        }
        if let Some(d) = &mut drawing {
            *d = d.transformed(
                &glam::DAffine2::from_translation(shift.truncate()),
                tolerances_of(spec).arc_fit,
            );
        }
        let setup = setup.then(&to_origin);

        let top = stock.top();
        let h = spec.heights;
        if !(h.clearance > h.retract && h.retract >= 0.0) {
            return Err(at(
                Error::invalid("heights: need clearance > retract >= 0 (mm above the stock top)"),
                Some(key("[heights]").unwrap_or(0)),
            ));
        }
        let heights = Heights {
            clearance_z: top + h.clearance,
            retract_z: top + h.retract,
        };
        let mut tolerances = Tolerances::default();
        if let Some(c) = spec.tolerances.chordal {
            tolerances.chordal = c;
        }
        if let Some(a) = spec.tolerances.arc_fit {
            tolerances.arc_fit = a;
        }
        if !(tolerances.chordal > 0.0 && tolerances.arc_fit > 0.0) {
            return Err(at(
                Error::invalid("tolerances must be positive"),
                Some(key("[tolerances]").unwrap_or(0)),
            ));
        }

        let mut operations = Vec::new();
        for (i, op) in spec.operation.iter().enumerate() {
            let line = src
                .and_then(|s| s.operations.get(i))
                .map_or(0, |&o| crate::error::line_column(src.unwrap().text, o).0);
            let fail = |m: String| {
                let e = Error::invalid(format!("operation {}: {m}", i + 1));
                let e = if line > 0 { e.at_line(line) } else { e };
                e.in_file(path)
            };
            if tools.get(op.tool).is_none() {
                let have: Vec<String> = tools.tools.iter().map(|t| t.number.to_string()).collect();
                return Err(fail(format!("tool {} is not defined", op.tool)).hint(
                    if have.is_empty() {
                        "the job defines no tools: add [[tool]] tables or `tools = \"library.toml\"`"
                            .to_string()
                    } else {
                        format!("defined tools: {}", have.join(", "))
                    },
                ));
            }
            operations.push(Operation {
                kind: op.kind.clone(),
                name: op.display_name(i),
                tool: op.tool,
                enabled: op.enabled,
                feed: op.feed,
                plunge_feed: op.plunge_feed,
                spindle_rpm: op.spindle_rpm,
                coolant: op.coolant,
                params: op.params.clone(),
                line,
            });
        }

        Ok(Job {
            name: spec.name.clone().unwrap_or_else(|| {
                path.file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or("job")
                    .to_string()
            }),
            path: path.to_path_buf(),
            model,
            model_path,
            drawing,
            drawing_path,
            setup,
            stock,
            machine,
            post: spec.post.clone(),
            tools,
            material,
            heights,
            tolerances,
            operations,
            spec: spec.clone(),
        })
    }
    /// Runs every enabled operation and assembles the program: a tool change where the
    /// tool changes, spindle and coolant at the start of each section, and both off at the
    /// end. A disabled operation has no section; its report says it was skipped.
    pub fn run(&self, progress: &Progress) -> Result<JobOutput> {
        let mut runs = Vec::with_capacity(self.operations.len());
        for i in 0..self.operations.len() {
            let out = self.run_operation_after(i, &runs, progress)?;
            runs.push(out);
        }
        Ok(self.assemble(&runs))
    }

    /// Runs the operations whose inputs differ from those `cache` holds results for, takes
    /// the others from it, and assembles the program exactly as [`Job::run`] does.
    /// Afterwards `cache.last_run` lists the operations that were run.
    pub fn run_cached(&self, cache: &mut OperationCache, progress: &Progress) -> Result<JobOutput> {
        cache.last_run.clear();
        let mut runs = Vec::with_capacity(self.operations.len());
        let all_keys: Vec<OperationKey> = (0..self.operations.len())
            .map(|i| self.operation_key(i))
            .collect();
        let to_run = (0..self.operations.len())
            .filter(|&i| self.operations[i].enabled)
            .filter(|&i| cache.entries.iter().all(|(k, _)| *k != all_keys[i]))
            .count();
        progress.start(to_run as u64);
        let mut keys = Vec::with_capacity(self.operations.len());
        for (i, key) in all_keys.into_iter().enumerate() {
            if !self.operations[i].enabled {
                // Kept, so that enabling it again takes its result from the cache.
                keys.push(key);
                runs.push(None);
                continue;
            }
            let out = match cache.entries.iter().find(|(k, _)| *k == key) {
                Some((_, out)) => out.clone(),
                None => {
                    let out = self.run_operation_after(i, &runs, progress)?;
                    progress.advance(1);
                    cache.last_run.push(i);
                    cache.entries.push((key.clone(), out.clone()));
                    out
                }
            };
            keys.push(key);
            runs.push(out);
        }
        cache.entries.retain(|(k, _)| keys.contains(k));
        Ok(self.assemble(&runs))
    }

    /// What operation `i`'s result depends on: its own keys (not its name or whether it
    /// is enabled), its tool and everything shared that a strategy reads (model, units,
    /// setup, stock, origin, heights, tolerances).
    fn operation_key(&self, i: usize) -> OperationKey {
        let mut shared = self.spec.clone();
        shared.name = None;
        shared.machine.clear();
        shared.post = None;
        shared.tools = None;
        shared.tool.clear();
        shared.operation.clear();
        let mut op = self.spec.operation[i].clone();
        op.name = None;
        op.enabled = true;
        let (feed, plunge_feed, spindle_rpm, _) = self.feeds_of(i);
        // A rest operation depends on everything the operations before it did.
        let before = if self.is_rest(i) {
            (0..i)
                .map(|j| self.operations[j].enabled.then(|| self.operation_key(j)))
                .collect()
        } else {
            Vec::new()
        };
        OperationKey {
            shared,
            op,
            tool: self.tool_of(i).clone(),
            feeds: [feed, plunge_feed, spindle_rpm],
            before,
        }
    }

    /// True when operation `i` machines the rest the operations before it left.
    pub fn is_rest(&self, i: usize) -> bool {
        cam::rest::wants_previous(&self.operations[i].params)
    }

    /// Runs operation `i` alone: its strategy's moves and report, before the tool change,
    /// spindle and coolant moves [`Job::assemble`] adds; `None` when it is disabled.
    /// A rest operation (`rest = "previous"`) runs the operations before it first.
    pub fn run_operation(&self, i: usize, progress: &Progress) -> Result<Option<OperationOutput>> {
        let mut before = Vec::new();
        if self.operations[i].enabled && self.is_rest(i) {
            for j in 0..i {
                let out = self.run_operation_after(j, &before, progress)?;
                before.push(out);
            }
        }
        self.run_operation_after(i, &before, progress)
    }

    /// Runs operation `i` given the results of the operations before it (`before[j]` for
    /// operation `j`; only a rest operation reads them: it is handed the stock they leave,
    /// simulated in order on the job's stock).
    pub fn run_operation_after(
        &self,
        i: usize,
        before: &[Option<OperationOutput>],
        progress: &Progress,
    ) -> Result<Option<OperationOutput>> {
        progress.check()?;
        let op = &self.operations[i];
        if !op.enabled {
            return Ok(None);
        }
        let locate = |e: Error| {
            let e = e.context(format!("operation `{}` ({})", op.name, op.kind));
            let e = if op.line > 0 { e.at_line(op.line) } else { e };
            e.in_file(&self.path)
        };
        let strategy = cam::strategy(&op.kind).ok_or_else(|| {
            let known = cam::known_kinds();
            locate(
                Error::unsupported(format!("swarf has no `{}` operation yet", op.kind)).hint(
                    if known.is_empty() {
                        "no operation kinds are available in this build".to_string()
                    } else {
                        format!("known kinds: {}", known.join(", "))
                    },
                ),
            )
        })?;
        let ctx = self.context(i, progress);
        let mut out = if self.is_rest(i) {
            let Some(on_rest) = cam::rest_strategy(&op.kind) else {
                return Err(locate(
                    Error::invalid(format!("a `{}` operation does not take `rest`", op.kind)).hint(
                        "rest machining is a pocket, zlevel or pencil with rest = \"previous\"",
                    ),
                ));
            };
            if before.len() < i {
                return Err(locate(Error::invalid(
                    "a rest operation needs the results of the operations before it",
                )));
            }
            let sim = self.simulate_before(i, before, progress).map_err(locate)?;
            on_rest(&ctx, Some(sim.stock()), &op.params).map_err(locate)?
        } else {
            strategy(&ctx, &op.params).map_err(locate)?
        };
        out.report.cutting_data = self.feeds_of(i).3;
        Ok(Some(out))
    }

    /// The simulation, on the job's stock, of the program the operations before `i` make
    /// (`before`, as [`Job::assemble`] puts them together), at operation `i`'s
    /// `rest_resolution`.
    pub fn simulate_before(
        &self,
        i: usize,
        before: &[Option<OperationOutput>],
        progress: &Progress,
    ) -> Result<crate::sim::Simulation> {
        let program = self.assemble(&before[..i]).toolpath;
        let radius = self.tool_of(i).cutter.radius();
        let config = crate::sim::SimConfig {
            resolution: cam::rest::resolution(&self.operations[i].params, radius),
            measure_engagement: false,
            ..Default::default()
        };
        let mut sim = crate::sim::Simulation::new(
            &program,
            &crate::sim::SimTools::library(&self.tools),
            &self.stock,
            &config,
        )
        .map_err(|e| e.context("simulating the operations before the rest operation"))?;
        sim.run(&Progress::none())?;
        progress.check()?;
        Ok(sim)
    }

    /// The context operation `i`'s strategy runs in.
    fn context<'a>(&'a self, i: usize, progress: &'a Progress) -> CamContext<'a> {
        let (feed, plunge_feed, spindle_rpm, _) = self.feeds_of(i);
        CamContext {
            model: self.model.as_ref(),
            drawing: self.drawing.as_ref(),
            stock: &self.stock,
            tool: self.tool_of(i),
            feed,
            plunge_feed,
            spindle_rpm,
            heights: self.heights,
            tolerances: self.tolerances,
            progress,
        }
    }

    /// Assembles the program from the operations' own results (one per operation, `None`
    /// for a disabled one).
    pub fn assemble(&self, runs: &[Option<OperationOutput>]) -> JobOutput {
        let mut toolpath = Toolpath::new(self.name.clone());
        let mut reports = Vec::new();
        let mut current_tool: Option<u32> = None;
        let progress = Progress::none();
        for (i, (op, run)) in self.operations.iter().zip(runs).enumerate() {
            let tool = self.tool_of(i);
            let Some(out) = run else {
                reports.push(OperationReport {
                    name: op.name.clone(),
                    kind: op.kind.clone(),
                    tool: tool.number,
                    warnings: vec!["disabled: skipped, not in the program".into()],
                    ..Default::default()
                });
                continue;
            };
            let ctx = self.context(i, &progress);
            let mut section = Section::new(op.name.clone());
            section.tool = Some(tool.number);
            section.tool_description = Some(tool.name.clone());
            section.feed = Some(ctx.feed);
            section.spindle_rpm = Some(ctx.spindle_rpm);
            section.engagement_limit_deg = out.section.engagement_limit_deg;
            section.push(Move::Comment(format!(
                "{} ({}), T{} {}",
                op.name, op.kind, tool.number, tool.name
            )));
            if current_tool != Some(tool.number) {
                if current_tool.is_some() {
                    section.push(Move::Spindle {
                        rpm: 0.0,
                        dir: None,
                    });
                    section.push(Move::Coolant(Coolant::Off));
                }
                section.push(Move::ToolChange {
                    number: tool.number,
                });
                current_tool = Some(tool.number);
            }
            section.push(Move::Spindle {
                rpm: ctx.spindle_rpm,
                dir: Some(SpindleDir::Cw),
            });
            if op.coolant != Coolant::Off {
                section.push(Move::Coolant(op.coolant));
            }
            section.moves.extend(out.section.moves.iter().cloned());
            let mut report = out.report.clone();
            report.name = op.name.clone();
            report.kind = op.kind.clone();
            report.tool = tool.number;
            toolpath.sections.push(section);
            reports.push(report);
        }
        if let Some(last) = toolpath.sections.last_mut() {
            last.push(Move::Spindle {
                rpm: 0.0,
                dir: None,
            });
            last.push(Move::Coolant(Coolant::Off));
        }
        JobOutput { toolpath, reports }
    }

    /// Posts `toolpath` with the post named `post`, else the job's post, else the
    /// machine's default post; the header's time is the planner model's estimate on the
    /// job's machine.
    pub fn post_program(
        &self,
        toolpath: &Toolpath,
        post: Option<&str>,
    ) -> Result<(crate::post::Post, crate::post::Posted)> {
        let name = post
            .or(self.post.as_deref())
            .unwrap_or(&self.machine.default_post);
        let post = crate::post::Post::load(name)?;
        let ctx = crate::post::PostContext {
            program: self.name.clone(),
            machine: Some(&self.machine),
            date: None,
            estimated_time_s: Some(crate::sim::planner::estimate(toolpath, &self.machine).time_s),
        };
        let posted = crate::post::write(toolpath, &post, &ctx)?;
        Ok((post, posted))
    }

    /// Operation `i`'s feed, plunge feed and spindle speed, each from the first that gives
    /// it: the operation, its tool's file, the feeds and speeds computed for the job's
    /// material (returned too when any came from it), the tool's defaults.
    pub fn feeds_of(&self, i: usize) -> (f64, f64, f64, Option<CuttingConditions>) {
        let op = &self.operations[i];
        let tool = self.tool_of(i);
        let given = |own: Option<f64>, by_tool: bool, tool_value: f64| {
            own.or(by_tool.then_some(tool_value))
        };
        let feed = given(op.feed, tool.given.feed, tool.cutting.feed);
        let plunge = given(
            op.plunge_feed,
            tool.given.plunge_feed,
            tool.cutting.plunge_feed,
        );
        let rpm = given(
            op.spindle_rpm,
            tool.given.spindle_rpm,
            tool.cutting.spindle_rpm,
        );
        let computed = match (&self.material, feed, plunge, rpm) {
            (_, Some(_), Some(_), Some(_)) | (None, ..) => None,
            (Some(m), ..) => Some(feeds::conditions(m, tool, &self.machine, cut_of(op, tool))),
        };
        let pick = |v: Option<f64>, of: fn(&CuttingConditions) -> f64, default: f64| {
            v.or(computed.as_ref().map(of)).unwrap_or(default)
        };
        (
            pick(feed, |c| c.feed, tool.cutting.feed),
            pick(plunge, |c| c.plunge_feed, tool.cutting.plunge_feed),
            pick(rpm, |c| c.spindle_rpm, tool.cutting.spindle_rpm),
            computed,
        )
    }

    /// The tool used by operation `i`.
    pub fn tool_of(&self, i: usize) -> &Tool {
        self.tools
            .get(self.operations[i].tool)
            .expect("checked when parsing")
    }
}

/// The cut an operation makes, as far as its feeds depend on it: drilling, or milling at
/// the operation's step-over (given, from its engagement angle, or its tool's for the
/// strategies that step over), else a full-width slot.
fn cut_of(op: &Operation, tool: &Tool) -> Cut {
    if op.kind == "drill" {
        return Cut::Drilling;
    }
    let number = |key: &str| {
        op.params
            .get(key)
            .and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)))
    };
    let radius = tool.cutter.diameter / 2.0;
    let radial_engagement = if let Some(s) = number("stepover") {
        s
    } else if let Some(deg) = number("max_engagement_deg") {
        radius * (1.0 - deg.to_radians().cos())
    } else if matches!(
        op.kind.as_str(),
        "pocket" | "face" | "zlevel" | "raster" | "waterline" | "adaptive" | "steep_shallow"
    ) {
        tool.cutting.stepover
    } else {
        tool.cutter.diameter
    };
    Cut::Milling { radial_engagement }
}

/// What an operation's result depends on.
#[derive(Debug, Clone, PartialEq)]
struct OperationKey {
    shared: JobSpec,
    op: OperationSpec,
    tool: Tool,
    /// Feed, plunge feed and spindle speed: computed ones depend on the machine too.
    feeds: [f64; 3],
    /// For a rest operation, the keys of the operations before it (`None`: disabled).
    before: Vec<Option<OperationKey>>,
}

/// Results of operations kept between runs of an edited job (see [`Job::run_cached`]):
/// an edit re-runs only the operations whose own keys, tool, or shared inputs changed.
#[derive(Debug, Clone, Default)]
pub struct OperationCache {
    entries: Vec<(OperationKey, Option<OperationOutput>)>,
    /// Indices of the operations the last [`Job::run_cached`] ran (the rest came from the
    /// cache).
    pub last_run: Vec<usize>,
}

impl OperationCache {
    /// How many operation results the cache holds.
    pub fn len(&self) -> usize {
        self.entries.len()
    }
    /// True when the cache holds nothing.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

/// Where the parts of a job file start in its text, for error positions.
struct Source<'a> {
    text: &'a str,
    tools: Vec<usize>,
    stock: Option<usize>,
    operations: Vec<usize>,
}

/// Parses job text into its spec and the positions of its parts.
fn parse_located<'a>(text: &'a str, path: &Path) -> Result<(JobSpec, Source<'a>)> {
    use serde::de::IgnoredAny;
    use toml::Spanned;
    #[derive(Deserialize)]
    struct Spans {
        #[serde(default)]
        tool: Vec<Spanned<IgnoredAny>>,
        stock: Option<Spanned<IgnoredAny>>,
        #[serde(default)]
        operation: Vec<Spanned<toml::Table>>,
    }
    let spans: Spans = toml::from_str(text).map_err(|e| from_toml(e, text, Some(path)))?;
    // Operations first: their errors say which operation and where it starts.
    for (i, op) in spans.operation.iter().enumerate() {
        if let Err(e) = OperationSpec::try_from(op.get_ref().clone()) {
            let (line, _) = crate::error::line_column(text, op.span().start);
            let mut err = Error::invalid(format!("operation {}: {}", i + 1, e.message))
                .at_line(line)
                .in_file(path);
            if let Some(h) = e.hint {
                err = err.hint(h);
            }
            return Err(err);
        }
    }
    let spec: JobSpec = toml::from_str(text).map_err(|e| from_toml(e, text, Some(path)))?;
    let source = Source {
        text,
        tools: spans.tool.iter().map(|t| t.span().start).collect(),
        stock: spans.stock.map(|s| s.span().start),
        operations: spans.operation.iter().map(|o| o.span().start).collect(),
    };
    Ok((spec, source))
}

/// The stock in setup coordinates; errors are messages the caller locates.
fn build_stock(
    spec: Option<&StockSpec>,
    model_bounds: Option<Aabb3>,
    setup: &Transform,
    path: &Path,
) -> std::result::Result<Stock, String> {
    let Some(s) = spec else {
        return model_bounds
            .map(Stock::Box)
            .ok_or_else(|| "a job without a model needs a [stock] with min and max".into());
    };
    match s.kind.as_str() {
        "box" => match (s.min, s.max, s.margin) {
            (Some(a), Some(b), None) => {
                let (a, b) = (DVec3::from_array(a), DVec3::from_array(b));
                if !(a.cmplt(b).all()) {
                    return Err("stock min must be below max on every axis".into());
                }
                Ok(Stock::Box(Aabb3::new(a, b)))
            }
            (None, None, margin) => {
                let Some(b) = model_bounds else {
                    return Err("a box from margins needs a model".into());
                };
                let m = DVec3::from_array(margin.unwrap_or([0.0; 3]));
                if m.cmplt(DVec3::ZERO).any() {
                    return Err("stock margins must not be negative".into());
                }
                Ok(Stock::Box(Aabb3::new(
                    b.min - DVec3::new(m.x, m.y, 0.0),
                    b.max + m,
                )))
            }
            _ => Err("give a box stock either min and max, or margin".into()),
        },
        "cylinder" => {
            let (Some(d), Some(h)) = (s.diameter, s.height) else {
                return Err("a cylinder stock needs diameter and height".into());
            };
            if !(d > 0.0 && h > 0.0) {
                return Err("cylinder diameter and height must be positive".into());
            }
            let c = s
                .center
                .map(DVec2::from_array)
                .or(model_bounds.map(|b| b.center().truncate()))
                .unwrap_or(DVec2::ZERO);
            let z0 = s.z_min.or(model_bounds.map(|b| b.min.z)).unwrap_or(0.0);
            Ok(Stock::Cylinder {
                center: c,
                radius: d / 2.0,
                z_min: z0,
                z_max: z0 + h,
            })
        }
        "mesh" => {
            let Some(file) = &s.file else {
                return Err("a mesh stock needs `file`".into());
            };
            let mut m = geom::load_mesh(&relative(path, file), 1.0).map_err(|e| e.to_string())?;
            m.transform(&setup.matrix);
            Ok(Stock::Mesh(m))
        }
        other => Err(format!("stock kind `{other}` is not box, cylinder or mesh")),
    }
}
