//! Warping canon by a probed surface: every motion's Z gets the surface's height at its
//! XY added, and feed moves are cut into pieces short enough to follow the surface.
//!
//! What happens to each kind of move:
//! - **Linear** feed moves are cut into equal pieces no longer than `max_segment` in XY
//!   (pure Z moves stay one piece); each piece ends on the original line, lifted.
//! - **Arcs and helices** (any plane) are linearised: chords within `chordal` of the arc
//!   and no longer than `max_segment` in XY, each vertex on the original (helical) arc,
//!   lifted. The output has no arcs, since a lifted arc is no longer circular.
//! - **Rapids** keep one move: their target is lifted, the path between is not split (a
//!   rapid's clearance changes along it by however much the surface varies between its
//!   ends).
//! - **Probing moves** (G38.x) keep one move with their target lifted: they stop where
//!   the probe touches, so splitting them would change what they do.
//! - **Drilling cycles** are at one XY: the whole cycle (clear, retract, bottom and end
//!   levels) is shifted by the surface's height at the hole.
//! - **Dwells, spindle, coolant, tool changes, stops, comments** and any other move that
//!   does not move pass through unchanged.
//!
//! Every point a move reaches must be covered by the surface, or at most `margin` outside
//! it (where the edge's height is held); otherwise the move is refused with an error
//! naming its program line (`Section::source_lines`).

use super::{trim, Surface};
use crate::error::{Error, Result};
use crate::geom::{DVec2, DVec3};
use crate::toolpath::{ArcGeometry, Move, Plane, Section, Toolpath};

/// Most moves a warped program may have, so a tiny segment length cannot exhaust memory.
pub const MAX_WARPED_MOVES: usize = 20_000_000;

/// How [`warp`] follows the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarpOptions {
    /// Longest piece (mm, measured in XY) a feed move is cut into.
    pub max_segment: f64,
    /// Largest distance (mm) between an arc and the chords replacing it.
    pub chordal: f64,
    /// How far (mm) outside the surface's coverage a point may be; there the height of
    /// the nearest covered point is used. 0 refuses anything outside.
    pub margin: f64,
    /// Where the tool is before the program; `None`: at the first motion's target (so a
    /// first feed move is not split along a path the machine may not take).
    pub start: Option<DVec3>,
}

impl Default for WarpOptions {
    fn default() -> Self {
        WarpOptions {
            max_segment: 1.0,
            chordal: 0.01,
            margin: 0.0,
            start: None,
        }
    }
}

impl WarpOptions {
    /// Checks the lengths are positive and finite (margin may be 0).
    pub fn check(&self) -> Result<()> {
        if !(self.max_segment.is_finite() && self.max_segment > 0.0) {
            return Err(Error::invalid(format!(
                "the longest segment must be a positive length, not {}",
                self.max_segment
            )));
        }
        if !(self.chordal.is_finite() && self.chordal > 0.0) {
            return Err(Error::invalid(format!(
                "the chordal tolerance must be a positive length, not {}",
                self.chordal
            )));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(Error::invalid(format!(
                "the margin must be a length of 0 or more, not {}",
                self.margin
            )));
        }
        Ok(())
    }
}

/// Warps `tp` by the surface `s`: see the module documentation for what each move becomes.
/// Sections keep their names, tools and feeds; `source_lines` (when present) give every
/// new move the line of the move it came from.
pub fn warp(tp: &Toolpath, s: &Surface, opts: &WarpOptions) -> Result<Toolpath> {
    opts.check()?;
    let mut w = Warper { s, opts, total: 0 };
    let mut pos = opts
        .start
        .or_else(|| tp.first_position())
        .unwrap_or(DVec3::ZERO);
    let mut out = Toolpath::new(tp.name.clone());
    for sec in &tp.sections {
        let mut o = Section {
            name: sec.name.clone(),
            tool: sec.tool,
            tool_description: sec.tool_description.clone(),
            feed: sec.feed,
            spindle_rpm: sec.spindle_rpm,
            moves: Vec::with_capacity(sec.moves.len()),
            source_lines: Vec::new(),
            engagement_limit_deg: sec.engagement_limit_deg,
        };
        let lines = sec.source_lines.len() == sec.moves.len();
        for (i, m) in sec.moves.iter().enumerate() {
            let before = o.moves.len();
            w.one(pos, m, &mut o.moves).map_err(|e| {
                if lines {
                    e.at_line(sec.source_lines[i] as usize)
                } else {
                    e.context(format_args!("section `{}`, move {}", sec.name, i + 1))
                }
            })?;
            if lines {
                let n = o.moves.len() - before;
                o.source_lines
                    .extend(std::iter::repeat_n(sec.source_lines[i], n));
            }
            if let Some(t) = m.target() {
                pos = t;
            }
        }
        out.sections.push(o);
    }
    Ok(out)
}

