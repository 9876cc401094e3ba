//! The 3D view: an orbiting orthographic camera with its GPU matrices, the [`View3d`]
//! widget (inputs, orbit/pan/zoom/fit, picking, the paint callback of `gui::gl` over the
//! geometry `gui::scene` builds), and the older line helpers (toolpath runs, stock box,
//! model feature edges).

use super::gl::{Frame, Renderer};
use super::scene::{
    highlight_vertices, marker_vertices, LineVertex, Marker, MoveKind, Part, PathGeometry,
    ShadedMesh, StockGeometry, StockShape,
};
use crate::geom::{Aabb3, DMat4, DVec3, Mesh};
use crate::toolpath::Toolpath;
use egui::{Color32, Pos2, Rect, Stroke, Vec2};
use glam::DMat3;
use std::sync::{Arc, Mutex};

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

    /// The rotation from work to view coordinates (the linear part of [`Camera::to_view`]):
    /// its rows are the screen's right, up and towards-the-viewer directions in work
    /// coordinates.
    pub fn rotation(&self) -> DMat3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        DMat3::from_cols(
            DVec3::new(cy, -sy * cp, sy * sp),
            DVec3::new(sy, cy * cp, -cy * sp),
            DVec3::new(0.0, sp, cp),
        )
    }

    /// The direction from the scene towards the viewer, in work coordinates.
    pub fn towards_viewer(&self) -> DVec3 {
        self.rotation().row(2)
    }

    /// The work-to-view transform (rotation about the target) as a matrix, for shading.
    pub fn view_matrix(&self) -> DMat4 {
        let r = DMat4::from_mat3(self.rotation());
        r * DMat4::from_translation(-self.target)
    }

    /// The work-to-clip transform for a viewport of `size` points: the same picture as
    /// [`Camera::project`], with OpenGL's depth running from −1 (nearest) to +1 over
    /// `depth` mm either side of the target.
    pub fn view_projection(&self, size: Vec2, depth: f64) -> DMat4 {
        let w = (size.x as f64).max(1.0);
        let h = (size.y as f64).max(1.0);
        let projection = DMat4::from_scale(DVec3::new(
            2.0 * self.scale / w,
            2.0 * self.scale / h,
            -1.0 / depth.max(1e-6),
        ));
        projection * self.view_matrix()
    }

    /// The line of sight through screen point `at` of a view of `rect`: a work point on it
    /// (in the target's view plane) and the direction towards the viewer.
    pub fn ray(&self, at: Pos2, rect: Rect) -> (DVec3, DVec3) {
        let r = self.rotation();
        let c = rect.center();
        let dx = (at.x - c.x) as f64 / self.scale;
        let dy = -(at.y - c.y) as f64 / self.scale;
        (self.target + r.row(0) * dx + r.row(1) * dy, r.row(2))
    }
}

pub use super::program::MoveRef;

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

/// Where the live tool is, drawn as a small cutter (streaming).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolGlyph {
    /// The tool tip in work coordinates.
    pub tip: DVec3,
    pub diameter: f64,
    /// Height of the drawn cutter above the tip.
    pub length: f64,
}

/// How far (points) from a move a click still picks it.
pub const PICK_RADIUS: f32 = 5.0;

/// How far (points) a simplified copy of the path may stray on screen: dense paths are
/// drawn from the coarsest level of detail within this (lines are one pixel wide).
pub const MAX_SIMPLIFICATION: f64 = 1.0;

