//! The report pane: the check's findings and the simulation's summary (removed volume,
//! cycle time) and warnings, each finding or warning that names a line or a move a button
//! that selects it.

use super::playback::{MarkerKind, Playback};
use super::program::{MoveRef, ProgramDoc};
use super::workspace::format_duration;
use crate::gcode::Severity;
use egui::Color32;

/// One entry of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportItem {
    pub severity: Severity,
    /// What the pane shows (and its accessible label).
    pub text: String,
    /// The line it names.
    pub line: Option<usize>,
    /// The move it names.
    pub at: Option<MoveRef>,
}

/// The entries for `doc` and, when it has finished, its simulation: the simulation's
/// warnings first (they are about the cut), then the check's findings in line order.
pub fn report_items(doc: &ProgramDoc, playback: Option<&Playback>) -> Vec<ReportItem> {
    let mut items = Vec::new();
    for m in playback.map_or(&[][..], |p| p.markers()) {
        let severity = match m.kind {
            MarkerKind::Gouge | MarkerKind::RapidCollision | MarkerKind::HolderContact => {
                Severity::Error
            }
            _ => Severity::Warning,
        };
        let line = m.at.and_then(|at| doc.line_of_move(at));
        let place = match (line, m.at.and_then(|at| doc.global_index(at))) {
            (Some(l), _) => format!("line {l}: "),
            (None, Some(g)) => format!("move {}: ", g + 1),
            (None, None) => String::new(),
        };
        items.push(ReportItem {
            severity,
            text: format!("{place}{}", m.text()),
            line,
            at: m.at,
        });
    }
    for d in &doc.findings {
        let line = d.line as usize;
        let code = d.code.map(|c| format!(" (error:{c})")).unwrap_or_default();
        items.push(ReportItem {
            severity: d.severity,
            text: format!("line {line}{code}: {}", d.message),
            line: Some(line),
            at: doc.move_of_line(line),
        });
    }
    items
}

/// The colour of a severity.
pub fn severity_color(s: Severity) -> Color32 {
    match s {
        Severity::Error => Color32::from_rgb(229, 57, 53),
        Severity::Warning => Color32::from_rgb(255, 167, 38),
        Severity::Info => Color32::from_rgb(144, 202, 249),
    }
}

/// Draws the summary and `items`; returns the entry clicked in this frame.
pub fn show_report<'a>(
    ui: &mut egui::Ui,
    doc: &ProgramDoc,
    playback: Option<&Playback>,
    items: &'a [ReportItem],
) -> Option<&'a ReportItem> {
    egui::Grid::new("program-report")
        .num_columns(2)
        .striped(true)
        .show(ui, |ui| {
            let mut row = |k: &str, v: String| {
                ui.label(k);
                ui.label(v);
                ui.end_row();
            };
            row(
                "Program",
                format!("{} lines, {} moves", doc.line_count(), doc.move_count()),
            );
            if let Some(l) = &doc.lint {
                row(
                    "Check",
                    format!("{} errors, {} warnings", l.error_count, l.warning_count),
                );
            }
            if let Some(r) = playback.and_then(|p| p.report()) {
                row(
                    "Removed",
                    format!(
                        "{:.0} mm³ of {:.0} mm³",
                        r.removed_volume_mm3, r.stock_volume_mm3
                    ),
                );
                row(
                    "Cycle time",
                    r.time_s.map_or("no machine given".into(), format_duration),
                );
                if r.gouges.checked {
                    row(
                        "Gouges",
                        format!(
                            "{} (deepest {:.3} mm)",
                            r.gouges.count, r.gouges.max_depth_mm
                        ),
                    );
                    row(
                        "Left over",
                        format!(
                            "{} regions (thickest {:.3} mm)",
                            r.leftovers.count, r.leftovers.max_mm
                        ),
                    );
                }
                for m in &r.messages {
                    row("Note", m.clone());
                }
            }
        });
    if items.is_empty() {
        ui.label("Nothing to report.");
        return None;
    }
    let mut clicked = None;
    let row_h = ui.spacing().interact_size.y;
    egui::ScrollArea::vertical()
        .id_salt("report-items")
        .max_height(180.0)
        .auto_shrink([false, true])
        .show_rows(ui, row_h, items.len(), |ui, rows| {
            for item in &items[rows] {
                let text = egui::RichText::new(&item.text).color(severity_color(item.severity));
                let named = item.line.is_some() || item.at.is_some();
                let r = ui.add_enabled(named, egui::Button::new(text).frame(false));
                if r.clicked() {
                    clicked = Some(item);
                }
            }
        });
    clicked
}
