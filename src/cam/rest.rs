//! Rest machining: cut only where the stock the operations before left is still thicker
//! than a threshold.
//!
//! An operation with `rest = "previous"` is handed the dexel stock of the job's
//! simulation of every enabled operation before it ([`crate::job::Job`] runs the one
//! simulator, `crate::sim::Simulation`). Per level the strategy asks a [`RestFinder`]
//! which part of the area it would clear still holds material:
//!
//! - a cell is *rest* at a level when the material of its column between the level and the
//!   level above is thicker than `rest_threshold`, and its centre lies inside the area the
//!   new tool can touch at that level (the tool-centre domain grown by the tool radius)
//!   shrunk by the threshold — so material thinner than the threshold is left, across as
//!   well as down;
//! - material in the area that the new tool cannot touch either (corners tighter than its
//!   radius) is *unreachable*, and said in the report's `uncut`;
//! - the level's area to clear is the given area cut down to within `2 (R + s) + cell` of
//!   the rest cells (R the tool radius, s the radial stock to leave): every disc of radius
//!   R + s inside the area that covers a rest point lies within that distance of it, so
//!   clearing the smaller area reaches every rest cell the whole area would.
//!
//! Job keys (on `pocket` and `zlevel`, and `pencil`): `rest` (`"none"` default, or
//! `"previous"`), `rest_threshold` (mm, default [`DEFAULT_THRESHOLD`]),
//! `rest_resolution` (mm, the cell size of the simulation; default the smaller of 0.25
//! and a quarter of the tool radius).
//!
//! The operation's report carries a [`RestReport`]: the rest material's footprint area
//! and volume, and where it lies (connected patches with bounds and Z range).

use crate::error::{Error, Result};
use crate::geom::region::boolean::union_polylines;
use crate::geom::region::Region;
use crate::geom::{Aabb2, DVec2};
use crate::sim::DexelStock;
use serde::{Deserialize, Serialize};

/// Rest material thinner than this (mm) is left when `rest_threshold` is not given.
pub const DEFAULT_THRESHOLD: f64 = 0.05;

/// Most patches listed in a report (the largest by volume).
pub const MAX_PATCHES: usize = 20;

/// Where an operation's stock comes from.
#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RestSource {
    /// The whole stock: the operation cuts everything it would cut.
    #[default]
    None,
    /// The stock as the enabled operations before this one left it.
    Previous,
}

/// The rest keys an operation's parameters carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestKeys {
    pub source: RestSource,
    pub threshold: f64,
}

impl RestKeys {
    /// Checks the keys as a strategy read them; `stock` is what the job handed it.
    pub fn check(
        source: RestSource,
        threshold: Option<f64>,
        resolution: Option<f64>,
        stock: Option<&DexelStock>,
    ) -> Result<RestKeys> {
        let threshold = threshold.unwrap_or(DEFAULT_THRESHOLD);
        if !(threshold.is_finite() && threshold > 0.0) {
            return Err(Error::invalid(format!(
                "`rest_threshold` must be a positive number of mm, not {threshold}"
            )));
        }
        if let Some(r) = resolution.filter(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(Error::invalid(format!(
                "`rest_resolution` must be a positive number of mm, not {r}"
            )));
        }
        if source == RestSource::Previous && stock.is_none() {
            return Err(Error::invalid(
                "rest = \"previous\" needs the stock the operations before left",
            )
            .hint(
                "run the operation as part of a job: the job simulates the operations before it",
            ));
        }
        Ok(RestKeys { source, threshold })
    }
}

/// True when an operation's keys ask for the stock the operations before it left.
pub fn wants_previous(params: &toml::Table) -> bool {
    params.get("rest").and_then(|v| v.as_str()) == Some("previous")
}

/// The simulation cell size for an operation's rest stock: its `rest_resolution`, else
/// the smaller of 0.25 mm and a quarter of the tool radius.
pub fn resolution(params: &toml::Table, tool_radius: f64) -> f64 {
    params
        .get("rest_resolution")
        .and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)))
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or((0.25f64).min(0.25 * tool_radius))
}

/// Material in `[lo, hi]` of a column's spans (mm).
fn band(spans: &[crate::sim::dexel::Span], lo: f64, hi: f64) -> f64 {
    spans
        .iter()
        .map(|s| (hi.min(s.hi as f64) - lo.max(s.lo as f64)).max(0.0))
        .sum()
}

