//! Adaptive clearing: clear a region level by level with a radial engagement that stays
//! at or below a limit everywhere but on the stated helix entries.
//!
//! Job parameters (`kind = "adaptive"`):
//! - `region` (table, see [`crate::cam::area`]): the area to clear; required.
//! - `depth` (mm below `top`) or `bottom` (absolute Z): the floor; required.
//! - `top` (absolute Z): where cutting starts; default the stock top.
//! - `stepdown` (mm): default the tool's.
//! - `max_engagement_deg` or `stepover` (one of them): the engagement limit θ, or the
//!   step-over s of a straight cut that has it: s = R (1 − cos θ) for tool radius R
//!   (60° at R = 3 is s = 1.5 mm; 10 % of a 6 mm tool, s = 0.6 mm, is θ = 36.87°).
//!   Default: the tool's step-over, at most R.
//! - `climb` (bool): climb milling (default true): material on the cutter's right.
//! - `stock_to_leave`, `axial_stock_to_leave` (mm): default 0.
//! - `ramp_angle` (degrees): helix angle of the entry; default 3.
//! - `helix_radius` (mm): largest helix radius; default 0.8 × R, smaller where it does not
//!   fit (down to 0.25 × R).
//!
//! **How.** The tool-centre domain D (the face shrunk by R + stock to leave, its convex
//! corners rounded by [`CORNER_ROUND`] R: at a sharp corner the cutter's circle would run
//! along the corner's own fillet over 90°) is cleared by the engagement-controlled
//! stepper of [`planner`]: the tool advances in steps of R/8, each heading chosen by
//! bisection on the turn so that the front half of the cutter's circle meets at most the
//! limit (less [`PLAN_MARGIN_DEG`]) of material, the measure of the simulator's
//! certificate ([`crate::sim::engagement`]), against a grid model of the material cut so
//! far. The path follows the cleared boundary, hugs the walls where the material pushes
//! it there (so the walls are finished by the same controlled steps), and links at feed
//! to the nearest material left when its own measure allows, else the linker lifts. The
//! 2D plan is cut at every step-down level; each level starts with the helix (the entry
//! the limit does not cover).
//!
//! **Met, and not yet.** The certificate holds on square pockets: `tests/adaptive.rs`
//! simulates the result and finds every move outside the helices at or below the limit
//! within 2° (60.00° for 60°, 37.14° for 36.87°). Round islands the stock is cut to the
//! part (no gouge; left only the square corners, and in a neck narrower than the opening
//! the cusps its fillets leave), and the walls are finished by the wall runs of each
//! face ([`planner`]). A region running past the stock is entered from its open sides,
//! in air (no helix). Beside islands 9 mm apart the simulator reads up to 62.9° for
//! 60° (74.3° before the planner asked the poses along a step where the engagement can
//! peak between its ends), and 62.9° past the open sides: where the passes circle a
//! convex core the material falls away from a straight step, so its first stretch meets
//! 1–3° more than its end, which the planner holds. Planning the 200 × 150 bench pocket
//! takes about 1.9 s, within the 2 s.
//!
//! **Narrow slots.** The corner rounding also takes out whole the strip of any slot or
//! neck narrower than 1.5 times the tool's diameter: a straight step into a slot that
//! narrow meets far more than any useful limit, and the stepper has no room to turn in
//! it. A straight, arc-shaped, bent (L, S) or curved (a cam track) such strip is cut by
//! [`trochoid`] loops as wide as the strip along its middle line, from its mouth on the
//! domain (or from a helix at one end where it has none), each a little further in (a
//! 7 mm slot for a 6 mm tool at 60°: 0.22 mm a loop; the simulator reads 61.9° at
//! 0.05 mm, but 71° at 0.25 mm, where the loops' crescents are thinner than a cell).
//! Strips that branch are named in the report.
//!
//! What cannot be cut is said in the report: areas narrower than the tool, slots and
//! necks narrower than 1.5 times its diameter that branch (or narrow somewhere), parts
//! no helix fits in, material that no step reaches within the limit, a floor below the
//! stock bottom.

mod frontier;
mod planner;
mod trochoid;

