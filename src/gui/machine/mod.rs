//! The machine panel: connect to a controller (a serial port, or the simulated machine
//! started in this process), read its position and state, jog, home, zero, override,
//! type MDI lines and edit its settings.
//!
//! Everything goes through the machine session the command line uses
//! ([`SessionHandle`] on its own thread) and the same procedures (`control::commands`);
//! the panel only draws and asks.

mod console;
mod jog;
mod settings_table;

pub use console::{Console, Speaker};
pub use jog::{JogAction, JogDir, JogPad, Source, HOLD_DELAY, STEPS};
pub use settings_table::{SettingsRequest, SettingsTable};

use super::workspace::Level;
use crate::control::commands::{self, Jog, JogMode, Report};
use crate::control::live::LiveState;
use crate::control::protocol::{realtime, MachineState};
use crate::control::streamer::Command;
use crate::control::transport::{list_ports, SerialLink};
use crate::control::{Procedure, Request, RequestId, SessionConfig, SessionEvent, SessionHandle};
use crate::emulator::{self, EmulatorConfig, EmulatorHandle, ProbeWorld, Surface};
use crate::error::{Error, Result};
use crate::machine::Machine;
use glam::DVec3;
use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

/// How often the panel redraws while connected.
const REPAINT: Duration = Duration::from_millis(50);

/// How many messages the panel keeps.
const KEEP_MESSAGES: usize = 200;

/// The baud rates offered for a serial port.
const BAUDS: [u32; 7] = [9_600, 19_200, 38_400, 57_600, 115_200, 230_400, 250_000];

/// The override buttons: label and real-time byte, per override.
const FEED_BUTTONS: [(&str, u8); 5] = [
    ("Feed -10 %", realtime::FEED_MINUS_10),
    ("Feed -1 %", realtime::FEED_MINUS_1),
    ("Feed 100 %", realtime::FEED_100),
    ("Feed +1 %", realtime::FEED_PLUS_1),
    ("Feed +10 %", realtime::FEED_PLUS_10),
];
const RAPID_BUTTONS: [(&str, u8); 3] = [
    ("Rapid 25 %", realtime::RAPID_25),
    ("Rapid 50 %", realtime::RAPID_50),
    ("Rapid 100 %", realtime::RAPID_100),
];
const SPINDLE_BUTTONS: [(&str, u8); 5] = [
    ("Spindle -10 %", realtime::SPINDLE_MINUS_10),
    ("Spindle -1 %", realtime::SPINDLE_MINUS_1),
    ("Spindle 100 %", realtime::SPINDLE_100),
    ("Spindle +1 %", realtime::SPINDLE_PLUS_1),
    ("Spindle +10 %", realtime::SPINDLE_PLUS_10),
];

/// The keys that jog, and where.
const JOG_KEYS: [(egui::Key, JogDir); 6] = [
    (egui::Key::ArrowRight, JogDir::ALL[0]),
    (egui::Key::ArrowLeft, JogDir::ALL[1]),
    (egui::Key::ArrowUp, JogDir::ALL[2]),
    (egui::Key::ArrowDown, JogDir::ALL[3]),
    (egui::Key::PageUp, JogDir::ALL[4]),
    (egui::Key::PageDown, JogDir::ALL[5]),
];

/// What to connect to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// The emulator, started in this process for the chosen machine.
    Simulated,
    /// A serial port by path.
    Port(String),
}

/// An open session, with the emulator behind it when it is the simulated machine.
/// Fields drop in order: the session ends before its emulator.
struct Connection {
    handle: SessionHandle,
    emulator: Option<EmulatorHandle>,
    /// What the connection is called in the panel.
    name: String,
}

enum Link {
    Disconnected,
    /// Opening on a worker thread (a port may take seconds to answer).
    Connecting(Receiver<Result<Connection>>),
    Connected(Connection),
}

/// What a request the panel made is for, to act on its outcome.
#[derive(Debug, Clone, PartialEq)]
enum Purpose {
    /// Say the outcome.
    Plain,
    /// Said only when it fails (reports, MDI, jogs: their answers are in the console).
    Quiet,
    /// A continuous jog: when the release came before its `ok`, cancel on the `ok`.
    ContinuousJog { cancelled: bool },
    /// Settings written: the edits go once it succeeds.
    WriteSettings,
    /// A step jog ending at this machine position; the next step starts there.
    StepJog { end: DVec3 },
}

