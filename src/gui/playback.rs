//! Simulation playback: the program simulated once on a background thread (progress,
//! cancel) with checkpoints, then the stock at any move: a position set by the scrub
//! slider or advanced in program time by play, the stock there as a mesh, the markers
//! (gouges, leftovers, rapids into material, plunges, shank and holder contact) and the
//! report.
//!
//! No egui in here; `program_pane` draws it.

use super::program::{MoveRef, ProgramDoc};
use crate::error::{Error, Result};
use crate::geom::{DVec3, Mesh, Stock};
use crate::machine::Machine;
use crate::progress::Progress;
use crate::sim::output::{stock_mesh_sampled, SimReport};
use crate::sim::verify::VerifyConfig;
use crate::sim::{self, EventKind, SimConfig, SimTools, Simulation};
use crate::toolpath::{naive_move_time, Toolpath};
use std::sync::mpsc::{channel, Receiver, TryRecvError};

/// What to simulate a program on: what `swarf sim` takes.
#[derive(Debug, Clone)]
pub struct SimSetup {
    pub stock: Stock,
    pub tools: SimTools,
    /// The machine, for the cycle time and for playing in program time.
    pub machine: Option<Machine>,
    /// The part, for gouges and leftovers.
    pub part: Option<Mesh>,
    /// Resolution and memory; `checkpoint_every` 0 lets the playback choose.
    pub config: SimConfig,
    pub check: VerifyConfig,
}

impl SimSetup {
    /// A setup on `stock` with `tools` at `resolution` mm, nothing else known.
    pub fn new(stock: Stock, tools: SimTools, resolution: f64) -> Self {
        SimSetup {
            stock,
            tools,
            machine: None,
            part: None,
            config: SimConfig {
                resolution,
                ..Default::default()
            },
            check: VerifyConfig::default(),
        }
    }
}

/// Checkpoints kept over a program: scrubbing replays at most 1/this of it.
const CHECKPOINTS: usize = 40;
/// Columns of the stock mesh at most; larger stocks are sampled.
const MESH_COLUMNS: usize = 250_000;
/// Rapid rate (mm/min) for playing time when no machine is given.
const DEFAULT_RAPID: f64 = 5000.0;

/// What a marker marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerKind {
    Gouge,
    Leftover,
    RapidCollision,
    Plunge,
    ShankContact,
    HolderContact,
}

impl MarkerKind {
    /// How the report names it.
    pub fn describe(self) -> &'static str {
        match self {
            MarkerKind::Gouge => "gouge",
            MarkerKind::Leftover => "material left",
            MarkerKind::RapidCollision => "rapid into material",
            MarkerKind::Plunge => "plunge of a tool that cannot plunge",
            MarkerKind::ShankContact => "shank rubbing above the flutes",
            MarkerKind::HolderContact => "holder contact",
        }
    }
}

/// A place in the cut worth looking at.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    pub kind: MarkerKind,
    /// Where (work coordinates).
    pub position: DVec3,
    /// The move that made it, when known.
    pub at: Option<MoveRef>,
    /// Size: depth or thickness (mm), or volume (mm³) for contacts.
    pub amount: f64,
}

impl Marker {
    /// One line for the report ("gouge 0.120 mm deep at X… Y… Z…").
    pub fn text(&self) -> String {
        let [x, y, z] = self.position.to_array();
        let amount = match self.kind {
            MarkerKind::Gouge => format!("{:.3} mm deep", self.amount),
            MarkerKind::Leftover => format!("{:.3} mm thick", self.amount),
            _ => format!("{:.2} mm³", self.amount),
        };
        format!(
            "{} {amount} at X{x:.2} Y{y:.2} Z{z:.2}",
            self.kind.describe()
        )
    }
}

