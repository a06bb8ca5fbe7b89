//! The report as a list of blocks, written as Markdown (`report.md`) and as one self-contained
//! HTML page (`report.html`: inline CSS, pictures embedded as base64 PNG).
//!
//! Inline text uses two Markdown marks only, `` `code` `` and `**bold**`, which the HTML writer
//! translates.

use crate::error::{Error, Result};
use base64::Engine;
use std::fmt::Write as _;
use std::path::Path;

/// One block of the report.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// A section heading (level 2).
    Heading(String),
    /// A sub-heading (level 3).
    Sub(String),
    /// A paragraph.
    Para(String),
    /// A bullet list.
    List(Vec<String>),
    /// A table.
    Table {
        /// Column titles.
        header: Vec<String>,
        /// Rows of cells.
        rows: Vec<Vec<String>>,
    },
    /// A picture: `stem.png` (embedded in HTML) and `stem.svg` beside it.
    Image {
        /// File stem in the output folder.
        stem: String,
        /// Caption.
        caption: String,
    },
    /// A PNG-only picture `stem.png` (a render), embedded in HTML.
    Png {
        /// File stem in the output folder.
        stem: String,
        /// Caption.
        caption: String,
    },
    /// An animated GIF `file` in the output folder, embedded in HTML.
    Gif {
        /// File name in the output folder.
        file: String,
        /// Caption.
        caption: String,
    },
    /// A self-contained HTML viewer `file` in the output folder, embedded in HTML as an iframe.
    Viewer {
        /// File name in the output folder.
        file: String,
        /// Caption.
        caption: String,
    },
    /// A preformatted block.
    Code(String),
}

/// Builds a table block from string-like cells.
#[must_use]
pub fn table(header: &[&str], rows: Vec<Vec<String>>) -> Block {
    Block::Table { header: header.iter().map(|s| (*s).to_owned()).collect(), rows }
}

/// Markdown of the blocks under the title.
#[must_use]
pub fn markdown(title: &str, blocks: &[Block]) -> String {
    let mut s = format!("# {title}\n\n");
    for b in blocks {
        match b {
            Block::Heading(h) => {
                let _ = writeln!(s, "## {h}\n");
            }
            Block::Sub(h) => {
                let _ = writeln!(s, "### {h}\n");
            }
            Block::Para(p) => {
                let _ = writeln!(s, "{p}\n");
            }
            Block::List(items) => {
                for i in items {
                    let _ = writeln!(s, "- {i}");
                }
                s.push('\n');
            }
            Block::Table { header, rows } => {
                let _ = writeln!(s, "| {} |", header.join(" | "));
                let _ = writeln!(s, "|{}|", header.iter().map(|_| "---").collect::<Vec<_>>().join("|"));
                for r in rows {
                    let _ = writeln!(s, "| {} |", r.join(" | "));
                }
                s.push('\n');
            }
            Block::Image { stem, caption } => {
                let _ = writeln!(s, "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n");
            }
            Block::Png { stem, caption } => {
                let _ = writeln!(s, "![{caption}]({stem}.png)\n\n*{caption}*\n");
            }
            Block::Gif { file, caption } => {
                let _ = writeln!(s, "![{caption}]({file})\n\n*{caption}*\n");
            }
            Block::Viewer { file, caption } => {
                let _ = writeln!(s, "[Open the 3D viewer]({file}): {caption}\n");
            }
            Block::Code(c) => {
                let _ = writeln!(s, "```\n{}\n```\n", c.trim_end());
            }
        }
    }
    s
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Escapes `s` and translates `` `code` `` and `**bold**`.
#[must_use]
pub fn inline_html(s: &str) -> String {
    let mut out = String::new();
    for (i, part) in escape(s).split('`').enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<code>{part}</code>");
        } else {
            for (j, q) in part.split("**").enumerate() {
                if j % 2 == 1 {
                    let _ = write!(out, "<b>{q}</b>");
                } else {
                    out.push_str(q);
                }
            }
        }
    }
    out
}

