//! The modal RS274/NGC interpreter: one block at a time, following the modal groups and
//! the order of execution of RS274/NGC (comment, feed mode, F, S, T, M6, spindle,
//! coolant, dwell, plane, units, length offset, work offset, distance modes, retract
//! mode, G10/G28/G30/G92, motion, stop). A block is checked completely before anything
//! changes: a rejected line leaves the state as it was, as a controller does.

mod comp;
mod grbl;
mod spline;

pub use comp::{CompSide, CutterMode};
use comp::{CutterComp, Released};

use super::lex::{parse_line, Block, LexRules};
use super::{Diagnostic, Dialect, GrblError, Options};
use crate::toolpath::{
    expand_cycle, ArcDir, ArcGeometry, Coolant, CycleKind, DrillCycle, Move, Plane, ProbeKind,
    SpindleDir,
};
use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// The active motion mode (modal group 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Motion {
    /// G0.
    Rapid,
    /// G1.
    Linear,
    /// G2.
    CwArc,
    /// G3.
    CcwArc,
    /// G38.2 … G38.5; the code times ten (382 …).
    Probe(u16),
    /// G73, G81 … G89; the code times ten (730, 810 …).
    Cycle(u16),
    /// G5, G5.1, G5.2 (a NURBS block open) and G5.3 (just closed); the code times ten.
    Spline(u16),
    /// G80: no motion mode.
    None,
}

/// Length units (G20/G21).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Units {
    Mm,
    Inch,
}

impl Units {
    /// Millimetres per unit.
    pub fn scale(self) -> f64 {
        match self {
            Units::Mm => 1.0,
            Units::Inch => 25.4,
        }
    }
}

/// Distance mode (G90/G91, or G90.1/G91.1 for arc centres).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Distance {
    Absolute,
    Incremental,
}

/// Feed rate mode (G93/G94/G95).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FeedMode {
    /// G94: units per minute.
    PerMinute,
    /// G93: the F word is 1/minutes for this block.
    InverseTime,
    /// G95: units per spindle revolution.
    PerRevolution,
}

/// Canned-cycle retract mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RetractMode {
    /// G98: back to the level the tool was at.
    Initial,
    /// G99: back to the R plane.
    RPlane,
}

/// The modal state of the interpreter: everything a sender needs to rebuild on resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Tool tip in canon (mm, the program's starting work frame).
    pub position: DVec3,
    pub motion: Motion,
    pub plane: Plane,
    pub units: Units,
    pub distance: Distance,
    /// G90.1/G91.1 (IJK absolute or incremental).
    pub arc_distance: Distance,
    pub feed_mode: FeedMode,
    /// Feed (mm/min, or mm/rev in G95) once set.
    pub feed: Option<f64>,
    /// Active work offset: 0 = G54 … 5 = G59, 6…8 = G59.1…G59.3.
    pub work_offset: usize,
    /// Machine coordinates of each work offset's zero.
    pub work_offsets: [DVec3; 9],
    /// G92 offset and whether it applies.
    pub g92: DVec3,
    pub g92_active: bool,
    /// Tool length offset in force (mm along Z).
    pub tool_length: f64,
    /// Cutter radius compensation in force (G41/G42 and the radius), `None` after G40.
    pub cutter: Option<CutterMode>,
    /// Tool in the spindle (after M6) and the tool selected by the last T word.
    pub tool: Option<u32>,
    pub selected_tool: Option<u32>,
    pub spindle: Option<SpindleDir>,
    pub spindle_rpm: f64,
    pub mist: bool,
    pub flood: bool,
    pub retract: RetractMode,
    /// Sticky canned-cycle words as written (mm; seconds for P).
    pub cycle_r: Option<f64>,
    pub cycle_z: Option<f64>,
    pub cycle_q: Option<f64>,
    pub cycle_p: Option<f64>,
    /// G28 and G30 positions (machine coordinates).
    pub home: [DVec3; 2],
    /// M2/M30 was read.
    pub ended: bool,
    /// The last G5's end tangent and an open G5.2 block.
    #[serde(skip)]
    pub spline: super::spline::SplineState,
}

impl State {
    fn new(o: &Options) -> State {
        State {
            position: o.start,
            motion: if o.dialect == Dialect::LinuxCnc {
                Motion::None
            } else {
                Motion::Rapid
            },
            plane: Plane::XY,
            units: Units::Mm,
            distance: Distance::Absolute,
            arc_distance: Distance::Incremental,
            feed_mode: FeedMode::PerMinute,
            feed: None,
            work_offset: 0,
            work_offsets: o.work_offsets,
            g92: DVec3::ZERO,
            g92_active: false,
            tool_length: 0.0,
            cutter: None,
            tool: None,
            selected_tool: None,
            spindle: None,
            spindle_rpm: 0.0,
            mist: false,
            flood: false,
            retract: RetractMode::Initial,
            cycle_r: None,
            cycle_z: None,
            cycle_q: None,
            cycle_p: None,
            home: [DVec3::ZERO; 2],
            ended: false,
            spline: Default::default(),
        }
    }

    /// `*self = src.clone()` in place, with no temporary state copied over (the
    /// interpreter does this once a block).
    fn copy_from(&mut self, src: &State) {
        // Destructured, so that a field added to `State` must be added here too.
        let State {
            position,
            motion,
            plane,
            units,
            distance,
            arc_distance,
            feed_mode,
            feed,
            work_offset,
            work_offsets,
            g92,
            g92_active,
            tool_length,
            cutter,
            tool,
            selected_tool,
            spindle,
            spindle_rpm,
            mist,
            flood,
            retract,
            cycle_r,
            cycle_z,
            cycle_q,
            cycle_p,
            home,
            ended,
            spline,
        } = src;
        self.position = *position;
        self.motion = *motion;
        self.plane = *plane;
        self.units = *units;
        self.distance = *distance;
        self.arc_distance = *arc_distance;
        self.feed_mode = *feed_mode;
        self.feed = *feed;
        self.work_offset = *work_offset;
        self.work_offsets = *work_offsets;
        self.g92 = *g92;
        self.g92_active = *g92_active;
        self.tool_length = *tool_length;
        self.cutter = *cutter;
        self.tool = *tool;
        self.selected_tool = *selected_tool;
        self.spindle = *spindle;
        self.spindle_rpm = *spindle_rpm;
        self.mist = *mist;
        self.flood = *flood;
        self.retract = *retract;
        self.cycle_r = *cycle_r;
        self.cycle_z = *cycle_z;
        self.cycle_q = *cycle_q;
        self.cycle_p = *cycle_p;
        self.home = *home;
        self.ended = *ended;
        let super::spline::SplineState { last_g5_pq, nurbs } = spline;
        self.spline.last_g5_pq = *last_g5_pq;
        self.spline.nurbs.clone_from(nurbs);
    }

    /// The coolant state as canon.
    pub fn coolant(&self) -> Coolant {
        match (self.mist, self.flood) {
            (false, false) => Coolant::Off,
            (true, false) => Coolant::Mist,
            (false, true) => Coolant::Flood,
            (true, true) => Coolant::MistAndFlood,
        }
    }

    /// G-code words that put a fresh controller into this modal state (units, distance
    /// modes, plane, feed mode, work offset, feed, spindle, coolant), e.g. for a sender
    /// resuming a job in the middle. Positions are not included.
    pub fn restore_block(&self) -> String {
        let mut s = String::new();
        s.push_str(match self.units {
            Units::Mm => "G21",
            Units::Inch => "G20",
        });
        s.push_str(match self.plane {
            Plane::XY => " G17",
            Plane::XZ => " G18",
            Plane::YZ => " G19",
        });
        s.push_str(match self.distance {
            Distance::Absolute => " G90",
            Distance::Incremental => " G91",
        });
        s.push_str(match self.feed_mode {
            FeedMode::PerMinute => " G94",
            FeedMode::InverseTime => " G93",
            FeedMode::PerRevolution => " G95",
        });
        s.push_str(match self.work_offset {
            0 => " G54",
            1 => " G55",
            2 => " G56",
            3 => " G57",
            4 => " G58",
            5 => " G59",
            6 => " G59.1",
            7 => " G59.2",
            _ => " G59.3",
        });
        if let Some(f) = self.feed {
            s.push_str(&format!(" F{}", format_number(f / self.units.scale())));
        }
        if let Some(t) = self.tool {
            s.push_str(&format!(" T{t}"));
        }
        s.push_str(&format!(" S{}", format_number(self.spindle_rpm)));
        s.push_str(match self.spindle {
            Some(SpindleDir::Cw) => " M3",
            Some(SpindleDir::Ccw) => " M4",
            None => " M5",
        });
        s.push_str(match self.coolant() {
            Coolant::Off => " M9",
            Coolant::Mist => " M7",
            Coolant::Flood => " M8",
            Coolant::MistAndFlood => " M7 M8",
        });
        s
    }

    /// Offset from the program's work coordinates of the moment to canon (without the
    /// tool length offset, which moves the tip, not the frame).
    pub(crate) fn shift(&self, base: DVec3) -> DVec3 {
        let g92 = if self.g92_active {
            self.g92
        } else {
            DVec3::ZERO
        };
        self.work_offsets[self.work_offset] + g92 - base
    }
}

/// `x.round()` (halves away from zero) without the call into libm that `f64::round`
/// is on a baseline x86-64 target, for the values G and M words have: for `0 <= x <
/// 2^52` truncation is exact and so is `x - t`, the fraction it compares with one half
/// (the sign is copied back for `-0.0`).
#[inline]
fn round_half_away(x: f64) -> f64 {
    if (0.0..4_503_599_627_370_496.0).contains(&x) {
        let t = x as u64 as f64;
        let r = if x - t >= 0.5 { t + 1.0 } else { t };
        r.copysign(x)
    } else {
        x.round()
    }
}

