//! `swarf machine …`: one-shot machine-control commands over a machine session, for
//! scripts and for the operator at the machine (`swarf console` is the interactive one).
//! Every subcommand takes `--port`, `--machine` and `--baud` as `swarf send` does.
//!
//! Exit codes: 0 done, 1 bad input or a refused command (nothing sent), 4 the controller
//! or the link failed (an error, an alarm, no answer).

use crate::control::commands::{self, Jog, JogMode, Report};
use crate::control::live::LiveState;
use crate::control::probe::{self, ProbeParams};
use crate::control::protocol::Response;
use crate::control::settings;
use crate::control::transport::SerialLink;
use crate::control::{Procedure, Reply, Session, SessionConfig};
use crate::error::{Error, ErrorKind, Result};
use crate::machine::Machine;
use clap::{Args, Subcommand};
use glam::{DVec2, DVec3};
use std::path::PathBuf;
use std::time::Duration;

/// Where the controller is.
#[derive(Args, Debug, Clone)]
pub struct PortArgs {
    /// Serial port or pty path of the controller.
    #[arg(long)]
    pub port: String,
    /// Machine definition (id or TOML path): travel for jog checks, settings to compare.
    #[arg(long, default_value = "grbl-3018")]
    pub machine: String,
    /// Baud rate (default: the machine's, else 115200).
    #[arg(long)]
    pub baud: Option<u32>,
}

/// Arguments of `swarf machine`.
#[derive(Args, Debug)]
pub struct MachineArgs {
    #[command(subcommand)]
    pub command: MachineCommand,
}

