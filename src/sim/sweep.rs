//! The swept volume of a cutter along one motion, removed from the dexels of a tile.
//!
//! The cutter is its profile from [`Cutter::height_at`] (the one the CAM uses): at
//! radial distance `d ≤ R` the cutting surface is `h(d)` above the tip, the fluted part
//! reaches `flute_length` above the tip, the shank (its own diameter) up to `stick_out`,
//! and the holder above that. For a column at cell centre `p`, the tool position along
//! the motion that cuts deepest is found exactly:
//!
//! - lines: with `s` the distance travelled in XY and `g` the slope, the bottom of the
//!   cutter over `p` is `z(s) + h(√(q² + (a − s)²))`, a convex function of `s` (every
//!   profile is convex and non-decreasing in `d`). Flat, ball and sharp cone profiles
//!   have closed-form minima; bull-nose and tipped cones use a golden-section search.
//! - arcs and helices in XY: the angles at which `p` lies under the cutter form
//!   intervals (one per turn); on each, the minimum is at the closest angle for level
//!   arcs, at an end for flat cutters, and found by golden section otherwise.
//!
//! Arcs in the XZ and YZ planes are cut into chords by the caller.

use super::dexel::{Grid, Tile};
use crate::geom::{Aabb2, DVec2, DVec3};
use crate::tool::{Cutter, CutterShape};
use std::f64::consts::TAU;

/// Removal depths below this (mm) are rounding, not material.
pub const DEPTH_EPS: f64 = 1e-4;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Profile {
    Flat,
    Ball,
    /// A sharp cone: h = d · k.
    Cone {
        k: f64,
    },
    /// Anything else: evaluated through `Cutter::height_at`.
    General,
}

/// A cutter prepared for sweeping.
#[derive(Debug, Clone)]
pub struct ToolModel {
    pub cutter: Cutter,
    radius: f64,
    profile: Profile,
    flute: f64,
    shank_r: f64,
    stick_out: f64,
    holder: Option<(f64, f64)>,
    /// Largest radius of anything on the tool (flutes, shank, holder).
    pub reach: f64,
}

impl ToolModel {
    /// Prepares `cutter`.
    pub fn new(cutter: &Cutter) -> ToolModel {
        let radius = cutter.radius();
        let profile = match cutter.shape {
            CutterShape::Flat => Profile::Flat,
            CutterShape::Ball => Profile::Ball,
            CutterShape::VBit {
                included_angle,
                tip_diameter,
            } if tip_diameter <= 0.0 => Profile::Cone {
                k: 1.0 / (included_angle * 0.5).to_radians().tan(),
            },
            CutterShape::Drill { point_angle } => Profile::Cone {
                k: 1.0 / (point_angle * 0.5).to_radians().tan(),
            },
            _ => Profile::General,
        };
        let shank_r = cutter.shank_diameter * 0.5;
        let holder = cutter.holder.map(|(d, l)| (d * 0.5, l));
        let reach = radius.max(shank_r).max(holder.map(|h| h.0).unwrap_or(0.0));
        ToolModel {
            cutter: cutter.clone(),
            radius,
            profile,
            flute: cutter.flute_length,
            shank_r,
            stick_out: cutter.stick_out.max(cutter.flute_length),
            holder,
            reach,
        }
    }

    /// Cutting radius.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// True when the profile at distance √d2 is at least `t` above the tip (so a tip at
    /// height z cannot cut below z + t there); true outside the radius.
    #[inline]
    fn bottom_ge(&self, d2: f64, t: f64) -> bool {
        let r = self.radius;
        if t <= 0.0 || d2 >= r * r {
            return t <= 0.0 || d2 > r * r;
        }
        match self.profile {
            Profile::Flat => false,
            Profile::Ball => {
                let m = r - t;
                m >= 0.0 && r * r - d2 <= m * m
            }
            Profile::Cone { k } => k * k * d2 >= t * t,
            Profile::General => self.h(d2.sqrt()) >= t,
        }
    }

    #[inline]
    fn h(&self, d: f64) -> f64 {
        match self.profile {
            Profile::Flat => 0.0,
            Profile::Ball => {
                let r = self.radius;
                r - (r * r - d * d).max(0.0).sqrt()
            }
            Profile::Cone { k } => d.min(self.radius) * k,
            Profile::General => self
                .cutter
                .height_at(d.min(self.radius))
                .unwrap_or_else(|| self.cutter.profile_height()),
        }
    }
}

