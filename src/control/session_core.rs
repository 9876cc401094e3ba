//! The machine session's logic with no I/O and no clock of its own: one owner of the link
//! to a controller. Feed it the bytes that arrived and the time; take the bytes to write
//! and the events. [`crate::control::session::Session`] drives it on a real link.
//!
//! - Every line from the controller is split once and folded into [`LiveState`].
//! - Real-time bytes (hold, resume, reset, overrides, jog cancel) go out first, at once.
//! - One activity at a time: a [`Procedure`] (a command, homing, a jog, a probe cycle —
//!   lines sent one after the other, each waiting for its answer) or a program stream (the
//!   one [`StreamCore`], character counting). Requests made while busy wait their turn.
//! - Status is polled while nothing else polls (the streamer polls during a stream).
//! - A critical alarm (hard or soft limit: Grbl then takes nothing but a reset) is answered
//!   with a soft reset, so the controller comes back in the alarm state and says why.

use crate::control::live::LiveState;
use crate::control::procedure::{Procedure, Reply, Seen, Step};
use crate::control::program::Program;
use crate::control::protocol::{realtime, LineSplitter, MachineState, Response};
use crate::control::streamer::{self, Command, Event, StreamConfig, StreamCore, Summary};
use crate::error::{Error, Result};
use std::collections::VecDeque;

/// Identifies a request in the events that answer it.
pub type RequestId = u64;

/// Timing of the session (seconds).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    /// Status polling interval when no stream runs (5 Hz by default).
    pub status_interval: f64,
    /// Polling interval while waiting for the machine to come to rest.
    pub settle_interval: f64,
    /// How long the controller may stay silent while polled before the link is declared dead.
    pub silence_timeout: f64,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            status_interval: 0.2,
            settle_interval: 0.05,
            silence_timeout: 3.0,
        }
    }
}

/// What the operator (or a script) asks of the session.
pub enum Request {
    /// A real-time byte, sent at once.
    Realtime(u8),
    /// Run a procedure.
    Run(Box<dyn Procedure>),
    /// Stream a program with the one streamer.
    Stream {
        program: Program,
        config: StreamConfig,
    },
    /// A command for the running stream (hold, resume, stop, continue after a tool change).
    StreamCommand(Command),
    /// While a stream is paused at a tool change: run a procedure (a tool-length probe)
    /// and continue the stream if it succeeds (see [`SessionCore::run_then_continue`]).
    RunThenContinue(Box<dyn Procedure>),
}

impl std::fmt::Debug for Request {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Request::Realtime(b) => write!(f, "Realtime(0x{b:02x})"),
            Request::Run(p) => write!(f, "Run({})", p.name()),
            Request::RunThenContinue(p) => write!(f, "RunThenContinue({})", p.name()),
            Request::Stream { program, .. } => write!(f, "Stream({} lines)", program.len()),
            Request::StreamCommand(c) => write!(f, "StreamCommand({c:?})"),
        }
    }
}

/// What happened.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionEvent {
    /// A line went out (not real-time bytes, not status polls).
    Sent(String),
    /// A line came in (status reports included).
    Received(Response),
    /// The live state changed with a status report.
    Status,
    /// `ALARM:N`.
    Alarm(u8),
    /// The controller reset (banner).
    Reset,
    /// A procedure finished.
    Done { id: RequestId, reply: Reply },
    /// A procedure (or a request) failed.
    Failed { id: RequestId, error: Error },
    /// An event of the running stream.
    Stream { id: RequestId, event: Event },
    /// A stream ended.
    StreamDone { id: RequestId, summary: Summary },
    /// The link is dead (nothing heard while polled).
    Silent,
}

enum Wait {
    /// Nothing sent yet.
    Ready,
    Answer {
        line: String,
        since: f64,
        responses: Vec<Response>,
    },
    Idle {
        since: f64,
        timeout: f64,
        fresh: bool,
    },
}

