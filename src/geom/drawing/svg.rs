//! SVG drawings through `usvg` (no text, no fonts): every path command (arcs come as
//! Béziers from usvg), the basic shapes, nested `transform`s, `viewBox` and lengths in
//! any unit, resolved by usvg to CSS pixels (96 per inch) and turned into millimetres
//! here. The Y axis is flipped so that the page's bottom-left corner is the origin and Y
//! points up, as on the machine.
//!
//! Béziers are mapped by the whole transform first (an affine map of a Bézier is a
//! Bézier), then sampled and fitted by the one arc fitter within the tolerance; a closed
//! shape whose arcs all share one centre and radius within the tolerance is recognised
//! as a circle (for drilling). Each shape's layer is the `id` of the innermost group
//! around it (Inkscape layers are groups), `0` when there is none; its colour is its
//! stroke's, else its fill's. Text and images are skipped with a warning.

use super::{check_extent, fit_curve, Color, Drawing, LoadOptions, Shape};
use crate::error::{Error, Result};
use crate::geom::region::{Segment, Vertex};
use crate::geom::DVec2;
use glam::DAffine2;

/// Millimetres per CSS pixel.
const MM_PER_PX: f64 = 25.4 / 96.0;

/// Reads an SVG file's bytes.
pub fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Drawing> {
    let options = usvg::Options {
        dpi: 96.0,
        ..Default::default()
    };
    let tree = usvg::Tree::from_data(bytes, &options, &Default::default())
        .map_err(|e| Error::parse(format!("not a readable SVG file: {e}")))?;
    let h = tree.size().height() as f64;
    let page = DAffine2::from_translation(DVec2::new(0.0, h * MM_PER_PX))
        * DAffine2::from_scale(DVec2::new(MM_PER_PX, -MM_PER_PX));
    let mut r = Reader {
        opts,
        page,
        pieces: Vec::new(),
        warnings: Vec::new(),
        count: 0,
    };
    r.group(tree.root(), "0");
    check_extent(&r.pieces, "SVG lengths")?;
    Ok(Drawing::from_pieces(
        r.pieces,
        r.warnings,
        "SVG (px at 96 per inch, viewBox and units applied)".into(),
        opts.join_tolerance,
    ))
}

struct Reader<'a> {
    opts: &'a LoadOptions,
    page: DAffine2,
    pieces: Vec<Shape>,
    warnings: Vec<String>,
    count: usize,
}

fn color_of(p: &usvg::Paint) -> Option<Color> {
    match p {
        usvg::Paint::Color(c) => Some(Color::Rgb([c.red, c.green, c.blue])),
        _ => None,
    }
}

