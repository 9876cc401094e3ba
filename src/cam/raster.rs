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
//! **Constant scallop** (`scallop_height`): the lines start as far apart as leaves ridges
//! of that height on a flat floor, then wherever two neighbouring lines' cutter locations
//! at the same position along them are farther apart (in 3D, on the cutter-location
//! surface) than the cutter's section allows on a plane of their slope, a line is put
//! midway over that stretch, and so on down to a 64th of the step-over
//! ([`refine_for_scallop`]). For a ball the allowed distance is `2·√(2Rh − h²)` at any
//! slope, so the horizontal step shrinks with the cosine of the slope across the lines;
//! pairs steeper across than `max_slope` (at most [`MAX_REFINED_SLOPE`]) are left. The
//! report's warnings say how many lines were added.
//!
//! Job keys (all optional; at most one of `stepover` / `scallop` / `scallop_height`):
//! `angle` (degrees, 0 = along X), `pattern` ("zigzag" | "one_way"), `stepover` (mm),
//! `scallop` (mm, step-over for that scallop on a flat floor), `scallop_height` (mm,
//! constant scallop), `sample` (mm), `tolerance` (mm, default: the job's chordal tolerance),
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
use serde::{Deserialize, Serialize};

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
    pub scallop_height: Option<f64>,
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

/// Pairs of lines steeper across than this (degrees) are not refined for a scallop: a
/// raster cannot meet it there (a waterline can).
pub const MAX_REFINED_SLOPE: f64 = 85.0;

/// The frame of a raster: lines along `dir`, stacked along `nrm` (the point at `u` along
/// the line at `v` is `v·nrm + u·dir`), covering an area's corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub dir: DVec2,
    pub nrm: DVec2,
    pub u0: f64,
    pub u1: f64,
    pub v0: f64,
    pub v1: f64,
}

impl Frame {
    /// Lines at `angle_deg` from X over `area`.
    pub fn new(area: Aabb2, angle_deg: f64) -> Frame {
        let a = angle_deg.to_radians();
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
        Frame {
            dir,
            nrm,
            u0,
            u1,
            v0,
            v1,
        }
    }

    /// Line offsets `step` apart from `v0`, the last at `v1`.
    pub fn lines_every(&self, step: f64) -> Vec<f64> {
        let mut vs = grid_axis(self.v0, self.v1, step);
        if vs.last().is_none_or(|&v| self.v1 - v > 1e-9) {
            vs.push(self.v1);
        }
        vs
    }
}

/// One sampled raster line: its offset and its cutter locations in order along it.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub v: f64,
    pub pts: Vec<ClPoint>,
}

impl Line {
    /// First and last position along the line.
    pub fn range(&self) -> (f64, f64) {
        (self.pts[0].u, self.pts[self.pts.len() - 1].u)
    }

    /// The tip at `u` on the line's polyline (clamped to its range).
    pub fn at(&self, u: f64) -> DVec3 {
        let k = self.pts.partition_point(|q| q.u < u);
        if k == 0 {
            return self.pts[0].p;
        }
        if k >= self.pts.len() {
            return self.pts[self.pts.len() - 1].p;
        }
        let (a, b) = (self.pts[k - 1], self.pts[k]);
        let t = if b.u > a.u {
            (u - a.u) / (b.u - a.u)
        } else {
            0.0
        };
        a.p.lerp(b.p, t)
    }
}

/// The lines at offsets `vs` over the frame's whole length, sampled in parallel.
pub fn sample_lines(
    sampler: &LineSampler,
    frame: &Frame,
    vs: &[f64],
    step: f64,
    progress: &crate::progress::Progress,
) -> Result<Vec<Line>> {
    let lines: Vec<Line> = vs
        .par_iter()
        .map(|&v| {
            if progress.is_cancelled() {
                return Line { v, pts: Vec::new() };
            }
            let pts = sampler.line(v * frame.nrm, frame.dir, frame.u0, frame.u1, step);
            progress.advance(1);
            Line { v, pts }
        })
        .collect();
    progress.check()?;
    Ok(lines)
}