/// The cells of `grid` whose centres lie inside `region` (even-odd along each row of
/// centres), row by row.
pub fn mask(region: &Region, grid: &crate::sim::Grid, tolerance: f64) -> Vec<bool> {
    if region.is_empty() {
        return vec![false; grid.cells()];
    }
    let polys = region.to_polylines(tolerance);
    let h = grid.resolution;
    let centre = grid.origin + DVec2::splat(0.5 * h);
    crate::geom::scanline::nodes_inside(&polys, centre, h, grid.nx, grid.ny)
}

/// The union of the flagged cells' squares, one rectangle per run of a row.
pub fn cells_region(flags: &[bool], grid: &crate::sim::Grid) -> Region {
    let h = grid.resolution;
    let mut rects = Vec::new();
    for j in 0..grid.ny {
        let row = &flags[j * grid.nx..(j + 1) * grid.nx];
        let mut i = 0;
        while i < grid.nx {
            if !row[i] {
                i += 1;
                continue;
            }
            let i0 = i;
            while i < grid.nx && row[i] {
                i += 1;
            }
            let (x0, x1) = (grid.origin.x + i0 as f64 * h, grid.origin.x + i as f64 * h);
            let (y0, y1) = (
                grid.origin.y + j as f64 * h,
                grid.origin.y + (j + 1) as f64 * h,
            );
            rects.push(vec![
                DVec2::new(x0, y0),
                DVec2::new(x1, y0),
                DVec2::new(x1, y1),
                DVec2::new(x0, y1),
            ]);
        }
    }
    union_polylines(&rects)
}

/// One connected patch of rest material.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RestPatch {
    /// [xmin, ymin, xmax, ymax] of its cells (mm).
    pub bounds: [f64; 4],
    /// Lowest and highest level it was found at.
    pub z_range: [f64; 2],
    pub area_mm2: f64,
    pub volume_mm3: f64,
}

/// What a rest operation found in the stock the operations before it left.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RestReport {
    pub threshold_mm: f64,
    /// Cell size of the simulation the stock came from.
    pub resolution_mm: f64,
    /// Footprint of the rest material the operation cuts (mm²).
    pub area_mm2: f64,
    /// Its volume, level band by level band (mm³).
    pub volume_mm3: f64,
    /// Footprint of rest material the tool cannot reach (mm²).
    pub unreachable_area_mm2: f64,
    pub unreachable_volume_mm3: f64,
    /// Levels at which rest material was found, of those looked at.
    pub levels_with_rest: usize,
    pub levels: usize,
    /// Where it lies: the largest patches by volume (at most [`MAX_PATCHES`]).
    pub patches: Vec<RestPatch>,
    /// How many patches there are in all.
    pub patch_count: usize,
}

impl RestReport {
    /// One line for people.
    pub fn describe(&self) -> String {
        let levels = if self.levels > 0 {
            format!(" at {} of {} levels", self.levels_with_rest, self.levels)
        } else {
            String::new()
        };
        format!(
            "rest material {:.2} mm³ over {:.2} mm² in {} patch(es){levels} (threshold {} mm, cells {} mm); unreachable {:.2} mm³ over {:.2} mm²",
            self.volume_mm3,
            self.area_mm2,
            self.patch_count,
            self.threshold_mm,
            self.resolution_mm,
            self.unreachable_volume_mm3,
            self.unreachable_area_mm2
        )
    }
}

/// Finds the rest material level by level and gathers the report.
pub struct RestFinder<'a> {
    stock: &'a DexelStock,
    threshold: f64,
    tool_radius: f64,
    stock_to_leave: f64,
    tolerance: f64,
    /// Per cell: rest volume found, and the lowest and highest level.
    volume: Vec<f64>,
    z_lo: Vec<f64>,
    z_hi: Vec<f64>,
    unreachable: Vec<f64>,
    levels: usize,
    levels_with_rest: usize,
}

impl<'a> RestFinder<'a> {
    /// A finder on `stock` for a tool of radius `tool_radius` leaving `stock_to_leave`
    /// on walls.
    pub fn new(
        stock: &'a DexelStock,
        keys: RestKeys,
        tool_radius: f64,
        stock_to_leave: f64,
        tolerance: f64,
    ) -> Self {
        let n = stock.grid.cells();
        RestFinder {
            stock,
            threshold: keys.threshold,
            tool_radius,
            stock_to_leave,
            tolerance,
            volume: vec![0.0; n],
            z_lo: vec![f64::INFINITY; n],
            z_hi: vec![f64::NEG_INFINITY; n],
            unreachable: vec![0.0; n],
            levels: 0,
            levels_with_rest: 0,
        }
    }

