//! STL loading: binary and ASCII, told apart by the content rather than the header (many
//! exporters write "solid" at the start of binary files). Sizes are checked before any
//! allocation, so a header that lies about its triangle count costs nothing.

use super::mesh::Mesh;
use super::weld::{ParallelWelder, MAX_TRIANGLES};
use crate::error::{Error, Result};
use glam::DVec3;
use std::sync::atomic::{AtomicUsize, Ordering};

const HEADER: usize = 80;
const RECORD: usize = 50;

/// True when the size matches a binary STL's declared triangle count, or the file cannot
/// be ASCII (it is not "solid" followed by text).
pub fn looks_like_binary(bytes: &[u8]) -> bool {
    looks_like_binary_header(bytes, bytes.len() as u64)
}

/// [`looks_like_binary`] from the first bytes of a file of `len` bytes.
pub fn looks_like_binary_header(head: &[u8], len: u64) -> bool {
    if head.len() < HEADER + 4 {
        return false;
    }
    let n = u32::from_le_bytes(head[HEADER..HEADER + 4].try_into().unwrap()) as u64;
    if HEADER as u64 + 4 + n * RECORD as u64 == len {
        return true;
    }
    !looks_like_ascii(head) && !super::obj::looks_like_obj(head)
}

/// True when the file starts with `solid` and the first kilobyte is text.
pub fn looks_like_ascii(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(1024)];
    let trimmed = head
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .map_or(&head[..0], |p| &head[p..]);
    trimmed.len() >= 5
        && trimmed[..5].eq_ignore_ascii_case(b"solid")
        && head
            .iter()
            .all(|&b| b == b'\t' || b == b'\n' || b == b'\r' || (0x20..0x7f).contains(&b))
}

/// Parses a binary STL held in memory.
pub fn parse_binary(bytes: &[u8], weld_tolerance: f64) -> Result<Mesh> {
    read_binary(
        &mut std::io::Cursor::new(bytes),
        bytes.len() as u64,
        weld_tolerance,
    )
}

/// Triangles read, parsed and welded at a time.
const BATCH: usize = 1 << 16;

/// Reads a binary STL of `len` bytes from `reader` in batches of records, each parsed and
/// welded in parallel straight from the bytes while the next batch is read, so that memory
/// is the welded mesh and two batches. The declared
/// triangle count is checked against `len` before anything is allocated.
pub fn read_binary(
    reader: &mut (impl std::io::Read + Send),
    len: u64,
    weld_tolerance: f64,
) -> Result<Mesh> {
    let io_err =
        |e: std::io::Error, at: u64| Error::parse(format!("reading failed: {e}")).at_byte(at);
    if len < (HEADER + 4) as u64 {
        return Err(Error::parse(format!(
            "a binary STL has an 84-byte header but the file holds only {len} bytes"
        ))
        .at_byte(0)
        .hint("the file is truncated or not an STL"));
    }
    let mut head = [0u8; HEADER + 4];
    reader.read_exact(&mut head).map_err(|e| io_err(e, 0))?;
    let declared = u32::from_le_bytes(head[HEADER..].try_into().unwrap()) as u64;
    let available = (len - HEADER as u64 - 4) / RECORD as u64;
    if declared > available {
        return Err(Error::parse(format!(
            "the header declares {declared} triangles but the file holds only {available} ({len} bytes)"
        ))
        .at_byte(HEADER as u64)
        .hint("the file is truncated: export it again"));
    }
    if declared > MAX_TRIANGLES as u64 {
        return Err(Error::parse(format!(
            "the file holds {declared} triangles; swarf reads at most {MAX_TRIANGLES}"
        ))
        .at_byte(HEADER as u64));
    }
    let n = declared as usize;
    let mut welder = ParallelWelder::new(weld_tolerance, n);
    // Two buffers: the next batch is read while the current one is welded.
    let buffer = || {
        let mut b = super::bulk::with_capacity(n.min(BATCH) * RECORD);
        b.resize(n.min(BATCH) * RECORD, 0u8);
        b
    };
    let (mut current, mut next) = (buffer(), buffer());
    let mut count = n.min(BATCH);
    reader
        .read_exact(&mut current[..count * RECORD])
        .map_err(|e| io_err(e, (HEADER + 4) as u64))?;
    let mut done = 0usize;
    while count > 0 {
        let bytes = &current[..count * RECORD];
        let chunk_start = (HEADER + 4 + done * RECORD) as u64;
        let following = (n - done - count).min(BATCH);
        let following_start = chunk_start + (count * RECORD) as u64;
        // Checked as the weld reads each record, in the same pass over the bytes; a
        // non-finite corner only makes a point of its own until the error is returned.
        let first_bad = AtomicUsize::new(usize::MAX);
        let (read, ()) = rayon::join(
            || reader.read_exact(&mut next[..following * RECORD]),
            || {
                welder.add_with(count, |i| {
                    let c = record_corners(&bytes[i * RECORD..]);
                    if !c.iter().all(|p| p.is_finite()) {
                        first_bad.fetch_min(i, Ordering::Relaxed);
                    }
                    c
                })
            },
        );
        let bad = first_bad.into_inner();
        if bad != usize::MAX {
            let record = &bytes[bad * RECORD..];
            let k = (0..9).find(|&k| !coordinate_is_finite(record, k)).unwrap();
            return Err(Error::parse(format!(
                "triangle {} has a NaN or infinite coordinate",
                done + bad
            ))
            .at_byte(chunk_start + (bad * RECORD + 12 + k / 3 * 12) as u64)); // the corner's first coordinate
        }
        read.map_err(|e| io_err(e, following_start))?;
        std::mem::swap(&mut current, &mut next);
        done += count;
        count = following;
    }
    Ok(welder.finish())
}

