//! Where the 2D area of a profile or pocket comes from: a region written in the job, the
//! pockets of the model at a level, a slice of the model, or its silhouette. Shared by
//! `profile`, `pocket` and `zlevel`.
//!
//! A region in a job file is a table (`region = { ... }`) with one boundary:
//! - `rectangle = [x0, y0, x1, y1]`, optionally `corner_radius` (mm);
//! - `circle = [cx, cy, r]`;
//! - `polygon = [[x, y], ...]` (any orientation; a self-intersecting polygon is read by
//!   the non-zero rule and a warning says so);
//!
//! and optional islands: `islands = [[[x, y], ...], ...]` (polygons) and
//! `island_circles = [[cx, cy, r], ...]`.
//!
//! Geometry from the job's drawing ([`Selection`]): an operation's `layer` (a name or a
//! list of names) and `color` (an ACI number, `"#rrggbb"`, or a list of them) pick the
//! shapes it takes; an operation that gives either, or that has no `region` in a job with
//! a drawing and no model, takes its geometry from the drawing. Closed shapes nest into a
//! region (a shape inside another is an island); open chains serve `engrave` only.

use crate::error::{Error, Result};
use crate::geom::drawing::{Color, Drawing, Shape};
use crate::geom::region::{Contour, Region};
use crate::geom::slice::{SliceIndex, SliceOptions};
use crate::geom::{DVec2, Mesh};
use serde::Deserialize;

/// A region as written in a job file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AreaSpec {
    pub rectangle: Option<[f64; 4]>,
    pub corner_radius: Option<f64>,
    pub circle: Option<[f64; 3]>,
    pub polygon: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub islands: Vec<Vec<[f64; 2]>>,
    #[serde(default)]
    pub island_circles: Vec<[f64; 3]>,
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// True when two non-adjacent edges of the closed polygon cross.
pub fn self_intersects(pts: &[DVec2]) -> bool {
    let n = pts.len();
    let cross = |a: DVec2, b: DVec2, c: DVec2, d: DVec2| {
        let d1 = (b - a).perp_dot(c - a);
        let d2 = (b - a).perp_dot(d - a);
        let d3 = (d - c).perp_dot(a - c);
        let d4 = (d - c).perp_dot(b - c);
        d1 * d2 < 0.0 && d3 * d4 < 0.0
    };
    for i in 0..n {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue;
            }
            if cross(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]) {
                return true;
            }
        }
    }
    false
}

