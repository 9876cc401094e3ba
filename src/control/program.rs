//! A program prepared for streaming: every line cleaned (comments and spaces removed, as
//! senders do to save the controller's RX buffer), with where it came from and what it
//! does to the planner.

use crate::control::protocol::clean_line;
use crate::gcode;
use crate::toolpath::Move;
use glam::DVec3;

/// What one line does to Grbl's planner ([`Program::planner_blocks`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LineBlocks {
    /// The line surely adds at least one block.
    pub certain: bool,
    /// The line most likely adds a block (for showing progress only).
    pub likely: bool,
}

/// One line to send.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgramLine {
    /// 1-based line in the source file.
    pub source_line: usize,
    /// The text to send, without its `\n`.
    pub text: String,
    /// Seconds of dwell the line asks for (`G4 P…`): the controller stays silent that long.
    pub dwell_s: f64,
    /// Index of this line in the original program (what the journal records); `None`
    /// for lines added by the sender (a resume's preamble).
    pub origin: Option<usize>,
    /// `Some(tool)` for a line with `M6` (the tool from its `T` word, or 0 when it names
    /// none): a sender without a tool changer pauses the job here.
    pub tool_change: Option<u32>,
}

/// A cleaned program.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Program {
    pub lines: Vec<ProgramLine>,
    /// Index in the original program where this one starts (a resume's point; 0 for a
    /// whole program): what the journal calls executed while none of its own lines is.
    pub starts_at: usize,
}

