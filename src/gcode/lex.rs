//! Lexer and parser of one G-code line into a [`Block`] of words, keeping the column of
//! every word.
//!
//! Accepts programs as CAM systems and people write them: numbers in every legal form
//! (`1`, `-1.`, `+.5`, `0001.2500`), parenthesised comments anywhere in the line and a
//! semicolon comment to its end, block delete `/`, N and O words, `%` lines, lower case,
//! and spaces or tabs anywhere inside a word (`G 0 1 X 1 0 . 5`) as LinuxCNC and Grbl
//! allow. Parameters and expressions (`#1`, `[1+2]`) are rejected with their column, and
//! such lines are marked [`Block::language`] for the LinuxCNC / Fanuc front end
//! (`gcode::ngc`), which reads them itself.
//!
//! The parser does not allocate once its [`Block`] has grown to the longest line: the
//! caller keeps one block and passes it to every [`parse_line`] call.

use super::{Diagnostic, Dialect, GrblError};

/// One word: a letter and its number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Word {
    /// Upper-case ASCII letter.
    pub letter: u8,
    pub value: f64,
    /// 1-based column (in characters) of the letter.
    pub column: u32,
    /// The number was written with a decimal point (matters to Fanuc-style controls,
    /// where `X10` means 10 least input increments and `P1000` a dwell in milliseconds).
    pub has_point: bool,
}

/// One parsed line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Block {
    /// The words in the order written (N and O words included).
    pub words: Vec<Word>,
    /// Byte ranges of the comments' texts (without their delimiters) in the line, with
    /// the 1-based column of the opening delimiter.
    pub comments: Vec<(usize, usize, u32)>,
    /// The line started with `/` (block delete).
    pub block_delete: bool,
    /// The line is a `%` program delimiter (nothing else but comments on it).
    pub percent: bool,
    /// The line starts with `$`: a controller system command, not G-code.
    pub system: bool,
    /// Characters that are neither blanks nor comments (what Grbl keeps in its line buffer).
    pub code_chars: u32,
    /// The line uses the parameter and control language (a `#`, a `[`, an O word, a
    /// keyword, an M98/M99 call, or a `(DEBUG,` / `(PRINT,` / `(MSG,` comment): the
    /// LinuxCNC and Fanuc front end (`gcode::ngc`) reads it instead. Set even when the
    /// parse fails, so a caller can tell "not plain G-code" from "wrong".
    pub language: bool,
}

impl Block {
    /// Empties the block for reuse.
    pub fn clear(&mut self) {
        self.words.clear();
        self.comments.clear();
        self.block_delete = false;
        self.percent = false;
        self.system = false;
        self.code_chars = 0;
        self.language = false;
    }
    /// True when the line holds no words.
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }
    /// The first word with `letter`.
    pub fn get(&self, letter: u8) -> Option<&Word> {
        self.words.iter().find(|w| w.letter == letter)
    }
}

/// How strictly comments are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LexRules {
    /// A `(` comment left open at the end of the line is an error (LinuxCNC); Grbl simply
    /// ends it at the end of the line.
    pub strict_comments: bool,
    /// `;` starts a comment (everything but Fanuc-family controls).
    pub semicolon_comments: bool,
}

impl LexRules {
    /// The rules a controller of `dialect` reads comments by: the Grbl family ends an
    /// open `(` comment at the end of the line, the others refuse it; the Fanuc family
    /// has no `;` comments.
    pub fn of(dialect: Dialect) -> LexRules {
        LexRules {
            strict_comments: !dialect.is_grbl(),
            semicolon_comments: !matches!(dialect, Dialect::Fanuc | Dialect::Haas),
        }
    }
}

const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// What a byte is to the lexer: one table lookup sorts it, instead of a chain of
/// comparisons per byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Class {
    Other,
    /// Space, tab, CR or LF.
    Blank,
    /// An ASCII letter of either case.
    Letter,
    Digit,
    Point,
    Sign,
    /// `(`: a comment opens.
    Open,
    /// `;`: a comment to the end of the line (in dialects that have it).
    Semicolon,
}

static CLASS: [Class; 256] = {
    let mut t = [Class::Other; 256];
    let mut c = 0;
    while c < 256 {
        let b = c as u8;
        t[c] = match b {
            b' ' | b'\t' | b'\r' | b'\n' => Class::Blank,
            b'a'..=b'z' | b'A'..=b'Z' => Class::Letter,
            b'0'..=b'9' => Class::Digit,
            b'.' => Class::Point,
            b'+' | b'-' => Class::Sign,
            b'(' => Class::Open,
            b';' => Class::Semicolon,
            _ => Class::Other,
        };
        c += 1;
    }
    t
};

