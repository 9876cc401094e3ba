//! Pictures of the cut stock, drawn on the CPU (headless): an isometric view and a top
//! view side by side, Lambert-shaded from the dexel heights, gouges red and leftovers blue.

use super::dexel::DexelStock;
use super::verify::Verification;
use crate::error::{Error, Result};
use crate::geom::DVec3;
use std::path::Path;

/// An RGB image.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    /// RGB, row by row from the top.
    pub pixels: Vec<u8>,
}

impl Image {
    fn new(width: usize, height: usize, bg: [u8; 3]) -> Image {
        Image {
            width,
            height,
            pixels: bg.repeat(width * height),
        }
    }
    /// The colour at (x, y).
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let k = (y * self.width + x) * 3;
        [self.pixels[k], self.pixels[k + 1], self.pixels[k + 2]]
    }
    fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        let k = (y * self.width + x) * 3;
        self.pixels[k..k + 3].copy_from_slice(&c);
    }
    /// Writes the image as PNG.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, &e))?;
        let w = std::io::BufWriter::new(file);
        let mut enc = png::Encoder::new(w, self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let fail = |e: png::EncodingError| {
            Error::new(crate::ErrorKind::Io, format!("writing PNG: {e}")).in_file(path)
        };
        let mut writer = enc.write_header().map_err(fail)?;
        writer.write_image_data(&self.pixels).map_err(fail)?;
        writer.finish().map_err(fail)
    }
}

const BACKGROUND: [u8; 3] = [250, 250, 252];
const METAL: [f64; 3] = [0.72, 0.74, 0.78];
const GOUGE: [f64; 3] = [0.9, 0.12, 0.1];
const LEFTOVER: [f64; 3] = [0.25, 0.45, 0.95];
const FLOOR: [f64; 3] = [0.35, 0.35, 0.38];

/// A downsampled height field of the stock with per-sample colour class.
struct Field {
    nx: usize,
    ny: usize,
    /// Sample spacing (mm) and origin.
    step: f64,
    x0: f64,
    y0: f64,
    z: Vec<f64>,
    /// 0 metal, 1 gouge, 2 leftover, 3 empty.
    class: Vec<u8>,
}

impl Field {
    fn new(stock: &DexelStock, check: Option<&Verification>, max_samples: usize) -> Field {
        let g = stock.grid;
        let heights = stock.heights();
        let stride = ((g.nx.max(g.ny) as f64 / max_samples as f64).ceil() as usize).max(1);
        let nx = g.nx.div_ceil(stride);
        let ny = g.ny.div_ceil(stride);
        let mut z = vec![stock.z_min; nx * ny];
        let mut class = vec![3u8; nx * ny];
        for sj in 0..ny {
            for si in 0..nx {
                // The lowest top in the block keeps narrow slots visible; gouges win.
                let mut zb = f64::INFINITY;
                let mut cl = 3u8;
                for j in sj * stride..((sj + 1) * stride).min(g.ny) {
                    for i in si * stride..((si + 1) * stride).min(g.nx) {
                        let k = j * g.nx + i;
                        if let Some(h) = heights[k] {
                            zb = zb.min(h as f64);
                            let c = match check {
                                Some(v) if v.is_gouge(k) => 1,
                                Some(v) if v.is_leftover(k) => 2,
                                _ => 0,
                            };
                            // Gouge over leftover over metal over empty.
                            let rank = |c: u8| [1, 3, 2, 0][c as usize];
                            if rank(c) > rank(cl) {
                                cl = c;
                            }
                        }
                    }
                }
                let s = sj * nx + si;
                if zb.is_finite() {
                    z[s] = zb;
                }
                class[s] = cl;
            }
        }
        Field {
            nx,
            ny,
            step: g.resolution * stride as f64,
            x0: g.origin.x + 0.5 * g.resolution * stride as f64,
            y0: g.origin.y + 0.5 * g.resolution * stride as f64,
            z,
            class,
        }
    }

    fn point(&self, i: usize, j: usize) -> DVec3 {
        DVec3::new(
            self.x0 + i as f64 * self.step,
            self.y0 + j as f64 * self.step,
            self.z[j * self.nx + i],
        )
    }

