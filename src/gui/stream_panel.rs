//! Streaming a program to the machine from the window: the pre-flight check, Start, Hold,
//! Resume and Stop (labelled "… stream", apart from the machine panel's own hold, resume
//! and stop, which act on a stream too), progress with elapsed and remaining time, the line running now, the
//! manual tool-change dialog and how the stream ended.
//!
//! Everything goes through the machine session as `swarf send` does it: the same
//! pre-flight check (`control::prepare`), the same program (M6 lines kept so the streamer
//! pauses there when the machine has no tool changer), one `Request::Stream`; the remaining
//! time comes from the planner (`control::eta`).

use crate::control::eta::{OverridePct, StreamEta};
use crate::control::prepare::{preflight, Preflight};
use crate::control::probe::{self, ProbeParams};
use crate::control::program::{without_tool_changes, Program};
use crate::control::protocol::{error_text, MachineState};
use crate::control::session_core::{Request, RequestId, SessionEvent};
use crate::control::streamer::{Command, Event, Fault, Outcome, StreamConfig};
use crate::control::SessionHandle;
use crate::error::Result;
use crate::machine::Machine;
use glam::DVec2;
use std::time::{Duration, Instant};

/// Where the tool-length setter is, to measure a new tool at a manual tool change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolSetterSpot {
    /// Machine X, Y of the setter's centre.
    pub xy: DVec2,
    /// Machine Z to travel at on the way there and back.
    pub safe_z: f64,
    /// The reference tool's trigger height (machine Z): the new tool's difference from it
    /// becomes the tool length offset (`G43.1`). `None` only measures.
    pub reference: Option<f64>,
    /// Feeds and travel of the touch.
    pub params: ProbeParams,
}

/// How a stream ended.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamOutcome {
    /// Every line ran.
    Finished,
    /// The operator stopped it.
    Stopped,
    /// The controller or the link failed, at source `line` when known.
    Failed { line: Option<usize>, error: String },
}

impl std::fmt::Display for StreamOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StreamOutcome::Finished => write!(f, "finished"),
            StreamOutcome::Stopped => write!(f, "stopped by the operator"),
            StreamOutcome::Failed {
                line: Some(l),
                error,
            } => write!(f, "failed at line {l}: {error}"),
            StreamOutcome::Failed { line: None, error } => write!(f, "failed: {error}"),
        }
    }
}

/// What the pre-flight check found, as shown.
struct Check {
    planned_s: f64,
    errors: Vec<String>,
    warnings: Vec<String>,
}

impl Check {
    fn of(pf: &Preflight) -> Check {
        let mut errors: Vec<String> = pf
            .diagnostics
            .iter()
            .filter(|d| d.is_error())
            .map(|d| d.to_string())
            .collect();
        if errors.is_empty() {
            // Line lengths and travel: the first one, as `swarf send` reports it.
            errors.extend(pf.first_error(None).map(|e| e.to_string()));
        }
        Check {
            planned_s: pf.planned_s,
            errors,
            warnings: pf
                .diagnostics
                .iter()
                .filter(|d| !d.is_error())
                .map(|d| d.to_string())
                .collect(),
        }
    }
}

/// A stream paused at an `M6`.
struct ToolChangePause {
    /// Program line index of the `M6` line.
    idx: usize,
    tool: u32,
    /// The tool-setter measurement running for it.
    measuring: Option<RequestId>,
    /// Why the last measurement failed (the stream stays paused).
    error: Option<String>,
}

/// One stream, running or ended.
struct Run {
    id: RequestId,
    started: Instant,
    ended: Option<Instant>,
    /// Program lines certainly executed (what a resume would start after).
    executed: usize,
    /// The line most likely running now ([`Event::Running`]): what the panel shows.
    running: usize,
    /// Time the machine has been in Run since `running` last moved (for the countdown
    /// between the streamer's reports), and since when it is running now.
    ran: Duration,
    running_since: Option<Instant>,
    state: Option<MachineState>,
    /// True once the machine was seen holding during this stream.
    held: bool,
    tool_change: Option<ToolChangePause>,
    /// The controller paused by itself (the program's `M0`), waiting for Resume.
    paused: bool,
    outcome: Option<StreamOutcome>,
}