impl AreaSpec {
    /// The region, with warnings about what was repaired.
    pub fn to_region(&self, warnings: &mut Vec<String>) -> Result<Region> {
        let mut outer: Option<Contour> = None;
        let mut count = 0;
        if let Some(r) = self.rectangle {
            count += 1;
            if !finite(&r) || r[2] <= r[0] || r[3] <= r[1] {
                return Err(Error::invalid(format!(
                    "region rectangle {r:?} needs x0 < x1 and y0 < y1"
                )));
            }
            let (a, b) = (DVec2::new(r[0], r[1]), DVec2::new(r[2], r[3]));
            outer = Some(match self.corner_radius {
                Some(cr) if cr > 0.0 => Contour::rounded_rectangle(a, b, cr),
                Some(cr) if cr < 0.0 => {
                    return Err(Error::invalid("corner_radius must not be negative"))
                }
                _ => Contour::rectangle(a, b),
            });
        }
        if let Some(c) = self.circle {
            count += 1;
            if !finite(&c) || c[2] <= 0.0 {
                return Err(Error::invalid(format!(
                    "region circle {c:?} needs a positive radius"
                )));
            }
            outer = Some(Contour::circle(DVec2::new(c[0], c[1]), c[2]));
        }
        let mut repaired: Option<Region> = None;
        if let Some(p) = &self.polygon {
            count += 1;
            let pts: Vec<DVec2> = p.iter().map(|q| DVec2::from_array(*q)).collect();
            if pts.len() < 3 || !p.iter().all(|q| finite(q)) {
                return Err(Error::invalid(
                    "a region polygon needs at least three finite points",
                ));
            }
            if self_intersects(&pts) {
                warnings.push(
                    "the region polygon crosses itself; it was read by the non-zero rule (the union of what it encloses)"
                        .into(),
                );
                repaired = Some(crate::geom::region::boolean::union_polylines(
                    std::slice::from_ref(&pts),
                ));
            }
            outer = Some(Contour::from_points(pts));
        }
        if count != 1 {
            return Err(Error::invalid(
                "a region needs exactly one of rectangle, circle or polygon",
            ));
        }
        let mut region =
            repaired.unwrap_or_else(|| Region::from_contour(outer.expect("one boundary")));
        let mut islands = Vec::new();
        for isl in &self.islands {
            let pts: Vec<DVec2> = isl.iter().map(|q| DVec2::from_array(*q)).collect();
            if pts.len() < 3 || !isl.iter().all(|q| finite(q)) {
                return Err(Error::invalid(
                    "an island polygon needs at least three finite points",
                ));
            }
            islands.push(Contour::from_points(pts));
        }
        for c in &self.island_circles {
            if !finite(c) || c[2] <= 0.0 {
                return Err(Error::invalid(format!(
                    "island circle {c:?} needs a positive radius"
                )));
            }
            islands.push(Contour::circle(DVec2::new(c[0], c[1]), c[2]));
        }
        if !islands.is_empty() {
            let isl = Region::from_loops(islands).normalized(1e-3);
            let out = region.difference(&isl);
            if (out.area() - (region.area() - isl.area())).abs() > 1e-3 * region.area().max(1.0) {
                warnings.push("islands reach outside the region or overlap its edge".into());
            }
            region = out;
        }
        if region.is_empty() {
            return Err(Error::invalid("the region is empty"));
        }
        Ok(region)
    }
}

/// One name or several.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T> OneOrMany<T> {
    /// The values, one or many.
    pub fn items(&self) -> &[T] {
        match self {
            OneOrMany::One(t) => std::slice::from_ref(t),
            OneOrMany::Many(v) => v,
        }
    }
}

/// A colour as an operation names it: an ACI number or `"#rrggbb"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ColorSpec {
    Index(i64),
    Hex(String),
}

impl ColorSpec {
    /// True when a shape of colour `c` has this colour (an ACI 1–7 also matches its RGB).
    fn matches(&self, c: Option<Color>) -> Result<bool> {
        let Some(c) = c else { return Ok(false) };
        match self {
            ColorSpec::Index(i) => Ok(c == Color::Aci(*i as u8) && (1..=255).contains(i)),
            ColorSpec::Hex(h) => {
                let hex = h.trim_start_matches('#');
                let v = u32::from_str_radix(hex, 16)
                    .ok()
                    .filter(|_| hex.len() == 6)
                    .ok_or_else(|| {
                        Error::invalid(format!("color `{h}` is not an ACI number or #rrggbb"))
                    })?;
                let rgb = [(v >> 16) as u8, (v >> 8) as u8, v as u8];
                Ok(c.rgb() == Some(rgb))
            }
        }
    }
}

/// Which shapes of the drawing an operation takes (`layer`, `color`).
#[derive(Debug, Clone, Default)]
pub struct Selection {
    pub layer: Option<OneOrMany<String>>,
    pub color: Option<OneOrMany<ColorSpec>>,
}

impl Selection {
    /// True when the operation names a layer or colour.
    pub fn is_set(&self) -> bool {
        self.layer.is_some() || self.color.is_some()
    }

    /// Whether the operation takes its geometry from the drawing: it names a layer or
    /// colour, or it gives no region and the job has a drawing but no model.
    pub fn applies(&self, ctx: &super::CamContext, has_region: bool) -> bool {
        self.is_set() || (!has_region && ctx.drawing.is_some() && ctx.model.is_none())
    }

