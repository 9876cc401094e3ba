//! Features read off a 2D drawing: the outermost closed shapes are the outline of a
//! plate of given thickness, circles inside it are holes through it, other closed shapes
//! inside it are pockets of a given depth (or, without one, cut-outs through the plate),
//! and shapes inside those are islands. Open chains are left out with a note.

use super::features::{Features, Hole, Island, Outline, Pocket, TopFace};
use super::recognise::shape::{corner_radius, min_width};
use crate::error::{Error, Result};
use crate::geom::drawing::{Drawing, Shape};
use crate::geom::region::Region;
use glam::DVec2;

/// The tolerance (mm) pockets' corners and widths are measured within.
const MEASURE_TOLERANCE: f64 = 0.01;

/// The features of the drawing `d` cut from a plate whose top is at `top` and bottom at
/// `bottom` (work coordinates). `pocket_depth` is how deep inner shapes are cut; `None`
/// cuts them through.
pub fn drawing_features(
    d: &Drawing,
    top: f64,
    bottom: f64,
    pocket_depth: Option<f64>,
) -> Result<Features> {
    if top <= bottom {
        return Err(Error::invalid("the plate needs a positive thickness"));
    }
    if let Some(p) = pocket_depth {
        if !(p > 0.0 && p < top - bottom) {
            return Err(Error::invalid(format!(
                "pocket depth {p} mm must be positive and less than the plate's {} mm",
                top - bottom
            )));
        }
    }
    let mut f = Features::default();
    let closed: Vec<&Shape> = d.shapes.iter().filter(|s| s.closed).collect();
    for s in d.shapes.iter().filter(|s| !s.closed) {
        f.notes.push(format!(
            "{} on layer `{}` is open: left out (engrave it, or close it in the drawing)",
            s.source, s.layer
        ));
    }
    if closed.is_empty() {
        return Err(Error::invalid(
            "the drawing has no closed shape to take an outline from",
        ));
    }
    let regions: Vec<Region> = closed
        .iter()
        .map(|s| Region::from_loops(vec![s.contour()]))
        .collect();
    // A point on each shape and its area: the nesting depth is how many larger shapes
    // hold the point, the parent the one of them a level up.
    let probe: Vec<Option<DVec2>> = closed
        .iter()
        .map(|s| s.contour().segments().next().map(|g| g.point_at(0.5)))
        .collect();
    let areas: Vec<f64> = regions.iter().map(Region::area).collect();
    let holds = |j: usize, i: usize| {
        j != i && areas[j] > areas[i] && probe[i].is_some_and(|p| regions[j].winding_number(p) != 0)
    };
    let n = closed.len();
    let depth: Vec<usize> = (0..n)
        .map(|i| (0..n).filter(|&j| holds(j, i)).count())
        .collect();
    let parent = |i: usize| (0..n).find(|&j| depth[j] + 1 == depth[i] && holds(j, i));
    let mut outline = Region::new();
    for i in (0..closed.len()).filter(|&i| depth[i] == 0) {
        outline = outline.union(&regions[i]);
    }
    let outline = crate::cam::area::fit_arcs(&outline, 0.001);
    f.top = Some(TopFace {
        z: top,
        area: outline.area(),
    });
    f.outline = Some(Outline {
        region: outline.clone(),
        top,
        bottom,
    });
    let b = outline.bounds();
    f.bounds = Some(crate::geom::aabb::Aabb3::new(
        b.min.extend(bottom),
        b.max.extend(top),
    ));
    for i in (0..closed.len()).filter(|&i| depth[i] % 2 == 1) {
        let s = closed[i];
        if let Some((c, r)) = s.circle {
            f.holes.push(Hole {
                center: c,
                diameter: 2.0 * r,
                top,
                bottom,
                through: true,
            });
            continue;
        }
        let islands: Vec<Island> = (0..closed.len())
            .filter(|&j| depth[j] == depth[i] + 1 && parent(j) == Some(i))
            .map(|j| Island {
                region: regions[j].clone(),
                top,
            })
            .collect();
        let mut area = regions[i].clone();
        for isl in &islands {
            area = area.difference(&isl.region);
        }
        let area = crate::cam::area::fit_arcs(&area, 0.001);
        if pocket_depth.is_none() && !islands.is_empty() {
            f.notes.push(format!(
                "{} on layer `{}` is cut through, so the {} shape(s) inside it come loose",
                s.source,
                s.layer,
                islands.len()
            ));
        }
        let floor = pocket_depth.map_or(bottom, |p| top - p);
        f.pockets.push(Pocket {
            corner_radius: corner_radius(&area, MEASURE_TOLERANCE),
            min_width: min_width(&area, MEASURE_TOLERANCE, 256),
            region: area,
            top,
            floor,
            draft_deg: 0.0,
            islands,
            parent: None,
        });
    }
    Ok(f)
}
