//! The G-code view: line numbers, syntax colours from the lexer the interpreter uses,
//! rows laid out only where they are visible (programs of millions of lines scroll
//! smoothly), a selection by click and by the arrow keys, the line being streamed
//! highlighted, and scrolling to a line on request.

use super::program::ProgramDoc;
use crate::gcode::{parse_line, Block, LexRules};
use egui::text::LayoutJob;
use egui::{Color32, FontId, Sense, TextFormat};
use std::ops::Range;

/// What a piece of a line is, for its colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TokenClass {
    /// A G word (motion, plane, units, modes).
    GCode,
    /// An M word (spindle, coolant, stops, tool change).
    MCode,
    /// Coordinates and arc centres: X Y Z A B C U V W I J K.
    Axis,
    /// F and S.
    FeedSpeed,
    /// T, H and D: tools and their offsets.
    Tool,
    /// N and O: line and program numbers.
    LineNumber,
    /// Other words (P, Q, R, L, E).
    Parameter,
    /// A comment with its delimiters.
    Comment,
    /// From where the line cannot be read to its end.
    Error,
}

/// One coloured piece of a line: its byte range and class.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Token {
    pub range: Range<usize>,
    pub class: TokenClass,
}

fn class_of(letter: u8) -> TokenClass {
    match letter {
        b'G' => TokenClass::GCode,
        b'M' => TokenClass::MCode,
        b'X' | b'Y' | b'Z' | b'A' | b'B' | b'C' | b'U' | b'V' | b'W' | b'I' | b'J' | b'K' => {
            TokenClass::Axis
        }
        b'F' | b'S' => TokenClass::FeedSpeed,
        b'T' | b'H' | b'D' => TokenClass::Tool,
        b'N' | b'O' => TokenClass::LineNumber,
        _ => TokenClass::Parameter,
    }
}

/// Byte offset of 1-based character `column` in `line`.
fn byte_of_column(line: &str, column: u32) -> usize {
    let k = column.saturating_sub(1) as usize;
    if line.is_ascii() {
        return k.min(line.len());
    }
    line.char_indices().nth(k).map_or(line.len(), |(i, _)| i)
}

/// The coloured pieces of `line` as the lexer reads it with `rules`, in order. Blanks
/// between words and anything the lexer does not name (`/`, `%`, `$` lines) are left out.
pub fn classify(line: &str, rules: LexRules, block: &mut Block) -> Vec<Token> {
    let failed = parse_line(line, 1, rules, block).err();
    if block.system {
        return Vec::new();
    }
    // Where each token starts, then each word runs to the next start, blanks trimmed.
    let mut starts: Vec<(usize, Option<TokenClass>, usize)> = Vec::new();
    for w in &block.words {
        starts.push((byte_of_column(line, w.column), Some(class_of(w.letter)), 0));
    }
    for &(_, end, column) in &block.comments {
        let open = byte_of_column(line, column);
        let close = if line.as_bytes().get(end) == Some(&b')') {
            end + 1
        } else {
            end
        };
        starts.push((open, None, close));
    }
    let error_at = failed.map(|d| byte_of_column(line, d.column));
    starts.sort_by_key(|s| s.0);
    let mut out = Vec::with_capacity(starts.len() + 1);
    for (k, &(at, class, comment_end)) in starts.iter().enumerate() {
        if error_at.is_some_and(|e| at >= e) {
            break;
        }
        match class {
            Some(class) => {
                let next = starts
                    .get(k + 1)
                    .map_or(line.len(), |s| s.0)
                    .min(error_at.unwrap_or(line.len()));
                let end = at + line[at..next].trim_end().len();
                out.push(Token {
                    range: at..end,
                    class,
                });
            }
            None => out.push(Token {
                range: at..comment_end,
                class: TokenClass::Comment,
            }),
        }
    }
    if let Some(e) = error_at {
        out.push(Token {
            range: e..line.len(),
            class: TokenClass::Error,
        });
    }
    out
}

/// The colour of a class on the dark theme.
pub fn class_color(class: TokenClass) -> Color32 {
    match class {
        TokenClass::GCode => Color32::from_rgb(100, 170, 255),
        TokenClass::MCode => Color32::from_rgb(220, 130, 255),
        TokenClass::Axis => Color32::from_rgb(220, 220, 220),
        TokenClass::FeedSpeed => Color32::from_rgb(255, 190, 90),
        TokenClass::Tool => Color32::from_rgb(120, 220, 160),
        TokenClass::LineNumber => Color32::from_gray(130),
        TokenClass::Parameter => Color32::from_rgb(200, 200, 140),
        TokenClass::Comment => Color32::from_rgb(110, 160, 110),
        TokenClass::Error => Color32::from_rgb(255, 90, 80),
    }
}

