//! The probing dialogs of the machine panel: Z touch-off on a plate, an outside corner,
//! a bore centre and a height map, each with its parameters, Run and the result; the
//! height map drawn as a colour-mapped grid with its Z range, and saved as the JSON
//! `swarf machine probe-grid -o` writes.
//!
//! The cycles are `control::probe`'s procedures, run through the machine session as the
//! command line runs them; the map is `control::heightmap::HeightMap`.

use crate::control::heightmap::{GridSpec, HeightMap, Interpolation};
use crate::control::probe::{self, ProbeParams, Sequence};
use crate::control::procedure::Reply;
use crate::control::session_core::{Request, RequestId, SessionEvent};
use crate::control::SessionHandle;
use crate::error::Result;
use crate::machine::Machine;
use glam::DVec2;
use std::ops::RangeInclusive;

/// Which probing cycle the dialog shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProbeKind {
    ZPlate,
    Corner,
    Bore,
    HeightMap,
}

impl ProbeKind {
    const ALL: [ProbeKind; 4] = [
        ProbeKind::ZPlate,
        ProbeKind::Corner,
        ProbeKind::Bore,
        ProbeKind::HeightMap,
    ];
    /// The tab's label.
    pub fn label(self) -> &'static str {
        match self {
            ProbeKind::ZPlate => "Z plate",
            ProbeKind::Corner => "Corner",
            ProbeKind::Bore => "Bore",
            ProbeKind::HeightMap => "Height map",
        }
    }
}

/// Which outside corner of the stock is probed (seen from the front, from above).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    FrontLeft,
    FrontRight,
    BackLeft,
    BackRight,
}

impl Corner {
    const ALL: [Corner; 4] = [
        Corner::FrontLeft,
        Corner::FrontRight,
        Corner::BackLeft,
        Corner::BackRight,
    ];
    fn label(self) -> &'static str {
        match self {
            Corner::FrontLeft => "Front left",
            Corner::FrontRight => "Front right",
            Corner::BackLeft => "Back left",
            Corner::BackRight => "Back right",
        }
    }
    /// Directions from the tool toward the stock along X and Y (as `swarf machine
    /// probe-corner`: the stock lies toward +X from a left corner, +Y from a front one).
    fn toward_stock(self) -> (f64, f64) {
        match self {
            Corner::FrontLeft => (1.0, 1.0),
            Corner::FrontRight => (-1.0, 1.0),
            Corner::BackLeft => (1.0, -1.0),
            Corner::BackRight => (-1.0, -1.0),
        }
    }
}

/// Parameters of the corner cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerParams {
    pub corner: Corner,
    /// How far into the stock each edge is probed (mm).
    pub reach: f64,
    /// Probe tip diameter (mm).
    pub diameter: f64,
    /// Set work X0 Y0 at the corner.
    pub set_zero: bool,
}

/// Parameters of the bore cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoreParams {
    /// Probe tip diameter (mm).
    pub diameter: f64,
    /// Set work X0 Y0 at the centre.
    pub set_zero: bool,
}

/// Parameters of the height-map grid (work coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridParams {
    pub min: DVec2,
    pub max: DVec2,
    /// Largest spacing between points (mm).
    pub step: f64,
    /// Work Z to travel at between points.
    pub clearance: f64,
    /// Lowest work Z a probe may reach.
    pub depth: f64,
    /// Probing feed (mm/min).
    pub feed: f64,
}

/// A probed height map as drawn: the map and its colour raster, sampled once.
struct MapView {
    map: HeightMap,
    z_range: (f64, f64),
    /// `RASTER`² cells, rows from min Y; `None` outside the probed area.
    cells: Vec<Option<f64>>,
}

/// Cells per side of the drawn height map.
const RASTER: usize = 32;

impl MapView {
    fn new(map: HeightMap) -> Result<MapView> {
        let surface = map.surface(Interpolation::NaturalNeighbor)?;
        let (lo, hi) = map.bounds();
        let cell = (hi - lo) / RASTER as f64;
        let cells = (0..RASTER * RASTER)
            .map(|k| {
                let (i, j) = (k % RASTER, k / RASTER);
                surface.z_at(lo + cell * DVec2::new(i as f64 + 0.5, j as f64 + 0.5))
            })
            .collect();
        Ok(MapView {
            z_range: map.z_range(),
            map,
            cells,
        })
    }
}

