//! The machine tab of the window: the machine panel (connection, DRO, jog, MDI,
//! settings), the stream of the program in view, and the probe dialogs, all on the one
//! session the machine panel holds.

use super::machine::{simulated_setter, MachinePanel, Target};
use super::probe_panel::ProbePanel;
use super::stream_panel::{StreamPanel, ToolSetterSpot};
use crate::control::probe::ProbeParams;
use crate::machine::Machine;
use glam::DVec3;
use std::sync::mpsc::{channel, Receiver};

/// The program the window shows, as the machine tab streams it.
#[derive(Debug, Clone, Copy)]
pub struct ProgramRef<'a> {
    /// Changes whenever the text changes (the tab re-checks the program then).
    pub generation: u64,
    pub name: &'a str,
    pub text: &'a str,
}

/// What the stream panel was made for: the program's generation and the machine's name.
type StreamKey = (u64, String);

/// The machine tab's state.
pub struct MachineTab {
    pub panel: MachinePanel,
    pub probe: ProbePanel,
    /// The stream of the program in view, once checked and planned.
    pub stream: Option<StreamPanel>,
    stream_key: Option<StreamKey>,
    /// A stream panel being checked and planned on a worker thread.
    pending: Option<(StreamKey, Receiver<StreamPanel>)>,
    probe_machine: String,
}

impl Default for MachineTab {
    fn default() -> Self {
        let panel = MachinePanel::new();
        let probe = ProbePanel::new(panel.machine());
        let probe_machine = panel.machine().name.clone();
        MachineTab {
            panel,
            probe,
            stream: None,
            stream_key: None,
            pending: None,
            probe_machine,
        }
    }
}

impl MachineTab {
    /// Keeps the session's events current; call every frame, shown or not.
    pub fn poll(&mut self, ctx: &egui::Context, program: Option<ProgramRef<'_>>) {
        self.panel.poll(ctx);
        self.follow_program(program);
        if let Some((key, rx)) = &self.pending {
            if let Ok(mut panel) = rx.try_recv() {
                panel.set_tool_setter(self.tool_setter());
                self.stream_key = Some(key.clone());
                self.stream = Some(panel);
                self.pending = None;
            }
        }
        let machine = self.panel.machine();
        if machine.name != self.probe_machine {
            self.probe = ProbePanel::new(machine);
            self.probe_machine = machine.name.clone();
        }
    }

    /// Re-checks the program on a worker when it or the machine changed, unless a stream
    /// of the old one is running (that one is kept until it ends).
    fn follow_program(&mut self, program: Option<ProgramRef<'_>>) {
        let Some(p) = program else {
            if !self.is_streaming() {
                self.stream = None;
                self.stream_key = None;
            }
            return;
        };
        let key: StreamKey = (p.generation, self.panel.machine().name.clone());
        let current = self.stream_key.as_ref() == Some(&key)
            || self.pending.as_ref().is_some_and(|(k, _)| *k == key);
        if current || self.is_streaming() {
            return;
        }
        let (name, text, machine) = (
            p.name.to_string(),
            p.text.to_string(),
            self.panel.machine().clone(),
        );
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let _ = tx.send(StreamPanel::new(name, &text, &machine));
        });
        self.pending = Some((key, rx));
    }

    /// True while a program streams (or waits at a tool change).
    pub fn is_streaming(&self) -> bool {
        self.stream.as_ref().is_some_and(|s| s.is_running())
    }

    /// The source line the stream is at, for the G-code view.
    pub fn current_line(&self) -> Option<usize> {
        self.stream.as_ref().and_then(|s| s.current_line())
    }

    /// The tool's live position in work coordinates, for the 3D view.
    pub fn tool_position(&self) -> Option<DVec3> {
        self.panel.tool_position()
    }

    /// Where the tool setter is: the simulated machine has one (its reference tool is the
    /// one fitted at the start, of length zero); a real machine's is not known yet.
    fn tool_setter(&self) -> Option<ToolSetterSpot> {
        if !matches!(self.panel.target, Target::Simulated) {
            return None;
        }
        Some(simulated_spot(self.panel.machine()))
    }

    /// Draws the tab.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        egui::ScrollArea::vertical()
            .id_salt("machine-tab")
            .show(ui, |ui| {
                self.panel.show_inline(ui);
                if !self.panel.connected() {
                    return;
                }
                let (handle, events) = (self.panel.handle(), self.panel.events());
                ui.separator();
                egui::CollapsingHeader::new("Run program")
                    .default_open(true)
                    .show(ui, |ui| match &mut self.stream {
                        Some(s) => s.show(ui, handle, events),
                        None if self.pending.is_some() => {
                            ui.horizontal(|ui| {
                                ui.spinner();
                                ui.label("checking the program…");
                            });
                        }
                        None => {
                            ui.label("No program: post the job or open a G-code file.");
                        }
                    });
                egui::CollapsingHeader::new("Probe")
                    .default_open(false)
                    .show(ui, |ui| self.probe.show(ui, handle, events));
            });
    }
}

/// The tool setter of the simulated machine as the stream panel measures on it.
fn simulated_spot(machine: &Machine) -> ToolSetterSpot {
    let setter = simulated_setter(machine);
    let (_, hi) = machine.envelope();
    ToolSetterSpot {
        xy: setter.center,
        safe_z: hi.z - 1.0,
        reference: Some(setter.top),
        params: ProbeParams::default(),
    }
}
