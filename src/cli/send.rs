//! `swarf send FILE.nc --port PATH`: pre-flight check, stream with progress, summary;
//! Ctrl-C holds the machine and asks what to do. `--resume JOURNAL` continues a stopped
//! job with its modal state rebuilt. The file is read twice, once for the check and once as
//! it streams, and never held whole (unless `--adapt` or `--map` rewrite it first); the
//! ETA is the pre-flight's planned time scaled by the share of lines answered.
//!
//! Exit codes: 0 done, 1 bad input or failed pre-flight check, 2 usage, 3 the controller
//! rejected a line or raised an alarm, 4 the link or controller failed (lost answer,
//! spontaneous reset, vanished port), 5 stopped by the operator.

use crate::control::journal::JournalState;
use crate::control::prepare::{preflight_reader, resume_source, ResumeOptions};
use crate::control::session::{self, default_journal_path, StreamOptions};
use crate::control::source::{LineSource, ReaderSource, WithLen};
use crate::control::streamer::{
    Command, Event, Outcome, StreamConfig, StreamCore, Summary, HISTORY_LINES,
};
use crate::control::transport::{list_ports, SerialLink};
use crate::error::{Error, Result};
use crate::machine::Machine;
use clap::Args;
use std::io::{BufRead, IsTerminal, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// Arguments of `swarf send`.
#[derive(Args, Debug)]
pub struct SendArgs {
    /// The G-code program (with --resume: taken from the journal unless given).
    pub file: Option<PathBuf>,
    /// Serial port or pty path of the controller.
    #[arg(long)]
    pub port: Option<String>,
    /// Baud rate (default: the machine's, else 115200).
    #[arg(long)]
    pub baud: Option<u32>,
    /// Machine definition (id or TOML path).
    #[arg(long, default_value = "grbl-3018")]
    pub machine: String,
    /// Journal file (default FILE.journal).
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Resume the job recorded in this journal.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// With --resume: the source line to restart from (default: the first line not
    /// certainly executed).
    #[arg(long)]
    pub from: Option<usize>,
    /// With --resume: travel height (program Z) for the approach.
    #[arg(long)]
    pub safe_z: Option<f64>,
    /// Dry run in the controller's check mode ($C).
    #[arg(long)]
    pub check: bool,
    /// Stream even if the pre-flight check finds errors.
    #[arg(long)]
    pub force: bool,
    /// Carry on after `error:N` instead of stopping.
    #[arg(long)]
    pub keep_going: bool,
    /// Status polling rate (Hz).
    #[arg(long, default_value_t = 5.0)]
    pub status_hz: f64,
    /// List serial ports and exit.
    #[arg(long)]
    pub list_ports: bool,
    /// Level the program by this probed height map before streaming (see `swarf level`).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// With --map: longest levelled segment (mm).
    #[arg(long, default_value_t = 1.0)]
    pub segment: f64,
    /// Re-post the program for the machine's controller before streaming (as `swarf post`
    /// with the machine's post), listing every rewrite.
    #[arg(long)]
    pub adapt: bool,
    /// With --adapt: how to read the program (generic, linuxcnc, fanuc, …); default
    /// generic.
    #[arg(long, value_parser = super::post::parse_dialect, default_value = "generic")]
    pub dialect: crate::gcode::Dialect,
    /// With --adapt: a directory where `o<name> call` finds `name.ngc`; repeatable.
    #[arg(long = "subroutine-path", value_name = "DIR")]
    pub subroutine_path: Vec<PathBuf>,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Installs the Ctrl-C handler (sets a flag instead of killing the process).
pub(crate) fn catch_interrupt() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
}

/// True once (per Ctrl-C) after the user pressed Ctrl-C.
pub(crate) fn take_interrupt() -> bool {
    INTERRUPTED.swap(false, Ordering::SeqCst)
}

/// The exit code of a finished stream.
pub fn exit_code(s: &Summary) -> i32 {
    s.outcome.exit_code()
}

pub fn run(a: SendArgs) -> Result<i32> {
    if a.list_ports {
        for (p, d) in list_ports()? {
            println!("{p}\t{d}");
        }
        return Ok(0);
    }
    let machine = Machine::load(&a.machine)?;
    let Some(port) = a.port.clone() else {
        return Err(Error::invalid("no port given").hint("pass --port PATH (see --list-ports)"));
    };
    let resume_state = match &a.resume {
        Some(j) => Some(JournalState::load(j)?),
        None => None,
    };
    let file = a
        .file
        .clone()
        .or_else(|| resume_state.as_ref().and_then(|s| s.program.clone()))
        .ok_or_else(|| Error::invalid("no G-code file given"))?;
    // A program rewritten first (--adapt, --map) is rewritten whole, in memory; any other
    // is read from its file twice, once for the check and once as it streams, and never
    // held whole.
    let rewritten = if a.adapt || a.map.is_some() {
        let mut text = std::fs::read_to_string(&file).map_err(|e| Error::io(&file, &e))?;
        if a.adapt {
            text = adapt_for_send(&text, &a, &file, &machine)?;
        }
        if let Some(map_path) = &a.map {
            text = level_for_send(&text, map_path, &file, a.segment, &machine)?;
        }
        Some(std::sync::Arc::<str>::from(text))
    } else {
        None
    };
    let lines = || -> Result<Box<dyn LineSource>> {
        Ok(match &rewritten {
            Some(text) => Box::new(ReaderSource::new(
                std::io::Cursor::new(SharedText(text.clone())),
                Some(&file),
            )),
            None => Box::new(ReaderSource::open(&file)?),
        })
    };
    // Without a tool changer the job pauses at each M6 for the operator; the controller
    // is sent the line without it (Grbl rejects M6), and that is what is checked.
    let strip = !machine.has_tool_changer();
    let pf = match &rewritten {
        Some(text) => preflight_reader(text.as_bytes(), &machine, strip),
        None => {
            let f = std::fs::File::open(&file).map_err(|e| Error::io(&file, &e))?;
            preflight_reader(
                std::io::BufReader::with_capacity(1 << 16, f),
                &machine,
                strip,
            )
        }
    }
    .map_err(|e| e.in_file(&file))?;
    let pause_at_tool_change = pf.tool_changes > 0 && strip;
    if pause_at_tool_change {
        println!(
            "{} tool change(s): the job pauses at each one until you have fitted the tool",
            pf.tool_changes
        );
    }
    for d in pf.diagnostics.iter().filter(|d| !d.is_error()) {
        eprintln!("{}: {d}", file.display());
    }
    let shown = pf.diagnostics.iter().filter(|d| !d.is_error()).count();
    if pf.warning_count > shown {
        eprintln!(
            "{}: … and {} more warning(s)",
            file.display(),
            pf.warning_count - shown
        );
    }
    if let Some(e) = pf.first_error(Some(&file)) {
        for d in pf.diagnostics.iter().filter(|d| d.is_error()) {
            eprintln!("{}: {d}", file.display());
        }
        if !a.force {
            super::report_error(&e.context("pre-flight check failed"));
            return Ok(1);
        }
    }
    let (source, journal, append): (Box<dyn LineSource>, _, _) = match (&a.resume, &resume_state) {
        (Some(jpath), Some(st)) => {
            let from = match a.from {
                Some(src) => index_at_source_line(lines()?.as_mut(), src)?,
                None => st.executed,
            };
            let ro = ResumeOptions {
                safe_z: a.safe_z,
                ..Default::default()
            };
            let src = resume_source(lines()?.with_len(pf.lines), from, &machine, &ro)
                .map_err(|e| e.in_file(&file))?;
            let at = src
                .resume_line()
                .map(|l| l.to_string())
                .unwrap_or_else(|| "the end".into());
            println!(
                "resuming {} at line {at} ({} lines left) with the modal state rebuilt",
                file.display(),
                pf.lines.saturating_sub(from)
            );
            (Box::new(src), jpath.clone(), true)
        }
        // The streamed program keeps its M6 lines: the streamer pauses there.
        _ => (
            Box::new(lines()?.with_len(pf.lines)),
            a.journal
                .clone()
                .unwrap_or_else(|| default_journal_path(&file)),
            false,
        ),
    };
    println!(
        "{}: {} lines, {} bytes, planned time {}",
        file.display(),
        pf.lines,
        pf.bytes,
        hms(pf.planned_s)
    );
    let baud = a.baud.or(machine.serial.map(|s| s.baud)).unwrap_or(115_200);
    let mut link = SerialLink::open(&port, baud)?;
    let opts = StreamOptions {
        config: StreamConfig {
            stop_on_error: !a.keep_going,
            check_mode: a.check,
            status_interval: 1.0 / a.status_hz.clamp(0.2, 50.0),
            pause_at_tool_change,
            ..Default::default()
        },
        journal: Some(journal.clone()),
        append_journal: append,
        program_path: Some(file.clone()),
        ..Default::default()
    };
    let summary = stream_interactive(&mut link, source, &opts, pf.planned_s, false)?;
    print_summary(&summary, &journal);
    Ok(exit_code(&summary))
}

/// Program text shared between the check and the stream (a rewritten program).
struct SharedText(std::sync::Arc<str>);

impl AsRef<[u8]> for SharedText {
    fn as_ref(&self) -> &[u8] {
        self.0.as_bytes()
    }
}

/// The index of the first cleaned line of `source` at or after source line `src` (the
/// number of lines when none is).
fn index_at_source_line(source: &mut dyn LineSource, src: usize) -> Result<usize> {
    let mut i = 0;
    while let Some(l) = source.next_line()? {
        if l.source_line >= src {
            break;
        }
        i += 1;
    }
    Ok(i)
}

/// The program re-posted for the machine's controller, its rewrites listed first.
fn adapt_for_send(
    text: &str,
    a: &SendArgs,
    file: &std::path::Path,
    machine: &Machine,
) -> Result<String> {
    let mut reading = crate::gcode::Options::new(a.dialect);
    reading.subroutine_path = a.subroutine_path.clone();
    let name = file
        .file_stem()
        .map_or("program".into(), |s| s.to_string_lossy().into_owned());
    let r = crate::post::adapt_for_machine(text, &reading, machine, &name)
        .map_err(|e| e.in_file(file))?;
    for w in &r.input_warnings {
        eprintln!("{}: {w}", file.display());
    }
    for rw in r.rewrites() {
        println!("rewrite: {rw}");
    }
    println!(
        "adapted for {} ({}): {} lines, {} moves read back equal",
        machine.id, machine.default_post, r.posted.lines, r.moves_checked
    );
    Ok(r.posted.text)
}

/// The levelled program text (the map's report on stderr).
fn level_for_send(
    text: &str,
    map_path: &std::path::Path,
    file: &std::path::Path,
    segment: f64,
    machine: &Machine,
) -> Result<String> {
    use crate::control::heightmap::{level_program, HeightMap, LevelOptions};
    let map = HeightMap::load(map_path)?;
    let post = crate::post::Post::load(&machine.default_post)?;
    let mut opts = LevelOptions {
        map_name: map_path.display().to_string(),
        program: file.display().to_string(),
        ..Default::default()
    };
    opts.warp.max_segment = segment;
    let lev = level_program(text, &map, &opts, &post, machine).map_err(|e| e.in_file(file))?;
    for w in &lev.warnings {
        eprintln!("swarf: warning: {w}");
    }
    println!(
        "levelled by {} ({} points)",
        map_path.display(),
        map.points.len()
    );
    Ok(lev.text)
}

/// The source line of the program pause the controller is in: the last `M0` among the
/// lines answered (the lines after it are answered while it waits, a few at most; the
/// streamer keeps [`HISTORY_LINES`] of them).
fn pause_line(core: &StreamCore) -> usize {
    let is_pause = |t: &str| {
        let t = t.to_ascii_uppercase();
        t.split(|c: char| !c.is_ascii_alphanumeric() && c != '.')
            .any(|w| w == "M0" || w == "M00")
    };
    let acked = core.acked();
    let answered = (acked.saturating_sub(HISTORY_LINES)..acked)
        .rev()
        .filter_map(|i| core.line(i));
    let mut last = None;
    for l in answered {
        last.get_or_insert(l.source_line);
        if is_pause(&l.text) {
            return l.source_line;
        }
    }
    last.unwrap_or(0)
}

/// Asks the operator at a pause: true to go on (Enter), false to stop (`stop`, or no
/// input at all).
fn operator_goes_on(bar: Option<&indicatif::ProgressBar>, what: &str) -> bool {
    let ask = || {
        eprint!("\n{what}, then press Enter (or type `stop`): ");
        let _ = std::io::stderr().flush();
        let mut answer = String::new();
        let n = std::io::stdin().lock().read_line(&mut answer).unwrap_or(0);
        (n, answer)
    };
    let (n, answer) = match bar {
        Some(b) => b.suspend(ask),
        None => ask(),
    };
    n > 0 && !answer.trim().eq_ignore_ascii_case("stop")
}

/// Streams `program` on a worker thread while this thread draws progress and watches
/// Ctrl-C (a hold); the operator is asked at each
/// tool change and program pause; with `simulated_operator` (the demo) pauses are resumed
/// at once.
pub(crate) fn stream_interactive(
    link: &mut SerialLink,
    source: Box<dyn LineSource>,
    opts: &StreamOptions,
    planned_s: f64,
    simulated_operator: bool,
) -> Result<Summary> {
    catch_interrupt();
    let (ctx, crx) = mpsc::channel::<Command>();
    let total = source.len_hint().unwrap_or(0) as u64;
    let (progress, bar) = super::progress_bar("lines");
    if let Some(b) = &bar {
        b.set_length(total);
    }
    let interactive = std::io::stdin().is_terminal();
    let worker_bar = bar.clone();
    let tool_ctx = ctx.clone();
    std::thread::scope(|s| {
        let worker = s.spawn(move || {
            let bar = worker_bar;
            let mut on_event = |core: &StreamCore, ev: &Event| {
                if let Some(b) = &bar {
                    if let Event::Acked { .. } = ev {
                        let total = core.total_lines().unwrap_or(0).max(1);
                        let done = core.acked() as f64 / total as f64;
                        b.set_message(format!("ETA {}", hms(planned_s * (1.0 - done))));
                    }
                }
                match ev {
                    Event::Fault(f) => eprintln!("swarf: {f}"),
                    Event::Message(m) => eprintln!("controller: {m}"),
                    Event::ToolChange { idx, tool } => {
                        // The machine is at rest with everything before the M6 done.
                        let line = core.line(*idx).map_or(0, |l| l.source_line);
                        let go = operator_goes_on(
                            bar.as_ref(),
                            &format!("line {line}: tool change — fit tool T{tool}, set its length"),
                        );
                        let _ = tool_ctx.send(if go { Command::Continue } else { Command::Stop });
                    }
                    Event::Paused => {
                        // The program's M0 (or the machine's hold button): cycle start goes on.
                        let line = pause_line(core);
                        let go = if simulated_operator {
                            eprintln!("\nline {line}: program paused (M0); the simulated operator resumes");
                            true
                        } else {
                            operator_goes_on(
                                bar.as_ref(),
                                &format!("line {line}: program paused (M0) — do what it asks"),
                            )
                        };
                        let _ = tool_ctx.send(if go { Command::Resume } else { Command::Stop });
                    }
                    _ => {}
                }
            };
            session::stream_source(link, source, opts, Some(&crx), &progress, &mut on_event)
        });
        loop {
            if worker.is_finished() {
                break;
            }
            if take_interrupt() {
                let _ = ctx.send(Command::Hold);
                if interactive {
                    let ask = || {
                        eprint!("\nfeed hold. [r]esume or [s]top? ");
                        let _ = std::io::stderr().flush();
                        let mut answer = String::new();
                        let _ = std::io::stdin().lock().read_line(&mut answer);
                        answer
                    };
                    let answer = match &bar {
                        Some(b) => b.suspend(ask),
                        None => ask(),
                    };
                    if answer.trim_start().starts_with('r') {
                        let _ = ctx.send(Command::Resume);
                    } else {
                        let _ = ctx.send(Command::Stop);
                    }
                } else {
                    let _ = ctx.send(Command::Stop);
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let r = worker
            .join()
            .unwrap_or_else(|_| Err(Error::device("the streaming thread panicked")));
        if let Some(b) = &bar {
            b.finish_and_clear();
        }
        r
    })
}

pub(crate) fn print_summary(s: &Summary, journal: &std::path::Path) {
    let last = s
        .last_executed_line
        .map(|l| format!("line {l}"))
        .unwrap_or_else(|| "none".into());
    println!(
        "{}: {}/{} lines answered, {} bytes, {:.1} s, peak RX use {}/{} bytes, last line certainly executed: {last}",
        match &s.outcome {
            Outcome::Completed => "done".to_string(),
            Outcome::Failed(f) => format!("stopped ({f})"),
        },
        s.acked,
        s.lines,
        s.bytes_sent,
        s.elapsed.as_secs_f64(),
        s.max_inflight_bytes,
        s.rx_buffer
    );
    if s.outcome != Outcome::Completed {
        println!(
            "journal: {} — continue with `swarf send --resume {} --port …`",
            journal.display(),
            journal.display()
        );
    }
}

/// `1h02m03s`-style duration.
pub(crate) fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m{:02}s", s / 3600, s / 60 % 60, s % 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}