#[inline(always)]
fn class(b: u8) -> Class {
    CLASS[b as usize]
}

#[inline(always)]
fn is_blank(b: u8) -> bool {
    class(b) == Class::Blank
}

/// 1-based character column of byte `i` of `line`; `ascii`: no byte before `i` is
/// outside ASCII, so the column is the byte's.
#[inline(always)]
fn column_of(line: &str, i: usize, ascii: bool) -> u32 {
    if ascii {
        (i + 1) as u32
    } else {
        char_column(line, i)
    }
}

/// 1-based character column of byte `i` of `line`, counting its characters.
#[cold]
fn char_column(line: &str, i: usize) -> u32 {
    (line[..i].chars().count() + 1) as u32
}

/// An error of `line` at byte `i`, with the controller's error number.
#[cold]
#[inline(never)]
fn fail(line: &str, line_no: u32, i: usize, msg: String, code: GrblError) -> Diagnostic {
    Diagnostic::error(line_no, char_column(line, i), msg).with_code(code)
}

/// Parses `line` (without its line ending) into `block`. `line_no` only labels errors.
pub fn parse_line(
    line: &str,
    line_no: u32,
    rules: LexRules,
    block: &mut Block,
) -> Result<(), Diagnostic> {
    block.clear();
    let b = line.as_bytes();
    let n = b.len();
    // Bytes outside ASCII can only stand in comments (anywhere else they are an error),
    // so a word's column is its byte's until a comment holding one has been passed.
    let mut ascii = true;
    let mut i = 0;
    // Leading blanks, then block delete / percent / system command.
    while i < n && is_blank(b[i]) {
        i += 1;
    }
    match b.get(i) {
        Some(b'/') => {
            block.block_delete = true;
            i += 1;
        }
        Some(b'%') => {
            block.percent = true;
            block.code_chars = 1;
            i += 1;
        }
        Some(b'$') => {
            block.system = true;
            return Ok(());
        }
        _ => {}
    }
    while i < n {
        let c = b[i];
        match class(c) {
            Class::Letter if !block.percent => i = word(line, line_no, i, ascii, block)?,
            Class::Blank => i += 1,
            Class::Open => i = comment(line, line_no, i, rules, &mut ascii, block)?,
            Class::Semicolon if rules.semicolon_comments => {
                block.language |= is_message_comment(&b[i + 1..]);
                block.comments.push((i + 1, n, column_of(line, i, ascii)));
                break;
            }
            _ => return Err(unexpected(line, line_no, i, block)),
        }
    }
    Ok(())
}

/// Reads the `(` comment at byte `start` into `block`; returns the byte after it.
#[inline]
fn comment(
    line: &str,
    line_no: u32,
    start: usize,
    rules: LexRules,
    ascii: &mut bool,
    block: &mut Block,
) -> Result<usize, Diagnostic> {
    let b = line.as_bytes();
    let n = b.len();
    let col = column_of(line, start, *ascii);
    let mut j = start + 1;
    let mut high = 0u8;
    while j < n && b[j] != b')' {
        if b[j] == b'(' && rules.strict_comments {
            return Err(fail(
                line,
                line_no,
                j,
                "a comment inside a comment: `(` before the first `)`".into(),
                GrblError::ExpectedCommandLetter,
            ));
        }
        high |= b[j];
        j += 1;
    }
    *ascii &= high < 0x80;
    if is_message_comment(&b[start + 1..j.min(n)]) {
        block.language = true;
    }
    if j >= n && rules.strict_comments {
        return Err(fail(
            line,
            line_no,
            start,
            "comment is not closed: `(` without `)` on this line".into(),
            GrblError::ExpectedCommandLetter,
        ));
    }
    block.comments.push((start + 1, j.min(n), col));
    Ok(j + 1)
}

/// The error for byte `i`, which starts no word or comment.
#[cold]
#[inline(never)]
fn unexpected(line: &str, line_no: u32, i: usize, block: &mut Block) -> Diagnostic {
    let c = line.as_bytes()[i];
    if block.percent {
        return fail(
            line,
            line_no,
            i,
            "a `%` line may hold nothing but comments".into(),
            GrblError::ExpectedCommandLetter,
        );
    }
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
    fail(line, line_no, i, what, GrblError::ExpectedCommandLetter)
}

