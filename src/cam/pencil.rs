//! Pencil passes: the cutter runs along the model's concave corners and edges, where it
//! touches the surface at two places at once (a double contact).
//!
//! The drop-cutter is sampled on a grid. Between two neighbouring samples the contact
//! point jumps — it moves more than twice as far as the cutter did, and the facets it
//! rests on turn by more than `min_angle` — only where the cutter crosses such a corner:
//! on one side it rests on one face, on the other side on the other (over a convex edge
//! the contact stays on the edge and moves less than the cutter). The crossing is found
//! by bisection between the two samples, the crossings are chained into passes, and each
//! pass vertex is a drop-cutter location (the passes are densified to half the sample so
//! no straight move strays far from the surface it follows).
//!
//! With `rest = "previous"` only the parts of the passes are kept where the cutter would
//! cut more than `rest_threshold` of the stock the operations before left, at any
//! densified vertex: the cutter's surface (from [`crate::tool::Cutter::height_at`]) is
//! compared with the top of every dexel column within its radius.
//!
//! Job keys (`kind = "pencil"`): `sample` (mm, default a sixth of the tool radius, at
//! most 0.5), `min_angle` (degrees between the two faces' normals, default 10),
//! `min_length` (mm, shorter passes are dropped; default the tool radius),
//! `stock_to_leave` (mm), `tolerance` (mm), `bounds` ([xmin, ymin, xmax, ymax], default
//! the model's bounds), `rest`, `rest_threshold`, `rest_resolution` (see
//! [`super::rest`]).

use super::dropcutter::{grid_axis, Contact};
use super::linking::Pass;
use super::raster::{link, prepare, LineSampler};
use super::rest::{RestKeys, RestReport, RestSource};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::{Aabb2, DVec2, DVec3};
use crate::sim::DexelStock;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PencilParams {
    sample: Option<f64>,
    #[serde(default = "ten")]
    min_angle: f64,
    min_length: Option<f64>,
    #[serde(default)]
    stock_to_leave: f64,
    tolerance: Option<f64>,
    bounds: Option<[f64; 4]>,
    #[serde(default)]
    rest: RestSource,
    rest_threshold: Option<f64>,
    rest_resolution: Option<f64>,
}

fn ten() -> f64 {
    10.0
}

/// The pencil strategy (`kind = "pencil"`) on the whole model.
pub fn pencil(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    pencil_on(ctx, None, table)
}

/// The pencil strategy; with `rest = "previous"`, only where the stock `rest` still holds
/// material for the cutter to cut.
pub fn pencil_on(
    ctx: &CamContext,
    rest: Option<&DexelStock>,
    table: &toml::Table,
) -> Result<OperationOutput> {
    let p: PencilParams = params(table)?;
    let keys = RestKeys::check(p.rest, p.rest_threshold, p.rest_resolution, rest)?;
    let prep = prepare(ctx, p.stock_to_leave)?;
    let surface = super::dropcutter::DropSurface::new(prep.mesh, &prep.bvh, prep.cutter)?;
    let r = ctx.tool.cutter.radius();
    let positive = |name: &str, v: Option<f64>, default: f64| -> Result<f64> {
        match v {
            Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::invalid(format!(
                "`{name}` must be a positive number of mm, not {x}"
            ))),
            Some(x) => Ok(x),
            None => Ok(default),
        }
    };
    let sample = positive("sample", p.sample, (r / 6.0).min(0.5))?;
    let tol = positive("tolerance", p.tolerance, ctx.tolerances.chordal)?;
    let min_length = positive("min_length", p.min_length, r)?;
    if !(p.min_angle.is_finite() && p.min_angle > 0.0 && p.min_angle < 180.0) {
        return Err(Error::invalid(format!(
            "`min_angle` must lie between 0 and 180 degrees, not {}",
            p.min_angle
        )));
    }
    let mb = prep.mesh.bounds();
    let area = super::bounds_area(p.bounds, mb.xy())?;
    let sampler = LineSampler {
        surface,
        lift: prep.lift,
        floor_z: f64::NEG_INFINITY,
        tolerance: tol,
        min_segment: (sample / 64.0).max(1e-3),
    };
    let mut report = OperationReport {
        warnings: prep.warnings.clone(),
        ..Default::default()
    };

    // Drops on the grid, then the crossings of every grid edge with a double contact.
    let xs = grid_axis(area.min.x, area.max.x, sample);
    let ys = grid_axis(area.min.y, area.max.y, sample);
    let points: Vec<DVec2> = ys
        .iter()
        .flat_map(|&y| xs.iter().map(move |&x| DVec2::new(x, y)))
        .collect();
    let contacts = sampler.surface.drop_many(&points);
    ctx.progress.check()?;
    let cos_min = p.min_angle.to_radians().cos();
    let normal = |c: &Contact| prep.mesh.face_normal(c.triangle as usize);
    let double = |a: DVec2, ca: &Contact, b: DVec2, cb: &Contact| -> bool {
        ca.is_some()
            && cb.is_some()
            && ca.point.distance(cb.point) > 2.0 * a.distance(b)
            && normal(ca).dot(normal(cb)) < cos_min
    };
    let nx = xs.len();
    let mut crossings: Vec<DVec3> = Vec::new();
    for j in 0..ys.len() {
        for i in 0..nx {
            let k = j * nx + i;
            for n in [
                (i + 1 < nx).then_some(k + 1),
                (j + 1 < ys.len()).then(|| k + nx),
            ]
            .into_iter()
            .flatten()
            {
                if double(points[k], &contacts[k], points[n], &contacts[n]) {
                    crossings.push(bisect(&sampler, points[k], contacts[k], points[n]));
                }
            }
        }
    }
    let chains = chain(&crossings, 0.25 * sample, 2.5 * sample);

    // Each chain as drop-cutter locations every half sample; rest filtering per vertex.
    let mut found = rest
        .filter(|_| keys.source == RestSource::Previous)
        .map(|s| PencilRest::new(s, keys.threshold));
    let mut passes = Vec::new();
    let mut total = 0.0;
    for c in &chains {
        let dense = densify(&sampler, c, 0.5 * sample);
        let runs: Vec<Vec<DVec3>> = match &mut found {
            Some(f) => f.keep(&dense, ctx.tool),
            None => vec![dense],
        };
        for run in runs {
            let len: f64 = run.windows(2).map(|w| w[0].distance(w[1])).sum();
            if len >= min_length {
                total += len;
                passes.push(Pass::polyline(&run));
            }
        }
    }
    let mut section = link(
        ctx,
        &sampler,
        &passes,
        2.0 * r,
        ctx.tolerances.arc_fit,
        &mut report,
    );
    section.name = "pencil".into();
    if passes.is_empty() {
        report.warnings.push(if found.is_some() {
            "no concave corner holds rest material thicker than the threshold: nothing to cut"
                .into()
        } else {
            format!(
                "no concave corner sharper than the D{} cutter (faces turning by more than {}°) found",
                2.0 * r,
                p.min_angle
            )
        });
    } else {
        report.warnings.push(format!(
            "{} pencil pass(es), {total:.1} mm along concave corners",
            passes.len()
        ));
    }
    if let Some(f) = found {
        report.rest = Some(f.finish());
    }
    Ok(OperationOutput { section, report })
}