use super::area::{fit_arcs, AreaSpec};
use super::linking::{levels, Cleared, Entry, LinkParams, Linker, Pass};
use super::schema::MIN_ENGAGEMENT_DEG;
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::arcfit::{fit_path, ArcFitOptions};
use crate::geom::region::{Contour, Region, Segment};
use crate::geom::{Aabb2, DVec2, DVec3};
use crate::toolpath::{ArcDir, Section};
use planner::{Piece, Planned, Planner, Settings};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AdaptiveParams {
    region: Option<AreaSpec>,
    depth: Option<f64>,
    bottom: Option<f64>,
    top: Option<f64>,
    stepdown: Option<f64>,
    stepover: Option<f64>,
    max_engagement_deg: Option<f64>,
    #[serde(default = "yes")]
    climb: bool,
    #[serde(default)]
    stock_to_leave: f64,
    #[serde(default)]
    axial_stock_to_leave: f64,
    #[serde(default = "three")]
    ramp_angle: f64,
    helix_radius: Option<f64>,
}

fn yes() -> bool {
    true
}
fn three() -> f64 {
    3.0
}

/// Degrees the steps are planned below the limit (the simulator's stock and circle are
/// sampled on its grid; the planner's are not).
pub const PLAN_MARGIN_DEG: f64 = 1.0;

/// Radius of the rounding of the tool-centre domain's convex corners, in tool radii.
/// A centre reaching a sharp corner has the corner's own fillet on its circle over the
/// corner's whole angle; on a rounding of radius ρ a sliver t left on the wall meets
/// about acos(1 − t (ρ + R) / (ρ R)), so the corners are cleared within the limit
/// (0.25 R left slivers of 0.2 mm beside the corners of a 20 mm square, 0.5 R 0.1 mm).
/// The corners keep a fillet of (1 + `CORNER_ROUND`) R; the report says so.
pub const CORNER_ROUND: f64 = 0.5;

