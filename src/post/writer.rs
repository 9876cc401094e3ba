//! The G-code writer: canon in, G-code text out, through one post definition.
//!
//! The writer keeps what the controller will believe (modal codes, the rounded position,
//! feed, spindle, coolant) so that it writes only what changes, computes arc centre
//! offsets from the position the controller holds, and records the canon its text stands
//! for ([`Posted::canon`]): the input after the post's rewrites, which is what
//! interpreting the text gives back.

use super::def::*;
use super::Post;
use crate::error::{Error, Result};
use crate::machine::Machine;
use crate::toolpath::{
    expand_cycle, ArcDir, ArcGeometry, Coolant, CycleKind, DrillCycle, Move, Plane, ProbeKind,
    SpindleDir, Toolpath,
};
use glam::DVec3;
use std::f64::consts::PI;

/// What the header says about the program.
#[derive(Debug, Clone, Default)]
pub struct PostContext<'a> {
    /// Program name.
    pub program: String,
    /// The machine, for its name and rates (time estimate, spin-up dwell).
    pub machine: Option<&'a Machine>,
    /// Date for the header; today (UTC) when `None`.
    pub date: Option<String>,
    /// Run time for the header (s) as the caller's planner model estimates it; `None`
    /// gives the naive length / feed time.
    pub estimated_time_s: Option<f64>,
}

/// A posted program.
#[derive(Debug, Clone, PartialEq)]
pub struct Posted {
    pub text: String,
    /// The rewrites the post made, as listed in the header.
    pub rewrites: Vec<String>,
    /// The canon the program body stands for after the rewrites (header and footer code
    /// lines aside): interpreting `text` in the post's dialect gives this back.
    pub canon: Vec<Move>,
    /// Lines of text.
    pub lines: usize,
    /// The 1-based line where each section of the toolpath begins (its first line in the
    /// body), so a reader of `text` can tell the operations apart.
    pub section_lines: Vec<usize>,
    /// The name of each section (the operation's), in the same order.
    pub section_names: Vec<String>,
}

/// Posts `tp` with `post`.
pub fn write(tp: &Toolpath, post: &Post, ctx: &PostContext) -> Result<Posted> {
    let mut w = Writer::new(&post.def, tp, ctx);
    for s in &tp.sections {
        w.section_starts.push(w.body.len());
        for m in &s.moves {
            w.emit(m)?;
        }
    }
    w.finish(tp, post, ctx)
}

/// Whether a body line is code (numbered, length-checked) or a comment.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Code,
    Comment,
}

struct Writer<'a> {
    def: &'a PostDef,
    /// Output units per mm.
    scale: f64,
    ax_dec: u8,
    feed_dec: u8,
    /// Word order rank by letter.
    rank: [u8; 26],
    integer: u32,
    body: Vec<(Kind, String)>,
    words: Vec<(u8, String)>,
    canon: Vec<Move>,
    rewrites: Vec<(String, usize)>,
    /// `body` length when each toolpath section began.
    section_starts: Vec<usize>,
    /// Canon position (of the output, after rewrites).
    pos: Option<DVec3>,
    /// Position of the input canon, and whether a retract of the post left it.
    input_pos: Option<DVec3>,
    displaced: bool,
    /// What the controller holds per axis (rounded, output units, current work frame).
    held: [Option<f64>; 3],
    /// What the controller holds per axis even when `held` was forgotten on purpose
    /// (after a tool change), for arc centre offsets.
    known: [Option<f64>; 3],
    motion: Option<&'static str>,
    plane: Option<Plane>,
    feed: Option<f64>,
    in_cycle: bool,
    g98: Option<bool>,
    spindle: Option<SpindleDir>,
    rpm: f64,
    mist: bool,
    flood: bool,
    clearance_z: f64,
    spin_up: f64,
    tool_names: Vec<(u32, String)>,
    comment_budget: usize,
}

fn letter_bit(l: u8) -> u32 {
    1 << (l - b'A')
}