    /// The selected shapes: an error when the job has no drawing or nothing matches
    /// (naming the layers the drawing has).
    pub fn shapes<'a>(&self, drawing: Option<&'a Drawing>) -> Result<Vec<&'a Shape>> {
        let Some(d) = drawing else {
            return Err(Error::invalid(
                "`layer` and `color` pick geometry from a drawing, and the job has none",
            )
            .hint("name one in the job: drawing = \"part.dxf\""));
        };
        let mut out = Vec::new();
        for s in &d.shapes {
            let layer_ok = self
                .layer
                .as_ref()
                .is_none_or(|l| l.items().iter().any(|n| n.eq_ignore_ascii_case(&s.layer)));
            let mut color_ok = self.color.is_none();
            for c in self.color.iter().flat_map(|c| c.items()) {
                color_ok |= c.matches(s.color)?;
            }
            if layer_ok && color_ok {
                out.push(s);
            }
        }
        if out.is_empty() {
            return Err(Error::invalid(format!(
                "no shape of the drawing is on {}",
                self.describe()
            ))
            .hint(format!("the drawing's layers: {}", d.layers().join(", "))));
        }
        Ok(out)
    }

    /// The closed shapes of the selection as one region (islands by nesting).
    pub fn region(&self, ctx: &super::CamContext, warnings: &mut Vec<String>) -> Result<Region> {
        let shapes = self.shapes(ctx.drawing)?;
        let open = shapes.iter().filter(|s| !s.closed).count();
        if open > 0 {
            warnings.push(format!(
                "{open} open chain(s) on {} left out: only closed shapes bound an area",
                self.describe()
            ));
        }
        let r = Drawing::region(&shapes, ctx.tolerances.chordal, warnings);
        if r.is_empty() {
            return Err(Error::invalid(format!(
                "the drawing has no closed shape on {}",
                self.describe()
            )));
        }
        Ok(r)
    }

    fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(l) = &self.layer {
            parts.push(format!("layer {}", l.items().join(", ")));
        }
        if let Some(c) = &self.color {
            let names: Vec<String> = c
                .items()
                .iter()
                .map(|c| match c {
                    ColorSpec::Index(i) => i.to_string(),
                    ColorSpec::Hex(h) => h.clone(),
                })
                .collect();
            parts.push(format!("color {}", names.join(", ")));
        }
        if parts.is_empty() {
            "any layer".into()
        } else {
            parts.join(" and ")
        }
    }
}

/// Slicing options for operations: gaps up to `tolerance` closed.
pub fn slice_options(tolerance: f64) -> SliceOptions {
    SliceOptions {
        gap_tolerance: tolerance.max(0.01),
        ..Default::default()
    }
}

/// A short text for notes about a slice with gaps or open chains at `z`.
pub fn slice_notes(level: &crate::geom::slice::SliceLevel, notes: &mut Vec<String>) {
    if level.open_chains > 0 {
        notes.push(format!(
            "the model is open at Z {:.3}: {} open section chains could not be closed and were left out",
            level.z, level.open_chains
        ));
    } else if level.gaps_closed > 0 {
        notes.push(format!(
            "the model has gaps at Z {:.3}: {} closed (largest {:.4} mm)",
            level.z, level.gaps_closed, level.max_gap
        ));
    }
}

/// The pockets of the model at height `z`: the areas without material just above `z`
/// that are enclosed by material (holes of the section), islands removed. Holes that go
/// through the whole model are left out when `skip_through` (they are for drilling).
pub fn model_pockets(
    index: &SliceIndex,
    z: f64,
    skip_through: bool,
    tolerance: f64,
    notes: &mut Vec<String>,
) -> Region {
    let opts = slice_options(tolerance);
    let level = index.slice(z + 1e-4, &opts);
    slice_notes(&level, notes);
    let mesh: &Mesh = index.mesh();
    let bottom = index.slice(mesh.bounds().min.z + 1e-4, &opts).region;
    let mut holes = Vec::new();
    for h in level.region.holes() {
        if skip_through {
            // A point just inside the hole loop (holes run clockwise: inside is right).
            let s = h.segments().next();
            if let Some(s) = s {
                let m = s.point_at(0.5);
                let probe = m - s.tangent_at(0.5).perp() * 1e-3;
                if !bottom.contains(probe) {
                    continue;
                }
            }
        }
        holes.push(h.reversed());
    }
    if holes.is_empty() {
        return Region::new();
    }
    Region::from_loops(holes).difference(&level.region)
}