/// Geometry of a sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Geo {
    /// Straight from `a` to `b` (tool tip).
    Line { a: DVec3, b: DVec3 },
    /// Arc or helix in XY about `c` of radius `r`, from angle `a0` through signed `sweep`,
    /// tip Z from `za` to `zb`.
    Arc {
        c: DVec2,
        r: f64,
        a0: f64,
        sweep: f64,
        za: f64,
        zb: f64,
    },
}

/// One primitive motion of the cutter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sweep {
    pub geo: Geo,
    /// XY bounds of everything the tool touches (expanded by its reach).
    pub bounds: Aabb2,
    /// Global index of the canon move this sweep belongs to (the first of a coalesced run).
    pub mv: u32,
    /// Global index of the last canon move it stands for (`mv` unless coalesced).
    pub last_mv: u32,
    /// Index of the tool model.
    pub tool: u16,
    /// A G0 (any material touched is a crash).
    pub rapid: bool,
    /// Starts where the previous sweep of the same tool ended (its end was cut already).
    pub continues: bool,
    /// A steep descent of a tool that cannot plunge: check material under the centre.
    pub plunge_check: bool,
}

/// What a sweep did inside one tile (lengths × cells; multiply by the cell area).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Effect {
    pub removed: f64,
    pub shank: f64,
    pub holder: f64,
    pub centre: f64,
}

impl Effect {
    fn any(&self) -> bool {
        self.removed > 0.0 || self.shank > 0.0 || self.holder > 0.0
    }
    /// Adds another effect.
    pub fn add(&mut self, o: &Effect) {
        self.removed += o.removed;
        self.shank += o.shank;
        self.holder += o.holder;
        self.centre += o.centre;
    }
}

/// The column regions the tool covers over one cell during a sweep.
#[derive(Debug, Clone, Copy)]
struct ColumnCut {
    /// Flutes: [bottom, top].
    flute: Option<(f64, f64)>,
    shank: Option<(f64, f64)>,
    holder: Option<(f64, f64)>,
    /// Closest XY distance of the tool axis.
    dmin: f64,
}

/// Golden-section minimum of `f` on [lo, hi] (with the end points considered).
fn golden(lo: f64, hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    const INV_PHI: f64 = 0.618_033_988_749_895;
    let (mut a, mut b) = (lo, hi);
    let mut c = b - (b - a) * INV_PHI;
    let mut d = a + (b - a) * INV_PHI;
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..40 {
        if (b - a) < 1e-7 {
            break;
        }
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - (b - a) * INV_PHI;
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + (b - a) * INV_PHI;
            fd = f(d);
        }
    }
    fc.min(fd).min(f(lo)).min(f(hi))
}

struct LineCtx {
    a2: DVec2,
    u: DVec2,
    len: f64,
    za: f64,
    zb: f64,
    /// dz per mm of XY travel.
    g: f64,
    /// 1 / √(1 + g²).
    inv_slope: f64,
}

impl LineCtx {
    fn new(a: DVec3, b: DVec3) -> LineCtx {
        let a2 = a.truncate();
        let d = b.truncate() - a2;
        let len = d.length();
        let (u, g) = if len > 1e-12 {
            (d / len, (b.z - a.z) / len)
        } else {
            (DVec2::X, 0.0)
        };
        LineCtx {
            a2,
            u,
            len: if len > 1e-12 { len } else { 0.0 },
            za: a.z,
            zb: b.z,
            g,
            inv_slope: 1.0 / (1.0 + g * g).sqrt(),
        }
    }

    /// The s range over which `p` lies within `rho` of the tool axis, with (along, q).
    #[inline]
    fn range(&self, along: f64, q: f64, rho: f64) -> Option<(f64, f64, f64)> {
        if q > rho {
            return None;
        }
        if self.len == 0.0 {
            return Some((0.0, 0.0, 0.0));
        }
        let w = (rho * rho - q * q).sqrt();
        let s0 = (along - w).max(0.0);
        let s1 = (along + w).min(self.len);
        (s0 <= s1).then_some((s0, s1, w))
    }

    #[inline]
    fn z_range(&self, s0: f64, s1: f64) -> (f64, f64) {
        if self.len == 0.0 {
            return (self.za.min(self.zb), self.za.max(self.zb));
        }
        let (z0, z1) = (self.za + self.g * s0, self.za + self.g * s1);
        (z0.min(z1), z0.max(z1))
    }

