//! Stock: the raw material, as a box, a vertical cylinder or a mesh (a casting, the result
//! of an earlier job), in work coordinates.

use super::{Aabb3, DVec2, DVec3, Mesh};

/// The raw material.
#[derive(Debug, Clone, PartialEq)]
pub enum Stock {
    /// An axis-aligned block.
    Box(Aabb3),
    /// A vertical cylinder (axis along Z).
    Cylinder {
        center: DVec2,
        radius: f64,
        z_min: f64,
        z_max: f64,
    },
    /// Any closed mesh.
    Mesh(Mesh),
}

impl Stock {
    /// Bounding box of the stock.
    pub fn bounds(&self) -> Aabb3 {
        match self {
            Stock::Box(b) => *b,
            Stock::Cylinder {
                center,
                radius,
                z_min,
                z_max,
            } => Aabb3::new(
                DVec3::new(center.x - radius, center.y - radius, *z_min),
                DVec3::new(center.x + radius, center.y + radius, *z_max),
            ),
            Stock::Mesh(m) => m.bounds(),
        }
    }
    /// Top of the stock (Z).
    pub fn top(&self) -> f64 {
        self.bounds().max.z
    }
    /// Bottom of the stock (Z).
    pub fn bottom(&self) -> f64 {
        self.bounds().min.z
    }
    /// Moves the stock by `d`.
    pub fn translate(&mut self, d: DVec3) {
        match self {
            Stock::Box(b) => {
                b.min += d;
                b.max += d;
            }
            Stock::Cylinder {
                center,
                z_min,
                z_max,
                ..
            } => {
                *center += d.truncate();
                *z_min += d.z;
                *z_max += d.z;
            }
            Stock::Mesh(m) => {
                for v in &mut m.vertices {
                    *v += d;
                }
            }
        }
    }
}
