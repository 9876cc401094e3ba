//! Pocketing: clear a region level by level with contour-parallel offsets or zigzag rows
//! plus a finishing contour, islands respected, entering by helix or ramp.
//!
//! Job parameters (`kind = "pocket"`):
//! - `region` (table, see [`crate::cam::area`]): the area to clear; or the closed shapes
//!   of the job's drawing on `layer` / of `color`, shapes inside shapes being islands (see
//!   [`crate::cam::area::Selection`]); without either, the pockets of the model at each
//!   level (holes of its section, islands kept).
//! - `depth` (mm below `top`) or `bottom` (absolute Z): the pocket floor; required. With
//!   model pockets, a level is added at every flat area of the model between the
//!   step-downs (a stepped pocket's upper floor, an island's top).
//! - `top` (absolute Z): where cutting starts; default the stock top.
//! - `stepdown`, `stepover` (mm): default the tool's. Contour-parallel rings are never
//!   further apart than the tool radius, zigzag rows never further than its diameter:
//!   that is what leaves no uncut slivers.
//! - `pattern`: `"contour"` (offsets, cut from the inside out; default) or `"zigzag"`.
//! - `angle` (degrees): direction of zigzag rows; default 0 (along X).
//! - `climb` (bool): climb milling (default true) for the contours.
//! - `stock_to_leave` (mm): radial stock left on the walls; default 0.
//! - `axial_stock_to_leave` (mm): stock left on the floor; default 0.
//! - `entry`: `"helix"` (default), `"ramp"` or `"plunge"`.
//! - `ramp_angle` (degrees from horizontal) for helix and ramp: default 3.
//! - `helix_radius` (mm): preferred helix radius; default 0.8 × the tool radius. Smaller
//!   helices down to 0.25 × the tool radius are tried where it does not fit.
//! - `allow_plunge` (bool): allow a straight plunge when neither helix nor ramp fits
//!   (default false, true for tools that cut at the centre: drills, ball mills, V-bits).
//! - `skip_through_holes` (bool): with model pockets, leave holes that go through the
//!   whole part for drilling (default true).
//! - `within` (a region table as `region` is written, or a list of them): with model
//!   pockets, clear only their part inside these areas, so that one pocket of a part, or
//!   one size of hole, gets its own tool.
//!
//! What cannot be cut is said in the report: a tool too large for a pocket, areas
//! narrower than the tool, an entry with no room, a floor below the stock bottom.

use super::area::{fit_arcs, model_pockets, AreaSpec, ColorSpec, OneOrMany, Selection};
use super::linking::{levels, CutMap, Entry, InsideDomain, LinkParams, Linker, Pass};
use super::rest::{RestFinder, RestKeys, RestSource};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::region::{Region, SegmentGrid};
use crate::geom::slice::SliceIndex;
use crate::geom::DVec2;
use crate::toolpath::Section;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PocketParams {
    region: Option<AreaSpec>,
    within: Option<OneOrMany<AreaSpec>>,
    layer: Option<OneOrMany<String>>,
    color: Option<OneOrMany<ColorSpec>>,

    depth: Option<f64>,
    bottom: Option<f64>,
    top: Option<f64>,
    stepdown: Option<f64>,
    stepover: Option<f64>,
    #[serde(default)]
    pattern: Pattern,
    #[serde(default)]
    angle: f64,
    #[serde(default = "yes")]
    climb: bool,
    #[serde(default)]
    stock_to_leave: f64,
    #[serde(default)]
    axial_stock_to_leave: f64,
    #[serde(default)]
    entry: EntryKind,
    #[serde(default = "three")]
    ramp_angle: f64,
    helix_radius: Option<f64>,
    allow_plunge: Option<bool>,
    #[serde(default = "yes")]
    skip_through_holes: bool,
    #[serde(default)]
    rest: RestSource,
    rest_threshold: Option<f64>,
    rest_resolution: Option<f64>,
}

fn yes() -> bool {
    true
}
fn three() -> f64 {
    3.0
}

/// How the region is cleared.
#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// Offsets of the boundary, cut from the inside out.
    #[default]
    Contour,
    /// Parallel rows, then one contour along the boundary.
    Zigzag,
}

