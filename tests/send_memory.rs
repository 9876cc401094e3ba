//! `send` in memory that does not grow with the program: the streamer holds a window of
//! lines read from a source as they are needed, and what it says (which lines are certainly
//! executed, which one likely runs, the journal) is what the whole-program computation
//! says.
//!
//! - a property test drives the streamer with random programs and a scripted controller
//!   (random answers, errors and `Bf:` reports) and checks every certain count and running
//!   guess against the count-back over the whole program's `Program::planner_blocks`;
//! - a long generated program streams from a reader to the emulator in virtual time with a
//!   window that stays within its bound, and leaves the journal and events the program held
//!   in memory leaves.
//!
//! `SWARF_SEND_LINES=N` sets the long program's length (200,000 by default).

use proptest::prelude::*;
use std::path::Path;
use swarf::control::cosim::{run_virtual_on, VirtualLine};
use swarf::control::journal::{Journal, Record};
use swarf::control::program::LineBlocks;
use swarf::control::source::{LineSource, ReaderSource, WithLen};
use swarf::control::streamer::HISTORY_LINES;
use swarf::control::{Event, Outcome, Program, StreamConfig, StreamCore};
use swarf::emulator::{self, EmulatorConfig};
use swarf::machine::Machine;

/// The count back as the whole-program streamer made it: from the last answered line,
/// the index before which `blocks` lines that `adds` says add a block lie (never below
/// `floor`).
fn count_back(acked: usize, blocks: usize, floor: usize, adds: impl Fn(usize) -> bool) -> usize {
    let (mut at, mut k) = (acked, blocks);
    while k > 0 && at > floor {
        at -= 1;
        if adds(at) {
            k -= 1;
        }
    }
    at
}

/// The whole-program reference: the certain count and running guess after each status.
struct Oracle {
    blocks: Vec<LineBlocks>,
    executed: usize,
    running: usize,
    planner: usize,
    prepared: usize,
}

impl Oracle {
    /// After a status with `free` planner blocks in `state`, given what was answered and
    /// rejected; `flushed` once the reset after a fault has gone out.
    #[allow(clippy::too_many_arguments)]
    fn status(
        &mut self,
        state: &str,
        free: usize,
        acked: usize,
        rejected: &[(usize, u8)],
        stop_on_error: bool,
        flushed: bool,
    ) {
        let idle = state == "Idle";
        let stopped = matches!(state, "Idle" | "Hold:0");
        let counted = if idle && free >= self.planner {
            0
        } else {
            self.planner.saturating_sub(free)
        };
        let in_planner = if stopped {
            counted
        } else {
            counted + self.prepared
        };
        let first = rejected.iter().map(|&(i, _)| i).min();
        let mut certain = count_back(acked, in_planner, 0, |i| {
            self.blocks[i].certain && first.is_none_or(|f| i < f)
        });
        if let (Some(f), true) = (first, stop_on_error) {
            certain = certain.min(f);
        }
        if certain > self.executed && !flushed {
            self.executed = certain;
        }
        let running = count_back(acked, counted, self.executed, |i| {
            self.blocks[i].likely && !rejected.iter().any(|&(r, _)| r == i)
        });
        if !flushed {
            self.running = running;
        }
    }
}

/// Program lines of every kind the classification tells apart.
fn program_line() -> impl Strategy<Value = String> {
    let coord = || (-300i32..300).prop_map(|v| format!("{:.2}", v as f64 / 20.0));
    prop_oneof![
        6 => (prop::sample::select(vec!["G0", "G1", ""]), prop::sample::select(vec!["X", "Y", "Z"]), coord())
            .prop_map(|(g, a, v)| format!("{g}{a}{v}F500")),
        3 => (coord(), coord()).prop_map(|(x, y)| format!("G1X{x}Y{y}F800")),
        1 => Just("G2X5Y0I2.5J0F300".to_string()),
        1 => Just("G91".to_string()),
        1 => Just("G90".to_string()),
        1 => Just("G1X0.001F100".to_string()),
        1 => Just("M3S1000".to_string()),
        1 => Just("G4P0.1".to_string()),
        1 => Just("$H".to_string()),
        1 => Just("G28".to_string()),
        1 => Just("G55".to_string()),
        1 => Just("G92X1".to_string()),
        1 => Just("G1X1Q7".to_string()),
        1 => Just("(a comment)".to_string()),
        1 => Just("T2M6".to_string()),
    ]
}

/// What the scripted controller does next.
#[derive(Debug, Clone)]
enum Step {
    /// Answer this many of the lines in its buffer (`ok`, or `error:20` for the ones
    /// `errors` picks).
    Answer { n: usize, errors: u8 },
    /// A status report in this state with this many free planner blocks.
    Status { state: &'static str, free: usize },
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        3 => (1usize..6, any::<u8>()).prop_map(|(n, errors)| Step::Answer { n, errors }),
        2 => (prop::sample::select(vec!["Run", "Run", "Idle", "Hold:0", "Hold:1"]), 0usize..=15)
            .prop_map(|(state, free)| Step::Status { state, free }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("SWARF_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64)
    ))]