struct Warper<'a> {
    s: &'a Surface,
    opts: &'a WarpOptions,
    total: usize,
}

impl Warper<'_> {
    /// The surface's height at `p`'s XY, or the error saying `p` is outside.
    fn height(&self, p: DVec3, what: &str) -> Result<f64> {
        let xy = DVec2::new(p.x, p.y);
        self.s.z_within(xy, self.opts.margin).map_err(|o| {
            Error::invalid(format!(
                "{what} X{} Y{}, {} mm outside the height map, which covers {}",
                trim(p.x),
                trim(p.y),
                trim(o.distance),
                self.s.describe_bounds()
            ))
            .hint(if self.opts.margin > 0.0 {
                "probe a larger area"
            } else {
                "probe a larger area, or allow a margin (--margin MM) over which the edge's \
                 height is held"
            })
        })
    }

    fn lift(&self, p: DVec3, what: &str) -> Result<DVec3> {
        Ok(DVec3::new(p.x, p.y, p.z + self.height(p, what)?))
    }

    /// Number of equal pieces that keep each within `max_segment` of a length `len`.
    fn pieces(&self, len: f64) -> f64 {
        ((len / self.opts.max_segment) * (1.0 - 1e-12))
            .ceil()
            .max(1.0)
    }

    /// `n` more moves, unless that makes more than [`MAX_WARPED_MOVES`].
    fn budget(&self, n: f64) -> Result<usize> {
        if n + self.total as f64 > MAX_WARPED_MOVES as f64 {
            return Err(Error::invalid(format!(
                "cutting moves into {} mm pieces makes more than {MAX_WARPED_MOVES} moves",
                self.opts.max_segment
            ))
            .hint("use a longer segment length"));
        }
        Ok(n as usize)
    }

    fn push(&mut self, m: Move, out: &mut Vec<Move>) {
        self.total += 1;
        out.push(m);
    }

    fn one(&mut self, from: DVec3, m: &Move, out: &mut Vec<Move>) -> Result<()> {
        match m {
            Move::Rapid { to } => {
                let to = self.lift(*to, "the rapid to")?;
                self.push(Move::Rapid { to }, out);
            }
            Move::Linear { to, feed } => {
                let to = *to;
                let n =
                    self.budget(self.pieces(DVec2::new(to.x - from.x, to.y - from.y).length()))?;
                for k in 1..=n {
                    let p = if k == n {
                        to
                    } else {
                        from.lerp(to, k as f64 / n as f64)
                    };
                    let p = self.lift(p, "the feed move passes")?;
                    self.push(Move::Linear { to: p, feed: *feed }, out);
                }
            }
            Move::Arc {
                to,
                center,
                plane,
                dir,
                extra_turns,
                feed,
            } => {
                let g = ArcGeometry::new(from, *to, *center, *plane, *dir, *extra_turns);
                // An upper bound of the XY length of any part of the arc.
                let xy_len = match plane {
                    Plane::XY => {
                        g.sweep.abs() * g.radius.max(g.end_radius) + (g.end_radius - g.radius).abs()
                    }
                    _ => g.length(),
                };
                let n = self
                    .budget((g.segments_for(self.opts.chordal) as f64).max(self.pieces(xy_len)))?;
                for k in 1..=n {
                    let p = if k == n {
                        *to
                    } else {
                        g.point_at(k as f64 / n as f64)
                    };
                    let p = self.lift(p, "the arc passes")?;
                    self.push(Move::Linear { to: p, feed: *feed }, out);
                }
            }
            // A probing move is not split (it stops where the probe touches); its target is
            // lifted like a feed move's.
            Move::Probe { to, feed, kind } => {
                let to = self.lift(*to, "the probing move to")?;
                self.push(
                    Move::Probe {
                        to,
                        feed: *feed,
                        kind: *kind,
                    },
                    out,
                );
            }
            Move::Cycle(c) => {
                let dz = self.height(DVec3::new(c.at.x, c.at.y, 0.0), "the drilling cycle at")?;
                let mut c = *c;
                c.clear_z += dz;
                c.retract_z += dz;
                c.bottom_z += dz;
                c.end_z += dz;
                self.push(Move::Cycle(c), out);
            }
            // Moves that do not move (dwell, spindle, coolant, tool change, stop, comment,
            // and whatever the canon grows that does not move) pass through.
            other => self.push(other.clone(), out),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::{GridSpec, HeightMap, Interpolation};
    use super::*;
    use crate::toolpath::{ArcDir, CycleKind, DrillCycle, ProbeKind};

    fn plane(p: DVec2) -> f64 {
        -0.2 + 0.004 * p.x + 0.003 * p.y
    }

    fn surface() -> Surface {
        let g = GridSpec::new(DVec2::ZERO, DVec2::new(100.0, 60.0), 20.0).unwrap();
        HeightMap::sampled(g, plane)
            .surface(Interpolation::NaturalNeighbor)
            .unwrap()
    }

    fn program(moves: Vec<Move>) -> Toolpath {
        let n = moves.len() as u32;
        Toolpath {
            name: "t".into(),
            sections: vec![Section {
                name: "s".into(),
                moves,
                source_lines: (10..10 + n).collect(),
                ..Default::default()
            }],
        }
    }

    #[test]
    fn rapids_dwells_and_cycles() {
        let c = DrillCycle {
            kind: CycleKind::Peck {
                peck: 1.0,
                clearance: crate::toolpath::PECK_CLEARANCE,
            },
            at: DVec2::new(50.0, 30.0),
            clear_z: 5.0,
            retract_z: 1.0,
            bottom_z: -3.0,
            end_z: 5.0,
            feed: 100.0,
        };
        let tp = program(vec![
            Move::Rapid {
                to: DVec3::new(0.0, 0.0, 5.0),
            },
            Move::Rapid {
                to: DVec3::new(80.0, 40.0, 5.0),
            },
            Move::Dwell { seconds: 1.0 },
            Move::ToolChange { number: 2 },
            Move::Cycle(c),
            Move::Comment("x".into()),
            Move::Probe {
                to: DVec3::new(80.0, 40.0, -10.0),
                feed: 50.0,
                kind: ProbeKind::Toward,
            },
        ]);
        let w = warp(&tp, &surface(), &WarpOptions::default()).unwrap();
        let m = &w.sections[0].moves;
        assert_eq!(m.len(), 7, "rapids and probing moves are not split");
        assert_eq!(w.sections[0].source_lines, vec![10, 11, 12, 13, 14, 15, 16]);
        let lifted = -10.0 + plane(DVec2::new(80.0, 40.0));
        assert!(
            matches!(m[6], Move::Probe { to, feed: 50.0, kind: ProbeKind::Toward }
                if (to - DVec3::new(80.0, 40.0, lifted)).length() < 1e-9),
            "{:?}",
            m[6]
        );
        let dz = plane(DVec2::new(80.0, 40.0));
        assert!((m[1].target().unwrap().z - (5.0 + dz)).abs() < 1e-9);
        assert_eq!(m[2], Move::Dwell { seconds: 1.0 });
        assert_eq!(m[3], Move::ToolChange { number: 2 });
        let Move::Cycle(d) = &m[4] else {
            panic!("{:?}", m[4])
        };
        let dz = plane(c.at);
        assert_eq!(d.at, c.at);
        for (a, b) in [
            (d.clear_z, c.clear_z),
            (d.retract_z, c.retract_z),
            (d.bottom_z, c.bottom_z),
            (d.end_z, c.end_z),
        ] {
            assert!((a - b - dz).abs() < 1e-9);
        }
    }

    #[test]
    fn helix_is_linearised_and_lifted() {
        let from = DVec3::new(60.0, 30.0, 0.0);
        let tp = program(vec![
            Move::Rapid { to: from },
            Move::Arc {
                to: DVec3::new(60.0, 30.0, -2.0),
                center: DVec3::new(50.0, 30.0, 0.0),
                plane: Plane::XY,
                dir: ArcDir::Ccw,
                extra_turns: 1,
                feed: 300.0,
            },
        ]);
        let o = WarpOptions {
            max_segment: 2.0,
            chordal: 0.005,
            ..Default::default()
        };
        let w = warp(&tp, &surface(), &o).unwrap();
        let mut p = w.sections[0].moves[0].target().unwrap();
        let mut prev_angle = 0.0;
        let mut swept = 0.0;
        for m in &w.sections[0].moves[1..] {
            let Move::Linear { to, feed } = m else {
                panic!("{m:?}")
            };
            assert_eq!(*feed, 300.0);
            let xy = DVec2::new(to.x, to.y);
            let r = xy.distance(DVec2::new(50.0, 30.0));
            assert!((r - 10.0).abs() < 1e-9, "vertex on the circle: {r}");
            assert!(xy.distance(DVec2::new(p.x, p.y)) <= 2.0 + 1e-9);
            // the chord's middle is within the chordal tolerance of the circle
            let mid = (xy + DVec2::new(p.x, p.y)) * 0.5;
            assert!(10.0 - mid.distance(DVec2::new(50.0, 30.0)) <= 0.005 + 1e-12);
            let a = (xy - DVec2::new(50.0, 30.0)).to_angle();
            let mut d = a - prev_angle;
            if d < -1e-9 {
                d += std::f64::consts::TAU;
            }
            swept += d;
            prev_angle = a;
            // helix z is linear in the swept angle
            let z_prog = -2.0 * swept / (2.0 * std::f64::consts::TAU);
            assert!((to.z - z_prog - plane(xy)).abs() < 1e-6, "{to}");
            p = *to;
        }
        assert!((swept - 2.0 * std::f64::consts::TAU).abs() < 1e-6);
        assert!((p - DVec3::new(60.0, 30.0, -2.0 + plane(DVec2::new(60.0, 30.0)))).length() < 1e-9);
    }

    #[test]
    fn outside_names_the_line_and_margin_holds_the_edge() {
        let tp = program(vec![
            Move::Rapid {
                to: DVec3::new(10.0, 10.0, 1.0),
            },
            Move::Linear {
                to: DVec3::new(10.0, 10.0, -0.1),
                feed: 100.0,
            },
            Move::Linear {
                to: DVec3::new(100.5, 10.0, -0.1),
                feed: 100.0,
            },
        ]);
        let e = warp(&tp, &surface(), &WarpOptions::default()).unwrap_err();
        assert_eq!(e.location.line, Some(12));
        assert!(e.message.contains("X100.5 Y10"), "{e}");
        assert!(e.message.contains("0.5 mm outside"), "{e}");
        assert!(e.message.contains("X 0..100 Y 0..60"), "{e}");
        let o = WarpOptions {
            margin: 0.5,
            ..Default::default()
        };
        let w = warp(&tp, &surface(), &o).unwrap();
        let last = w.sections[0].moves.last().unwrap().target().unwrap();
        assert!((last.z - (-0.1 + plane(DVec2::new(100.0, 10.0)))).abs() < 1e-9);
    }

    #[test]
    fn bad_options_and_runaway_splitting_are_refused() {
        let tp = program(vec![Move::Linear {
            to: DVec3::new(90.0, 50.0, 0.0),
            feed: 100.0,
        }]);
        for o in [
            WarpOptions {
                max_segment: 0.0,
                ..Default::default()
            },
            WarpOptions {
                chordal: f64::NAN,
                ..Default::default()
            },
            WarpOptions {
                margin: -1.0,
                ..Default::default()
            },
        ] {
            assert!(warp(&tp, &surface(), &o).is_err(), "{o:?}");
        }
        let o = WarpOptions {
            max_segment: 1e-6,
            start: Some(DVec3::ZERO),
            ..Default::default()
        };
        let e = warp(&tp, &surface(), &o).unwrap_err();
        assert!(e.message.contains("more than"), "{e}");
    }
}
