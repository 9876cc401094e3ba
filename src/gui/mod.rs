//! The egui workstation: load a job, look at the model, stock and toolpath in 3D, run the
//! operations in the background with progress and cancel, and read the reports.
//!
//! Only this module knows egui. Everything it shows comes through `job` and the canon.

pub mod editor;
pub mod file_dialog;
pub mod gcode_view;
pub mod gl;
pub mod machine;
pub mod machine_tab;
pub mod playback;
pub mod probe_panel;
pub mod program;
pub mod program_pane;
pub mod report;
pub mod scene;
pub mod stream_panel;
pub mod view;
pub mod workspace;

use machine_tab::{MachineTab, ProgramRef};
use std::sync::Arc;
use view::{section_color, Camera, MoveRef, ToolGlyph, View3d};
use workspace::{Level, Workspace};

/// What the left side of the window shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeftTab {
    /// The job and its editor.
    Job,
    /// The machine: connection, DRO, jog, MDI, settings, stream, probes.
    Machine,
}

/// What the 3D view was last given, so each input is handed over once per change.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Synced {
    loads: u64,
    /// The toolpath's source: the program pane's generation, or the job's outputs.
    toolpath: (u64, u64),
    /// The playback shown: program generation and position.
    playback: Option<(u64, usize)>,
    selected: Option<MoveRef>,
}

/// The window's state: the workspace, the machine, the program and how they are shown.
pub struct Workstation {
    pub ws: Workspace,
    /// The 3D view of the model, stock and toolpath.
    pub view: View3d,
    synced: Synced,
    pub show_rapids: bool,
    pub show_model: bool,
    pub show_stock: bool,
    /// Fit the view to the contents on the next frame.
    pub refit: bool,
    /// The job editor and its file dialog.
    pub editor: editor::EditorPanel,
    /// The program (posted or opened), its G-code view, playback and report.
    pub program: program_pane::ProgramPane,
    /// The machine tab.
    pub machine: MachineTab,
    pub left: LeftTab,
    /// The workspace's `outputs` last posted (or tried).
    posted_output: u64,
}

impl Workstation {
    /// A workstation, loading `job` if given.
    pub fn new(job: Option<std::path::PathBuf>) -> Self {
        let mut ws = Workspace::default();
        if let Some(p) = job {
            ws.job_path = p.display().to_string();
            ws.load();
        }
        Workstation {
            ws,
            view: View3d::new(),
            synced: Synced {
                loads: u64::MAX,
                toolpath: (u64::MAX, u64::MAX),
                playback: None,
                selected: None,
            },
            show_rapids: true,
            show_model: true,
            show_stock: true,
            refit: true,
            editor: Default::default(),
            program: program_pane::ProgramPane::default(),
            machine: MachineTab::default(),
            left: LeftTab::Job,
            posted_output: 0,
        }
    }

