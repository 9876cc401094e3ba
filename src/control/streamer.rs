//! The streamer: sends a program to a Grbl-family controller with character counting,
//! keeps a priority path for real-time bytes, polls status, stops safely on any fault and
//! knows which lines have certainly been executed.
//!
//! [`StreamCore`] is the whole protocol logic with no I/O and no clock of its own: feed it
//! the bytes that arrived and the time, take the bytes to write. [`run`] drives it on a
//! [`Link`] in real time; a simulation can drive it in virtual time.
//!
//! Character counting: the controller's RX buffer (128 bytes on Grbl, read from `[OPT:…]`)
//! holds every line sent but not yet answered; a line goes out when the bytes of all
//! unanswered lines plus its own fit. Settings, `$` commands and coordinate writes go
//! alone (send-and-wait). Every `ok`/`error` answers the oldest unanswered line.

use crate::control::program::{BlockClassifier, Program, ProgramLine};
use crate::control::protocol::{
    alarm_text, error_text, needs_sync, realtime, LineSplitter, MachineState, Response,
    StatusReport, StatusTracker,
};
use crate::control::source::{LineSource, ProgramSource};
use crate::control::transport::Link;
use crate::error::{Error, ErrorKind, Result};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Streaming parameters. Times in seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamConfig {
    /// RX buffer assumed until the controller reports its own in `[OPT:…]`.
    pub rx_buffer: usize,
    /// Usable planner blocks assumed until `[OPT:…]` says otherwise.
    pub planner_blocks: usize,
    /// Planner blocks that may still be moving beyond what `Bf:` counts while the machine
    /// runs: Grbl's stepper drops a block from the planner once its segments are prepared
    /// (`stepper.c`, `st_prep_buffer`), and its segment buffer holds 5 of them, each
    /// possibly the last of another block. A running machine's journal therefore counts
    /// that many more motion lines as unfinished; a stopped one's `Bf:` is exact.
    pub prepared_blocks: usize,
    /// Status polling interval (5 Hz by default).
    pub status_interval: f64,
    /// How long the controller may sit idle with its planner empty while lines are still
    /// unanswered before the answer is declared lost (dwells on those lines are added).
    pub ack_timeout: f64,
    /// How long to wait for the first status report.
    pub handshake_timeout: f64,
    /// How long a hold or a reset may take before giving up on it.
    pub stop_timeout: f64,
    /// Hold (and stop) at the first `error:N`; otherwise report it and carry on.
    pub stop_on_error: bool,
    /// After a fault, reset the controller once it is held (flushes what it still has).
    pub reset_after_fault: bool,
    /// Ask `$I` for the buffer sizes before streaming.
    pub query_options: bool,
    /// Dry run in check mode (`$C` before, `$C` after).
    pub check_mode: bool,
    /// Send-and-wait for every line (the slow baseline; for comparison only).
    pub send_and_wait: bool,
    /// Pause at each `M6` line once everything before it has run ([`Event::ToolChange`]);
    /// [`Command::Continue`] sends it without the `M6` and goes on. For controllers
    /// without a tool changer (Grbl rejects `M6`).
    pub pause_at_tool_change: bool,
}

impl Default for StreamConfig {
    fn default() -> Self {
        StreamConfig {
            rx_buffer: 128,
            planner_blocks: 15,
            prepared_blocks: 5,
            status_interval: 0.2,
            ack_timeout: 2.0,
            handshake_timeout: 3.0,
            stop_timeout: 5.0,
            stop_on_error: true,
            reset_after_fault: true,
            query_options: true,
            check_mode: false,
            send_and_wait: false,
            pause_at_tool_change: false,
        }
    }
}

/// Operator commands, taken on the priority path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Feed hold (`!`).
    Hold,
    /// Cycle start (`~`).
    Resume,
    /// Hold, then soft reset once stopped (position kept), and finish.
    Stop,
    /// Any real-time byte (overrides, coolant toggles, jog cancel).
    Realtime(u8),
    /// Go on after a tool-change pause.
    Continue,
}

/// Why a stream ended early.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// `error:code` on program line `idx`; `in_controller` lines were still unanswered.
    Rejected {
        idx: usize,
        code: u8,
        in_controller: usize,
    },
    /// `ALARM:code`.
    Alarm(u8),
    /// The controller reset by itself (banner in mid-stream).
    Reset,
    /// The link failed.
    Disconnected(String),
    /// An answer never came although the controller is idle.
    AckTimeout { idx: usize },
    /// The controller sends nothing at all.
    Unresponsive,
    /// The controller was not ready to stream (alarm, running, …).
    NotReady(String),
    /// The operator stopped the job.
    Stopped,
    /// The program could not be read on (its file failed or changed under the stream).
    Program(String),
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::Rejected {
                idx,
                code,
                in_controller,
            } => write!(
                f,
                "line {} rejected: error:{code} ({}); {in_controller} more line(s) were in the controller",
                idx + 1,
                error_text(*code)
            ),
            Fault::Alarm(c) => write!(f, "ALARM:{c} ({})", alarm_text(*c)),
            Fault::Reset => write!(f, "the controller reset itself in mid-stream"),
            Fault::Disconnected(m) => write!(f, "link lost: {m}"),
            Fault::AckTimeout { idx } => write!(
                f,
                "no answer to line {} although the controller is idle (lost byte or lost ok)",
                idx + 1
            ),
            Fault::Unresponsive => write!(f, "the controller stopped answering"),
            Fault::NotReady(m) => write!(f, "controller not ready: {m}"),
            Fault::Stopped => write!(f, "stopped by the operator"),
            Fault::Program(m) => write!(f, "the program could not be read on: {m}"),
        }
    }
}

