//! Machining features of a part: what a machinist reads off a drawing or a model before
//! choosing operations. Everything is in the coordinates of the geometry given
//! (for a job: work coordinates), millimetres, Z up.
//!
//! [`recognise`](crate::plan::recognise::recognise) finds them on a mesh (2.5D prismatic parts with holes, pockets, slots
//! and steps, plus the 3D areas that need 3D finishing); `plan::drawing_features` makes the
//! same list from a 2D drawing. `plan::planner` turns a list into operations.

use crate::geom::aabb::Aabb3;
use crate::geom::region::Region;
use glam::DVec2;

/// The machining features of one part.
#[derive(Debug, Clone, Default)]
pub struct Features {
    /// Bounds of the part.
    pub bounds: Option<Aabb3>,
    /// The part's top face, where it has a flat one at its highest point.
    pub top: Option<TopFace>,
    /// The outline for the outside profile.
    pub outline: Option<Outline>,
    /// Closed pockets (enclosed by material on every side), stepped pockets as separate
    /// entries whose `parent` is the pocket they open from.
    pub pockets: Vec<Pocket>,
    /// Vertical round holes, through or blind.
    pub holes: Vec<Hole>,
    /// Slots: pockets (or open cuts) of one width along a straight centre line.
    pub slots: Vec<Slot>,
    /// Steps: areas cut down from the side, open to the outside of the part.
    pub steps: Vec<Step>,
    /// Areas whose surface is neither flat nor vertical: fillets, chamfers, freeform.
    pub surfaces: Vec<Surface3d>,
    /// What the recognition could not place or chose to skip, and why.
    pub notes: Vec<String>,
}

/// The flat face at the top of the part.
#[derive(Debug, Clone)]
pub struct TopFace {
    pub z: f64,
    /// Its area in plan, mm².
    pub area: f64,
}

/// The part's outline seen from above and the heights the outside profile runs between.
#[derive(Debug, Clone)]
pub struct Outline {
    /// Outer boundary of the footprint (no holes: holes are other features).
    pub region: Region,
    pub top: f64,
    pub bottom: f64,
}

/// A closed pocket.
#[derive(Debug, Clone)]
pub struct Pocket {
    /// The area to clear at the pocket's top (the section just below its mouth), the
    /// islands that reach the mouth as holes of the region; lower islands are only in
    /// `islands`.
    pub region: Region,
    /// Z of the pocket's mouth and of its floor.
    pub top: f64,
    pub floor: f64,
    /// Smallest radius of the pocket's concave (inside) corners; 0 for a sharp corner.
    /// A tool of radius above it cannot finish the corners.
    pub corner_radius: f64,
    /// Narrowest place a tool must pass through, as a diameter, just above the floor
    /// (islands included): for each wall, the largest disc inside the area touching the
    /// wall at its middle; the smallest of these (concave corner arcs left out: that
    /// limit is `corner_radius`). A tool this size touches every wall.
    pub min_width: f64,
    /// Largest angle of a wall from vertical, degrees (0 for vertical walls).
    pub draft_deg: f64,
    /// The islands standing in the pocket: their outline and top.
    pub islands: Vec<Island>,
    /// Index in `Features::pockets` of the pocket whose floor this one opens from.
    pub parent: Option<usize>,
}

/// An island in a pocket.
#[derive(Debug, Clone)]
pub struct Island {
    pub region: Region,
    pub top: f64,
}

/// A vertical cylindrical hole, as the drill strategy finds it.
pub use crate::cam::drill::Hole;

/// A slot.
#[derive(Debug, Clone)]
pub struct Slot {
    pub region: Region,
    /// End points of the centre line: a round end's arc centre, half the width in
    /// from a closed square end, the end of the area at an open end.
    pub start: DVec2,
    pub end: DVec2,
    pub width: f64,
    pub top: f64,
    pub floor: f64,
    /// True when one end (or both) runs out of the part's side.
    pub open: bool,
}

/// A step cut from the side of the part.
#[derive(Debug, Clone)]
pub struct Step {
    /// The area removed, in plan (it reaches the outline), as it is just above the floor:
    /// clear of whatever stands on the floor at every height.
    pub region: Region,
    pub top: f64,
    pub floor: f64,
}

/// What a 3D area looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceKind {
    /// A rounded edge between a flat face and a wall (constant radius).
    Fillet,
    /// A flat slope (a chamfer or draft face).
    Chamfer,
    /// Anything else.
    Freeform,
}

/// An area that needs 3D finishing.
#[derive(Debug, Clone)]
pub struct Surface3d {
    pub kind: SurfaceKind,
    /// Its footprint in plan.
    pub region: Region,
    pub z_min: f64,
    pub z_max: f64,
    /// For a fillet, its radius.
    pub radius: Option<f64>,
}

/// Holes grouped by through/blind (through first) and by diameter within `tolerance` of
/// the group's largest, largest first.
pub fn hole_groups(holes: &[Hole], tolerance: f64) -> Vec<Vec<Hole>> {
    let mut sorted: Vec<Hole> = holes.to_vec();
    sorted.sort_by(|a, b| {
        b.through
            .cmp(&a.through)
            .then(b.diameter.total_cmp(&a.diameter))
            .then(a.center.x.total_cmp(&b.center.x))
            .then(a.center.y.total_cmp(&b.center.y))
    });
    let mut groups: Vec<Vec<Hole>> = Vec::new();
    for h in sorted {
        match groups.last_mut() {
            Some(g)
                if (g[0].diameter - h.diameter).abs() <= tolerance && g[0].through == h.through =>
            {
                g.push(h)
            }
            _ => groups.push(vec![h]),
        }
    }
    groups
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hole(x: f64, d: f64, through: bool) -> Hole {
        Hole {
            center: DVec2::new(x, 0.0),
            diameter: d,
            top: 0.0,
            bottom: -5.0,
            through,
        }
    }

    #[test]
    fn holes_group_by_diameter_and_kind_largest_first() {
        let hs = [
            hole(0.0, 5.0, true),
            hole(1.0, 10.0, true),
            hole(2.0, 5.01, true),
            hole(3.0, 5.0, false),
        ];
        let g = hole_groups(&hs, 0.02);
        let sizes: Vec<(usize, f64, bool)> = g
            .iter()
            .map(|g| (g.len(), g[0].diameter, g[0].through))
            .collect();
        assert_eq!(
            sizes,
            vec![(1, 10.0, true), (2, 5.01, true), (1, 5.0, false)]
        );
    }
}
