//! The program pane: opens a posted program or any `.nc` file, shows it in the G-code
//! view, simulates it (on the job's stock and tools, or on a stock and tool typed in a
//! small form as `swarf sim` takes them), plays the simulation back and shows the report.
//! A line, a move and the playback stay linked: selecting one selects the others.

use super::gcode_view::GcodeView;
use super::playback::{Playback, SimSetup};
use super::program::{MoveRef, ProgramDoc, Reading};
use super::report::{report_items, severity_color, show_report, ReportItem};
use crate::error::Result;
use crate::gcode::Severity;
use crate::job::Job;
use crate::machine::Machine;
use crate::post::{Post, Posted};
use crate::sim::SimTools;
use crate::tool::Cutter;
use std::sync::mpsc::{channel, Receiver, TryRecvError};

/// How often the stock picture is remade while playing.
const PICTURE_WHILE_PLAYING: std::time::Duration = std::time::Duration::from_millis(300);

/// The fields of the pane, as `swarf check` and `swarf sim` take them.
#[derive(Debug, Clone)]
pub struct ProgramForm {
    /// The G-code file to open.
    pub path: String,
    /// Machine id or TOML file (empty: read leniently, check nothing).
    pub machine: String,
    /// `XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX`, `cylinder:CX,CY,R,ZMIN,ZMAX` or a mesh file.
    pub stock: String,
    /// `flat:6`, `ball:3`, `bull:6:1`, `vbit:6:90`, `drill:3`.
    pub tool: String,
    /// Simulation cell size (mm).
    pub resolution: f64,
}

impl Default for ProgramForm {
    fn default() -> Self {
        ProgramForm {
            path: String::new(),
            machine: String::new(),
            stock: "0,0,-10,100,100,0".into(),
            tool: "flat:6".into(),
            resolution: 0.25,
        }
    }
}

/// The pane's state.
#[derive(Default)]
pub struct ProgramPane {
    pub form: ProgramForm,
    pub doc: Option<ProgramDoc>,
    pub view: GcodeView,
    pub playback: Option<Playback>,
    /// The job's stock, tools, machine and part, when the program is the job's.
    job_setup: Option<SimSetup>,
    items: Vec<ReportItem>,
    selected_move: Option<MoveRef>,
    /// The last thing that went wrong, or what was done.
    pub message: Option<(Severity, String)>,
    /// The stock picture: the position it shows, its texture, when it was made.
    picture: Option<(usize, egui::TextureHandle, std::time::Instant)>,
    /// A file being read and checked on a worker: its path and the result to come.
    opening: Option<(String, Receiver<Result<ProgramDoc>>)>,
    /// Counts the programs shown, so the 3D view and the machine know when it changed.
    pub generation: u64,
    /// True when the program shown is the job's own (posted), not an opened file.
    pub from_job: bool,
}

impl ProgramPane {
    /// Starts reading and checking the file in the form, for the form's machine, on a
    /// worker (a program of a million lines takes a second); [`ProgramPane::poll`] shows
    /// it when it is read.
    pub fn open_file(&mut self) {
        let reading = match self.reading() {
            Ok(r) => r,
            Err(e) => {
                self.message = Some((Severity::Error, e.to_string()));
                return;
            }
        };
        let path = self.form.path.trim().to_string();
        let (tx, rx) = channel();
        let p = path.clone();
        std::thread::spawn(move || {
            let _ = tx.send(ProgramDoc::open(std::path::Path::new(&p), &reading));
        });
        self.opening = Some((path, rx));
    }

    /// True while a file is being read.
    pub fn is_opening(&self) -> bool {
        self.opening.is_some()
    }

    /// Shows the file being read once it is.
    fn poll_opening(&mut self) -> bool {
        let Some((path, rx)) = &self.opening else {
            return false;
        };
        let result = match rx.try_recv() {
            Ok(r) => r,
            Err(TryRecvError::Empty) => return false,
            Err(TryRecvError::Disconnected) => Err(crate::Error::invalid(format!(
                "reading {path} stopped without a result"
            ))),
        };
        self.opening = None;
        match result {
            Ok(doc) => self.set_doc(doc, None),
            Err(e) => self.message = Some((Severity::Error, e.to_string())),
        }
        true
    }

