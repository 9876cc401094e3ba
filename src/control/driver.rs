//! Drives a [`SessionCore`] on a real link in real time: [`Session`] for callers that
//! wait for each request (the command line), [`SessionHandle`] for a session on its own
//! thread with a request channel in and an event channel out (the window).

use crate::control::live::{LiveState, Snapshot};
use crate::control::procedure::{Procedure, Reply, Script};
use crate::control::program::Program;
use crate::control::session_core::{Request, RequestId, SessionConfig, SessionCore, SessionEvent};
use crate::control::streamer::{Command, Event, StreamConfig, Summary};
use crate::control::transport::Link;
use crate::error::{Error, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Sees every event of a session with the live state after it.
pub type Listener = Box<dyn FnMut(&LiveState, &SessionEvent) + Send>;

/// A machine session on a link, driven by the caller.
pub struct Session {
    link: Box<dyn Link>,
    core: SessionCore,
    start: Instant,
    /// Sees every event as it happens (console logs, progress).
    listener: Option<Listener>,
    dead: Option<String>,
    /// Events seen while waiting inside a call, for the next [`Session::pump`].
    backlog: Vec<SessionEvent>,
}

impl Session {
    /// Takes over `link` and waits (at most `timeout`) for the controller's first status
    /// report, then reads its build options, parser state and offsets.
    pub fn open(link: Box<dyn Link>, cfg: SessionConfig, timeout: Duration) -> Result<Session> {
        let mut s = Session {
            link,
            core: SessionCore::new(cfg),
            start: Instant::now(),
            listener: None,
            dead: None,
            backlog: Vec::new(),
        };
        if std::env::var_os("SWARF_TRACE").is_some() {
            // A trace of the conversation on stderr, for diagnosing a controller.
            s.set_listener(|_, e| match e {
                SessionEvent::Sent(l) => eprintln!("> {l}"),
                SessionEvent::Received(r) => eprintln!("< {r:?}"),
                _ => {}
            });
        }
        s.wait_status(timeout).map_err(|e| {
            e.hint("is a Grbl-family controller on this port, powered, at this baud rate?")
        })?;
        // `$I`, `$G` and `$#` need Idle or Alarm (`$G` any state); skip what is refused.
        for q in ["$I", "$G", "$#"] {
            let _ = s.run(Script::new(q, vec![q.to_string()]), Duration::from_secs(3));
        }
        Ok(s)
    }

    /// Every event goes to `f` too.
    pub fn set_listener(&mut self, f: impl FnMut(&LiveState, &SessionEvent) + Send + 'static) {
        self.listener = Some(Box::new(f));
    }

    /// What is known about the controller.
    pub fn live(&self) -> &LiveState {
        self.core.live()
    }

    /// The link's name.
    pub fn port(&self) -> String {
        self.link.name()
    }

    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// One turn: write what the core wants to write, read what arrived (waiting at most
    /// `max_wait`), and return the events (with those seen while a call waited).
    pub fn pump(&mut self, max_wait: Duration) -> Result<Vec<SessionEvent>> {
        let mut events = std::mem::take(&mut self.backlog);
        events.extend(self.turn(max_wait)?);
        Ok(events)
    }

    /// Like [`Session::pump`] for the waits inside calls: every event is kept for the next
    /// `pump` as well.
    fn pump_keep(&mut self, max_wait: Duration) -> Result<Vec<SessionEvent>> {
        let events = self.turn(max_wait)?;
        self.backlog.extend(events.iter().cloned());
        if self.backlog.len() > 10_000 {
            // Nobody is reading them: keep the newer half.
            self.backlog.drain(..5_000);
        }
        Ok(events)
    }

    fn turn(&mut self, max_wait: Duration) -> Result<Vec<SessionEvent>> {
        if let Some(m) = &self.dead {
            return Err(Error::device(format!("link lost: {m}")));
        }
        let now = self.now();
        let out = self.core.poll(now);
        if !out.is_empty() {
            if let Err(e) = self.link.write_all(&out) {
                self.dead = Some(e.message.clone());
                self.core.link_lost(&e.message);
            }
        }
        let wait = (self.core.poll_timeout(self.now()) - self.now()).clamp(0.0, 0.05);
        let wait = Duration::from_secs_f64(wait).min(max_wait);
        let mut buf = [0u8; 1024];
        if self.dead.is_none() {
            match self
                .link
                .read(&mut buf, wait.max(Duration::from_micros(200)))
            {
                Ok(n) => self.core.receive(self.now(), &buf[..n]),
                Err(e) => {
                    self.dead = Some(e.message.clone());
                    self.core.link_lost(&e.message);
                }
            }
        }
        let events = self.core.take_events();
        if let Some(l) = self.listener.as_mut() {
            for e in &events {
                l(self.core.live(), e);
            }
        }
        Ok(events)
    }

    /// Sends a request and returns its id (see the events for its outcome).
    pub fn request(&mut self, r: Request) -> RequestId {
        let now = self.now();
        self.core.request(now, r)
    }

    /// Sends a real-time byte at once.
    pub fn realtime(&mut self, byte: u8) -> Result<()> {
        self.request(Request::Realtime(byte));
        self.pump_keep(Duration::ZERO).map(|_| ())
    }

    /// Runs a procedure to its end (at most `timeout`).
    pub fn run(&mut self, p: impl Procedure + 'static, timeout: Duration) -> Result<Reply> {
        let name = p.name();
        let id = self.request(Request::Run(Box::new(p)));
        let deadline = Instant::now() + timeout;
        loop {
            let events = self.pump_keep(Duration::from_millis(20))?;
            if let Some(r) = SessionCore::outcome_of(&events, id) {
                // What the core still has to say goes out now (the reset after a limit
                // alarm), even if the caller stops here.
                let _ = self.pump_keep(Duration::ZERO);
                self.backlog.retain(|e| {
                    !matches!(e, SessionEvent::Done { id: i, .. } | SessionEvent::Failed { id: i, .. } if *i == id)
                });
                return r;
            }
            if let Some(m) = &self.dead {
                return Err(Error::device(format!("{name}: link lost: {m}")));
            }
            if Instant::now() > deadline {
                return Err(Error::device(format!(
                    "{name} did not finish within {:.0} s",
                    timeout.as_secs_f64()
                )));
            }
        }
    }

    /// Waits for a status report newer than now (at most `timeout`).
    pub fn wait_status(&mut self, timeout: Duration) -> Result<Snapshot> {
        let seen = self.core.live().reports;
        let deadline = Instant::now() + timeout;
        self.request(Request::Realtime(
            crate::control::protocol::realtime::STATUS,
        ));
        while Instant::now() < deadline {
            self.pump_keep(Duration::from_millis(20))?;
            if self.core.live().reports > seen {
                return Ok(self.core.live().snapshot());
            }
        }
        Err(Error::device(format!(
            "no status report from {} within {:.1} s",
            self.link.name(),
            timeout.as_secs_f64()
        )))
    }

    /// Waits until `pred` holds for a fresh status report (at most `timeout`).
    pub fn wait_until(
        &mut self,
        timeout: Duration,
        mut pred: impl FnMut(&LiveState) -> bool,
    ) -> Result<()> {
        let deadline = Instant::now() + timeout;
        loop {
            let seen = self.core.live().reports;
            self.pump_keep(Duration::from_millis(10))?;
            if self.core.live().reports > seen && pred(self.core.live()) {
                return Ok(());
            }
            if Instant::now() > deadline {
                return Err(Error::device(format!(
                    "the controller did not reach the expected state within {:.1} s (it is {})",
                    timeout.as_secs_f64(),
                    self.core
                        .live()
                        .state()
                        .map(|s| s.to_string())
                        .unwrap_or_else(|| "unknown".into())
                )));
            }
        }
    }

    /// Streams `program`; `on_event` sees each stream event and may answer with a command
    /// (hold, stop, continue after a tool change). Returns the stream's summary.
    pub fn stream(
        &mut self,
        program: Program,
        config: StreamConfig,
        commands: Option<&Receiver<Command>>,
        on_event: &mut dyn FnMut(&mut StreamControl, &Event),
    ) -> Result<Summary> {
        let id = self.request(Request::Stream { program, config });
        loop {
            if let Some(rx) = commands {
                while let Ok(c) = rx.try_recv() {
                    self.request(Request::StreamCommand(c));
                }
            }
            let events = self.pump(Duration::from_millis(5))?;
            for e in events {
                match e {
                    SessionEvent::Stream { id: i, event } if i == id => {
                        let mut ctl = StreamControl {
                            session: self,
                            commands: Vec::new(),
                            procedure: None,
                        };
                        on_event(&mut ctl, &event);
                        let cmds = std::mem::take(&mut ctl.commands);
                        let proc = ctl.procedure.take();
                        for c in cmds {
                            self.request(Request::StreamCommand(c));
                        }
                        if let Some(p) = proc {
                            let now = self.now();
                            self.core.run_then_continue(now, p);
                        }
                    }
                    SessionEvent::StreamDone { id: i, summary } if i == id => return Ok(summary),
                    _ => {}
                }
            }
        }
    }
}

/// What a stream's event handler may do: look at the session and command the stream.
pub struct StreamControl<'a> {
    session: &'a Session,
    commands: Vec<Command>,
    procedure: Option<Box<dyn Procedure>>,
}

