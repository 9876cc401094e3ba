//! Before a program goes to a machine: the pre-flight check (every line through the G-code
//! interpreter in the controller's dialect, the planned run time), and the program that
//! resumes a stopped job with its modal state rebuilt first.

use crate::control::program::{Program, ProgramLine};
use crate::control::protocol::clean_line;
use crate::control::source::{LineSource, ReaderSource};
use crate::error::{Error, Result};
use crate::gcode::{self, Diagnostic, Dialect, Interpreter, Motion, Options};
use crate::geom::Aabb3;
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
        is_clean(&self.diagnostics, &self.too_long, &self.too_large)
    }
    /// The first problem as an error naming `file` and the line.
    pub fn first_error(&self, file: Option<&std::path::Path>) -> Option<Error> {
        first_error(&self.diagnostics, &self.too_long, &self.too_large, file)
    }
}

fn is_clean(
    diagnostics: &[Diagnostic],
    too_long: &[usize],
    too_large: &[(char, f64, f64)],
) -> bool {
    too_long.is_empty() && too_large.is_empty() && !diagnostics.iter().any(|d| d.is_error())
}

/// The first problem the pre-flight check found, as an error naming `file` and the line.
fn first_error(
    diagnostics: &[Diagnostic],
    too_long: &[usize],
    too_large: &[(char, f64, f64)],
    file: Option<&std::path::Path>,
) -> Option<Error> {
    {
        if let Some(d) = diagnostics.iter().find(|d| d.is_error()) {
            let mut e = d.to_error(file);
            if let Some(c) = d.code {
                e = e.hint(format!(
                    "Grbl would answer error:{c} ({}); fix the line or pass --force",
                    crate::control::protocol::error_text(c.min(255) as u8)
                ));
            }
            return Some(e);
        }
        if let Some(&(axis, extent, travel)) = too_large.first() {
            let mut e = Error::invalid(format!(
                "the program spans {extent:.3} mm in {axis}, the machine travels only {travel:.3} mm"
            ))
            .hint("check the units (G20/G21) and the machine definition");
            if let Some(f) = file {
                e = e.in_file(f);
            }
            return Some(e);
        }
        too_long.first().map(|&l| {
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
    let max = max_line_chars(machine, &opts);
    let too_long = program
        .lines
        .iter()
        .filter(|l| l.text.len() > max)
        .map(|l| l.source_line)
        .collect();
    let planned_s = planner::estimate(&interpreted.toolpath, machine).time_s;
    let too_large = too_large(&interpreted.toolpath.bounds(None), machine);
    Ok(Preflight {
        too_large,
        program,
        toolpath: interpreted.toolpath,
        diagnostics: interpreted.diagnostics,
        planned_s,
        too_long,
    })
}

/// The axes along which bounds `b` span more than `machine` travels.
fn too_large(b: &Aabb3, machine: &Machine) -> Vec<(char, f64, f64)> {
    let (lo, hi) = machine.envelope();
    let mut out = Vec::new();
    if !b.is_empty() {
        let (size, travel) = (b.size(), hi - lo);
        for (i, axis) in ['X', 'Y', 'Z'].into_iter().enumerate() {
            if size[i] > travel[i] + 1e-6 {
                out.push((axis, size[i], travel[i]));
            }
        }
    }
    out
}

/// Diagnostics of each severity [`preflight_reader`] keeps (all are counted).
pub const MAX_DIAGNOSTICS: usize = 1000;

/// What the streaming pre-flight check found ([`preflight_reader`]): the findings of
/// [`preflight`] without the program and its canon.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// Lines to stream (cleaned, not empty) and their bytes on the wire (as checked).
    pub lines: usize,
    pub bytes: usize,
    /// Lines with an `M6`.
    pub tool_changes: usize,
    /// Errors and warnings in line order, at most [`MAX_DIAGNOSTICS`] of each kind.
    pub diagnostics: Vec<Diagnostic>,
    /// All errors and warnings, counted.
    pub error_count: usize,
    pub warning_count: usize,
    /// Planned run time on the machine (s).
    pub planned_s: f64,
    /// Lines longer than the controller keeps (at most [`MAX_DIAGNOSTICS`]).
    pub too_long: Vec<usize>,
    /// Axes along which the program spans more than the machine travels.
    pub too_large: Vec<(char, f64, f64)>,
}

impl Checked {
    /// True when the controller would reject nothing.
    pub fn is_clean(&self) -> bool {
        is_clean(&self.diagnostics, &self.too_long, &self.too_large)
    }
    /// The first problem as an error naming `file` and the line.
    pub fn first_error(&self, file: Option<&std::path::Path>) -> Option<Error> {
        first_error(&self.diagnostics, &self.too_long, &self.too_large, file)
    }
}

/// A program's lines as the controller is sent them (cleaned, blank where dropped, `M6`
/// taken out when `strip_tool_changes`), read from a reader line by line, counting the lines
/// and bytes to send and the lines too long for the controller.
struct AsSent<R> {
    inner: R,
    raw: Vec<u8>,
    out: Vec<u8>,
    pos: usize,
    strip_tool_changes: bool,
    max_chars: usize,
    source_line: usize,
    lines: usize,
    bytes: usize,
    tool_changes: usize,
    too_long: Vec<usize>,
}

impl<R: std::io::BufRead> std::io::Read for AsSent<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = {
            let b = std::io::BufRead::fill_buf(self)?;
            let n = b.len().min(buf.len());
            buf[..n].copy_from_slice(&b[..n]);
            n
        };
        std::io::BufRead::consume(self, n);
        Ok(n)
    }
}

