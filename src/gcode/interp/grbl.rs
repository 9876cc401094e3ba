//! How Grbl 1.1h reads a block, in the order `gc_execute_line` (gnea/grbl `grbl/gcode.c`)
//! checks it, so that the Grbl dialects reject a line with the error number Grbl gives:
//!
//! - **Step 2**, word by word as written: the letter and number (lexer: 1, 2); a G or M
//!   code Grbl lacks (20) or with a decimal it does not take (23); a second command that
//!   uses the axis words (24, checked before the modal group); two codes of one modal group
//!   (21); a letter Grbl lacks (20); `T` above 255 (38, before the repeat check); a repeated
//!   word (25); negative `F`, `N`, `P`, `T` or `S` (4).
//! - **Step 3**, in its numbered order: `N` above 10 000 000 (27); G93 motion without `F`
//!   (22); G4 without `P` (28); G43.1 with axis words other than Z alone (37); G10 without
//!   axis words (26), with neither `L` nor `P` (28), `P` past the last work offset (29), an
//!   `L` other than 2 and 20 or `G10 L2 R` (20); G92 without axis words (26); G53 outside
//!   G0/G1 (30); axis words while G80 is active, even for G10/G28/G92 (31); then the
//!   motion: a feed motion without a feed (22), an arc or probe without axis words (26), an
//!   arc without axis words in its plane (32). The arc's geometry (33, 34, 35) is checked
//!   where the arc is computed, and words nobody used (36) last of all.

use super::{
    format_number, g_group, m_group, Diagnostic, FeedMode, Gathered, GrblError, Interpreter,
    Motion, Rules, State, Val, R,
};
use crate::gcode::lex::Block;
use crate::toolpath::Plane;

/// Which command of the block owns its axis words (Grbl's `axis_command`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum AxisCommand {
    None,
    /// G10, G28, G30, G92.
    NonModal,
    /// G0, G1, G2, G3, G38.x (or axis words alone: the modal motion).
    Motion,
    /// G43.1, G49 (and G43 where supported).
    ToolLength,
}

/// Grbl's split of a code into its integer and its hundredths (`mantissa`).
fn split(v: f64) -> (u16, u16) {
    let int = v.trunc();
    (int as u16, (100.0 * (v - int)).round() as u16)
}

/// Claims the axis words for `kind`, or fails as Grbl does when a second command wants them.
fn claim(axis: &mut AxisCommand, kind: AxisCommand) -> Result<(), GrblError> {
    if *axis != AxisCommand::None {
        return Err(GrblError::AxisCommandConflict);
    }
    *axis = kind;
    Ok(())
}

/// One G word as Grbl's step 2 reads it: the code × 10 it stands for, or Grbl's error.
fn g_word(v: f64, rules: &Rules, axis: &mut AxisCommand) -> Result<u16, GrblError> {
    use GrblError::{CommandValueNotInteger as NotInteger, UnsupportedCommand as Unsupported};
    if !(0.0..256.0).contains(&v) {
        return Err(Unsupported);
    }
    let (int, mut mant) = split(v);
    let code = match int {
        10 | 28 | 30 | 92 | 4 | 53 => {
            if matches!(int, 10 | 28 | 30 | 92) && mant == 0 {
                claim(axis, AxisCommand::NonModal)?;
            }
            if matches!(int, 28 | 30 | 92) {
                if mant != 0 && mant != 10 {
                    return Err(Unsupported);
                }
                let c = int * 10 + mant / 10;
                mant = 0;
                c
            } else {
                int * 10
            }
        }
        0..=3 | 38 => {
            claim(axis, AxisCommand::Motion)?;
            if int == 38 {
                if !matches!(mant, 20 | 30 | 40 | 50) {
                    return Err(Unsupported);
                }
                let c = 380 + mant / 10;
                mant = 0;
                c
            } else {
                int * 10
            }
        }
        // grblHAL's canned cycles are motion modes too.
        73 | 81 | 82 | 83 | 85 | 86 | 89 if rules.cycles => {
            claim(axis, AxisCommand::Motion)?;
            int * 10
        }
        98 | 99 if rules.cycles => int * 10,
        80 | 17..=21 | 40 | 54..=59 | 93 | 94 => int * 10,
        90 | 91 if mant == 0 => int * 10,
        90 | 91 => {
            // G91.1 only (G90.1 is not supported).
            if mant != 10 || int == 90 {
                return Err(Unsupported);
            }
            mant = 0;
            911
        }
        43 | 49 => {
            claim(axis, AxisCommand::ToolLength)?;
            let c = if int == 49 {
                490
            } else if mant == 10 {
                431
            } else if mant == 0 && rules.g43_h {
                430
            } else {
                return Err(Unsupported);
            };
            mant = 0;
            c
        }
        61 => {
            if mant != 0 {
                return Err(Unsupported);
            }
            610
        }
        _ => return Err(Unsupported),
    };
    if mant > 0 {
        return Err(NotInteger);
    }
    Ok(code)
}

