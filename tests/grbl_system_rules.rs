//! The simulated Grbl answers `$` commands in every state as Grbl 1.1h's
//! `system_execute_line` (gnea/grbl `grbl/system.c`) does, and G-code lines as
//! `protocol_main_loop` (`grbl/protocol.c`) gates them. Third-party senders poll `$G`
//! during a job and send `$$`, `$#`, `$I` when idle; a wrong answer stops them.

use swarf::control::protocol::{LineSplitter, MachineState};
use swarf::emulator::{self, EmulatorConfig, Grbl, ProbeWorld, Surface};
use swarf::machine::Machine;

struct Rig {
    g: Grbl,
    t: f64,
    split: LineSplitter,
}

impl Rig {
    fn new(homing_lock: bool) -> Rig {
        let m = Machine::load("grbl-3018").unwrap();
        let mut cfg = EmulatorConfig::for_machine(&m);
        cfg.homing_lock = homing_lock;
        cfg.probe = ProbeWorld {
            surface: Some(Surface::Plane {
                z0: -30.0,
                dzdx: 0.0,
                dzdy: 0.0,
            }),
            setter: None,
            block: None,
        };
        let mut g = emulator::build(&m, cfg);
        g.take_output();
        Rig {
            g,
            t: 0.0,
            split: LineSplitter::default(),
        }
    }
    fn send(&mut self, bytes: &[u8]) -> Vec<String> {
        self.g.receive(self.t, bytes);
        self.run(0.01)
    }
    fn run(&mut self, dt: f64) -> Vec<String> {
        let mut out = Vec::new();
        let end = self.t + dt;
        while self.t < end {
            self.t += 0.002;
            self.g.advance(self.t);
            out.extend(self.split.push(&self.g.take_output()));
        }
        out
    }
    /// The answer (`ok` / `error:N`) to one line.
    fn answer(&mut self, line: &str) -> String {
        let out = self.send(format!("{line}\n").as_bytes());
        out.into_iter()
            .find(|l| l == "ok" || l.starts_with("error:"))
            .unwrap_or_else(|| "(none)".into())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum St {
    Idle,
    Alarm,
    Run,
    Hold,
    Jog,
    Check,
    Door,
}

fn rig_in(state: St) -> Rig {
    let mut r = Rig::new(state == St::Alarm);
    match state {
        St::Idle | St::Alarm => {}
        St::Run => {
            assert_eq!(r.answer("G1X100F100"), "ok");
        }
        St::Hold => {
            assert_eq!(r.answer("G1X100F100"), "ok");
            r.run(0.2);
            r.send(b"!");
            r.run(1.0);
        }
        St::Jog => {
            assert_eq!(r.answer("$J=G91X-100F100"), "ok");
        }
        St::Check => {
            assert_eq!(r.answer("$C"), "ok");
        }
        St::Door => {
            r.send(&[0x84]);
        }
    }
    r.run(0.1);
    let want = match state {
        St::Idle => MachineState::Idle,
        St::Alarm => MachineState::Alarm,
        St::Run => MachineState::Run,
        St::Hold => MachineState::Hold(0),
        St::Jog => MachineState::Jog,
        St::Check => MachineState::Check,
        St::Door => MachineState::Door(0),
    };
    assert_eq!(r.g.state(), want, "setting up {state:?}");
    r
}

/// One row per command: the answer in Idle, Alarm, Run, Hold, Jog, Check, Door.
#[test]
fn dollar_commands_follow_system_execute_line_in_every_state() {
    use St::*;
    let states = [Idle, Alarm, Run, Hold, Jog, Check, Door];
    let ok = "ok";
    let e8 = "error:8";
    let table: &[(&str, [&str; 7])] = &[
        // `$G` prints the parser state in any state ("TODO: move to realtime").
        ("$G", [ok, ok, ok, ok, ok, ok, ok]),
        // `$$` is blocked only in a cycle or a hold (STATE_CYCLE | STATE_HOLD).
        ("$$", [ok, ok, e8, e8, ok, ok, ok]),
        // The default branch needs IDLE or ALARM.
        ("$#", [ok, ok, e8, e8, e8, e8, e8]),
        ("$I", [ok, ok, e8, e8, e8, e8, e8]),
        ("$N", [ok, ok, e8, e8, e8, e8, e8]),
        ("$110=900", [ok, ok, e8, e8, e8, e8, e8]),
        // `$X` has no effect outside ALARM, and is never refused.
        ("$X", [ok, ok, ok, ok, ok, ok, ok]),
        // `$J=` only in IDLE or JOG.
        ("$J=G91X-1F100", [ok, e8, e8, e8, ok, e8, e8]),
        // Storing a startup line needs IDLE (not ALARM).
        ("$N0=G21", [ok, e8, e8, e8, e8, e8, e8]),
        // `$$`, `$G`, `$C`, `$X` with more characters are invalid statements.
        ("$GX", ["error:3"; 7]),
        // G-code is locked out in ALARM and JOG (protocol.c: STATUS_SYSTEM_GC_LOCK).
        ("G0X1", [ok, "error:9", ok, ok, "error:9", ok, ok]),
    ];
    for (cmd, row) in table {
        for (k, st) in states.iter().enumerate() {
            let mut r = rig_in(*st);
            let got = r.answer(cmd);
            assert_eq!(got, row[k], "`{cmd}` in {st:?}");
        }
    }
}

#[test]
fn check_mode_toggles_only_from_idle_and_leaving_it_resets() {
    // `$C` in ALARM is refused (sys.state is not 0); from CHECK it resets.
    let mut r = rig_in(St::Alarm);
    assert_eq!(r.answer("$C"), "error:8");
    let mut r = rig_in(St::Idle);
    let out = r.send(b"$C\n");
    assert!(out.contains(&"[MSG:Enabled]".to_string()), "{out:?}");
    let out = r.send(b"$C\n");
    let i = out.iter().position(|l| l == "[MSG:Disabled]").unwrap();
    let ok = out.iter().position(|l| l == "ok").unwrap();
    let banner = out.iter().position(|l| l.starts_with("Grbl 1.1h")).unwrap();
    assert!(i < ok && ok < banner, "{out:?}");
}

#[test]
fn jog_lines_are_checked_like_gcode_c() {
    let mut r = rig_in(St::Idle);
    // No feed rate: error:22; a spindle word is unused: error:36; a motion mode other than
    // the jog's own: error:16 (jogging.md, gcode.c jog checks).
    assert_eq!(r.answer("$J=G91X1"), "error:22");
    assert_eq!(r.answer("$J=G91X1F100S1000"), "error:36");
    assert_eq!(r.answer("$J=G2X1F100"), "error:16");
    assert_eq!(r.answer("$J=G91X-1000F100"), "error:15");
    assert_eq!(r.answer("$J=X"), "error:2");
}

#[test]
fn a_soft_limit_blocks_everything_until_reset() {
    let mut r = rig_in(St::Idle);
    let out = r.send(b"G0X400\n");
    assert!(out.contains(&"ALARM:2".to_string()), "{out:?}");
    assert!(
        out.contains(&"[MSG:Reset to continue]".to_string()),
        "{out:?}"
    );
    // Nothing is answered, not even a status report.
    let out = r.send(b"?$G\n");
    assert!(out.is_empty(), "{out:?}");
    let out = r.send(&[0x18]);
    assert!(out.iter().any(|l| l.starts_with("Grbl 1.1h")), "{out:?}");
    assert!(
        out.contains(&"[MSG:'$H'|'$X' to unlock]".to_string()),
        "{out:?}"
    );
    assert_eq!(r.answer("$X"), "ok");
}

#[test]
fn probing_reports_as_mc_probe_cycle() {
    // Contact: [PRB:…:1] before the ok, Pn:P while touching.
    let mut r = rig_in(St::Idle);
    let out = r.send(b"G91G38.2Z-40F600\n");
    let mut out = out;
    out.extend(r.run(6.0));
    let prb = out.iter().position(|l| l.starts_with("[PRB:")).unwrap();
    let ok = out.iter().position(|l| l == "ok").unwrap();
    assert!(prb < ok, "{out:?}");
    assert!(
        out[prb].ends_with(":1]") && out[prb].contains("-30.000"),
        "{}",
        out[prb]
    );
    let s = r.send(b"?");
    assert!(s[0].contains("Pn:P"), "{s:?}");
    assert!(r.g.tip().z < -30.0 + 0.01 && r.g.tip().z <= -30.0);
    // Already touching: ALARM:4 and the ok, no motion.
    let out = r.send(b"G38.2Z-1F100\n");
    assert!(out.contains(&"ALARM:4".to_string()), "{out:?}");
    assert!(out.contains(&"ok".to_string()), "{out:?}");
    // Away from the surface without losing contact in the travel: G38.4 from a touching
    // start succeeds as soon as it lifts.
    let mut r = rig_in(St::Idle);
    let mut out = r.send(b"G91G38.2Z-10F600\n");
    out.extend(r.run(3.0));
    assert!(out.iter().any(|l| l.starts_with("ALARM:5")), "{out:?}");
    let i = out.iter().position(|l| l.starts_with("ALARM:5")).unwrap();
    let p = out.iter().position(|l| l.starts_with("[PRB:")).unwrap();
    assert!(i < p && out[p].ends_with(":0]"), "{out:?}");
}

#[test]
fn status_reports_are_not_answered_while_homing() {
    let mut r = rig_in(St::Idle);
    r.answer("G0X100");
    r.run(15.0);
    r.g.receive(r.t, b"$H\n");
    let out = r.send(b"?");
    assert!(out.iter().all(|l| !l.starts_with('<')), "{out:?}");
    assert_eq!(r.g.state(), MachineState::Home);
}

#[test]
fn fs_shows_the_real_time_rate() {
    // report.c prints st_get_realtime_rate(): the speed now, not the programmed F.
    let mut r = rig_in(St::Idle);
    r.answer("G1X100F600");
    r.run(2.0);
    let s = r.send(b"?");
    assert!(s[0].contains("FS:600,"), "{s:?}");
    r.run(20.0);
    r.answer("G0X0");
    r.run(3.0);
    let s = r.send(b"?");
    assert!(s[0].contains("FS:1000,"), "rapids run at $110: {s:?}");
    r.run(20.0);
    let s = r.send(b"?");
    assert!(s[0].starts_with("<Idle") && s[0].contains("FS:0,"), "{s:?}");
}

#[test]
fn jogs_are_not_slowed_by_the_feed_override() {
    // jogging.md / gcode.c jog_execute: jog motions ignore the feed override.
    let time_of = |ovr_steps: usize| {
        let mut r = rig_in(St::Idle);
        for _ in 0..ovr_steps {
            r.send(&[0x92]);
        }
        assert_eq!(r.answer("$J=G91X-20F600"), "ok");
        let t0 = r.t;
        while r.g.state() == MachineState::Jog {
            r.run(0.01);
        }
        r.t - t0
    };
    let full = time_of(0);
    let half = time_of(5);
    assert!(
        (half - full).abs() < 0.05,
        "jog at 50 % override took {half:.3} s, {full:.3} s at 100 %"
    );
    // The same move as G1 takes longer at 50 %.
    let mut r = rig_in(St::Idle);
    for _ in 0..5 {
        r.send(&[0x92]);
    }
    r.answer("G91G1X-20F600");
    let t0 = r.t;
    r.run(0.05);
    while r.g.state() == MachineState::Run {
        r.run(0.01);
    }
    assert!(r.t - t0 > 1.8 * full, "{} vs {full}", r.t - t0);
}

#[test]
fn feed_hold_decelerates_to_rest_then_waits_for_cycle_start() {
    // A hold in motion decelerates along the path (Hold:1), then waits (Hold:0); at
    // 600 mm/min and 50 mm/s² it stops v²/2a = 1 mm past where the hold came.
    let mut r = rig_in(St::Idle);
    r.answer("G1X100F600");
    r.run(2.0);
    let x_at_hold = r.g.tip().x;
    r.send(b"!");
    assert_eq!(r.g.state(), MachineState::Hold(1));
    r.run(0.5);
    assert_eq!(r.g.state(), MachineState::Hold(0));
    // Moving toward −X (work X100 is machine X−200).
    let stopped = r.g.tip().x;
    assert!(
        (x_at_hold - stopped - 1.0).abs() < 0.02,
        "{x_at_hold} → {stopped}"
    );
    r.run(2.0);
    assert_eq!(r.g.tip().x, stopped, "held still");
    r.send(b"~");
    r.run(25.0);
    assert_eq!(r.g.state(), MachineState::Idle);
    assert!(
        (r.g.position().x - (-200.0)).abs() < 1e-9,
        "{}",
        r.g.position()
    );
}

#[test]
fn m0_pauses_after_the_buffer_empties_and_m1_is_ignored() {
    // gcode.c: M0 sets PROGRAM_FLOW_PAUSED; the line's execution waits for the planner to
    // empty (protocol_buffer_synchronize), then raises a feed hold at rest: Hold:0 until
    // cycle start. Grbl 1.1 has no optional stop: M1 is read and ignored.
    let mut r = rig_in(St::Idle);
    assert_eq!(r.answer("G0X10Y10"), "ok");
    r.run(30.0);
    assert_eq!(r.g.state(), MachineState::Idle);
    assert_eq!(r.answer("G1X20F600"), "ok");
    // M0's answer comes only once the move before it has finished (1 s at 600 mm/min).
    let out = r.send(b"M0\n");
    assert!(!out.iter().any(|l| l == "ok"), "{out:?}");
    assert_eq!(r.g.state(), MachineState::Run);
    let out = r.run(2.0);
    assert!(out.iter().any(|l| l == "ok"), "{out:?}");
    assert_eq!(r.g.state(), MachineState::Hold(0));
    // Lines sent while paused are taken but do not move until cycle start.
    assert_eq!(r.answer("G1X30"), "ok");
    let paused_at = r.g.tip();
    r.run(1.0);
    assert_eq!(r.g.tip(), paused_at, "held still");
    r.send(b"~");
    r.run(3.0);
    assert_eq!(r.g.state(), MachineState::Idle);
    // Work X30 is machine X−270.
    assert!(
        (r.g.position().x - (-270.0)).abs() < 1e-9,
        "{}",
        r.g.position()
    );
    // M1 does not stop.
    assert_eq!(r.answer("M1"), "ok");
    assert_eq!(r.g.state(), MachineState::Idle);
}
