//! Features read off a 2D drawing: the outermost closed shapes are the outline of a
//! plate of given thickness, circles inside it are holes through it, other closed shapes
//! inside it are pockets of a given depth (or, without one, cut-outs through the plate),
//! and shapes inside those are islands. Open chains are left out with a note.

use super::features::{
    corner_radius, entry_width, Features, Hole, Island, Outline, Pocket, TopFace,
};
use crate::error::{Error, Result};
use crate::geom::drawing::{Drawing, Shape};
use crate::geom::region::Region;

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
    // Nesting depth: how many larger shapes hold a point of the shape.
    let depth: Vec<usize> = (0..closed.len())
        .map(|i| {
            let p = closed[i]
                .contour()
                .segments()
                .next()
                .map(|s| s.point_at(0.5));
            let a = regions[i].area();
            (0..closed.len())
                .filter(|&j| {
                    j != i
                        && regions[j].area() > a
                        && p.is_some_and(|p| regions[j].winding_number(p) != 0)
                })
                .count()
        })
        .collect();
    let parent = |i: usize| {
        (0..closed.len())
            .filter(|&j| depth[j] + 1 == depth[i])
            .find(|&j| {
                let p = closed[i]
                    .contour()
                    .segments()
                    .next()
                    .map(|s| s.point_at(0.5));
                p.is_some_and(|p| regions[j].winding_number(p) != 0)
            })
    };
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
            corner_radius: corner_radius(&area),
            min_width: entry_width(&area, 0.01),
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
