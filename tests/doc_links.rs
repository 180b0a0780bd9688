//! Every relative link of the repository's Markdown files resolves: `[text](path)`,
//! `[text](path#anchor)`, images `![alt](path)` and reference definitions `[id]: path`.
//!
//! - The path must exist (file or folder) relative to the Markdown file (a leading `/` is the
//!   repository root, as on GitHub) and stay inside the repository: a link to a file beside the
//!   checkout works on one machine and nowhere else.
//! - An `#anchor` into a Markdown file (or `#anchor` alone, into the same file) must be one of its
//!   headings' slugs by GitHub's rule: the heading's text lowercased, punctuation other than `-`
//!   and `_` removed, each space turned into `-`, and `-1`, `-2`... added to repeated slugs. An
//!   explicit `id="..."` or `name="..."` in the file counts too. Anchors into other files
//!   (`file.rs#L10`) are not checked.
//! - Links with a scheme (`http:`, `https:`, `mailto:`...) are skipped.
//!
//! Walked: every `*.md` file under the repository root except `.git/`, `target/` folders, the
//! gitignored `results/` of runs, the vendored upstream crates under `vendor/` (their own
//! documentation, kept as published; `vendor/README.md` is ours and is checked), and the npm
//! packages that `npm ci` installs into `tests/viewer/node_modules/` (gitignored). The fuzz job
//! keeps no corpus in the repository; a `corpus/` or `artifacts/` folder would be skipped too.
//! Links inside fenced code blocks and code spans are not links and are ignored (indented code
//! blocks are read as text: none of ours holds a link).
//!
//! std only, so that it also builds with plain rustc:
//! `CARGO_MANIFEST_DIR=$PWD rustc --edition 2021 --test tests/doc_links.rs -o /tmp/doc_links`.

use std::collections::{BTreeMap, HashSet};
use std::fs;
use std::path::{Component, Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Folders not walked, relative to the root ("*" for a name skipped at any depth).
fn skipped(rel: &Path) -> bool {
    let name = rel.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if matches!(
        name,
        ".git" | "target" | "corpus" | "artifacts" | "node_modules"
    ) {
        return true;
    }
    let parts: Vec<&str> = rel.iter().filter_map(|c| c.to_str()).collect();
    // The root's `results/` (run outputs, gitignored) and every vendored upstream crate.
    parts == ["results"] || (parts.len() == 2 && parts[0] == "vendor")
}

fn markdown_files(dir: &Path, base: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .filter_map(Result::ok)
        .collect();
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let path = e.path();
        let rel = path.strip_prefix(base).unwrap_or(&path).to_path_buf();
        let Ok(kind) = e.file_type() else { continue };
        if kind.is_dir() {
            if !skipped(&rel) {
                markdown_files(&path, base, out);
            }
        } else if path
            .extension()
            .and_then(|x| x.to_str())
            .is_some_and(|x| x.eq_ignore_ascii_case("md"))
        {
            out.push(path);
        }
    }
}

/// The text with fenced code blocks blanked (line count kept) and whether each line was code.
fn without_fences(text: &str) -> (String, Vec<bool>) {
    let mut out = String::with_capacity(text.len());
    let mut code = Vec::new();
    let mut fence: Option<(char, usize)> = None;
    for line in text.split('\n') {
        let t = line.trim_start();
        let indent = line.len() - t.len();
        let run = |c: char| t.chars().take_while(|&x| x == c).count();
        let is_code = match fence {
            Some((c, n)) => {
                // A closing fence: at least as long, nothing after it.
                if indent < 4 && run(c) >= n && t[run(c) * c.len_utf8()..].trim().is_empty() {
                    fence = None;
                }
                true
            }
            None => {
                let (ticks, tildes) = (run('`'), run('~'));
                if indent < 4 && ticks >= 3 && !t[ticks..].contains('`') {
                    fence = Some(('`', ticks));
                    true
                } else if indent < 4 && tildes >= 3 {
                    fence = Some(('~', tildes));
                    true
                } else {
                    false
                }
            }
        };
        if !is_code {
            out.push_str(line);
        }
        out.push('\n');
        code.push(is_code);
    }
    out.pop();
    (out, code)
}