impl StreamControl<'_> {
    /// The live state.
    pub fn live(&self) -> &LiveState {
        self.session.live()
    }
    /// Commands the stream (taken after the handler returns).
    pub fn command(&mut self, c: Command) {
        self.commands.push(c);
    }
    /// At a tool-change pause: runs `p` (a tool-length probe), then continues the stream
    /// if it succeeds; if it fails the stream stays paused and the failure is an event.
    pub fn run_then_continue(&mut self, p: impl Procedure + 'static) {
        self.procedure = Some(Box::new(p));
    }
}

/// A request on its way to the session thread, with the channel its id comes back on.
struct Envelope {
    request: Request,
    id: Sender<RequestId>,
}

/// A session on its own thread: requests in, events out, live state shared.
///
/// [`SessionHandle::send`] returns the id the session gave the request, so a caller can
/// match the `Done`/`Failed`/`Stream`/`StreamDone` events that answer it. When the session
/// ends on its own (the link was lost), a last `Failed { id: 0, .. }` says why and
/// [`SessionHandle::is_alive`] turns false.
pub struct SessionHandle {
    requests: Sender<Envelope>,
    /// Every event, in order.
    pub events: Receiver<SessionEvent>,
    live: Arc<Mutex<LiveState>>,
    streaming: Arc<AtomicBool>,
    port: String,
    thread: Option<std::thread::JoinHandle<()>>,
    stop: Arc<AtomicBool>,
}

