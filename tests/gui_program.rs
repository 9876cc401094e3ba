//! The program pane driven headless by its accessible labels: the G-code view selects and
//! reports lines, an opened `.nc` file is checked and simulated from the form, playback
//! scrubs, and a report warning selects its move (line, playback and all).
#![cfg(feature = "gui")]

use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;
use std::time::{Duration, Instant};
use swarf::gui::gcode_view::GcodeView;
use swarf::gui::playback::{MarkerKind, Playback, SimSetup};
use swarf::gui::program::{ProgramDoc, Reading};
use swarf::gui::program_pane::ProgramPane;

/// Three passes across a 40 × 30 block, each 1 mm deeper, then a rapid back through
/// uncut material (line 16).
const PASSES: &str = "G21 G90\nG0 X-5 Y10 Z5\nG1 Z-1 F300\nG1 X45 F900\nG0 Z5\n\
    G0 X-5 Y15\nG1 Z-2 F300\nG1 X45 F900\nG0 Z5\nG0 X-5 Y20\nG1 Z-3 F300\nG1 X45 F900\n\
    G0 Z5\nG0 Y25\nG0 Z-1\nG0 X-5\nG0 Z5\nM30\n";
const STOCK: &str = "0,0,-10,40,30,0";

fn passes() -> ProgramDoc {
    ProgramDoc::from_text("passes", PASSES.into(), &Reading::generic()).unwrap()
}

/// A view and the last line it reported.
struct ViewState {
    doc: ProgramDoc,
    view: GcodeView,
    reported: Option<usize>,
}

#[test]
fn the_view_selects_a_clicked_line_and_reports_it_and_the_arrows_move_it() {
    let state = ViewState {
        doc: passes(),
        view: GcodeView::default(),
        reported: None,
    };
    let mut harness = Harness::new_ui_state(
        |ui, s: &mut ViewState| {
            if let Some(l) = s.view.show(ui, &s.doc, Some(2)) {
                s.reported = Some(l);
            }
        },
        state,
    );
    harness.run();
    assert!(harness.state().view.selected().is_none());
    harness.get_by_label("line 7").click();
    harness.run();
    assert_eq!(harness.state().reported, Some(7));
    assert_eq!(harness.state().view.selected(), Some(7));
    assert_eq!(
        harness.get_by_label("line 7").accesskit_node().toggled(),
        Some(egui::accesskit::Toggled::True)
    );
    harness.key_press(egui::Key::ArrowDown);
    harness.run();
    assert_eq!(harness.state().reported, Some(8));
    harness.key_press(egui::Key::ArrowUp);
    harness.key_press(egui::Key::ArrowUp);
    harness.run();
    assert_eq!(harness.state().view.selected(), Some(6));
    // Up stops at the first line.
    for _ in 0..10 {
        harness.key_press(egui::Key::ArrowUp);
    }
    harness.run();
    assert_eq!(harness.state().view.selected(), Some(1));
}

#[test]
fn a_big_program_lays_out_only_the_rows_in_view_and_scrolls_to_a_line() {
    let mut text = String::from("G21 G90\nG0 X0 Y0 Z1\n");
    for i in 0..200_000 {
        text.push_str(&format!("G1 X{}.5 Y{} F1000\n", i % 50, i % 7));
    }
    let doc = ProgramDoc::from_text("big", text, &Reading::generic()).unwrap();
    assert_eq!(doc.line_count(), 200_002);
    let mut view = GcodeView::default();
    view.select(150_000);
    let state = (doc, view);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(600.0, 400.0))
        .build_ui_state(
            |ui, (doc, view): &mut (ProgramDoc, GcodeView)| {
                view.show(ui, doc, None);
            },
            state,
        );
    let t0 = Instant::now();
    harness.run();
    let frame = t0.elapsed();
    // The selected line was scrolled into view; the first lines are not laid out at all.
    assert!(harness.query_by_label("line 150000").is_some());
    assert!(harness.query_by_label("line 1").is_none());
    assert!(harness.query_by_label("line 100000").is_none());
    assert!(frame < Duration::from_secs(5), "{frame:?}");
}

/// Types `text` into the (empty) field labelled `label`.
fn type_into(harness: &mut Harness<'_, ProgramPane>, label: &str, text: &str) {
    harness.get_by_label(label).focus();
    harness.run();
    harness.get_by_label(label).type_text(text);
    harness.run();
}

/// Steps the harness until the pane's simulation has finished.
fn wait_for_simulation(harness: &mut Harness<'_, ProgramPane>) {
    let t0 = Instant::now();
    while !harness
        .state()
        .playback
        .as_ref()
        .is_some_and(|p| p.is_ready() || p.error().is_some())
    {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the simulation did not finish in 60 s"
        );
        harness.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    harness.run();
    let p = harness.state().playback.as_ref().unwrap();
    assert!(p.error().is_none(), "{:?}", p.error());
}