/// Preferred entry.
#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum EntryKind {
    #[default]
    Helix,
    Ramp,
    Plunge,
}

/// How to clear one region at one level; shared with z-level roughing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearing {
    pub pattern: Pattern,
    pub stepover: f64,
    /// Zigzag row direction (degrees).
    pub angle: f64,
    pub climb: bool,
    /// Radial stock to leave (mm).
    pub stock_to_leave: f64,
    pub entry: EntryKind,
    pub ramp_angle: f64,
    pub helix_radius: f64,
    pub allow_plunge: bool,
    /// Chordal tolerance for flattening curves.
    pub tolerance: f64,
    /// Say what each area leaves uncut (off for a rest operation: its areas are cut down
    /// to the rest material, and what stays is said by [`super::rest::RestFinder`]).
    pub report_leftovers: bool,
}

/// The `pocket` strategy.
pub fn pocket(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    pocket_on(ctx, None, table)
}

/// The `pocket` strategy on the stock `rest` the operations before left (used with
/// `rest = "previous"`: only the area where that stock is still thicker than the
/// threshold is cleared, see [`super::rest`]).
pub fn pocket_on(
    ctx: &CamContext,
    rest: Option<&crate::sim::DexelStock>,
    table: &toml::Table,
) -> Result<OperationOutput> {
    let p: PocketParams = params(table)?;
    let keys = RestKeys::check(p.rest, p.rest_threshold, p.rest_resolution, rest)?;
    let r = ctx.tool.cutter.radius();
    let mut report = OperationReport::default();
    let top = p.top.unwrap_or(ctx.stock.top());
    let floor = match (p.depth, p.bottom) {
        (Some(d), None) if d > 0.0 => top - d,
        (None, Some(b)) if b < top => b,
        (Some(_), Some(_)) => return Err(Error::invalid("give `depth` or `bottom`, not both")),
        (None, None) => {
            return Err(Error::invalid("a pocket needs `depth` or `bottom`")
                .hint("depth = 10.0 clears 10 mm below the stock top"))
        }
        _ => return Err(Error::invalid("the pocket bottom must be below its top")),
    };
    if let Some(h) = p.helix_radius.filter(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(Error::invalid(format!(
            "`helix_radius` must be positive, not {h}"
        )));
    }
    let stepdown = p.stepdown.unwrap_or(ctx.tool.cutting.stepdown);
    let mut stepover = p.stepover.unwrap_or(ctx.tool.cutting.stepover);
    super::require_positive(&[
        ("stepdown", stepdown),
        ("stepover", stepover),
        ("ramp_angle", p.ramp_angle),
    ])?;
    if p.ramp_angle >= 45.0 {
        return Err(Error::invalid("`ramp_angle` must be below 45 degrees"));
    }
    if !(p.stock_to_leave >= 0.0 && p.axial_stock_to_leave >= 0.0) {
        return Err(Error::invalid("stock to leave must not be negative"));
    }
    match p.pattern {
        Pattern::Contour if stepover > r => {
            report.warnings.push(format!(
                "stepover {stepover} is more than the tool radius {r}: rings are spaced at {r} so no slivers stay between them"
            ));
            stepover = r;
        }
        Pattern::Zigzag if stepover > 2.0 * r => stepover = 2.0 * r,
        _ => {}
    }
    let mut bottom = floor + p.axial_stock_to_leave;
    if bottom < ctx.stock.bottom() - 1e-9 {
        report.uncut.push(format!(
            "the pocket floor Z {bottom:.3} is below the stock bottom Z {:.3}; cut to the stock bottom only",
            ctx.stock.bottom()
        ));
        bottom = ctx.stock.bottom();
    }
    let clearing = Clearing {
        pattern: p.pattern,
        stepover,
        angle: p.angle,
        climb: p.climb,
        stock_to_leave: p.stock_to_leave,
        entry: p.entry,
        ramp_angle: p.ramp_angle,
        helix_radius: p.helix_radius.unwrap_or(0.8 * r),
        allow_plunge: p.allow_plunge.unwrap_or(ctx.tool.cutter.can_plunge()),
        tolerance: ctx.tolerances.chordal,
        report_leftovers: p.rest == RestSource::None,
    };
    let sel = Selection {
        layer: p.layer.clone(),
        color: p.color.clone(),
    };
    if sel.is_set() && p.region.is_some() {
        return Err(Error::invalid(
            "give `region` or a drawing's `layer`/`color`, not both",
        ));
    }
    let given = match &p.region {
        _ if sel.applies(ctx, p.region.is_some()) => Some(sel.region(ctx, &mut report.warnings)?),
        Some(spec) => Some(fit_arcs(
            &spec.to_region(&mut report.warnings)?,
            ctx.tolerances.arc_fit,
        )),
        None => None,
    };
    let within = match (&p.within, &given) {
        (Some(_), Some(_)) => {
            return Err(Error::invalid(
                "`within` limits the model's pockets; with a `region` or a drawing give the area itself",
            ))
        }
        (Some(w), None) => {
            let mut area = Region::new();
            for spec in w.items() {
                area = area.union(&spec.to_region(&mut report.warnings)?);
            }
            Some(area)
        }
        (None, _) => None,
    };
    let index = match (&given, ctx.model) {
        (Some(_), _) => None,
        (None, Some(m)) => {
            let rep = crate::geom::validate::closure(m);
            if !rep.watertight {
                report.warnings.push(format!(
                    "the model is not watertight ({} open edges): its sections may miss pockets",
                    rep.boundary_edges
                ));
            }
            Some(SliceIndex::new(m))
        }
        (None, None) => {
            return Err(
                Error::invalid("a pocket needs a `region` or a model in the job")
                    .hint("region = { rectangle = [x0, y0, x1, y1] }"),
            )
        }
    };
    let mut finder = match (keys.source, rest) {
        (RestSource::Previous, Some(stock)) => Some(RestFinder::new(
            stock,
            keys,
            r,
            p.stock_to_leave,
            ctx.tolerances.chordal,
        )),
        _ => None,
    };
    let mut link = Linker::new(LinkParams::from_context(ctx));
    let mut level_top = top;
    let mut cut_any = false;
    // Model pockets are also cut at each floor, ledge and island top between step-downs.
    let zs = match (&index, ctx.model) {
        (Some(_), Some(m)) => {
            super::area::levels_with_flats(m, top, bottom, stepdown, p.axial_stock_to_leave)
        }
        _ => levels(top, bottom, stepdown),
    };
    for z in zs {
        ctx.progress.check()?;
        let region = match (&given, &index) {
            (Some(g), _) => g.clone(),
            (None, Some(idx)) => {
                let found = model_pockets(
                    idx,
                    z,
                    p.skip_through_holes,
                    ctx.tolerances.chordal,
                    &mut report.warnings,
                );
                let found = match &within {
                    Some(w) if !found.is_empty() => found.intersection(w),
                    _ => found,
                };
                fit_arcs(&found, ctx.tolerances.arc_fit)
            }
            _ => unreachable!("checked above"),
        };
        if !region.is_empty() {
            cut_any = true;
        }
        let region = match &mut finder {
            Some(f) => fit_arcs(&f.restrict(&region, z, level_top), ctx.tolerances.arc_fit),
            None => region,
        };
        clear_level(
            ctx,
            &region,
            z,
            level_top,
            &clearing,
            &mut link,
            &mut report,
        );
        level_top = z;
    }
    if !cut_any {
        report
            .uncut
            .push("no pocket found in the model between the top and the bottom".into());
    }
    if let Some(f) = finder {
        super::rest::conclude(f, &mut report);
    }
    dedup(&mut report.warnings);
    dedup(&mut report.uncut);
    let mut section = Section::new("pocket");
    section.moves = link.finish(&mut report);
    Ok(OperationOutput { section, report })
}

