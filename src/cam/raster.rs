//! Raster (parallel) finishing: the cutter follows straight lines at an angle, riding the
//! drop-cutter surface of the model.
//!
//! Lines are `stepover` apart (given, or computed from a scallop height). Along each line
//! the drop-cutter is sampled at `sample` spacing, then every segment between two samples
//! is checked at its quarter points: where the surface strays from the chord by more
//! than half the chordal tolerance (above it: the straight move would cut into the part),
//! the segment is split and checked again, down to `min_segment`. The half leaves room for
//! what lies between the check points; it is a sampled check, not a swept-volume proof. The passes are limited to a
//! boundary (the model's bounds, its silhouette, the stock, a rectangle or a polygon) and
//! to a range of surface slopes, and may leave stock on the surface.
//!
//! Job keys (all optional but one of `stepover` / `scallop`):
//! `angle` (degrees, 0 = along X), `pattern` ("zigzag" | "one_way"), `stepover` (mm),
//! `scallop` (mm), `sample` (mm), `tolerance` (mm, default: the job's chordal tolerance),
//! `min_segment` (mm), `stock_to_leave` (mm), `boundary` ("model" | "silhouette" |
//! "stock"), `bounds` ([xmin, ymin, xmax, ymax]), `region` ([[x, y], …]), `min_slope` and
//! `max_slope` (degrees from horizontal, of the facet the cutter touches), `floor_z`
//! (where nothing is under the cutter; default the model's bottom).

use super::dropcutter::{grid_axis, Contact, DropCutter, DropSurface};
use super::linking::{Cleared, Entry, LinkParams, Linker, Pass};
use super::{CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::bvh::Bvh;
use crate::geom::region::{Contour, Region};
use crate::geom::{Aabb2, DVec2, DVec3, Mesh};
use crate::toolpath::{fit_moves, Move, Section};
use rayon::prelude::*;
use serde::Deserialize;

/// Order of the lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// Every other line reversed: no travel back between lines.
    #[default]
    Zigzag,
    /// Every line in the same direction (climb or conventional throughout).
    OneWay,
}

/// Which area the passes cover (the cutter's axis stays inside it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryKind {
    /// The model's XY bounding box.
    #[default]
    Model,
    /// Where the model is under the cutter's axis (its XY shadow).
    Silhouette,
    /// The stock's XY bounds.
    Stock,
}

/// Parameters of a raster operation.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RasterParams {
    #[serde(default)]
    pub angle: f64,
    #[serde(default)]
    pub pattern: Pattern,
    pub stepover: Option<f64>,
    pub scallop: Option<f64>,
    pub sample: Option<f64>,
    pub tolerance: Option<f64>,
    pub min_segment: Option<f64>,
    #[serde(default)]
    pub stock_to_leave: f64,
    #[serde(default)]
    pub boundary: BoundaryKind,
    pub bounds: Option<[f64; 4]>,
    pub region: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub min_slope: f64,
    #[serde(default = "ninety")]
    pub max_slope: f64,
    pub floor_z: Option<f64>,
}

fn ninety() -> f64 {
    90.0
}

/// Step-over that leaves scallops of height `h` between passes on a flat floor.
pub fn stepover_for_scallop(cutter: &DropCutter, h: f64) -> Option<f64> {
    use super::dropcutter::Profile;
    match cutter.profile {
        Profile::Torus { rf, rc } => {
            if rc <= 0.0 {
                return None;
            }
            let h = h.min(rc);
            Some(2.0 * rf + 2.0 * (2.0 * rc * h - h * h).sqrt())
        }
        Profile::Cone { rt, slope, rim } => {
            let h = h.min(rim);
            Some(2.0 * rt + 2.0 * h / slope)
        }
    }
}

/// One cutter location along a pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClPoint {
    /// Position along the line (mm from the line's start).
    pub u: f64,
    /// Tool tip.
    pub p: DVec3,
    /// Slope (degrees) of the facet the cutter rests on; 0 where it rests on nothing.
    pub slope: f64,
}

/// Samples cutter locations along straight lines with adaptive refinement.
pub struct LineSampler<'a> {
    pub surface: DropSurface<'a>,
    /// Added to every tip z (stock to leave on cones).
    pub lift: f64,
    /// Tip z where nothing is under the cutter.
    pub floor_z: f64,
    pub tolerance: f64,
    pub min_segment: f64,
}

