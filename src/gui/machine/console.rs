//! The MDI console's state, apart from drawing: the line being typed, the history walked
//! with the up and down arrows, and the conversation shown under it.

use crate::control::protocol::Response;
use std::collections::VecDeque;

/// How many conversation lines are kept.
const KEEP: usize = 500;

/// Who said a console line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Speaker {
    /// A line sent to the controller.
    Sent,
    /// A line the controller answered.
    Controller,
    /// A rejection, an alarm or a failed command.
    Problem,
}

/// The MDI line, its history and the conversation.
#[derive(Debug, Default, Clone)]
pub struct Console {
    /// The line being typed.
    pub line: String,
    history: Vec<String>,
    /// The history entry shown in the line, while walking it.
    browsing: Option<usize>,
    lines: VecDeque<(Speaker, String)>,
}

impl Console {
    /// Takes the typed line for sending (trimmed; none when blank) and remembers it.
    pub fn submit(&mut self) -> Option<String> {
        let t = self.line.trim().to_string();
        self.line.clear();
        self.browsing = None;
        if t.is_empty() {
            return None;
        }
        if self.history.last() != Some(&t) {
            self.history.push(t.clone());
        }
        Some(t)
    }

    /// Shows the previous history entry in the line (up arrow).
    pub fn older(&mut self) {
        if self.history.is_empty() {
            return;
        }
        let i = match self.browsing {
            None => self.history.len() - 1,
            Some(i) => i.saturating_sub(1),
        };
        self.browsing = Some(i);
        self.line = self.history[i].clone();
    }

    /// Shows the next history entry (down arrow); past the newest, an empty line.
    pub fn newer(&mut self) {
        match self.browsing {
            Some(i) if i + 1 < self.history.len() => {
                self.browsing = Some(i + 1);
                self.line = self.history[i + 1].clone();
            }
            Some(_) => {
                self.browsing = None;
                self.line.clear();
            }
            None => {}
        }
    }

    /// The lines typed so far, oldest first.
    pub fn history(&self) -> &[String] {
        &self.history
    }

    /// Adds a line to the conversation.
    pub fn push(&mut self, who: Speaker, text: impl Into<String>) {
        if self.lines.len() == KEEP {
            self.lines.pop_front();
        }
        self.lines.push_back((who, text.into()));
    }

    /// Adds what the controller said (status reports are left out: the DRO shows them).
    pub fn received(&mut self, r: &Response) {
        let who = match r {
            Response::Status(_) => return,
            Response::Error(_) | Response::Alarm(_) => Speaker::Problem,
            _ => Speaker::Controller,
        };
        self.push(who, r.operator_text());
    }

    /// The conversation, oldest first.
    pub fn lines(&self) -> impl Iterator<Item = &(Speaker, String)> {
        self.lines.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn history_walks_back_and_forth_and_skips_repeats() {
        let mut c = Console::default();
        for l in ["G0 X5", "G0 X5", "  $G  ", ""] {
            c.line = l.into();
            c.submit();
        }
        assert_eq!(c.history(), ["G0 X5", "$G"]);
        c.older();
        assert_eq!(c.line, "$G");
        c.older();
        c.older();
        assert_eq!(c.line, "G0 X5");
        c.newer();
        assert_eq!(c.line, "$G");
        c.newer();
        assert_eq!(c.line, "");
    }

    #[test]
    fn the_conversation_names_errors_and_drops_status_reports() {
        let mut c = Console::default();
        c.received(&Response::parse("<Idle|MPos:0,0,0>"));
        c.received(&Response::parse("error:20"));
        c.received(&Response::parse("ok"));
        let lines: Vec<_> = c.lines().cloned().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].0, Speaker::Problem);
        assert!(lines[0].1.starts_with("error:20 ("), "{}", lines[0].1);
        assert_eq!(lines[1], (Speaker::Controller, "ok".to_string()));
        for i in 0..KEEP + 10 {
            c.push(Speaker::Sent, format!("G0 X{i}"));
        }
        assert_eq!(c.lines().count(), KEEP);
    }
}
