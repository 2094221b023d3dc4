//! Self-contained HTML pages: one file, its images inline as data URIs, no script or style from
//! the network, so a run's report can be mailed or archived and opened anywhere.

use std::fmt::Write;

/// `text` with the five characters HTML gives a meaning escaped.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// An `<img>` holding a PNG inline.
pub fn png_img(png: &[u8], alt: &str, id: &str) -> String {
    format!(
        "<img id=\"{}\" alt=\"{}\" src=\"data:image/png;base64,{}\">",
        escape(id),
        escape(alt),
        base64(png)
    )
}

/// A table cell: text, escaped when written, or markup this program made.
pub enum Cell {
    Text(String),
    Html(String),
}

impl<T: Into<String>> From<T> for Cell {
    fn from(text: T) -> Self {
        Cell::Text(text.into())
    }
}

/// A link to `path` (relative, inside the run's folder) reading `text`; the path is
/// percent-encoded, so that a frame named `a#1.fits` still links to its own folder.
pub fn link(path: &str, text: &str) -> Cell {
    let mut href = String::new();
    for b in path.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            href.push(b as char);
        } else {
            write!(href, "%{b:02X}").expect("writing to a String");
        }
    }
    Cell::Html(format!("<a href=\"{href}\">{}</a>", escape(text)))
}

/// A table of `head` and `rows`.
pub fn table(id: &str, head: &[&str], rows: &[Vec<Cell>]) -> String {
    let mut s = format!("<table id=\"{}\">\n<tr>", escape(id));
    for h in head {
        write!(s, "<th>{}</th>", escape(h)).expect("writing to a String");
    }
    s.push_str("</tr>\n");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            match c {
                Cell::Text(t) => write!(s, "<td>{}</td>", escape(t)),
                Cell::Html(h) => write!(s, "<td>{h}</td>"),
            }
            .expect("writing to a String");
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
    s
}

/// The page around `body`. Its script marks, once the page has loaded, how many of its images
/// decoded (`data-images`, `data-images-loaded` on the body), for a browser test to read.
pub fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>\n{STYLE}</style>\n</head>\n<body>\n{body}<script>\n{SCRIPT}</script>\n</body>\n</html>\n",
        escape(title)
    )
}

const STYLE: &str = "body { font-family: sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th { background: #eee; }
td:first-child, th:first-child { text-align: left; }
.bad { color: #b00; }
.plots { white-space: nowrap; }
img { max-width: 100%; }
";

const SCRIPT: &str = "window.addEventListener('load', function () {
  var im = Array.prototype.slice.call(document.images);
  document.body.dataset.images = im.length;
  document.body.dataset.imagesLoaded = im.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
});
";

#[cfg(test)]
mod tests {
    use super::*;

    /// RFC 4648 section 10's test vectors.
    #[test]
    fn base64_of_the_rfc_vectors() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), coded);
        }
    }

    #[test]
    fn text_is_escaped_and_own_markup_kept() {
        let t = table(
            "t",
            &["a<b"],
            &[
                vec!["<a href=\"x\"> & \"y\"".into()],
                vec![link("frames/f 1/g.png", "<f>")],
            ],
        );
        assert!(t.contains("<th>a&lt;b</th>"), "{t}");
        assert!(
            t.contains("<td>&lt;a href=&quot;x&quot;&gt; &amp; &quot;y&quot;</td>"),
            "{t}"
        );
        assert!(
            t.contains("<td><a href=\"frames/f%201/g.png\">&lt;f&gt;</a></td>"),
            "{t}"
        );
    }
}
