//! From a model or a drawing to a job: machining features ([`features`], found on a mesh
//! by `recognise`, read off a drawing by [`drawing_features`]) and the process plan made
//! from them ([`planner`]). [`plan`] does the whole of `swarf plan`: it writes the job's
//! setup (stock, origin, machine, tools, material), finds the features in work
//! coordinates and appends the planned operations.

pub mod drawing;
pub mod features;
pub mod planner;
pub mod recognise;

pub use drawing::drawing_features;

use crate::error::{Error, Result};
use crate::job::spec::{JobSpec, StockSpec};
use crate::job::Job;
use features::Features;
use std::path::Path;

/// How `swarf plan` sets the job up.
#[derive(Debug, Clone)]
pub struct PlanOptions {
    /// Machine name or file.
    pub machine: String,
    /// Tool library file (as the caller names it, relative to the working directory).
    pub tools: String,
    /// Material name or file; operations then get computed feeds and speeds.
    pub material: Option<String>,
    /// Stock around the part: [x, y, z above the top] (mm); by default 2, 2, 1 around a
    /// model and 2, 2, 0 around a drawing (the plate is the stock's thickness).
    pub margin: Option<[f64; 3]>,
    /// Stock the roughing passes leave for the finishing ones (mm).
    pub stock_to_leave: f64,
    /// Holding tabs on the outline.
    pub tabs: u32,
    /// Thickness of the plate a drawing is cut from (mm); drawings only.
    pub thickness: Option<f64>,
    /// Depth of a drawing's inner shapes cut as pockets (mm); without it they are cut
    /// through. Drawings only.
    pub pocket_depth: Option<f64>,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            machine: "grbl-3018".into(),
            tools: "tools.toml".into(),
            material: None,
            margin: None,
            stock_to_leave: 0.2,
            tabs: 4,
            thickness: None,
            pocket_depth: None,
        }
    }
}

/// A planned job: the job as an editable document, the features it was planned from,
/// and the planner's notes (what it could not plan and why).
#[derive(Debug, Clone)]
pub struct Plan {
    pub spec: JobSpec,
    pub features: Features,
    pub notes: Vec<String>,
}

/// Plans a job for the model or drawing `source`, to be saved at `out`: file names in the
/// spec are relative to `out`'s folder. The plan is loaded once more as a job to check
/// it before it is returned.
pub fn plan(source: &Path, out: &Path, opts: &PlanOptions) -> Result<Plan> {
    let here = Path::new("plan.toml");
    let name = source
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("part")
        .to_string();
    if !(opts.stock_to_leave >= 0.0 && opts.margin.iter().flatten().all(|m| *m >= 0.0)) {
        return Err(Error::invalid(
            "the stock to leave and the stock's margins must not be negative",
        ));
    }
    let drawing = crate::geom::drawing::is_drawing(source);
    let margin = opts.margin.unwrap_or(if drawing {
        [2.0, 2.0, 0.0]
    } else {
        [2.0, 2.0, 1.0]
    });
    let mut spec = JobSpec::new(&opts.machine);
    spec.name = Some(name);
    spec.tools = Some(opts.tools.clone());
    spec.material = opts.material.clone();
    spec.tolerances.chordal = Some(0.01);
    spec.tolerances.arc_fit = Some(0.01);
    let source_name = source.to_string_lossy().into_owned();
    if drawing {
        let thickness = opts.thickness.filter(|t| *t > 0.0).ok_or_else(|| {
            Error::invalid("planning a drawing needs the plate's thickness")
                .hint("swarf plan part.dxf --thickness 6 …")
        })?;
        spec.drawing = Some(source_name);
        let bounds = drawing_bounds(source)?;
        let (m, r) = (margin, planner::round3);
        spec.stock = Some(StockSpec {
            min: Some([r(bounds.min.x - m[0]), r(bounds.min.y - m[1]), -thickness]),
            max: Some([r(bounds.max.x + m[0]), r(bounds.max.y + m[1]), m[2]]),
            ..StockSpec::default()
        });
    } else {
        spec.model = Some(source_name);
        spec.stock = Some(StockSpec {
            margin: Some(margin),
            ..StockSpec::default()
        });
    }
    let job = Job::from_spec(&spec, here)?;
    let sb = job.stock.bounds();
    let features = match (&job.model, &job.drawing) {
        (Some(mesh), _) => model_features(mesh)?,
        (None, Some(d)) => {
            let top = sb.max.z - margin[2];
            drawing_features(
                d,
                top,
                top - opts.thickness.unwrap_or(0.0),
                opts.pocket_depth,
            )?
        }
        (None, None) => return Err(Error::invalid("nothing to plan: no model or drawing")),
    };
    let ctx = planner::PlanContext {
        tools: &job.tools,
        stock_top: sb.max.z,
        stock_bottom: sb.min.z,
        stock_to_leave: opts.stock_to_leave,
        tabs: opts.tabs,
        tolerance: job.tolerances.chordal,
        from_model: job.model.is_some(),
    };
    let planned = planner::plan_operations(&features, &ctx);
    if planned.operations.is_empty() {
        return Err(Error::invalid(format!(
            "nothing in {} could be planned{}",
            source.display(),
            match planned.notes.is_empty() {
                true => String::new(),
                false => format!(": {}", planned.notes.join("; ")),
            }
        )));
    }
    spec.operation = planned.operations;
    let spec = spec.rebased(here, out);
    Job::from_spec(&spec, out).map_err(|e| e.context("the planned job does not load"))?;
    let mut notes = features.notes.clone();
    notes.extend(planned.notes);
    Ok(Plan {
        spec,
        features,
        notes,
    })
}

/// The bounds of the drawing at `path`, read as the planned job reads it (millimetres,
/// no setup, the default tolerances it is given).
fn drawing_bounds(path: &Path) -> Result<crate::geom::Aabb2> {
    let d = crate::geom::drawing::load(path, &crate::geom::drawing::LoadOptions::default())?;
    if d.shapes.is_empty() {
        return Err(Error::invalid("the drawing has no shapes").in_file(path));
    }
    Ok(d.bounds())
}

/// The features of a model in work coordinates.
fn model_features(mesh: &crate::geom::Mesh) -> Result<Features> {
    recognise::recognise(mesh, &recognise::RecogniseOptions::default())
}
