//! Issue 38.6: no two modules import each other. Every `crate::a::…` and `super::a` path in the
//! library's code (comments aside) is an edge from the module that names it to the module it
//! names, taken at the level where the two paths part (two top-level modules, or two siblings
//! inside one); a pair of modules with edges both ways is a cycle. A child naming its parent's
//! items (`super::Item` in `magnify/driver.rs`) is not an edge between siblings.

use std::collections::BTreeSet;
use std::path::Path;

/// The module path of a source file under `src/` (`src/pyramid/pad.rs` → `pyramid::pad`).
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .with_extension("")
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts
}

/// Lower-case path segments after `prefix` in `line` (`crate::a::b` → [a, b]; `super::{a::X,
/// b}` → [a] and [b]).
fn paths_after(line: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let group: Vec<&str> = if let Some(inner) = rest.strip_prefix('{') {
            let end = inner.find('}').unwrap_or(inner.len());
            inner[..end].split(',').map(str::trim).collect()
        } else {
            vec![rest]
        };
        for g in group {
            // Leading lower-case identifiers are modules (a function's name at the end is kept
            // too: it can only add an edge to a module that does not exist).
            let mut segs = Vec::new();
            for seg in g.split("::") {
                let id: String = seg
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if !id.starts_with(|c: char| c.is_ascii_lowercase()) {
                    break;
                }
                let whole = id.len() == seg.len();
                segs.push(id);
                if !whole {
                    break;
                }
            }
            if !segs.is_empty() {
                out.push(segs);
            }
        }
    }
    out
}

fn walk(dir: &Path, files: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            walk(&p, files);
        } else if p.extension().is_some_and(|x| x == "rs") {
            files.push(p);
        }
    }
}

/// Edges (from, to) between modules that part at the same level.
fn module_edges(src: &Path) -> BTreeSet<(String, String)> {
    let mut files = Vec::new();
    walk(src, &mut files);
    let mut edges = BTreeSet::new();
    for f in files {
        let rel = f.strip_prefix(src).unwrap();
        if rel.starts_with("bin") {
            continue;
        }
        let here = module_of(rel);
        let is_mod = rel
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs");
        // `super` of a.rs inside d/ is d; of d/mod.rs it is d's parent.
        let parent: Vec<String> = if is_mod {
            here[..here.len().saturating_sub(1)].to_vec()
        } else {
            here[..here.len() - 1].to_vec()
        };
        let text = std::fs::read_to_string(&f).unwrap();
        for line in text.lines() {
            let code = line.split("//").next().unwrap_or("");
            let mut targets: Vec<Vec<String>> = paths_after(code, "crate::");
            for p in paths_after(code, "super::") {
                targets.push(parent.iter().cloned().chain(p).collect());
            }
            for t in targets {
                let k = here.iter().zip(&t).take_while(|(a, b)| a == b).count();
                if k < here.len() && k < t.len() {
                    edges.insert((here[..=k].join("::"), t[..=k].join("::")));
                }
            }
        }
    }
    edges
}

#[test]
fn no_two_modules_import_each_other() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let edges = module_edges(&src);
    for (a, b) in [
        ("eulerian", "pyramid"),
        ("pyramid::pad", "pyramid::filters"),
    ] {
        assert!(
            edges.contains(&(a.into(), b.into())),
            "the scan finds the crate's edges ({a} → {b}): {edges:?}"
        );
    }
    let cycles: Vec<_> = edges
        .iter()
        .filter(|(a, b)| a < b && edges.contains(&(b.clone(), a.clone())))
        .collect();
    assert!(
        cycles.is_empty(),
        "modules importing each other: {cycles:?}"
    );
}

#[test]
fn the_scan_reads_paths_as_modules() {
    assert_eq!(
        paths_after("use crate::magnify::{MagnifyParams, Temporal};", "crate::"),
        vec![vec!["magnify".to_string()]]
    );
    assert_eq!(
        paths_after("use super::filters;", "super::"),
        vec![vec!["filters".to_string()]]
    );
    assert_eq!(
        paths_after("let p = crate::pyramid::pad::PadPlan::new(h);", "crate::"),
        vec![vec!["pyramid".to_string(), "pad".into()]]
    );
    assert_eq!(
        paths_after("use super::{filters::Depth, Limits};", "super::"),
        vec![vec!["filters".to_string()]]
    );
    assert!(paths_after("use super::{Limits, SourceInfo};", "super::").is_empty());
    assert!(paths_after("x.supercrate::a::b", "crate::").is_empty());
}