/// One M word as Grbl's step 2 reads it (M7 only where the build has it, M6 on the
/// derivatives with a tool change).
fn m_word(v: f64, rules: &Rules) -> Result<u16, GrblError> {
    if !(0.0..256.0).contains(&v) {
        return Err(GrblError::UnsupportedCommand);
    }
    let (int, mant) = split(v);
    if mant > 0 {
        return Err(GrblError::CommandValueNotInteger);
    }
    match int {
        0..=5 | 8 | 9 | 30 => Ok(int),
        7 if rules.mist => Ok(7),
        6 if rules.m6 => Ok(6),
        _ => Err(GrblError::UnsupportedCommand),
    }
}

/// The value letters Grbl reads (Q and H only on the derivatives with cycles and G43).
fn value_letter(l: u8, rules: &Rules) -> bool {
    matches!(
        l,
        b'F' | b'I' | b'J' | b'K' | b'L' | b'N' | b'P' | b'R' | b'S' | b'T' | b'X' | b'Y' | b'Z'
    ) || (l == b'Q' && rules.cycles)
        || (l == b'H' && rules.g43_h)
}

fn fail(ln: u32, col: u32, code: GrblError, msg: impl Into<String>) -> Diagnostic {
    Diagnostic::error(ln, col, msg).with_code(code)
}

