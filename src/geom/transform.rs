//! Rigid setup transforms: how a model sits in work coordinates. Built from steps applied
//! in order (translate, rotate about X/Y/Z in degrees, mirror) as in a CAD system.

use glam::{DMat4, DVec3};
use serde::{Deserialize, Serialize};

/// An affine transform of model coordinates into work coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub matrix: DMat4,
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Transform {
    /// The transform that changes nothing.
    pub const IDENTITY: Transform = Transform {
        matrix: DMat4::IDENTITY,
    };

    /// A translation by `d`.
    pub fn translation(d: DVec3) -> Self {
        Transform {
            matrix: DMat4::from_translation(d),
        }
    }
    /// A rotation about `axis` by `degrees` (right-hand rule).
    pub fn rotation(axis: Axis, degrees: f64) -> Self {
        let a = degrees.to_radians();
        let matrix = match axis {
            Axis::X => DMat4::from_rotation_x(a),
            Axis::Y => DMat4::from_rotation_y(a),
            Axis::Z => DMat4::from_rotation_z(a),
        };
        Transform {
            matrix: snap(matrix),
        }
    }
    /// A mirror across the plane through the origin normal to `axis`.
    pub fn mirror(axis: Axis) -> Self {
        let s = match axis {
            Axis::X => DVec3::new(-1.0, 1.0, 1.0),
            Axis::Y => DVec3::new(1.0, -1.0, 1.0),
            Axis::Z => DVec3::new(1.0, 1.0, -1.0),
        };
        Transform {
            matrix: DMat4::from_scale(s),
        }
    }
    /// A uniform scale (units conversion).
    pub fn scale(s: f64) -> Self {
        Transform {
            matrix: DMat4::from_scale(DVec3::splat(s)),
        }
    }
    /// This transform followed by `next`.
    pub fn then(&self, next: &Transform) -> Transform {
        Transform {
            matrix: next.matrix * self.matrix,
        }
    }
    /// Applies the transform to a point.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.matrix.transform_point3(p)
    }
    /// The inverse transform.
    pub fn inverse(&self) -> Transform {
        Transform {
            matrix: self.matrix.inverse(),
        }
    }
    /// True when the transform flips handedness (a mirror).
    pub fn is_mirror(&self) -> bool {
        self.matrix.determinant() < 0.0
    }
}

/// Rounds matrix entries within 1e-15 of 0 or ±1 so that quarter turns are exact.
fn snap(m: DMat4) -> DMat4 {
    let mut a = m.to_cols_array();
    for v in &mut a {
        for t in [-1.0, 0.0, 1.0] {
            if (*v - t).abs() < 1e-15 {
                *v = t;
            }
        }
    }
    DMat4::from_cols_array(&a)
}

/// Which point of a box a work origin or placement refers to along one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Anchor {
    /// The minimum side (left, front, bottom).
    #[default]
    Min,
    /// The middle.
    Center,
    /// The maximum side (right, back, top).
    Max,
}

impl Anchor {
    /// The coordinate of this anchor between `lo` and `hi`.
    pub fn pick(self, lo: f64, hi: f64) -> f64 {
        match self {
            Anchor::Min => lo,
            Anchor::Center => 0.5 * (lo + hi),
            Anchor::Max => hi,
        }
    }
    /// Parses the words machinists use: left/front/bottom/min, center/middle,
    /// right/back/top/max.
    pub fn parse(s: &str) -> Option<Anchor> {
        match s.to_ascii_lowercase().as_str() {
            "min" | "left" | "front" | "bottom" => Some(Anchor::Min),
            "center" | "centre" | "middle" | "mid" => Some(Anchor::Center),
            "max" | "right" | "back" | "top" => Some(Anchor::Max),
            _ => None,
        }
    }
}

/// The translation that moves the anchored point of box `[min, max]` to the origin:
/// "place on stock", e.g. `(Min, Min, Max)` puts the front-left top corner at X0 Y0 Z0.
pub fn anchor_to_origin(min: DVec3, max: DVec3, anchors: [Anchor; 3]) -> Transform {
    let p = DVec3::new(
        anchors[0].pick(min.x, max.x),
        anchors[1].pick(min.y, max.y),
        anchors[2].pick(min.z, max.z),
    );
    Transform::translation(-p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quarter_turn_about_z_is_exact() {
        let t = Transform::rotation(Axis::Z, 90.0);
        assert_eq!(
            t.apply(DVec3::new(1.0, 0.0, 0.0)),
            DVec3::new(0.0, 1.0, 0.0)
        );
    }

    #[test]
    fn then_applies_in_order() {
        let t = Transform::translation(DVec3::X).then(&Transform::rotation(Axis::Z, 90.0));
        assert_eq!(t.apply(DVec3::ZERO), DVec3::new(0.0, 1.0, 0.0));
    }
}
