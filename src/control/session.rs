//! A controller session: one-off commands (status, unlock, homing, jogging, settings) and
//! streaming a whole program with its journal and progress.

use crate::control::journal::{Journal, Record};
use crate::control::program::Program;
use crate::control::protocol::{realtime, LineSplitter, Response, StatusReport};
use crate::control::source::{LineSource, ProgramSource};
use crate::control::streamer::{self, Command, Event, StreamConfig, StreamCore, Summary};
use crate::control::transport::Link;
use crate::error::{Error, Result};
use crate::progress::Progress;
use std::path::Path;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

/// Sends `line` and collects what the controller says until its `ok` or `error:N` (the
/// last response returned), within `timeout`. Status reports and pushed lines in between
/// are returned too.
pub fn command(link: &mut dyn Link, line: &str, timeout: Duration) -> Result<Vec<Response>> {
    let mut bytes = line.trim_end().as_bytes().to_vec();
    bytes.push(b'\n');
    link.write_all(&bytes)?;
    collect_until(link, timeout, |r| {
        matches!(r, Response::Ok | Response::Error(_))
    })
    .map_err(|e| e.context(format!("`{}`", line.trim())))
}

/// Reads responses until `done` accepts one (included), within `timeout`.
pub fn collect_until(
    link: &mut dyn Link,
    timeout: Duration,
    mut done: impl FnMut(&Response) -> bool,
) -> Result<Vec<Response>> {
    let deadline = Instant::now() + timeout;
    let mut split = LineSplitter::default();
    let mut out = Vec::new();
    let mut buf = [0u8; 256];
    while Instant::now() < deadline {
        let n = link.read(&mut buf, Duration::from_millis(5))?;
        for l in split.push(&buf[..n]) {
            let r = Response::parse(&l);
            let stop = done(&r);
            out.push(r);
            if stop {
                return Ok(out);
            }
        }
    }
    Err(Error::device(format!(
        "no answer from {} within {:.1} s",
        link.name(),
        timeout.as_secs_f64()
    )))
}

/// Sends one real-time byte.
pub fn send_realtime(link: &mut dyn Link, byte: u8) -> Result<()> {
    link.write_all(&[byte])
}

/// Asks for a status report.
pub fn status(link: &mut dyn Link, timeout: Duration) -> Result<StatusReport> {
    link.write_all(&[realtime::STATUS])?;
    let r = collect_until(link, timeout, |r| matches!(r, Response::Status(_)))?;
    match r.into_iter().last() {
        Some(Response::Status(s)) => Ok(s),
        _ => Err(Error::device("no status report")),
    }
}

/// Soft reset and wait for the banner.
pub fn reset(link: &mut dyn Link, timeout: Duration) -> Result<Vec<Response>> {
    link.write_all(&[realtime::RESET])?;
    collect_until(link, timeout, |r| matches!(r, Response::Banner(_)))
}

/// Fails with the controller's own words when the last response is an error.
pub fn expect_ok(responses: &[Response], what: &str) -> Result<()> {
    match responses.last() {
        Some(Response::Error(c)) => Err(Error::device(format!(
            "{what}: error:{c} ({})",
            crate::control::protocol::error_text(*c)
        ))),
        _ => Ok(()),
    }
}

/// Where to journal a stream and how long it may take.
#[derive(Debug, Clone)]
pub struct StreamOptions {
    pub config: StreamConfig,
    /// Journal file to create (or append to when `append_journal`).
    pub journal: Option<std::path::PathBuf>,
    pub append_journal: bool,
    /// The G-code file, named in the journal.
    pub program_path: Option<std::path::PathBuf>,
    /// Upper bound on the whole stream; past it the job is stopped.
    pub limit: Duration,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions {
            config: StreamConfig::default(),
            journal: None,
            append_journal: false,
            program_path: None,
            limit: Duration::from_secs(24 * 3600),
        }
    }
}

/// Streams `program` on `link`: journal every line and answer, advance `progress` per
/// answered line, obey `commands`, and return the summary. `on_event` sees everything.
pub fn stream(
    link: &mut dyn Link,
    program: Program,
    opts: &StreamOptions,
    commands: Option<&Receiver<Command>>,
    progress: &Progress,
    on_event: &mut dyn FnMut(&StreamCore, &Event),
) -> Result<Summary> {
    let source = Box::new(ProgramSource::new(program));
    stream_source(link, source, opts, commands, progress, on_event)
}

