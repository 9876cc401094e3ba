//! The machine panel's stream and probe dialogs driven headless by their accessible labels,
//! against the simulated Grbl in this process. Expected values come from the emulated work
//! (a known plate, a known tilted plane, a known setter), never from swarf's own output.
#![cfg(feature = "gui")]

use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;
use glam::{DVec2, DVec3};
use std::time::{Duration, Instant};
use swarf::control::commands::{self, Report};
use swarf::control::heightmap::{HeightMap, Interpolation};
use swarf::control::probe::{self, ProbeParams};
use swarf::control::procedure::{Procedure, Reply};
use swarf::control::{
    MachineState, Request, SessionConfig, SessionCore, SessionEvent, SessionHandle,
};
use swarf::emulator::{self, EmulatorConfig, EmulatorHandle, ProbeWorld, Setter, Surface};
use swarf::gui::probe_panel::ProbePanel;
use swarf::gui::stream_panel::{StreamOutcome, StreamPanel, ToolSetterSpot};
use swarf::machine::Machine;

fn machine() -> Machine {
    Machine::load("grbl-3018").unwrap()
}

/// A simulated machine in this process at `speed` × real time and a session on it.
fn connect(world: ProbeWorld, speed: f64) -> (EmulatorHandle, SessionHandle) {
    let m = machine();
    let (emu, link) =
        emulator::spawn_in_memory(&m, EmulatorConfig::for_machine(&m), Some(world), speed);
    let session = SessionHandle::spawn(Box::new(link), SessionConfig::default()).unwrap();
    (emu, session)
}

fn plane(z0: f64, dzdx: f64, dzdy: f64) -> ProbeWorld {
    ProbeWorld {
        surface: Some(Surface::Plane { z0, dzdx, dzdy }),
        setter: None,
        block: None,
    }
}

/// Runs `p` on the session outside the window and waits for its reply.
fn run_proc(session: &SessionHandle, p: impl Procedure + 'static) -> Reply {
    let id = session.send(Request::Run(Box::new(p))).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut seen = Vec::new();
    while Instant::now() < deadline {
        if let Ok(e) = session.events.recv_timeout(Duration::from_millis(20)) {
            seen.push(e);
            if let Some(r) = SessionCore::outcome_of(&seen[seen.len() - 1..], id) {
                return r.unwrap_or_else(|e| panic!("{e}"));
            }
        }
    }
    panic!("request {id} got no answer within 30 s");
}

/// The window's part under test: a panel on a session; each frame reads the session's
/// events once and hands them to the panel, as the machine panel does.
struct Rig<P> {
    emu: EmulatorHandle,
    session: SessionHandle,
    panel: P,
}

fn stream_harness(rig: Rig<StreamPanel>) -> Harness<'static, Rig<StreamPanel>> {
    Harness::new_ui_state(
        |ui, r: &mut Rig<StreamPanel>| {
            let events = r.session.drain_events();
            r.panel.show(ui, Some(&r.session), &events);
        },
        rig,
    )
}

/// Tall enough for the height map's picture, legend and save row.
fn probe_harness(rig: Rig<ProbePanel>) -> Harness<'static, Rig<ProbePanel>> {
    Harness::builder()
        .with_size(egui::vec2(800.0, 1100.0))
        .build_ui_state(
            |ui, r: &mut Rig<ProbePanel>| {
                let events: Vec<SessionEvent> = r.session.drain_events();
                r.panel.show(ui, Some(&r.session), &events);
            },
            rig,
        )
}

