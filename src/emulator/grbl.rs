//! The simulated controller itself, free of I/O: bytes and time in, bytes out.

use super::surface::ProbeWorld;
use super::{LineExecutor, MotionModel};
use crate::control::protocol::{realtime, MachineState, Overrides, StatusReport};
use crate::machine::Machine;
use crate::sim::ExecutedBlock;
use crate::toolpath::{ArcGeometry, Move, ProbeKind};
use glam::DVec3;
use std::collections::{BTreeMap, VecDeque};

/// How the emulated controller is built.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// RX buffer (bytes); what overflows it is dropped silently, as on Grbl.
    pub rx_buffer: usize,
    /// Line buffer (characters, including the terminating one): longer lines get
    /// `error:11`.
    pub line_buffer: usize,
    /// Time Grbl takes to parse and plan one line (s of emulator time).
    pub line_time: f64,
    /// Version shown in the banner and `$I`.
    pub version: String,
    /// Start in alarm (homing required), as Grbl does with `$22=1` at power-up.
    pub homing_lock: bool,
    /// `$10` status report mask: 1 = MPos (else WPos), 2 = buffer state.
    pub status_mask: u8,
    /// Where the tool is at start (machine coordinates).
    pub start_position: DVec3,
    /// Soft limits from the machine envelope (`$20`).
    pub soft_limits: bool,
    /// Homing seek rate (mm/min, `$25`).
    pub homing_rate: f64,
    /// What the probe can touch (machine coordinates).
    pub probe: ProbeWorld,
}

impl EmulatorConfig {
    /// Grbl 1.1h defaults for `machine`: 128-byte RX buffer, 80-character lines, status
    /// with machine position and buffer state, soft limits on, tool at the home corner.
    pub fn for_machine(machine: &Machine) -> Self {
        let rx = machine.serial.map(|s| s.rx_buffer).unwrap_or(128);
        let lb = machine.serial.map(|s| s.max_line_length).unwrap_or(80);
        let (_, hi) = machine.envelope();
        EmulatorConfig {
            rx_buffer: rx,
            line_buffer: lb,
            line_time: 0.0,
            version: "1.1h".into(),
            homing_lock: false,
            status_mask: 3,
            start_position: hi,
            soft_limits: true,
            homing_rate: 500.0,
            probe: ProbeWorld::default(),
        }
    }
}

/// Faults to inject, for tests of the sender.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultPlan {
    /// Drop the n-th ordinary (not real-time) byte received, counting from 0.
    pub drop_byte: Option<u64>,
    /// Replace the n-th ordinary byte with another.
    pub corrupt_byte: Option<(u64, u8)>,
    /// Hold back the answer to the n-th line (from 0) for this many seconds; the
    /// controller reads nothing more meanwhile (motion goes on).
    pub delay_answer: Option<(u64, f64)>,
    /// Reset by itself (a power glitch: banner, then alarm) once this many lines were
    /// answered.
    pub reset_after: Option<u64>,
    /// Drop the link once this many lines were answered.
    pub disconnect_after: Option<u64>,
    /// Drop the n-th byte sent to the host (controller to host), counting from 0.
    pub drop_output_byte: Option<u64>,
    /// Replace the n-th byte sent to the host with another.
    pub corrupt_output_byte: Option<(u64, u8)>,
    /// Never send the answer (`ok` or `error:N`) to the n-th line (from 0): an answer lost
    /// on the wire while the controller goes on.
    pub lose_answer: Option<u64>,
    /// Raise `ALARM:code` once this many lines were answered, as a hard limit does
    /// (`limits.c`: motion stops at once, the buffer is flushed, nothing but a reset is
    /// taken until then).
    pub alarm_after: Option<(u64, u8)>,
}

/// One kind of injected fault, for accounting which of a [`FaultPlan`]'s faults fired.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultKind {
    /// A host-to-controller byte dropped.
    DropByte,
    /// A host-to-controller byte corrupted.
    CorruptByte,
    /// An answer held back.
    DelayAnswer,
    /// A power glitch reset.
    Reset,
    /// The link dropped.
    Disconnect,
    /// A controller-to-host byte dropped.
    DropOutputByte,
    /// A controller-to-host byte corrupted.
    CorruptOutputByte,
    /// An answer never sent.
    LoseAnswer,
    /// An alarm raised.
    Alarm,
}

/// One canon move the controller completed, as the interpreter produced it (canon frame).
#[derive(Debug, Clone, PartialEq)]
pub struct ExecutedMove {
    /// 1-based count of the line (received since start) that produced it.
    pub line: u64,
    pub mv: Move,
    /// Motion time at which it finished (s; see [`Grbl::motion_time`]).
    pub end_time: f64,
}

#[derive(Debug)]
struct InMotion {
    tag: u64,
    line: u64,
    mv: Move,
    blocks_left: usize,
}

#[derive(Debug)]
enum Work {
    /// Canon of a line still to be planned; `dwell` lines answer only when done.
    Moves {
        queue: VecDeque<Move>,
        wait: bool,
    },
    Homing {
        until: f64,
    },
}

/// The emulated Grbl.
pub struct Grbl {
    cfg: EmulatorConfig,
    machine: Machine,
    exec: Box<dyn LineExecutor>,
    motion: Box<dyn MotionModel>,
    faults: FaultPlan,
    /// The faults of the plan that have fired, in order.
    fired: Vec<FaultKind>,
    /// Bytes handed to the host so far (for the output faults).
    tx_count: u64,
    state: MachineState,
    check_mode: bool,
    rx: VecDeque<u8>,
    rx_count: u64,
    dropped: u64,
    next_line_at: f64,
    work: Option<Work>,
    line_count: u64,
    answered: u64,
    held_answer: Option<(f64, String)>,
    in_motion: VecDeque<InMotion>,
    timeline: VecDeque<ExecutedBlock>,
    drained: Vec<ExecutedBlock>,
    tag: u64,
    now: f64,
    motion_time: f64,
    position: DVec3,
    out: Vec<u8>,
    status_pending: bool,
    reports: u64,
    overrides: Overrides,
    overrides_changed: bool,
    spindle_rpm: f64,
    spindle_on: bool,
    flood: bool,
    mist: bool,
    settings: BTreeMap<u16, String>,
    startup_lines: [String; 2],
    log: Vec<ExecutedMove>,
    disconnect: bool,
    max_planned: usize,
    starved: u64,
    starved_s: f64,
    idle_since: Option<f64>,
    was_busy: bool,
    first_motion: Option<f64>,
    occupancy: (f64, f64),
    /// A hard or soft limit: nothing but a reset is taken ("Reset to continue").
    critical: bool,
    /// The probe cycle of the line in progress: kind, trigger point (machine) if the
    /// input changed, and where the motion ends.
    probing: Option<(ProbeKind, Option<DVec3>, DVec3)>,
    /// The last probe result for `$#` and `[PRB:]` (machine coordinates).
    last_probe: (DVec3, bool),
    /// How much longer the fitted tool is than the reference tool (mm): the tip is this
    /// far below the controlled point.
    tool_offset: f64,
    last_wco_sent: Option<DVec3>,
    /// While held: the motion time at which the tool comes to rest.
    hold_until: Option<f64>,
}

