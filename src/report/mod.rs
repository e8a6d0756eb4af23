//! `qsd report`'s page: one self-contained static HTML file (no script, no
//! network: figures are inline SVG, episodes inline GIF data URIs) with the
//! comparison's tables, its Div-per-interval curves, its BD maps, a gallery
//! of the most diverse population per method and interval playing, and the
//! runs' configs and specs. Assembled here from parts the score and the
//! renderer made (`cli::report` gathers them).

use base64::Engine as _;
use std::fmt::Write as _;

/// One rendered episode of the gallery.
pub struct GalleryItem {
    pub task: String,
    pub method: String,
    /// The quality interval, as text.
    pub interval: String,
    /// Agent, step, archived quality and BDs.
    pub archived: String,
    /// The rendered episode's return and BDs (the evaluator's).
    pub played: String,
    pub gif: Vec<u8>,
}

/// A run directory's name, config and spec, shown as they are.
pub struct RunFiles {
    pub dir: String,
    pub config: String,
    pub spec: String,
}

/// Everything on the page.
pub struct Report {
    pub title: String,
    /// `qsd score`'s tables (Markdown tables and plain lines).
    pub tables: String,
    /// (caption, SVG) of the Div-per-interval plots.
    pub curves: Vec<(String, String)>,
    /// (caption, SVG) of the BD maps.
    pub maps: Vec<(String, String)>,
    pub gallery: Vec<GalleryItem>,
    /// Why the gallery is empty or short, when it is.
    pub gallery_note: Option<String>,
    pub runs: Vec<RunFiles>,
}

/// The sections every page has, by id: what a reader (and the browser
/// test) looks for.
pub const SECTIONS: [&str; 5] = ["table", "curves", "maps", "gallery", "runs"];

const STYLE: &str = "body{font-family:sans-serif;margin:2em auto;max-width:1100px;color:#222}\
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}\
td:first-child,th:first-child{text-align:left}svg{max-width:100%;height:auto}\
.gallery{display:flex;flex-wrap:wrap;gap:12px}figure{margin:0;width:330px;border:1px solid #ddd;padding:6px}\
figure img{width:100%;image-rendering:pixelated}figcaption{font-size:12px}pre{background:#f6f6f6;padding:8px;overflow:auto}";

/// The page's HTML.
pub fn html(r: &Report) -> String {
    let mut h = String::new();
    let _ = writeln!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title><style>{STYLE}</style></head><body>\n<h1>{t}</h1>",
        t = escape(&r.title)
    );
    h += "<section id=\"table\"><h2>QSD scores (Tables 1–2)</h2>\n";
    h += &tables_html(&r.tables);
    h += "</section>\n<section id=\"curves\"><h2>Diversity per quality interval</h2>\n";
    figures(&mut h, &r.curves);
    h += "</section>\n<section id=\"maps\"><h2>BD maps</h2>\n";
    figures(&mut h, &r.maps);
    h += "</section>\n<section id=\"gallery\"><h2>The most diverse populations, playing</h2>\n";
    gallery(&mut h, r);
    h += "</section>\n<section id=\"runs\"><h2>Runs: configs and specs</h2>\n";
    for run in &r.runs {
        let _ = writeln!(
            h,
            "<details><summary>{}</summary><h4>config.yaml</h4><pre>{}</pre><h4>spec.bd</h4><pre>{}</pre></details>",
            escape(&run.dir),
            escape(&run.config),
            escape(&run.spec)
        );
    }
    h + "</section>\n</body></html>\n"
}

fn figures(h: &mut String, figs: &[(String, String)]) {
    for (caption, svg) in figs {
        let _ = writeln!(
            h,
            "<figure class=\"wide\" style=\"width:auto\">{}<figcaption>{}</figcaption></figure>",
            strip_prolog(svg),
            escape(caption)
        );
    }
}

fn gallery(h: &mut String, r: &Report) {
    if let Some(note) = &r.gallery_note {
        let _ = writeln!(h, "<p>{}</p>", escape(note));
    }
    let mut group = None;
    for g in &r.gallery {
        let key = (&g.task, &g.method, &g.interval);
        if group != Some(key) {
            if group.is_some() {
                h.push_str("</div>\n");
            }
            let _ = writeln!(
                h,
                "<h3>{}: {}, quality {}</h3><div class=\"gallery\">",
                escape(&g.task),
                escape(&g.method),
                escape(&g.interval)
            );
            group = Some(key);
        }
        let data = base64::engine::general_purpose::STANDARD.encode(&g.gif);
        let _ = writeln!(
            h,
            "<figure><img alt=\"{a}\" src=\"data:image/gif;base64,{data}\"><figcaption>{a}<br>{p}</figcaption></figure>",
            a = escape(&g.archived),
            p = escape(&g.played)
        );
    }
    if group.is_some() {
        h.push_str("</div>\n");
    }
}

/// An SVG document without an XML prolog, to inline in HTML.
fn strip_prolog(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

/// `qsd score`'s text: Markdown tables as HTML tables, other lines as paragraphs.
fn tables_html(text: &str) -> String {
    let mut h = String::new();
    let mut in_table = false;
    for line in text.lines() {
        let row = line.trim_start().starts_with('|');
        if row && !in_table {
            h.push_str("<table>\n");
        }
        if !row && in_table {
            h.push_str("</table>\n");
        }
        in_table = row;
        if !row {
            if !line.trim().is_empty() {
                let _ = writeln!(h, "<p>{}</p>", escape(line));
            }
            continue;
        }
        let cells: Vec<&str> = line
            .trim()
            .trim_matches('|')
            .split('|')
            .map(str::trim)
            .collect();
        if cells.iter().all(|c| c.chars().all(|ch| ch == '-')) {
            continue;
        }
        let tag = if h.ends_with("<table>\n") { "th" } else { "td" };
        h.push_str("<tr>");
        for c in cells {
            let _ = write!(h, "<{tag}>{}</{tag}>", escape(c));
        }
        h.push_str("</tr>\n");
    }
    if in_table {
        h.push_str("</table>\n");
    }
    h
}

/// Text as HTML text (and attribute values).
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_tables_become_html_tables_and_text_is_escaped() {
        let t = "task: spec <a>\n| method | runs |\n|---|---|\n| qsd-pbt | 2 |\n";
        let h = tables_html(t);
        assert_eq!(
            h,
            "<p>task: spec &lt;a&gt;</p>\n<table>\n<tr><th>method</th><th>runs</th></tr>\n<tr><td>qsd-pbt</td><td>2</td></tr>\n</table>\n"
        );
        let r = Report {
            title: "a & b".into(),
            tables: t.into(),
            curves: vec![("c".into(), "<?xml version=\"1.0\"?><svg></svg>".into())],
            maps: vec![],
            gallery: vec![],
            gallery_note: Some("none".into()),
            runs: vec![],
        };
        let page = html(&r);
        for s in SECTIONS {
            assert!(page.contains(&format!("<section id=\"{s}\">")), "{s}");
        }
        assert!(page.contains("<title>a &amp; b</title>"));
        assert!(!page.contains("<?xml"));
    }
}
