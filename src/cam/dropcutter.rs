//! The drop-cutter: for a cutter whose axis stands at (x, y), the lowest tool-tip z at
//! which it touches a mesh without cutting into it.
//!
//! The cutter is the solid of revolution of its profile ([`Cutter::height_at`], the one
//! the simulator uses) with a cylinder above. A point of the mesh at radial distance
//! `r ≤ R` from the axis holds the tip at least `p.z − h(r)` high, so the answer is the
//! largest `p.z − h(r)` over the mesh under the disk. Per triangle it is found exactly:
//!
//! - **vertex**: `v.z − h(r)`;
//! - **facet**: the cutter's support point along the facet normal, where it lies inside
//!   the triangle (closed form for every shape);
//! - **edge**: along an edge's XY line at distance `d` from the axis, with `u` the
//!   position along it, `f(u) = z(u) − h(√(d² + u²))` is unimodal on the rising side;
//!   its maximum is at a segment end, at the rim, at a kink of the profile, or at the
//!   root of `f′`: closed form for flat, ball and cone, a bracketed one-dimensional solve
//!   (Illinois regula falsi on a monotone function) for the bull-nose torus.
//!
//! Queries go through a [`Bvh`], best first: a node's bound is its highest point lowered
//! by the profile at its nearest XY distance, the node of highest bound is opened next,
//! and the walk ends when no waiting bound beats the best height found. Within a
//! triangle, a vertex or edge whose highest z (an edge's also lowered by the profile at
//! its segment's nearest distance) cannot beat the best is skipped before any root is
//! taken. These skips hold bit for bit; the triangle's own first prune (its highest
//! corner lowered by the profile at its box) holds up to a unit in the last place, as it
//! always has; the tests find the heights of testing every triangle bit for bit.
//! A cut query ([`DropSurface::cuts_at`]: is the drop above a level?) walks the same
//! bounds depth first and stops at the first triangle cut into; a ball whose centre is at
//! least as high as a triangle cuts it where the triangle's nearest point is nearer than
//! the radius, which is answered without a contact.
//! Batches run in parallel with rayon; each point is independent, so results do not
//! depend on the number of threads.

use crate::error::{Error, Result};
use crate::geom::bvh::{Bvh, NodeBounds, TraversalQueue, Visitor};
use crate::geom::{DVec2, DVec3, Mesh};
use crate::tool::{Cutter, CutterShape};
use rayon::prelude::*;

/// The shape of a cutter's end as the drop-cutter uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Profile {
    /// A flat disk of radius `rf` rounded by a torus of tube radius `rc`
    /// (`rc = 0`: flat end mill; `rf = 0`: ball; otherwise bull-nose), `R = rf + rc`.
    Torus { rf: f64, rc: f64 },
    /// A flat tip of radius `rt` and a cone rising `slope` mm per mm of radius up to
    /// `R`, where it is `rim` high (V-bits and drills).
    Cone { rt: f64, slope: f64, rim: f64 },
}

/// What part of a triangle the cutter rests on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ContactKind {
    /// Nothing under the cutter.
    None,
    Vertex,
    Facet,
    Edge,
}

/// The result of one drop: the tip height, and where the cutter touches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Tool-tip z; `-∞` when nothing is under the cutter.
    pub z: f64,
    /// The touching point of the mesh.
    pub point: DVec3,
    pub kind: ContactKind,
    /// Index of the touched triangle.
    pub triangle: u32,
}

impl Contact {
    /// No contact yet.
    pub const NONE: Contact = Contact {
        z: f64::NEG_INFINITY,
        point: DVec3::ZERO,
        kind: ContactKind::None,
        triangle: u32::MAX,
    };
    /// True when the cutter touched something.
    pub fn is_some(&self) -> bool {
        self.kind != ContactKind::None
    }
    #[inline]
    fn offer(&mut self, z: f64, point: DVec3, kind: ContactKind, triangle: u32) {
        if z > self.z {
            *self = Contact {
                z,
                point,
                kind,
                triangle,
            };
        }
    }
}

/// A cutter prepared for dropping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropCutter {
    /// Cutting radius.
    pub radius: f64,
    pub profile: Profile,
}

/// Largest bracketing iterations of the bull-nose edge solve.
const SOLVE_ITERATIONS: usize = 100;

/// Relative margin of the edge's first rejection: far above the rounding of a point's z
/// along the edge (a few units of 1e-16 of the ends' z), far below any height that matters.
const EDGE_MARGIN: f64 = 1e-12;