    /// Shows the program posted from `job` by `post`, simulated on the job's own stock,
    /// tools and part.
    pub fn show_job_program(&mut self, job: &Job, posted: &Posted, post: &Post) {
        match ProgramDoc::from_posted(&job.name, posted, post, &job.machine) {
            Ok(doc) => {
                let mut setup = SimSetup::new(
                    job.stock.clone(),
                    SimTools::library(&job.tools),
                    self.form.resolution,
                );
                setup.machine = Some(job.machine.clone());
                setup.part = job.model.clone();
                self.form.machine = job.machine.id.clone();
                self.set_doc(doc, Some(setup));
            }
            Err(e) => self.message = Some((Severity::Error, e.to_string())),
        }
    }

    /// Shows `doc`; `job_setup` is what to simulate it on instead of the form's stock
    /// and tool.
    pub fn set_doc(&mut self, doc: ProgramDoc, job_setup: Option<SimSetup>) {
        let summary = format!(
            "{}: {} lines, {} moves, {} findings",
            doc.name,
            doc.line_count(),
            doc.move_count(),
            doc.findings.len()
        );
        self.message = Some((Severity::Warning, summary)).filter(|_| doc.error_count() > 0);
        self.doc = Some(doc);
        self.generation += 1;
        self.from_job = job_setup.is_some();
        self.job_setup = job_setup;
        self.playback = None;
        self.picture = None;
        self.selected_move = None;
        self.view = GcodeView::default();
        self.refresh_items();
    }

    fn reading(&self) -> Result<Reading> {
        match self.form.machine.trim() {
            "" => Ok(Reading::generic()),
            m => Reading::load(m),
        }
    }

    /// What to simulate on: the job's setup, else the form's stock, tool and machine.
    fn setup(&self) -> Result<SimSetup> {
        let mut setup = match &self.job_setup {
            Some(s) => s.clone(),
            None => {
                let stock = crate::geom::Stock::parse(self.form.stock.trim())?;
                let tool =
                    Cutter::parse_short(self.form.tool.trim()).map_err(|e| e.context("tool"))?;
                let mut s = SimSetup::new(stock, SimTools::one(tool), self.form.resolution);
                s.machine = match self.form.machine.trim() {
                    "" => None,
                    m => Some(Machine::load(m)?),
                };
                s
            }
        };
        setup.config.resolution = self.form.resolution;
        Ok(setup)
    }

    /// Starts simulating the program shown.
    pub fn start_simulation(&mut self) {
        let Some(doc) = &self.doc else {
            return;
        };
        match self.setup() {
            Ok(setup) => {
                self.playback = Some(Playback::start(doc, setup));
                self.picture = None;
                self.message = None;
            }
            Err(e) => self.message = Some((Severity::Error, e.to_string())),
        }
    }

    /// Plays `playback` (a simulation of the program shown) and reports on it.
    pub fn set_playback(&mut self, playback: Playback) {
        self.playback = Some(playback);
        self.picture = None;
        self.refresh_items();
    }

    /// Collects a file read or a simulation finished on a worker; true when one arrived.
    pub fn poll(&mut self) -> bool {
        if self.poll_opening() {
            return true;
        }
        let Some(p) = &mut self.playback else {
            return false;
        };
        if !p.poll() {
            return false;
        }
        if let Some(e) = p.error() {
            self.message = Some((Severity::Error, format!("simulation: {e}")));
        }
        self.refresh_items();
        true
    }

