//! Geometry: f64 vectors and transforms (glam), bounding boxes, triangle meshes with their
//! loaders and validity report, and rigid setup transforms.
//!
//! `geom` knows nothing of tools, toolpaths or G-code, and does no I/O beyond its loaders.

pub mod aabb;
pub mod arcfit;
pub mod bulk;
pub mod bvh;
pub mod drawing;
pub mod extrude;
pub mod generate;
pub mod mesh;
pub mod obj;
pub mod polyline;
pub mod radix;
pub mod region;
pub mod scanline;
pub mod silhouette;
pub mod slice;
pub mod stl;
pub mod stock;
pub mod transform;
pub mod triangulate;
pub mod validate;
pub mod weld;

/// Exactly `N` finite numbers separated by commas (blanks around them allowed), as the
/// command line and option specs write points, bounds and planes: `-30, 0,12.5`.
pub fn parse_numbers<const N: usize>(s: &str) -> Option<[f64; N]> {
    let mut out = [0.0; N];
    let mut parts = s.split(',');
    for o in &mut out {
        *o = parts
            .next()?
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())?;
    }
    parts.next().is_none().then_some(out)
}

pub use aabb::{Aabb2, Aabb3};
pub use glam::{DMat4, DVec2, DVec3};
pub use mesh::{Mesh, MeshBuilder};
pub use region::{Contour, Face, Region, Segment, Vertex};
pub use stock::Stock;
pub use transform::Transform;

/// Lengths closer than this (mm) are treated as equal by exact-geometry predicates.
pub const EPS: f64 = 1e-9;

/// ⌊x⌋ as an integer without a call into the maths library (the baseline x86-64 target
/// has no instruction for `f64::floor`), saturating at the `i64` range, 0 for NaN.
#[inline(always)]
pub fn floor_i(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub(i64::from((t as f64) > x))
}

/// ⌈x⌉ likewise.
#[inline(always)]
pub fn ceil_i(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_add(i64::from((t as f64) < x))
}

/// Default distance (mm) within which loaders weld vertices into one.
pub const DEFAULT_WELD_TOLERANCE: f64 = 1e-5;

/// Loads a mesh from an STL (binary or ASCII, detected from the content) or OBJ file,
/// welding vertices within [`DEFAULT_WELD_TOLERANCE`], and scales it by `scale` (25.4 for
/// a model drawn in inches).
pub fn load_mesh(path: &std::path::Path, scale: f64) -> crate::Result<Mesh> {
    use std::io::{Read, Seek};
    let io = |e: std::io::Error| crate::Error::io(path, &e);
    let mut file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut head = Vec::with_capacity(1024);
    (&mut file).take(1024).read_to_end(&mut head).map_err(io)?;
    let mut mesh = if len > 1024 && stl::looks_like_binary_header(&head, len) {
        // Large binary STL: stream it instead of holding the file in memory.
        file.rewind().map_err(io)?;
        let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
        stl::read_binary(&mut reader, len, DEFAULT_WELD_TOLERANCE).map_err(|e| e.in_file(path))?
    } else {
        let mut bytes = head;
        file.read_to_end(&mut bytes).map_err(io)?;
        load_mesh_bytes(&bytes, path)?
    };
    if scale != 1.0 {
        mesh.scale(scale);
    }
    Ok(mesh)
}

/// Loads a mesh from bytes; `path` names the source in errors and its extension is used
/// only to tell OBJ from STL when the content is ambiguous.
pub fn load_mesh_bytes(bytes: &[u8], path: &std::path::Path) -> crate::Result<Mesh> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let result = if bytes.is_empty() {
        Err(crate::Error::parse("the file is empty").hint("export the model again as STL or OBJ"))
    } else if stl::looks_like_binary(bytes) {
        stl::parse_binary(bytes, DEFAULT_WELD_TOLERANCE)
    } else if stl::looks_like_ascii(bytes) {
        stl::parse_ascii(bytes, DEFAULT_WELD_TOLERANCE)
    } else if ext == "obj" || obj::looks_like_obj(bytes) {
        obj::parse(bytes, DEFAULT_WELD_TOLERANCE)
    } else if ext == "stl" {
        stl::parse_binary(bytes, DEFAULT_WELD_TOLERANCE)
    } else {
        Err(
            crate::Error::parse("the file is neither STL (binary or ASCII) nor OBJ")
                .hint("swarf reads .stl and .obj meshes"),
        )
    };
    result.map_err(|e| e.in_file(path))
}

#[cfg(test)]
mod tests {
    use super::parse_numbers;

    #[test]
    fn numbers_are_exactly_n_and_finite() {
        assert_eq!(parse_numbers::<3>("-30, 0,12.5"), Some([-30.0, 0.0, 12.5]));
        assert_eq!(parse_numbers::<3>("1,2"), None);
        assert_eq!(parse_numbers::<2>("1,2,3"), None);
        assert_eq!(parse_numbers::<2>("1,NaN"), None);
        assert_eq!(parse_numbers::<2>("1,inf"), None);
        assert_eq!(parse_numbers::<1>("x"), None);
    }

    /// A small deterministic generator in [0, 1).
    fn unit(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn floor_i_and_ceil_i_are_libms_then_a_saturating_cast() {
        use super::{ceil_i, floor_i};
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            -1.0 - f64::EPSILON,
            1.0 - f64::EPSILON / 2.0,
            (1u64 << 53) as f64,
            -((1u64 << 53) as f64) - 2.0,
            9.2e18,
            -9.2e18,
            i64::MIN as f64,
            i64::MAX as f64,
            1e30,
            -1e30,
            f64::MAX,
            f64::MIN,
            f64::NAN,
        ];
        let mut state = 9;
        xs.extend((0..10_000).map(|_| (unit(&mut state) - 0.5) * 1e7));
        for x in xs {
            assert_eq!(floor_i(x), x.floor() as i64, "{x}");
            assert_eq!(ceil_i(x), x.ceil() as i64, "{x}");
        }
    }
}