enum Activity {
    Proc {
        id: RequestId,
        proc: Box<dyn Procedure>,
        wait: Wait,
    },
    Stream {
        id: RequestId,
        core: Box<StreamCore>,
        started: f64,
    },
}

/// The session's logic.
pub struct SessionCore {
    cfg: SessionConfig,
    live: LiveState,
    splitter: LineSplitter,
    urgent: Vec<u8>,
    out: Vec<u8>,
    queue: VecDeque<(RequestId, Request)>,
    activity: Option<Activity>,
    events: Vec<SessionEvent>,
    next_id: RequestId,
    last_poll: f64,
    last_rx: f64,
    polls_unanswered: u32,
    now: f64,
    silent_reported: bool,
    /// A stream paused at a tool change while procedures run (a tool-length probe).
    parked: Option<Activity>,
    /// Continue the parked stream once the procedures queued during its pause succeed.
    continue_after: bool,
}

impl SessionCore {
    /// A session with `cfg`.
    pub fn new(cfg: SessionConfig) -> SessionCore {
        SessionCore {
            cfg,
            live: LiveState::default(),
            splitter: LineSplitter::default(),
            urgent: Vec::new(),
            out: Vec::new(),
            queue: VecDeque::new(),
            activity: None,
            events: Vec::new(),
            next_id: 1,
            last_poll: f64::NEG_INFINITY,
            last_rx: 0.0,
            polls_unanswered: 0,
            now: 0.0,
            silent_reported: false,
            parked: None,
            continue_after: false,
        }
    }

    /// What is known about the controller.
    pub fn live(&self) -> &LiveState {
        &self.live
    }
    /// True while a procedure or a stream runs (or waits in the queue).
    pub fn busy(&self) -> bool {
        self.activity.is_some() || !self.queue.is_empty()
    }
    /// True while a stream runs (or is paused at a tool change while a procedure runs).
    pub fn streaming(&self) -> bool {
        matches!(self.activity, Some(Activity::Stream { .. })) || self.parked.is_some()
    }

    /// While a stream is paused at a tool change: run `proc` (a tool-length probe, a jog)
    /// and, if it succeeds, continue the stream. Returns the procedure's request id.
    pub fn run_then_continue(&mut self, now: f64, proc: Box<dyn Procedure>) -> RequestId {
        self.request(now, Request::RunThenContinue(proc))
    }
    /// The running stream, if any.
    pub fn stream(&self) -> Option<&StreamCore> {
        match &self.activity {
            Some(Activity::Stream { core, .. }) => Some(core),
            _ => None,
        }
    }
    /// Takes the events since the last call.
    pub fn take_events(&mut self) -> Vec<SessionEvent> {
        std::mem::take(&mut self.events)
    }

    /// Queues a request; real-time bytes and stream commands act at once.
    pub fn request(&mut self, now: f64, r: Request) -> RequestId {
        self.now = now;
        let id = self.next_id;
        self.next_id += 1;
        match r {
            Request::Realtime(b) => {
                self.urgent.push(b);
            }
            Request::StreamCommand(c) => match &mut self.activity {
                Some(Activity::Stream { core, .. }) => core.command(now, c),
                _ => {
                    // Hold and resume mean the same without a stream.
                    match c {
                        Command::Hold => self.urgent.push(realtime::FEED_HOLD),
                        Command::Resume => self.urgent.push(realtime::CYCLE_START),
                        Command::Realtime(b) => self.urgent.push(b),
                        Command::Stop | Command::Continue => {
                            self.events.push(SessionEvent::Failed {
                                id,
                                error: Error::invalid("no program is streaming"),
                            })
                        }
                    }
                }
            },
            Request::RunThenContinue(proc) => {
                if self.streaming() {
                    self.continue_after = true;
                    self.queue.push_back((id, Request::Run(proc)));
                } else {
                    // Without a stream it would continue some later one unasked.
                    self.events.push(SessionEvent::Failed {
                        id,
                        error: Error::invalid("no program is waiting at a tool change")
                            .context(proc.name()),
                    });
                }
            }
            other => self.queue.push_back((id, other)),
        }
        id
    }