/// The machine-control commands.
#[derive(Subcommand, Debug)]
pub enum MachineCommand {
    /// State, positions, buffer, feed and speed, overrides, pins, alarm.
    Status {
        #[command(flatten)]
        port: PortArgs,
        /// Print as JSON (state, mpos, wpos, wco as [x, y, z], …).
        #[arg(long)]
        json: bool,
    },
    /// Run the homing cycle ($H), or one axis ($HX) where the controller offers it.
    Home {
        #[command(flatten)]
        port: PortArgs,
        /// Home this axis only: X, Y or Z (grblHAL, or Grbl built with single-axis homing).
        #[arg(long)]
        axis: Option<char>,
    },
    /// Leave the alarm state ($X).
    Unlock {
        #[command(flatten)]
        port: PortArgs,
    },
    /// Soft reset (Ctrl-X) and wait for the controller to come back.
    Reset {
        #[command(flatten)]
        port: PortArgs,
    },
    /// Rise to a safe height, go to work X0 Y0, then to work Z (--z).
    GotoZero {
        #[command(flatten)]
        port: PortArgs,
        /// Work Z to go down to at the end (default: stay at the safe height).
        #[arg(long, allow_hyphen_values = true)]
        z: Option<f64>,
    },
    /// Jog by a step (X10 Y-5), or to a position with --to (work) or --machine-coords.
    Jog {
        #[command(flatten)]
        port: PortArgs,
        /// Axis words: X10 Y-5 Z1.
        #[arg(required = true)]
        words: Vec<String>,
        /// Jog feed (mm/min).
        #[arg(long, default_value_t = 600.0)]
        feed: f64,
        /// The words are a position in work coordinates.
        #[arg(long)]
        to: bool,
        /// The words are a position in machine coordinates.
        #[arg(long, conflicts_with = "to")]
        machine_coords: bool,
    },
    /// Set the named axes (X Y Z) of the current work offset to zero at the tool.
    Zero {
        #[command(flatten)]
        port: PortArgs,
        /// Axes to zero: X Y Z (any of them).
        #[arg(required = true)]
        axes: Vec<String>,
    },
    /// Choose the work coordinate system: 1 (G54) … 6 (G59).
    Wcs {
        #[command(flatten)]
        port: PortArgs,
        number: u8,
    },
    /// Send one line (MDI) and print the controller's answer.
    Mdi {
        #[command(flatten)]
        port: PortArgs,
        line: String,
    },
    /// Toggle the controller's check mode ($C).
    CheckMode {
        #[command(flatten)]
        port: PortArgs,
    },
    /// List the settings with their meaning; back them up, restore them, or compare them
    /// with the machine file.
    Settings {
        #[command(flatten)]
        port: PortArgs,
        /// Write the settings to this file.
        #[arg(long)]
        backup: Option<PathBuf>,
        /// Write the settings of this file to the controller (checked first).
        #[arg(long, conflicts_with = "backup")]
        restore: Option<PathBuf>,
        /// Compare with the machine file (exit 1 when they differ).
        #[arg(long)]
        diff: bool,
        /// Set settings: 110=800 120=30 …
        #[arg(long = "set", value_name = "N=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        json: bool,
    },
    /// Touch off Z on a plate of known thickness (two-speed G38.2, pull-off, set Z).
    ProbeZ {
        #[command(flatten)]
        port: PortArgs,
        /// Plate thickness (mm).
        #[arg(long)]
        plate: f64,
        #[command(flatten)]
        probe: ProbeArgs,
    },
    /// Find an edge along X or Y (probing toward + or −) and optionally set it as zero.
    ProbeEdge {
        #[command(flatten)]
        port: PortArgs,
        /// `x+`, `x-`, `y+` or `y-`: the axis and the direction to probe in.
        direction: String,
        /// Probe tip (or tool) diameter (mm).
        #[arg(long, default_value_t = 0.0)]
        diameter: f64,
        /// Set that axis of work zero at the edge.
        #[arg(long)]
        zero: bool,
        #[command(flatten)]
        probe: ProbeArgs,
    },
    /// Find an outside corner from a start outside it, off both edges and below the top.
    ProbeCorner {
        #[command(flatten)]
        port: PortArgs,
        /// Which corner of the stock: front-left, front-right, back-left, back-right.
        corner: String,
        /// How far into the stock the edges are probed (mm).
        #[arg(long, default_value_t = 10.0)]
        reach: f64,
        #[arg(long, default_value_t = 0.0)]
        diameter: f64,
        #[arg(long)]
        zero: bool,
        #[command(flatten)]
        probe: ProbeArgs,
    },
    /// Find a bore's centre from inside it; optionally set X and Y zero there.
    ProbeBore {
        #[command(flatten)]
        port: PortArgs,
        #[arg(long, default_value_t = 0.0)]
        diameter: f64,
        #[arg(long)]
        zero: bool,
        #[command(flatten)]
        probe: ProbeArgs,
    },
    /// Measure the tool on a fixed tool-length setter; with --reference, apply the
    /// difference as a tool length offset (G43.1).
    ToolSetter {
        #[command(flatten)]
        port: PortArgs,
        /// Setter position, machine X,Y.
        #[arg(long, allow_hyphen_values = true)]
        at: String,
        /// Machine Z to travel at.
        #[arg(long, allow_hyphen_values = true, default_value_t = -1.0)]
        safe_z: f64,
        /// The reference tool's trigger height (machine Z) from an earlier run.
        #[arg(long, allow_hyphen_values = true)]
        reference: Option<f64>,
        #[command(flatten)]
        probe: ProbeArgs,
    },
    /// Probe a grid over XY bounds (work coordinates) and save the height map.
    ProbeGrid {
        #[command(flatten)]
        port: PortArgs,
        /// XMIN,YMIN,XMAX,YMAX (work coordinates).
        #[arg(long, allow_hyphen_values = true)]
        bounds: String,
        /// Grid step (mm).
        #[arg(long)]
        step: f64,
        /// Output map (JSON).
        #[arg(short, long)]
        output: PathBuf,
        /// Work Z to travel at between points.
        #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
        clearance: f64,
        /// Lowest work Z to probe to.
        #[arg(long, default_value_t = -2.0, allow_hyphen_values = true)]
        depth: f64,
        /// Probing feed (mm/min).
        #[arg(long, default_value_t = 50.0)]
        feed: f64,
    },
}

/// Feeds and distances of a probing cycle.
#[derive(Args, Debug, Clone)]
pub struct ProbeArgs {
    /// Fast probing feed (mm/min).
    #[arg(long, default_value_t = 200.0)]
    pub fast_feed: f64,
    /// Slow, measuring feed (mm/min).
    #[arg(long, default_value_t = 25.0)]
    pub slow_feed: f64,
    /// Farthest travel looking for contact (mm).
    #[arg(long, default_value_t = 25.0)]
    pub travel: f64,
    /// Back-off between the touches (mm).
    #[arg(long, default_value_t = 2.0)]
    pub pull_off: f64,
    /// Lift after the cycle (mm).
    #[arg(long, default_value_t = 5.0)]
    pub retract: f64,
}