/// A word's number as read: where it ends (after the blanks that follow it), the blanks
/// inside and after it, its digits as an integer mantissa, their count, how many follow
/// the point, and its sign.
struct Number {
    end: usize,
    blanks: u32,
    mant: u64,
    digits: u32,
    frac: u32,
    point: bool,
    neg: bool,
}

/// Appends the decimal digits at `b[*i..]` to `mant`, moving `*i` past them; returns how
/// many there were. Past 19 digits the mantissa is wrong but unused: the value is then
/// read from the text.
#[inline(always)]
fn digit_run(b: &[u8], i: &mut usize, mant: &mut u64) -> u32 {
    let start = *i;
    while let Some(&c) = b.get(*i) {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        *mant = mant.wrapping_mul(10).wrapping_add(d as u64);
        *i += 1;
    }
    (*i - start) as u32
}

/// The number at `b[i..]` as CAM output writes it — sign, digits, point, digits, then
/// blanks or the next word — or `None` when blanks stand inside it (`X 1 0 . 5`), which
/// [`spaced_number`] reads. Both read every number alike: this is only the short way.
#[inline(always)]
fn plain_number(b: &[u8], mut i: usize) -> Option<Number> {
    let n = b.len();
    let mut neg = false;
    match b.get(i) {
        Some(b'-') => {
            neg = true;
            i += 1;
        }
        Some(b'+') => i += 1,
        Some(&c) if is_blank(c) => return None,
        _ => {}
    }
    let mut mant = 0u64;
    let mut digits = digit_run(b, &mut i, &mut mant);
    let point = b.get(i) == Some(&b'.');
    let mut frac = 0;
    if point {
        i += 1;
        frac = digit_run(b, &mut i, &mut mant);
        digits += frac;
    }
    // Blanks after the number belong to it; when a digit (or its first point) follows
    // them, the number goes on and the long way reads it.
    let last = i;
    while i < n && is_blank(b[i]) {
        i += 1;
    }
    if i > last && i < n && (b[i].is_ascii_digit() || (b[i] == b'.' && !point)) {
        return None;
    }
    Some(Number {
        end: i,
        blanks: (i - last) as u32,
        mant,
        digits,
        frac,
        point,
        neg,
    })
}

/// The number at `b[i..]` with blanks allowed anywhere inside it and a sign only before
/// its digits and point.
#[inline(never)]
fn spaced_number(b: &[u8], mut i: usize) -> Number {
    let n = b.len();
    let mut blanks = 0u32;
    while i < n && is_blank(b[i]) {
        blanks += 1;
        i += 1;
    }
    let mut neg = false;
    if i < n && class(b[i]) == Class::Sign {
        neg = b[i] == b'-';
        i += 1;
    }
    let mut mant: u64 = 0;
    let mut digits = 0u32;
    let mut frac = 0u32;
    let mut point = false;
    loop {
        let run = digit_run(b, &mut i, &mut mant);
        digits += run;
        if point {
            frac += run;
        }
        if i >= n {
            break;
        }
        match class(b[i]) {
            Class::Point if !point => point = true,
            Class::Blank => blanks += 1,
            _ => break,
        }
        i += 1;
    }
    Number {
        end: i,
        blanks,
        mant,
        digits,
        frac,
        point,
        neg,
    }
}

/// Reads the word whose letter is byte `word_at` into `block`; returns the byte after it.
#[inline(always)]
fn word(
    line: &str,
    line_no: u32,
    word_at: usize,
    ascii: bool,
    block: &mut Block,
) -> Result<usize, Diagnostic> {
    let b = line.as_bytes();
    let letter = b[word_at].to_ascii_uppercase();
    let num = match plain_number(b, word_at + 1) {
        Some(num) => num,
        None => spaced_number(b, word_at + 1),
    };
    let i = num.end;
    // What Grbl would keep of the word: its characters but the blanks.
    block.code_chars += (i - word_at) as u32 - num.blanks;
    if num.digits == 0 {
        // `X#1`, `X[..]`, `o<name>`, or a keyword such as `GOTO` or `sub`.
        block.language |= matches!(
            b.get(i),
            Some(b'#' | b'[' | b'<' | b'a'..=b'z' | b'A'..=b'Z')
        );
        return Err(fail(
            line,
            line_no,
            word_at,
            format!("`{}` has no number after it", letter as char),
            GrblError::BadNumberFormat,
        ));
    }
    let mut value = if num.digits <= 19 && (num.frac as usize) < POW10.len() {
        // Both exact below 2^53: one correctly rounded division (none without a
        // fraction). Up to 18 digits the mantissa fits an i64, whose conversion is
        // one instruction and gives the same correctly rounded value.
        let m = if num.digits <= 18 {
            num.mant as i64 as f64
        } else {
            num.mant as f64
        };
        if num.frac == 0 {
            m
        } else {
            m / POW10[num.frac as usize]
        }
    } else {
        long_number(line, line_no, word_at, word_at + 1, i, letter)?
    };
    if num.neg {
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
        has_point: num.point,
    });
    Ok(i)
}

