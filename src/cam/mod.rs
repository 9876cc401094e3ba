//! CAM strategies: each turns the model, stock and a tool into canon for one operation.
//! One file per strategy; shared linking and arc fitting live in their own modules.
//!
//! `cam` never formats G-code: it writes [`crate::toolpath`] canon only.

pub mod adaptive;
pub mod area;
pub mod drill;
pub mod dropcutter;
pub mod engrave;
pub mod face;
pub mod linking;
pub mod pencil;
pub mod pocket;
pub mod profile;
pub mod raster;
pub mod rest;
pub mod schema;
pub mod steep_shallow;
pub mod vcarve;
pub mod waterline;
pub mod zlevel;

use crate::error::{Error, Result};
use crate::geom::{Mesh, Stock};
use crate::progress::Progress;
use crate::tool::Tool;
use crate::toolpath::Section;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Heights shared by the operations of a job, absolute Z in work coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Heights {
    /// Rapid travel between regions and at the start and end of an operation.
    pub clearance_z: f64,
    /// Rapid down to here above the material, then feed.
    pub retract_z: f64,
}

/// Tolerances of the geometry an operation produces (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tolerances {
    /// Largest deviation of chords from the true curve or surface.
    pub chordal: f64,
    /// Largest deviation of fitted arcs from the polyline they replace.
    pub arc_fit: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            chordal: 0.01,
            arc_fit: 0.01,
        }
    }
}

/// Everything a strategy may read: model and stock in work coordinates, the tool, the
/// resolved feeds, heights and tolerances.
pub struct CamContext<'a> {
    /// The part, if the job has one, in work coordinates.
    pub model: Option<&'a Mesh>,
    /// The job's 2D drawing, if it has one, in work coordinates.
    pub drawing: Option<&'a crate::geom::drawing::Drawing>,
    pub stock: &'a Stock,
    pub tool: &'a Tool,
    /// Cutting feed (mm/min), from the operation or the tool.
    pub feed: f64,
    /// Plunge and ramp feed (mm/min).
    pub plunge_feed: f64,
    pub spindle_rpm: f64,
    pub heights: Heights,
    pub tolerances: Tolerances,
    pub progress: &'a Progress,
}

/// What an operation produced and what it has to say about it.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OperationReport {
    pub name: String,
    pub kind: String,
    pub tool: u32,
    /// Feed moves in material or possibly in material (mm).
    pub cutting_mm: f64,
    pub rapid_mm: f64,
    /// Feed moves known to be in air (mm).
    pub air_mm: f64,
    pub warnings: Vec<String>,
    /// What could not be cut, and why.
    pub uncut: Vec<String>,
    /// Feeds and speeds computed for the job's material, when the operation and its tool
    /// left any of them to it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cutting_data: Option<crate::feeds::CuttingConditions>,
    /// What a rest operation (`rest = "previous"`) found in the stock the operations
    /// before it left.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rest: Option<rest::RestReport>,
    /// What a steep-and-shallow operation covered: its areas, levels, lines and passes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steep_shallow: Option<steep_shallow::SteepShallowReport>,
}

/// The result of one operation.
#[derive(Debug, Clone, PartialEq)]
pub struct OperationOutput {
    pub section: Section,
    pub report: OperationReport,
}

/// A strategy: the context and the operation's own parameters (the job file's keys other
/// than `kind`, `name`, `tool`, `feed`, `plunge_feed`, `spindle_rpm`, `coolant`).
pub type Strategy = fn(&CamContext, &toml::Table) -> Result<OperationOutput>;

/// A strategy that may be handed the stock the operations before it left (for
/// `rest = "previous"`; `None` when the job has not simulated them).
pub type RestStrategy =
    fn(&CamContext, Option<&crate::sim::DexelStock>, &toml::Table) -> Result<OperationOutput>;

/// The rest-aware form of an operation kind's strategy, for the kinds that take
/// `rest = "previous"`.
pub fn rest_strategy(kind: &str) -> Option<RestStrategy> {
    match kind {
        "pocket" => Some(pocket::pocket_on),
        "zlevel" => Some(zlevel::zlevel_on),
        "pencil" => Some(pencil::pencil_on),
        _ => None,
    }
}

/// The strategy for an operation kind, if swarf has it.
pub fn strategy(kind: &str) -> Option<Strategy> {
    match kind {
        "adaptive" => Some(adaptive::adaptive),
        "face" => Some(face::face),
        "pencil" => Some(pencil::pencil),
        "drill" => Some(drill::drill),
        "engrave" => Some(engrave::engrave),
        "pocket" => Some(pocket::pocket),
        "profile" => Some(profile::profile),
        "raster" => Some(raster::raster),
        "steep_shallow" => Some(steep_shallow::steep_shallow),
        "waterline" => Some(waterline::waterline),
        "vcarve" => Some(vcarve::vcarve),
        "zlevel" => Some(zlevel::zlevel),
        _ => None,
    }
}

/// Operation kinds swarf knows.
pub fn known_kinds() -> Vec<&'static str> {
    vec![
        "adaptive",
        "face",
        "drill",
        "engrave",
        "pencil",
        "pocket",
        "profile",
        "raster",
        "steep_shallow",
        "vcarve",
        "waterline",
        "zlevel",
    ]
}

/// Deserialises an operation's parameters, rejecting unknown keys and wrong types.
pub fn params<T: DeserializeOwned>(table: &toml::Table) -> Result<T> {
    toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| Error::invalid(e.message().trim().to_string()))
}

/// Each of `values` must be a finite number above 0; the error names the first that is not.
pub fn require_positive(values: &[(&str, f64)]) -> Result<()> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((name, v)) => Err(Error::invalid(format!(
            "`{name}` must be positive, not {v}"
        ))),
        None => Ok(()),
    }
}

/// The XY area an operation's `bounds = [xmin, ymin, xmax, ymax]` key names, or `whole`
/// without one.
pub fn bounds_area(
    bounds: Option<[f64; 4]>,
    whole: crate::geom::Aabb2,
) -> Result<crate::geom::Aabb2> {
    match bounds {
        Some([x0, y0, x1, y1]) if x0 < x1 && y0 < y1 => Ok(crate::geom::Aabb2::new(
            crate::geom::DVec2::new(x0, y0),
            crate::geom::DVec2::new(x1, y1),
        )),
        Some(_) => Err(Error::invalid(
            "`bounds` is [xmin, ymin, xmax, ymax], min first",
        )),
        None => Ok(whole),
    }
}