impl ProbeArgs {
    fn params(&self) -> ProbeParams {
        ProbeParams {
            fast_feed: self.fast_feed,
            slow_feed: self.slow_feed,
            travel: self.travel,
            pull_off: self.pull_off,
            retract: self.retract,
        }
    }
}

/// Opens a machine session on the port the arguments name.
pub fn connect(p: &PortArgs) -> Result<(Session, Machine)> {
    let machine = Machine::load(&p.machine)?;
    let baud = p.baud.or(machine.serial.map(|s| s.baud)).unwrap_or(115_200);
    let link = SerialLink::open(&p.port, baud)?;
    let s = Session::open(
        Box::new(link),
        SessionConfig::default(),
        Duration::from_secs(5),
    )?;
    Ok((s, machine))
}

const LONG: Duration = Duration::from_secs(3600);

fn run_proc(s: &mut Session, p: impl Procedure + 'static) -> Result<Reply> {
    s.run(p, LONG)
}

/// One line a person reads: state, work and machine position, feed, overrides, alarm.
pub fn status_line(l: &LiveState) -> String {
    // No "-0.000" for a coordinate that rounds to zero.
    let z = |c: f64| if c.abs() < 5e-4 { 0.0 } else { c };
    let v = |p: Option<DVec3>| {
        p.map(|p| format!("{:9.3} {:9.3} {:9.3}", z(p.x), z(p.y), z(p.z)))
            .unwrap_or_else(|| "        ?         ?         ?".into())
    };
    let o = l.overrides();
    let mut s = format!(
        "{:<8} WPos {}  MPos {}  F{:.0} S{:.0}  Ov {}/{}/{}",
        l.state()
            .map(|s| s.to_string())
            .unwrap_or_else(|| "?".into()),
        v(l.wpos()),
        v(l.mpos()),
        l.last().feed.unwrap_or(0.0),
        l.last().spindle.unwrap_or(0.0),
        o.feed,
        o.rapid,
        o.spindle
    );
    if let Some(p) = &l.last().pins {
        s.push_str(&format!("  Pn:{p}"));
    }
    if let Some(a) = l.alarm_advice() {
        s.push_str(&format!("\n{a}"));
    }
    s
}

fn parse_xy(s: &str) -> Result<DVec2> {
    crate::geom::parse_numbers::<2>(s)
        .map(DVec2::from_array)
        .ok_or_else(|| Error::invalid(format!("`{s}`: give X,Y")))
}

fn say(r: &Reply) {
    if !r.summary.is_empty() {
        println!("{}", r.summary);
    }
}

