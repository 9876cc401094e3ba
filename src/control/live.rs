//! What a machine session knows about the controller, kept up to date from everything it
//! says: the latest status fields (state, positions, buffer, feed and speed, overrides,
//! pins, accessories, line number), and the answers to `$$`, `$G`, `$#`, `$I` and `$N`.
//!
//! Grbl sends `WCO:` and `Ov:` only every few reports and only one of `MPos`/`WPos`, so the
//! other position is derived from the last WCO; answers that come in pieces (`$$` as one
//! line per setting) are gathered as they arrive.

use crate::control::protocol::{
    alarm_text, parse_vec, BuildOptions, MachineState, Overrides, Response, StatusReport,
    StatusTracker,
};
use glam::DVec3;
use serde::Serialize;
use std::collections::BTreeMap;

/// The work offsets and probe result from `$#`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Offsets {
    /// G54 … G59 (machine coordinates of each work zero).
    pub wcs: [DVec3; 6],
    /// Stored G28 and G30 positions.
    pub g28: DVec3,
    pub g30: DVec3,
    /// The G92 offset.
    pub g92: DVec3,
    /// Tool length offset (Z).
    pub tlo: f64,
}

/// The last probe result (`[PRB:x,y,z:s]`, machine coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProbeResult {
    pub position: DVec3,
    pub success: bool,
}

/// The parser state from `$G` (`[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParserState {
    /// The words as reported.
    pub words: Vec<String>,
}

impl ParserState {
    /// Parses the body of `[GC:…]`.
    pub fn parse(body: &str) -> ParserState {
        ParserState {
            words: body.split_whitespace().map(str::to_string).collect(),
        }
    }
    /// True when the word is active (`G91`, `M3`).
    pub fn has(&self, word: &str) -> bool {
        self.words.iter().any(|w| w == word)
    }
    /// The active work coordinate system as 1 (G54) … 6 (G59), if reported.
    pub fn wcs(&self) -> Option<u8> {
        (54..=59).find_map(|n| self.has(&format!("G{n}")).then_some((n - 53) as u8))
    }
    /// True in incremental distance mode (G91).
    pub fn incremental(&self) -> bool {
        self.has("G91")
    }
    /// True with inch units (G20).
    pub fn inches(&self) -> bool {
        self.has("G20")
    }
    /// The tool number (`T…`).
    pub fn tool(&self) -> Option<u32> {
        self.words
            .iter()
            .find_map(|w| w.strip_prefix('T').and_then(|t| t.parse().ok()))
    }
}

/// Everything known about the controller.
#[derive(Debug, Clone, Default)]
pub struct LiveState {
    /// Status fields, with the last WCO and overrides kept across reports.
    pub status: StatusTracker,
    /// `$n=value` settings, as last read.
    pub settings: BTreeMap<u16, String>,
    /// `$G`.
    pub parser: Option<ParserState>,
    /// `$#`.
    pub offsets: Offsets,
    /// True once a whole `$#` answer (at least G54 and TLO) was seen.
    pub offsets_known: bool,
    /// The last `[PRB:…]`.
    pub probe: Option<ProbeResult>,
    /// `[VER:…]` and `[OPT:…]`.
    pub version: Option<String>,
    pub options: Option<BuildOptions>,
    /// `$N0`, `$N1`.
    pub startup_lines: BTreeMap<u8, String>,
    /// The banner (`Grbl 1.1h ['$' for help]`).
    pub banner: Option<String>,
    /// Banners seen: a reset shows as one more (its text is the same every time).
    pub banners: u64,
    /// The last alarm and whether it is still in force (cleared by `$X`, homing or a
    /// reset that leaves the alarm state).
    pub alarm: Option<u8>,
    /// The last `[MSG:…]`.
    pub message: Option<String>,
    /// Status reports seen.
    pub reports: u64,
    /// True once a report carried `WCO:` (Grbl sends it only every 10–30 reports).
    pub wco_seen: bool,
    /// Lines observed; when the last `WCO:` and the last whole `$#` came.
    seq: u64,
    wco_seq: u64,
    offsets_seq: u64,
}