#[test]
fn an_opened_nc_file_is_checked_simulated_and_played_back() {
    let dir = std::env::temp_dir().join(format!("swarf-gui-program-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("passes.nc");
    std::fs::write(&path, PASSES).unwrap();
    let mut pane = ProgramPane::default();
    pane.form.stock = String::new();
    pane.form.tool = String::new();
    pane.form.resolution = 0.5;
    // The playback panel lays its grids out over a few frames once a result arrives.
    let mut harness = Harness::builder()
        .with_size(egui::vec2(900.0, 900.0))
        .with_max_steps(16)
        .build_ui_state(|ui, p: &mut ProgramPane| p.show(ui, None), pane);
    harness.run();
    type_into(&mut harness, "Program file", &path.display().to_string());
    type_into(&mut harness, "Program machine", "grbl-3018");
    harness.get_by_label("Open program").click();
    harness.step();
    // The file is read and checked on a worker.
    let t0 = Instant::now();
    while harness.state().is_opening() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the file was not read"
        );
        harness.step();
        std::thread::sleep(Duration::from_millis(5));
    }
    harness.run();
    {
        let doc = harness.state().doc.as_ref().expect("opened");
        assert_eq!(doc.name, "passes.nc");
        assert_eq!(doc.line_count(), 18);
        assert!(doc.lint.is_some(), "checked against the machine");
    }
    type_into(&mut harness, "Program stock", STOCK);
    type_into(&mut harness, "Program tool", "flat:4");
    harness.get_by_label("Simulate program").click();
    // The simulation runs on a worker and the pane repaints until it is done: step, then
    // wait (`run` would fail on a loaded machine, where it outlasts run's step limit).
    harness.step();
    wait_for_simulation(&mut harness);
    let (end_removed, moves) = {
        let p = harness.state().playback.as_ref().unwrap();
        let r = p.report().unwrap();
        // Grbl 3018's planner gives a cycle time; the stock lost three slots' worth.
        assert!(r.time_s.is_some());
        assert!(r.removed_volume_mm3 > 3.0 * 40.0 * 4.0 * 1.5);
        assert_eq!(p.removed_volume(), r.removed_volume_mm3);
        assert_eq!(p.position(), p.move_count());
        (r.removed_volume_mm3, p.move_count())
    };
    // The report shows the summary and the crash at its line.
    assert!(harness
        .query_by_label_contains("line 16: rapid into material")
        .is_some());
    // Scrub to the start: nothing removed; Play runs it to the end again.
    harness.state_mut().playback.as_mut().unwrap().speed = 10_000.0;
    harness
        .state_mut()
        .playback
        .as_mut()
        .unwrap()
        .set_position(0)
        .unwrap();
    harness.run();
    assert_eq!(
        harness.state().playback.as_ref().unwrap().removed_volume(),
        0.0
    );
    harness.get_by_label("Play").click();
    let t0 = Instant::now();
    while harness.state().playback.as_ref().unwrap().position() < moves {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "play did not reach the end"
        );
        harness.step();
    }
    harness.run();
    let p = harness.state().playback.as_ref().unwrap();
    assert!(!p.is_playing());
    assert!((p.removed_volume() - end_removed).abs() < 1e-9);
}

#[test]
fn a_warning_that_names_a_move_selects_it_in_the_view_and_the_playback() {
    let doc = passes();
    let setup = SimSetup::new(
        swarf::geom::Stock::parse(STOCK).unwrap(),
        swarf::sim::SimTools::one(swarf::tool::Cutter::flat(4.0)),
        0.5,
    );
    let playback = Playback::run_now(&doc, setup).unwrap();
    let crash = playback
        .markers()
        .iter()
        .find(|m| m.kind == MarkerKind::RapidCollision)
        .expect("the rapid at Z-1 is a collision");
    let crash_move = crash.at.expect("names its move");
    let mut pane = ProgramPane::default();
    pane.set_doc(doc, None);
    pane.set_playback(playback);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(900.0, 900.0))
        .build_ui_state(|ui, p: &mut ProgramPane| p.show(ui, None), pane);
    harness.run();
    let item = harness
        .state()
        .items()
        .iter()
        .find(|i| i.at == Some(crash_move))
        .map(|i| i.text.clone())
        .expect("the crash is in the report");
    assert!(item.starts_with("line 16: rapid into material"), "{item}");
    harness.get_by_label(&item).click();
    harness.run();
    let pane = harness.state();
    assert_eq!(pane.selected_move(), Some(crash_move));
    assert_eq!(pane.view.selected(), Some(16));
    let doc = pane.doc.as_ref().unwrap();
    let p = pane.playback.as_ref().unwrap();
    assert_eq!(p.position(), doc.global_index(crash_move).unwrap() + 1);
    // And the other way: a click on a G1 line selects its move and plays to it.
    harness.get_by_label("line 8").click();
    harness.run();
    let pane = harness.state();
    let doc = pane.doc.as_ref().unwrap();
    let m = doc.move_of_line(8).unwrap();
    assert_eq!(pane.selected_move(), Some(m));
    assert_eq!(
        pane.playback.as_ref().unwrap().position(),
        doc.global_index(m).unwrap() + 1
    );
}

