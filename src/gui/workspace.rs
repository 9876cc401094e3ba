//! What the workstation holds: the loaded job, its results, the derived geometry for the
//! view, messages, and the background work in flight (with progress and cancel).

use super::view::{self, PathRun};
use crate::geom::validate::{self, MeshReport};
use crate::geom::{Aabb3, DVec3};
use crate::job::{Job, JobOutput};
use crate::progress::Progress;
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver};

/// How serious a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// Work running on another thread.
pub struct Background {
    pub what: String,
    pub progress: Progress,
    rx: Receiver<crate::Result<JobOutput>>,
}

/// The workstation's state, independent of any window.
#[derive(Default)]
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
        let progress = Progress::none();
        let p = progress.clone();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let _ = tx.send(job.run(&p));
        });
        self.running = Some(Background {
            what: "running operations".into(),
            progress,
            rx,
        });
    }

    /// Collects the result of background work if it has finished; true when it did.
    pub fn poll(&mut self) -> bool {
        let Some(bg) = &self.running else {
            return false;
        };
        match bg.rx.try_recv() {
            Ok(result) => {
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

    /// Replaces the results and the geometry derived from them.
    pub fn set_output(&mut self, out: Option<JobOutput>) {
        self.runs = out
            .as_ref()
            .map(|o| view::path_runs(&o.toolpath, 0.02))
            .unwrap_or_default();
        self.visible = vec![true; out.as_ref().map_or(0, |o| o.toolpath.sections.len())];
        self.output = out;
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
