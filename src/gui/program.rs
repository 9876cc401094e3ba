//! The program shown in the window: its text, its canon read back by the interpreter in
//! the dialect of its post or machine (so every move knows its source line, for swarf's
//! own posts as for any `.nc` file), the maps from lines to moves and back, and the
//! findings of the check as `swarf check` computes them.
//!
//! No egui in here: the G-code view, the playback and the report pane read it.

use crate::error::{Error, Result};
use crate::gcode::{self, check_reader, Diagnostic, Dialect, LintOptions, LintReport, Options};
use crate::geom::DVec3;
use crate::machine::Machine;
use crate::post::{Post, Posted};
use crate::toolpath::{Move, Section, Toolpath};
use std::ops::Range;
use std::path::Path;

/// A move of the canon: its section and its index within that section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MoveRef {
    pub section: usize,
    pub index: usize,
}

/// How a program is read: the controller's dialect, the machine to check it against (if
/// known), where the tool starts and the block-delete switch, as `swarf check` and
/// `swarf sim` take them.
#[derive(Debug, Clone)]
pub struct Reading {
    pub dialect: Dialect,
    /// The machine the lint checks against; without one only the interpreter's findings
    /// are shown.
    pub machine: Option<Machine>,
    /// Longest line the controller takes (characters), if limited.
    pub max_line_length: Option<usize>,
    /// Where the tool is before the first line (work coordinates).
    pub start: DVec3,
    pub block_delete: bool,
}

impl Reading {
    /// A program of unknown origin, read leniently and checked against nothing.
    pub fn generic() -> Self {
        Reading {
            dialect: Dialect::Generic,
            machine: None,
            max_line_length: None,
            start: DVec3::ZERO,
            block_delete: false,
        }
    }

    /// A program for `machine`, in the dialect of `post` (else of the machine's
    /// controller), with the post's line limit: what `swarf check --machine --post` uses.
    pub fn for_machine(machine: Machine, post: Option<&Post>) -> Self {
        let lint = LintOptions::new(machine);
        let mut r = Reading {
            dialect: lint.dialect,
            max_line_length: lint.max_line_length,
            machine: Some(lint.machine),
            ..Reading::generic()
        };
        if let Some(p) = post {
            r.dialect = p.def.dialect;
            if p.def.lines.max_length > 0 {
                r.max_line_length = Some(p.def.lines.max_length);
            }
        }
        r
    }

    /// A machine (shipped id or TOML file) and its default post, by name.
    pub fn load(machine: &str) -> Result<Self> {
        let machine = Machine::load(machine)?;
        let post = Post::load(&machine.default_post)?;
        Ok(Reading::for_machine(machine, Some(&post)))
    }
}

/// Marks a line that starts no motion.
const NO_MOVE: u32 = u32::MAX;

/// One program as the window shows it. Lines are numbered from 1, as in the findings.
#[derive(Debug, Clone)]
pub struct ProgramDoc {
    /// What the program is called (its file name, or the job's name).
    pub name: String,
    text: String,
    /// Byte range of each line in `text` (without its line ending).
    lines: Vec<Range<usize>>,
    pub reading: Reading,
    /// The canon the text stands for, with the source line of every move.
    pub toolpath: Toolpath,
    /// Findings in line order: the lint's when a machine is known, else the interpreter's.
    pub findings: Vec<Diagnostic>,
    /// The lint's summary, when a machine is known.
    pub lint: Option<LintReport>,
    /// Per line, the program-order index of the first motion it makes ([`NO_MOVE`]: none).
    line_move: Vec<u32>,
    /// Program-order index of each section's first move.
    section_starts: Vec<usize>,
}

impl ProgramDoc {
    /// Reads `text` as `reading` says: interprets it into canon and checks it.
    pub fn from_text(name: &str, text: String, reading: &Reading) -> Result<ProgramDoc> {
        Self::read(name, text, reading, None)
    }