/// The 3D view: model and stock shaded, the toolpath as GPU line buffers coloured by
/// section and move kind, markers, the selected move, playback and the live tool.
///
/// Each setter only records its input; the geometry is built on a worker thread once per
/// change and uploaded once; a frame changes only uniforms. Without a GL context (tests)
/// the view handles input and picking and draws nothing.
pub struct View3d {
    pub camera: Camera,
    pub show_model: bool,
    pub show_stock: bool,
    pub show_rapids: bool,
    /// Hide the moves after the playback position instead of dimming them.
    pub hide_after_playback: bool,
    /// Arcs and helices are drawn as chords within this (mm).
    tolerance: f64,
    model: Part<ShadedMesh>,
    stock: Part<StockGeometry>,
    path: Part<PathGeometry>,
    toolpath: Option<Arc<Toolpath>>,
    markers: Part<Vec<LineVertex>>,
    visible: Vec<bool>,
    selected: Option<MoveRef>,
    /// The selected move's line pairs, with the (selection, path revision) they show.
    highlight: Option<(u64, Arc<Vec<LineVertex>>)>,
    highlight_key: Option<(MoveRef, u64)>,
    highlight_revision: u64,
    playback: Option<MoveRef>,
    tool: Option<ToolGlyph>,
    refit: bool,
    /// Where the view was drawn last.
    rect: Option<Rect>,
    renderer: Arc<Mutex<Renderer>>,
}

impl Default for View3d {
    fn default() -> Self {
        View3d::new()
    }
}

impl View3d {
    /// An empty view looking isometrically.
    pub fn new() -> Self {
        View3d {
            camera: Camera::isometric(),
            show_model: true,
            show_stock: true,
            show_rapids: true,
            hide_after_playback: false,
            tolerance: 0.01,
            model: Part::default(),
            stock: Part::default(),
            path: Part::default(),
            toolpath: None,
            markers: Part::default(),
            visible: Vec::new(),
            selected: None,
            highlight: None,
            highlight_key: None,
            highlight_revision: 0,
            playback: None,
            tool: None,
            refit: true,
            rect: None,
            renderer: Arc::new(Mutex::new(Renderer::default())),
        }
    }

    /// The part model, shaded.
    pub fn set_model(&mut self, mesh: Option<Arc<Mesh>>) {
        self.model.change(move || mesh.map(|m| ShadedMesh::new(&m)));
    }

    /// The stock: a box drawn as edges, or a mesh (simulated stock) shaded.
    pub fn set_stock(&mut self, stock: Option<StockShape>) {
        self.stock
            .change(move || stock.map(|s| StockGeometry::new(&s)));
    }

    /// The toolpath. The selection and playback position are kept if still in it.
    pub fn set_toolpath(&mut self, toolpath: Option<Arc<Toolpath>>) {
        self.toolpath = toolpath.clone();
        let tolerance = self.tolerance;
        self.path
            .change(move || toolpath.map(|tp| PathGeometry::new(&tp, tolerance)));
    }

    /// Arcs and helices are drawn as chords deviating at most `mm` (rebuilds the toolpath).
    pub fn set_tolerance(&mut self, mm: f64) {
        if mm > 0.0 && mm != self.tolerance {
            self.tolerance = mm;
            self.set_toolpath(self.toolpath.clone());
        }
    }

    /// Which sections are drawn and pickable; sections past the end of `visible` are.
    pub fn set_section_visibility(&mut self, visible: &[bool]) {
        if self.visible != visible {
            self.visible = visible.to_vec();
        }
    }

    /// Points to mark: gouges, leftovers, rapid collisions.
    pub fn set_markers(&mut self, markers: Vec<Marker>) {
        self.markers.change(move || Some(marker_vertices(&markers)));
    }

    /// The move drawn highlighted.
    pub fn set_selected(&mut self, selected: Option<MoveRef>) {
        self.selected = selected;
    }

    /// The selected move.
    pub fn selected(&self) -> Option<MoveRef> {
        self.selected
    }

    /// The playback position: the moves after it are dimmed (or hidden), `None` shows all.
    pub fn set_playback(&mut self, at: Option<MoveRef>) {
        self.playback = at;
    }

    /// The live tool position, or `None` to draw no tool.
    pub fn set_tool(&mut self, tool: Option<ToolGlyph>) {
        self.tool = tool;
    }

    /// Fits the view to everything in it on the next frame (and once the geometry being
    /// built arrives).
    pub fn fit(&mut self) {
        self.refit = true;
    }