impl SessionHandle {
    /// Opens a session on `link` (as [`Session::open`]) and runs it on a new thread.
    pub fn spawn(link: Box<dyn Link>, cfg: SessionConfig) -> Result<SessionHandle> {
        let mut s = Session::open(link, cfg, Duration::from_secs(3))?;
        let port = s.port();
        let (req_tx, req_rx) = std::sync::mpsc::channel::<Envelope>();
        let (ev_tx, ev_rx) = std::sync::mpsc::channel();
        let live = Arc::new(Mutex::new(s.live().clone()));
        let stop = Arc::new(AtomicBool::new(false));
        let streaming = Arc::new(AtomicBool::new(false));
        let (l2, st2, sm2) = (live.clone(), stop.clone(), streaming.clone());
        let thread = std::thread::spawn(move || {
            while !st2.load(Ordering::Relaxed) {
                while let Ok(env) = req_rx.try_recv() {
                    let id = s.request(env.request);
                    // The caller may have stopped waiting; the request stands anyway.
                    let _ = env.id.send(id);
                }
                let result = s.pump(Duration::from_millis(5));
                sm2.store(s.core.streaming(), Ordering::Relaxed);
                match result {
                    Ok(events) => {
                        if !events.is_empty() {
                            if let Ok(mut l) = l2.lock() {
                                *l = s.live().clone();
                            }
                        }
                        for e in events {
                            if ev_tx.send(e).is_err() {
                                return;
                            }
                        }
                    }
                    Err(e) => {
                        let _ = ev_tx.send(SessionEvent::Failed { id: 0, error: e });
                        return;
                    }
                }
            }
        });
        Ok(SessionHandle {
            requests: req_tx,
            events: ev_rx,
            live,
            streaming,
            port,
            thread: Some(thread),
            stop,
        })
    }