/// Steps the window until `done` holds, failing after `secs` with `what`.
fn wait_for<S>(h: &mut Harness<'_, S>, what: &str, secs: u64, mut done: impl FnMut(&S) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        h.step();
        if done(h.state()) {
            h.run();
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{what} did not happen within {secs} s"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

const SQUARE: &str =
    "G21 G90\nG0 Z5\nG0 X10 Y10\nG1 X60 F1000\nG1 Y60\nG1 X10\nG1 Y10\nG0 Z10\nM2\n";

#[test]
fn a_short_program_streams_to_100_percent_and_finishes() {
    // Slow enough for a few status reports along the square: about 1.5 s of wall time.
    let (emu, session) = connect(ProbeWorld::default(), 20.0);
    let panel = StreamPanel::new("square.nc", SQUARE, &machine());
    let planned = panel.planned_s().unwrap();
    let mut h = stream_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label_contains("Pre-flight: clean");
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the end of the stream", 30, |r| {
        r.panel.outcome().is_some()
    });
    let p = &mut h.state_mut().panel;
    assert_eq!(p.outcome(), Some(&StreamOutcome::Finished));
    assert_eq!(p.progress(), 1.0);
    assert_eq!(p.remaining_s(), Some(0.0));
    assert_eq!(p.current_line(), None);
    h.run();
    h.get_by_label("Progress 100 %");
    h.get_by_label("Outcome: finished");
    // Again, watching it run: the line advances through the program and the remaining
    // time starts at the plan and falls.
    h.get_by_label("Start stream").click();
    h.run();
    assert!(h.state().panel.is_running());
    let mut lines_seen = Vec::new();
    let mut remaining_seen = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while h.state().panel.outcome().is_none() {
        h.step();
        let p = &mut h.state_mut().panel;
        if let Some(l) = p.current_line() {
            lines_seen.push(l);
            remaining_seen.push(p.remaining_s().unwrap());
        }
        assert!(Instant::now() < deadline, "the second stream did not end");
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(h.state().panel.outcome(), Some(&StreamOutcome::Finished));
    assert!(
        lines_seen.windows(2).all(|w| w[0] <= w[1]),
        "{lines_seen:?}"
    );
    assert!(lines_seen.iter().all(|l| (1..=9).contains(l)));
    assert!(lines_seen.iter().any(|&l| l >= 4), "{lines_seen:?}");
    assert!(remaining_seen[0] <= planned + 1e-9 && remaining_seen[0] > 0.5 * planned);
    assert!(remaining_seen.last().unwrap() < &remaining_seen[0]);
    // The emulator ran the square.
    assert!(h.state().emu.log().len() >= 2 * 6);
}

#[test]
fn hold_then_resume_during_a_stream_and_it_still_finishes() {
    // Slow enough to hold in the middle: about 4 s of wall time.
    let (emu, session) = connect(ProbeWorld::default(), 10.0);
    let panel = StreamPanel::new("square.nc", SQUARE, &machine());
    let mut h = stream_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    assert!(h.get_by_label("Hold stream").accesskit_node().is_disabled());
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the machine running the program", 20, |r| {
        r.panel.current_line().is_some_and(|l| l >= 3)
            && r.session.live().state() == Some(MachineState::Run)
    });
    h.get_by_label("Hold stream").click();
    h.run();
    wait_for(&mut h, "the hold", 20, |r| r.panel.was_held());
    assert!(h.state().panel.outcome().is_none());
    // Decelerating (Hold:1), then at rest (Hold:0), where nothing advances.
    wait_for(&mut h, "the machine at rest in the hold", 20, |r| {
        r.session.live().state() == Some(MachineState::Hold(0))
    });
    // Neither does the remaining time count down.
    let at = h.state().session.live().mpos();
    let left = h.state_mut().panel.remaining_s().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    h.step();
    assert_eq!(h.state().session.live().mpos(), at);
    assert_eq!(h.state_mut().panel.remaining_s(), Some(left));
    assert!(left > 0.0);
    h.get_by_label("Resume stream").click();
    h.run();
    wait_for(&mut h, "the end of the stream", 30, |r| {
        r.panel.outcome().is_some()
    });
    assert_eq!(h.state().panel.outcome(), Some(&StreamOutcome::Finished));
    h.get_by_label("Outcome: finished");
}

const TOOL_CHANGE: &str = "G21 G90\nG0 Z5\nG0 X5 Y5\nT2 M6\nG0 X10 Y5\nG0 Z8\nM2\n";

#[test]
fn an_m6_pauses_with_the_dialog_and_continue_finishes_the_program() {
    let (emu, session) = connect(ProbeWorld::default(), 50.0);
    let panel = StreamPanel::new("tools.nc", TOOL_CHANGE, &machine());
    let mut h = stream_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the tool-change pause", 20, |r| {
        r.panel.tool_change().is_some()
    });
    assert_eq!(h.state().panel.tool_change(), Some(2));
    assert_eq!(h.state().panel.current_line(), Some(4));
    h.get_by_label("Line 4: fit tool T2, set its length, then continue.");
    // No setter is known on this machine: only Continue.
    assert!(h
        .get_by_label("Measure with tool setter and continue")
        .accesskit_node()
        .is_disabled());
    // Paused, the machine is at rest and the lines after the M6 have not gone out.
    let moves = h.state().emu.log().len();
    std::thread::sleep(Duration::from_millis(200));
    h.step();
    assert_eq!(h.state().emu.log().len(), moves);
    h.get_by_label("Continue").click();
    h.run();
    wait_for(&mut h, "the end of the stream", 20, |r| {
        r.panel.outcome().is_some()
    });
    assert_eq!(h.state().panel.outcome(), Some(&StreamOutcome::Finished));
    assert!(h.query_by_label("Continue").is_none(), "the dialog closed");
    assert!(h.state().emu.log().len() > moves);
}

