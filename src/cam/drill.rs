//! Drilling: holes given as points or found in the model (vertical cylindrical holes within
//! a diameter range, through or blind), written as canon drilling cycles (simple, dwell,
//! peck, chip-break) in an order that cuts travel (nearest neighbour + 2-opt).
//!
//! Job parameters (`kind = "drill"`):
//! - `points` (list of `[x, y]`): holes at these positions; needs `depth` or `bottom`.
//! - `layer` / `color` (see [`crate::cam::area::Selection`]): holes at the centres of the
//!   drawing's circles there, of diameter `diameter_min`..`diameter_max` (any when
//!   neither is given); needs `depth` or `bottom`.
//! - `find` (bool): find holes in the model (default: true when neither `points` nor a
//!   drawing gives them).
//! - `diameter_min`, `diameter_max` (mm): diameter range of holes to find; default the
//!   tool diameter ± 0.5 mm.
//! - `depth` (mm below `top`) or `bottom` (absolute Z): bottom of given holes (the tip).
//! - `top` (absolute Z): top of given holes; default the stock top.
//! - `cycle`: `"simple"` (G81, default), `"dwell"` (G82), `"peck"` (G83) or
//!   `"chip_break"` (G73).
//! - `peck` (mm): peck depth; default the tool diameter.
//! - `dwell` (s): dwell at the bottom for `"dwell"`; default 0.5.
//! - `chip_break_retract` (mm): back-off after each peck for `"chip_break"`; default 0.5.
//! - `breakthrough` (mm): extra depth below through holes so the full diameter
//!   breaks out; default the drill point length + 0.5 mm (0.5 mm for flat tools).
//! - `return_to`: `"clearance"` (G98, default: back to the retract plane of the job between
//!   holes) or `"r_plane"` (G99: stay at 1 mm above the hole top).

use super::area::{ColorSpec, OneOrMany, Selection};
use super::linking::{order_points, LinkParams, Linker};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::{DVec2, DVec3, Mesh};
use crate::toolpath::{CycleKind, DrillCycle, Section};
use serde::Deserialize;
use std::collections::HashMap;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DrillParams {
    points: Option<Vec<[f64; 2]>>,
    layer: Option<OneOrMany<String>>,
    color: Option<OneOrMany<ColorSpec>>,

    find: Option<bool>,
    diameter_min: Option<f64>,
    diameter_max: Option<f64>,
    depth: Option<f64>,
    bottom: Option<f64>,
    top: Option<f64>,
    #[serde(default)]
    cycle: Cycle,
    peck: Option<f64>,
    dwell: Option<f64>,
    chip_break_retract: Option<f64>,
    breakthrough: Option<f64>,
    #[serde(default)]
    return_to: ReturnTo,
}

#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
enum Cycle {
    #[default]
    Simple,
    Dwell,
    Peck,
    ChipBreak,
}

#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
enum ReturnTo {
    #[default]
    Clearance,
    RPlane,
}

/// A vertical cylindrical hole found in a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hole {
    pub center: DVec2,
    pub diameter: f64,
    /// Z of the hole's mouth and of the lowest point of its wall.
    pub top: f64,
    pub bottom: f64,
    /// True when nothing of the part lies under the hole's bottom on its axis.
    pub through: bool,
}