/// Code spans (`` `...` ``, any number of backticks, across lines) replaced by spaces.
fn without_code_spans(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = b.to_vec();
    let mut i = 0;
    while i < b.len() {
        if b[i] != b'`' {
            i += 1;
            continue;
        }
        let n = b[i..].iter().take_while(|&&c| c == b'`').count();
        // The closing run of exactly n backticks.
        let mut j = i + n;
        let mut close = None;
        while j < b.len() {
            if b[j] == b'`' {
                let m = b[j..].iter().take_while(|&&c| c == b'`').count();
                if m == n {
                    close = Some(j);
                    break;
                }
                j += m;
            } else {
                j += 1;
            }
        }
        match close {
            Some(j) => {
                for c in &mut out[i..j + n] {
                    if *c != b'\n' {
                        *c = b' ';
                    }
                }
                i = j + n;
            }
            None => i += n,
        }
    }
    // Only ASCII bytes were replaced by ASCII spaces, outside multi-byte characters.
    String::from_utf8(out).expect("backticks and their contents replaced whole")
}

/// GitHub's anchor for a heading's text.
fn slug(heading: &str) -> String {
    let mut text = String::new();
    // Inline links and images show their text: `[text](url)` -> `text`.
    let mut rest = heading;
    while let Some(open) = rest.find('[') {
        let Some(close_rel) = rest[open..].find("](") else {
            break;
        };
        let close = open + close_rel;
        let Some(end_rel) = rest[close..].find(')') else {
            break;
        };
        text.push_str(&rest[..open]);
        text.push_str(&rest[open + 1..close]);
        rest = &rest[close + end_rel + 1..];
    }
    text.push_str(rest);
    text.trim()
        .to_lowercase()
        .chars()
        .filter(|&c| c.is_alphanumeric() || c == '-' || c == '_' || c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// Every anchor a Markdown file offers: its headings' slugs (ATX and setext, outside code
/// blocks, repeated ones numbered) and explicit ids.
fn anchors(text: &str) -> HashSet<String> {
    let (plain, code) = without_fences(text);
    let lines: Vec<&str> = plain.split('\n').collect();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = HashSet::new();
    let mut add = |h: &str, out: &mut HashSet<String>| {
        let s = slug(h);
        let n = seen.entry(s.clone()).or_insert(0);
        out.insert(if *n == 0 {
            s.clone()
        } else {
            format!("{s}-{n}")
        });
        *n += 1;
    };
    for (i, line) in lines.iter().enumerate() {
        if code[i] {
            continue;
        }
        let t = line.trim_start();
        let hashes = t.chars().take_while(|&c| c == '#').count();
        if line.len() - t.len() < 4
            && (1..=6).contains(&hashes)
            && (t.len() == hashes || t[hashes..].starts_with([' ', '\t']))
        {
            // Closing hashes are not part of the heading.
            let h = t[hashes..].trim().trim_end_matches('#').trim_end();
            add(h, &mut out);
            continue;
        }
        let next = lines.get(i + 1).map(|l| l.trim()).unwrap_or("");
        let underline =
            !next.is_empty() && (next.chars().all(|c| c == '=') || next.chars().all(|c| c == '-'));
        let para_start = i == 0 || lines[i - 1].trim().is_empty();
        if underline
            && !t.is_empty()
            && para_start
            && !code.get(i + 1).copied().unwrap_or(false)
            && !t.starts_with(['-', '*', '+', '>', '|'])
        {
            add(t.trim(), &mut out);
        }
    }
    for key in ["id=\"", "name=\""] {
        let mut rest = text;
        while let Some(p) = rest.find(key) {
            rest = &rest[p + key.len()..];
            if let Some(e) = rest.find('"') {
                out.insert(rest[..e].to_string());
            }
        }
    }
    out
}

/// One link: its line (1-based) and destination.
#[derive(Debug, PartialEq)]
struct Link {
    line: usize,
    dest: String,
}

/// The destinations of a Markdown text's inline links and images (`](dest)`) and reference
/// definitions (`[id]: dest`), outside code.
fn links(text: &str) -> Vec<Link> {
    let (plain, code) = without_fences(text);
    let plain = without_code_spans(&plain);
    let line_of = |pos: usize| plain[..pos].matches('\n').count() + 1;
    let mut out = Vec::new();
    let b = plain.as_bytes();
    let mut from = 0;
    while let Some(p) = plain[from..].find("](") {
        let start = from + p + 2;
        from = start;
        let mut i = start;
        while i < b.len() && (b[i] == b' ' || b[i] == b'\t' || b[i] == b'\n') {
            i += 1;
        }
        let dest = if i < b.len() && b[i] == b'<' {
            match plain[i + 1..].find('>') {
                Some(e) => plain[i + 1..i + 1 + e].to_string(),
                None => continue,
            }
        } else {
            // Up to whitespace or the `)` that closes the link (balanced parentheses inside).
            let mut depth = 0usize;
            let mut j = i;
            while j < b.len() {
                match b[j] {
                    b' ' | b'\t' | b'\n' => break,
                    b'(' => depth += 1,
                    b')' if depth == 0 => break,
                    b')' => depth -= 1,
                    b'\\' => j += 1,
                    _ => {}
                }
                j += 1;
            }
            plain[i..j.min(b.len())].to_string()
        };
        out.push(Link {
            line: line_of(i),
            dest,
        });
    }
    for (n, line) in plain.split('\n').enumerate() {
        if code[n] {
            continue;
        }
        let t = line.trim_start();
        if line.len() - t.len() >= 4 || !t.starts_with('[') || t.starts_with("[^") {
            continue;
        }
        if let Some(e) = t.find("]:") {
            let label = &t[1..e];
            if !label.is_empty() && !label.contains('[') && !label.contains(']') {
                let dest = t[e + 2..].split_whitespace().next().unwrap_or("");
                let dest = dest.trim_start_matches('<').trim_end_matches('>');
                if !dest.is_empty() {
                    out.push(Link {
                        line: n + 1,
                        dest: dest.to_string(),
                    });
                }
            }
        }
    }
    out.sort_by_key(|l| l.line);
    out
}

/// `%20` and the like decoded (invalid escapes kept as written).
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let hex = |c: u8| (c as char).to_digit(16).map(|v| v as u8);
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push(h * 16 + l);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn has_scheme(dest: &str) -> bool {
    match dest.find(':') {
        Some(c) => {
            let s = &dest[..c];
            !s.is_empty()
                && s.starts_with(|ch: char| ch.is_ascii_alphabetic())
                && s.chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || "+-.".contains(ch))
        }
        None => false,
    }
}

/// `path` with `.` and `..` resolved lexically; `None` if it climbs above its first component.
fn normalise(path: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            other => out.push(other.as_os_str()),
        }
    }
    Some(out)
}

