//! Steep-and-shallow finishing in one operation: waterline where the surface is steeper
//! than a threshold, raster where it is shallow, the two areas overlapping so no band is
//! left between them.
//!
//! **Slope.** The drop-cutter is asked on a grid of `sample` spacing over the area; the
//! slope at a node is that of the cutter-location (CL) surface there (central
//! differences of the tip heights). The CL surface of a ball is the part offset by the
//! radius, so its slope is the part's under the *contact*, not under the tip: a ball
//! rolling over an edge sees the slope it really cuts. A node is *steep* when its slope
//! is above `steep_angle`, else *shallow*.
//!
//! **Areas.** The waterline cuts where the tip stands within `overlap` of a steep node,
//! the raster within `overlap` of a shallow node (a point of a pass belongs to its
//! nearest node). Every node is one or the other, so the two areas cover the whole grid
//! and overlap in a band `2·overlap` wide. The default overlap is the raster's step-over
//! plus two samples: a pair of raster lines left unrefined because the surface between
//! them rises steeper than the threshold then lies inside the waterline's area whole.
//!
//! **Waterline part.** Levels from the highest steep node down to the lowest, `stepdown`
//! apart, or with `scallop_height` as far apart as keeps the step along the wall within
//! the scallop width ([`super::waterline`]'s adaptive levels, measured only at the loop
//! points inside the steep area). Each level's loops are cut to the steep area.
//!
//! **Shallow part.** Raster lines at `angle`, `stepover` apart, or with `scallop_height`
//! spaced for that scallop on a flat floor and refined where the surface slopes across
//! them ([`super::raster::refine_for_scallop`]: constant scallop by passes put in
//! between, wherever the midpoint of two neighbouring lines is a shallow node). Lines are
//! cut to the shallow area.
//!
//! The report's `steep_shallow` says what each part covered (areas, levels, lines,
//! passes, lengths); see [`SteepShallowReport`].
//!
//! Job keys (`kind = "steep_shallow"`): `steep_angle` (degrees from horizontal, default
//! 45), `stepdown` (mm, waterline) or `scallop_height` (mm, both parts), `stepover` (mm,
//! raster), `overlap` (mm), `min_stepdown` (mm, with `scallop_height`), `angle`
//! (degrees, raster lines), `pattern` ("zigzag" | "one_way"), `direction` ("climb" |
//! "conventional", waterline), `sample` (mm, default a sixth of the tool radius, at most
//! 0.5), `tolerance` (mm), `stock_to_leave` (mm), `bounds` ([xmin, ymin, xmax, ymax],
//! default the model's bounds).

use super::dropcutter::DropSurface;
use super::raster::{
    line_passes, link, prepare, refine_for_scallop, sample_lines, ClPoint, Frame, LineSampler,
    Pattern, ScallopRefinement, ScallopRule,
};
use super::waterline::{level_loops, level_passes, plan_levels, Direction, LevelPlan};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::{Aabb2, DVec2};
use crate::toolpath::Move;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SteepShallowParams {
    #[serde(default = "forty_five")]
    steep_angle: f64,
    stepdown: Option<f64>,
    stepover: Option<f64>,
    scallop_height: Option<f64>,
    min_stepdown: Option<f64>,
    overlap: Option<f64>,
    #[serde(default)]
    angle: f64,
    #[serde(default)]
    pattern: Pattern,
    #[serde(default)]
    direction: Direction,
    sample: Option<f64>,
    tolerance: Option<f64>,
    #[serde(default)]
    stock_to_leave: f64,
    bounds: Option<[f64; 4]>,
}

/// The comment before the waterline part's moves.
pub const STEEP_COMMENT: &str = "steep area: waterline";
/// The comment before the raster part's moves.
pub const SHALLOW_COMMENT: &str = "shallow area: raster";

fn forty_five() -> f64 {
    45.0
}

/// What the waterline part of a steep-and-shallow operation cut.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SteepPart {
    /// Levels, and the Z range of the tip they span (mm).
    pub levels: usize,
    pub z_range: [f64; 2],
    /// Smallest and largest step between levels (mm).
    pub min_step_mm: f64,
    pub max_step_mm: f64,
    /// Passes (loops and the runs of loops inside the steep area), and their length (mm).
    pub passes: usize,
    pub length_mm: f64,
}

/// What the raster part of a steep-and-shallow operation cut.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ShallowPart {
    /// Step-over of the evenly spaced lines (mm).
    pub stepover_mm: f64,
    /// Lines, with any added for the scallop.
    pub lines: usize,
    /// Passes (the runs of lines inside the shallow area), and their length (mm).
    pub passes: usize,
    pub length_mm: f64,
    /// With `scallop_height`: what the constant-scallop refinement added.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refinement: Option<ScallopRefinement>,
}

