//! The job file as an editable document: [`JobSpec`] is what a job TOML says, key for key,
//! before anything it names is loaded. The window edits it and saves it with
//! [`JobSpec::to_toml`]; [`crate::job::Job::from_spec`] turns it into a runnable job.

use crate::error::{from_toml, Error, Result};
use crate::geom::transform::Axis;
use crate::tool::ToolSpec;
use crate::toolpath::Coolant;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A whole job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The model file (STL or OBJ), relative to the job file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// A 2D drawing (DXF or SVG), relative to the job file, beside or instead of the
    /// model: operations take their geometry from it by `layer` and `color`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drawing: Option<String>,
    /// Units of the model (and of a DXF drawing that does not say): "mm" or "inch".
    #[serde(default = "default_units")]
    pub units: String,
    /// A shipped machine name or a machine TOML file.
    pub machine: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub post: Option<String>,
    /// A tool library file, relative to the job file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tools: Option<String>,
    /// The stock's material (a shipped material or a material TOML file, relative to the
    /// job file): operations whose feeds and speeds neither they nor their tool give get
    /// them computed for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
    #[serde(default)]
    pub setup: SetupSpec,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stock: Option<StockSpec>,
    #[serde(default)]
    pub origin: OriginSpec,
    #[serde(default)]
    pub heights: HeightsSpec,
    #[serde(default)]
    pub tolerances: TolerancesSpec,
    /// Tools defined in the job itself.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tool: Vec<ToolSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub operation: Vec<OperationSpec>,
}

fn default_units() -> String {
    "mm".into()
}

/// One rotation step of a setup.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotateSpec {
    pub axis: Axis,
    pub degrees: f64,
}

/// Model coordinates to setup coordinates: rotations in order, a mirror, a translation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetupSpec {
    /// Rotations applied in order, about the model's origin.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rotate: Vec<RotateSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mirror: Option<Axis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub translate: Option<[f64; 3]>,
}

/// The stock: a box (from margins around the model or from corners), a cylinder or a mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StockSpec {
    /// "box" (default), "cylinder" or "mesh".
    #[serde(default = "default_stock_kind")]
    pub kind: String,
    /// Box from the model's bounds grown by [x, y, z-top] (bottom stays at the model's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin: Option<[f64; 3]>,
    /// Explicit box corners in setup coordinates (before the work origin is applied).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<[f64; 3]>,
    /// Cylinder: diameter and height; centred on the model in XY, from the model's bottom.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diameter: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_min: Option<f64>,
    /// Mesh stock: a file relative to the job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
}

impl Default for StockSpec {
    fn default() -> Self {
        StockSpec {
            kind: default_stock_kind(),
            margin: None,
            min: None,
            max: None,
            diameter: None,
            height: None,
            center: None,
            z_min: None,
            file: None,
        }
    }
}

fn default_stock_kind() -> String {
    "box".into()
}

/// Where the work origin sits on the stock, per axis (min/center/max or their names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginSpec {
    #[serde(default = "anchor_min")]
    pub x: String,
    #[serde(default = "anchor_min")]
    pub y: String,
    #[serde(default = "anchor_top")]
    pub z: String,
}

fn anchor_min() -> String {
    "min".into()
}
fn anchor_top() -> String {
    "top".into()
}

impl Default for OriginSpec {
    fn default() -> Self {
        OriginSpec {
            x: anchor_min(),
            y: anchor_min(),
            z: anchor_top(),
        }
    }
}

/// Clearance and retract heights above the stock top (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightsSpec {
    #[serde(default = "default_clearance")]
    pub clearance: f64,
    #[serde(default = "default_retract")]
    pub retract: f64,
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

/// Geometry tolerances (mm); unset means the built-in defaults.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TolerancesSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chordal: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arc_fit: Option<f64>,
    /// Ends of a drawing's lines and curves closer than this are joined (default 0.01).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub join: Option<f64>,
}

/// One `[[operation]]`: the keys every operation shares, and the strategy's own
/// parameters (checked by the strategy when it runs, described by
/// [`crate::cam::schema::fields`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "toml::Table", into = "toml::Table")]
pub struct OperationSpec {
    pub kind: String,
    /// Shown in reports and the program; default "<kind> <number>".
    pub name: Option<String>,
    pub tool: u32,
    /// A disabled operation stays in the job but is not run.
    pub enabled: bool,
    pub feed: Option<f64>,
    pub plunge_feed: Option<f64>,
    pub spindle_rpm: Option<f64>,
    pub coolant: Coolant,
    /// Free text for the reader: why the operation is there (the planner says so here).
    pub comment: Option<String>,
    /// The strategy's own parameters.
    pub params: toml::Table,
}

