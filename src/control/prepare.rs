//! Before a program goes to a machine: the pre-flight check (every line through the G-code
//! interpreter in the controller's dialect, the planned run time), and the program that
//! resumes a stopped job with its modal state rebuilt first.

use crate::control::program::{Program, ProgramLine};
use crate::control::protocol::clean_line;
use crate::error::{Error, Result};
use crate::gcode::{self, Diagnostic, Dialect, Interpreter, Motion, Options};
use crate::machine::Machine;
use crate::sim::planner;
use crate::toolpath::{Move, Toolpath};
use glam::DVec3;

/// What the pre-flight check found.
#[derive(Debug, Clone)]
pub struct Preflight {
    /// The cleaned program to stream.
    pub program: Program,
    /// Its canon (program frame).
    pub toolpath: Toolpath,
    /// Errors (lines the controller would reject) and warnings.
    pub diagnostics: Vec<Diagnostic>,
    /// Planned run time on the machine (s).
    pub planned_s: f64,
    /// Lines longer than the controller keeps.
    pub too_long: Vec<usize>,
    /// Axes along which the program spans more than the machine travels (no work
    /// offset can make it fit): (axis, program extent, travel).
    pub too_large: Vec<(char, f64, f64)>,
}

impl Preflight {
    /// True when the controller would reject nothing.
    pub fn is_clean(&self) -> bool {
        self.too_long.is_empty()
            && self.too_large.is_empty()
            && !self.diagnostics.iter().any(|d| d.is_error())
    }
    /// The first problem as an error naming `file` and the line.
    pub fn first_error(&self, file: Option<&std::path::Path>) -> Option<Error> {
        if let Some(d) = self.diagnostics.iter().find(|d| d.is_error()) {
            let mut e = d.to_error(file);
            if let Some(c) = d.code {
                e = e.hint(format!(
                    "Grbl would answer error:{c} ({}); fix the line or pass --force",
                    crate::control::protocol::error_text(c.min(255) as u8)
                ));
            }
            return Some(e);
        }
        if let Some(&(axis, extent, travel)) = self.too_large.first() {
            let mut e = Error::invalid(format!(
                "the program spans {extent:.3} mm in {axis}, the machine travels only {travel:.3} mm"
            ))
            .hint("check the units (G20/G21) and the machine definition");
            if let Some(f) = file {
                e = e.in_file(f);
            }
            return Some(e);
        }
        self.too_long.first().map(|&l| {
            let mut e = Error::invalid("line too long for the controller's line buffer")
                .at_line(l)
                .hint("shorten the line (fewer digits) or split it");
            if let Some(f) = file {
                e = e.in_file(f);
            }
            e
        })
    }
}

/// The interpreter options for `machine` (Grbl dialect for the Grbl family).
pub fn options_for(machine: &Machine) -> Options {
    let mut o = Options::new(Dialect::of(machine.controller));
    o.comments = false;
    o
}

/// Checks `text` for `machine`: interprets every line in the controller's dialect, checks
/// line lengths against the controller's line buffer, and plans the run time.
pub fn preflight(text: &str, machine: &Machine) -> Result<Preflight> {
    let opts = options_for(machine);
    let interpreted = gcode::interpret(&as_sent(text), &opts)?;
    let program = Program::from_text(text);
    let max = machine
        .serial
        .map(|s| s.max_line_length.saturating_sub(1))
        .or(opts.dialect.max_line_chars())
        .unwrap_or(usize::MAX);
    let too_long = program
        .lines
        .iter()
        .filter(|l| l.text.len() > max)
        .map(|l| l.source_line)
        .collect();
    let planned_s = planner::estimate(&interpreted.toolpath, machine).time_s;
    let b = interpreted.toolpath.bounds(None);
    let (lo, hi) = machine.envelope();
    let mut too_large = Vec::new();
    if !b.is_empty() {
        let (size, travel) = (b.size(), hi - lo);
        for (i, axis) in ['X', 'Y', 'Z'].into_iter().enumerate() {
            if size[i] > travel[i] + 1e-6 {
                too_large.push((axis, size[i], travel[i]));
            }
        }
    }
    Ok(Preflight {
        too_large,
        program,
        toolpath: interpreted.toolpath,
        diagnostics: interpreted.diagnostics,
        planned_s,
        too_long,
    })
}