    /// True while geometry for the latest inputs is still being built.
    pub fn building(&self) -> bool {
        self.model.building()
            || self.stock.building()
            || self.path.building()
            || self.markers.building()
    }

    /// Collects finished geometry and starts builds for changed inputs; true when new
    /// geometry arrived. `show` calls it every frame.
    pub fn update(&mut self) -> bool {
        let mut arrived = self.model.update();
        arrived |= self.stock.update();
        arrived |= self.path.update();
        arrived |= self.markers.update();
        arrived
    }

    /// Blocks until the geometry for the current inputs is built (tests, benchmarks).
    pub fn wait(&mut self) {
        self.update();
        while self.building() {
            std::thread::sleep(std::time::Duration::from_millis(2));
            self.update();
        }
    }

    /// Where the view was drawn in the last frame (screen positions of work points are
    /// `self.camera.project(p, rect)`).
    pub fn rect(&self) -> Option<Rect> {
        self.rect
    }

    /// The toolpath geometry as built (for tests and tools).
    pub fn path_geometry(&self) -> Option<&PathGeometry> {
        self.path.get().map(|(_, p)| &**p)
    }

    /// Why the GPU side cannot draw, if it refused something.
    pub fn gpu_error(&self) -> Option<String> {
        self.renderer
            .lock()
            .ok()
            .and_then(|r| r.error().map(str::to_owned))
    }

    /// Bounds of what the view holds.
    pub fn bounds(&self) -> Aabb3 {
        let mut b = Aabb3::EMPTY;
        if let Some((_, m)) = self.model.get() {
            b = b.union(&m.bounds);
        }
        if let Some((_, s)) = self.stock.get() {
            b = b.union(&s.bounds());
        }
        if let Some((_, p)) = self.path.get() {
            b = b.union(&p.bounds);
        }
        if let Some(t) = &self.tool {
            b.grow(t.tip);
        }
        b
    }

    fn section_visible(&self, section: usize) -> bool {
        self.visible.get(section).copied().unwrap_or(true)
    }

    /// The walk-order ordinal of the playback position (moves past it are "after").
    fn playback_ordinal(&self, path: &PathGeometry) -> Option<u32> {
        self.playback.map(|m| {
            path.ordinal(m).unwrap_or_else(|| {
                // A position past the end of its section counts as its last move.
                let s = m.section.min(path.section_starts.len().saturating_sub(2));
                path.section_starts[s + 1].saturating_sub(1)
            })
        })
    }

    /// The move under screen point `at` of a view of `rect`, among the moves drawn.
    pub fn pick(&self, at: Pos2, rect: Rect) -> Option<MoveRef> {
        let (_, path) = self.path.get()?;
        let playback = self.playback_ordinal(path).unwrap_or(u32::MAX);
        let o = path.pick(&self.camera, rect, at, PICK_RADIUS, |s| {
            (self.show_rapids || s.kind != MoveKind::Rapid)
                && !(self.hide_after_playback && s.ordinal > playback)
                && self.section_visible(path.section_of(s.ordinal))
        })?;
        path.move_ref(o)
    }

    /// Keeps the selected move's line pairs in step with the selection and the toolpath.
    fn update_highlight(&mut self) {
        let key = match (self.selected, self.path.get()) {
            (Some(m), Some((rev, _))) => Some((m, rev)),
            _ => None,
        };
        if key == self.highlight_key {
            return;
        }
        self.highlight_key = key;
        self.highlight = None;
        if let (Some(m), Some((_, path))) = (self.selected, self.path.get()) {
            if let Some(o) = path.ordinal(m) {
                self.highlight_revision += 1;
                self.highlight = Some((
                    self.highlight_revision,
                    Arc::new(highlight_vertices(path, o)),
                ));
            }
        }
    }

    /// How far either side of the target the depth range reaches (mm).
    fn depth_range(&self) -> f64 {
        let b = self.bounds();
        if b.is_empty() {
            return 100.0;
        }
        (b.size().length() * 0.5 + self.camera.target.distance(b.center())) * 1.05 + 1.0
    }