impl<'a> Writer<'a> {
    fn new(def: &'a PostDef, tp: &Toolpath, ctx: &PostContext) -> Self {
        let inch = def.units == OutputUnits::Inch;
        let mut rank = [u8::MAX; 26];
        for (i, l) in def.modal.word_order.iter().enumerate() {
            rank[(l.as_bytes()[0] - b'A') as usize] = i as u8;
        }
        let integer = def
            .numbers
            .integer_words
            .iter()
            .fold(0, |m, l| m | letter_bit(l.as_bytes()[0]));
        let spin_up = if def.spindle.dwell_from_machine {
            ctx.machine.map_or(0.0, |m| m.spindle.spin_up_s)
        } else {
            def.spindle.dwell_after_start
        };
        let b = tp.bounds(None);
        let clearance_z = if b.min.z <= b.max.z { b.max.z } else { 0.0 };
        let mut tool_names = Vec::new();
        for s in &tp.sections {
            if let (Some(t), Some(d)) = (s.tool, &s.tool_description) {
                if !tool_names.iter().any(|(n, _)| *n == t) {
                    tool_names.push((t, d.clone()));
                }
            }
        }
        let number_width = if def.lines.numbers {
            def.lines.number_max.to_string().len() + 1 + def.lines.word_separator.len()
        } else {
            0
        };
        let comment_budget = if def.lines.max_length > 0 {
            def.lines.max_length.saturating_sub(number_width + 2).max(8)
        } else {
            usize::MAX
        };
        Writer {
            def,
            scale: if inch { 1.0 / 25.4 } else { 1.0 },
            ax_dec: if inch {
                def.numbers.axis_decimals_inch
            } else {
                def.numbers.axis_decimals_mm
            },
            feed_dec: if inch {
                def.numbers.feed_decimals_inch
            } else {
                def.numbers.feed_decimals_mm
            },
            rank,
            integer,
            body: Vec::new(),
            words: Vec::new(),
            canon: Vec::new(),
            rewrites: Vec::new(),
            section_starts: Vec::new(),
            pos: None,
            input_pos: None,
            displaced: false,
            held: [None; 3],
            known: [None; 3],
            motion: None,
            // Controllers power up in G17; a post with XY arcs only never writes G17.
            plane: (def.arcs.planes.iter().all(|p| p == "xy")).then_some(Plane::XY),
            feed: None,
            in_cycle: false,
            g98: None,
            spindle: None,
            rpm: 0.0,
            mist: false,
            flood: false,
            clearance_z,
            spin_up,
            tool_names,
            comment_budget,
        }
    }

    fn rewrite(&mut self, what: String) {
        match self.rewrites.iter_mut().find(|(w, _)| *w == what) {
            Some((_, n)) => *n += 1,
            None => self.rewrites.push((what, 1)),
        }
    }

    /// A number as the post writes it.
    fn num(&self, v: f64, decimals: u8, letter: u8) -> String {
        let n = &self.def.numbers;
        let integer = self.integer & letter_bit(letter) != 0;
        let d = if integer { 0 } else { decimals as usize };
        let mut s = format!("{v:.d$}");
        if s.starts_with('-') && s[1..].bytes().all(|c| c == b'0' || c == b'.') {
            s.remove(0);
        }
        if integer {
            return s;
        }
        if !n.trailing_zeros && s.contains('.') {
            while s.ends_with('0') {
                s.pop();
            }
        }
        if s.ends_with('.') && !n.decimal_point {
            s.pop();
        }
        if n.decimal_point && !s.contains('.') {
            s.push('.');
        }
        if !n.leading_zero {
            if let Some(rest) = s.strip_prefix("0.") {
                s = format!(".{rest}");
            } else if let Some(rest) = s.strip_prefix("-0.") {
                s = format!("-.{rest}");
            }
            if s == "." {
                s = "0.".into();
            }
        }
        s
    }

    /// A G or M code as written (`G1` or `G01`).
    fn code(&self, c: &str) -> String {
        let b = c.as_bytes();
        if self.def.lines.two_digit_codes
            && b.len() >= 2
            && (b[0] == b'G' || b[0] == b'M')
            && b[1].is_ascii_digit()
            && !b.get(2).is_some_and(|d| d.is_ascii_digit())
        {
            format!("{}0{}", b[0] as char, &c[1..])
        } else {
            c.to_string()
        }
    }

    fn push_code(&mut self, c: &str) {
        if c.is_empty() {
            return;
        }
        for part in c.split_whitespace() {
            let l = part.as_bytes()[0].to_ascii_uppercase();
            let text = self.code(part);
            self.words.push((l, text));
        }
    }

    /// Pushes a value word and returns the value the controller will read back.
    fn push_num(&mut self, letter: u8, v: f64, decimals: u8) -> f64 {
        let s = self.num(v, decimals, letter);
        let back = s.parse::<f64>().unwrap_or(v);
        self.words.push((letter, format!("{}{s}", letter as char)));
        back
    }

    fn flush(&mut self) {
        if self.words.is_empty() {
            return;
        }
        let rank = self.rank;
        self.words.sort_by_key(|(l, _)| {
            rank.get((l.wrapping_sub(b'A')) as usize)
                .copied()
                .unwrap_or(u8::MAX)
        });
        let mut line = self
            .words
            .iter()
            .map(|(_, w)| w.as_str())
            .collect::<Vec<_>>()
            .join(&self.def.lines.word_separator);
        if self.def.lines.uppercase {
            line.make_ascii_uppercase();
        }
        self.words.clear();
        self.body.push((Kind::Code, line));
    }

