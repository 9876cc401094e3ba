//! Job files: the model and its units, the setup transform and work origin, the stock,
//! the machine, the tools and an ordered list of operations. The runner loads and checks
//! it all, hands each operation to its strategy and assembles one program of canon.

use crate::cam::{self, CamContext, Heights, OperationReport, Tolerances};
use crate::error::{from_toml, Error, Result};
use crate::geom::transform::{anchor_to_origin, Anchor, Axis};
use crate::geom::{self, Aabb3, DVec2, DVec3, Mesh, Stock, Transform};
use crate::machine::Machine;
use crate::progress::Progress;
use crate::tool::{Tool, ToolLibrary, ToolSpec};
use crate::toolpath::{Coolant, Move, Section, SpindleDir, Toolpath};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct JobFile {
    name: Option<String>,
    model: Option<String>,
    #[serde(default = "default_units")]
    units: String,
    machine: String,
    post: Option<String>,
    tools: Option<String>,
    #[serde(default)]
    tool: Vec<toml::Spanned<ToolSpec>>,
    #[serde(default)]
    setup: SetupSpec,
    stock: Option<toml::Spanned<StockSpec>>,
    #[serde(default)]
    origin: OriginSpec,
    #[serde(default)]
    heights: HeightsSpec,
    #[serde(default)]
    tolerances: TolerancesSpec,
    #[serde(default)]
    operation: Vec<toml::Spanned<toml::Table>>,
}

fn default_units() -> String {
    "mm".into()
}

