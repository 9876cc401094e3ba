//! Profiling: follow a boundary with the tool beside it (outside, inside) or on it, in
//! step-downs, with an optional finishing pass, holding tabs and lead arcs.
//!
//! Job parameters (`kind = "profile"`):
//! - the boundary: `region` (table, see [`crate::cam::area`]), or `slice_z` (the model's
//!   section just below that Z), or the closed shapes of the job's drawing on `layer` /
//!   of `color` (see [`crate::cam::area::Selection`]), or by default the model's
//!   silhouette seen from above.
//! - `side`: `"outside"` (default: around the outer loops), `"inside"` (inside the holes
//!   of the boundary, or inside its outer loops when it has no holes) or `"on"`.
//! - `depth` (mm below `top`) or `bottom` (absolute Z); `top` default the stock top.
//!   Without either, an outside profile of the model goes to the model's bottom.
//! - `stepdown` (mm): default the tool's.
//! - `climb` (bool): climb milling (default true).
//! - `stock_to_leave` (mm, radial) on the roughing passes; `finish` (bool, default false):
//!   one more pass at full depth on the final wall (a spring pass when no stock is left).
//! - `lead_radius` (mm): tangent lead-in and lead-out arcs on the free side; default the
//!   tool radius, 0 for none. Leads are used where the tool can go down beside the wall
//!   without cutting (off the stock, or in the slot of the roughing passes); elsewhere the
//!   tool ramps down along the contour at `ramp_angle` (degrees, default 3), never
//!   plunging on the wall.
//! - `tabs`: number of holding tabs per loop, or `tab_spacing` (mm between tabs); 0 / none
//!   by default. `tab_width` (mm of material left, default 4), `tab_height` (mm above the
//!   bottom, default 1.5), `tab_ramp_angle` (degrees, default 30: tabs are trapezoids).
//!   Tabs go only on straight or arc edges long enough to hold the whole tab.

use super::area::{
    fit_arcs, slice_notes, slice_options, AreaSpec, ColorSpec, OneOrMany, Selection,
};
use super::linking::{levels, AlwaysRetract, Entry, LinkParams, Linker, Pass, Seg};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::region::Region;
use crate::geom::DVec2;
use crate::toolpath::Section;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileParams {
    region: Option<AreaSpec>,
    slice_z: Option<f64>,
    layer: Option<OneOrMany<String>>,
    color: Option<OneOrMany<ColorSpec>>,

    #[serde(default)]
    side: Side,
    depth: Option<f64>,
    bottom: Option<f64>,
    top: Option<f64>,
    stepdown: Option<f64>,
    #[serde(default = "yes")]
    climb: bool,
    #[serde(default)]
    stock_to_leave: f64,
    #[serde(default)]
    finish: bool,
    lead_radius: Option<f64>,
    #[serde(default = "three")]
    ramp_angle: f64,
    #[serde(default)]
    tabs: usize,
    tab_spacing: Option<f64>,
    #[serde(default = "four")]
    tab_width: f64,
    #[serde(default = "tab_h")]
    tab_height: f64,
    #[serde(default = "thirty")]
    tab_ramp_angle: f64,
}

impl ProfileParams {
    /// Path length of a tab's ramp at the bottom pass: the tab's height at its angle.
    fn tab_ramp(&self) -> f64 {
        self.tab_height / self.tab_ramp_angle.to_radians().tan()
    }
}

fn yes() -> bool {
    true
}
fn three() -> f64 {
    3.0
}
fn four() -> f64 {
    4.0
}
fn tab_h() -> f64 {
    1.5
}
fn thirty() -> f64 {
    30.0
}

#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
enum Side {
    #[default]
    Outside,
    Inside,
    On,
}

/// Tool-centre loops for `boundary` on `side` at radial distance `d` from it, oriented
/// for climb milling with an M3 spindle (wall on the right of travel).
fn tool_loops(boundary: &Region, side: Side, d: f64) -> Vec<crate::geom::region::Contour> {
    match side {
        Side::Outside | Side::On => {
            let outers = Region::from_oriented_loops(boundary.outers().cloned().collect());
            let grown = if side == Side::On {
                outers
            } else {
                outers.offset(d)
            };
            // Outer loops of the result run clockwise for climb; holes (pockets between
            // merged parts) counter-clockwise: both are the reversed region loops.
            grown.loops().iter().map(|c| c.reversed()).collect()
        }
        Side::Inside => {
            let holes: Vec<_> = boundary.holes().map(|h| h.reversed()).collect();
            let inner = if holes.is_empty() {
                Region::from_oriented_loops(boundary.outers().cloned().collect())
            } else {
                Region::from_oriented_loops(holes)
            };
            inner.offset(-d).loops().to_vec()
        }
    }
}