const PLAIN: Color32 = Color32::from_gray(190);
const SELECTED_BG: Color32 = Color32::from_rgb(40, 70, 110);
const STREAMING_BG: Color32 = Color32::from_rgb(95, 75, 20);

/// `line` laid out in its syntax colours.
fn layout_line(line: &str, tokens: &[Token], font: &FontId) -> LayoutJob {
    let mut job = LayoutJob::default();
    let mut at = 0;
    let add = |job: &mut LayoutJob, text: &str, color: Color32| {
        if !text.is_empty() {
            job.append(text, 0.0, TextFormat::simple(font.clone(), color));
        }
    };
    for t in tokens {
        add(&mut job, &line[at..t.range.start], PLAIN);
        add(&mut job, &line[t.range.clone()], class_color(t.class));
        at = t.range.end;
    }
    add(&mut job, &line[at..], PLAIN);
    job
}

/// The G-code view's own state: the selected line and where to scroll.
#[derive(Debug, Clone, Default)]
pub struct GcodeView {
    selected: Option<usize>,
    scroll_to: Option<usize>,
    /// The arrow keys move the selection (after a click in the view, until a click
    /// elsewhere).
    keyboard: bool,
    /// The rows shown in the last frame.
    shown: Range<usize>,
    block: Block,
}

impl GcodeView {
    /// The selected line (from 1).
    pub fn selected(&self) -> Option<usize> {
        self.selected
    }

    /// Selects `line` and scrolls to it.
    pub fn select(&mut self, line: usize) {
        self.selected = Some(line);
        self.scroll_to(line);
    }

    /// Clears the selection.
    pub fn clear(&mut self) {
        self.selected = None;
    }

    /// Scrolls so that `line` is in view (centred) on the next frame.
    pub fn scroll_to(&mut self, line: usize) {
        self.scroll_to = Some(line);
    }