/// How a stream ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Completed,
    Failed(Fault),
}

impl Outcome {
    /// The exit code `swarf send` ends with: 0 done, 1 the program could not be read on,
    /// 3 the controller rejected a line, raised an alarm or was not ready, 4 the link or the
    /// controller failed (lost answer, spontaneous reset, vanished port, silence), 5 stopped
    /// by the operator.
    pub fn exit_code(&self) -> i32 {
        match self {
            Outcome::Completed => 0,
            Outcome::Failed(Fault::Program(_)) => 1,
            Outcome::Failed(Fault::Rejected { .. } | Fault::Alarm(_) | Fault::NotReady(_)) => 3,
            Outcome::Failed(Fault::Stopped) => 5,
            Outcome::Failed(_) => 4,
        }
    }
}

/// What happened, for journals, progress bars and logs.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Program line `idx` written to the link.
    Sent {
        idx: usize,
    },
    Acked {
        idx: usize,
    },
    Rejected {
        idx: usize,
        code: u8,
    },
    /// The first `count` program lines are certainly executed.
    Executed {
        count: usize,
    },
    /// Program line `idx` is most likely the one running now (or the next to run): a
    /// guess from `Bf:` for showing progress, at or after the certain count and never
    /// what a journal may call done.
    Running {
        idx: usize,
    },
    Status(StatusReport),
    Message(String),
    Alarm(u8),
    Fault(Fault),
    /// Paused before line `idx`, which changes to `tool`: everything before it has run
    /// and the machine is at rest. Fit the tool, then send [`Command::Continue`].
    ToolChange {
        idx: usize,
        tool: u32,
    },
    /// The controller holds at rest although the operator did not ask for it: a program
    /// pause (`M0`) or a hold from the machine's own button. Cycle start
    /// ([`Command::Resume`]) goes on.
    Paused,
    Finished(Outcome),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Inflight {
    /// Program line `idx`: its bytes, whether it goes alone (send-and-wait) and its dwell.
    Line {
        idx: usize,
        len: usize,
        sync: bool,
        dwell_s: f64,
    },
    Control {
        len: usize,
    },
}

impl Inflight {
    fn len(&self) -> usize {
        match self {
            Inflight::Line { len, .. } | Inflight::Control { len } => *len,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Waiting for the first status report (sent `?` at the time given).
    Hello {
        since: f64,
    },
    /// `$I` / `$C` sent, waiting for its `ok`.
    Setup {
        step: u8,
    },
    Streaming,
    /// Every line answered; waiting for the machine to finish.
    Draining,
    /// Leaving check mode.
    ExitCheck,
    /// Holding, then resetting, after a fault or a stop.
    Stopping {
        fault: Fault,
        since: f64,
        reset_sent: Option<f64>,
    },
    /// Paused at a tool change before line `idx` (nothing in flight, machine at rest).
    ToolChange {
        idx: usize,
    },
    Done(Outcome),
}

/// Answered lines the streamer keeps after their answer, for a caller that looks back at
/// them ([`StreamCore::line`]: the `M0` a program pause stopped at).
pub const HISTORY_LINES: usize = 64;

/// What is known of the lines before one line: the source line of the last of them and
/// the original program's index after the last that has one — what the journal says when
/// that line is the first not certainly executed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Before {
    source_line: Option<usize>,
    origin_end: Option<usize>,
}

impl Before {
    /// What is known of the lines up to and including `l`, which `self` precedes.
    fn after(self, l: &ProgramLine) -> Before {
        Before {
            source_line: Some(l.source_line),
            origin_end: l.origin.map(|o| o + 1).or(self.origin_end),
        }
    }
}

/// A line in the streamer's window.
#[derive(Debug, Clone)]
struct Held {
    line: ProgramLine,
    before: Before,
}

/// A line that adds a planner block (surely or likely), remembered for counting back
/// over `Bf:` after the line itself has left the window.
#[derive(Debug, Clone, Copy)]
struct Mark {
    idx: usize,
    before: Before,
}

/// The streamer's logic, free of I/O. Times are seconds on any monotonic clock.
///
/// Lines come from a [`LineSource`] as they are needed and only a window of them is held:
/// the last [`HISTORY_LINES`] answered, those in flight and the next to send. Which of the
/// earlier lines add planner blocks is kept as two short lists of marks (surely and likely
/// adding lines, at most `planner_blocks + prepared_blocks` of each before the last answered
/// line), which is all that counting back over `Bf:` needs, so memory does not grow with the
/// program.
pub struct StreamCore {
    cfg: StreamConfig,
    source: Box<dyn LineSource>,
    /// Lines `base .. base + window.len()`.
    window: VecDeque<Held>,
    base: usize,
    /// The source has given its last line.
    exhausted: bool,
    /// What is known of the lines before the next to come from the source.
    before_next: Before,
    /// Classifies lines as they enter the window ([`Program::planner_blocks`]'s answers).
    classifier: BlockClassifier,
    /// Lines that surely add a block, ascending; none at or after a rejected line.
    certain_marks: VecDeque<Mark>,
    /// Lines that likely add a block, ascending; rejected lines removed.
    likely_marks: VecDeque<Mark>,
    /// What is known of the lines before the first not answered, and before the first not
    /// certainly executed.
    acked_before: Before,
    executed_before: Before,
    origin_start: usize,
    total: Option<usize>,
    max_window: usize,
    rx_buffer: usize,
    planner_blocks: usize,
    phase: Phase,
    next: usize,
    acked: usize,
    inflight: VecDeque<Inflight>,
    inflight_bytes: usize,
    urgent: Vec<u8>,
    pending_control: Vec<u8>,
    splitter: LineSplitter,
    status: StatusTracker,
    status_after_answer: bool,
    /// The operator asked for a hold (and has not resumed since).
    operator_hold: bool,
    /// [`Event::Paused`] was reported for the pause the machine is in.
    pause_reported: bool,
    last_poll: f64,
    last_answer: f64,
    last_rx: f64,
    executed: usize,
    /// The last [`Event::Running`] reported.
    running: usize,
    events: Vec<Event>,
    bytes_sent: u64,
    max_inflight_bytes: usize,
    started: Option<f64>,
    rejected: Vec<(usize, u8)>,
    /// The first rejected line and what is known of the lines before it.
    first_rejected: Option<(usize, Before)>,
    /// The source line of the line whose rejection stopped the stream.
    fault_line: Option<usize>,
    /// A tool-change line the stream waits at, and the one the operator released.
    tool_wait: Option<usize>,
    tool_released: Option<usize>,
}

impl StreamCore {
    /// A streamer for `program` (held in memory by the caller if it wants to show it).
    pub fn new(program: Program, cfg: StreamConfig) -> StreamCore {
        StreamCore::from_source(Box::new(ProgramSource::new(program)), cfg)
    }