impl Interpreter {
    /// Step 2 of `gc_execute_line`: the words in the order written.
    /// `g` comes in empty and holds the words read before a fault.
    pub(super) fn gather_grbl(&mut self, ln: u32, block: &Block, g: &mut Gathered) -> R<()> {
        let rules = self.rules;
        let dialect = self.options.dialect;
        let mut axis = AxisCommand::None;
        for w in &block.words {
            let col = w.column;
            let v = w.value;
            match w.letter {
                b'G' => {
                    let code = g_word(v, &rules, &mut axis).map_err(|e| {
                        let msg = match e {
                            GrblError::AxisCommandConflict => format!(
                                "G{}: two commands in this block both use the axis words",
                                format_number(v)
                            ),
                            GrblError::CommandValueNotInteger => {
                                format!("G{} is not a code {dialect:?} has", format_number(v))
                            }
                            _ => format!("G{} is not supported by {dialect:?}", format_number(v)),
                        };
                        fail(ln, col, e, msg)
                    })?;
                    let grp = g_group(code).ok_or_else(|| {
                        fail(
                            ln,
                            col,
                            GrblError::UnsupportedCommand,
                            format!("unknown code G{}", format_number(v)),
                        )
                    })?;
                    if let Some((other, _)) = g.g[grp] {
                        return Err(fail(
                            ln,
                            col,
                            GrblError::ModalGroupViolation,
                            format!(
                                "G{} and G{} are in the same modal group; one block may hold \
                                 only one of them",
                                format_number(other as f64 / 10.0),
                                format_number(v)
                            ),
                        ));
                    }
                    if grp == super::G_MOTION && code != 800 {
                        g.motion_code_col = Some(col);
                    }
                    g.g[grp] = Some((code, col));
                }
                b'M' => {
                    let code = m_word(v, &rules).map_err(|e| {
                        fail(
                            ln,
                            col,
                            e,
                            format!("M{} is not supported by {dialect:?}", format_number(v)),
                        )
                    })?;
                    let grp = m_group(code).ok_or_else(|| {
                        fail(
                            ln,
                            col,
                            GrblError::UnsupportedCommand,
                            format!("unknown code M{}", format_number(v)),
                        )
                    })?;
                    if let Some((other, _)) = g.m[grp] {
                        return Err(fail(
                            ln,
                            col,
                            GrblError::ModalGroupViolation,
                            format!(
                                "M{other} and M{code} are in the same modal group; one block \
                                 may hold only one of them"
                            ),
                        ));
                    }
                    g.m[grp] = Some((code, col));
                }
                l => {
                    let c = l as char;
                    if !value_letter(l, &rules) {
                        return Err(fail(
                            ln,
                            col,
                            GrblError::UnsupportedCommand,
                            format!("`{c}` words are not supported by {dialect:?}"),
                        ));
                    }
                    if l == b'T' && v > 255.0 {
                        return Err(fail(
                            ln,
                            col,
                            GrblError::MaxValueExceeded,
                            "tool number above 255",
                        ));
                    }
                    let slot = if l == b'N' {
                        &mut g.n
                    } else {
                        &mut g.vals[(l - b'A') as usize]
                    };
                    if slot.is_some() {
                        return Err(fail(
                            ln,
                            col,
                            GrblError::WordRepeated,
                            format!("`{c}` appears twice in the block"),
                        ));
                    }
                    if v < 0.0 && matches!(l, b'F' | b'N' | b'P' | b'T' | b'S') {
                        return Err(fail(
                            ln,
                            col,
                            GrblError::NegativeValue,
                            format!("`{c}` must not be negative"),
                        ));
                    }
                    *slot = Some(Val {
                        v,
                        col,
                        point: w.has_point,
                    });
                    if l != b'N' {
                        g.present |= 1 << (l - b'A');
                    }
                }
            }
        }
        if axis == AxisCommand::None && g.has_axes() {
            axis = AxisCommand::Motion;
        }
        g.axis_command = axis;
        Ok(())
    }

