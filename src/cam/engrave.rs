//! Engraving: follow lines at a depth — the drawing's shapes (open chains and closed
//! loops alike) or a given polyline — with the tool centre on the line.
//!
//! Job parameters (`kind = "engrave"`):
//! - the lines: `layer` / `color` (the job's drawing, see [`crate::cam::area::Selection`];
//!   every shape when neither is given), or `path = [[x, y], ...]` (an open polyline).
//! - `depth` (mm below `top`) or `bottom` (absolute Z): required; `top` default the stock top.
//! - `stepdown` (mm): default the whole depth in one pass.
//! - `ramp_angle` (degrees): for a tool that cannot plunge, the ramp down along the line;
//!   default 3. Tools that cut at the centre (V-bits, drills, ball mills) plunge.

use super::area::{ColorSpec, OneOrMany, Selection};
use super::linking::{levels, order_passes, AlwaysRetract, Entry, LinkParams, Linker, Pass};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::drawing::Shape;
use crate::geom::region::Segment;
use crate::geom::DVec2;
use crate::toolpath::{ArcDir, Section};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EngraveParams {
    layer: Option<OneOrMany<String>>,
    color: Option<OneOrMany<ColorSpec>>,
    path: Option<Vec<[f64; 2]>>,
    depth: Option<f64>,
    bottom: Option<f64>,
    top: Option<f64>,
    stepdown: Option<f64>,
    #[serde(default = "three")]
    ramp_angle: f64,
}

fn three() -> f64 {
    3.0
}

/// The pass along a shape at height `z`, its arcs kept.
pub fn shape_pass(s: &Shape, z: f64) -> Pass {
    let mut p = Pass::new(s.vertices.first().map_or(DVec2::ZERO, |v| v.p).extend(z));
    for seg in s.segments() {
        match seg {
            Segment::Line { b, .. } => p.line_to(b.extend(z)),
            Segment::Arc { b, center, ccw, .. } => p.arc_to(
                b.extend(z),
                center,
                if ccw { ArcDir::Ccw } else { ArcDir::Cw },
            ),
        }
    }
    p
}

/// The `engrave` strategy.
pub fn engrave(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: EngraveParams = params(table)?;
    let mut report = OperationReport::default();
    let sel = Selection {
        layer: p.layer.clone(),
        color: p.color.clone(),
    };
    let passes: Vec<Pass> = match &p.path {
        Some(_) if sel.is_set() => {
            return Err(Error::invalid(
                "give `path` or a drawing's `layer`/`color`, not both",
            ))
        }
        Some(pts) => {
            if pts.len() < 2 || pts.iter().any(|q| !(q[0].is_finite() && q[1].is_finite())) {
                return Err(Error::invalid("`path` needs at least two finite points"));
            }
            let pts: Vec<_> = pts
                .iter()
                .map(|q| DVec2::from_array(*q).extend(0.0))
                .collect();
            vec![Pass::polyline(&pts)]
        }
        None => {
            if ctx.drawing.is_none() {
                return Err(
                    Error::invalid("engraving needs a `path` or a drawing in the job")
                        .hint("path = [[0.0, 0.0], [10.0, 0.0]], or drawing = \"part.dxf\""),
                );
            }
            sel.shapes(ctx.drawing)?
                .iter()
                .map(|s| shape_pass(s, 0.0))
                .filter(|p| !p.segs.is_empty())
                .collect()
        }
    };
    let top = p.top.unwrap_or(ctx.stock.top());
    let bottom = match (p.depth, p.bottom) {
        (Some(d), None) if d > 0.0 => top - d,
        (None, Some(b)) if b < top => b,
        (Some(_), Some(_)) => return Err(Error::invalid("give `depth` or `bottom`, not both")),
        (None, None) => return Err(Error::invalid("engraving needs `depth` or `bottom`")),
        _ => return Err(Error::invalid("the engraving bottom must be below its top")),
    };
    let stepdown = p.stepdown.unwrap_or(top - bottom);
    super::require_positive(&[("stepdown", stepdown), ("ramp_angle", p.ramp_angle)])?;
    if p.ramp_angle >= 45.0 {
        return Err(Error::invalid("`ramp_angle` must be below 45 degrees"));
    }
    if bottom < ctx.stock.bottom() - 1e-9 {
        report.warnings.push(format!(
            "the engraving goes to Z {bottom:.3}, below the stock bottom Z {:.3}",
            ctx.stock.bottom()
        ));
    }
    let entry = if ctx.tool.cutter.can_plunge() {
        Entry::Plunge
    } else {
        Entry::Ramp {
            angle: p.ramp_angle,
            max_length: f64::INFINITY,
        }
    };
    let mut link = Linker::new(LinkParams::from_context(ctx));
    let start = ctx.stock.bounds().xy().min;
    for i in order_passes(&passes, start) {
        let mut level_top = top;
        for z in levels(top, bottom, stepdown) {
            ctx.progress.check()?;
            link.cut(&passes[i].at_z(z), entry, level_top, &AlwaysRetract);
            level_top = z;
        }
    }
    let mut section = Section::new("engrave");
    section.moves = link.finish(&mut report);
    Ok(OperationOutput { section, report })
}
