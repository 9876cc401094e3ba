//! The 3D view: an orbiting orthographic camera and the geometry it draws (toolpath runs,
//! stock box, model feature edges), kept as plain data so it is computed once per load
//! and tested without a window.

use crate::geom::{Aabb3, DVec3, Mesh};
use crate::toolpath::Toolpath;
use egui::{Color32, Pos2, Rect, Stroke, Vec2};

/// An orthographic camera orbiting a target point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Rotation about the work Z axis (radians).
    pub yaw: f64,
    /// Tilt of the view from looking straight down (radians): 0 is the top view.
    pub pitch: f64,
    /// Pixels per millimetre.
    pub scale: f64,
    /// The work point at the centre of the view.
    pub target: DVec3,
}

impl Default for Camera {
    fn default() -> Self {
        Camera::isometric()
    }
}

impl Camera {
    /// The usual isometric view from the front right.
    pub fn isometric() -> Self {
        Camera {
            yaw: -std::f64::consts::FRAC_PI_4,
            pitch: 0.955,
            scale: 4.0,
            target: DVec3::ZERO,
        }
    }
    /// Looking straight down, X to the right, Y up.
    pub fn top() -> Self {
        Camera {
            yaw: 0.0,
            pitch: 0.0,
            scale: 4.0,
            target: DVec3::ZERO,
        }
    }
    /// Looking from the front (−Y), X to the right, Z up.
    pub fn front() -> Self {
        Camera {
            yaw: 0.0,
            pitch: std::f64::consts::FRAC_PI_2,
            scale: 4.0,
            target: DVec3::ZERO,
        }
    }

    /// The point in view coordinates: x to the right, y up, z towards the viewer (mm).
    pub fn to_view(&self, p: DVec3) -> DVec3 {
        let d = p - self.target;
        let (sy, cy) = self.yaw.sin_cos();
        let x = d.x * cy + d.y * sy;
        let y = -d.x * sy + d.y * cy;
        let (sp, cp) = self.pitch.sin_cos();
        DVec3::new(x, y * cp + d.z * sp, -y * sp + d.z * cp)
    }

    /// Screen position of a work point in a view of `rect`.
    pub fn project(&self, p: DVec3, rect: Rect) -> Pos2 {
        let v = self.to_view(p);
        let c = rect.center();
        Pos2::new(
            c.x + (v.x * self.scale) as f32,
            c.y - (v.y * self.scale) as f32,
        )
    }

    /// Centres `bounds` and zooms so that they fill `rect` with a margin.
    pub fn fit(&mut self, bounds: &Aabb3, rect: Rect) {
        if bounds.is_empty() {
            return;
        }
        self.target = bounds.center();
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for i in 0..8 {
            let c = DVec3::new(
                if i & 1 == 0 {
                    bounds.min.x
                } else {
                    bounds.max.x
                },
                if i & 2 == 0 {
                    bounds.min.y
                } else {
                    bounds.max.y
                },
                if i & 4 == 0 {
                    bounds.min.z
                } else {
                    bounds.max.z
                },
            );
            let v = self.to_view(c);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let size = (hi - lo).max(DVec3::splat(1e-3));
        let sx = rect.width() as f64 * 0.9 / size.x;
        let sy = rect.height() as f64 * 0.9 / size.y;
        self.scale = sx.min(sy).clamp(1e-3, 1e4);
    }

    /// Orbits by a mouse drag of `delta` pixels.
    pub fn orbit(&mut self, delta: Vec2) {
        self.yaw -= delta.x as f64 * 0.01;
        self.pitch = (self.pitch - delta.y as f64 * 0.01).clamp(0.0, std::f64::consts::PI);
    }

    /// Pans by a drag of `delta` pixels.
    pub fn pan(&mut self, delta: Vec2) {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let dx = -delta.x as f64 / self.scale;
        let dy = delta.y as f64 / self.scale;
        // Screen right and up expressed in work coordinates.
        let right = DVec3::new(cy, sy, 0.0);
        let up = DVec3::new(-sy * cp, cy * cp, sp);
        self.target += right * dx + up * dy;
    }

    /// Zooms by `factor` about the view centre.
    pub fn zoom(&mut self, factor: f64) {
        self.scale = (self.scale * factor).clamp(1e-3, 1e4);
    }
}

/// A run of toolpath points drawn with one stroke.
#[derive(Debug, Clone, PartialEq)]
pub struct PathRun {
    pub section: usize,
    pub rapid: bool,
    pub points: Vec<DVec3>,
}

/// Splits a toolpath into runs of rapids and feeds per section, arcs sampled to
/// `tolerance`. A run starts where the previous one ended, so the path is continuous.
pub fn path_runs(tp: &Toolpath, tolerance: f64) -> Vec<PathRun> {
    let mut runs: Vec<PathRun> = Vec::new();
    let mut pos = tp.first_position().unwrap_or(DVec3::ZERO);
    let mut buf = Vec::new();
    for st in tp.walk(None) {
        buf.clear();
        crate::toolpath::sample_move(st.from, st.mv, tolerance, &mut buf);
        for &(p, rapid) in &buf {
            match runs.last_mut() {
                Some(r) if r.section == st.section && r.rapid == rapid => r.points.push(p),
                _ => runs.push(PathRun {
                    section: st.section,
                    rapid,
                    points: vec![pos, p],
                }),
            }
            pos = p;
        }
    }
    runs
}

/// Edges of `mesh` where the faces meet at more than `angle_deg`, and boundary edges:
/// the lines that show a part's shape without drawing every triangle.
pub fn feature_edges(mesh: &Mesh, angle_deg: f64) -> Vec<[DVec3; 2]> {
    let normals = mesh.face_normals();
    let mut edges: Vec<(u64, u32)> = Vec::with_capacity(mesh.triangles.len() * 3);
    for (i, t) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.push((((a.min(b) as u64) << 32) | a.max(b) as u64, i as u32));
        }
    }
    edges.sort_unstable();
    let cos_limit = angle_deg.to_radians().cos();
    let mut out = Vec::new();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 {
            j += 1;
        }
        let sharp = j - i != 2
            || normals[edges[i].1 as usize].dot(normals[edges[i + 1].1 as usize]) < cos_limit;
        if sharp {
            let (a, b) = (
                (edges[i].0 >> 32) as usize,
                (edges[i].0 & 0xffff_ffff) as usize,
            );
            out.push([mesh.vertices[a], mesh.vertices[b]]);
        }
        i = j;
    }
    out
}