/// Finds vertical cylindrical holes of diameter in `[d_min, d_max]`: edge-connected groups
/// of vertical triangles whose vertices lie on one circle (within `tolerance` mm, at least
/// 0.2 % of the radius) all the way round, with normals pointing at the axis (a hole, not a
/// boss). Also returns notes on candidates it rejected for a reason the user should know.
pub fn find_holes(mesh: &Mesh, d_min: f64, d_max: f64, tolerance: f64) -> (Vec<Hole>, Vec<String>) {
    let mut notes = Vec::new();
    let n = mesh.triangles.len();
    let normals = mesh.face_normals();
    let vertical: Vec<bool> = normals
        .iter()
        .map(|nv| nv.length_squared() > 0.5 && nv.z.abs() < 1e-3)
        .collect();
    // Edge-connected groups of vertical triangles.
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if !vertical[t] {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let key = (a.min(b), a.max(b));
            if let Some(&o) = edges.get(&key) {
                let (ra, rb) = (find(&mut parent, t), find(&mut parent, o));
                parent[ra.max(rb)] = ra.min(rb);
            } else {
                edges.insert(key, t);
            }
        }
    }
    let mut groups: HashMap<usize, Vec<usize>> = HashMap::new();
    for (t, &v) in vertical.iter().enumerate() {
        if v {
            let r = find(&mut parent, t);
            groups.entry(r).or_default().push(t);
        }
    }
    let mut keys: Vec<usize> = groups.keys().copied().collect();
    keys.sort_unstable();
    let mut holes = Vec::new();
    for k in keys {
        let tris = &groups[&k];
        let mut vs: Vec<u32> = tris.iter().flat_map(|&t| mesh.triangles[t]).collect();
        vs.sort_unstable();
        vs.dedup();
        let pts: Vec<DVec3> = vs.iter().map(|&v| mesh.vertices[v as usize]).collect();
        let Some((c, r)) = fit_circle(&pts) else {
            continue;
        };
        let tol = tolerance.max(0.002 * r);
        if pts
            .iter()
            .any(|p| (p.truncate().distance(c) - r).abs() > tol)
        {
            continue; // not a cylinder (a pocket wall, a slot, a boss with flats)
        }
        let mut angles: Vec<f64> = pts.iter().map(|p| (p.truncate() - c).to_angle()).collect();
        angles.sort_by(f64::total_cmp);
        let mut gap: f64 = angles[0] + std::f64::consts::TAU - angles[angles.len() - 1];
        for w in angles.windows(2) {
            gap = gap.max(w[1] - w[0]);
        }
        if gap > std::f64::consts::FRAC_PI_3 {
            continue; // a partial cylinder: a fillet or a corner, not a hole
        }
        let inward = tris.iter().all(|&t| {
            let cen = mesh.corners(t).iter().fold(DVec3::ZERO, |a, b| a + *b) / 3.0;
            normals[t].truncate().dot(c - cen.truncate()) > 0.0
        });
        if !inward {
            continue; // a boss
        }
        let d = 2.0 * r;
        let top = pts.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let bottom = pts.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        if d < d_min - 1e-9 || d > d_max + 1e-9 {
            notes.push(format!(
                "hole D{d:.3} at ({:.3}, {:.3}) is outside the diameter range [{d_min}, {d_max}]",
                c.x, c.y
            ));
            continue;
        }
        // On the axis: a floor at the bottom makes it blind; a surface above the top
        // means the hole is covered and cannot be drilled from above.
        let hits = vertical_hits(mesh, c);
        if hits.iter().any(|&z| z > top + tol) {
            notes.push(format!(
                "hole D{d:.3} at ({:.3}, {:.3}) is covered from above; not drilled",
                c.x, c.y
            ));
            continue;
        }
        let through = !hits.iter().any(|&z| (z - bottom).abs() <= tol.max(1e-3));
        holes.push(Hole {
            center: c,
            diameter: d,
            top,
            bottom,
            through,
        });
    }
    (holes, notes)
}

/// Least-squares circle through the XY projection of `pts` (Kåsa fit).
fn fit_circle(pts: &[DVec3]) -> Option<(DVec2, f64)> {
    if pts.len() < 3 {
        return None;
    }
    let m = pts.iter().fold(DVec2::ZERO, |a, p| a + p.truncate()) / pts.len() as f64;
    let (mut suu, mut suv, mut svv, mut suuu, mut svvv, mut suvv, mut svuu) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for p in pts {
        let u = p.x - m.x;
        let v = p.y - m.y;
        suu += u * u;
        suv += u * v;
        svv += v * v;
        suuu += u * u * u;
        svvv += v * v * v;
        suvv += u * v * v;
        svuu += v * u * u;
    }
    let det = suu * svv - suv * suv;
    if det.abs() < 1e-12 * (suu + svv).powi(2).max(1e-300) {
        return None;
    }
    let b1 = 0.5 * (suuu + suvv);
    let b2 = 0.5 * (svvv + svuu);
    let uc = (b1 * svv - b2 * suv) / det;
    let vc = (suu * b2 - suv * b1) / det;
    let c = m + DVec2::new(uc, vc);
    let r = pts.iter().map(|p| p.truncate().distance(c)).sum::<f64>() / pts.len() as f64;
    (r.is_finite() && r > 0.0).then_some((c, r))
}

