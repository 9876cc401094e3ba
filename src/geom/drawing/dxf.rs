//! DXF drawings through the `dxf` crate: LINE, ARC, CIRCLE, LWPOLYLINE and POLYLINE
//! (bulges kept as arcs), SPLINE (rational B-splines evaluated by de Boor; a spline given
//! only by fit points is fitted through them), ELLIPSE, and INSERTs of blocks with their
//! base point, scale, rotation, mirror (negative scale) and row/column arrays, nested.
//!
//! Units come from `$INSUNITS` (unitless drawings take [`LoadOptions::unitless_scale`]).
//! Entities in an object coordinate system with the extrusion (0, 0, −1) — mirrored
//! arcs — are mirrored back; other extrusions are not in the XY plane and are skipped
//! with a warning, as are entity kinds that are not geometry (text, dimensions, hatches)
//! and paper-space entities. Entities of block layer `0` take the layer of their INSERT,
//! `BYBLOCK` colours its colour, `BYLAYER` colours their layer's.

use super::{check_extent, fit_curve, fit_points, Color, Drawing, LoadOptions, Shape};
use crate::error::{Error, Result};
use crate::geom::region::Vertex;
use crate::geom::DVec2;
use ::dxf::entities::{Entity, EntityType};
use ::dxf::enums::Units;
use glam::{DAffine2, DMat2};
use std::collections::HashMap;
use std::f64::consts::TAU;

/// Deepest nesting of block inserts followed.
const MAX_DEPTH: usize = 32;

/// Millimetres per unit of `$INSUNITS`, and the unit's name; `None` for no unit.
fn unit_scale(u: Units) -> (Option<f64>, &'static str) {
    use Units::*;
    let (s, n) = match u {
        Unitless => return (None, "unitless"),
        Inches => (25.4, "inch"),
        Feet => (304.8, "feet"),
        Miles => (1_609_344.0, "miles"),
        Millimeters => (1.0, "mm"),
        Centimeters => (10.0, "cm"),
        Meters => (1000.0, "m"),
        Kilometers => (1e6, "km"),
        Microinches => (25.4e-6, "microinch"),
        Mils => (0.0254, "mil"),
        Yards => (914.4, "yard"),
        Angstroms => (1e-7, "angstrom"),
        Nanometers => (1e-6, "nm"),
        Microns => (1e-3, "micron"),
        Decimeters => (100.0, "dm"),
        Decameters => (1e4, "dam"),
        Hectometers => (1e5, "hm"),
        Gigameters => (1e12, "Gm"),
        AstronomicalUnits => (1.495_978_707e14, "AU"),
        LightYears => (9.460_730_472_580_8e18, "light year"),
        Parsecs => (3.085_677_581e19, "parsec"),
        USSurveyFeet => (1200.0 / 3937.0 * 1000.0, "US survey foot"),
        USSurveyInch => (1000.0 / 39.37, "US survey inch"),
        USSurveyYard => (3600.0 / 3937.0 * 1000.0, "US survey yard"),
        USSurveyMile => (6_336_000.0 / 3937.0 * 1000.0, "US survey mile"),
    };
    (Some(s), n)
}