impl<R: std::io::BufRead> std::io::BufRead for AsSent<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        if self.pos >= self.out.len() {
            self.out.clear();
            self.pos = 0;
            if crate::control::source::read_line(&mut self.inner, &mut self.raw)? {
                self.source_line += 1;
                let text = std::str::from_utf8(&self.raw).map_err(|_| {
                    std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        format!("line {}: not valid UTF-8 text", self.source_line),
                    )
                })?;
                let l = ProgramLine::new(self.source_line, clean_line(text));
                self.tool_changes += usize::from(l.tool_change.is_some());
                let clean = match l.tool_change {
                    // An M6 alone becomes the sync point the pause is.
                    Some(_) if self.strip_tool_changes => Some(l.without_tool_change())
                        .filter(|t| !t.is_empty())
                        .unwrap_or_else(|| "G4P0".into()),
                    _ => l.text,
                };
                if !clean.is_empty() {
                    self.lines += 1;
                    self.bytes += clean.len() + 1;
                    if clean.len() > self.max_chars && self.too_long.len() < MAX_DIAGNOSTICS {
                        self.too_long.push(self.source_line);
                    }
                }
                self.out.extend_from_slice(clean.as_bytes());
                self.out.push(b'\n');
            }
        }
        Ok(&self.out[self.pos..])
    }
    fn consume(&mut self, n: usize) {
        self.pos += n;
    }
}

/// Gathers what the pre-flight check needs from the canon as it streams by.
struct CheckSink {
    cfg: planner::PlannerConfig,
    /// Started at the first motion target, as [`planner::estimate`] starts; until then
    /// the moves wait (at most [`MAX_DIAGNOSTICS`], then it starts at work zero).
    estimator: Option<planner::Estimator>,
    waiting: Vec<Move>,
    position: Option<DVec3>,
    bounds: Aabb3,
    diagnostics: Vec<Diagnostic>,
    errors: usize,
    warnings: usize,
}

impl CheckSink {
    fn start(&mut self, at: DVec3) {
        let mut e = planner::Estimator::new(&self.cfg, at);
        for m in self.waiting.drain(..) {
            e.push(&m);
        }
        self.estimator = Some(e);
    }
}

