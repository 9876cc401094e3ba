//! A file dialog drawn inside the window, with no system dependencies: a path field, the
//! folder's listing filtered by extension, arrow keys to move, Enter to open, Backspace to
//! go up a folder.
//!
//! The listing and its keyboard logic are plain data ([`FileDialog`]); [`FileDialog::ui`]
//! draws it.

use std::path::{Path, PathBuf};

/// What the dialog is for; the caller acts on the chosen path accordingly.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    OpenJob,
    OpenModel,
    OpenGcode,
    SaveJobAs,
}

impl Purpose {
    /// The dialog's title.
    pub fn title(self) -> &'static str {
        match self {
            Purpose::OpenJob => "Open job",
            Purpose::OpenModel => "Open model",
            Purpose::OpenGcode => "Open G-code",
            Purpose::SaveJobAs => "Save job as",
        }
    }

    /// The extensions listed (lower case, without the dot).
    pub fn extensions(self) -> &'static [&'static str] {
        match self {
            Purpose::OpenJob | Purpose::SaveJobAs => &["toml"],
            Purpose::OpenModel => &["stl", "obj"],
            Purpose::OpenGcode => &["nc", "gcode", "ngc", "tap", "cnc", "txt"],
        }
    }

    /// True when the chosen file may not exist yet.
    pub fn saves(self) -> bool {
        self == Purpose::SaveJobAs
    }
}

/// One row of the listing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    pub name: String,
    pub is_dir: bool,
}

/// What the dialog ended with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Chosen(PathBuf),
    Cancelled,
}

/// The dialog's state: the folder shown, its listing, the selected row and the path field.
#[derive(Debug, Clone)]
pub struct FileDialog {
    pub purpose: Purpose,
    pub dir: PathBuf,
    /// The path field: a file or folder, absolute or relative to `dir`.
    pub path_text: String,
    /// Folders first, then files with a listed extension, each sorted by name.
    pub entries: Vec<Entry>,
    pub selected: Option<usize>,
    /// Why the last action did nothing (a folder that cannot be read, a missing file).
    pub problem: Option<String>,
}

impl FileDialog {
    /// A dialog for `purpose` showing `dir` (or the current folder when it cannot be read).
    pub fn new(purpose: Purpose, dir: &Path) -> Self {
        let mut d = FileDialog {
            purpose,
            dir: PathBuf::new(),
            path_text: String::new(),
            entries: Vec::new(),
            selected: None,
            problem: None,
        };
        if d.enter_dir(dir).is_err() {
            let _ = d.enter_dir(Path::new("."));
        }
        d
    }

    /// Shows folder `dir`; on failure the current folder stays and the reason is kept.
    pub fn enter_dir(&mut self, dir: &Path) -> Result<(), String> {
        let dir = dir.canonicalize().unwrap_or(dir.to_path_buf());
        match list(&dir, self.purpose.extensions()) {
            Ok(entries) => {
                self.entries = entries;
                self.path_text = format!("{}/", dir.display()).replace("//", "/");
                self.dir = dir;
                self.selected = None;
                self.problem = None;
                Ok(())
            }
            Err(e) => {
                self.problem = Some(e.clone());
                Err(e)
            }
        }
    }

    /// Moves the selection by `step` rows, staying inside the listing.
    pub fn move_selection(&mut self, step: isize) {
        if self.entries.is_empty() {
            return;
        }
        let last = self.entries.len() as isize - 1;
        let next = match self.selected {
            None if step > 0 => 0,
            None => last,
            Some(i) => (i as isize + step).clamp(0, last),
        };
        self.selected = Some(next as usize);
        let e = &self.entries[next as usize];
        self.path_text = self.dir.join(&e.name).display().to_string();
    }

    /// Goes up to the parent folder.
    pub fn go_up(&mut self) {
        if let Some(p) = self.dir.parent().map(Path::to_path_buf) {
            let _ = self.enter_dir(&p);
        }
    }

    /// Opens the selected row: a folder is entered, a file is chosen.
    pub fn activate_selected(&mut self) -> Option<Outcome> {
        let e = self.entries.get(self.selected?)?.clone();
        let p = self.dir.join(&e.name);
        if e.is_dir {
            let _ = self.enter_dir(&p);
            None
        } else {
            Some(Outcome::Chosen(p))
        }
    }

    /// Acts on the path field: a folder is entered; an existing file (or, when saving,
    /// any file name in an existing folder) is chosen.
    pub fn submit_path(&mut self) -> Option<Outcome> {
        let text = self.path_text.trim();
        if text.is_empty() {
            return None;
        }
        let mut p = PathBuf::from(text);
        if p.is_relative() {
            p = self.dir.join(p);
        }
        if p.is_dir() {
            let _ = self.enter_dir(&p);
            return None;
        }
        if self.purpose.saves() {
            if p.extension().is_none() {
                p.set_extension(self.purpose.extensions()[0]);
            }
            if p.parent().is_some_and(Path::is_dir) {
                return Some(Outcome::Chosen(p));
            }
            self.problem = Some(format!("no folder {}", p.parent().unwrap_or(&p).display()));
            return None;
        }
        if p.is_file() {
            Some(Outcome::Chosen(p))
        } else {
            self.problem = Some(format!("no file {}", p.display()));
            None
        }
    }

