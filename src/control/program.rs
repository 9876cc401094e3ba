//! A program prepared for streaming: every line cleaned (comments and spaces removed, as
//! senders do to save the controller's RX buffer), with where it came from and what it
//! does to the planner.

use crate::control::protocol::clean_line;

/// One line to send.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgramLine {
    /// 1-based line in the source file.
    pub source_line: usize,
    /// The text to send, without its `\n`.
    pub text: String,
    /// True when the line may put motion in the planner (axis words, arcs, homing
    /// returns): used to bound how many lines the planner still holds. Counting back from
    /// the last answered line, each such line takes one planner slot, so a line marked
    /// here that adds no block would let an earlier motion count as done: mark only what
    /// can add blocks.
    pub motion: bool,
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
        let motion = if is_dollar {
            text.starts_with("$J=") || text.starts_with("$H")
        } else {
            // Axis words and arcs; spindle starts, dwells and tool changes, which a
            // planner may hold as delays; homing returns.
            text.contains(['X', 'Y', 'Z', 'I', 'J', 'K', 'R', 'S'])
                || has_word(&text, 'G', 28)
                || has_word(&text, 'G', 30)
                || has_word(&text, 'M', 3)
                || has_word(&text, 'M', 4)
                || has_word(&text, 'M', 6)
                || has_word(&text, 'G', 4)
        };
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
            motion,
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
    word_spans(text, letter).any(|(_, _, v)| (v - n as f64).abs() < 1e-9)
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
        Program { lines }.renumbered()
    }
    fn renumbered(mut self) -> Program {
        // An M6 without a T word changes to the tool selected last (RS274/NGC).
        let mut selected = 0;
        for (i, l) in self.lines.iter_mut().enumerate() {
            l.origin = Some(i);
            if let Some(t) = word_value(&l.text, 'T').filter(|_| !l.text.starts_with('$')) {
                selected = t.max(0.0) as u32;
            }
            if l.tool_change == Some(0) {
                l.tool_change = Some(selected);
            }
        }
        self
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
        assert!(!p.lines[0].motion && p.lines[1].motion && p.lines[3].motion && !p.lines[4].motion);
        assert_eq!(p.lines[2].dwell_s, 0.5);
        assert_eq!(p.lines[4].dwell_s, 0.0);
        assert!(p.lines[5].motion);
        // Words, not text: M30 ends the program and adds no block; G28.1 only stores.
        let q = Program::from_text("M30\nM3\nG28.1\nG28\nM6T2\n");
        let motion: Vec<bool> = q.lines.iter().map(|l| l.motion).collect();
        assert_eq!(motion, [false, true, false, true, true]);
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