/// A job with a box model and one facing operation, written to a temporary folder.
fn facing_job() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-gui-program-job-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let m = swarf::geom::mesh::box_mesh(
        swarf::geom::DVec3::ZERO,
        swarf::geom::DVec3::new(30.0, 20.0, 10.0),
    );
    let mut bytes = Vec::new();
    swarf::geom::stl::write_binary(&m, &mut bytes).unwrap();
    std::fs::write(d.join("block.stl"), bytes).unwrap();
    let job = "model = \"block.stl\"\nmachine = \"grbl-3018\"\n[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = 6\n\
               [stock]\nmargin = [2, 2, 1]\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 1.0\n";
    std::fs::write(d.join("job.toml"), job).unwrap();
    d.join("job.toml")
}

#[test]
fn the_posted_job_is_read_back_in_its_dialect_and_simulated_on_the_jobs_stock() {
    use swarf::gui::Workstation;
    let mut w = Workstation::new(Some(facing_job()));
    w.ws.start_run();
    w.ws.wait();
    assert!(w.ws.output.is_some(), "{:?}", w.ws.messages);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .build_ui_state(|ui, w: &mut Workstation| w.show(ui), w);
    harness.run();
    harness.get_by_label("Post G-code").click();
    harness.run();
    {
        let w = harness.state();
        let doc = w.program.doc.as_ref().expect("the posted program is shown");
        let posted = w.ws.gcode.as_ref().unwrap();
        assert_eq!(doc.text(), posted.text);
        assert_eq!(doc.reading.dialect, swarf::gcode::Dialect::Grbl);
        assert_eq!(doc.error_count(), 0, "{:?}", doc.findings);
        // Every feed line (G1 written, or modal: only coordinates) maps to its move and
        // back; comment lines map to none.
        let mut feeds = 0;
        for line in 1..=doc.line_count() {
            let text = doc.line(line).unwrap();
            if text.starts_with("G1") || text.starts_with(['X', 'Y', 'Z']) {
                let m = doc.move_of_line(line).expect("a G1 line moves");
                assert_eq!(doc.line_of_move(m), Some(line));
                feeds += 1;
            } else if text.starts_with('(') {
                assert_eq!(doc.move_of_line(line), None, "{text}");
            }
        }
        assert!(feeds > 5, "{feeds}");
    }
    // Simulated on the job's own stock (no stock field is asked for).
    assert!(harness.query_by_label("Program stock").is_none());
    harness.get_by_label("Simulate program").click();
    let t0 = Instant::now();
    while !harness
        .state()
        .program
        .playback
        .as_ref()
        .is_some_and(|p| p.is_ready() || p.error().is_some())
    {
        assert!(t0.elapsed() < Duration::from_secs(60), "no simulation");
        harness.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    harness.run();
    let p = harness.state().program.playback.as_ref().unwrap();
    let r = p.report().expect("simulated");
    // Facing 1 mm off a 34 × 24 stock removes about 816 mm³, and gouges were checked
    // against the job's model.
    assert!(
        (r.removed_volume_mm3 - 816.0).abs() < 0.1 * 816.0,
        "{}",
        r.removed_volume_mm3
    );
    assert!(r.gouges.checked && r.time_s.is_some());
    assert!(harness.query_by_label("Play").is_some());
}

#[test]
fn a_missing_file_or_machine_is_a_message_not_a_failure() {
    use swarf::gcode::Severity;
    let mut pane = ProgramPane::default();
    pane.form.path = "/no/such/program.nc".into();
    pane.open_file();
    pane.wait();
    assert!(pane.doc.is_none());
    assert!(
        matches!(&pane.message, Some((Severity::Error, m)) if m.contains("/no/such/program.nc"))
    );
    pane.form.machine = "no-such-machine".into();
    pane.open_file();
    assert!(!pane.is_opening());
    assert!(matches!(&pane.message, Some((Severity::Error, m)) if m.contains("no-such-machine")));
}
