//! The job editor in the window, driven headless by its accessible labels: edit an
//! operation's step-over and see the program change after regeneration, disable, add and
//! remove operations, Save As and reload, and open files with the in-window dialog.
#![cfg(feature = "gui")]

use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use swarf::gui::Workstation;
use swarf::job::Job;
use swarf::progress::Progress;

/// A copy of the pocket block example in its own folder (saving must not touch examples/).
fn pocket_block(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-gui-editor-{}-{name}", std::process::id()));
    std::fs::create_dir_all(d.join("out")).unwrap();
    let ex = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    for f in ["pocket_block.toml", "pocket_block.stl", "tools.toml"] {
        std::fs::copy(ex.join(f), d.join(f)).unwrap();
    }
    d.join("pocket_block.toml")
}

fn harness(job: Option<PathBuf>) -> Harness<'static, Workstation> {
    Harness::builder()
        .with_size(egui::vec2(1400.0, 1000.0))
        .build_ui_state(|ui, w: &mut Workstation| w.show(ui), Workstation::new(job))
}

/// Steps the window until the background work and any pending regeneration are done.
fn settle(h: &mut Harness<'_, Workstation>, what: &str) {
    let start = Instant::now();
    loop {
        h.step();
        if !h.state().ws.regenerating() && h.state().ws.running.is_none() {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "{what} did not finish within 120 s: {:?}",
            h.state().ws.messages.last()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    h.run();
}

fn moves(h: &Harness<'_, Workstation>) -> usize {
    h.state()
        .ws
        .output
        .as_ref()
        .expect("a program")
        .toolpath
        .len()
}

fn section_names(h: &Harness<'_, Workstation>) -> Vec<String> {
    let out = h.state().ws.output.as_ref().expect("a program");
    out.toolpath
        .sections
        .iter()
        .map(|s| s.name.clone())
        .collect()
}

/// Loads the pocket block and runs it once.
fn loaded(name: &str) -> (Harness<'static, Workstation>, PathBuf) {
    let path = pocket_block(name);
    let mut h = harness(Some(path.clone()));
    h.run();
    h.get_by_label("Run operations").click_accesskit();
    h.run();
    settle(&mut h, "the first run");
    assert_eq!(h.state().ws.last_regenerated, [0, 1, 2, 3]);
    (h, path)
}

#[test]
fn editing_the_pocket_step_over_regenerates_that_operation_only() {
    let (mut h, _) = loaded("stepover");
    let before = moves(&h);
    h.get_by_label("2. pocket (pocket)").click_accesskit();
    h.run();
    // The pocket takes the tool's step-over (2.4 mm) until it is set here.
    h.get_by_label("set stepover").click_accesskit();
    h.run();
    h.get_by_label("stepover").set_value_accesskit(0.8);
    h.run();
    assert!(h.state().ws.unsaved);
    settle(&mut h, "the regeneration");
    let spec = h.state().ws.spec.as_ref().unwrap();
    assert_eq!(spec.operation[1].params["stepover"].as_float(), Some(0.8));
    assert_eq!(h.state().ws.last_regenerated, [1], "only the pocket ran");
    let after = moves(&h);
    assert!(
        after > before,
        "a finer step-over makes more moves: {before} → {after}"
    );
    // The window's program is what a whole run of the edited job gives.
    let job = h.state().ws.job.as_ref().unwrap();
    assert_eq!(
        job.run(&Progress::none()).unwrap().toolpath,
        h.state().ws.output.as_ref().unwrap().toolpath
    );
}

#[test]
fn disabling_adding_and_removing_operations() {
    let (mut h, _) = loaded("operations");
    let before = moves(&h);
    h.get_by_label("3. through hole (drill)").click_accesskit();
    h.run();
    h.get_by_label("Enabled").click_accesskit();
    h.run();
    settle(&mut h, "disabling the drill");
    assert!(!section_names(&h).contains(&"through hole".to_string()));
    assert!(moves(&h) < before);
    assert!(
        h.state().ws.last_regenerated.is_empty(),
        "nothing to recompute"
    );
    let reports = &h.state().ws.output.as_ref().unwrap().reports;
    assert!(reports[2].warnings[0].contains("disabled"));
    // Enable it again: its moves come back from the cache.
    h.get_by_label("Enabled").click_accesskit();
    h.run();
    settle(&mut h, "enabling the drill");
    assert_eq!(moves(&h), before);

    // Add a pocket (the default kind) and give it a region and a depth.
    h.get_by_label("Add operation").click_accesskit();
    h.run();
    assert_eq!(h.state().ws.spec.as_ref().unwrap().operation.len(), 5);
    h.get_by_label("set depth").click_accesskit();
    h.run();
    h.get_by_label("depth").set_value_accesskit(2.0);
    h.run();
    h.get_by_label("region").focus();
    h.run();
    h.get_by_label("region")
        .type_text("{ rectangle = [10.0, 10.0, 30.0, 20.0] }");
    h.key_press(egui::Key::Enter);
    h.run();
    settle(&mut h, "the new pocket");
    assert_eq!(
        section_names(&h).last().unwrap(),
        "pocket 5",
        "{:?}",
        h.state().ws.messages
    );
    assert_eq!(h.state().ws.last_regenerated, [4]);
    let with_new = moves(&h);
    assert!(with_new > before);
    // Move it up, then remove it.
    h.get_by_label("Move up").click_accesskit();
    h.run();
    settle(&mut h, "moving the pocket");
    assert_eq!(section_names(&h)[3], "pocket 4");
    assert!(h.state().ws.last_regenerated.is_empty());
    h.get_by_label("Remove operation").click_accesskit();
    h.run();
    settle(&mut h, "removing the pocket");
    assert_eq!(h.state().ws.spec.as_ref().unwrap().operation.len(), 4);
    assert_eq!(moves(&h), before);
}

#[test]
fn save_as_in_the_dialog_then_reload_gives_the_same_toolpath() {
    let (mut h, path) = loaded("save-as");
    let before = h.state().ws.output.as_ref().unwrap().toolpath.clone();
    h.get_by_label("Save as…").click_accesskit();
    h.run();
    assert!(h.state().editor.dialog.is_some());
    // The path field starts at the job's folder: type the rest and press Enter.
    h.get_by_label("Path").focus();
    h.run();
    h.get_by_label("Path").type_text("out/saved");
    h.key_press(egui::Key::Enter);
    h.run();
    assert!(
        h.state().editor.dialog.is_none(),
        "{:?}",
        h.state().ws.messages
    );
    let saved = path
        .parent()
        .unwrap()
        .canonicalize()
        .unwrap()
        .join("out/saved.toml");
    assert!(saved.is_file(), "{:?}", h.state().ws.messages);
    assert_eq!(h.state().ws.spec_path, saved);
    let again = Job::load(&saved).unwrap().run(&Progress::none()).unwrap();
    assert_eq!(again.toolpath.sections, before.sections);
    // Save writes to the new file.
    assert!(!h.get_by_label("Save").accesskit_node().is_disabled());
}

#[test]
fn the_dialog_opens_a_job_by_arrows_and_enter() {
    let path = pocket_block("arrows");
    let mut h = harness(None);
    h.run();
    h.get_by_label("Open job…").click_accesskit();
    h.run();
    let dlg = h
        .state_mut()
        .editor
        .dialog
        .as_mut()
        .expect("the dialog is open");
    dlg.enter_dir(path.parent().unwrap()).unwrap();
    // The folder holds out/ and pocket_block.toml (the model and tool library are
    // TOML/STL: tools.toml is listed too, after pocket_block.toml).
    let names: Vec<String> = dlg.entries.iter().map(|e| e.name.clone()).collect();
    assert_eq!(names, ["out", "pocket_block.toml", "tools.toml"]);
    h.run();
    h.key_press(egui::Key::ArrowDown);
    h.run();
    h.key_press(egui::Key::ArrowDown);
    h.run();
    h.key_press(egui::Key::Enter);
    h.run();
    assert!(h.state().editor.dialog.is_none());
    let ws = &h.state().ws;
    assert_eq!(
        ws.job.as_ref().map(|j| j.name.as_str()),
        Some("pocket block")
    );
    assert_eq!(ws.spec.as_ref().unwrap().operation.len(), 4);
    // Backspace goes up a folder, Escape closes the dialog.
    h.get_by_label("Open job…").click_accesskit();
    h.run();
    let start = h.state().editor.dialog.as_ref().unwrap().dir.clone();
    h.key_press(egui::Key::Backspace);
    h.run();
    assert_eq!(
        h.state().editor.dialog.as_ref().unwrap().dir,
        start.parent().unwrap()
    );
    h.key_press(egui::Key::Escape);
    h.run();
    assert!(h.state().editor.dialog.is_none());
}

#[test]
fn the_dialog_opens_a_job_by_typing_its_path() {
    let path = pocket_block("typing");
    let mut h = harness(None);
    h.run();
    h.get_by_label("Open job…").click_accesskit();
    h.run();
    h.state_mut()
        .editor
        .dialog
        .as_mut()
        .unwrap()
        .path_text
        .clear();
    h.get_by_label("Path").focus();
    h.run();
    h.get_by_label("Path")
        .type_text(&path.display().to_string());
    h.key_press(egui::Key::Enter);
    h.run();
    assert!(h.state().editor.dialog.is_none());
    assert_eq!(h.state().ws.spec_path, path);
    assert!(h.state().ws.job.is_some(), "{:?}", h.state().ws.messages);
}

#[test]
fn tool_and_height_edits_regenerate_the_operations_they_affect() {
    let (mut h, _) = loaded("tools-heights");
    h.get_by_label("Tool library").click_accesskit();
    h.run();
    // The example's tools are in a library file: copy them into the job to edit them.
    h.get_by_label("Copy library tools into the job")
        .click_accesskit();
    h.run();
    settle(&mut h, "copying the tools");
    let spec = h.state().ws.spec.as_ref().unwrap();
    assert_eq!((spec.tools.as_deref(), spec.tool.len()), (None, 2));
    assert!(h.state().ws.last_regenerated.is_empty(), "the same tools");
    h.get_by_label("T2 10 mm HSS twist drill").click_accesskit();
    h.run();
    h.get_by_label("tool feed").set_value_accesskit(120.0);
    h.run();
    settle(&mut h, "the drill's feed");
    // Only the drilling uses tool 2.
    assert_eq!(h.state().ws.last_regenerated, [2]);
    h.get_by_label("Heights and tolerances").click_accesskit();
    h.run();
    h.get_by_label("clearance").set_value_accesskit(15.0);
    h.run();
    settle(&mut h, "the clearance height");
    assert_eq!(h.state().ws.last_regenerated, [0, 1, 2, 3]);
    let tp = &h.state().ws.output.as_ref().unwrap().toolpath;
    let top = tp
        .sections
        .iter()
        .flat_map(|s| &s.moves)
        .filter_map(|m| match m {
            swarf::toolpath::Move::Rapid { to } => Some(to.z),
            _ => None,
        })
        .fold(f64::MIN, f64::max);
    assert_eq!(
        top, 15.0,
        "rapids go up to the new clearance above the stock top"
    );
}