/// The value of a number too long for the integer mantissa, `line[from..to]` without
/// its blanks and sign, read by the standard library's correctly rounded parser.
#[cold]
#[inline(never)]
fn long_number(
    line: &str,
    line_no: u32,
    word_at: usize,
    from: usize,
    to: usize,
    letter: u8,
) -> Result<f64, Diagnostic> {
    let s: String = line[from..to]
        .bytes()
        .filter(|c| !is_blank(*c) && *c != b'+' && *c != b'-')
        .map(|c| c as char)
        .collect();
    s.parse::<f64>().map_err(|_| {
        fail(
            line,
            line_no,
            word_at,
            format!("bad number after `{}`", letter as char),
            GrblError::BadNumberFormat,
        )
    })
}

/// The comment text starts with `DEBUG,`, `PRINT,` or `MSG,` (any case, blanks before
/// it allowed): a message the LinuxCNC and Fanuc front end shows.
pub fn is_message_comment(text: &[u8]) -> bool {
    let t = text.trim_ascii_start();
    ["DEBUG,", "PRINT,", "MSG,"]
        .iter()
        .any(|k| t.len() >= k.len() && t[..k.len()].eq_ignore_ascii_case(k.as_bytes()))
}

#[cfg(test)]
mod reference;

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Block {
        let mut b = Block::default();
        parse_line(
            s,
            1,
            LexRules {
                strict_comments: true,
                semicolon_comments: true,
            },
            &mut b,
        )
        .unwrap();
        b
    }

    #[test]
    fn numbers_in_every_form() {
        let b = parse("g1x1y-1.z+.5 i0001.2500 j-.0 k10.");
        let v: Vec<(char, f64)> = b
            .words
            .iter()
            .map(|w| (w.letter as char, w.value))
            .collect();
        assert_eq!(
            v,
            vec![
                ('G', 1.0),
                ('X', 1.0),
                ('Y', -1.0),
                ('Z', 0.5),
                ('I', 1.25),
                ('J', -0.0),
                ('K', 10.0)
            ]
        );
        assert!(!b.words[1].has_point && b.words[2].has_point);
        assert_eq!(b.words[4].column, 14);
    }

    #[test]
    fn spaces_inside_words_and_comments_mid_line() {
        let b = parse("G 0 1 (move) X 1 0 . 5 ; rest");
        assert_eq!(b.words.len(), 2);
        assert_eq!(b.words[1].value, 10.5);
        assert_eq!(b.words[1].column, 14);
        assert_eq!(b.comments.len(), 2);
        let line = "G 0 1 (move) X 1 0 . 5 ; rest";
        assert_eq!(&line[b.comments[0].0..b.comments[0].1], "move");
        assert_eq!(&line[b.comments[1].0..b.comments[1].1], " rest");
        assert_eq!(b.code_chars, 8);
    }

    #[test]
    fn delete_percent_system() {
        assert!(parse("/G0 X1").block_delete);
        assert!(parse("%").percent);
        assert!(parse("$H").system);
        assert!(parse("  ").is_empty());
    }

    #[test]
    fn errors_have_columns() {
        let mut b = Block::default();
        let r = LexRules {
            strict_comments: true,
            semicolon_comments: true,
        };
        let e = parse_line("G1 X", 3, r, &mut b).unwrap_err();
        assert_eq!((e.line, e.column), (3, 4));
        let e = parse_line("G1 #1=2", 3, r, &mut b).unwrap_err();
        assert_eq!(e.column, 4);
        let e = parse_line("G1 (open", 3, r, &mut b).unwrap_err();
        assert_eq!(e.column, 4);
        assert!(parse_line("G1 (open", 3, LexRules::default(), &mut b).is_ok());
    }

    #[test]
    fn signs_only_before_the_digits_and_point() {
        let r = LexRules {
            strict_comments: true,
            semicolon_comments: true,
        };
        let mut b = Block::default();
        assert_eq!(parse("X - 5").words[0].value, -5.0);
        assert_eq!(parse("X+ .5").words[0].value, 0.5);
        let b2 = parse("X - 1 . 5 Y2");
        assert_eq!((b2.words[0].value, b2.words[1].value), (-1.5, 2.0));
        // Letter, sign, digits and point count; the blanks inside the number do not.
        assert_eq!(b2.code_chars, 7);
        // A second sign, a sign after the point or the digits: the number ends there.
        for (line, col) in [("X-+5", 1), ("X.-5", 1), ("X5-", 3), ("X1.2.3", 5)] {
            let e = parse_line(line, 1, r, &mut b).unwrap_err();
            assert_eq!(e.column, col, "{line}");
        }
        // What was read before the fault stays in the block.
        assert!(parse_line("G1 X5-", 1, r, &mut b).is_err());
        assert_eq!(b.words.len(), 2);
        assert_eq!(b.code_chars, 4);
    }

    /// A word as the generator writes it and what it must read as.
    #[derive(Debug, Clone)]
    struct Written {
        text: String,
        letter: u8,
        value: f64,
        has_point: bool,
        code_chars: u32,
    }

    /// Words of every legal number form, blanks anywhere inside; at most 15 digits, so
    /// the value is the correctly rounded one `str::parse` gives.
    fn written_word() -> impl proptest::strategy::Strategy<Value = Written> {
        use proptest::prelude::*;
        (
            prop::sample::select(b"GXYZIJKFSgxyz".to_vec()),
            prop::sample::select(vec!["", "-", "+"]),
            "[0-9]{0,8}",
            proptest::option::of("[0-9]{0,7}"),
            prop::collection::vec(0..4usize, 0..4),
        )
            .prop_filter("a number needs a digit", |(_, _, int, frac, _)| {
                !int.is_empty() || frac.as_ref().is_some_and(|f| !f.is_empty())
            })
            .prop_map(|(letter, sign, int, frac, blanks)| {
                let num = match &frac {
                    Some(f) => format!("{sign}{int}.{f}"),
                    None => format!("{sign}{int}"),
                };
                let mut value: f64 = format!("0{}", num.trim_start_matches(['-', '+']))
                    .parse()
                    .unwrap();
                if sign == "-" {
                    value = -value;
                }
                // Blanks after the letter and between the number's characters.
                let mut text = String::from(letter as char);
                for (k, c) in num.chars().enumerate() {
                    for (j, &at) in blanks.iter().enumerate() {
                        if at == k {
                            text.push(if j % 2 == 0 { ' ' } else { '\t' });
                        }
                    }
                    text.push(c);
                }
                Written {
                    code_chars: 1 + num.len() as u32,
                    text,
                    letter: letter.to_ascii_uppercase(),
                    value,
                    has_point: frac.is_some(),
                }
            })
    }

    proptest::proptest! {
        #[test]
        fn random_lines_read_as_written(
            words in proptest::collection::vec(written_word(), 0..6),
            gaps in proptest::collection::vec(0..3usize, 6),
        ) {
            let mut line = String::new();
            let mut columns = Vec::new();
            for (w, gap) in words.iter().zip(&gaps) {
                // A word ends at the next letter: blanks between words are optional.
                line.push_str(&" ".repeat(*gap));
                columns.push(line.len() as u32 + 1);
                line.push_str(&w.text);
            }
            let b = parse(&line);
            proptest::prop_assert_eq!(b.words.len(), words.len());
            for ((got, w), col) in b.words.iter().zip(&words).zip(&columns) {
                proptest::prop_assert_eq!(got.letter, w.letter);
                proptest::prop_assert_eq!(got.value.to_bits(), w.value.to_bits(), "{}", line);
                proptest::prop_assert_eq!(got.has_point, w.has_point);
                proptest::prop_assert_eq!(got.column, *col);
            }
            proptest::prop_assert_eq!(b.code_chars, words.iter().map(|w| w.code_chars).sum::<u32>());
        }
    }

    #[test]
    fn long_numbers_fall_back_exactly() {
        let b = parse("X12345678901234567890.5");
        assert_eq!(b.words[0].value, 12345678901234567890.5);
        // 19 digits still fit the integer mantissa (rounded once to f64).
        let b = parse("X1234567890123456789 Y-9999999999999999999");
        assert_eq!(b.words[0].value, 1234567890123456789u64 as f64);
        assert_eq!(b.words[1].value, -(9999999999999999999u64 as f64));
    }

    /// Pieces random lines are made of: words in every form, numbers without letters,
    /// every comment form (closed, open, nested, message comments, characters outside
    /// ASCII), the language's characters, and bytes no G-code has.
    fn piece() -> impl proptest::strategy::Strategy<Value = String> {
        use proptest::prelude::*;
        prop_oneof![
            4 => written_word().prop_map(|w| w.text),
            2 => prop::sample::select(vec![
                " ", "\t", "  ", "\r", "(", ")", ";", "%", "/", "$", "#", "[", "]", "<", ">",
                "=", "*", ".", "-", "+", "é", "°", "ü", "\u{1F600}", "X", "g", "G0", "M98",
                "M99", "m3", "G65", "O100", "o<sub>", "GOTO", "(MSG, hi)", "( debug,x)",
                ";print,y", "(é)", "(a(b)", "(open", "X1.2.3", "X-+5", "X.-5", "N10",
                "X12345678901234567890.5", "Y-9999999999999999999", "Z1.00000000000000000000001",
                "F.", "S-", "X - 1 . 5", "T 1 2",
            ])
            .prop_map(str::to_string),
            1 => "[ -~]{0,6}",
        ]
    }

    fn rules() -> impl proptest::strategy::Strategy<Value = LexRules> {
        use proptest::prelude::*;
        (any::<bool>(), any::<bool>()).prop_map(|(strict_comments, semicolon_comments)| LexRules {
            strict_comments,
            semicolon_comments,
        })
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4096))]
        /// The table-driven lexer reads every line as the lexer before it did
        /// (`lex::reference`, kept unchanged): the same words with the same value bits,
        /// columns and points, the same comments and flags, and for a malformed line the
        /// same error — message, controller code, line and column — with the same words
        /// read before the fault.
        #[test]
        fn reads_every_line_as_the_reference_lexer(
            pieces in proptest::collection::vec(piece(), 0..10),
            rules in rules(),
            line_no in 1..100_000u32,
        ) {
            let line: String = pieces.concat();
            let mut got = Block::default();
            let mut want = Block::default();
            // A block left over from another line must not leak into this one.
            let _ = parse_line("G1 X1 (c)", 7, rules, &mut got);
            let r_got = parse_line(&line, line_no, rules, &mut got);
            let r_want = reference::parse_line(&line, line_no, rules, &mut want);
            proptest::prop_assert_eq!(&r_got, &r_want, "{:?}", line);
            let bits = |b: &Block| {
                b.words
                    .iter()
                    .map(|w| (w.letter, w.value.to_bits(), w.column, w.has_point))
                    .collect::<Vec<_>>()
            };
            proptest::prop_assert_eq!(bits(&got), bits(&want), "{:?}", line);
            proptest::prop_assert_eq!(&got.comments, &want.comments, "{:?}", line);
            proptest::prop_assert_eq!(
                (got.block_delete, got.percent, got.system, got.code_chars, got.language),
                (want.block_delete, want.percent, want.system, want.code_chars, want.language),
                "{:?}",
                line
            );
        }
    }

    #[test]
    fn columns_count_characters_after_a_comment_outside_ascii() {
        // `é` is two bytes and one column; a word after the comment is at its character.
        let b = parse("(é) X1 ; ü");
        assert_eq!(b.words[0].column, 5);
        assert_eq!(b.comments[0], (1, 3, 1));
        assert_eq!(b.comments[1], (9, 12, 8));
        let mut b = Block::default();
        let r = LexRules {
            strict_comments: true,
            semicolon_comments: true,
        };
        let e = parse_line("(°) G1 X", 2, r, &mut b).unwrap_err();
        assert_eq!((e.line, e.column), (2, 8));
        let e = parse_line("G1 é", 2, r, &mut b).unwrap_err();
        assert_eq!(
            (e.column, e.message.as_str()),
            (4, "unexpected character `é`")
        );
    }
}
