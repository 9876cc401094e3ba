//! The controller link end to end: real programs streamed through a pseudo-terminal to the
//! emulated Grbl, fault injection with resume from the journal, check mode, soft limits,
//! the real-time priority path, virtual-time timing against the planner, and the CLI.

use glam::DVec3;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use swarf::control::cosim::run_virtual;
use swarf::control::journal::JournalState;
use swarf::control::prepare::{canon_of, preflight, resume_program, ResumeOptions};
use swarf::control::session::{self, StreamOptions};
use swarf::control::{
    Command, Event, Fault, MachineState, Outcome, Program, SerialLink, StreamConfig, StreamCore,
    Summary,
};
use swarf::emulator::{self, EmulatorConfig, EmulatorHandle, FaultPlan};
use swarf::machine::Machine;
use swarf::progress::Progress;
use swarf::toolpath::Move;

const SPEED: f64 = 200.0;

fn machine() -> Machine {
    Machine::load("grbl-3018").unwrap()
}

/// Where the emulator's tool starts, in the canon (G54) frame.
fn start() -> DVec3 {
    let m = machine();
    EmulatorConfig::for_machine(&m).start_position - emulator::runner::default_g54(&m)
}

fn canon(text: &str) -> Vec<Move> {
    canon_of(text, &machine(), start()).unwrap()
}