    /// (along, q): distance along the move from its start and across it, of `p`.
    #[inline]
    fn local(&self, p: DVec2) -> (f64, f64) {
        let rel = p - self.a2;
        if self.len == 0.0 {
            (0.0, rel.length())
        } else {
            (rel.dot(self.u), rel.perp_dot(self.u).abs())
        }
    }

    /// Squared XY distance from the segment of a point at (along, q).
    #[inline]
    fn dist2(&self, along: f64, q: f64) -> f64 {
        let s = along - along.clamp(0.0, self.len);
        q * q + s * s
    }

    #[cfg(test)]
    fn eval(&self, tool: &ToolModel, p: DVec2, top: f64, need_dmin: bool) -> ColumnCut {
        let (along, q) = self.local(p);
        self.eval_at(tool, along, q, top, need_dmin)
    }

    fn eval_at(
        &self,
        tool: &ToolModel,
        along: f64,
        q: f64,
        top: f64,
        need_dmin: bool,
    ) -> ColumnCut {
        let dmin = if self.len == 0.0 || !need_dmin {
            q
        } else {
            self.dist2(along, q).sqrt()
        };
        let mut cut = ColumnCut {
            flute: None,
            shank: None,
            holder: None,
            dmin,
        };
        if let Some((s0, s1, w)) = self.range(along, q, tool.radius) {
            let (zlo, zhi) = self.z_range(s0, s1);
            let bottom = if self.len == 0.0 {
                zlo + tool.h(q)
            } else {
                self.min_bottom(tool, along, q, s0, s1, w)
            };
            cut.flute = Some((bottom, zhi + tool.flute));
        }
        // Nothing above the flutes can touch material lower than the lowest flute top.
        if top <= self.za.min(self.zb) + tool.flute {
            return cut;
        }
        if tool.stick_out > tool.flute {
            if let Some((s0, s1, _)) = self.range(along, q, tool.shank_r) {
                let (zlo, zhi) = self.z_range(s0, s1);
                cut.shank = Some((zlo + tool.flute, zhi + tool.stick_out));
            }
        }
        if let Some((hr, hl)) = tool.holder {
            if let Some((s0, s1, _)) = self.range(along, q, hr) {
                let (zlo, zhi) = self.z_range(s0, s1);
                cut.holder = Some((zlo + tool.stick_out, zhi + tool.stick_out + hl));
            }
        }
        cut
    }

    /// min over s in [s0, s1] of z(s) + h(√(q² + (along − s)²)); `w` = √(R² − q²).
    #[inline]
    fn min_bottom(&self, tool: &ToolModel, along: f64, q: f64, s0: f64, s1: f64, w: f64) -> f64 {
        let g = self.g;
        let f = |s: f64| {
            let a = along - s;
            self.za + g * s + tool.h((q * q + a * a).sqrt())
        };
        match tool.profile {
            Profile::Flat => self.za + if g > 0.0 { g * s0 } else { g * s1 },
            Profile::Ball => {
                let s = along - g * w * self.inv_slope;
                if s >= s0 && s <= s1 {
                    // Interior: R² − d² = w² / (1 + g²), no further root needed.
                    self.za + g * s + tool.radius - w * self.inv_slope
                } else {
                    f(s.clamp(s0, s1))
                }
            }
            Profile::Cone { k } => {
                let m = g / k;
                let s = if m.abs() < 1.0 {
                    along - m * q / (1.0 - m * m).sqrt()
                } else if g > 0.0 {
                    s0
                } else {
                    s1
                };
                f(s.clamp(s0, s1))
            }
            Profile::General => {
                if g == 0.0 {
                    f(along.clamp(s0, s1))
                } else {
                    golden(s0, s1, f)
                }
            }
        }
    }

    /// The rows of the region within `rho` of the segment (see [`Rows::at`]).
    fn rows(&self, rho: f64) -> Rows {
        let b2 = self.a2 + self.u * self.len;
        let n = self.u.perp() * rho;
        let quad = [self.a2 + n, b2 + n, b2 - n, self.a2 - n];
        let edges = std::array::from_fn(|e| {
            let (p, q) = (quad[e], quad[(e + 1) % 4]);
            (p, q.x - p.x, q.y - p.y, q.y)
        });
        Rows {
            ends: [self.a2, b2],
            rho,
            edges: (self.len > 0.0).then_some(edges),
        }
    }
}

/// The region within `rho` of a segment, row by row: its two end discs and the rectangle
/// along it (each edge as its start, its extent in X and Y and its end's Y).
struct Rows {
    ends: [DVec2; 2],
    rho: f64,
    edges: Option<[(DVec2, f64, f64, f64); 4]>,
}