impl DropCutter {
    /// The drop-cutter form of `cutter`.
    pub fn new(cutter: &Cutter) -> Result<DropCutter> {
        cutter.validate()?;
        let r = cutter.radius();
        let profile = match cutter.shape {
            CutterShape::Flat => Profile::Torus { rf: r, rc: 0.0 },
            CutterShape::Ball => Profile::Torus { rf: 0.0, rc: r },
            CutterShape::BullNose { corner_radius } => Profile::Torus {
                rf: r - corner_radius,
                rc: corner_radius,
            },
            CutterShape::VBit { tip_diameter, .. } => {
                let rt = tip_diameter * 0.5;
                let slope = 1.0 / cutter.half_angle().expect("cone").tan();
                Profile::Cone {
                    rt,
                    slope,
                    rim: (r - rt) * slope,
                }
            }
            CutterShape::Drill { .. } => {
                let slope = 1.0 / cutter.half_angle().expect("cone").tan();
                Profile::Cone {
                    rt: 0.0,
                    slope,
                    rim: r * slope,
                }
            }
        };
        Ok(DropCutter { radius: r, profile })
    }

    /// The cutter that leaves `stock` mm on the surface, and the height to add to its tip
    /// z. Exact for flat, ball and bull-nose (the cutter grown by a sphere of `stock` is a
    /// torus cutter again); for cones the tip is only lifted by `stock` and the third
    /// value is `false`.
    pub fn with_stock(&self, stock: f64) -> (DropCutter, f64, bool) {
        if stock == 0.0 {
            return (*self, 0.0, true);
        }
        match self.profile {
            Profile::Torus { rf, rc } => (
                DropCutter {
                    radius: self.radius + stock,
                    profile: Profile::Torus { rf, rc: rc + stock },
                },
                stock,
                true,
            ),
            Profile::Cone { .. } => (*self, stock, false),
        }
    }

    /// A cutter that holds every position of this one whose axis lies within `h` of its
    /// own (the profile moved out by `h`, the flat or tip widened by `h`): where it does
    /// not cut at a level, none of those positions does.
    pub fn grown(&self, h: f64) -> DropCutter {
        let profile = match self.profile {
            Profile::Torus { rf, rc } => Profile::Torus { rf: rf + h, rc },
            Profile::Cone { rt, slope, rim } => Profile::Cone {
                rt: rt + h,
                slope,
                rim,
            },
        };
        DropCutter {
            radius: self.radius + h,
            profile,
        }
    }

    /// A cutter, and a lift of its tip, that lies inside every position of this one whose
    /// axis lies within `h` of its own: where it cuts with its tip at `z + lift`, all of
    /// those positions cut at `z`. Its height at `r` is at least this one's at `r + h`
    /// (the profile moved in by `h`; once the flat or tip is used up, a ball of the
    /// corner radius less the rest, or the cone, lifted). `None` unless `0 ≤ h < R`.
    pub fn shrunk(&self, h: f64) -> Option<(DropCutter, f64)> {
        if !(h >= 0.0 && h < self.radius) {
            return None;
        }
        let radius = self.radius - h;
        let (profile, lift) = match self.profile {
            Profile::Torus { rf, rc } if rf >= h => (Profile::Torus { rf: rf - h, rc }, 0.0),
            // h - rf < rc as h < R = rf + rc.
            Profile::Torus { rf, rc } => (
                Profile::Torus {
                    rf: 0.0,
                    rc: rc - (h - rf),
                },
                h - rf,
            ),
            Profile::Cone { rt, slope, .. } => {
                let tip = (rt - h).max(0.0);
                (
                    Profile::Cone {
                        rt: tip,
                        slope,
                        rim: (radius - tip) * slope,
                    },
                    (h - rt).max(0.0) * slope,
                )
            }
        };
        Some((DropCutter { radius, profile }, lift))
    }

    /// Height of the cutting surface above the tip at radial distance `r` (clamped to the
    /// radius); the same values as [`Cutter::height_at`].
    #[inline]
    pub fn height(&self, r: f64) -> f64 {
        let r = r.min(self.radius);
        match self.profile {
            Profile::Torus { rf, rc } => {
                if r <= rf {
                    0.0
                } else {
                    let q = r - rf;
                    rc - (rc * rc - q * q).max(0.0).sqrt()
                }
            }
            Profile::Cone { rt, slope, .. } => {
                if r <= rt {
                    0.0
                } else {
                    (r - rt) * slope
                }
            }
        }
    }

    /// Raises `best` to the cutter's contact with triangle `tri` (corners `p`) for the
    /// axis at `c`, if that is higher.
    #[inline]
    pub fn triangle(&self, c: DVec2, p: &[DVec3; 3], tri: u32, best: &mut Contact) {
        let r = self.radius;
        // Cheap bound: the highest corner lowered by the profile at the box distance.
        let mn = p[0].min(p[1]).min(p[2]);
        let mx = p[0].max(p[1]).max(p[2]);
        // Every contact is some point's z lowered by the profile (h ≥ 0): none beats best.
        if mx.z <= best.z {
            return;
        }
        let dx = (mn.x - c.x).max(c.x - mx.x).max(0.0);
        let dy = (mn.y - c.y).max(c.y - mx.y).max(0.0);
        let d2 = dx * dx + dy * dy;
        if d2 > r * r {
            return;
        }
        if mx.z - self.height(d2.sqrt()) <= best.z {
            return;
        }
        for v in p {
            self.vertex(c, *v, tri, best);
        }
        self.facet(c, p, tri, best);
        self.edge(c, p[0], p[1], tri, best);
        self.edge(c, p[1], p[2], tri, best);
        self.edge(c, p[2], p[0], tri, best);
    }