impl Run {
    fn ran_since_progress(&self) -> Duration {
        self.ran + self.running_since.map_or(Duration::ZERO, |t| t.elapsed())
    }
    fn set_state(&mut self, state: Option<MachineState>) {
        let running = state == Some(MachineState::Run);
        match (running, self.running_since) {
            (true, None) => self.running_since = Some(Instant::now()),
            (false, Some(t)) => {
                self.ran += t.elapsed();
                self.running_since = None;
            }
            _ => {}
        }
        self.held |= matches!(state, Some(MachineState::Hold(_)));
        self.state = state;
    }
    fn executed(&mut self, count: usize) {
        self.executed = count;
        if self.running < count {
            self.advanced(count);
        }
    }
    fn advanced(&mut self, running: usize) {
        self.running = running;
        self.ran = Duration::ZERO;
        if self.running_since.is_some() {
            self.running_since = Some(Instant::now());
        }
    }
}

/// The stream panel: one program, its check, and its stream on the session.
pub struct StreamPanel {
    name: String,
    /// What streams: M6 lines kept when the streamer pauses at them.
    program: Program,
    pause_at_tool_change: bool,
    check: std::result::Result<Check, String>,
    eta: Option<StreamEta>,
    run: Option<Run>,
    setter: Option<ToolSetterSpot>,
    /// Stream although the pre-flight check found errors (`swarf send --force`).
    pub force: bool,
    /// What the last request the panel made failed with.
    error: Option<String>,
    /// The live feed and rapid overrides, for the remaining time.
    overrides: OverridePct,
}

impl StreamPanel {
    /// The panel for program `text` called `name` on `machine`; checks and plans it at
    /// once, on the calling thread (make it once per program, not per frame).
    pub fn new(name: impl Into<String>, text: &str, machine: &Machine) -> StreamPanel {
        // Without a tool changer the job pauses at each M6, and the controller is sent the
        // line without it (Grbl rejects M6): that is what is checked, as `swarf send` does.
        let (stripped, tool_changes) = without_tool_changes(text);
        let pause_at_tool_change = tool_changes > 0 && !machine.has_tool_changer();
        let checked = if pause_at_tool_change {
            &stripped
        } else {
            text
        };
        let (program, check, eta) = match preflight(checked, machine) {
            Ok(pf) => {
                let program = if pause_at_tool_change {
                    Program::from_text(text)
                } else {
                    pf.program.clone()
                };
                let check = Check::of(&pf);
                (
                    program,
                    Ok(check),
                    Some(StreamEta::new(pf.toolpath, machine)),
                )
            }
            Err(e) => (Program::from_text(text), Err(e.to_string()), None),
        };
        StreamPanel {
            name: name.into(),
            program,
            pause_at_tool_change,
            check,
            eta,
            run: None,
            setter: None,
            force: false,
            error: None,
            overrides: OverridePct::default(),
        }
    }

    /// Where the tool setter is (enables "Measure with tool setter and continue").
    pub fn set_tool_setter(&mut self, setter: Option<ToolSetterSpot>) {
        self.setter = setter;
    }

    /// The program's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The program as it streams.
    pub fn program(&self) -> &Program {
        &self.program
    }

    /// Planned run time at 100 % (s), when the check could plan it.
    pub fn planned_s(&self) -> Option<f64> {
        self.check.as_ref().ok().map(|c| c.planned_s)
    }

    /// True when the pre-flight check found nothing the controller would reject.
    pub fn is_clean(&self) -> bool {
        self.check.as_ref().is_ok_and(|c| c.errors.is_empty())
    }