/// The cutting runs of `lines` (in order, every other one reversed for a zigzag): the
/// stretches of their locations where `keep` holds, of two locations or more.
pub fn line_passes(lines: &[Line], pattern: Pattern, keep: &dyn Fn(&ClPoint) -> bool) -> Vec<Pass> {
    let mut passes = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let mut runs: Vec<Vec<DVec3>> = Vec::new();
        let mut cur: Vec<DVec3> = Vec::new();
        for q in &line.pts {
            if keep(q) {
                cur.push(q.p);
            } else if !cur.is_empty() {
                runs.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            runs.push(cur);
        }
        runs.retain(|r| r.len() >= 2);
        if pattern == Pattern::Zigzag && i % 2 == 1 {
            runs.reverse();
            for r in &mut runs {
                r.reverse();
            }
        }
        passes.extend(runs.iter().map(|r| Pass::polyline(r)));
    }
    passes
}

/// The constant-scallop rule: how far apart two neighbouring cutter locations may be
/// (measured in 3D, on the cutter-location surface) for the ridge left between them to
/// stay within `height`.
pub struct ScallopRule<'a> {
    /// The cutter as it drops (grown by any stock to leave).
    pub cutter: &'a DropCutter,
    pub height: f64,
    /// Pairs steeper across than this (degrees) are left alone.
    pub max_slope: f64,
    /// Lines closer than this are not split again.
    pub min_gap: f64,
}

impl ScallopRule<'_> {
    /// Checks that `cutter` leaves a scallop to size passes by (a rounded corner).
    pub fn check(cutter: &DropCutter, height: f64) -> Result<ScallopRule<'_>> {
        match cutter.profile {
            super::dropcutter::Profile::Torus { rc, .. } if rc > 0.0 => Ok(ScallopRule {
                cutter,
                height,
                max_slope: MAX_REFINED_SLOPE,
                min_gap: 0.0,
            }),
            _ => Err(Error::invalid(
                "`scallop_height` needs a ball or bull-nose cutter: a sharp edge leaves no scallop to size the passes by",
            )
            .hint("give `stepover` in mm instead")),
        }
    }

    /// The largest distance between neighbouring cutter locations on a plane of slope
    /// `alpha` (radians) that keeps the ridge within the height: the width, along the
    /// plane, of the cutter's axial section below `height` above the plane where it
    /// touches it. A ball's is `2·√(2Rh − h²)` whatever the slope; other shapes are
    /// measured on the section (2048 chords, less two chords for the sampling).
    pub fn width(&self, alpha: f64) -> f64 {
        let r = self.cutter.radius;
        let h = self.height;
        if let super::dropcutter::Profile::Torus { rf, rc } = self.cutter.profile {
            if rf <= 0.0 {
                let h = h.min(rc);
                return 2.0 * (2.0 * rc * h - h * h).sqrt();
            }
        }
        const N: usize = 2048;
        let (s, c) = alpha.sin_cos();
        // Each section point in plane coordinates: along the plane, and above it.
        let pts: Vec<(f64, f64)> = (0..=N)
            .map(|i| {
                let x = -r + 2.0 * r * i as f64 / N as f64;
                let y = self.cutter.height(x.abs());
                (x * c + y * s, y * c - x * s)
            })
            .collect();
        let low = pts.iter().map(|q| q.1).fold(f64::INFINITY, f64::min);
        let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(t, e) in &pts {
            if e - low <= h {
                t0 = t0.min(t);
                t1 = t1.max(t);
            }
        }
        (t1 - t0 - 2.0 * 2.0 * r / N as f64).max(0.0)
    }
}

/// What the constant-scallop refinement of a raster did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ScallopRefinement {
    /// Scallop height the passes are spaced for (mm).
    pub scallop_height_mm: f64,
    /// Step-over of the evenly spaced lines (the width on a flat floor, mm).
    pub base_stepover_mm: f64,
    /// Lines of the even spacing.
    pub base_lines: usize,
    /// Lines (or stretches of line) put in between where the surface slopes across.
    pub lines_added: usize,
    /// Their length (mm).
    pub added_mm: f64,
    /// Smallest distance between neighbouring lines (mm).
    pub min_gap_mm: f64,
    /// Stretches still too far apart at the smallest gap (left as they are).
    pub unresolved: usize,
}