/// A number as a G-code word wants it: at most 4 decimals, no trailing zeros, no `-0`.
pub fn format_number(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

// Modal groups of G codes (index into `Gathered::g`).
const G_NONMODAL: usize = 0;
const G_MOTION: usize = 1;
const G_PLANE: usize = 2;
const G_DISTANCE: usize = 3;
const G_ARC_DISTANCE: usize = 4;
const G_FEED_MODE: usize = 5;
const G_UNITS: usize = 6;
const G_CUTTER: usize = 7;
const G_LENGTH: usize = 8;
const G_RETRACT: usize = 9;
const G_WCS: usize = 10;
const G_PATH: usize = 11;
const G_SPINDLE_MODE: usize = 12;
const G_GROUPS: usize = 13;

// M groups.
const M_STOP: usize = 0;
const M_TOOL: usize = 1;
const M_SPINDLE: usize = 2;
const M_COOLANT: usize = 3;
const M_OVERRIDE: usize = 4;
const M_GROUPS: usize = 5;

fn g_group(code: u16) -> Option<usize> {
    Some(match code {
        0 | 10 | 20 | 30 | 50..=53 | 382..=385 | 800 | 730 | 810 | 820 | 830 | 850 | 860 | 890 => {
            G_MOTION
        }
        40 | 100 | 280 | 281 | 300 | 301 | 530 | 920..=923 => G_NONMODAL,
        170 | 180 | 190 => G_PLANE,
        900 | 910 => G_DISTANCE,
        901 | 911 => G_ARC_DISTANCE,
        930 | 940 | 950 => G_FEED_MODE,
        200 | 210 => G_UNITS,
        400 | 410 | 411 | 420 | 421 => G_CUTTER,
        430 | 431 | 432 | 490 => G_LENGTH,
        980 | 990 => G_RETRACT,
        540 | 550 | 560 | 570 | 580 | 590 | 591 | 592 | 593 => G_WCS,
        610 | 611 | 640 => G_PATH,
        960 | 970 => G_SPINDLE_MODE,
        _ => return None,
    })
}

fn m_group(code: u16) -> Option<usize> {
    Some(match code {
        0 | 1 | 2 | 30 | 60 => M_STOP,
        6 => M_TOOL,
        3..=5 => M_SPINDLE,
        7..=9 => M_COOLANT,
        48 | 49 => M_OVERRIDE,
        _ => return None,
    })
}

/// What each dialect accepts beyond the common core.
#[derive(Debug, Clone, Copy)]
struct Rules {
    grbl: bool,
    cycles: bool,
    m6: bool,
    mist: bool,
    g43_h: bool,
    g59_x: bool,
    g90_1: bool,
    arc_turns: bool,
    percent: bool,
    /// Axis words without a decimal point count in 1/1000 mm (1/10000 in).
    fanuc_integers: bool,
    /// `G4 P`: 0 seconds, 1 milliseconds, 2 ms without decimal point (Haas).
    dwell_p: u8,
    /// `G4 S` (seconds) and `G4 X` (seconds, Fanuc) accepted.
    dwell_s: bool,
    dwell_x: bool,
    unknown_m_warn: bool,
    cycle_repeat_k: bool,
    /// M2/M30 end the program: what follows is not run (LinuxCNC, Fanuc). Grbl executes
    /// whatever the sender sends after it.
    ends_program: bool,
    /// How two G codes of one modal group on a line are read.
    same_group: SameGroup,
    /// An IJK arc with no end point in its plane is a full circle (LinuxCNC's "full
    /// circles": offsets and no axis words; Fanuc: X, Y omitted). Grbl needs axis words.
    full_circle_ijk: bool,
    /// The block-delete switch exists (Grbl 1.1 ignores `/`).
    block_delete_switch: bool,
    /// G41/G42 cutter radius compensation (G41.1/G42.1 and G43.2 with `linuxcnc`).
    cutter_comp: bool,
    /// LinuxCNC's own codes: G41.1/G42.1 (diameter in D) and G43.2.
    linuxcnc_codes: bool,
    /// G5/G5.1 splines and G5.2/G5.3 NURBS (LinuxCNC).
    splines: bool,
}

/// How a controller reads two G codes of one modal group on one line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SameGroup {
    /// Always an error (Grbl: `error:21`).
    Error,
    /// An error, except that G80 beside another motion code yields to it (LinuxCNC's
    /// `read_g` in `interp_read.cc`: `N1 G0 G17 G21 G40 G49 G80 G90` runs as G0).
    G80Yields,
    /// The last one of the group counts (Fanuc: "only the last G code specified is
    /// valid"); non-modal codes stay an error.
    LastWins,
}

impl Rules {
    fn of(d: Dialect) -> Rules {
        let base = Rules {
            grbl: false,
            cycles: true,
            m6: true,
            mist: true,
            g43_h: true,
            g59_x: true,
            g90_1: true,
            arc_turns: true,
            percent: true,
            fanuc_integers: false,
            dwell_p: 0,
            dwell_s: false,
            dwell_x: false,
            unknown_m_warn: false,
            cycle_repeat_k: false,
            ends_program: true,
            same_group: SameGroup::G80Yields,
            full_circle_ijk: true,
            block_delete_switch: true,
            cutter_comp: true,
            linuxcnc_codes: matches!(d, Dialect::Generic | Dialect::LinuxCnc),
            splines: true,
        };
        let grbl = Rules {
            grbl: true,
            cycles: false,
            m6: false,
            mist: false,
            g43_h: false,
            g59_x: false,
            g90_1: false,
            arc_turns: false,
            percent: false,
            ends_program: false,
            same_group: SameGroup::Error,
            full_circle_ijk: false,
            cutter_comp: false,
            linuxcnc_codes: false,
            ..base
        };
        match d {
            Dialect::Generic | Dialect::LinuxCnc => base,
            Dialect::Mach3 => Rules {
                splines: false,
                ..base
            },
            Dialect::Grbl => Rules {
                block_delete_switch: false,
                ..grbl
            },
            Dialect::GrblHal => Rules {
                cycles: true,
                m6: true,
                mist: true,
                g43_h: true,
                ..grbl
            },
            Dialect::FluidNc => Rules {
                m6: true,
                mist: true,
                ..grbl
            },
            Dialect::Fanuc => Rules {
                // G05.1 is Fanuc's AI contour control, not a spline.
                splines: false,
                fanuc_integers: true,
                dwell_p: 1,
                dwell_x: true,
                arc_turns: false,
                g90_1: false,
                cycle_repeat_k: true,
                same_group: SameGroup::LastWins,
                ..base
            },
            Dialect::Haas => Rules {
                splines: false,
                dwell_p: 2,
                dwell_x: true,
                arc_turns: false,
                g90_1: false,
                cycle_repeat_k: true,
                same_group: SameGroup::LastWins,
                ..base
            },
            Dialect::Marlin | Dialect::Smoothieware => Rules {
                cycles: false,
                m6: false,
                g43_h: false,
                g59_x: d == Dialect::Marlin,
                percent: false,
                arc_turns: false,
                dwell_p: 1,
                dwell_s: true,
                unknown_m_warn: d == Dialect::Marlin,
                ends_program: false,
                cutter_comp: false,
                splines: false,
                ..base
            },
        }
    }
    fn g_supported(&self, code: u16) -> bool {
        if self.grbl {
            let core = matches!(
                code,
                0 | 10
                    | 20
                    | 30
                    | 40
                    | 100
                    | 170
                    | 180
                    | 190
                    | 200
                    | 210
                    | 280
                    | 281
                    | 300
                    | 301
                    | 382
                    ..=385
                        | 400
                        | 431
                        | 490
                        | 530
                        | 540
                        | 550
                        | 560
                        | 570
                        | 580
                        | 590
                        | 610
                        | 800
                        | 900
                        | 910
                        | 911
                        | 920
                        | 921
                        | 930
                        | 940
            );
            let extra = matches!(code, 730 | 810 | 820 | 830 | 850 | 860 | 890 | 980 | 990)
                && self.cycles
                || code == 430 && self.g43_h;
            return core || extra;
        }
        if !self.cycles && matches!(code, 730 | 810..=890 | 980 | 990) {
            return false;
        }
        if !self.g90_1 && code == 901 {
            return false;
        }
        if !self.g59_x && matches!(code, 591..=593) {
            return false;
        }
        if !self.g43_h && code == 430 {
            return false;
        }
        if matches!(code, 410 | 420) {
            return self.cutter_comp;
        }
        if matches!(code, 411 | 421 | 432) {
            return self.cutter_comp && self.linuxcnc_codes;
        }
        if !self.splines && (50..=53).contains(&code) {
            return false;
        }
        !matches!(code, 950 | 960)
    }
}

/// One value word of a block with its column and whether it had a decimal point.
#[derive(Debug, Clone, Copy)]
struct Val {
    v: f64,
    col: u32,
    point: bool,
}

/// A block sorted into modal groups and value words.
struct Gathered {
    g: [Option<(u16, u32)>; G_GROUPS],
    m: [Option<(u16, u32)>; M_GROUPS],
    /// A second coolant M code (M7 with M8).
    m_coolant2: Option<u16>,
    /// Value words by letter (A = 0).
    vals: [Option<Val>; 26],
    /// Bit `i` set: letter `A + i` was put into `vals` (it may have been taken since), so
    /// the check for unused words visits only the letters the block has.
    present: u32,
    motion_code_col: Option<u32>,
    /// The N word (read by the Grbl dialect, which checks its range).
    n: Option<Val>,
    /// Which command owns the axis words, as Grbl tracks it word by word.
    axis_command: grbl::AxisCommand,
}

impl Gathered {
    fn empty() -> Self {
        Gathered {
            g: [None; G_GROUPS],
            m: [None; M_GROUPS],
            m_coolant2: None,
            vals: [None; 26],
            present: 0,
            motion_code_col: None,
            n: None,
            axis_command: grbl::AxisCommand::None,
        }
    }
    fn val(&self, l: u8) -> Option<Val> {
        self.vals[(l - b'A') as usize]
    }
    /// Takes a word out of the block (it counts as used).
    fn take(&mut self, l: u8) -> Option<Val> {
        self.vals[(l - b'A') as usize].take()
    }
    /// Puts value word `l` into the block (the caller has checked it is not there yet).
    fn put(&mut self, l: u8, v: Val) {
        self.vals[(l - b'A') as usize] = Some(v);
        self.present |= 1 << (l - b'A');
    }
    fn has_axes(&self) -> bool {
        self.vals[(b'X' - b'A') as usize].is_some()
            || self.vals[(b'Y' - b'A') as usize].is_some()
            || self.vals[(b'Z' - b'A') as usize].is_some()
    }
    fn first_axis_col(&self) -> u32 {
        [b'X', b'Y', b'Z']
            .iter()
            .filter_map(|l| self.val(*l).map(|v| v.col))
            .min()
            .unwrap_or(1)
    }
}