    /// A streamer for the lines `source` gives, read as they are needed.
    pub fn from_source(source: Box<dyn LineSource>, cfg: StreamConfig) -> StreamCore {
        StreamCore {
            rx_buffer: cfg.rx_buffer,
            planner_blocks: cfg.planner_blocks,
            cfg,
            origin_start: source.origin_start(),
            total: source.len_hint(),
            source,
            window: VecDeque::new(),
            base: 0,
            exhausted: false,
            before_next: Before::default(),
            classifier: BlockClassifier::new(),
            certain_marks: VecDeque::new(),
            likely_marks: VecDeque::new(),
            acked_before: Before::default(),
            executed_before: Before::default(),
            max_window: 0,
            phase: Phase::Hello { since: f64::NAN },
            next: 0,
            acked: 0,
            inflight: VecDeque::new(),
            inflight_bytes: 0,
            urgent: Vec::new(),
            pending_control: Vec::new(),
            splitter: LineSplitter::default(),
            status: StatusTracker::default(),
            status_after_answer: false,
            operator_hold: false,
            pause_reported: false,
            last_poll: f64::NEG_INFINITY,
            last_answer: 0.0,
            last_rx: 0.0,
            executed: 0,
            running: 0,
            events: Vec::new(),
            bytes_sent: 0,
            max_inflight_bytes: 0,
            started: None,
            rejected: Vec::new(),
            first_rejected: None,
            fault_line: None,
            tool_wait: None,
            tool_released: None,
        }
    }

    /// Program line `idx`, while the streamer holds it: from [`HISTORY_LINES`] before the
    /// first unanswered line (and any line the events last taken name, but for
    /// [`Event::Running`]) to the next to send.
    pub fn line(&self, idx: usize) -> Option<&ProgramLine> {
        idx.checked_sub(self.base)
            .and_then(|i| self.window.get(i))
            .map(|h| &h.line)
    }
    /// Lines in the program, when the source knows (else those read so far, once it ended).
    pub fn total_lines(&self) -> Option<usize> {
        self.total
            .or_else(|| self.exhausted.then_some(self.base + self.window.len()))
    }
    /// Lines held now.
    pub fn window_len(&self) -> usize {
        self.window.len()
    }
    /// Most lines ever held at once (the bound memory depends on).
    pub fn max_window_len(&self) -> usize {
        self.max_window
    }
    /// Planner-block marks held now (surely and likely adding lines).
    pub fn marks_len(&self) -> usize {
        self.certain_marks.len() + self.likely_marks.len()
    }
    /// Lines answered so far (ok or error).
    pub fn acked(&self) -> usize {
        self.acked
    }
    /// Lines written so far.
    pub fn sent(&self) -> usize {
        self.next
    }
    /// The first `n` lines are certainly executed.
    pub fn executed(&self) -> usize {
        self.executed
    }
    /// The source line of the last line certainly executed, if any.
    pub fn last_executed_line(&self) -> Option<usize> {
        self.executed_before.source_line
    }
    /// Bytes written (program and control lines and real-time bytes).
    pub fn bytes_sent(&self) -> u64 {
        self.bytes_sent
    }
    /// Most bytes ever outstanding in the controller's RX buffer by our count.
    pub fn max_inflight_bytes(&self) -> usize {
        self.max_inflight_bytes
    }
    /// The RX buffer size streamed against.
    pub fn rx_buffer(&self) -> usize {
        self.rx_buffer
    }
    /// The latest status fields.
    pub fn status(&self) -> &StatusTracker {
        &self.status
    }
    /// Lines rejected (index, code) when not stopping on errors.
    pub fn rejected(&self) -> &[(usize, u8)] {
        &self.rejected
    }
    /// The outcome once finished.
    pub fn outcome(&self) -> Option<&Outcome> {
        match &self.phase {
            Phase::Done(o) => Some(o),
            _ => None,
        }
    }
    /// Takes the events since the last call. The lines they name stay readable through
    /// [`StreamCore::line`] until the next call.
    pub fn take_events(&mut self) -> Vec<Event> {
        let events = std::mem::take(&mut self.events);
        let named = events
            .iter()
            .filter_map(|e| match e {
                Event::Sent { idx }
                | Event::Acked { idx }
                | Event::Rejected { idx, .. }
                | Event::ToolChange { idx, .. } => Some(*idx),
                _ => None,
            })
            .min();
        let keep = self
            .acked
            .saturating_sub(HISTORY_LINES)
            .min(named.unwrap_or(usize::MAX));
        while self.base < keep && !self.window.is_empty() {
            self.window.pop_front();
            self.base += 1;
        }
        self.prune_marks();
        events
    }
    /// Lines the program's journal numbering calls certainly executed (the original
    /// program's index of the first line not certainly executed).
    pub fn executed_origin(&self) -> usize {
        self.executed_before.origin_end.unwrap_or(self.origin_start)
    }