    /// [`ProgramDoc::from_text`], the canon cut into the sections that begin at the given
    /// lines (a post's operations) instead of one per tool.
    fn read(
        name: &str,
        text: String,
        reading: &Reading,
        sections: Option<(&[usize], &[String])>,
    ) -> Result<ProgramDoc> {
        let lines = line_ranges(&text);
        let mut options = Options::new(reading.dialect);
        options.start = reading.start;
        options.block_delete = reading.block_delete;
        // Comments stay in the text; canon keeps only what the machine does.
        options.comments = false;
        let read = gcode::interpret(&text, &options)?;
        let (findings, lint) = match &reading.machine {
            Some(machine) => {
                let mut o = LintOptions::new(machine.clone());
                o.dialect = reading.dialect;
                o.max_line_length = reading.max_line_length;
                o.start = reading.start;
                o.block_delete = reading.block_delete;
                let report = check_reader(text.as_bytes(), &o)?;
                let mut all: Vec<Diagnostic> = report
                    .errors
                    .iter()
                    .chain(&report.warnings)
                    .cloned()
                    .collect();
                all.sort_by_key(|d| (d.line, d.column));
                (all, Some(report))
            }
            None => (read.diagnostics, None),
        };
        let toolpath = match sections {
            Some((starts, names)) => resection(read.toolpath, starts, names),
            None => read.toolpath,
        };
        let mut line_move = vec![NO_MOVE; lines.len()];
        let mut section_starts = Vec::with_capacity(toolpath.sections.len());
        let mut global = 0usize;
        for s in &toolpath.sections {
            section_starts.push(global);
            for (m, &line) in s.moves.iter().zip(&s.source_lines) {
                let slot = line_move.get_mut(line as usize - 1);
                if let Some(slot) = slot.filter(|v| **v == NO_MOVE && is_motion(m)) {
                    *slot = global as u32;
                }
                global += 1;
            }
        }
        Ok(ProgramDoc {
            name: name.to_string(),
            text,
            lines,
            reading: reading.clone(),
            toolpath,
            findings,
            lint,
            line_move,
            section_starts,
        })
    }

    /// The program `posted` for `machine` by `post`, read back in the post's dialect.
    pub fn from_posted(
        name: &str,
        posted: &Posted,
        post: &Post,
        machine: &Machine,
    ) -> Result<ProgramDoc> {
        let reading = Reading::for_machine(machine.clone(), Some(post));
        let sections = (&posted.section_lines[..], &posted.section_names[..]);
        ProgramDoc::read(name, posted.text.clone(), &reading, Some(sections))
    }

    /// Reads the G-code file at `path` (any program, not only swarf's own).
    pub fn open(path: &Path, reading: &Reading) -> Result<ProgramDoc> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into(),
        );
        ProgramDoc::from_text(&name, text, reading).map_err(|e| e.in_file(path))
    }

    /// The whole text.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Number of lines.
    pub fn line_count(&self) -> usize {
        self.lines.len()
    }

    /// The text of line `line` (from 1), without its ending.
    pub fn line(&self, line: usize) -> Option<&str> {
        let r = self.lines.get(line.checked_sub(1)?)?;
        Some(&self.text[r.clone()])
    }

    /// Number of canon moves.
    pub fn move_count(&self) -> usize {
        self.toolpath.len()
    }

    /// The first motion made by line `line`; `None` for lines that move nothing (comments,
    /// modal settings, spindle and coolant).
    pub fn move_of_line(&self, line: usize) -> Option<MoveRef> {
        let g = *self.line_move.get(line.checked_sub(1)?)?;
        (g != NO_MOVE).then(|| self.move_at(g as usize)).flatten()
    }

    /// The line that move `m` came from.
    pub fn line_of_move(&self, m: MoveRef) -> Option<usize> {
        let s = self.toolpath.sections.get(m.section)?;
        s.source_lines.get(m.index).map(|&l| l as usize)
    }

    /// The move at program-order index `global`.
    pub fn move_at(&self, global: usize) -> Option<MoveRef> {
        let section = self
            .section_starts
            .partition_point(|&s| s <= global)
            .checked_sub(1)?;
        let index = global - self.section_starts.get(section)?;
        (index < self.toolpath.sections[section].moves.len()).then_some(MoveRef { section, index })
    }

    /// The program-order index of `m`.
    pub fn global_index(&self, m: MoveRef) -> Option<usize> {
        let s = self.toolpath.sections.get(m.section)?;
        (m.index < s.moves.len()).then(|| self.section_starts[m.section] + m.index)
    }

    /// The canon move `m`.
    pub fn canon_move(&self, m: MoveRef) -> Option<&Move> {
        self.toolpath.sections.get(m.section)?.moves.get(m.index)
    }

    /// The findings on line `line`.
    pub fn findings_on(&self, line: usize) -> &[Diagnostic] {
        let lo = self.findings.partition_point(|d| (d.line as usize) < line);
        let hi = self.findings.partition_point(|d| (d.line as usize) <= line);
        &self.findings[lo..hi]
    }

    /// Number of errors among the findings (the lint's count when it kept fewer).
    pub fn error_count(&self) -> usize {
        match &self.lint {
            Some(l) => l.error_count,
            None => self.findings.iter().filter(|d| d.is_error()).count(),
        }
    }
}

