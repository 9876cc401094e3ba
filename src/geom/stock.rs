//! Stock: the raw material, as a box, a vertical cylinder or a mesh (a casting, the result
//! of an earlier job), in work coordinates.

use super::{Aabb3, DVec2, DVec3, Mesh};
use crate::error::{Error, Result};
use std::path::Path;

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
    /// Reads a stock as `swarf sim --stock` takes it: a box
    /// `XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX`, a cylinder `cylinder:CX,CY,RADIUS,ZMIN,ZMAX`, or
    /// the path of a mesh file (STL/OBJ) in work coordinates.
    pub fn parse(s: &str) -> Result<Stock> {
        let expected = |what: &str| {
            Error::invalid(format!("stock `{s}`: expected {what}"))
                .hint("a box is XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX; a cylinder cylinder:CX,CY,R,ZMIN,ZMAX; or a mesh file")
        };
        if let Some(rest) = s
            .strip_prefix("cylinder:")
            .or_else(|| s.strip_prefix("cyl:"))
        {
            let v = super::parse_numbers::<5>(rest)
                .ok_or_else(|| expected("five numbers CX,CY,RADIUS,ZMIN,ZMAX"))?;
            if !(v[2] > 0.0 && v[3] < v[4]) {
                return Err(Error::invalid(format!(
                    "stock `{s}`: need a positive radius and ZMIN < ZMAX"
                )));
            }
            return Ok(Stock::Cylinder {
                center: DVec2::new(v[0], v[1]),
                radius: v[2],
                z_min: v[3],
                z_max: v[4],
            });
        }
        let path = Path::new(s);
        if path.exists() {
            return Ok(Stock::Mesh(super::load_mesh(path, 1.0)?));
        }
        let v = super::parse_numbers::<6>(s).ok_or_else(|| {
            expected("six numbers XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX (or a mesh file that exists)")
        })?;
        let (a, b) = (DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5]));
        if !(a.x < b.x && a.y < b.y && a.z < b.z) {
            return Err(Error::invalid(format!(
                "stock `{s}`: each minimum must be below its maximum"
            )));
        }
        Ok(Stock::Box(Aabb3::new(a, b)))
    }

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