    /// Makes line `idx` (at most the next line to come) held, reading it from the source;
    /// false when the program has no such line. A source that fails stops the stream.
    fn fetch(&mut self, now: f64, idx: usize) -> bool {
        while self.base + self.window.len() <= idx {
            if self.exhausted {
                return false;
            }
            match self.source.next_line() {
                Ok(Some(line)) => {
                    let i = self.base + self.window.len();
                    let before = self.before_next;
                    self.before_next = before.after(&line);
                    let blocks = self.classifier.classify(&line.text);
                    if blocks.likely {
                        self.likely_marks.push_back(Mark { idx: i, before });
                    }
                    if blocks.certain && self.first_rejected.is_none() {
                        self.certain_marks.push_back(Mark { idx: i, before });
                    }
                    self.window.push_back(Held { line, before });
                    self.max_window = self.max_window.max(self.window.len());
                }
                Ok(None) => {
                    self.exhausted = true;
                    self.total = Some(self.base + self.window.len());
                }
                Err(e) => {
                    self.exhausted = true;
                    if !matches!(self.phase, Phase::Done(_) | Phase::Stopping { .. }) {
                        self.begin_stop(now, Fault::Program(e.to_string()));
                    }
                    return false;
                }
            }
        }
        true
    }

    fn held(&self, idx: usize) -> &Held {
        &self.window[idx - self.base]
    }

    /// An operator command.
    pub fn command(&mut self, now: f64, cmd: Command) {
        match cmd {
            Command::Hold => {
                self.operator_hold = true;
                self.urgent.push(realtime::FEED_HOLD);
            }
            Command::Resume => {
                self.operator_hold = false;
                self.urgent.push(realtime::CYCLE_START);
            }
            Command::Realtime(b) => self.urgent.push(b),
            Command::Continue => {
                if let Phase::ToolChange { idx } = self.phase {
                    let held = &mut self.window[idx - self.base];
                    held.line.text = held.line.without_tool_change();
                    self.tool_released = Some(idx);
                    self.tool_wait = None;
                    self.status_after_answer = false;
                    self.last_answer = now;
                    self.last_rx = now;
                    self.last_poll = now;
                    self.phase = Phase::Streaming;
                }
            }
            Command::Stop => {
                if !matches!(self.phase, Phase::Done(_) | Phase::Stopping { .. }) {
                    self.begin_stop(now, Fault::Stopped);
                }
            }
        }
    }

    /// The link failed: nothing more can be sent or learned.
    pub fn link_lost(&mut self, message: &str) {
        if !matches!(self.phase, Phase::Done(_)) {
            let f = Fault::Disconnected(message.to_string());
            self.events.push(Event::Fault(f.clone()));
            self.finish(Outcome::Failed(f));
        }
    }

    fn finish(&mut self, o: Outcome) {
        self.events.push(Event::Finished(o.clone()));
        self.phase = Phase::Done(o);
    }

    fn begin_stop(&mut self, now: f64, fault: Fault) {
        if fault != Fault::Stopped {
            self.events.push(Event::Fault(fault.clone()));
        }
        self.urgent.push(realtime::FEED_HOLD);
        self.urgent.push(realtime::STATUS);
        self.status_after_answer = false;
        self.phase = Phase::Stopping {
            fault,
            since: now,
            reset_sent: None,
        };
    }

    /// Bytes that arrived from the controller.
    pub fn receive(&mut self, now: f64, bytes: &[u8]) {
        if !bytes.is_empty() {
            self.last_rx = now;
        }
        for line in self.splitter.push(bytes) {
            self.handle(now, Response::parse(&line));
        }
    }