/// Heights at which non-vertical triangles of `mesh` cross the vertical line through `p`.
fn vertical_hits(mesh: &Mesh, p: DVec2) -> Vec<f64> {
    let mut out = Vec::new();
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let (a2, b2, c2) = (a.truncate(), b.truncate(), c.truncate());
        let area = (b2 - a2).perp_dot(c2 - a2);
        if area.abs() < 1e-12 {
            continue;
        }
        let w0 = (b2 - p).perp_dot(c2 - p) / area;
        let w1 = (c2 - p).perp_dot(a2 - p) / area;
        let w2 = 1.0 - w0 - w1;
        if w0 >= -1e-9 && w1 >= -1e-9 && w2 >= -1e-9 {
            out.push(w0 * a.z + w1 * b.z + w2 * c.z);
        }
    }
    out
}

/// The centres of the selected circles of the drawing whose diameter lies within
/// `diameter_min`..`diameter_max` (any diameter when neither is given).
fn drawing_circles(
    ctx: &CamContext,
    sel: &Selection,
    p: &DrillParams,
    report: &mut OperationReport,
) -> Result<Vec<[f64; 2]>> {
    let (dmin, dmax) = (
        p.diameter_min.unwrap_or(0.0),
        p.diameter_max.unwrap_or(f64::INFINITY),
    );
    if dmax < dmin {
        return Err(Error::invalid("diameter_max is below diameter_min"));
    }
    let mut pts = Vec::new();
    let mut other = 0;
    for s in sel.shapes(ctx.drawing)? {
        match s.circle {
            Some((c, r)) if (dmin..=dmax).contains(&(2.0 * r)) => {
                let d = ctx.tool.cutter.diameter;
                if (2.0 * r - d).abs() > 0.05 {
                    report.warnings.push(format!(
                        "circle D{:.3} at ({:.3}, {:.3}) ({}) drilled with a D{d} tool",
                        2.0 * r,
                        c.x,
                        c.y,
                        s.source
                    ));
                }
                pts.push([c.x, c.y]);
            }
            _ => other += 1,
        }
    }
    if other > 0 {
        report.warnings.push(format!(
            "{other} selected shape(s) are not circles of diameter {dmin}..{dmax} mm: not drilled"
        ));
    }
    if pts.is_empty() {
        report.uncut.push(format!(
            "no circle of diameter {dmin}..{dmax} mm in the selection"
        ));
    }
    Ok(pts)
}