/// The cutter location on the segment `a`–`b` where the contact leaves the face it has at
/// `a` (bisection to a thousandth of the segment).
fn bisect(sampler: &LineSampler, a: DVec2, ca: Contact, b: DVec2) -> DVec3 {
    let (mut lo, mut hi) = (0.0, 1.0);
    let near_a = |c: &Contact, mid: DVec2| {
        c.point.truncate().distance(ca.point.truncate()) <= 2.0 * mid.distance(a) + 1e-9
    };
    for _ in 0..10 {
        let t = 0.5 * (lo + hi);
        let q = a.lerp(b, t);
        let (_, c) = sampler.at(q);
        if c.is_some() && near_a(&c, q) {
            lo = t;
        } else {
            hi = t;
        }
    }
    sampler.at(a.lerp(b, 0.5 * (lo + hi))).0
}

/// Chains points into polylines: points closer than `merge` are one, neighbours within
/// `link` are joined, greedily by nearest, in both directions from each start.
fn chain(points: &[DVec3], merge: f64, link: f64) -> Vec<Vec<DVec3>> {
    let mut pts: Vec<DVec3> = Vec::new();
    for &p in points {
        if pts
            .iter()
            .rev()
            .take(64)
            .all(|q| q.truncate().distance(p.truncate()) > merge)
        {
            pts.push(p);
        }
    }
    let cell = link;
    let key = |p: DVec3| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (k, &p) in pts.iter().enumerate() {
        grid.entry(key(p)).or_default().push(k);
    }
    let mut used = vec![false; pts.len()];
    let nearest = |p: DVec3, used: &[bool], dir: Option<DVec2>| -> Option<usize> {
        let (cx, cy) = key(p);
        let mut best: Option<(f64, usize)> = None;
        for dy in -1..=1 {
            for dx in -1..=1 {
                for &k in grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let d = pts[k].truncate() - p.truncate();
                    let len = d.length();
                    if used[k] || len > link {
                        continue;
                    }
                    // Going on, not back: a turn of more than 90° is another chain.
                    if dir.is_some_and(|t| d.dot(t) <= 0.0) {
                        continue;
                    }
                    if best.is_none_or(|(b, _)| len < b) {
                        best = Some((len, k));
                    }
                }
            }
        }
        best.map(|(_, k)| k)
    };
    let grow = |from: DVec3, mut dir: Option<DVec2>, used: &mut Vec<bool>| {
        let (mut line, mut tip) = (Vec::new(), from);
        while let Some(k) = nearest(tip, used, dir) {
            used[k] = true;
            dir = Some((pts[k] - tip).truncate());
            tip = pts[k];
            line.push(tip);
        }
        line
    };
    let mut chains = Vec::new();
    for start in 0..pts.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let forward = grow(pts[start], None, &mut used);
        let away = forward.first().map(|q| (pts[start] - *q).truncate());
        let mut line = grow(pts[start], away, &mut used);
        line.reverse();
        line.push(pts[start]);
        line.extend(forward);
        if line.len() >= 2 {
            chains.push(line);
        }
    }
    chains
}