#[test]
fn measure_with_the_setter_applies_the_new_tools_length_and_continues() {
    let setter = Setter {
        center: DVec2::new(-280.0, -170.0),
        radius: 6.0,
        top: -35.0,
    };
    let world = ProbeWorld {
        surface: None,
        setter: Some(setter),
        block: None,
    };
    let (emu, session) = connect(world, 50.0);
    let params = ProbeParams {
        travel: 40.0,
        ..ProbeParams::default()
    };
    // Tool 1 is the reference.
    let reference = run_proc(
        &session,
        probe::tool_setter(setter.center, -1.0, None, params).unwrap(),
    )
    .value
    .unwrap();
    assert!((reference + 35.0).abs() < 1e-3, "{reference}");
    let mut panel = StreamPanel::new("tools.nc", TOOL_CHANGE, &machine());
    panel.set_tool_setter(Some(ToolSetterSpot {
        xy: setter.center,
        safe_z: -1.0,
        reference: Some(reference),
        params,
    }));
    let mut h = stream_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the tool-change pause", 20, |r| {
        r.panel.tool_change().is_some()
    });
    // The operator fits tool 2, 3 mm longer.
    h.state().emu.with(|g| g.set_tool_offset(3.0));
    h.get_by_label("Measure with tool setter and continue")
        .click();
    h.run();
    wait_for(&mut h, "the end of the stream", 30, |r| {
        r.panel.outcome().is_some()
    });
    assert_eq!(h.state().panel.outcome(), Some(&StreamOutcome::Finished));
    let r = h.state();
    run_proc(&r.session, commands::report(Report::Offsets));
    let tlo = r.session.live().offsets.tlo;
    assert!((tlo - 3.0).abs() < 1e-3, "tool length offset {tlo}");
}

#[test]
fn probe_z_on_a_plate_sets_work_zero_at_the_surface_below_it() {
    // The plate's top at machine Z -15 everywhere; 10 mm thick: the work under it is at
    // machine Z -25. The tool starts at machine Z 0.
    let (emu, session) = connect(plane(-15.0, 0.0, 0.0), 50.0);
    let mut panel = ProbePanel::new(&machine());
    panel.plate = 10.0;
    let mut h = probe_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label("Z plate").click();
    h.run();
    h.get_by_label("Plate thickness");
    h.get_by_label("Run").click();
    h.run();
    wait_for(&mut h, "the Z probe", 30, |r| r.panel.result().is_some());
    let reply = h.state().panel.result().unwrap().clone().unwrap();
    assert!(
        (reply.probes[0].z + 15.0).abs() < 2e-4,
        "{:?}",
        reply.probes
    );
    h.get_by_label("Touched at machine Z -15.000");
    // The controller's own work offset says where Z0 is now.
    let r = h.state();
    run_proc(&r.session, commands::report(Report::Offsets));
    let wco = r.session.live().wco();
    assert!((wco.z + 25.0).abs() < 1e-3, "{wco}");
}

#[test]
fn a_3x3_height_map_over_a_tilted_plane_matches_the_plane() {
    const Z0: f64 = -20.0;
    const DZDX: f64 = 0.004;
    const DZDY: f64 = -0.006;
    let (emu, session) = connect(plane(Z0, DZDX, DZDY), 50.0);
    let mut panel = ProbePanel::new(&machine());
    panel.grid.min = DVec2::new(10.0, 10.0);
    panel.grid.max = DVec2::new(50.0, 50.0);
    panel.grid.step = 20.0;
    // Work Z0 is the emulator's G54 (machine Z -18): the surface is about 2 mm below.
    panel.grid.clearance = 3.0;
    panel.grid.depth = -8.0;
    let mut h = probe_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label("Height map").click();
    h.run();
    h.get_by_label("3 × 3 points");
    h.get_by_label("Run").click();
    h.run();
    wait_for(&mut h, "the height map", 60, |r| r.panel.result().is_some());
    if let Some(Err(e)) = h.state().panel.result() {
        panic!("{e}");
    }
    let wco: DVec3 = h.state().session.live().wco();
    let plane_work = |p: DVec2| Z0 + DZDX * (p.x + wco.x) + DZDY * (p.y + wco.y) - wco.z;
    let map = h.state().panel.height_map().expect("a map").clone();
    assert_eq!(map.points.len(), 9);
    for p in &map.points {
        let want = plane_work(DVec2::new(p[0], p[1]));
        assert!((p[2] - want).abs() < 0.01, "{p:?}: plane {want}");
    }
    // Between the points too: the map's surface is the plane.
    let surface = map.surface(Interpolation::NaturalNeighbor).unwrap();
    for q in [DVec2::new(15.0, 45.0), DVec2::new(33.0, 21.0)] {
        let z = surface.z_at(q).unwrap();
        assert!((z - plane_work(q)).abs() < 0.01, "{q}: {z}");
    }
    // Drawn with its range, and saved as swarf's map JSON.
    h.get_by_label_contains("Z min");
    h.get_by_label_contains("Z max");
    let path = std::env::temp_dir().join(format!("swarf-gui-map-{}.json", std::process::id()));
    h.state_mut().panel.map_path = path.display().to_string();
    h.run();
    h.get_by_label("Save map").click();
    h.run();
    let saved = HeightMap::load(&path).unwrap();
    assert_eq!(saved.points, map.points);
    assert_eq!(saved.machine.as_deref(), Some("grbl-3018"));
    assert!(saved.grid.is_some());
    let _ = std::fs::remove_file(&path);
}

