//! The lexer as it was before its table-driven rewrite, kept unchanged as the oracle of
//! the differential property test in `lex::tests`: the rewrite must read every line —
//! words, comments, flags, and for a malformed line the error's message, code and column
//! — exactly as this one does.

use super::{is_message_comment, Block, Word};
use crate::gcode::{Diagnostic, GrblError, LexRules};

const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

#[inline]
fn is_blank(b: u8) -> bool {
    b == b' ' || b == b'\t' || b == b'\r' || b == b'\n'
}

/// 1-based character column of byte `i` of `line`.
fn column_of(line: &str, i: usize, ascii: bool) -> u32 {
    if ascii {
        (i + 1) as u32
    } else {
        (line[..i].chars().count() + 1) as u32
    }
}

/// Parses `line` (without its line ending) into `block`. `line_no` only labels errors.
pub(super) fn parse_line(
    line: &str,
    line_no: u32,
    rules: LexRules,
    block: &mut Block,
) -> Result<(), Diagnostic> {
    block.clear();
    let b = line.as_bytes();
    let ascii = line.is_ascii();
    let err = |i: usize, msg: String, code: GrblError| {
        Diagnostic::error(line_no, column_of(line, i, ascii), msg).with_code(code)
    };
    let mut i = 0;
    let n = b.len();
    // Leading blanks, then block delete / percent / system command.
    while i < n && is_blank(b[i]) {
        i += 1;
    }
    if i < n && b[i] == b'/' {
        block.block_delete = true;
        i += 1;
    } else if i < n && b[i] == b'%' {
        block.percent = true;
        block.code_chars = 1;
        i += 1;
    } else if i < n && b[i] == b'$' {
        block.system = true;
        return Ok(());
    }
    while i < n {
        let c = b[i];
        if is_blank(c) {
            i += 1;
            continue;
        }
        if c == b'(' {
            let start = i;
            let mut j = i + 1;
            while j < n && b[j] != b')' {
                if b[j] == b'(' && rules.strict_comments {
                    return Err(err(
                        j,
                        "a comment inside a comment: `(` before the first `)`".into(),
                        GrblError::ExpectedCommandLetter,
                    ));
                }
                j += 1;
            }
            if is_message_comment(&b[start + 1..j.min(n)]) {
                block.language = true;
            }
            if j >= n && rules.strict_comments {
                return Err(err(
                    start,
                    "comment is not closed: `(` without `)` on this line".into(),
                    GrblError::ExpectedCommandLetter,
                ));
            }
            block
                .comments
                .push((start + 1, j.min(n), column_of(line, start, ascii)));
            i = j + 1;
            continue;
        }
        if c == b';' && rules.semicolon_comments {
            block.language |= is_message_comment(&b[i + 1..]);
            block.comments.push((i + 1, n, column_of(line, i, ascii)));
            break;
        }
        if block.percent {
            return Err(err(
                i,
                "a `%` line may hold nothing but comments".into(),
                GrblError::ExpectedCommandLetter,
            ));
        }
        let letter = c.to_ascii_uppercase();
        if !letter.is_ascii_uppercase() {
            block.language |= c == b'#' || c == b'[';
            let what = match c {
                b'#' => "parameters (`#`) are not supported".to_string(),
                b'[' => "expressions (`[...]`) are not supported".to_string(),
                b'0'..=b'9' | b'.' | b'-' | b'+' => {
                    format!("number `{}` without a letter before it", c as char)
                }
                _ => format!(
                    "unexpected character `{}`",
                    line[i..].chars().next().unwrap_or('?')
                ),
            };
            return Err(err(i, what, GrblError::ExpectedCommandLetter));
        }
        let word_at = i;
        i += 1;
        // The number: blanks allowed anywhere inside it, a sign only before its digits
        // and point. Digits run in a tight loop; what Grbl would keep of the word (its
        // characters but the blanks) is counted once, after it.
        let num_start = i;
        let mut blanks = 0u32;
        while i < n && is_blank(b[i]) {
            blanks += 1;
            i += 1;
        }
        let neg = i < n && b[i] == b'-';
        if i < n && (b[i] == b'-' || b[i] == b'+') {
            i += 1;
        }
        let mut mant: u64 = 0;
        let mut digits = 0u32;
        let mut frac = 0u32;
        let mut point = false;
        loop {
            // A run of digits. Past 19 digits the mantissa is wrong but unused: the
            // value is then read from the text.
            let run = i;
            while i < n && b[i].is_ascii_digit() {
                mant = mant.wrapping_mul(10).wrapping_add((b[i] - b'0') as u64);
                i += 1;
            }
            let run = (i - run) as u32;
            digits += run;
            if point {
                frac += run;
            }
            if i >= n {
                break;
            }
            let d = b[i];
            if d == b'.' && !point {
                point = true;
            } else if is_blank(d) {
                blanks += 1;
            } else {
                break;
            }
            i += 1;
        }
        block.code_chars += (i - word_at) as u32 - blanks;
        let overflow = digits > 19;
        if digits == 0 {
            // `X#1`, `X[..]`, `o<name>`, or a keyword such as `GOTO` or `sub`.
            block.language |=
                i < n && matches!(b[i], b'#' | b'[' | b'<' | b'a'..=b'z' | b'A'..=b'Z');
            return Err(err(
                word_at,
                format!("`{}` has no number after it", letter as char),
                GrblError::BadNumberFormat,
            ));
        }
        let mut value = if !overflow && frac == 0 {
            mant as f64
        } else if !overflow && (frac as usize) < POW10.len() {
            // Both exact below 2^53: one correctly rounded division.
            mant as f64 / POW10[frac as usize]
        } else {
            let s: String = line[num_start..i]
                .bytes()
                .filter(|c| !is_blank(*c) && *c != b'+' && *c != b'-')
                .map(|c| c as char)
                .collect();
            s.parse::<f64>().map_err(|_| {
                err(
                    word_at,
                    format!("bad number after `{}`", letter as char),
                    GrblError::BadNumberFormat,
                )
            })?
        };
        if neg {
            value = -value;
        }
        if matches!(letter, b'O' | b'M' | b'G') {
            block.language |= letter == b'O'
                || (letter == b'M' && (value == 98.0 || value == 99.0))
                || (letter == b'G' && value == 65.0);
        }
        block.words.push(Word {
            letter,
            value,
            column: column_of(line, word_at, ascii),
            has_point: point,
        });
    }
    Ok(())
}
