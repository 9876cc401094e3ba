//! The `$$` table: every setting the controller reported, with its meaning and unit, the
//! values editable and written only after the checks `swarf machine settings --set` makes.

use crate::control::settings;
use crate::error::{Error, Result};
use std::collections::BTreeMap;

/// What the operator asked of the table.
#[derive(Debug, Clone, PartialEq)]
pub enum SettingsRequest {
    /// Read `$$` again.
    Read,
    /// Write these values (already checked).
    Write(Vec<(u16, String)>),
    /// A change was refused by the checks.
    Refused(Error),
}

/// The values being edited, by setting number.
#[derive(Debug, Default, Clone)]
pub struct SettingsTable {
    edits: BTreeMap<u16, String>,
}

impl SettingsTable {
    /// Sets the value typed for setting `n`.
    pub fn edit(&mut self, n: u16, value: impl Into<String>) {
        self.edits.insert(n, value.into());
    }

    /// Forgets the edits (after they were written, or on the operator's word).
    pub fn clear(&mut self) {
        self.edits.clear();
    }

    /// The edited values that differ from `current`, checked one by one and together with
    /// the controller's other settings (soft limits need homing), as the command line does.
    pub fn changes(&self, current: &BTreeMap<u16, String>) -> Result<Vec<(u16, String)>> {
        let list: Vec<(u16, String)> = self
            .edits
            .iter()
            .map(|(n, v)| (*n, v.trim().to_string()))
            .filter(|(n, v)| current.get(n).map(|c| c.trim()) != Some(v.as_str()))
            .collect();
        if list.is_empty() {
            return Err(Error::invalid("no setting was changed"));
        }
        let mut merged = current.clone();
        merged.extend(list.iter().cloned());
        settings::check_set(&merged)?;
        Ok(list)
    }

    /// Draws the table for the controller's `current` settings.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        current: &BTreeMap<u16, String>,
    ) -> Option<SettingsRequest> {
        let mut request = None;
        ui.horizontal(|ui| {
            if ui.button("Read settings ($$)").clicked() {
                request = Some(SettingsRequest::Read);
            }
            let changed = !self.edits.is_empty();
            if ui
                .add_enabled(changed, egui::Button::new("Write changes"))
                .clicked()
            {
                request = Some(match self.changes(current) {
                    Ok(list) => SettingsRequest::Write(list),
                    Err(e) => SettingsRequest::Refused(e),
                });
            }
            if ui
                .add_enabled(changed, egui::Button::new("Discard changes"))
                .clicked()
            {
                self.clear();
            }
        });
        if current.is_empty() {
            ui.label("No settings read yet.");
            return request;
        }
        let edited = ui.visuals().warn_fg_color;
        egui::Grid::new("machine-settings")
            .num_columns(4)
            .striped(true)
            .show(ui, |ui| {
                for (n, value) in current {
                    let label = ui.label(format!("${n}"));
                    let mut text = self.edits.get(n).unwrap_or(value).clone();
                    let field = ui
                        .add(egui::TextEdit::singleline(&mut text).desired_width(80.0))
                        .labelled_by(label.id);
                    if field.changed() {
                        if text.trim() == value.trim() {
                            self.edits.remove(n);
                        } else {
                            self.edits.insert(*n, text);
                        }
                    }
                    let (name, unit) = settings::info(*n)
                        .map(|i| (i.name, i.unit))
                        .unwrap_or(("(not a Grbl 1.1 setting)", ""));
                    if self.edits.contains_key(n) {
                        ui.colored_label(edited, name);
                    } else {
                        ui.label(name);
                    }
                    ui.label(unit);
                    ui.end_row();
                }
            });
        request
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn current() -> BTreeMap<u16, String> {
        [(20, "0"), (22, "0"), (110, "1000.000")]
            .into_iter()
            .map(|(n, v)| (n, v.to_string()))
            .collect()
    }

    #[test]
    fn only_changed_values_are_written_and_each_is_checked() {
        let mut t = SettingsTable::default();
        assert!(t.changes(&current()).is_err(), "nothing changed yet");
        t.edit(110, " 800 ");
        t.edit(22, "0");
        assert_eq!(t.changes(&current()).unwrap(), [(110, "800".to_string())]);
        t.edit(110, "-5");
        let e = t.changes(&current()).unwrap_err();
        assert!(e.message.contains("negative"), "{}", e.message);
    }

    #[test]
    fn soft_limits_without_homing_are_refused_as_grbl_would() {
        let mut t = SettingsTable::default();
        t.edit(20, "1");
        let e = t.changes(&current()).unwrap_err();
        assert!(e.message.contains("error:10"), "{}", e.message);
        t.edit(22, "1");
        assert_eq!(t.changes(&current()).unwrap().len(), 2);
    }
}