fn grbl_settings(m: &Machine, cfg: &EmulatorConfig) -> BTreeMap<u16, String> {
    let f = |v: f64| format!("{v:.3}");
    let travel = |a: &crate::machine::AxisLimits| f(a.max - a.min);
    let mut s = BTreeMap::new();
    for (k, v) in [
        (0, "10".to_string()),
        (1, "25".into()),
        (2, "0".into()),
        (3, "0".into()),
        (4, "0".into()),
        (5, "0".into()),
        (6, "0".into()),
        (10, cfg.status_mask.to_string()),
        (11, f(m.junction_deviation)),
        (12, "0.002".into()),
        (13, "0".into()),
        (20, u8::from(cfg.soft_limits).to_string()),
        (21, "0".into()),
        (22, "1".into()),
        (23, "0".into()),
        (24, "25.000".into()),
        (25, f(cfg.homing_rate)),
        (26, "250".into()),
        (27, "1.000".into()),
        (30, format!("{:.0}", m.spindle.max_rpm)),
        (31, format!("{:.0}", m.spindle.min_rpm)),
        (32, "0".into()),
        (100, "800.000".into()),
        (101, "800.000".into()),
        (102, "800.000".into()),
        (110, f(m.x.max_rate)),
        (111, f(m.y.max_rate)),
        (112, f(m.z.max_rate)),
        (120, f(m.x.acceleration)),
        (121, f(m.y.acceleration)),
        (122, f(m.z.acceleration)),
        (130, travel(&m.x)),
        (131, travel(&m.y)),
        (132, travel(&m.z)),
    ] {
        s.insert(k, v);
    }
    s
}

/// Moves `mv` by `d` (canon frame to machine coordinates).
fn offset_move(mv: &Move, d: DVec3) -> Move {
    let mut m = mv.clone();
    match &mut m {
        Move::Rapid { to } | Move::Linear { to, .. } => *to += d,
        Move::Arc { to, center, .. } => {
            *to += d;
            *center += d;
        }
        Move::Cycle(c) => {
            c.at += d.truncate();
            c.clear_z += d.z;
            c.retract_z += d.z;
            c.bottom_z += d.z;
            c.end_z += d.z;
        }
        _ => {}
    }
    m
}

fn needs_sync(mv: &Move) -> bool {
    matches!(
        mv,
        Move::Dwell { .. } | Move::Spindle { .. } | Move::Coolant(_) | Move::ToolChange { .. }
    )
}

impl Grbl {
    /// A controller for `machine` with the given interpreter and planner.
    pub fn new(
        machine: &Machine,
        cfg: EmulatorConfig,
        exec: Box<dyn LineExecutor>,
        mut motion: Box<dyn MotionModel>,
    ) -> Grbl {
        motion.reset(cfg.start_position);
        let mut g = Grbl {
            settings: grbl_settings(machine, &cfg),
            machine: machine.clone(),
            state: if cfg.homing_lock {
                MachineState::Alarm
            } else {
                MachineState::Idle
            },
            position: cfg.start_position,
            cfg,
            exec,
            motion,
            faults: FaultPlan::default(),
            fired: Vec::new(),
            tx_count: 0,
            check_mode: false,
            rx: VecDeque::new(),
            rx_count: 0,
            dropped: 0,
            next_line_at: 0.0,
            work: None,
            line_count: 0,
            answered: 0,
            held_answer: None,
            in_motion: VecDeque::new(),
            timeline: VecDeque::new(),
            drained: Vec::new(),
            tag: 0,
            now: 0.0,
            motion_time: 0.0,
            out: Vec::new(),
            status_pending: false,
            reports: 0,
            overrides: Overrides::default(),
            overrides_changed: false,
            spindle_rpm: 0.0,
            spindle_on: false,
            flood: false,
            mist: false,
            startup_lines: [String::new(), String::new()],
            log: Vec::new(),
            disconnect: false,
            max_planned: 0,
            starved: 0,
            starved_s: 0.0,
            idle_since: None,
            was_busy: false,
            first_motion: None,
            occupancy: (0.0, 0.0),
            critical: false,
            probing: None,
            last_probe: (DVec3::ZERO, false),
            tool_offset: 0.0,
            last_wco_sent: None,
            hold_until: None,
        };
        let p = g.canon_position();
        g.exec.reset(p);
        g.banner();
        g
    }