impl LineSampler<'_> {
    /// The cutter location at `q`.
    pub fn at(&self, q: DVec2) -> (DVec3, Contact) {
        let c = self.surface.drop(q);
        let z = if c.is_some() {
            (c.z + self.lift).max(self.floor_z)
        } else {
            self.floor_z
        };
        (DVec3::new(q.x, q.y, z), c)
    }

    fn sample(&self, origin: DVec2, dir: DVec2, u: f64) -> ClPoint {
        let (p, c) = self.at(origin + u * dir);
        let slope = if c.is_some() {
            self.surface
                .mesh
                .face_normal(c.triangle as usize)
                .z
                .abs()
                .clamp(0.0, 1.0)
                .acos()
                .to_degrees()
        } else {
            0.0
        };
        ClPoint { u, p, slope }
    }

    /// Cutter locations along `origin + u·dir` for `u` in `[u0, u1]`, first every `step`,
    /// then refined until every chord stays within the tolerance at its quarter points.
    pub fn line(&self, origin: DVec2, dir: DVec2, u0: f64, u1: f64, step: f64) -> Vec<ClPoint> {
        let mut us = grid_axis(u0, u1, step);
        if us.last().is_none_or(|&u| u1 - u > 1e-9) {
            us.push(u1);
        }
        let base: Vec<ClPoint> = us.iter().map(|&u| self.sample(origin, dir, u)).collect();
        let mut out = vec![base[0]];
        for w in base.windows(2) {
            let (a, b) = (w[0], w[1]);
            let at = |t: f64| self.sample(origin, dir, a.u + t * (b.u - a.u));
            let (q1, m, q3) = (at(0.25), at(0.5), at(0.75));
            self.refine(origin, dir, [a, q1, m, q3, b], 0, &mut out);
        }
        out
    }

    /// Pushes the points after `s[0]` that keep the chords within tolerance.
    fn refine(
        &self,
        origin: DVec2,
        dir: DVec2,
        s: [ClPoint; 5],
        depth: u32,
        out: &mut Vec<ClPoint>,
    ) {
        let (a, b) = (s[0], s[4]);
        let len = b.u - a.u;
        let dev = s[1..4]
            .iter()
            .map(|q| {
                let t = (q.u - a.u) / len;
                (q.p.z - (a.p.z + t * (b.p.z - a.p.z))).abs()
            })
            .fold(0.0, f64::max);
        // Half the tolerance at the check points leaves room for what lies between them.
        if dev <= 0.5 * self.tolerance || len <= self.min_segment || depth >= 24 {
            out.push(b);
            return;
        }
        let at = |t: f64| self.sample(origin, dir, a.u + t * len);
        self.refine(
            origin,
            dir,
            [a, at(0.125), s[1], at(0.375), s[2]],
            depth + 1,
            out,
        );
        self.refine(
            origin,
            dir,
            [s[2], at(0.625), s[3], at(0.875), b],
            depth + 1,
            out,
        );
    }
}

/// Stay-down check for the shared linker: a straight move keeps the cutter on or above
/// the surface (the drop-cutter is sampled every quarter of the cutter radius).
pub struct SurfaceClear<'a> {
    pub sampler: &'a LineSampler<'a>,
}

impl Cleared for SurfaceClear<'_> {
    fn link_ok(&self, a: DVec3, b: DVec3) -> bool {
        let d = a.truncate().distance(b.truncate());
        let n = ((d / (0.25 * self.sampler.surface.cutter.radius)).ceil() as usize).clamp(2, 400);
        (0..=n).all(|i| {
            let q = a.lerp(b, i as f64 / n as f64);
            self.sampler.at(q.truncate()).0.z <= q.z + self.sampler.tolerance
        })
    }
}

/// Links 3D finishing passes with the shared [`Linker`] (plunging at each pass start,
/// staying down across links up to `max_stay_down` that keep clear of the surface), then
/// arc-fits every run of cutting moves that lies in a principal plane (waterline loops in
/// XY; raster lines at 0° or 90° in XZ or YZ) within `arc_fit`. This is the one place
/// where raster and waterline passes are linked.
pub fn link(
    ctx: &CamContext,
    sampler: &LineSampler,
    passes: &[Pass],
    max_stay_down: f64,
    arc_fit: f64,
    report: &mut OperationReport,
) -> Section {
    let mut params = LinkParams::from_context(ctx);
    params.max_stay_down = max_stay_down;
    let mut linker = Linker::new(params);
    let clear = SurfaceClear { sampler };
    for pass in passes {
        linker.cut(pass, Entry::Plunge, pass.start.z, &clear);
    }
    let moves = linker.finish(report);
    let mut section = Section::new("");
    section.moves = fit_feed_runs(&moves, ctx.feed, arc_fit);
    section
}