    /// Draws `doc` with `current_stream_line` highlighted; returns the line the user
    /// selected in this frame (by click or key), if any.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        doc: &ProgramDoc,
        current_stream_line: Option<usize>,
    ) -> Option<usize> {
        let n = doc.line_count();
        let mut picked = self.keys(ui, n);
        let font = FontId::monospace(12.0);
        let row_h = ui.fonts_mut(|f| f.row_height(&font));
        let spacing = ui.spacing().item_spacing.y;
        let digits = n.max(1).ilog10() as usize + 1;
        let gutter = ui.fonts_mut(|f| f.glyph_width(&font, '0')) * (digits as f32 + 2.0);
        let mut area = egui::ScrollArea::both()
            .id_salt("gcode-view")
            .auto_shrink([false, false]);
        if let Some(line) = self.scroll_to.take() {
            let half = 0.5 * ui.available_height();
            let y = (line.saturating_sub(1) as f32 * (row_h + spacing) - half + row_h).max(0.0);
            area = area.vertical_scroll_offset(y);
        }
        let rules = LexRules::of(doc.reading.dialect);
        let out = area.show_rows(ui, row_h, n, |ui, rows| {
            self.shown = rows.clone();
            let width = ui.available_width().max(200.0);
            for k in rows {
                let number = k + 1;
                let text = doc.line(number).unwrap_or("");
                let tokens = classify(text, rules, &mut self.block);
                let galley = ui.fonts_mut(|f| f.layout_job(layout_line(text, &tokens, &font)));
                // Long lines widen the row, so the view scrolls sideways to them.
                let row_w = width.max(gutter + galley.size().x + 8.0);
                let (rect, response) =
                    ui.allocate_exact_size(egui::vec2(row_w, row_h), Sense::click());
                let selected = self.selected == Some(number);
                response.widget_info(|| {
                    egui::WidgetInfo::selected(
                        egui::Role::ListBoxOption,
                        true,
                        selected,
                        format!("line {number}"),
                    )
                });
                if response.clicked() {
                    self.selected = Some(number);
                    self.keyboard = true;
                    picked = Some(number);
                }
                if !ui.is_rect_visible(rect) {
                    continue;
                }
                let painter = ui.painter();
                if current_stream_line == Some(number) {
                    painter.rect_filled(rect, 0.0, STREAMING_BG);
                } else if selected {
                    painter.rect_filled(rect, 0.0, SELECTED_BG);
                }
                let findings = doc.findings_on(number);
                let gutter_color = if findings.iter().any(|d| d.is_error()) {
                    class_color(TokenClass::Error)
                } else if !findings.is_empty() {
                    class_color(TokenClass::FeedSpeed)
                } else {
                    Color32::from_gray(110)
                };
                painter.text(
                    rect.left_top() + egui::vec2(gutter - 8.0, 0.0),
                    egui::Align2::RIGHT_TOP,
                    number.to_string(),
                    font.clone(),
                    gutter_color,
                );
                painter.galley(rect.left_top() + egui::vec2(gutter, 0.0), galley, PLAIN);
                if !findings.is_empty() {
                    let tip: Vec<String> = findings.iter().map(|d| d.to_string()).collect();
                    response.on_hover_text(tip.join("\n"));
                }
            }
        });
        // A click anywhere outside the view gives the arrow keys back to the window.
        let clicked_elsewhere = ui.input(|i| {
            i.pointer.any_click()
                && i.pointer
                    .interact_pos()
                    .is_some_and(|p| !out.inner_rect.contains(p))
        });
        if clicked_elsewhere {
            self.keyboard = false;
        }
        picked
    }

    /// Moves the selection with the arrow and page keys while the view has the keys;
    /// the keys are taken so that nothing else (the jog) reads them.
    fn keys(&mut self, ui: &egui::Ui, lines: usize) -> Option<usize> {
        if !self.keyboard || lines == 0 || ui.ctx().egui_wants_keyboard_input() {
            return None;
        }
        let page = self.shown.len().saturating_sub(2).max(1) as isize;
        let step = ui.input_mut(|i| {
            use egui::{Key, Modifiers};
            let mut step = 0isize;
            for (key, by) in [
                (Key::ArrowDown, 1),
                (Key::ArrowUp, -1),
                (Key::PageDown, page),
                (Key::PageUp, -page),
            ] {
                while i.consume_key(Modifiers::NONE, key) {
                    step += by;
                }
            }
            step
        });
        if step == 0 {
            return None;
        }
        let from = self.selected.unwrap_or(1) as isize;
        let line = (from + step).clamp(1, lines as isize) as usize;
        self.selected = Some(line);
        // The last row laid out is only partly in view.
        let row = line - 1;
        if row < self.shown.start || row + 2 > self.shown.end {
            self.scroll_to = Some(line);
        }
        Some(line)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gcode::Dialect;

    fn classes(line: &str, dialect: Dialect) -> Vec<(&str, TokenClass)> {
        let mut block = Block::default();
        classify(line, LexRules::of(dialect), &mut block)
            .into_iter()
            .map(|t| (&line[t.range], t.class))
            .collect()
    }

    #[test]
    fn a_known_line_has_its_classes() {
        use TokenClass::*;
        assert_eq!(
            classes(
                "N10 G1 X-1.5 Y 2 F600 S12000 (cut) M3 T2 P1 ; rest",
                Dialect::Generic
            ),
            vec![
                ("N10", LineNumber),
                ("G1", GCode),
                ("X-1.5", Axis),
                ("Y 2", Axis),
                ("F600", FeedSpeed),
                ("S12000", FeedSpeed),
                ("(cut)", Comment),
                ("M3", MCode),
                ("T2", Tool),
                ("P1", Parameter),
                ("; rest", Comment),
            ]
        );
    }

    #[test]
    fn what_cannot_be_read_is_an_error_to_the_end_of_the_line() {
        use TokenClass::*;
        assert_eq!(
            classes("G1 X#1 Y2", Dialect::Generic),
            vec![("G1", GCode), ("X#1 Y2", Error)]
        );
        // An open comment: Grbl ends it at the line's end, LinuxCNC refuses the line.
        assert_eq!(
            classes("G0 X1 (open", Dialect::Grbl),
            vec![("G0", GCode), ("X1", Axis), ("(open", Comment)]
        );
        assert_eq!(
            classes("G0 X1 (open", Dialect::LinuxCnc),
            vec![("G0", GCode), ("X1", Axis), ("(open", Error)]
        );
        // Fanuc has no `;` comments.
        assert_eq!(
            classes("G0 X1 ; no", Dialect::Fanuc).last().unwrap().1,
            Error
        );
    }

    #[test]
    fn non_ascii_comments_keep_their_byte_ranges() {
        use TokenClass::*;
        assert_eq!(
            classes("(größe) G0 X1", Dialect::Generic),
            vec![("(größe)", Comment), ("G0", GCode), ("X1", Axis)]
        );
        assert!(classes("$H", Dialect::Grbl).is_empty());
    }
}