fn dedup(v: &mut Vec<String>) {
    let mut seen = std::collections::HashSet::new();
    v.retain(|s| seen.insert(s.clone()));
}

/// The tool-centre passes that clear one face (outer loop with its islands) of a region:
/// `domain` is where the tool centre may go (the face shrunk by tool radius + stock).
pub fn face_passes(domain: &Region, z: f64, c: &Clearing) -> Vec<Pass> {
    let orient = |pass: Pass| if c.climb { pass } else { pass.reversed() };
    match c.pattern {
        Pattern::Contour => {
            let mut rings: Vec<Region> = vec![domain.clone()];
            loop {
                let next = rings.last().expect("one ring").offset(-c.stepover);
                if next.is_empty() || rings.len() > 100_000 {
                    break;
                }
                rings.push(next);
            }
            // Inside out: the innermost ring first.
            let mut out = Vec::new();
            for ring in rings.iter().rev() {
                for l in ring.loops() {
                    out.push(orient(Pass::from_contour(l, z)));
                }
            }
            out
        }
        Pattern::Zigzag => {
            let mut out = zigzag_rows(domain, z, c.stepover, c.angle, c.tolerance);
            for l in domain.loops() {
                out.push(orient(Pass::from_contour(l, z)));
            }
            out
        }
    }
}

