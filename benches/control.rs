//! Streaming throughput: 10,000 short G-code lines to the emulated Grbl 1.1 (grbl-3018:
//! 128-byte RX buffer, 15-block planner) over a modelled 115200-baud 8-N-1 line, in virtual
//! time; character counting against the send-and-wait baseline.
//! Run: `cargo bench --no-default-features --bench control`.
//!
//! Two programs of 10,000 lines along a large circle: in "motion-bound" each line's
//! planned motion lasts 1.1 × its transmission time (a sender that keeps up keeps the
//! planner full, the line is ~90 % busy); in "serial-bound" 0.8 × (motion outruns the
//! line, which then should be ~100 % busy).

use swarf::control::cosim::{run_virtual, VirtualRun};
use swarf::control::eta::LineTimes;
use swarf::control::prepare::{as_sent, options_for};
use swarf::control::{Outcome, Program, StreamConfig, StreamCore};
use swarf::emulator::{self, EmulatorConfig};
use swarf::machine::Machine;
use swarf::sim::planner::estimate_with;
use swarf::sim::PlannerConfig;

const LINES: usize = 10_000;
const BAUD: u32 = 115_200;

fn machine() -> Machine {
    Machine::load("grbl-3018").unwrap()
}

/// 10,000 segments of length `step` mm along a circle of radius 40 mm.
fn program(step: f64) -> String {
    let (cx, cy, r) = (100.0, 90.0, 40.0);
    let mut g = format!("G21G90G94\nG0X{:.4}Y{cy:.4}\nG1F1000\n", cx + r);
    for i in 1..=LINES {
        let a = i as f64 * step / r;
        g.push_str(&format!(
            "X{:.4}Y{:.4}\n",
            cx + r * a.cos(),
            cy + r * a.sin()
        ));
    }
    g
}

/// Planned motion time per line over transmission time per line.
fn ratio(step: f64, m: &Machine) -> f64 {
    let text = program(step);
    let tp = swarf::gcode::interpret(&as_sent(&text), &options_for(m))
        .unwrap()
        .toolpath;
    let t = estimate_with(&tp, &PlannerConfig::from_machine(m), None).time_s;
    let bytes = Program::from_text(&text).bytes() as f64;
    t / (bytes * 10.0 / BAUD as f64)
}

/// The step whose motion/transmission ratio is `target` (bisection; ratio grows with step).
fn step_for(target: f64, m: &Machine) -> f64 {
    let (mut lo, mut hi): (f64, f64) = (1e-4, 0.2);
    for _ in 0..40 {
        let mid = (lo * hi).sqrt();
        if ratio(mid, m) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo * hi).sqrt()
}

struct Figures {
    run: VirtualRun,
    starved: u64,
    starved_s: f64,
    motion_s: f64,
    max_planned: usize,
    mean_planned: f64,
}

fn stream(text: &str, send_and_wait: bool) -> Figures {
    stream_with(text, send_and_wait, StreamConfig::default().status_interval)
}

fn stream_with(text: &str, send_and_wait: bool, status_interval: f64) -> Figures {
    let m = machine();
    // The tool starts where the circle does, so the figures are the stream's alone.
    let mut cfg = EmulatorConfig::for_machine(&m);
    cfg.start_position = emulator::runner::default_g54(&m) + glam::DVec3::new(140.0, 90.0, 0.0);
    let mut g = emulator::build(&m, cfg);
    let cfg = StreamConfig {
        send_and_wait,
        status_interval,
        ack_timeout: 1e6,
        ..Default::default()
    };
    let mut core = StreamCore::new(Program::from_text(text), cfg);
    let run = run_virtual(&mut core, &mut g, BAUD, 7200.0, 0.001, &mut |_| {});
    assert!(run.finished && core.outcome() == Some(&Outcome::Completed));
    assert_eq!(g.dropped_bytes(), 0);
    let (starved, starved_s) = g.starvation();
    let start = g.first_motion_start().unwrap_or(0.0);
    let end = g.log().last().map(|m| m.end_time).unwrap_or(0.0);
    Figures {
        run,
        starved,
        starved_s,
        motion_s: end - start,
        max_planned: g.max_planned(),
        mean_planned: g.mean_planned(),
    }
}

fn report(name: &str, text: &str) {
    let m = machine();
    let tp = swarf::gcode::interpret(&as_sent(text), &options_for(&m))
        .unwrap()
        .toolpath;
    let planned = estimate_with(&tp, &PlannerConfig::from_machine(&m), None).time_s;
    for (mode, saw) in [("character counting", false), ("send-and-wait", true)] {
        let f = stream(text, saw);
        println!(
            "{name:>13} | {mode:<18} | line busy {:5.1} % | planner ran empty {:3} times ({:5.2} s) | blocks planned: mean {:5.2}, peak {:2} | motion {:6.2} s (planned {:6.2} s) | streaming {:6.2} s",
            f.run.line_utilisation * 100.0,
            f.starved,
            f.starved_s,
            f.mean_planned,
            f.max_planned,
            f.motion_s,
            planned,
            f.run.streaming_s,
        );
    }
}