    /// Draws the dialog and handles its keys; returns what it ended with, if it did.
    pub fn ui(&mut self, ui: &mut egui::Ui) -> Option<Outcome> {
        let mut outcome = None;
        let mut submitted = false;
        ui.horizontal(|ui| {
            let label = ui.label("Path");
            let field = ui
                .add(egui::TextEdit::singleline(&mut self.path_text).desired_width(380.0))
                .labelled_by(label.id);
            if field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
                submitted = true;
                outcome = self.submit_path();
            }
            if ui
                .button("Up")
                .on_hover_text("the parent folder (Backspace)")
                .clicked()
            {
                self.go_up();
            }
        });
        ui.label(format!(
            "{} — files: {}",
            self.dir.display(),
            self.purpose
                .extensions()
                .iter()
                .map(|e| format!("*.{e}"))
                .collect::<Vec<_>>()
                .join(" ")
        ));
        // Keys move through the listing unless a text field has the keyboard.
        if !submitted && !ui.ctx().egui_wants_keyboard_input() {
            let (down, up, enter, back, escape) = ui.input(|i| {
                (
                    i.key_pressed(egui::Key::ArrowDown),
                    i.key_pressed(egui::Key::ArrowUp),
                    i.key_pressed(egui::Key::Enter),
                    i.key_pressed(egui::Key::Backspace),
                    i.key_pressed(egui::Key::Escape),
                )
            });
            if down {
                self.move_selection(1);
            }
            if up {
                self.move_selection(-1);
            }
            if back {
                self.go_up();
            }
            if enter {
                outcome = self.activate_selected();
            }
            if escape {
                outcome = Some(Outcome::Cancelled);
            }
        }
        let mut clicked = None;
        egui::ScrollArea::vertical()
            .max_height(260.0)
            .auto_shrink([false, true])
            .show(ui, |ui| {
                for (i, e) in self.entries.iter().enumerate() {
                    let text = if e.is_dir {
                        format!("{}/", e.name)
                    } else {
                        e.name.clone()
                    };
                    let r = ui.selectable_label(self.selected == Some(i), text);
                    if self.selected == Some(i) {
                        r.scroll_to_me(None);
                    }
                    if r.double_clicked() {
                        clicked = Some((i, true));
                    } else if r.clicked() {
                        clicked = Some((i, false));
                    }
                }
            });
        if let Some((i, open)) = clicked {
            self.selected = Some(i);
            self.path_text = self.dir.join(&self.entries[i].name).display().to_string();
            if open {
                outcome = self.activate_selected();
            }
        }
        if let Some(p) = &self.problem {
            ui.colored_label(egui::Color32::from_rgb(229, 57, 53), p);
        }
        ui.horizontal(|ui| {
            let verb = if self.purpose.saves() { "Save" } else { "Open" };
            if ui.button(verb).clicked() {
                outcome = match self.selected.and_then(|i| self.entries.get(i)) {
                    Some(e) if !e.is_dir && !self.purpose.saves() => self.activate_selected(),
                    _ => self.submit_path(),
                };
            }
            if ui.button("Cancel").clicked() {
                outcome = Some(Outcome::Cancelled);
            }
        });
        outcome
    }
}

/// The folders and the files with one of `extensions` in `dir`, folders first, by name.
pub fn list(dir: &Path, extensions: &[&str]) -> Result<Vec<Entry>, String> {
    let read = std::fs::read_dir(dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
    let mut out: Vec<Entry> = read
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                return None;
            }
            let is_dir = e.path().is_dir();
            let listed = is_dir
                || Path::new(&name)
                    .extension()
                    .and_then(|x| x.to_str())
                    .is_some_and(|x| extensions.contains(&x.to_ascii_lowercase().as_str()));
            listed.then_some(Entry { name, is_dir })
        })
        .collect();
    out.sort_by(|a, b| b.is_dir.cmp(&a.is_dir).then_with(|| a.name.cmp(&b.name)));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder() -> PathBuf {
        let d = std::env::temp_dir().join(format!("swarf-dialog-{}", std::process::id()));
        std::fs::create_dir_all(d.join("sub")).unwrap();
        for f in ["b.toml", "a.toml", "part.stl", "notes.md"] {
            std::fs::write(d.join(f), "").unwrap();
        }
        d
    }

    #[test]
    fn listing_is_filtered_folders_first_and_keys_walk_it() {
        let d = folder();
        let mut dlg = FileDialog::new(Purpose::OpenJob, &d);
        let names: Vec<&str> = dlg.entries.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, ["sub", "a.toml", "b.toml"]);
        dlg.move_selection(1);
        dlg.move_selection(1);
        assert_eq!(
            dlg.activate_selected(),
            Some(Outcome::Chosen(d.canonicalize().unwrap().join("a.toml")))
        );
        dlg.move_selection(-5);
        assert_eq!(dlg.activate_selected(), None, "a folder is entered");
        assert!(dlg.dir.ends_with("sub") && dlg.entries.is_empty());
        dlg.go_up();
        assert_eq!(dlg.dir, d.canonicalize().unwrap());
        let models = FileDialog::new(Purpose::OpenModel, &d);
        assert_eq!(models.entries.len(), 2, "sub/ and part.stl");
    }

    #[test]
    fn save_names_get_the_extension_and_missing_files_are_said() {
        let d = folder();
        let mut dlg = FileDialog::new(Purpose::SaveJobAs, &d);
        dlg.path_text = "new-job".into();
        assert_eq!(
            dlg.submit_path(),
            Some(Outcome::Chosen(
                d.canonicalize().unwrap().join("new-job.toml")
            ))
        );
        let mut open = FileDialog::new(Purpose::OpenJob, &d);
        open.path_text = "missing.toml".into();
        assert_eq!(open.submit_path(), None);
        assert!(open.problem.as_deref().unwrap().contains("missing.toml"));
    }
}