/// What a steep-and-shallow operation found and covered.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SteepShallowReport {
    pub steep_angle_deg: f64,
    pub overlap_mm: f64,
    /// Spacing of the slope grid (mm), and its nodes.
    pub sample_mm: f64,
    pub nodes: usize,
    /// Footprints (mm², nodes × cell area): steeper than the threshold, not, and in both
    /// parts' areas.
    pub steep_area_mm2: f64,
    pub shallow_area_mm2: f64,
    pub overlap_area_mm2: f64,
    pub steep: SteepPart,
    pub shallow: ShallowPart,
}

impl SteepShallowReport {
    /// One line for people.
    pub fn describe(&self) -> String {
        format!(
            "steep (> {}°) {:.1} mm²: {} waterline levels z {:.3}..{:.3}, {} passes {:.1} mm; shallow {:.1} mm²: {} raster lines, {} passes {:.1} mm; overlap {} mm ({:.1} mm² cut by both)",
            self.steep_angle_deg,
            self.steep_area_mm2,
            self.steep.levels,
            self.steep.z_range[0],
            self.steep.z_range[1],
            self.steep.passes,
            self.steep.length_mm,
            self.shallow_area_mm2,
            self.shallow.lines,
            self.shallow.passes,
            self.shallow.length_mm,
            self.overlap_mm,
            self.overlap_area_mm2,
        )
    }
}

/// The slope grid: `nx` × `ny` nodes from `origin`, `gx` and `gy` apart, row by row.
pub struct SlopeGrid {
    pub origin: DVec2,
    pub gx: f64,
    pub gy: f64,
    pub nx: usize,
    pub ny: usize,
    /// Tip z per node.
    pub z: Vec<f64>,
    /// CL-surface slope per node (degrees from horizontal).
    pub slope: Vec<f64>,
}

impl SlopeGrid {
    /// Drops the cutter at every node of `area` (about `g` apart, the area's corners
    /// nodes) and takes the slope of the tip heights by central differences (one-sided on
    /// the edges).
    pub fn new(sampler: &LineSampler, area: Aabb2, g: f64) -> SlopeGrid {
        let nx = ((area.size().x / g).ceil() as usize + 1).max(2);
        let ny = ((area.size().y / g).ceil() as usize + 1).max(2);
        let gx = (area.size().x / (nx - 1) as f64).max(1e-9);
        let gy = (area.size().y / (ny - 1) as f64).max(1e-9);
        let origin = area.min;
        let z: Vec<f64> = (0..nx * ny)
            .into_par_iter()
            .with_min_len(64)
            .map(|k| {
                let (i, j) = (k % nx, k / nx);
                sampler
                    .at(origin + DVec2::new(i as f64 * gx, j as f64 * gy))
                    .0
                    .z
            })
            .collect();
        let slope = (0..nx * ny)
            .map(|k| {
                let (i, j) = (k % nx, k / nx);
                let (i0, i1) = (i.saturating_sub(1), (i + 1).min(nx - 1));
                let (j0, j1) = (j.saturating_sub(1), (j + 1).min(ny - 1));
                let dx = (z[j * nx + i1] - z[j * nx + i0]) / ((i1 - i0) as f64 * gx);
                let dy = (z[j1 * nx + i] - z[j0 * nx + i]) / ((j1 - j0) as f64 * gy);
                dx.hypot(dy).atan().to_degrees()
            })
            .collect();
        SlopeGrid {
            origin,
            gx,
            gy,
            nx,
            ny,
            z,
            slope,
        }
    }

    /// The node nearest to `q`, if `q` lies within half a spacing of the grid.
    pub fn node(&self, q: DVec2) -> Option<usize> {
        let fx = ((q.x - self.origin.x) / self.gx).round();
        let fy = ((q.y - self.origin.y) / self.gy).round();
        if fx < 0.0 || fy < 0.0 || fx >= self.nx as f64 || fy >= self.ny as f64 {
            return None;
        }
        Some(fy as usize * self.nx + fx as usize)
    }