    /// Bytes that arrived at time `now`.
    pub fn receive(&mut self, now: f64, bytes: &[u8]) {
        self.now = now;
        if bytes.is_empty() {
            return;
        }
        self.last_rx = now;
        for line in self.splitter.push(bytes) {
            let r = Response::parse(&line);
            self.on_response(now, r);
        }
    }

    fn on_response(&mut self, now: f64, r: Response) {
        self.live.observe(&r);
        self.polls_unanswered = 0;
        self.silent_reported = false;
        match &r {
            Response::Status(_) => self.events.push(SessionEvent::Status),
            Response::Alarm(c) => {
                self.events.push(SessionEvent::Alarm(*c));
                if matches!(c, 1 | 2) {
                    // Grbl blocks on a hard or soft limit until reset ("Reset to continue").
                    self.urgent.push(realtime::RESET);
                }
            }
            Response::Banner(_) => self.events.push(SessionEvent::Reset),
            _ => {}
        }
        self.events.push(SessionEvent::Received(r.clone()));
        match &mut self.activity {
            Some(Activity::Stream { core, .. }) => {
                core.receive_response(now, r);
                self.pump_stream();
            }
            Some(Activity::Proc { .. }) => self.proc_response(now, r),
            None => {}
        }
    }

    fn proc_response(&mut self, now: f64, r: Response) {
        let Some(Activity::Proc { wait, .. }) = &mut self.activity else {
            return;
        };
        match wait {
            Wait::Answer {
                responses, line, ..
            } => match r {
                Response::Ok => {
                    let responses = std::mem::take(responses);
                    self.advance_proc(
                        now,
                        Seen::Answer {
                            responses,
                            error: None,
                        },
                    );
                }
                Response::Error(c) => {
                    let responses = std::mem::take(responses);
                    self.advance_proc(
                        now,
                        Seen::Answer {
                            responses,
                            error: Some(c),
                        },
                    );
                }
                // A limit alarm blocks Grbl until reset: no answer will come.
                Response::Alarm(c @ (1 | 2)) => {
                    let line = line.clone();
                    self.fail_proc(crate::control::procedure::alarm_error(&line, c))
                }
                Response::Banner(_) => {
                    self.fail_proc(Error::device("the controller reset while the command ran"))
                }
                Response::Status(_) => {}
                other => responses.push(other),
            },
            Wait::Idle { fresh, .. } => match r {
                Response::Status(s) => {
                    *fresh = true;
                    let planner_empty = s.buffer.is_none_or(|(free, _)| {
                        free >= self
                            .live
                            .options
                            .as_ref()
                            .map(|o| o.planner_blocks)
                            .unwrap_or(15)
                    });
                    match s.state {
                        Some(MachineState::Idle | MachineState::Check) if planner_empty => {
                            self.advance_proc(now, Seen::Idle)
                        }
                        Some(MachineState::Alarm) => {
                            let msg = self
                                .live
                                .alarm_advice()
                                .unwrap_or_else(|| "the controller is in alarm".into());
                            self.fail_proc(Error::device(msg))
                        }
                        _ => {}
                    }
                }
                Response::Alarm(c) => {
                    self.fail_proc(crate::control::procedure::alarm_error("motion", c))
                }
                Response::Banner(_) => {
                    self.fail_proc(Error::device("the controller reset while moving"))
                }
                _ => {}
            },
            Wait::Ready => {}
        }
    }

    fn fail_proc(&mut self, error: Error) {
        if let Some(Activity::Proc { id, proc, .. }) = self.activity.take() {
            let error = error.context(proc.name());
            self.events.push(SessionEvent::Failed { id, error });
            // A failed procedure during a tool-change pause leaves the stream paused.
            self.continue_after = false;
        }
    }

