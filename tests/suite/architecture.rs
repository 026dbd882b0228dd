//! The shape of the sources, checked over their text: no two library
//! modules reach each other, no file grows past 600 lines nor function past
//! 80 (test code included, no exceptions), and nothing cites a file outside
//! the repository.
//!
//! The module graph is file-level: an edge A → B when A's file names a path
//! into B (`crate::b::…`, `super::b::…`, `self::b::…` or a child module
//! `b::…`). A path stops at the deepest module that exists, so
//! `crate::stochastic::basis::Family` is an edge to `stochastic/basis.rs`
//! and `crate::stochastic::judge` one to `stochastic/mod.rs`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// `src/a/b.rs` → ["a", "b"], `src/a/mod.rs` → ["a"], `src/lib.rs` → [].
fn module_of(path: &Path) -> Vec<String> {
    let rel = path.strip_prefix(src()).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|s| s.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    match last.as_str() {
        "lib.rs" | "mod.rs" | "main.rs" => {}
        other => parts.push(other.trim_end_matches(".rs").to_string()),
    }
    parts
}

/// The text with comments and string literals blanked (so prose and
/// messages mentioning `crate::` do not count as uses).
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else if b[i] == b'\'' && b.get(i + 2) == Some(&b'\'') {
            i += 3; // a char literal such as '{'
        } else if b[i] == b'\'' && b.get(i + 1) == Some(&b'\\') {
            i += 2;
            while i < b.len() && b[i] != b'\'' {
                i += 1;
            }
            i += 1;
        } else {
            // multi-byte characters pass through whole
            let ch = text[i..].chars().next().unwrap();
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Every path in `code` as its segments, braces expanded one level per
/// group (`crate::a::{b, c::d}` → `crate::a::b`, `crate::a::c::d`), with the
/// inline-module depth at its start (for `super::`).
fn paths(code: &str) -> Vec<(Vec<String>, usize)> {
    let chars: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut depth = 0usize;
    let mut inline_mods: Vec<usize> = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c == '{' {
            depth += 1;
            i += 1;
            continue;
        }
        if c == '}' {
            if inline_mods.last() == Some(&depth) {
                inline_mods.pop();
            }
            depth = depth.saturating_sub(1);
            i += 1;
            continue;
        }
        if is_ident(c) && (i == 0 || !is_ident(chars[i - 1]) && chars[i - 1] != ':') {
            let start = i;
            while i < chars.len() && is_ident(chars[i]) {
                i += 1;
            }
            let word: String = chars[start..i].iter().collect();
            if word == "mod" {
                // `mod name {` opens an inline module
                let mut j = i;
                while j < chars.len() && chars[j].is_whitespace() {
                    j += 1;
                }
                while j < chars.len() && is_ident(chars[j]) {
                    j += 1;
                }
                while j < chars.len() && chars[j].is_whitespace() {
                    j += 1;
                }
                if chars.get(j) == Some(&'{') {
                    inline_mods.push(depth + 1);
                }
                continue;
            }
            let mut j = i;
            let mut prefix = vec![word];
            let mut group = Vec::new();
            while j + 1 < chars.len() && chars[j] == ':' && chars[j + 1] == ':' {
                j += 2;
                if chars.get(j) == Some(&'{') {
                    let close = (j..chars.len()).find(|&k| chars[k] == '}').unwrap_or(j);
                    let inner: String = chars[j + 1..close].iter().collect();
                    for item in inner.split(',') {
                        let segs: Vec<String> = item
                            .trim()
                            .split("::")
                            .map(|s| s.trim().chars().take_while(|&c| is_ident(c)).collect())
                            .take_while(|s: &String| !s.is_empty())
                            .collect();
                        if !segs.is_empty() {
                            group.push(segs);
                        }
                    }
                    j = close + 1;
                    break;
                }
                let s = j;
                while j < chars.len() && is_ident(chars[j]) {
                    j += 1;
                }
                if s == j {
                    break;
                }
                prefix.push(chars[s..j].iter().collect());
            }
            if prefix.len() > 1 || !group.is_empty() {
                let inline = inline_mods.len();
                if group.is_empty() {
                    out.push((prefix, inline));
                } else {
                    for g in group {
                        let mut p = prefix.clone();
                        p.extend(g);
                        out.push((p, inline));
                    }
                }
            }
            i = j.max(i);
            continue;
        }
        i += 1;
    }
    out
}

