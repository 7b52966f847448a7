//! The house rules of `docs/architecture.md`, checked on the source tree:
//! the top-level modules form a layering (no import loop between them),
//! nothing but the demo wiring, benches and fuzzing imports the simulators,
//! and no file's non-test part grows past ~1000 lines without a reason
//! written at its top.
//!
//! The parse is deliberately simple: it reads `crate::NAME` paths and `use`
//! trees in the non-test part of every file (text from a `#[cfg(test)]`
//! item to its closing brace is dropped; comments and strings are blanked
//! first), which is how this code base writes its imports.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Top-level modules that may import the simulators: the demo wiring,
/// benches and the fuzz harness (tests may too; they are not in `src/`).
const MAY_IMPORT_SIM: [&str; 6] = [
    "demo",
    "bench",
    "bench_soak",
    "bench_validity",
    "fuzz",
    "sim",
];

/// Lines a file's non-test part may have before it needs a written reason.
const MAX_LINES: usize = 1000;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Comments, string and char literals replaced by spaces (newlines kept).
fn blank_comments_and_strings(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                out.push(b' ');
                i += 1;
            }
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                    depth += 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                    depth -= 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(if b[i] == b'\n' { b'\n' } else { b' ' });
                    i += 1;
                }
            }
        } else if c == b'r' && (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#')) {
            // Raw string r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == b'"' && (0..hashes).all(|k| b.get(j + 1 + k) == Some(&b'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            for &x in &b[i..j.min(b.len())] {
                out.push(if x == b'\n' { b'\n' } else { b' ' });
            }
            i = j;
        } else if c == b'"' {
            out.push(b' ');
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    out.push(b' ');
                    i += 1;
                }
                if i < b.len() {
                    out.push(if b[i] == b'\n' { b'\n' } else { b' ' });
                    i += 1;
                }
            }
            out.push(b' ');
            i += 1;
        } else if c == b'\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
            let end = if b.get(i + 1) == Some(&b'\\') {
                b[i + 2..]
                    .iter()
                    .position(|&x| x == b'\'')
                    .map(|k| i + 2 + k)
            } else if b.get(i + 2) == Some(&b'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) => {
                    out.extend(std::iter::repeat_n(b' ', e + 1 - i));
                    i = e + 1;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    String::from_utf8(out).unwrap()
}

/// The text without `#[cfg(test)]` items (attribute to the item's closing
/// brace or semicolon).
fn without_test_items(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let mut rest = src;
    while let Some(k) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..k]);
        let after = &rest[k..];
        let b = after.as_bytes();
        let mut depth = 0usize;
        let mut end = after.len();
        for (j, &c) in b.iter().enumerate() {
            match c {
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = j + 1;
                        break;
                    }
                }
                b';' if depth == 0 => {
                    end = j + 1;
                    break;
                }
                _ => {}
            }
        }
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// Files that are test modules of `file` (`#[cfg(test)] mod NAME;`).
fn test_module_files(file: &Path, code: &str) -> Vec<PathBuf> {
    let dir = if file
        .file_name()
        .is_some_and(|n| n == "mod.rs" || n == "lib.rs")
    {
        file.parent().unwrap().to_path_buf()
    } else {
        file.with_extension("")
    };
    let mut out = Vec::new();
    for (k, _) in code.match_indices("#[cfg(test)]") {
        let rest = code[k + "#[cfg(test)]".len()..].trim_start();
        if let Some(decl) = rest.strip_prefix("mod ") {
            let name: String = decl
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if decl[name.len()..].trim_start().starts_with(';') {
                out.push(dir.join(format!("{name}.rs")));
                out.push(dir.join(&name).join("mod.rs"));
            }
        }
    }
    out
}

/// The top-level module a file belongs to (`src/run/db.rs` → `run`).
fn top_module(src_dir: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src_dir).unwrap();
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

/// `crate::NAME` references, including those inside `use crate::{a, b::c}`.
fn crate_refs(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut rest = code;
    while let Some(k) = rest.find("crate::") {
        let before_ok = k == 0
            || !rest[..k]
                .chars()
                .next_back()
                .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '$');
        let after = &rest[k + "crate::".len()..];
        if before_ok {
            if let Some(group) = after.strip_prefix('{') {
                // use crate::{a::x, b, c::{..}}: the first segment of each item.
                let mut depth = 0;
                let mut item_start = true;
                for (j, ch) in group.char_indices() {
                    match ch {
                        '{' => depth += 1,
                        '}' if depth == 0 => break,
                        '}' => depth -= 1,
                        ',' if depth == 0 => item_start = true,
                        c if item_start && (c.is_ascii_alphanumeric() || c == '_') => {
                            out.insert(ident(&group[j..]));
                            item_start = false;
                        }
                        _ => {}
                    }
                }
            } else {
                let name = ident(after);
                if !name.is_empty() {
                    out.insert(name);
                }
            }
        }
        rest = after;
    }
    out
}