/// Why an operation table is not an operation, with what to do about it.
#[derive(Debug, Clone, PartialEq)]
pub struct OperationSpecError {
    pub message: String,
    pub hint: Option<String>,
}

impl std::fmt::Display for OperationSpecError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)?;
        if let Some(h) = &self.hint {
            write!(f, " ({h})")?;
        }
        Ok(())
    }
}

fn spec_error(message: impl Into<String>) -> OperationSpecError {
    OperationSpecError {
        message: message.into(),
        hint: None,
    }
}

fn take_positive(
    t: &mut toml::Table,
    key: &str,
) -> std::result::Result<Option<f64>, OperationSpecError> {
    match t.remove(key) {
        None => Ok(None),
        Some(toml::Value::Float(v)) if v > 0.0 => Ok(Some(v)),
        Some(toml::Value::Integer(v)) if v > 0 => Ok(Some(v as f64)),
        Some(v) => Err(spec_error(format!(
            "`{key}` must be a positive number, not {v}"
        ))),
    }
}

/// The job-file name of a coolant state.
pub fn coolant_name(c: Coolant) -> &'static str {
    match c {
        Coolant::Off => "off",
        Coolant::Mist => "mist",
        Coolant::Flood => "flood",
        Coolant::MistAndFlood => "both",
    }
}

/// The coolant states as the job file names them, in the order an editor offers them.
pub const COOLANTS: [Coolant; 4] = [
    Coolant::Off,
    Coolant::Mist,
    Coolant::Flood,
    Coolant::MistAndFlood,
];

impl TryFrom<toml::Table> for OperationSpec {
    type Error = OperationSpecError;

    fn try_from(mut t: toml::Table) -> std::result::Result<Self, OperationSpecError> {
        let kind = match t.remove("kind") {
            Some(toml::Value::String(s)) => s,
            Some(v) => return Err(spec_error(format!("`kind` must be a string, not {v}"))),
            None => {
                return Err(OperationSpecError {
                    message: "`kind` is missing".into(),
                    hint: Some("say what the operation does: kind = \"pocket\"".into()),
                })
            }
        };
        let name = match t.remove("name") {
            Some(toml::Value::String(s)) => Some(s),
            Some(v) => return Err(spec_error(format!("`name` must be a string, not {v}"))),
            None => None,
        };
        let tool = match t.remove("tool") {
            Some(toml::Value::Integer(n)) if n >= 0 && n <= u32::MAX as i64 => n as u32,
            Some(v) => return Err(spec_error(format!("`tool` must be a tool number, not {v}"))),
            None => {
                return Err(OperationSpecError {
                    message: "`tool` is missing".into(),
                    hint: Some("name the tool by its number: tool = 1".into()),
                })
            }
        };
        let enabled = match t.remove("enabled") {
            None => true,
            Some(toml::Value::Boolean(b)) => b,
            Some(v) => {
                return Err(spec_error(format!(
                    "`enabled` must be true or false, not {v}"
                )))
            }
        };
        let comment = match t.remove("comment") {
            Some(toml::Value::String(s)) => Some(s),
            Some(v) => return Err(spec_error(format!("`comment` must be a string, not {v}"))),
            None => None,
        };
        let feed = take_positive(&mut t, "feed")?;
        let plunge_feed = take_positive(&mut t, "plunge_feed")?;
        let spindle_rpm = take_positive(&mut t, "spindle_rpm")?;
        let coolant = match t.remove("coolant") {
            None => Coolant::Off,
            Some(toml::Value::String(s)) => match s.as_str() {
                "off" | "none" => Coolant::Off,
                "mist" => Coolant::Mist,
                "flood" => Coolant::Flood,
                "both" => Coolant::MistAndFlood,
                _ => {
                    return Err(spec_error(format!(
                        "coolant `{s}` is not off, mist, flood or both"
                    )))
                }
            },
            Some(v) => return Err(spec_error(format!("`coolant` must be a string, not {v}"))),
        };
        Ok(OperationSpec {
            kind,
            name,
            tool,
            enabled,
            feed,
            plunge_feed,
            spindle_rpm,
            coolant,
            comment,
            params: t,
        })
    }
}