    /// Sends a request to the session thread and returns the id its events will carry.
    /// Waits for the thread to take the request (a few milliseconds).
    pub fn send(&self, r: Request) -> Result<RequestId> {
        let ended = || Error::device("the machine session has ended");
        let (tx, rx) = std::sync::mpsc::channel();
        self.requests
            .send(Envelope { request: r, id: tx })
            .map_err(|_| ended())?;
        rx.recv_timeout(Duration::from_secs(2)).map_err(|_| ended())
    }

    /// Every event that arrived since the last call, without waiting.
    pub fn drain_events(&self) -> Vec<SessionEvent> {
        self.events.try_iter().collect()
    }

    /// A copy of the live state.
    pub fn live(&self) -> LiveState {
        self.live.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// True while a program streams (or waits at a tool change), as of the thread's last
    /// turn.
    pub fn streaming(&self) -> bool {
        self.streaming.load(Ordering::Relaxed)
    }

    /// True while the session thread runs (false once the link was lost).
    pub fn is_alive(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// The link's name (the port).
    pub fn port(&self) -> &str {
        &self.port
    }
}

impl Drop for SessionHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::commands::{self, Report};
    use crate::emulator::{self, EmulatorConfig};
    use crate::machine::Machine;

    /// Waits for the outcome of request `id`, keeping every event seen.
    fn outcome(h: &SessionHandle, id: RequestId, seen: &mut Vec<SessionEvent>) -> Result<Reply> {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(e) = h.events.recv_timeout(Duration::from_millis(50)) {
                seen.push(e);
                if let Some(r) = SessionCore::outcome_of(&seen[seen.len() - 1..], id) {
                    return r;
                }
            }
        }
        panic!("request {id} got no answer within 10 s; events: {seen:?}");
    }

    #[test]
    fn a_handle_on_an_in_memory_emulator_answers_each_request_by_its_id() {
        let m = Machine::load("grbl-3018").unwrap();
        let (emu, link) =
            emulator::spawn_in_memory(&m, EmulatorConfig::for_machine(&m), None, 50.0);
        let h = SessionHandle::spawn(Box::new(link), SessionConfig::default()).unwrap();
        assert!(h.is_alive() && !h.streaming());
        assert_eq!(h.port(), "memory:b");
        let first = h
            .send(Request::Run(Box::new(commands::report(Report::Settings))))
            .unwrap();
        let rejected = h
            .send(Request::Run(Box::new(commands::mdi("G4 P-1").unwrap())))
            .unwrap();
        assert_ne!(first, rejected);
        let mut seen = Vec::new();
        // Answered in order, each event carrying its own request's id.
        let settings = outcome(&h, first, &mut seen).unwrap();
        assert!(settings
            .responses
            .iter()
            .any(|r| matches!(r, crate::control::Response::Setting { number: 110, .. })));
        let e = outcome(&h, rejected, &mut seen).unwrap_err();
        assert!(e.message.contains("error:"), "{}", e.message);
        // The controller going away ends the session with a last `Failed { id: 0 }`.
        drop(emu);
        let deadline = Instant::now() + Duration::from_secs(5);
        while h.is_alive() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(!h.is_alive());
        let last = h.drain_events().pop();
        assert!(
            matches!(last, Some(SessionEvent::Failed { id: 0, .. })),
            "{last:?}"
        );
        assert!(h.send(Request::Realtime(b'?')).is_err());
    }
}