/// Rows at `angle` degrees, `stepover` apart, clipped to `domain`.
fn zigzag_rows(domain: &Region, z: f64, stepover: f64, angle: f64, tol: f64) -> Vec<Pass> {
    let rot = DVec2::from_angle(angle.to_radians());
    let unrot = DVec2::new(rot.x, -rot.y);
    let polys: Vec<Vec<DVec2>> = domain
        .to_polylines(tol)
        .into_iter()
        .map(|pl| pl.into_iter().map(|p| unrot.rotate(p)).collect())
        .collect();
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in polys.iter().flatten() {
        y0 = y0.min(p.y);
        y1 = y1.max(p.y);
    }
    if y1 <= y0 {
        return Vec::new();
    }
    let n = ((y1 - y0) / stepover).ceil().max(1.0) as usize;
    let h = (y1 - y0) / n as f64;
    let mut rows = Vec::new();
    let mut xs = Vec::new();
    for j in 0..n {
        let y = y0 + (j as f64 + 0.5) * h;
        crate::geom::scanline::crossings(&polys, y, &mut xs);
        for pair in xs.chunks_exact(2) {
            if pair[1] - pair[0] > 1e-6 {
                let a = rot.rotate(DVec2::new(pair[0], y)).extend(z);
                let b = rot.rotate(DVec2::new(pair[1], y)).extend(z);
                rows.push(Pass::polyline(&[a, b]));
            }
        }
    }
    rows
}

/// Picks an entry for `pass` inside `domain`: a helix tangent to the pass at one of its
/// vertices (closed passes may be restarted there), else a ramp along it, else a plunge
/// if allowed. `None` when there is no safe way in.
pub fn choose_entry(
    pass: &Pass,
    domain: &Region,
    c: &Clearing,
    tool_radius: f64,
) -> Option<(Pass, Entry)> {
    let min_r = 0.25 * tool_radius;
    let fits = |center: DVec2, rad: f64| {
        (0..24).all(|i| {
            let a = std::f64::consts::TAU * i as f64 / 24.0;
            domain.contains(center + rad * DVec2::from_angle(a))
        })
    };
    if c.entry == EntryKind::Helix {
        let mut candidates: Vec<Pass> = vec![pass.clone()];
        if pass.is_closed() {
            let step = (pass.segs.len() / 32).max(1);
            for s in pass.segs.iter().step_by(step) {
                candidates.push(pass.rotated_to_nearest(s.to().truncate()));
            }
        } else {
            candidates.push(pass.reversed());
        }
        let mut rad = c.helix_radius.max(min_r);
        while rad >= min_r - 1e-12 {
            for cand in &candidates {
                let t = cand.start_tangent();
                for n in [t.perp(), -t.perp()] {
                    let center = cand.start.truncate() + n * rad;
                    if fits(center, rad) {
                        return Some((
                            cand.clone(),
                            Entry::Helix {
                                center,
                                angle: c.ramp_angle,
                            },
                        ));
                    }
                }
            }
            rad *= 0.5;
        }
    }
    if c.entry != EntryKind::Plunge {
        let len = pass.length();
        let enough = if pass.is_closed() {
            std::f64::consts::TAU * min_r
        } else {
            2.0 * tool_radius
        };
        if len >= enough {
            return Some((
                pass.clone(),
                Entry::Ramp {
                    angle: c.ramp_angle,
                    max_length: (8.0 * tool_radius).min(len),
                },
            ));
        }
    }
    if c.allow_plunge || c.entry == EntryKind::Plunge {
        return Some((pass.clone(), Entry::Plunge));
    }
    None
}