/// A simulation ready to play.
struct Loaded {
    sim: Simulation,
    report: SimReport,
    markers: Vec<Marker>,
    /// Program time (s) at the end of each move.
    move_end_s: Vec<f64>,
    mesh_step: usize,
    mesh: Mesh,
    /// Moves done: the stock is the one after moves `0..position`.
    position: usize,
    playing: bool,
    /// Program time at the playback head (s).
    clock_s: f64,
}

enum State {
    Running {
        progress: Progress,
        rx: Receiver<Result<Box<Loaded>>>,
    },
    Ready(Box<Loaded>),
    Failed(Error),
}

/// A simulation and its playback.
pub struct Playback {
    state: State,
    /// Program seconds played per second of wall time.
    pub speed: f64,
}

impl Playback {
    /// Starts simulating `doc`'s canon on `setup` on a background thread.
    pub fn start(doc: &ProgramDoc, setup: SimSetup) -> Playback {
        let name = doc.name.clone();
        let toolpath = doc.toolpath.clone();
        let start = Some(doc.reading.start);
        let progress = Progress::none();
        let p = progress.clone();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let _ = tx.send(simulate(&name, &toolpath, start, setup, &p));
        });
        Playback {
            state: State::Running { progress, rx },
            speed: 10.0,
        }
    }

    /// Simulates at once on this thread (tests and scripted use).
    pub fn run_now(doc: &ProgramDoc, setup: SimSetup) -> Result<Playback> {
        let loaded = simulate(
            &doc.name,
            &doc.toolpath,
            Some(doc.reading.start),
            setup,
            &Progress::none(),
        )?;
        Ok(Playback {
            state: State::Ready(loaded),
            speed: 10.0,
        })
    }

    /// Collects the finished simulation; true when the state changed.
    pub fn poll(&mut self) -> bool {
        let State::Running { rx, .. } = &self.state else {
            return false;
        };
        let next = match rx.try_recv() {
            Ok(Ok(loaded)) => State::Ready(loaded),
            Ok(Err(e)) => State::Failed(e),
            Err(TryRecvError::Empty) => return false,
            Err(TryRecvError::Disconnected) => {
                State::Failed(Error::invalid("the simulation stopped without a result"))
            }
        };
        self.state = next;
        true
    }

    /// Moves simulated so far and in all, while the simulation runs.
    pub fn progress(&self) -> Option<(u64, u64)> {
        match &self.state {
            State::Running { progress, .. } => Some(progress.position()),
            _ => None,
        }
    }

    /// Asks the running simulation to stop.
    pub fn cancel(&self) {
        if let State::Running { progress, .. } = &self.state {
            progress.cancel();
        }
    }

    /// True once the simulation has finished and can be played.
    pub fn is_ready(&self) -> bool {
        matches!(self.state, State::Ready(_))
    }

    /// Why the simulation failed (or was cancelled).
    pub fn error(&self) -> Option<&Error> {
        match &self.state {
            State::Failed(e) => Some(e),
            _ => None,
        }
    }

    fn loaded(&self) -> Option<&Loaded> {
        match &self.state {
            State::Ready(l) => Some(l),
            _ => None,
        }
    }

    /// The report of the whole program.
    pub fn report(&self) -> Option<&SimReport> {
        self.loaded().map(|l| &l.report)
    }

    /// Gouges, leftovers and contacts with their places.
    pub fn markers(&self) -> &[Marker] {
        self.loaded().map_or(&[], |l| &l.markers)
    }

    /// Number of moves (the last position).
    pub fn move_count(&self) -> usize {
        self.loaded().map_or(0, |l| l.move_end_s.len())
    }

    /// Moves done at the playback head.
    pub fn position(&self) -> usize {
        self.loaded().map_or(0, |l| l.position)
    }

    /// Program time at the playback head (s) and in all.
    pub fn clock(&self) -> (f64, f64) {
        self.loaded().map_or((0.0, 0.0), |l| {
            (l.clock_s, l.move_end_s.last().copied().unwrap_or(0.0))
        })
    }

    /// The stock after moves `0..position`, replayed from the nearest checkpoint.
    pub fn set_position(&mut self, position: usize) -> Result<()> {
        let State::Ready(l) = &mut self.state else {
            return Ok(());
        };
        let position = position.min(l.move_end_s.len());
        if position == l.position {
            return Ok(());
        }
        l.sim.run_to(position, &Progress::none())?;
        l.mesh = stock_mesh_sampled(&l.sim, l.mesh_step);
        l.position = position;
        l.clock_s = position.checked_sub(1).map_or(0.0, |k| l.move_end_s[k]);
        Ok(())
    }

    /// The stock right after move `m` (`doc` is the program simulated).
    pub fn show_move(&mut self, doc: &ProgramDoc, m: MoveRef) -> Result<()> {
        match doc.global_index(m) {
            Some(g) => self.set_position(g + 1),
            None => Ok(()),
        }
    }

    /// Starts playing in program time (from the start when at the end).
    pub fn play(&mut self) -> Result<()> {
        if self.position() >= self.move_count() {
            self.set_position(0)?;
        }
        if let State::Ready(l) = &mut self.state {
            l.playing = true;
        }
        Ok(())
    }

    /// Stops playing where it is.
    pub fn pause(&mut self) {
        if let State::Ready(l) = &mut self.state {
            l.playing = false;
        }
    }

    /// True while playing.
    pub fn is_playing(&self) -> bool {
        self.loaded().is_some_and(|l| l.playing)
    }

    /// Advances the playback head by `dt_s` of wall time at `speed`; pauses at the end.
    pub fn advance(&mut self, dt_s: f64) -> Result<()> {
        let speed = self.speed;
        let State::Ready(l) = &mut self.state else {
            return Ok(());
        };
        if !l.playing {
            return Ok(());
        }
        let clock = l.clock_s + dt_s.max(0.0) * speed;
        let position = l.move_end_s.partition_point(|&t| t <= clock);
        let at_end = position >= l.move_end_s.len();
        if at_end {
            l.playing = false;
        }
        self.set_position(position)?;
        if let State::Ready(l) = &mut self.state {
            l.clock_s = if at_end { l.clock_s } else { clock };
        }
        Ok(())
    }

    /// The stock at the playback head.
    pub fn stock_mesh(&self) -> Option<&Mesh> {
        self.loaded().map(|l| &l.mesh)
    }

    /// Material removed up to the playback head (mm³).
    pub fn removed_volume(&self) -> f64 {
        self.loaded().map_or(0.0, |l| l.sim.removed_volume())
    }

    /// The stock at the playback head as cells (for pictures).
    pub fn simulation(&self) -> Option<&Simulation> {
        self.loaded().map(|l| &l.sim)
    }
}