impl Reader<'_> {
    fn group(&mut self, g: &usvg::Group, layer: &str) {
        for node in g.children() {
            match node {
                usvg::Node::Group(c) => {
                    let l = if c.id().is_empty() { layer } else { c.id() };
                    self.group(c, l);
                }
                usvg::Node::Path(p) => self.path(p, layer),
                usvg::Node::Image(i) => self
                    .warnings
                    .push(format!("image `{}` on layer `{layer}` skipped", i.id())),
                usvg::Node::Text(t) => self
                    .warnings
                    .push(format!("text `{}` on layer `{layer}` skipped", t.id())),
            }
        }
    }

    fn path(&mut self, p: &usvg::Path, layer: &str) {
        self.count += 1;
        let source = if p.id().is_empty() {
            format!("path {}", self.count)
        } else {
            format!("path `{}`", p.id())
        };
        let color = p
            .stroke()
            .and_then(|s| color_of(s.paint()))
            .or_else(|| p.fill().and_then(|f| color_of(f.paint())));
        let t = p.abs_transform();
        let m = self.page
            * DAffine2::from_cols_array(&[
                t.sx as f64,
                t.ky as f64,
                t.kx as f64,
                t.sy as f64,
                t.tx as f64,
                t.ty as f64,
            ]);
        let at =
            |q: usvg::tiny_skia_path::Point| m.transform_point2(DVec2::new(q.x as f64, q.y as f64));
        let tol = self.opts.tolerance;
        let mut cur: Vec<Vertex> = Vec::new();
        let mut sub = 0;
        let mut flush = |cur: &mut Vec<Vertex>, closed: bool, me: &mut Self| {
            if cur.len() >= 2 {
                sub += 1;
                let mut v = std::mem::take(cur);
                if closed && v.len() > 2 && (v[0].p - v[v.len() - 1].p).length() <= 1e-9 {
                    v.pop();
                }
                let src = if sub > 1 {
                    format!("{source} (subpath {sub})")
                } else {
                    source.clone()
                };
                let mut s = Shape::new(v, closed, layer, src);
                s.color = color;
                if closed {
                    s.circle = circle_of(&s, tol);
                }
                me.pieces.push(s);
            }
            cur.clear();
        };
        let push_curve = |cur: &mut Vec<Vertex>, f: &dyn Fn(f64) -> DVec2| match fit_curve(
            f, 0.0, 1.0, 4, false, tol,
        ) {
            Some(v) if !v.is_empty() => {
                if let Some(last) = cur.last_mut() {
                    last.bulge = v[0].bulge;
                    cur.extend_from_slice(&v[1..]);
                } else {
                    cur.extend(v);
                }
                true
            }
            _ => false,
        };
        let mut bad = false;
        for seg in p.data().segments() {
            use usvg::tiny_skia_path::PathSegment as S;
            match seg {
                S::MoveTo(q) => {
                    flush(&mut cur, false, self);
                    cur.push(Vertex::line(at(q)));
                }
                S::LineTo(q) => cur.push(Vertex::line(at(q))),
                S::QuadTo(c, q) => {
                    let p0 = cur.last().map_or(at(c), |v| v.p);
                    let (c, q) = (at(c), at(q));
                    let f = move |t: f64| {
                        let s = 1.0 - t;
                        p0 * (s * s) + c * (2.0 * s * t) + q * (t * t)
                    };
                    bad |= !push_curve(&mut cur, &f);
                }
                S::CubicTo(c1, c2, q) => {
                    let p0 = cur.last().map_or(at(c1), |v| v.p);
                    let (c1, c2, q) = (at(c1), at(c2), at(q));
                    let f = move |t: f64| {
                        let s = 1.0 - t;
                        p0 * (s * s * s)
                            + c1 * (3.0 * s * s * t)
                            + c2 * (3.0 * s * t * t)
                            + q * (t * t * t)
                    };
                    bad |= !push_curve(&mut cur, &f);
                }
                S::Close => {
                    let start = cur.first().map(|v| v.p);
                    flush(&mut cur, true, self);
                    // a path may go on from the start of the closed subpath
                    if let Some(s) = start {
                        cur.push(Vertex::line(s));
                    }
                }
            }
        }
        flush(&mut cur, false, self);
        if bad {
            self.warnings.push(format!(
                "{source} on layer `{layer}`: a curve could not be followed within {tol} mm and was left out"
            ));
        }
    }
}

/// Centre and radius when every segment of the closed shape is an arc of one circle
/// within `tol` and the arcs go once around.
fn circle_of(s: &Shape, tol: f64) -> Option<(DVec2, f64)> {
    let mut c: Option<(DVec2, f64)> = None;
    let mut sweep = 0.0;
    for seg in s.segments() {
        let Segment::Arc { center, .. } = seg else {
            return None;
        };
        let r = seg.radius();
        match c {
            None => c = Some((center, r)),
            Some((c0, r0)) => {
                if (c0 - center).length() > tol || (r - r0).abs() > tol {
                    return None;
                }
            }
        }
        sweep += seg.sweep();
    }
    (c.is_some() && (sweep.abs() - std::f64::consts::TAU).abs() < 0.1).then_some(c?)
}