    /// True while the stream runs (paused at a tool change included).
    pub fn is_running(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.outcome.is_none())
    }

    /// How the last stream ended.
    pub fn outcome(&self) -> Option<&StreamOutcome> {
        self.run.as_ref().and_then(|r| r.outcome.as_ref())
    }

    /// True when the machine was seen holding during the current (or last) stream.
    pub fn was_held(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.held)
    }

    /// The tool the stream waits for, when paused at a tool change.
    pub fn tool_change(&self) -> Option<u32> {
        self.run
            .as_ref()
            .and_then(|r| r.tool_change.as_ref())
            .map(|t| t.tool)
    }

    /// True while the program waits at a pause of its own (`M0`) for Resume.
    pub fn is_paused(&self) -> bool {
        self.run
            .as_ref()
            .is_some_and(|r| r.paused && r.outcome.is_none())
    }

    /// The source line (1-based) running now, for the G-code view to highlight: the line
    /// the streamer guesses runs ([`Event::Running`]; the `M6` line while paused there);
    /// `None` when no stream runs.
    pub fn current_line(&self) -> Option<usize> {
        let run = self.run.as_ref().filter(|r| r.outcome.is_none())?;
        let idx = run.tool_change.as_ref().map_or(run.running, |t| t.idx);
        self.program.lines.get(idx).map(|l| l.source_line)
    }

    /// Lines before the one running / lines, 0 … 1 (1 once the stream finished).
    pub fn progress(&self) -> f32 {
        match &self.run {
            None => 0.0,
            Some(r) if r.outcome == Some(StreamOutcome::Finished) => 1.0,
            Some(r) => r.running as f32 / self.program.len().max(1) as f32,
        }
    }

    /// Time since Start (until the end once it ended).
    pub fn elapsed(&self) -> Duration {
        self.run.as_ref().map_or(Duration::ZERO, |r| {
            r.ended.unwrap_or_else(Instant::now) - r.started
        })
    }

    /// Planned time left (s) at the live overrides: the planner's time from the start of
    /// the line running, counting down while the machine runs but never below the time
    /// left after it. After a stop or a failure, what was left after the last line
    /// certainly executed; 0 once finished.
    pub fn remaining_s(&mut self) -> Option<f64> {
        let ov = self.overrides;
        let eta = self.eta.as_mut()?;
        let Some(run) = &self.run else {
            return Some(eta.total());
        };
        let source = |i: usize| self.program.lines.get(i).map(|l| l.source_line);
        let before = |i: usize| i.checked_sub(1).and_then(source);
        match run.outcome {
            Some(StreamOutcome::Finished) => Some(0.0),
            Some(_) => Some(eta.remaining(before(run.executed), ov)),
            None => {
                let from_last = eta.remaining(before(run.running), ov);
                let after_current = eta.remaining(source(run.running), ov);
                let counted = from_last - run.ran_since_progress().as_secs_f64();
                Some(counted.max(after_current))
            }
        }
    }

    /// Starts streaming on `session`.
    pub fn start(&mut self, session: &SessionHandle) -> Result<()> {
        let config = StreamConfig {
            pause_at_tool_change: self.pause_at_tool_change,
            ..StreamConfig::default()
        };
        let id = session.send(Request::Stream {
            program: self.program.clone(),
            config,
        })?;
        self.error = None;
        self.run = Some(Run {
            id,
            started: Instant::now(),
            ended: None,
            executed: 0,
            running: 0,
            ran: Duration::ZERO,
            running_since: None,
            state: None,
            held: false,
            tool_change: None,
            paused: false,
            outcome: None,
        });
        Ok(())
    }

    /// Sends `command` to the running stream.
    pub fn command(&mut self, session: &SessionHandle, command: Command) -> Result<()> {
        if let Some(run) = self.run.as_mut() {
            run.paused &= command != Command::Resume;
        }
        session.send(Request::StreamCommand(command)).map(|_| ())
    }

    /// At a tool-change pause: measures the new tool on the setter and continues the
    /// stream if that succeeds (if it fails the stream stays paused and says why).
    pub fn measure_and_continue(&mut self, session: &SessionHandle) -> Result<()> {
        let setter = self.setter.ok_or_else(|| {
            crate::Error::invalid("no tool setter position is known for this machine")
        })?;
        let pause = self
            .run
            .as_mut()
            .and_then(|r| r.tool_change.as_mut())
            .ok_or_else(|| crate::Error::invalid("the stream is not waiting for a tool"))?;
        let p = probe::tool_setter(setter.xy, setter.safe_z, setter.reference, setter.params)?;
        pause.measuring = Some(session.send(Request::RunThenContinue(Box::new(p)))?);
        pause.error = None;
        Ok(())
    }

    /// Takes this frame's session events.
    pub fn observe(&mut self, events: &[SessionEvent]) {
        for e in events {
            let Some(run) = self.run.as_mut().filter(|r| r.outcome.is_none()) else {
                return;
            };
            match e {
                SessionEvent::Stream { id, event } if *id == run.id => {
                    on_stream_event(run, &self.program, event)
                }
                SessionEvent::StreamDone { id, summary } if *id == run.id => {
                    let at = run.running.max(summary.executed);
                    let outcome = outcome_of(&summary.outcome, &self.program, at);
                    finish(run, outcome);
                }
                SessionEvent::Done { id, .. } => {
                    if let Some(t) = &mut run.tool_change {
                        if t.measuring == Some(*id) {
                            t.measuring = None;
                        }
                    }
                }
                SessionEvent::Failed { id, error } => {
                    let measuring = run
                        .tool_change
                        .as_mut()
                        .filter(|t| t.measuring == Some(*id));
                    if let Some(t) = measuring {
                        t.measuring = None;
                        t.error = Some(error.to_string());
                    } else if *id == run.id || *id == 0 {
                        // The stream's own request, or the session ended.
                        let line = self.program.lines.get(run.running).map(|l| l.source_line);
                        let error = error.to_string();
                        finish(run, StreamOutcome::Failed { line, error });
                    }
                }
                _ => {}
            }
        }
    }

    /// The session went away under a running stream: it failed where it was.
    fn connection_gone(&mut self) {
        let line = self.current_line();
        if let Some(run) = self.run.as_mut().filter(|r| r.outcome.is_none()) {
            let error = "the machine was disconnected".to_string();
            finish(run, StreamOutcome::Failed { line, error });
        }
    }

    /// Draws the panel; `session` is `None` when no machine is connected, `events` are
    /// this frame's session events (read once per frame by the caller).
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        session: Option<&SessionHandle>,
        events: &[SessionEvent],
    ) {
        self.observe(events);
        if session.is_none() {
            self.connection_gone();
        }
        if let Some(s) = session {
            let o = s.live().overrides();
            self.overrides = OverridePct {
                feed: o.feed,
                rapid: o.rapid,
            };
        }
        if self.is_running() {
            ui.ctx().request_repaint_after(Duration::from_millis(100));
        }
        ui.label(format!(
            "Program {}: {} lines",
            self.name,
            self.program.len()
        ));
        self.show_check(ui);
        self.show_buttons(ui, session);
        self.show_progress(ui);
        if let Some(s) = session {
            self.tool_change_dialog(ui, s);
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
    }

    fn show_check(&mut self, ui: &mut egui::Ui) {
        match &self.check {
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("Pre-flight: {e}"));
            }
            Ok(c) => {
                let verdict = if c.errors.is_empty() {
                    "clean".to_string()
                } else {
                    format!("{} error(s)", c.errors.len())
                };
                ui.label(format!(
                    "Pre-flight: {verdict}, {} warning(s), planned time {}",
                    c.warnings.len(),
                    clock(c.planned_s)
                ));
                for e in c.errors.iter().take(5) {
                    ui.colored_label(ui.visuals().error_fg_color, e);
                }
                for w in c.warnings.iter().take(5) {
                    ui.colored_label(ui.visuals().warn_fg_color, w);
                }
                if !c.errors.is_empty() {
                    ui.checkbox(&mut self.force, "Stream anyway");
                }
                if self.pause_at_tool_change {
                    ui.label("The job pauses at each tool change until the tool is fitted.");
                }
            }
        }
    }

    fn show_buttons(&mut self, ui: &mut egui::Ui, session: Option<&SessionHandle>) {
        let running = self.is_running();
        let checked = self.check.is_ok() && (self.is_clean() || self.force);
        let holding = self
            .run
            .as_ref()
            .is_some_and(|r| matches!(r.state, Some(MachineState::Hold(_))));
        let mut result = Ok(());
        ui.horizontal(|ui| {
            let can_start = session.is_some() && !running && checked;
            if ui
                .add_enabled(can_start, egui::Button::new("Start stream"))
                .clicked()
            {
                if let Some(s) = session {
                    result = self.start(s);
                }
            }
            for (label, command, enabled) in [
                ("Hold stream", Command::Hold, running && !holding),
                ("Resume stream", Command::Resume, running),
                ("Stop stream", Command::Stop, running),
            ] {
                let enabled = enabled && session.is_some();
                if ui.add_enabled(enabled, egui::Button::new(label)).clicked() {
                    if let Some(s) = session {
                        result = self.command(s, command);
                    }
                }
            }
        });
        if let Err(e) = result {
            self.error = Some(e.to_string());
        }
    }

    fn show_progress(&mut self, ui: &mut egui::Ui) {
        let Some(run) = &self.run else {
            return;
        };
        let (done, total) = (run.running, self.program.len());
        let done = if run.outcome == Some(StreamOutcome::Finished) {
            total
        } else {
            done
        };
        let state = run.state;
        let progress = self.progress();
        ui.add(
            egui::ProgressBar::new(progress)
                .text(format!("{done} / {total} lines"))
                .show_percentage(),
        );
        ui.label(format!("Progress {:.0} %", 100.0 * progress));
        let remaining = self
            .remaining_s()
            .map_or_else(|| "unknown".to_string(), clock);
        ui.label(format!(
            "Elapsed {}, remaining {remaining}",
            clock(self.elapsed().as_secs_f64())
        ));
        if let Some(s) = state {
            ui.label(format!("Machine {s}"));
        }
        if self.is_paused() {
            ui.colored_label(
                egui::Color32::from_rgb(255, 167, 38),
                "Program paused (M0): do what the program asks, then Resume stream",
            );
        }
        if let Some(l) = self.current_line() {
            ui.label(format!("Running line {l}"));
        }
        if let Some(o) = self.outcome() {
            let color = match o {
                StreamOutcome::Finished => ui.visuals().text_color(),
                StreamOutcome::Stopped => ui.visuals().warn_fg_color,
                StreamOutcome::Failed { .. } => ui.visuals().error_fg_color,
            };
            ui.colored_label(color, format!("Outcome: {o}"));
        }
    }

    fn tool_change_dialog(&mut self, ui: &mut egui::Ui, session: &SessionHandle) {
        let Some(run) = &self.run else {
            return;
        };
        let Some(pause) = &run.tool_change else {
            return;
        };
        let line = self
            .program
            .lines
            .get(pause.idx)
            .map_or(0, |l| l.source_line);
        let (tool, measuring, error) = (pause.tool, pause.measuring.is_some(), pause.error.clone());
        let has_setter = self.setter.is_some();
        let mut choice = None;
        egui::Window::new("Tool change")
            .collapsible(false)
            .resizable(false)
            .show(ui.ctx(), |ui| {
                ui.label(format!(
                    "Line {line}: fit tool T{tool}, set its length, then continue."
                ));
                if let Some(e) = &error {
                    ui.colored_label(
                        ui.visuals().error_fg_color,
                        format!("Measuring failed: {e}"),
                    );
                }
                if measuring {
                    ui.label("Measuring the tool on the setter…");
                }
                ui.horizontal(|ui| {
                    if ui
                        .add_enabled(!measuring, egui::Button::new("Continue"))
                        .clicked()
                    {
                        choice = Some(ToolChoice::Continue);
                    }
                    let measure = egui::Button::new("Measure with tool setter and continue");
                    let r = ui.add_enabled(has_setter && !measuring, measure);
                    if r.clicked() {
                        choice = Some(ToolChoice::Measure);
                    }
                    if !has_setter {
                        r.on_disabled_hover_text("no tool setter position is known");
                    }
                    if ui.button("Stop the job").clicked() {
                        choice = Some(ToolChoice::Stop);
                    }
                });
            });
        let result = match choice {
            Some(ToolChoice::Continue) => self.command(session, Command::Continue),
            Some(ToolChoice::Measure) => self.measure_and_continue(session),
            Some(ToolChoice::Stop) => self.command(session, Command::Stop),
            None => Ok(()),
        };
        if let Err(e) = result {
            self.error = Some(e.to_string());
        }
    }
}