/// The engagement angle (degrees) of a straight cut at step-over `s` with tool radius `r`.
pub fn engagement_of_stepover(s: f64, r: f64) -> f64 {
    (1.0 - s / r).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The step-over of a straight cut at engagement `deg` with tool radius `r`.
pub fn stepover_of_engagement(deg: f64, r: f64) -> f64 {
    r * (1.0 - deg.to_radians().cos())
}

/// The `adaptive` strategy.
pub fn adaptive(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: AdaptiveParams = params(table)?;
    let r = ctx.tool.cutter.radius();
    let mut report = OperationReport::default();
    let top = p.top.unwrap_or(ctx.stock.top());
    let floor = match (p.depth, p.bottom) {
        (Some(d), None) if d > 0.0 => top - d,
        (None, Some(b)) if b < top => b,
        (Some(_), Some(_)) => return Err(Error::invalid("give `depth` or `bottom`, not both")),
        (None, None) => {
            return Err(
                Error::invalid("adaptive clearing needs `depth` or `bottom`")
                    .hint("depth = 10.0 clears 10 mm below the stock top"),
            )
        }
        _ => return Err(Error::invalid("the bottom must be below the top")),
    };
    let theta_deg = engagement_limit(
        p.max_engagement_deg,
        p.stepover,
        r,
        ctx.tool.cutting.stepover,
    )?;
    let stepdown = p.stepdown.unwrap_or(ctx.tool.cutting.stepdown);
    super::require_positive(&[("stepdown", stepdown), ("ramp_angle", p.ramp_angle)])?;
    if p.ramp_angle >= 45.0 {
        return Err(Error::invalid("`ramp_angle` must be below 45 degrees"));
    }
    if let Some(h) = p.helix_radius.filter(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(Error::invalid(format!(
            "`helix_radius` must be positive, not {h}"
        )));
    }
    if !(p.stock_to_leave >= 0.0 && p.axial_stock_to_leave >= 0.0) {
        return Err(Error::invalid("stock to leave must not be negative"));
    }
    let Some(spec) = &p.region else {
        return Err(Error::invalid("adaptive clearing needs a `region`")
            .hint("region = { rectangle = [x0, y0, x1, y1] }"));
    };
    let region = fit_arcs(
        &spec.to_region(&mut report.warnings)?,
        ctx.tolerances.arc_fit,
    );
    let mut bottom = floor + p.axial_stock_to_leave;
    if bottom < ctx.stock.bottom() - 1e-9 {
        report.uncut.push(format!(
            "the floor Z {bottom:.3} is below the stock bottom Z {:.3}; cut to the stock bottom only",
            ctx.stock.bottom()
        ));
        bottom = ctx.stock.bottom();
    }
    let settings = settings(theta_deg, r, p.helix_radius, p.climb, &mut report);
    let faces = plan_region(ctx, &region, &settings, p.stock_to_leave, true, &mut report)?;
    let mut link = Linker::new(link_params(ctx));
    let mut level_top = top;
    for z in levels(top, bottom, stepdown) {
        ctx.progress.check()?;
        // Every level cuts the same plan, so it is its own level above.
        emit(&faces, &faces, z, level_top, top, p.ramp_angle, &mut link);
        level_top = z;
    }
    dedup(&mut report.uncut);
    let mut section = Section::new("adaptive");
    section.moves = link.finish(&mut report);
    section.engagement_limit_deg = Some(theta_deg);
    Ok(OperationOutput { section, report })
}

/// The linker's settings for adaptive passes: they stay down over longer links (the
/// planner joined what it could reach within the limit).
pub(super) fn link_params(ctx: &CamContext) -> LinkParams {
    let mut params = LinkParams::from_context(ctx);
    params.max_stay_down = 40.0 * ctx.tool.cutter.radius();
    params
}

/// The engagement limit θ (degrees) from the keys `max_engagement_deg` or `stepover`
/// (one of them), else from the tool's step-over `tool_stepover` (at most R).
pub(super) fn engagement_limit(
    max_engagement_deg: Option<f64>,
    stepover: Option<f64>,
    r: f64,
    tool_stepover: f64,
) -> Result<f64> {
    match (max_engagement_deg, stepover) {
        (Some(_), Some(_)) => Err(Error::invalid(
            "give `max_engagement_deg` or `stepover`, not both",
        )),
        (Some(a), None) if (MIN_ENGAGEMENT_DEG..180.0).contains(&a) => Ok(a),
        (Some(a), None) => Err(Error::invalid(format!(
            "`max_engagement_deg` must be at least {MIN_ENGAGEMENT_DEG} and below 180, not {a}"
        ))),
        (None, Some(s)) if s.is_finite() && s > 0.0 && s < 2.0 * r => {
            Ok(engagement_of_stepover(s, r).max(MIN_ENGAGEMENT_DEG))
        }
        (None, Some(s)) => Err(Error::invalid(format!(
            "`stepover` must be positive and below the tool diameter {}, not {s}",
            2.0 * r
        ))),
        (None, None) => Ok(engagement_of_stepover(tool_stepover.min(r), r)),
    }
}

/// The planner's settings for the limit `theta_deg` (planned [`PLAN_MARGIN_DEG`] below
/// it); the report says the limit.
pub(super) fn settings(
    theta_deg: f64,
    r: f64,
    helix_radius: Option<f64>,
    climb: bool,
    report: &mut OperationReport,
) -> Settings {
    report.warnings.push(format!(
        "engagement limit {theta_deg:.2}° (straight-cut step-over {:.3} mm); the helix entries are exempt",
        stepover_of_engagement(theta_deg, r)
    ));
    Settings {
        r,
        target_deg: (theta_deg - PLAN_MARGIN_DEG).max(0.5 * theta_deg),
        helix_radius: helix_radius.unwrap_or(0.8 * r),
        climb,
    }
}

/// The adaptive plan of every face of `region` (the area the tool may cut, tool
/// included), once for every level it is cut at. Where the region runs past the stock
/// by more than the tool's diameter, the passes start there in air (open sides).
/// `report_narrow`: say which areas are narrower than the tool.
pub(super) fn plan_region(
    ctx: &CamContext,
    region: &Region,
    settings: &Settings,
    stock_to_leave: f64,
    report_narrow: bool,
    report: &mut OperationReport,
) -> Result<Vec<FacePlan>> {
    let sb = ctx.stock.bounds();
    let stock = Aabb2::new(sb.min.truncate(), sb.max.truncate());
    let mut faces = Vec::new();
    for face in region.faces() {
        ctx.progress.check()?;
        let face = face.to_region();
        if let Some(f) = plan_face(
            &face,
            settings,
            stock_to_leave,
            stock,
            ctx.tolerances.arc_fit,
            report_narrow,
            report,
        ) {
            faces.push(f);
        }
    }
    Ok(faces)
}

/// Cuts the planned `faces` at level `z` below `top`: helices at `ramp_angle`.
///
/// `above`: the plans cut at the level above (at the first level, where `top` is
/// `stock_top`, any). A helix bores from `top` where they swept all the cutter covers on
/// its way down (the disc of the helix radius and R), else from `stock_top`: material the
/// level above left (an area it could not reach) is still there.
pub(super) fn emit(
    faces: &[FacePlan],
    above: &[FacePlan],
    z: f64,
    top: f64,
    stock_top: f64,
    ramp_angle: f64,
    link: &mut Linker,
) {
    let r = faces.first().map_or(0.0, |f| f.r);
    let entry_top = |c: DVec2, radius: f64| -> f64 {
        let swept = |p: DVec2| {
            above
                .iter()
                .any(|f| f.swept.as_ref().is_some_and(|s| s.cleared(p)))
        };
        // Rings a quarter of R apart, points on each about as far apart.
        let reach = radius + r;
        let rings = (reach / (0.25 * r)).ceil() as usize;
        let disc = (0..=rings).flat_map(|i| {
            let rho = reach * i as f64 / rings as f64;
            let n = ((std::f64::consts::TAU * rho / (0.25 * r)).ceil() as usize).max(1);
            (0..n).map(move |j| {
                c + rho * DVec2::from_angle(std::f64::consts::TAU * j as f64 / n as f64)
            })
        });
        if above.is_empty() || disc.into_iter().all(swept) {
            top
        } else {
            stock_top.max(top)
        }
    };
    for f in faces {
        f.emit(z, top, ramp_angle, &entry_top, link);
    }
}

fn dedup(v: &mut Vec<String>) {
    let mut seen = std::collections::HashSet::new();
    v.retain(|s| seen.insert(s.clone()));
}

/// One planned cut of a face, in XY (Z 0).
enum Step {
    /// Bore a helix about `center` to the start of the next pass.
    Helix { center: DVec2 },
    /// A pass entered straight down inside cleared material.
    Cut(Pass),
}

/// The passes of one face, planned once for every level.
pub(super) struct FacePlan {
    /// The tool-centre domain's loops with their boxes: links lifted above the floor
    /// stay over it.
    domain: Vec<(Aabb2, Contour)>,
    /// Where the path swept the cutter (none for a face cut by slot loops alone).
    swept: Option<planner::Swept>,
    r: f64,
    steps: Vec<Step>,
}

impl FacePlan {
    fn emit(
        &self,
        z: f64,
        top: f64,
        ramp_angle: f64,
        entry_top: &dyn Fn(DVec2, f64) -> f64,
        link: &mut Linker,
    ) {
        let ok = LevelLinks {
            domain: &self.domain,
            z,
            step: 0.25 * self.r,
        };
        let mut helix = None;
        for step in &self.steps {
            match step {
                Step::Helix { center } => helix = Some(*center),
                Step::Cut(pass) => {
                    let (entry, from) = match helix.take() {
                        Some(center) => (
                            Entry::Helix {
                                center,
                                angle: ramp_angle,
                            },
                            entry_top(center, pass.start.truncate().distance(center)),
                        ),
                        // Inside what this level's path has cut (or in air beside the
                        // stock): the column above was swept with it.
                        None => (Entry::Clear, top),
                    };
                    link.cut(&pass.at_z(z), entry, from, &ok);
                }
            }
        }
    }
}

/// The linker's links at the cutting level are left to the planner (it joins the passes
/// it can reach at feed within the limit), so there the linker lifts; above the level
/// a link stays over the tool-centre domain.
struct LevelLinks<'a> {
    domain: &'a [(Aabb2, Contour)],
    z: f64,
    step: f64,
}