const CSS: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1100px;margin:2em auto;\
padding:0 1em;line-height:1.45;color:#222}h1{border-bottom:2px solid #444}h2{margin-top:2em;border-bottom:1px solid #aaa}\
table{border-collapse:collapse;margin:1em 0;font-size:.9em}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}\
th{background:#eee}tr:nth-child(even){background:#f8f8f8}code{background:#f2f2f2;padding:0 3px}\
pre{background:#f4f4f4;padding:.8em;overflow-x:auto;font-size:.85em}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}\
figcaption{font-style:italic;font-size:.9em}";

/// The self-contained HTML page; pictures are read from `dir` and embedded.
pub fn html(title: &str, blocks: &[Block], dir: &Path) -> Result<String> {
    let mut s = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{CSS}</style></head><body>\n<h1>{}</h1>\n",
        escape(title),
        escape(title)
    );
    for b in blocks {
        match b {
            Block::Heading(h) => {
                let _ = writeln!(s, "<h2>{}</h2>", inline_html(h));
            }
            Block::Sub(h) => {
                let _ = writeln!(s, "<h3>{}</h3>", inline_html(h));
            }
            Block::Para(p) => {
                let _ = writeln!(s, "<p>{}</p>", inline_html(p));
            }
            Block::List(items) => {
                s.push_str("<ul>");
                for i in items {
                    let _ = write!(s, "<li>{}</li>", inline_html(i));
                }
                s.push_str("</ul>\n");
            }
            Block::Table { header, rows } => {
                s.push_str("<table><tr>");
                for h in header {
                    let _ = write!(s, "<th>{}</th>", inline_html(h));
                }
                s.push_str("</tr>\n");
                for r in rows {
                    s.push_str("<tr>");
                    for c in r {
                        let _ = write!(s, "<td>{}</td>", inline_html(c));
                    }
                    s.push_str("</tr>\n");
                }
                s.push_str("</table>\n");
            }
            Block::Image { stem, caption } | Block::Png { stem, caption } => {
                let path = dir.join(format!("{stem}.png"));
                let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
                let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                let _ = writeln!(
                    s,
                    "<figure><img alt=\"{}\" src=\"data:image/png;base64,{b64}\"><figcaption>{}</figcaption></figure>",
                    escape(caption),
                    inline_html(caption)
                );
            }
            Block::Gif { file, caption } => {
                let path = dir.join(file);
                let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
                let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                let _ = writeln!(
                    s,
                    "<figure><img alt=\"{}\" src=\"data:image/gif;base64,{b64}\"><figcaption>{}</figcaption></figure>",
                    escape(caption),
                    inline_html(caption)
                );
            }
            Block::Viewer { file, caption } => {
                let path = dir.join(file);
                let page = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
                let _ = writeln!(
                    s,
                    "<figure><iframe title=\"{}\" style=\"width:100%;height:560px;border:1px solid #ddd\" srcdoc=\"{}\"></iframe><figcaption>{}</figcaption></figure>",
                    escape(caption),
                    escape(&page).replace('"', "&quot;"),
                    inline_html(caption)
                );
            }
            Block::Code(c) => {
                let _ = writeln!(s, "<pre>{}</pre>", escape(c.trim_end()));
            }
        }
    }
    s.push_str("</body></html>\n");
    Ok(s)
}

/// Writes `rows` as CSV with `header` (cells are numbers or simple words: no quoting needed).
pub fn write_csv(path: &Path, header: &[&str], rows: &[Vec<String>]) -> Result<()> {
    let mut text = header.join(",");
    text.push('\n');
    for r in rows {
        text.push_str(&r.join(","));
        text.push('\n');
    }
    crate::io::write_bytes_atomic(path, text.as_bytes())
}

/// Writes `value` as pretty JSON.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    crate::io::write_bytes_atomic(path, text.as_bytes())
}

/// A number with `sig` significant digits, for tables.
#[must_use]
pub fn num(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if !(-3..6).contains(&mag) {
        return format!("{:.*e}", sig.saturating_sub(1), v);
    }
    let decimals = (sig as i32 - 1 - mag).max(0) as usize;
    format!("{v:.decimals$}")
}

/// An optional number (empty cell when absent).
#[must_use]
pub fn opt(v: Option<f64>, sig: usize) -> String {
    v.map_or_else(|| "–".into(), |x| num(x, sig))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inline_marks_translate() {
        assert_eq!(inline_html("a `x<y` **b**"), "a <code>x&lt;y</code> <b>b</b>");
    }

    #[test]
    fn numbers_format() {
        assert_eq!(num(100.514, 5), "100.51");
        assert_eq!(num(1.0e-7, 3), "1.00e-7");
        assert_eq!(num(0.0, 3), "0");
    }
}
