//! Issue 38: the documentation says what the tool does. Every `phasemag …` command line in a
//! fenced block of README.md and docs/*.md (backslash continuations joined) parses with the
//! CLI's own parser, every relative link and image path exists, and the README stays short.

use std::path::{Path, PathBuf};

use clap::Parser;

/// The CLI's argument structs, the binary's own file.
#[allow(dead_code, unused_imports)]
#[path = "../../src/bin/phasemag/args.rs"]
mod args;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every docs/*.md.
fn documents() -> Vec<PathBuf> {
    let mut docs = vec![root().join("README.md")];
    let mut more: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    more.sort();
    docs.extend(more);
    docs
}

/// The command lines in `md`'s fenced blocks that start with `phasemag ` (a `$ ` prompt
/// allowed), continuations joined, with the line they start on.
fn fenced_commands(md: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut fenced = false;
    let mut pending: Option<(usize, String)> = None;
    for (n, line) in md.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced {
            continue;
        }
        let text = line.trim();
        let (start, mut joined) = match pending.take() {
            Some((s, j)) => (s, j + " " + text),
            None => {
                let t = text.strip_prefix("$ ").unwrap_or(text);
                if !t.starts_with("phasemag ") {
                    continue;
                }
                (n + 1, t.to_string())
            }
        };
        if joined.ends_with('\\') {
            joined.pop();
            pending = Some((start, joined));
        } else {
            out.push((start, joined));
        }
    }
    out
}

/// Shell words of a command line (single and double quotes; a `#` word starts a comment).
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quote: Option<char> = None;
    let mut any = false;
    for c in line.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => cur.push(c),
            (None, '\'' | '"') => {
                quote = Some(c);
                any = true;
            }
            (None, c) if c.is_whitespace() => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            (None, '#') if cur.is_empty() && !any => break,
            (None, c) => cur.push(c),
        }
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}

#[test]
fn every_documented_command_line_parses() {
    let mut checked = 0;
    for doc in documents() {
        let md = std::fs::read_to_string(&doc).unwrap();
        for (line, cmd) in fenced_commands(&md) {
            let argv = words(&cmd);
            if let Err(e) = args::Cli::try_parse_from(&argv) {
                panic!("{}:{line}: `{cmd}` does not parse:\n{e}", doc.display());
            }
            checked += 1;
        }
    }
    assert!(checked >= 5, "only {checked} command lines found");
}

/// Relative targets of Markdown links and images in `md` (`](target)`), without anchors.
fn relative_targets(md: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = md;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        let end = rest.find(')').unwrap_or(rest.len());
        let target = rest[..end].split_whitespace().next().unwrap_or("");
        let target = target.split('#').next().unwrap_or("");
        if !target.is_empty() && !target.contains("://") && !target.starts_with("mailto:") {
            out.push(target.to_string());
        }
    }
    out
}

#[test]
fn every_relative_link_and_image_exists() {
    let mut checked = 0;
    for doc in documents() {
        let md = std::fs::read_to_string(&doc).unwrap();
        let dir = doc.parent().unwrap();
        for t in relative_targets(&md) {
            let p: &Path = t.as_ref();
            assert!(
                dir.join(p).exists(),
                "{}: the link {t} leads nowhere",
                doc.display()
            );
            checked += 1;
        }
    }
    assert!(checked >= 5, "only {checked} links found");
}

#[test]
fn the_readme_is_short_and_starts_with_the_two_commands() {
    let md = std::fs::read_to_string(root().join("README.md")).unwrap();
    let lines = md.lines().count();
    assert!(lines <= 200, "README.md is {lines} lines (at most 200)");
    let first_block = md.split("```").nth(1).unwrap_or("");
    assert!(
        first_block.contains("make demo") && first_block.contains("make test"),
        "the README's first block is the two commands"
    );
}

#[test]
fn the_scanners_read_what_they_should() {
    let md =
        "text\n```sh\n$ phasemag sweep a -o b \\\n    --band 1,2  # why\nls\n```\n`phasemag x`\n";
    let cmds = fenced_commands(md);
    assert_eq!(
        cmds,
        vec![(3, "phasemag sweep a -o b  --band 1,2  # why".to_string())]
    );
    assert_eq!(
        words(&cmds[0].1),
        ["phasemag", "sweep", "a", "-o", "b", "--band", "1,2"]
    );
    assert_eq!(words("a 'b c' \"\""), ["a", "b c", ""]);
    assert_eq!(
        relative_targets("![x\ny](img/a.png) [z](https://x.org) [w](b.md#s)"),
        ["img/a.png", "b.md"]
    );
}
