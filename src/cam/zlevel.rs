//! Z-level roughing of a 3D part: at each step-down, clear the material between the
//! stock outline and the part (offset by the tool radius plus stock to leave) like a
//! pocket, from the top down.
//!
//! Job parameters (`kind = "zlevel"`):
//! - `stepdown`, `stepover` (mm): default the tool's.
//! - `stock_to_leave` (mm, radial) and `axial_stock_to_leave` (mm, on flat areas).
//! - `top`, `bottom` (absolute Z): default the stock top and the model's bottom.
//! - `pattern` (`"contour"` default, `"zigzag"` or `"adaptive"`), `angle`, `climb`,
//!   `entry`, `ramp_angle`, `helix_radius`, `allow_plunge`: as for `pocket`.
//! - `max_engagement_deg` (with `pattern = "adaptive"`, which it implies when `pattern` is
//!   not given): the engagement limit, as for `adaptive`; without it `stepover` gives the
//!   limit (a straight cut's step-over).
//!   Each level is cleared by adaptive clearing ([`super::adaptive`]) entered from the
//!   open sides: the level's area runs past the stock, so the passes start in air beside
//!   it and no helix is needed where the material is reached from outside. Levels with
//!   the same area (above the part) share one plan.
//!
//! The tool never goes inside the part plus stock to leave: at each level the keep-out
//! area is the union of the part's sections at that level, at two heights between it and
//! the level above, and of every level above (so overhangs above are respected). Extra
//! levels are added at the part's flat areas (plus the axial stock) so terraces between
//! step-downs are roughed to their height. The material is the stock's own section at
//! the level (a mesh stock — a casting — is sliced), and the tool centre runs at most a
//! radius + 0.5 mm outside it.

use super::adaptive;
use super::area::slice_options;
use super::linking::{LinkParams, Linker};
use super::pocket::{clear_level, Clearing, EntryKind, Pattern};
use super::rest::{RestFinder, RestKeys, RestSource};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::region::Region;
use crate::geom::slice::SliceIndex;
use crate::geom::Stock;
use crate::toolpath::Section;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ZLevelParams {
    stepdown: Option<f64>,
    stepover: Option<f64>,
    #[serde(default)]
    stock_to_leave: f64,
    #[serde(default)]
    axial_stock_to_leave: f64,
    top: Option<f64>,
    bottom: Option<f64>,
    pattern: Option<LevelPattern>,
    max_engagement_deg: Option<f64>,
    #[serde(default)]
    angle: f64,
    #[serde(default = "yes")]
    climb: bool,
    #[serde(default)]
    entry: EntryKind,
    #[serde(default = "three")]
    ramp_angle: f64,
    helix_radius: Option<f64>,
    allow_plunge: Option<bool>,
    #[serde(default)]
    rest: RestSource,
    rest_threshold: Option<f64>,
    rest_resolution: Option<f64>,
}

/// How each level is cleared.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
enum LevelPattern {
    /// Contour-parallel offsets, as `pocket` cuts them.
    Contour,
    /// Zigzag rows and a finishing contour.
    Zigzag,
    /// Adaptive clearing at a bounded engagement, entered from the open sides.
    Adaptive,
}

fn yes() -> bool {
    true
}
fn three() -> f64 {
    3.0
}

/// The stock's material at height `z` as a region.
fn stock_section(stock: &Stock, z: f64, tol: f64) -> Region {
    match stock {
        Stock::Box(b) => Region::rectangle(b.min.truncate(), b.max.truncate()),
        Stock::Cylinder { center, radius, .. } => Region::circle(*center, *radius),
        Stock::Mesh(m) => SliceIndex::new(m).slice(z, &slice_options(tol)).region,
    }
}

/// The `zlevel` strategy.
pub fn zlevel(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    zlevel_on(ctx, None, table)
}