    /// Sets the faults to inject.
    pub fn set_faults(&mut self, f: FaultPlan) {
        self.faults = f;
    }
    /// The faults of the plan that have fired so far, in order.
    pub fn faults_fired(&self) -> &[FaultKind] {
        &self.fired
    }
    /// Fits a tool `offset` mm longer than the reference tool (a manual tool change).
    pub fn set_tool_offset(&mut self, offset: f64) {
        self.tool_offset = offset;
    }
    /// The fitted tool's offset (see [`Grbl::set_tool_offset`]).
    pub fn tool_offset(&self) -> f64 {
        self.tool_offset
    }
    /// Where the tool tip is (machine coordinates).
    pub fn tip(&self) -> DVec3 {
        self.current_position() - DVec3::new(0.0, 0.0, self.tool_offset)
    }
    /// What the probe can touch.
    pub fn set_probe_world(&mut self, w: ProbeWorld) {
        self.cfg.probe = w;
    }
    /// The moves executed so far.
    pub fn log(&self) -> &[ExecutedMove] {
        &self.log
    }
    /// Takes the log.
    pub fn take_log(&mut self) -> Vec<ExecutedMove> {
        std::mem::take(&mut self.log)
    }
    /// Current state.
    pub fn state(&self) -> MachineState {
        self.state
    }
    /// Machine position.
    pub fn position(&self) -> DVec3 {
        self.position
    }
    /// Bytes dropped because the RX buffer was full.
    pub fn dropped_bytes(&self) -> u64 {
        self.dropped
    }
    /// Bytes waiting in the RX buffer.
    pub fn rx_used(&self) -> usize {
        self.rx.len()
    }
    /// Most planner blocks ever planned at once.
    pub fn max_planned(&self) -> usize {
        self.max_planned
    }
    /// Planner starvation: how often motion stopped for want of blocks and then resumed
    /// (the planner ran empty in mid-program), and the motion time lost (s). Dwells and
    /// other synchronising lines empty the planner by design and count too.
    pub fn starvation(&self) -> (u64, f64) {
        (self.starved, self.starved_s)
    }
    /// Emulator motion time at which the first block started.
    pub fn first_motion_start(&self) -> Option<f64> {
        self.first_motion
    }
    /// Emulator motion time (the clock motion runs on: stops in a hold, scaled by the
    /// feed override).
    pub fn motion_time(&self) -> f64 {
        self.motion_time
    }
    /// Blocks planned now.
    pub fn planned(&self) -> usize {
        self.motion.planned()
    }
    /// Lines answered so far.
    pub fn answered(&self) -> u64 {
        self.answered
    }
    /// Emulator time.
    pub fn now(&self) -> f64 {
        self.now
    }
    /// True once a disconnect fault fired: the runner must drop the link.
    pub fn wants_disconnect(&self) -> bool {
        self.disconnect
    }
    /// The host opens the port again after a disconnect: as on an Arduino-based Grbl, the
    /// DTR line resets the controller (banner; the position is kept, as at rest).
    pub fn reconnect(&mut self) {
        self.disconnect = false;
        let alarm = matches!(
            self.state,
            MachineState::Run | MachineState::Jog | MachineState::Home
        );
        self.soft_reset(alarm.then_some(3));
    }
    /// True when nothing moves and nothing waits (planner empty, no line in progress).
    pub fn is_quiet(&self) -> bool {
        self.work.is_none()
            && self.motion.planned() == 0
            && self.timeline.is_empty()
            && self.rx.is_empty()
            && self.held_answer.is_none()
    }
    /// Takes the bytes to send to the host (with the plan's output faults applied).
    pub fn take_output(&mut self) -> Vec<u8> {
        let out = std::mem::take(&mut self.out);
        let (drop, corrupt) = (
            self.faults.drop_output_byte,
            self.faults.corrupt_output_byte,
        );
        if drop.is_none() && corrupt.is_none() {
            self.tx_count += out.len() as u64;
            return out;
        }
        let mut kept = Vec::with_capacity(out.len());
        for b in out {
            let i = self.tx_count;
            self.tx_count += 1;
            if drop == Some(i) {
                self.fired.push(FaultKind::DropOutputByte);
                continue;
            }
            match corrupt {
                Some((k, c)) if k == i => {
                    self.fired.push(FaultKind::CorruptOutputByte);
                    kept.push(c);
                }
                _ => kept.push(b),
            }
        }
        kept
    }

    fn say(&mut self, s: &str) {
        self.out.extend_from_slice(s.as_bytes());
        self.out.extend_from_slice(b"\r\n");
    }

    fn banner(&mut self) {
        let v = self.cfg.version.clone();
        self.say("");
        self.say(&format!("Grbl {v} ['$' for help]"));
        if self.state == MachineState::Alarm {
            self.say("[MSG:'$H'|'$X' to unlock]");
        }
    }

    fn canon_position(&self) -> DVec3 {
        self.position - self.exec.frame_origin()
    }

    fn rx_free(&self) -> usize {
        self.cfg.rx_buffer.saturating_sub(self.rx.len())
    }

    /// Bytes from the host at time `now`.
    pub fn receive(&mut self, now: f64, bytes: &[u8]) {
        self.advance(now);
        for &b in bytes {
            if realtime::is_realtime(b) {
                self.realtime(b);
                continue;
            }
            let i = self.rx_count;
            self.rx_count += 1;
            if self.faults.drop_byte == Some(i) {
                self.fired.push(FaultKind::DropByte);
                continue;
            }
            let b = match self.faults.corrupt_byte {
                Some((k, c)) if k == i => {
                    self.fired.push(FaultKind::CorruptByte);
                    c
                }
                _ => b,
            };
            if self.rx.len() < self.cfg.rx_buffer {
                self.rx.push_back(b);
            } else {
                self.dropped += 1;
            }
        }
        self.advance(now);
    }