    /// The windowed streamer's certain count, running guess and journal numbering are the
    /// whole program's, whatever the controller answers; and its window stays bounded.
    #[test]
    fn the_window_counts_as_the_whole_program_does(
        lines in prop::collection::vec(program_line(), 1..300),
        steps in prop::collection::vec(step(), 1..400),
        stop_on_error in any::<bool>(),
    ) {
        let text = lines.join("\n");
        let whole = Program::from_text(&text);
        let cfg = StreamConfig {
            query_options: false,
            stop_on_error,
            ack_timeout: 1e9,
            stop_timeout: 1e9,
            status_interval: 1e9,
            ..Default::default()
        };
        let mut oracle = Oracle {
            blocks: whole.planner_blocks(),
            executed: 0,
            running: 0,
            planner: cfg.planner_blocks,
            prepared: cfg.prepared_blocks,
        };
        let source = ReaderSource::new(std::io::Cursor::new(text.clone().into_bytes()), None);
        let mut core = StreamCore::from_source(Box::new(source), cfg);
        let mut now = 0.0;
        let mut pending = 0usize; // lines in the controller's buffer, unanswered
        let mut rejected: Vec<(usize, u8)> = Vec::new();
        let mut acked = 0usize;
        let (mut stopping, mut reset_out) = (false, false);
        let mut running_seen = 0usize;
        let drain = |core: &mut StreamCore, pending: &mut usize, now: f64, reset: &mut bool,
                     stopping: &mut bool, running: &mut usize| {
            let out = core.poll(now);
            *pending += out.iter().filter(|&&b| b == b'\n').count();
            if out.contains(&0x18) {
                *reset = true;
            }
            for ev in core.take_events() {
                match ev {
                    Event::Running { idx } => *running = idx,
                    Event::Fault(_) => *stopping = true,
                    _ => {}
                }
            }
        };
        // The handshake: an idle machine, then the lines go out.
        core.receive(now, b"<Idle|MPos:0.000,0.000,0.000|Bf:15,128>\r\n");
        drain(&mut core, &mut pending, now, &mut reset_out, &mut stopping, &mut running_seen);
        for s in steps {
            if core.outcome().is_some() || reset_out {
                break;
            }
            now += 0.001;
            match s {
                Step::Answer { n, errors } => {
                    for k in 0..n.min(pending) {
                        let err = errors & (1 << k) != 0 && errors % 5 == 0;
                        if err {
                            rejected.push((acked, 20));
                            core.receive(now, b"error:20\r\n");
                        } else {
                            core.receive(now, b"ok\r\n");
                        }
                        acked += 1;
                        pending -= 1;
                    }
                }
                Step::Status { state, free } => {
                    let flushed = reset_out;
                    let msg = format!("<{state}|MPos:0.000,0.000,0.000|Bf:{free},128>\r\n");
                    core.receive(now, msg.as_bytes());
                    oracle.status(state, free, acked, &rejected, stop_on_error, flushed);
                    prop_assert_eq!(core.executed(), oracle.executed, "after {}", msg.trim());
                }
            }
            drain(&mut core, &mut pending, now, &mut reset_out, &mut stopping, &mut running_seen);
            prop_assert_eq!(core.acked(), acked);
            prop_assert_eq!(running_seen, oracle.running);
            // The journal's numbering and the summary's line, from the whole program.
            prop_assert_eq!(core.executed_origin(), oracle.executed);
            let last = oracle.executed.checked_sub(1).map(|i| whole.lines[i].source_line);
            prop_assert_eq!(core.last_executed_line(), last);
            let bound = HISTORY_LINES + core.sent() - core.acked() + 1;
            prop_assert!(core.window_len() <= bound, "{} > {bound}", core.window_len());
        }
        let _ = stopping;
    }
}

/// A long program of short feed moves along a zigzag, with a tool change-free header.
fn long_program(lines: usize) -> String {
    let mut s = String::with_capacity(lines * 20);
    s.push_str("G21G90G94\nG0Z5\nG0X0Y0\nG1Z-0.5F600\n");
    let mut i = 0usize;
    while i + 6 < lines {
        let x = (i % 400) as f64 * 0.1;
        let y = (i / 400) as f64 * 0.1 % 40.0;
        s.push_str(&format!("G1X{x:.3}Y{y:.3}F3000\n"));
        i += 1;
    }
    s.push_str("G0Z5\nM30\n");
    s
}