/// Runs `swarf machine …`.
pub fn run(a: MachineArgs) -> Result<i32> {
    match a.command {
        MachineCommand::Status { port, json } => {
            let (mut s, _) = connect(&port)?;
            s.wait_status(Duration::from_secs(2))?;
            if json {
                let snap = s.live().snapshot();
                println!(
                    "{}",
                    serde_json::to_string_pretty(&snap).expect("plain data")
                );
            } else {
                println!("{}", status_line(s.live()));
            }
            Ok(0)
        }
        MachineCommand::Home { port, axis } => {
            if let Some(a) = axis.filter(|a| !"xyzXYZ".contains(*a)) {
                return Err(Error::invalid(format!("--axis {a}: give X, Y or Z")));
            }
            let (mut s, _) = connect(&port)?;
            run_proc(&mut s, commands::home(axis))?;
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::Unlock { port } => {
            let (mut s, _) = connect(&port)?;
            run_proc(&mut s, commands::unlock())?;
            s.wait_status(Duration::from_secs(2))?;
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::Reset { port } => {
            let (mut s, _) = connect(&port)?;
            // The reset's banner is the same text as any before it: wait for one more
            // (counted before the reset, whose own turn may already read the banner).
            let seen = s.live().banners;
            s.realtime(crate::control::protocol::realtime::RESET)?;
            let deadline = std::time::Instant::now() + Duration::from_secs(5);
            while s.live().banners == seen {
                s.pump(Duration::from_millis(20))?;
                if std::time::Instant::now() > deadline {
                    return Err(Error::device("no banner within 5 s after the reset"));
                }
            }
            s.wait_status(Duration::from_secs(2))?;
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::GotoZero { port, z } => {
            let (mut s, m) = connect(&port)?;
            run_proc(&mut s, commands::GotoZero::new(&m, z, 1.0))?;
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::Jog {
            port,
            words,
            feed,
            to,
            machine_coords,
        } => {
            let mode = if to {
                JogMode::Work
            } else if machine_coords {
                JogMode::Machine
            } else {
                JogMode::Incremental
            };
            let j = Jog::parse_words(&words, mode, feed)?;
            let (mut s, m) = connect(&port)?;
            let p = commands::jog(j, s.live(), &m)?;
            run_proc(&mut s, p)?;
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::Zero { port, axes } => {
            let mask = commands::axes_mask(&axes)?;
            let (mut s, _) = connect(&port)?;
            run_proc(&mut s, commands::zero(mask))?;
            s.wait_status(Duration::from_secs(2))?;
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::Wcs { port, number } => {
            let p = commands::select_wcs(number)?;
            let (mut s, _) = connect(&port)?;
            run_proc(&mut s, p)?;
            Ok(0)
        }
        MachineCommand::Mdi { port, line } => {
            let p = commands::mdi(&line)?;
            let (mut s, _) = connect(&port)?;
            let r = run_proc(&mut s, p);
            match r {
                Ok(r) => {
                    for l in &r.responses {
                        println!("{}", show_response(l));
                    }
                    println!("ok");
                    Ok(0)
                }
                Err(e) => Err(e),
            }
        }
        MachineCommand::CheckMode { port } => {
            let (mut s, _) = connect(&port)?;
            run_proc(&mut s, commands::check_mode())?;
            s.wait_status(Duration::from_secs(3))?;
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::Settings {
            port,
            backup,
            restore,
            diff,
            set,
            json,
        } => settings_command(&port, backup, restore, diff, set, json),
        MachineCommand::ProbeZ { port, plate, probe } => {
            let p = probe::probe_z(plate, probe.params())?;
            let (mut s, _) = connect(&port)?;
            let r = run_proc(&mut s, p)?;
            say(&r);
            println!("{}", status_line(s.live()));
            Ok(0)
        }
        MachineCommand::ProbeEdge {
            port,
            direction,
            diameter,
            zero,
            probe,
        } => {
            let d = direction.to_ascii_lowercase();
            let (axis, sign) = match d.as_str() {
                "x+" | "+x" => (0, 1.0),
                "x-" | "-x" => (0, -1.0),
                "y+" | "+y" => (1, 1.0),
                "y-" | "-y" => (1, -1.0),
                _ => {
                    return Err(Error::invalid(format!(
                        "`{direction}`: give x+, x-, y+ or y-"
                    )))
                }
            };
            let p = probe::probe_edge(axis, sign, diameter, zero, probe.params())?;
            let (mut s, _) = connect(&port)?;
            let r = run_proc(&mut s, p)?;
            say(&r);
            Ok(0)
        }
        MachineCommand::ProbeCorner {
            port,
            corner,
            reach,
            diameter,
            zero,
            probe,
        } => {
            // The stock lies toward +X from a left corner, toward +Y from a front corner.
            let (sx, sy) = match corner.to_ascii_lowercase().as_str() {
                "front-left" => (1.0, 1.0),
                "front-right" => (-1.0, 1.0),
                "back-left" => (1.0, -1.0),
                "back-right" => (-1.0, -1.0),
                _ => {
                    return Err(Error::invalid(format!(
                        "`{corner}`: give front-left, front-right, back-left or back-right"
                    )))
                }
            };
            let p = probe::probe_corner(sx, sy, reach, diameter, zero, probe.params())?;
            let (mut s, _) = connect(&port)?;
            let r = run_proc(&mut s, p)?;
            say(&r);
            Ok(0)
        }
        MachineCommand::ProbeBore {
            port,
            diameter,
            zero,
            probe,
        } => {
            let p = probe::probe_bore(diameter, zero, probe.params())?;
            let (mut s, _) = connect(&port)?;
            let r = run_proc(&mut s, p)?;
            say(&r);
            Ok(0)
        }
        MachineCommand::ToolSetter {
            port,
            at,
            safe_z,
            reference,
            probe,
        } => {
            let xy = parse_xy(&at)?;
            let p = probe::tool_setter(xy, safe_z, reference, probe.params())?;
            let (mut s, _) = connect(&port)?;
            let r = run_proc(&mut s, p)?;
            say(&r);
            if let Some(v) = r.value {
                println!("setter height {v:.4}");
            }
            Ok(0)
        }
        MachineCommand::ProbeGrid {
            port,
            bounds,
            step,
            output,
            clearance,
            depth,
            feed,
        } => probe_grid_command(&port, &bounds, step, &output, clearance, depth, feed),
    }
}

fn settings_command(
    port: &PortArgs,
    backup: Option<PathBuf>,
    restore: Option<PathBuf>,
    diff: bool,
    set: Vec<String>,
    json: bool,
) -> Result<i32> {
    // Check everything that can be checked before touching the port.
    let restore_values = match &restore {
        Some(p) => Some(settings::read_backup(p)?),
        None => None,
    };
    let mut set_values = Vec::new();
    for kv in &set {
        let (k, v) = kv
            .trim_start_matches('$')
            .split_once('=')
            .ok_or_else(|| Error::invalid(format!("--set {kv}: give N=VALUE, e.g. 110=800")))?;
        let n: u16 = k
            .parse()
            .map_err(|_| Error::invalid(format!("--set {kv}: `{k}` is not a setting number")))?;
        settings::check(n, v)?;
        set_values.push((n, v.to_string()));
    }
    let (mut s, m) = connect(port)?;
    run_proc(&mut s, commands::report(Report::Settings))?;
    if let Some(path) = &backup {
        settings::backup(path, &s.live().settings, &s.port())?;
        println!(
            "{} settings written to {}",
            s.live().settings.len(),
            path.display()
        );
        return Ok(0);
    }
    if let Some(values) = restore_values {
        let mut merged = s.live().settings.clone();
        merged.extend(values.clone());
        settings::check_set(&merged)?;
        let list: Vec<(u16, String)> = values.into_iter().collect();
        run_proc(&mut s, commands::write_settings(&list)?)?;
        println!("{} settings restored", list.len());
        return Ok(0);
    }
    if !set_values.is_empty() {
        let mut merged = s.live().settings.clone();
        merged.extend(set_values.iter().cloned());
        settings::check_set(&merged)?;
        run_proc(&mut s, commands::write_settings(&set_values)?)?;
    }
    if diff {
        let rows = settings::diff(&s.live().settings, &m);
        let differ = rows.iter().filter(|r| r.differs).count();
        if json {
            println!(
                "{}",
                serde_json::to_string_pretty(&rows).expect("plain data")
            );
        } else {
            for r in &rows {
                println!(
                    "{} ${:<4} {:<32} controller {:>12} machine file {:>12.3}",
                    if r.differs { "≠" } else { " " },
                    r.number,
                    r.name,
                    r.controller
                        .map(|c| format!("{c:.3}"))
                        .unwrap_or_else(|| "—".into()),
                    r.machine
                );
            }
            println!("{differ} of {} settings differ from {}", rows.len(), m.id);
        }
        return Ok(if differ > 0 { 1 } else { 0 });
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&s.live().settings).expect("plain data")
        );
    } else {
        for (n, v) in &s.live().settings {
            let (name, unit) = settings::info(*n)
                .map(|i| (i.name, i.unit))
                .unwrap_or(("", ""));
            println!("${n:<4}= {v:<12} {name} ({unit})");
        }
    }
    Ok(0)
}

fn probe_grid_command(
    port: &PortArgs,
    bounds: &str,
    step: f64,
    output: &std::path::Path,
    clearance: f64,
    depth: f64,
    feed: f64,
) -> Result<i32> {
    use crate::control::heightmap::{GridSpec, HeightMap};
    let (min, max) = GridSpec::parse_bounds(bounds)?;
    let grid = GridSpec::new(min, max, step)?;
    let p = probe::probe_grid(grid.points(), clearance, depth, feed)?;
    let (mut s, m) = connect(port)?;
    let r = run_proc(&mut s, p)?;
    let mut map = HeightMap::from_points(r.points.iter().map(|p| p.to_array()).collect());
    map.grid = Some(grid);
    map.machine = Some(m.id.clone());
    map.probe_feed = Some(feed);
    map.validate()?;
    map.save(output)?;
    say(&r);
    println!("height map written to {}", output.display());
    Ok(0)
}

/// The exit code for an error of a machine command: 4 when the controller or link failed.
pub fn exit_code(e: &Error) -> i32 {
    if e.kind == ErrorKind::Device {
        4
    } else {
        1
    }
}

/// One line from the controller as an operator reads it (error and setting texts added).
pub fn show_response(r: &Response) -> String {
    r.operator_text()
}