    fn realtime(&mut self, b: u8) {
        use MachineState as S;
        if (self.critical || self.state == S::Sleep) && b != realtime::RESET {
            // protocol.c: after a hard/soft limit Grbl loops until reset; asleep, likewise.
            return;
        }
        match b {
            // Status requests are not answered during homing (`protocol.c`, `limits.c`).
            realtime::STATUS if self.state == S::Home => {}
            realtime::STATUS => self.status_pending = true,
            realtime::FEED_HOLD => match self.state {
                S::Run => self.start_hold(),
                S::Idle => self.state = S::Hold(0),
                S::Jog => self.cancel_jog(),
                _ => {}
            },
            realtime::CYCLE_START => {
                // Resumes only a hold that is complete (protocol.c: SUSPEND_HOLD_COMPLETE).
                if matches!(self.state, S::Hold(0) | S::Door(0)) {
                    self.hold_until = None;
                    self.state = S::Idle;
                    self.update_state();
                }
            }
            realtime::RESET => {
                let alarm = matches!(self.state, S::Run | S::Jog | S::Home);
                self.soft_reset(alarm.then_some(3));
            }
            realtime::SAFETY_DOOR if !matches!(self.state, S::Alarm | S::Check | S::Sleep) => {
                // Without a door switch the door reads closed again at once: Door:0, and
                // cycle start resumes (protocol.c, EXEC_SAFETY_DOOR).
                self.say("[MSG:Check Door]");
                if self.state == S::Jog {
                    self.cancel_jog();
                } else {
                    self.state = S::Door(0);
                }
            }
            realtime::JOG_CANCEL if self.state == S::Jog => self.cancel_jog(),
            0x90..=0x9D => {
                let o = &mut self.overrides;
                let step = |v: &mut u16, d: i32| *v = (*v as i32 + d).clamp(10, 200) as u16;
                match b {
                    0x90 => o.feed = 100,
                    0x91 => step(&mut o.feed, 10),
                    0x92 => step(&mut o.feed, -10),
                    0x93 => step(&mut o.feed, 1),
                    0x94 => step(&mut o.feed, -1),
                    0x95 => o.rapid = 100,
                    0x96 => o.rapid = 50,
                    0x97 => o.rapid = 25,
                    0x99 => o.spindle = 100,
                    0x9A => step(&mut o.spindle, 10),
                    0x9B => step(&mut o.spindle, -10),
                    0x9C => step(&mut o.spindle, 1),
                    0x9D => step(&mut o.spindle, -1),
                    _ => {}
                }
                self.overrides_changed = true;
                if b <= 0x97 {
                    self.apply_motion_overrides();
                }
            }
            realtime::FLOOD_TOGGLE => {
                self.flood = !self.flood;
                self.overrides_changed = true;
            }
            realtime::MIST_TOGGLE => {
                self.mist = !self.mist;
                self.overrides_changed = true;
            }
            _ => {}
        }
    }

    /// A feed hold in motion: the planner decelerates to rest along the path (Hold:1) and
    /// the machine waits there (Hold:0) for cycle start.
    fn start_hold(&mut self) {
        self.progress_motion();
        let (until, split) = self.motion.hold(self.motion_time);
        let mut pieces = Vec::new();
        self.motion.drain_into(&mut pieces);
        for tag in pieces.iter().map(|b| b.tag).chain(split) {
            if let Some(m) = self.in_motion.iter_mut().find(|m| m.tag == tag) {
                m.blocks_left += 1;
            }
        }
        self.timeline.extend(pieces);
        self.hold_until = Some(until);
        self.state = MachineState::Hold(1);
    }

    /// Re-plans the buffer at the current feed and rapid overrides (planner.c
    /// `plan_update_velocity_profile_parameters`): the block running now is split where
    /// the tool is, so its line is counted as one more block.
    fn apply_motion_overrides(&mut self) {
        self.progress_motion();
        let (f, r) = (self.overrides.feed, self.overrides.rapid);
        self.motion.set_overrides(self.motion_time, f, r);
        let mut split = Vec::new();
        self.motion.drain_into(&mut split);
        for b in &split {
            if let Some(m) = self.in_motion.iter_mut().find(|m| m.tag == b.tag) {
                m.blocks_left += 1;
            }
        }
        self.timeline.extend(split);
    }

    fn cancel_jog(&mut self) {
        // Stop where the tool is, forget the rest of the jog.
        let p = self.current_position();
        self.position = p;
        self.motion.reset(p);
        self.timeline.clear();
        self.in_motion.clear();
        self.work = None;
        self.state = MachineState::Idle;
        // protocol.c: after a jog cancel the parser's position is synced to the machine's.
        let canon = p - self.exec.frame_origin();
        self.exec.set_position(canon);
    }

    fn soft_reset(&mut self, alarm: Option<u8>) {
        self.critical = false;
        self.hold_until = None;
        self.probing = None;
        let p = self.current_position();
        self.position = p;
        self.motion.reset(p);
        self.timeline.clear();
        self.in_motion.clear();
        self.work = None;
        self.rx.clear();
        self.held_answer = None;
        self.check_mode = false;
        self.spindle_on = false;
        self.flood = false;
        self.mist = false;
        self.overrides = Overrides::default();
        let cp = self.canon_position();
        self.exec.reset(cp);
        let cp = self.position - self.exec.frame_origin();
        self.exec.set_position(cp);
        if let Some(a) = alarm {
            self.say(&format!("ALARM:{a}"));
            self.state = MachineState::Alarm;
        } else if self.state != MachineState::Alarm {
            self.state = MachineState::Idle;
        }
        self.banner();
    }

    fn current_position(&self) -> DVec3 {
        if let Some(b) = self.timeline.front() {
            if b.end_time > self.motion_time {
                return b.position_at(self.motion_time);
            }
        }
        if self.motion.planned() > 0 {
            self.motion.position_at(self.motion_time)
        } else {
            self.position
        }
    }

    /// Runs the controller up to emulator time `now`.
    pub fn advance(&mut self, now: f64) {
        let dt = (now - self.now).max(0.0);
        self.now = now.max(self.now);
        let moving = matches!(
            self.state,
            MachineState::Run | MachineState::Jog | MachineState::Idle | MachineState::Hold(1)
        );
        if moving {
            // Overrides act on the planner's speeds (set_overrides), not on the clock.
            if !self.motion_idle() {
                self.occupancy.0 += self.motion.planned() as f64 * dt;
                self.occupancy.1 += dt;
            }
            self.motion_time += dt;
            if let Some(t) = self.hold_until {
                // Decelerating to the hold point; motion waits there for cycle start.
                self.motion_time = self.motion_time.min(t);
            }
        }
        if self.critical || self.state == MachineState::Sleep {
            return;
        }
        for _ in 0..10_000 {
            self.progress_motion();
            if let Some((at, _)) = &self.held_answer {
                if self.now >= *at {
                    let (_, text) = self.held_answer.take().expect("held");
                    self.say(&text);
                } else {
                    break;
                }
            }
            if self.state == MachineState::Home || self.work.is_some() {
                if !self.progress_work() {
                    break;
                }
                continue;
            }
            if self.now < self.next_line_at || !self.take_line() {
                break;
            }
        }
        self.update_state();
        if self.status_pending {
            self.status_pending = false;
            self.report_status();
        }
    }

