//! Header, footer and tool-change templates: text with `{placeholder}`s (`{{` and `}}`
//! for literal braces), checked against the placeholders their key allows when the post
//! is loaded.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Placeholders of the header, header comments and footer.
pub const GLOBAL: &[&str] = &[
    "program",
    "date",
    "machine",
    "post",
    "tools",
    "bounds",
    "time",
    "units",
    "units_name",
    "number",
];
/// Placeholders of the O line.
pub const PROGRAM_LINE: &[&str] = &["number", "program"];
/// Placeholders of tool-change lines.
pub const TOOL: &[&str] = &["tool", "tool_name", "program", "machine"];

/// A template string.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Template(pub String);

/// One piece of a template.
enum Piece<'a> {
    Text(&'a str),
    Slot(&'a str),
}

impl Template {
    /// A template from its text (checked when used in a post).
    pub fn literal(s: &str) -> Template {
        Template(s.to_string())
    }

    fn pieces(&self) -> Result<Vec<Piece<'_>>, String> {
        let s = self.0.as_str();
        let b = s.as_bytes();
        let mut out = Vec::new();
        let mut i = 0;
        let mut start = 0;
        while i < b.len() {
            match b[i] {
                b'{' if b.get(i + 1) == Some(&b'{') => {
                    out.push(Piece::Text(&s[start..i + 1]));
                    i += 2;
                    start = i;
                }
                b'}' if b.get(i + 1) == Some(&b'}') => {
                    out.push(Piece::Text(&s[start..i + 1]));
                    i += 2;
                    start = i;
                }
                b'{' => {
                    out.push(Piece::Text(&s[start..i]));
                    let end = s[i + 1..]
                        .find(['}', '{'])
                        .map(|e| e + i + 1)
                        .filter(|&e| b[e] == b'}')
                        .ok_or_else(|| format!("`{{` without `}}` in \"{s}\""))?;
                    out.push(Piece::Slot(&s[i + 1..end]));
                    i = end + 1;
                    start = i;
                }
                b'}' => return Err(format!("`}}` without `{{` in \"{s}\"")),
                _ => i += 1,
            }
        }
        out.push(Piece::Text(&s[start..]));
        Ok(out)
    }

    /// Checks that the template is well formed and uses only `allowed` placeholders.
    pub fn check(&self, allowed: &[&str]) -> Result<(), String> {
        for p in self.pieces()? {
            if let Piece::Slot(name) = p {
                if !allowed.contains(&name) {
                    return Err(format!(
                        "unknown placeholder `{{{name}}}` in \"{}\" (known here: {})",
                        self.0,
                        allowed
                            .iter()
                            .map(|a| format!("{{{a}}}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ));
                }
            }
        }
        Ok(())
    }

    /// Fills in the placeholders with `value` (unknown ones render empty).
    pub fn render(&self, value: &dyn Fn(&str) -> Option<String>) -> String {
        let mut out = String::new();
        match self.pieces() {
            Ok(pieces) => {
                for p in pieces {
                    match p {
                        Piece::Text(t) => out.push_str(t),
                        Piece::Slot(name) => out.push_str(&value(name).unwrap_or_default()),
                    }
                }
            }
            Err(_) => out.push_str(&self.0),
        }
        out
    }
}

impl Serialize for Template {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.0)
    }
}

impl<'de> Deserialize<'de> for Template {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d).map(Template)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_and_checks() {
        let t = Template::literal("T{tool} M6 {{x}}");
        assert!(t.check(TOOL).is_ok());
        let r = t.render(&|n| (n == "tool").then(|| "3".to_string()));
        assert_eq!(r, "T3 M6 {x}");
        assert!(Template::literal("{nope}")
            .check(TOOL)
            .unwrap_err()
            .contains("nope"));
        assert!(Template::literal("{tool").check(TOOL).is_err());
        assert!(Template::literal("tool}").check(TOOL).is_err());
    }
}