    /// True when the cutter with its tip at `z` and axis at `c` cuts into the triangle
    /// with corners `p`: its contact ([`DropCutter::triangle`]) is above `z`. A ball whose
    /// centre is at least as high as the triangle cuts it exactly where the triangle
    /// comes nearer the centre than the radius (below its centre the cutter is the ball
    /// alone, and `p.z − h(r) > z` is `|p − centre| < R` there), which is answered from
    /// the triangle's nearest point without any root or contact; other cases take the
    /// contact.
    #[inline]
    pub fn cuts(&self, c: DVec2, p: &[DVec3; 3], z: f64) -> bool {
        if let Profile::Torus { rf, rc } = self.profile {
            let top = p[0].z.max(p[1].z).max(p[2].z);
            if rf == 0.0 && top <= z + rc {
                if top <= z {
                    return false;
                }
                // The triangle's box no nearer the centre than the radius: nor is it.
                let (mn, mx) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
                let dx = (mn.x - c.x).max(c.x - mx.x).max(0.0);
                let dy = (mn.y - c.y).max(c.y - mx.y).max(0.0);
                let dz = z + rc - top;
                if dx * dx + dy * dy + dz * dz >= rc * rc {
                    return false;
                }
                let centre = DVec3::new(c.x, c.y, z + rc);
                if let Some(d2) = distance2_to_triangle(centre, p) {
                    return d2 < rc * rc;
                }
            }
        }
        let mut best = Contact { z, ..Contact::NONE };
        self.triangle(c, p, 0, &mut best);
        best.is_some()
    }

    #[inline]
    fn vertex(&self, c: DVec2, v: DVec3, tri: u32, best: &mut Contact) {
        if v.z <= best.z {
            return; // v.z − h ≤ v.z
        }
        let d2 = (v.x - c.x) * (v.x - c.x) + (v.y - c.y) * (v.y - c.y);
        if d2 <= self.radius * self.radius {
            best.offer(v.z - self.height(d2.sqrt()), v, ContactKind::Vertex, tri);
        }
    }

    fn facet(&self, c: DVec2, p: &[DVec3; 3], tri: u32, best: &mut Contact) {
        let mut n = (p[1] - p[0]).cross(p[2] - p[0]);
        let len = n.length();
        if len <= 0.0 {
            return;
        }
        n /= len;
        if n.z < 0.0 {
            n = -n;
        }
        if n.z <= 1e-12 {
            return; // vertical: edges and vertices hold the cutter
        }
        let nxy = DVec2::new(n.x, n.y);
        let hs = nxy.length();
        let u = if hs > 0.0 { nxy / hs } else { DVec2::ZERO };
        let (cc, off_z) = match self.profile {
            Profile::Torus { rf, rc } => (c - rf * u - rc * nxy, rc * (1.0 - n.z)),
            Profile::Cone { rt, slope, rim } => {
                if hs <= slope * n.z {
                    (c - rt * u, 0.0)
                } else {
                    (c - self.radius * u, rim)
                }
            }
        };
        if !inside_xy(cc, p) {
            return;
        }
        let t = (n.dot(p[0]) - nxy.dot(cc)) / n.z - off_z;
        let z_cc = t + off_z;
        best.offer(t, DVec3::new(cc.x, cc.y, z_cc), ContactKind::Facet, tri);
    }

