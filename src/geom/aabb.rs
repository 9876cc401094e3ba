//! Axis-aligned bounding boxes in 2D and 3D.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// An axis-aligned box in 3D. The empty box has `min > max`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aabb3 {
    pub min: DVec3,
    pub max: DVec3,
}

impl Default for Aabb3 {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Aabb3 {
    /// The box containing nothing; growing it by a point gives that point.
    pub const EMPTY: Aabb3 = Aabb3 {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    /// The box with corners `a` and `b` in any order.
    pub fn new(a: DVec3, b: DVec3) -> Self {
        Aabb3 {
            min: a.min(b),
            max: a.max(b),
        }
    }
    /// The smallest box holding all `points`.
    pub fn from_points(points: impl IntoIterator<Item = DVec3>) -> Self {
        let mut b = Self::EMPTY;
        for p in points {
            b.grow(p);
        }
        b
    }
    /// True when the box holds no point.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y || self.min.z > self.max.z
    }
    /// Grows the box to hold `p`.
    pub fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    /// The union of two boxes.
    pub fn union(&self, o: &Aabb3) -> Aabb3 {
        Aabb3 {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    /// Size along each axis (zero for the empty box).
    pub fn size(&self) -> DVec3 {
        if self.is_empty() {
            DVec3::ZERO
        } else {
            self.max - self.min
        }
    }
    /// Centre point.
    pub fn center(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }
    /// The box grown by `d` on every side.
    pub fn expanded(&self, d: DVec3) -> Aabb3 {
        Aabb3 {
            min: self.min - d,
            max: self.max + d,
        }
    }
    /// True when `p` is inside or on the boundary.
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
    /// True when the boxes share at least a point.
    pub fn intersects(&self, o: &Aabb3) -> bool {
        self.min.cmple(o.max).all() && o.min.cmple(self.max).all()
    }
    /// The XY footprint.
    pub fn xy(&self) -> Aabb2 {
        Aabb2 {
            min: self.min.truncate(),
            max: self.max.truncate(),
        }
    }
    /// `[[xmin,ymin,zmin],[xmax,ymax,zmax]]`, the form reports use.
    pub fn to_array(&self) -> [[f64; 3]; 2] {
        [self.min.to_array(), self.max.to_array()]
    }
}

/// An axis-aligned box in 2D. The empty box has `min > max`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aabb2 {
    pub min: DVec2,
    pub max: DVec2,
}

impl Default for Aabb2 {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Aabb2 {
    /// The box containing nothing.
    pub const EMPTY: Aabb2 = Aabb2 {
        min: DVec2::splat(f64::INFINITY),
        max: DVec2::splat(f64::NEG_INFINITY),
    };

    /// The box with corners `a` and `b` in any order.
    pub fn new(a: DVec2, b: DVec2) -> Self {
        Aabb2 {
            min: a.min(b),
            max: a.max(b),
        }
    }
    /// The smallest box holding all `points`.
    pub fn from_points(points: impl IntoIterator<Item = DVec2>) -> Self {
        let mut b = Self::EMPTY;
        for p in points {
            b.grow(p);
        }
        b
    }
    /// True when the box holds no point.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y
    }
    /// Grows the box to hold `p`.
    pub fn grow(&mut self, p: DVec2) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    /// The union of two boxes.
    pub fn union(&self, o: &Aabb2) -> Aabb2 {
        Aabb2 {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    /// Size along each axis (zero for the empty box).
    pub fn size(&self) -> DVec2 {
        if self.is_empty() {
            DVec2::ZERO
        } else {
            self.max - self.min
        }
    }
    /// The box grown by `d` on every side.
    pub fn expanded(&self, d: f64) -> Aabb2 {
        Aabb2 {
            min: self.min - DVec2::splat(d),
            max: self.max + DVec2::splat(d),
        }
    }
    /// True when `p` is inside or on the boundary.
    pub fn contains(&self, p: DVec2) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
    /// True when the boxes share at least a point.
    pub fn intersects(&self, o: &Aabb2) -> bool {
        self.min.cmple(o.max).all() && o.min.cmple(self.max).all()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_box_grows_to_point() {
        let mut b = Aabb3::EMPTY;
        assert!(b.is_empty());
        b.grow(DVec3::new(1.0, 2.0, 3.0));
        assert!(!b.is_empty());
        assert_eq!(b.size(), DVec3::ZERO);
        assert!(b.contains(DVec3::new(1.0, 2.0, 3.0)));
    }
}