    /// The part of `region` still to clear at level `z`, the material from `level_top`
    /// down: empty when no rest material is there. The tool's centre domain is `region`
    /// shrunk by the tool radius plus the stock to leave, as [`super::pocket::clear_level`]
    /// makes it.
    pub fn restrict(&mut self, region: &Region, z: f64, level_top: f64) -> Region {
        self.levels += 1;
        if region.is_empty() {
            return Region::new();
        }
        let g = self.stock.grid;
        let (r, s) = (self.tool_radius, self.stock_to_leave);
        let domain = region.offset(-(r + s));
        // What the tool touches, shrunk by the threshold; and all it is meant to clear.
        let touched = if domain.is_empty() {
            Region::new()
        } else {
            domain.offset(r - self.threshold)
        };
        let target = mask(&touched, &g, self.tolerance);
        let inside = mask(&region.offset(-(s + self.threshold)), &g, self.tolerance);
        let a = g.cell_area();
        let mut flags = vec![false; g.cells()];
        let mut any = false;
        for j in 0..g.ny {
            for i in 0..g.nx {
                let c = j * g.nx + i;
                if !inside[c] {
                    continue;
                }
                let t = band(self.stock.spans(i, j), z, level_top);
                if t <= self.threshold {
                    continue;
                }
                if target[c] {
                    flags[c] = true;
                    any = true;
                    self.volume[c] += t * a;
                    self.z_lo[c] = self.z_lo[c].min(z);
                    self.z_hi[c] = self.z_hi[c].max(z);
                } else {
                    self.unreachable[c] += t * a;
                }
            }
        }
        if !any {
            return Region::new();
        }
        self.levels_with_rest += 1;
        let grow = 2.0 * (r + s) + g.resolution;
        let near = cells_region(&flags, &g).offset(grow);
        region.intersection(&near)
    }

    /// The report of everything found.
    pub fn finish(self) -> RestReport {
        let g = self.stock.grid;
        let a = g.cell_area();
        let found: Vec<bool> = self.volume.iter().map(|&v| v > 0.0).collect();
        let mut report = RestReport {
            threshold_mm: self.threshold,
            resolution_mm: g.resolution,
            area_mm2: found.iter().filter(|&&f| f).count() as f64 * a,
            volume_mm3: self.volume.iter().sum(),
            unreachable_area_mm2: self.unreachable.iter().filter(|&&v| v > 0.0).count() as f64 * a,
            unreachable_volume_mm3: self.unreachable.iter().sum(),
            levels_with_rest: self.levels_with_rest,
            levels: self.levels,
            ..Default::default()
        };
        // Connected patches (8-neighbour flood fill).
        let mut seen = vec![false; g.cells()];
        let mut patches = Vec::new();
        let mut stack = Vec::new();
        for start in 0..g.cells() {
            if !found[start] || seen[start] {
                continue;
            }
            seen[start] = true;
            stack.push(start);
            let mut b = Aabb2::EMPTY;
            let (mut zl, mut zh, mut area, mut vol) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0);
            while let Some(c) = stack.pop() {
                let (i, j) = (c % g.nx, c / g.nx);
                let lo = g.origin + DVec2::new(i as f64, j as f64) * g.resolution;
                b.grow(lo);
                b.grow(lo + DVec2::splat(g.resolution));
                zl = zl.min(self.z_lo[c]);
                zh = zh.max(self.z_hi[c]);
                area += a;
                vol += self.volume[c];
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        let (ni, nj) = (i as i64 + di, j as i64 + dj);
                        if ni < 0 || nj < 0 || ni >= g.nx as i64 || nj >= g.ny as i64 {
                            continue;
                        }
                        let n = nj as usize * g.nx + ni as usize;
                        if found[n] && !seen[n] {
                            seen[n] = true;
                            stack.push(n);
                        }
                    }
                }
            }
            patches.push(RestPatch {
                bounds: [b.min.x, b.min.y, b.max.x, b.max.y],
                z_range: [zl, zh],
                area_mm2: area,
                volume_mm3: vol,
            });
        }
        patches.sort_by(|p, q| q.volume_mm3.total_cmp(&p.volume_mm3));
        report.patch_count = patches.len();
        patches.truncate(MAX_PATCHES);
        report.patches = patches;
        report
    }
}

/// Puts what `finder` found into `report`: the [`RestReport`], and the unreachable rest
/// material among what was not cut.
pub fn conclude(finder: RestFinder, report: &mut super::OperationReport) {
    let diameter = 2.0 * finder.tool_radius;
    let found = finder.finish();
    if found.unreachable_area_mm2 > 0.0 {
        report.uncut.push(format!(
            "{:.2} mm³ of rest material over {:.2} mm² is in corners or gaps the D{} tool cannot reach",
            found.unreachable_volume_mm3,
            found.unreachable_area_mm2,
            diameter
        ));
    }
    report.rest = Some(found);
}