/// True when the `k`-th corner coordinate of a record is finite (its exponent bits are not
/// all ones).
#[inline]
fn coordinate_is_finite(record: &[u8], k: usize) -> bool {
    let o = 12 + 4 * k;
    let bits = u32::from_le_bytes(record[o..o + 4].try_into().unwrap());
    (bits >> 23) & 0xff != 0xff
}

/// The three corners of a 50-byte record (the normal before them is ignored).
#[inline]
fn record_corners(record: &[u8]) -> [DVec3; 3] {
    let f = |o: usize| f32::from_le_bytes(record[o..o + 4].try_into().unwrap()) as f64;
    let corner = |k: usize| {
        let o = 12 + k * 12;
        DVec3::new(f(o), f(o + 4), f(o + 8))
    };
    [corner(0), corner(1), corner(2)]
}

/// Parses an ASCII STL (`solid … facet normal … outer loop … vertex x y z ×3 … endloop
/// endfacet … endsolid`); several solids in one file are merged.
pub fn parse_ascii(bytes: &[u8], weld_tolerance: f64) -> Result<Mesh> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        Error::parse("an ASCII STL must be text, but the file holds bytes that are not UTF-8")
            .at_byte(e.valid_up_to() as u64)
    })?;
    let mut b = ParallelWelder::new(weld_tolerance, bytes.len() / 200);
    #[derive(PartialEq, Clone, Copy, Debug)]
    enum State {
        Outside,
        InSolid,
        InFacet,
        InLoop,
        AfterLoop,
    }
    let mut state = State::Outside;
    let mut corners: Vec<DVec3> = Vec::with_capacity(3);
    let mut last_line = 0;
    for (ln, line) in text.lines().enumerate() {
        let line_no = ln + 1;
        last_line = line_no;
        let mut words = line.split_whitespace();
        let Some(kw) = words.next() else { continue };
        let err = |m: String| Err(Error::parse(m).at_line(line_no));
        match (state, kw.to_ascii_lowercase().as_str()) {
            (State::Outside, "solid") => state = State::InSolid,
            (State::InSolid, "endsolid") => state = State::Outside,
            (State::InSolid, "facet") => state = State::InFacet,
            (State::InFacet, "outer") => {
                corners.clear();
                state = State::InLoop
            }
            (State::InLoop, "vertex") => {
                let mut v = [0.0; 3];
                for (k, slot) in v.iter_mut().enumerate() {
                    let Some(w) = words.next() else {
                        return err(format!("`vertex` needs three coordinates, found {k}"));
                    };
                    *slot = match w.parse::<f64>() {
                        Ok(x) if x.is_finite() => x,
                        Ok(_) => return err(format!("coordinate `{w}` is not finite")),
                        Err(_) => return err(format!("`{w}` is not a number")),
                    };
                }
                if corners.len() == 3 {
                    return err("a facet has more than three vertices".into());
                }
                corners.push(DVec3::from_array(v));
            }
            (State::InLoop, "endloop") => {
                if corners.len() != 3 {
                    return err(format!(
                        "a facet needs three vertices, this one has {}",
                        corners.len()
                    ));
                }
                if b.triangle_count() == MAX_TRIANGLES {
                    return err(format!("the file holds more than {MAX_TRIANGLES} facets"));
                }
                b.push([corners[0], corners[1], corners[2]]);
                state = State::AfterLoop
            }
            (State::AfterLoop, "endfacet") => state = State::InSolid,
            (s, k) => {
                let expected = match s {
                    State::Outside => "`solid`",
                    State::InSolid => "`facet` or `endsolid`",
                    State::InFacet => "`outer loop`",
                    State::InLoop => "`vertex` or `endloop`",
                    State::AfterLoop => "`endfacet`",
                };
                return err(format!("expected {expected}, found `{k}`"))
                    .map_err(|e: Error| e.hint("the ASCII STL is malformed or truncated"));
            }
        }
    }
    if state != State::Outside && !(state == State::InSolid && b.triangle_count() > 0) {
        return Err(
            Error::parse(format!("the file ends inside a {state:?} block"))
                .at_line(last_line)
                .hint("the ASCII STL is truncated: export it again"),
        );
    }
    if b.triangle_count() == 0 {
        return Err(Error::parse("the ASCII STL holds no facets"));
    }
    Ok(b.finish())
}