    /// One line from the controller, already split and parsed (for a caller that reads
    /// the link itself, as the machine session does).
    pub fn receive_response(&mut self, now: f64, r: Response) {
        self.last_rx = now;
        self.handle(now, r);
    }

    /// True while paused at a tool change.
    pub fn at_tool_change(&self) -> Option<usize> {
        match self.phase {
            Phase::ToolChange { idx } => Some(idx),
            _ => None,
        }
    }

    fn handle(&mut self, now: f64, r: Response) {
        if matches!(self.phase, Phase::Done(_)) {
            return;
        }
        match r {
            Response::Ok => self.answer(now, None),
            Response::Error(code) => self.answer(now, Some(code)),
            Response::Status(s) => self.on_status(now, s),
            Response::Alarm(code) => {
                self.events.push(Event::Alarm(code));
                match self.phase {
                    Phase::Stopping { .. } => {}
                    _ => {
                        let f = Fault::Alarm(code);
                        self.events.push(Event::Fault(f.clone()));
                        // Grbl has stopped and flushed. Alarms 3 and 6 come from a reset,
                        // whose banner follows; after the others (a hard or soft limit
                        // blocks everything until reset) the streamer resets it itself.
                        if !matches!(code, 3 | 6) {
                            self.urgent.push(realtime::RESET);
                        }
                        self.inflight.clear();
                        self.inflight_bytes = 0;
                        self.phase = Phase::Stopping {
                            fault: f,
                            since: now,
                            reset_sent: Some(now),
                        };
                    }
                }
            }
            Response::Banner(_) => match self.phase.clone() {
                Phase::Hello { .. } => self.urgent.push(realtime::STATUS),
                Phase::Stopping {
                    fault,
                    reset_sent: Some(_),
                    ..
                } => self.finish(Outcome::Failed(fault)),
                Phase::ExitCheck => self.finish(Outcome::Completed),
                _ => {
                    self.inflight.clear();
                    self.inflight_bytes = 0;
                    self.events.push(Event::Fault(Fault::Reset));
                    self.finish(Outcome::Failed(Fault::Reset));
                }
            },
            Response::Options(o) => {
                if o.rx_buffer > 0 {
                    self.rx_buffer = o.rx_buffer;
                }
                if o.planner_blocks > 0 {
                    self.planner_blocks = o.planner_blocks;
                }
            }
            Response::Message(m) => self.events.push(Event::Message(m)),
            _ => {}
        }
    }

    fn answer(&mut self, now: f64, error: Option<u8>) {
        self.last_answer = now;
        self.status_after_answer = false;
        let Some(front) = self.inflight.pop_front() else {
            return; // an answer to nothing we sent (a late ok after a reset)
        };
        self.inflight_bytes -= front.len();
        match front {
            Inflight::Control { .. } => match (&self.phase, error) {
                (Phase::Setup { step }, None) => {
                    let step = *step;
                    self.setup_step(now, step + 1)
                }
                (Phase::Setup { .. }, Some(code)) => {
                    let f = Fault::NotReady(format!(
                        "setup command rejected: error:{code} ({})",
                        error_text(code)
                    ));
                    self.events.push(Event::Fault(f.clone()));
                    self.finish(Outcome::Failed(f));
                }
                _ => {}
            },
            Inflight::Line { idx, .. } => {
                self.acked = idx + 1;
                let held = self.held(idx);
                let (before, source_line) = (held.before, held.line.source_line);
                self.acked_before = before.after(&held.line);
                match error {
                    None => self.events.push(Event::Acked { idx }),
                    Some(code) => {
                        self.events.push(Event::Rejected { idx, code });
                        self.rejected.push((idx, code));
                        // A rejected line adds nothing, and from it on the program's own
                        // idea of where each move starts no longer holds.
                        self.likely_marks.retain(|m| m.idx != idx);
                        if self.first_rejected.is_none() {
                            self.first_rejected = Some((idx, before));
                            while self.certain_marks.back().is_some_and(|m| m.idx >= idx) {
                                self.certain_marks.pop_back();
                            }
                        }
                        if self.cfg.stop_on_error && !matches!(self.phase, Phase::Stopping { .. }) {
                            self.fault_line = Some(source_line);
                            let in_controller = self.inflight.len();
                            self.begin_stop(
                                now,
                                Fault::Rejected {
                                    idx,
                                    code,
                                    in_controller,
                                },
                            );
                        }
                    }
                }
                if matches!(self.phase, Phase::Streaming) && self.acked == self.next {
                    // Every line sent is answered: done once the source has no more (a
                    // source that fails has begun a stop instead).
                    let more = self.fetch(now, self.next);
                    if !more && matches!(self.phase, Phase::Streaming) {
                        self.phase = Phase::Draining;
                        self.urgent.push(realtime::STATUS);
                    }
                }
            }
        }
    }

    /// Counting back from the last answered line over `marks` (the lines that add a
    /// block, ascending), the index before which `blocks` of them lie and what is known of
    /// the lines before it; `floor` (with `at_floor`) when fewer lie between it and the
    /// last answered line.
    fn before_blocks(
        &self,
        marks: &VecDeque<Mark>,
        blocks: usize,
        floor: usize,
        at_floor: Before,
    ) -> (usize, Before) {
        if blocks == 0 {
            return (self.acked.max(floor), self.acked_before);
        }
        let mut k = blocks;
        for m in marks.iter().rev().skip_while(|m| m.idx >= self.acked) {
            if m.idx < floor {
                break;
            }
            k -= 1;
            if k == 0 {
                return (m.idx, m.before);
            }
        }
        (floor, at_floor)
    }