    fn edge(&self, c: DVec2, p0: DVec3, p1: DVec3, tri: u32, best: &mut Contact) {
        // Before any root: the edge's z along it stays within its ends' (up to rounding,
        // which the relative margin covers many times over), and the profile is ≥ 0.
        let top = p0.z.max(p1.z);
        if top + EDGE_MARGIN * (p0.z.abs() + p1.z.abs()) <= best.z {
            return;
        }
        let e = DVec2::new(p1.x - p0.x, p1.y - p0.y);
        let l2 = e.length_squared();
        if l2 <= 0.0 {
            return; // vertical edge: its top vertex holds the cutter
        }
        let len = l2.sqrt();
        let dir = e / len;
        let w0 = c - DVec2::new(p0.x, p0.y);
        let s0 = w0.dot(dir);
        let d = w0.perp_dot(dir).abs();
        let r = self.radius;
        if d > r {
            return;
        }
        let m = (p1.z - p0.z) / len;
        let z_at = |u: f64| p0.z + m * (s0 + u);
        // A bound every evaluation below obeys bit for bit: every u tried lies in
        // [lo, hi] ⊆ [−s0, len − s0], where z_at is monotone and |u| is at least that of
        // the segment's point nearest the axis, u_near; the profile is monotone. Taken
        // before the chord's root, which a skipped edge never needs.
        let u_near = if s0 < 0.0 {
            -s0
        } else if s0 > len {
            len - s0
        } else {
            0.0
        };
        let bound = z_at(-s0).max(z_at(len - s0)) - self.height((d * d + u_near * u_near).sqrt());
        if bound <= best.z {
            return;
        }
        let w = (r * r - d * d).max(0.0).sqrt();
        let lo = (-s0).max(-w);
        let hi = (len - s0).min(w);
        if lo > hi {
            return;
        }
        let frame = EdgeFrame {
            cutter: self,
            p0,
            dir,
            s0,
            d,
            m,
            lo,
            hi,
            tri,
        };
        let try_u = |u: f64, best: &mut Contact| frame.offer(u, best);
        try_u(lo, best);
        try_u(hi, best);
        try_u(0.0, best);
        if m == 0.0 {
            return;
        }
        let sgn = m.signum();
        let am = m.abs();
        match self.profile {
            Profile::Torus { rf, rc } => {
                if rc == 0.0 {
                    return; // flat: f is linear, the ends hold the maximum
                }
                if rf == 0.0 {
                    // Ball: f = z − R + √(w² − u²); f′ = 0 at u = m w / √(1 + m²).
                    try_u(m * w / (1.0 + m * m).sqrt(), best);
                    return;
                }
                // Bull-nose: G(v) = |m|√(rc² − q²) − q v / r with r = √(d² + v²),
                // q = r − rf has the sign of f′ on the rising side and decreases from ≥ 0
                // at the torus' inner edge to < 0 at the rim.
                let g = |v: f64| {
                    let rr = (d * d + v * v).sqrt();
                    let q = (rr - rf).max(0.0);
                    am * (rc * rc - q * q).max(0.0).sqrt() - q * v / rr.max(1e-300)
                };
                let mut a = (rf * rf - d * d).max(0.0).sqrt().min(w);
                let mut b = w;
                let (mut ga, mut gb) = (g(a), g(b));
                if ga <= 0.0 {
                    try_u(sgn * a, best);
                    return;
                }
                if gb >= 0.0 {
                    try_u(sgn * b, best);
                    return;
                }
                let mut side = 0i8;
                for _ in 0..SOLVE_ITERATIONS {
                    if b - a <= 1e-13 * r {
                        break;
                    }
                    let mut x = (a * gb - b * ga) / (gb - ga);
                    if !(x > a && x < b) {
                        x = 0.5 * (a + b);
                    }
                    let gx = g(x);
                    if gx > 0.0 {
                        a = x;
                        ga = gx;
                        if side == 1 {
                            gb *= 0.5;
                        }
                        side = 1;
                    } else if gx < 0.0 {
                        b = x;
                        gb = gx;
                        if side == -1 {
                            ga *= 0.5;
                        }
                        side = -1;
                    } else {
                        a = x;
                        b = x;
                    }
                }
                try_u(sgn * 0.5 * (a + b), best);
            }
            Profile::Cone { rt, slope, .. } => {
                if d < rt {
                    let k = (rt * rt - d * d).sqrt();
                    try_u(k, best);
                    try_u(-k, best);
                }
                // f′ = m − (v / r) · slope in the cone: root at v = d k / √(1 − k²).
                let k = am / slope;
                if k < 1.0 {
                    let v = d * k / (1.0 - k * k).sqrt();
                    try_u(sgn * v, best);
                }
            }
        }
    }
}

/// An edge as one drop sees it: `u` runs along its XY direction from the axis' foot on
/// its line, at distance `d`, over `[lo, hi]` (the segment within the cutter's radius).
struct EdgeFrame<'a> {
    cutter: &'a DropCutter,
    p0: DVec3,
    dir: DVec2,
    s0: f64,
    d: f64,
    m: f64,
    lo: f64,
    hi: f64,
    tri: u32,
}

impl EdgeFrame<'_> {
    /// Offers the edge's contact at `u` (clamped into the segment).
    #[inline(always)]
    fn offer(&self, u: f64, best: &mut Contact) {
        let u = u.clamp(self.lo, self.hi);
        let z = self.p0.z + self.m * (self.s0 + u);
        let t = z - self.cutter.height((self.d * self.d + u * u).sqrt());
        if t > best.z {
            let q = DVec2::new(self.p0.x, self.p0.y) + (self.s0 + u) * self.dir;
            best.offer(t, DVec3::new(q.x, q.y, z), ContactKind::Edge, self.tri);
        }
    }
}