/// Simulates and verifies as `swarf sim` does, keeping checkpoints for playback.
fn simulate(
    name: &str,
    toolpath: &Toolpath,
    start: Option<DVec3>,
    setup: SimSetup,
    progress: &Progress,
) -> Result<Box<Loaded>> {
    let mut config = setup.config;
    config.start = start;
    if config.checkpoint_every == 0 {
        config.checkpoint_every = toolpath.len().div_ceil(CHECKPOINTS).max(16);
    }
    let out = sim::run_program(
        name,
        toolpath,
        &setup.tools,
        &setup.stock,
        setup.machine.as_ref(),
        setup.part.as_ref(),
        &config,
        &setup.check,
        progress,
    )?;
    let markers = markers(&out.report, toolpath);
    let rapid = setup
        .machine
        .as_ref()
        .map_or(DEFAULT_RAPID, |m| m.rapid_rate());
    let move_end_s = move_end_times(toolpath, start, rapid, out.report.time_s);
    let cells = out.sim.grid().cells();
    let mesh_step = ((cells as f64 / MESH_COLUMNS as f64).sqrt().ceil() as usize).max(1);
    let mesh = stock_mesh_sampled(&out.sim, mesh_step);
    let position = move_end_s.len();
    let clock_s = move_end_s.last().copied().unwrap_or(0.0);
    Ok(Box::new(Loaded {
        sim: out.sim,
        report: out.report,
        markers,
        move_end_s,
        mesh_step,
        mesh,
        position,
        playing: false,
        clock_s,
    }))
}