    fn progress_motion(&mut self) {
        let mt = self.motion_time;
        self.motion.advance_to(mt);
        self.motion.drain_into(&mut self.drained);
        self.timeline.extend(self.drained.drain(..));
        while let Some(b) = self.timeline.front() {
            if b.end_time > mt + 1e-12 {
                break;
            }
            let b = self.timeline.pop_front().expect("front");
            self.first_motion.get_or_insert(b.start_time);
            self.position = b.end;
            if let Some(m) = self.in_motion.iter_mut().find(|m| m.tag == b.tag) {
                m.blocks_left = m.blocks_left.saturating_sub(1);
            }
            self.retire_moves();
        }
        self.retire_moves();
        if self.motion.planned() == 0 && self.timeline.is_empty() && !self.in_motion.is_empty() {
            for m in &mut self.in_motion {
                m.blocks_left = 0;
            }
            self.retire_moves();
        }
    }

    fn retire_moves(&mut self) {
        while self.in_motion.front().is_some_and(|m| m.blocks_left == 0) {
            let m = self.in_motion.pop_front().expect("front");
            if let Move::Spindle { rpm, dir } = &m.mv {
                self.spindle_on = dir.is_some();
                self.spindle_rpm = if dir.is_some() { *rpm } else { 0.0 };
            }
            if let Move::Coolant(c) = &m.mv {
                use crate::toolpath::Coolant as C;
                self.flood = matches!(c, C::Flood | C::MistAndFlood);
                self.mist = matches!(c, C::Mist | C::MistAndFlood);
            }
            self.log.push(ExecutedMove {
                line: m.line,
                mv: m.mv,
                end_time: self.motion_time,
            });
        }
    }

    fn motion_idle(&self) -> bool {
        self.motion.planned() == 0 && self.timeline.is_empty()
    }

    /// Plans what the current line still has; true when something changed.
    fn progress_work(&mut self) -> bool {
        match self.work.take() {
            None => false,
            Some(Work::Homing { until }) => {
                if self.now >= until {
                    let (_, hi) = self.machine.envelope();
                    self.position = hi;
                    self.motion.reset(hi);
                    let cp = self.canon_position();
                    self.exec.reset(cp);
                    let cp = self.position - self.exec.frame_origin();
                    self.exec.set_position(cp);
                    let cp = self.position - self.exec.frame_origin();
                    self.exec.set_position(cp);
                    self.state = MachineState::Idle;
                    self.answer("ok");
                    true
                } else {
                    self.work = Some(Work::Homing { until });
                    false
                }
            }
            Some(Work::Moves { mut queue, wait }) => {
                let mut changed = false;
                while let Some(mv) = queue.front() {
                    if needs_sync(mv) && !self.motion_idle() {
                        break;
                    }
                    if let Move::Stop { optional } = mv {
                        // gcode.c: M0 (program pause) waits for the buffer to empty, then
                        // holds as a feed hold at rest does (Hold:0) until cycle start; Grbl
                        // has no optional stop, M1 is read and ignored; check mode skips it.
                        if !self.motion_idle() {
                            break;
                        }
                        let pause = !optional && !self.check_mode;
                        queue.pop_front();
                        if pause {
                            self.state = MachineState::Hold(0);
                        }
                        continue;
                    }
                    if let Move::Probe { .. } = mv {
                        // motion_control.c `mc_probe_cycle`: sync, check the input, then
                        // move until it changes.
                        if !self.motion_idle() {
                            break;
                        }
                        let mv = queue.pop_front().expect("front");
                        match self.start_probe(&mv) {
                            Some(line_move) => queue.push_front(line_move),
                            None => {
                                // ALARM:4: the rest of the line is dropped, ok follows.
                                queue.clear();
                                self.answer("ok");
                                return true;
                            }
                        }
                        continue;
                    }
                    let machine_mv = offset_move(mv, self.exec.frame_origin());
                    let needed = self
                        .motion
                        .blocks_needed(&machine_mv)
                        .min(self.motion.capacity());
                    let free = self.motion.capacity().saturating_sub(self.motion.planned());
                    if needed > free {
                        break;
                    }
                    if self.cfg.soft_limits && self.violates_limits(&machine_mv) {
                        self.soft_limit_alarm();
                        return true;
                    }
                    let mv = queue.pop_front().expect("front");
                    self.tag += 1;
                    let before = self.motion.planned();
                    if self.state == MachineState::Jog {
                        self.motion
                            .push_jog_at(&machine_mv, self.tag, self.motion_time);
                    } else {
                        self.motion.push_at(&machine_mv, self.tag, self.motion_time);
                    }
                    let before_drained = self.drained.len();
                    self.motion.drain_into(&mut self.drained);
                    let blocks =
                        self.motion.planned() + (self.drained.len() - before_drained) - before;
                    self.timeline.extend(self.drained.drain(..));
                    self.max_planned = self.max_planned.max(self.motion.planned());
                    self.in_motion.push_back(InMotion {
                        tag: self.tag,
                        line: self.line_count,
                        mv,
                        blocks_left: blocks,
                    });
                    if self.state == MachineState::Idle {
                        self.state = MachineState::Run;
                    }
                    changed = true;
                }
                if queue.is_empty() && (!wait || self.motion_idle()) {
                    self.finish_probe();
                    self.answer("ok");
                    return true;
                }
                self.work = Some(Work::Moves { queue, wait });
                changed
            }
        }
    }