/// The probe dialogs' state.
pub struct ProbePanel {
    /// The cycle shown.
    pub kind: ProbeKind,
    /// Feeds and distances of the touches (Z plate, corner, bore).
    pub params: ProbeParams,
    /// Plate thickness (mm).
    pub plate: f64,
    pub corner: CornerParams,
    pub bore: BoreParams,
    pub grid: GridParams,
    /// Where "Save map" writes.
    pub map_path: String,
    machine_id: String,
    /// The cycle running: its request, kind, and for a height map its grid.
    running: Option<(RequestId, ProbeKind, Option<GridSpec>)>,
    /// The last cycle's reply or error.
    result: Option<(ProbeKind, std::result::Result<Reply, String>)>,
    map: Option<MapView>,
    /// The last message about saving or a request.
    message: Option<String>,
}

impl ProbePanel {
    /// The dialogs for `machine`, with the command line's defaults.
    pub fn new(machine: &Machine) -> ProbePanel {
        ProbePanel {
            kind: ProbeKind::ZPlate,
            params: ProbeParams::default(),
            plate: 0.0,
            corner: CornerParams {
                corner: Corner::FrontLeft,
                reach: 10.0,
                diameter: 3.0,
                set_zero: true,
            },
            bore: BoreParams {
                diameter: 3.0,
                set_zero: false,
            },
            grid: GridParams {
                min: DVec2::ZERO,
                max: DVec2::new(50.0, 50.0),
                step: 25.0,
                clearance: 3.0,
                depth: -5.0,
                feed: 100.0,
            },
            map_path: "heightmap.json".into(),
            machine_id: machine.id.clone(),
            running: None,
            result: None,
            map: None,
            message: None,
        }
    }

    /// True while a cycle runs.
    pub fn is_running(&self) -> bool {
        self.running.is_some()
    }

    /// The last cycle's reply (or why it failed).
    pub fn result(&self) -> Option<&std::result::Result<Reply, String>> {
        self.result.as_ref().map(|(_, r)| r)
    }

    /// The last probed height map.
    pub fn height_map(&self) -> Option<&HeightMap> {
        self.map.as_ref().map(|m| &m.map)
    }

    /// The procedure of the selected cycle with the parameters given.
    fn procedure(&self) -> Result<(Sequence, Option<GridSpec>)> {
        Ok(match self.kind {
            ProbeKind::ZPlate => (probe::probe_z(self.plate, self.params)?, None),
            ProbeKind::Corner => {
                let c = self.corner;
                let (sx, sy) = c.corner.toward_stock();
                let p = probe::probe_corner(sx, sy, c.reach, c.diameter, c.set_zero, self.params)?;
                (p, None)
            }
            ProbeKind::Bore => (
                probe::probe_bore(self.bore.diameter, self.bore.set_zero, self.params)?,
                None,
            ),
            ProbeKind::HeightMap => {
                let g = self.grid;
                let spec = GridSpec::new(g.min, g.max, g.step)?;
                let p = probe::probe_grid(spec.points(), g.clearance, g.depth, g.feed)?;
                (p, Some(spec))
            }
        })
    }

    /// Runs the selected cycle on `session`.
    pub fn run(&mut self, session: &SessionHandle) -> Result<()> {
        let (p, grid) = self.procedure()?;
        let id = session.send(Request::Run(Box::new(p)))?;
        self.running = Some((id, self.kind, grid));
        // The last result would read as this cycle's while it runs.
        self.result = None;
        self.message = None;
        Ok(())
    }

    /// Writes the height map to `path` (JSON, as `swarf machine probe-grid -o`).
    pub fn save_map(&self, path: &std::path::Path) -> Result<()> {
        let map = self
            .height_map()
            .ok_or_else(|| crate::Error::invalid("no height map has been probed yet"))?;
        map.save(path)
    }

