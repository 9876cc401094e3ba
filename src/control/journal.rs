//! The job journal: every line sent and every answer appended to a text file the moment it
//! happens (and flushed), so that after a crash or a vanished port the job can resume from
//! a known line instead of being resent blindly.
//!
//! Format, one record a line (`idx` is the 0-based index into the cleaned program):
//! ```text
//! swarf-journal 1
//! program <path of the G-code file>
//! lines <count>
//! S <idx> <text>        sent
//! A <idx>               acknowledged (ok)
//! E <idx> <code>        rejected (error:code)
//! X <count>             the first <count> lines are certainly executed
//! F <text>              fault or stop
//! D                     completed
//! ```

use crate::control::streamer::{Event, Outcome, StreamCore};
use crate::error::{Error, Result};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

/// An open journal being appended to.
pub struct Journal {
    file: File,
    path: PathBuf,
}

impl Journal {
    /// Creates (truncates) the journal at `path` for `program` of `lines` lines.
    pub fn create(path: &Path, program: Option<&Path>, lines: usize) -> Result<Journal> {
        let mut file = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(path)
            .map_err(|e| Error::io(path, &e))?;
        let prog = program.map(|p| p.display().to_string()).unwrap_or_default();
        writeln!(file, "swarf-journal 1\nprogram {prog}\nlines {lines}")
            .map_err(|e| Error::io(path, &e))?;
        Ok(Journal {
            file,
            path: path.to_path_buf(),
        })
    }
    /// Appends to an existing journal (a resumed run continues the same file).
    pub fn append(path: &Path) -> Result<Journal> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, &e))?;
        Ok(Journal {
            file,
            path: path.to_path_buf(),
        })
    }
    /// Writes one record and flushes it to the OS.
    pub fn record(&mut self, rec: &Record) -> Result<()> {
        let line = match rec {
            Record::Sent { idx, text } => format!("S {idx} {text}"),
            Record::Acked { idx } => format!("A {idx}"),
            Record::Rejected { idx, code } => format!("E {idx} {code}"),
            Record::Executed { count } => format!("X {count}"),
            Record::Fault(t) => format!("F {}", t.replace('\n', " ")),
            Record::Done => "D".to_string(),
        };
        writeln!(self.file, "{line}")
            .and_then(|_| self.file.flush())
            .map_err(|e| Error::io(&self.path, &e))
    }
}

/// One journal record.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    Sent { idx: usize, text: String },
    Acked { idx: usize },
    Rejected { idx: usize, code: u8 },
    Executed { count: usize },
    Fault(String),
    Done,
}

impl Record {
    /// The record a stream event leaves in the journal, if any (lines numbered in the
    /// original program; lines the sender added, such as a resume's preamble, leave none).
    pub fn for_event(core: &StreamCore, ev: &Event) -> Option<Record> {
        let origin = |idx: usize| core.line(idx).and_then(|l| l.origin);
        match ev {
            Event::Sent { idx } => origin(*idx).map(|o| Record::Sent {
                idx: o,
                text: core.line(*idx).map(|l| l.text.clone()).unwrap_or_default(),
            }),
            Event::Acked { idx } => origin(*idx).map(|o| Record::Acked { idx: o }),
            Event::Rejected { idx, code } => origin(*idx).map(|o| Record::Rejected {
                idx: o,
                code: *code,
            }),
            Event::Executed { .. } => Some(Record::Executed {
                count: core.executed_origin(),
            }),
            Event::Fault(f) => Some(Record::Fault(f.to_string())),
            Event::Finished(Outcome::Completed) => Some(Record::Done),
            _ => None,
        }
    }
}

/// What a journal says about a job.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JournalState {
    pub program: Option<PathBuf>,
    pub lines: usize,
    /// Highest index sent + 1.
    pub sent: usize,
    /// Lines acknowledged (ok or error), counted from the start: 0..acked.
    pub acked: usize,
    /// The first `executed` lines certainly ran to completion.
    pub executed: usize,
    pub rejected: Vec<(usize, u8)>,
    pub faults: Vec<String>,
    pub completed: bool,
}

impl JournalState {
    /// Reads a journal; a torn last line (a crash mid-write) is ignored.
    pub fn load(path: &Path) -> Result<JournalState> {
        let f = File::open(path).map_err(|e| Error::io(path, &e))?;
        let mut st = JournalState::default();
        for (n, line) in BufReader::new(f).lines().enumerate() {
            let line = line.map_err(|e| Error::io(path, &e))?;
            let (tag, rest) = line.split_once(' ').unwrap_or((line.as_str(), ""));
            let num = |s: &str| -> Option<usize> { s.split(' ').next()?.parse().ok() };
            match tag {
                "swarf-journal" if n == 0 => {}
                _ if n == 0 => {
                    return Err(Error::parse("not a swarf journal").in_file(path).at_line(1))
                }
                "program" => st.program = (!rest.is_empty()).then(|| PathBuf::from(rest)),
                "lines" => st.lines = num(rest).unwrap_or(0),
                "S" => {
                    if let Some(i) = num(rest) {
                        st.sent = st.sent.max(i + 1);
                    }
                }
                "A" => {
                    if let Some(i) = num(rest) {
                        st.acked = st.acked.max(i + 1);
                    }
                }
                "E" => {
                    let mut it = rest.split(' ');
                    if let (Some(Ok(i)), Some(Ok(c))) =
                        (it.next().map(str::parse), it.next().map(str::parse))
                    {
                        st.rejected.push((i, c));
                        st.acked = st.acked.max(i + 1);
                    }
                }
                "X" => {
                    if let Some(c) = num(rest) {
                        st.executed = c;
                    }
                }
                "F" => st.faults.push(rest.to_string()),
                "D" => st.completed = true,
                _ => {}
            }
        }
        Ok(st)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn journal_round_trip() {
        let dir = std::env::temp_dir().join(format!("swarf-journal-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("j.txt");
        let mut j = Journal::create(&path, Some(Path::new("part.nc")), 3).unwrap();
        j.record(&Record::Sent {
            idx: 0,
            text: "G0X1".into(),
        })
        .unwrap();
        j.record(&Record::Acked { idx: 0 }).unwrap();
        j.record(&Record::Sent {
            idx: 1,
            text: "G1X2F100".into(),
        })
        .unwrap();
        j.record(&Record::Executed { count: 1 }).unwrap();
        j.record(&Record::Fault("port vanished".into())).unwrap();
        drop(j);
        let st = JournalState::load(&path).unwrap();
        assert_eq!(st.program.as_deref(), Some(Path::new("part.nc")));
        assert_eq!((st.lines, st.sent, st.acked, st.executed), (3, 2, 1, 1));
        assert_eq!(st.faults, vec!["port vanished".to_string()]);
        assert!(!st.completed);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