impl LevelLinks<'_> {
    /// `Region::contains` with the loops' boxes computed once.
    fn contains(&self, p: DVec2) -> bool {
        self.domain
            .iter()
            .filter(|(b, _)| p.x >= b.min.x && p.x <= b.max.x && p.y >= b.min.y && p.y <= b.max.y)
            .map(|(_, c)| c.winding_number(p))
            .sum::<i32>()
            > 0
    }
}

impl Cleared for LevelLinks<'_> {
    fn link_ok(&self, a: DVec3, b: DVec3) -> bool {
        if a.z.min(b.z) <= self.z + 1e-6 {
            return false;
        }
        let (a, b) = (a.truncate(), b.truncate());
        let n = (a.distance(b) / self.step).ceil().max(1.0) as usize;
        (0..=n).all(|i| self.contains(a.lerp(b, i as f64 / n as f64)))
    }
}

/// Plans the passes of one face (outer loop with its islands).
fn plan_face(
    face: &Region,
    s: &Settings,
    stock_to_leave: f64,
    stock: Aabb2,
    arc_fit: f64,
    report_narrow: bool,
    report: &mut OperationReport,
) -> Option<FacePlan> {
    let r = s.r;
    let sharp = face.offset(-(r + stock_to_leave));
    let at = {
        let b = face.bounds();
        0.5 * (b.min + b.max)
    };
    let round = CORNER_ROUND * r;
    let domain = sharp.offset(-round).offset(round);
    if domain.is_empty() {
        // A face that is all narrow slot: loops entered by a helix, if it is straight, an
        // arc or bent. (Rest machining says in one line what its tool cannot reach.)
        let (steps, reached) = slot_steps(&sharp, &domain, s);
        if report_narrow {
            if steps.is_empty() {
                report.uncut.push(format!(
                    "the area near ({:.3}, {:.3}) ({:.1} mm²) is too small for the D{} tool",
                    at.x,
                    at.y,
                    face.area(),
                    2.0 * r
                ));
            } else {
                report_rounded_away(&sharp, &reached, r, report);
            }
        }
        return (!steps.is_empty()).then(|| FacePlan {
            domain: Vec::new(),
            r,
            steps,
            swept: None,
        });
    }
    if report_narrow {
        super::pocket::report_leftovers(face, &sharp, r, stock_to_leave, report);
    }
    if sharp.area() - domain.area() > 1e-6 * sharp.area().max(1.0) {
        report.warnings.push(format!(
            "sharp inside corners keep a fillet of radius {:.3} mm (the tool radius and {:.3} mm): \
             a cutter reaching the corner itself would meet the corner's whole angle",
            (1.0 + CORNER_ROUND) * r,
            round
        ));
    }
    let Some(planner) = Planner::new(*s, &domain, stock) else {
        report.uncut.push(format!(
            "the area near ({:.3}, {:.3}) is too large to plan at this tool size",
            at.x, at.y
        ));
        return None;
    };
    let (planned, mut steps) = plan_and_fit(planner, arc_fit);
    report.uncut.extend(planned.uncut);
    let (loops, reached) = slot_steps(&sharp, &domain, s);
    steps.extend(loops);
    if report_narrow {
        report_rounded_away(&sharp, &reached, r, report);
    }
    let swept = Some(planned.swept);
    let domain = domain
        .loops()
        .iter()
        .map(|c| (c.bounds(), c.clone()))
        .collect();
    Some(FacePlan {
        domain,
        r,
        steps,
        swept,
    })
}