impl gcode::ngc::Sink for CheckSink {
    fn block(&mut self, _line: u32, _from: DVec3, moves: &[Move]) {
        for m in moves {
            let to = m.target();
            if let Some(t) = to {
                // Bounds as `Toolpath::bounds(None)` walks them: from the first target.
                let from = self.position.unwrap_or(t);
                self.bounds = self.bounds.union(&crate::toolpath::move_bounds(from, m));
                self.position = Some(t);
            }
            match &mut self.estimator {
                Some(e) => e.push(m),
                None => {
                    self.waiting.push(m.clone());
                    if let Some(t) = to {
                        self.start(t);
                    } else if self.waiting.len() >= MAX_DIAGNOSTICS {
                        self.start(DVec3::ZERO);
                    }
                }
            }
        }
    }
    fn diagnostic(&mut self, d: Diagnostic) {
        let count = if d.is_error() {
            &mut self.errors
        } else {
            &mut self.warnings
        };
        *count += 1;
        if *count <= MAX_DIAGNOSTICS {
            self.diagnostics.push(d);
        }
    }
}

/// [`preflight`] of a program read from `reader` line by line, memory independent of its
/// length (as far as [`gcode::interpret_reader`] streams: plain G-code all the way). With
/// `strip_tool_changes` the lines are checked as a controller without a tool changer is
/// sent them (each `M6` taken out, [`crate::control::program::without_tool_changes`]).
pub fn preflight_reader<R: std::io::BufRead>(
    reader: R,
    machine: &Machine,
    strip_tool_changes: bool,
) -> Result<Checked> {
    let opts = options_for(machine);
    let mut lines = AsSent {
        inner: reader,
        raw: Vec::with_capacity(256),
        out: Vec::with_capacity(256),
        pos: 0,
        strip_tool_changes,
        max_chars: max_line_chars(machine, &opts),
        source_line: 0,
        lines: 0,
        bytes: 0,
        tool_changes: 0,
        too_long: Vec::new(),
    };
    let mut sink = CheckSink {
        cfg: planner::PlannerConfig::from_machine(machine),
        estimator: None,
        waiting: Vec::new(),
        position: None,
        bounds: Aabb3::EMPTY,
        diagnostics: Vec::new(),
        errors: 0,
        warnings: 0,
    };
    gcode::interpret_reader(&mut lines, &opts, &mut sink)?;
    if sink.estimator.is_none() {
        sink.start(DVec3::ZERO);
    }
    let planned_s = sink.estimator.take().map_or(0.0, |e| e.finish().time_s);
    Ok(Checked {
        lines: lines.lines,
        bytes: lines.bytes,
        tool_changes: lines.tool_changes,
        too_large: too_large(&sink.bounds, machine),
        diagnostics: sink.diagnostics,
        error_count: sink.errors,
        warning_count: sink.warnings,
        planned_s,
        too_long: lines.too_long,
    })
}