#[test]
fn corner_and_bore_dialogs_find_a_blocks_corner_and_its_bore() {
    // A block from machine (-200, -120) to (-100, -60), top at -20, with a 20 mm bore at
    // (-150, -90); the probe tip is a point (diameter 0).
    use swarf::control::commands::{Jog, JogMode};
    use swarf::emulator::Block;
    let world = ProbeWorld {
        surface: None,
        setter: None,
        block: Some(Block {
            min: DVec2::new(-200.0, -120.0),
            max: DVec2::new(-100.0, -60.0),
            top: -20.0,
            bore: Some((DVec2::new(-150.0, -90.0), 10.0)),
        }),
    };
    let (emu, session) = connect(world, 50.0);
    let m = machine();
    let to = |s: &SessionHandle, x: f64, y: f64, z: f64| {
        let j = Jog {
            axes: [Some(x), Some(y), Some(z)],
            mode: JogMode::Machine,
            feed: 2000.0,
        };
        run_proc(s, commands::jog(j, &s.live(), &m).unwrap());
    };
    // Outside the front-left corner, below the top.
    to(&session, 0.0, 0.0, -1.0);
    to(&session, -210.0, -130.0, -1.0);
    to(&session, -210.0, -130.0, -25.0);
    let mut panel = ProbePanel::new(&m);
    panel.params.travel = 15.0;
    panel.corner.reach = 20.0;
    panel.corner.diameter = 0.0;
    let mut h = probe_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label("Corner").click();
    h.run();
    h.get_by_label("Front left").click();
    h.run();
    assert!(h.state().panel.corner.set_zero);
    h.get_by_label("Run").click();
    h.run();
    wait_for(&mut h, "the corner probe", 30, |r| {
        r.panel.result().is_some()
    });
    let reply = h.state().panel.result().unwrap().clone().unwrap();
    assert_eq!(reply.summary, "work X0 Y0 set at the corner");
    h.get_by_label("Result (Corner): work X0 Y0 set at the corner");
    run_proc(&h.state().session, commands::report(Report::Offsets));
    let g54 = h.state().session.live().offsets.wcs[0];
    assert!(
        (g54.x + 200.0).abs() < 1e-3 && (g54.y + 120.0).abs() < 1e-3,
        "{g54}"
    );
    // Into the bore, off its centre, and find it.
    to(&h.state().session, -210.0, -130.0, -1.0);
    to(&h.state().session, -153.0, -88.0, -1.0);
    to(&h.state().session, -153.0, -88.0, -25.0);
    h.state_mut().panel.params.travel = 25.0;
    h.state_mut().panel.bore.diameter = 0.0;
    h.get_by_label("Bore").click();
    h.run();
    h.get_by_label("Run").click();
    h.run();
    assert!(
        h.state().panel.result().is_none(),
        "the corner's result is gone"
    );
    wait_for(&mut h, "the bore probe", 30, |r| r.panel.result().is_some());
    let reply = h.state().panel.result().unwrap().clone().unwrap();
    // Work coordinates: the corner is X0 Y0.
    let c = reply.points[0];
    assert!(
        (c.x - 50.0).abs() < 1e-3 && (c.y - 30.0).abs() < 1e-3,
        "{c}"
    );
    assert!(
        (reply.value.unwrap() - 20.0).abs() < 2e-3,
        "{:?}",
        reply.value
    );
}