/// How to approach the point where a resumed job continues.
#[derive(Debug, Clone, PartialEq)]
pub struct ResumeOptions {
    /// Height (program Z, mm) to travel at; `None`: the highest Z the program reached
    /// before the resume point (its clearance plane).
    pub safe_z: Option<f64>,
    /// Feed (mm/min) of the final plunge to the resume point; `None`: the program's feed.
    pub plunge_feed: Option<f64>,
    /// Dwell after starting the spindle (s); `None`: the machine's spin-up time.
    pub spin_up_s: Option<f64>,
    /// Where the tool was when the program started (canon frame), for programs whose
    /// first moves depend on it.
    pub start: DVec3,
}

impl Default for ResumeOptions {
    fn default() -> Self {
        ResumeOptions {
            safe_z: None,
            plunge_feed: None,
            spin_up_s: None,
            start: DVec3::ZERO,
        }
    }
}

fn fmt(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// The program that continues `text` at cleaned line `from` (0-based index into
/// [`Program::from_text`]'s lines): the modal state the program had just before that line
/// is rebuilt (units, plane, distance and feed modes, work offset, tool, spindle and
/// coolant, feed), the tool travels at a safe height above the resume point and plunges
/// to it, and then the rest of the program follows. Lines keep their original numbering
/// (`origin`), so the journal continues where it stopped.
pub fn resume_program(
    text: &str,
    from: usize,
    machine: &Machine,
    ro: &ResumeOptions,
) -> Result<Program> {
    let full = Program::from_text(text);
    if from > full.len() {
        return Err(Error::invalid(format!(
            "cannot resume at line index {from}: the program has {} lines",
            full.len()
        )));
    }
    let stop_source = full
        .lines
        .get(from)
        .map(|l| l.source_line)
        .unwrap_or(usize::MAX);
    let mut o = options_for(machine);
    o.start = ro.start;
    let mut interp = Interpreter::new(o);
    let mut highest: Option<f64> = None;
    let mut moved = false;
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        if n >= stop_source {
            break;
        }
        let mut clean = clean_line(line);
        // `$` lines are the controller's own commands (no modal state of the program), and
        // a controller without a tool changer was sent each `M6` line without its `M6`.
        if clean.is_empty() || clean.starts_with('$') {
            continue;
        }
        if !machine.has_tool_changer() {
            clean = ProgramLine::new(n, clean).without_tool_change();
        }
        let moves = interp.line(n as u32, &clean).map_err(|d| {
            d.to_error(None)
                .context("the program before the resume point is not valid")
        })?;
        for m in &moves {
            if let Some(t) = m.target() {
                moved = true;
                highest = Some(highest.map_or(t.z, |h: f64| h.max(t.z)));
            }
        }
    }
    let st = interp.state().clone();
    let at: DVec3 = st.position;
    let safe_z = ro
        .safe_z
        .unwrap_or_else(|| highest.unwrap_or(at.z).max(at.z));
    let mut pre: Vec<String> = Vec::new();
    // Approach in millimetres, absolute, in the canon (G54) frame.
    pre.push("G21G90G17G94G54".into());
    let feed = ro.plunge_feed.or(st.feed).unwrap_or(100.0);
    if moved {
        // The lift starts wherever the machine stopped, which may be mid-ramp with
        // material above the tool's leading edge: at the feed, not as a rapid.
        pre.push(format!("G1Z{}F{}", fmt(safe_z), fmt(feed)));
        pre.push(format!("G0X{}Y{}", fmt(at.x), fmt(at.y)));
    }
    if let Some(dir) = st.spindle {
        let m = match dir {
            crate::toolpath::SpindleDir::Cw => "M3",
            crate::toolpath::SpindleDir::Ccw => "M4",
        };
        pre.push(format!("{m}S{}", fmt(st.spindle_rpm)));
        let dwell = ro.spin_up_s.unwrap_or(machine.spindle.spin_up_s);
        if dwell > 0.0 {
            pre.push(format!("G4P{}", fmt(dwell)));
        }
    }
    match st.coolant() {
        crate::toolpath::Coolant::Off => {}
        crate::toolpath::Coolant::Mist => pre.push("M7".into()),
        crate::toolpath::Coolant::Flood => pre.push("M8".into()),
        crate::toolpath::Coolant::MistAndFlood => {
            pre.push("M7".into());
            pre.push("M8".into());
        }
    }
    if moved && at.z < safe_z {
        pre.push(format!("G1Z{}F{}", fmt(at.z), fmt(feed)));
    }
    // Finally the program's own modes (this may switch to inches or incremental), with its
    // motion mode: the approach leaves G0 or G1 in force, and the next line may move by
    // the program's modal G0/G1/G2/G3 alone (a rapid taken for a feed, or a feed for a
    // rapid into material).
    // Grbl takes G0, G1 and G80 alone; an arc mode only with its arc, so the first line
    // that moves by it alone gets the word.
    let (alone, arc) = match st.motion {
        Motion::Rapid => ("G0", ""),
        Motion::Linear => ("G1", ""),
        Motion::None => ("G80", ""),
        Motion::CwArc => ("", "G2"),
        Motion::CcwArc => ("", "G3"),
        // A G5/G5.1 line moves by its own control points like an arc by its centre; a
        // NURBS block (G5.2 … G5.3) cannot be entered in its middle.
        Motion::Spline(50) => ("", "G5"),
        Motion::Spline(51) => ("", "G5.1"),
        Motion::Probe(_) | Motion::Cycle(_) | Motion::Spline(_) => ("", ""),
    };
    pre.push(clean_line(&st.restore_block()) + alone);
    let mut lines: Vec<ProgramLine> = pre.into_iter().map(|t| ProgramLine::new(0, t)).collect();
    let mut rest = full.lines[from..].to_vec();
    if !arc.is_empty() {
        if let Some(i) = first_modal_move(&rest) {
            rest[i].text = format!("{arc}{}", rest[i].text);
        }
    }
    lines.extend(rest);
    Ok(Program {
        lines,
        starts_at: from,
    })
}