impl LiveState {
    /// Folds one line from the controller in.
    pub fn observe(&mut self, r: &Response) {
        self.seq += 1;
        match r {
            Response::Status(s) => {
                if s.wco.is_some() {
                    self.wco_seen = true;
                    self.wco_seq = self.seq;
                }
                self.status.update(s);
                self.reports += 1;
                if s.state != Some(MachineState::Alarm) && s.state.is_some() {
                    self.alarm = None;
                }
            }
            Response::Alarm(c) => {
                self.alarm = Some(*c);
                self.status.last.state = Some(MachineState::Alarm);
            }
            Response::Banner(_) => {
                self.banner = Some(format!("{r:?}"));
                self.banners += 1;
                // A reset forgets G92 and the tool length offset; the parser state is new.
                self.parser = None;
                self.offsets.g92 = DVec3::ZERO;
                self.offsets.tlo = 0.0;
            }
            Response::Message(m) => self.message = Some(m.clone()),
            Response::ParserState(p) => self.parser = Some(ParserState::parse(p)),
            Response::Probe { position, success } => {
                self.probe = Some(ProbeResult {
                    position: *position,
                    success: *success,
                })
            }
            Response::Options(o) => self.options = Some(o.clone()),
            Response::Version(v) => self.version = Some(v.clone()),
            Response::Setting { number, value } => {
                self.settings.insert(*number, value.clone());
            }
            Response::Feedback { key, body } => self.feedback(key, body),
            Response::Other(t) => {
                // `$N0=…` echoes look like settings but start with N.
                if let Some((n, line)) = t.strip_prefix("$N").and_then(|r| r.split_once('=')) {
                    if let Ok(n) = n.parse() {
                        self.startup_lines.insert(n, line.to_string());
                    }
                }
            }
            _ => {}
        }
    }

    fn feedback(&mut self, key: &str, body: &str) {
        let v = parse_vec(body);
        match (key, v) {
            ("G54", Some(p)) => {
                self.offsets.wcs[0] = p;
            }
            ("G55", Some(p)) => self.offsets.wcs[1] = p,
            ("G56", Some(p)) => self.offsets.wcs[2] = p,
            ("G57", Some(p)) => self.offsets.wcs[3] = p,
            ("G58", Some(p)) => self.offsets.wcs[4] = p,
            ("G59", Some(p)) => self.offsets.wcs[5] = p,
            ("G28", Some(p)) => self.offsets.g28 = p,
            ("G30", Some(p)) => self.offsets.g30 = p,
            ("G92", Some(p)) => self.offsets.g92 = p,
            ("TLO", _) => {
                if let Some(t) = body.trim().parse::<f64>().ok().filter(|t| t.is_finite()) {
                    self.offsets.tlo = t;
                    self.offsets_known = true;
                    self.offsets_seq = self.seq;
                }
            }
            _ => {}
        }
    }

    /// The state in the last report.
    pub fn state(&self) -> Option<MachineState> {
        self.status.last.state
    }
    /// Machine position (MPos, or WPos + WCO).
    pub fn mpos(&self) -> Option<DVec3> {
        let l = &self.status.last;
        l.mpos.or_else(|| l.wpos.map(|w| w + self.wco()))
    }
    /// Work position (WPos, or MPos − WCO).
    pub fn wpos(&self) -> Option<DVec3> {
        let l = &self.status.last;
        l.wpos.or_else(|| l.mpos.map(|m| m - self.wco()))
    }
    /// The work coordinate offset (active system + G92 + tool length): as last reported,
    /// or, before any report carried it, from `$#` and `$G`.
    pub fn wco(&self) -> DVec3 {
        // The newer of the two: a `$#` read after a G10 is fresher than the last WCO.
        if self.wco_seen && self.wco_seq > self.offsets_seq {
            return self.status.wco;
        }
        match (&self.parser, self.offsets_known) {
            (Some(p), true) => {
                let i = p.wcs().unwrap_or(1) as usize - 1;
                self.offsets.wcs[i] + self.offsets.g92 + DVec3::new(0.0, 0.0, self.offsets.tlo)
            }
            _ => self.status.wco,
        }
    }
    /// True when the work offset is known (reported, or derived from `$#` and `$G`).
    pub fn wco_known(&self) -> bool {
        self.wco_seen || (self.parser.is_some() && self.offsets_known)
    }
    /// Overrides as last reported.
    pub fn overrides(&self) -> Overrides {
        self.status.overrides
    }
    /// The last report.
    pub fn last(&self) -> &StatusReport {
        &self.status.last
    }
    /// A setting as a number (`None` unless it is a finite one).
    pub fn setting(&self, n: u16) -> Option<f64> {
        self.settings
            .get(&n)
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite())
    }
    /// True when the probe input is active in the last report (`Pn:` has `P`).
    pub fn probe_triggered(&self) -> bool {
        self.status
            .last
            .pins
            .as_deref()
            .is_some_and(|p| p.contains('P'))
    }
    /// The alarm in force with Grbl's text and what to do, for banners and messages.
    pub fn alarm_advice(&self) -> Option<String> {
        self.alarm
            .map(|c| format!("ALARM:{c}: {} {}", alarm_text(c), alarm_hint(c)))
    }

    /// A snapshot as plain data (for `--json`, the window and logs).
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state().map(|s| s.to_string()),
            mpos: self.mpos().map(|p| p.to_array()),
            wpos: self.wpos().map(|p| p.to_array()),
            wco: self.wco().to_array(),
            buffer: self.status.last.buffer,
            feed: self.status.last.feed,
            spindle: self.status.last.spindle,
            overrides: [
                self.status.overrides.feed,
                self.status.overrides.rapid,
                self.status.overrides.spindle,
            ],
            pins: self.status.last.pins.clone().unwrap_or_default(),
            accessories: self.status.last.accessories.clone().unwrap_or_default(),
            line: self.status.last.line_number,
            alarm: self.alarm,
            alarm_text: self.alarm_advice(),
            wcs: self.parser.as_ref().and_then(|p| p.wcs()),
            probe: self.probe.map(|p| (p.position.to_array(), p.success)),
        }
    }
}