/// Clears `region` at height `z` (material from `top` down), appending to `link` and
/// saying in `report` what could not be cut. Shared with z-level roughing.
pub fn clear_level(
    ctx: &CamContext,
    region: &Region,
    z: f64,
    top: f64,
    c: &Clearing,
    link: &mut Linker,
    report: &mut OperationReport,
) {
    let r = ctx.tool.cutter.radius();
    let mut faces = region.faces();
    // Nearest face first from wherever the tool is.
    let mut cur = link.position().map_or(DVec2::ZERO, |p| p.truncate());
    let mut cutmap = CutMap::new(r);
    while !faces.is_empty() {
        let (k, _) = faces
            .iter()
            .enumerate()
            .map(|(k, f)| (k, mid(f.outer.bounds()).distance_squared(cur)))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        let face = faces.swap_remove(k).to_region();
        let domain = face.offset(-(r + c.stock_to_leave));
        let at = mid(face.bounds());
        if domain.is_empty() {
            if !c.report_leftovers {
                // Rest machining says in one line what its tool cannot reach.
                continue;
            }
            report.uncut.push(format!(
                "the pocket near ({:.3}, {:.3}) ({:.1} mm²) is too small for the D{} tool{}",
                at.x,
                at.y,
                face.area(),
                2.0 * r,
                if c.stock_to_leave > 0.0 {
                    " with the stock to leave"
                } else {
                    ""
                }
            ));
            continue;
        }
        if c.report_leftovers {
            report_leftovers(&face, &domain, r, c.stock_to_leave, report);
        }
        // The domain grown by a hair so that passes on its boundary count as inside.
        let guard_domain = domain.offset(1e-3);
        let guard = InsideDomain {
            domain: &guard_domain,
            step: 0.5 * r,
        };
        let passes = kept_off_the_walls(face_passes(&domain, z, c), &face, r, c, report);
        cutmap.clear();
        let mut first = true;
        let mut left: Vec<Pass> = passes;
        let contour = c.pattern == Pattern::Contour;
        while !left.is_empty() {
            // Contour rings keep their inside-out order; zigzag rows go to the nearest end.
            let here = link.position().map_or(left[0].start, |p| p);
            let pick = if contour || first {
                0
            } else {
                nearest(&left, here.truncate())
            };
            let mut pass = left.remove(pick);
            if !contour
                && pass.end().distance_squared(here) < pass.start.distance_squared(here)
                && !pass.is_closed()
            {
                pass = pass.reversed();
            }
            if pass.is_closed() && !first {
                pass = pass.rotated_to_nearest(here.truncate());
            }
            let entry = if first || !cutmap.near(pass.start.truncate(), 0.8 * r) {
                match choose_entry(&pass, &guard_domain, c, r) {
                    Some((p2, e)) => {
                        pass = p2;
                        e
                    }
                    None => {
                        report.uncut.push(format!(
                            "no room for a helix or ramp into the area near ({:.3}, {:.3}); it is not cut (set allow_plunge = true to plunge)",
                            pass.start.x, pass.start.y
                        ));
                        continue;
                    }
                }
            } else {
                Entry::Clear
            };
            link.cut(&pass, entry, top, &guard);
            cutmap.add(&pass);
            first = false;
        }
        cur = link.position().map_or(cur, |p| p.truncate());
    }
}