/// Why a link of `file` does not resolve, if it does not.
fn broken(
    root: &Path,
    file: &Path,
    dest: &str,
    cache: &mut BTreeMap<PathBuf, HashSet<String>>,
) -> Option<String> {
    if dest.is_empty() {
        return Some("empty link".into());
    }
    if has_scheme(dest) || dest.starts_with("//") {
        return None;
    }
    let (path, anchor) = match dest.split_once('#') {
        Some((p, a)) => (p, Some(a)),
        None => (dest, None),
    };
    let path = percent_decode(path.split('?').next().unwrap_or(""));
    let target = if path.is_empty() {
        file.strip_prefix(root).ok()?.to_path_buf()
    } else if let Some(abs) = path.strip_prefix('/') {
        PathBuf::from(abs)
    } else {
        file.strip_prefix(root).ok()?.parent()?.join(&path)
    };
    let Some(rel) = normalise(&target) else {
        return Some("leaves the repository".into());
    };
    let full = root.join(&rel);
    if !full.exists() {
        return Some(format!("no such file or folder: {}", rel.display()));
    }
    let anchor = anchor?;
    let is_md = full.is_file()
        && full
            .extension()
            .and_then(|x| x.to_str())
            .is_some_and(|x| x.eq_ignore_ascii_case("md"));
    if !is_md || anchor.is_empty() {
        return None;
    }
    let known = cache
        .entry(full.clone())
        .or_insert_with(|| anchors(&fs::read_to_string(&full).unwrap_or_default()));
    let anchor = percent_decode(anchor);
    if known.contains(&anchor) {
        None
    } else {
        // The headings sharing most words with the anchor, as a hint.
        let words: HashSet<&str> = anchor.split('-').filter(|w| !w.is_empty()).collect();
        let mut scored: Vec<(usize, &String)> = known
            .iter()
            .map(|a| (a.split('-').filter(|w| words.contains(w)).count(), a))
            .filter(|(n, _)| *n > 0)
            .collect();
        scored.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(b.1)));
        let near: Vec<&str> = scored.iter().take(3).map(|(_, a)| a.as_str()).collect();
        Some(format!(
            "no heading `#{anchor}` in {}{}",
            rel.display(),
            if near.is_empty() {
                String::new()
            } else {
                format!(" (near: {})", near.join(", "))
            }
        ))
    }
}