    fn raw_line(&mut self, text: String) {
        let mut t = text;
        if self.def.lines.uppercase {
            t = upper_outside_comments(&t);
        }
        self.body.push((Kind::Code, t));
    }

    /// A comment line (nothing when the post writes no comments).
    fn comment(&mut self, text: &str) -> Option<String> {
        let style = self.def.lines.comment_style;
        if style == CommentStyle::None {
            return None;
        }
        let mut t = sanitize(&self.def.lines, text);
        if t.chars().count() > self.comment_budget {
            t = t.chars().take(self.comment_budget).collect();
            let max = self.def.lines.max_length;
            self.rewrite(format!("comments shortened to fit {max}-character lines"));
        }
        let line = match style {
            CommentStyle::Semicolon => format!("; {t}"),
            _ => format!("({t})"),
        };
        self.body.push((Kind::Comment, line));
        Some(t)
    }

    fn leave_cycle(&mut self) {
        if self.in_cycle {
            self.in_cycle = false;
            self.motion = None;
            self.push_code("G80");
            self.flush();
        }
    }

    fn emit(&mut self, m: &Move) -> Result<()> {
        if self.displaced && matches!(m, Move::Linear { .. } | Move::Arc { .. }) {
            // A feed move must start where the canon left the tool, not at the retract.
            if let Some(p) = self.input_pos {
                self.rewrite("rapid back to the last position after a safe retract".into());
                let here = self.pos.unwrap_or(p);
                self.straight(DVec3::new(p.x, p.y, here.z.max(p.z)), None);
                self.straight(p, None);
            }
        }
        if let Some(t) = m.target() {
            self.input_pos = Some(t);
            self.displaced = false;
        }
        match m {
            Move::Rapid { to } => self.straight(*to, None),
            Move::Linear { to, feed } => self.straight(*to, Some(*feed)),
            Move::Arc {
                to,
                center,
                plane,
                dir,
                extra_turns,
                feed,
            } => self.arc(*to, *center, *plane, *dir, *extra_turns, *feed)?,
            Move::Dwell { seconds } => self.dwell(*seconds),
            Move::Spindle { rpm, dir } => self.spindle(*rpm, *dir),
            Move::Coolant(c) => self.coolant(*c),
            Move::ToolChange { number } => self.tool_change(*number),
            Move::Stop { optional } => {
                self.push_code(if *optional { "M1" } else { "M0" });
                self.flush();
                self.canon.push(m.clone());
            }
            Move::Comment(c) => {
                if let Some(t) = self.comment(c) {
                    self.canon.push(Move::Comment(t));
                }
            }
            Move::Cycle(c) => self.cycle(c),
            Move::Probe { to, feed, kind } => self.probe(*to, *feed, *kind),
        }
        Ok(())
    }

    fn motion_word(&mut self, code: &'static str) {
        if self.def.modal.repeat_motion || self.motion != Some(code) {
            self.push_code(code);
            self.motion = Some(code);
        }
    }

    fn axis(&mut self, i: usize, v: f64, force: bool) -> bool {
        let out = v * self.scale;
        let s = self.num(out, self.ax_dec, b'X' + i as u8);
        let back = s.parse::<f64>().unwrap_or(out);
        if force || self.def.modal.repeat_axes || self.held[i] != Some(back) {
            self.push_num(b'X' + i as u8, out, self.ax_dec);
            self.held[i] = Some(back);
            self.known[i] = Some(back);
            true
        } else {
            false
        }
    }

    fn feed_word(&mut self, feed: f64) {
        let out = feed * self.scale;
        let s = self.num(out, self.feed_dec, b'F');
        let back = s.parse::<f64>().unwrap_or(out);
        if self.def.modal.repeat_feed || self.feed != Some(back) {
            self.push_num(b'F', out, self.feed_dec);
            self.feed = Some(back);
        }
    }

    fn straight(&mut self, to: DVec3, feed: Option<f64>) {
        self.leave_cycle();
        self.motion_word(if feed.is_some() { "G1" } else { "G0" });
        let mut any = false;
        for i in 0..3 {
            any |= self.axis(i, to[i], false);
        }
        if !any {
            // A move to where the tool is: still one axis word, so it is a move.
            self.axis(0, to.x, true);
        }
        if let Some(f) = feed {
            self.feed_word(f);
        }
        self.flush();
        self.canon.push(match feed {
            Some(feed) => Move::Linear { to, feed },
            None => Move::Rapid { to },
        });
        self.pos = Some(to);
    }