/// Height variation (mm) within which an up-facing triangle is a flat: a floor or a ledge
/// is modelled level, while a near-level facet of a freeform surface (a hilltop of a
/// terrain) is not a floor, and must not add a level of its own.
pub const FLAT_WITHIN: f64 = 1e-3;

/// Step-down levels from `top` to `bottom` (as [`super::linking::levels`]) plus the Z of
/// every flat up-facing area of `mesh` between them (its corners within [`FLAT_WITHIN`]),
/// raised by `axial_stock`: so that a floor, a ledge or an island's top between two
/// step-downs is cut at its own height. Highest first.
pub fn levels_with_flats(
    mesh: &Mesh,
    top: f64,
    bottom: f64,
    step: f64,
    axial_stock: f64,
) -> Vec<f64> {
    let mut zs = super::linking::levels(top, bottom, step);
    for (t, n) in mesh.face_normals().iter().enumerate() {
        let c = mesh.corners(t);
        let (lo, hi) = c
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.z), hi.max(p.z))
            });
        if n.z > 0.0 && hi - lo <= FLAT_WITHIN {
            let z = c[0].z + axial_stock;
            if z < top - 1e-6 && z > bottom + 1e-6 {
                zs.push(z);
            }
        }
    }
    zs.sort_by(|a, b| b.total_cmp(a));
    zs.dedup_by(|a, b| (*a - *b).abs() < 1e-3);
    zs
}

/// Arcs recovered from flattened geometry within `tolerance`, so that toolpaths get G2/G3
/// where the part is round.
pub fn fit_arcs(region: &Region, tolerance: f64) -> Region {
    crate::geom::arcfit::fit_region(region, &crate::geom::arcfit::ArcFitOptions::new(tolerance))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pocket_block_pockets_above_and_below_the_floor() {
        let m = crate::geom::extrude::pocket_block(64);
        let idx = SliceIndex::new(&m);
        let mut notes = Vec::new();
        let above = model_pockets(&idx, 20.0, true, 0.01, &mut notes);
        // 40 x 30 with R5 corners drawn with 16 chords per quarter.
        let a64 = 32.0 * 25.0 * (std::f64::consts::TAU / 64.0).sin();
        assert!(
            (above.area() - (1100.0 + a64)).abs() < 1e-3,
            "{}",
            above.area()
        );
        let at_floor = model_pockets(&idx, 15.0, true, 0.01, &mut notes);
        assert!((at_floor.area() - above.area()).abs() < 1e-6);
        let below = model_pockets(&idx, 10.0, true, 0.01, &mut notes);
        assert!(below.is_empty());
        let with_hole = model_pockets(&idx, 10.0, false, 0.01, &mut notes);
        assert!((with_hole.area() - a64).abs() < 1e-3);
        assert!(notes.is_empty());
    }

    #[test]
    fn region_specs_build_and_refuse() {
        let mut w = Vec::new();
        let spec: AreaSpec = toml::from_str(
            "rectangle = [0.0, 0.0, 40.0, 30.0]\ncorner_radius = 5.0\nisland_circles = [[20.0, 15.0, 4.0]]",
        )
        .unwrap();
        let r = spec.to_region(&mut w).unwrap();
        let want = 1200.0 - (4.0 - std::f64::consts::PI) * 25.0 - std::f64::consts::PI * 16.0;
        assert!((r.area() - want).abs() < 0.05, "{}", r.area());
        assert!(w.is_empty());
        let bow: AreaSpec =
            toml::from_str("polygon = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]]")
                .unwrap();
        let r = bow.to_region(&mut w).unwrap();
        assert_eq!(w.len(), 1);
        assert!((r.area() - 50.0).abs() < 1e-6, "{}", r.area());
        let none: AreaSpec = toml::from_str("islands = []").unwrap();
        assert!(none.to_region(&mut w).is_err());
    }
}