/// The machine panel.
pub struct MachinePanel {
    machine: Machine,
    /// The machine definition chosen for the next connection (a built-in id).
    pub machine_id: String,
    /// What the next connection opens.
    pub target: Target,
    /// Serial ports found: path and description.
    ports: Vec<(String, String)>,
    /// Baud rate for a serial port.
    pub baud: u32,
    /// How many times faster than real time the simulated machine moves.
    pub simulation_speed: f64,
    link: Link,
    /// This frame's events from the session.
    events: Vec<SessionEvent>,
    /// This frame's live state.
    live: Option<LiveState>,
    pending: Vec<(RequestId, Purpose)>,
    messages: Vec<(Level, String)>,
    /// Step, feed and the press in progress.
    pub jog: JogPad,
    /// The MDI line, history and conversation.
    pub console: Console,
    settings: SettingsTable,
    /// A stop without a stream: feed hold sent when the controller had made this many
    /// reports; the reset follows once a later report shows the machine at rest.
    stop_after_hold: Option<u64>,
    /// The pass whose events [`Self::events`] holds.
    polled_pass: Option<u64>,
}

impl Default for MachinePanel {
    fn default() -> Self {
        Self::new()
    }
}

impl MachinePanel {
    /// A disconnected panel for the 3018 router, the simulated machine chosen.
    pub fn new() -> MachinePanel {
        let machine_id = "grbl-3018".to_string();
        let machine = Machine::load(&machine_id).expect("the built-in machines load");
        let mut p = MachinePanel {
            baud: machine.serial.map_or(115_200, |s| s.baud),
            machine,
            machine_id,
            target: Target::Simulated,
            ports: Vec::new(),
            simulation_speed: 1.0,
            link: Link::Disconnected,
            events: Vec::new(),
            live: None,
            pending: Vec::new(),
            messages: Vec::new(),
            jog: JogPad::default(),
            console: Console::default(),
            settings: SettingsTable::default(),
            stop_after_hold: None,
            polled_pass: None,
        };
        p.refresh_ports();
        p
    }

    // --- for the rest of the window -------------------------------------------------

    /// The session, while connected.
    pub fn handle(&self) -> Option<&SessionHandle> {
        match &self.link {
            Link::Connected(c) => Some(&c.handle),
            _ => None,
        }
    }
    /// The simulated machine, when that is what is connected.
    pub fn emulator(&self) -> Option<&EmulatorHandle> {
        match &self.link {
            Link::Connected(c) => c.emulator.as_ref(),
            _ => None,
        }
    }
    /// What is known about the controller now, while connected.
    pub fn live(&self) -> Option<LiveState> {
        self.handle().map(SessionHandle::live)
    }
    /// The tool's position in work coordinates, when known.
    pub fn tool_position(&self) -> Option<DVec3> {
        self.live().and_then(|l| l.wpos())
    }
    /// The session's events of this frame (drained once per frame by [`Self::show`]).
    pub fn events(&self) -> &[SessionEvent] {
        &self.events
    }
    /// The machine connected to, or chosen for the next connection.
    pub fn machine(&self) -> &Machine {
        &self.machine
    }
    /// True while connected.
    pub fn connected(&self) -> bool {
        matches!(self.link, Link::Connected(_))
    }
    /// Everything the panel said, oldest first.
    pub fn messages(&self) -> &[(Level, String)] {
        &self.messages
    }

    // --- connecting ------------------------------------------------------------------

    /// Lists the serial ports again.
    pub fn refresh_ports(&mut self) {
        match list_ports() {
            Ok(p) => self.ports = p,
            Err(e) => self.say(Level::Warning, e.to_string()),
        }
    }