/// Writes a mesh as binary STL.
pub fn write_binary(mesh: &Mesh, out: &mut impl std::io::Write) -> std::io::Result<()> {
    let mut header = [0u8; HEADER];
    let tag = b"swarf binary STL";
    header[..tag.len()].copy_from_slice(tag);
    out.write_all(&header)?;
    out.write_all(&(mesh.triangles.len() as u32).to_le_bytes())?;
    let mut rec = [0u8; RECORD];
    for i in 0..mesh.triangles.len() {
        let n = mesh.face_normal(i);
        let c = mesh.corners(i);
        let vals = [n, c[0], c[1], c[2]];
        for (k, v) in vals.iter().enumerate() {
            for a in 0..3 {
                let o = k * 12 + a * 4;
                rec[o..o + 4].copy_from_slice(&(v[a] as f32).to_le_bytes());
            }
        }
        out.write_all(&rec)?;
    }
    Ok(())
}

/// Writes a mesh as ASCII STL.
pub fn write_ascii(mesh: &Mesh, name: &str, out: &mut impl std::io::Write) -> std::io::Result<()> {
    writeln!(out, "solid {name}")?;
    for i in 0..mesh.triangles.len() {
        let n = mesh.face_normal(i);
        writeln!(out, "  facet normal {} {} {}", n.x, n.y, n.z)?;
        writeln!(out, "    outer loop")?;
        for c in mesh.corners(i) {
            writeln!(out, "      vertex {} {} {}", c.x, c.y, c.z)?;
        }
        writeln!(out, "    endloop")?;
        writeln!(out, "  endfacet")?;
    }
    writeln!(out, "endsolid {name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A binary STL of `n` triangles (all alike but shifted), with `bad` put at
    /// coordinate `k` (0..9) of triangle `t`.
    fn stl_with(n: usize, t: usize, k: usize, bad: f32) -> Vec<u8> {
        let mut bytes = vec![b' '; HEADER];
        bytes.extend_from_slice(&(n as u32).to_le_bytes());
        for i in 0..n {
            bytes.extend_from_slice(&[0; 12]);
            let x = i as f32;
            for (j, v) in [x, 0.0, 0.0, x + 1.0, 0.0, 0.0, x, 1.0, 0.0]
                .iter()
                .enumerate()
            {
                let v = if i == t && j == k { bad } else { *v };
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            bytes.extend_from_slice(&[0; 2]);
        }
        bytes
    }

    #[test]
    fn a_non_finite_corner_is_named_by_triangle_and_byte_in_any_batch() {
        // The check runs inside the weld's pass: the first bad triangle of the batch is the
        // one named, at the first coordinate of its bad corner (12 bytes past the normal,
        // 12 a corner).
        let n = BATCH + 100;
        for (t, k, bad) in [(5, 0, f32::NAN), (BATCH + 7, 8, f32::NEG_INFINITY)] {
            let mut bytes = stl_with(n, t, k, bad);
            // A second bad triangle later in the same batch is not the one named.
            let later = HEADER + 4 + (t + 3) * RECORD + 12;
            bytes[later..later + 4].copy_from_slice(&f32::INFINITY.to_le_bytes());
            let e = parse_binary(&bytes, 1e-5).unwrap_err();
            assert!(
                e.message.contains(&format!("triangle {t} ")),
                "{}",
                e.message
            );
            let byte = HEADER + 4 + t * RECORD + 12 + k / 3 * 12;
            assert_eq!(e.location.byte, Some(byte as u64), "{e}");
        }
        let fine = parse_binary(&stl_with(n, 0, 0, 0.0), 1e-5).unwrap();
        assert_eq!(fine.triangles.len(), n);
    }
}