/// The squared distance from `q` to the triangle with corners `p`, from the corner, edge
/// or face region of the triangle's plane that `q`'s foot falls in (barycentric
/// coordinates from dot products, as in Ericson, *Real-Time Collision Detection*,
/// § 5.1.5); `None` for a sliver (the sine of its angle at the first corner below 1e-4),
/// whose regions those products, differences of near-equal terms, cannot tell apart.
/// Worked relative to `q`.
#[inline]
fn distance2_to_triangle(q: DVec3, p: &[DVec3; 3]) -> Option<f64> {
    let (a, b, c) = (p[0] - q, p[1] - q, p[2] - q);
    let (ab, ac) = (b - a, c - a);
    let area2 = ab.cross(ac).length_squared();
    if area2.is_nan() || area2 <= 1e-8 * ab.length_squared() * ac.length_squared() {
        return None;
    }
    // With q at the origin, q − a = −a and so on.
    let (d1, d2) = (-ab.dot(a), -ac.dot(a));
    if d1 <= 0.0 && d2 <= 0.0 {
        return Some(a.length_squared());
    }
    let (d3, d4) = (-ab.dot(b), -ac.dot(b));
    if d3 >= 0.0 && d4 <= d3 {
        return Some(b.length_squared());
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return Some((a + ab * (d1 / (d1 - d3))).length_squared());
    }
    let (d5, d6) = (-ab.dot(c), -ac.dot(c));
    if d6 >= 0.0 && d5 <= d6 {
        return Some(c.length_squared());
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return Some((a + ac * (d2 / (d2 - d6))).length_squared());
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return Some((b + (c - b) * w).length_squared());
    }
    let sum = va + vb + vc;
    let (v, w) = (vb / sum, vc / sum);
    Some((a + ab * v + ac * w).length_squared())
}

/// True when `q` lies in the closed XY projection of the triangle.
#[inline]
fn inside_xy(q: DVec2, p: &[DVec3; 3]) -> bool {
    let a = DVec2::new(p[0].x, p[0].y);
    let b = DVec2::new(p[1].x, p[1].y);
    let c = DVec2::new(p[2].x, p[2].y);
    let d1 = (b - a).perp_dot(q - a);
    let d2 = (c - b).perp_dot(q - b);
    let d3 = (a - c).perp_dot(q - c);
    (d1 >= 0.0 && d2 >= 0.0 && d3 >= 0.0) || (d1 <= 0.0 && d2 <= 0.0 && d3 <= 0.0)
}

/// A mesh, its index and a cutter: drops at any (x, y).
#[derive(Debug, Clone, Copy)]
pub struct DropSurface<'a> {
    pub mesh: &'a Mesh,
    pub bvh: &'a Bvh,
    pub cutter: DropCutter,
}

struct DropVisitor<'a> {
    s: &'a DropSurface<'a>,
    c: DVec2,
    best: Contact,
}

impl Visitor for DropVisitor<'_> {
    #[inline]
    fn node(&mut self, b: &NodeBounds) -> Option<f64> {
        if b.zmax <= self.best.z {
            return None; // the bound below is at most zmax
        }
        // Squared: a node beyond the radius holds only triangles that the triangle test's
        // own squared check refuses.
        let d2 = b.distance2_xy(self.c);
        let r = self.s.cutter.radius;
        if d2 > r * r {
            return None;
        }
        let bound = b.zmax - self.s.cutter.height(d2.sqrt());
        (bound > self.best.z).then_some(bound)
    }
    #[inline]
    fn triangle(&mut self, t: u32) -> bool {
        let p = self.s.mesh.corners(t as usize);
        self.s.cutter.triangle(self.c, &p, t, &mut self.best);
        false
    }
    #[inline]
    fn still_worth(&mut self, bound: f64) -> bool {
        bound > self.best.z
    }
}

struct AboveVisitor<'a> {
    s: &'a DropSurface<'a>,
    c: DVec2,
    z: f64,
    found: Option<u32>,
}

impl Visitor for AboveVisitor<'_> {
    #[inline]
    fn node(&mut self, b: &NodeBounds) -> Option<f64> {
        let d = b.distance_xy(self.c);
        if d > self.s.cutter.radius {
            return None;
        }
        let bound = b.zmax - self.s.cutter.height(d);
        (bound > self.z).then_some(bound)
    }
    #[inline]
    fn still_worth(&mut self, bound: f64) -> bool {
        bound > self.z
    }
    #[inline]
    fn triangle(&mut self, t: u32) -> bool {
        let cuts = self.s.triangle_cuts(self.c, t, self.z);
        if cuts {
            self.found = Some(t);
        }
        cuts
    }
}

impl<'a> DropSurface<'a> {
    /// A drop surface over `mesh` indexed by `bvh` (built from the same mesh).
    pub fn new(mesh: &'a Mesh, bvh: &'a Bvh, cutter: DropCutter) -> Result<Self> {
        if bvh.triangle_count() != mesh.triangles.len() {
            return Err(Error::invalid(
                "the triangle index was built for another mesh",
            ));
        }
        mesh.check_indices()?;
        Ok(DropSurface { mesh, bvh, cutter })
    }