    fn normal(&self, i: usize, j: usize) -> DVec3 {
        let zi = |i: usize, j: usize| self.z[j * self.nx + i];
        let (il, ir) = (i.saturating_sub(1), (i + 1).min(self.nx - 1));
        let (jd, ju) = (j.saturating_sub(1), (j + 1).min(self.ny - 1));
        let dx = (zi(ir, j) - zi(il, j)) / (((ir - il).max(1)) as f64 * self.step);
        let dy = (zi(i, ju) - zi(i, jd)) / (((ju - jd).max(1)) as f64 * self.step);
        DVec3::new(-dx, -dy, 1.0).normalize()
    }

    fn colour(&self, k: usize) -> [f64; 3] {
        match self.class[k] {
            1 => GOUGE,
            2 => LEFTOVER,
            3 => FLOOR,
            _ => METAL,
        }
    }
}

fn shade(base: [f64; 3], n: DVec3, light: DVec3) -> [u8; 3] {
    let l = 0.3 + 0.7 * n.dot(light).max(0.0);
    base.map(|c| (c * l * 255.0).clamp(0.0, 255.0) as u8)
}

fn light() -> DVec3 {
    DVec3::new(-0.4, -0.6, 1.0).normalize()
}

/// Top view: each pixel looks straight down on the nearest sample.
fn top_view(f: &Field, size: usize) -> Image {
    let w = f.nx as f64 * f.step;
    let h = f.ny as f64 * f.step;
    let scale = (size as f64 * 0.92) / w.max(h);
    let (pw, ph) = (w * scale, h * scale);
    let (ox, oy) = ((size as f64 - pw) * 0.5, (size as f64 - ph) * 0.5);
    let mut img = Image::new(size, size, BACKGROUND);
    let l = light();
    // Lower is darker, so depth reads from above.
    let zlo = f.z.iter().copied().fold(f64::INFINITY, f64::min);
    let zhi = f.z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let tint = |z: f64| {
        if zhi > zlo {
            0.6 + 0.4 * (z - zlo) / (zhi - zlo)
        } else {
            1.0
        }
    };
    for py in 0..size {
        for px in 0..size {
            let x = (px as f64 + 0.5 - ox) / scale;
            let y = (ph - (py as f64 + 0.5 - oy)) / scale;
            if x < 0.0 || y < 0.0 || x >= w || y >= h {
                continue;
            }
            let i = ((x / f.step) as usize).min(f.nx - 1);
            let j = ((y / f.step) as usize).min(f.ny - 1);
            let k = j * f.nx + i;
            let t = tint(f.z[k]);
            img.set(px, py, shade(f.colour(k).map(|c| c * t), f.normal(i, j), l));
        }
    }
    img
}

