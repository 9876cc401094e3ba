//! The whole story in the window, driven headless by accessible labels: load the example
//! job, run its operations, see the posted program, connect to the simulated machine,
//! unlock, home, set work zero, jog, go to zero, stream the job through its tool-change
//! pauses, hold and resume, and see it finish.
#![cfg(feature = "gui")]

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use std::time::{Duration, Instant};
use swarf::control::protocol::MachineState;
use swarf::gui::stream_panel::StreamOutcome;
use swarf::gui::Workstation;

type Window<'a> = Harness<'a, Workstation>;

fn window() -> Window<'static> {
    let mut w = Workstation::new(None);
    w.machine.panel.simulation_speed = 100.0;
    let mut h = Harness::builder()
        .with_size(egui::vec2(1600.0, 2400.0))
        .build_ui_state(|ui, w: &mut Workstation| w.show(ui), w);
    h.run();
    h
}

/// Steps the window until `done` holds (at most `secs`), failing with what it waited for.
fn wait_for(h: &mut Window, secs: u64, what: &str, done: impl Fn(&Workstation) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        h.step();
        if done(h.state()) {
            h.step();
            return;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}; machine {:?}, log {:?}, machine messages {:?}",
            state(h.state()),
            h.state().ws.messages.last(),
            h.state().machine.panel.messages().last()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn state(w: &Workstation) -> Option<MachineState> {
    w.machine.panel.live().and_then(|l| l.state())
}

fn idle(w: &Workstation) -> bool {
    state(w) == Some(MachineState::Idle)
}

fn type_into(h: &mut Window, label: &str, text: &str) {
    h.get_by_label(label).focus();
    h.run();
    h.get_by_label(label).type_text(text);
    h.run();
}

fn example_job() -> String {
    format!("{}/examples/pocket_block.toml", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn a_whole_job_from_the_job_file_to_the_finished_stream_on_the_simulated_machine() {
    let mut h = window();

    // The job: load, run its operations; the new output is posted and shown at once.
    type_into(&mut h, "Job file", &example_job());
    h.get_by_label("Load").click();
    h.run();
    assert!(h.state().ws.job.is_some(), "{:?}", h.state().ws.messages);
    h.get_by_label("Run operations").click();
    wait_for(&mut h, 60, "the posted program", |w| {
        w.program.doc.as_ref().is_some_and(|d| d.move_count() > 100)
    });
    let doc = h.state().program.doc.as_ref().unwrap();
    assert!(h.state().program.from_job);
    assert_eq!(
        doc.text().matches("\nM0\n").count(),
        3,
        "the job changes tools"
    );
    let lines = doc.line_count();
    // The posted program keeps the job's operations apart (coloured by operation in 3D).
    let sections: Vec<&str> = doc
        .toolpath
        .sections
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    let operations: Vec<&str> = h
        .state()
        .ws
        .job
        .as_ref()
        .unwrap()
        .operations
        .iter()
        .map(|o| o.name.as_str())
        .collect();
    assert_eq!(sections, operations);
    // The G-code view lists the program by line; the 3D view was given its toolpath.
    assert!(h.query_by_label("line 1").is_some());
    h.state_mut().view.wait();
    assert_eq!(
        h.state()
            .view
            .path_geometry()
            .map(|p| p.move_count() as usize),
        Some(h.state().program.doc.as_ref().unwrap().move_count())
    );

    // The machine: connect to the simulated machine, which starts locked; unlock, home.
    h.get_by_label("Machine control").click();
    h.run();
    h.get_by_label("Connect").click();
    wait_for(&mut h, 10, "the connection", |w| state(w).is_some());
    assert_eq!(state(h.state()), Some(MachineState::Alarm));
    h.get_by_label("Unlock ($X)").click();
    wait_for(&mut h, 10, "Idle after unlock", idle);
    h.get_by_label("Home").click();
    wait_for(&mut h, 20, "homing", |w| {
        idle(w)
            && w.machine
                .panel
                .live()
                .and_then(|l| l.mpos())
                .is_some_and(|m| m.length() < 1e-3)
    });

    // Over the stock: a machine move by MDI, then work zero there.
    type_into(&mut h, "MDI", "G53 G0 X-200 Y-120 Z-12");
    h.key_press(egui::Key::Enter);
    wait_for(&mut h, 20, "the MDI move", |w| {
        idle(w)
            && w.machine
                .panel
                .live()
                .and_then(|l| l.mpos())
                .is_some_and(|m| (m - glam::DVec3::new(-200.0, -120.0, -12.0)).length() < 1e-3)
    });
    h.get_by_label("Zero all").click();
    wait_for(&mut h, 10, "work zero", |w| {
        w.machine.tool_position().is_some_and(|p| p.length() < 1e-3)
    });
    // A jog by the step moves work X by it; go to zero brings the tool back.
    let step = h.state().machine.panel.jog.step;
    h.get_by_label("X+").click();
    wait_for(&mut h, 10, "the jog", |w| {
        idle(w)
            && w.machine
                .tool_position()
                .is_some_and(|p| (p.x - step).abs() < 1e-3)
    });
    h.get_by_label("Go to zero").click();
    wait_for(&mut h, 10, "go to zero", |w| {
        idle(w)
            && w.machine
                .tool_position()
                .is_some_and(|p| p.x.abs() < 1e-3 && p.y.abs() < 1e-3)
    });

    // The stream of the program in view: checked, started, held and resumed, through its
    // tool changes (Grbl's post turns each M6 into a retract, a message and M0: the
    // controller pauses, and the operator resumes), to the end.
    wait_for(&mut h, 30, "the checked program", |w| {
        w.machine.stream.is_some()
    });
    h.get_by_label("Start stream").click();
    wait_for(&mut h, 10, "the stream to run", |w| {
        w.machine.is_streaming()
    });
    let mut held = false;
    let mut pauses = 0;
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        h.step();
        let w = h.state();
        let stream = w.machine.stream.as_ref().unwrap();
        if let Some(outcome) = stream.outcome() {
            assert_eq!(outcome, &StreamOutcome::Finished);
            break;
        }
        if state(w) == Some(MachineState::Hold(0)) {
            // An M0 of the program: the stream says so; the tool change is done, resume.
            wait_for(&mut h, 10, "the pause notice", |w| {
                w.machine.stream.as_ref().is_some_and(|s| s.is_paused())
            });
            assert!(h
                .query_by_label("Program paused (M0): do what the program asks, then Resume stream")
                .is_some());
            h.get_by_label("Resume stream").click();
            pauses += 1;
            wait_for(&mut h, 10, "the program to go on", |w| {
                state(w) != Some(MachineState::Hold(0))
            });
        } else if !held && stream.progress() > 0.3 && state(w) == Some(MachineState::Run) {
            h.get_by_label("Hold stream").click();
            wait_for(&mut h, 10, "the hold", |w| {
                state(w) == Some(MachineState::Hold(0))
            });
            let line = h.state().machine.current_line();
            let progress = h.state().machine.stream.as_ref().unwrap().progress();
            // While held nothing goes on: the line shown in the G-code view stays.
            std::thread::sleep(Duration::from_millis(200));
            h.run();
            assert_eq!(h.state().machine.current_line(), line);
            assert_eq!(
                h.state().machine.stream.as_ref().unwrap().progress(),
                progress
            );
            h.get_by_label("Resume stream").click();
            wait_for(&mut h, 10, "the resume", |w| {
                state(w) != Some(MachineState::Hold(0))
            });
            held = true;
        }
        assert!(Instant::now() < deadline, "the stream did not finish");
        std::thread::sleep(Duration::from_millis(10));
    }
    h.run();
    assert!(held, "the stream was held and resumed");
    assert_eq!(pauses, 3, "one pause at each of the three tool changes");
    let stream = h.state().machine.stream.as_ref().unwrap();
    assert_eq!(stream.progress(), 1.0);
    assert!(h.query_by_label("Progress 100 %").is_some());
    assert_eq!(h.state().program.doc.as_ref().unwrap().line_count(), lines);
}
