//! `swarf demo`: stream a program to a simulated Grbl started in-process on a pty, so a
//! new user sees a whole job run with no hardware.

use crate::control::prepare::preflight;
use crate::control::session::StreamOptions;
use crate::control::streamer::StreamConfig;
use crate::control::transport::SerialLink;
use crate::emulator::{self, EmulatorConfig, FaultPlan};
use crate::error::{Error, Result};
use crate::machine::Machine;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `swarf demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// A G-code file to stream instead of the built-in demo program.
    pub file: Option<PathBuf>,
    /// Machine definition (id or TOML path).
    #[arg(long, default_value = "grbl-3018")]
    pub machine: String,
    /// Emulated motion runs this many times faster than real time.
    #[arg(long, default_value_t = 20.0)]
    pub speed: f64,
}

/// The built-in demo: face a 40 × 30 mm area, then mill a circular pocket with arcs.
pub fn demo_program() -> String {
    let mut g = String::from(
        "(swarf demo: facing and a circular pocket)\nG21 G90 G17 G94 G54\nM3 S9000\nG0 Z5\nG0 X0 Y0\nG1 Z-0.5 F200\n",
    );
    let mut y = 0.0;
    let mut right = true;
    while y <= 30.0 + 1e-9 {
        g.push_str(&format!(
            "G1 X{} Y{y:.1} F800\n",
            if right { 40 } else { 0 }
        ));
        y += 2.5;
        if y <= 30.0 + 1e-9 {
            g.push_str(&format!("G1 Y{y:.1}\n"));
        }
        right = !right;
    }
    g.push_str("G0 Z5\nG0 X20 Y15\nG1 Z-2 F150\n");
    for r in [2.0, 4.0, 6.0, 8.0] {
        g.push_str(&format!(
            "G1 X{:.1} Y15 F600\nG2 X{:.1} Y15 I{:.1} J0\n",
            20.0 + r,
            20.0 + r,
            -r
        ));
    }
    g.push_str("G0 Z5\nM5\nG0 X0 Y0\nM30\n");
    g
}

/// What an operator does before the first job: home, go over the stock's front-left
/// corner, set X and Y zero there, touch off Z on the stock's top; then checks that the
/// whole program stays inside the travel from that work zero.
fn set_up_work(
    port: &str,
    machine: &Machine,
    toolpath: &crate::toolpath::Toolpath,
    stock_top: f64,
) -> Result<()> {
    use crate::control::commands::{self, check_travel, Jog, JogMode};
    use crate::control::probe::{probe_z, ProbeParams};
    use crate::control::{Session, SessionConfig};
    use std::time::Duration;
    let link = SerialLink::open(port, 115_200)?;
    let mut s = Session::open(
        Box::new(link),
        SessionConfig::default(),
        Duration::from_secs(5),
    )?;
    let t = Duration::from_secs(600);
    println!("homing ($H)");
    s.run(commands::home(None), t)?;
    let (lo, hi) = machine.envelope();
    let b = toolpath.bounds(Some(glam::DVec3::ZERO));
    let corner = glam::DVec3::new(
        lo.x + 10.0 - b.min.x.min(0.0),
        lo.y + 10.0 - b.min.y.min(0.0),
        0.0,
    );
    let j = Jog {
        axes: [Some(corner.x), Some(corner.y), None],
        mode: JogMode::Machine,
        feed: 2000.0,
    };
    println!("jogging over the stock's front-left corner");
    let p = commands::jog(j, s.live(), machine)?;
    s.run(p, t)?;
    s.run(commands::zero([true, true, false]), t)?;
    println!("touching off Z on the stock top");
    // From the top of Z (where homing left it) down past the stock top, inside the travel.
    let params = ProbeParams {
        travel: (hi.z - stock_top + 5.0).min(hi.z - lo.z - 1.0),
        fast_feed: 600.0,
        slow_feed: 50.0,
        ..ProbeParams::default()
    };
    let r = s.run(probe_z(0.0, params)?, t)?;
    println!("{}", r.summary);
    s.wait_status(Duration::from_secs(2))?;
    let wco = s.live().wco();
    for p in [b.min, b.max] {
        check_travel(machine, p + wco)
            .map_err(|e| e.context("the program does not fit the travel from this work zero"))?;
    }
    println!(
        "work zero at machine X{:.3} Y{:.3} Z{:.3}",
        wco.x, wco.y, wco.z
    );
    Ok(())
}

pub fn run(a: DemoArgs) -> Result<i32> {
    let machine = Machine::load(&a.machine)?;
    if !(a.speed > 0.0 && a.speed.is_finite()) {
        return Err(Error::invalid("--speed must be a positive number"));
    }
    let text = match &a.file {
        Some(f) => std::fs::read_to_string(f).map_err(|e| Error::io(f, &e))?,
        None => demo_program(),
    };
    let pf = preflight(&text, &machine)?;
    if let Some(e) = pf.first_error(a.file.as_deref()) {
        return Err(e.context("pre-flight check failed"));
    }
    // The stock lies on the table with its top at least 20 mm above the lowest Z, its front-left
    // corner 10 mm in from the front-left of the travel; the probe can touch its top.
    let (lo, hi) = machine.envelope();
    // Deep enough under the stock's top for the program's lowest point.
    let depth = -pf.toolpath.bounds(Some(glam::DVec3::ZERO)).min.z.min(0.0);
    let stock_top = (lo.z + (depth + 2.0).max(20.0)).min(hi.z - 5.0);
    let mut cfg = EmulatorConfig::for_machine(&machine);
    cfg.homing_lock = true;
    cfg.probe.surface = Some(emulator::Surface::Plane {
        z0: stock_top,
        dzdx: 0.0,
        dzdy: 0.0,
    });
    let emu = emulator::spawn_pty(&machine, cfg, a.speed, FaultPlan::default())?;
    let path = emu.path.clone().unwrap_or_default();
    println!(
        "emulated {} on {path} at {}x speed; planned time {}",
        machine.name,
        a.speed,
        super::send::hms(pf.planned_s)
    );
    set_up_work(&path, &machine, &pf.toolpath, stock_top)?;
    let mut link = SerialLink::open(&path, 115_200)?;
    let journal = std::env::temp_dir().join(format!("swarf-demo-{}.journal", std::process::id()));
    let opts = StreamOptions {
        config: StreamConfig::default(),
        journal: Some(journal.clone()),
        ..Default::default()
    };
    let summary = super::send::stream_interactive(
        &mut link,
        Box::new(crate::control::ProgramSource::new(pf.program.clone())),
        &opts,
        pf.planned_s / a.speed,
        true,
    )?;
    let (moves, t) = emu.with(|g| {
        let end = g.log().last().map_or(0.0, |m| m.end_time);
        (g.log().len(), end - g.first_motion_start().unwrap_or(end))
    });
    super::send::print_summary(&summary, &journal);
    println!(
        "emulator: {moves} moves executed in {} of machine motion from the home corner (planned {} from the program's first point)",
        super::send::hms(t),
        super::send::hms(pf.planned_s)
    );
    let _ = std::fs::remove_file(&journal);
    Ok(super::send::exit_code(&summary))
}