/// Isometric view: the height field and its side skirts as triangles, z-buffered.
fn iso_view(f: &Field, z_min: f64, size: usize) -> Image {
    let fwd = DVec3::new(1.0, 1.0, -1.0).normalize();
    let right = fwd.cross(DVec3::Z).normalize();
    let up = right.cross(fwd);
    let proj = |p: DVec3| (p.dot(right), p.dot(up), p.dot(fwd));
    // Fit the bounding box corners.
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    let zmax = f.z.iter().copied().fold(z_min, f64::max);
    for &x in &[f.x0, f.x0 + (f.nx - 1) as f64 * f.step] {
        for &y in &[f.y0, f.y0 + (f.ny - 1) as f64 * f.step] {
            for &z in &[z_min, zmax] {
                let (u, v, _) = proj(DVec3::new(x, y, z));
                lo = (lo.0.min(u), lo.1.min(v));
                hi = (hi.0.max(u), hi.1.max(v));
            }
        }
    }
    let scale = size as f64 * 0.92 / (hi.0 - lo.0).max(hi.1 - lo.1).max(1e-9);
    let ox = (size as f64 - (hi.0 - lo.0) * scale) * 0.5;
    let oy = (size as f64 - (hi.1 - lo.1) * scale) * 0.5;
    let to_screen = |p: DVec3| {
        let (u, v, d) = proj(p);
        (
            ox + (u - lo.0) * scale,
            size as f64 - (oy + (v - lo.1) * scale),
            d,
        )
    };
    let mut img = Image::new(size, size, BACKGROUND);
    let mut depth = vec![f64::INFINITY; size * size];
    let l = light();
    let mut tri = |img: &mut Image, p: [DVec3; 3], col: [u8; 3]| {
        let s = p.map(to_screen);
        let minx = s
            .iter()
            .map(|q| q.0)
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as usize;
        let maxx = s
            .iter()
            .map(|q| q.0)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(size as f64 - 1.0);
        let miny = s
            .iter()
            .map(|q| q.1)
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as usize;
        let maxy = s
            .iter()
            .map(|q| q.1)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(size as f64 - 1.0);
        if maxx < 0.0 || maxy < 0.0 {
            return;
        }
        let area = (s[1].0 - s[0].0) * (s[2].1 - s[0].1) - (s[2].0 - s[0].0) * (s[1].1 - s[0].1);
        if area.abs() < 1e-12 {
            return;
        }
        for py in miny..=maxy as usize {
            for px in minx..=maxx as usize {
                let (x, y) = (px as f64 + 0.5, py as f64 + 0.5);
                let w0 = ((s[1].0 - x) * (s[2].1 - y) - (s[2].0 - x) * (s[1].1 - y)) / area;
                let w1 = ((s[2].0 - x) * (s[0].1 - y) - (s[0].0 - x) * (s[2].1 - y)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                    continue;
                }
                let d = w0 * s[0].2 + w1 * s[1].2 + w2 * s[2].2;
                let k = py * size + px;
                if d < depth[k] {
                    depth[k] = d;
                    img.set(px, py, col);
                }
            }
        }
    };
    for j in 0..f.ny.saturating_sub(1) {
        for i in 0..f.nx.saturating_sub(1) {
            let k = j * f.nx + i;
            let col = shade(f.colour(k), f.normal(i, j), l);
            let (a, b, c, d) = (
                f.point(i, j),
                f.point(i + 1, j),
                f.point(i + 1, j + 1),
                f.point(i, j + 1),
            );
            tri(&mut img, [a, b, c], col);
            tri(&mut img, [a, c, d], col);
        }
    }
    // Skirts down to the stock bottom on the four sides.
    let mut skirt = |img: &mut Image, a: DVec3, b: DVec3, n: DVec3| {
        let col = shade(METAL, n, l);
        let (a0, b0) = (DVec3::new(a.x, a.y, z_min), DVec3::new(b.x, b.y, z_min));
        tri(img, [a, b, b0], col);
        tri(img, [a, b0, a0], col);
    };
    for i in 0..f.nx.saturating_sub(1) {
        skirt(&mut img, f.point(i, 0), f.point(i + 1, 0), -DVec3::Y);
        skirt(
            &mut img,
            f.point(i, f.ny - 1),
            f.point(i + 1, f.ny - 1),
            DVec3::Y,
        );
    }
    for j in 0..f.ny.saturating_sub(1) {
        skirt(&mut img, f.point(0, j), f.point(0, j + 1), -DVec3::X);
        skirt(
            &mut img,
            f.point(f.nx - 1, j),
            f.point(f.nx - 1, j + 1),
            DVec3::X,
        );
    }
    img
}

/// Draws the stock: isometric view on the left, top view on the right, each `size` pixels
/// square; gouges red and leftovers blue when a verification is given.
pub fn render(stock: &DexelStock, check: Option<&Verification>, size: usize) -> Image {
    let size = size.clamp(64, 4096);
    let field = Field::new(stock, check, size * 2);
    let iso = iso_view(&field, stock.z_min, size);
    let top = top_view(&field, size);
    let mut out = Image::new(size * 2, size, BACKGROUND);
    for y in 0..size {
        for x in 0..size {
            out.set(x, y, iso.get(x, y));
            out.set(size + x, y, top.get(x, y));
        }
    }
    out
}