/// [`stream`] of the lines `source` gives, read as they are needed (a file streamed in
/// memory that does not grow with it).
pub fn stream_source(
    link: &mut dyn Link,
    source: Box<dyn LineSource>,
    opts: &StreamOptions,
    commands: Option<&Receiver<Command>>,
    progress: &Progress,
    on_event: &mut dyn FnMut(&StreamCore, &Event),
) -> Result<Summary> {
    let lines = source.len_hint().unwrap_or(0);
    let mut journal = match &opts.journal {
        Some(p) if opts.append_journal => Some(Journal::append(p)?),
        Some(p) => Some(Journal::create(p, opts.program_path.as_deref(), lines)?),
        None => None,
    };
    progress.start(lines as u64);
    let mut core = StreamCore::from_source(source, opts.config.clone());
    let mut handler = |core: &StreamCore, ev: &Event| -> Result<()> {
        if let Some(j) = journal.as_mut() {
            if let Some(r) = Record::for_event(core, ev) {
                j.record(&r)?;
            }
        }
        if matches!(ev, Event::Acked { .. } | Event::Rejected { .. }) {
            progress.advance(1);
        }
        on_event(core, ev);
        Ok(())
    };
    streamer::run(link, &mut core, commands, &mut handler, opts.limit)
}

/// Checks that a journal file path can be created next to `program`: `part.nc` →
/// `part.nc.journal`.
pub fn default_journal_path(program: &Path) -> std::path::PathBuf {
    let mut s = program.as_os_str().to_owned();
    s.push(".journal");
    s.into()
}

/// `$X`: leave the alarm state.
pub fn unlock(link: &mut dyn Link, timeout: Duration) -> Result<()> {
    expect_ok(&command(link, "$X", timeout)?, "unlock ($X)")
}

/// `$H`: run the homing cycle (answers when done).
pub fn home(link: &mut dyn Link, timeout: Duration) -> Result<()> {
    expect_ok(&command(link, "$H", timeout)?, "homing ($H)")
}

/// `$J=…`: a jog, e.g. `G91X10F600`; answered when planned.
pub fn jog(link: &mut dyn Link, words: &str, timeout: Duration) -> Result<()> {
    expect_ok(&command(link, &format!("$J={words}"), timeout)?, "jog")
}

/// Jog cancel (real-time 0x85).
pub fn jog_cancel(link: &mut dyn Link) -> Result<()> {
    send_realtime(link, realtime::JOG_CANCEL)
}

/// `$$`: the settings as (number, value).
pub fn settings(link: &mut dyn Link, timeout: Duration) -> Result<Vec<(u16, String)>> {
    let r = command(link, "$$", timeout)?;
    expect_ok(&r, "settings ($$)")?;
    Ok(r.into_iter()
        .filter_map(|r| match r {
            Response::Setting { number, value } => Some((number, value)),
            _ => None,
        })
        .collect())
}

/// `$I`: the build options (buffer sizes), if the controller reports them.
pub fn build_options(
    link: &mut dyn Link,
    timeout: Duration,
) -> Result<Option<crate::control::protocol::BuildOptions>> {
    let r = command(link, "$I", timeout)?;
    expect_ok(&r, "build info ($I)")?;
    Ok(r.into_iter().find_map(|r| match r {
        Response::Options(o) => Some(o),
        _ => None,
    }))
}

/// `$G`: the parser state (`G0 G54 G17 …`).
pub fn parser_state(link: &mut dyn Link, timeout: Duration) -> Result<String> {
    let r = command(link, "$G", timeout)?;
    expect_ok(&r, "parser state ($G)")?;
    r.into_iter()
        .find_map(|r| match r {
            Response::ParserState(s) => Some(s),
            _ => None,
        })
        .ok_or_else(|| Error::device("no [GC:…] in the answer to $G"))
}

/// Waits until a status report shows `pred`, polling every 20 ms, within `timeout`.
pub fn wait_for_state(
    link: &mut dyn Link,
    timeout: Duration,
    mut pred: impl FnMut(&StatusReport) -> bool,
) -> Result<StatusReport> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        let s = status(link, Duration::from_millis(500))?;
        if pred(&s) {
            return Ok(s);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Err(Error::device(
        "the controller did not reach the expected state in time",
    ))
}
