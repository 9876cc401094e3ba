//! The machine panel driven headless by its accessible labels, against the simulated
//! machine started in-process (the emulator at 50 × real time).
#![cfg(feature = "gui")]

use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;
use glam::DVec3;
use std::time::{Duration, Instant};
use swarf::control::protocol::MachineState;
use swarf::control::SessionEvent;
use swarf::gui::machine::{MachinePanel, Speaker};

type Panel<'a> = Harness<'a, MachinePanel>;

/// A panel connected to the simulated 3018 router (locked in alarm, as after power-up),
/// moving `speed` times faster than real time.
fn connected_at(speed: f64) -> Panel<'static> {
    let mut panel = MachinePanel::new();
    panel.simulation_speed = speed;
    let mut h = Harness::builder()
        .with_size(egui::vec2(560.0, 1400.0))
        .build_ui_state(|ui, p: &mut MachinePanel| p.show(ui), panel);
    h.run();
    h.get_by_label("Connect").click();
    wait_for(&mut h, "the connection", |p| {
        p.live()
            .is_some_and(|l| l.state().is_some() && l.mpos().is_some())
    });
    h
}

fn connected() -> Panel<'static> {
    connected_at(50.0)
}

/// The value a DRO reading shows (`dro(h, "Work X")`).
fn dro(h: &Panel, name: &str) -> String {
    h.get_by(|n| n.label().as_deref() == Some(name))
        .accesskit_node()
        .value()
        .unwrap_or_default()
}

/// Steps the window until `done` holds (at most 10 s), failing with what it waited for.
fn wait_for(h: &mut Panel, what: &str, done: impl Fn(&MachinePanel) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        h.step();
        if done(h.state()) {
            // One more frame so the panel draws what it now knows.
            h.step();
            return;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}; state {:?}, messages {:?}",
            h.state().live().and_then(|l| l.state()),
            h.state().messages()
        );
        std::thread::sleep(Duration::from_millis(15));
    }
}

fn state(p: &MachinePanel) -> Option<MachineState> {
    p.live().and_then(|l| l.state())
}

fn work(p: &MachinePanel) -> DVec3 {
    p.tool_position().expect("work position known")
}

fn near(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-3
}

fn last_message(p: &MachinePanel) -> String {
    p.messages()
        .last()
        .map(|(_, text)| text.clone())
        .unwrap_or_default()
}

fn jogs_sent(p: &MachinePanel) -> usize {
    p.console
        .lines()
        .filter(|(who, l)| *who == Speaker::Sent && l.starts_with("$J="))
        .count()
}

#[test]
fn connect_unlock_refuse_a_jog_past_the_travel_jog_zero_and_home() {
    let mut h = connected();
    // Homing is enabled, so the machine starts locked; the banner offers the way out.
    assert_eq!(state(h.state()), Some(MachineState::Alarm));
    assert!(h.query_by_label("Alarm").is_some(), "the state is shown");
    h.get_by_label("Unlock ($X)").click();
    wait_for(&mut h, "Idle after unlock", |p| {
        state(p) == Some(MachineState::Idle)
    });
    assert!(h.query_by_label("Idle").is_some());
    assert!(
        h.query_by_label("Unlock ($X)").is_none(),
        "the banner is gone"
    );

    // At the home corner X is at the end of its travel: X+ is refused, nothing is sent.
    let (lo, hi) = h.state().machine().envelope();
    let start = work(h.state());
    h.get_by_label("X+").click();
    h.run();
    let said = last_message(h.state());
    assert!(said.contains("outside the travel"), "{said}");
    assert!(h.query_by_label_contains("outside the travel").is_some());
    assert_eq!(jogs_sent(h.state()), 0);
    assert!(h.state().emulator().unwrap().log().is_empty());

    // A 10 mm step toward X−.
    h.get_by_label("10 mm").click();
    h.run();
    h.get_by_label("X-").click();
    wait_for(&mut h, "the jog", |p| {
        near(work(p).x, start.x - 10.0) && state(p) == Some(MachineState::Idle)
    });
    assert_eq!(jogs_sent(h.state()), 1);
    assert_eq!(dro(&h, "Work X"), format!("{:.3}", start.x - 10.0));
    assert_eq!(work(h.state()).y, start.y, "only X moved");

    // Zero X where the tool is.
    h.get_by_label("Zero X").click();
    wait_for(&mut h, "work X zeroed", |p| near(work(p).x, 0.0));
    assert_eq!(dro(&h, "Work X"), "0.000");

    // Homing brings the machine back to its home corner (the top of every axis here).
    h.get_by_label("Home").click();
    wait_for(&mut h, "homing", |p| {
        let l = p.live().unwrap();
        state(p) == Some(MachineState::Idle) && l.mpos() == Some(hi)
    });
    assert_eq!(dro(&h, "Machine X"), format!("{:.3}", hi.x));
    assert!(lo.x < hi.x);
}