impl ScallopRefinement {
    /// One line for people.
    pub fn describe(&self) -> String {
        format!(
            "constant scallop {} mm: {} lines {:.4} mm apart, {} added ({:.1} mm) where the surface slopes across, closest {:.4} mm{}",
            self.scallop_height_mm,
            self.base_lines,
            self.base_stepover_mm,
            self.lines_added,
            self.added_mm,
            self.min_gap_mm,
            if self.unresolved > 0 {
                format!(", {} stretch(es) still wider than the scallop allows", self.unresolved)
            } else {
                String::new()
            }
        )
    }
}

/// Constant scallop: between every two neighbouring lines, wherever the point midway
/// between their locations at the same `u` is one `needs` asks for, the pair's slope
/// across is at most the rule's `max_slope` and the locations are farther apart (in 3D)
/// than the rule's width at the steeper of the slopes across and along, a line (over
/// that stretch, a width to either side) is put midway, and both new pairs are checked
/// again, down to the rule's `min_gap`. `lines` come evenly spaced over the frame, in
/// order; the result holds them and the added ones, ordered by offset.
pub fn refine_for_scallop(
    sampler: &LineSampler,
    frame: &Frame,
    lines: Vec<Line>,
    rule: &ScallopRule,
    step: f64,
    needs: &(dyn Fn(DVec2) -> bool + Sync),
    progress: &crate::progress::Progress,
) -> Result<(Vec<Line>, ScallopRefinement)> {
    let base_lines = lines.len();
    let pairs: Vec<(Vec<Line>, usize)> = lines
        .par_windows(2)
        .map(|w| {
            let mut added = Vec::new();
            let mut unresolved = 0;
            if !progress.is_cancelled() {
                split(
                    sampler,
                    frame,
                    &w[0],
                    &w[1],
                    rule,
                    step,
                    needs,
                    &mut added,
                    &mut unresolved,
                );
            }
            (added, unresolved)
        })
        .collect();
    progress.check()?;
    let mut stats = ScallopRefinement {
        scallop_height_mm: rule.height,
        base_stepover_mm: lines
            .windows(2)
            .map(|w| w[1].v - w[0].v)
            .fold(0.0, f64::max),
        base_lines,
        ..Default::default()
    };
    let mut all = lines;
    for (added, unresolved) in pairs {
        stats.lines_added += added.len();
        stats.added_mm += added
            .iter()
            .map(|l| {
                let (a, b) = l.range();
                b - a
            })
            .sum::<f64>();
        stats.unresolved += unresolved;
        all.extend(added);
    }
    all.sort_by(|a, b| {
        a.v.total_cmp(&b.v)
            .then(a.range().0.total_cmp(&b.range().0))
    });
    stats.min_gap_mm = gaps(&all).fold(f64::INFINITY, f64::min);
    if !stats.min_gap_mm.is_finite() {
        stats.min_gap_mm = 0.0;
    }
    Ok((all, stats))
}

/// Distances between neighbouring lines whose ranges overlap.
fn gaps(lines: &[Line]) -> impl Iterator<Item = f64> + '_ {
    lines.windows(2).filter_map(|w| {
        let (a0, a1) = w[0].range();
        let (b0, b1) = w[1].range();
        (w[1].v > w[0].v && a0.max(b0) < a1.min(b1)).then(|| w[1].v - w[0].v)
    })
}