    /// The nodes within `d` of a node where `set` holds (`set` itself included).
    pub fn grown(&self, set: &[bool], d: f64) -> Vec<bool> {
        let (nx, ny) = (self.nx, self.ny);
        let (ri, rj) = ((d / self.gx).floor() as i64, (d / self.gy).floor() as i64);
        let mut disc: Vec<(i64, i64)> = Vec::new();
        for dj in -rj..=rj {
            for di in -ri..=ri {
                if (di as f64 * self.gx).hypot(dj as f64 * self.gy) <= d + 1e-9 {
                    disc.push((di, dj));
                }
            }
        }
        let mut out = set.to_vec();
        for k in 0..nx * ny {
            if !set[k] {
                continue;
            }
            let (i, j) = ((k % nx) as i64, (k / nx) as i64);
            // Only nodes on the set's edge spread beyond it.
            let inner = [(-1, 0), (1, 0), (0, -1), (0, 1)].iter().all(|(di, dj)| {
                let (a, b) = (i + di, j + dj);
                a < 0
                    || b < 0
                    || a >= nx as i64
                    || b >= ny as i64
                    || set[b as usize * nx + a as usize]
            });
            if inner {
                continue;
            }
            for &(di, dj) in &disc {
                let (a, b) = (i + di, j + dj);
                if a >= 0 && b >= 0 && a < nx as i64 && b < ny as i64 {
                    out[b as usize * nx + a as usize] = true;
                }
            }
        }
        out
    }
}

fn positive(name: &str, v: Option<f64>) -> Result<Option<f64>> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::invalid(format!(
            "`{name}` must be a positive number of mm, not {x}"
        ))),
        _ => Ok(v),
    }
}

