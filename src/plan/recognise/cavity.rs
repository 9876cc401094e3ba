//! Cavities: the empty space standing on a floor, followed up through the sections of
//! the part until it opens (its mouth). A cavity enclosed by material at the height just
//! below its mouth is a pocket (or a closed slot); one that reaches the outline is a step
//! (or an open slot).

use crate::cam::area::{slice_notes, slice_options};
use crate::geom::slice::{SliceIndex, SliceOptions};
use crate::geom::{Contour, DVec2, Face, Region};
use std::cell::RefCell;
use std::collections::HashMap;

/// The part's sections, each computed once.
pub struct Sections<'a> {
    index: SliceIndex<'a>,
    opts: SliceOptions,
    outline: Region,
    cache: RefCell<HashMap<u64, Region>>,
    pub notes: RefCell<Vec<String>>,
}

/// The empty space around a point at one height.
#[derive(Debug, Clone)]
pub struct Cavity {
    /// The empty area containing the point (its islands as holes).
    pub face: Face,
    /// Enclosed by material (false: it reaches the outline).
    pub closed: bool,
}

/// A cavity followed from its floor to its mouth.
#[derive(Debug, Clone)]
pub struct Column {
    pub floor: f64,
    pub top: f64,
    pub point: DVec2,
    /// The cavity just above the floor and just below the mouth.
    pub at_floor: Cavity,
    pub at_top: Cavity,
}

impl<'a> Sections<'a> {
    /// Sections of the mesh `index` is built on; open cavities are bounded by `outline`.
    pub fn new(index: SliceIndex<'a>, outline: Region, tolerance: f64) -> Self {
        Sections {
            index,
            opts: slice_options(tolerance),
            outline,
            cache: RefCell::new(HashMap::new()),
            notes: RefCell::new(Vec::new()),
        }
    }

    /// The material just below `z`.
    pub fn at(&self, z: f64) -> Region {
        if let Some(r) = self.cache.borrow().get(&z.to_bits()) {
            return r.clone();
        }
        let level = self.index.slice(z, &self.opts);
        let mut notes = self.notes.borrow_mut();
        let before = notes.len();
        slice_notes(&level, &mut notes);
        if notes.len() > before && notes[..before].iter().any(|n| *n == notes[before]) {
            notes.truncate(before);
        }
        self.cache
            .borrow_mut()
            .insert(z.to_bits(), level.region.clone());
        level.region
    }

    /// The cavity containing `p` in the section just below `z`; `None` when `p` is in
    /// material there.
    pub fn cavity(&self, z: f64, p: DVec2) -> Option<Cavity> {
        let s = self.at(z);
        let around = s
            .loops()
            .iter()
            .filter(|c| c.winding_number(p) != 0)
            .min_by(|a, b| a.signed_area().abs().total_cmp(&b.signed_area().abs()));
        match around {
            Some(c) if c.is_ccw() => None,
            Some(hole) => {
                let inside: Vec<Contour> = s
                    .loops()
                    .iter()
                    .filter(|c| {
                        c.signed_area().abs() < hole.signed_area().abs()
                            && c.vertices
                                .first()
                                .is_some_and(|v| hole.winding_number(v.p) != 0)
                    })
                    .cloned()
                    .chain(std::iter::once(hole.clone()))
                    .collect();
                face_at(&Region::from_loops(inside), p).map(|face| Cavity { face, closed: true })
            }
            None => face_at(&self.outline.difference(&s), p).map(|face| Cavity {
                face,
                closed: false,
            }),
        }
    }

    /// Follows the cavity standing on the floor at `floor` through `point` up the
    /// `levels` (heights of flat faces and the part's top, ascending): the mouth is the
    /// first level where the cavity just above is open while the one below was closed,
    /// or is larger (it joins a wider cavity or the air above the part).
    pub fn column(&self, floor: f64, point: DVec2, levels: &[f64], tol: f64) -> Option<Column> {
        let at_floor = self.cavity(floor + tol, point)?;
        let mut below = at_floor.clone();
        for &z in levels.iter().filter(|&&z| z > floor + 2.0 * tol) {
            let under = self.cavity(z - tol, point).unwrap_or_else(|| below.clone());
            let grown = match self.cavity(z + tol, point) {
                None => true,
                Some(above) => {
                    let slack = tol * under.face.outer.perimeter();
                    // A closed cavity ends where its outline widens (an island ending
                    // inside it does not end it); an open one also where material
                    // standing in it ends (the top of a boss on a floor cleared from the
                    // side).
                    (above.closed != under.closed)
                        || above.face.outer.signed_area() > under.face.outer.signed_area() + slack
                        || (!under.closed && above.face.area() > under.face.area() + slack)
                }
            };
            below = under;
            if grown {
                return Some(Column {
                    floor,
                    top: z,
                    point,
                    at_floor,
                    at_top: below,
                });
            }
        }
        None
    }

    /// Whether `p` is in material just above `z`.
    pub fn solid_above(&self, z: f64, p: DVec2, tol: f64) -> bool {
        self.at(z + tol).contains(p)
    }

    /// The part's outline.
    pub fn outline(&self) -> &Region {
        &self.outline
    }
}

/// The face of `r` that contains `p`.
fn face_at(r: &Region, p: DVec2) -> Option<Face> {
    r.faces()
        .into_iter()
        .filter(|f| f.to_region().contains(p))
        .min_by(|a, b| a.area().total_cmp(&b.area()))
}