/// The streaming interpreter. See the [module documentation](super).
#[derive(Debug, Clone)]
pub struct Interpreter {
    options: Options,
    rules: Rules,
    lex: LexRules,
    state: Box<State>,
    /// The state a block runs on before it is accepted (see `run_block`), kept between
    /// lines so that no line allocates it.
    spare: Option<Box<State>>,
    block: Block,
    warnings: Vec<Diagnostic>,
    warned_rotary: bool,
    warned_after_end: bool,
    warned_integer: bool,
    /// Where the program ended (M2/M30 or the closing `%`) and by what.
    ended_at: Option<(u32, &'static str)>,
    /// The first line with anything on it was a `%`: the next `%` ends the program.
    percent_open: bool,
    /// A line with words or a `%` has been read.
    started: bool,
    /// Cutter radius compensation: the move held back until the next one.
    comp: CutterComp,
    /// Source lines of the moves the last call appended, when some are earlier lines'.
    move_lines: Vec<u32>,
}

type R<T> = Result<T, Diagnostic>;

impl Interpreter {
    /// A fresh interpreter (modal state as after power-on).
    pub fn new(options: Options) -> Self {
        let rules = Rules::of(options.dialect);
        let lex = LexRules::of(options.dialect);
        Interpreter {
            state: Box::new(State::new(&options)),
            spare: None,
            options,
            rules,
            lex,
            block: Block::default(),
            warnings: Vec::new(),
            warned_rotary: false,
            warned_after_end: false,
            warned_integer: false,
            ended_at: None,
            percent_open: false,
            started: false,
            comp: CutterComp::default(),
            move_lines: Vec::new(),
        }
    }

    /// The options it was made with.
    pub fn options(&self) -> &Options {
        &self.options
    }

    /// The modal state after the last accepted line.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Replaces the modal state (a sender resuming after a reconnect).
    pub fn set_state(&mut self, state: State) {
        *self.state = state;
    }

    /// Machine coordinates of canon point `p` (with the frame's origin).
    pub fn machine_of(&self, p: DVec3) -> DVec3 {
        p + self.options.work_offsets[0]
    }

    /// The source line of each move the last call ([`Interpreter::line_into`],
    /// [`Interpreter::finish_into`], …) appended, when some of them belong to earlier
    /// lines: cutter radius compensation holds a move back until the next one shows where
    /// it ends. Empty when every move belongs to the line just read.
    pub fn move_lines(&self) -> &[u32] {
        &self.move_lines
    }

    /// Where the tool is in canon after the moves given out so far: the tool centre under
    /// cutter compensation (the state's position is the programmed point), else
    /// [`State::position`].
    pub fn canon_position(&self) -> DVec3 {
        self.comp.current().unwrap_or(self.state.position)
    }

    /// Gives out the move cutter compensation still holds (the program ended without
    /// G40, M2 or M30), ending perpendicular to its end; [`Interpreter::move_lines`] has
    /// its line. Call once after the last line.
    pub fn finish_into(&mut self, out: &mut Vec<Move>) {
        self.move_lines.clear();
        let mut warnings = Vec::new();
        let mut rel = Released {
            out,
            lines: &mut self.move_lines,
            warnings: &mut warnings,
        };
        self.comp.flush(&mut rel);
    }

    /// Warnings of accepted lines since the last call.
    pub fn take_warnings(&mut self) -> Vec<Diagnostic> {
        std::mem::take(&mut self.warnings)
    }

    /// Interprets one line and returns its canon; an error rejects the whole line.
    pub fn line(&mut self, line_number: u32, text: &str) -> R<Vec<Move>> {
        let mut out = Vec::new();
        self.line_into(line_number, text, &mut out)?;
        Ok(out)
    }

    /// Interprets one line, appending its canon to `out` (nothing is appended when the
    /// line is rejected). The allocation-free form of [`Interpreter::line`].
    pub fn line_into(&mut self, line_number: u32, text: &str, out: &mut Vec<Move>) -> R<()> {
        self.move_lines.clear();
        let mut block = std::mem::take(&mut self.block);
        let len = out.len();
        let r = self.run_line(line_number, text, &mut block, out);
        self.block = block;
        self.finish_line(r, len, out)
    }

    /// Interprets one line unless it uses the parameter and control language
    /// ([`Block::language`]): then nothing changes and `Ok(false)` says the front end
    /// (`gcode::ngc`) must read it. The LinuxCNC and Fanuc front end's fast path.
    pub(crate) fn plain_line_into(
        &mut self,
        line_number: u32,
        text: &str,
        out: &mut Vec<Move>,
    ) -> R<bool> {
        self.move_lines.clear();
        let mut block = std::mem::take(&mut self.block);
        let len = out.len();
        let text = text.strip_suffix('\r').unwrap_or(text);
        let parsed = parse_line(text, line_number, self.lex, &mut block);
        let r = if block.language {
            Ok(false)
        } else {
            match parsed {
                Ok(()) => self
                    .run_block(line_number, text, &block, out)
                    .map(|()| true),
                Err(d) => Err(d),
            }
        };
        self.block = block;
        self.finish_line(r, len, out)
    }

    /// Interprets a block the front end has read itself (words with their values
    /// computed, comments as byte ranges of `text`).
    pub(crate) fn block_into(
        &mut self,
        line_number: u32,
        text: &str,
        block: &Block,
        out: &mut Vec<Move>,
    ) -> R<()> {
        let len = out.len();
        let r = self.run_block(line_number, text, block, out);
        self.finish_line(r, len, out)
    }

    /// The lexer's rules for this dialect.
    pub(crate) fn lex_rules(&self) -> LexRules {
        self.lex
    }

    /// Lines starting with `/` are skipped (the switch is on and the controller has one).
    pub(crate) fn skips_block_delete(&self) -> bool {
        self.options.block_delete && self.rules.block_delete_switch
    }

    fn finish_line<T>(&mut self, r: R<T>, len: usize, out: &mut Vec<Move>) -> R<T> {
        match r {
            Ok(v) => Ok(v),
            Err(mut d) => {
                out.truncate(len);
                self.move_lines.clear();
                if !self.rules.grbl {
                    d.code = None;
                }
                Err(d)
            }
        }
    }

    fn run_line(&mut self, ln: u32, text: &str, block: &mut Block, out: &mut Vec<Move>) -> R<()> {
        let text = text.strip_suffix('\r').unwrap_or(text);
        if let Err(d) = parse_line(text, ln, self.lex, block) {
            // Grbl reads word by word: a fault in a word before the bad character wins.
            if self.rules.grbl && !block.system && !block.percent {
                self.gather_grbl(ln, block, &mut Gathered::empty())?;
            }
            return Err(d);
        }
        self.run_block(ln, text, block, out)
    }

    fn run_block(&mut self, ln: u32, text: &str, block: &Block, out: &mut Vec<Move>) -> R<()> {
        self.move_lines.clear();
        let len = out.len();
        if block.system {
            return Err(Diagnostic::error(
                ln,
                1,
                "`$` lines are controller system commands, not G-code",
            )
            .with_code(GrblError::InvalidStatement));
        }
        if let Some(max) = self.options.dialect.max_line_chars() {
            if block.code_chars as usize > max {
                return Err(Diagnostic::error(
                    ln,
                    max as u32 + 1,
                    format!(
                        "line too long for the controller: {} characters (blanks and comments \
                         not counted), at most {max} are kept",
                        block.code_chars
                    ),
                )
                .with_code(GrblError::LineOverflow));
            }
        }
        if self.ended_at.is_some() && self.rules.ends_program {
            // The controller stopped reading at the end of the program.
            if (!block.is_empty() || !block.comments.is_empty()) && !self.warned_after_end {
                self.warned_after_end = true;
                let (at, by) = self.ended_at.unwrap_or((0, "M2"));
                self.warnings.push(Diagnostic::warning(
                    ln,
                    1,
                    format!(
                        "not run: the program ended at {by} on line {at}, and {:?} reads \
                         nothing after it (this line and those after it are skipped)",
                        self.options.dialect
                    ),
                ));
            }
            return Ok(());
        }
        if block.percent {
            if !self.rules.percent {
                return Err(Diagnostic::error(
                    ln,
                    1,
                    "`%` program delimiters are not accepted by this controller",
                )
                .with_code(GrblError::ExpectedCommandLetter));
            }
            // A program that opens with `%` ends at the next `%` (LinuxCNC: the file must
            // end with one, and what follows is ignored; a Fanuc tape's end-of-record).
            if !self.started {
                self.percent_open = true;
            } else if self.percent_open && self.rules.ends_program {
                self.ended_at = Some((ln, "the closing %"));
            }
            self.started = true;
            return Ok(());
        }
        if block.block_delete && self.options.block_delete && self.rules.block_delete_switch {
            return Ok(());
        }
        if self.options.comments {
            for &(s, e, _) in &block.comments {
                let c = text[s..e].trim();
                if !c.is_empty() {
                    out.push(Move::Comment(c.to_string()));
                }
            }
        }
        if block.is_empty() {
            return Ok(());
        }
        self.started = true;
        if let Some((at, by)) = self.ended_at {
            if !self.warned_after_end {
                self.warned_after_end = true;
                self.warnings.push(Diagnostic::warning(
                    ln,
                    1,
                    format!(
                        "code after the program end ({by} on line {at}): {:?} runs it, a \
                         controller that ends programs at M2/M30 would not",
                        self.options.dialect
                    ),
                ));
            }
        }
        let mut g = Gathered::empty();
        self.gather(ln, block, &mut g)?;
        if self.rules.grbl {
            self.grbl_step3(ln, &g, &self.state)?;
        }
        // The block runs on the spare copy of the state, which becomes the state when the
        // block is accepted: two boxes change places instead of the large state being
        // copied out and back.
        let mut s = match self.spare.take() {
            Some(mut s) => {
                s.copy_from(&self.state);
                s
            }
            None => self.state.clone(),
        };
        let r = self.run_gathered(ln, &mut g, &mut s, len, out);
        if r.is_ok() {
            std::mem::swap(&mut self.state, &mut s);
        }
        self.spare = Some(s);
        r
    }

