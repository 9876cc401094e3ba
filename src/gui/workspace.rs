//! What the workstation holds: the loaded job, its results, the derived geometry for the
//! view, messages, and the background work in flight (with progress and cancel).

use super::view::{self, PathRun};
use crate::geom::validate::{self, MeshReport};
use crate::geom::{Aabb3, DVec3};
use crate::job::{Job, JobOutput};
use crate::post::Posted;
use crate::progress::Progress;
use crate::sim::render::Image;
use crate::sim::{output::SimReport, render, SimConfig, SimTools};
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver};

/// How serious a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// What background work hands back.
pub enum Finished {
    Ran(crate::Result<JobOutput>),
    Simulated(crate::Result<Box<SimOutcome>>),
}

/// A finished simulation: its report and a picture of the cut stock.
pub struct SimOutcome {
    pub report: SimReport,
    pub image: Image,
}

/// Work running on another thread.
pub struct Background {
    pub what: String,
    pub progress: Progress,
    rx: Receiver<Finished>,
}

/// The workstation's state, independent of any window.
pub struct Workspace {
    /// The job file field.
    pub job_path: String,
    pub job: Option<Job>,
    pub model_report: Option<MeshReport>,
    pub output: Option<JobOutput>,
    pub messages: Vec<(Level, String)>,
    pub running: Option<Background>,
    /// Geometry derived once per load or run, for drawing.
    pub runs: Vec<PathRun>,
    pub model_edges: Vec<[DVec3; 2]>,
    pub stock_edges: Vec<[DVec3; 2]>,
    /// Per section: drawn or hidden.
    pub visible: Vec<bool>,
    /// The program as posted for the job's machine.
    pub gcode: Option<Posted>,
    pub simulation: Option<SimOutcome>,
    /// Simulation cell size (mm).
    pub sim_resolution: f64,
    /// Counts jobs loaded and results replaced, so views know when to rebuild.
    pub loads: u64,
    pub outputs: u64,
}

impl Workspace {
    /// Adds a message to the log.
    pub fn say(&mut self, level: Level, text: impl Into<String>) {
        self.messages.push((level, text.into()));
    }

    /// Loads the job named in `job_path`, replacing the current one; on failure the current
    /// job stays and the error is logged.
    pub fn load(&mut self) {
        let path = PathBuf::from(self.job_path.trim());
        match Job::load(&path) {
            Ok(job) => {
                self.model_report = job.model.as_ref().map(validate::report);
                self.model_edges = job
                    .model
                    .as_ref()
                    .map(|m| view::feature_edges(m, 30.0))
                    .unwrap_or_default();
                self.stock_edges = view::box_edges(&job.stock.bounds());
                if let Some(r) = &self.model_report {
                    for w in r.warnings.clone() {
                        self.say(Level::Warning, format!("model: {w}"));
                    }
                }
                self.say(
                    Level::Info,
                    format!(
                        "loaded {} ({} operations, machine {})",
                        path.display(),
                        job.operations.len(),
                        job.machine.name
                    ),
                );
                self.job = Some(job);
                self.loads += 1;
                self.set_output(None);
            }
            Err(e) => self.say(Level::Error, e.to_string()),
        }
    }

    /// Starts running the job's operations on a background thread.
    pub fn start_run(&mut self) {
        let Some(job) = self.job.clone() else {
            self.say(Level::Warning, "load a job first");
            return;
        };
        if self.running.is_some() {
            return;
        }
        self.spawn("running operations", move |p| Finished::Ran(job.run(p)));
    }