/// Reads a DXF file's bytes (text or binary DXF).
pub fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Drawing> {
    let mut cursor = std::io::Cursor::new(bytes);
    let loaded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        ::dxf::Drawing::load(&mut cursor)
    }));
    let d = match loaded {
        Ok(Ok(d)) => d,
        Ok(Err(e)) => {
            return Err(Error::parse(format!("not a readable DXF file: {e}"))
                .hint("the file may be truncated, or not a DXF"))
        }
        Err(_) => {
            return Err(Error::parse(
                "not a readable DXF file: the DXF reader failed on it",
            ))
        }
    };
    let (scale, unit) = unit_scale(d.header.default_drawing_units);
    let units = match scale {
        Some(_) => format!("{unit} ($INSUNITS)"),
        None => format!("unitless, read as {} mm per unit", opts.unitless_scale),
    };
    let scale = scale.unwrap_or(opts.unitless_scale);
    let mut r = Reader {
        opts,
        layer_colors: d
            .layers()
            .filter_map(|l| l.color.index().map(|i| (l.name.clone(), Color::Aci(i))))
            .collect(),
        blocks: d
            .blocks()
            .map(|b| (b.name.to_ascii_uppercase(), b))
            .collect(),
        pieces: Vec::new(),
        skipped: HashMap::new(),
        warnings: Vec::new(),
        stack: Vec::new(),
    };
    let top = Inherit {
        m: DAffine2::from_scale(DVec2::splat(scale)),
        layer: None,
        color: None,
        block: None,
    };
    for e in d.entities() {
        r.entity(e, &top)?;
    }
    let mut warnings = r.warnings;
    let mut skipped: Vec<_> = r.skipped.into_iter().collect();
    skipped.sort();
    for (kind, (n, first)) in skipped {
        let what = if n == 1 { "entity" } else { "entities" };
        warnings.push(format!("{n} {kind} {what} skipped, first {first}"));
    }
    check_extent(&r.pieces, &units)?;
    Ok(Drawing::from_pieces(
        r.pieces,
        warnings,
        units,
        opts.join_tolerance,
    ))
}

/// What an entity takes from the INSERT it is drawn through.
#[derive(Clone)]
struct Inherit<'a> {
    /// Entity coordinates to millimetres in the drawing.
    m: DAffine2,
    layer: Option<String>,
    color: Option<Color>,
    /// The block and the insert, for messages.
    block: Option<(&'a str, String)>,
}

struct Reader<'a> {
    opts: &'a LoadOptions,
    layer_colors: HashMap<String, Color>,
    blocks: HashMap<String, &'a ::dxf::Block>,
    pieces: Vec<Shape>,
    /// Entity kinds skipped: how many, and the first one's description.
    skipped: HashMap<String, (usize, String)>,
    warnings: Vec<String>,
    /// Names of the blocks being inserted, outermost first.
    stack: Vec<String>,
}

fn kind_name(e: &EntityType) -> String {
    let dbg = format!("{e:?}");
    dbg.split(['(', ' ', '{'])
        .next()
        .unwrap_or("?")
        .to_ascii_uppercase()
}

fn xy(p: &::dxf::Point) -> DVec2 {
    DVec2::new(p.x, p.y)
}

/// The map from an entity's object coordinates to the XY plane for its extrusion
/// direction: identity for +Z, a mirror in X for −Z (the arbitrary axis rule gives the
/// OCS X axis (−1, 0, 0) there), `None` otherwise.
fn ocs(n: &::dxf::Vector) -> Option<DAffine2> {
    let len = (n.x * n.x + n.y * n.y + n.z * n.z).sqrt();
    if !(len.is_finite() && len > 0.0) || (n.x.abs() + n.y.abs()) > 1e-9 * len {
        return None;
    }
    Some(if n.z > 0.0 {
        DAffine2::IDENTITY
    } else {
        DAffine2::from_scale(DVec2::new(-1.0, 1.0))
    })
}

impl<'a> Reader<'a> {
    fn skip(&mut self, kind: String, what: String) {
        let e = self.skipped.entry(kind).or_insert((0, what));
        e.0 += 1;
    }

