//! A small XML tokenizer, enough for VOTable: elements, attributes, text, CDATA, comments, processing
//! instructions and the predefined and numeric character references. No DTD entities, no validation.

use super::Syntax;

/// One token. Names have any namespace prefix removed (`vot:TABLE` -> `TABLE`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Event<'a> {
    Start {
        name: &'a str,
        attrs: Vec<(&'a str, String)>,
    },
    Empty {
        name: &'a str,
        attrs: Vec<(&'a str, String)>,
    },
    End {
        name: &'a str,
    },
    Text(String),
}

pub(crate) struct Tokenizer<'a> {
    src: &'a str,
    pos: usize,
    /// 1-based line of `pos`.
    line: usize,
}

fn local(name: &str) -> &str {
    name.rsplit(':').next().unwrap_or(name)
}

/// Replaces `&lt;` `&gt;` `&amp;` `&quot;` `&apos;` `&#N;` `&#xN;`.
pub(crate) fn unescape(s: &str) -> Result<String, Syntax> {
    if !s.contains('&') {
        return Ok(s.to_string());
    }
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let after = &rest[i + 1..];
        let end = after
            .find(';')
            .ok_or_else(|| Syntax::new("unterminated character reference"))?;
        let ent = &after[..end];
        let c = match ent {
            "lt" => '<',
            "gt" => '>',
            "amp" => '&',
            "quot" => '"',
            "apos" => '\'',
            _ => {
                let code =
                    if let Some(h) = ent.strip_prefix("#x").or_else(|| ent.strip_prefix("#X")) {
                        u32::from_str_radix(h, 16).ok()
                    } else if let Some(d) = ent.strip_prefix('#') {
                        d.parse().ok()
                    } else {
                        None
                    };
                code.and_then(char::from_u32)
                    .ok_or_else(|| Syntax::new(format!("unknown character reference '&{ent};'")))?
            }
        };
        out.push(c);
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

impl<'a> Tokenizer<'a> {
    pub(crate) fn new(src: &'a str) -> Self {
        Tokenizer {
            src,
            pos: 0,
            line: 1,
        }
    }

    pub(crate) fn line(&self) -> usize {
        self.line
    }

    fn advance(&mut self, n: usize) {
        self.line += self.src[self.pos..self.pos + n]
            .bytes()
            .filter(|&b| b == b'\n')
            .count();
        self.pos += n;
    }

    /// Skips to just past `pat`; error if absent.
    fn skip_past(&mut self, pat: &str, what: &str) -> Result<&'a str, Syntax> {
        let rest = &self.src[self.pos..];
        let i = rest
            .find(pat)
            .ok_or_else(|| Syntax::new(format!("line {}: unterminated {what}", self.line)))?;
        let inner = &rest[..i];
        self.advance(i + pat.len());
        Ok(inner)
    }

    /// The next event, or None at the end of the input.
    pub(crate) fn next_event(&mut self) -> Result<Option<Event<'a>>, Syntax> {
        loop {
            let rest = &self.src[self.pos..];
            if rest.is_empty() {
                return Ok(None);
            }
            if !rest.starts_with('<') {
                let n = rest.find('<').unwrap_or(rest.len());
                let line = self.line;
                let text =
                    unescape(&rest[..n]).map_err(|e| Syntax::new(format!("line {line}: {e}")))?;
                self.advance(n);
                return Ok(Some(Event::Text(text)));
            }
            if rest.starts_with("<!--") {
                self.skip_past("-->", "comment")?;
                continue;
            }
            if rest.starts_with("<![CDATA[") {
                self.advance(9);
                let inner = self.skip_past("]]>", "CDATA section")?;
                return Ok(Some(Event::Text(inner.to_string())));
            }
            if rest.starts_with("<?") {
                self.skip_past("?>", "processing instruction")?;
                continue;
            }
            if rest.starts_with("<!") {
                // DOCTYPE without an internal subset is all VOTable writers produce.
                self.skip_past(">", "declaration")?;
                continue;
            }
            let line = self.line;
            self.advance(1);
            let tag = self.tag_body()?;
            if let Some(name) = tag.strip_prefix('/') {
                return Ok(Some(Event::End {
                    name: local(name.trim()),
                }));
            }
            let (body, empty) = match tag.strip_suffix('/') {
                Some(b) => (b, true),
                None => (tag, false),
            };
            let name_end = body.find(|c: char| c.is_whitespace()).unwrap_or(body.len());
            let name = local(&body[..name_end]);
            if name.is_empty() {
                return Err(Syntax::new(format!("line {line}: empty tag name")));
            }
            let attrs = parse_attrs(&body[name_end..])
                .map_err(|e| Syntax::new(format!("line {line}: <{name}>: {e}")))?;
            return Ok(Some(if empty {
                Event::Empty { name, attrs }
            } else {
                Event::Start { name, attrs }
            }));
        }
    }

    /// Text up to the closing '>' of a tag, skipping '>' inside quoted attribute values.
    fn tag_body(&mut self) -> Result<&'a str, Syntax> {
        let rest = &self.src[self.pos..];
        let mut quote = None;
        for (i, c) in rest.char_indices() {
            match (quote, c) {
                (Some(q), c) if c == q => quote = None,
                (Some(_), _) => {}
                (None, '"' | '\'') => quote = Some(c),
                (None, '>') => {
                    let body = &rest[..i];
                    self.advance(i + 1);
                    return Ok(body);
                }
                _ => {}
            }
        }
        Err(Syntax::new(format!("line {}: unterminated tag", self.line)))
    }
}

fn parse_attrs(mut s: &str) -> Result<Vec<(&str, String)>, Syntax> {
    let mut out = Vec::new();
    loop {
        s = s.trim_start();
        if s.is_empty() {
            return Ok(out);
        }
        let eq = s
            .find('=')
            .ok_or_else(|| Syntax::new(format!("attribute without value near '{s}'")))?;
        let name = local(s[..eq].trim());
        let after = s[eq + 1..].trim_start();
        let q = after.chars().next().filter(|c| *c == '"' || *c == '\'');
        let q = q.ok_or_else(|| Syntax::new(format!("attribute '{name}' value is not quoted")))?;
        let end = after[1..]
            .find(q)
            .ok_or_else(|| Syntax::new(format!("attribute '{name}' value is not terminated")))?;
        out.push((name, unescape(&after[1..1 + end])?));
        s = &after[end + 2..];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens() {
        let src = "<?xml version=\"1.0\"?>\n<!-- c -->\n<vot:A x='1 &gt; 0' y=\"a&amp;b\">t&lt;<![CDATA[<raw>]]><B/>\n</vot:A>";
        let mut t = Tokenizer::new(src);
        let mut ev = Vec::new();
        while let Some(e) = t.next_event().unwrap() {
            if !matches!(&e, Event::Text(s) if s.trim().is_empty()) {
                ev.push(e);
            }
        }
        assert_eq!(
            ev[0],
            Event::Start {
                name: "A",
                attrs: vec![("x", "1 > 0".into()), ("y", "a&b".into())]
            }
        );
        assert_eq!(ev[1], Event::Text("t<".into()));
        assert_eq!(ev[2], Event::Text("<raw>".into()));
        assert_eq!(
            ev[3],
            Event::Empty {
                name: "B",
                attrs: vec![]
            }
        );
        assert_eq!(ev[4], Event::End { name: "A" });
        assert_eq!(t.line(), 4);
        assert_eq!(unescape("&#65;&#x42;").unwrap(), "AB");
        assert!(Tokenizer::new("<A x=1>").next_event().is_err());
        assert!(Tokenizer::new("<A").next_event().is_err());
    }
}