/// True for moves the tool travels along (what the 3D view draws).
fn is_motion(m: &Move) -> bool {
    m.target().is_some()
}

/// Byte ranges of the lines of `text` as [`str::lines`] splits them.
fn line_ranges(text: &str) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for line in text.split_inclusive('\n') {
        let body = line.strip_suffix('\n').unwrap_or(line);
        let body = body.strip_suffix('\r').unwrap_or(body);
        out.push(start..start + body.len());
        start += line.len();
    }
    out
}

/// `tp` (one section per tool, as the interpreter reads it) cut into sections that begin
/// at source lines `starts`, named `names`; what comes before the first start joins the
/// first section. Each section keeps the tool its first move was cut with.
fn resection(tp: Toolpath, starts: &[usize], names: &[String]) -> Toolpath {
    if starts.is_empty() {
        return tp;
    }
    let mut out: Vec<Section> = names.iter().map(Section::new).collect();
    out.resize_with(starts.len(), Section::default);
    for s in tp.sections {
        for (m, line) in s.moves.into_iter().zip(s.source_lines) {
            let k = starts
                .partition_point(|&l| l <= line as usize)
                .saturating_sub(1);
            let section = &mut out[k];
            if section.moves.is_empty() {
                section.tool = s.tool;
                section.tool_description.clone_from(&s.tool_description);
            }
            section.moves.push(m);
            section.source_lines.push(line);
        }
    }
    out.retain(|s| !s.moves.is_empty());
    Toolpath {
        name: tp.name,
        sections: out,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_posted_program_has_one_section_per_operation_even_with_one_tool() {
        // Two operations with the same tool: the interpreter alone sees one tool section,
        // the posted program's section lines give back both, by name and move.
        let mut tp = Toolpath::new("two");
        for (name, y) in [("first", 0.0), ("second", 10.0)] {
            let mut s = Section::new(name);
            s.tool = Some(1);
            s.rapid(DVec3::new(0.0, y, 5.0));
            s.linear(DVec3::new(0.0, y, -1.0), 300.0);
            s.linear(DVec3::new(20.0, y, -1.0), 600.0);
            s.rapid(DVec3::new(20.0, y, 5.0));
            tp.sections.push(s);
        }
        let machine = Machine::load("grbl-3018").unwrap();
        let post = Post::load(&machine.default_post).unwrap();
        let ctx = crate::post::PostContext {
            program: "two".into(),
            machine: Some(&machine),
            date: Some("2026-12-17".into()),
            estimated_time_s: None,
        };
        let posted = crate::post::write(&tp, &post, &ctx).unwrap();
        assert_eq!(posted.section_lines.len(), 2);
        let doc = ProgramDoc::from_posted("two", &posted, &post, &machine).unwrap();
        let names: Vec<&str> = doc
            .toolpath
            .sections
            .iter()
            .map(|s| s.name.as_str())
            .collect();
        assert_eq!(names, ["first", "second"]);
        // The second operation's feed along Y10 is in the second section, and its line
        // maps to that move and back.
        let line = (1..=doc.line_count())
            .find(|&l| {
                doc.line(l)
                    .is_some_and(|t| t.contains("X20 Y10") || t.contains("Y10"))
            })
            .expect("a line of the second operation");
        assert!(
            line >= posted.section_lines[1],
            "{line} {:?}",
            posted.section_lines
        );
        let m = doc.move_of_line(line).expect("its move");
        assert_eq!(m.section, 1);
        assert_eq!(doc.line_of_move(m), Some(line));
        // Each section holds its own operation's two feed moves.
        for (k, y) in [(0, 0.0), (1, 10.0)] {
            let feeds: Vec<DVec3> = doc.toolpath.sections[k]
                .moves
                .iter()
                .filter_map(|m| match m {
                    Move::Linear { to, .. } => Some(*to),
                    _ => None,
                })
                .collect();
            assert_eq!(feeds.len(), 2, "section {k}: {feeds:?}");
            assert!(feeds.iter().all(|p| (p.y - y).abs() < 1e-9), "{feeds:?}");
        }
    }

    const SQUARE: &str = "%\n\
        (a square, 2 mm deep)\n\
        G21 G90\n\
        M3 S10000\n\
        G0 X0 Y0 Z5\n\
        G1 Z-2 F300\n\
        G1 X20 F600\n\
        (the far side)\n\
        G1 Y20\n\
        G1 X0\n\
        G1 Y0\n\
        G0 Z5\n\
        M30\n\
        %\n";

    #[test]
    fn lines_split_as_the_interpreter_counts_them() {
        assert_eq!(line_ranges("a\r\nbc\n\nd"), vec![0..1, 3..5, 6..6, 7..8]);
        assert_eq!(line_ranges("a\n").len(), "a\n".lines().count());
        assert!(line_ranges("").is_empty());
    }

    #[test]
    fn every_motion_line_maps_to_its_move_and_back() {
        let doc = ProgramDoc::from_text("square", SQUARE.into(), &Reading::generic()).unwrap();
        assert_eq!(doc.line_count(), 14);
        assert_eq!(doc.line(7), Some("G1 X20 F600"));
        for line in [5, 6, 7, 9, 10, 11, 12] {
            let m = doc
                .move_of_line(line)
                .unwrap_or_else(|| panic!("line {line}"));
            assert_eq!(doc.line_of_move(m), Some(line));
            assert!(doc.canon_move(m).unwrap().target().is_some());
            let g = doc.global_index(m).unwrap();
            assert_eq!(doc.move_at(g), Some(m));
        }
        // G1 X20 goes to X20 at the depth of the line before.
        let m = doc.move_of_line(7).unwrap();
        assert_eq!(
            doc.canon_move(m).unwrap().target(),
            Some(DVec3::new(20.0, 0.0, -2.0))
        );
        // Comments, modes, the spindle and the delimiters move nothing.
        for line in [1, 2, 3, 4, 8, 13, 14, 15, 0] {
            assert_eq!(doc.move_of_line(line), None, "line {line}");
        }
        assert_eq!(doc.move_at(doc.move_count()), None);
    }

    #[test]
    fn a_program_for_a_machine_carries_the_lints_findings_with_their_lines() {
        let text = "G21 G90\nG0 X0 Y0 Z5\nG1 Z-1 F300\nG1 X2000 F600\nM30\n".to_string();
        let doc = ProgramDoc::from_text("far", text, &Reading::load("grbl-3018").unwrap()).unwrap();
        assert_eq!(doc.reading.dialect, Dialect::Grbl);
        let lint = doc.lint.as_ref().expect("checked against the machine");
        assert!(lint.error_count > 0, "{:?}", doc.findings);
        assert!(doc.error_count() > 0);
        // Every finding names a line of the program, in order.
        assert!(doc.findings.windows(2).all(|w| w[0].line <= w[1].line));
        assert!(doc
            .findings
            .iter()
            .all(|d| (d.line as usize) <= doc.line_count()));
        let line = doc.findings[0].line as usize;
        assert_eq!(doc.findings_on(line)[0], doc.findings[0]);
    }

    #[test]
    fn a_bad_line_is_a_finding_not_a_failure() {
        let text = "G1 X10 F100\nG1 X#1\nG1 Y10\n".to_string();
        let doc = ProgramDoc::from_text("bad", text, &Reading::generic()).unwrap();
        assert_eq!(doc.findings_on(2).len(), 1);
        assert!(doc.findings_on(2)[0].is_error());
        assert!(doc.move_of_line(2).is_none());
        assert!(doc.move_of_line(3).is_some());
    }
}
