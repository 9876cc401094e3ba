//! Where a stream's lines come from: one cleaned line at a time, as the streamer needs
//! it, so that a program read from a file is never held whole (the streamer keeps only a
//! window of it). A [`Program`] in memory is a source too.

use crate::control::program::{Numbering, Program, ProgramLine};
use crate::control::protocol::clean_line;
use crate::error::{Error, ErrorKind, Result};
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// The lines of a stream, in order, each once.
pub trait LineSource: Send {
    /// The next line, `None` at the end. An error (the file could not be read) ends the
    /// stream with a fault.
    fn next_line(&mut self) -> Result<Option<ProgramLine>>;
    /// How many lines there are in all, when known (for progress).
    fn len_hint(&self) -> Option<usize> {
        None
    }
    /// What the journal calls executed while none of the lines that carry an `origin`
    /// has run: the original program's index where this stream starts (0 for a whole
    /// program, the resume point for a resume).
    fn origin_start(&self) -> usize {
        0
    }
}

impl<T: LineSource + ?Sized> LineSource for Box<T> {
    fn next_line(&mut self) -> Result<Option<ProgramLine>> {
        (**self).next_line()
    }
    fn len_hint(&self) -> Option<usize> {
        (**self).len_hint()
    }
    fn origin_start(&self) -> usize {
        (**self).origin_start()
    }
}

/// A source with its length told (from a pre-flight pass that counted the lines).
pub struct Counted<S> {
    inner: S,
    len: usize,
}

/// Tells a source its length.
pub trait WithLen: LineSource + Sized {
    /// `self`, saying it has `len` lines.
    fn with_len(self, len: usize) -> Counted<Self> {
        Counted { inner: self, len }
    }
}

impl<S: LineSource> WithLen for S {}

impl<S: LineSource> LineSource for Counted<S> {
    fn next_line(&mut self) -> Result<Option<ProgramLine>> {
        self.inner.next_line()
    }
    fn len_hint(&self) -> Option<usize> {
        Some(self.len)
    }
    fn origin_start(&self) -> usize {
        self.inner.origin_start()
    }
}

/// A program held in memory, handed out line by line.
pub struct ProgramSource {
    lines: std::vec::IntoIter<ProgramLine>,
    len: usize,
    origin_start: usize,
}

impl ProgramSource {
    /// The lines of `program`.
    pub fn new(program: Program) -> ProgramSource {
        let origin_start = program
            .lines
            .iter()
            .find_map(|l| l.origin)
            .unwrap_or(program.starts_at);
        ProgramSource {
            len: program.lines.len(),
            lines: program.lines.into_iter(),
            origin_start,
        }
    }
}

impl LineSource for ProgramSource {
    fn next_line(&mut self) -> Result<Option<ProgramLine>> {
        Ok(self.lines.next())
    }
    fn len_hint(&self) -> Option<usize> {
        Some(self.len)
    }
    fn origin_start(&self) -> usize {
        self.origin_start
    }
}

/// A program read from `reader` line by line, cleaned and numbered as
/// [`Program::from_text`] does: the same lines, memory independent of the file.
pub struct ReaderSource<R> {
    reader: R,
    buf: Vec<u8>,
    source_line: usize,
    numbering: Numbering,
    file: Option<PathBuf>,
}

impl<R: BufRead> ReaderSource<R> {
    /// Lines of `reader`; `file` names it in errors.
    pub fn new(reader: R, file: Option<&Path>) -> ReaderSource<R> {
        ReaderSource {
            reader,
            buf: Vec::with_capacity(256),
            source_line: 0,
            numbering: Numbering::default(),
            file: file.map(Path::to_path_buf),
        }
    }
    fn error(&self, e: Error) -> Error {
        let e = e.at_line(self.source_line);
        match &self.file {
            Some(f) => e.in_file(f),
            None => e,
        }
    }
}

impl ReaderSource<std::io::BufReader<std::fs::File>> {
    /// Lines of the file at `path`.
    pub fn open(path: &Path) -> Result<Self> {
        let f = std::fs::File::open(path).map_err(|e| Error::io(path, &e))?;
        Ok(ReaderSource::new(
            std::io::BufReader::with_capacity(1 << 16, f),
            Some(path),
        ))
    }
}

/// Reads one line of `reader` into `buf` without its line end; false at the end.
pub(crate) fn read_line(reader: &mut impl BufRead, buf: &mut Vec<u8>) -> std::io::Result<bool> {
    buf.clear();
    if reader.read_until(b'\n', buf)? == 0 {
        return Ok(false);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
        if buf.last() == Some(&b'\r') {
            buf.pop();
        }
    }
    Ok(true)
}

impl<R: BufRead + Send> LineSource for ReaderSource<R> {
    fn next_line(&mut self) -> Result<Option<ProgramLine>> {
        loop {
            let more = read_line(&mut self.reader, &mut self.buf)
                .map_err(|e| self.error(Error::new(ErrorKind::Io, e.to_string())))?;
            if !more {
                return Ok(None);
            }
            self.source_line += 1;
            let text = std::str::from_utf8(&self.buf)
                .map_err(|_| self.error(Error::parse("the line is not valid UTF-8 text")))?;
            let clean = clean_line(text);
            if clean.is_empty() {
                continue;
            }
            let mut line = ProgramLine::new(self.source_line, clean);
            self.numbering.number(&mut line);
            return Ok(Some(line));
        }
    }
}

/// Every line of `source`, collected (for tests and small programs).
pub fn collect(source: &mut dyn LineSource) -> Result<Vec<ProgramLine>> {
    let mut out = Vec::new();
    while let Some(l) = source.next_line()? {
        out.push(l);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn line() -> impl Strategy<Value = String> {
        prop_oneof![
            Just(String::new()),
            Just("(comment only)".to_string()),
            Just("  ; note".to_string()),
            Just("%".to_string()),
            "[gxyzfmtps0-9. ()\t;$=-]{0,24}",
            Just("T3 M6".to_string()),
            Just("m6".to_string()),
            Just("G4 P0.25".to_string()),
            Just("$H".to_string()),
        ]
    }

    proptest! {
        /// The reader gives exactly [`Program::from_text`]'s lines, whatever the line ends.
        #[test]
        fn a_reader_gives_the_lines_of_the_whole_text(
            lines in prop::collection::vec(line(), 0..40),
            crlf in any::<bool>(),
            last_end in any::<bool>(),
        ) {
            let end = if crlf { "\r\n" } else { "\n" };
            let mut text = lines.join(end);
            if last_end {
                text.push_str(end);
            }
            let whole = Program::from_text(&text);
            let mut src = ReaderSource::new(text.as_bytes(), None);
            let streamed = collect(&mut src).unwrap();
            prop_assert_eq!(&streamed, &whole.lines);
            let mut mem = ProgramSource::new(whole.clone());
            prop_assert_eq!(mem.len_hint(), Some(whole.len()));
            prop_assert_eq!(collect(&mut mem).unwrap(), whole.lines);
        }
    }

    #[test]
    fn a_line_that_is_not_text_is_an_error_naming_it() {
        let bytes: &[u8] = b"G0X1\nG1X\xff2\n";
        let mut src = ReaderSource::new(bytes, Some(Path::new("part.nc")));
        assert!(src.next_line().unwrap().is_some());
        let e = src.next_line().unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("part.nc") && msg.contains('2') && msg.contains("UTF-8"),
            "{msg}"
        );
    }
}