/// Replaces each run of two or more linear moves at `feed` by lines and arcs fitted
/// within `tolerance` ([`fit_moves`]; runs out of any principal plane stay as they are).
fn fit_feed_runs(moves: &[Move], feed: f64, tolerance: f64) -> Vec<Move> {
    let mut out = Vec::with_capacity(moves.len());
    let mut pos: Option<DVec3> = None;
    let mut run: Vec<DVec3> = Vec::new();
    let flush = |run: &mut Vec<DVec3>, out: &mut Vec<Move>| {
        if run.len() >= 3 {
            out.extend(fit_moves(run, tolerance, feed));
        } else {
            out.extend(run.iter().skip(1).map(|&to| Move::Linear { to, feed }));
        }
        run.clear();
    };
    for m in moves {
        match m {
            Move::Linear { to, feed: f } if *f == feed && pos.is_some() => {
                if run.is_empty() {
                    run.push(pos.expect("checked"));
                }
                run.push(*to);
            }
            _ => {
                flush(&mut run, &mut out);
                out.push(m.clone());
            }
        }
        if let Some(t) = m.target() {
            pos = Some(t);
        }
    }
    flush(&mut run, &mut out);
    out
}

/// An index of the model and the drop surface of the operation's tool.
pub(crate) struct Prepared<'a> {
    pub mesh: &'a Mesh,
    pub bvh: Bvh,
    pub cutter: DropCutter,
    pub lift: f64,
    pub warnings: Vec<String>,
}

/// Checks that the job has a model, indexes it and prepares the cutter with stock.
pub(crate) fn prepare<'a>(ctx: &CamContext<'a>, stock_to_leave: f64) -> Result<Prepared<'a>> {
    let mesh = ctx.model.ok_or_else(|| {
        Error::invalid("3D finishing needs a model").hint("add `model = \"part.stl\"` to the job")
    })?;
    if mesh.triangles.is_empty() {
        return Err(Error::invalid("the model has no triangles"));
    }
    if !(stock_to_leave.is_finite() && stock_to_leave >= 0.0) {
        return Err(Error::invalid(format!(
            "stock_to_leave must be zero or positive, not {stock_to_leave}"
        )));
    }
    let base = DropCutter::new(&ctx.tool.cutter)?;
    let (cutter, lift, exact) = base.with_stock(stock_to_leave);
    let mut warnings = Vec::new();
    if !exact {
        warnings.push(format!(
            "stock_to_leave {stock_to_leave} mm is applied as a vertical lift for a cone: walls get less"
        ));
    }
    Ok(Prepared {
        mesh,
        bvh: Bvh::build(mesh),
        cutter,
        lift,
        warnings,
    })
}

fn positive(name: &str, v: Option<f64>) -> Result<Option<f64>> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::invalid(format!(
            "`{name}` must be a positive number of mm, not {x}"
        ))),
        _ => Ok(v),
    }
}