/// Streams `core` to a fresh emulator in virtual time, journalling as the sender does;
/// the events it gave.
fn stream(core: &mut StreamCore, m: &Machine, journal: &Path, lines: usize) -> Vec<Event> {
    let mut g = emulator::build(m, EmulatorConfig::for_machine(m));
    let mut j = Journal::create(journal, Some(Path::new("long.nc")), lines).unwrap();
    let mut events = Vec::new();
    let line = VirtualLine::new(115_200, 1e6, 0.005);
    let run = run_virtual_on(core, &mut g, &line, &mut |core, _, ev| {
        if let Some(r) = Record::for_event(core, ev) {
            j.record(&r).unwrap();
        }
        events.push(ev.clone());
    });
    assert!(run.finished, "{run:?}");
    events
}

#[test]
fn a_long_program_streams_from_a_reader_in_a_bounded_window() {
    let n: usize = std::env::var("SWARF_SEND_LINES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200_000);
    let m = Machine::load("grbl-3018").unwrap();
    let text = long_program(n);
    let whole = Program::from_text(&text);
    let dir = std::env::temp_dir().join(format!("swarf-sendmem-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    // Streamed from a reader: the window stays within the answered history, the lines in
    // the controller's 128-byte buffer (at most 64 of two bytes or more) and the next.
    let reader = ReaderSource::new(std::io::Cursor::new(text.clone().into_bytes()), None);
    let source = reader.with_len(whole.len());
    assert_eq!(source.len_hint(), Some(whole.len()));
    let mut streamed = StreamCore::from_source(Box::new(source), StreamConfig::default());
    let ev_streamed = stream(&mut streamed, &m, &dir.join("streamed.journal"), n);
    assert_eq!(streamed.outcome(), Some(&Outcome::Completed));
    let bound = HISTORY_LINES + 64 + 1;
    assert!(
        streamed.max_window_len() <= bound,
        "the window held {} lines (bound {bound})",
        streamed.max_window_len()
    );
    assert!(
        streamed.marks_len() <= 2 * (15 + 5 + 64 + 1),
        "{}",
        streamed.marks_len()
    );

    // The same program held in memory gives the same events and journal.
    let mut in_memory = StreamCore::new(whole.clone(), StreamConfig::default());
    let ev_memory = stream(&mut in_memory, &m, &dir.join("memory.journal"), n);
    assert_eq!(ev_streamed.len(), ev_memory.len());
    assert!(ev_streamed == ev_memory, "the events differ");
    let a = std::fs::read_to_string(dir.join("streamed.journal")).unwrap();
    let b = std::fs::read_to_string(dir.join("memory.journal")).unwrap();
    assert!(a == b, "the journals differ");
    assert_eq!(streamed.executed(), whole.len());
    assert_eq!(streamed.executed_origin(), whole.len());
    // Every line sent once, in order.
    let sent: Vec<usize> = ev_streamed
        .iter()
        .filter_map(|e| match e {
            Event::Sent { idx } => Some(*idx),
            _ => None,
        })
        .collect();
    assert!(sent.iter().copied().eq(0..whole.len()));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Lines `G1X<i>F500` until `fail_at`, then a read error.
struct FailingSource {
    next: usize,
    fail_at: usize,
}

impl LineSource for FailingSource {
    fn next_line(&mut self) -> swarf::Result<Option<swarf::control::ProgramLine>> {
        if self.next == self.fail_at {
            return Err(
                swarf::Error::parse("the line is not valid UTF-8 text").at_line(self.next + 1)
            );
        }
        self.next += 1;
        let mut l =
            swarf::control::ProgramLine::new(self.next, format!("G1X{}F500", self.next % 50));
        l.origin = Some(self.next - 1);
        Ok(Some(l))
    }
}

#[test]
fn a_source_that_fails_mid_stream_stops_the_job_resumably() {
    let m = Machine::load("grbl-3018").unwrap();
    let dir = std::env::temp_dir().join(format!("swarf-sendmem-fail-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let source = FailingSource {
        next: 0,
        fail_at: 300,
    };
    let mut core = StreamCore::from_source(Box::new(source), StreamConfig::default());
    let events = stream(&mut core, &m, &dir.join("fail.journal"), 0);
    let outcome = core.outcome().cloned().unwrap();
    assert!(
        matches!(&outcome, Outcome::Failed(swarf::control::Fault::Program(m)) if m.contains("line 301")),
        "{outcome:?}"
    );
    assert_eq!(outcome.exit_code(), 1);
    // What was read went out once, in order; nothing past the failure.
    let sent: Vec<usize> = events
        .iter()
        .filter_map(|e| match e {
            Event::Sent { idx } => Some(*idx),
            _ => None,
        })
        .collect();
    assert!(
        sent.iter().copied().eq(0..sent.len()) && sent.len() <= 300,
        "{sent:?}"
    );
    // The journal says what certainly ran, and the job stopped short of the end.
    let st = swarf::control::JournalState::load(&dir.join("fail.journal")).unwrap();
    assert!(!st.completed);
    assert!(st.executed <= sent.len() && st.executed == core.executed_origin());
    let _ = std::fs::remove_dir_all(&dir);
}