/// The deepest existing module a path from `from` names, if it names one.
fn resolve(
    from: &[String],
    path: &[String],
    inline: usize,
    modules: &BTreeSet<Vec<String>>,
) -> Option<Vec<String>> {
    let mut base: Vec<String>;
    let mut rest = path;
    match path[0].as_str() {
        "crate" => {
            base = Vec::new();
            rest = &path[1..];
        }
        "self" => {
            base = from.to_vec();
            rest = &path[1..];
        }
        "super" => {
            // inside an inline module the first `super` is the file itself
            base = from.to_vec();
            let mut skip = inline;
            while let Some(seg) = rest.first() {
                if seg != "super" {
                    break;
                }
                if skip > 0 {
                    skip -= 1;
                } else {
                    base.pop()?;
                }
                rest = &rest[1..];
            }
        }
        first => {
            let mut child = from.to_vec();
            child.push(first.to_string());
            if !modules.contains(&child) {
                return None;
            }
            base = from.to_vec();
        }
    }
    for seg in rest {
        let mut next = base.clone();
        next.push(seg.clone());
        if modules.contains(&next) {
            base = next;
        } else {
            break;
        }
    }
    Some(base)
}

fn library_graph() -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    // the binary (main.rs, cli/) is its own crate over the library
    files.retain(|f| {
        let rel = f.strip_prefix(src()).unwrap();
        !rel.starts_with("cli") && !rel.ends_with("main.rs")
    });
    assert!(
        files.len() > 20,
        "library sources not found under {:?}",
        src()
    );
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(f)).collect();
    let mut graph = BTreeMap::new();
    for f in &files {
        let from = module_of(f);
        let code = code_only(&std::fs::read_to_string(f).unwrap());
        let mut to = BTreeSet::new();
        for (path, inline) in paths(&code) {
            if let Some(target) = resolve(&from, &path, inline, &modules)
                && target != from
            {
                to.insert(target);
            }
        }
        graph.insert(from, to);
    }
    graph
}

fn reachable(
    graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
    from: &[String],
) -> BTreeSet<Vec<String>> {
    let mut seen = BTreeSet::new();
    let mut stack = vec![from.to_vec()];
    while let Some(m) = stack.pop() {
        for next in graph.get(&m).into_iter().flatten() {
            if seen.insert(next.clone()) {
                stack.push(next.clone());
            }
        }
    }
    seen
}

fn name(m: &[String]) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

#[test]
fn the_path_scanner_sees_uses_groups_and_inline_modules() {
    let code = code_only(
        "use crate::config::{Scenario, paths::Row};\n// crate::ignored::x\n\
         fn f() { let s = \"crate::nor::this\"; super::basis::Family::Hermite; }\n\
         mod tests { use super::*; fn g() { super::super::x::y(); } }",
    );
    let got: Vec<(String, usize)> = paths(&code)
        .into_iter()
        .map(|(p, i)| (p.join("::"), i))
        .collect();
    assert_eq!(
        got,
        [
            ("crate::config::Scenario".to_string(), 0),
            ("crate::config::paths::Row".to_string(), 0),
            ("super::basis::Family::Hermite".to_string(), 0),
            ("super::super::x::y".to_string(), 1),
        ]
    );
    let modules: BTreeSet<Vec<String>> = [vec![], vec!["a".into()], vec!["a".into(), "b".into()]]
        .into_iter()
        .collect();
    let from = vec!["a".to_string(), "b".to_string()];
    let p = |s: &str| s.split("::").map(String::from).collect::<Vec<_>>();
    assert_eq!(resolve(&from, &p("super::x"), 0, &modules), Some(p("a")));
    assert_eq!(
        resolve(&from, &p("super::super::x"), 1, &modules),
        Some(p("a"))
    );
    assert_eq!(
        resolve(&from, &p("crate::a::b::T"), 0, &modules),
        Some(from.clone())
    );
    assert_eq!(resolve(&p("a"), &p("b::T"), 0, &modules), Some(from));
    assert_eq!(resolve(&p("a"), &p("nalgebra::Dyn"), 0, &modules), None);
}

#[test]
fn no_two_library_modules_reach_each_other() {
    let graph = library_graph();
    // the crate root only declares modules; any module naming `crate::X`
    // where X is an item of lib.rs (VERSION) reaches it, and that is fine
    let root = Vec::<String>::new();
    let mut cycles = BTreeSet::new();
    for m in graph.keys().filter(|m| **m != root) {
        let component: BTreeSet<Vec<String>> = reachable(&graph, m)
            .into_iter()
            .filter(|o| *o != root && o != m && reachable(&graph, o).contains(m))
            .chain([m.clone()])
            .collect();
        if component.len() > 1 {
            // the edges inside the knot: the ones to cut
            let edges: Vec<String> = component
                .iter()
                .flat_map(|a| {
                    graph[a]
                        .iter()
                        .filter(|b| component.contains(*b))
                        .map(move |b| format!("{} → {}", name(a), name(b)))
                })
                .collect();
            cycles.insert(edges.join(", "));
        }
    }
    assert!(
        cycles.is_empty(),
        "modules that reach each other (edges inside each knot):\n  {}",
        cycles.into_iter().collect::<Vec<_>>().join("\n  ")
    );
    // the graph is not empty by accident: known edges exist
    let edge = |a: &str, b: &str| {
        let p = |s: &str| s.split("::").map(String::from).collect::<Vec<_>>();
        graph[&p(a)].contains(&p(b))
    };
    assert!(edge("model", "config") && edge("stochastic::galerkin", "stochastic::basis"));
}