    /// Executes a gathered block on `s` (a copy of the state); what follows the
    /// execution: unused words, the program's end, cutter compensation.
    fn run_gathered(
        &mut self,
        ln: u32,
        g: &mut Gathered,
        s: &mut State,
        len: usize,
        out: &mut Vec<Move>,
    ) -> R<()> {
        self.execute(ln, g, s, out)?;
        let ends = !self.state.ended && s.ended;
        // Words nobody used.
        let mut present = g.present;
        while present != 0 {
            let i = present.trailing_zeros() as usize;
            present &= present - 1;
            if let Some(v) = g.vals[i] {
                let l = (b'A' + i as u8) as char;
                let msg = format!("`{l}` is not used by any command in this block");
                if self.rules.grbl {
                    return Err(Diagnostic::error(ln, v.col, msg).with_code(GrblError::UnusedWords));
                }
                self.warnings.push(Diagnostic::warning(ln, v.col, msg));
            }
        }
        if ends {
            let by = match g.m[M_STOP] {
                Some((30, _)) => "M30",
                _ => "M2",
            };
            self.ended_at = Some((ln, by));
        }
        if !self.comp.idle() || s.cutter.is_some() {
            self.compensate(ln, s, len, out)?;
        }
        Ok(())
    }

    /// Turns the line's canon (`out[len..]`, the programmed path) into the tool centre's
    /// under cutter radius compensation; on an error nothing changes.
    fn compensate(&mut self, ln: u32, s: &State, len: usize, out: &mut Vec<Move>) -> R<()> {
        let moves = out.split_off(len);
        let mut comp = self.comp.clone();
        let mut warnings = Vec::new();
        let mut rel = Released {
            out,
            lines: &mut self.move_lines,
            warnings: &mut warnings,
        };
        comp.line(
            ln,
            self.state.position,
            self.state.cutter,
            s.cutter,
            moves,
            &mut rel,
        )?;
        self.comp = comp;
        self.warnings.append(&mut warnings);
        Ok(())
    }

