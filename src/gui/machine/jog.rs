//! The jog pad's logic, apart from drawing: a tap on a button or key jogs by the step, a
//! press held longer than [`HOLD_DELAY`] jogs continuously until it is released, when
//! the jog is cancelled.

use glam::DVec3;
use std::time::{Duration, Instant};

/// How long a button or key must be held before the jog becomes continuous.
pub const HOLD_DELAY: Duration = Duration::from_millis(350);

/// The step sizes offered (mm).
pub const STEPS: [f64; 5] = [0.01, 0.1, 1.0, 10.0, 100.0];

/// One direction of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JogDir {
    /// 0 = X, 1 = Y, 2 = Z.
    pub axis: usize,
    /// True toward +.
    pub positive: bool,
}

impl JogDir {
    /// The six directions in pad order: X+, X−, Y+, Y−, Z+, Z−.
    pub const ALL: [JogDir; 6] = [
        JogDir::new(0, true),
        JogDir::new(0, false),
        JogDir::new(1, true),
        JogDir::new(1, false),
        JogDir::new(2, true),
        JogDir::new(2, false),
    ];

    const fn new(axis: usize, positive: bool) -> JogDir {
        JogDir { axis, positive }
    }

    /// The axis letter.
    pub fn axis_name(self) -> char {
        ['X', 'Y', 'Z'][self.axis]
    }

    /// The button's label: `X+`, `X-`, …
    pub fn label(self) -> String {
        format!(
            "{}{}",
            self.axis_name(),
            if self.positive { '+' } else { '-' }
        )
    }

    /// The unit vector of this direction.
    pub fn vector(self) -> DVec3 {
        let mut v = DVec3::ZERO;
        v[self.axis] = if self.positive { 1.0 } else { -1.0 };
        v
    }

    /// The jog words for a step of `step` mm (`X-0.1`).
    pub fn step_words(self, step: f64) -> String {
        let d = if self.positive { step } else { -step };
        format!(
            "{}{}",
            self.axis_name(),
            crate::control::commands::fmt_num(d)
        )
    }
}

/// Where a held jog comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A pad button held down with the pointer.
    Pointer,
    /// A key held down.
    Key,
}

/// What the pad asks the session for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JogAction {
    /// Jog by the step.
    Step(JogDir),
    /// Start a continuous jog toward the end of the travel.
    StartContinuous(JogDir),
    /// Cancel the continuous jog (released).
    Cancel,
}

#[derive(Debug, Clone, Copy)]
struct Hold {
    dir: JogDir,
    source: Source,
    since: Instant,
    continuous: bool,
}

/// The jog pad's settings and the press in progress.
#[derive(Debug, Clone)]
pub struct JogPad {
    /// Step size (mm).
    pub step: f64,
    /// Jog feed (mm/min).
    pub feed: f64,
    /// Arrow keys and Page Up/Down jog (when no text field has the focus).
    pub keyboard: bool,
    hold: Option<Hold>,
}

impl Default for JogPad {
    fn default() -> Self {
        JogPad {
            step: 1.0,
            feed: 600.0,
            keyboard: true,
            hold: None,
        }
    }
}

impl JogPad {
    /// True while a continuous jog is held.
    pub fn continuous(&self) -> bool {
        self.hold.is_some_and(|h| h.continuous)
    }

    /// Takes one frame's input: what is held down now (a pad button or a key) and which
    /// button was clicked; returns what to ask of the session.
    ///
    /// A click jogs by the step unless the press became continuous; a key tap jogs by the
    /// step when the key comes up; releasing a continuous press cancels the jog.
    pub fn update(
        &mut self,
        held: Option<(JogDir, Source)>,
        clicked: Option<JogDir>,
        now: Instant,
    ) -> Vec<JogAction> {
        let mut actions = Vec::new();
        let mut released_continuous = None;
        if let Some(h) = self.hold {
            if held != Some((h.dir, h.source)) {
                self.hold = None;
                if h.continuous {
                    actions.push(JogAction::Cancel);
                    released_continuous = Some(h.dir);
                } else if h.source == Source::Key {
                    actions.push(JogAction::Step(h.dir));
                }
            }
        }
        if self.hold.is_none() {
            if let Some((dir, source)) = held {
                self.hold = Some(Hold {
                    dir,
                    source,
                    since: now,
                    continuous: false,
                });
            }
        }
        if let Some(h) = &mut self.hold {
            if !h.continuous && now.duration_since(h.since) >= HOLD_DELAY {
                h.continuous = true;
                actions.push(JogAction::StartContinuous(h.dir));
            }
        }
        if let Some(d) = clicked {
            let held_on = self.hold.is_some_and(|h| h.continuous && h.dir == d);
            if released_continuous != Some(d) && !held_on {
                actions.push(JogAction::Step(d));
            }
        }
        actions
    }

    /// Forgets a press in progress (the connection went away); returns whether a
    /// continuous jog was running and needs a cancel.
    pub fn release_all(&mut self) -> bool {
        self.hold.take().is_some_and(|h| h.continuous)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XP: JogDir = JogDir::ALL[0];
    const ZM: JogDir = JogDir::ALL[5];

    #[test]
    fn a_click_jogs_one_step_and_a_long_press_jogs_until_released() {
        let mut pad = JogPad::default();
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        // Press, release soon: the click is one step.
        assert!(pad
            .update(Some((XP, Source::Pointer)), None, ms(0))
            .is_empty());
        assert_eq!(pad.update(None, Some(XP), ms(100)), [JogAction::Step(XP)]);
        // Press and hold: continuous after the delay, once; release cancels, and the click
        // egui reports on that release is not a step too.
        assert!(pad
            .update(Some((XP, Source::Pointer)), None, ms(200))
            .is_empty());
        assert!(pad
            .update(Some((XP, Source::Pointer)), None, ms(400))
            .is_empty());
        assert_eq!(
            pad.update(Some((XP, Source::Pointer)), None, ms(600)),
            [JogAction::StartContinuous(XP)]
        );
        assert!(pad.continuous());
        assert!(pad
            .update(Some((XP, Source::Pointer)), None, ms(900))
            .is_empty());
        assert_eq!(pad.update(None, Some(XP), ms(950)), [JogAction::Cancel]);
        assert!(!pad.continuous());
    }

    #[test]
    fn a_key_tap_steps_on_release_and_a_held_key_is_continuous() {
        let mut pad = JogPad::default();
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        assert!(pad.update(Some((ZM, Source::Key)), None, ms(0)).is_empty());
        assert_eq!(pad.update(None, None, ms(50)), [JogAction::Step(ZM)]);
        pad.update(Some((ZM, Source::Key)), None, ms(100));
        assert_eq!(
            pad.update(Some((ZM, Source::Key)), None, ms(500)),
            [JogAction::StartContinuous(ZM)]
        );
        // Another key while one is held: the first is released (cancel), the second starts.
        assert_eq!(
            pad.update(Some((XP, Source::Key)), None, ms(600)),
            [JogAction::Cancel]
        );
        assert!(!pad.release_all());
    }

    #[test]
    fn step_words_and_labels() {
        assert_eq!(XP.label(), "X+");
        assert_eq!(ZM.label(), "Z-");
        assert_eq!(ZM.step_words(0.01), "Z-0.01");
        assert_eq!(XP.step_words(100.0), "X100");
        assert_eq!(ZM.vector(), DVec3::new(0.0, 0.0, -1.0));
    }
}