    fn advance_proc(&mut self, now: f64, seen: Seen) {
        let Some(Activity::Proc { id, mut proc, .. }) = self.activity.take() else {
            return;
        };
        let step = proc.step(&self.live, seen);
        match step {
            Step::Send(line) => {
                self.out.extend_from_slice(line.as_bytes());
                self.out.push(b'\n');
                self.events.push(SessionEvent::Sent(line.clone()));
                self.activity = Some(Activity::Proc {
                    id,
                    proc,
                    wait: Wait::Answer {
                        line,
                        since: now,
                        responses: Vec::new(),
                    },
                });
            }
            Step::WaitIdle { timeout_s } => {
                self.urgent.push(realtime::STATUS);
                self.last_poll = now;
                self.activity = Some(Activity::Proc {
                    id,
                    proc,
                    wait: Wait::Idle {
                        since: now,
                        timeout: timeout_s,
                        fresh: false,
                    },
                });
            }
            Step::Done(reply) => self.events.push(SessionEvent::Done { id, reply }),
            Step::Fail(error) => {
                self.continue_after = false;
                self.events.push(SessionEvent::Failed {
                    id,
                    error: error.context(proc.name()),
                })
            }
        }
    }

    fn pump_stream(&mut self) {
        let Some(Activity::Stream { id, core, .. }) = &mut self.activity else {
            return;
        };
        let id = *id;
        let mut finished = None;
        for event in core.take_events() {
            if let Event::Finished(_) = &event {
                finished = Some(());
            }
            self.events.push(SessionEvent::Stream { id, event });
        }
        if finished.is_some() {
            if let Some(Activity::Stream { id, core, started }) = self.activity.take() {
                // A procedure still queued for its tool change no longer continues anything.
                self.continue_after = false;
                let elapsed = std::time::Duration::from_secs_f64((self.now - started).max(0.0));
                let summary = streamer::summary(&core, elapsed);
                self.events.push(SessionEvent::StreamDone { id, summary });
            }
        }
    }

    /// The link failed: the running activity fails (a stream records why).
    pub fn link_lost(&mut self, message: &str) {
        if let Some(Activity::Stream { core, .. }) = &mut self.activity {
            core.link_lost(message);
            self.pump_stream();
        } else if let Some(Activity::Proc { id, .. }) = self.activity.take() {
            self.events.push(SessionEvent::Failed {
                id,
                error: Error::device(format!("link lost: {message}")),
            });
        }
        for (id, _) in self.queue.drain(..) {
            self.events.push(SessionEvent::Failed {
                id,
                error: Error::device(format!("link lost: {message}")),
            });
        }
    }

    /// The bytes to write at time `now`: real-time bytes first, then lines.
    pub fn poll(&mut self, now: f64) -> Vec<u8> {
        self.now = now;
        // A stream paused at a tool change steps aside for queued procedures.
        let paused = matches!(&self.activity, Some(Activity::Stream { core, .. }) if core.at_tool_change().is_some());
        if paused && matches!(self.queue.front(), Some((_, Request::Run(_)))) {
            self.parked = self.activity.take();
        }
        if self.activity.is_none() {
            if !matches!(self.queue.front(), Some((_, Request::Run(_)))) {
                if let Some(mut a) = self.parked.take() {
                    if std::mem::take(&mut self.continue_after) {
                        if let Activity::Stream { core, .. } = &mut a {
                            core.command(now, Command::Continue);
                        }
                    }
                    self.activity = Some(a);
                }
            }
            if self.activity.is_none() {
                self.start_next(now);
            }
        }
        let mut out = std::mem::take(&mut self.urgent);
        match self.activity.take() {
            Some(Activity::Stream {
                id,
                mut core,
                started,
            }) => {
                out.extend(core.poll(now));
                self.activity = Some(Activity::Stream { id, core, started });
                self.pump_stream();
                // Paused at a tool change, the streamer is silent: keep the status fresh.
                if self.stream().is_some_and(|c| c.at_tool_change().is_some()) {
                    self.poll_status(now, &mut out, self.cfg.status_interval);
                }
            }
            Some(Activity::Proc { id, proc, wait }) => {
                let mut timed_out = None;
                let mut interval = self.cfg.status_interval;
                match &wait {
                    Wait::Answer { line, since, .. } => {
                        if now - since > proc.answer_timeout() {
                            timed_out = Some(format!(
                                "no answer to `{line}` within {:.1} s",
                                proc.answer_timeout()
                            ));
                        }
                    }
                    Wait::Idle { since, timeout, .. } => {
                        interval = self.cfg.settle_interval;
                        if now - since > *timeout {
                            timed_out = Some(format!(
                                "the machine did not come to rest within {timeout:.0} s"
                            ));
                        }
                    }
                    Wait::Ready => {}
                }
                let start = matches!(wait, Wait::Ready);
                self.activity = Some(Activity::Proc { id, proc, wait });
                if let Some(m) = timed_out {
                    self.fail_proc(Error::device(m));
                } else if start {
                    self.advance_proc(now, Seen::Start);
                }
                self.poll_status(now, &mut out, interval);
            }
            None => self.poll_status(now, &mut out, self.cfg.status_interval),
        }
        out.append(&mut self.out);
        out
    }