/// The twelve edges of a box.
pub fn box_edges(b: &Aabb3) -> Vec<[DVec3; 2]> {
    let c = |i: usize| {
        DVec3::new(
            if i & 1 == 0 { b.min.x } else { b.max.x },
            if i & 2 == 0 { b.min.y } else { b.max.y },
            if i & 4 == 0 { b.min.z } else { b.max.z },
        )
    };
    let mut out = Vec::new();
    for i in 0..8 {
        for bit in [1, 2, 4] {
            if i & bit == 0 {
                out.push([c(i), c(i | bit)]);
            }
        }
    }
    out
}

/// A distinct colour for section `i`.
pub fn section_color(i: usize) -> Color32 {
    const PALETTE: [Color32; 8] = [
        Color32::from_rgb(66, 165, 245),
        Color32::from_rgb(102, 187, 106),
        Color32::from_rgb(255, 167, 38),
        Color32::from_rgb(171, 71, 188),
        Color32::from_rgb(38, 198, 218),
        Color32::from_rgb(212, 225, 87),
        Color32::from_rgb(236, 64, 122),
        Color32::from_rgb(141, 110, 99),
    ];
    PALETTE[i % PALETTE.len()]
}

/// Stroke of rapids.
pub const RAPID: Stroke = Stroke {
    width: 1.0,
    color: Color32::from_rgb(229, 57, 53),
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toolpath::{ArcDir, Move, Plane, Section};

    #[test]
    fn top_view_maps_x_right_and_y_up() {
        let cam = Camera {
            scale: 2.0,
            ..Camera::top()
        };
        let rect = Rect::from_min_size(Pos2::ZERO, Vec2::new(100.0, 100.0));
        assert_eq!(
            cam.project(DVec3::new(10.0, 0.0, 0.0), rect),
            Pos2::new(70.0, 50.0)
        );
        assert_eq!(
            cam.project(DVec3::new(0.0, 10.0, 0.0), rect),
            Pos2::new(50.0, 30.0)
        );
    }

    #[test]
    fn front_view_shows_z_up() {
        let cam = Camera {
            scale: 1.0,
            ..Camera::front()
        };
        let v = cam.to_view(DVec3::new(0.0, 0.0, 5.0));
        assert!((v.y - 5.0).abs() < 1e-12 && v.x.abs() < 1e-12);
    }

    #[test]
    fn fit_puts_every_corner_inside() {
        let b = Aabb3::new(DVec3::new(-10.0, 0.0, -5.0), DVec3::new(90.0, 60.0, 0.0));
        let rect = Rect::from_min_size(Pos2::new(20.0, 10.0), Vec2::new(400.0, 300.0));
        let mut cam = Camera::isometric();
        cam.fit(&b, rect);
        for [a, c] in box_edges(&b) {
            for p in [a, c] {
                assert!(rect.contains(cam.project(p, rect)), "{p}");
            }
        }
    }

    #[test]
    fn pan_moves_the_target_under_the_cursor() {
        let rect = Rect::from_min_size(Pos2::ZERO, Vec2::new(200.0, 200.0));
        let mut cam = Camera::isometric();
        let p = DVec3::new(3.0, 4.0, 1.0);
        let before = cam.project(p, rect);
        cam.pan(Vec2::new(12.0, -7.0));
        let after = cam.project(p, rect);
        assert!((after - before - Vec2::new(12.0, -7.0)).length() < 1e-3);
    }

    #[test]
    fn runs_split_rapids_from_feeds_and_sample_arcs() {
        let mut s = Section::new("a");
        s.rapid(DVec3::new(10.0, 0.0, 5.0));
        s.linear(DVec3::new(10.0, 0.0, 0.0), 100.0);
        s.push(Move::Arc {
            to: DVec3::new(10.0, 0.0, 0.0),
            center: DVec3::ZERO,
            plane: Plane::XY,
            dir: ArcDir::Ccw,
            extra_turns: 0,
            feed: 100.0,
        });
        s.rapid(DVec3::new(10.0, 0.0, 5.0));
        let tp = Toolpath {
            name: "t".into(),
            sections: vec![s],
        };
        let runs = path_runs(&tp, 0.01);
        assert_eq!(
            runs.iter().map(|r| r.rapid).collect::<Vec<_>>(),
            vec![true, false, true]
        );
        // The full circle of radius 10 is sampled finely and stays on the circle.
        let feed = &runs[1];
        assert!(feed.points.len() > 50);
        for p in &feed.points[1..] {
            assert!((p.truncate().length() - 10.0).abs() < 1e-9);
        }
    }

    #[test]
    fn a_box_has_twelve_feature_edges() {
        let m = crate::geom::mesh::box_mesh(DVec3::ZERO, DVec3::ONE);
        assert_eq!(feature_edges(&m, 30.0).len(), 12);
    }
}