/// A real program: header, facing zig-zag, a pocket of arcs, a dwell, spindle and coolant.
fn program() -> String {
    let mut g = String::from(
        "%\n(test part)\nG21 G90 G17 G94 G54\nT1\nM3 S8000\nM8\nG0 Z5.000\nG0 X0 Y0\nG1 Z-0.500 F200 ; plunge\n",
    );
    for i in 0..12 {
        let y = i as f64 * 2.5;
        let x = if i % 2 == 0 { 30.0 } else { 0.0 };
        g.push_str(&format!("G1 X{x:.3} Y{y:.3} F900\nG1 Y{:.3}\n", y + 1.25));
    }
    g.push_str("G0 Z2\nG0 X15 Y15\nG1 Z-1.5 F150\nG4 P0.2\n");
    for r in [2.0, 4.0, 6.0] {
        g.push_str(&format!(
            "G1 X{:.3} Y15.000 F600\nG2 X{:.3} Y15.000 I{:.3} J0.000\nG3 X{:.3} Y15.000 R{r:.3}\n",
            15.0 + r,
            15.0 - r,
            -r,
            15.0 + r
        ));
    }
    g.push_str("G91 G1 X-1 Y-1\nG90\nG0 Z5\nM9\nM5\nG0 X0 Y0\nM30\n%\n");
    g
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-control-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn emulator(faults: FaultPlan) -> EmulatorHandle {
    let m = machine();
    emulator::spawn_pty(&m, EmulatorConfig::for_machine(&m), SPEED, faults).unwrap()
}

fn fast_config() -> StreamConfig {
    StreamConfig {
        ack_timeout: 0.4,
        status_interval: 0.05,
        stop_timeout: 2.0,
        ..Default::default()
    }
}

struct Run {
    summary: Summary,
    acked: Vec<usize>,
    sent: Vec<usize>,
}

fn stream_to(
    emu: &EmulatorHandle,
    program: Program,
    journal: &std::path::Path,
    append: bool,
) -> Run {
    let mut link = SerialLink::open(emu.path.as_deref().unwrap(), 115_200).unwrap();
    let opts = StreamOptions {
        config: fast_config(),
        journal: Some(journal.to_path_buf()),
        append_journal: append,
        program_path: Some(PathBuf::from("test.nc")),
        limit: Duration::from_secs(20),
    };
    let (mut acked, mut sent) = (Vec::new(), Vec::new());
    let summary = session::stream(
        &mut link,
        program,
        &opts,
        None,
        &Progress::none(),
        &mut |_, ev| match ev {
            Event::Acked { idx } => acked.push(*idx),
            Event::Sent { idx } => sent.push(*idx),
            _ => {}
        },
    )
    .unwrap();
    Run {
        summary,
        acked,
        sent,
    }
}

fn moves(emu: &EmulatorHandle) -> Vec<Move> {
    emu.log().into_iter().map(|m| m.mv).collect()
}

#[test]
fn a_real_program_streams_through_a_pty_line_for_line() {
    let m = machine();
    let text = program();
    let pf = preflight(&text, &m).unwrap();
    assert!(pf.is_clean(), "{:?}", pf.diagnostics);
    let emu = emulator(FaultPlan::default());
    let n = pf.program.len();
    let run = stream_to(&emu, pf.program.clone(), &tmp("clean.journal"), false);
    assert_eq!(run.summary.outcome, Outcome::Completed);
    // Every line sent once and answered once, in order.
    assert_eq!(run.sent, (0..n).collect::<Vec<_>>());
    assert_eq!(run.acked, (0..n).collect::<Vec<_>>());
    assert_eq!(run.summary.executed, n);
    assert!(run.summary.max_inflight_bytes <= 128);
    // The controller executed exactly the program's canon.
    let canon = canon(&text);
    assert_eq!(moves(&emu), canon);
    assert_eq!(emu.with(|g| g.dropped_bytes()), 0);
    let st = JournalState::load(&tmp("clean.journal")).unwrap();
    assert!(st.completed);
    assert_eq!((st.sent, st.acked, st.executed), (n, n, n));
}

fn check_resume(fault: FaultPlan, expect: fn(&Fault) -> bool, same_emulator: bool, unlock: bool) {
    let m = machine();
    let text = program();
    let canon = canon(&text);
    let journal = tmp(&format!("fault-{}.journal", fault_name(&fault)));
    let emu = emulator(fault.clone());
    let run1 = stream_to(&emu, Program::from_text(&text), &journal, false);
    let Outcome::Failed(f) = &run1.summary.outcome else {
        panic!("fault {fault:?} not detected: {:?}", run1.summary)
    };
    assert!(expect(f), "unexpected fault {f:?} for {fault:?}");
    // Stopped safely: nothing moves any more.
    std::thread::sleep(Duration::from_millis(50));
    let log1 = moves(&emu);
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(moves(&emu).len(), log1.len(), "the machine kept moving");
    if emu.is_running() {
        let state = emu.with(|g| g.state());
        assert!(
            matches!(state, MachineState::Idle | MachineState::Alarm),
            "{state:?}"
        );
    }
    // What ran is a prefix of the program's canon, and the journal's "certainly
    // executed" line is not beyond it.
    assert_eq!(
        log1[..],
        canon[..log1.len()],
        "executed moves differ from the canon"
    );
    let st = JournalState::load(&journal).unwrap();
    assert_eq!(st.executed, run1.summary.executed_origin);
    let full = Program::from_text(&text);
    let done_moves = canon_count(&text, &m, st.executed);
    assert!(
        done_moves <= log1.len(),
        "journal claims {done_moves} moves done, the machine did {}",
        log1.len()
    );
    // Resume from the journal.
    let emu2 = if same_emulator {
        emu
    } else {
        drop(emu);
        emulator(FaultPlan::default())
    };
    if unlock {
        let mut link = SerialLink::open(emu2.path.as_deref().unwrap(), 115_200).unwrap();
        let r = session::command(&mut link, "$X", Duration::from_secs(2)).unwrap();
        session::expect_ok(&r, "unlock").unwrap();
    }
    let before = moves(&emu2).len();
    let stopped_at = emu2.with(|g| g.position()) - emulator::runner::default_g54(&m);
    let resumed = resume_program(
        &text,
        st.executed,
        &m,
        &ResumeOptions {
            start: start(),
            ..Default::default()
        },
    )
    .unwrap();
    let run2 = stream_to(&emu2, resumed, &journal, true);
    assert_eq!(
        run2.summary.outcome,
        Outcome::Completed,
        "{:?}",
        run2.summary
    );
    let log2: Vec<Move> = moves(&emu2)[before..].to_vec();
    // The resumed run ends with exactly the canon from the resume point on. A resume at
    // the very start runs the program from wherever the first run left the tool, so its
    // canon starts there (its first moves keep the axes they do not name).
    let from_stop;
    let rest = if done_moves == 0 {
        from_stop = canon_of(&text, &m, stopped_at).unwrap();
        &from_stop[..]
    } else {
        &canon[done_moves..]
    };
    assert!(log2.len() >= rest.len());
    assert_eq!(&log2[log2.len() - rest.len()..], rest);
    // Together the two runs cover the whole toolpath, each move of it at least once.
    assert!(done_moves <= log1.len());
    let st2 = JournalState::load(&journal).unwrap();
    assert!(st2.completed);
    assert_eq!(st2.executed, full.len());
}

/// Canon moves produced by the first `lines` cleaned lines of `text`.
fn canon_count(text: &str, m: &Machine, lines: usize) -> usize {
    let full = Program::from_text(text);
    let upto = full
        .lines
        .get(lines)
        .map(|l| l.source_line)
        .unwrap_or(usize::MAX);
    let head: String = text
        .lines()
        .enumerate()
        .filter(|(i, _)| i + 1 < upto)
        .map(|(_, l)| format!("{l}\n"))
        .collect();
    canon_of(&head, m, start()).unwrap().len()
}

fn fault_name(f: &FaultPlan) -> &'static str {
    if f.drop_byte.is_some() {
        "drop"
    } else if f.corrupt_byte.is_some() {
        "corrupt"
    } else if f.delay_answer.is_some() {
        "delay"
    } else if f.reset_after.is_some() {
        "reset"
    } else {
        "disconnect"
    }
}