impl Rows {
    /// The X interval of row `y` within the distance of the segment.
    #[inline]
    fn at(&self, y: f64) -> Option<(f64, f64)> {
        let rho = self.rho;
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for c in self.ends {
            let dy = y - c.y;
            if dy.abs() <= rho {
                let w = (rho * rho - dy * dy).sqrt();
                lo = lo.min(c.x - w);
                hi = hi.max(c.x + w);
            }
        }
        if let Some(edges) = &self.edges {
            for &(p, dx, dy, qy) in edges {
                if (p.y - y) * (qy - y) <= 0.0 && dy != 0.0 {
                    let x = p.x + dx * (y - p.y) / dy;
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

struct ArcCtx {
    c: DVec2,
    r: f64,
    a0: f64,
    sign: f64,
    span: f64,
    za: f64,
    dz: f64,
}

impl ArcCtx {
    /// Calls `out(τ0, τ1, τ_closest)` for each parameter interval over which `p` (at
    /// radius `rho_p`, progress angle `psi_p` from the start) lies within `rho` of the axis.
    #[inline]
    fn intervals(&self, rho_p: f64, psi_p: f64, rho: f64, mut out: impl FnMut(f64, f64, f64)) {
        if self.span <= 0.0 {
            return;
        }
        let alpha = if rho_p < 1e-12 || self.r < 1e-12 {
            if (rho_p - self.r).abs() <= rho {
                std::f64::consts::PI
            } else {
                return;
            }
        } else {
            let cmin = (rho_p * rho_p + self.r * self.r - rho * rho) / (2.0 * rho_p * self.r);
            if cmin > 1.0 {
                return;
            }
            cmin.max(-1.0).acos()
        };
        let mut centre = psi_p - TAU;
        while centre - alpha <= self.span {
            let lo = (centre - alpha).max(0.0);
            let hi = (centre + alpha).min(self.span);
            if lo <= hi {
                out(
                    lo / self.span,
                    hi / self.span,
                    centre.clamp(lo, hi) / self.span,
                );
            }
            centre += TAU;
        }
    }

    #[inline]
    fn dist(&self, rho_p: f64, psi_p: f64, tau: f64) -> f64 {
        let dpsi = tau * self.span - psi_p;
        (rho_p * rho_p + self.r * self.r - 2.0 * rho_p * self.r * dpsi.cos())
            .max(0.0)
            .sqrt()
    }

    fn eval(&self, tool: &ToolModel, p: DVec2, top: f64) -> ColumnCut {
        let rel = p - self.c;
        let rho_p = rel.length();
        let phi = rel.y.atan2(rel.x);
        let psi_p = (self.sign * (phi - self.a0)).rem_euclid(TAU);
        let mut dmin = f64::INFINITY;
        let z = |tau: f64| self.za + self.dz * tau;
        let mut flute: Option<(f64, f64)> = None;
        self.intervals(rho_p, psi_p, tool.radius, |t0, t1, tc| {
            let d_c = self.dist(rho_p, psi_p, tc);
            dmin = dmin.min(d_c);
            let bottom = if tool.profile == Profile::Flat {
                z(t0).min(z(t1))
            } else if self.dz == 0.0 {
                self.za + tool.h(d_c)
            } else {
                golden(t0, t1, |t| z(t) + tool.h(self.dist(rho_p, psi_p, t)))
            };
            let top = z(t0).max(z(t1)) + tool.flute;
            flute = Some(match flute {
                None => (bottom, top),
                Some((b, t)) => (b.min(bottom), t.max(top)),
            });
        });
        let mut region = |rho: f64, lo_off: f64, hi_off: f64| {
            let mut out: Option<(f64, f64)> = None;
            self.intervals(rho_p, psi_p, rho, |t0, t1, tc| {
                dmin = dmin.min(self.dist(rho_p, psi_p, tc));
                let (a, b) = (z(t0).min(z(t1)), z(t0).max(z(t1)));
                out = Some(match out {
                    None => (a + lo_off, b + hi_off),
                    Some((x, y)) => (x.min(a + lo_off), y.max(b + hi_off)),
                });
            });
            out
        };
        let clear = top <= self.za.min(self.za + self.dz) + tool.flute;
        let shank = if clear {
            None
        } else if tool.stick_out > tool.flute {
            region(tool.shank_r, tool.flute, tool.stick_out)
        } else {
            None
        };
        let holder = if clear {
            None
        } else {
            tool.holder
                .and_then(|(hr, hl)| region(hr, tool.stick_out, tool.stick_out + hl))
        };
        ColumnCut {
            flute,
            shank,
            holder,
            dmin,
        }
    }
}

/// Removes `sweep` of `tool` from `tile`; returns what it did there.
pub fn apply(
    tile: &mut Tile,
    grid: &Grid,
    sweep: &Sweep,
    tool: &ToolModel,
    centre_radius: f64,
) -> Effect {
    let mut eff = Effect::default();
    let tx0 = grid.origin.x + tile.i0 as f64 * grid.resolution;
    let ty0 = grid.origin.y + tile.j0 as f64 * grid.resolution;
    let tx1 = tx0 + tile.w as f64 * grid.resolution;
    let ty1 = ty0 + tile.h as f64 * grid.resolution;
    let b = sweep.bounds;
    if b.max.x < tx0 || b.min.x > tx1 || b.max.y < ty0 || b.min.y > ty1 {
        return eff;
    }
    let (j0, j1) = grid.y_range(b.min.y.max(ty0), b.max.y.min(ty1));
    let (j0, j1) = (j0.max(tile.j0), j1.min(tile.j0 + tile.h));
    let tile_i = (tile.i0, tile.i0 + tile.w);
    let cell = |tile: &mut Tile, k: usize, cut: ColumnCut, eff: &mut Effect| {
        if let Some((lo, hi)) = cut.flute {
            let r = tile.remove(k, lo, hi);
            if r > DEPTH_EPS {
                eff.removed += r;
                tile.mark_cut(k, sweep.mv as usize);
                if sweep.plunge_check && cut.dmin <= centre_radius {
                    eff.centre += r;
                }
            }
        }
        if let Some((lo, hi)) = cut.shank {
            let r = tile.remove(k, lo, hi);
            if r > DEPTH_EPS {
                eff.shank += r;
                tile.mark_cut(k, sweep.mv as usize);
            }
        }
        if let Some((lo, hi)) = cut.holder {
            let r = tile.remove(k, lo, hi);
            if r > DEPTH_EPS {
                eff.holder += r;
                tile.mark_cut(k, sweep.mv as usize);
            }
        }
    };
    match sweep.geo {
        Geo::Line { a, b: bb } => {
            let ctx = LineCtx::new(a, bb);
            let zmin = a.z.min(bb.z);
            // Behind the start, a continuing level or rising move cuts nothing new.
            let skip_behind = sweep.continues && ctx.len > 0.0 && bb.z >= a.z;
            let rows = ctx.rows(tool.reach);
            for j in j0..j1 {
                let y = grid.origin.y + (j as f64 + 0.5) * grid.resolution;
                let Some((xl, xh)) = rows.at(y) else {
                    continue;
                };
                let (i0, i1) = grid.x_range(xl, xh);
                for i in i0.max(tile_i.0)..i1.min(tile_i.1) {
                    let k = tile.local(i, j);
                    let top = match tile.top(k) {
                        Some(top) if top as f64 > zmin + DEPTH_EPS => top as f64,
                        _ => continue,
                    };
                    let p = DVec2::new(grid.origin.x + (i as f64 + 0.5) * grid.resolution, y);
                    let (along, q) = ctx.local(p);
                    if skip_behind && along < 0.0 {
                        continue;
                    }
                    // Cheap rejection: the cutter's lowest possible bottom here is at or
                    // above the material, and nothing above the flutes can reach it.
                    if top <= zmin + tool.flute
                        && tool.bottom_ge(ctx.dist2(along, q), top - zmin - DEPTH_EPS)
                    {
                        continue;
                    }
                    let cut = ctx.eval_at(tool, along, q, top, sweep.plunge_check);
                    cell(tile, k, cut, &mut eff);
                }
            }
        }
        Geo::Arc {
            c,
            r,
            a0,
            sweep: sw,
            za,
            zb,
        } => {
            let ctx = ArcCtx {
                c,
                r,
                a0,
                sign: if sw >= 0.0 { 1.0 } else { -1.0 },
                span: sw.abs(),
                za,
                dz: zb - za,
            };
            let zmin = za.min(zb);
            let (i0, i1) = grid.x_range(b.min.x.max(tx0), b.max.x.min(tx1));
            let (i0, i1) = (i0.max(tile_i.0), i1.min(tile_i.1));
            let (inner, outer) = ((r - tool.reach).max(0.0), r + tool.reach);
            for j in j0..j1 {
                let y = grid.origin.y + (j as f64 + 0.5) * grid.resolution;
                for i in i0..i1 {
                    let k = tile.local(i, j);
                    let top = match tile.top(k) {
                        Some(top) if top as f64 > zmin + DEPTH_EPS => top as f64,
                        _ => continue,
                    };
                    let p = DVec2::new(grid.origin.x + (i as f64 + 0.5) * grid.resolution, y);
                    let dc = p.distance(c);
                    if dc < inner || dc > outer {
                        continue;
                    }
                    let cut = ctx.eval(tool, p, top);
                    cell(tile, k, cut, &mut eff);
                }
            }
        }
    }
    if eff.any() {
        eff
    } else {
        Effect::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms_match_brute_force() {
        let tools = [
            Cutter::flat(6.0),
            Cutter::ball(6.0),
            Cutter::vbit(6.0, 90.0),
            Cutter::drill(5.0, 118.0),
            Cutter::bull(6.0, 1.0),
        ];
        let a = DVec3::new(0.0, 0.0, 0.0);
        let b = DVec3::new(10.0, 3.0, -2.5);
        let ctx = LineCtx::new(a, b);
        for c in &tools {
            let t = ToolModel::new(c);
            for (px, py) in [(1.0, 1.0), (5.0, 0.0), (9.5, 4.0), (-1.0, 0.5), (4.0, 2.9)] {
                let p = DVec2::new(px, py);
                let got = ctx.eval(&t, p, 1e9, true).flute.map(|f| f.0);
                let mut best: Option<f64> = None;
                for n in 0..=20000 {
                    let s = n as f64 / 20000.0;
                    let tip = a.lerp(b, s);
                    if let Some(h) = c.height_at(tip.truncate().distance(p)) {
                        let z = tip.z + h;
                        best = Some(best.map_or(z, |v: f64| v.min(z)));
                    }
                }
                match (got, best) {
                    (Some(g), Some(bf)) => assert!((g - bf).abs() < 2e-3, "{c:?} {p}: {g} vs {bf}"),
                    (None, None) => {}
                    other => panic!("{c:?} {p}: {other:?}"),
                }
            }
        }
    }

    #[test]
    fn cheap_rejection_agrees_with_the_profile() {
        for c in [
            Cutter::flat(6.0),
            Cutter::ball(6.0),
            Cutter::vbit(6.0, 60.0),
            Cutter::drill(5.0, 118.0),
            Cutter::bull(6.0, 1.5),
        ] {
            let t = ToolModel::new(&c);
            for i in 0..=60 {
                let d = i as f64 * 0.05;
                for j in -10..=40 {
                    let th = j as f64 * 0.1;
                    let truth = d > t.radius() || c.height_at(d).unwrap() >= th;
                    let exact =
                        d >= t.radius() - 1e-12 || (c.height_at(d).unwrap() - th).abs() < 1e-9;
                    if !exact {
                        assert_eq!(t.bottom_ge(d * d, th), truth, "{c:?} d {d} t {th}");
                    }
                }
            }
        }
    }

    #[test]
    fn arc_matches_brute_force() {
        let c = Cutter::ball(4.0);
        let t = ToolModel::new(&c);
        let ctx = ArcCtx {
            c: DVec2::ZERO,
            r: 10.0,
            a0: 0.3,
            sign: -1.0,
            span: 4.0,
            za: 0.0,
            dz: -3.0,
        };
        for p in [
            DVec2::new(9.0, 1.0),
            DVec2::new(-11.0, -3.0),
            DVec2::new(0.0, -10.0),
        ] {
            let got = ctx.eval(&t, p, 1e9).flute.map(|f| f.0);
            let mut best: Option<f64> = None;
            for n in 0..=40000 {
                let tau = n as f64 / 40000.0;
                let ang = 0.3 - 4.0 * tau;
                let tip = DVec2::from_angle(ang) * 10.0;
                if let Some(h) = c.height_at(tip.distance(p)) {
                    let z = -3.0 * tau + h;
                    best = Some(best.map_or(z, |v: f64| v.min(z)));
                }
            }
            match (got, best) {
                (Some(g), Some(b)) => assert!((g - b).abs() < 2e-3, "{p}: {g} vs {b}"),
                (None, None) => {}
                other => panic!("{p}: {other:?}"),
            }
        }
    }
}