/// The `profile` strategy.
pub fn profile(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: ProfileParams = params(table)?;
    let r = ctx.tool.cutter.radius();
    let mut report = OperationReport::default();
    let top = p.top.unwrap_or(ctx.stock.top());
    let sel = Selection {
        layer: p.layer.clone(),
        color: p.color.clone(),
    };
    if sel.is_set() && (p.region.is_some() || p.slice_z.is_some()) {
        return Err(Error::invalid(
            "give `region`, `slice_z` or a drawing's `layer`/`color`, not more than one",
        ));
    }
    let from_drawing = sel.applies(ctx, p.region.is_some() || p.slice_z.is_some());
    let boundary = if from_drawing {
        sel.region(ctx, &mut report.warnings)?
    } else if let Some(spec) = &p.region {
        fit_arcs(
            &spec.to_region(&mut report.warnings)?,
            ctx.tolerances.arc_fit,
        )
    } else {
        let Some(mesh) = ctx.model else {
            return Err(
                Error::invalid("a profile needs a `region` or a model in the job")
                    .hint("region = { rectangle = [x0, y0, x1, y1] }"),
            );
        };
        let rep = crate::geom::validate::closure(mesh);
        if !rep.watertight {
            report.warnings.push(format!(
                "the model is not watertight ({} open edges)",
                rep.boundary_edges
            ));
        }
        let boundary = match p.slice_z {
            Some(z) => {
                let idx = crate::geom::slice::SliceIndex::new(mesh);
                let level = idx.slice(z, &slice_options(ctx.tolerances.chordal));
                slice_notes(&level, &mut report.warnings);
                level.region
            }
            None => crate::geom::silhouette::silhouette(mesh),
        };
        fit_arcs(&boundary, ctx.tolerances.arc_fit)
    };
    let floor = match (p.depth, p.bottom) {
        (Some(d), None) if d > 0.0 => top - d,
        (None, Some(b)) if b < top => b,
        (Some(_), Some(_)) => return Err(Error::invalid("give `depth` or `bottom`, not both")),
        (None, None) => match ctx.model {
            Some(m) if p.region.is_none() && !from_drawing => m.bounds().min.z,
            _ => return Err(Error::invalid("a profile needs `depth` or `bottom`")),
        },
        _ => return Err(Error::invalid("the profile bottom must be below its top")),
    };
    let bottom = floor;
    if bottom < ctx.stock.bottom() - 1e-9 {
        report.warnings.push(format!(
            "the profile goes to Z {bottom:.3}, below the stock bottom Z {:.3}: mind the fixture",
            ctx.stock.bottom()
        ));
    }
    let stepdown = p.stepdown.unwrap_or(ctx.tool.cutting.stepdown);
    super::require_positive(&[
        ("stepdown", stepdown),
        ("ramp_angle", p.ramp_angle),
        ("tab_width", p.tab_width),
        ("tab_height", p.tab_height),
        ("tab_ramp_angle", p.tab_ramp_angle),
    ])?;
    if p.stock_to_leave.is_nan() || p.stock_to_leave < 0.0 {
        return Err(Error::invalid("`stock_to_leave` must not be negative"));
    }
    for (name, v) in [
        ("lead_radius", p.lead_radius),
        ("tab_spacing", p.tab_spacing),
    ] {
        let least = if name == "tab_spacing" {
            f64::MIN_POSITIVE
        } else {
            0.0
        };
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= least)) {
            return Err(Error::invalid(format!(
                "`{name}` must be {}, not {v}",
                if least > 0.0 { "positive" } else { ">= 0" }
            )));
        }
    }
    let lead = p.lead_radius.unwrap_or(r);
    let depth = top - bottom;
    let mut want_tabs = p.tabs > 0 || p.tab_spacing.is_some();
    if want_tabs && p.tab_height >= depth - 1e-9 {
        report.warnings.push(format!(
            "tab height {} is not less than the cut depth {depth:.3}: no tabs (the part would not be cut free anywhere)",
            p.tab_height
        ));
        want_tabs = false;
    }
    let tab_top = bottom + p.tab_height;
    let stock_box = ctx.stock.bounds().xy();
    let in_air = |q: DVec2| {
        let dx = (stock_box.min.x - q.x).max(q.x - stock_box.max.x);
        let dy = (stock_box.min.y - q.y).max(q.y - stock_box.max.y);
        dx.max(dy) >= r
    };
    let rough_d = if p.side == Side::On {
        0.0
    } else {
        r + p.stock_to_leave
    };
    let mut loops = tool_loops(&boundary, p.side, rough_d);
    if !p.climb {
        loops = loops.into_iter().map(|c| c.reversed()).collect();
    }
    if loops.is_empty() {
        report.uncut.push(format!(
            "the boundary ({:.1} mm²) is narrower than the D{} tool on the {:?} side: nothing to profile",
            boundary.area(),
            2.0 * r,
            p.side
        ));
    }
    let finish_loops = if p.finish {
        let d = if p.side == Side::On { 0.0 } else { r };
        let mut l = tool_loops(&boundary, p.side, d);
        if !p.climb {
            l = l.into_iter().map(|c| c.reversed()).collect();
        }
        l
    } else {
        Vec::new()
    };
    let free_left = p.climb;
    let mut link = Linker::new(LinkParams::from_context(ctx));
    // Order loops by nearest start from the origin side.
    let starts: Vec<DVec2> = loops.iter().map(|c| c.vertices[0].p).collect();
    let order = super::linking::order_points(&starts, stock_box.min);
    let zs = levels(top, bottom, stepdown);
    for &i in &order {
        let (base, tabs, note) = tabbed_loop(&loops[i], bottom, &p, r, want_tabs);
        report.warnings.extend(note);
        let mut level_top = top;
        for &z in &zs {
            ctx.progress.check()?;
            let mut pass = base.at_z(z);
            if z < tab_top - 1e-9 && !tabs.is_empty() {
                pass = with_tabs(&pass, &tabs, tab_top, p.tab_ramp_angle);
            }
            let led = pass.with_leads(lead, free_left);
            if lead > 0.0 && in_air(led.start.truncate()) {
                link.cut(&led, Entry::Clear, level_top, &AlwaysRetract);
            } else {
                let ramped = Entry::Ramp {
                    angle: p.ramp_angle,
                    max_length: f64::INFINITY,
                };
                link.cut(&pass, ramped, level_top, &AlwaysRetract);
            }
            level_top = z;
        }
    }
    for c in &finish_loops {
        let (pass, tabs, _) = tabbed_loop(c, bottom, &p, r, want_tabs);
        let pass = with_tabs(&pass, &tabs, tab_top, p.tab_ramp_angle);
        let led = pass.with_leads(lead.min(r), free_left);
        // The lead-in start lies in the roughing slot (within a radius of the wall).
        let entry = if lead > 0.0 {
            Entry::Clear
        } else {
            Entry::Ramp {
                angle: p.ramp_angle,
                max_length: f64::INFINITY,
            }
        };
        link.cut(
            if lead > 0.0 { &led } else { &pass },
            entry,
            bottom,
            &AlwaysRetract,
        );
    }
    let mut section = Section::new("profile");
    section.moves = link.finish(&mut report);
    Ok(OperationOutput { section, report })
}