/// Longest line (characters, cleaned) the controller keeps.
fn max_line_chars(machine: &Machine, opts: &Options) -> usize {
    machine
        .serial
        .map(|s| s.max_line_length.saturating_sub(1))
        .or(opts.dialect.max_line_chars())
        .unwrap_or(usize::MAX)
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
/// [`Program::from_text`]'s lines): [`resume_source`] of its lines, collected.
pub fn resume_program(
    text: &str,
    from: usize,
    machine: &Machine,
    ro: &ResumeOptions,
) -> Result<Program> {
    let mut src = resume_source(ReaderSource::new(text.as_bytes(), None), from, machine, ro)?;
    Ok(Program {
        lines: crate::control::source::collect(&mut src)?,
        starts_at: from,
    })
}

/// The lines that continue the program `source` gives at its line `from` (0-based index
/// of its cleaned lines): the modal state the program had just before that line is rebuilt
/// (units, plane, distance and feed modes, work offset, tool, spindle and coolant, feed),
/// the tool travels at a safe height above the resume point and plunges to it, and then
/// the rest of the program follows, read on from `source` as it is needed. Lines keep their
/// original numbering (`origin`), so the journal continues where it stopped.
pub fn resume_source<S: LineSource>(
    mut source: S,
    from: usize,
    machine: &Machine,
    ro: &ResumeOptions,
) -> Result<ResumeSource<S>> {
    let mut o = options_for(machine);
    o.start = ro.start;
    let mut interp = Interpreter::new(o);
    let mut highest: Option<f64> = None;
    let mut moved = false;
    for i in 0..from {
        let Some(line) = source.next_line()? else {
            return Err(Error::invalid(format!(
                "cannot resume at line index {from}: the program has {i} lines"
            )));
        };
        // `$` lines are the controller's own commands (no modal state of the program), and
        // a controller without a tool changer was sent each `M6` line without its `M6`.
        if line.text.starts_with('$') {
            continue;
        }
        let clean = if machine.has_tool_changer() {
            line.text.clone()
        } else {
            line.without_tool_change()
        };
        let moves = interp.line(line.source_line as u32, &clean).map_err(|d| {
            d.to_error(None)
                .context("the program before the resume point is not valid")
        })?;
        drop(interp.take_warnings());
        for m in &moves {
            if let Some(t) = m.target() {
                moved = true;
                highest = Some(highest.map_or(t.z, |h: f64| h.max(t.z)));
            }
        }
    }
    let held = source.next_line()?;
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
    let pre: Vec<ProgramLine> = pre.into_iter().map(|t| ProgramLine::new(0, t)).collect();
    let len = source
        .len_hint()
        .map(|n| pre.len() + n.saturating_sub(from));
    Ok(ResumeSource {
        pre: pre.into_iter(),
        resume_line: held.as_ref().map(|l| l.source_line),
        held,
        rest: source,
        arc,
        from,
        len,
    })
}

/// The lines of a resumed job ([`resume_source`]): the preamble, then the program from the
/// resume point on.
pub struct ResumeSource<S> {
    pre: std::vec::IntoIter<ProgramLine>,
    held: Option<ProgramLine>,
    rest: S,
    /// The arc code the first line that moves by the modal mode alone gets ("" once given,
    /// or when none is needed).
    arc: &'static str,
    from: usize,
    len: Option<usize>,
    resume_line: Option<usize>,
}

impl<S> ResumeSource<S> {
    /// The source line the program resumes at (`None`: at its end).
    pub fn resume_line(&self) -> Option<usize> {
        self.resume_line
    }
}

impl<S: LineSource> LineSource for ResumeSource<S> {
    fn next_line(&mut self) -> Result<Option<ProgramLine>> {
        if let Some(l) = self.pre.next() {
            return Ok(Some(l));
        }
        let mut line = match self.held.take() {
            Some(l) => l,
            None => match self.rest.next_line()? {
                Some(l) => l,
                None => return Ok(None),
            },
        };
        if !self.arc.is_empty() {
            match moves_by_modal_mode(&line) {
                Some(true) => {
                    line.text = format!("{}{}", self.arc, line.text);
                    self.arc = "";
                }
                Some(false) => self.arc = "",
                None => {}
            }
        }
        Ok(Some(line))
    }
    fn len_hint(&self) -> Option<usize> {
        self.len
    }
    fn origin_start(&self) -> usize {
        self.from
    }
}

/// Whether `l` moves by the modal motion mode alone (axis words and no motion code of its
/// own): `Some(true)`; `Some(false)` when it sets a motion mode; `None` when it does
/// neither, so a later line decides.
fn moves_by_modal_mode(l: &ProgramLine) -> Option<bool> {
    let mut b = gcode::Block::default();
    if gcode::parse_line(&l.text, 0, gcode::LexRules::default(), &mut b).is_err() || b.system {
        return None;
    }
    let g = |codes: &[f64]| {
        b.words
            .iter()
            .any(|w| w.letter == b'G' && codes.iter().any(|c| (w.value - c).abs() < 1e-9))
    };
    if g(&[
        0.0, 1.0, 2.0, 3.0, 80.0, 38.2, 38.3, 38.4, 38.5, 73.0, 81.0, 82.0, 83.0,
    ]) {
        return Some(false);
    }
    // Axis words of a non-modal command (G10, G28, G30, G92) are not a motion.
    let axes = b
        .words
        .iter()
        .any(|w| matches!(w.letter, b'X' | b'Y' | b'Z'));
    (axes && !g(&[10.0, 28.0, 30.0, 92.0])).then_some(true)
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
    use crate::control::program::without_tool_changes;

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
    fn the_streaming_check_finds_what_the_whole_program_check_finds() {
        let m = Machine::load("grbl-3018").unwrap();
        let long = format!("G1X1Y{}F100", "1".repeat(90));
        let programs = [
            "(hdr)\nG21G90\nM3S10000\nG4P1\nG0Z5\nG0X1Y1\nG1Z-1F200\nG2X11Y1I5J0\nG1X20\nG0Z5\nM5\nM30\n",
            "G0 X1\nG0 G1 X2\nG0 X3\n",
            "G21\nG0X0Y0\nG0X5000\nG0X0\n",
            "T2 M6\nG0X1\nM6\nG1X2F100\n",
            &long,
            "",
            "M3S1000\nG4P0.5\n",
            "G20\nG0X1Y1\nG1X2F10\nG91\nG1X1Y1\n$H\nG90G0X0\n",
        ];
        for text in programs {
            for strip in [false, true] {
                let checked = if strip {
                    without_tool_changes(text).0
                } else {
                    text.to_string()
                };
                let whole = preflight(&checked, &m).unwrap();
                let s = preflight_reader(text.as_bytes(), &m, strip).unwrap();
                assert_eq!(s.diagnostics, whole.diagnostics, "{text:?}");
                assert_eq!(s.error_count + s.warning_count, whole.diagnostics.len());
                assert_eq!(s.too_long, whole.too_long, "{text:?}");
                assert_eq!(s.too_large, whole.too_large, "{text:?}");
                assert!((s.planned_s - whole.planned_s).abs() < 1e-9, "{text:?}");
                assert_eq!(s.lines, whole.program.len(), "{text:?}");
                assert_eq!(s.bytes, whole.program.bytes(), "{text:?}");
                assert_eq!(s.is_clean(), whole.is_clean());
                assert_eq!(
                    s.first_error(None).map(|e| e.to_string()),
                    whole.first_error(None).map(|e| e.to_string())
                );
                let m6 = Program::from_text(text)
                    .lines
                    .iter()
                    .filter(|l| l.tool_change.is_some())
                    .count();
                assert_eq!(s.tool_changes, m6);
            }
        }
        // A line that is not text is an error naming it.
        let e = preflight_reader(&b"G0X1\nG0X\xff\n"[..], &m, false).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
    }

    #[test]
    fn a_resume_streamed_from_a_reader_counts_its_lines_and_starts_at_the_point() {
        use crate::control::source::WithLen;
        let m = Machine::load("grbl-3018").unwrap();
        let text = "G21G90\nG0Z5\nG0X0Y0\nG1Z-1F100\nG2X10Y0I5J0\nM0\nX0Y0I-5J0\nG1X3\n";
        let n = Program::from_text(text).len();
        for from in 0..=n {
            let src = ReaderSource::new(text.as_bytes(), None).with_len(n);
            let mut r = resume_source(src, from, &m, &ResumeOptions::default()).unwrap();
            assert_eq!(r.origin_start(), from);
            let hint = r.len_hint();
            let lines = crate::control::source::collect(&mut r).unwrap();
            assert_eq!(hint, Some(lines.len()));
            // The program's own lines from the resume point on, numbered as in the file.
            let own: Vec<_> = lines.iter().filter_map(|l| l.origin).collect();
            assert_eq!(own, (from..n).collect::<Vec<_>>());
        }
        let e = resume_program(text, 99, &m, &ResumeOptions::default()).unwrap_err();
        assert!(e.to_string().contains("8 lines"), "{e}");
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