/// Longest source file and function, in lines.
const MAX_FILE_LINES: usize = 600;
const MAX_FUNCTION_LINES: usize = 80;

#[test]
fn files_and_functions_stay_short() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut long = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let rel = f.strip_prefix(src()).unwrap().display().to_string();
        if lines.len() > MAX_FILE_LINES {
            long.push(format!("{rel}: {} lines", lines.len()));
        }
        for (start, len) in functions(&lines) {
            if len > MAX_FUNCTION_LINES {
                long.push(format!(
                    "{rel}:{}: a {len}-line function: {}",
                    start + 1,
                    lines[start].trim()
                ));
            }
        }
    }
    assert!(long.is_empty(), "too long:\n  {}", long.join("\n  "));
}

/// Whether a line opens a function: `fn`, after any visibility and
/// qualifiers (`pub(crate) const unsafe fn …`).
fn opens_function(line: &str) -> bool {
    let mut t = line.trim_start();
    if let Some(rest) = t.strip_prefix("pub") {
        t = match rest.strip_prefix('(') {
            Some(inner) => inner.split_once(')').map_or("", |(_, r)| r),
            None => rest,
        }
        .trim_start();
    }
    for qualifier in ["const ", "async ", "unsafe ", "extern \"C\" "] {
        t = t.strip_prefix(qualifier).unwrap_or(t);
    }
    t.starts_with("fn ")
}

/// (first line, length) of every function in the file, test code and
/// nested functions included.
fn functions(lines: &[&str]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        if !opens_function(line) {
            continue;
        }
        let t = line.trim_start();
        let indent = line.len() - t.len();
        if line.trim_end().ends_with(';') {
            out.push((i, 1));
            continue;
        }
        // the body ends at the first line that closes at the signature's indent
        let end = (i..lines.len())
            .find(|&k| {
                let l = lines[k];
                l.len() > indent && l[..indent].trim().is_empty() && l[indent..].starts_with('}')
            })
            .unwrap_or(i);
        out.push((i, end - i + 1));
    }
    out
}

#[test]
fn the_length_scan_sees_every_kind_of_function() {
    let body = |head: &str| {
        let mut v = vec![head.to_string()];
        v.extend((0..90).map(|k| format!("        let x{k} = {k};")));
        v.push("    }".to_string());
        v
    };
    for head in [
        "    fn f() {",
        "    pub fn f() {",
        "    pub(crate) fn f() {",
        "    pub(super) const fn f() {",
        "    unsafe fn f() {",
    ] {
        let text = body(head);
        let lines: Vec<&str> = text.iter().map(String::as_str).collect();
        assert_eq!(functions(&lines), vec![(0, 92)], "{head}");
    }
    // a function after a test module is still seen
    let mut text = vec!["#[cfg(test)]".to_string(), "mod tests {}".to_string()];
    text.extend(body("    fn late() {"));
    let lines: Vec<&str> = text.iter().map(String::as_str).collect();
    assert_eq!(functions(&lines), vec![(2, 92)]);
    assert!(!opens_function("    let fn_name = 1;"));
}

#[test]
fn nothing_cites_a_file_outside_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["src", "tests", "benches", "docs"] {
        let d = root.join(dir);
        if d.exists() {
            collect_text(&d, &mut files);
        }
    }
    files.push(root.join("README.md"));
    let outside = ["MODEL.md", "METHODS.md", "STYLE.md", "paper.txt"];
    let mut cites = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            // this file names them to look for them
            if f.ends_with("architecture.rs") && line.contains("let outside") {
                continue;
            }
            if let Some(name) = outside.iter().find(|o| line.contains(*o)) {
                cites.push(format!("{}:{}: {name}", f.display(), n + 1));
            }
        }
    }
    assert!(
        cites.is_empty(),
        "cites outside the repo:\n  {}",
        cites.join("\n  ")
    );
    assert!(
        root.join("docs/model.md").exists(),
        "docs/model.md is the contract"
    );
}

fn collect_text(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            collect_text(&p, out);
        } else if p
            .extension()
            .is_some_and(|e| e == "rs" || e == "md" || e == "toml")
        {
            out.push(p);
        }
    }
}