/// Index of the first byte of cleaned line `k` on the wire (after the `$I` query).
fn byte_of_line(text: &str, k: usize) -> u64 {
    let p = Program::from_text(text);
    3 + p.lines[..k]
        .iter()
        .map(|l| l.text.len() as u64 + 1)
        .sum::<u64>()
}

#[test]
fn dropped_byte_is_detected_and_the_job_resumes() {
    let text = program();
    let at = byte_of_line(&text, 20);
    check_resume(
        FaultPlan {
            drop_byte: Some(at),
            ..Default::default()
        },
        |f| matches!(f, Fault::Rejected { idx: 20, .. }),
        true,
        false,
    );
}

#[test]
fn corrupted_byte_is_detected_and_the_job_resumes() {
    let text = program();
    let at = byte_of_line(&text, 31);
    check_resume(
        FaultPlan {
            corrupt_byte: Some((at, b'Q')),
            ..Default::default()
        },
        |f| matches!(f, Fault::Rejected { idx: 31, .. }),
        true,
        false,
    );
}

#[test]
fn delayed_ok_is_detected_and_the_job_resumes() {
    check_resume(
        FaultPlan {
            delay_answer: Some((25, 1.0e6)),
            ..Default::default()
        },
        |f| matches!(f, Fault::AckTimeout { .. }),
        true,
        false,
    );
}

#[test]
fn spontaneous_reset_is_detected_and_the_job_resumes() {
    check_resume(
        FaultPlan {
            reset_after: Some(28),
            ..Default::default()
        },
        |f| matches!(f, Fault::Reset),
        true,
        true,
    );
}

#[test]
fn disconnect_is_detected_and_the_job_resumes() {
    check_resume(
        FaultPlan {
            disconnect_after: Some(22),
            ..Default::default()
        },
        |f| matches!(f, Fault::Disconnected(_)),
        false,
        false,
    );
}

#[test]
fn check_mode_runs_nothing_and_reports_rejections() {
    let m = machine();
    let emu = emulator(FaultPlan::default());
    let mut cfg = fast_config();
    cfg.check_mode = true;
    let mut link = SerialLink::open(emu.path.as_deref().unwrap(), 115_200).unwrap();
    let opts = StreamOptions {
        config: cfg.clone(),
        limit: Duration::from_secs(10),
        ..Default::default()
    };
    let s = session::stream(
        &mut link,
        Program::from_text(&program()),
        &opts,
        None,
        &Progress::none(),
        &mut |_, _| {},
    )
    .unwrap();
    assert_eq!(s.outcome, Outcome::Completed);
    assert!(emu.log().is_empty());
    // A line Grbl rejects: two motion words; Grbl 1.1h's gcode.c finds the second one
    // claiming the axis words (error:24) before it checks the modal group.
    let bad = Program::from_text("G0 X1\nG0 G1 X2\nG0 X3\n");
    let s = session::stream(
        &mut link,
        bad,
        &opts,
        None,
        &Progress::none(),
        &mut |_, _| {},
    )
    .unwrap();
    match s.outcome {
        Outcome::Failed(Fault::Rejected { idx: 1, code, .. }) => assert_eq!(code, 24),
        o => panic!("{o:?}"),
    }
    assert!(emu.log().is_empty());
    let _ = m;
}

#[test]
fn soft_limits_raise_alarm_2() {
    let emu = emulator(FaultPlan::default());
    let mut link = SerialLink::open(emu.path.as_deref().unwrap(), 115_200).unwrap();
    let opts = StreamOptions {
        config: fast_config(),
        limit: Duration::from_secs(10),
        ..Default::default()
    };
    let p = Program::from_text("G0 X10 Y10\nG0 X5000\nG0 X20\n");
    let s = session::stream(&mut link, p, &opts, None, &Progress::none(), &mut |_, _| {}).unwrap();
    assert_eq!(s.outcome, Outcome::Failed(Fault::Alarm(2)));
    assert_eq!(emu.with(|g| g.state()), MachineState::Alarm);
    // G-code is locked out until unlocked.
    let r = session::command(&mut link, "G0 X1", Duration::from_secs(2)).unwrap();
    assert_eq!(r.last(), Some(&swarf::control::Response::Error(9)));
    let r = session::command(&mut link, "$X", Duration::from_secs(2)).unwrap();
    session::expect_ok(&r, "unlock").unwrap();
    assert_eq!(emu.with(|g| g.state()), MachineState::Idle);
}