    /// Drops the marks no count back can reach: those before the certain count, and all
    /// but the last `planner_blocks + prepared_blocks` before the last answered line.
    fn prune_marks(&mut self) {
        let keep = self.planner_blocks + self.cfg.prepared_blocks;
        let (acked, executed) = (self.acked, self.executed);
        for marks in [&mut self.certain_marks, &mut self.likely_marks] {
            let answered = marks.iter().take_while(|m| m.idx < acked).count();
            let drop = answered.saturating_sub(keep);
            let below = marks.iter().take_while(|m| m.idx < executed).count();
            marks.drain(..drop.max(below));
        }
    }

    fn on_status(&mut self, now: f64, s: StatusReport) {
        self.status.update(&s);
        self.status_after_answer = true;
        let state = s.state.unwrap_or(MachineState::Idle);
        let planner_empty = match s.buffer {
            Some((free, _)) => free >= self.planner_blocks,
            None => true,
        };
        // Which lines are certainly done.
        let idle = matches!(state, MachineState::Idle | MachineState::Check);
        // Motion has stopped in these states, so every block still running is in `Bf:`.
        let stopped = matches!(
            state,
            MachineState::Idle
                | MachineState::Check
                | MachineState::Hold(0)
                | MachineState::Door(0 | 1)
                | MachineState::Alarm
                | MachineState::Sleep
                | MachineState::Tool
        );
        let counted = if idle && planner_empty {
            0
        } else {
            match s.buffer {
                Some((free, _)) => self.planner_blocks.saturating_sub(free),
                None => self.planner_blocks,
            }
        };
        let in_planner = if stopped {
            counted
        } else {
            counted + self.cfg.prepared_blocks
        };
        // A rejected line left the controller's position where it was, so from it on the
        // program's own idea of where each move starts (which says which lines surely add
        // a block) no longer holds: no line from it on is a certain mark. Counting below
        // the certain count would change nothing, so it is the floor.
        let (mut certain, mut before) = self.before_blocks(
            &self.certain_marks,
            in_planner,
            self.executed,
            self.executed_before,
        );
        // A rejected line did nothing: a resume must start at it, not after it.
        if let Some((first, at_first)) = self.first_rejected {
            if self.cfg.stop_on_error && first < certain {
                (certain, before) = (first, at_first);
            }
        }
        // Once a reset is on its way, or after an alarm, the planner is flushed, not
        // emptied by running: an empty buffer then says nothing about what ran.
        let flushed = state == MachineState::Alarm
            || matches!(
                self.phase,
                Phase::Stopping {
                    reset_sent: Some(_),
                    ..
                }
            );
        if certain > self.executed && !flushed {
            self.executed = certain;
            self.executed_before = before;
            self.events.push(Event::Executed { count: certain });
        }
        // The line running now, as best guessed: the first the planner is likely to hold
        // (the block that runs stays in `Bf:` until its last segments are prepared).
        let (running, _) = self.before_blocks(
            &self.likely_marks,
            counted,
            self.executed,
            Before::default(),
        );
        if running != self.running && !flushed {
            self.running = running;
            self.events.push(Event::Running { idx: running });
        }
        self.events.push(Event::Status(s));
        let paused = state == MachineState::Hold(0)
            && !self.operator_hold
            && matches!(self.phase, Phase::Streaming | Phase::Draining);
        if paused && !self.pause_reported {
            self.events.push(Event::Paused);
        }
        self.pause_reported = paused;
        match self.phase.clone() {
            Phase::Hello { .. } => match state {
                MachineState::Idle | MachineState::Check => self.setup_step(now, 0),
                other => {
                    let f = Fault::NotReady(format!(
                        "the controller is in state {other}; {}",
                        if other == MachineState::Alarm {
                            "home it ($H) or unlock it ($X) first"
                        } else {
                            "wait until it is idle"
                        }
                    ));
                    self.events.push(Event::Fault(f.clone()));
                    self.finish(Outcome::Failed(f));
                }
            },
            Phase::Streaming
                if self.tool_wait.is_some()
                    && idle
                    && planner_empty
                    && self.inflight.is_empty() =>
            {
                let idx = self.tool_wait.expect("checked");
                let tool = self.held(idx).line.tool_change.unwrap_or(0);
                self.phase = Phase::ToolChange { idx };
                self.events.push(Event::ToolChange { idx, tool });
            }
            Phase::Draining if idle && planner_empty && self.inflight.is_empty() => {
                if self.cfg.check_mode {
                    self.send_control("$C");
                    self.phase = Phase::ExitCheck;
                } else {
                    self.finish(Outcome::Completed);
                }
            }
            Phase::Stopping {
                fault,
                since,
                reset_sent: None,
            } => {
                let stopped = matches!(
                    state,
                    MachineState::Hold(0)
                        | MachineState::Idle
                        | MachineState::Alarm
                        | MachineState::Check
                        | MachineState::Door(0)
                );
                if stopped {
                    if self.cfg.reset_after_fault {
                        self.urgent.push(realtime::RESET);
                        self.inflight.clear();
                        self.inflight_bytes = 0;
                        self.phase = Phase::Stopping {
                            fault,
                            since,
                            reset_sent: Some(now),
                        };
                    } else {
                        self.finish(Outcome::Failed(fault));
                    }
                }
            }
            _ => {}
        }
    }

