//! Self-contained HTML reports: one page with its figures embedded as `data:` URIs, so it can
//! be mailed or archived as one file (`phasemag modes` writes one; `sweep` renders its
//! `report.md` to `report.html` beside it).

use std::path::Path;

use base64::Engine as _;

use crate::error::{Error, Result};

/// The page's style (shared by every report).
pub const STYLE: &str = "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}code,pre{background:#f4f4f4;padding:2px 4px}pre{padding:8px;overflow-x:auto}img{max-width:100%;border:1px solid #ccc}figure{display:inline-block;margin:0.5em}";

/// Marks `<body data-images="N images, B broken">` once the page has loaded (what the
/// browser test reads).
pub const IMAGE_CHECK: &str = "<script>window.addEventListener('load', function () { var im = document.images, bad = 0; for (var i = 0; i < im.length; i++) { if (!(im[i].complete && im[i].naturalWidth > 0)) { bad++; } } document.body.setAttribute('data-images', im.length + ' images, ' + bad + ' broken'); });</script>\n";

/// Escape text for HTML.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A `data:` URI of the file at `path`.
pub fn data_uri(path: &Path) -> Result<String> {
    let mime = match path.extension().and_then(|e| e.to_str()) {
        Some("gif") => "image/gif",
        Some("svg") => "image/svg+xml",
        Some("jpg" | "jpeg") => "image/jpeg",
        _ => "image/png",
    };
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(format!(
        "data:{mime};base64,{}",
        base64::engine::general_purpose::STANDARD.encode(b)
    ))
}

/// Replace every `src="NAME"` that names a file in `dir` by its `data:` URI.
pub fn embed_images(html: &str, dir: &Path) -> Result<String> {
    let mut out = String::with_capacity(html.len());
    let mut rest = html;
    while let Some(i) = rest.find("src=\"") {
        out.push_str(&rest[..i + 5]);
        rest = &rest[i + 5..];
        let end = rest.find('"').unwrap_or(rest.len());
        let name = &rest[..end];
        let local = dir.join(name);
        if !name.contains(':') && !name.starts_with('/') && local.is_file() {
            out.push_str(&data_uri(&local)?);
        } else {
            out.push_str(name);
        }
        rest = &rest[end..];
    }
    out.push_str(rest);
    Ok(out)
}

/// A whole page around `body` (HTML).
pub fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\n<style>{STYLE}</style></head><body>\n{body}{IMAGE_CHECK}</body></html>\n",
        escape(title)
    )
}

/// `markdown` (CommonMark with tables) as a self-contained page, its local images from `dir`
/// embedded.
pub fn markdown_page(title: &str, markdown: &str, dir: &Path) -> Result<String> {
    use pulldown_cmark::{html, Options, Parser};
    let mut body = String::new();
    html::push_html(&mut body, Parser::new_ext(markdown, Options::ENABLE_TABLES));
    Ok(page(title, &embed_images(&body, dir)?))
}