    /// The contact of the cutter with its axis at `c`. The tree is walked best first, so
    /// only nodes whose bound beats the answer are opened.
    pub fn drop(&self, c: DVec2) -> Contact {
        thread_local! {
            static QUEUE: std::cell::RefCell<TraversalQueue> = Default::default();
        }
        QUEUE.with(|q| match q.try_borrow_mut() {
            Ok(mut q) => self.drop_with(c, &mut q),
            Err(_) => self.drop_with(c, &mut TraversalQueue::default()),
        })
    }

    /// [`DropSurface::drop`] with the traversal's scratch queue given.
    pub fn drop_with(&self, c: DVec2, queue: &mut TraversalQueue) -> Contact {
        let mut v = DropVisitor {
            s: self,
            c,
            best: Contact::NONE,
        };
        self.bvh.traverse_best_first(&mut v, queue);
        v.best
    }

    /// True when the cutter with its tip at `z` and axis at `c` would cut into the mesh
    /// (its drop height is above `z`). Stops at the first triangle that proves it.
    pub fn cuts_at(&self, c: DVec2, z: f64) -> bool {
        self.cutting_triangle(c, z).is_some()
    }

    /// [`DropSurface::cuts_at`], saying which triangle the cutter cuts into (the first
    /// the index walk finds), or `None`.
    pub fn cutting_triangle(&self, c: DVec2, z: f64) -> Option<u32> {
        let mut v = AboveVisitor {
            s: self,
            c,
            z,
            found: None,
        };
        self.bvh.traverse(&mut v);
        v.found
    }

    /// True when the cutter with its tip at `z` and axis at `c` cuts into triangle `t`
    /// alone (the test [`DropSurface::cuts_at`] makes of each triangle it reaches).
    #[inline]
    pub fn triangle_cuts(&self, c: DVec2, t: u32, z: f64) -> bool {
        self.cutter.cuts(c, &self.mesh.corners(t as usize), z)
    }

    /// True when some triangle of the mesh lies under the point `q` (it is inside the
    /// mesh's XY shadow).
    pub fn over_model(&self, q: DVec2) -> bool {
        struct Over<'a> {
            mesh: &'a Mesh,
            q: DVec2,
            found: bool,
        }
        impl Visitor for Over<'_> {
            fn node(&mut self, b: &NodeBounds) -> Option<f64> {
                (b.distance_xy(self.q) <= 0.0).then_some(0.0)
            }
            fn triangle(&mut self, t: u32) -> bool {
                let p = self.mesh.corners(t as usize);
                let area = (p[1] - p[0]).truncate().perp_dot((p[2] - p[0]).truncate());
                self.found = area != 0.0 && inside_xy(self.q, &p);
                self.found
            }
        }
        let mut v = Over {
            mesh: self.mesh,
            q,
            found: false,
        };
        self.bvh.traverse(&mut v);
        v.found
    }

    /// The same as [`DropSurface::drop`], testing every triangle of the mesh.
    pub fn drop_brute_force(&self, c: DVec2) -> Contact {
        let mut best = Contact::NONE;
        for i in 0..self.mesh.triangles.len() {
            self.cutter
                .triangle(c, &self.mesh.corners(i), i as u32, &mut best);
        }
        best
    }

    /// Drops at every point, in parallel; the result is in the order of `points`.
    pub fn drop_many(&self, points: &[DVec2]) -> Vec<Contact> {
        points
            .par_iter()
            .with_min_len(64)
            .map_init(TraversalQueue::default, |q, &c| self.drop_with(c, q))
            .collect()
    }
}