#[test]
fn feed_hold_goes_out_at_once_even_with_a_full_buffer() {
    let emu = {
        let m = machine();
        emulator::spawn_pty(
            &m,
            EmulatorConfig::for_machine(&m),
            5.0,
            FaultPlan::default(),
        )
        .unwrap()
    };
    let text = program();
    let mut link = SerialLink::open(emu.path.as_deref().unwrap(), 115_200).unwrap();
    let (tx, rx) = mpsc::channel();
    let opts = StreamOptions {
        config: fast_config(),
        limit: Duration::from_secs(30),
        ..Default::default()
    };
    let started = Instant::now();
    let mut held_at: Option<Instant> = None;
    let mut latency = None;
    let s = std::thread::scope(|sc| {
        let (link, opts, text) = (&mut link, &opts, &text);
        let h = sc.spawn(move || {
            session::stream(
                link,
                Program::from_text(text),
                opts,
                Some(&rx),
                &Progress::none(),
                &mut |_, _| {},
            )
        });
        // Wait until the RX buffer is full of lines, then hold.
        while started.elapsed() < Duration::from_secs(5) && emu.with(|g| g.rx_used()) < 60 {
            std::thread::sleep(Duration::from_millis(1));
        }
        tx.send(Command::Hold).unwrap();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(1) {
            if matches!(emu.with(|g| g.state()), MachineState::Hold(_)) {
                latency = Some(t0.elapsed());
                held_at = Some(Instant::now());
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let n = emu.log().len();
        std::thread::sleep(Duration::from_millis(200));
        assert_eq!(emu.log().len(), n, "moves completed during the hold");
        tx.send(Command::Resume).unwrap();
        h.join().unwrap().unwrap()
    });
    let latency = latency.expect("never held");
    assert!(latency < Duration::from_millis(30), "hold took {latency:?}");
    assert!(held_at.is_some());
    assert_eq!(s.outcome, Outcome::Completed);
}

#[test]
fn emulated_motion_takes_the_planned_time() {
    // Virtual time, serial timing modelled: a program slow enough that the streamer keeps
    // the planner full must take exactly the estimator's time.
    let m = machine();
    let text = program();
    let pf = preflight(&text, &m).unwrap();
    let mut g = emulator::build(&m, EmulatorConfig::for_machine(&m));
    let mut core = StreamCore::new(pf.program.clone(), StreamConfig::default());
    let run = run_virtual(&mut core, &mut g, 115_200, 3600.0, 0.001, &mut |_| {});
    assert!(run.finished);
    assert_eq!(core.outcome(), Some(&Outcome::Completed));
    let start = g.first_motion_start().unwrap();
    let end = g.log().last().unwrap().end_time;
    let emulated = end - start;
    let mut o = swarf::control::prepare::options_for(&m);
    o.start = self::start();
    let tp = swarf::gcode::interpret(&swarf::control::prepare::as_sent(&text), &o)
        .unwrap()
        .toolpath;
    let planned = swarf::sim::planner::estimate_with(
        &tp,
        &swarf::sim::PlannerConfig::from_machine(&m),
        Some(self::start()),
    )
    .time_s;
    let (starved, lost) = g.starvation();
    assert!(
        (emulated - planned).abs() < 0.02 * planned + 0.5,
        "emulated {emulated:.3} s, planned {planned:.3} s (starved {starved} times, {lost:.3} s)"
    );
}

fn swarf() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_swarf"))
}

#[test]
fn cli_send_to_cli_emulate() {
    let nc = tmp("cli.nc");
    std::fs::write(&nc, program()).unwrap();
    let mut emu = swarf()
        .args(["emulate", "--speed", "200", "--seconds", "20"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(emu.stdout.take().unwrap());
    let mut path = String::new();
    std::io::BufRead::read_line(&mut out, &mut path).unwrap();
    let path = path.trim().to_string();
    assert!(path.starts_with("/dev/"), "{path}");
    let st = swarf()
        .args([
            "send",
            nc.to_str().unwrap(),
            "--port",
            &path,
            "--status-hz",
            "20",
        ])
        .output()
        .unwrap();
    let _ = emu.kill();
    let _ = emu.wait();
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert_eq!(
        st.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert!(stdout.contains("done:"), "{stdout}");
    // A program the controller would reject fails the pre-flight check: exit code 1.
    let bad = tmp("bad.nc");
    std::fs::write(&bad, "G0 X1\nG0 G1 X2\n").unwrap();
    let st = swarf()
        .args(["send", bad.to_str().unwrap(), "--port", &path])
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&st.stderr).contains("line 2"));
}

#[test]
fn system_commands_jogging_and_homing() {
    let emu = emulator(FaultPlan::default());
    let mut link = SerialLink::open(emu.path.as_deref().unwrap(), 115_200).unwrap();
    let t = Duration::from_secs(3);
    let opt = session::build_options(&mut link, t).unwrap().unwrap();
    assert_eq!((opt.planner_blocks, opt.rx_buffer), (15, 128));
    let s = session::settings(&mut link, t).unwrap();
    assert!(s.contains(&(110, "1000.000".to_string())), "{s:?}");
    let r = session::command(&mut link, "$110=500.0", t).unwrap();
    session::expect_ok(&r, "set").unwrap();
    let s = session::settings(&mut link, t).unwrap();
    assert!(s.contains(&(110, "500.000".to_string())));
    let r = session::command(&mut link, "$999=1", t).unwrap();
    assert_eq!(r.last(), Some(&swarf::control::Response::Error(3)));
    assert!(session::parser_state(&mut link, t).unwrap().contains("G54"));
    // Jog 10 mm in -X and come to rest there; modal state is not changed by the jog.
    let p0 = session::status(&mut link, t).unwrap().mpos.unwrap();
    session::jog(&mut link, "G91X-10F3000", t).unwrap();
    let s = session::wait_for_state(&mut link, t, |s| s.state == Some(MachineState::Idle)).unwrap();
    assert!((s.mpos.unwrap().x - (p0.x - 10.0)).abs() < 1e-3, "{s:?}");
    assert!(session::parser_state(&mut link, t).unwrap().contains("G90"));
    // A jog past the travel is refused with error:15.
    let r = session::command(&mut link, "$J=G91X-1000F3000", t).unwrap();
    assert_eq!(r.last(), Some(&swarf::control::Response::Error(15)));
    // A long jog cancelled in flight stops short of its target.
    session::jog(&mut link, "G91X-200F200", t).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    session::jog_cancel(&mut link).unwrap();
    let s = session::wait_for_state(&mut link, t, |s| s.state == Some(MachineState::Idle)).unwrap();
    let x = s.mpos.unwrap().x;
    assert!(x < p0.x - 10.0 && x > p0.x - 210.0, "{x}");
    // Homing returns to the home corner.
    session::home(&mut link, Duration::from_secs(10)).unwrap();
    let s = session::status(&mut link, t).unwrap();
    assert_eq!(s.mpos, Some(DVec3::ZERO));
    assert_eq!(s.state, Some(MachineState::Idle));
}

#[test]
fn grblhal_buffer_sizes_come_from_opt() {
    let m = Machine::load("grblhal-router-800").unwrap();
    let emu = emulator::spawn_pty(
        &m,
        EmulatorConfig::for_machine(&m),
        SPEED,
        FaultPlan::default(),
    )
    .unwrap();
    let mut link = SerialLink::open(emu.path.as_deref().unwrap(), 115_200).unwrap();
    let opts = StreamOptions {
        config: fast_config(),
        limit: Duration::from_secs(20),
        ..Default::default()
    };
    let s = session::stream(
        &mut link,
        Program::from_text(&program()),
        &opts,
        None,
        &Progress::none(),
        &mut |_, _| {},
    )
    .unwrap();
    assert_eq!(s.outcome, Outcome::Completed);
    assert_eq!(s.rx_buffer, 1024);
    assert!(s.max_inflight_bytes > 128, "{}", s.max_inflight_bytes);
    assert_eq!(emu.with(|g| g.dropped_bytes()), 0);
}

#[test]
fn cli_demo_runs_a_whole_job_on_the_emulator() {
    let st = swarf().args(["demo", "--speed", "500"]).output().unwrap();
    let out = String::from_utf8_lossy(&st.stdout);
    assert_eq!(
        st.status.code(),
        Some(0),
        "{out}\n{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert!(
        out.contains("done:") && out.contains("moves executed"),
        "{out}"
    );
}