    fn setup_step(&mut self, now: f64, step: u8) {
        let in_check = self.status.last.state == Some(MachineState::Check);
        let (cmd, next) = match step {
            0 if self.cfg.query_options => ("$I", 0),
            0 | 1 if self.cfg.check_mode && !in_check => ("$C", 1),
            _ => {
                let empty = !self.fetch(now, 0);
                if matches!(self.phase, Phase::Stopping { .. }) {
                    return; // the source failed
                }
                self.phase = if empty {
                    Phase::Draining
                } else {
                    Phase::Streaming
                };
                return;
            }
        };
        self.send_control(cmd);
        self.phase = Phase::Setup { step: next };
    }

    fn send_control(&mut self, cmd: &str) {
        let len = cmd.len() + 1;
        self.inflight.push_back(Inflight::Control { len });
        self.inflight_bytes += len;
        self.pending_control.extend_from_slice(cmd.as_bytes());
        self.pending_control.push(b'\n');
    }

    /// The bytes to write now: real-time bytes first, then whatever lines fit.
    pub fn poll(&mut self, now: f64) -> Vec<u8> {
        if self.started.is_none() {
            // The clock may be anyone's (a session's runs from its own start).
            self.started = Some(now);
            self.last_answer = now;
            self.last_rx = now;
        }
        let mut out = std::mem::take(&mut self.urgent);
        out.append(&mut self.pending_control);
        match self.phase.clone() {
            Phase::Hello { since } => {
                if since.is_nan() {
                    self.phase = Phase::Hello { since: now };
                    self.last_rx = now;
                    out.push(realtime::STATUS);
                    self.last_poll = now;
                } else if now - since > self.cfg.handshake_timeout {
                    let f = Fault::Unresponsive;
                    self.events.push(Event::Fault(f.clone()));
                    self.finish(Outcome::Failed(f));
                } else if now - self.last_poll > 0.25 {
                    out.push(realtime::STATUS);
                    self.last_poll = now;
                }
            }
            Phase::Streaming => {
                self.fill(now, &mut out);
                self.watchdog(now);
                self.poll_status(now, &mut out, self.cfg.status_interval);
            }
            Phase::Draining | Phase::Setup { .. } | Phase::ExitCheck => {
                self.watchdog(now);
                self.poll_status(now, &mut out, self.cfg.status_interval);
            }
            Phase::Stopping {
                fault,
                since,
                reset_sent,
            } => {
                let waited = now - reset_sent.unwrap_or(since);
                if waited > self.cfg.stop_timeout {
                    if reset_sent.is_none() && self.cfg.reset_after_fault {
                        out.push(realtime::RESET);
                        self.phase = Phase::Stopping {
                            fault,
                            since,
                            reset_sent: Some(now),
                        };
                    } else {
                        self.finish(Outcome::Failed(fault));
                    }
                } else if reset_sent.is_none() {
                    self.poll_status(now, &mut out, 0.05);
                }
            }
            Phase::ToolChange { .. } | Phase::Done(_) => {}
        }
        self.bytes_sent += out.len() as u64;
        out
    }

    fn poll_status(&mut self, now: f64, out: &mut Vec<u8>, interval: f64) {
        if now - self.last_poll >= interval {
            out.push(realtime::STATUS);
            self.last_poll = now;
        }
    }

    fn fill(&mut self, now: f64, out: &mut Vec<u8>) {
        while self.fetch(now, self.next) {
            let line = &self.held(self.next).line;
            if self.cfg.pause_at_tool_change
                && line.tool_change.is_some()
                && self.tool_released != Some(self.next)
            {
                if self.tool_wait != Some(self.next) {
                    self.tool_wait = Some(self.next);
                    self.status_after_answer = false;
                }
                break;
            }
            let len = line.text.len() + 1;
            let alone = self.cfg.send_and_wait || needs_sync(&line.text);
            let blocked_by_sync = self.inflight.iter().any(|i| match i {
                Inflight::Line { sync, .. } => *sync,
                Inflight::Control { .. } => true,
            });
            let fits = if alone {
                self.inflight.is_empty()
            } else {
                !blocked_by_sync
                    && (self.inflight_bytes + len <= self.rx_buffer || self.inflight.is_empty())
            };
            if !fits {
                break;
            }
            out.extend_from_slice(line.text.as_bytes());
            out.push(b'\n');
            self.inflight.push_back(Inflight::Line {
                idx: self.next,
                len,
                sync: alone,
                dwell_s: line.dwell_s,
            });
            self.inflight_bytes += len;
            self.max_inflight_bytes = self.max_inflight_bytes.max(self.inflight_bytes);
            self.events.push(Event::Sent { idx: self.next });
            self.next += 1;
        }
    }