fn main() {
    let m = machine();
    let (s1, s2) = (step_for(1.1, &m), step_for(0.8, &m));
    let motion_bound = program(s1);
    let serial_bound = program(s2);
    println!(
        "segment length: motion-bound {s1:.5} mm (planned/TX {:.3}), serial-bound {s2:.5} mm (planned/TX {:.3})",
        ratio(s1, &m),
        ratio(s2, &m)
    );
    println!(
        "10,000 lines, {} bytes, 115200 baud 8-N-1 (86.8 µs a byte), grbl-3018 (RX 128 B, 15 blocks, 50 mm/s²)",
        Program::from_text(&motion_bound).bytes()
    );
    report("motion-bound", &motion_bound);
    report("serial-bound", &serial_bound);
    polling_cost(&serial_bound);
    jog_cancel_latency();
    divan::main();
}

/// What polling status at 10 Hz costs a stream that keeps the line busy: the streaming
/// time against polling only every 100 s (the watchdog still needs a poll now and then).
fn polling_cost(text: &str) {
    let polled = stream_with(text, false, 0.1);
    let quiet = stream_with(text, false, 100.0);
    let cost = polled.run.streaming_s / quiet.run.streaming_s - 1.0;
    println!(
        "status polling at 10 Hz: streaming {:.3} s against {:.3} s unpolled: {:+.3} % of the line",
        polled.run.streaming_s,
        quiet.run.streaming_s,
        cost * 100.0
    );
}

/// Time from the operator's jog-cancel request to the emulated controller leaving the Jog
/// state, through a machine session on its own thread and a pseudo-terminal (real time).
fn jog_cancel_latency() {
    use std::time::{Duration, Instant};
    use swarf::control::commands::jog_continuous;
    use swarf::control::protocol::{realtime, MachineState};
    use swarf::control::{Request, SerialLink, SessionConfig, SessionHandle};
    let m = machine();
    let emu = emulator::spawn_pty(
        &m,
        EmulatorConfig::for_machine(&m),
        1.0,
        emulator::FaultPlan::default(),
    )
    .unwrap();
    let link = SerialLink::open(emu.path.as_deref().unwrap(), 115_200).unwrap();
    let h = SessionHandle::spawn(Box::new(link), SessionConfig::default()).unwrap();
    let mut lat = Vec::new();
    for k in 0..20 {
        let dir = glam::DVec3::new(if k % 2 == 0 { -1.0 } else { 1.0 }, 0.0, 0.0);
        let live = h.live();
        let Ok(p) = jog_continuous(dir, 1000.0, &live, &m) else {
            std::thread::sleep(Duration::from_millis(50));
            continue;
        };
        h.send(Request::Run(Box::new(p))).unwrap();
        let t = Instant::now();
        while emu.with(|g| g.state()) != MachineState::Jog && t.elapsed() < Duration::from_secs(2) {
            std::thread::sleep(Duration::from_micros(200));
        }
        std::thread::sleep(Duration::from_millis(30));
        let t0 = Instant::now();
        h.send(Request::Realtime(realtime::JOG_CANCEL)).unwrap();
        while emu.with(|g| g.state()) == MachineState::Jog && t0.elapsed() < Duration::from_secs(2)
        {
            std::thread::sleep(Duration::from_micros(50));
        }
        lat.push(t0.elapsed().as_secs_f64() * 1000.0);
        std::thread::sleep(Duration::from_millis(30));
    }
    lat.sort_by(f64::total_cmp);
    if !lat.is_empty() {
        println!(
            "jog cancel: request to the controller leaving Jog, {} trials: median {:.2} ms, worst {:.2} ms",
            lat.len(),
            lat[lat.len() / 2],
            lat[lat.len() - 1]
        );
    }
    while let Ok(_e) = h.events.try_recv() {}
}

/// Wall time to simulate the whole 10,000-line stream (character counting).
/// Planning each line's end time over 100,000 short arcs of a circle (the cost of each
/// new pair of overrides in the stream panel's countdown).
#[divan::bench(sample_count = 5, sample_size = 1)]
fn line_times_of_100k_lines(b: divan::Bencher) {
    let mut text = String::from("G21 G90 G1 F800\n");
    for i in 0..100_000 {
        let a = i as f64 * 0.01;
        text.push_str(&format!("X{:.3} Y{:.3}\n", 50.0 * a.cos(), 50.0 * a.sin()));
    }
    let tp = swarf::gcode::interpret(&text, &options_for(&machine()))
        .unwrap()
        .toolpath;
    let cfg = PlannerConfig::from_machine(&machine());
    b.bench(|| LineTimes::plan(&tp, &cfg, None).total());
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn simulate_stream_character_counting(b: divan::Bencher) {
    let text = program(step_for(1.1, &machine()));
    b.bench(|| stream(&text, false).run.line_utilisation);
}