    fn entity(&mut self, e: &'a Entity, inh: &Inherit<'a>) -> Result<()> {
        let kind = kind_name(&e.specific);
        let mut source = format!("{kind} #{}", e.common.handle.as_string());
        if let Some((b, ins)) = &inh.block {
            source = format!("{source} in block `{b}` ({ins})");
        }
        if e.common.is_in_paper_space {
            self.skip(format!("paper-space {kind}"), source);
            return Ok(());
        }
        let layer = match (&inh.layer, e.common.layer.as_str()) {
            (Some(l), "0") => l.clone(),
            (_, l) => l.to_string(),
        };
        let color = if e.common.color_24_bit != 0 && !e.common.color.is_by_block() {
            let c = e.common.color_24_bit as u32;
            Some(Color::Rgb([(c >> 16) as u8, (c >> 8) as u8, c as u8]))
        } else if e.common.color.is_by_block() {
            inh.color
        } else if e.common.color.is_by_layer() {
            self.layer_colors.get(&layer).copied()
        } else {
            e.common.color.index().map(Color::Aci)
        };
        let tol = self.opts.tolerance;
        let mut local: Vec<Shape> = Vec::new();
        let plane = |n: &::dxf::Vector, me: &mut Self| -> Option<DAffine2> {
            let o = ocs(n);
            if o.is_none() {
                me.skip(format!("{kind} not in the XY plane"), source.clone());
            }
            o
        };
        let mut with_m: Option<DAffine2> = Some(DAffine2::IDENTITY);
        match &e.specific {
            EntityType::Line(l) => local.push(Shape::new(
                vec![Vertex::line(xy(&l.p1)), Vertex::line(xy(&l.p2))],
                false,
                &layer,
                source.clone(),
            )),
            EntityType::Circle(c) => {
                with_m = plane(&c.normal, self);
                if !(c.radius.is_finite() && c.radius > 0.0) {
                    self.skip(format!("{kind} of no radius"), source.clone());
                } else {
                    local.push(Shape::circle(xy(&c.center), c.radius, &layer, source.clone()));
                }
            }
            EntityType::Arc(a) => {
                with_m = plane(&a.normal, self);
                if !(a.radius.is_finite()
                    && a.radius > 0.0
                    && a.start_angle.is_finite()
                    && a.end_angle.is_finite())
                {
                    self.skip(format!("{kind} of no radius"), source.clone());
                } else {
                    let a0 = a.start_angle.to_radians();
                    let mut sweep = (a.end_angle - a.start_angle).rem_euclid(360.0).to_radians();
                    if sweep <= 1e-12 {
                        sweep = TAU;
                    }
                    let c = xy(&a.center);
                    let at = |t: f64| c + a.radius * DVec2::new(t.cos(), t.sin());
                    // Arcs of more than half a turn in two halves (bulges stay ≤ 1).
                    let n = if sweep > std::f64::consts::PI { 2 } else { 1 };
                    let step = sweep / n as f64;
                    let mut v: Vec<Vertex> = (0..n)
                        .map(|i| Vertex {
                            p: at(a0 + step * i as f64),
                            bulge: (step / 4.0).tan(),
                        })
                        .collect();
                    v.push(Vertex::line(at(a0 + sweep)));
                    local.push(Shape::new(v, false, &layer, source.clone()));
                }
            }
            EntityType::LwPolyline(p) => {
                with_m = plane(&p.extrusion_direction, self);
                let v: Vec<Vertex> = p
                    .vertices
                    .iter()
                    .map(|q| Vertex {
                        p: DVec2::new(q.x, q.y),
                        bulge: q.bulge,
                    })
                    .collect();
                local.push(Shape::new(v, p.is_closed(), &layer, source.clone()));
            }
            EntityType::Polyline(p) => {
                if p.is_polyface_mesh() || p.is_3d_polygon_mesh() {
                    self.skip(format!("{kind} mesh"), source.clone());
                } else {
                    with_m = plane(&p.normal, self);
                    let v: Vec<Vertex> = p
                        .vertices()
                        .filter(|q| !q.is_spline_frame_control_point())
                        .map(|q| Vertex {
                            p: xy(&q.location),
                            bulge: q.bulge,
                        })
                        .collect();
                    local.push(Shape::new(v, p.is_closed(), &layer, source.clone()));
                }
            }
            EntityType::Spline(s) => match spline(s, tol) {
                // a closed spline ends where it starts: chaining closes it
                Ok(v) => local.push(Shape::new(v, false, &layer, source.clone())),
                Err(why) => self.warnings.push(format!("{source} on layer `{layer}` skipped: {why}")),
            },
            EntityType::Ellipse(el) => match ellipse(el, tol) {
                Some(v) => local.push(Shape::new(v, false, &layer, source.clone())),
                None => self.warnings.push(format!(
                    "{source} on layer `{layer}` skipped: the ellipse is degenerate or not in the XY plane"
                )),
            },
            EntityType::Insert(ins) => {
                let Some(o) = plane(&ins.extrusion_direction, self) else {
                    return Ok(());
                };
                return self.insert(ins, &o, &layer, color, source, inh);
            }
            _ => {
                self.skip(kind.clone(), source.clone());
            }
        }
        let Some(o) = with_m else { return Ok(()) };
        let m = inh.m * o;
        for mut s in local {
            if s.vertices
                .iter()
                .any(|v| !(v.p.is_finite() && v.bulge.is_finite()))
            {
                self.warnings.push(format!(
                    "{} on layer `{layer}` skipped: a coordinate is not a number",
                    s.source
                ));
                continue;
            }
            s.color = color;
            self.pieces.push(s.transformed(&m, tol));
            if self.pieces.len() > self.opts.max_shapes {
                return Err(Error::invalid(format!(
                    "the drawing makes more than {} shapes (at {})",
                    self.opts.max_shapes, s.source
                ))
                .hint("block inserts multiply the entities of their blocks"));
            }
        }
        Ok(())
    }