    /// The checks of step 3 that come before the motion's geometry, in Grbl's order.
    pub(super) fn grbl_step3(&self, ln: u32, g: &Gathered, s: &State) -> R<()> {
        use GrblError as E;
        // [0] The line number.
        if let Some(n) = g.n {
            if n.v.trunc() > 10_000_000.0 {
                return Err(fail(
                    ln,
                    n.col,
                    E::InvalidLineNumber,
                    "line number above 10000000",
                ));
            }
        }
        let code = |grp: usize| g.g[grp].map(|(c, _)| c);
        let motion = match code(super::G_MOTION) {
            Some(0) => Motion::Rapid,
            Some(10) => Motion::Linear,
            Some(20) => Motion::CwArc,
            Some(30) => Motion::CcwArc,
            Some(800) => Motion::None,
            Some(c @ 382..=385) => Motion::Probe(c),
            Some(c) => Motion::Cycle(c),
            None => s.motion,
        };
        let feed_mode = match code(super::G_FEED_MODE) {
            Some(930) => FeedMode::InverseTime,
            Some(_) => FeedMode::PerMinute,
            None => s.feed_mode,
        };
        let f = g.val(b'F');
        let motion_cmd = g.axis_command == AxisCommand::Motion;
        let mcol = g.motion_code_col.unwrap_or_else(|| g.first_axis_col());
        // [2] Inverse time needs F on every feed motion.
        if feed_mode == FeedMode::InverseTime
            && motion_cmd
            && !matches!(motion, Motion::None | Motion::Rapid)
            && f.is_none()
        {
            return Err(fail(
                ln,
                mcol,
                E::UndefinedFeedRate,
                "G93 (inverse time) needs an F word on every feed move",
            ));
        }
        let nonmodal = g.g[super::G_NONMODAL];
        // [10] Dwell.
        if let Some((40, col)) = nonmodal {
            if g.val(b'P').is_none() {
                return Err(fail(
                    ln,
                    col,
                    E::ValueWordMissing,
                    "G4 needs a P word (the dwell time)",
                ));
            }
        }
        // [14] G43.1 takes Z and no other axis word.
        if let Some((431, col)) = g.g[super::G_LENGTH] {
            let only_z = g.val(b'Z').is_some() && g.val(b'X').is_none() && g.val(b'Y').is_none();
            if !only_z {
                return Err(fail(
                    ln,
                    col,
                    E::G43DynamicAxisError,
                    "G43.1 takes a Z word and no other axis word",
                ));
            }
        }
        // [19] Non-modal commands.
        match nonmodal {
            Some((100, col)) => {
                if !g.has_axes() {
                    return Err(fail(ln, col, E::NoAxisWords, "G10 needs axis words"));
                }
                let (l, p) = (g.val(b'L'), g.val(b'P'));
                if l.is_none() && p.is_none() {
                    return Err(fail(
                        ln,
                        col,
                        E::ValueWordMissing,
                        "G10 needs L (2 or 20) and P (the work offset)",
                    ));
                }
                if let Some(p) = p {
                    if p.v.trunc() > 6.0 {
                        return Err(fail(
                            ln,
                            p.col,
                            E::UnsupportedCoordSys,
                            format!("G10 P{} names no work offset (P0 … P6)", format_number(p.v)),
                        ));
                    }
                }
                let l = l.map_or(0.0, |l| l.v.trunc());
                if l != 20.0 && (l != 2.0 || g.val(b'R').is_some()) {
                    let what = if l == 2.0 {
                        "G10 L2 R (rotation) is not supported".to_string()
                    } else {
                        format!("G10 L{} is not supported (L2 or L20)", format_number(l))
                    };
                    return Err(fail(ln, col, E::UnsupportedCommand, what));
                }
            }
            Some((920, col)) if !g.has_axes() => {
                return Err(fail(ln, col, E::NoAxisWords, "G92 needs axis words"));
            }
            Some((530, col)) if !matches!(motion, Motion::Rapid | Motion::Linear) => {
                return Err(fail(
                    ln,
                    col,
                    E::G53InvalidMotionMode,
                    "G53 needs G0 or G1 (machine coordinates for straight moves only)",
                ));
            }
            _ => {}
        }
        // [20] Motion.
        if motion == Motion::None {
            if g.has_axes() {
                return Err(fail(
                    ln,
                    g.first_axis_col(),
                    E::AxisWordsExist,
                    "axis words while G80 (no motion mode) is active",
                ));
            }
        } else if motion_cmd && motion != Motion::Rapid {
            let feed = match feed_mode {
                FeedMode::InverseTime => f.map_or(0.0, |f| f.v),
                _ => match f {
                    Some(f) => f.v,
                    None if s.feed_mode == FeedMode::PerMinute => s.feed.unwrap_or(0.0),
                    None => 0.0,
                },
            };
            if feed == 0.0 {
                return Err(fail(
                    ln,
                    mcol,
                    E::UndefinedFeedRate,
                    "feed move without a feed (no F word yet)",
                ));
            }
            let arc = matches!(motion, Motion::CwArc | Motion::CcwArc);
            if (arc || matches!(motion, Motion::Probe(_))) && !g.has_axes() {
                let what = if arc { "arc" } else { "probe" };
                return Err(fail(
                    ln,
                    mcol,
                    E::NoAxisWords,
                    format!("{what} without axis words"),
                ));
            }
            if arc {
                let plane = match code(super::G_PLANE) {
                    Some(170) => Plane::XY,
                    Some(180) => Plane::XZ,
                    Some(_) => Plane::YZ,
                    None => s.plane,
                };
                let (a, b) = match plane {
                    Plane::XY => (b'X', b'Y'),
                    Plane::XZ => (b'Z', b'X'),
                    Plane::YZ => (b'Y', b'Z'),
                };
                if g.val(a).is_none() && g.val(b).is_none() {
                    return Err(fail(
                        ln,
                        mcol,
                        E::NoAxisWordsInPlane,
                        format!(
                            "arc without an end point in its plane ({} or {} word)",
                            a as char, b as char
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}