    /// Starts a probe cycle for `mv` (canon frame): the move to plan instead (to where the
    /// machine stops), or `None` after ALARM:4 (the input was already in the state the
    /// cycle looks for).
    fn start_probe(&mut self, mv: &Move) -> Option<Move> {
        let Move::Probe { to, feed, kind } = *mv else {
            return Some(mv.clone());
        };
        let origin = self.exec.frame_origin();
        let from = self.position;
        let target = to + origin;
        let lift = DVec3::new(0.0, 0.0, self.tool_offset);
        let world = &self.cfg.probe;
        let touching = world.touches(from - lift);
        if touching == kind.toward() {
            self.say("ALARM:4");
            self.state = MachineState::Alarm;
            return None;
        }
        let change = world.first_change(from - lift, target - lift, kind.toward());
        let end = match change {
            Some(c) => {
                // The trigger point is latched; the machine decelerates past it (a motion
                // cancel at the axis-limited acceleration), never past the target.
                let u = (target - from).normalize_or_zero();
                let v = (feed / 60.0).min(self.machine.z.max_rate / 60.0);
                let accel = {
                    let a = self.machine.accelerations();
                    let mut m = f64::INFINITY;
                    for i in 0..3 {
                        if u[i].abs() > 1e-12 {
                            m = m.min(a[i] / u[i].abs());
                        }
                    }
                    m
                };
                let coast = (v * v / (2.0 * accel)).min((target - (c + lift)).length());
                let trigger = c + lift;
                self.probing = Some((kind, Some(trigger), trigger + u * coast));
                trigger + u * coast
            }
            None => {
                self.probing = Some((kind, None, target));
                target
            }
        };
        Some(Move::Linear {
            to: end - origin,
            feed,
        })
    }

    /// Reports a finished probe cycle as `mc_probe_cycle` does: `[PRB:…:1]` on contact;
    /// without it ALARM:5 for G38.2/G38.4, then `[PRB:…:0]`.
    fn finish_probe(&mut self) {
        let Some((kind, trigger, end)) = self.probing.take() else {
            return;
        };
        match trigger {
            Some(t) => self.last_probe = (t, true),
            None => {
                if kind.must_change() {
                    self.say("ALARM:5");
                    self.state = MachineState::Alarm;
                }
                self.last_probe = (end, false);
            }
        }
        let (p, ok) = self.last_probe;
        let line = format!("[PRB:{:.3},{:.3},{:.3}:{}]", p.x, p.y, p.z, u8::from(ok));
        self.say(&line);
        // gc_sync_position: the parser continues from where the machine stopped.
        self.position = end;
        let canon = end - self.exec.frame_origin();
        self.exec.set_position(canon);
    }

    fn violates_limits(&self, mv: &Move) -> bool {
        let (lo, hi) = self.machine.envelope();
        let eps = 1e-6;
        let outside = |p: DVec3| {
            p.cmplt(lo - DVec3::splat(eps)).any() || p.cmpgt(hi + DVec3::splat(eps)).any()
        };
        match mv {
            Move::Rapid { to } | Move::Linear { to, .. } => outside(*to),
            Move::Arc {
                to,
                center,
                plane,
                dir,
                extra_turns,
                ..
            } => {
                let from = self.motion_end();
                let g = ArcGeometry::new(from, *to, *center, *plane, *dir, *extra_turns);
                let b = g.bounds();
                outside(b.min) || outside(b.max)
            }
            Move::Cycle(c) => {
                outside(DVec3::new(c.at.x, c.at.y, c.clear_z.max(c.retract_z)))
                    || outside(DVec3::new(c.at.x, c.at.y, c.bottom_z))
            }
            _ => false,
        }
    }

    fn motion_end(&self) -> DVec3 {
        self.in_motion
            .iter()
            .rev()
            .find_map(|m| m.mv.target())
            .map(|t| t + self.exec.frame_origin())
            .unwrap_or(self.position)
    }

    fn soft_limit_alarm(&mut self) {
        // limits.c `limits_soft_check` + protocol.c: ALARM:2 and "Reset to continue", then
        // nothing but a reset is taken; the position is kept (the move was never planned).
        self.halt_alarm(2);
    }

    /// Stops where the tool is, flushes the buffers and raises `ALARM:code`; nothing but a
    /// reset is taken afterwards (protocol.c: "Reset to continue").
    fn halt_alarm(&mut self, code: u8) {
        let p = self.current_position();
        self.position = p;
        self.motion.reset(p);
        self.timeline.clear();
        self.in_motion.clear();
        self.work = None;
        self.rx.clear();
        self.held_answer = None;
        self.hold_until = None;
        self.say(&format!("ALARM:{code}"));
        self.say("[MSG:Reset to continue]");
        self.state = MachineState::Alarm;
        self.critical = true;
        // The parser continues from where the machine stopped.
        let canon = p - self.exec.frame_origin();
        self.exec.set_position(canon);
    }

    fn answer(&mut self, text: &str) {
        let n = self.answered;
        self.answered += 1;
        match self.faults.delay_answer {
            Some((k, secs)) if k == n => {
                self.fired.push(FaultKind::DelayAnswer);
                self.held_answer = Some((self.now + secs, text.to_string()));
            }
            _ if self.faults.lose_answer == Some(n) => self.fired.push(FaultKind::LoseAnswer),
            _ => self.say(text),
        }
        if self.faults.reset_after == Some(self.answered) {
            self.faults.reset_after = None;
            self.fired.push(FaultKind::Reset);
            self.held_answer = None;
            self.say(text);
            self.power_glitch();
        }
        if let Some((after, code)) = self.faults.alarm_after {
            if after == self.answered {
                self.faults.alarm_after = None;
                self.fired.push(FaultKind::Alarm);
                self.halt_alarm(code);
            }
        }
        if self.faults.disconnect_after == Some(self.answered) && !self.disconnect {
            self.fired.push(FaultKind::Disconnect);
            self.disconnect = true;
        }
    }

    fn power_glitch(&mut self) {
        self.state = MachineState::Alarm;
        self.soft_reset(None);
    }

    /// Takes one complete line from the RX buffer and starts it; false if none.
    fn take_line(&mut self) -> bool {
        let Some(end) = self.rx.iter().position(|&b| b == b'\n' || b == b'\r') else {
            return false;
        };
        let raw: Vec<u8> = self.rx.drain(..=end).collect();
        let text = String::from_utf8_lossy(&raw[..raw.len() - 1]).into_owned();
        let (clean, chars) = grbl_clean(&text);
        if clean.is_empty() && chars == 0 {
            if text.trim().is_empty() {
                // Grbl answers an empty line with ok as well.
                self.line_count += 1;
                self.answer("ok");
            }
            return true;
        }
        self.line_count += 1;
        self.next_line_at = self.now + self.cfg.line_time;
        if chars >= self.cfg.line_buffer {
            self.answer("error:11");
            return true;
        }
        if let Some(cmd) = clean.strip_prefix('$') {
            let cmd = cmd.to_string();
            self.system_command(&cmd);
            return true;
        }
        if matches!(self.state, MachineState::Alarm | MachineState::Jog) {
            self.answer("error:9");
            return true;
        }
        match self.exec.execute(&clean) {
            Err(code) => self.answer(&format!("error:{code}")),
            Ok(moves) => {
                if self.check_mode {
                    self.answer("ok");
                } else {
                    let wait = moves
                        .iter()
                        .any(|m| matches!(m, Move::Dwell { .. } | Move::Probe { .. }));
                    self.work = Some(Work::Moves {
                        queue: moves.into_iter().collect(),
                        wait,
                    });
                    self.progress_work();
                }
            }
        }
        true
    }