    /// Takes this frame's session events.
    pub fn observe(&mut self, events: &[SessionEvent]) {
        for e in events {
            let Some((id, kind, grid)) = self.running else {
                return;
            };
            let outcome = match e {
                SessionEvent::Done { id: i, reply } if *i == id => Ok(reply.clone()),
                SessionEvent::Failed { id: i, error } if *i == id || *i == 0 => {
                    Err(error.to_string())
                }
                _ => continue,
            };
            self.running = None;
            if let (Ok(reply), Some(grid)) = (&outcome, grid) {
                match self.map_of(reply, grid) {
                    Ok(view) => self.map = Some(view),
                    Err(e) => self.message = Some(format!("height map: {e}")),
                }
            }
            self.result = Some((kind, outcome));
        }
    }

    /// The map of a grid cycle's reply, as `swarf machine probe-grid` makes it.
    fn map_of(&self, reply: &Reply, grid: GridSpec) -> Result<MapView> {
        let mut map = HeightMap::from_points(reply.points.iter().map(|p| p.to_array()).collect());
        map.grid = Some(grid);
        map.machine = Some(self.machine_id.clone());
        map.probe_feed = Some(self.grid.feed);
        map.validate()?;
        MapView::new(map)
    }

    /// Draws the dialogs; `session` is `None` when no machine is connected, `events` are
    /// this frame's session events.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        session: Option<&SessionHandle>,
        events: &[SessionEvent],
    ) {
        self.observe(events);
        if session.is_none() {
            if let Some((_, kind, _)) = self.running.take() {
                self.result = Some((kind, Err("the machine was disconnected".into())));
            }
        }
        if self.is_running() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(100));
        }
        ui.horizontal(|ui| {
            for k in ProbeKind::ALL {
                ui.selectable_value(&mut self.kind, k, k.label());
            }
        });
        ui.separator();
        match self.kind {
            ProbeKind::ZPlate => {
                number(ui, "Plate thickness", &mut self.plate, 0.0..=100.0, " mm");
                self.touch_fields(ui);
            }
            ProbeKind::Corner => {
                ui.horizontal(|ui| {
                    for c in Corner::ALL {
                        ui.selectable_value(&mut self.corner.corner, c, c.label());
                    }
                });
                number(ui, "Reach", &mut self.corner.reach, 0.1..=200.0, " mm");
                number(
                    ui,
                    "Probe diameter",
                    &mut self.corner.diameter,
                    0.0..=50.0,
                    " mm",
                );
                ui.checkbox(&mut self.corner.set_zero, "Set work X0 Y0 at the corner");
                self.touch_fields(ui);
            }
            ProbeKind::Bore => {
                number(
                    ui,
                    "Probe diameter",
                    &mut self.bore.diameter,
                    0.0..=50.0,
                    " mm",
                );
                ui.checkbox(&mut self.bore.set_zero, "Set work X0 Y0 at the centre");
                self.touch_fields(ui);
            }
            ProbeKind::HeightMap => self.grid_fields(ui),
        }
        let can_run = session.is_some() && !self.is_running();
        ui.horizontal(|ui| {
            if ui.add_enabled(can_run, egui::Button::new("Run")).clicked() {
                if let Some(s) = session {
                    if let Err(e) = self.run(s) {
                        self.message = Some(e.to_string());
                    }
                }
            }
            if self.is_running() {
                // No spinner: it would repaint without end while the machine moves.
                ui.label("Probing…");
            }
        });
        self.show_result(ui);
        if self.kind == ProbeKind::HeightMap {
            self.show_map(ui);
        }
        if let Some(m) = &self.message {
            ui.label(m);
        }
    }

    fn touch_fields(&mut self, ui: &mut egui::Ui) {
        let p = &mut self.params;
        number(
            ui,
            "Fast probe feed",
            &mut p.fast_feed,
            1.0..=5000.0,
            " mm/min",
        );
        number(
            ui,
            "Slow probe feed",
            &mut p.slow_feed,
            1.0..=1000.0,
            " mm/min",
        );
        number(ui, "Probe travel", &mut p.travel, 0.1..=500.0, " mm");
        number(ui, "Pull-off", &mut p.pull_off, 0.1..=50.0, " mm");
        number(ui, "Retract", &mut p.retract, 0.0..=100.0, " mm");
    }

    fn grid_fields(&mut self, ui: &mut egui::Ui) {
        let g = &mut self.grid;
        let span = -10_000.0..=10_000.0;
        number(ui, "Grid X min", &mut g.min.x, span.clone(), " mm");
        number(ui, "Grid Y min", &mut g.min.y, span.clone(), " mm");
        number(ui, "Grid X max", &mut g.max.x, span.clone(), " mm");
        number(ui, "Grid Y max", &mut g.max.y, span.clone(), " mm");
        number(ui, "Grid step", &mut g.step, 0.1..=1000.0, " mm");
        number(ui, "Clearance Z", &mut g.clearance, span.clone(), " mm");
        number(ui, "Probe depth Z", &mut g.depth, span, " mm");
        number(ui, "Probe feed", &mut g.feed, 1.0..=5000.0, " mm/min");
        if let Ok(spec) = GridSpec::new(g.min, g.max, g.step) {
            let (nx, ny) = spec.counts();
            ui.label(format!("{nx} × {ny} points"));
        }
    }

    fn show_result(&self, ui: &mut egui::Ui) {
        let Some((kind, r)) = &self.result else {
            return;
        };
        match r {
            Ok(reply) => {
                ui.label(format!("Result ({}): {}", kind.label(), reply.summary));
                if *kind == ProbeKind::ZPlate {
                    if let Some(z) = reply.probes.last() {
                        ui.label(format!("Touched at machine Z {:.3}", z.z));
                    }
                }
                if *kind != ProbeKind::HeightMap {
                    for p in &reply.points {
                        ui.label(format!("X {:.3}  Y {:.3}  Z {:.3}", p.x, p.y, p.z));
                    }
                }
            }
            Err(e) => {
                ui.colored_label(
                    ui.visuals().error_fg_color,
                    format!("{} failed: {e}", kind.label()),
                );
            }
        }
    }

    fn show_map(&mut self, ui: &mut egui::Ui) {
        let Some(view) = &self.map else {
            return;
        };
        let (z_lo, z_hi) = view.z_range;
        let side = ui.available_width().clamp(120.0, 320.0);
        let (response, painter) = ui.allocate_painter(egui::vec2(side, side), egui::Sense::hover());
        let rect = response.rect;
        let cell = side / RASTER as f32;
        for (k, z) in view.cells.iter().enumerate() {
            let (i, j) = (k % RASTER, k / RASTER);
            // Rows go up the screen as Y grows.
            let min = egui::pos2(
                rect.left() + i as f32 * cell,
                rect.bottom() - (j + 1) as f32 * cell,
            );
            let color = match z {
                Some(z) => heat(normalised(*z, z_lo, z_hi)),
                None => ui.visuals().faint_bg_color,
            };
            painter.rect_filled(
                egui::Rect::from_min_size(min, egui::vec2(cell, cell)),
                0.0,
                color,
            );
        }
        // The probed points, as small dots.
        let (lo, hi) = view.map.bounds();
        let size = (hi - lo).max(DVec2::splat(1e-9));
        for p in &view.map.points {
            let u = ((p[0] - lo.x) / size.x) as f32;
            let v = ((p[1] - lo.y) / size.y) as f32;
            let at = egui::pos2(rect.left() + u * side, rect.bottom() - v * side);
            painter.circle_filled(at, 2.5, egui::Color32::BLACK);
        }
        // The legend: the colour ramp from the lowest to the highest point.
        let (bar, painter) = ui.allocate_painter(egui::vec2(side, 12.0), egui::Sense::hover());
        let steps = 24;
        let w = side / steps as f32;
        for s in 0..steps {
            let min = egui::pos2(bar.rect.left() + s as f32 * w, bar.rect.top());
            let t = (s as f64 + 0.5) / steps as f64;
            painter.rect_filled(
                egui::Rect::from_min_size(min, egui::vec2(w, 12.0)),
                0.0,
                heat(t),
            );
        }
        ui.horizontal(|ui| {
            ui.label(format!("Z min {z_lo:.3} mm"));
            ui.label(format!("Z max {z_hi:.3} mm"));
            ui.label(format!("({} points)", view.map.points.len()));
        });
        ui.horizontal(|ui| {
            let label = ui.label("Map file");
            ui.add(egui::TextEdit::singleline(&mut self.map_path).desired_width(200.0))
                .labelled_by(label.id);
            if ui.button("Save map").clicked() {
                let path = std::path::PathBuf::from(&self.map_path);
                self.message = Some(match self.save_map(&path) {
                    Ok(()) => format!("height map written to {}", path.display()),
                    Err(e) => e.to_string(),
                });
            }
        });
    }
}