/// The straight, arc-shaped and bent slots of `sharp` (the sharp tool-centre domain) that
/// the corner rounding took out of `domain`, cut by loops: from their mouths, or from a
/// helix at one end where no end meets the domain; with the centres the passes then run
/// over (the domain and the slots' strips).
fn slot_steps(sharp: &Region, domain: &Region, s: &Settings) -> (Vec<Step>, Region) {
    let mut steps = Vec::new();
    let mut reached = domain.clone();
    for (slot, strip) in trochoid::slots(sharp, domain, s.r) {
        if let Some((helix, pass)) = trochoid::pass(&slot, s) {
            steps.extend(helix.map(|center| Step::Helix { center }));
            steps.push(Step::Cut(pass));
            reached = reached.union(&strip);
        }
    }
    (steps, reached)
}

/// Says what the tool could reach from the sharp tool-centre domain `sharp` but not from
/// `reached`, the centres the passes run over (the domain, its corners rounded
/// ([`CORNER_ROUND`]), and the slots cut by loops): slots and necks at least the tool's
/// diameter wide but narrower than (2 + 2 [`CORNER_ROUND`]) R that the rounding takes
/// out whole and that branch or narrow, and corners sharper than about
/// 60°. The cusps it leaves between the corner fillets of R and (1 + [`CORNER_ROUND`]) R
/// are not named (the warning about the fillets says so): at a 90° corner their
/// inscribed radius is 0.1 R, at 60° 0.25 R, and what survives shrinking by 0.3 R is an
/// area left uncut.
fn report_rounded_away(sharp: &Region, reached: &Region, r: f64, report: &mut OperationReport) {
    let lost = sharp.offset(r).difference(&reached.offset(r + 1e-3));
    if lost.is_empty() {
        return;
    }
    for area in lost.offset(-0.3 * r).faces() {
        let area = area.to_region();
        let b = area.bounds();
        let at = 0.5 * (b.min + b.max);
        let size = area.offset(0.3 * r + 1e-3).intersection(&lost).area();
        report.uncut.push(format!(
            "a slot, neck or corner narrower than {:.1} mm ({:.1} × the D{} tool) near \
             ({:.3}, {:.3}) stays uncut (about {:.1} mm²): adaptive clearing holds its limit \
             only where the tool has room to turn; clear it with a pocket or a smaller tool",
            2.0 * (1.0 + CORNER_ROUND) * r,
            1.0 + CORNER_ROUND,
            2.0 * r,
            at.x,
            at.y,
            size
        ));
    }
}