#[test]
fn stop_ends_the_stream_and_says_so_with_the_time_left_undone() {
    let (emu, session) = connect(ProbeWorld::default(), 10.0);
    let panel = StreamPanel::new("square.nc", SQUARE, &machine());
    let mut h = stream_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the machine running the program", 20, |r| {
        r.session.live().state() == Some(MachineState::Run)
    });
    h.get_by_label("Stop stream").click();
    h.run();
    wait_for(&mut h, "the end of the stream", 20, |r| {
        r.panel.outcome().is_some()
    });
    assert_eq!(h.state().panel.outcome(), Some(&StreamOutcome::Stopped));
    h.get_by_label("Outcome: stopped by the operator");
    let p = &mut h.state_mut().panel;
    assert!(p.progress() < 1.0);
    assert!(p.remaining_s().unwrap() > 0.0);
}

#[test]
fn a_line_the_controller_rejects_fails_the_stream_naming_that_line() {
    let (emu, session) = connect(ProbeWorld::default(), 50.0);
    // Line 3 has no feed rate: Grbl answers error:22, and the check says so first.
    let panel = StreamPanel::new("nofeed.nc", "G21 G90\nG0 Z5\nG1 X10\nG0 Z8\n", &machine());
    let mut h = stream_harness(Rig {
        emu,
        session,
        panel,
    });
    h.run();
    h.get_by_label_contains("Pre-flight: 1 error(s)");
    assert!(h
        .get_by_label("Start stream")
        .accesskit_node()
        .is_disabled());
    h.get_by_label("Stream anyway").click();
    h.run();
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the end of the stream", 20, |r| {
        r.panel.outcome().is_some()
    });
    match h.state().panel.outcome() {
        Some(StreamOutcome::Failed { line, error }) => {
            assert_eq!(*line, Some(3));
            assert!(error.contains("error:22"), "{error}");
        }
        other => panic!("{other:?}"),
    }
    h.get_by_label_contains("Outcome: failed at line 3: the controller answered error:22");
}

/// The window's wiring: the machine panel owns the connection and reads the session's
/// events once a frame; the stream panel beside it gets its handle and those events.
struct Workbench {
    machine: swarf::gui::machine::MachinePanel,
    stream: StreamPanel,
}

/// The machine panel connected to its simulated machine at `speed`, unlocked and idle,
/// with the stream panel for `SQUARE` beside it.
fn workbench(speed: f64) -> Harness<'static, Workbench> {
    let mut machine = swarf::gui::machine::MachinePanel::new();
    machine.simulation_speed = speed;
    let stream = StreamPanel::new("square.nc", SQUARE, machine.machine());
    let mut h = Harness::builder()
        .with_size(egui::vec2(1200.0, 1400.0))
        .build_ui_state(
            |ui, w: &mut Workbench| {
                ui.columns(2, |cols| {
                    w.machine.show(&mut cols[0]);
                    w.stream
                        .show(&mut cols[1], w.machine.handle(), w.machine.events());
                });
            },
            Workbench { machine, stream },
        );
    h.run();
    assert!(h
        .get_by_label("Start stream")
        .accesskit_node()
        .is_disabled());
    h.get_by_label("Connect").click();
    // (Stepped, not run: the machine panel shows a spinner while it connects.)
    h.step();
    wait_for(&mut h, "the connection", 10, |w| {
        w.machine.live().is_some_and(|l| l.state().is_some())
    });
    // The simulated machine comes up locked, as after power-up.
    if h.query_by_label("Unlock ($X)").is_some() {
        h.get_by_label("Unlock ($X)").click();
        h.run();
    }
    wait_for(&mut h, "the machine idle", 10, |w| {
        w.machine.live().and_then(|l| l.state()) == Some(MachineState::Idle)
    });
    h
}

#[test]
fn beside_the_machine_panel_the_stream_panel_streams_on_its_connection() {
    let mut h = workbench(50.0);
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the end of the stream", 30, |w| {
        w.stream.outcome().is_some()
    });
    assert_eq!(h.state().stream.outcome(), Some(&StreamOutcome::Finished));
    h.get_by_label("Progress 100 %");
}

#[test]
fn disconnecting_under_a_running_stream_fails_it_where_it_was() {
    let mut h = workbench(5.0);
    h.get_by_label("Start stream").click();
    h.run();
    wait_for(&mut h, "the machine running the program", 10, |w| {
        w.machine.live().and_then(|l| l.state()) == Some(MachineState::Run)
    });
    h.get_by_label("Disconnect").click();
    h.run();
    wait_for(&mut h, "the end of the stream", 10, |w| {
        w.stream.outcome().is_some()
    });
    match h.state().stream.outcome() {
        Some(StreamOutcome::Failed { line, .. }) => assert!(line.is_some_and(|l| l >= 2)),
        other => panic!("{other:?}"),
    }
    assert!(!h.state().stream.is_running());
}
