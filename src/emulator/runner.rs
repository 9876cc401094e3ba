//! Runs a [`Grbl`] on a link in a thread, in real time scaled by a speed factor.

use super::backend::PlannerMotion;
use super::gcode_exec::GcodeExecutor;
use super::grbl::{EmulatorConfig, ExecutedMove, FaultPlan, Grbl};
use super::surface::ProbeWorld;
use super::LineExecutor;
use crate::control::transport::{memory_pair, Link, MemoryLink, Pty};
use crate::error::Result;
use crate::machine::Machine;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A running emulator. Dropping it stops the thread (after a short grace period so the
/// other side can read the last bytes).
pub struct EmulatorHandle {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    grbl: Arc<Mutex<Grbl>>,
    /// The pty path a sender opens, when running on a pty.
    pub path: Option<String>,
}

impl EmulatorHandle {
    /// Runs `f` on the controller (its log, state, counters).
    pub fn with<T>(&self, f: impl FnOnce(&mut Grbl) -> T) -> T {
        let mut g = self.grbl.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut g)
    }
    /// The executed-move log so far.
    pub fn log(&self) -> Vec<ExecutedMove> {
        self.with(|g| g.log().to_vec())
    }
    /// True while the thread runs (false after a disconnect fault).
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }
    /// Stops the thread and waits for it.
    pub fn stop(mut self) -> Vec<ExecutedMove> {
        self.shutdown();
        self.log()
    }
    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for EmulatorHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The standard emulator of `machine`: the Grbl-dialect interpreter with its G54 zero at
/// [`default_g54`], and the planner model.
pub fn build(machine: &Machine, cfg: EmulatorConfig) -> Grbl {
    build_with(
        machine,
        cfg,
        Box::new(GcodeExecutor::new(machine, default_g54(machine))),
    )
}

/// Machine coordinates of the emulator's default G54 zero for `machine`: the front-left
/// corner of the table, 60 % up the Z travel.
pub fn default_g54(machine: &Machine) -> glam::DVec3 {
    let (lo, hi) = machine.envelope();
    glam::DVec3::new(lo.x, lo.y, lo.z + 0.6 * (hi.z - lo.z))
}

/// Opens a pty and runs the standard emulator of `machine` on it at `speed`.
pub fn spawn_pty(
    machine: &Machine,
    cfg: EmulatorConfig,
    speed: f64,
    faults: FaultPlan,
) -> Result<EmulatorHandle> {
    let pty = Pty::open()?;
    let path = pty.path.clone();
    Ok(spawn(
        Box::new(pty.master),
        build(machine, cfg),
        speed,
        faults,
        Some(path),
        Some(Box::new(pty.slave)),
    ))
}

/// Runs the standard emulator of `machine` in this process on an in-memory link at
/// `speed` × real time, with `probe` as what its probe can touch (none: nothing, every
/// probing move ends in ALARM:5). Returns the running emulator and the controller's
/// serial end, to open a session on (no pty, no port).
pub fn spawn_in_memory(
    machine: &Machine,
    mut cfg: EmulatorConfig,
    probe: Option<ProbeWorld>,
    speed: f64,
) -> (EmulatorHandle, MemoryLink) {
    if let Some(world) = probe {
        cfg.probe = world;
    }
    let (controller_end, sender_end) = memory_pair();
    let emu = spawn(
        Box::new(controller_end),
        build(machine, cfg),
        speed,
        FaultPlan::default(),
        None,
        None,
    );
    (emu, sender_end)
}

/// The emulator with a given executor and the planner model of `machine`.
pub fn build_with(machine: &Machine, cfg: EmulatorConfig, exec: Box<dyn LineExecutor>) -> Grbl {
    Grbl::new(machine, cfg, exec, Box::new(PlannerMotion::new(machine)))
}

/// Runs `grbl` on `link` at `speed` × real time with `faults` injected.
pub fn spawn(
    link: Box<dyn Link>,
    grbl: Grbl,
    speed: f64,
    faults: FaultPlan,
    path: Option<String>,
    keep_alive: Option<Box<dyn Send>>,
) -> EmulatorHandle {
    let stop = Arc::new(AtomicBool::new(false));
    let grbl = Arc::new(Mutex::new(grbl));
    grbl.lock()
        .unwrap_or_else(|e| e.into_inner())
        .set_faults(faults);
    let (s, g) = (stop.clone(), grbl.clone());
    let thread = std::thread::spawn(move || run_loop(link, g, s, speed.max(1e-6), keep_alive));
    EmulatorHandle {
        stop,
        thread: Some(thread),
        grbl,
        path,
    }
}

fn run_loop(
    mut link: Box<dyn Link>,
    grbl: Arc<Mutex<Grbl>>,
    stop: Arc<AtomicBool>,
    speed: f64,
    keep_alive: Option<Box<dyn Send>>,
) {
    let start = Instant::now();
    let mut buf = [0u8; 256];
    let mut last_out = Instant::now();
    loop {
        let now = start.elapsed().as_secs_f64() * speed;
        let (out, disconnect) = {
            let mut g = grbl.lock().unwrap_or_else(|e| e.into_inner());
            g.advance(now);
            (g.take_output(), g.wants_disconnect())
        };
        if disconnect {
            break;
        }
        if !out.is_empty() {
            last_out = Instant::now();
            if link.write_all(&out).is_err() {
                break;
            }
        }
        if stop.load(Ordering::Relaxed) && last_out.elapsed() > Duration::from_millis(100) {
            break;
        }
        match link.read(&mut buf, Duration::from_millis(1)) {
            Ok(0) => {}
            Ok(n) => {
                let now = start.elapsed().as_secs_f64() * speed;
                let mut g = grbl.lock().unwrap_or_else(|e| e.into_inner());
                g.receive(now, &buf[..n]);
            }
            Err(_) => {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }
    drop(link);
    drop(keep_alive);
}