    /// What the GPU draws this frame in a view of `rect`.
    fn frame(&self, rect: Rect) -> Frame {
        let mut frame = Frame {
            view_projection: self
                .camera
                .view_projection(rect.size(), self.depth_range())
                .as_mat4(),
            view: self.camera.view_matrix().as_mat4(),
            points_per_mm: self.camera.scale as f32,
            playback: f32::MAX,
            hide_after_playback: self.hide_after_playback,
            ..Default::default()
        };
        if self.show_model {
            frame.model = self.model.get().map(|(r, m)| (r, m.clone()));
        }
        if self.show_stock {
            frame.stock = self.stock.get().map(|(r, s)| (r, s.clone()));
        }
        if let Some((rev, path)) = self.path.get() {
            let level = path.level_for(self.camera.scale, MAX_SIMPLIFICATION);
            for kind in MoveKind::ALL {
                if kind != MoveKind::Rapid || self.show_rapids {
                    frame.path_ranges[kind.index()] =
                        path.draw_ranges(kind, level, |s| self.section_visible(s));
                }
            }
            if let Some(o) = self.playback_ordinal(path) {
                frame.playback = o as f32;
            }
            frame.path = Some((rev, path.clone()));
        }
        frame.markers = self.markers.get().map(|(r, m)| (r, m.clone()));
        frame.highlight = self.highlight.clone();
        frame.tool = self.tool.map(|t| {
            let r = (t.diameter * 0.5).max(0.05);
            (DMat4::from_translation(t.tip) * DMat4::from_scale(DVec3::new(r, r, t.length.max(r))))
                .as_mat4()
        });
        frame
    }