    /// Sorts the block's words into `g`, which comes in empty (filled in place: the large
    /// `Gathered` returned by value was copied twice a line).
    fn gather(&mut self, ln: u32, block: &Block, g: &mut Gathered) -> R<()> {
        if self.rules.grbl {
            return self.gather_grbl(ln, block, g);
        }
        for w in &block.words {
            let col = w.column;
            match w.letter {
                b'G' | b'M' => {
                    let code10 = round_half_away(w.value * 10.0);
                    let letter = w.letter as char;
                    let bad = || {
                        Diagnostic::error(
                            ln,
                            col,
                            format!("unknown code {letter}{}", format_number(w.value)),
                        )
                        .with_code(GrblError::UnsupportedCommand)
                    };
                    if w.value < 0.0 || (w.value * 10.0 - code10).abs() > 1e-6 || code10 > 9999.0 {
                        return Err(bad());
                    }
                    let code10 = code10 as u16;
                    if w.letter == b'G' {
                        let grp = g_group(code10).ok_or_else(bad)?;
                        if !self.rules.g_supported(code10) {
                            return Err(Diagnostic::error(
                                ln,
                                col,
                                format!(
                                    "G{} is not supported by {:?}",
                                    format_number(w.value),
                                    self.options.dialect
                                ),
                            )
                            .with_code(GrblError::UnsupportedCommand));
                        }
                        if let Some((other, _)) = g.g[grp] {
                            let rule = self.rules.same_group;
                            let yields = match rule {
                                SameGroup::G80Yields => {
                                    grp == G_MOTION && (code10 == 800 || other == 800)
                                }
                                SameGroup::LastWins => grp != G_NONMODAL,
                                SameGroup::Error => false,
                            };
                            let (a, b) =
                                (format_number(other as f64 / 10.0), format_number(w.value));
                            if !yields {
                                return Err(Diagnostic::error(
                                    ln,
                                    col,
                                    format!(
                                        "G{a} and G{b} are in the same modal group; one block \
                                         may hold only one of them"
                                    ),
                                )
                                .with_code(GrblError::ModalGroupViolation));
                            }
                            if rule == SameGroup::LastWins {
                                self.warnings.push(Diagnostic::warning(
                                    ln,
                                    col,
                                    format!(
                                        "G{a} and G{b} are in one modal group: {:?} takes the \
                                         last one, G{b}",
                                        self.options.dialect
                                    ),
                                ));
                            } else if code10 == 800 {
                                // G80 beside a motion code: the motion code stands.
                                continue;
                            }
                        }
                        if grp == G_MOTION {
                            g.motion_code_col = (code10 != 800).then_some(col);
                        }
                        g.g[grp] = Some((code10, col));
                    } else {
                        if !code10.is_multiple_of(10) {
                            return Err(bad());
                        }
                        let code = code10 / 10;
                        let grp = match m_group(code) {
                            None if code == 600 && self.rules.dwell_s => M_STOP,
                            Some(grp) => grp,
                            None if self.rules.unknown_m_warn => {
                                self.warnings.push(Diagnostic::warning(
                                    ln,
                                    col,
                                    format!("M{code} ignored"),
                                ));
                                continue;
                            }
                            None => return Err(bad()),
                        };
                        let unsupported =
                            (code == 6 && !self.rules.m6) || (code == 7 && !self.rules.mist);
                        if unsupported {
                            return Err(Diagnostic::error(
                                ln,
                                col,
                                format!("M{code} is not supported by {:?}", self.options.dialect),
                            )
                            .with_code(GrblError::UnsupportedCommand));
                        }
                        if let Some((other, _)) = g.m[grp] {
                            if grp == M_COOLANT
                                && g.m_coolant2.is_none()
                                && matches!((other, code), (7, 8) | (8, 7))
                            {
                                g.m_coolant2 = Some(code);
                                continue;
                            }
                            return Err(Diagnostic::error(
                                ln,
                                col,
                                format!(
                                    "M{other} and M{code} are in the same modal group; one \
                                     block may hold only one of them"
                                ),
                            )
                            .with_code(GrblError::ModalGroupViolation));
                        }
                        g.m[grp] = Some((code, col));
                    }
                }
                b'N' | b'O' => {}
                l => {
                    let known = matches!(
                        l,
                        b'F' | b'I'
                            | b'J'
                            | b'K'
                            | b'L'
                            | b'P'
                            | b'Q'
                            | b'R'
                            | b'S'
                            | b'T'
                            | b'X'
                            | b'Y'
                            | b'Z'
                            | b'H'
                            | b'D'
                            | b'A'
                            | b'B'
                            | b'C'
                            | b'E'
                    );
                    if !known {
                        return Err(Diagnostic::error(
                            ln,
                            col,
                            format!("`{}` words are not supported", l as char),
                        )
                        .with_code(GrblError::UnsupportedCommand));
                    }
                    if self.rules.fanuc_integers
                        && !w.has_point
                        && w.value != 0.0
                        && !self.warned_integer
                        && matches!(l, b'X' | b'Y' | b'Z' | b'I' | b'J' | b'K' | b'R' | b'Q')
                    {
                        self.warned_integer = true;
                        let (inc, unit) = match self.state.units {
                            Units::Mm => (0.001, "mm"),
                            Units::Inch => (0.0001, "in"),
                        };
                        self.warnings.push(Diagnostic::warning(
                            ln,
                            col,
                            format!(
                                "`{c}{v}` has no decimal point: {:?} reads it in least input \
                                 increments, as {} {unit} (write `{c}{v}.` for {v} {unit}); \
                                 first of possibly more",
                                self.options.dialect,
                                format_number(w.value * inc),
                                c = l as char,
                                v = format_number(w.value),
                            ),
                        ));
                    }
                    if g.val(l).is_some() {
                        return Err(Diagnostic::error(
                            ln,
                            col,
                            format!("`{}` appears twice in the block", l as char),
                        )
                        .with_code(GrblError::WordRepeated));
                    }
                    g.put(
                        l,
                        Val {
                            v: w.value,
                            col,
                            point: w.has_point,
                        },
                    );
                }
            }
        }
        // Rotary and extruder words are read and ignored outside Grbl (most blocks have
        // none: one test of the letters present).
        const ROTARY: u32 = 1 | 1 << (b'B' - b'A') | 1 << (b'C' - b'A') | 1 << (b'E' - b'A');
        if g.present & ROTARY == 0 {
            return Ok(());
        }
        for l in [b'A', b'B', b'C', b'E'] {
            if let Some(v) = g.take(l) {
                if !self.warned_rotary {
                    self.warned_rotary = true;
                    self.warnings.push(Diagnostic::warning(
                        ln,
                        v.col,
                        format!(
                            "`{}` (rotary or extruder axis) is ignored: canon has X, Y and Z",
                            l as char
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// A length word in mm.
    fn len(&self, s: &State, v: Val) -> f64 {
        let mut x = v.v;
        if self.rules.fanuc_integers && !v.point {
            x *= match s.units {
                Units::Mm => 0.001,
                Units::Inch => 0.0001,
            };
        }
        x * s.units.scale()
    }

    /// A dwell word in seconds.
    fn seconds(&self, letter: u8, v: Val) -> f64 {
        match letter {
            b'P' => match self.rules.dwell_p {
                1 => v.v / 1000.0,
                2 if !v.point => v.v / 1000.0,
                _ => v.v,
            },
            _ => v.v,
        }
    }

    /// Target of an ordinary motion (absolute or incremental, or machine coordinates with
    /// G53) in canon.
    fn target(&self, s: &State, g: &mut Gathered, g53: bool) -> DVec3 {
        let base = self.options.work_offsets[0];
        let shift = s.shift(base);
        let mut p = s.position;
        for (i, l) in [b'X', b'Y', b'Z'].into_iter().enumerate() {
            if let Some(v) = g.take(l) {
                let x = self.len(s, v);
                p[i] = if g53 {
                    x - base[i] - if i == 2 { s.tool_length } else { 0.0 }
                } else if s.distance == Distance::Incremental {
                    s.position[i] + x
                } else {
                    x + shift[i]
                };
            }
        }
        p
    }

    fn execute(&mut self, ln: u32, g: &mut Gathered, s: &mut State, out: &mut Vec<Move>) -> R<()> {
        let rules = self.rules;
        let groups = g.g;
        let gcode = |grp: usize| groups[grp].map(|(c, _)| c);
        // What LinuxCNC refuses while cutter compensation is on (`interp_convert.cc`).
        let comp_refuses = |s: &State, what: &str, col: u32| -> R<()> {
            match s.cutter {
                Some(_) => Err(Diagnostic::error(
                    ln,
                    col,
                    format!(
                        "cannot {what} with cutter radius compensation on (G41/G42); program \
                         G40 first"
                    ),
                )),
                None => Ok(()),
            }
        };
        // Units first: every number of the block is read in them.
        if let Some((u, col)) = g.g[G_UNITS] {
            let units = if u == 200 { Units::Inch } else { Units::Mm };
            if units != s.units {
                comp_refuses(s, "change units", col)?;
            }
            s.units = units;
        }
        // Feed rate mode and F.
        if let Some(c) = gcode(G_FEED_MODE) {
            s.feed_mode = match c {
                930 => FeedMode::InverseTime,
                940 => FeedMode::PerMinute,
                _ => FeedMode::PerRevolution,
            };
        }
        let nonmodal = g.g[G_NONMODAL];
        let dwell = match nonmodal {
            Some((40, col)) => Some(self.dwell(ln, col, g)?),
            _ => None,
        };
        let mut inverse_f = None;
        if let Some(f) = g.take(b'F') {
            if f.v < 0.0 {
                return Err(Diagnostic::error(ln, f.col, "negative feed")
                    .with_code(GrblError::NegativeValue));
            }
            match s.feed_mode {
                FeedMode::InverseTime => inverse_f = Some(f.v),
                _ => s.feed = Some(f.v * s.units.scale()),
            }
        } else if s.feed_mode == FeedMode::InverseTime && g.g[G_FEED_MODE].is_some() {
            // G93 clears the feed until the next F.
            s.feed = None;
        }
        // S.
        let mut speed_changed = false;
        if let Some(v) = g.take(b'S') {
            if v.v < 0.0 {
                return Err(Diagnostic::error(ln, v.col, "negative spindle speed")
                    .with_code(GrblError::NegativeValue));
            }
            speed_changed = v.v != s.spindle_rpm;
            s.spindle_rpm = v.v;
        }
        // T.
        if let Some(t) = g.take(b'T') {
            // Grbl keeps the integer part (`gc_block.values.t = int_value`).
            if (t.v.fract() != 0.0 && !rules.grbl) || t.v < 0.0 {
                return Err(
                    Diagnostic::error(ln, t.col, "a tool number is a whole number")
                        .with_code(GrblError::CommandValueNotInteger),
                );
            }
            if rules.grbl && t.v > 255.0 {
                return Err(Diagnostic::error(ln, t.col, "tool number above 255")
                    .with_code(GrblError::MaxValueExceeded));
            }
            s.selected_tool = Some(t.v.trunc() as u32);
        }
        // M6.
        if let Some((_, col)) = g.m[M_TOOL] {
            let t = s.selected_tool.ok_or_else(|| {
                Diagnostic::error(ln, col, "M6 without a tool selected by a T word")
            })?;
            s.tool = Some(t);
            out.push(Move::ToolChange { number: t });
        }
        // Spindle.
        let old_dir = s.spindle;
        if let Some((c, _)) = g.m[M_SPINDLE] {
            s.spindle = match c {
                3 => Some(SpindleDir::Cw),
                4 => Some(SpindleDir::Ccw),
                _ => None,
            };
        }
        if s.spindle != old_dir || (speed_changed && s.spindle.is_some()) {
            out.push(Move::Spindle {
                rpm: if s.spindle.is_some() {
                    s.spindle_rpm
                } else {
                    0.0
                },
                dir: s.spindle,
            });
        }
        // Coolant.
        let old_coolant = s.coolant();
        for c in g.m[M_COOLANT]
            .map(|(c, _)| c)
            .into_iter()
            .chain(g.m_coolant2)
        {
            match c {
                7 => s.mist = true,
                8 => s.flood = true,
                _ => {
                    s.mist = false;
                    s.flood = false;
                }
            }
        }
        if s.coolant() != old_coolant {
            out.push(Move::Coolant(s.coolant()));
        }
        if let Some(d) = dwell {
            out.push(Move::Dwell { seconds: d });
        }
        // Plane, cutter compensation, length offset, work offset, modes.
        if let Some((c, col)) = g.g[G_PLANE] {
            let plane = match c {
                170 => Plane::XY,
                180 => Plane::XZ,
                _ => Plane::YZ,
            };
            if plane != s.plane {
                comp_refuses(s, "change the plane", col)?;
            }
            s.plane = plane;
        }
        if let Some((c, col)) = g.g[G_CUTTER] {
            s.cutter = match c {
                400 => None,
                _ => Some(self.cutter_mode(ln, col, c, g, s)?),
            };
        }
        if let Some((c, col)) = g.g[G_LENGTH] {
            let old = s.tool_length;
            s.tool_length = match c {
                490 => 0.0,
                431 => {
                    if rules.grbl && (g.val(b'X').is_some() || g.val(b'Y').is_some()) {
                        return Err(
                            Diagnostic::error(ln, col, "G43.1 applies to the Z axis only")
                                .with_code(GrblError::G43DynamicAxisError),
                        );
                    }
                    match g.take(b'Z') {
                        Some(z) => self.len(s, z),
                        None => {
                            return Err(Diagnostic::error(ln, col, "G43.1 needs a Z word")
                                .with_code(GrblError::NoAxisWords))
                        }
                    }
                }
                432 if g.val(b'H').is_none() => match g.take(b'Z') {
                    Some(z) => s.tool_length + self.len(s, z),
                    None => {
                        return Err(Diagnostic::error(
                            ln,
                            col,
                            "G43.2 needs H (a tool whose length is added) or Z (a length)",
                        ))
                    }
                },
                _ => {
                    let h = self.tool_word(ln, g.take(b'H'), s, "H")?;
                    let length = self.tool_length_of(ln, col, h)?;
                    if c == 432 {
                        s.tool_length + length
                    } else {
                        length
                    }
                }
            };
            s.position.z -= s.tool_length - old;
        }
        if let Some((c, col)) = g.g[G_WCS] {
            comp_refuses(s, "select a coordinate system", col)?;
            s.work_offset = match c {
                540..=590 => ((c - 540) / 10) as usize,
                c => (c - 591) as usize + 6,
            };
        }
        if let Some(c) = gcode(G_DISTANCE) {
            s.distance = if c == 900 {
                Distance::Absolute
            } else {
                Distance::Incremental
            };
        }
        if let Some(c) = gcode(G_ARC_DISTANCE) {
            s.arc_distance = if c == 901 {
                Distance::Absolute
            } else {
                Distance::Incremental
            };
        }
        if let Some(c) = gcode(G_RETRACT) {
            s.retract = if c == 980 {
                RetractMode::Initial
            } else {
                RetractMode::RPlane
            };
        }
        if let Some((c, col)) = g.g[G_SPINDLE_MODE] {
            if c == 960 {
                return Err(Diagnostic::error(
                    ln,
                    col,
                    "constant surface speed (G96) is not supported",
                ));
            }
        }
        g.take(b'D');
        // Axis-word ownership.
        let axis_nonmodal = matches!(nonmodal, Some((100 | 280 | 300 | 920, _)));
        if axis_nonmodal && g.motion_code_col.is_some() {
            return Err(Diagnostic::error(
                ln,
                g.motion_code_col.unwrap_or(1),
                "two commands in this block both use the axis words",
            )
            .with_code(GrblError::AxisCommandConflict));
        }
        if let Some((c, _)) = g.g[G_MOTION] {
            s.motion = match c {
                0 => Motion::Rapid,
                10 => Motion::Linear,
                20 => Motion::CwArc,
                30 => Motion::CcwArc,
                800 => Motion::None,
                382..=385 => Motion::Probe(c),
                50..=53 => Motion::Spline(c),
                c => Motion::Cycle(c),
            };
            if !matches!(s.motion, Motion::Cycle(_)) {
                s.cycle_r = None;
                s.cycle_z = None;
                s.cycle_q = None;
                s.cycle_p = None;
            }
        }
        // Non-modal commands.
        match nonmodal {
            Some((280 | 300, col)) => comp_refuses(s, "use G28 or G30", col)?,
            Some((530, col)) => comp_refuses(s, "move in machine coordinates (G53)", col)?,
            _ => {}
        }
        match nonmodal {
            Some((100, col)) => self.g10(ln, col, g, s)?,
            Some((c @ (280 | 300), _)) => {
                let k = usize::from(c == 300);
                let base = self.options.work_offsets[0];
                if g.has_axes() {
                    let present = [b'X', b'Y', b'Z'].map(|l| g.val(l).is_some());
                    let mid = self.target(s, g, false);
                    if mid != s.position {
                        out.push(Move::Rapid { to: mid });
                        s.position = mid;
                    }
                    let mut home = mid;
                    for i in 0..3 {
                        if present[i] {
                            home[i] = s.home[k][i] - base[i];
                        }
                    }
                    home.z -= if present[2] { s.tool_length } else { 0.0 };
                    out.push(Move::Rapid { to: home });
                    s.position = home;
                } else {
                    let mut home = s.home[k] - base;
                    home.z -= s.tool_length;
                    out.push(Move::Rapid { to: home });
                    s.position = home;
                }
            }
            Some((c @ (281 | 301), _)) => {
                let k = usize::from(c == 301);
                s.home[k] = s.position + self.options.work_offsets[0];
                s.home[k].z += s.tool_length;
            }
            Some((920, col)) => {
                if !g.has_axes() {
                    return Err(Diagnostic::error(ln, col, "G92 needs axis words")
                        .with_code(GrblError::NoAxisWords));
                }
                let base = self.options.work_offsets[0];
                let machine = s.position + base;
                let offs = s.work_offsets[s.work_offset];
                if !s.g92_active {
                    s.g92 = DVec3::ZERO;
                }
                for (i, l) in [b'X', b'Y', b'Z'].into_iter().enumerate() {
                    if let Some(v) = g.take(l) {
                        s.g92[i] = machine[i] - offs[i] - self.len(s, v);
                    }
                }
                s.g92_active = true;
            }
            Some((921, _)) => {
                s.g92 = DVec3::ZERO;
                s.g92_active = false;
            }
            Some((922, _)) => s.g92_active = false,
            Some((923, _)) => s.g92_active = true,
            _ => {}
        }
        // Motion.
        let g53 = matches!(nonmodal, Some((530, _)));
        // An arc code on the line with offsets or a radius and no axis words: a full
        // circle from I/J/K alone (LinuxCNC's "full circles"; Fanuc with X, Y omitted), or
        // an R arc without its end point, which `arc` refuses.
        let arc_without_axes = rules.full_circle_ijk
            && matches!(g.g[G_MOTION], Some((20 | 30, _)))
            && [b'I', b'J', b'K', b'R'].iter().any(|l| g.val(*l).is_some());
        // A NURBS block's lines need no axis words: `G5.2 P-` weighs the first point,
        // `G5.3` closes the block.
        let nurbs_line = matches!(g.g[G_MOTION], Some((52 | 53, _)))
            || (s.motion == Motion::Spline(52) && g.val(b'P').is_some());
        if (g.has_axes() || arc_without_axes || nurbs_line) && !axis_nonmodal {
            self.motion(ln, g, s, g53, inverse_f, out)?;
        } else if s.spline.nurbs.is_some() && s.motion != Motion::Spline(52) {
            return Err(self.nurbs_unclosed(ln, g, s));
        }
        // Stops.
        if let Some((c, _)) = g.m[M_STOP] {
            match c {
                0 | 60 | 600 => out.push(Move::Stop { optional: false }),
                1 => out.push(Move::Stop { optional: true }),
                _ => {
                    if s.spindle.is_some() {
                        s.spindle = None;
                        out.push(Move::Spindle {
                            rpm: 0.0,
                            dir: None,
                        });
                    }
                    if s.coolant() != Coolant::Off {
                        s.mist = false;
                        s.flood = false;
                        out.push(Move::Coolant(Coolant::Off));
                    }
                    s.work_offset = 0;
                    s.plane = Plane::XY;
                    s.distance = Distance::Absolute;
                    s.feed_mode = FeedMode::PerMinute;
                    s.motion = Motion::Linear;
                    // LinuxCNC's M2/M30 also turn cutter compensation off (G40).
                    s.cutter = None;
                    s.ended = true;
                }
            }
        }
        Ok(())
    }

    /// A tool number word (`H` or `D`): a whole number of 0 or more; absent or 0 means the
    /// tool in the spindle (LinuxCNC, non-random tool changer).
    fn tool_word(&self, ln: u32, w: Option<Val>, s: &State, letter: &str) -> R<Option<u32>> {
        match w {
            None => Ok(s.tool),
            Some(v) if v.v < 0.0 || v.v.fract() != 0.0 || v.v > u32::MAX as f64 => {
                Err(Diagnostic::error(
                    ln,
                    v.col,
                    format!("the {letter} number must be a whole number of 0 or more"),
                )
                .with_code(GrblError::CommandValueNotInteger))
            }
            Some(v) if v.v == 0.0 => Ok(s.tool),
            Some(v) => Ok(Some(v.v as u32)),
        }
    }

    /// The length (mm) of tool `h` for G43: from the tool table when one is given (a tool
    /// missing from it is an error, as LinuxCNC), else from `Options::tool_lengths` (0 for
    /// tools not listed). No tool: 0.
    fn tool_length_of(&self, ln: u32, col: u32, h: Option<u32>) -> R<f64> {
        let Some(h) = h else { return Ok(0.0) };
        match &self.options.tool_table {
            Some(t) => t.get(h).map(|e| e.length).ok_or_else(|| {
                Diagnostic::error(
                    ln,
                    col,
                    format!("tool length offset for tool {h}: it is not in {}", t.name()),
                )
            }),
            None => Ok(self
                .options
                .tool_lengths
                .iter()
                .find(|(t, _)| *t == h)
                .map_or(0.0, |(_, l)| *l)),
        }
    }

    /// The compensation G41/G42 (`c` = 410, 420) or G41.1/G42.1 (411, 421) turns on, with
    /// LinuxCNC's rules: not when already on, not in the YZ plane, D the tool (the
    /// spindle's when absent or 0) or for G41.1/G42.1 the diameter, L 0…9 in XZ only.
    fn cutter_mode(&self, ln: u32, col: u32, c: u16, g: &mut Gathered, s: &State) -> R<CutterMode> {
        if s.cutter.is_some() {
            return Err(Diagnostic::error(
                ln,
                col,
                "cannot turn cutter radius compensation on when it is already on; program G40 \
                 first",
            ));
        }
        match s.plane {
            Plane::XY => {}
            Plane::YZ => {
                return Err(Diagnostic::error(
                    ln,
                    col,
                    "cutter radius compensation in the YZ plane (G19): LinuxCNC allows only XY \
                     (G17) and XZ (G18)",
                ))
            }
            Plane::XZ => {
                return Err(Diagnostic::error(
                    ln,
                    col,
                    "cutter radius compensation in the XZ plane (G18, lathe tool nose \
                     compensation) is not computed by swarf: only the XY plane (G17)",
                ))
            }
        }
        let side = if c == 410 || c == 411 {
            CompSide::Left
        } else {
            CompSide::Right
        };
        let radius = if c == 411 || c == 421 {
            let d = g.take(b'D').ok_or_else(|| {
                Diagnostic::error(ln, col, "G41.1/G42.1 need D: the cutter diameter")
            })?;
            if let Some(l) = g.take(b'L') {
                // L (orientation) is a lathe word, allowed in XZ only.
                return Err(Diagnostic::error(
                    ln,
                    l.col,
                    "the L word (tool orientation) of G41.1/G42.1 is for the XZ plane only",
                ));
            }
            self.len(s, d).abs() / 2.0
        } else {
            let d = g.take(b'D');
            let d_col = d.map_or(col, |v| v.col);
            match self.tool_word(ln, d, s, "D")? {
                None => 0.0,
                Some(n) => match &self.options.tool_table {
                    Some(t) => t.get(n).map(|e| e.radius()).ok_or_else(|| {
                        Diagnostic::error(
                            ln,
                            d_col,
                            format!(
                                "cutter compensation with tool {n}: it is not in {}",
                                t.name()
                            ),
                        )
                    })?,
                    None => {
                        return Err(Diagnostic::error(
                            ln,
                            d_col,
                            format!(
                                "cutter compensation with tool {n}: no tool table gives its \
                                 diameter (give one, e.g. `--tool-table FILE`, or program \
                                 G41.1/G42.1 D<diameter>)"
                            ),
                        ))
                    }
                },
            }
        };
        Ok(CutterMode { side, radius })
    }

    /// The dwell time of a G4 block (seconds), taking its word out of the block.
    fn dwell(&self, ln: u32, col: u32, g: &mut Gathered) -> R<f64> {
        let rules = self.rules;
        let w = if let Some(p) = g.take(b'P') {
            Some((b'P', p))
        } else if rules.dwell_s && g.val(b'S').is_some() {
            g.take(b'S').map(|v| (b'S', v))
        } else if rules.dwell_x && g.val(b'X').is_some() {
            g.take(b'X').map(|v| (b'X', v))
        } else {
            None
        };
        let secs = match w {
            Some((l, v)) => self.seconds(l, v),
            None => {
                return Err(
                    Diagnostic::error(ln, col, "G4 needs a P word (the dwell time)")
                        .with_code(GrblError::ValueWordMissing),
                )
            }
        };
        if secs < 0.0 {
            return Err(
                Diagnostic::error(ln, col, "negative dwell").with_code(GrblError::NegativeValue)
            );
        }
        Ok(secs)
    }

    fn g10(&self, ln: u32, col: u32, g: &mut Gathered, s: &mut State) -> R<()> {
        let l = g.take(b'L').ok_or_else(|| {
            Diagnostic::error(ln, col, "G10 needs an L word (L2 or L20)")
                .with_code(GrblError::ValueWordMissing)
        })?;
        let p = match g.take(b'P') {
            Some(p) => p,
            // Grbl reads a missing P as P0, the active work offset (step 3 wants L or P).
            None if self.rules.grbl => Val {
                v: 0.0,
                col,
                point: false,
            },
            None => {
                return Err(Diagnostic::error(
                    ln,
                    col,
                    "G10 needs a P word (the work offset, 1 = G54)",
                )
                .with_code(GrblError::ValueWordMissing))
            }
        };
        let (l, p) = if self.rules.grbl {
            // Grbl truncates both (`int_value`, `trunc(p)`).
            (
                Val {
                    v: l.v.trunc(),
                    ..l
                },
                Val {
                    v: p.v.trunc(),
                    ..p
                },
            )
        } else {
            (l, p)
        };
        if l.v.fract() != 0.0 || p.v.fract() != 0.0 {
            return Err(
                Diagnostic::error(ln, col, "G10 L and P must be whole numbers")
                    .with_code(GrblError::CommandValueNotInteger),
            );
        }
        if l.v != 2.0 && l.v != 20.0 {
            return Err(Diagnostic::error(
                ln,
                l.col,
                format!("G10 L{} is not supported (L2 or L20)", l.v),
            )
            .with_code(GrblError::UnsupportedCommand));
        }
        let max = if self.rules.g59_x { 9.0 } else { 6.0 };
        if p.v < 0.0 || p.v > max {
            return Err(Diagnostic::error(
                ln,
                p.col,
                format!("G10 P{} names no work offset (P0 … P{max})", p.v),
            )
            .with_code(GrblError::UnsupportedCoordSys));
        }
        if !g.has_axes() {
            return Err(Diagnostic::error(ln, col, "G10 needs axis words")
                .with_code(GrblError::NoAxisWords));
        }
        g.take(b'R');
        let idx = if p.v == 0.0 {
            s.work_offset
        } else {
            p.v as usize - 1
        };
        let machine = s.position + self.options.work_offsets[0];
        let g92 = if s.g92_active { s.g92 } else { DVec3::ZERO };
        for (i, a) in [b'X', b'Y', b'Z'].into_iter().enumerate() {
            if let Some(v) = g.take(a) {
                let x = self.len(s, v);
                s.work_offsets[idx][i] = if l.v == 2.0 {
                    x
                } else {
                    machine[i] - g92[i] - x
                };
            }
        }
        Ok(())
    }

    fn feed_for(
        &self,
        ln: u32,
        col: u32,
        s: &State,
        inverse_f: Option<f64>,
        length: f64,
    ) -> R<f64> {
        let missing = |what: &str| {
            Diagnostic::error(ln, col, format!("feed move without {what}"))
                .with_code(GrblError::UndefinedFeedRate)
        };
        match s.feed_mode {
            FeedMode::InverseTime => {
                let f =
                    inverse_f.ok_or_else(|| missing("an F word (G93 needs F on every move)"))?;
                if f <= 0.0 {
                    return Err(missing("a positive inverse-time F"));
                }
                Ok(length * f)
            }
            FeedMode::PerRevolution => {
                let f = s.feed.ok_or_else(|| missing("a feed (no F word yet)"))?;
                Ok(f * s.spindle_rpm)
            }
            FeedMode::PerMinute => match s.feed {
                Some(f) if f > 0.0 => Ok(f),
                _ => Err(missing("a feed (no F word yet)")),
            },
        }
    }

    fn motion(
        &mut self,
        ln: u32,
        g: &mut Gathered,
        s: &mut State,
        g53: bool,
        inverse_f: Option<f64>,
        out: &mut Vec<Move>,
    ) -> R<()> {
        let col = g.motion_code_col.unwrap_or_else(|| g.first_axis_col());
        if g53 && !matches!(s.motion, Motion::Rapid | Motion::Linear) {
            return Err(Diagnostic::error(
                ln,
                col,
                "G53 needs G0 or G1 (machine coordinates for straight moves only)",
            )
            .with_code(GrblError::G53InvalidMotionMode));
        }
        if s.spline.nurbs.is_some() && !matches!(s.motion, Motion::Spline(52 | 53)) {
            return Err(self.nurbs_unclosed(ln, g, s));
        }
        if s.motion != Motion::Spline(50) {
            s.spline.last_g5_pq = None;
        }
        match s.motion {
            Motion::None => Err(Diagnostic::error(
                ln,
                g.first_axis_col(),
                "axis words with no motion mode (G80 is active); add G0 or G1",
            )
            .with_code(GrblError::AxisWordsExist)),
            Motion::Rapid => {
                let to = self.target(s, g, g53);
                out.push(Move::Rapid { to });
                s.position = to;
                Ok(())
            }
            Motion::Linear => {
                let to = self.target(s, g, g53);
                let feed = self.feed_for(ln, col, s, inverse_f, s.position.distance(to))?;
                out.push(Move::Linear { to, feed });
                s.position = to;
                Ok(())
            }
            Motion::Probe(code) => {
                let to = self.target(s, g, false);
                if to == s.position {
                    return Err(
                        Diagnostic::error(ln, col, "probe target is the current position")
                            .with_code(GrblError::InvalidTarget),
                    );
                }
                let feed = self.feed_for(ln, col, s, inverse_f, s.position.distance(to))?;
                let kind = ProbeKind::from_code(code).expect("probe motion codes are 382..=385");
                out.push(Move::Probe { to, feed, kind });
                s.position = to;
                Ok(())
            }
            Motion::CwArc | Motion::CcwArc => self.arc(ln, col, g, s, inverse_f, out),
            Motion::Cycle(c) => self.cycle(ln, col, c, g, s, out),
            Motion::Spline(c) => self.spline(ln, col, c, g, s, inverse_f, out),
        }
    }

    fn arc(
        &mut self,
        ln: u32,
        col: u32,
        g: &mut Gathered,
        s: &mut State,
        inverse_f: Option<f64>,
        out: &mut Vec<Move>,
    ) -> R<()> {
        let dir = if s.motion == Motion::CwArc {
            ArcDir::Cw
        } else {
            ArcDir::Ccw
        };
        let plane = s.plane;
        // In-plane axis letters (u, v) and their centre-offset letters.
        let (axes, offs) = match plane {
            Plane::XY => ([b'X', b'Y'], [b'I', b'J']),
            Plane::XZ => ([b'Z', b'X'], [b'K', b'I']),
            Plane::YZ => ([b'Y', b'Z'], [b'J', b'K']),
        };
        let in_plane = g.val(axes[0]).is_some() || g.val(axes[1]).is_some();
        let full_circle = !in_plane
            && self.rules.full_circle_ijk
            && g.val(b'R').is_none()
            && offs.iter().any(|l| g.val(*l).is_some());
        if full_circle
            && s.arc_distance == Distance::Absolute
            && offs.iter().any(|l| g.val(*l).is_none())
        {
            return Err(Diagnostic::error(
                ln,
                col,
                format!(
                    "a full circle in absolute arc-centre mode (G90.1) needs both {} and {}",
                    offs[0] as char, offs[1] as char
                ),
            ));
        }
        if !in_plane && !full_circle {
            return Err(Diagnostic::error(
                ln,
                col,
                format!(
                    "arc without an end point in its plane ({} or {} word)",
                    axes[0] as char, axes[1] as char
                ),
            )
            .with_code(GrblError::NoAxisWordsInPlane));
        }
        let start = s.position;
        let to = self.target(s, g, false);
        let (su, sw) = plane.split(start);
        let (eu, _) = plane.split(to);
        let turns = if let Some(p) = g.val(b'P') {
            if !self.rules.arc_turns {
                None
            } else {
                g.take(b'P');
                if p.v < 1.0 || p.v.fract() != 0.0 {
                    return Err(Diagnostic::error(
                        ln,
                        p.col,
                        "arc P (number of turns) must be a whole number of at least 1",
                    ));
                }
                Some(p.v as u32 - 1)
            }
        } else {
            None
        };
        let center_uv: DVec2;
        let r_word = g.take(b'R');
        if let Some(r) = r_word {
            // Grbl computes the R arc and then finds I/J/K unused (error 36, last).
            if !self.rules.grbl && offs.iter().any(|l| g.val(*l).is_some()) {
                return Err(Diagnostic::error(
                    ln,
                    r.col,
                    "arc with both R and I/J/K: give one or the other",
                )
                .with_code(GrblError::UnusedWords));
            }
            let r_mm = self.len(s, r);
            let chord = eu - su;
            let d = chord.length();
            if d < 1e-9 {
                return Err(Diagnostic::error(
                    ln,
                    r.col,
                    "R arc ending where it starts: a full circle needs I/J/K",
                )
                .with_code(GrblError::InvalidTarget));
            }
            let mut h2 = r_mm * r_mm - d * d / 4.0;
            if h2 < 0.0 {
                let short = d / 2.0 - r_mm.abs();
                if self.rules.grbl || short > self.options.arc_tolerance.max(1e-3 * r_mm.abs()) {
                    return Err(Diagnostic::error(
                        ln,
                        r.col,
                        format!(
                            "arc radius {:.4} mm is too small for its end point {:.4} mm away \
                             (the radius must be at least half the distance; short by {:.4} mm)",
                            r_mm.abs(),
                            d,
                            short
                        ),
                    )
                    .with_code(GrblError::ArcRadiusError));
                }
                h2 = 0.0;
            }
            // Offset from the chord's midpoint, to the right of the chord for a short
            // clockwise arc (R > 0), to the left for counter-clockwise; R < 0 flips it.
            let h = h2.sqrt() / d;
            let mut side = if dir == ArcDir::Cw { -1.0 } else { 1.0 };
            if r_mm < 0.0 {
                side = -side;
            }
            let perp = DVec2::new(-chord.y, chord.x);
            center_uv = su + chord * 0.5 + perp * (h * side);
        } else {
            let ou = g.take(offs[0]);
            let ov = g.take(offs[1]);
            if ou.is_none() && ov.is_none() {
                return Err(Diagnostic::error(
                    ln,
                    col,
                    format!(
                        "arc without a centre: give {} and/or {} (or R)",
                        offs[0] as char, offs[1] as char
                    ),
                )
                .with_code(GrblError::NoOffsetsInPlane));
            }
            let ou = ou.map_or(0.0, |v| self.len(s, v));
            let ov = ov.map_or(0.0, |v| self.len(s, v));
            center_uv = if s.arc_distance == Distance::Incremental {
                su + DVec2::new(ou, ov)
            } else {
                let (sh, _) = plane.split(s.shift(self.options.work_offsets[0]));
                DVec2::new(ou, ov) + sh
            };
            let r0 = su.distance(center_uv);
            let r1 = eu.distance(center_uv);
            let delta = (r1 - r0).abs();
            let tol = self.options.arc_tolerance;
            let bad = if self.rules.grbl {
                delta > 0.005 && (delta > 0.5 || delta > 0.001 * r0)
            } else {
                delta > tol && delta > 0.001 * r0
            };
            if r0 < 1e-9 || bad {
                return Err(Diagnostic::error(
                    ln,
                    col,
                    format!(
                        "arc radius at the end ({r1:.4} mm) differs from the radius at the start \
                         ({r0:.4} mm) by {delta:.4} mm"
                    ),
                )
                .with_code(GrblError::InvalidTarget));
            }
        }
        // The other-plane offset word (e.g. K in G17) is allowed and ignored.
        if r_word.is_none() || !self.rules.grbl {
            for l in [b'I', b'J', b'K'] {
                g.take(l);
            }
        }
        let center = plane.join(center_uv, sw);
        let extra_turns = turns.unwrap_or(0);
        let geo = ArcGeometry::new(start, to, center, plane, dir, extra_turns);
        let feed = self.feed_for(ln, col, s, inverse_f, geo.length())?;
        out.push(Move::Arc {
            to,
            center,
            plane,
            dir,
            extra_turns,
            feed,
        });
        s.position = to;
        Ok(())
    }

    fn cycle(
        &mut self,
        ln: u32,
        col: u32,
        code: u16,
        g: &mut Gathered,
        s: &mut State,
        out: &mut Vec<Move>,
    ) -> R<()> {
        if s.plane != Plane::XY {
            return Err(Diagnostic::error(
                ln,
                col,
                "canned cycles are supported in the XY plane (G17) only",
            ));
        }
        if s.feed_mode == FeedMode::InverseTime {
            return Err(Diagnostic::error(
                ln,
                col,
                "canned cycles cannot run in inverse-time feed mode (G93)",
            )
            .with_code(GrblError::UnsupportedCommand));
        }
        let feed = match s.feed {
            Some(f) if f > 0.0 => f,
            _ => {
                return Err(Diagnostic::error(ln, col, "drilling cycle without a feed")
                    .with_code(GrblError::UndefinedFeedRate))
            }
        };
        if let Some(z) = g.take(b'Z') {
            s.cycle_z = Some(self.len(s, z));
        }
        if let Some(r) = g.take(b'R') {
            s.cycle_r = Some(self.len(s, r));
        }
        if let Some(q) = g.take(b'Q') {
            let q = self.len(s, q);
            if q <= 0.0 {
                return Err(Diagnostic::error(ln, col, "peck depth Q must be positive"));
            }
            s.cycle_q = Some(q);
        }
        if let Some(p) = g.val(b'P') {
            g.take(b'P');
            s.cycle_p = Some(self.seconds(b'P', p));
        }
        let repeat_letter = if self.rules.cycle_repeat_k {
            b'K'
        } else {
            b'L'
        };
        let repeats = match g.take(repeat_letter) {
            Some(l) if l.v >= 1.0 && l.v.fract() == 0.0 => l.v as u32,
            Some(l) => {
                return Err(Diagnostic::error(
                    ln,
                    l.col,
                    "the repeat count must be a whole number of at least 1",
                ))
            }
            None => 1,
        };
        let (Some(zw), Some(rw)) = (s.cycle_z, s.cycle_r) else {
            return Err(Diagnostic::error(
                ln,
                col,
                "drilling cycle needs Z (bottom) and R (retract plane)",
            )
            .with_code(GrblError::ValueWordMissing));
        };
        let kind = match code {
            810 | 850 | 860 => CycleKind::Simple,
            820 | 890 => CycleKind::Dwell {
                seconds: s.cycle_p.unwrap_or(0.0),
            },
            830 | 730 => {
                let peck = s.cycle_q.ok_or_else(|| {
                    Diagnostic::error(ln, col, "peck cycle needs Q (the peck depth)")
                        .with_code(GrblError::ValueWordMissing)
                })?;
                if code == 830 {
                    CycleKind::Peck {
                        peck,
                        clearance: self.options.g83_clearance,
                    }
                } else {
                    CycleKind::ChipBreak {
                        peck,
                        retract: self.options.g73_retract,
                    }
                }
            }
            _ => unreachable!("only supported cycles reach here"),
        };
        let shift = s.shift(self.options.work_offsets[0]);
        let xv = g.take(b'X').map(|v| self.len(s, v));
        let yv = g.take(b'Y').map(|v| self.len(s, v));
        for _ in 0..repeats {
            let z0 = s.position.z;
            let (x, y, r, bottom) = if s.distance == Distance::Incremental {
                let r = z0 + rw;
                (
                    s.position.x + xv.unwrap_or(0.0),
                    s.position.y + yv.unwrap_or(0.0),
                    r,
                    r + zw,
                )
            } else {
                (
                    xv.map_or(s.position.x, |v| v + shift.x),
                    yv.map_or(s.position.y, |v| v + shift.y),
                    rw + shift.z,
                    zw + shift.z,
                )
            };
            if bottom > r {
                return Err(Diagnostic::error(
                    ln,
                    col,
                    format!("cycle bottom Z ({bottom:.4} mm) is above its R plane ({r:.4} mm)"),
                ));
            }
            let clear = z0.max(r);
            let end_z = match s.retract {
                RetractMode::Initial => clear,
                RetractMode::RPlane => r,
            };
            let c = DrillCycle {
                kind,
                at: DVec2::new(x, y),
                clear_z: clear,
                retract_z: r,
                bottom_z: bottom,
                end_z,
                feed,
            };
            match code {
                730 | 810 | 820 | 830 => out.push(Move::Cycle(c)),
                _ => {
                    // Boring cycles: feed out (G85, G89) or spindle stop and rapid out (G86).
                    let moves = expand_cycle(&c, s.position);
                    let n = moves.len();
                    for m in moves.into_iter().take(n - 1) {
                        out.push(m);
                    }
                    if code == 860 {
                        out.push(Move::Spindle {
                            rpm: 0.0,
                            dir: None,
                        });
                        out.push(Move::Rapid {
                            to: DVec3::new(x, y, end_z),
                        });
                        if let Some(dir) = s.spindle {
                            out.push(Move::Spindle {
                                rpm: s.spindle_rpm,
                                dir: Some(dir),
                            });
                        }
                    } else {
                        out.push(Move::Linear {
                            to: DVec3::new(x, y, r),
                            feed,
                        });
                        if end_z != r {
                            out.push(Move::Rapid {
                                to: DVec3::new(x, y, end_z),
                            });
                        }
                    }
                }
            }
            s.position = DVec3::new(x, y, end_z);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gcode::spline::NurbsBlock;

    /// A state with every field away from its power-on value.
    fn busy_state() -> State {
        let mut s = State::new(&Options::new(Dialect::LinuxCnc));
        s.position = DVec3::new(1.0, 2.0, 3.0);
        s.motion = Motion::Cycle(830);
        s.plane = Plane::YZ;
        s.units = Units::Inch;
        s.distance = Distance::Incremental;
        s.arc_distance = Distance::Absolute;
        s.feed_mode = FeedMode::InverseTime;
        s.feed = Some(250.0);
        s.work_offset = 7;
        s.work_offsets[7] = DVec3::new(-4.0, 5.0, -6.0);
        s.g92 = DVec3::new(0.5, 0.0, -0.5);
        s.g92_active = true;
        s.tool_length = 12.5;
        s.cutter = Some(CutterMode {
            side: CompSide::Right,
            radius: 3.0,
        });
        s.tool = Some(4);
        s.selected_tool = Some(5);
        s.spindle = Some(SpindleDir::Ccw);
        s.spindle_rpm = 9000.0;
        s.mist = true;
        s.flood = true;
        s.retract = RetractMode::RPlane;
        s.cycle_r = Some(1.0);
        s.cycle_z = Some(-2.0);
        s.cycle_q = Some(0.5);
        s.cycle_p = Some(0.25);
        s.home = [DVec3::new(7.0, 8.0, 9.0), DVec3::new(-1.0, -2.0, -3.0)];
        s.ended = true;
        s.spline.last_g5_pq = Some(DVec2::new(1.0, -1.0));
        s.spline.nurbs = Some(NurbsBlock {
            points: vec![DVec2::ZERO, DVec2::new(1.0, 2.0), DVec2::new(3.0, 1.0)],
            weights: vec![1.0, 2.0, 1.0],
            order: 3,
            line: 17,
        });
        s
    }

    proptest::proptest! {
        /// The libm-free rounding of G and M codes is `f64::round` for every value:
        /// whole numbers, exact halves and their neighbours, the range ends, negatives
        /// and non-finite values.
        #[test]
        fn round_half_away_is_f64_round(
            k in 0u64..100_000,
            ulps in -3i64..=3,
            raw in proptest::prelude::any::<u64>(),
        ) {
            let mut cases = vec![f64::from_bits(raw), 4_503_599_627_370_496.0, -0.5, -0.0];
            for base in [k as f64, k as f64 + 0.5, (1u64 << 52) as f64 - k as f64] {
                let bits = base.to_bits() as i64 + ulps;
                cases.push(f64::from_bits(bits as u64));
            }
            for x in cases {
                let (got, want) = (round_half_away(x), x.round());
                proptest::prop_assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "{x:e}: {got:e} against {want:e}"
                );
            }
        }
    }

    #[test]
    fn copy_from_gives_the_clone() {
        let busy = busy_state();
        let fresh = State::new(&Options::new(Dialect::Generic));
        assert_ne!(busy, fresh);
        // Into a fresh state, back into a busy one, and with an open NURBS block of
        // another length on both sides.
        let mut s = fresh.clone();
        s.copy_from(&busy);
        assert_eq!(s, busy);
        s.copy_from(&fresh);
        assert_eq!(s, fresh);
        let mut other = busy.clone();
        if let Some(n) = &mut other.spline.nurbs {
            n.points.truncate(1);
            n.weights.truncate(1);
        }
        s = busy.clone();
        s.copy_from(&other);
        assert_eq!(s, other);
    }

    #[test]
    fn a_rejected_line_leaves_the_state_and_the_next_line_runs() {
        let mut i = Interpreter::new(Options::new(Dialect::Generic));
        i.line(1, "G21 G90 G1 X1 Y0 F100").unwrap();
        let before = i.state().clone();
        // The end is 2 mm from the centre, the start 1 mm: refused, nothing changes.
        assert!(i.line(2, "G91 G2 X3 Y0 I1 J0 F50").is_err());
        assert_eq!(*i.state(), before);
        let m = i.line(3, "X2").unwrap();
        assert_eq!(
            m,
            vec![Move::Linear {
                to: DVec3::new(2.0, 0.0, 0.0),
                feed: 100.0
            }]
        );
        assert_eq!(i.state().position, DVec3::new(2.0, 0.0, 0.0));
        assert_eq!(i.state().feed, Some(100.0));
    }

    #[test]
    fn unused_words_warned_in_letter_order() {
        let mut i = Interpreter::new(Options::new(Dialect::Generic));
        i.line(1, "G0 X1 Q2 K3 L4").unwrap();
        let cols: Vec<u32> = i.take_warnings().iter().map(|w| w.column).collect();
        // K (column 10), L (13), Q (7): by letter, not by column.
        assert_eq!(cols, vec![10, 13, 7]);
    }
}
