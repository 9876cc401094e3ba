//! Feature recognition on a mesh in work coordinates: [`recognise`] fills
//! [`Features`] for 2.5D prismatic parts (vertical or drafted walls, flat floors) and
//! marks the rest as 3D areas.
//!
//! # How
//! 1. One pass over the triangles ([`facets`]): unit normal, class (flat up / flat down /
//!    vertical / sloped), the neighbour across each edge (edge keys sorted in parallel).
//! 2. Flat up-facing faces ([`floors`]) grouped by edge and height. The highest at the
//!    part's top is the top face. A floor with a wall rising from its boundary (round
//!    its outside, or round a boss standing on it) stands at the bottom of a cavity.
//! 3. Holes: `cam::drill::find_holes` (vertical cylinders, through or blind). A floor
//!    inside a hole at its bottom belongs to the hole.
//! 4. Each cavity floor is followed up through the sections of the part
//!    (`geom::slice::SliceIndex`, only at the heights of flat faces and the part's top,
//!    each just below and just above, computed once) until the cavity opens: a larger
//!    cavity or the air above ([`cavity`]). Closed at its mouth it is a pocket, else a
//!    step; either is a slot when its area is a long rectangle or stadium ([`shape`]),
//!    an open slot when its long sides are walls. A pocket whose mouth is another
//!    pocket's floor is stepped from it (`parent`). Islands are the material standing in
//!    the cavity just above its floor, each topped where the material above it ends.
//!    Corner radius and narrowest width are read on the cavity just above the floor
//!    (arcs recovered by `cam::area::fit_arcs`), the region to clear just below the
//!    mouth.
//! 5. Sloped triangles form patches ([`surfaces`]): one slope up to the draft limit is a
//!    drafted wall (its pocket's `draft_deg`), one steeper slope a chamfer, a quarter
//!    round of one radius between a flat face and a wall a fillet, anything else
//!    freeform.
//!
//! The work per section is proportional to the triangles crossing it; everything else
//! is one or two passes over the triangles.

mod cavity;
mod facets;
mod floors;
pub(super) mod shape;
mod surfaces;

use self::cavity::{Column, Sections};
use self::facets::{Class, Facets};
use self::floors::Floor;
use self::surfaces::PatchKind;
use crate::cam::area::fit_arcs;
use crate::error::{Error, Result};
use crate::geom::silhouette::silhouette;
use crate::geom::slice::SliceIndex;
use crate::geom::{DVec2, Mesh, Region};
use crate::plan::features::{
    Features, Hole, Island, Outline, Pocket, Slot, Step, Surface3d, TopFace,
};

/// At most this many cavity floors are followed up the part (each walks the levels).
const MAX_CAVITY_FLOORS: usize = 500;

/// Options of [`recognise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecogniseOptions {
    /// Geometric tolerance, mm: heights within it are one level, arcs are fitted within
    /// it, sections are taken this far above and below each level.
    pub tolerance: f64,
    /// Holes of smaller diameter are not reported (a note says so).
    pub min_hole_diameter: f64,
    /// Slots, pockets and steps narrower than this are not reported (a note says so).
    pub min_slot_width: f64,
    /// Walls sloped up to this many degrees from vertical are drafted walls; steeper
    /// constant slopes are chamfers.
    pub max_draft_deg: f64,
    /// A cavity at least this many times as long as wide, with straight sides, is a slot.
    pub slot_ratio: f64,
}

impl Default for RecogniseOptions {
    fn default() -> Self {
        RecogniseOptions {
            tolerance: 0.01,
            min_hole_diameter: 1.0,
            min_slot_width: 1.0,
            max_draft_deg: 15.0,
            slot_ratio: 2.0,
        }
    }
}

impl RecogniseOptions {
    fn check(&self) -> Result<()> {
        let pos = |v: f64, name: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(format!(
                    "recognise: {name} must be positive, not {v}"
                )))
            }
        };
        pos(self.tolerance, "tolerance")?;
        pos(self.min_hole_diameter, "min_hole_diameter")?;
        pos(self.min_slot_width, "min_slot_width")?;
        pos(self.slot_ratio, "slot_ratio")?;
        if !(self.max_draft_deg.is_finite() && (0.0..90.0).contains(&self.max_draft_deg)) {
            return Err(Error::invalid(format!(
                "recognise: max_draft_deg must be in [0, 90), not {}",
                self.max_draft_deg
            )));
        }
        Ok(())
    }
}