    fn poll_status(&mut self, now: f64, out: &mut Vec<u8>, interval: f64) {
        if now - self.last_poll >= interval {
            if !out.contains(&realtime::STATUS) {
                out.push(realtime::STATUS);
            }
            self.last_poll = now;
            self.polls_unanswered += 1;
            if now - self.last_rx > self.cfg.silence_timeout
                && self.polls_unanswered > 3
                && !self.silent_reported
            {
                self.silent_reported = true;
                self.events.push(SessionEvent::Silent);
            }
        }
    }

    fn start_next(&mut self, now: f64) {
        let Some((id, r)) = self.queue.pop_front() else {
            return;
        };
        match r {
            Request::Run(proc) => {
                self.activity = Some(Activity::Proc {
                    id,
                    proc,
                    wait: Wait::Ready,
                });
            }
            Request::Stream { program, config } => {
                let core = StreamCore::new(program, config);
                self.activity = Some(Activity::Stream {
                    id,
                    core: Box::new(core),
                    started: now,
                });
            }
            Request::Realtime(_) | Request::StreamCommand(_) | Request::RunThenContinue(_) => {}
        }
    }

    /// When the session next wants [`SessionCore::poll`] called, at the latest (s).
    pub fn poll_timeout(&self, now: f64) -> f64 {
        let mut t = self.last_poll + self.cfg.status_interval;
        if matches!(self.activity, Some(Activity::Stream { .. })) || !self.urgent.is_empty() {
            t = t.min(now + 0.001);
        }
        if let Some(Activity::Proc {
            wait: Wait::Idle { .. },
            ..
        }) = &self.activity
        {
            t = t.min(self.last_poll + self.cfg.settle_interval);
        }
        t.max(now)
    }

    /// Runs until `id` is answered: a helper for drivers that wait for one request.
    pub fn outcome_of(events: &[SessionEvent], id: RequestId) -> Option<Result<Reply>> {
        events.iter().find_map(|e| match e {
            SessionEvent::Done { id: i, reply } if *i == id => Some(Ok(reply.clone())),
            SessionEvent::Failed { id: i, error } if *i == id => Some(Err(error.clone())),
            _ => None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::procedure::Script;

    #[test]
    fn run_then_continue_without_a_stream_is_refused_and_queues_nothing() {
        let mut core = SessionCore::new(SessionConfig::default());
        let script = Script::new("measure", vec!["G0X1".to_string()]);
        let id = core.request(0.0, Request::RunThenContinue(Box::new(script)));
        let events = core.take_events();
        let e = SessionCore::outcome_of(&events, id).expect("answered at once");
        assert!(e.unwrap_err().message.contains("tool change"));
        assert!(!core.busy());
        assert!(!core.poll(0.1).windows(4).any(|w| w == b"G0X1"));
    }
}