    fn spawn(&mut self, what: &str, work: impl FnOnce(&Progress) -> Finished + Send + 'static) {
        let progress = Progress::none();
        let p = progress.clone();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let _ = tx.send(work(&p));
        });
        self.running = Some(Background {
            what: what.into(),
            progress,
            rx,
        });
    }

    /// Posts the toolpath with the job's post (or the machine's default post).
    pub fn post(&mut self) {
        let (Some(job), Some(out)) = (&self.job, &self.output) else {
            self.say(Level::Warning, "run the operations first");
            return;
        };
        match job.post_program(&out.toolpath, None) {
            Ok((post, posted)) => {
                self.say(
                    Level::Info,
                    format!("posted {} lines for {}", posted.lines, post.def.name),
                );
                for r in &posted.rewrites {
                    self.say(Level::Info, format!("post: {r}"));
                }
                self.gcode = Some(posted);
            }
            Err(e) => self.say(Level::Error, e.to_string()),
        }
    }

    /// Starts simulating the toolpath on the job's stock, verified against the model.
    pub fn start_simulation(&mut self) {
        let (Some(job), Some(out)) = (self.job.clone(), &self.output) else {
            self.say(Level::Warning, "run the operations first");
            return;
        };
        if self.running.is_some() {
            return;
        }
        let tp = out.toolpath.clone();
        let resolution = self.sim_resolution;
        self.spawn("simulating", move |p| {
            Finished::Simulated(simulate(&job, &tp, resolution, p))
        });
    }

    /// Collects the result of background work if it has finished; true when it did.
    pub fn poll(&mut self) -> bool {
        let Some(bg) = &self.running else {
            return false;
        };
        match bg.rx.try_recv() {
            Ok(Finished::Simulated(result)) => {
                self.running = None;
                match result {
                    Ok(s) => {
                        let r = &s.report;
                        self.say(
                            Level::Info,
                            format!(
                                "simulated at {} mm: removed {:.0} mm³, {} rapid collisions, {} plunges, {} gouges, time {}",
                                r.resolution_mm,
                                r.removed_volume_mm3,
                                r.rapid_collisions.len(),
                                r.plunges.len(),
                                r.gouges.count,
                                r.time_s.map_or("?".into(), format_duration)
                            ),
                        );
                        self.simulation = Some(*s);
                    }
                    Err(e) => self.say(Level::Error, e.to_string()),
                }
                true
            }
            Ok(Finished::Ran(result)) => {
                self.running = None;
                match result {
                    Ok(out) => {
                        let l = out.toolpath.lengths(None);
                        self.say(
                            Level::Info,
                            format!(
                                "{} moves: feed {:.1} mm, rapid {:.1} mm",
                                out.toolpath.len(),
                                l.feed,
                                l.rapid
                            ),
                        );
                        for r in &out.reports {
                            for w in &r.warnings {
                                self.say(Level::Warning, format!("{}: {w}", r.name));
                            }
                            for u in &r.uncut {
                                self.say(Level::Warning, format!("{}: not cut: {u}", r.name));
                            }
                        }
                        self.set_output(Some(out));
                    }
                    Err(e) => self.say(Level::Error, e.to_string()),
                }
                true
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => false,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                self.running = None;
                self.say(Level::Error, "the background work stopped without a result");
                true
            }
        }
    }

    /// Waits for background work to finish (tests and scripted use).
    pub fn wait(&mut self) {
        while self.running.is_some() {
            if !self.poll() {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        }
    }

    /// Asks the background work to stop.
    pub fn cancel(&mut self) {
        if let Some(bg) = &self.running {
            bg.progress.cancel();
        }
    }

    /// Replaces the results and the geometry derived from them; the posted program and
    /// the simulation of the old results are dropped.
    pub fn set_output(&mut self, out: Option<JobOutput>) {
        self.gcode = None;
        self.simulation = None;
        self.runs = out
            .as_ref()
            .map(|o| view::path_runs(&o.toolpath, 0.02))
            .unwrap_or_default();
        self.visible = vec![true; out.as_ref().map_or(0, |o| o.toolpath.sections.len())];
        self.output = out;
        self.outputs += 1;
    }

    /// Bounds of everything drawn.
    pub fn bounds(&self) -> Aabb3 {
        let mut b = Aabb3::EMPTY;
        for e in self.stock_edges.iter().chain(&self.model_edges) {
            b.grow(e[0]);
            b.grow(e[1]);
        }
        for r in &self.runs {
            for &p in &r.points {
                b.grow(p);
            }
        }
        b
    }
}

impl Default for Workspace {
    fn default() -> Self {
        Workspace {
            job_path: String::new(),
            job: None,
            model_report: None,
            output: None,
            messages: Vec::new(),
            running: None,
            runs: Vec::new(),
            model_edges: Vec::new(),
            stock_edges: Vec::new(),
            visible: Vec::new(),
            gcode: None,
            simulation: None,
            sim_resolution: 0.25,
            loads: 0,
            outputs: 0,
        }
    }
}

/// "1 h 02 min 03 s" style.
pub fn format_duration(s: f64) -> String {
    let t = s.max(0.0).round() as u64;
    let (h, m, sec) = (t / 3600, t / 60 % 60, t % 60);
    if h > 0 {
        format!("{h} h {m:02} min {sec:02} s")
    } else if m > 0 {
        format!("{m} min {sec:02} s")
    } else {
        format!("{sec} s")
    }
}

/// Simulates `tp` on the job's stock at `resolution`, verifies it against the model and
/// estimates the cycle time on the job's machine.
fn simulate(
    job: &Job,
    tp: &crate::toolpath::Toolpath,
    resolution: f64,
    p: &Progress,
) -> crate::Result<Box<SimOutcome>> {
    let cfg = SimConfig {
        resolution,
        ..Default::default()
    };
    let out = crate::sim::run_program(
        &job.name,
        tp,
        &SimTools::library(&job.tools),
        &job.stock,
        Some(&job.machine),
        job.model.as_ref(),
        &cfg,
        &Default::default(),
        p,
    )?;
    let image = render::render(out.sim.stock(), out.verification.as_ref(), 360);
    let report = out.report;
    Ok(Box::new(SimOutcome { report, image }))
}