/// One rotation step of a setup.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RotateSpec {
    axis: Axis,
    degrees: f64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SetupSpec {
    /// Rotations applied in order, about the model's origin.
    #[serde(default)]
    rotate: Vec<RotateSpec>,
    mirror: Option<Axis>,
    translate: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StockSpec {
    /// "box" (default), "cylinder" or "mesh".
    #[serde(default = "default_stock_kind")]
    kind: String,
    /// Box from the model's bounds grown by [x, y, z-top] (bottom stays at the model's).
    margin: Option<[f64; 3]>,
    /// Explicit box corners in setup coordinates (before the work origin is applied).
    min: Option<[f64; 3]>,
    max: Option<[f64; 3]>,
    /// Cylinder: diameter and height; centred on the model in XY, from the model's bottom.
    diameter: Option<f64>,
    height: Option<f64>,
    center: Option<[f64; 2]>,
    z_min: Option<f64>,
    /// Mesh stock: a file relative to the job.
    file: Option<String>,
}

fn default_stock_kind() -> String {
    "box".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OriginSpec {
    #[serde(default = "anchor_min")]
    x: String,
    #[serde(default = "anchor_min")]
    y: String,
    #[serde(default = "anchor_max")]
    z: String,
}

fn anchor_min() -> String {
    "min".into()
}
fn anchor_max() -> String {
    "top".into()
}

impl Default for OriginSpec {
    fn default() -> Self {
        OriginSpec {
            x: anchor_min(),
            y: anchor_min(),
            z: anchor_max(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeightsSpec {
    /// Above the stock top (mm).
    #[serde(default = "default_clearance")]
    clearance: f64,
    #[serde(default = "default_retract")]
    retract: f64,
}

fn default_clearance() -> f64 {
    10.0
}
fn default_retract() -> f64 {
    2.0
}

impl Default for HeightsSpec {
    fn default() -> Self {
        HeightsSpec {
            clearance: default_clearance(),
            retract: default_retract(),
        }
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct TolerancesSpec {
    chordal: Option<f64>,
    arc_fit: Option<f64>,
}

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
    /// The strategy's own parameters.
    pub params: toml::Table,
    /// 1-based line of the `[[operation]]` table in the job file.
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
    /// Model coordinates (mm) to work coordinates.
    pub setup: Transform,
    /// Stock in work coordinates.
    pub stock: Stock,
    pub machine: Machine,
    pub post: Option<String>,
    pub tools: ToolLibrary,
    pub heights: Heights,
    pub tolerances: Tolerances,
    pub operations: Vec<Operation>,
}

/// The result of running a job.
#[derive(Debug, Clone)]
pub struct JobOutput {
    pub toolpath: Toolpath,
    pub reports: Vec<OperationReport>,
}

fn relative(base: &Path, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.parent().unwrap_or(Path::new(".")).join(p)
    }
}

fn parse_anchor(s: &str, axis: &str, text: &str, path: &Path) -> Result<Anchor> {
    Anchor::parse(s).ok_or_else(|| {
        let off = text.find("[origin]").unwrap_or(0);
        Error::invalid(format!("origin.{axis} = `{s}` is not a side of the stock"))
            .at_span(text, off)
            .in_file(path)
            .hint("use left/center/right for x, front/center/back for y, bottom/center/top for z")
    })
}

impl Job {
    /// Loads a job file and everything it names.
    pub fn load(path: &Path) -> Result<Job> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
        Self::parse(&text, path)
    }

    /// Parses job text; `path` locates errors and relative file names.
    pub fn parse(text: &str, path: &Path) -> Result<Job> {
        let f: JobFile = toml::from_str(text).map_err(|e| from_toml(e, text, Some(path)))?;
        let at_key = |key: &str| text.find(key).unwrap_or(0);

        let scale = match f.units.to_ascii_lowercase().as_str() {
            "mm" | "millimetre" | "millimeter" => 1.0,
            "inch" | "in" | "inches" => 25.4,
            other => {
                return Err(
                    Error::invalid(format!("units = `{other}` is not mm or inch"))
                        .at_span(text, at_key("units"))
                        .in_file(path),
                )
            }
        };
        let machine = Machine::load(&f.machine).map_err(|e| {
            e.context("machine")
                .at_span(text, at_key("machine"))
                .in_file(path)
        })?;

        // Tools: a library file and inline [[tool]] tables, numbers unique across both.
        let mut tools = match &f.tools {
            Some(file) => ToolLibrary::load(&relative(path, file))?,
            None => ToolLibrary::default(),
        };
        let inline = ToolLibrary::from_specs(&f.tool, text, Some(path))?;
        for (t, spec) in inline.tools.into_iter().zip(&f.tool) {
            if tools.get(t.number).is_some() {
                return Err(Error::invalid(format!(
                    "tool {} is defined here and in the tool library too",
                    t.number
                ))
                .at_span(text, spec.span().start)
                .in_file(path)
                .hint("give every tool its own number"));
            }
            tools.tools.push(t);
        }

        // Model and setup.
        let mut setup = Transform::scale(scale);
        for r in &f.setup.rotate {
            setup = setup.then(&Transform::rotation(r.axis, r.degrees));
        }
        if let Some(axis) = f.setup.mirror {
            setup = setup.then(&Transform::mirror(axis));
        }
        if let Some(t) = f.setup.translate {
            setup = setup.then(&Transform::translation(DVec3::from_array(t)));
        }
        let (mut model, model_path) = match &f.model {
            Some(file) => {
                let p = relative(path, file);
                let mut m = geom::load_mesh(&p, 1.0)?;
                m.transform(&setup.matrix);
                (Some(m), Some(p))
            }
            None => (None, None),
        };

        // Stock in setup coordinates.
        let model_bounds = model.as_ref().map(|m| m.bounds());
        let stock_err = |m: String| {
            let off = f.stock.as_ref().map_or(0, |s| s.span().start);
            Error::invalid(m).at_span(text, off).in_file(path)
        };
        let mut stock = match &f.stock {
            None => match model_bounds {
                Some(b) => Stock::Box(b),
                None => {
                    return Err(stock_err(
                        "a job without a model needs a [stock] with min and max".into(),
                    ))
                }
            },
            Some(s) => {
                let s = s.get_ref();
                match s.kind.as_str() {
                    "box" => match (s.min, s.max, s.margin) {
                        (Some(a), Some(b), None) => {
                            let (a, b) = (DVec3::from_array(a), DVec3::from_array(b));
                            if !(a.cmplt(b).all()) {
                                return Err(stock_err(
                                    "stock min must be below max on every axis".into(),
                                ));
                            }
                            Stock::Box(Aabb3::new(a, b))
                        }
                        (None, None, margin) => {
                            let Some(b) = model_bounds else {
                                return Err(stock_err("a box from margins needs a model".into()));
                            };
                            let m = DVec3::from_array(margin.unwrap_or([0.0; 3]));
                            if m.cmplt(DVec3::ZERO).any() {
                                return Err(stock_err("stock margins must not be negative".into()));
                            }
                            Stock::Box(Aabb3::new(b.min - DVec3::new(m.x, m.y, 0.0), b.max + m))
                        }
                        _ => {
                            return Err(stock_err(
                                "give a box stock either min and max, or margin".into(),
                            ))
                        }
                    },
                    "cylinder" => {
                        let (Some(d), Some(h)) = (s.diameter, s.height) else {
                            return Err(stock_err(
                                "a cylinder stock needs diameter and height".into(),
                            ));
                        };
                        if !(d > 0.0 && h > 0.0) {
                            return Err(stock_err(
                                "cylinder diameter and height must be positive".into(),
                            ));
                        }
                        let c = s
                            .center
                            .map(DVec2::from_array)
                            .or(model_bounds.map(|b| b.center().truncate()))
                            .unwrap_or(DVec2::ZERO);
                        let z0 = s.z_min.or(model_bounds.map(|b| b.min.z)).unwrap_or(0.0);
                        Stock::Cylinder {
                            center: c,
                            radius: d / 2.0,
                            z_min: z0,
                            z_max: z0 + h,
                        }
                    }
                    "mesh" => {
                        let Some(file) = &s.file else {
                            return Err(stock_err("a mesh stock needs `file`".into()));
                        };
                        let mut m = geom::load_mesh(&relative(path, file), 1.0)?;
                        m.transform(&setup.matrix);
                        Stock::Mesh(m)
                    }
                    other => {
                        return Err(stock_err(format!(
                            "stock kind `{other}` is not box, cylinder or mesh"
                        )))
                    }
                }
            }
        };

        // Work origin on the stock.
        let anchors = [
            parse_anchor(&f.origin.x, "x", text, path)?,
            parse_anchor(&f.origin.y, "y", text, path)?,
            parse_anchor(&f.origin.z, "z", text, path)?,
        ];
        let sb = stock.bounds();
        let to_origin = anchor_to_origin(sb.min, sb.max, anchors);
        let shift = to_origin.apply(DVec3::ZERO);
        stock.translate(shift);
        if let Some(m) = &mut model {
            m.transform(&to_origin.matrix);
        }
        let setup = setup.then(&to_origin);

        let top = stock.top();
        if !(f.heights.clearance > f.heights.retract && f.heights.retract >= 0.0) {
            return Err(Error::invalid(
                "heights: need clearance > retract >= 0 (mm above the stock top)",
            )
            .at_span(text, at_key("[heights]"))
            .in_file(path));
        }
        let heights = Heights {
            clearance_z: top + f.heights.clearance,
            retract_z: top + f.heights.retract,
        };
        let mut tolerances = Tolerances::default();
        if let Some(c) = f.tolerances.chordal {
            tolerances.chordal = c;
        }
        if let Some(a) = f.tolerances.arc_fit {
            tolerances.arc_fit = a;
        }
        if !(tolerances.chordal > 0.0 && tolerances.arc_fit > 0.0) {
            return Err(Error::invalid("tolerances must be positive")
                .at_span(text, at_key("[tolerances]"))
                .in_file(path));
        }

        let mut operations = Vec::new();
        for (i, op) in f.operation.iter().enumerate() {
            operations.push(parse_operation(i, op, &tools, text, path)?);
        }

        Ok(Job {
            name: f.name.unwrap_or_else(|| {
                path.file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or("job")
                    .to_string()
            }),
            path: path.to_path_buf(),
            model,
            model_path,
            setup,
            stock,
            machine,
            post: f.post,
            tools,
            heights,
            tolerances,
            operations,
        })
    }

    /// Runs every operation and assembles the program: a tool change where the tool
    /// changes, spindle and coolant at the start of each section, and both off at the end.
    pub fn run(&self, progress: &Progress) -> Result<JobOutput> {
        let mut toolpath = Toolpath::new(self.name.clone());
        let mut reports = Vec::new();
        let mut current_tool: Option<u32> = None;
        for op in &self.operations {
            progress.check()?;
            let locate = |e: Error| {
                e.context(format!("operation `{}` ({})", op.name, op.kind))
                    .at_line(op.line)
                    .in_file(&self.path)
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
            let tool = self.tools.get(op.tool).expect("checked when parsing");
            let ctx = CamContext {
                model: self.model.as_ref(),
                stock: &self.stock,
                tool,
                feed: op.feed.unwrap_or(tool.cutting.feed),
                plunge_feed: op.plunge_feed.unwrap_or(tool.cutting.plunge_feed),
                spindle_rpm: op.spindle_rpm.unwrap_or(tool.cutting.spindle_rpm),
                heights: self.heights,
                tolerances: self.tolerances,
                progress,
            };
            let out = strategy(&ctx, &op.params).map_err(locate)?;
            let mut section = Section::new(op.name.clone());
            section.tool = Some(tool.number);
            section.tool_description = Some(tool.name.clone());
            section.feed = Some(ctx.feed);
            section.spindle_rpm = Some(ctx.spindle_rpm);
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
            section.moves.extend(out.section.moves);
            let mut report = out.report;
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
        Ok(JobOutput { toolpath, reports })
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

    /// The tool used by operation `i`.
    pub fn tool_of(&self, i: usize) -> &Tool {
        self.tools
            .get(self.operations[i].tool)
            .expect("checked when parsing")
    }
}

fn take_f64(t: &mut toml::Table, key: &str) -> std::result::Result<Option<f64>, String> {
    match t.remove(key) {
        None => Ok(None),
        Some(toml::Value::Float(v)) if v > 0.0 => Ok(Some(v)),
        Some(toml::Value::Integer(v)) if v > 0 => Ok(Some(v as f64)),
        Some(v) => Err(format!("`{key}` must be a positive number, not {v}")),
    }
}

fn parse_operation(
    i: usize,
    op: &toml::Spanned<toml::Table>,
    tools: &ToolLibrary,
    text: &str,
    path: &Path,
) -> Result<Operation> {
    let (line, _) = crate::error::line_column(text, op.span().start);
    let mut t = op.get_ref().clone();
    let fail = |m: String| {
        Error::invalid(format!("operation {}: {m}", i + 1))
            .at_line(line)
            .in_file(path)
    };
    let kind = match t.remove("kind") {
        Some(toml::Value::String(s)) => s,
        Some(v) => return Err(fail(format!("`kind` must be a string, not {v}"))),
        None => {
            return Err(fail("`kind` is missing".into())
                .hint("say what the operation does: kind = \"pocket\""))
        }
    };
    let name = match t.remove("name") {
        Some(toml::Value::String(s)) => s,
        Some(v) => return Err(fail(format!("`name` must be a string, not {v}"))),
        None => format!("{kind} {}", i + 1),
    };
    let tool = match t.remove("tool") {
        Some(toml::Value::Integer(n)) if n >= 0 && n <= u32::MAX as i64 => n as u32,
        Some(v) => return Err(fail(format!("`tool` must be a tool number, not {v}"))),
        None => {
            return Err(
                fail("`tool` is missing".into()).hint("name the tool by its number: tool = 1")
            )
        }
    };
    if tools.get(tool).is_none() {
        let have: Vec<String> = tools.tools.iter().map(|t| t.number.to_string()).collect();
        return Err(
            fail(format!("tool {tool} is not defined")).hint(if have.is_empty() {
                "the job defines no tools: add [[tool]] tables or `tools = \"library.toml\"`"
                    .to_string()
            } else {
                format!("defined tools: {}", have.join(", "))
            }),
        );
    }
    let feed = take_f64(&mut t, "feed").map_err(fail)?;
    let plunge_feed = take_f64(&mut t, "plunge_feed").map_err(fail)?;
    let spindle_rpm = take_f64(&mut t, "spindle_rpm").map_err(fail)?;
    let coolant = match t.remove("coolant") {
        None => Coolant::Off,
        Some(toml::Value::String(s)) => match s.as_str() {
            "off" | "none" => Coolant::Off,
            "mist" => Coolant::Mist,
            "flood" => Coolant::Flood,
            "both" => Coolant::MistAndFlood,
            _ => {
                return Err(fail(format!(
                    "coolant `{s}` is not off, mist, flood or both"
                )))
            }
        },
        Some(v) => return Err(fail(format!("`coolant` must be a string, not {v}"))),
    };
    Ok(Operation {
        kind,
        name,
        tool,
        feed,
        plunge_feed,
        spindle_rpm,
        coolant,
        params: t,
        line,
    })
}