/// The `drill` strategy.
pub fn drill(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: DrillParams = params(table)?;
    let cutter = &ctx.tool.cutter;
    let mut report = OperationReport::default();
    let point_len = cutter.profile_height();
    let breakthrough = p.breakthrough.unwrap_or(point_len + 0.5);
    if !(breakthrough.is_finite() && breakthrough >= 0.0) {
        return Err(Error::invalid(format!(
            "`breakthrough` must be >= 0, not {breakthrough}"
        )));
    }
    let stock_top = ctx.stock.top();
    // (position, top, bottom of the tip)
    let mut holes: Vec<(DVec2, f64, f64)> = Vec::new();
    let sel = Selection {
        layer: p.layer.clone(),
        color: p.color.clone(),
    };
    if sel.is_set() && p.points.is_some() {
        return Err(Error::invalid(
            "give `points` or a drawing's `layer`/`color`, not both",
        ));
    }
    let from_drawing = sel.applies(ctx, p.points.is_some());
    let points = if from_drawing {
        Some(drawing_circles(ctx, &sel, &p, &mut report)?)
    } else {
        p.points.clone()
    };
    if let Some(points) = &points {
        let top = p.top.unwrap_or(stock_top);
        let bottom = match (p.depth, p.bottom) {
            (Some(d), None) if d > 0.0 => top - d,
            (None, Some(b)) if b < top => b,
            (Some(_), Some(_)) => {
                return Err(Error::invalid("give `depth` or `bottom`, not both"));
            }
            (None, None) => {
                return Err(Error::invalid(
                    "drilling given points needs `depth` or `bottom`",
                ))
            }
            _ => return Err(Error::invalid("the hole bottom must be below its top")),
        };
        for q in points {
            if !(q[0].is_finite() && q[1].is_finite()) {
                return Err(Error::invalid(format!("hole point {q:?} is not a number")));
            }
            holes.push((DVec2::from_array(*q), top, bottom));
        }
    }
    if p.find.unwrap_or(points.is_none()) {
        let Some(mesh) = ctx.model else {
            return Err(Error::invalid("finding holes needs a model in the job")
                .hint("give the holes as `points = [[x, y], ...]`"));
        };
        let d = cutter.diameter;
        let dmin = p.diameter_min.unwrap_or(d - 0.5);
        let dmax = p.diameter_max.unwrap_or(d + 0.5);
        if dmax < dmin {
            return Err(Error::invalid("diameter_max is below diameter_min"));
        }
        let rep = crate::geom::validate::closure(mesh);
        if !rep.watertight {
            report.warnings.push(format!(
                "the model is not watertight ({} open edges): holes with gaps in their walls are not found",
                rep.boundary_edges
            ));
        }
        let (found, notes) = find_holes(mesh, dmin, dmax, ctx.tolerances.chordal);
        report.warnings.extend(notes);
        if found.is_empty() {
            report.uncut.push(format!(
                "no vertical cylindrical holes of diameter {dmin}..{dmax} mm found in the model"
            ));
        }
        for h in found {
            let bottom = if h.through {
                h.bottom - breakthrough
            } else {
                h.bottom
            };
            if (h.diameter - d).abs() > 0.05 {
                report.warnings.push(format!(
                    "hole D{:.3} at ({:.3}, {:.3}) drilled with a D{d} tool",
                    h.diameter, h.center.x, h.center.y
                ));
            }
            holes.push((h.center, h.top, bottom));
        }
    }
    let floor = ctx.stock.bottom();
    let (peck, dwell, back) = (
        p.peck.unwrap_or(cutter.diameter),
        p.dwell.unwrap_or(0.5),
        p.chip_break_retract.unwrap_or(0.5),
    );
    for (name, v) in [("peck", peck), ("chip_break_retract", back)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::invalid(format!(
                "`{name}` must be positive, not {v}"
            )));
        }
    }
    if !(dwell.is_finite() && dwell >= 0.0) {
        return Err(Error::invalid(format!("`dwell` must be >= 0, not {dwell}")));
    }
    let kind = match p.cycle {
        Cycle::Simple => CycleKind::Simple,
        Cycle::Dwell => CycleKind::Dwell { seconds: dwell },
        Cycle::Peck => CycleKind::Peck {
            peck,
            clearance: crate::toolpath::PECK_CLEARANCE,
        },
        Cycle::ChipBreak => CycleKind::ChipBreak {
            peck,
            retract: back,
        },
    };
    let lp = LinkParams::from_context(ctx);
    let start = holes.first().map_or(DVec2::ZERO, |h| h.0);
    let pts: Vec<DVec2> = holes.iter().map(|h| h.0).collect();
    let order = order_points(&pts, start);
    let mut link = Linker::new(lp);
    for i in order {
        let (at, top, mut bottom) = holes[i];
        if bottom < floor - 1e-9 {
            report.warnings.push(format!(
                "hole at ({:.3}, {:.3}) goes to Z {bottom:.3}, below the stock bottom Z {floor:.3}: mind the fixture",
                at.x, at.y
            ));
        }
        if top - bottom > cutter.flute_length {
            report.uncut.push(format!(
                "hole at ({:.3}, {:.3}) is {:.3} mm deep, more than the flute length {}; drilled to the flute length only",
                at.x,
                at.y,
                top - bottom,
                cutter.flute_length
            ));
            bottom = top - cutter.flute_length;
        }
        let r_plane = (top + lp.feed_clearance).min(lp.retract_z);
        let c = DrillCycle {
            kind,
            at,
            clear_z: lp.retract_z,
            retract_z: r_plane,
            bottom_z: bottom,
            end_z: match p.return_to {
                ReturnTo::Clearance => lp.retract_z,
                ReturnTo::RPlane => r_plane,
            },
            feed: ctx.plunge_feed,
        };
        link.cycle(c);
    }
    let mut section = Section::new("drill");
    section.moves = link.finish(&mut report);
    Ok(OperationOutput { section, report })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::MeshBuilder;

    /// A block with a vertical cylindrical hole (through or blind) of `segs` sides.
    fn block_with_hole(c: DVec2, r: f64, depth: f64, segs: usize) -> Mesh {
        let (x0, x1, y0, y1, z0, z1) = (0.0, 40.0, 0.0, 30.0, 0.0, 10.0);
        let _ = z0;
        let zb = z1 - depth;
        let mut b = MeshBuilder::new(1e-6);
        let ring = |i: usize, z: f64| {
            let a = std::f64::consts::TAU * i as f64 / segs as f64;
            (c + r * DVec2::from_angle(a)).extend(z)
        };
        // Top face: fan from each box corner to the ring quadrant it sees.
        let corners = [
            DVec3::new(x1, y1, z1),
            DVec3::new(x0, y1, z1),
            DVec3::new(x0, y0, z1),
            DVec3::new(x1, y0, z1),
        ];
        for i in 0..segs {
            let q = i * 4 / segs;
            b.add_triangle(corners[q], ring(i, z1), ring(i + 1, z1));
        }
        for q in 0..4 {
            let i = ((q + 1) * segs / 4) % segs;
            b.add_triangle(corners[q], ring(i, z1), corners[(q + 1) % 4]);
        }
        // Hole wall (normals towards the axis).
        for i in 0..segs {
            b.add_triangle(ring(i, z1), ring(i + 1, zb), ring(i, zb));
            b.add_triangle(ring(i, z1), ring(i + 1, z1), ring(i + 1, zb));
        }
        if depth < z1 - z0 {
            for i in 0..segs {
                b.add_triangle(c.extend(zb), ring(i + 1, zb), ring(i, zb));
            }
        }
        // Sides and bottom are left out: finding reads only the wall and the axis.
        b.finish()
    }

    #[test]
    fn finds_through_and_blind_holes_with_their_depth() {
        let m = block_with_hole(DVec2::new(25.0, 12.0), 4.0, 10.0, 48);
        let (h, _) = find_holes(&m, 7.0, 9.0, 0.01);
        assert_eq!(h.len(), 1);
        assert!((h[0].center - DVec2::new(25.0, 12.0)).length() < 1e-9);
        assert!((h[0].diameter - 8.0).abs() < 1e-9);
        assert_eq!((h[0].top, h[0].bottom), (10.0, 0.0));
        assert!(h[0].through);
        let m = block_with_hole(DVec2::new(25.0, 12.0), 4.0, 6.0, 48);
        let (h, _) = find_holes(&m, 7.0, 9.0, 0.01);
        assert_eq!(h.len(), 1);
        assert!(!h[0].through);
        assert!((h[0].bottom - 4.0).abs() < 1e-9);
    }

    #[test]
    fn diameter_range_and_partial_cylinders_are_respected() {
        let m = block_with_hole(DVec2::new(25.0, 12.0), 4.0, 6.0, 48);
        let (h, notes) = find_holes(&m, 2.0, 6.0, 0.01);
        assert!(h.is_empty());
        assert_eq!(notes.len(), 1);
        // A box alone has vertical walls but no cylinder.
        let b = crate::geom::mesh::box_mesh(DVec3::ZERO, DVec3::new(10.0, 10.0, 5.0));
        assert!(find_holes(&b, 0.0, 100.0, 0.01).0.is_empty());
    }

    #[test]
    fn circle_fit_is_exact_on_a_circle() {
        let pts: Vec<DVec3> = (0..7)
            .map(|i| (DVec2::new(3.0, -2.0) + 5.0 * DVec2::from_angle(i as f64)).extend(0.0))
            .collect();
        let (c, r) = fit_circle(&pts).unwrap();
        assert!((c - DVec2::new(3.0, -2.0)).length() < 1e-9 && (r - 5.0).abs() < 1e-9);
    }
}