/// The `zlevel` strategy on the stock `rest` the operations before left (used with
/// `rest = "previous"`: each level clears only where that stock is still thicker than
/// the threshold, see [`super::rest`]).
pub fn zlevel_on(
    ctx: &CamContext,
    rest: Option<&crate::sim::DexelStock>,
    table: &toml::Table,
) -> Result<OperationOutput> {
    let p: ZLevelParams = params(table)?;
    let keys = RestKeys::check(p.rest, p.rest_threshold, p.rest_resolution, rest)?;
    let Some(mesh) = ctx.model else {
        return Err(Error::invalid("z-level roughing needs a model in the job"));
    };
    let r = ctx.tool.cutter.radius();
    let mut report = OperationReport::default();
    let mb = mesh.bounds();
    let top = p.top.unwrap_or(ctx.stock.top());
    let mut bottom = p.bottom.unwrap_or(mb.min.z);
    if bottom < ctx.stock.bottom() - 1e-9 {
        report.uncut.push(format!(
            "the bottom Z {bottom:.3} is below the stock bottom Z {:.3}; roughed to the stock bottom only",
            ctx.stock.bottom()
        ));
        bottom = ctx.stock.bottom();
    }
    if bottom >= top {
        return Err(Error::invalid("the z-level bottom must be below its top"));
    }
    if let Some(h) = p.helix_radius.filter(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(Error::invalid(format!(
            "`helix_radius` must be positive, not {h}"
        )));
    }
    let stepdown = p.stepdown.unwrap_or(ctx.tool.cutting.stepdown);
    let stepover = p.stepover.unwrap_or(ctx.tool.cutting.stepover);
    super::require_positive(&[
        ("stepdown", stepdown),
        ("stepover", stepover),
        ("ramp_angle", p.ramp_angle),
    ])?;
    if p.ramp_angle >= 45.0 {
        return Err(Error::invalid("`ramp_angle` must be below 45 degrees"));
    }
    if p.stock_to_leave.is_nan()
        || p.stock_to_leave < 0.0
        || p.axial_stock_to_leave.is_nan()
        || p.axial_stock_to_leave < 0.0
    {
        return Err(Error::invalid("stock to leave must not be negative"));
    }
    let rep = crate::geom::validate::closure(mesh);
    if !rep.watertight {
        report.warnings.push(format!(
            "the model is not watertight ({} open edges): sections were closed across gaps where possible",
            rep.boundary_edges
        ));
    }
    // `max_engagement_deg` alone asks for adaptive clearing.
    let level_pattern = p.pattern.unwrap_or(match p.max_engagement_deg {
        Some(_) => LevelPattern::Adaptive,
        None => LevelPattern::Contour,
    });
    let adaptive = match level_pattern {
        LevelPattern::Adaptive => {
            let theta = adaptive::engagement_limit(
                p.max_engagement_deg,
                p.stepover,
                r,
                ctx.tool.cutting.stepover,
            )?;
            let settings = adaptive::settings(theta, r, p.helix_radius, p.climb, &mut report);
            Some((theta, settings))
        }
        _ if p.max_engagement_deg.is_some() => {
            return Err(Error::invalid(
                "`max_engagement_deg` is for `pattern = \"adaptive\"`",
            ))
        }
        _ => None,
    };
    let pattern = match level_pattern {
        LevelPattern::Zigzag => Pattern::Zigzag,
        LevelPattern::Contour | LevelPattern::Adaptive => Pattern::Contour,
    };
    let pattern_stepover = match pattern {
        Pattern::Contour => stepover.min(r),
        Pattern::Zigzag => stepover.min(2.0 * r),
    };
    let clearing = Clearing {
        pattern,
        stepover: pattern_stepover,
        angle: p.angle,
        climb: p.climb,
        stock_to_leave: 0.0,
        entry: p.entry,
        ramp_angle: p.ramp_angle,
        helix_radius: p.helix_radius.unwrap_or(0.8 * r),
        allow_plunge: p.allow_plunge.unwrap_or(ctx.tool.cutter.can_plunge()),
        tolerance: ctx.tolerances.chordal,
        report_leftovers: p.rest == RestSource::None,
    };
    // Levels: step-downs plus the part's flat areas.
    let zs = super::area::levels_with_flats(mesh, top, bottom, stepdown, p.axial_stock_to_leave);
    let index = SliceIndex::new(mesh);
    let opts = slice_options(ctx.tolerances.chordal);
    let mut keep_out = Region::new();
    let mut finder = match (keys.source, rest) {
        (RestSource::Previous, Some(stock)) => {
            Some(RestFinder::new(stock, keys, r, 0.0, ctx.tolerances.chordal))
        }
        _ => None,
    };
    // How far the level's area runs past the stock. The tool centre may run up to a
    // radius and a half outside it (beyond the stock to leave), so every bit of stock next
    // to the part is in reach, and where the part meets the stock's edge the strip outside
    // is wider than the tool: a strip exactly as wide as the tool (the stock to leave
    // eating the half millimetre) has a tool-centre domain of no width, whose offsets came
    // out as bogus loops through the part (a 2.26 mm gouge on the terrain example with a
    // 3 mm tool and 0.5 mm to leave). Adaptive clearing needs room beyond that for its
    // tool-centre domain to pass round the part in air (wider than R, which the domain's
    // corner rounding keeps), where its passes start.
    let reach = match adaptive {
        Some(_) => 3.0 * r + p.stock_to_leave + 1.0,
        None => 2.0 * r + p.stock_to_leave + 0.5,
    };
    let mut link = Linker::new(match adaptive {
        Some(_) => adaptive::link_params(ctx),
        None => LinkParams::from_context(ctx),
    });
    // The adaptive plan of the last level's region: levels above the part share it.
    let mut planned: Option<(Region, Vec<adaptive::FacePlan>)> = None;
    let mut level_top = top;
    for &z in &zs {
        ctx.progress.check()?;
        for zz in [
            level_top - (level_top - z) / 3.0,
            level_top - 2.0 * (level_top - z) / 3.0,
            z,
        ] {
            let level = index.slice(zz, &opts);
            super::area::slice_notes(&level, &mut report.warnings);
            if !level.region.is_empty() {
                keep_out = if keep_out.is_empty() {
                    level.region
                } else {
                    keep_out.union(&level.region)
                };
            }
        }
        let material = stock_section(ctx.stock, z, ctx.tolerances.chordal).offset(reach);
        let guard = if p.stock_to_leave > 0.0 && !keep_out.is_empty() {
            keep_out.offset(p.stock_to_leave)
        } else {
            keep_out.clone()
        };
        let region = if guard.is_empty() {
            material
        } else {
            material.difference(&guard)
        };
        let region = match &mut finder {
            Some(f) => f.restrict(&region, z, level_top),
            None => region,
        };
        let region = super::area::fit_arcs(&region, ctx.tolerances.arc_fit);
        match &adaptive {
            Some((_, settings)) => {
                // The level above's plans: a helix bores from its floor only where
                // they swept the helix's circle.
                let (faces, above) = match planned.take() {
                    // The same area as the level above: the same plan, which swept it.
                    Some((same, f)) if same == region => (f, None),
                    other => (
                        adaptive::plan_region(
                            ctx,
                            &region,
                            settings,
                            0.0,
                            clearing.report_leftovers,
                            &mut report,
                        )?,
                        other.map(|(_, f)| f),
                    ),
                };
                // At the first level (nothing above; it bores from the top either way)
                // and under a shared plan, the level's own plan.
                let above = above.as_deref().unwrap_or(&faces);
                adaptive::emit(&faces, above, z, level_top, top, p.ramp_angle, &mut link);
                planned = Some((region, faces));
            }
            None => clear_level(
                ctx,
                &region,
                z,
                level_top,
                &clearing,
                &mut link,
                &mut report,
            ),
        }
        level_top = z;
    }
    if let Some(f) = finder {
        super::rest::conclude(f, &mut report);
    }
    dedup(&mut report.warnings);
    dedup(&mut report.uncut);
    let mut section = Section::new("zlevel");
    section.moves = link.finish(&mut report);
    section.engagement_limit_deg = adaptive.map(|(theta, _)| theta);
    Ok(OperationOutput { section, report })
}

fn dedup(v: &mut Vec<String>) {
    let mut seen = std::collections::HashSet::new();
    v.retain(|s| seen.insert(s.clone()));
}