/// The machining features of `mesh` (work coordinates, Z up). Errors only on options
/// out of range or a mesh with bad indices or no triangles; anything it cannot read as a
/// feature is left out with a note.
pub fn recognise(mesh: &Mesh, opts: &RecogniseOptions) -> Result<Features> {
    opts.check()?;
    mesh.check_indices()?;
    if mesh.triangles.is_empty() {
        return Err(Error::invalid("recognise: the mesh has no triangles"));
    }
    let tol = opts.tolerance;
    let bounds = mesh.bounds();
    if !bounds.min.is_finite() || !bounds.max.is_finite() {
        return Err(Error::invalid(
            "recognise: the mesh has non-finite vertices",
        ));
    }
    let mut out = Features {
        bounds: Some(bounds),
        ..Default::default()
    };
    let f = Facets::new(mesh, tol);
    if f.open_edges > 0 || f.nonmanifold_edges > 0 {
        out.notes.push(format!(
            "the mesh is not watertight ({} open, {} non-manifold edges): features are read from the sections that close",
            f.open_edges, f.nonmanifold_edges
        ));
    }

    // Outline.
    let sil = silhouette(mesh);
    let outer = Region::from_loops(sil.outers().cloned().collect());
    if outer.is_empty() {
        out.notes
            .push("no up-facing triangles: the part has no outline seen from above".into());
    } else {
        out.outline = Some(Outline {
            region: fit_arcs(&outer, tol),
            top: bounds.max.z,
            bottom: bounds.min.z,
        });
    }

    // Floors, the small ones left to the sloped patches.
    let min_area = 0.25 * opts.min_hole_diameter.min(opts.min_slot_width).powi(2);
    let (floors, small): (Vec<Floor>, Vec<Floor>) = floors::floors(mesh, &f, tol)
        .into_iter()
        .partition(|fl| fl.area >= min_area);
    let mut class = f.class.clone();
    for fl in &small {
        for &t in &fl.triangles {
            class[t as usize] = Class::Slope;
        }
    }
    if !small.is_empty() {
        out.notes.push(format!(
            "{} flat face(s) smaller than {min_area:.3} mm² taken as part of the surfaces around them",
            small.len()
        ));
    }

    // Top face.
    if let Some(ztop) = floors.iter().map(|fl| fl.z).reduce(f64::max) {
        if ztop >= bounds.max.z - tol {
            let area = floors
                .iter()
                .filter(|fl| (fl.z - ztop).abs() <= tol)
                .map(|fl| fl.area)
                .sum();
            out.top = Some(TopFace { z: ztop, area });
        }
    }

    // Holes.
    let (found, hole_notes) = crate::cam::drill::find_holes(mesh, 0.0, f64::INFINITY, tol);
    out.notes.extend(hole_notes);
    let mut skipped_holes = 0;
    for h in &found {
        if h.diameter < opts.min_hole_diameter {
            skipped_holes += 1;
            continue;
        }
        out.holes.push(Hole {
            center: h.center,
            diameter: h.diameter,
            top: h.top,
            bottom: h.bottom,
            through: h.through,
        });
    }
    if skipped_holes > 0 {
        out.notes.push(format!(
            "{skipped_holes} hole(s) smaller than D{} not reported",
            opts.min_hole_diameter
        ));
    }

    // Cavities.
    let cavity_floors: Vec<&Floor> = floors
        .iter()
        .filter(|fl| fl.rising)
        .filter(|fl| {
            !found.iter().any(|h| {
                (fl.z - h.bottom).abs() <= 2.0 * tol
                    && fl.point.distance(h.center) < 0.5 * h.diameter + tol
            })
        })
        .collect();
    let mut columns: Vec<Column> = Vec::new();
    let mut cavity_floors = cavity_floors;
    if cavity_floors.len() > MAX_CAVITY_FLOORS {
        cavity_floors.sort_by(|a, b| b.area.total_cmp(&a.area));
        out.notes.push(format!(
            "{} cavity floors: only the {MAX_CAVITY_FLOORS} largest are read (the part looks terraced or freeform)",
            cavity_floors.len()
        ));
        cavity_floors.truncate(MAX_CAVITY_FLOORS);
    }
    if !cavity_floors.is_empty() {
        let sections = Sections::new(SliceIndex::new(mesh), outer.clone(), tol);
        let mut levels: Vec<f64> = floors.iter().map(|fl| fl.z).collect();
        levels.push(bounds.max.z);
        levels.sort_by(f64::total_cmp);
        levels.dedup_by(|a, b| (*a - *b).abs() <= tol);
        for fl in cavity_floors {
            let dup = columns.iter().any(|c| {
                (c.floor - fl.z).abs() <= 2.0 * tol
                    && c.at_floor.face.to_region().contains(fl.point)
            });
            if dup {
                continue;
            }
            match sections.column(fl.z, fl.point, &levels, tol) {
                Some(c) => columns.push(c),
                None => out.notes.push(format!(
                    "the floor at Z {:.3} near ({:.3}, {:.3}) is covered: no cavity above it opens to the top",
                    fl.z, fl.point.x, fl.point.y
                )),
            }
        }
        let patches = sloped_patches(mesh, &f, &class, &sil, opts, &mut out);
        let mut draft_used = vec![false; patches.len()];
        let mut pocket_points: Vec<DVec2> = Vec::new();
        for c in &columns {
            read_column(
                c,
                &sections,
                &levels,
                &patches,
                &mut draft_used,
                opts,
                &mut out,
                &mut pocket_points,
            );
        }
        // stepped pockets: the mouth of one is the floor of another around it
        let parents: Vec<Option<usize>> = (0..out.pockets.len())
            .map(|i| {
                let p = &out.pockets[i];
                (0..out.pockets.len()).find(|&j| {
                    j != i
                        && (out.pockets[j].floor - p.top).abs() <= 2.0 * tol
                        && out.pockets[j].region.contains(pocket_points[i])
                })
            })
            .collect();
        for (p, parent) in out.pockets.iter_mut().zip(parents) {
            p.parent = parent;
        }
        for (i, p) in patches.iter().enumerate() {
            if let PatchKind::Draft(a) = p.kind {
                if !draft_used[i] {
                    out.notes.push(format!(
                        "a wall drafted {a:.2}° between Z {:.3} and {:.3} belongs to no pocket (an outside or step wall): profile it with a tapered tool or as 3D",
                        p.bounds.min.z, p.bounds.max.z
                    ));
                }
            }
        }
        out.notes.extend(sections.notes.into_inner());
    } else {
        let patches = sloped_patches(mesh, &f, &class, &sil, opts, &mut out);
        for p in &patches {
            if let PatchKind::Draft(a) = p.kind {
                out.notes.push(format!(
                    "a wall drafted {a:.2}° between Z {:.3} and {:.3} belongs to no pocket",
                    p.bounds.min.z, p.bounds.max.z
                ));
            }
        }
    }

    let overhang: f64 = (0..mesh.triangles.len())
        .filter(|&t| class[t] == Class::Down)
        .filter(|&t| mesh.corners(t).iter().all(|c| c.z > bounds.min.z + tol))
        .map(|t| -facets::plan_area(mesh, t))
        .sum();
    if overhang > 0.0 {
        out.notes.push(format!(
            "{overhang:.1} mm² of flat faces look down above the part's bottom (undercuts): not reachable from above"
        ));
    }
    Ok(out)
}