impl From<OperationSpec> for toml::Table {
    fn from(op: OperationSpec) -> toml::Table {
        let mut t = toml::Table::new();
        if let Some(n) = op.name {
            t.insert("name".into(), n.into());
        }
        t.insert("kind".into(), op.kind.into());
        t.insert("tool".into(), i64::from(op.tool).into());
        if let Some(c) = op.comment {
            t.insert("comment".into(), c.into());
        }
        if !op.enabled {
            t.insert("enabled".into(), false.into());
        }
        for (key, v) in [
            ("feed", op.feed),
            ("plunge_feed", op.plunge_feed),
            ("spindle_rpm", op.spindle_rpm),
        ] {
            if let Some(v) = v {
                t.insert(key.into(), v.into());
            }
        }
        if op.coolant != Coolant::Off {
            t.insert("coolant".into(), coolant_name(op.coolant).into());
        }
        t.extend(op.params);
        t
    }
}

impl OperationSpec {
    /// A new operation of `kind` with tool `tool` and no parameters of its own.
    pub fn new(kind: &str, tool: u32) -> Self {
        OperationSpec {
            kind: kind.into(),
            name: None,
            tool,
            enabled: true,
            feed: None,
            plunge_feed: None,
            spindle_rpm: None,
            coolant: Coolant::Off,
            comment: None,
            params: toml::Table::new(),
        }
    }

    /// The name reports use: the given name, else "<kind> <number>" (1-based `index`).
    pub fn display_name(&self, index: usize) -> String {
        self.name
            .clone()
            .unwrap_or_else(|| format!("{} {}", self.kind, index + 1))
    }
}

/// Rewrites one relative file name read from `from_dir` so that it names the same file
/// when read from `to_dir`.
fn rebase_one(file: &mut String, from_dir: &Path, to_dir: &Path) {
    let p = Path::new(file.as_str());
    if p.is_absolute() {
        return;
    }
    let abs = from_dir.join(p);
    let abs = abs.canonicalize().unwrap_or(abs);
    let to = to_dir.canonicalize().unwrap_or(to_dir.to_path_buf());
    *file = match abs.strip_prefix(&to) {
        Ok(rel) => rel.display().to_string(),
        Err(_) => abs.display().to_string(),
    };
}

/// The folder a job file's relative names are read from.
pub fn base_dir(job_path: &Path) -> PathBuf {
    job_path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf()
}

impl JobSpec {
    /// An empty job for `machine`: no model, stock or operations; everything else default.
    pub fn new(machine: &str) -> JobSpec {
        JobSpec {
            name: None,
            model: None,
            drawing: None,
            units: default_units(),
            machine: machine.into(),
            post: None,
            tools: None,
            material: None,
            setup: SetupSpec::default(),
            stock: None,
            origin: OriginSpec::default(),
            heights: HeightsSpec::default(),
            tolerances: TolerancesSpec::default(),
            tool: Vec::new(),
            operation: Vec::new(),
        }
    }

    /// Parses job text; errors name `path` and the line of the offending key.
    pub fn parse(text: &str, path: &Path) -> Result<JobSpec> {
        Ok(super::parse_located(text, path)?.0)
    }

    /// The spec as job TOML, which [`JobSpec::parse`] reads back to an equal spec.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self)
            .map_err(|e| Error::invalid(format!("the job cannot be written as TOML: {e}")))
    }

    /// Writes the spec to `path` as TOML.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = self.to_toml()?;
        std::fs::write(path, text).map_err(|e| Error::io(path, &e))
    }

    /// The spec with its relative file names (model, drawing, tool library, mesh stock) changed
    /// so that a job saved at `to` names the same files as one at `from`.
    pub fn rebased(&self, from: &Path, to: &Path) -> JobSpec {
        let (from_dir, to_dir) = (base_dir(from), base_dir(to));
        let mut s = self.clone();
        if from_dir == to_dir {
            return s;
        }
        for f in [s.model.as_mut(), s.drawing.as_mut(), s.tools.as_mut()]
            .into_iter()
            .flatten()
        {
            rebase_one(f, &from_dir, &to_dir);
        }
        if let Some(f) = s.stock.as_mut().and_then(|st| st.file.as_mut()) {
            rebase_one(f, &from_dir, &to_dir);
        }
        s
    }
}

/// The tool specs of a tool library file, for copying them into a job.
pub fn library_specs(path: &Path) -> Result<Vec<ToolSpec>> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Library {
        #[serde(default)]
        tool: Vec<ToolSpec>,
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
    let lib: Library = toml::from_str(&text).map_err(|e| from_toml(e, &text, Some(path)))?;
    Ok(lib.tool)
}