/// A status snapshot; positions as [x, y, z] (mm).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    pub state: Option<String>,
    pub mpos: Option<[f64; 3]>,
    pub wpos: Option<[f64; 3]>,
    pub wco: [f64; 3],
    pub buffer: Option<(usize, usize)>,
    pub feed: Option<f64>,
    pub spindle: Option<f64>,
    pub overrides: [u16; 3],
    pub pins: String,
    pub accessories: String,
    pub line: Option<u32>,
    pub alarm: Option<u8>,
    pub alarm_text: Option<String>,
    pub wcs: Option<u8>,
    pub probe: Option<([f64; 3], bool)>,
}

/// What to do about an alarm, in a machinist's words.
pub fn alarm_hint(code: u8) -> &'static str {
    match code {
        1 => "Check what tripped the limit switch, reset, then home the machine ($H) before going on.",
        2 => "Reset, unlock ($X), and check the program's work zero against the machine's travel.",
        3 => "Reset while moving: re-home ($H) before running anything, steps may be lost.",
        4 => "The probe was already triggered: check the probe wiring and clip, then unlock ($X).",
        5 => "The probe never touched: move closer or allow more travel, then unlock ($X) and retry.",
        6..=10 => "Homing failed: check the switches and the homing settings ($22–$27), then home again.",
        _ => "Reset, then unlock ($X) or home ($H).",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(l: &mut LiveState, lines: &[&str]) {
        for t in lines {
            l.observe(&Response::parse(t));
        }
    }

    #[test]
    fn offsets_and_probe_from_hash_report() {
        let mut l = LiveState::default();
        feed(
            &mut l,
            &[
                "[G54:-100.000,-50.000,-20.000]",
                "[G55:1.000,2.000,3.000]",
                "[G28:0.000,0.000,0.000]",
                "[G30:0.000,0.000,0.000]",
                "[G92:0.000,0.000,0.000]",
                "[TLO:1.500]",
                "[PRB:-10.000,-20.000,-30.500:1]",
            ],
        );
        assert_eq!(l.offsets.wcs[0], DVec3::new(-100.0, -50.0, -20.0));
        assert_eq!(l.offsets.wcs[1], DVec3::new(1.0, 2.0, 3.0));
        assert!((l.offsets.tlo - 1.5).abs() < 1e-12);
        assert!(l.offsets_known);
        let p = l.probe.unwrap();
        assert!(p.success && (p.position.z + 30.5).abs() < 1e-12);
    }

    #[test]
    fn positions_derive_through_the_last_wco() {
        let mut l = LiveState::default();
        feed(
            &mut l,
            &["<Idle|MPos:-10.000,-10.000,-5.000|WCO:-20.000,-20.000,-10.000>"],
        );
        feed(&mut l, &["<Run|MPos:-9.000,-10.000,-5.000|Bf:14,120>"]);
        assert_eq!(l.wpos(), Some(DVec3::new(11.0, 10.0, 5.0)));
        let s = l.snapshot();
        assert_eq!(s.state.as_deref(), Some("Run"));
        assert_eq!(s.wco, [-20.0, -20.0, -10.0]);
    }

    #[test]
    fn parser_state_words() {
        let p = ParserState::parse("G0 G55 G17 G21 G91 G94 M5 M9 T3 F500 S0");
        assert_eq!(p.wcs(), Some(2));
        assert!(p.incremental() && !p.inches());
        assert_eq!(p.tool(), Some(3));
    }

    #[test]
    fn alarm_is_kept_until_a_report_shows_another_state() {
        let mut l = LiveState::default();
        feed(&mut l, &["ALARM:5"]);
        assert_eq!(l.alarm, Some(5));
        assert!(l.alarm_advice().unwrap().contains("never touched"));
        feed(&mut l, &["<Alarm|MPos:0,0,0>"]);
        assert_eq!(l.alarm, Some(5));
        feed(&mut l, &["<Idle|MPos:0,0,0>"]);
        assert_eq!(l.alarm, None);
    }
}