/// The sloped patches, classified; the 3D ones go to `out.surfaces`.
/// `sil` is the whole mesh's silhouette: the footprint of a patch holding every
/// up-facing triangle (a height field's top).
fn sloped_patches(
    mesh: &Mesh,
    f: &Facets,
    class: &[Class],
    sil: &Region,
    opts: &RecogniseOptions,
    out: &mut Features,
) -> Vec<surfaces::Patch> {
    let groups = f.groups(|t| class[t] == Class::Slope, |_, _| true);
    let up = |t: usize| facets::plan_area(mesh, t) > 0.0;
    let all_up = (0..mesh.triangles.len()).filter(|&t| up(t)).count();
    let mut patches = Vec::with_capacity(groups.len());
    for g in groups {
        let p = surfaces::classify(mesh, f, class, g, opts.max_draft_deg, opts.tolerance);
        if let PatchKind::Surface(kind, radius) = p.kind {
            let ups = p.triangles.iter().filter(|&&t| up(t as usize)).count();
            let region = if ups == all_up {
                sil.clone()
            } else {
                surfaces::footprint(mesh, &p.triangles)
            };
            if region.is_empty() {
                out.notes.push(format!(
                    "a sloped area facing down between Z {:.3} and {:.3} (an undercut) is not reachable from above",
                    p.bounds.min.z, p.bounds.max.z
                ));
            } else {
                out.surfaces.push(Surface3d {
                    kind,
                    region,
                    z_min: p.bounds.min.z,
                    z_max: p.bounds.max.z,
                    radius,
                });
            }
        }
        patches.push(p);
    }
    patches
}