/// Plans with `planner`, fitting each finished piece to lines and arcs on the thread
/// pool while planning goes on; the steps come in the pieces' order, whatever the
/// thread count.
fn plan_and_fit(planner: Planner, arc_fit: f64) -> (Planned, Vec<Step>) {
    let done = std::sync::Mutex::new(Vec::new());
    let planned = rayon::scope(|s| {
        planner.plan_with(|k, piece| {
            let done = &done;
            s.spawn(move |_| {
                let step = match piece {
                    Piece::Helix { center, .. } => Some(Step::Helix { center }),
                    Piece::Path(pl) => fitted(&pl, arc_fit).map(Step::Cut),
                };
                done.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((k, step));
            });
        })
    });
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_unstable_by_key(|&(k, _)| k);
    (planned, done.into_iter().filter_map(|(_, s)| s).collect())
}

/// Which nodes of the grid lie in `domain` (scan lines over its flattened loops).
fn rasterise(domain: &Region, origin: DVec2, h: f64, nx: usize, ny: usize) -> Vec<bool> {
    crate::geom::scanline::nodes_inside(&domain.to_polylines(0.05 * h), origin, h, nx, ny)
}

/// Lines and arcs through `pl` within `tol` as a pass at Z 0.
fn fitted(pl: &[DVec2], tol: f64) -> Option<Pass> {
    if pl.len() < 2 {
        return None;
    }
    let segs = fit_path(pl, false, &ArcFitOptions::new(tol));
    let mut pass = Pass::new(pl[0].extend(0.0));
    for s in segs {
        match s {
            Segment::Line { b, .. } => pass.line_to(b.extend(0.0)),
            Segment::Arc { b, center, ccw, .. } => pass.arc_to(
                b.extend(0.0),
                center,
                if ccw { ArcDir::Ccw } else { ArcDir::Cw },
            ),
        }
    }
    (!pass.segs.is_empty()).then_some(pass)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stepover_and_engagement_are_inverse() {
        // 10 % of a 6 mm tool: s = 0.6 at R = 3 is acos(0.8) = 36.87°.
        assert!((engagement_of_stepover(0.6, 3.0) - 36.8699).abs() < 1e-3);
        assert!((stepover_of_engagement(60.0, 3.0) - 1.5).abs() < 1e-12);
        assert!((engagement_of_stepover(3.0, 3.0) - 90.0).abs() < 1e-9);
    }
}