    /// Draws one frame into `ui`.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        if self.ws.poll() {
            self.refit = true;
        }
        self.follow_job_output();
        if let Some(path) = self.editor.opened_gcode.take() {
            self.program.form.path = path.display().to_string();
            self.program.open_file();
        }
        let program = self.program.doc.as_ref().map(|d| ProgramRef {
            generation: self.program.generation,
            name: &d.name,
            text: d.text(),
        });
        self.machine.poll(ui.ctx(), program);
        if self.ws.running.is_some() || self.ws.regenerating() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(100));
        }
        egui::Panel::top("toolbar").show(ui, |ui| self.toolbar(ui));
        egui::Panel::bottom("log")
            .resizable(true)
            .default_size(110.0)
            .show(ui, |ui| self.log(ui));
        egui::Panel::right("program")
            .resizable(true)
            .default_size(380.0)
            .show(ui, |ui| {
                let line = self.machine.current_line();
                self.program.show(ui, line);
            });
        egui::Panel::left("side")
            .resizable(true)
            .default_size(330.0)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.left, LeftTab::Job, "Job setup");
                    ui.selectable_value(&mut self.left, LeftTab::Machine, "Machine control");
                });
                ui.separator();
                match self.left {
                    LeftTab::Job => {
                        egui::ScrollArea::vertical().show(ui, |ui| {
                            self.job_panel(ui);
                            ui.separator();
                            self.editor.show(ui, &mut self.ws);
                        });
                    }
                    LeftTab::Machine => self.machine.show(ui),
                }
            });
        egui::CentralPanel::default().show(ui, |ui| self.viewport(ui));
    }

    /// A new job output is posted at once and shown in the program pane, unless the pane
    /// shows a program opened from a file.
    fn follow_job_output(&mut self) {
        // Once per output: a post that fails says so once, not every frame.
        if self.posted_output == self.ws.outputs {
            return;
        }
        self.posted_output = self.ws.outputs;
        if self.ws.output.is_some() && (self.program.from_job || self.program.doc.is_none()) {
            self.post_job();
        }
    }

    /// Posts the job's toolpath and shows the program.
    fn post_job(&mut self) {
        self.ws.post();
        if let (Some(job), Some(posted), Some(post)) =
            (&self.ws.job, &self.ws.gcode, &self.ws.gcode_post)
        {
            self.program.show_job_program(job, posted, post);
        }
    }

    fn toolbar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let label = ui.label("Job file");
            ui.add(egui::TextEdit::singleline(&mut self.ws.job_path).desired_width(320.0))
                .labelled_by(label.id);
            if ui.button("Load").clicked() {
                self.ws.load();
                self.refit = true;
            }
            let can_run = self.ws.job.is_some() && self.ws.running.is_none();
            if ui
                .add_enabled(can_run, egui::Button::new("Run operations"))
                .clicked()
            {
                self.ws.start_run();
            }
            let has_output = self.ws.output.is_some() && self.ws.running.is_none();
            if ui
                .add_enabled(has_output, egui::Button::new("Post G-code"))
                .clicked()
            {
                self.post_job();
            }
            if let Some(bg) = &self.ws.running {
                let (done, total) = bg.progress.position();
                let f = if total > 0 {
                    done as f32 / total as f32
                } else {
                    0.0
                };
                ui.add(
                    egui::ProgressBar::new(f)
                        .desired_width(120.0)
                        .text(bg.what.clone()),
                );
                if ui.button("Cancel").clicked() {
                    self.ws.cancel();
                }
            }
            ui.separator();
            for (name, cam) in [
                ("Iso", Camera::isometric()),
                ("Top", Camera::top()),
                ("Front", Camera::front()),
            ] {
                if ui.button(name).clicked() {
                    self.view.camera = cam;
                    self.refit = true;
                }
            }
            ui.checkbox(&mut self.show_rapids, "Rapids");
            ui.checkbox(&mut self.show_model, "Model");
            ui.checkbox(&mut self.show_stock, "Stock");
        });
    }

    fn job_panel(&mut self, ui: &mut egui::Ui) {
        let Some(job) = &self.ws.job else {
            ui.label("No job loaded. Type the path of a job file (TOML) above and press Load.");
            return;
        };
        ui.heading(&job.name);
        egui::Grid::new("job-facts")
            .num_columns(2)
            .striped(true)
            .show(ui, |ui| {
                ui.label("Machine");
                ui.label(&job.machine.name);
                ui.end_row();
                let s = job.stock.bounds().size();
                ui.label("Stock");
                ui.label(format!("{:.1} × {:.1} × {:.1} mm", s.x, s.y, s.z));
                ui.end_row();
                if let Some(r) = &self.ws.model_report {
                    ui.label("Model");
                    ui.label(format!(
                        "{} triangles, {:.1} mm³",
                        r.triangles, r.volume_mm3
                    ));
                    ui.end_row();
                    ui.label("Watertight");
                    ui.label(if r.watertight { "yes" } else { "no" });
                    ui.end_row();
                }
            });
        ui.separator();
        ui.strong("Tools");
        for t in &job.tools.tools {
            ui.label(format!(
                "T{}  {}  F{:.0} S{:.0}",
                t.number, t.name, t.cutting.feed, t.cutting.spindle_rpm
            ));
        }
        ui.separator();
        ui.strong("Operations");
        let reports = self.ws.output.as_ref().map(|o| &o.reports);
        // A disabled operation has no section: sections count the enabled ones.
        let mut sections = 0;
        for (i, op) in job.operations.iter().enumerate() {
            let section = op.enabled.then(|| {
                sections += 1;
                sections - 1
            });
            ui.horizontal(|ui| {
                if let Some(v) = section.and_then(|s| self.ws.visible.get_mut(s)) {
                    ui.checkbox(v, "")
                        .on_hover_text("show this operation's path");
                }
                ui.colored_label(
                    section.map_or(egui::Color32::GRAY, section_color),
                    format!("{}  ({}, T{})", op.name, op.kind, op.tool),
                );
            });
            if let Some(r) = reports.and_then(|r| r.get(i)) {
                ui.label(format!(
                    "    cutting {:.0} mm, rapid {:.0} mm, air {:.0} mm",
                    r.cutting_mm, r.rapid_mm, r.air_mm
                ));
                for w in r.warnings.iter().chain(&r.uncut) {
                    ui.colored_label(egui::Color32::from_rgb(255, 167, 38), format!("    {w}"));
                }
            }
        }
    }

    fn log(&mut self, ui: &mut egui::Ui) {
        egui::ScrollArea::vertical()
            .stick_to_bottom(true)
            .show(ui, |ui| {
                for (level, text) in &self.ws.messages {
                    let color = match level {
                        Level::Info => ui.visuals().text_color(),
                        Level::Warning => egui::Color32::from_rgb(255, 167, 38),
                        Level::Error => egui::Color32::from_rgb(229, 57, 53),
                    };
                    ui.colored_label(color, text);
                }
            });
    }

    fn viewport(&mut self, ui: &mut egui::Ui) {
        self.sync_view();
        if self.refit {
            self.view.fit();
            self.refit = false;
        }
        self.view.show_rapids = self.show_rapids;
        self.view.show_model = self.show_model;
        self.view.show_stock = self.show_stock;
        if let Some(m) = self.view.show(ui) {
            // A click on a move selects its line and moves the playback there.
            self.program.select_move(m);
            self.synced.selected = Some(m);
        }
    }

    /// Hands the view what changed since the last frame: model and stock on a load; the
    /// program's toolpath (or the job's, before it is posted); the selected move; the
    /// playback position with the stock at that moment and its markers; the live tool.
    fn sync_view(&mut self) {
        if self.synced.loads != self.ws.loads {
            let job = self.ws.job.as_ref();
            self.view
                .set_model(job.and_then(|j| j.model.clone()).map(Arc::new));
            self.view
                .set_stock(job.map(|j| scene::StockShape::Box(j.stock.bounds())));
            self.synced.loads = self.ws.loads;
            self.synced.playback = None;
        }
        let source = match &self.program.doc {
            Some(_) => (self.program.generation, 0),
            None => (0, self.ws.outputs),
        };
        if self.synced.toolpath != source {
            let toolpath = match &self.program.doc {
                Some(doc) => Some(Arc::new(doc.toolpath.clone())),
                None => self
                    .ws
                    .output
                    .as_ref()
                    .map(|o| Arc::new(o.toolpath.clone())),
            };
            self.view.set_toolpath(toolpath);
            self.view.set_selected(None);
            self.view.set_playback(None);
            self.view.set_markers(Vec::new());
            self.synced.toolpath = source;
            self.synced.selected = None;
            self.synced.playback = None;
            self.refit = true;
        }
        // The job panel's per-operation visibility applies to the job's sections, which a
        // posted program of the job has too (one per operation).
        let sections = self.program.doc.as_ref().map(|d| d.toolpath.sections.len());
        match sections {
            Some(n) if !(self.program.from_job && n == self.ws.visible.len()) => {
                self.view.set_section_visibility(&vec![true; n])
            }
            _ => self.view.set_section_visibility(&self.ws.visible),
        }
        let selected = self.program.selected_move();
        if selected != self.synced.selected {
            self.view.set_selected(selected);
            self.synced.selected = selected;
        }
        self.sync_playback();
        // The live tool, drawn as the job's tool of that number (the controller's `$G`
        // says which), or as a 6 mm cutter when the job does not know it.
        let live = self.machine.panel.live();
        let cutter = live.as_ref().and_then(|l| {
            let n = l.parser.as_ref().and_then(|p| p.tool())?;
            let tools = &self.ws.job.as_ref()?.tools;
            tools.get(n).map(|t| &t.cutter)
        });
        let tool = live.as_ref().and_then(|l| l.wpos()).map(|tip| ToolGlyph {
            tip,
            diameter: cutter.map_or(6.0, |c| c.diameter),
            length: cutter.map_or(20.0, |c| c.flute_length.max(5.0)),
        });
        self.view.set_tool(tool);
    }

    /// The playback's stock and markers, and the moves after its position dimmed.
    fn sync_playback(&mut self) {
        let (Some(doc), Some(p)) = (&self.program.doc, &self.program.playback) else {
            return;
        };
        if !p.is_ready() {
            return;
        }
        let key = (self.program.generation, p.position());
        if self.synced.playback == Some(key) {
            return;
        }
        if self.synced.playback.map(|k| k.0) != Some(key.0) {
            self.view.set_markers(
                p.markers()
                    .iter()
                    .map(|m| scene::Marker {
                        position: m.position,
                        color: marker_color(m.kind),
                    })
                    .collect(),
            );
        }
        if let Some(mesh) = p.stock_mesh() {
            self.view
                .set_stock(Some(scene::StockShape::Mesh(Arc::new(mesh.clone()))));
        }
        let at = p.position().checked_sub(1).and_then(|k| doc.move_at(k));
        self.view.set_playback(at);
        self.synced.playback = Some(key);
    }
}