    /// Waits for the file being read and the simulation (tests and scripted use).
    pub fn wait(&mut self) {
        while self.is_opening() {
            if !self.poll() {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        }
        while self
            .playback
            .as_ref()
            .is_some_and(|p| p.progress().is_some())
        {
            if !self.poll() {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        }
    }

    fn refresh_items(&mut self) {
        self.items = match &self.doc {
            Some(doc) => report_items(doc, self.playback.as_ref()),
            None => Vec::new(),
        };
    }

    /// The report's entries.
    pub fn items(&self) -> &[ReportItem] {
        &self.items
    }

    /// The selected move (what the 3D view highlights).
    pub fn selected_move(&self) -> Option<MoveRef> {
        self.selected_move
    }

    /// Selects line `line` (scrolling the view to it): its move, and the playback right
    /// after that move.
    pub fn select_line(&mut self, line: usize) {
        self.view.select(line);
        self.follow_line(line);
    }

    /// Links the move and the playback to line `line`, selected in the view.
    fn follow_line(&mut self, line: usize) {
        let m = self.doc.as_ref().and_then(|d| d.move_of_line(line));
        self.selected_move = m;
        if let Some(m) = m {
            self.play_to(m);
        }
    }

    /// Selects move `m` (a click on it in the 3D view): its line, and the playback right
    /// after it.
    pub fn select_move(&mut self, m: MoveRef) {
        self.selected_move = Some(m);
        if let Some(line) = self.doc.as_ref().and_then(|d| d.line_of_move(m)) {
            self.view.select(line);
        }
        self.play_to(m);
    }

    fn play_to(&mut self, m: MoveRef) {
        if let (Some(doc), Some(p)) = (&self.doc, &mut self.playback) {
            if let Err(e) = p.show_move(doc, m) {
                self.message = Some((Severity::Error, e.to_string()));
            }
        }
    }

    /// Draws the pane; `current_stream_line` is the line being streamed to the machine.
    pub fn show(&mut self, ui: &mut egui::Ui, current_stream_line: Option<usize>) {
        self.poll();
        self.open_row(ui);
        if self.doc.is_none() {
            ui.label("Post the job's toolpath, or open any G-code file above.");
            return;
        }
        self.simulate_row(ui);
        self.playback_row(ui);
        if let Some((severity, text)) = &self.message {
            ui.colored_label(severity_color(*severity), text);
        }
        let Some(doc) = &self.doc else {
            return;
        };
        let mut picked = None;
        egui::CollapsingHeader::new("Report")
            .default_open(true)
            .show(ui, |ui| {
                picked = show_report(ui, doc, self.playback.as_ref(), &self.items).cloned();
            });
        ui.separator();
        let line = self.view.show(ui, doc, current_stream_line);
        if let Some(item) = picked {
            match (item.at, item.line) {
                (Some(m), _) => self.select_move(m),
                (None, Some(l)) => self.select_line(l),
                _ => {}
            }
        } else if let Some(l) = line {
            self.follow_line(l);
        }
    }

    fn open_row(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let label = ui.label("Program file");
            let r = ui
                .add(egui::TextEdit::singleline(&mut self.form.path).desired_width(200.0))
                .labelled_by(label.id);
            let label = ui.label("Program machine");
            ui.add(egui::TextEdit::singleline(&mut self.form.machine).desired_width(80.0))
                .labelled_by(label.id)
                .on_hover_text("machine id or file; empty: read leniently, check nothing");
            let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            let idle = !self.is_opening();
            if ui
                .add_enabled(idle, egui::Button::new("Open program"))
                .clicked()
                || (enter && idle)
            {
                self.open_file();
            }
            if !idle {
                ui.spinner();
                ui.ctx()
                    .request_repaint_after(std::time::Duration::from_millis(50));
            }
        });
    }