    /// Draws the view in the space left in `ui` and handles orbit (drag), pan (right or
    /// middle drag), zoom (scroll) and fit (double-click). A click selects the move under
    /// it, which is returned.
    pub fn show(&mut self, ui: &mut egui::Ui) -> Option<MoveRef> {
        self.update();
        let building = self.building();
        if building {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(30));
        }
        let (response, painter) =
            ui.allocate_painter(ui.available_size(), egui::Sense::click_and_drag());
        let rect = response.rect;
        self.rect = Some(rect);
        if self.refit {
            let b = self.bounds();
            if !b.is_empty() {
                self.camera.fit(&b, rect);
                // Stay ready to fit again while geometry is still on its way.
                self.refit = building;
            }
        }
        if response.dragged_by(egui::PointerButton::Primary) {
            self.camera.orbit(response.drag_delta());
        }
        if response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
        {
            self.camera.pan(response.drag_delta());
        }
        if response.double_clicked() {
            self.refit = true;
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom((scroll as f64 * 0.002).exp());
            }
        }
        let mut clicked = None;
        if response.clicked() {
            if let Some(at) = response.interact_pointer_pos() {
                clicked = self.pick(at, rect);
                if clicked.is_some() {
                    self.selected = clicked;
                }
            }
        }
        self.update_highlight();

        // The callback clears its rectangle to the background itself.
        painter.add(egui::PaintCallback {
            rect,
            callback: Arc::new(Renderer::callback(self.renderer.clone(), self.frame(rect))),
        });
        self.paint_overlay(&painter, rect, building);
        clicked
    }

    /// The work axes, the hint line and the state of the view, drawn over the 3D.
    fn paint_overlay(&self, painter: &egui::Painter, rect: Rect, building: bool) {
        let origin = self.camera.project(DVec3::ZERO, rect);
        let len = 15.0 / self.camera.scale;
        for (axis, color) in [
            (DVec3::X, Color32::RED),
            (DVec3::Y, Color32::GREEN),
            (DVec3::Z, Color32::from_rgb(80, 140, 255)),
        ] {
            painter.line_segment(
                [origin, self.camera.project(axis * len, rect)],
                Stroke::new(2.0, color),
            );
        }
        let font = egui::FontId::proportional(11.0);
        painter.text(
            rect.left_bottom() + Vec2::new(8.0, -8.0),
            egui::Align2::LEFT_BOTTOM,
            "drag: orbit   right-drag: pan   scroll: zoom   double-click: fit   click: select a move",
            font.clone(),
            Color32::from_gray(140),
        );
        let status = match self.gpu_error() {
            Some(e) => Some((e, Color32::from_rgb(229, 57, 53))),
            None if building => Some(("building the view…".to_owned(), Color32::from_gray(160))),
            None => None,
        };
        if let Some((text, color)) = status {
            painter.text(
                rect.left_top() + Vec2::new(8.0, 8.0),
                egui::Align2::LEFT_TOP,
                text,
                font,
                color,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toolpath::Section;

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
    fn the_gpu_matrix_puts_points_where_project_does() {
        let rect = Rect::from_min_size(Pos2::new(30.0, 20.0), Vec2::new(640.0, 480.0));
        let depth = 200.0;
        for cam in [
            Camera::isometric(),
            Camera::top(),
            Camera::front(),
            Camera {
                yaw: 0.7,
                pitch: 2.1,
                scale: 3.5,
                target: DVec3::new(5.0, -3.0, 2.0),
            },
        ] {
            let m = cam.view_projection(rect.size(), depth);
            for p in [
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(40.0, -10.0, 5.0),
                DVec3::new(-7.0, 22.0, -13.0),
            ] {
                let clip = m * p.extend(1.0);
                assert!((clip.w - 1.0).abs() < 1e-12, "orthographic: w stays 1");
                let pixel = Pos2::new(
                    rect.min.x + ((clip.x + 1.0) * 0.5) as f32 * rect.width(),
                    rect.min.y + ((1.0 - clip.y) * 0.5) as f32 * rect.height(),
                );
                assert!(
                    (pixel - cam.project(p, rect)).length() < 1e-3,
                    "{cam:?} {p}"
                );
                // Depth: towards the viewer is nearer (smaller), within [-1, 1] here.
                let nearer = m * (p + cam.towards_viewer()).extend(1.0);
                assert!(nearer.z < clip.z && clip.z.abs() < 1.0);
            }
        }
        // A known point: the top view at 2 px/mm maps (10, 0, 0) to x = +0.4 in clip space.
        let top = Camera {
            scale: 2.0,
            ..Camera::top()
        };
        let clip = top.view_projection(Vec2::new(100.0, 100.0), 50.0)
            * DVec3::new(10.0, 0.0, 25.0).extend(1.0);
        assert!(
            (clip.x - 0.4).abs() < 1e-12 && clip.y.abs() < 1e-12 && (clip.z + 0.5).abs() < 1e-12
        );
    }

    #[test]
    fn the_line_of_sight_runs_through_the_clicked_pixel() {
        let rect = Rect::from_min_size(Pos2::ZERO, Vec2::new(300.0, 200.0));
        let cam = Camera {
            target: DVec3::new(1.0, 2.0, 3.0),
            ..Camera::isometric()
        };
        let at = Pos2::new(211.0, 47.0);
        let (origin, towards) = cam.ray(at, rect);
        for t in [-50.0, 0.0, 80.0] {
            assert!((cam.project(origin + towards * t, rect) - at).length() < 1e-3);
        }
        assert!((towards.length() - 1.0).abs() < 1e-12);
    }

    fn square() -> Arc<Toolpath> {
        let mut s = Section::new("square");
        s.rapid(DVec3::new(0.0, 0.0, 5.0));
        s.linear(DVec3::new(0.0, 0.0, -1.0), 100.0);
        for p in [[40.0, 0.0], [40.0, 30.0], [0.0, 30.0], [0.0, 0.0]] {
            s.linear(DVec3::new(p[0], p[1], -1.0), 500.0);
        }
        s.rapid(DVec3::new(0.0, 0.0, 5.0));
        let mut t = Section::new("again");
        t.linear(DVec3::new(20.0, 15.0, -1.0), 100.0);
        Arc::new(Toolpath {
            name: "t".into(),
            sections: vec![s, t],
        })
    }

    #[test]
    fn the_frame_carries_playback_visibility_and_the_selection() {
        let mut view = View3d::new();
        view.set_toolpath(Some(square()));
        view.wait();
        let rect = Rect::from_min_size(Pos2::ZERO, Vec2::new(400.0, 300.0));
        let frame = view.frame(rect);
        assert_eq!(
            frame.playback,
            f32::MAX,
            "no playback: everything is before it"
        );
        assert!(!frame.path_ranges[MoveKind::Rapid.index()].is_empty());
        view.set_playback(Some(MoveRef {
            section: 0,
            index: 3,
        }));
        view.hide_after_playback = true;
        view.show_rapids = false;
        view.set_section_visibility(&[true, false]);
        let frame = view.frame(rect);
        assert_eq!(frame.playback, 3.0);
        assert!(frame.hide_after_playback);
        assert!(frame.path_ranges[MoveKind::Rapid.index()].is_empty());
        let path = view.path_geometry().unwrap();
        // Section 1's feed is not among the ranges drawn.
        let drawn: u32 = frame.path_ranges[MoveKind::Feed.index()]
            .iter()
            .map(|r| r.len() as u32)
            .sum();
        assert_eq!(drawn, 2 * 4);
        assert_eq!(path.move_count(), 8);
        // A position past a section's end counts as its last move.
        view.set_playback(Some(MoveRef {
            section: 0,
            index: 99,
        }));
        assert_eq!(view.frame(rect).playback, 6.0);
        // The selected move's line pairs are made for it alone.
        view.set_selected(Some(MoveRef {
            section: 0,
            index: 2,
        }));
        view.update_highlight();
        let (_, h) = view.frame(rect).highlight.expect("highlighted");
        let ends: Vec<[f32; 3]> = h.iter().map(|v| v.position).collect();
        assert_eq!(ends, vec![[0.0, 0.0, -1.0], [40.0, 0.0, -1.0]]);
    }

    /// A click at `at` in the harness, as the pointer does it.
    fn click(harness: &mut egui_kittest::Harness<'_, View3d>, at: Pos2) {
        for pressed in [true, false] {
            harness
                .input_mut()
                .events
                .push(egui::Event::PointerMoved(at));
            harness.input_mut().events.push(egui::Event::PointerButton {
                pos: at,
                button: egui::PointerButton::Primary,
                pressed,
                modifiers: egui::Modifiers::NONE,
            });
            harness.step();
        }
        harness.run();
    }

    #[test]
    fn clicking_a_move_in_the_window_selects_it() {
        let mut view = View3d::new();
        view.set_toolpath(Some(square()));
        view.camera = Camera::top();
        view.wait();
        let mut harness = egui_kittest::Harness::builder()
            .with_size(Vec2::new(500.0, 400.0))
            .build_ui_state(
                |ui, v: &mut View3d| {
                    v.show(ui);
                },
                view,
            );
        harness.run();
        let at = {
            let v = harness.state();
            let rect = v.rect().expect("drawn");
            v.camera.project(DVec3::new(40.0, 15.0, -1.0), rect) + Vec2::new(-2.0, 1.0)
        };
        click(&mut harness, at);
        assert_eq!(
            harness.state().selected(),
            Some(MoveRef {
                section: 0,
                index: 3
            })
        );
        // Far from every move a click selects nothing new.
        let corner = harness.state().rect().unwrap().left_top() + Vec2::new(3.0, 3.0);
        click(&mut harness, corner);
        assert_eq!(harness.state().selected().map(|m| m.index), Some(3));
        // Once the playback hides that move, it cannot be picked.
        harness.state_mut().hide_after_playback = true;
        harness.state_mut().set_playback(Some(MoveRef {
            section: 0,
            index: 1,
        }));
        harness.state_mut().set_selected(None);
        click(&mut harness, at);
        assert_eq!(harness.state().selected(), None);
    }
}