/// The colour a simulation finding is marked with in the 3D view.
fn marker_color(kind: playback::MarkerKind) -> egui::Color32 {
    use playback::MarkerKind as K;
    match kind {
        K::Gouge => egui::Color32::from_rgb(229, 57, 53),
        K::Leftover => egui::Color32::from_rgb(255, 213, 79),
        K::RapidCollision => egui::Color32::from_rgb(255, 64, 129),
        K::Plunge => egui::Color32::from_rgb(255, 152, 0),
        K::ShankContact | K::HolderContact => egui::Color32::from_rgb(171, 71, 188),
    }
}

impl eframe::App for Workstation {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

/// Opens the workstation window, loading `job` if given and running its operations at
/// once when `run_at_start`.
pub fn run(job: Option<std::path::PathBuf>, run_at_start: bool) -> crate::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("swarf"),
        depth_buffer: gl::DEPTH_BITS,
        ..Default::default()
    };
    eframe::run_native(
        "swarf",
        options,
        Box::new(move |_cc| {
            let mut w = Workstation::new(job);
            if run_at_start {
                w.ws.start_run();
            }
            Ok(Box::new(w))
        }),
    )
    .map_err(|e| {
        crate::Error::device(format!("could not open the window: {e}"))
            .hint("the GUI needs a display (X11)")
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toolpath::{Section, Toolpath};

    fn frame(w: &mut Workstation, ctx: &egui::Context) -> egui::FullOutput {
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(1200.0, 800.0),
            )),
            ..Default::default()
        };
        let mut out = ctx.run_ui(input, |ui| w.show(ui));
        // No renderer here: the font atlas is not uploaded anywhere.
        out.textures_delta.clear();
        out
    }

    #[test]
    fn empty_workstation_draws_and_explains() {
        let ctx = egui::Context::default();
        let mut w = Workstation::new(None);
        for _ in 0..2 {
            frame(&mut w, &ctx);
        }
        assert!(w.ws.job.is_none());
    }

    #[test]
    fn the_toolbar_is_reachable_by_its_labels() {
        use egui_kittest::kittest::{NodeT, Queryable};
        let mut harness = egui_kittest::Harness::new_ui_state(
            |ui, w: &mut Workstation| w.show(ui),
            Workstation::new(None),
        );
        harness.run();
        // Nothing is loaded: the run button is there but disabled, the job field takes text.
        assert!(harness
            .get_by_label("Run operations")
            .accesskit_node()
            .is_disabled());
        // A text field takes typing once it has the focus.
        harness.get_by_label("Job file").focus();
        harness.run();
        harness
            .get_by_label("Job file")
            .type_text("/no/such/job.toml");
        harness.run();
        harness.get_by_label("Load").click();
        harness.run();
        assert_eq!(harness.state().ws.job_path, "/no/such/job.toml");
        assert!(matches!(
            harness.state().ws.messages.last(),
            Some((Level::Error, _))
        ));
    }

    #[test]
    fn a_bad_job_path_is_logged_not_fatal() {
        let mut w = Workstation::new(Some("/no/such/job.toml".into()));
        assert!(
            matches!(w.ws.messages.last(), Some((Level::Error, m)) if m.contains("/no/such/job.toml"))
        );
        let ctx = egui::Context::default();
        frame(&mut w, &ctx);
    }

    /// A job with a box model and one facing operation, written to a temporary folder.
    fn facing_job() -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("swarf-gui-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let m = crate::geom::mesh::box_mesh(
            crate::geom::DVec3::ZERO,
            crate::geom::DVec3::new(30.0, 20.0, 10.0),
        );
        let mut bytes = Vec::new();
        crate::geom::stl::write_binary(&m, &mut bytes).unwrap();
        std::fs::write(d.join("block.stl"), bytes).unwrap();
        let job = "model = \"block.stl\"\nmachine = \"grbl-3018\"\n[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = 6\n\
                   [stock]\nmargin = [2, 2, 1]\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 1.0\n";
        std::fs::write(d.join("job.toml"), job).unwrap();
        d.join("job.toml")
    }

    #[test]
    fn run_post_and_simulate_a_job_headless() {
        let ctx = egui::Context::default();
        let mut w = Workstation::new(Some(facing_job()));
        assert!(w.ws.job.is_some(), "{:?}", w.ws.messages);
        w.ws.start_run();
        w.ws.wait();
        assert!(w.ws.output.is_some(), "{:?}", w.ws.messages);
        // The next frame posts the new output and shows it in the program pane.
        frame(&mut w, &ctx);
        let g = w.ws.gcode.as_ref().expect("posted");
        assert!(g.text.contains("G1") && g.text.contains("M3"));
        let doc = w.program.doc.as_ref().expect("the posted program is shown");
        assert!(w.program.from_job && doc.move_count() > 10);
        w.program.form.resolution = 0.5;
        w.program.start_simulation();
        w.program.wait();
        let p = w.program.playback.as_ref().expect("simulated");
        let r = p.report().expect("a report");
        // Facing 1 mm off a 34 × 24 stock removes about 34 × 24 × 1 mm³.
        let removed = r.removed_volume_mm3;
        assert!((removed - 816.0).abs() < 0.1 * 816.0, "{removed}");
        assert_eq!(r.rapid_collisions.len(), 0);
        let position = p.position();
        let out = frame(&mut w, &ctx);
        assert!(out.shapes.len() > 20);
        // The view was handed the stock at the playback position.
        assert_eq!(w.synced.playback, Some((w.program.generation, position)));
    }

    #[test]
    fn toolpath_is_drawn_in_the_viewport() {
        let ctx = egui::Context::default();
        let mut w = Workstation::new(None);
        let mut s = Section::new("square");
        s.rapid(crate::geom::DVec3::new(0.0, 0.0, 5.0));
        for p in [
            [0.0, 0.0, -1.0],
            [40.0, 0.0, -1.0],
            [40.0, 30.0, -1.0],
            [0.0, 30.0, -1.0],
            [0.0, 0.0, -1.0],
        ] {
            s.linear(crate::geom::DVec3::from_array(p), 500.0);
        }
        let tp = Toolpath {
            name: "t".into(),
            sections: vec![s],
        };
        w.ws.set_output(Some(crate::job::JobOutput {
            toolpath: tp,
            reports: Vec::new(),
        }));
        frame(&mut w, &ctx);
        let out = frame(&mut w, &ctx);
        assert!(out.shapes.len() > 10);
        // The view builds the path on its worker: one plunge and four feeds in one move
        // group each, the rapid at the start has no length.
        w.view.wait();
        let path = w.view.path_geometry().expect("the view has the toolpath");
        assert_eq!(path.move_count(), 6);
        assert_eq!(path.segments.len(), 5);
        // The shapes tessellate into triangles, as a renderer would draw them.
        let meshes = ctx.tessellate(out.shapes, out.pixels_per_point);
        assert!(!meshes.is_empty());
        // After fitting, every path point is inside the viewport.
        let b = w.view.bounds();
        assert!(b.size().x >= 40.0);
    }
}