    fn system_command(&mut self, cmd: &str) {
        use MachineState as S;
        if let Some(words) = cmd.strip_prefix("J=") {
            if !matches!(self.state, S::Idle | S::Jog) {
                self.answer("error:8");
                return;
            }
            match self.exec.jog(words) {
                Err(code) => self.answer(&format!("error:{code}")),
                Ok(mv) => {
                    let machine_mv = offset_move(&mv, self.exec.frame_origin());
                    if self.cfg.soft_limits && self.violates_limits(&machine_mv) {
                        self.answer("error:15");
                        return;
                    }
                    // gcode.c: an accepted jog moves the parser's position to its target.
                    if let Some(t) = mv.target() {
                        self.exec.set_position(t);
                    }
                    // A jog waits for planner room like any line; it plans as a jog.
                    self.state = S::Jog;
                    self.work = Some(Work::Moves {
                        queue: VecDeque::from([mv]),
                        wait: false,
                    });
                    self.progress_work();
                }
            }
            return;
        }
        // system.c `system_execute_line`: `$$`, `$G`, `$C` and `$X` take no more characters
        // (error:3) and have their own state rules; everything else needs Idle or Alarm.
        let first = cmd.chars().next();
        if matches!(first, Some('$' | 'G' | 'C' | 'X')) && cmd.len() > 1 {
            self.answer("error:3");
            return;
        }
        let idle_or_alarm = matches!(self.state, S::Idle | S::Alarm);
        match cmd {
            "" => {
                self.say("[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]");
                self.answer("ok");
            }
            "$" => {
                // Refused only in a cycle or a hold ("takes too long to print").
                if matches!(self.state, S::Run | S::Hold(_)) {
                    self.answer("error:8");
                    return;
                }
                let lines: Vec<String> = self
                    .settings
                    .iter()
                    .map(|(k, v)| format!("${k}={v}"))
                    .collect();
                for l in lines {
                    self.say(&l);
                }
                self.answer("ok");
            }
            "G" => {
                // Allowed in every state (senders poll it during a job).
                let s = format!("[GC:{}]", self.exec.parser_state());
                self.say(&s);
                self.answer("ok");
            }
            "C" => {
                if self.check_mode {
                    // mc_reset, then the message; the ok, then the reset's banner.
                    self.say("[MSG:Disabled]");
                    self.answer("ok");
                    self.soft_reset(None);
                } else if self.state == S::Idle {
                    self.check_mode = true;
                    self.state = S::Check;
                    self.say("[MSG:Enabled]");
                    self.answer("ok");
                } else {
                    self.answer("error:8");
                }
            }
            "X" => {
                if self.state == S::Alarm {
                    self.state = S::Idle;
                    self.say("[MSG:Caution: Unlocked]");
                }
                self.answer("ok");
            }
            _ if !idle_or_alarm => self.answer("error:8"),
            "#" => {
                for l in self.exec.offsets_report() {
                    if l.starts_with("[PRB:") {
                        let (p, ok) = self.last_probe;
                        let t = format!("[PRB:{:.3},{:.3},{:.3}:{}]", p.x, p.y, p.z, u8::from(ok));
                        self.say(&t);
                    } else {
                        self.say(&l);
                    }
                }
                self.answer("ok");
            }
            "I" => {
                let v = format!("[VER:{}.20190830:]", self.cfg.version);
                self.say(&v);
                let o = format!("[OPT:V,{},{}]", self.motion.capacity(), self.cfg.rx_buffer);
                self.say(&o);
                self.answer("ok");
            }
            "N" => {
                let l: Vec<String> = self
                    .startup_lines
                    .iter()
                    .enumerate()
                    .map(|(i, t)| format!("$N{i}={t}"))
                    .collect();
                for x in l {
                    self.say(&x);
                }
                self.answer("ok");
            }
            _ if cmd.starts_with('H') => {
                if self.settings.get(&22).map(String::as_str) != Some("1") {
                    self.answer("error:5");
                    return;
                }
                // Single-axis homing ($HX) is a build option Grbl 1.1h leaves off.
                if cmd != "H" {
                    self.answer("error:3");
                    return;
                }
                let (_, hi) = self.machine.envelope();
                let d = (hi - self.position).abs().max_element();
                let secs = d / (self.cfg.homing_rate / 60.0).max(1e-6) + 0.5;
                self.state = S::Home;
                self.work = Some(Work::Homing {
                    until: self.now + secs,
                });
            }
            "SLP" => {
                self.say("[MSG:Sleeping]");
                self.answer("ok");
                self.state = S::Sleep;
            }
            _ if cmd.starts_with('S') => self.answer("error:3"),
            _ => self.setting_command(cmd),
        }
    }