/// The first of `lines` that moves by the modal motion mode alone (axis words and no
/// motion code of its own), unless a line before it sets a motion mode.
fn first_modal_move(lines: &[ProgramLine]) -> Option<usize> {
    for (i, l) in lines.iter().enumerate() {
        let mut b = gcode::Block::default();
        if gcode::parse_line(&l.text, 0, gcode::LexRules::default(), &mut b).is_err() || b.system {
            continue;
        }
        let g = |codes: &[f64]| {
            b.words
                .iter()
                .any(|w| w.letter == b'G' && codes.iter().any(|c| (w.value - c).abs() < 1e-9))
        };
        if g(&[
            0.0, 1.0, 2.0, 3.0, 80.0, 38.2, 38.3, 38.4, 38.5, 73.0, 81.0, 82.0, 83.0,
        ]) {
            return None;
        }
        // Axis words of a non-modal command (G10, G28, G30, G92) are not a motion.
        let axes = b
            .words
            .iter()
            .any(|w| matches!(w.letter, b'X' | b'Y' | b'Z'));
        if axes && !g(&[10.0, 28.0, 30.0, 92.0]) {
            return Some(i);
        }
    }
    None
}

/// `text` as the streamer sends it (each line cleaned, blank where dropped), so that line
/// numbers still match the file.
pub fn as_sent(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for l in text.lines() {
        s.push_str(&clean_line(l));
        s.push('\n');
    }
    s
}