/// A loop's pass and its tabs (with the note when not all fit). The tabs are placed on
/// the loop as it runs from a vertex, so that no edge is cut in two; then the loop is
/// restarted in the middle of its longest straight stretch clear of the tabs and their
/// ramps, so that leads and ramps start away from corners and tabs.
fn tabbed_loop(
    c: &crate::geom::region::Contour,
    z: f64,
    p: &ProfileParams,
    r: f64,
    want_tabs: bool,
) -> (Pass, Vec<(f64, f64)>, Option<String>) {
    let pass = Pass::from_contour(c, z);
    let (tabs, note) = match want_tabs {
        true => place_tabs(&pass, p, r),
        false => (Vec::new(), None),
    };
    let ramp = p.tab_ramp();
    let mut best: (f64, Option<f64>) = (0.0, None);
    let mut consider = |from: f64, to: f64| {
        if to - from > best.0 {
            best = (to - from, Some(0.5 * (from + to)));
        }
    };
    let mut acc = 0.0;
    for (a, seg) in pass.iter() {
        let l = seg.length(a);
        if let Seg::Line(_) = seg {
            let mut from = acc;
            for &(t0, t1) in &tabs {
                let (t0, t1) = (t0 - ramp, t1 + ramp);
                if t1 <= from || t0 >= acc + l {
                    continue;
                }
                if t0 > from {
                    consider(from, t0);
                }
                from = from.max(t1);
            }
            if from < acc + l {
                consider(from, acc + l);
            }
        }
        acc += l;
    }
    let Some(at) = best.1 else {
        return (pass, tabs, note);
    };
    let total = acc;
    let (head, tail) = pass.split_at_length(at);
    let mut out = tail;
    out.segs.extend(head.segs);
    let mut tabs: Vec<(f64, f64)> = tabs
        .into_iter()
        .map(|(a, b)| match a >= at {
            true => (a - at, b - at),
            false => (a + total - at, b + total - at),
        })
        .collect();
    tabs.sort_by(|a, b| a.0.total_cmp(&b.0));
    (out, tabs, note)
}