    fn insert(
        &mut self,
        ins: &'a ::dxf::entities::Insert,
        o: &DAffine2,
        layer: &str,
        color: Option<Color>,
        source: String,
        inh: &Inherit<'a>,
    ) -> Result<()> {
        let key = ins.name.to_ascii_uppercase();
        let Some(block) = self.blocks.get(&key).copied() else {
            self.warnings.push(format!(
                "{source} on layer `{layer}` inserts block `{}`, which the drawing does not define: skipped",
                ins.name
            ));
            return Ok(());
        };
        if self.stack.contains(&key) || self.stack.len() >= MAX_DEPTH {
            return Err(Error::invalid(format!(
                "{source} inserts block `{}` inside itself (or nests blocks deeper than {MAX_DEPTH})",
                ins.name
            )));
        }
        let (sx, sy) = (ins.x_scale_factor, ins.y_scale_factor);
        if !(sx.is_finite() && sy.is_finite() && sx != 0.0 && sy != 0.0 && ins.rotation.is_finite())
        {
            self.warnings.push(format!(
                "{source} on layer `{layer}` has a zero or invalid scale or rotation: skipped"
            ));
            return Ok(());
        }
        let rot = DMat2::from_angle(ins.rotation.to_radians());
        let (cols, rows) = (ins.column_count.max(1), ins.row_count.max(1));
        if cols as usize * rows as usize > self.opts.max_shapes {
            return Err(Error::invalid(format!(
                "{source} is an array of {cols} × {rows} inserts"
            )));
        }
        let base = xy(&block.base_point);
        self.stack.push(key);
        for c in 0..cols {
            for r in 0..rows {
                let offset =
                    rot * DVec2::new(c as f64 * ins.column_spacing, r as f64 * ins.row_spacing);
                // location · rotation · scale · (−base point), in the insert's OCS
                let local = DAffine2::from_translation(xy(&ins.location) + offset)
                    * DAffine2::from_mat2(rot)
                    * DAffine2::from_scale(DVec2::new(sx, sy))
                    * DAffine2::from_translation(-base);
                let child = Inherit {
                    m: inh.m * *o * local,
                    layer: Some(layer.to_string()),
                    color,
                    block: Some((block.name.as_str(), source.clone())),
                };
                for e in &block.entities {
                    self.entity(e, &child)?;
                }
            }
        }
        self.stack.pop();
        Ok(())
    }
}

