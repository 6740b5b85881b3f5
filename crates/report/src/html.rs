//! The report page: one self-contained HTML file — the style inline, the figures inline SVG, no script,
//! no link, no image file, nothing fetched from anywhere.

use std::fmt::Write as _;

/// A report page.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// The page's title and first heading.
    pub title: String,
    /// Key–value facts under the title (the log, the model, the run).
    pub facts: Vec<(String, String)>,
    /// The sections in order.
    pub sections: Vec<Section>,
}

/// One section: a heading and its blocks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Section {
    /// The heading.
    pub heading: String,
    /// The anchor id (letters, digits, `-`; made from the heading when empty).
    pub id: String,
    /// The content.
    pub blocks: Vec<Block>,
}

/// A piece of a section.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// A sub-heading.
    Heading(String),
    /// A paragraph of text.
    Text(String),
    /// Preformatted text (a summary as the terminal prints it).
    Pre(String),
    /// A figure: SVG text from plotters, and its caption.
    Figure {
        /// The `<svg>…</svg>` text.
        svg: String,
        /// The caption under it.
        caption: String,
    },
    /// A table: its header and rows of cells.
    Table {
        /// Column names.
        head: Vec<String>,
        /// Rows.
        rows: Vec<Vec<String>>,
    },
}

/// `s` with `&`, `<`, `>`, `"` and `'` escaped for HTML text and attributes.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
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

/// An anchor id from `s`: ASCII letters and digits kept (lower case), anything else `-`.
pub fn anchor(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

/// plotters' SVG made fit for inlining: the XML namespace attribute dropped (an HTML parser puts
/// `<svg>` in the SVG namespace itself, and the page then names no URL at all).
pub fn inline_svg(svg: &str) -> String {
    svg.replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1)
}

const STYLE: &str = "body{font-family:sans-serif;margin:24px auto;max-width:1180px;color:#222;line-height:1.4}\
h1{font-size:26px;margin-bottom:4px}h2{font-size:21px;margin-top:34px;border-bottom:1px solid #ccc;padding-bottom:4px}\
h3{font-size:17px;margin:22px 0 6px}table{border-collapse:collapse;margin:8px 0 14px;font-size:14px}\
td,th{border:1px solid #ccc;padding:3px 9px;text-align:right}th{background:#f2f2f2}\
td:first-child,th:first-child{text-align:left}pre{background:#f7f7f7;padding:10px;font-size:12.5px;overflow-x:auto}\
figure{margin:10px 0 20px}figcaption{font-size:13px;color:#444;margin-top:2px}\
svg{max-width:100%;height:auto;display:block}nav a{margin-right:14px}";

impl Report {
    /// The page as HTML text.
    pub fn to_html(&self) -> String {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{STYLE}</style></head><body>\n<h1>{}</h1>\n",
            escape(&self.title),
            escape(&self.title)
        );
        if !self.facts.is_empty() {
            h.push_str("<table>");
            for (k, v) in &self.facts {
                let _ = write!(h, "<tr><th>{}</th><td>{}</td></tr>", escape(k), escape(v));
            }
            h.push_str("</table>\n");
        }
        h.push_str("<nav>");
        for s in &self.sections {
            let _ = write!(
                h,
                "<a href=\"#{}\">{}</a>",
                self.id_of(s),
                escape(&s.heading)
            );
        }
        h.push_str("</nav>\n");
        for s in &self.sections {
            let _ = writeln!(
                h,
                "<h2 id=\"{}\">{}</h2>",
                self.id_of(s),
                escape(&s.heading)
            );
            for b in &s.blocks {
                write_block(&mut h, b);
            }
        }
        h.push_str("</body></html>\n");
        h
    }

    fn id_of(&self, s: &Section) -> String {
        if s.id.is_empty() {
            anchor(&s.heading)
        } else {
            anchor(&s.id)
        }
    }
}

fn write_block(h: &mut String, b: &Block) {
    match b {
        Block::Heading(t) => {
            let _ = writeln!(h, "<h3>{}</h3>", escape(t));
        }
        Block::Text(t) => {
            let _ = writeln!(h, "<p>{}</p>", escape(t));
        }
        Block::Pre(t) => {
            let _ = writeln!(h, "<pre>{}</pre>", escape(t));
        }
        Block::Figure { svg, caption } => {
            let _ = writeln!(
                h,
                "<figure>{}<figcaption>{}</figcaption></figure>",
                inline_svg(svg),
                escape(caption)
            );
        }
        Block::Table { head, rows } => {
            h.push_str("<table><tr>");
            for c in head {
                let _ = write!(h, "<th>{}</th>", escape(c));
            }
            h.push_str("</tr>");
            for r in rows {
                h.push_str("<tr>");
                for c in r {
                    let _ = write!(h, "<td>{}</td>", escape(c));
                }
                h.push_str("</tr>");
            }
            h.push_str("</table>\n");
        }
    }
}

/// The external references of an HTML text, as a test looks for them: `src=` or `href=` values that
/// are not in-page anchors (`#…`), `<script src`, `<link`, and any `http:`, `https:` or `//` URL in an
/// attribute. Empty for a self-contained page.
pub fn external_references(html: &str) -> Vec<String> {
    let mut found = Vec::new();
    let lower = html.to_ascii_lowercase();
    for needle in [
        "<link", "<script", "<img", "<iframe", "<object", "<embed", "@import", "url(",
    ] {
        if lower.contains(needle) {
            found.push(needle.to_owned());
        }
    }
    for attr in ["src=", "href=", "xlink:href=", "action=", "srcset="] {
        for (at, _) in lower.match_indices(attr) {
            let rest = &html[at + attr.len()..];
            let value: String = rest
                .trim_start_matches(['"', '\''])
                .chars()
                .take_while(|c| !matches!(c, '"' | '\'' | ' ' | '>'))
                .collect();
            if !value.starts_with('#') {
                found.push(format!("{attr}{value}"));
            }
        }
    }
    for scheme in ["http:", "https:", "ftp:", "file:", "data:"] {
        if lower.contains(scheme) {
            found.push(scheme.to_owned());
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_page_escapes_its_text_and_references_nothing() {
        let r = Report {
            title: "a <b> & c".into(),
            facts: vec![("log".into(), "x\"y".into())],
            sections: vec![Section {
                heading: "Figures & tables".into(),
                id: String::new(),
                blocks: vec![
                    Block::Text("1 < 2".into()),
                    Block::Figure {
                        svg: "<svg width=\"10\" height=\"10\" viewBox=\"0 0 10 10\" xmlns=\"http://www.w3.org/2000/svg\"></svg>".into(),
                        caption: "c".into(),
                    },
                    Block::Table {
                        head: vec!["k".into()],
                        rows: vec![vec!["<v>".into()]],
                    },
                ],
            }],
        };
        let html = r.to_html();
        assert!(html.contains("<h1>a &lt;b&gt; &amp; c</h1>"), "{html}");
        assert!(html.contains("<td>&lt;v&gt;</td>") && html.contains("x&quot;y"));
        assert!(html.contains("href=\"#figures---tables\""));
        assert_eq!(external_references(&html), Vec::<String>::new(), "{html}");
        // What the check catches.
        for bad in [
            "<script src=\"a.js\"></script>",
            "<link rel=stylesheet href=\"s.css\">",
            "<a href=\"https://x.org\">",
            "<img src=\"//x.org/a.png\">",
        ] {
            assert!(!external_references(bad).is_empty(), "{bad}");
        }
    }
}