    /// Starts connecting to [`Self::target`] for [`Self::machine_id`] (on a worker
    /// thread; [`Self::show`] picks the result up).
    pub fn connect(&mut self) {
        if !matches!(self.link, Link::Disconnected) {
            return;
        }
        let machine = match Machine::load(&self.machine_id) {
            Ok(m) => m,
            Err(e) => return self.say(Level::Error, e.to_string()),
        };
        self.machine = machine.clone();
        let (target, baud, speed) = (self.target.clone(), self.baud, self.simulation_speed);
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(open(&target, &machine, baud, speed));
        });
        self.link = Link::Connecting(rx);
    }

    /// Closes the session (and stops the simulated machine).
    pub fn disconnect(&mut self) {
        if let Link::Connected(c) = &self.link {
            if self.jog.release_all() {
                let _ = c.handle.send(Request::Realtime(realtime::JOG_CANCEL));
            }
            let name = c.name.clone();
            self.say(Level::Info, format!("disconnected from {name}"));
        }
        self.link = Link::Disconnected;
        self.pending.clear();
        self.live = None;
        self.stop_after_hold = None;
    }

    // --- every frame ----------------------------------------------------------------

    /// Draws the panel and acts on what the operator does (polls the session first).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        self.poll(ui.ctx());
        let key_held = self.keyboard_jog(ui);
        egui::ScrollArea::vertical()
            .id_salt("machine-panel")
            .show(ui, |ui| {
                self.connection_ui(ui);
                if let Some(live) = self.live.clone() {
                    ui.separator();
                    self.alarm_banner(ui, &live);
                    self.dro(ui, &live);
                    ui.separator();
                    self.controls(ui);
                    self.overrides(ui, &live);
                    ui.separator();
                    self.jog_pad(ui, key_held);
                    ui.separator();
                    egui::CollapsingHeader::new("MDI console")
                        .default_open(true)
                        .show(ui, |ui| self.mdi(ui));
                    egui::CollapsingHeader::new("Settings")
                        .default_open(false)
                        .show(ui, |ui| self.settings_ui(ui, &live));
                }
                self.recent_messages(ui);
            });
    }

    /// Takes the connection result and this frame's events from the session and acts on
    /// the outcomes; once per frame (pass) of `ctx`, however often it is called. Call it
    /// every frame when the panel is not shown, so [`Self::events`] stays current.
    pub fn poll(&mut self, ctx: &egui::Context) {
        let pass = ctx.cumulative_pass_nr();
        if self.polled_pass.replace(pass) == Some(pass) {
            return;
        }
        if !matches!(self.link, Link::Disconnected) {
            ctx.request_repaint_after(REPAINT);
        }
        self.events.clear();
        if let Link::Connecting(rx) = &self.link {
            match rx.try_recv() {
                Ok(Ok(c)) => {
                    let text = format!("connected to {}", c.name);
                    self.link = Link::Connected(c);
                    self.say(Level::Info, text);
                    self.run(Purpose::Quiet, commands::report(Report::Settings));
                }
                Ok(Err(e)) => {
                    self.link = Link::Disconnected;
                    self.say(Level::Error, e.to_string());
                }
                Err(TryRecvError::Empty) => {}
                Err(TryRecvError::Disconnected) => {
                    self.link = Link::Disconnected;
                    self.say(Level::Error, "connecting failed");
                }
            }
        }
        let Link::Connected(c) = &self.link else {
            return;
        };
        // Checked before the events are read, so a thread that ended has said why in them.
        let alive = c.handle.is_alive();
        let events = c.handle.drain_events();
        let streaming = c.handle.streaming();
        self.live = Some(c.handle.live());
        let mut lost = None;
        for e in &events {
            match e {
                SessionEvent::Sent(l) if !streaming => self.console.push(Speaker::Sent, l),
                SessionEvent::Received(r) if !streaming => self.console.received(r),
                SessionEvent::Alarm(_) => {
                    let advice = self.live.as_ref().and_then(LiveState::alarm_advice);
                    if let Some(a) = advice {
                        self.say(Level::Error, a);
                    }
                }
                SessionEvent::Silent => {
                    self.say(Level::Error, "the controller stopped answering");
                }
                SessionEvent::Failed { id: 0, error } => lost = Some(error.to_string()),
                SessionEvent::Done { id, reply } => {
                    if let Some(purpose) = self.take_pending(*id) {
                        self.finished(purpose, Ok(&reply.summary));
                    }
                }
                SessionEvent::Failed { id, error } => {
                    if let Some(purpose) = self.take_pending(*id) {
                        self.finished(purpose, Err(error));
                    }
                }
                _ => {}
            }
        }
        self.events = events;
        if lost.is_none() && !alive {
            lost = Some("the session thread stopped".into());
        }
        if let (Some(sent_at), Some(live)) = (self.stop_after_hold, &self.live) {
            // A report made after the hold arrived (not one already on its way) shows rest.
            if live.reports > sent_at + 1 && at_rest(live) {
                self.stop_after_hold = None;
                self.realtime(realtime::RESET);
            }
        }
        if let Some(why) = lost {
            self.say(Level::Error, format!("the machine session ended: {why}"));
            self.disconnect();
        }
    }

    fn take_pending(&mut self, id: RequestId) -> Option<Purpose> {
        let i = self.pending.iter().position(|(p, _)| *p == id)?;
        Some(self.pending.remove(i).1)
    }

    /// Acts on the outcome of one of the panel's requests.
    fn finished(&mut self, purpose: Purpose, outcome: std::result::Result<&str, &Error>) {
        match (purpose, outcome) {
            (Purpose::Plain, Ok(summary)) => self.say(Level::Info, summary.to_string()),
            (Purpose::Quiet | Purpose::StepJog { .. }, Ok(_)) => {}
            (Purpose::ContinuousJog { cancelled }, Ok(_)) => {
                if cancelled {
                    // Released before the jog was planned: it is running now; stop it.
                    self.realtime(realtime::JOG_CANCEL);
                }
            }
            (Purpose::WriteSettings, Ok(_)) => {
                self.settings.clear();
                self.say(Level::Info, "settings written");
            }
            (_, Err(e)) => {
                self.console.push(Speaker::Problem, e.to_string());
                self.say(Level::Error, e.to_string());
            }
        }
    }

    // --- asking the session ---------------------------------------------------------

    fn say(&mut self, level: Level, text: impl Into<String>) {
        if self.messages.len() >= KEEP_MESSAGES {
            self.messages.remove(0);
        }
        self.messages.push((level, text.into()));
    }

    fn send(&mut self, purpose: Purpose, r: Request) -> Option<RequestId> {
        let handle = self.handle()?;
        match handle.send(r) {
            Ok(id) => {
                self.pending.push((id, purpose));
                Some(id)
            }
            Err(e) => {
                self.say(Level::Error, e.to_string());
                None
            }
        }
    }

    fn run(&mut self, purpose: Purpose, p: impl Procedure + 'static) -> Option<RequestId> {
        self.send(purpose, Request::Run(Box::new(p)))
    }

    /// Runs a procedure the library built, or says why it was refused (nothing sent).
    fn run_checked(&mut self, purpose: Purpose, p: Result<impl Procedure + 'static>) {
        match p {
            Ok(p) => {
                self.run(purpose, p);
            }
            Err(e) => self.say(Level::Error, e.to_string()),
        }
    }

    fn realtime(&mut self, byte: u8) {
        // Real-time bytes have no outcome to wait for.
        if let Some(h) = self.handle() {
            if let Err(e) = h.send(Request::Realtime(byte)) {
                self.say(Level::Error, e.to_string());
            }
        }
    }

    fn stream_command(&mut self, c: Command) {
        if let Some(h) = self.handle() {
            if let Err(e) = h.send(Request::StreamCommand(c)) {
                self.say(Level::Error, e.to_string());
            }
        }
    }

    fn streaming(&self) -> bool {
        self.handle().is_some_and(SessionHandle::streaming)
    }

    fn jog_action(&mut self, a: JogAction) {
        let Some(live) = self.live.clone() else {
            return;
        };
        match a {
            JogAction::Step(dir) => {
                // Steps queued behind one another add up: each is checked against the
                // travel from where the one before it ends, not from where the tool is now.
                let queued_end = self.pending.iter().rev().find_map(|(_, p)| match p {
                    Purpose::StepJog { end } => Some(*end),
                    _ => None,
                });
                let step = Jog::parse_words(
                    &[dir.step_words(self.jog.step)],
                    JogMode::Incremental,
                    self.jog.feed,
                );
                let checked = step.and_then(|j| {
                    let from = queued_end.or(live.mpos());
                    let end = from.map(|m| j.target(m, live.wco()));
                    if let Some(end) = end {
                        commands::check_travel(&self.machine, end)?;
                    }
                    Ok((commands::jog(j, &live, &self.machine)?, end))
                });
                match checked {
                    Ok((p, Some(end))) => {
                        self.run(Purpose::StepJog { end }, p);
                    }
                    Ok((p, None)) => {
                        self.run(Purpose::Quiet, p);
                    }
                    Err(e) => self.say(Level::Error, e.to_string()),
                }
            }
            JogAction::StartContinuous(dir) => {
                let p = commands::jog_continuous(dir.vector(), self.jog.feed, &live, &self.machine);
                self.run_checked(Purpose::ContinuousJog { cancelled: false }, p);
            }
            JogAction::Cancel => {
                self.realtime(realtime::JOG_CANCEL);
                for (_, purpose) in &mut self.pending {
                    if let Purpose::ContinuousJog { cancelled } = purpose {
                        *cancelled = true;
                    }
                }
            }
        }
    }

    // --- drawing --------------------------------------------------------------------

    fn connection_ui(&mut self, ui: &mut egui::Ui) {
        let idle = matches!(self.link, Link::Disconnected);
        ui.add_enabled_ui(idle, |ui| {
            ui.horizontal(|ui| {
                let label = ui.label("Connection");
                let selected = match &self.target {
                    Target::Simulated => "Simulated machine".to_string(),
                    Target::Port(p) => p.clone(),
                };
                egui::ComboBox::from_id_salt("machine-connection")
                    .selected_text(selected)
                    .show_ui(ui, |ui| {
                        ui.selectable_value(
                            &mut self.target,
                            Target::Simulated,
                            "Simulated machine",
                        );
                        for (path, desc) in &self.ports {
                            let text = if desc.is_empty() {
                                path.clone()
                            } else {
                                format!("{path} — {desc}")
                            };
                            ui.selectable_value(&mut self.target, Target::Port(path.clone()), text);
                        }
                    })
                    .response
                    .labelled_by(label.id);
                if ui.button("Refresh ports").clicked() {
                    self.refresh_ports();
                }
            });
            ui.horizontal(|ui| {
                let label = ui.label("Machine");
                egui::ComboBox::from_id_salt("machine-definition")
                    .selected_text(self.machine_id.clone())
                    .show_ui(ui, |ui| {
                        for (id, _) in crate::machine::BUILTIN {
                            ui.selectable_value(&mut self.machine_id, id.to_string(), *id);
                        }
                    })
                    .response
                    .labelled_by(label.id);
                if self.target == Target::Simulated {
                    let label = ui.label("Speed");
                    ui.add(
                        egui::DragValue::new(&mut self.simulation_speed)
                            .range(0.1..=1000.0)
                            .suffix(" ×"),
                    )
                    .labelled_by(label.id);
                } else {
                    let label = ui.label("Baud");
                    egui::ComboBox::from_id_salt("machine-baud")
                        .selected_text(self.baud.to_string())
                        .show_ui(ui, |ui| {
                            for b in BAUDS {
                                ui.selectable_value(&mut self.baud, b, b.to_string());
                            }
                        })
                        .response
                        .labelled_by(label.id);
                }
            });
        });
        let connected_to = match &self.link {
            Link::Connected(c) => Some(c.name.clone()),
            _ => None,
        };
        ui.horizontal(|ui| {
            if let Some(name) = connected_to {
                if ui.button("Disconnect").clicked() {
                    self.disconnect();
                }
                ui.label(name);
            } else if idle {
                if ui.button("Connect").clicked() {
                    self.connect();
                }
            } else {
                ui.spinner();
                ui.label("Connecting…");
            }
        });
    }

    fn alarm_banner(&mut self, ui: &mut egui::Ui, live: &LiveState) {
        if live.alarm.is_none() && live.state() != Some(MachineState::Alarm) {
            return;
        }
        let text = live.alarm_advice().unwrap_or_else(|| {
            let why = live
                .message
                .as_ref()
                .map(|m| format!(" (Grbl: {m})"))
                .unwrap_or_default();
            format!("The machine is locked{why}: home it, or unlock it if you know where it is.")
        });
        egui::Frame::new()
            .fill(state_color(MachineState::Alarm))
            .inner_margin(6.0)
            .corner_radius(4.0)
            .show(ui, |ui| {
                ui.colored_label(egui::Color32::WHITE, text);
                ui.horizontal(|ui| {
                    if ui.button("Unlock ($X)").clicked() {
                        self.run(Purpose::Plain, commands::unlock());
                    }
                    if ui.button("Home ($H)").clicked() {
                        self.run(Purpose::Plain, commands::home(None));
                    }
                });
            });
    }

    fn dro(&mut self, ui: &mut egui::Ui, live: &LiveState) {
        ui.horizontal(|ui| {
            let state = live.state();
            let text = state.map_or("Unknown".to_string(), |s| s.to_string());
            let color = state.map_or(egui::Color32::GRAY, state_color);
            egui::Frame::new()
                .fill(color)
                .inner_margin(egui::Margin::symmetric(8, 2))
                .corner_radius(4.0)
                .show(ui, |ui| {
                    ui.label(
                        egui::RichText::new(text)
                            .strong()
                            .color(egui::Color32::WHITE),
                    );
                });
            if let Some(wcs) = live.parser.as_ref().and_then(|p| p.wcs()) {
                ui.label(format!("G{}", 53 + wcs));
            }
            let l = live.last();
            ui.label(format!(
                "F {:.0}  S {:.0}",
                l.feed.unwrap_or(0.0),
                l.spindle.unwrap_or(0.0)
            ));
            if let Some(p) = l.pins.as_deref().filter(|p| !p.is_empty()) {
                ui.label(format!("Pins {p}"));
            }
        });
        let work = live.wpos();
        let mach = live.mpos();
        egui::Grid::new("machine-dro")
            .num_columns(4)
            .striped(true)
            .show(ui, |ui| {
                ui.label("");
                ui.strong("Work");
                ui.strong("Machine");
                ui.label("");
                ui.end_row();
                for (i, axis) in ['X', 'Y', 'Z'].into_iter().enumerate() {
                    ui.strong(axis.to_string());
                    for (kind, p) in [("Work", work), ("Machine", mach)] {
                        let v = p.map_or("?".to_string(), |p| coordinate(p[i]));
                        let text = egui::RichText::new(&v).monospace().size(18.0);
                        // Read as "Work X" with the number as its value.
                        ui.label(text).accessible_name(format!("{kind} {axis}"));
                    }
                    if ui.button(format!("Zero {axis}")).clicked() {
                        let mut mask = [false; 3];
                        mask[i] = true;
                        self.run(Purpose::Plain, commands::zero(mask));
                    }
                    ui.end_row();
                }
            });
        ui.horizontal(|ui| {
            if ui.button("Zero all").clicked() {
                self.run(Purpose::Plain, commands::zero([true; 3]));
            }
            if ui.button("Go to zero").clicked() {
                let p = commands::GotoZero::new(&self.machine, None, 1.0);
                self.run(Purpose::Plain, p);
            }
            let label = ui.label("Work offset");
            let current = live.parser.as_ref().and_then(|p| p.wcs()).unwrap_or(1);
            let mut chosen = current;
            egui::ComboBox::from_id_salt("machine-wcs")
                .selected_text(format!("G{}", 53 + current))
                .show_ui(ui, |ui| {
                    for n in 1..=6u8 {
                        ui.selectable_value(&mut chosen, n, format!("G{}", 53 + n));
                    }
                })
                .response
                .labelled_by(label.id);
            if chosen != current {
                self.run_checked(Purpose::Quiet, commands::select_wcs(chosen));
            }
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            if ui.button("Home").clicked() {
                self.run(Purpose::Plain, commands::home(None));
            }
            if ui.button("Unlock").clicked() {
                self.run(Purpose::Plain, commands::unlock());
            }
            if ui.button("Hold").clicked() {
                self.stream_command(Command::Hold);
            }
            if ui.button("Resume").clicked() {
                self.stream_command(Command::Resume);
            }
            let stop = ui
                .button("Stop")
                .on_hover_text("feed hold, then reset once the machine is at rest");
            if stop.clicked() {
                if self.streaming() {
                    self.stream_command(Command::Stop);
                } else {
                    self.realtime(realtime::FEED_HOLD);
                    self.stop_after_hold = self.live.as_ref().map(|l| l.reports);
                }
            }
            let reset = ui
                .button("Reset")
                .on_hover_text("soft reset at once (Ctrl-X): motion stops, position may be lost");
            if reset.clicked() {
                self.realtime(realtime::RESET);
            }
            if ui.button("Check mode").clicked() {
                self.run(Purpose::Plain, commands::check_mode());
            }
            if ui.button("Flood").clicked() {
                self.realtime(realtime::FLOOD_TOGGLE);
            }
            if ui.button("Mist").clicked() {
                self.realtime(realtime::MIST_TOGGLE);
            }
        });
    }

    fn overrides(&mut self, ui: &mut egui::Ui, live: &LiveState) {
        let o = live.overrides();
        egui::Grid::new("machine-overrides")
            .num_columns(2)
            .show(ui, |ui| {
                for (name, value, buttons) in [
                    ("Feed", o.feed, &FEED_BUTTONS[..]),
                    ("Rapid", o.rapid, &RAPID_BUTTONS[..]),
                    ("Spindle", o.spindle, &SPINDLE_BUTTONS[..]),
                ] {
                    ui.label(format!("{name} override {value} %"));
                    ui.horizontal(|ui| {
                        for (label, byte) in buttons {
                            // The group's name is in the accessible label, the button shows
                            // only the change.
                            let short = label.trim_start_matches(name).trim();
                            let b = ui.button(short).accessible_name(*label);
                            if b.clicked() {
                                self.realtime(*byte);
                            }
                        }
                    });
                    ui.end_row();
                }
            });
    }

    /// The direction a jog key holds down, when keyboard jogging is allowed this frame;
    /// the keys' presses are taken so nothing else (a scroll area) acts on them.
    fn keyboard_jog(&self, ui: &egui::Ui) -> Option<JogDir> {
        if !self.jog.keyboard
            || !self.connected()
            || self.streaming()
            || ui.ctx().egui_wants_keyboard_input()
        {
            return None;
        }
        ui.input_mut(|i| {
            let mut held = None;
            for (key, dir) in JOG_KEYS {
                i.consume_key(egui::Modifiers::NONE, key);
                if held.is_none() && i.key_down(key) {
                    held = Some(dir);
                }
            }
            held
        })
    }

    fn jog_pad(&mut self, ui: &mut egui::Ui, key_held: Option<JogDir>) {
        let enabled = !self.streaming();
        let mut pointer_held = None;
        let mut clicked = None;
        ui.horizontal(|ui| {
            ui.label("Step");
            for s in STEPS {
                let text = format!("{} mm", crate::control::commands::fmt_num(s));
                ui.selectable_value(&mut self.jog.step, s, text);
            }
        });
        ui.horizontal(|ui| {
            let label = ui.label("Jog feed");
            ui.add(
                egui::DragValue::new(&mut self.jog.feed)
                    .range(1.0..=self.machine.max_feed.max(1.0))
                    .suffix(" mm/min"),
            )
            .labelled_by(label.id);
            ui.checkbox(&mut self.jog.keyboard, "Keyboard jog")
                .on_hover_text("arrows jog X and Y, Page Up/Down jog Z");
        });
        ui.add_enabled_ui(enabled, |ui| {
            egui::Grid::new("machine-jog").show(ui, |ui| {
                // X−/X+ around Y±, Z± on the right: the pad as on a pendant.
                let layout: [[Option<JogDir>; 4]; 3] = [
                    [None, Some(JogDir::ALL[2]), None, Some(JogDir::ALL[4])],
                    [Some(JogDir::ALL[1]), None, Some(JogDir::ALL[0]), None],
                    [None, Some(JogDir::ALL[3]), None, Some(JogDir::ALL[5])],
                ];
                for row in layout {
                    for cell in row {
                        match cell {
                            Some(dir) => {
                                // Sensing drags too keeps the press "down on" the button
                                // past egui's longest click, for as long as it is held.
                                let button = egui::Button::new(dir.label())
                                    .sense(egui::Sense::click_and_drag());
                                let b = ui.add_sized([44.0, 32.0], button);
                                if b.is_pointer_button_down_on() {
                                    pointer_held = Some(dir);
                                }
                                if b.clicked() {
                                    clicked = Some(dir);
                                }
                            }
                            None => {
                                ui.label("");
                            }
                        }
                    }
                    ui.end_row();
                }
            });
        });
        let held = pointer_held
            .map(|d| (d, Source::Pointer))
            .or(key_held.map(|d| (d, Source::Key)));
        for a in self.jog.update(held, clicked, Instant::now()) {
            self.jog_action(a);
        }
    }

    fn mdi(&mut self, ui: &mut egui::Ui) {
        let rows = ui.text_style_height(&egui::TextStyle::Monospace);
        egui::ScrollArea::vertical()
            .id_salt("machine-console")
            .max_height(rows * 10.0)
            .stick_to_bottom(true)
            .auto_shrink([false, true])
            .show(ui, |ui| {
                for (who, text) in self.console.lines() {
                    let t = egui::RichText::new(match who {
                        Speaker::Sent => format!("> {text}"),
                        _ => text.clone(),
                    })
                    .monospace();
                    let t = match who {
                        Speaker::Problem => t.color(ui.visuals().error_fg_color),
                        Speaker::Sent => t.strong(),
                        Speaker::Controller => t,
                    };
                    ui.label(t);
                }
            });
        ui.horizontal(|ui| {
            let label = ui.label("MDI");
            let field = ui
                .add(
                    egui::TextEdit::singleline(&mut self.console.line)
                        .desired_width(220.0)
                        .hint_text("a G-code line or $ command"),
                )
                .labelled_by(label.id);
            let enter = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if field.has_focus() {
                let (up, down) = ui.input_mut(|i| {
                    (
                        i.consume_key(egui::Modifiers::NONE, egui::Key::ArrowUp),
                        i.consume_key(egui::Modifiers::NONE, egui::Key::ArrowDown),
                    )
                });
                if up {
                    self.console.older();
                } else if down {
                    self.console.newer();
                }
            }
            let send = ui.button("Send").clicked();
            if enter || send {
                if let Some(line) = self.console.submit() {
                    self.run_checked(Purpose::Quiet, commands::mdi(&line));
                }
                field.request_focus();
            }
        });
    }

    fn settings_ui(&mut self, ui: &mut egui::Ui, live: &LiveState) {
        match self.settings.show(ui, &live.settings) {
            Some(SettingsRequest::Read) => {
                self.run(Purpose::Quiet, commands::report(Report::Settings));
            }
            Some(SettingsRequest::Write(list)) => {
                self.run_checked(Purpose::WriteSettings, commands::write_settings(&list));
            }
            Some(SettingsRequest::Refused(e)) => self.say(Level::Error, e.to_string()),
            None => {}
        }
    }

    fn recent_messages(&self, ui: &mut egui::Ui) {
        let start = self.messages.len().saturating_sub(3);
        for (level, text) in &self.messages[start..] {
            let color = match level {
                Level::Info => ui.visuals().text_color(),
                Level::Warning => ui.visuals().warn_fg_color,
                Level::Error => ui.visuals().error_fg_color,
            };
            ui.colored_label(color, text);
        }
    }
}