/// Program time at the end of each move: length over feed (rapids at `rapid` mm/min),
/// scaled to the planner's cycle time when known.
fn move_end_times(
    toolpath: &Toolpath,
    start: Option<DVec3>,
    rapid: f64,
    planned_s: Option<f64>,
) -> Vec<f64> {
    let mut t = 0.0;
    let mut out: Vec<f64> = toolpath
        .walk(start)
        .into_iter()
        .map(|st| {
            t += naive_move_time(st.from, st.mv, rapid).max(0.0);
            t
        })
        .collect();
    if let Some(planned) = planned_s.filter(|p| *p > 0.0 && t > 0.0) {
        let k = planned / t;
        out.iter_mut().for_each(|v| *v *= k);
    }
    out
}

/// The report's events, gouges and leftovers as markers.
fn markers(report: &SimReport, toolpath: &Toolpath) -> Vec<Marker> {
    let at = |m: &sim::MoveRef| MoveRef {
        section: m.section,
        index: m.section_index,
    };
    let mut out = Vec::new();
    for e in report
        .rapid_collisions
        .iter()
        .chain(&report.plunges)
        .chain(&report.shank_contacts)
        .chain(&report.holder_contacts)
    {
        let from = DVec3::from_array(e.at.from);
        let to = toolpath.sections[e.at.section].moves[e.at.section_index]
            .target()
            .unwrap_or(from);
        out.push(Marker {
            kind: match e.kind {
                EventKind::RapidCollision => MarkerKind::RapidCollision,
                EventKind::Plunge => MarkerKind::Plunge,
                EventKind::ShankContact => MarkerKind::ShankContact,
                EventKind::HolderContact => MarkerKind::HolderContact,
            },
            position: from.lerp(to, 0.5),
            at: Some(at(&e.at)),
            amount: e.volume_mm3,
        });
    }
    for g in &report.gouges.list {
        out.push(Marker {
            kind: MarkerKind::Gouge,
            position: DVec3::from_array(g.position),
            at: g.cause.as_ref().map(at),
            amount: g.depth_mm,
        });
    }
    for l in &report.leftovers.list {
        out.push(Marker {
            kind: MarkerKind::Leftover,
            position: DVec3::from_array(l.position),
            at: None,
            amount: l.thickness_mm,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Aabb3;
    use crate::gui::program::Reading;
    use crate::tool::Cutter;

    /// Three passes across a 40 × 30 block, each 1 mm deeper, then a rapid back
    /// through uncut material at Y25.
    const PASSES: &str = "G21 G90\nG0 X-5 Y10 Z5\nG1 Z-1 F300\nG1 X45 F900\nG0 Z5\n\
        G0 X-5 Y15\nG1 Z-2 F300\nG1 X45 F900\nG0 Z5\nG0 X-5 Y20\nG1 Z-3 F300\nG1 X45 F900\n\
        G0 Z5\nG0 Y25\nG0 Z-1\nG0 X-5\nG0 Z5\nM30\n";

    fn setup() -> SimSetup {
        let stock = Stock::Box(Aabb3::new(
            DVec3::new(0.0, 0.0, -10.0),
            DVec3::new(40.0, 30.0, 0.0),
        ));
        SimSetup::new(stock, SimTools::one(Cutter::flat(4.0)), 0.5)
    }

    fn played() -> (ProgramDoc, Playback) {
        let doc = ProgramDoc::from_text("passes", PASSES.into(), &Reading::generic()).unwrap();
        let p = Playback::run_now(&doc, setup()).unwrap();
        (doc, p)
    }

    #[test]
    fn the_end_is_the_simulation_and_the_start_is_the_stock() {
        let (_, mut p) = played();
        let report = p.report().unwrap().clone();
        assert_eq!(p.position(), p.move_count());
        assert!(report.removed_volume_mm3 > 100.0);
        assert!((p.removed_volume() - report.removed_volume_mm3).abs() < 1e-9);
        let end_mesh_volume = p.stock_mesh().unwrap().volume();
        p.set_position(0).unwrap();
        assert_eq!(p.removed_volume(), 0.0);
        let full = p.simulation().unwrap().initial_volume();
        assert!((full - 40.0 * 30.0 * 10.0).abs() < 1e-6, "{full}");
        let v = p.stock_mesh().unwrap().volume();
        assert!((v - full).abs() < 0.02 * full, "{v}");
        assert!(end_mesh_volume < full - 100.0);
        p.set_position(usize::MAX).unwrap();
        assert_eq!(p.position(), p.move_count());
        assert!((p.removed_volume() - report.removed_volume_mm3).abs() < 1e-6);
    }

    #[test]
    fn scrubbing_back_and_forth_gives_the_same_stock() {
        let (doc, mut p) = played();
        // After the second pass: line 8 is `G1 X45` of the second pass.
        let second = doc.move_of_line(8).unwrap();
        p.show_move(&doc, second).unwrap();
        let (mesh, removed) = (p.stock_mesh().unwrap().clone(), p.removed_volume());
        assert!(removed > 0.0 && removed < p.report().unwrap().removed_volume_mm3);
        for k in [0, p.move_count(), 3, 11] {
            p.set_position(k).unwrap();
        }
        p.show_move(&doc, second).unwrap();
        assert_eq!(p.stock_mesh().unwrap(), &mesh);
        assert_eq!(p.removed_volume(), removed);
    }

    #[test]
    fn a_rapid_into_material_is_a_marker_on_its_move() {
        let (doc, p) = played();
        let crash: Vec<&Marker> = p
            .markers()
            .iter()
            .filter(|m| m.kind == MarkerKind::RapidCollision)
            .collect();
        assert!(!crash.is_empty(), "{:?}", p.markers());
        // `G0 X-5` at Z-1 (line 16) runs back through the block.
        assert_eq!(crash.len(), 1, "{crash:?}");
        assert_eq!(crash[0].at, doc.move_of_line(16));
        assert!(crash[0].position.z == -1.0 && crash[0].text().contains("rapid"));
    }

    #[test]
    fn play_advances_in_program_time_and_stops_at_the_end() {
        let (_, mut p) = played();
        p.set_position(0).unwrap();
        p.play().unwrap();
        p.speed = 1.0;
        let (_, total) = p.clock();
        assert!(total > 1.0, "{total}");
        p.advance(total * 0.5).unwrap();
        let half = p.position();
        assert!(half > 0 && half < p.move_count(), "{half}");
        assert!(p.is_playing());
        p.advance(total).unwrap();
        assert_eq!(p.position(), p.move_count());
        assert!(!p.is_playing());
        p.pause();
        p.advance(1.0).unwrap();
        assert_eq!(p.position(), p.move_count());
    }

    #[test]
    fn a_background_run_reports_progress_and_can_be_cancelled() {
        let doc = ProgramDoc::from_text("passes", PASSES.into(), &Reading::generic()).unwrap();
        let mut p = Playback::start(&doc, setup());
        let t0 = std::time::Instant::now();
        while !p.poll() {
            assert!(t0.elapsed().as_secs() < 60, "the simulation did not finish");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(p.is_ready() && p.progress().is_none());
        let mut bad = setup();
        bad.config.resolution = -1.0;
        let mut p = Playback::start(&doc, bad);
        while !p.poll() {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(p.error().unwrap().to_string().contains("resolution"));
    }
}