#[test]
fn mdi_keys_overrides_and_unlocking_after_a_limit_alarm() {
    let mut h = connected();
    h.get_by_label("Unlock").click();
    wait_for(&mut h, "Idle", |p| state(p) == Some(MachineState::Idle));

    // An MDI line, sent with Enter; its answer is in the console.
    h.get_by_label("MDI").focus();
    h.run();
    h.get_by_label("MDI").type_text("G0 X5");
    h.run();
    h.key_press(egui::Key::Enter);
    wait_for(&mut h, "G0 X5", |p| {
        near(work(p).x, 5.0) && state(p) == Some(MachineState::Idle)
    });
    assert_eq!(dro(&h, "Work X"), "5.000");
    let console: Vec<_> = h.state().console.lines().cloned().collect();
    assert!(
        console.contains(&(Speaker::Sent, "G0 X5".into())),
        "{console:?}"
    );

    // The field keeps the focus: the arrows walk the history and do not jog.
    h.key_press(egui::Key::ArrowUp);
    h.run();
    assert_eq!(h.state().console.line, "G0 X5");
    h.key_press(egui::Key::ArrowLeft);
    h.run();
    assert_eq!(jogs_sent(h.state()), 0);
    // Without the focus (Escape leaves the field) an arrow jogs by the step.
    h.key_press(egui::Key::Escape);
    h.run();
    h.key_press(egui::Key::ArrowLeft);
    wait_for(&mut h, "a key jog", |p| near(work(p).x, 4.0));
    assert_eq!(jogs_sent(h.state()), 1);

    // An override button changes the controller's override, shown from the live state.
    h.get_by_label("Feed +10 %").click();
    wait_for(&mut h, "the feed override", |p| {
        p.live().unwrap().overrides().feed == 110
    });
    assert!(h.query_by_label("Feed override 110 %").is_some());
    h.get_by_label("Rapid 25 %").click();
    wait_for(&mut h, "the rapid override", |p| {
        p.live().unwrap().overrides().rapid == 25
    });

    // A rapid past the travel trips the soft limit: the alarm is explained and unlocked.
    h.state_mut().console.line = "G53 G0 X10".into();
    h.get_by_label("Send").click();
    wait_for(&mut h, "the soft-limit alarm", |p| {
        p.live().is_some_and(|l| l.alarm == Some(2))
    });
    assert!(
        h.query_all_by_label_contains("ALARM:2: G-code motion target exceeds machine travel")
            .count()
            > 0,
        "the alarm is named with Grbl's text"
    );
    assert!(h
        .query_all_by_label_contains("check the program's work zero")
        .next()
        .is_some());
    h.get_by_label("Unlock ($X)").click();
    wait_for(&mut h, "Idle after the alarm", |p| {
        state(p) == Some(MachineState::Idle)
    });
}

#[test]
fn a_held_jog_button_jogs_until_released() {
    // Slow enough that the jog is seen under way before it reaches the end of the travel.
    let mut h = connected_at(5.0);
    h.get_by_label("Unlock").click();
    wait_for(&mut h, "Idle", |p| state(p) == Some(MachineState::Idle));
    let start = work(h.state());
    let at = h.get_by_label("Y-").rect().center();
    h.hover_at(at);
    h.drag_at(at);
    wait_for(&mut h, "the continuous jog", |p| {
        state(p) == Some(MachineState::Jog) && work(p).y < start.y - 1.0
    });
    assert!(
        !h.get_by_label("Y-").accesskit_node().is_disabled(),
        "the pad stays usable while jogging"
    );
    h.drop_at(at);
    wait_for(&mut h, "the jog cancel", |p| {
        state(p) == Some(MachineState::Idle)
    });
    let stopped = work(h.state()).y;
    let (lo, _) = h.state().machine().envelope();
    let wco_y = h.state().live().unwrap().wco().y;
    assert!(
        stopped + wco_y > lo.y + 1.0,
        "cancelled before the end of the travel"
    );
    std::thread::sleep(Duration::from_millis(100));
    h.step();
    assert_eq!(work(h.state()).y, stopped, "nothing moves after the cancel");
}