/// Tab intervals (arc length from the pass start, of the lifted tool-centre path without
/// its ramps) on edges long enough to hold them; with a note when tabs had to be left out.
fn place_tabs(pass: &Pass, p: &ProfileParams, r: f64) -> (Vec<(f64, f64)>, Option<String>) {
    let total = pass.length();
    let ramp = p.tab_ramp();
    let lifted = p.tab_width + 2.0 * r;
    let need = lifted + 2.0 * ramp;
    let count = match p.tab_spacing {
        Some(s) if s > 0.0 => ((total / s).floor() as usize).max(1),
        _ => p.tabs,
    };
    // Edges long enough: (start, end) in arc length.
    let mut edges = Vec::new();
    let mut acc = 0.0;
    for (a, s) in pass.iter() {
        let l = s.length(a);
        if l >= need + 1e-6 {
            edges.push((acc, acc + l));
        }
        acc += l;
    }
    if edges.is_empty() {
        return (
            Vec::new(),
            Some(format!(
                "no edge of the {:.1} mm loop is long enough for a {:.1} mm tab (with ramps {need:.1} mm of path): no tabs on it",
                total, p.tab_width
            )),
        );
    }
    // Each tab at the place on a long edge nearest its even share of the loop that keeps
    // clear of the tabs already placed: on its nearest edge if there is room, else the
    // next nearest (two shares that fall on one short edge would otherwise lose one).
    let mut tabs: Vec<(f64, f64)> = Vec::new();
    for k in 0..count {
        let want = (k as f64 + 0.5) * total / count as f64;
        let mut places: Vec<f64> = edges
            .iter()
            .map(|&(a, b)| want.clamp(a + need / 2.0, b - need / 2.0))
            .collect();
        places.sort_by(|a, b| (a - want).abs().total_cmp(&(b - want).abs()));
        let free = |c: f64| {
            tabs.iter()
                .all(|&(a, b)| c + need / 2.0 <= a - ramp || c - need / 2.0 >= b + ramp)
        };
        if let Some(c) = places.into_iter().find(|&c| free(c)) {
            tabs.push((c - lifted / 2.0, c + lifted / 2.0));
        }
    }
    tabs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let note = (tabs.len() < count).then(|| {
        format!(
            "only {} of {count} tabs fit on the long edges of the {total:.1} mm loop",
            tabs.len()
        )
    });
    (tabs, note)
}