/// The raster finishing strategy (`kind = "raster"`).
pub fn raster(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: RasterParams = super::params(table)?;
    let prep = prepare(ctx, p.stock_to_leave)?;
    let surface = DropSurface::new(prep.mesh, &prep.bvh, prep.cutter)?;
    let r = ctx.tool.cutter.radius();
    let tol = positive("tolerance", p.tolerance)?.unwrap_or(ctx.tolerances.chordal);
    let stepover = match (
        positive("stepover", p.stepover)?,
        positive("scallop", p.scallop)?,
    ) {
        (Some(s), None) => s,
        (None, Some(h)) => stepover_for_scallop(&prep.cutter, h).ok_or_else(|| {
            Error::invalid("a flat end mill leaves no scallop to size the step-over by")
                .hint("give `stepover` in mm instead")
        })?,
        (Some(_), Some(_)) => {
            return Err(Error::invalid(
                "give either `stepover` or `scallop`, not both",
            ))
        }
        (None, None) => ctx.tool.cutting.stepover,
    };
    if stepover > 2.0 * r {
        return Err(Error::invalid(format!(
            "step-over {stepover:.4} mm is wider than the cutter ({} mm)",
            2.0 * r
        )));
    }
    let sample = positive("sample", p.sample)?.unwrap_or((0.5 * stepover).min(0.25 * r));
    let min_segment = positive("min_segment", p.min_segment)?.unwrap_or((sample / 64.0).max(1e-3));
    if !(0.0..=90.0).contains(&p.min_slope)
        || !(0.0..=90.0).contains(&p.max_slope)
        || p.min_slope > p.max_slope
    {
        return Err(Error::invalid(format!(
            "slope limits {}..{} must lie in 0..90 degrees, min first",
            p.min_slope, p.max_slope
        )));
    }
    let mb = prep.mesh.bounds();
    let region = match &p.region {
        Some(pts) if pts.len() < 3 => {
            return Err(Error::invalid(
                "`region` needs at least three [x, y] points",
            ))
        }
        Some(pts) => Some(Region::from_contour(Contour::from_points(
            pts.iter().map(|q| DVec2::from_array(*q)),
        ))),
        None => None,
    };
    let area: Aabb2 = if let Some(reg) = &region {
        reg.bounds()
    } else if let Some([x0, y0, x1, y1]) = p.bounds {
        if x0 > x1 || y0 > y1 {
            return Err(Error::invalid(
                "`bounds` is [xmin, ymin, xmax, ymax], min first",
            ));
        }
        Aabb2::new(DVec2::new(x0, y0), DVec2::new(x1, y1))
    } else if p.boundary == BoundaryKind::Stock {
        ctx.stock.bounds().xy()
    } else {
        mb.xy()
    };
    let sampler = LineSampler {
        surface,
        lift: prep.lift,
        floor_z: p.floor_z.unwrap_or(mb.min.z),
        tolerance: tol,
        min_segment,
    };
    let inside = |q: DVec2| -> bool {
        if let Some(reg) = &region {
            return reg.contains(q);
        }
        if !area.contains(q) {
            return false;
        }
        p.boundary != BoundaryKind::Silhouette || surface.over_model(q)
    };

    // Lines in the rotated frame: along `dir`, stacked along `nrm`.
    let a = p.angle.to_radians();
    let dir = DVec2::new(a.cos(), a.sin());
    let nrm = DVec2::new(-a.sin(), a.cos());
    let corners = [
        area.min,
        DVec2::new(area.max.x, area.min.y),
        area.max,
        DVec2::new(area.min.x, area.max.y),
    ];
    let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for c in corners {
        u0 = u0.min(c.dot(dir));
        u1 = u1.max(c.dot(dir));
        v0 = v0.min(c.dot(nrm));
        v1 = v1.max(c.dot(nrm));
    }
    let mut vs = grid_axis(v0, v1, stepover);
    if vs.last().is_none_or(|&v| v1 - v > 1e-9) {
        vs.push(v1);
    }
    ctx.progress.start(vs.len() as u64);
    let cancelled = std::sync::atomic::AtomicBool::new(false);
    let lines: Vec<Vec<Vec<DVec3>>> = vs
        .par_iter()
        .map(|&v| {
            if cancelled.load(std::sync::atomic::Ordering::Relaxed) || ctx.progress.is_cancelled() {
                cancelled.store(true, std::sync::atomic::Ordering::Relaxed);
                return Vec::new();
            }
            let origin = v * nrm;
            let pts = sampler.line(origin, dir, u0, u1, sample);
            let mut runs: Vec<Vec<DVec3>> = Vec::new();
            let mut cur: Vec<DVec3> = Vec::new();
            for q in &pts {
                let ok = inside(q.p.truncate())
                    && q.slope >= p.min_slope - 1e-9
                    && q.slope <= p.max_slope + 1e-9;
                if ok {
                    cur.push(q.p);
                } else if !cur.is_empty() {
                    runs.push(std::mem::take(&mut cur));
                }
            }
            if !cur.is_empty() {
                runs.push(cur);
            }
            runs.retain(|r| r.len() >= 2);
            ctx.progress.advance(1);
            runs
        })
        .collect();
    ctx.progress.check()?;
    let mut passes = Vec::new();
    for (i, mut runs) in lines.into_iter().enumerate() {
        if p.pattern == Pattern::Zigzag && i % 2 == 1 {
            runs.reverse();
            for r in &mut runs {
                r.reverse();
            }
        }
        passes.extend(runs.iter().map(|r| Pass::polyline(r)));
    }
    let mut report = OperationReport {
        warnings: prep.warnings,
        ..Default::default()
    };
    let mut section = link(
        ctx,
        &sampler,
        &passes,
        2.0 * stepover,
        ctx.tolerances.arc_fit,
        &mut report,
    );
    if passes.is_empty() {
        report
            .warnings
            .push("no raster pass lies inside the boundary and slope limits".into());
    }
    section.moves.insert(
        0,
        Move::Comment(format!(
            "raster {:.1}° {:?}, step-over {stepover:.4} mm, {} passes, tolerance {tol} mm",
            p.angle,
            p.pattern,
            passes.len()
        )),
    );
    Ok(OperationOutput { section, report })
}