/// Adds the lines between `a` and `b` that the scallop rule asks for.
#[allow(clippy::too_many_arguments)]
fn split(
    sampler: &LineSampler,
    frame: &Frame,
    a: &Line,
    b: &Line,
    rule: &ScallopRule,
    step: f64,
    needs: &(dyn Fn(DVec2) -> bool + Sync),
    added: &mut Vec<Line>,
    unresolved: &mut usize,
) {
    let (a0, a1) = a.range();
    let (b0, b1) = b.range();
    let (lo, hi) = (a0.max(b0), a1.min(b1));
    let gap = b.v - a.v;
    if hi <= lo || gap <= 0.0 {
        return;
    }
    let mut us = grid_axis(lo, hi, step);
    if us.last().is_none_or(|&u| hi - u > 1e-9) {
        us.push(hi);
    }
    let along = |l: &Line, u: f64| {
        let d = 0.5 * step;
        let (p, q) = (l.at((u - d).max(lo)), l.at((u + d).min(hi)));
        let run = p.truncate().distance(q.truncate());
        if run > 0.0 {
            ((q.z - p.z).abs() / run).atan()
        } else {
            0.0
        }
    };
    let max_slope = rule.max_slope.to_radians();
    let over: Vec<bool> = us
        .iter()
        .map(|&u| {
            let (p, q) = (a.at(u), b.at(u));
            if !needs(0.5 * (p.truncate() + q.truncate())) {
                return false;
            }
            let across = ((p.z - q.z).abs() / gap).atan();
            if across > max_slope {
                return false;
            }
            let alpha = across.max(along(a, u)).max(along(b, u));
            p.distance(q) > rule.width(alpha)
        })
        .collect();
    let margin = rule.width(0.0);
    let mut k = 0;
    let mut stretches: Vec<(f64, f64)> = Vec::new();
    while k < us.len() {
        if !over[k] {
            k += 1;
            continue;
        }
        let start = us[k];
        while k < us.len() && over[k] {
            k += 1;
        }
        let end = us[k - 1];
        let (s0, s1) = ((start - margin).max(lo), (end + margin).min(hi));
        match stretches.last_mut() {
            Some(last) if s0 <= last.1 => last.1 = last.1.max(s1),
            _ => stretches.push((s0, s1)),
        }
    }
    for (s0, s1) in stretches {
        if 0.5 * gap < rule.min_gap {
            *unresolved += 1;
            continue;
        }
        let v = 0.5 * (a.v + b.v);
        let pts = sampler.line(v * frame.nrm, frame.dir, s0, s1, step);
        if pts.len() < 2 {
            continue;
        }
        let m = Line { v, pts };
        split(sampler, frame, a, &m, rule, step, needs, added, unresolved);
        split(sampler, frame, &m, b, rule, step, needs, added, unresolved);
        added.push(m);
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
/// staying down across links up to `max_stay_down` that keep clear of the surface, fed
/// wherever they run below the stock top), then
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
    // The stock the operations before left is not known here: below its top, links and
    // descents are fed.
    params.rapid_floor = ctx.stock.top();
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
    let scallop_height = positive("scallop_height", p.scallop_height)?;
    let given = [
        p.stepover.is_some(),
        p.scallop.is_some(),
        scallop_height.is_some(),
    ];
    if given.iter().filter(|g| **g).count() > 1 {
        return Err(Error::invalid(
            "give one of `stepover`, `scallop` and `scallop_height`",
        ));
    }
    let stepover = match (
        positive("stepover", p.stepover)?,
        positive("scallop", p.scallop)?,
        scallop_height,
    ) {
        (Some(s), ..) => s,
        (_, Some(h), _) => stepover_for_scallop(&prep.cutter, h).ok_or_else(|| {
            Error::invalid("a flat end mill leaves no scallop to size the step-over by")
                .hint("give `stepover` in mm instead")
        })?,
        (.., Some(h)) => ScallopRule::check(&prep.cutter, h)?.width(0.0),
        (None, None, None) => ctx.tool.cutting.stepover,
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

    let frame = Frame::new(area, p.angle);
    let base = frame.lines_every(stepover);
    ctx.progress.start(base.len() as u64);
    let mut lines = sample_lines(&sampler, &frame, &base, sample, ctx.progress)?;
    let mut refinement = None;
    if let Some(h) = scallop_height {
        let rule = ScallopRule {
            cutter: &prep.cutter,
            height: h,
            max_slope: p.max_slope.min(MAX_REFINED_SLOPE),
            min_gap: stepover / 64.0,
        };
        let needs = |q: DVec2| inside(q);
        let (all, stats) =
            refine_for_scallop(&sampler, &frame, lines, &rule, sample, &needs, ctx.progress)?;
        lines = all;
        refinement = Some(stats);
    }
    let keep = |q: &ClPoint| {
        inside(q.p.truncate()) && q.slope >= p.min_slope - 1e-9 && q.slope <= p.max_slope + 1e-9
    };
    let passes = line_passes(&lines, p.pattern, &keep);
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
    if let Some(r) = &refinement {
        report.warnings.push(r.describe());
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