    /// A probing move: always written with every axis word it moves and its feed, so the
    /// line stands alone. The tool ends where the probe stopped, which only the
    /// controller knows, so the next move writes every axis again.
    fn probe(&mut self, to: DVec3, feed: f64, kind: ProbeKind) {
        self.leave_cycle();
        self.motion_word(kind.gcode());
        let mut any = false;
        for i in 0..3 {
            any |= self.axis(i, to[i], false);
        }
        if !any {
            self.axis(0, to.x, true);
        }
        self.feed_word(feed);
        self.flush();
        self.canon.push(Move::Probe { to, feed, kind });
        self.pos = Some(to);
        self.held = [None; 3];
    }

    fn arc(
        &mut self,
        to: DVec3,
        center: DVec3,
        plane: Plane,
        dir: ArcDir,
        extra_turns: u32,
        feed: f64,
    ) -> Result<()> {
        let Some(start) = self.pos else {
            return Err(Error::invalid(
                "an arc before any straight move: the post does not know where it starts",
            ));
        };
        let geo = ArcGeometry::new(start, to, center, plane, dir, extra_turns);
        let a = &self.def.arcs;
        let plane_name = match plane {
            Plane::XY => "xy",
            Plane::XZ => "xz",
            Plane::YZ => "yz",
        };
        let helical = (geo.axis_end - geo.axis_start).abs() > 1e-9;
        let why = if !a.enabled {
            Some("the controller has no arcs".to_string())
        } else if !a.planes.iter().any(|p| p == plane_name) {
            Some(format!(
                "no arcs in the {} plane",
                plane_name.to_uppercase()
            ))
        } else if helical && !a.helical {
            Some("no helical arcs".to_string())
        } else {
            None
        };
        if let Some(why) = why {
            let tol = a.linearize_tolerance;
            self.rewrite(format!("arcs linearised within {tol} mm, {why}"));
            let n = geo.segments_for(tol);
            for k in 1..=n {
                let p = if k == n {
                    to
                } else {
                    geo.point_at(k as f64 / n as f64)
                };
                self.straight(p, Some(feed));
            }
            return Ok(());
        }
        let mut max = a.max_sweep_deg.to_radians();
        if a.center == ArcCenter::Radius {
            // R fixes the centre poorly near half circles: at most a quarter per block.
            max = max.min(PI / 2.0);
        }
        let turns_native = extra_turns > 0 && a.turns && a.center != ArcCenter::Radius;
        let n = if turns_native && a.max_sweep_deg >= 360.0 {
            1
        } else {
            (geo.sweep.abs() / max - 1e-9).ceil().max(1.0) as usize
        };
        if n == 1 {
            self.arc_block(geo, to, center, plane, dir, extra_turns, feed);
            return Ok(());
        }
        let deg = max.to_degrees().round();
        self.rewrite(format!("arcs of more than {deg} degrees split into pieces"));
        let mut from = start;
        for k in 1..=n {
            let p = if k == n {
                to
            } else {
                geo.point_at(k as f64 / n as f64)
            };
            let g = ArcGeometry::new(from, p, center, plane, dir, 0);
            self.arc_block(g, p, center, plane, dir, 0, feed);
            from = p;
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn arc_block(
        &mut self,
        geo: ArcGeometry,
        to: DVec3,
        center: DVec3,
        plane: Plane,
        dir: ArcDir,
        turns: u32,
        feed: f64,
    ) {
        self.leave_cycle();
        let start = self.pos.unwrap_or(to);
        // The start as the controller holds it, before this block changes `held`.
        let held_start: [f64; 3] =
            std::array::from_fn(|i| self.known[i].unwrap_or(start[i] * self.scale));
        if self.plane != Some(plane) {
            self.push_code(match plane {
                Plane::XY => "G17",
                Plane::XZ => "G18",
                Plane::YZ => "G19",
            });
            self.plane = Some(plane);
        }
        self.motion_word(match dir {
            ArcDir::Cw => "G2",
            ArcDir::Ccw => "G3",
        });
        let (ia, ib, normal) = match plane {
            Plane::XY => (0, 1, 2),
            Plane::XZ => (0, 2, 1),
            Plane::YZ => (1, 2, 0),
        };
        self.axis(ia, to[ia], true);
        self.axis(ib, to[ib], true);
        self.axis(normal, to[normal], false);
        match self.def.arcs.center {
            ArcCenter::Incremental => {
                for i in [ia, ib] {
                    let off = center[i] * self.scale - held_start[i];
                    self.push_num(b'I' + i as u8, off, self.ax_dec);
                }
            }
            ArcCenter::Absolute => {
                for i in [ia, ib] {
                    self.push_num(b'I' + i as u8, center[i] * self.scale, self.ax_dec);
                }
            }
            ArcCenter::Radius => {
                let r = geo.radius * self.scale;
                let r = if geo.sweep.abs() > PI + 1e-12 { -r } else { r };
                self.push_num(b'R', r, self.ax_dec);
            }
        }
        if turns > 0 {
            self.words.push((b'P', format!("P{}", turns + 1)));
        }
        self.feed_word(feed);
        self.flush();
        self.canon.push(Move::Arc {
            to,
            center,
            plane,
            dir,
            extra_turns: turns,
            feed,
        });
        self.pos = Some(to);
    }

    fn dwell_words(&mut self, seconds: f64) {
        let letter = self.def.dwell.word.as_bytes()[0];
        match self.def.dwell.unit {
            DwellUnit::Milliseconds if letter != b'S' && letter != b'X' => {
                let ms = (seconds * 1000.0).round();
                self.words
                    .push((letter, format!("{}{ms:.0}", letter as char)));
            }
            _ => {
                self.push_num(letter, seconds, self.def.numbers.dwell_decimals);
            }
        }
    }

    fn dwell(&mut self, seconds: f64) {
        self.push_code("G4");
        self.dwell_words(seconds);
        self.flush();
        self.canon.push(Move::Dwell { seconds });
    }

    fn spindle(&mut self, rpm: f64, dir: Option<SpindleDir>) {
        match dir {
            Some(d) => {
                let code = match d {
                    SpindleDir::Cw => self.def.spindle.cw.clone(),
                    SpindleDir::Ccw => self.def.spindle.ccw.clone(),
                };
                let back = self.push_num(b'S', rpm, self.def.numbers.spindle_decimals);
                self.push_code(&code);
                self.flush();
                let started = self.spindle != Some(d);
                if started || back != self.rpm {
                    self.canon.push(Move::Spindle { rpm, dir });
                }
                self.spindle = Some(d);
                self.rpm = back;
                if started && self.spin_up > 0.0 {
                    let s = self.spin_up;
                    self.rewrite(format!("a {s} s dwell after each spindle start"));
                    self.dwell(s);
                }
            }
            None => {
                let off = self.def.spindle.off.clone();
                self.push_code(&off);
                self.flush();
                if self.spindle.is_some() {
                    self.canon.push(Move::Spindle {
                        rpm: 0.0,
                        dir: None,
                    });
                }
                self.spindle = None;
            }
        }
    }

    fn coolant_code(&mut self, code: String, mist: bool, flood: bool) {
        self.push_code(&code);
        self.flush();
        if (mist, flood) != (self.mist, self.flood) {
            self.mist = mist;
            self.flood = flood;
            self.canon.push(Move::Coolant(coolant_of(mist, flood)));
        }
    }

    fn coolant(&mut self, c: Coolant) {
        let codes = &self.def.coolant;
        let (mut mist, mut flood) = match c {
            Coolant::Off => (false, false),
            Coolant::Mist => (true, false),
            Coolant::Flood => (false, true),
            Coolant::MistAndFlood => (true, true),
        };
        if mist && codes.mist.is_empty() {
            mist = false;
            if !codes.flood.is_empty() {
                flood = true;
                self.rewrite(
                    "mist coolant M7 written as flood M8, the controller has no mist".into(),
                );
            } else {
                self.rewrite("mist coolant left out, the controller has none".into());
            }
        }
        if flood && self.def.coolant.flood.is_empty() {
            flood = false;
            self.rewrite("flood coolant left out, the controller has none".into());
        }
        let codes = self.def.coolant.clone();
        let turn_off = (self.mist && !mist) || (self.flood && !flood) || (!mist && !flood);
        if turn_off && !codes.off.is_empty() {
            self.coolant_code(codes.off, false, false);
        }
        if mist && !self.mist {
            let f = self.flood;
            self.coolant_code(codes.mist, true, f);
        }
        if flood && !self.flood {
            let m = self.mist;
            self.coolant_code(codes.flood, m, true);
        }
    }

    /// The safe retract of the post's style.
    fn retract(&mut self) {
        self.leave_cycle();
        let p = self.pos.unwrap_or(DVec3::ZERO);
        match self.def.retract.style {
            RetractStyle::None => return,
            RetractStyle::Clearance => {
                let z = self.clearance_z.max(p.z);
                let to = DVec3::new(p.x, p.y, z);
                if self.pos.is_some() {
                    self.straight(to, None);
                } else {
                    // Where the tool is is unknown: move Z only.
                    self.motion_word("G0");
                    self.axis(2, z, true);
                    self.flush();
                    self.canon.push(Move::Rapid { to });
                    self.pos = Some(to);
                }
                self.displaced = self.input_pos.is_some_and(|p| p != to);
                return;
            }
            RetractStyle::G53 => {
                self.push_code("G53 G0");
                self.words.push((b'Z', "Z0".into()));
                self.flush();
                self.motion = Some("G0");
            }
            RetractStyle::G28 => {
                self.push_code("G91 G28");
                self.words
                    .push((b'Z', format!("Z{}", self.num(0.0, 0, b'Z'))));
                self.flush();
                self.push_code("G90");
                self.flush();
            }
        }
        // Machine Z zero, seen from work coordinates whose offset the post cannot know:
        // the next move writes its Z again.
        let to = DVec3::new(p.x, p.y, 0.0);
        self.held[2] = None;
        self.known[2] = Some(0.0);
        self.canon.push(Move::Rapid { to });
        self.pos = Some(to);
        self.displaced = self.input_pos.is_some_and(|p| p != to);
    }

    fn tool_change(&mut self, n: u32) {
        let name = self
            .tool_names
            .iter()
            .find(|(t, _)| *t == n)
            .map_or(String::new(), |(_, d)| d.clone());
        if self.def.retract.at_tool_change {
            self.retract();
        }
        self.leave_cycle();
        let value = |k: &str| match k {
            "tool" => Some(n.to_string()),
            "tool_name" => Some(name.clone()),
            _ => None,
        };
        if self.def.tool_change.native {
            for t in self.def.tool_change.block.clone() {
                let line = t.render(&value);
                let parts: Vec<String> = line.split_whitespace().map(|p| self.code(p)).collect();
                self.raw_line(parts.join(&self.def.lines.word_separator));
            }
            self.canon.push(Move::ToolChange { number: n });
        } else {
            self.rewrite(format!(
                "tool changes M6 replaced by spindle stop, a message and {}",
                self.def.tool_change.pause
            ));
            if self.spindle.is_some() {
                self.spindle(0.0, None);
            }
            let msg = self.def.tool_change.message.render(&value);
            if let Some(t) = self.comment(&msg) {
                self.canon.push(Move::Comment(t));
            }
            let pause = self.def.tool_change.pause.clone();
            self.push_code(&pause);
            self.flush();
            self.canon.push(Move::Stop {
                optional: pause.trim().eq_ignore_ascii_case("M1"),
            });
        }
        // The change may move the machine: write the whole position again.
        self.held = [None; 3];
    }

    fn cycle(&mut self, c: &DrillCycle) {
        let (code, name) = match c.kind {
            CycleKind::Simple => ("G81", "G81"),
            CycleKind::Dwell { .. } => ("G82", "G82"),
            CycleKind::Peck { .. } => ("G83", "G83"),
            CycleKind::ChipBreak { .. } => ("G73", "G73"),
        };
        let start = self.pos.unwrap_or(DVec3::new(c.at.x, c.at.y, c.clear_z));
        let g98 = (c.end_z - c.clear_z).abs() < 1e-9;
        let native = self.def.cycles.native.iter().any(|n| n == code)
            && c.clear_z >= c.retract_z
            && c.retract_z > c.bottom_z
            && (g98 || (c.end_z - c.retract_z).abs() < 1e-9);
        if !native {
            self.rewrite(format!("drilling cycles {name} expanded into G0/G1 moves"));
            for m in expand_cycle(c, start) {
                match m {
                    Move::Rapid { to } => self.straight(to, None),
                    Move::Linear { to, feed } => self.straight(to, Some(feed)),
                    Move::Dwell { seconds } => self.dwell(seconds),
                    _ => {}
                }
            }
            return;
        }
        // A native cycle starts from its initial level: bring Z there first.
        let held_z = self.held[2];
        let clear_out = self.num(c.clear_z * self.scale, self.ax_dec, b'Z');
        if self.pos.is_none() || held_z != clear_out.parse().ok() {
            if start.z > c.clear_z + 1e-9 {
                self.rewrite(
                    "tool brought down to a cycle's clearance level before the hole".into(),
                );
            }
            self.straight(DVec3::new(start.x, start.y, c.clear_z), None);
        }
        if self.plane != Some(Plane::XY) {
            self.push_code("G17");
            self.plane = Some(Plane::XY);
        }
        if self.g98 != Some(g98) {
            self.push_code(if g98 { "G98" } else { "G99" });
            self.g98 = Some(g98);
        }
        if self.def.modal.repeat_motion || self.motion != Some(code) || !self.in_cycle {
            self.push_code(code);
            self.motion = Some(code);
        }
        self.axis(0, c.at.x, false);
        self.axis(1, c.at.y, false);
        self.push_num(b'Z', c.bottom_z * self.scale, self.ax_dec);
        self.push_num(b'R', c.retract_z * self.scale, self.ax_dec);
        match c.kind {
            CycleKind::Peck { peck, .. } | CycleKind::ChipBreak { peck, .. } => {
                self.push_num(b'Q', peck * self.scale, self.ax_dec);
            }
            CycleKind::Dwell { seconds } => {
                let letter = b'P';
                match self.def.dwell.unit {
                    DwellUnit::Milliseconds => {
                        let ms = (seconds * 1000.0).round();
                        self.words.push((letter, format!("P{ms:.0}")));
                    }
                    DwellUnit::Seconds => {
                        self.push_num(letter, seconds, self.def.numbers.dwell_decimals);
                    }
                }
            }
            CycleKind::Simple => {}
        }
        self.feed_word(c.feed);
        self.flush();
        self.in_cycle = true;
        let z = c.end_z * self.scale;
        self.held[2] = self.num(z, self.ax_dec, b'Z').parse().ok();
        self.known[2] = self.held[2];
        self.canon.push(Move::Cycle(*c));
        self.pos = Some(DVec3::new(c.at.x, c.at.y, c.end_z));
    }

    fn finish(mut self, tp: &Toolpath, post: &Post, ctx: &PostContext) -> Result<Posted> {
        if self.def.retract.at_end && self.pos.is_some() {
            self.retract();
        }
        self.leave_cycle();
        let def = self.def;
        let inch = def.units == OutputUnits::Inch;
        let scale = self.scale;
        let dec = self.ax_dec;
        let number = def.program.number.unwrap_or(1);
        let number_s = format!("{number:0w$}", w = def.program.number_digits as usize);
        let bounds = tp.bounds(None);
        let bounds_s = if bounds.min.x <= bounds.max.x {
            let f = |v: f64| self.num(v * scale, dec, b'X');
            format!(
                "X{}:{} Y{}:{} Z{}:{}",
                f(bounds.min.x),
                f(bounds.max.x),
                f(bounds.min.y),
                f(bounds.max.y),
                f(bounds.min.z),
                f(bounds.max.z)
            )
        } else {
            "empty".into()
        };
        let rapid = ctx.machine.map_or(5000.0, |m| m.rapid_rate());
        let secs = ctx
            .estimated_time_s
            .unwrap_or_else(|| tp.naive_time(None, rapid))
            .round() as u64;
        let time_s = format!("{}:{:02}:{:02}", secs / 3600, secs / 60 % 60, secs % 60);
        let tools_s = if self.tool_names.is_empty() {
            let used = tp.tools_used();
            if used.is_empty() {
                "none".to_string()
            } else {
                used.iter()
                    .map(|t| format!("T{t}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        } else {
            self.tool_names
                .iter()
                .map(|(t, d)| format!("T{t} {d}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let date = ctx.date.clone().unwrap_or_else(today);
        let machine = ctx
            .machine
            .map_or("unspecified".to_string(), |m| m.name.clone());
        let value = |k: &str| -> Option<String> {
            Some(match k {
                "program" => ctx.program.clone(),
                "date" => date.clone(),
                "machine" => machine.clone(),
                "post" => format!("{} ({})", def.name, post.id),
                "tools" => tools_s.clone(),
                "bounds" => bounds_s.clone(),
                "time" => time_s.clone(),
                "units" => if inch { "G20" } else { "G21" }.to_string(),
                "units_name" => if inch { "inch" } else { "mm" }.to_string(),
                "number" => number_s.clone(),
                _ => return None,
            })
        };
        // Header: comments, then the rewrites, then code.
        let body = std::mem::take(&mut self.body);
        for t in &def.program.header_comments {
            self.comment(&t.render(&value));
        }
        let rewrites: Vec<String> = self
            .rewrites
            .iter()
            .map(|(w, n)| format!("{n} x {w}"))
            .collect();
        if !rewrites.is_empty() {
            self.comment(&format!("rewrites by this post ({}):", post.id));
            for r in &rewrites {
                self.comment(r);
            }
        }
        for t in &def.program.header {
            self.raw_line(t.render(&value));
        }
        let header = std::mem::take(&mut self.body);
        for t in &def.program.footer {
            self.raw_line(t.render(&value));
        }
        let footer = std::mem::take(&mut self.body);
        // Assemble with numbers and the line-length limit.
        let eol = def.lines.end_of_line.as_str();
        let mut text = String::new();
        let mut lines = 0;
        if def.program.percent {
            text.push('%');
            text.push_str(eol);
            lines += 1;
        }
        if def.program.number.is_some() {
            let l = def.program.number_line.render(&|k| match k {
                "number" => Some(number_s.clone()),
                "program" => Some(sanitize(&def.lines, &ctx.program)),
                _ => None,
            });
            text.push_str(&l);
            text.push_str(eol);
            lines += 1;
        }
        let mut n = def.lines.number_start;
        // Body index of each section's first line → its line in the text.
        let mut section_lines = Vec::with_capacity(self.section_starts.len());
        let body_at = |i: usize| i.checked_sub(header.len()).filter(|&b| b < body.len());
        for (i, (kind, line)) in header.iter().chain(&body).chain(&footer).enumerate() {
            if line.is_empty() {
                continue;
            }
            if let Some(b) = body_at(i) {
                while section_lines.len() < self.section_starts.len()
                    && self.section_starts[section_lines.len()] <= b
                {
                    section_lines.push(lines + 1);
                }
            }
            let start = text.len();
            if def.lines.numbers && *kind == Kind::Code {
                text.push('N');
                text.push_str(&n.to_string());
                text.push_str(&def.lines.word_separator);
                n = n.saturating_add(def.lines.number_step);
                if n > def.lines.number_max {
                    n = def.lines.number_start;
                }
            }
            text.push_str(line);
            let len = text.len() - start;
            if def.lines.max_length > 0 && len > def.lines.max_length {
                return Err(Error::invalid(format!(
                    "line {} of the program is {len} characters, more than the {} the \
                     controller takes: `{}`",
                    lines + 1,
                    def.lines.max_length,
                    &text[start..]
                ))
                .hint("shorten the post's templates or use fewer decimals"));
            }
            text.push_str(eol);
            lines += 1;
        }
        if def.program.percent {
            text.push('%');
            text.push_str(eol);
            lines += 1;
        }
        // Sections that wrote nothing of their own begin where the footer does.
        while section_lines.len() < self.section_starts.len() {
            section_lines.push(lines + 1);
        }
        Ok(Posted {
            text,
            rewrites,
            canon: self.canon,
            lines,
            section_lines,
            section_names: tp.sections.iter().map(|s| s.name.clone()).collect(),
        })
    }
}

fn coolant_of(mist: bool, flood: bool) -> Coolant {
    match (mist, flood) {
        (false, false) => Coolant::Off,
        (true, false) => Coolant::Mist,
        (false, true) => Coolant::Flood,
        (true, true) => Coolant::MistAndFlood,
    }
}

/// A comment's text as the post may write it.
fn sanitize(l: &Lines, text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for ch in text.chars() {
        if l.comment_strip.contains(ch)
            || (l.comment_style == CommentStyle::Parentheses && (ch == '(' || ch == ')'))
        {
            continue;
        }
        let ch = if ch.is_control() {
            ' '
        } else if l.comment_ascii && !ch.is_ascii() {
            '_'
        } else {
            ch
        };
        out.push(if l.comment_uppercase {
            ch.to_ascii_uppercase()
        } else {
            ch
        });
    }
    out.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Upper case outside `( )` and after `;`.
fn upper_outside_comments(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut depth = 0;
    let mut rest = false;
    for ch in s.chars() {
        match ch {
            '(' if !rest => depth += 1,
            ')' if !rest && depth > 0 => depth -= 1,
            ';' if depth == 0 => rest = true,
            _ => {}
        }
        out.push(if depth == 0 && !rest {
            ch.to_ascii_uppercase()
        } else {
            ch
        });
    }
    out
}

/// Today's date (UTC) as YYYY-MM-DD.
fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (y, m, d) = civil_from_days(secs.div_euclid(86400));
    format!("{y:04}-{m:02}-{d:02}")
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(19_723), (2024, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }

    #[test]
    fn numbers_in_each_style() {
        let mut def = PostDef::default();
        let tp = Toolpath::default();
        let ctx = PostContext::default();
        let w = Writer::new(&def, &tp, &ctx);
        assert_eq!(w.num(1.5, 3, b'X'), "1.5");
        assert_eq!(w.num(-0.0001, 3, b'X'), "0");
        assert_eq!(w.num(10.0, 3, b'X'), "10");
        assert_eq!(w.num(3.7, 3, b'T'), "4");
        def.numbers.decimal_point = true;
        def.numbers.leading_zero = false;
        let w = Writer::new(&def, &tp, &ctx);
        assert_eq!(w.num(10.0, 3, b'X'), "10.");
        assert_eq!(w.num(0.5, 3, b'X'), ".5");
        assert_eq!(w.num(-0.25, 3, b'X'), "-.25");
        assert_eq!(w.num(0.0, 3, b'X'), "0.");
        def.numbers.trailing_zeros = true;
        def.numbers.leading_zero = true;
        let w = Writer::new(&def, &tp, &ctx);
        assert_eq!(w.num(1.5, 3, b'X'), "1.500");
        assert_eq!(w.num(2.0, 0, b'F'), "2.");
    }

    #[test]
    fn comments_are_sanitized() {
        let l = Lines {
            comment_strip: "()!?~".into(),
            ..Lines::default()
        };
        assert_eq!(sanitize(&l, " T1 (6 mm) ø flat! "), "T1 6 mm _ flat");
        assert_eq!(
            upper_outside_comments("g0 x1 (keep) ; rest"),
            "G0 X1 (keep) ; rest"
        );
    }
}