#[test]
fn settings_are_listed_with_their_meaning_and_checked_before_writing() {
    let mut h = connected();
    wait_for(&mut h, "the settings", |p| {
        p.live().is_some_and(|l| l.settings.contains_key(&110))
    });
    h.get_by_label("Settings").click();
    h.run();
    assert!(h.query_by_label("X-axis maximum rate").is_some());
    let field = h.get_by_label("$110");
    field.focus();
    h.run();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("$110").type_text("-5");
    h.run();
    h.get_by_label("Write changes").click();
    h.run();
    let said = last_message(h.state());
    assert!(said.contains("cannot be negative"), "{said}");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("$110").focus();
    h.run();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("$110").type_text("800");
    h.run();
    h.get_by_label("Write changes").click();
    wait_for(&mut h, "the setting written", |p| {
        p.live().unwrap().setting(110) == Some(800.0)
    });
}

#[test]
fn hold_resume_and_stop_a_move() {
    let mut h = connected_at(5.0);
    h.get_by_label("Unlock").click();
    wait_for(&mut h, "Idle", |p| state(p) == Some(MachineState::Idle));
    let mx = |p: &MachinePanel| p.live().unwrap().mpos().unwrap().x;
    h.state_mut().console.line = "G53 G1 X-100 F600".into();
    h.get_by_label("Send").click();
    wait_for(&mut h, "the move", |p| state(p) == Some(MachineState::Run));
    h.get_by_label("Hold").click();
    wait_for(&mut h, "the hold", |p| {
        state(p) == Some(MachineState::Hold(0))
    });
    let held_at = mx(h.state());
    assert!(held_at > -100.0, "held before the end: {held_at}");
    h.get_by_label("Resume").click();
    wait_for(&mut h, "running again", |p| {
        state(p) == Some(MachineState::Run) && mx(p) < held_at
    });
    // Stop: hold, and reset once at rest, so the position is kept (no ALARM:3).
    h.get_by_label("Stop").click();
    wait_for(&mut h, "the reset after the hold", |p| {
        p.events().iter().any(|e| matches!(e, SessionEvent::Reset))
    });
    wait_for(&mut h, "Idle after the stop", |p| {
        state(p) == Some(MachineState::Idle)
    });
    let stopped = mx(h.state());
    assert!(stopped > -100.0, "stopped before the end: {stopped}");
    assert_eq!(h.state().live().unwrap().alarm, None);
    std::thread::sleep(Duration::from_millis(300));
    h.step();
    assert_eq!(mx(h.state()), stopped, "nothing moves after the stop");
}

#[test]
fn a_lost_link_disconnects_the_panel_and_says_why() {
    let mut h = connected();
    // The controller drops the link after answering one more line.
    h.state().emulator().unwrap().with(|g| {
        let n = g.answered();
        g.set_faults(swarf::emulator::FaultPlan {
            disconnect_after: Some(n + 1),
            ..Default::default()
        })
    });
    h.state_mut().console.line = "$G".into();
    h.get_by_label("Send").click();
    wait_for(&mut h, "the disconnection", |p| !p.connected());
    assert!(last_message(h.state()).contains("disconnected"));
    assert!(
        h.state()
            .messages()
            .iter()
            .any(|(_, m)| m.contains("the machine session ended")),
        "{:?}",
        h.state().messages()
    );
    assert!(
        h.query_by_label("Connect").is_some(),
        "ready to connect again"
    );
    assert!(h.state().handle().is_none() && h.state().live().is_none());
}

#[test]
fn queued_steps_are_checked_from_where_the_one_before_ends() {
    // In real time a 100 mm step takes 10 s: the clicks queue up behind the first.
    let mut h = connected_at(1.0);
    h.get_by_label("Unlock").click();
    wait_for(&mut h, "Idle", |p| state(p) == Some(MachineState::Idle));
    h.get_by_label("100 mm").click();
    h.run();
    // X travel is 300 mm from the home corner: three steps fit, the fourth does not, even
    // though the tool has hardly moved yet.
    for _ in 0..4 {
        h.get_by_label("X-").click();
        h.run();
    }
    let refused: Vec<_> = h
        .state()
        .messages()
        .iter()
        .filter(|(_, m)| m.contains("outside the travel"))
        .collect();
    assert_eq!(refused.len(), 1, "{:?}", h.state().messages());
    assert!(refused[0].1.contains("X-400.000"), "{}", refused[0].1);
    let m = h.state().live().unwrap().mpos().unwrap();
    assert!(m.x > -100.0, "still on the first step: {m}");
    // The first step is under way; the next two wait their turn in the session.
    wait_for(&mut h, "the first step sent", |p| jogs_sent(p) == 1);
    h.get_by_label("Reset").click();
    h.run();
}