/// The passes whose every point keeps the tool inside `face` (a radius and the stock to
/// leave from its boundary, within a hundredth of a millimetre). The offsets of a face
/// about as wide as the tool are ill-conditioned and have come out as loops through the
/// part; a pass that strays is dropped and said, never cut. A pass is continuous and
/// sampled at a quarter radius, so one that starts inside and never comes near the
/// boundary stays inside.
fn kept_off_the_walls(
    passes: Vec<Pass>,
    face: &Region,
    r: f64,
    c: &Clearing,
    report: &mut OperationReport,
) -> Vec<Pass> {
    let keep = r + c.stock_to_leave - 0.01;
    let boundary = face.to_polylines(0.1 * c.tolerance.max(1e-4));
    let walls = SegmentGrid::new(boundary.iter().map(Vec::as_slice), keep);
    passes
        .into_iter()
        .filter(|pass| {
            let pts = pass.sample(0.25 * r);
            let stray = pts
                .iter()
                .find(|p| walls.near_distance(p.truncate()) < keep)
                .or_else(|| pts.first().filter(|p| !face.contains(p.truncate())));
            if let Some(p) = stray {
                report.uncut.push(format!(
                    "a pass near ({:.3}, {:.3}) would leave the area the tool may cut (its offset failed); it is not cut",
                    p.x, p.y
                ));
            }
            stray.is_none()
        })
        .collect()
}

fn mid(b: crate::geom::Aabb2) -> DVec2 {
    0.5 * (b.min + b.max)
}

fn nearest(passes: &[Pass], p: DVec2) -> usize {
    passes
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let d = q.start.truncate().distance_squared(p);
            let e = if q.is_closed() {
                d
            } else {
                q.end().truncate().distance_squared(p)
            };
            (k, d.min(e))
        })
        .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
        .0
}

/// Says where a face has areas the tool cannot reach (narrower than the tool), beyond
/// the cusps that a round tool always leaves in sharp inside corners.
pub(crate) fn report_leftovers(
    face: &Region,
    domain: &Region,
    r: f64,
    stock: f64,
    report: &mut OperationReport,
) {
    let target = if stock > 0.0 {
        face.offset(-stock)
    } else {
        face.clone()
    };
    let reach = domain.offset(r + 1e-3);
    let left = target.difference(&reach);
    if left.is_empty() {
        return;
    }
    // Corner cusps have an inscribed radius of at most 0.17 r (90° corners); what
    // survives shrinking by 0.2 r is a real uncut area.
    let real = left.offset(-0.2 * r);
    if real.is_empty() {
        return;
    }
    let b = mid(real.bounds());
    report.uncut.push(format!(
        "{} area(s) narrower than the D{} tool stay uncut (about {:.1} mm², near ({:.3}, {:.3}))",
        real.outers().count(),
        2.0 * r,
        left.area(),
        b.x,
        b.y
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clearing(pattern: Pattern) -> Clearing {
        Clearing {
            pattern,
            stepover: 2.4,
            angle: 0.0,
            climb: true,
            stock_to_leave: 0.0,
            entry: EntryKind::Helix,
            ramp_angle: 3.0,
            helix_radius: 2.4,
            allow_plunge: false,
            tolerance: 0.01,
            report_leftovers: true,
        }
    }

    #[test]
    fn rings_are_inside_out_and_rows_end_on_the_boundary() {
        let face = Region::rectangle(DVec2::ZERO, DVec2::new(40.0, 30.0));
        let domain = face.offset(-3.0);
        let rings = face_passes(&domain, -1.0, &clearing(Pattern::Contour));
        assert!(rings.len() >= 5);
        assert!(rings[0].length() < rings.last().unwrap().length());
        assert!(rings.iter().all(|p| p.is_closed()));
        let rows = face_passes(&domain, -1.0, &clearing(Pattern::Zigzag));
        for row in rows.iter().filter(|p| !p.is_closed()) {
            for q in [row.start, row.end()] {
                assert!(domain.boundary_distance(q.truncate()) < 1e-6);
            }
        }
    }

    #[test]
    fn helix_entry_fits_inside_the_domain() {
        let face = Region::rectangle(DVec2::ZERO, DVec2::new(40.0, 30.0));
        let domain = face.offset(-3.0);
        let rings = face_passes(&domain, -1.0, &clearing(Pattern::Contour));
        let (p, e) = choose_entry(
            &rings[0],
            &domain.offset(1e-3),
            &clearing(Pattern::Contour),
            3.0,
        )
        .unwrap();
        match e {
            Entry::Helix { center, .. } => {
                let rad = center.distance(p.start.truncate());
                assert!(rad >= 0.75 - 1e-9);
                assert!(domain.contains(center));
                assert!(domain.boundary_distance(center) >= rad - 1e-6);
            }
            other => panic!("expected a helix, got {other:?}"),
        }
    }
}