/// Lines and arcs of a SPLINE (XY only) within `tol`.
fn spline(s: &::dxf::entities::Spline, tol: f64) -> std::result::Result<Vec<Vertex>, String> {
    let p = s.degree_of_curve;
    let cps: Vec<DVec2> = s.control_points.iter().map(xy).collect();
    if cps.is_empty() {
        let fit: Vec<DVec2> = s.fit_points.iter().map(xy).collect();
        if fit.len() < 2 || fit.iter().any(|q| !q.is_finite()) {
            return Err("it has neither control points nor two fit points".into());
        }
        return Ok(fit_points(&fit, false, tol));
    }
    let n = cps.len();
    if p < 1 || p as usize >= n || p > 25 {
        return Err(format!("degree {p} does not fit {n} control points"));
    }
    let p = p as usize;
    let knots = &s.knot_values;
    if knots.len() != n + p + 1
        || knots
            .windows(2)
            .any(|w| !(w[0].is_finite() && w[1] >= w[0]))
    {
        return Err(format!(
            "{} knots for {n} control points of degree {p} (needs {} in order)",
            knots.len(),
            n + p + 1
        ));
    }
    let w: Vec<f64> = if s.weight_values.len() == n {
        s.weight_values.clone()
    } else {
        vec![1.0; n]
    };
    if w.iter().any(|x| !(x.is_finite() && *x > 0.0)) || cps.iter().any(|q| !q.is_finite()) {
        return Err("a weight or control point is not a positive finite number".into());
    }
    let (t0, t1) = (knots[p], knots[n]);
    if !(t0.is_finite() && t1 > t0) {
        return Err("its knot range is empty".into());
    }
    let spans = knots[p..=n].windows(2).filter(|k| k[1] > k[0]).count();
    let eval = |t: f64| de_boor(t, p, knots, &cps, &w);
    fit_curve(&eval, t0, t1, spans * 4, false, tol).ok_or_else(|| {
        format!(
            "it needs more than {} points to follow within {tol} mm",
            super::MAX_CURVE_POINTS
        )
    })
}

/// The point at `t` of the rational B-spline (de Boor's algorithm in homogeneous
/// coordinates).
fn de_boor(t: f64, p: usize, u: &[f64], cps: &[DVec2], w: &[f64]) -> DVec2 {
    let n = cps.len();
    // the span k with u[k] <= t < u[k+1], within [p, n-1]
    let mut k = p;
    while k + 1 < n && u[k + 1] <= t {
        k += 1;
    }
    let mut d: Vec<glam::DVec3> = (0..=p)
        .map(|j| {
            let i = j + k - p;
            (cps[i] * w[i]).extend(w[i])
        })
        .collect();
    for r in 1..=p {
        for j in (r..=p).rev() {
            let i = j + k - p;
            let den = u[i + p + 1 - r] - u[i];
            let a = if den > 0.0 { (t - u[i]) / den } else { 0.0 };
            d[j] = d[j - 1] * (1.0 - a) + d[j] * a;
        }
    }
    let h = d[p];
    DVec2::new(h.x / h.z, h.y / h.z)
}

/// Lines and arcs of an ELLIPSE (centre and major axis in world coordinates).
fn ellipse(e: &::dxf::entities::Ellipse, tol: f64) -> Option<Vec<Vertex>> {
    let nz = ocs(&e.normal).map(|o| o.matrix2.x_axis.x)?;
    let c = xy(&e.center);
    let major = DVec2::new(e.major_axis.x, e.major_axis.y);
    let minor = DVec2::new(-major.y, major.x) * e.minor_axis_ratio * nz;
    if !(major.length() > 0.0 && e.minor_axis_ratio > 0.0 && c.is_finite() && minor.is_finite()) {
        return None;
    }
    let t0 = e.start_parameter;
    let mut sweep = (e.end_parameter - e.start_parameter).rem_euclid(TAU);
    if !sweep.is_finite() {
        return None;
    }
    if sweep <= 1e-12 {
        sweep = TAU;
    }
    let f = |t: f64| c + major * t.cos() + minor * t.sin();
    fit_curve(&f, t0, t0 + sweep, 16, false, tol)
}