    fn watchdog(&mut self, now: f64) {
        let Some(&front) = self.inflight.front() else {
            return;
        };
        let dwell: f64 = self
            .inflight
            .iter()
            .filter_map(|i| match i {
                Inflight::Line { dwell_s, .. } => Some(*dwell_s),
                _ => None,
            })
            .sum();
        let limit = self.cfg.ack_timeout + dwell;
        if now - self.last_rx > limit.max(4.0 * self.cfg.status_interval) {
            self.begin_stop(now, Fault::Unresponsive);
            return;
        }
        let s = &self.status.last;
        let idle = matches!(
            s.state,
            Some(MachineState::Idle) | Some(MachineState::Check)
        );
        let planner_empty = s
            .buffer
            .map(|(free, _)| free >= self.planner_blocks)
            .unwrap_or(true);
        if self.status_after_answer && idle && planner_empty && now - self.last_answer > limit {
            let idx = match front {
                Inflight::Line { idx, .. } => idx,
                Inflight::Control { .. } => self.next,
            };
            self.begin_stop(now, Fault::AckTimeout { idx });
        }
    }
}

/// The end of a stream: what was done, and where it stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub outcome: Outcome,
    /// Lines in the program (those read so far if the source never ended).
    pub lines: usize,
    pub sent: usize,
    pub acked: usize,
    /// The first `executed` lines certainly ran (index of the first line to resume from).
    pub executed: usize,
    /// The same in the original program's numbering (for the journal and `--resume`).
    pub executed_origin: usize,
    pub bytes_sent: u64,
    pub elapsed: Duration,
    pub rx_buffer: usize,
    pub max_inflight_bytes: usize,
    pub rejected: Vec<(usize, u8)>,
    /// The source-file line of the last line certainly executed, if any.
    pub last_executed_line: Option<usize>,
    /// The source-file line of the rejected line that stopped the stream, if one did.
    pub fault_line: Option<usize>,
    /// Most program lines the streamer held at once.
    pub max_window: usize,
}

/// Drives `core` on `link` in real time until it finishes or `limit` passes (then it stops
/// the job as an operator would). `commands` is polled between reads; `on_event` sees
/// every event (write the journal there).
pub fn run(
    link: &mut dyn Link,
    core: &mut StreamCore,
    commands: Option<&std::sync::mpsc::Receiver<Command>>,
    on_event: &mut dyn FnMut(&StreamCore, &Event) -> Result<()>,
    limit: Duration,
) -> Result<Summary> {
    let start = Instant::now();
    let mut buf = [0u8; 512];
    let mut overtime = false;
    let hard_limit = limit + Duration::from_secs_f64(core.cfg.stop_timeout * 2.0 + 1.0);
    loop {
        let now = start.elapsed().as_secs_f64();
        if let Some(rx) = commands {
            while let Ok(c) = rx.try_recv() {
                core.command(now, c);
            }
        }
        if !overtime && start.elapsed() > limit {
            overtime = true;
            core.command(now, Command::Stop);
        }
        if start.elapsed() > hard_limit {
            core.link_lost("the stream exceeded its time limit and did not stop");
        }
        let out = core.poll(now);
        if !out.is_empty() {
            if let Err(e) = link.write_all(&out) {
                core.link_lost(&e.message);
            }
        }
        for ev in core.take_events() {
            on_event(core, &ev)?;
        }
        if core.outcome().is_some() {
            break;
        }
        match link.read(&mut buf, Duration::from_millis(1)) {
            Ok(n) => core.receive(start.elapsed().as_secs_f64(), &buf[..n]),
            Err(e) => core.link_lost(&e.message),
        }
        for ev in core.take_events() {
            on_event(core, &ev)?;
        }
    }
    Ok(summary(core, start.elapsed()))
}

/// The summary of a finished (or abandoned) core.
pub fn summary(core: &StreamCore, elapsed: Duration) -> Summary {
    Summary {
        outcome: core
            .outcome()
            .cloned()
            .unwrap_or(Outcome::Failed(Fault::Stopped)),
        lines: core.total_lines().unwrap_or(core.base + core.window.len()),
        sent: core.next,
        acked: core.acked,
        executed: core.executed,
        executed_origin: core.executed_origin(),
        bytes_sent: core.bytes_sent,
        elapsed,
        rx_buffer: core.rx_buffer,
        max_inflight_bytes: core.max_inflight_bytes,
        rejected: core.rejected.clone(),
        last_executed_line: core.last_executed_line(),
        fault_line: core.fault_line,
        max_window: core.max_window,
    }
}

/// The error a failed summary stands for (kind Device; Cancelled for an operator stop).
pub fn outcome_error(s: &Summary) -> Option<Error> {
    match &s.outcome {
        Outcome::Completed => None,
        Outcome::Failed(f) => {
            let kind = if *f == Fault::Stopped {
                ErrorKind::Cancelled
            } else {
                ErrorKind::Device
            };
            let mut e = Error::new(kind, f.to_string());
            if let Some(l) = s.fault_line {
                e = e.at_line(l);
            }
            let last = s
                .last_executed_line
                .map(|l| format!("line {l}"))
                .unwrap_or_else(|| "none".into());
            Some(e.hint(format!(
                "last line certainly executed: {last}; resume with `swarf send --resume JOURNAL`"
            )))
        }
    }
}
