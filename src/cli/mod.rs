//! The `swarf` command: a thin layer over the library. Each subcommand lives in its own
//! file; this one parses arguments, dispatches, and maps errors to exit codes
//! (0 success, 1 bad input or failed check, 2 usage).

mod check;
mod console;
mod demo;
mod emulate;
mod feeds;
#[cfg(feature = "gui")]
mod gui;
mod info;
mod level;
mod machine;
mod plan;
mod post;
mod run;
mod send;
mod sim;
mod slice;
mod surface;
mod terminal;

use crate::error::Error;
use crate::progress::Progress;
use clap::{Parser, Subcommand};
use std::io::IsTerminal;

/// swarf: CAM and NC machine control — models to toolpaths to G-code to the machine.
#[derive(Parser, Debug)]
#[command(name = "swarf", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Open the workstation window.
    #[cfg(feature = "gui")]
    Gui(gui::GuiArgs),
    /// Print a mesh's measures and validity report.
    Info(info::InfoArgs),
    /// Check a G-code program against a machine: envelope, feeds, speeds, tools, lines.
    Check(check::CheckArgs),
    /// Run a job: model + setup + tools + operations → toolpath (and G-code, simulation).
    Run(run::RunArgs),
    /// Find a model's or drawing's machining features and plan a job that cuts them.
    Plan(plan::PlanArgs),
    /// Spindle speed and feeds for a tool in a material on a machine, with the reasoning.
    Feeds(feeds::FeedsArgs),
    /// Slice a mesh at heights: per level the loops, holes, area and perimeter.
    Slice(slice::SliceArgs),
    /// Simulate a G-code program on stock: removal, crashes, gouges, cycle time, pictures.
    Sim(sim::SimArgs),
    /// Re-post a G-code program for another controller, listing every rewrite.
    Post(post::PostArgs),
    /// Stream a G-code program to a controller (pre-flight check, progress, journal).
    Send(send::SendArgs),
    /// Run a simulated Grbl 1.1 on a pseudo-terminal and print its path.
    Emulate(emulate::EmulateArgs),
    /// Stream a demo program to a simulated controller started in-process.
    Demo(demo::DemoArgs),
    /// The drop-cutter's cutter-location grid of a model as CSV (x, y, tool-tip z).
    Surface(surface::SurfaceArgs),
    /// Level a G-code program by a probed height map (Z warped, long moves split).
    Level(level::LevelArgs),
    /// Machine control: status, home, unlock, reset, jog, zero, probe, settings.
    Machine(machine::MachineArgs),
    /// An interactive console on the machine: live status, MDI with history, jog, hold,
    /// resume and overrides.
    Console(console::ConsoleArgs),
}

/// Exit status of the command.
pub type ExitCode = i32;

/// Parses the command line and runs it; returns the process exit code.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    let result = match cli.command {
        #[cfg(feature = "gui")]
        Command::Gui(a) => gui::run(a),
        Command::Info(a) => info::run(a),
        Command::Run(a) => run::run(a),
        Command::Feeds(a) => feeds::run(a),
        Command::Plan(a) => plan::run(a),
        Command::Check(a) => check::run(a),
        Command::Slice(a) => slice::run(a),
        Command::Sim(a) => sim::run(a),
        Command::Post(a) => post::run(a),
        Command::Send(a) => send::run(a),
        Command::Emulate(a) => emulate::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Surface(a) => surface::run(a),
        Command::Level(a) => level::run(a),
        Command::Machine(a) => {
            return match machine::run(a) {
                Ok(c) => c,
                Err(e) => {
                    report_error(&e);
                    machine::exit_code(&e)
                }
            }
        }
        Command::Console(a) => console::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            report_error(&e);
            1
        }
    }
}

/// Prints an error as one readable paragraph on stderr.
pub fn report_error(e: &Error) {
    eprintln!("swarf: error: {e}");
}

/// A progress handle that draws a bar on stderr when stdout is a terminal, and nothing
/// otherwise. The bar is cleared when the returned guard is dropped.
pub fn progress_bar(label: &str) -> (Progress, Option<indicatif::ProgressBar>) {
    if !std::io::stdout().is_terminal() {
        return (Progress::none(), None);
    }
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg:>12} [{bar:40}] {percent:>3}% {elapsed_precise} ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(label.to_string());
    let b = bar.clone();
    let p = Progress::with_listener(move |done, total| {
        if b.length() != Some(total) {
            b.set_length(total);
        }
        b.set_position(done);
    });
    (p, Some(bar))
}

/// A spinner on stderr for work of unknown length (loading a model), when stdout is a
/// terminal; `None` otherwise. Finish it with `finish_and_clear`.
pub fn spinner(label: &str) -> Option<indicatif::ProgressBar> {
    if !std::io::stdout().is_terminal() {
        return None;
    }
    let s = indicatif::ProgressBar::new_spinner();
    s.set_message(label.to_string());
    s.enable_steady_tick(std::time::Duration::from_millis(100));
    Some(s)
}

/// The scale from a model's declared units (`--units mm|inch`) to millimetres.
pub fn units_scale(units: &str) -> crate::Result<f64> {
    match units {
        "mm" => Ok(1.0),
        "inch" | "in" => Ok(25.4),
        u => Err(crate::Error::invalid(format!(
            "--units {u}: use mm or inch"
        ))),
    }
}