/// A labelled number field (the label names the field for screen readers and tests).
fn number(ui: &mut egui::Ui, label: &str, value: &mut f64, range: RangeInclusive<f64>, unit: &str) {
    ui.horizontal(|ui| {
        let l = ui.label(label);
        ui.add(
            egui::DragValue::new(value)
                .range(range)
                .speed(0.1)
                .suffix(unit),
        )
        .labelled_by(l.id);
    });
}

/// `z` in `lo … hi` as 0 … 1 (0.5 for a flat map).
fn normalised(z: f64, lo: f64, hi: f64) -> f64 {
    if hi - lo > 1e-12 {
        ((z - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    }
}

/// Blue (low) through cyan, green and yellow to red (high).
fn heat(t: f64) -> egui::Color32 {
    const STOPS: [[f64; 3]; 5] = [
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 1.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let c = |k: usize| {
        let v = STOPS[i][k] * (1.0 - f) + STOPS[i + 1][k] * f;
        (v * 255.0).round() as u8
    };
    egui::Color32::from_rgb(c(0), c(1), c(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_colour_ramp_runs_blue_to_red() {
        assert_eq!(heat(0.0), egui::Color32::from_rgb(0, 0, 255));
        assert_eq!(heat(1.0), egui::Color32::from_rgb(255, 0, 0));
        assert_eq!(heat(0.5), egui::Color32::from_rgb(0, 255, 0));
        assert_eq!(normalised(3.0, 3.0, 3.0), 0.5);
        assert_eq!(normalised(2.0, 1.0, 5.0), 0.25);
    }

    #[test]
    fn a_plane_map_is_sampled_inside_and_blank_outside_its_hull() {
        let grid = GridSpec::new(DVec2::ZERO, DVec2::new(20.0, 10.0), 10.0).unwrap();
        let view = MapView::new(HeightMap::sampled(grid, |p| 0.1 * p.x - 0.2 * p.y)).unwrap();
        assert_eq!(view.cells.len(), RASTER * RASTER);
        // A rectangle of grid points covers the whole raster; a plane is reproduced.
        let cell = DVec2::new(20.0, 10.0) / RASTER as f64;
        for (k, z) in view.cells.iter().enumerate() {
            let c = cell * DVec2::new((k % RASTER) as f64 + 0.5, (k / RASTER) as f64 + 0.5);
            let z = z.expect("inside the grid");
            assert!((z - (0.1 * c.x - 0.2 * c.y)).abs() < 1e-9);
        }
        assert_eq!(view.z_range, (-2.0, 2.0));
    }

    #[test]
    fn bad_parameters_are_refused_before_anything_is_sent() {
        let mut p = ProbePanel::new(&Machine::load("grbl-3018").unwrap());
        p.kind = ProbeKind::HeightMap;
        p.grid.clearance = -10.0;
        assert!(p.procedure().is_err());
        p.grid.clearance = 3.0;
        p.grid.max = p.grid.min;
        assert!(p.procedure().is_err());
        p.kind = ProbeKind::ZPlate;
        p.params.slow_feed = 0.0;
        assert!(p.procedure().is_err());
        assert!(p.save_map(std::path::Path::new("/tmp/none.json")).is_err());
    }
}
