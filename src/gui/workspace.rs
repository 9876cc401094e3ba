//! What the workstation holds: the loaded job and its edited spec, its results, messages,
//! and the background work in flight (with progress and cancel).

use super::editor::Change;
use crate::geom::validate::{self, MeshReport};
use crate::job::{Job, JobOutput, JobSpec, OperationCache};
use crate::post::Posted;
use crate::progress::Progress;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

/// How long edits settle before the job regenerates (a drag sends many edits).
pub const REGENERATE_DELAY: Duration = Duration::from_millis(250);

/// What the background work of a regeneration is called.
const REGENERATING: &str = "regenerating";

/// How serious a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// What background work hands back.
pub enum Finished {
    /// The job rebuilt from the edited spec (when that succeeded) and its run, with the
    /// operation results to reuse next time.
    Regenerated(Box<Regenerated>),
}

/// The result of regenerating the edited job.
pub struct Regenerated {
    pub job: Option<Job>,
    pub result: crate::Result<JobOutput>,
    pub cache: OperationCache,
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
    /// Per section: drawn or hidden.
    pub visible: Vec<bool>,
    /// The program as posted for the job's machine.
    pub gcode: Option<Posted>,
    /// The post that wrote `gcode`.
    pub gcode_post: Option<crate::post::Post>,
    /// The job as edited in the window; `job` is built from it.
    pub spec: Option<JobSpec>,
    /// Where the edited job is saved; its relative file names are read from its folder.
    pub spec_path: PathBuf,
    /// The spec has edits that are not saved.
    pub unsaved: bool,
    /// Operations the last regeneration ran (the others were reused).
    pub last_regenerated: Vec<usize>,
    /// Edits not yet regenerated, for the editor to mark.
    pub pending: Vec<Change>,
    /// Operation results reused when the job regenerates.
    cache: OperationCache,
    /// An edit waits for regeneration, to start at this time.
    regenerate_at: Option<Instant>,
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
                self.spec = Some(job.spec.clone());
                self.spec_path = path;
                self.unsaved = false;
                self.cache = OperationCache::default();
                self.regenerate_at = None;
                self.pending.clear();
                self.job = Some(job);
                self.loads += 1;
                self.set_output(None);
            }
            Err(e) => self.say(Level::Error, e.to_string()),
        }
    }

    /// Opens the job file `path` (as [`Workspace::load`] does with the job field).
    pub fn open_job(&mut self, path: &Path) {
        self.job_path = path.display().to_string();
        self.load();
    }

    /// Takes note of edits to `spec`: they are unsaved, and the job regenerates once the
    /// edits settle, running only the operations they affect (a regeneration in flight
    /// is cancelled and started again).
    pub fn edited(&mut self, changes: &[Change]) {
        if changes.is_empty() || self.spec.is_none() {
            return;
        }
        self.unsaved = true;
        for c in changes {
            if !self.pending.contains(c) {
                self.pending.push(*c);
            }
        }
        self.regenerate_at = Some(Instant::now() + REGENERATE_DELAY);
        if let Some(bg) = &self.running {
            if bg.what == REGENERATING {
                bg.progress.cancel();
            }
        }
    }

    /// True while an edit waits for its regeneration or a regeneration runs.
    pub fn regenerating(&self) -> bool {
        self.regenerate_at.is_some()
            || self
                .running
                .as_ref()
                .is_some_and(|b| b.what == REGENERATING)
    }

    /// Sets the model file of the edited job, named relative to the job's folder when it
    /// is inside it.
    pub fn set_model(&mut self, model: &Path) {
        let dir = crate::job::spec::base_dir(&self.spec_path);
        let dir = dir.canonicalize().unwrap_or(dir);
        let name = match model.strip_prefix(&dir) {
            Ok(rel) => rel.display().to_string(),
            Err(_) => model.display().to_string(),
        };
        if let Some(spec) = &mut self.spec {
            spec.model = Some(name);
            self.edited(&[Change::Shared]);
        }
    }

    /// Saves the edited job to its file.
    pub fn save(&mut self) {
        let path = self.spec_path.clone();
        self.save_to(&path);
    }

    /// Saves the edited job as `path`, which becomes its file; relative file names are
    /// rewritten so the saved job names the same model and tools.
    pub fn save_as(&mut self, path: &Path) {
        if let Some(spec) = &self.spec {
            let rebased = spec.rebased(&self.spec_path, path);
            self.spec = Some(rebased);
            self.spec_path = path.to_path_buf();
            self.job_path = path.display().to_string();
            self.save_to(path);
        }
    }

    fn save_to(&mut self, path: &Path) {
        let Some(spec) = &self.spec else {
            self.say(Level::Warning, "load a job first");
            return;
        };
        match spec.save(path) {
            Ok(()) => {
                self.unsaved = false;
                self.say(Level::Info, format!("saved {}", path.display()));
            }
            Err(e) => self.say(Level::Error, e.to_string()),
        }
    }

    /// Starts running the job's operations on a background thread: the job is built
    /// from the edited spec, and operations whose inputs did not change since their last
    /// run are reused.
    pub fn start_run(&mut self) {
        let Some(spec) = self.spec.clone() else {
            self.say(Level::Warning, "load a job first");
            return;
        };
        if self.running.is_some() {
            return;
        }
        self.regenerate_at = None;
        let path = self.spec_path.clone();
        let mut cache = std::mem::take(&mut self.cache);
        self.spawn(REGENERATING, move |p| {
            let (job, result) = match Job::from_spec(&spec, &path) {
                Ok(job) => {
                    let result = job.run_cached(&mut cache, p);
                    (Some(job), result)
                }
                Err(e) => (None, Err(e)),
            };
            Finished::Regenerated(Box::new(Regenerated { job, result, cache }))
        });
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
                self.gcode_post = Some(post);
            }
            Err(e) => self.say(Level::Error, e.to_string()),
        }
    }

    /// Collects the result of background work if it has finished; true when it did.
    pub fn poll(&mut self) -> bool {
        if self.running.is_none() && self.regenerate_at.is_some_and(|t| Instant::now() >= t) {
            self.start_run();
        }
        let Some(bg) = &self.running else {
            return false;
        };
        match bg.rx.try_recv() {
            Ok(Finished::Regenerated(r)) => {
                self.running = None;
                self.regenerated(*r);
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

    /// Takes in a finished regeneration: the new job and its output, or the error.
    fn regenerated(&mut self, r: Regenerated) {
        self.cache = r.cache;
        self.last_regenerated = self.cache.last_run.clone();
        let cancelled = matches!(&r.result, Err(e) if e.kind == crate::error::ErrorKind::Cancelled);
        if let Some(job) = r.job {
            let same_geometry = self
                .job
                .as_ref()
                .is_some_and(|old| same_geometry(&old.spec, &job.spec));
            if !same_geometry {
                self.model_report = job.model.as_ref().map(validate::report);
                self.loads += 1;
            }
            self.job = Some(job);
        }
        match r.result {
            Ok(out) => {
                let l = out.toolpath.lengths(None);
                self.say(
                    Level::Info,
                    format!(
                        "{} moves: feed {:.1} mm, rapid {:.1} mm ({} of {} operations run, the rest unchanged)",
                        out.toolpath.len(),
                        l.feed,
                        l.rapid,
                        self.last_regenerated.len(),
                        out.reports.len()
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
                if self.regenerate_at.is_none() {
                    self.pending.clear();
                }
                self.set_output(Some(out));
            }
            // Cancelled for a newer edit: that edit's regeneration follows.
            Err(_) if cancelled && self.regenerate_at.is_some() => {}
            Err(e) => self.say(Level::Error, e.to_string()),
        }
    }

    /// Waits for background work, and a regeneration an edit asked for, to finish
    /// (tests and scripted use).
    pub fn wait(&mut self) {
        while self.running.is_some() || self.regenerate_at.is_some() {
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
        self.gcode_post = None;
        self.visible = vec![true; out.as_ref().map_or(0, |o| o.toolpath.sections.len())];
        self.output = out;
        self.outputs += 1;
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
            visible: Vec::new(),
            gcode: None,
            gcode_post: None,
            spec: None,
            spec_path: PathBuf::new(),
            unsaved: false,
            last_regenerated: Vec::new(),
            pending: Vec::new(),
            cache: OperationCache::default(),
            regenerate_at: None,
            loads: 0,
            outputs: 0,
        }
    }
}

/// True when two specs place the same model and stock (what the view draws of them).
fn same_geometry(a: &JobSpec, b: &JobSpec) -> bool {
    a.model == b.model
        && a.units == b.units
        && a.setup == b.setup
        && a.stock == b.stock
        && a.origin == b.origin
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