/// Opens a session on `target`: the simulated machine (started here, on an in-memory
/// link, with [`simulated_world`] to probe) or a serial port.
fn open(target: &Target, machine: &Machine, baud: u32, speed: f64) -> Result<Connection> {
    match target {
        Target::Simulated => {
            let mut cfg = EmulatorConfig::for_machine(machine);
            // As a Grbl with homing enabled: locked in alarm at power-up until homed.
            cfg.homing_lock = true;
            let (emu, link) =
                emulator::spawn_in_memory(machine, cfg, Some(simulated_world(machine)), speed);
            let handle = SessionHandle::spawn(Box::new(link), SessionConfig::default())
                .map_err(|e| e.context("the simulated machine did not answer"))?;
            Ok(Connection {
                handle,
                emulator: Some(emu),
                name: format!("simulated {}", machine.name),
            })
        }
        Target::Port(path) => {
            let link = SerialLink::open(path, baud)?;
            let handle = SessionHandle::spawn(Box::new(link), SessionConfig::default())
                .map_err(|e| e.context(format!("connecting to {path}")))?;
            Ok(Connection {
                handle,
                emulator: None,
                name: format!("{path} at {baud} baud"),
            })
        }
    }
}

/// What the simulated machine's probe touches: a flat work surface at the height of the
/// emulator's default work zero (the stock's top is work Z0), over the whole table.
pub fn simulated_world(machine: &Machine) -> ProbeWorld {
    let z0 = emulator::runner::default_g54(machine).z;
    ProbeWorld {
        surface: Some(Surface::Plane {
            z0,
            dzdx: 0.0,
            dzdy: 0.0,
        }),
        ..ProbeWorld::default()
    }
}