/// Turns one cavity column into a pocket, slot or step.
#[allow(clippy::too_many_arguments)]
fn read_column(
    c: &Column,
    sections: &Sections,
    levels: &[f64],
    patches: &[surfaces::Patch],
    draft_used: &mut [bool],
    opts: &RecogniseOptions,
    out: &mut Features,
    pocket_points: &mut Vec<DVec2>,
) {
    let tol = opts.tolerance;
    let at_floor = c.at_floor.face.to_region();
    let region = fit_arcs(&c.at_top.face.to_region(), tol);
    let width = shape::min_width(&at_floor, tol, 256);
    let what = if c.at_top.closed { "pocket" } else { "step" };
    if width < opts.min_slot_width {
        out.notes.push(format!(
            "a {what} {width:.3} mm wide at Z {:.3}..{:.3} near ({:.3}, {:.3}) is narrower than {} mm: not reported",
            c.floor, c.top, c.point.x, c.point.y, opts.min_slot_width
        ));
        return;
    }
    let islands = c.at_floor.face.holes.len();
    if islands == 0 {
        if let Some(s) = shape::slot_shape(&region, opts.slot_ratio, tol) {
            let outline = sections.outline();
            let out_of_part = |p: DVec2, dir: DVec2| !outline.contains(p + dir * (2.0 * tol));
            let ends_open = [
                out_of_part(s.ends[0], -s.axis),
                out_of_part(s.ends[1], s.axis),
            ];
            let side_open =
                out_of_part(s.sides[0], -s.axis.perp()) || out_of_part(s.sides[1], s.axis.perp());
            if c.at_top.closed || !side_open {
                // an open end's centre line runs out to the end of the area
                let start = if ends_open[0] { s.ends[0] } else { s.start };
                let end = if ends_open[1] { s.ends[1] } else { s.end };
                out.slots.push(Slot {
                    region,
                    start,
                    end,
                    width: s.width,
                    top: c.top,
                    floor: c.floor,
                    open: !c.at_top.closed,
                });
                return;
            }
        }
    }
    if !c.at_top.closed {
        // Taken just above the floor, the area is clear of everything standing on the
        // floor at every height (a boss's fillet or draft narrows it only higher up).
        out.steps.push(Step {
            region: fit_arcs(&at_floor, tol),
            top: c.top,
            floor: c.floor,
        });
        return;
    }
    let bbox = region.bounds().expanded(tol);
    let mut draft_deg: f64 = 0.0;
    for (i, p) in patches.iter().enumerate() {
        if let PatchKind::Draft(a) = p.kind {
            let b = p.bounds.xy();
            let inside = bbox.contains(b.min) && bbox.contains(b.max);
            if inside && p.bounds.min.z >= c.floor - tol && p.bounds.max.z <= c.top + tol {
                draft_deg = draft_deg.max(a);
                draft_used[i] = true;
            }
        }
    }
    let islands = c
        .at_floor
        .face
        .holes
        .iter()
        .map(|h| {
            let outer = h.reversed();
            let q = shape::interior_point(&outer);
            let top = levels
                .iter()
                .copied()
                .filter(|&z| z > c.floor + 2.0 * tol && z < c.top - tol)
                .find(|&z| !sections.solid_above(z, q, tol))
                .unwrap_or(c.top);
            Island {
                region: fit_arcs(&Region::from_contour(outer), tol),
                top,
            }
        })
        .collect();
    let corner = shape::corner_radius(&at_floor, tol);
    out.pockets.push(Pocket {
        region,
        top: c.top,
        floor: c.floor,
        corner_radius: if corner.is_finite() { corner } else { 0.0 },
        min_width: width,
        draft_deg,
        islands,
        parent: None,
    });
    pocket_points.push(c.point);
}