/// The chain through drop-cutter locations at most `step` apart.
fn densify(sampler: &LineSampler, chain: &[DVec3], step: f64) -> Vec<DVec3> {
    let mut out = vec![chain[0]];
    for w in chain.windows(2) {
        let (a, b) = (w[0].truncate(), w[1].truncate());
        let n = (a.distance(b) / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            out.push(sampler.at(a.lerp(b, k as f64 / n as f64)).0);
        }
    }
    out
}

/// The rest test of a pencil operation: where the cutter would still cut material.
struct PencilRest<'a> {
    stock: &'a DexelStock,
    threshold: f64,
    /// Per cell: material above the cutter at the kept locations (mm), most found.
    excess: Vec<f64>,
    z_lo: Vec<f64>,
    z_hi: Vec<f64>,
}

impl<'a> PencilRest<'a> {
    fn new(stock: &'a DexelStock, threshold: f64) -> Self {
        let n = stock.grid.cells();
        PencilRest {
            stock,
            threshold,
            excess: vec![0.0; n],
            z_lo: vec![f64::INFINITY; n],
            z_hi: vec![f64::NEG_INFINITY; n],
        }
    }

    /// Material (mm) above the cutter at tip `p` in the columns within its radius, noted
    /// per cell; true when any is thicker than the threshold.
    fn cuts(&mut self, p: DVec3, tool: &crate::tool::Tool) -> bool {
        let g = self.stock.grid;
        let r = tool.cutter.radius();
        let (i0, i1) = g.x_range(p.x - r, p.x + r);
        let (j0, j1) = g.y_range(p.y - r, p.y + r);
        let mut any = false;
        for j in j0..j1 {
            for i in i0..i1 {
                let c = g.center(i, j);
                let d = c.distance(p.truncate());
                let Some(h) = tool.cutter.height_at(d) else {
                    continue;
                };
                let surface = p.z + h;
                let Some(top) = self.stock.top(i, j) else {
                    continue;
                };
                let e = top - surface;
                if e > self.threshold {
                    any = true;
                    let k = j * g.nx + i;
                    self.excess[k] = self.excess[k].max(e);
                    self.z_lo[k] = self.z_lo[k].min(surface);
                    self.z_hi[k] = self.z_hi[k].max(top);
                }
            }
        }
        any
    }

    /// The runs of `dense` where the cutter cuts rest material, each with one location
    /// more at either end.
    fn keep(&mut self, dense: &[DVec3], tool: &crate::tool::Tool) -> Vec<Vec<DVec3>> {
        let hit: Vec<bool> = dense.iter().map(|&p| self.cuts(p, tool)).collect();
        let mut runs = Vec::new();
        let mut k = 0;
        while k < dense.len() {
            if !hit[k] {
                k += 1;
                continue;
            }
            let start = k.saturating_sub(1);
            while k < dense.len() && hit[k] {
                k += 1;
            }
            let end = (k + 1).min(dense.len());
            runs.push(dense[start..end].to_vec());
        }
        runs
    }

    fn finish(self) -> RestReport {
        let g = self.stock.grid;
        let a = g.cell_area();
        let cells: Vec<usize> = (0..g.cells()).filter(|&k| self.excess[k] > 0.0).collect();
        let mut b = Aabb2::EMPTY;
        let (mut zl, mut zh) = (f64::INFINITY, f64::NEG_INFINITY);
        for &k in &cells {
            let lo = g.origin + DVec2::new((k % g.nx) as f64, (k / g.nx) as f64) * g.resolution;
            b.grow(lo);
            b.grow(lo + DVec2::splat(g.resolution));
            zl = zl.min(self.z_lo[k]);
            zh = zh.max(self.z_hi[k]);
        }
        let volume: f64 = cells.iter().map(|&k| self.excess[k] * a).sum();
        let area = cells.len() as f64 * a;
        RestReport {
            threshold_mm: self.threshold,
            resolution_mm: g.resolution,
            area_mm2: area,
            volume_mm3: volume,
            patches: if cells.is_empty() {
                Vec::new()
            } else {
                vec![super::rest::RestPatch {
                    bounds: [b.min.x, b.min.y, b.max.x, b.max.y],
                    z_range: [zl, zh],
                    area_mm2: area,
                    volume_mm3: volume,
                }]
            },
            patch_count: usize::from(!cells.is_empty()),
            ..Default::default()
        }
    }
}