fn word_value(text: &str, letter: char) -> Option<f64> {
    let i = text.find(letter)?;
    let rest = &text[i + 1..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+'))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}

impl ProgramLine {
    /// Classifies a cleaned line.
    pub fn new(source_line: usize, text: String) -> ProgramLine {
        let is_dollar = text.starts_with('$');
        let dwell_s = if !is_dollar && has_word(&text, 'G', 4) {
            word_value(&text, 'P').unwrap_or(0.0).max(0.0)
        } else {
            0.0
        };
        let tool_change = (!is_dollar && has_word(&text, 'M', 6)).then(|| {
            word_value(&text, 'T')
                .map(|t| t.max(0.0) as u32)
                .unwrap_or(0)
        });
        ProgramLine {
            source_line,
            text,
            dwell_s,
            origin: None,
            tool_change,
        }
    }

    /// The line without its `M6` word (what a controller without a changer is sent once
    /// the operator has changed the tool); may be empty, which Grbl answers with `ok`.
    pub fn without_tool_change(&self) -> String {
        remove_word(&self.text, 'M', 6)
    }
}

/// `text` as a controller without a tool changer is sent it when the sender pauses at
/// each `M6`: those lines without their `M6` word (and comments; `G4P0` for a line left
/// empty), the others untouched, so lines and their indices stay. Also the count of such
/// lines.
pub fn without_tool_changes(text: &str) -> (String, usize) {
    let mut n = 0;
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let c = clean_line(line);
        if has_word(&c, 'M', 6) && !c.starts_with('$') {
            n += 1;
            let rest = remove_word(&c, 'M', 6);
            // An M6 alone becomes the sync point the pause is, so lines keep their index.
            out.push_str(if rest.is_empty() { "G4P0" } else { &rest });
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    (out, n)
}

/// True when `text` holds the word `<letter><n>` exactly (`M6`, `M06`, not `M61`).
fn has_word(text: &str, letter: char, n: u32) -> bool {
    has_value(text, letter, f64::from(n))
}

/// True when `text` holds the word `<letter><v>` (`G38.2`).
fn has_value(text: &str, letter: char, v: f64) -> bool {
    word_spans(text, letter).any(|(_, _, w)| (w - v).abs() < 1e-9)
}

/// Smallest axis step (mm) [`Program::planner_blocks`] takes as a sure planner block: at
/// least one step on any machine with 100 steps per mm or more.
pub const MIN_CERTAIN_STEP_MM: f64 = 0.01;

/// What places the program's coordinates on the machine: work system, offsets, G92 and
/// tool length offset.
fn frame_of(st: &gcode::State) -> (usize, [DVec3; 9], DVec3, bool, f64) {
    (
        st.work_offset,
        st.work_offsets,
        st.g92,
        st.g92_active,
        st.tool_length,
    )
}

/// `text` without the words `<letter><n>`.
fn remove_word(text: &str, letter: char, n: u32) -> String {
    let mut out = String::with_capacity(text.len());
    let mut last = 0;
    for (a, b, v) in word_spans(text, letter) {
        if (v - n as f64).abs() < 1e-9 {
            out.push_str(&text[last..a]);
            last = b;
        }
    }
    out.push_str(&text[last..]);
    out
}

/// (start, end, value) of every `<letter><number>` word in a cleaned line.
fn word_spans(text: &str, letter: char) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
    let b = text.as_bytes();
    let mut i = 0;
    std::iter::from_fn(move || {
        while i < b.len() {
            if b[i] as char == letter {
                let start = i;
                let mut j = i + 1;
                while j < b.len() && (b[j].is_ascii_digit() || b[j] == b'.') {
                    j += 1;
                }
                i = j.max(start + 1);
                if let Ok(v) = text[start + 1..j].parse::<f64>() {
                    return Some((start, j, v));
                }
            } else {
                i += 1;
            }
        }
        None
    })
}

/// Numbers lines as they come, in program order: each its index in the program
/// (`origin`), and an `M6` without a `T` word the tool selected last (RS274/NGC).
#[derive(Debug, Clone, Default)]
pub struct Numbering {
    next: usize,
    selected: u32,
}

impl Numbering {
    /// Numbering that starts at index `first`.
    pub fn starting_at(first: usize) -> Numbering {
        Numbering {
            next: first,
            selected: 0,
        }
    }
    /// Gives `l` the next index and completes its tool change.
    pub fn number(&mut self, l: &mut ProgramLine) {
        l.origin = Some(self.next);
        self.next += 1;
        if let Some(t) = word_value(&l.text, 'T').filter(|_| !l.text.starts_with('$')) {
            self.selected = t.max(0.0) as u32;
        }
        if l.tool_change == Some(0) {
            l.tool_change = Some(self.selected);
        }
    }
}

/// Whether each line, taken in program order, certainly and whether it likely puts a
/// block in Grbl's planner (read as Grbl 1.1 reads it), from the interpreter state carried
/// from line to line: a streamer classifies lines as they enter its window, and the answers
/// are those of the whole program ([`Program::planner_blocks`]).
///
/// *Certain*: a straight or arc move that steps at least one axis by
/// [`MIN_CERTAIN_STEP_MM`] from a position the program has fixed. This is a lower
/// bound for counting back from the last answered line which lines a planner with n
/// blocks may still hold, so it must never say true for a line that adds nothing:
/// - a move to where the tool already is adds no block (`plan_buffer_line` returns
///   `PLAN_EMPTY_BLOCK` when no axis steps);
/// - an axis whose position the program has not yet set (its first absolute word, or
///   any word in G91, or after homing, `$` commands, G28/G30/G38/G53, or a change of
///   coordinate system, G92 or tool length offset — the controller's offsets are its
///   own) moves by an unknown amount;
/// - spindle starts, dwells and the like add no block: Grbl waits for the planner to
///   empty before it answers them;
/// - a rejected line adds nothing.
///
/// *Likely*: the best guess for showing which line runs: any move the program's own
/// reading says steps an axis (its start taken as work zero where the program has not
/// said), a jog or homing, a probing or return move. It may be wrong either way, so it
/// is for display only, never for what a journal calls done.
pub struct BlockClassifier {
    interp: gcode::Interpreter,
    known: [bool; 3],
    moves: Vec<Move>,
    line: u32,
}

impl Default for BlockClassifier {
    fn default() -> Self {
        BlockClassifier::new()
    }
}

impl BlockClassifier {
    /// A classifier at the start of a program.
    pub fn new() -> BlockClassifier {
        let mut o = gcode::Options::new(gcode::Dialect::Grbl);
        o.comments = false;
        BlockClassifier {
            interp: gcode::Interpreter::new(o),
            known: [false; 3],
            moves: Vec::new(),
            line: 0,
        }
    }

    /// What the next line (cleaned) does to the planner.
    pub fn classify(&mut self, text: &str) -> LineBlocks {
        self.line = self.line.wrapping_add(1);
        if text.starts_with('$') {
            self.known = [false; 3];
            let likely = text.starts_with("$J=") || text.starts_with("$H");
            return LineBlocks {
                certain: false,
                likely,
            };
        }
        let before = self.interp.state().position;
        let frame = frame_of(self.interp.state());
        self.moves.clear();
        let read = self.interp.line_into(self.line, text, &mut self.moves);
        // Warnings are the pre-flight check's business; dropped so they do not pile up.
        drop(self.interp.take_warnings());
        if read.is_err() {
            return LineBlocks::default();
        }
        let st = self.interp.state();
        let returns = [28.0, 30.0, 38.2, 38.3, 38.4, 38.5]
            .into_iter()
            .any(|g| has_value(text, 'G', g));
        let reframed = returns || frame != frame_of(st) || has_word(text, 'G', 53);
        let (mut certain, mut likely) = (false, returns);
        let mut from = before;
        for m in &self.moves {
            let to = match m {
                Move::Rapid { to } | Move::Linear { to, .. } | Move::Arc { to, .. } => *to,
                _ => continue,
            };
            let steps = |a: usize| (to[a] - from[a]).abs() >= MIN_CERTAIN_STEP_MM;
            likely |= (0..3).any(steps);
            certain |= !reframed && (0..3).any(|a| self.known[a] && steps(a));
            from = to;
        }
        if reframed {
            self.known = [false; 3];
        } else if st.distance == gcode::Distance::Absolute {
            for (a, letter) in ['X', 'Y', 'Z'].into_iter().enumerate() {
                self.known[a] |= word_spans(text, letter).next().is_some();
            }
        }
        LineBlocks { certain, likely }
    }
}

impl Program {
    /// Cleans every line of `text`, dropping those left empty.
    pub fn from_text(text: &str) -> Program {
        let lines = text
            .lines()
            .enumerate()
            .filter_map(|(i, l)| {
                let t = clean_line(l);
                (!t.is_empty()).then(|| ProgramLine::new(i + 1, t))
            })
            .collect();
        Program::numbered(lines)
    }
    /// Lines given as they are (already clean), numbered 1, 2, ….
    pub fn from_lines<S: AsRef<str>>(lines: &[S]) -> Program {
        Program {
            starts_at: 0,
            lines: lines
                .iter()
                .enumerate()
                .map(|(i, l)| ProgramLine::new(i + 1, clean_line(l.as_ref())))
                .filter(|l| !l.text.is_empty())
                .collect(),
        }
        .renumbered()
    }
    fn numbered(lines: Vec<ProgramLine>) -> Program {
        Program {
            lines,
            starts_at: 0,
        }
        .renumbered()
    }
    fn renumbered(mut self) -> Program {
        let mut n = Numbering::default();
        for l in &mut self.lines {
            n.number(l);
        }
        self
    }
    /// For each line, whether it certainly and whether it likely puts a block in Grbl's
    /// planner (read as Grbl 1.1 reads it): [`BlockClassifier`] over every line.
    pub fn planner_blocks(&self) -> Vec<LineBlocks> {
        let mut c = BlockClassifier::new();
        self.lines.iter().map(|l| c.classify(&l.text)).collect()
    }
    /// Number of lines.
    pub fn len(&self) -> usize {
        self.lines.len()
    }
    /// True without lines.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }
    /// Bytes on the wire (each line plus its `\n`).
    pub fn bytes(&self) -> usize {
        self.lines.iter().map(|l| l.text.len() + 1).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_lines() {
        let p = Program::from_text("(hdr)\nG21 G90\nG0 X1 Y2\nG4 P0.5\nM3 S1000\n\nG40\n$H\n");
        let t: Vec<_> = p.lines.iter().map(|l| l.text.as_str()).collect();
        assert_eq!(t, ["G21G90", "G0X1Y2", "G4P0.5", "M3S1000", "G40", "$H"]);
        assert_eq!(p.lines[1].source_line, 3);
        assert_eq!(p.lines[2].dwell_s, 0.5);
        assert_eq!(p.lines[4].dwell_s, 0.0);
    }

    fn certain(text: &str) -> Vec<bool> {
        Program::from_text(text)
            .planner_blocks()
            .iter()
            .map(|b| b.certain)
            .collect()
    }

    #[test]
    fn a_move_is_a_sure_block_only_from_a_known_position() {
        // The first word of each axis moves it from where the machine happens to be,
        // which may be there already; only later words move by a known amount.
        assert_eq!(
            certain("G21G90\nG0Z5\nG0X1Y2\nG1X3F100\nG1Y2\nG1Z-1\n"),
            [false, false, false, true, false, true]
        );
        // A move to where the tool is adds no block (planner.c: PLAN_EMPTY_BLOCK), nor
        // one below a step.
        assert_eq!(
            certain("G90X0Y0Z0\nG0Z5\nG0Z5\nG1X0.001F100\nG2X2I1F100\n"),
            [false, true, false, false, true]
        );
        // Spindle, dwell, tool words and rejected lines add nothing.
        assert_eq!(
            certain("G90X0Y0Z0\nM3S1000\nG4P0.5\nT2\nG1X1Q7\nM5\n"),
            [false, false, false, false, false, false]
        );
    }

    #[test]
    fn likely_blocks_guess_from_work_zero_and_count_returns_and_jogs() {
        let likely = |t: &str| -> Vec<bool> {
            Program::from_text(t)
                .planner_blocks()
                .iter()
                .map(|b| b.likely)
                .collect()
        };
        // The first words move from work zero as far as the guess goes; a repeat of the
        // same position, spindle words and rejected lines add nothing.
        assert_eq!(
            likely("G21G90\nG0Z5\nG0Z5\nG1X3F100\nM3S1000\nG1X1Q7\n"),
            [false, true, false, true, false, false]
        );
        assert_eq!(
            likely("G28\n$H\n$J=G91X1F100\n$$\n"),
            [true, true, true, false]
        );
        // Certain implies likely.
        for b in Program::from_text("G90X0Y0Z0\nG1X1F100\nG2X3I1\nG0Z9\n").planner_blocks() {
            assert!(!b.certain || b.likely, "{b:?}");
        }
    }

    #[test]
    fn offsets_homing_and_incremental_words_make_the_position_unknown() {
        let head = "G90X0Y0Z0\n";
        for (mid, after) in [
            ("G28\n", false),
            ("$H\n", false),
            ("G55\n", false),
            ("G92X5\n", false),
            ("G53G0X5\n", false),
            ("G38.2Z-5F10\n", false),
            ("G43.1Z2\n", false),
            ("G54\n", true),
            ("M8\n", true),
        ] {
            let c = certain(&format!("{head}{mid}G1X1F100\n"));
            assert_eq!(*c.last().unwrap(), after, "after {mid:?}");
        }
        // G91 words move by a known amount, but do not tell where an unknown axis is.
        assert_eq!(
            certain("G91\nG1X1F100\nG90\nG1X5\nX6\n"),
            [false, false, false, false, true]
        );
    }

    #[test]
    fn finds_tool_changes_and_strips_them() {
        let p = Program::from_text(
            "T2 M6
M06T12
M61 Q1
G0X1
M6
",
        );
        let t: Vec<_> = p.lines.iter().map(|l| l.tool_change).collect();
        assert_eq!(t, [Some(2), Some(12), None, None, Some(12)]);
        assert_eq!(p.lines[0].without_tool_change(), "T2");
        assert_eq!(p.lines[1].without_tool_change(), "T12");
        assert_eq!(p.lines[4].without_tool_change(), "");
        let (t, n) = without_tool_changes("G0 X1\nT3 m6 (tool)\nM61\n");
        assert_eq!((t.as_str(), n), ("G0 X1\nT3\nM61\n", 1));
        assert_eq!(without_tool_changes("M6\n").0, "G4P0\n");
    }
}