/// Grid positions `min + i·step` while not beyond `max` (a relative 1e-9 of a step is
/// allowed for rounding, so 0..10 by 0.1 includes 10).
pub fn grid_axis(min: f64, max: f64, step: f64) -> Vec<f64> {
    let mut out = Vec::new();
    if step.is_nan() || step <= 0.0 || max.is_nan() || min.is_nan() || max < min {
        return out;
    }
    let n = ((max - min) / step + 1e-9).floor() as usize;
    for i in 0..=n {
        out.push(min + i as f64 * step);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One cutter of every shape, a V-bit with a flat tip among them.
    fn sample_cutters() -> [Cutter; 6] {
        [
            Cutter::flat(6.0),
            Cutter::ball(6.0),
            Cutter::bull(6.0, 1.0),
            Cutter::vbit(6.0, 90.0),
            Cutter::drill(5.0, 118.0),
            Cutter::new(
                CutterShape::VBit {
                    included_angle: 60.0,
                    tip_diameter: 1.0,
                },
                8.0,
            ),
        ]
    }

    /// The bounds a cell test rests on: a cutter with its axis anywhere within h of a
    /// point lies inside the grown cutter and holds the shrunk one (lifted), because a
    /// point at r from the centre is at most r + h from the moved axis and the profiles
    /// rise with r: shrunk(r) + lift ≥ height(r + h), grown(r) ≤ height(r − h).
    #[test]
    fn grown_and_shrunk_cutters_bound_every_nearby_position() {
        for c in sample_cutters() {
            let d = DropCutter::new(&c).unwrap();
            for h in [0.0, 0.05, 0.3, 0.9, 1.5, 2.4] {
                let g = d.grown(h);
                assert!((g.radius - d.radius - h).abs() < 1e-12);
                for i in 0..=200 {
                    let r = g.radius * i as f64 / 200.0;
                    let below = d.height((r - h).max(0.0));
                    assert!(g.height(r) <= below + 1e-12, "{c:?} h {h} r {r}");
                }
                let (s, lift) = d.shrunk(h).expect("h below the radius");
                assert!((s.radius - (d.radius - h)).abs() < 1e-12);
                for i in 0..=200 {
                    let r = s.radius * i as f64 / 200.0;
                    let outer = d.height(r + h);
                    assert!(s.height(r) + lift >= outer - 1e-9, "{c:?} h {h} r {r}");
                }
                if let Profile::Cone { rt, slope, rim } = s.profile {
                    assert!((rim - (s.radius - rt) * slope).abs() < 1e-12);
                }
            }
            assert!(d.shrunk(d.radius).is_none());
        }
    }

    #[test]
    fn heights_match_the_tool_profile() {
        for c in sample_cutters() {
            let d = DropCutter::new(&c).unwrap();
            for i in 0..=100 {
                let r = c.radius() * i as f64 / 100.0;
                let want = c.height_at(r).unwrap();
                assert!((d.height(r) - want).abs() < 1e-12, "{c:?} at {r}");
            }
        }
    }

    #[test]
    fn ball_on_a_horizontal_edge_is_a_circle() {
        // Edge along X at y = 0, z = 1; ball R = 3 with its axis 2 mm off the edge:
        // the sphere meets the vertical plane in a circle of radius √5, so the tip is at
        // 1 + √5 − 3.
        let d = DropCutter::new(&Cutter::ball(6.0)).unwrap();
        let p = [
            DVec3::new(-10.0, 0.0, 1.0),
            DVec3::new(10.0, 0.0, 1.0),
            DVec3::new(0.0, -10.0, -20.0),
        ];
        let mut best = Contact::NONE;
        d.triangle(DVec2::new(0.0, 2.0), &p, 0, &mut best);
        assert_eq!(best.kind, ContactKind::Edge);
        assert!((best.z - (1.0 + 5f64.sqrt() - 3.0)).abs() < 1e-12);
    }

    #[test]
    fn facet_contact_of_a_ball_on_a_slope() {
        // Plane z = x/2 under a ball of R = 3 at x = 0: tip = R/cos θ − R.
        let d = DropCutter::new(&Cutter::ball(6.0)).unwrap();
        let p = [
            DVec3::new(-50.0, -50.0, -25.0),
            DVec3::new(50.0, -50.0, 25.0),
            DVec3::new(0.0, 50.0, 0.0),
        ];
        let mut best = Contact::NONE;
        d.triangle(DVec2::ZERO, &p, 0, &mut best);
        assert_eq!(best.kind, ContactKind::Facet);
        let cos = 1.0 / (1.0f64 + 0.25).sqrt();
        assert!((best.z - (3.0 / cos - 3.0)).abs() < 1e-12, "{best:?}");
    }

    /// A fixed-seed generator of numbers in [lo, hi).
    fn uniform(seed: u64) -> impl FnMut(f64, f64) -> f64 {
        let mut s = seed;
        move |lo, hi| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((s >> 11) as f64 / (1u64 << 53) as f64)
        }
    }

    /// The vertex and edge skips inside a triangle test never lose its answer: with the
    /// bar set anywhere below it (just below, by one unit in the last place, far below),
    /// the test gives bit for bit the contact it gives from nothing. Bars are taken below
    /// the triangle's own first prune (its highest corner lowered by the profile at its
    /// box), which is older and not exact to the last bit: an edge's rounded z can pass
    /// the highest corner by a unit in the last place.
    #[test]
    fn a_lower_bar_never_hides_a_triangles_contact() {
        let mut rnd = uniform(11);
        let mut checked = 0;
        for c in sample_cutters() {
            let d = DropCutter::new(&c).unwrap();
            for _ in 0..3000 {
                let mut corner = || DVec3::new(rnd(-4.0, 4.0), rnd(-4.0, 4.0), rnd(-3.0, 3.0));
                let p = [corner(), corner(), corner()];
                let axis = DVec2::new(rnd(-3.0, 3.0), rnd(-3.0, 3.0));
                let mut free = Contact::NONE;
                d.triangle(axis, &p, 5, &mut free);
                if !free.is_some() {
                    continue;
                }
                let mn = p[0].min(p[1]).min(p[2]);
                let mx = p[0].max(p[1]).max(p[2]);
                let dx = (mn.x - axis.x).max(axis.x - mx.x).max(0.0);
                let dy = (mn.y - axis.y).max(axis.y - mx.y).max(0.0);
                let first_prune = mx.z - d.height((dx * dx + dy * dy).sqrt());
                checked += 1;
                for bar in [
                    free.z.next_down(),
                    free.z - 1e-12,
                    free.z - 1e-6,
                    free.z - 2.0,
                ] {
                    if bar >= first_prune {
                        continue;
                    }
                    let mut got = Contact {
                        z: bar,
                        ..Contact::NONE
                    };
                    d.triangle(axis, &p, 5, &mut got);
                    assert_eq!(got, free, "{c:?} {p:?} at {axis} under {bar}");
                }
                // And a bar at the answer keeps it out.
                let mut at = Contact {
                    z: free.z,
                    ..Contact::NONE
                };
                d.triangle(axis, &p, 5, &mut at);
                assert!(!at.is_some());
            }
        }
        assert!(checked > 10_000, "{checked}");
    }

    /// The ball's cut test from the triangle's nearest point gives the answer of its
    /// contact (above the level or not) on random triangles, some slivers or without area, with the
    /// level near the contact (a millionth to a third of a millimetre either side) or
    /// anywhere; only exact ties, within 1e-9 of the contact, are left out, where the two
    /// may round differently. Both the nearest-point answer and the contact's are counted.
    #[test]
    fn a_balls_cut_test_answers_as_its_contact() {
        let mut rnd = uniform(17);
        let (mut nearest, mut by_contact, mut cut) = (0, 0, 0);
        for dia in [1.0, 6.0, 12.5] {
            let d = DropCutter::new(&Cutter::ball(dia)).unwrap();
            for k in 0..20_000 {
                let mut corner = || DVec3::new(rnd(-4.0, 4.0), rnd(-4.0, 4.0), rnd(-3.0, 3.0));
                let mut p = [corner(), corner(), corner()];
                // Some without area, some slivers.
                if k % 20 < 3 {
                    let off = [0.0, 1e-6, 1e-3][k % 20];
                    p[2] = p[0].lerp(p[1], 0.3) + off * DVec3::new(rnd(-1.0, 1.0), 1.0, 0.5);
                }
                let axis = DVec2::new(rnd(-3.0, 3.0), rnd(-3.0, 3.0));
                let mut free = Contact::NONE;
                d.triangle(axis, &p, 0, &mut free);
                let off = [-0.3, -1e-3, -1e-6, 1e-6, 1e-3, 0.3][k % 6];
                let z = if free.is_some() && k % 7 != 0 {
                    free.z + off
                } else {
                    rnd(-8.0, 4.0)
                };
                if free.is_some() && (free.z - z).abs() < 1e-9 {
                    continue;
                }
                let want = free.is_some() && free.z > z;
                assert_eq!(
                    d.cuts(axis, &p, z),
                    want,
                    "ball {dia} {p:?} at {axis} z {z}"
                );
                let top = p[0].z.max(p[1].z).max(p[2].z);
                if top > z && top <= z + 0.5 * dia {
                    nearest += 1;
                } else {
                    by_contact += 1;
                }
                cut += usize::from(want);
            }
        }
        assert!(
            nearest > 10_000 && by_contact > 5_000,
            "{nearest} {by_contact}"
        );
        assert!(cut > 10_000 && cut < 50_000, "{cut}");
    }

    /// Best first over the index gives bit for bit the height of testing every triangle,
    /// on a terrain and on a closed sphere, for every cutter, on one thread or many.
    #[test]
    fn drops_are_the_exhaustive_heights_bit_for_bit() {
        use crate::geom::generate::{terrain, terrain_height};
        use crate::geom::mesh::sphere_mesh;
        let meshes = [
            terrain(40, 20.0, terrain_height),
            sphere_mesh(DVec3::new(1.0, 2.0, 0.5), 6.0, 40),
        ];
        let mut rnd = uniform(3);
        for m in &meshes {
            let bvh = Bvh::build(m);
            let b = m.bounds();
            let pts: Vec<DVec2> = (0..300)
                .map(|_| {
                    DVec2::new(
                        rnd(b.min.x - 2.0, b.max.x + 2.0),
                        rnd(b.min.y - 2.0, b.max.y + 2.0),
                    )
                })
                .collect();
            for c in sample_cutters() {
                let s = DropSurface::new(m, &bvh, DropCutter::new(&c).unwrap()).unwrap();
                let many = s.drop_many(&pts);
                let one = rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .build()
                    .unwrap()
                    .install(|| s.drop_many(&pts));
                assert_eq!(many, one);
                for (q, got) in pts.iter().zip(&many) {
                    let want = s.drop_brute_force(*q);
                    assert_eq!(got.z.to_bits(), want.z.to_bits(), "{c:?} at {q}");
                    assert_eq!(got.is_some(), want.is_some());
                }
            }
        }
    }

    #[test]
    fn grid_axis_includes_the_end() {
        assert_eq!(grid_axis(0.0, 1.0, 0.1).len(), 11);
        assert_eq!(grid_axis(0.0, 1.05, 0.1).len(), 11);
        assert!(grid_axis(1.0, 0.0, 0.1).is_empty());
    }
}