/// The steep-and-shallow strategy (`kind = "steep_shallow"`).
pub fn steep_shallow(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: SteepShallowParams = params(table)?;
    if !(p.steep_angle.is_finite() && p.steep_angle > 0.0 && p.steep_angle < 90.0) {
        return Err(Error::invalid(format!(
            "`steep_angle` must lie between 0 and 90 degrees, not {}",
            p.steep_angle
        )));
    }
    let stepdown = positive("stepdown", p.stepdown)?;
    let stepover = positive("stepover", p.stepover)?;
    let scallop = positive("scallop_height", p.scallop_height)?;
    let min_stepdown = positive("min_stepdown", p.min_stepdown)?;
    let tol = positive("tolerance", p.tolerance)?.unwrap_or(ctx.tolerances.chordal);
    if scallop.is_some() && (stepdown.is_some() || stepover.is_some()) {
        return Err(Error::invalid(
            "give either `scallop_height` or `stepover` / `stepdown`, not both",
        ));
    }
    if let Some(o) = p.overlap.filter(|o| !(o.is_finite() && *o >= 0.0)) {
        return Err(Error::invalid(format!(
            "`overlap` must be zero or a positive number of mm, not {o}"
        )));
    }
    let prep = prepare(ctx, p.stock_to_leave)?;
    let surface = DropSurface::new(prep.mesh, &prep.bvh, prep.cutter)?;
    let r = ctx.tool.cutter.radius();
    let sample = positive("sample", p.sample)?.unwrap_or((r / 6.0).min(0.5));
    let theta = p.steep_angle;
    let rule = scallop
        .map(|h| ScallopRule::check(&prep.cutter, h))
        .transpose()?
        .map(|rule| ScallopRule {
            max_slope: theta,
            min_gap: 0.0,
            ..rule
        });
    let raster_step = match &rule {
        Some(rule) => rule.width(0.0),
        None => stepover.unwrap_or(ctx.tool.cutting.stepover),
    };
    if raster_step > 2.0 * r {
        return Err(Error::invalid(format!(
            "step-over {raster_step:.4} mm is wider than the cutter ({} mm)",
            2.0 * r
        )));
    }
    // The step along a wall: the narrowest width over the steep slopes.
    let (wall_step, scallop_step) = match &rule {
        Some(rule) => {
            let w = (0..=8)
                .map(|k| rule.width((theta + (90.0 - theta) * k as f64 / 8.0).to_radians()))
                .fold(f64::INFINITY, f64::min);
            (w, Some(w))
        }
        None => (stepdown.unwrap_or(ctx.tool.cutting.stepdown), None),
    };
    let min_step = min_stepdown.unwrap_or(wall_step / 16.0).min(wall_step);
    let overlap = p.overlap.unwrap_or(raster_step + 2.0 * sample);
    let mb = prep.mesh.bounds();
    let area = super::bounds_area(p.bounds, mb.xy())?;
    let sampler = LineSampler {
        surface,
        lift: prep.lift,
        floor_z: mb.min.z,
        tolerance: tol,
        min_segment: (sample / 64.0).max(1e-3),
    };
    let mut report = OperationReport {
        warnings: prep.warnings.clone(),
        ..Default::default()
    };
    if overlap < raster_step + sample {
        report.warnings.push(format!(
            "overlap {overlap} mm is less than the step-over plus a sample ({:.4} mm): a band between the steep and the shallow area may keep a higher scallop",
            raster_step + sample
        ));
    }

    // Slopes of the CL surface, and the two areas.
    ctx.progress.check()?;
    let grid = SlopeGrid::new(&sampler, area, sample);
    let steep: Vec<bool> = grid.slope.iter().map(|&s| s > theta).collect();
    let shallow: Vec<bool> = steep.iter().map(|s| !s).collect();
    let steep_area = grid.grown(&steep, overlap);
    let shallow_area = grid.grown(&shallow, overlap);
    let cell = grid.gx * grid.gy;
    let count = |v: &[bool]| v.iter().filter(|b| **b).count() as f64 * cell;
    let in_set = |set: &[bool], q: DVec2| grid.node(q).is_some_and(|k| set[k]);
    let mut out = SteepShallowReport {
        steep_angle_deg: theta,
        overlap_mm: overlap,
        sample_mm: grid.gx.max(grid.gy),
        nodes: grid.nx * grid.ny,
        steep_area_mm2: count(&steep),
        shallow_area_mm2: count(&shallow),
        overlap_area_mm2: steep_area
            .iter()
            .zip(&shallow_area)
            .filter(|(a, b)| **a && **b)
            .count() as f64
            * cell,
        ..Default::default()
    };

    // Waterline where it is steep.
    let steep_z = || {
        grid.z
            .iter()
            .zip(&steep)
            .filter(|(_, s)| **s)
            .map(|(z, _)| *z)
    };
    let mut wl_passes = Vec::new();
    if let (Some(top), Some(bottom)) = (steep_z().reduce(f64::max), steep_z().reduce(f64::min)) {
        let first = (top - 0.5 * tol).max(bottom);
        let plan = LevelPlan {
            first,
            bottom,
            fixed: wall_step,
            scallop_step,
            min_step,
            cap: 4.0 * r,
        };
        let lift = prep.lift;
        let loops_at = |z: f64| level_loops(&sampler.surface, z - lift, sample, tol);
        let keep = |q: DVec2| in_set(&steep_area, q);
        let levels = plan_levels(&plan, &loops_at, &keep, ctx.progress)?;
        let (wl, _) = level_passes(&levels, p.direction, area.min, &keep);
        let steps = levels.windows(2).map(|w| w[0].0 - w[1].0);
        out.steep = SteepPart {
            levels: levels.len(),
            z_range: [bottom, first],
            min_step_mm: steps
                .clone()
                .fold(f64::INFINITY, f64::min)
                .min(first - bottom),
            max_step_mm: steps.fold(0.0, f64::max),
            passes: wl.len(),
            length_mm: wl.iter().map(|p| p.length()).sum(),
        };
        wl_passes = wl;
    } else {
        report.warnings.push(format!(
            "no surface steeper than {theta}°: the raster cuts it all"
        ));
    }

    // Raster where it is shallow.
    let mut raster_passes = Vec::new();
    if shallow.iter().any(|s| *s) {
        let frame = Frame::new(area, p.angle);
        let base = frame.lines_every(raster_step);
        ctx.progress.start(base.len() as u64);
        let mut lines = sample_lines(&sampler, &frame, &base, sample, ctx.progress)?;
        let mut refinement = None;
        if let Some(rule) = &rule {
            let rule = ScallopRule {
                min_gap: raster_step / 64.0,
                ..*rule
            };
            let needs = |q: DVec2| in_set(&shallow, q);
            let (all, stats) =
                refine_for_scallop(&sampler, &frame, lines, &rule, sample, &needs, ctx.progress)?;
            lines = all;
            refinement = Some(stats);
        }
        let keep = |q: &ClPoint| in_set(&shallow_area, q.p.truncate());
        let rs = line_passes(&lines, p.pattern, &keep);
        out.shallow = ShallowPart {
            stepover_mm: raster_step,
            lines: lines.len(),
            passes: rs.len(),
            length_mm: rs.iter().map(|p| p.length()).sum(),
            refinement,
        };
        raster_passes = rs;
    } else {
        report.warnings.push(format!(
            "no surface shallower than {theta}°: the waterline cuts it all"
        ));
    }

    // Each part linked on its own, so the program says where each begins.
    let mut section = crate::toolpath::Section::new("steep_shallow");
    section.moves.push(Move::Comment(format!(
        "steep/shallow at {theta}°: {} waterline levels, {} raster lines, overlap {overlap:.3} mm",
        out.steep.levels, out.shallow.lines
    )));
    for (what, part) in [
        (STEEP_COMMENT, &wl_passes),
        (SHALLOW_COMMENT, &raster_passes),
    ] {
        if part.is_empty() {
            continue;
        }
        let linked = link(
            ctx,
            &sampler,
            part,
            2.0 * r,
            ctx.tolerances.arc_fit,
            &mut report,
        );
        section.moves.push(Move::Comment(what.into()));
        section.moves.extend(linked.moves);
    }
    if wl_passes.is_empty() && raster_passes.is_empty() {
        report
            .warnings
            .push("no pass lies inside the bounds".into());
    }
    report.steep_shallow = Some(out);
    Ok(OperationOutput { section, report })
}