/// The pass lifted to `tab_top` over each tab, with ramps at `angle` on both sides.
fn with_tabs(pass: &Pass, tabs: &[(f64, f64)], tab_top: f64, angle: f64) -> Pass {
    let z = pass.start.z;
    if tabs.is_empty() || tab_top <= z {
        return pass.clone();
    }
    let h = tab_top - z;
    let ramp = h / angle.to_radians().tan();
    let mut breaks = Vec::new();
    for &(a, b) in tabs {
        breaks.extend([a - ramp, a, b, b + ramp]);
    }
    let z_of = |s: f64| {
        let mut best = z;
        for &(a, b) in tabs {
            let lift = if s < a - ramp || s > b + ramp {
                0.0
            } else if s < a {
                (s - (a - ramp)) / ramp * h
            } else if s <= b {
                h
            } else {
                ((b + ramp) - s) / ramp * h
            };
            best = best.max(z + lift);
        }
        best
    };
    pass.with_height_profile(&breaks, z_of)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::DVec3;

    #[test]
    fn outside_loops_run_clockwise_inside_loops_counter_clockwise() {
        let b = Region::rectangle(DVec2::ZERO, DVec2::new(30.0, 20.0));
        let out = tool_loops(&b, Side::Outside, 3.0);
        assert_eq!(out.len(), 1);
        assert!(!out[0].is_ccw());
        let a = -out[0].signed_area();
        let want = 600.0 + 2.0 * 3.0 * 50.0 + std::f64::consts::PI * 9.0;
        assert!((a - want).abs() < 1e-6, "{a}");
        let inn = tool_loops(&b, Side::Inside, 3.0);
        assert!(inn[0].is_ccw());
        assert!((inn[0].signed_area() - 24.0 * 14.0).abs() < 1e-6);
    }

    #[test]
    fn a_rounded_rectangle_holds_one_tab_on_each_edge_and_starts_between_them() {
        // The tool path round a 40 × 30 part with R3 corners, tool radius 3: edges of 34
        // and 24 mm joined by R6 arcs. A 9 mm tab lifts 15 mm of path and needs 18.5 mm
        // with its ramps, so each edge holds one. Started in the middle of an edge, as the
        // leads want, the first edge would be two halves of 17 mm and hold none.
        let c = crate::geom::region::Contour::rounded_rectangle(
            DVec2::new(-3.0, -3.0),
            DVec2::new(43.0, 33.0),
            6.0,
        );
        let p: ProfileParams = params(
            &toml::from_str::<toml::Table>("tabs = 4\ntab_width = 9.0\ntab_height = 1.0").unwrap(),
        )
        .unwrap();
        let (pass, tabs, note) = tabbed_loop(&c, -5.0, &p, 3.0, true);
        assert_eq!(tabs.len(), 4, "{tabs:?} {note:?}");
        assert!(note.is_none());
        let pts = pass.sample(0.25);
        let at = |s: f64| {
            // The point `s` along the pass.
            let mut acc = 0.0;
            for w in pts.windows(2) {
                let l = w[0].distance(w[1]);
                if acc + l >= s {
                    return w[0].lerp(w[1], (s - acc) / l);
                }
                acc += l;
            }
            *pts.last().unwrap()
        };
        // Each tab's middle lies on a different straight edge.
        let mut sides: Vec<&str> = tabs
            .iter()
            .map(|&(a, b)| {
                let m = at(0.5 * (a + b));
                match () {
                    _ if (m.y + 3.0).abs() < 1e-6 => "bottom",
                    _ if (m.y - 33.0).abs() < 1e-6 => "top",
                    _ if (m.x + 3.0).abs() < 1e-6 => "left",
                    _ if (m.x - 43.0).abs() < 1e-6 => "right",
                    _ => "corner",
                }
            })
            .collect();
        sides.sort_unstable();
        assert_eq!(sides, ["bottom", "left", "right", "top"]);
        // The start lies on a straight edge, clear of every tab and its ramps.
        let ramp = 1.0 / 30f64.to_radians().tan();
        assert!(tabs.iter().all(|&(a, _)| a - ramp > 0.0));
        assert!(tabs.iter().all(|&(_, b)| b + ramp < pass.length()));
        let s = pass.start;
        assert!(
            (s.y + 3.0).abs() < 1e-9
                || (s.y - 33.0).abs() < 1e-9
                || (s.x + 3.0).abs() < 1e-9
                || (s.x - 43.0).abs() < 1e-9
        );
    }

    #[test]
    fn tabs_lift_to_the_tab_top_with_ramps_and_keep_xy() {
        let pass = Pass::polyline(&[DVec3::new(0.0, 0.0, -5.0), DVec3::new(100.0, 0.0, -5.0)]);
        let tabs = [(40.0, 50.0)];
        let t = with_tabs(&pass, &tabs, -3.0, 45.0);
        assert!((t.end() - pass.end()).length() < 1e-12);
        let pts = t.sample(0.5);
        for q in &pts {
            let want = if q.x < 38.0 || q.x > 52.0 {
                -5.0
            } else if q.x < 40.0 {
                -5.0 + (q.x - 38.0)
            } else if q.x <= 50.0 {
                -3.0
            } else {
                -3.0 - (q.x - 50.0)
            };
            assert!((q.z - want).abs() < 1e-9, "{q}");
            assert!(q.y.abs() < 1e-12);
        }
    }
}