/// The operator's answer at a tool change.
enum ToolChoice {
    Continue,
    Measure,
    Stop,
}

fn on_stream_event(run: &mut Run, program: &Program, event: &Event) {
    match event {
        Event::Executed { count } => run.executed(*count),
        Event::Running { idx } => run.advanced(*idx),
        Event::Paused => run.paused = true,
        Event::Status(s) => run.set_state(s.state),
        Event::ToolChange { idx, tool } => {
            run.executed(*idx);
            run.tool_change = Some(ToolChangePause {
                idx: *idx,
                tool: *tool,
                measuring: None,
                error: None,
            })
        }
        // The M6 line goes out (without its M6) once the stream continues.
        Event::Sent { idx } if run.tool_change.as_ref().is_some_and(|t| t.idx == *idx) => {
            run.tool_change = None
        }
        Event::Finished(o) => {
            let at = if *o == Outcome::Completed {
                program.len()
            } else {
                run.running
            };
            finish(run, outcome_of(o, program, at));
        }
        _ => {}
    }
}

fn finish(run: &mut Run, outcome: StreamOutcome) {
    run.set_state(None);
    run.tool_change = None;
    run.ended = Some(Instant::now());
    run.outcome = Some(outcome);
}

/// The panel's outcome of a stream that ended with `o`, a failure placed at line index `at`.
fn outcome_of(o: &Outcome, program: &Program, at: usize) -> StreamOutcome {
    let source = |i: usize| program.lines.get(i).map(|l| l.source_line);
    match o {
        Outcome::Completed => StreamOutcome::Finished,
        Outcome::Failed(Fault::Stopped) => StreamOutcome::Stopped,
        Outcome::Failed(Fault::Rejected {
            idx,
            code,
            in_controller,
        }) => StreamOutcome::Failed {
            line: source(*idx),
            error: format!(
                "the controller answered error:{code} ({}); {in_controller} more line(s) were in it",
                error_text(*code)
            ),
        },
        Outcome::Failed(f) => StreamOutcome::Failed {
            line: source(at),
            error: f.to_string(),
        },
    }
}

