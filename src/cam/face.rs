//! Facing: bring the stock top down flat in step-downs, zigzag or spiral, with the tool
//! running past the stock edge.
//!
//! Job parameters (`kind = "face"`):
//! - `depth` (mm, required): material to take off the stock top.
//! - `stepdown` (mm): largest axial step; default the tool's step-down.
//! - `stepover` (mm): radial step between rows or rings; default the tool's step-over.
//! - `pattern`: `"zigzag"` (default) or `"spiral"` (rectangular rings from the edge in;
//!   the first ring runs on the stock edge, or just inside it when `overhang` is small;
//!   rings are at most 1.7 tool radii apart so their corners leave nothing uncut).
//! - `direction`: zigzag rows along `"x"`, `"y"` or `"auto"` (default: the longer side).
//! - `overhang` (mm): how far the tool centre runs past the stock edge at the row ends;
//!   default the tool radius + 1 mm, so the tool leaves the material completely.
//! - `climb` (bool, spiral only): climb milling (default true).
//!
//! Every level starts from outside the stock, so the tool never enters the material
//! vertically.

use super::linking::{levels, Cleared, Entry, LinkParams, Linker, Pass};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::{Aabb2, DVec2, DVec3};
use crate::toolpath::Section;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FaceParams {
    depth: f64,
    stepdown: Option<f64>,
    stepover: Option<f64>,
    #[serde(default)]
    pattern: Pattern,
    #[serde(default)]
    direction: Direction,
    overhang: Option<f64>,
    #[serde(default = "yes")]
    climb: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
enum Pattern {
    #[default]
    Zigzag,
    Spiral,
}

#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
enum Direction {
    #[default]
    Auto,
    X,
    Y,
}

/// Above the last finished level everything over the stock is cut away.
struct Faced {
    floor: f64,
}

impl Cleared for Faced {
    fn link_ok(&self, a: DVec3, b: DVec3) -> bool {
        a.z >= self.floor - 1e-9 && b.z >= self.floor - 1e-9
    }
}

/// The `face` strategy.
pub fn face(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: FaceParams = params(table)?;
    let r = ctx.tool.cutter.radius();
    let stepdown = p.stepdown.unwrap_or(ctx.tool.cutting.stepdown);
    let stepover = p.stepover.unwrap_or(ctx.tool.cutting.stepover);
    let overhang = p.overhang.unwrap_or(r + 1.0);
    super::require_positive(&[
        ("depth", p.depth),
        ("stepdown", stepdown),
        ("stepover", stepover),
    ])?;
    if !(overhang.is_finite() && overhang >= 0.0) {
        return Err(Error::invalid(format!(
            "`overhang` must be >= 0, not {overhang}"
        )));
    }
    if stepover > 2.0 * r {
        return Err(Error::invalid(format!(
            "stepover {stepover} is larger than the tool diameter {}",
            2.0 * r
        ))
        .hint("facing rows further apart than the tool would leave ridges"));
    }
    let mut report = OperationReport::default();
    let top = ctx.stock.top();
    let mut bottom = top - p.depth;
    if bottom < ctx.stock.bottom() {
        report.uncut.push(format!(
            "depth {} goes below the stock bottom (Z {:.3}); faced down to the bottom only",
            p.depth,
            ctx.stock.bottom()
        ));
        bottom = ctx.stock.bottom();
    }
    if let Some(m) = ctx.model {
        let mt = m.bounds().max.z;
        if bottom < mt - 1e-6 {
            report.warnings.push(format!(
                "facing to Z {bottom:.3} cuts into the model, whose top is at Z {mt:.3}"
            ));
        }
    }
    if stepdown > ctx.tool.cutter.flute_length {
        report.warnings.push(format!(
            "stepdown {stepdown} is deeper than the flute length {}",
            ctx.tool.cutter.flute_length
        ));
    }
    let area = ctx.stock.bounds().xy();
    let along_y = match p.direction {
        Direction::X => false,
        Direction::Y => true,
        Direction::Auto => area.size().y > area.size().x,
    };
    let base = match p.pattern {
        Pattern::Zigzag => zigzag(area, r, stepover, overhang, along_y),
        Pattern::Spiral => spiral(area, r, stepover, overhang, p.climb),
    };
    let mut link = Linker::new(LinkParams::from_context(ctx));
    let mut level_top = top;
    let mut pass = base;
    for (i, z) in levels(top, bottom, stepdown).into_iter().enumerate() {
        ctx.progress.check()?;
        // Zigzag levels alternate direction so each starts where the last ended.
        if i > 0 && p.pattern == Pattern::Zigzag {
            pass = pass.reversed();
        }
        let this = pass.at_z(z);
        link.cut(&this, Entry::Clear, level_top, &Faced { floor: level_top });
        level_top = z;
    }
    let mut section = Section::new("face");
    section.moves = link.finish(&mut report);
    Ok(OperationOutput { section, report })
}

/// Zigzag rows over `area` (rows along X, or along Y when `along_y`), from and back to
/// points outside the stock. Coordinates are built along X and swapped for Y.
fn zigzag(area: Aabb2, r: f64, stepover: f64, overhang: f64, along_y: bool) -> Pass {
    let swap = |v: DVec2| if along_y { DVec2::new(v.y, v.x) } else { v };
    let (lo, hi) = (swap(area.min), swap(area.max));
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let x0 = lo.x - overhang;
    let x1 = hi.x + overhang;
    let out = r + 1.0;
    // Row centres: the first and last reach past the side edges by up to one radius.
    let reach = overhang.min(r);
    let y0 = lo.y + r - reach;
    let y1 = hi.y - r + reach;
    let rows: Vec<f64> = if y1 <= y0 {
        vec![0.5 * (lo.y + hi.y)]
    } else {
        let n = ((y1 - y0) / stepover - 1e-9).ceil().max(1.0) as usize;
        (0..=n)
            .map(|i| y0 + (y1 - y0) * i as f64 / n as f64)
            .collect()
    };
    let mut pts: Vec<DVec2> = Vec::new();
    pts.push(DVec2::new(x0.min(lo.x - out), rows[0]));
    for (i, &y) in rows.iter().enumerate() {
        let (a, b) = if i % 2 == 0 { (x0, x1) } else { (x1, x0) };
        pts.push(DVec2::new(a, y));
        pts.push(DVec2::new(b, y));
    }
    let last = *pts.last().expect("rows");
    let exit = if last.x > 0.5 * (lo.x + hi.x) {
        DVec2::new(x1.max(hi.x + out), last.y)
    } else {
        DVec2::new(x0.min(lo.x - out), last.y)
    };
    pts.push(exit);
    let pts3: Vec<DVec3> = pts.into_iter().map(|v| swap(v).extend(0.0)).collect();
    Pass::polyline(&pts3)
}

/// Rectangular rings from the stock edge inwards, each joined to the next by a short
/// diagonal, ending with a centre line; entered from outside the stock.
fn spiral(area: Aabb2, r: f64, stepover: f64, overhang: f64, climb: bool) -> Pass {
    // The first ring sits on the edge, or inside it by at most 0.29 r so that the tool
    // still reaches the stock corners (r (1 - 1/√2)).
    let shrink0 = (r - overhang.min(r)).min(r * (1.0 - std::f64::consts::FRAC_1_SQRT_2) - 1e-6);
    let mut lo = area.min + DVec2::splat(shrink0);
    let mut hi = area.max - DVec2::splat(shrink0);
    // Between the corners of two rings the worst point is 0.586 s from both: rings
    // further apart than 1.7 r would leave the corners uncut.
    let stepover = stepover.min(1.7 * r);
    let mut pts: Vec<DVec2> = vec![DVec2::new(area.min.x - r - 1.0, lo.y)];
    let mut last = (lo, hi);
    while hi.x - lo.x > 1e-9 && hi.y - lo.y > 1e-9 {
        let ring = if climb {
            // Material inside the ring: clockwise keeps it on the right (climb with M3).
            [
                DVec2::new(lo.x, lo.y),
                DVec2::new(lo.x, hi.y),
                DVec2::new(hi.x, hi.y),
                DVec2::new(hi.x, lo.y),
                DVec2::new(lo.x, lo.y),
            ]
        } else {
            [
                DVec2::new(lo.x, lo.y),
                DVec2::new(hi.x, lo.y),
                DVec2::new(hi.x, hi.y),
                DVec2::new(lo.x, hi.y),
                DVec2::new(lo.x, lo.y),
            ]
        };
        pts.extend_from_slice(&ring);
        last = (lo, hi);
        lo += DVec2::splat(stepover);
        hi -= DVec2::splat(stepover);
    }
    // The centre line of the innermost ring covers what is left between its long sides.
    let (l, h) = last;
    let c = 0.5 * (l + h);
    let half = 0.5 * (h - l);
    if half.x >= half.y {
        pts.push(DVec2::new(l.x + half.y, c.y));
        pts.push(DVec2::new(h.x - half.y, c.y));
    } else {
        pts.push(DVec2::new(c.x, l.y + half.x));
        pts.push(DVec2::new(c.x, h.y - half.x));
    }
    let pts3: Vec<DVec3> = pts.into_iter().map(|v| v.extend(0.0)).collect();
    Pass::polyline(&pts3)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every grid point of `area` lies within `r` of the path's XY polyline.
    fn covered(pass: &Pass, area: Aabb2, r: f64) -> bool {
        let pts = pass.sample(0.5);
        let mut y = area.min.y;
        while y <= area.max.y + 1e-9 {
            let mut x = area.min.x;
            while x <= area.max.x + 1e-9 {
                let q = DVec2::new(x, y);
                let d = pts
                    .windows(2)
                    .map(|w| seg_dist(q, w[0].truncate(), w[1].truncate()))
                    .fold(f64::INFINITY, f64::min);
                if d > r + 1e-9 {
                    eprintln!("uncovered {q} at {d}");
                    return false;
                }
                x += 0.7;
            }
            y += 0.7;
        }
        true
    }

    pub(crate) fn seg_dist(q: DVec2, a: DVec2, b: DVec2) -> f64 {
        let ab = b - a;
        let t = if ab.length_squared() > 0.0 {
            ((q - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        q.distance(a + ab * t)
    }

    #[test]
    fn zigzag_and_spiral_cover_the_stock_top() {
        let area = Aabb2::new(DVec2::new(0.0, 0.0), DVec2::new(37.0, 23.0));
        for (so, ov) in [(4.0, 4.0), (5.9, 0.0), (2.0, 10.0)] {
            let z = zigzag(area, 3.0, so, ov, false);
            assert!(covered(&z, area, 3.0), "zigzag so {so} ov {ov}");
            let z = zigzag(area, 3.0, so, ov, true);
            assert!(covered(&z, area, 3.0), "zigzag y so {so} ov {ov}");
            let s = spiral(area, 3.0, so, ov, true);
            assert!(covered(&s, area, 3.0), "spiral so {so} ov {ov}");
        }
    }

    #[test]
    fn passes_start_and_end_outside_the_stock() {
        let area = Aabb2::new(DVec2::new(0.0, 0.0), DVec2::new(30.0, 20.0));
        let z = zigzag(area, 3.0, 4.0, 0.0, false);
        for p in [z.start, z.end()] {
            assert!(p.x <= -4.0 + 1e-9 || p.x >= 34.0 - 1e-9, "{p}");
        }
        let s = spiral(area, 3.0, 4.0, 0.0, true);
        assert!(s.start.x <= -4.0 + 1e-9);
    }
}
