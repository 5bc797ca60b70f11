//! One self-contained page: everything inline (style, SVG, PNG as data), and a content
//! security policy that forbids every request, so that the page opens from disk, offline, and
//! a browser would refuse (and report) anything that tried to reach out.

use base64::Engine;

/// The page's policy: nothing but inline style and data images.
pub const CONTENT_POLICY: &str =
    "default-src 'none'; img-src data:; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'";

const STYLE: &str = r#"
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0 auto; max-width: 1180px; padding: 0 18px 40px; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.6em; margin: 18px 0 4px; }
h2 { font-size: 1.25em; border-bottom: 2px solid #ddd; padding-bottom: 3px; margin-top: 30px; }
h3 { font-size: 1.05em; margin: 18px 0 6px; }
p.lead { color: #444; margin-top: 0; }
nav { font-size: 0.9em; margin: 6px 0 10px; }
nav a { margin-right: 12px; color: #0b5cad; text-decoration: none; }
table { border-collapse: collapse; margin: 6px 0 12px; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; vertical-align: top; }
th { background: #f2f2f2; }
td.l, th.l { text-align: left; }
.good { color: #1a7f37; } .weak { color: #9a6700; } .bad { color: #cf222e; font-weight: 600; }
.grid { display: flex; flex-wrap: wrap; gap: 10px; }
.grid > figure { margin: 0; max-width: 580px; }
figure { margin: 8px 0; }
figcaption { font-size: 0.85em; color: #444; max-width: 760px; }
img.map { border: 1px solid #ccc; max-width: 100%; height: auto; }
ul.warnings li { margin-bottom: 6px; }
.meter { display: inline-block; height: 10px; background: #2e7d32; vertical-align: middle; }
.meter.low { background: #e0a100; } .meter.none { background: #cf222e; }
pre { background: #f6f8fa; padding: 8px; overflow-x: auto; font-size: 0.8em; white-space: pre-wrap; }
.muted { color: #666; font-size: 0.9em; }
@media print { nav { display: none; } h2 { page-break-before: auto; } figure, table { page-break-inside: avoid; } body { max-width: none; } }
"#;

/// Text made safe inside HTML (elements and attributes).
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

/// A PNG as an `<img>` source.
pub fn png_data_uri(png: &[u8]) -> String {
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(png)
    )
}

/// One section of the page.
#[derive(Clone, Debug)]
pub struct Section {
    /// Its anchor (`id`), which the test looks for.
    pub id: String,
    /// Its heading.
    pub title: String,
    /// Its body (HTML).
    pub body: String,
}

/// The page.
#[derive(Clone, Debug, Default)]
pub struct Page {
    /// The page's title and first heading.
    pub title: String,
    /// A line under the heading.
    pub lead: String,
    /// The sections, in order.
    pub sections: Vec<Section>,
}

impl Page {
    /// Add a section.
    pub fn section(&mut self, id: &str, title: &str, body: String) {
        self.sections.push(Section {
            id: id.into(),
            title: title.into(),
            body,
        });
    }

    /// The whole document.
    pub fn render(&self) -> String {
        let mut out = String::new();
        out.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
        out.push_str(&format!(
            "<meta http-equiv=\"Content-Security-Policy\" content=\"{CONTENT_POLICY}\">\n"
        ));
        out.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
        out.push_str(&format!("<title>{}</title>\n", escape(&self.title)));
        out.push_str(&format!("<style>{STYLE}</style>\n</head>\n<body>\n"));
        out.push_str(&format!("<h1>{}</h1>\n", escape(&self.title)));
        out.push_str(&format!("<p class=\"lead\">{}</p>\n<nav>", self.lead));
        for s in &self.sections {
            out.push_str(&format!("<a href=\"#{}\">{}</a>", s.id, escape(&s.title)));
        }
        out.push_str("</nav>\n");
        for s in &self.sections {
            out.push_str(&format!(
                "<section id=\"{}\">\n<h2>{}</h2>\n{}\n</section>\n",
                s.id,
                escape(&s.title),
                s.body
            ));
        }
        out.push_str("</body>\n</html>\n");
        out
    }
}

/// A table: `head` cells and rows of cells, each cell's HTML given; the first column left
/// aligned, the rest right (numbers).
pub fn table(head: &[String], rows: &[Vec<String>]) -> String {
    table_aligned(head, rows, &[0])
}

/// [`table`] with the columns `left` left aligned (words).
pub fn table_aligned(head: &[String], rows: &[Vec<String>], left: &[usize]) -> String {
    let class = |i: usize| {
        if left.contains(&i) {
            " class=\"l\""
        } else {
            ""
        }
    };
    let mut out = String::from("<table>\n<tr>");
    for (i, h) in head.iter().enumerate() {
        out.push_str(&format!("<th{}>{h}</th>", class(i)));
    }
    out.push_str("</tr>\n");
    for r in rows {
        out.push_str("<tr>");
        for (i, c) in r.iter().enumerate() {
            out.push_str(&format!("<td{}>{c}</td>", class(i)));
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</table>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escape_leaves_no_markup() {
        assert_eq!(
            escape("<script>alert('x') & \"y\"</script>"),
            "&lt;script&gt;alert(&#39;x&#39;) &amp; &quot;y&quot;&lt;/script&gt;"
        );
    }

    #[test]
    fn page_has_its_sections_and_forbids_requests() {
        let mut p = Page {
            title: "t <1>".into(),
            lead: "lead".into(),
            ..Default::default()
        };
        p.section("answer", "The answer", "<p>42</p>".into());
        let html = p.render();
        assert!(html.contains("<section id=\"answer\">"));
        assert!(html.contains("default-src 'none'"));
        assert!(html.contains("<title>t &lt;1&gt;</title>"));
        assert!(!html.contains("http://") && !html.contains("https://"));
    }
}