/// `1:02:03` or `2:03` for a duration in seconds.
fn clock(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn machine() -> Machine {
        Machine::load("grbl-3018").unwrap()
    }

    #[test]
    fn the_check_strips_tool_changes_but_the_stream_keeps_them() {
        let p = StreamPanel::new("t", "G21 G90\nT2 M6\nG0 X1\nG0 X50\n", &machine());
        assert!(p.pause_at_tool_change);
        assert!(p.is_clean(), "{:?}", p.check.as_ref().map(|c| &c.errors));
        assert_eq!(p.program().lines[1].tool_change, Some(2));
        assert!(p.planned_s().unwrap() > 0.0);
    }

    #[test]
    fn a_line_grbl_rejects_is_an_error_of_the_check() {
        let p = StreamPanel::new("bad", "G21\nG1 X10\n", &machine());
        // G1 without a feed rate: Grbl answers error:22.
        assert!(!p.is_clean());
    }

    #[test]
    fn outcomes_name_the_source_line() {
        let program = Program::from_text("(hdr)\nG21\n\nG1 X1 F100\n");
        let rejected = Outcome::Failed(Fault::Rejected {
            idx: 1,
            code: 22,
            in_controller: 0,
        });
        match outcome_of(&rejected, &program, 1) {
            StreamOutcome::Failed { line, error } => {
                assert_eq!(line, Some(4));
                assert!(error.contains("error:22"), "{error}");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            outcome_of(&Outcome::Failed(Fault::Stopped), &program, 0),
            StreamOutcome::Stopped
        );
        assert_eq!(clock(3723.0), "1:02:03");
        assert_eq!(clock(65.4), "1:05");
    }
}