    fn setting_command(&mut self, cmd: &str) {
        if let Some(rest) = cmd.strip_prefix("RST=") {
            if matches!(rest, "$" | "#" | "*") {
                if rest != "#" {
                    self.settings = grbl_settings(&self.machine, &self.cfg);
                }
                // settings_restore, the message, then mc_reset after the ok.
                self.say("[MSG:Restoring defaults]");
                self.answer("ok");
                self.soft_reset(None);
            } else {
                self.answer("error:3");
            }
            return;
        }
        if let Some(rest) = cmd.strip_prefix('N') {
            if let Some((i, line)) = rest.split_once('=') {
                if self.state != MachineState::Idle {
                    // Stored only when idle: prevents motion during an alarm.
                    self.answer("error:8");
                    return;
                }
                match i.parse::<usize>() {
                    Ok(i) if i < 2 => {
                        self.startup_lines[i] = line.to_string();
                        self.answer("ok");
                    }
                    _ => self.answer("error:3"),
                }
                return;
            }
        }
        if let Some((k, v)) = cmd.split_once('=') {
            match (k.parse::<u16>(), v.parse::<f64>()) {
                (Ok(k), Ok(val)) if self.settings.contains_key(&k) => {
                    if val < 0.0 {
                        self.answer("error:4");
                        return;
                    }
                    if k == 0 && val < 3.0 {
                        self.answer("error:6");
                        return;
                    }
                    if k == 20
                        && val != 0.0
                        && self.settings.get(&22).map(String::as_str) != Some("1")
                    {
                        self.answer("error:10");
                        return;
                    }
                    match k {
                        10 => self.cfg.status_mask = val as u8,
                        20 => self.cfg.soft_limits = val != 0.0,
                        25 => self.cfg.homing_rate = val,
                        _ => {}
                    }
                    let text = if v.contains('.') {
                        format!("{val:.3}")
                    } else {
                        format!("{val:.0}")
                    };
                    self.settings.insert(k, text);
                    self.answer("ok");
                }
                (Ok(_), Err(_)) => self.answer("error:2"),
                _ => self.answer("error:3"),
            }
            return;
        }
        self.answer("error:3");
    }

    fn update_state(&mut self) {
        use MachineState as S;
        let busy = !self.motion_idle() || !self.in_motion.is_empty();
        match self.state {
            S::Idle if busy => self.state = S::Run,
            S::Run if !busy && self.work.is_none() => self.state = S::Idle,
            S::Run if !busy => {
                // A line waits (a dwell): Grbl shows Idle while it dwells.
                self.state = S::Idle
            }
            S::Jog if !busy && self.work.is_none() => self.state = S::Idle,
            S::Hold(1)
                if self
                    .hold_until
                    .is_none_or(|t| self.motion_time >= t - 1e-12) =>
            {
                self.state = S::Hold(0)
            }
            _ => {}
        }
        if self.check_mode && self.state == S::Idle {
            self.state = S::Check;
        }
        let motion_busy = !self.motion_idle();
        if motion_busy && !self.was_busy {
            if let Some(since) = self.idle_since {
                self.starved += 1;
                self.starved_s += self.motion_time - since;
            }
        }
        if !motion_busy && self.was_busy {
            self.idle_since = Some(self.motion_time);
        }
        self.was_busy = motion_busy;
    }

    /// Mean number of blocks planned while in motion (time-weighted): how much look-ahead
    /// the planner had. A planner kept full shows its capacity.
    pub fn mean_planned(&self) -> f64 {
        if self.occupancy.1 > 0.0 {
            self.occupancy.0 / self.occupancy.1
        } else {
            0.0
        }
    }

    /// Forgets the idle gaps so far (call when the program starts).
    pub fn reset_starvation(&mut self) {
        self.starved = 0;
        self.starved_s = 0.0;
        self.idle_since = None;
    }

    fn report_status(&mut self) {
        let machine_pos = self.current_position();
        let wco = self.exec.work_offset();
        let mask = self.cfg.status_mask;
        self.reports += 1;
        let busy = !self.motion_idle();
        let every = if busy { 30 } else { 10 };
        // report.c: WCO every 10 (idle) or 30 (busy) reports, and in the next report
        // after it changes (system_flag_wco_change).
        let send_wco = self.reports % every == 1 || every == 1 || self.last_wco_sent != Some(wco);
        if send_wco {
            self.last_wco_sent = Some(wco);
        }
        let send_ov = self.overrides_changed || self.reports % (every * 2) == 2;
        self.overrides_changed = false;
        let mut acc = String::new();
        if self.spindle_on {
            acc.push('S');
        }
        if self.flood {
            acc.push('F');
        }
        if self.mist {
            acc.push('M');
        }
        // report.c: FS shows the real-time rate (st_get_realtime_rate), not the F word.
        let mt = self.motion_time;
        let speed = match self.timeline.front() {
            Some(b) if b.start_time <= mt && mt < b.end_time => b.speed_at(mt),
            _ if busy => self.motion.speed_at(mt),
            _ => 0.0,
        } * 60.0;
        let r = StatusReport {
            state: Some(self.state),
            mpos: (mask & 1 == 1).then_some(machine_pos),
            wpos: (mask & 1 == 0).then_some(machine_pos - wco),
            wco: send_wco.then_some(wco),
            buffer: (mask & 2 == 2).then(|| {
                // report.c: Bf counts the planner's blocks, and the stepper drops a block
                // from the planner once its segments are prepared, while it still runs.
                let counted = match self.state {
                    MachineState::Run | MachineState::Jog => self.motion.unprepared_at(mt),
                    _ => self.motion.planned(),
                };
                (
                    self.motion.capacity().saturating_sub(counted),
                    self.rx_free(),
                )
            }),
            line_number: None,
            feed: Some(speed),
            spindle: Some(if self.spindle_on {
                self.spindle_rpm
            } else {
                0.0
            }),
            overrides: send_ov.then_some(self.overrides),
            pins: (self
                .cfg
                .probe
                .touches(machine_pos - DVec3::new(0.0, 0.0, self.tool_offset)))
            .then(|| "P".to_string()),
            accessories: send_ov.then_some(acc),
        };
        let s = r.to_string();
        self.say(&s);
    }
}

/// Grbl's pre-processing of a line: blanks and comments removed, upper case. Returns the
/// text and the number of characters Grbl's line buffer holds.
fn grbl_clean(line: &str) -> (String, usize) {
    let t = crate::control::protocol::clean_line(line);
    let n = t.chars().count();
    (t, n)
}

impl crate::control::cosim::Device for Grbl {
    fn receive(&mut self, now: f64, bytes: &[u8]) {
        Grbl::receive(self, now, bytes);
    }
    fn closed(&self) -> bool {
        self.disconnect
    }
    fn quiet(&self) -> bool {
        self.is_quiet()
    }
    fn advance(&mut self, now: f64) {
        Grbl::advance(self, now);
    }
    fn take_output(&mut self) -> Vec<u8> {
        Grbl::take_output(self)
    }
}