struct Tree {
    /// module → modules it imports (non-test code).
    edges: BTreeMap<String, BTreeSet<String>>,
    /// (file, non-test lines, has a size reason at its top)
    sizes: Vec<(PathBuf, usize, bool)>,
}

fn read_tree() -> Tree {
    let src_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src_dir, &mut files);
    files.sort();
    let tops: BTreeSet<String> = files
        .iter()
        .map(|f| top_module(&src_dir, f))
        .filter(|m| m != "lib" && m != "main")
        .collect();
    let blanked: Vec<String> = files
        .iter()
        .map(|f| blank_comments_and_strings(&std::fs::read_to_string(f).unwrap()))
        .collect();
    let test_files: BTreeSet<PathBuf> = files
        .iter()
        .zip(&blanked)
        .flat_map(|(f, code)| test_module_files(f, code))
        .collect();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut sizes = Vec::new();
    for (f, blank) in files.iter().zip(&blanked) {
        if test_files.contains(f) {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let code = without_test_items(blank);
        let top = top_module(&src_dir, f);
        for r in crate_refs(&code) {
            if r != top && tops.contains(&r) {
                edges.entry(top.clone()).or_default().insert(r);
            }
        }
        let lines = code.lines().count();
        let reason = text
            .lines()
            .take(30)
            .any(|l| l.trim_start().starts_with("//! Size:"));
        sizes.push((
            f.strip_prefix(&src_dir).unwrap().to_path_buf(),
            lines,
            reason,
        ));
    }
    Tree { edges, sizes }
}

/// One cycle among the top-level modules, if any.
fn find_cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in edges.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == m).unwrap();
                    let mut c = stack[at..].to_vec();
                    c.push(m.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(m, edges, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in edges.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0 {
            let mut stack = Vec::new();
            if let Some(c) = visit(n, edges, &mut state, &mut stack) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn the_parse_sees_imports_and_drops_tests() {
    let src = "use crate::{a::X, b, c::{d, e}};\nfn f() { crate::g::h(); }\n\
               // crate::comment\nlet s = \"crate::string\";\n\
               #[cfg(test)]\nmod tests { use crate::t; }\nfn k() { crate::z::y() }\n";
    let code = without_test_items(&blank_comments_and_strings(src));
    let refs: Vec<String> = crate_refs(&code).into_iter().collect();
    assert_eq!(refs, ["a", "b", "c", "g", "z"]);
    let mut e = BTreeMap::new();
    e.insert("x".to_string(), BTreeSet::from(["y".to_string()]));
    e.insert("y".to_string(), BTreeSet::from(["x".to_string()]));
    assert!(find_cycle(&e).is_some());
    e.remove("y");
    assert!(find_cycle(&e).is_none());
}

#[test]
fn no_import_loop_between_top_level_modules() {
    let t = read_tree();
    for (m, to) in &t.edges {
        println!(
            "{m} -> {}",
            to.iter().cloned().collect::<Vec<_>>().join(", ")
        );
    }
    if let Some(c) = find_cycle(&t.edges) {
        panic!("import loop between top-level modules: {}", c.join(" -> "));
    }
}

#[test]
fn only_the_demo_wiring_benches_and_fuzzing_import_the_simulators() {
    let t = read_tree();
    let bad: Vec<&String> = t
        .edges
        .iter()
        .filter(|(m, to)| to.contains("sim") && !MAY_IMPORT_SIM.contains(&m.as_str()))
        .map(|(m, _)| m)
        .collect();
    assert!(
        bad.is_empty(),
        "these modules import `sim` outside tests: {bad:?}"
    );
}

#[test]
fn no_file_grows_past_a_thousand_lines_without_a_reason() {
    let t = read_tree();
    let big: Vec<String> = t
        .sizes
        .iter()
        .filter(|(_, n, reason)| *n > MAX_LINES && !reason)
        .map(|(p, n, _)| format!("{} ({n} non-test lines)", p.display()))
        .collect();
    assert!(
        big.is_empty(),
        "split these or give a `//! Size:` reason at the top: {big:?}"
    );
}