/// The canon of `text` as the controller executes it with the tool starting at `start`
/// (canon frame): motions and state changes only (comments dropped), for comparing with
/// an executed-move log.
pub fn canon_of(text: &str, machine: &Machine, start: DVec3) -> Result<Vec<Move>> {
    let mut o = options_for(machine);
    o.start = start;
    let interpreted = gcode::interpret(&as_sent(text), &o)?;
    Ok(interpreted
        .toolpath
        .moves()
        .filter(|m| !matches!(m, Move::Comment(_)))
        .cloned()
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The moves of `program` as the controller reads it, from `start`.
    fn moves_of(program: &Program, m: &Machine, start: DVec3) -> Vec<Move> {
        let text: String = program
            .lines
            .iter()
            .map(|l| l.text.clone() + "\n")
            .collect();
        canon_of(&text, m, start).unwrap()
    }

    #[test]
    fn a_resumed_line_moves_in_the_programs_own_motion_mode() {
        // Found by tests/resume_by_cut.rs: the approach ends in G0 (or in the G1 plunge),
        // and a line that moves by the program's modal mode alone took the approach's.
        let m = Machine::load("grbl-3018").unwrap();
        let text = "G21G90\nG0Z5\nG0X0Y0\nG1X10F100\nX20\nG0Z2\nX30\nZ-1\n";
        let ro = ResumeOptions::default();
        // Resumed at `X20` (modal G1) after an approach that needs no plunge.
        let p = resume_program(text, 4, &m, &ro).unwrap();
        let at = DVec3::new(10.0, 0.0, 5.0);
        let mv = moves_of(&p, &m, at);
        let x20 = mv
            .iter()
            .find(|mv| mv.target().is_some_and(|t| t.x == 20.0));
        assert!(matches!(x20, Some(Move::Linear { .. })), "{mv:?}");
        // Resumed at `X30` (modal G0) after an approach that ends in a G1 plunge to Z2.
        let ro = ResumeOptions {
            safe_z: Some(10.0),
            ..Default::default()
        };
        let p = resume_program(text, 6, &m, &ro).unwrap();
        let mv = moves_of(&p, &m, DVec3::new(20.0, 0.0, 2.0));
        let x30 = mv
            .iter()
            .find(|mv| mv.target().is_some_and(|t| t.x == 30.0));
        assert!(matches!(x30, Some(Move::Rapid { .. })), "{mv:?}");
    }

    #[test]
    fn a_resume_past_the_last_line_keeps_the_journal_at_the_end() {
        // Found by tests/fault_campaign.rs: a job stopped once every line had run but
        // before its end was seen resumes with nothing of its own left, and its journal
        // read "0 lines executed" after the resumed run completed.
        use crate::control::streamer::{StreamConfig, StreamCore};
        let m = Machine::load("grbl-3018").unwrap();
        let text = "G21G90\nM3S1000\nG0Z5\nG1X10F100\nM5\nM30\n";
        let p = resume_program(text, 6, &m, &ResumeOptions::default()).unwrap();
        assert!(p.lines.iter().all(|l| l.origin.is_none()));
        assert_eq!(p.starts_at, 6);
        let core = StreamCore::new(p, StreamConfig::default());
        assert_eq!(core.executed_origin(), 6);
        let p = resume_program(text, 3, &m, &ResumeOptions::default()).unwrap();
        assert_eq!(
            StreamCore::new(p, StreamConfig::default()).executed_origin(),
            3
        );
    }

    #[test]
    fn a_resume_in_a_modal_arc_gives_the_first_arc_line_its_code() {
        // Grbl refuses G2 alone (error:26, no axis words in the plane): the first line
        // that moves by the modal arc gets the word instead (found by resume_by_cut).
        let m = Machine::load("grbl-3018").unwrap();
        let text = "G21G90\nG0Z5\nG0X0Y0\nG1Z-1F100\nG2X10Y0I5J0\nX0Y0I-5J0\n";
        let p = resume_program(text, 5, &m, &ResumeOptions::default()).unwrap();
        assert_eq!(p.lines.last().unwrap().text, "G2X0Y0I-5J0");
        let mv = moves_of(&p, &m, DVec3::new(10.0, 0.0, -1.0));
        assert!(matches!(mv.last(), Some(Move::Arc { .. })), "{mv:?}");
    }

    #[test]
    fn a_resume_after_system_commands_and_tool_changes_reads_the_program_as_sent() {
        // Found by tests/fault_campaign.rs: `$G` and `T2M6` before the resume point made
        // the resume program fail ("not valid") on a machine without a tool changer.
        let m = Machine::load("grbl-3018").unwrap();
        let text = "G21G90\nG0Z5\n$G\nT2M6\nG0X5Y5\nG1Z-1F100\nX10\n";
        let p = resume_program(text, 6, &m, &ResumeOptions::default()).unwrap();
        let last = p.lines.last().unwrap();
        assert_eq!((last.text.as_str(), last.origin), ("X10", Some(6)));
        assert!(p.lines.iter().any(|l| l.text == "G0X5Y5"), "{p:?}");
    }
}