/// True when nothing moves: a complete hold, idle, or locked.
fn at_rest(live: &LiveState) -> bool {
    matches!(
        live.state(),
        Some(MachineState::Hold(0) | MachineState::Idle | MachineState::Alarm)
    )
}

/// A coordinate for the DRO (no "-0.000").
fn coordinate(v: f64) -> String {
    let v = if v.abs() < 5e-4 { 0.0 } else { v };
    format!("{v:.3}")
}

/// The colour a machine state is shown in.
pub fn state_color(s: MachineState) -> egui::Color32 {
    use egui::Color32 as C;
    match s {
        MachineState::Idle => C::from_rgb(46, 125, 50),
        MachineState::Run => C::from_rgb(21, 101, 192),
        MachineState::Hold(_) | MachineState::Tool => C::from_rgb(239, 108, 0),
        MachineState::Jog => C::from_rgb(0, 131, 143),
        MachineState::Alarm => C::from_rgb(198, 40, 40),
        MachineState::Door(_) => C::from_rgb(173, 20, 87),
        MachineState::Home => C::from_rgb(106, 27, 154),
        MachineState::Check => C::from_rgb(93, 64, 55),
        MachineState::Sleep => C::from_rgb(84, 110, 122),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_read_without_negative_zero() {
        assert_eq!(coordinate(-0.0001), "0.000");
        assert_eq!(coordinate(-12.3456), "-12.346");
    }

    #[test]
    fn every_state_has_its_own_colour() {
        use MachineState as S;
        let states = [
            S::Idle,
            S::Run,
            S::Hold(0),
            S::Jog,
            S::Alarm,
            S::Door(0),
            S::Home,
            S::Check,
        ];
        for (i, a) in states.iter().enumerate() {
            for b in &states[i + 1..] {
                assert_ne!(state_color(*a), state_color(*b), "{a} and {b}");
            }
        }
    }

    #[test]
    fn the_simulated_probe_touches_at_the_default_work_zero() {
        let m = Machine::load("grbl-3018").unwrap();
        let w = simulated_world(&m);
        let z = emulator::runner::default_g54(&m).z;
        assert_eq!(w.height(glam::DVec2::new(-150.0, -90.0)), Some(z));
    }
}