    fn simulate_row(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if self.job_setup.is_none() {
                let label = ui.label("Program stock");
                ui.add(egui::TextEdit::singleline(&mut self.form.stock).desired_width(140.0))
                    .labelled_by(label.id)
                    .on_hover_text(
                        "XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX, cylinder:CX,CY,R,ZMIN,ZMAX or a mesh file",
                    );
                let label = ui.label("Program tool");
                ui.add(egui::TextEdit::singleline(&mut self.form.tool).desired_width(70.0))
                    .labelled_by(label.id)
                    .on_hover_text("flat:6, ball:3, bull:6:1, vbit:6:90, drill:3");
            }
            let label = ui.label("Program cell");
            ui.add(
                egui::DragValue::new(&mut self.form.resolution)
                    .range(0.02..=5.0)
                    .speed(0.01)
                    .suffix(" mm"),
            )
            .labelled_by(label.id);
            let running = self.playback.as_ref().and_then(|p| p.progress());
            if ui
                .add_enabled(running.is_none(), egui::Button::new("Simulate program"))
                .clicked()
            {
                self.start_simulation();
            }
            if let Some((done, total)) = running {
                let f = if total > 0 {
                    done as f32 / total as f32
                } else {
                    0.0
                };
                ui.add(
                    egui::ProgressBar::new(f)
                        .desired_width(90.0)
                        .show_percentage(),
                );
                if ui.button("Cancel simulation").clicked() {
                    if let Some(p) = &self.playback {
                        p.cancel();
                    }
                }
                ui.ctx()
                    .request_repaint_after(std::time::Duration::from_millis(100));
            }
        });
    }

    fn playback_row(&mut self, ui: &mut egui::Ui) {
        let Some(p) = self.playback.as_mut().filter(|p| p.is_ready()) else {
            return;
        };
        let mut result = Ok(());
        if p.is_playing() {
            let dt = ui.input(|i| i.stable_dt) as f64;
            result = p.advance(dt);
            ui.ctx().request_repaint();
        }
        let n = p.move_count();
        let mut position = p.position();
        ui.horizontal(|ui| {
            let playing = p.is_playing();
            if ui.button(if playing { "Pause" } else { "Play" }).clicked() {
                if playing {
                    p.pause();
                } else {
                    result = p.play();
                }
            }
            let label = ui.label("Position");
            let r = ui
                .add(egui::Slider::new(&mut position, 0..=n).suffix(format!(" of {n}")))
                .labelled_by(label.id);
            if r.changed() {
                p.pause();
                result = p.set_position(position);
            }
            let label = ui.label("Speed");
            ui.add(
                egui::DragValue::new(&mut p.speed)
                    .range(0.1..=10000.0)
                    .speed(1.0)
                    .suffix("×"),
            )
            .labelled_by(label.id);
        });
        let (t, total) = p.clock();
        ui.label(format!(
            "removed {:.0} mm³ · {} of {}",
            p.removed_volume(),
            super::workspace::format_duration(t),
            super::workspace::format_duration(total)
        ));
        if let Err(e) = result {
            self.message = Some((Severity::Error, e.to_string()));
        }
        self.stock_picture(ui);
    }

    /// A shaded picture of the stock at the playback head, remade when the head moves.
    fn stock_picture(&mut self, ui: &mut egui::Ui) {
        let Some(p) = &self.playback else {
            return;
        };
        let Some(sim) = p.simulation() else {
            return;
        };
        let position = p.position();
        // While playing, the picture (tens of ms on a large stock) follows a few times a
        // second; the head itself moves every frame.
        let stale = match &self.picture {
            None => true,
            Some((at, _, made)) => {
                *at != position && (!p.is_playing() || made.elapsed() >= PICTURE_WHILE_PLAYING)
            }
        };
        if stale {
            let img = crate::sim::render::render(sim.stock(), None, 160);
            let img = egui::ColorImage::from_rgb([img.width, img.height], &img.pixels);
            let tex = ui
                .ctx()
                .load_texture("stock-at-position", img, egui::TextureOptions::LINEAR);
            self.picture = Some((position, tex, std::time::Instant::now()));
        }
        if let Some((_, tex, _)) = &self.picture {
            let w = ui.available_width().min(tex.size()[0] as f32);
            let h = w * tex.size()[1] as f32 / tex.size()[0].max(1) as f32;
            ui.image((tex.id(), egui::vec2(w, h)));
        }
    }
}