#[test]
fn every_relative_link_of_every_markdown_file_resolves() {
    let root = root();
    let mut files = Vec::new();
    markdown_files(&root, &root, &mut files);
    assert!(
        files.iter().any(|f| f.ends_with("README.md")),
        "no README.md under {}: is CARGO_MANIFEST_DIR the repository root?",
        root.display()
    );
    let mut cache = BTreeMap::new();
    let mut bad = Vec::new();
    let mut checked = 0;
    for f in &files {
        let text = fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        for l in links(&text) {
            checked += 1;
            if let Some(why) = broken(&root, f, &l.dest, &mut cache) {
                let rel = f.strip_prefix(&root).unwrap_or(f);
                bad.push(format!("{}:{}: ({}) {why}", rel.display(), l.line, l.dest));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{} broken link(s) of {checked} in {} Markdown files:\n{}",
        bad.len(),
        files.len(),
        bad.join("\n")
    );
}

#[test]
fn slugs_follow_githubs_rule() {
    assert_eq!(
        slug("Checkpoints (`checkpoint.rs`)"),
        "checkpoints-checkpointrs"
    );
    assert_eq!(
        slug("Departures from the paper, and readings of it"),
        "departures-from-the-paper-and-readings-of-it"
    );
    assert_eq!(slug("zenoh 1.10"), "zenoh-110");
    assert_eq!(
        slug("rapier3d 0.36 / parry3d 0.31"),
        "rapier3d-036--parry3d-031"
    );
    assert_eq!(slug("Snake_case and-dash"), "snake_case-and-dash");
    assert_eq!(slug("A [link](x.md) inside"), "a-link-inside");
    assert_eq!(slug("Ω and é"), "ω-and-é");
    let a = anchors("# Title\n\n## Part\n\n```\n# not a heading\n```\n\n## Part\n\nSetext\n---\n");
    let mut a: Vec<_> = a.into_iter().collect();
    a.sort();
    assert_eq!(a, ["part", "part-1", "setext", "title"]);
}

#[test]
fn links_are_found_outside_code_only() {
    let text = "See [a](a.md) and ![img](i.png \"t\").\n\
                `[not](code.md)` and\n\
                ```\n[not](fenced.md)\n```\n\
                [wrapped\ntext](w.md#x) [p](f(1).md)\n\
                [ref]: r.md\n";
    let found = links(text);
    let got: Vec<(usize, &str)> = found.iter().map(|l| (l.line, l.dest.as_str())).collect();
    assert_eq!(
        got,
        [
            (1, "a.md"),
            (1, "i.png"),
            (7, "w.md#x"),
            (7, "f(1).md"),
            (8, "r.md")
        ]
    );
    assert!(has_scheme("https://example.org") && has_scheme("mailto:x@y"));
    assert!(!has_scheme("docs/world.md#frames") && !has_scheme("#frames"));
    assert_eq!(
        normalise(Path::new("docs/../README.md")),
        Some(PathBuf::from("README.md"))
    );
    assert_eq!(
        normalise(Path::new("../beside-the-checkout/notes.md")),
        None
    );
}
