//! The shape of the sources inside each crate: no two modules import each other (directly or
//! round a longer circle), and no source file is longer than a reader can hold in mind.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use bodyschema_tests::workspace_root;

/// Each crate's source folder.
const CRATE_SOURCES: &[&str] = &[
    "model/src",
    "renderer/src",
    "calib/src",
    "experiments/src",
    "service/src",
    "proto/src",
    "tests/src",
    "meshes/generator/src",
];

/// Every folder whose `.rs` files are checked for their length (the crates' and their tests').
const LENGTH_CHECKED: &[&str] =
    &["model", "renderer", "calib", "experiments", "service", "proto", "tests", "meshes/generator"];

/// The longest source file allowed, in lines.
const MAX_LINES: usize = 700;

/// A module's path inside its crate: `["server", "state"]` for `src/server/state.rs`.
type ModulePath = Vec<String>;

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for entry in entries {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                if !path.ends_with("target") {
                    stack.push(path);
                }
            } else if path.extension().is_some_and(|e| e == "rs") {
                found.push(path);
            }
        }
    }
    found.sort();
    found
}

fn module_of(src: &Path, file: &Path) -> ModulePath {
    let relative = file.strip_prefix(src).expect("under src").with_extension("");
    let mut path: ModulePath = relative.iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if matches!(path.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        path.pop();
    }
    path
}

/// The code of `text` without comments and without `#[cfg(test)]` items: test modules may
/// import whatever they test.
fn code_outside_tests(text: &str) -> String {
    let uncommented: String = text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n");
    let mut out = String::new();
    let mut rest = uncommented.as_str();
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = &rest[at..];
        let (brace, semicolon) = (after.find('{'), after.find(';'));
        let end = match (brace, semicolon) {
            (Some(b), Some(s)) if s < b => s + 1,
            (None, Some(s)) => s + 1,
            (Some(b), _) => {
                let mut depth = 0usize;
                let mut end = after.len();
                for (k, c) in after[b..].char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = b + k + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                end
            }
            (None, None) => after.len(),
        };
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// The paths a `use` tree names: `a::{b, c::{d, e}}` → `a::b`, `a::c::d`, `a::c::e`.
fn expand_use_tree(tree: &str) -> Vec<String> {
    let tree = tree.trim();
    let Some(open) = tree.find('{') else {
        return vec![tree.split(" as ").next().unwrap_or("").trim().to_owned()];
    };
    let prefix = &tree[..open];
    let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
    let mut parts = Vec::new();
    let (mut depth, mut current) = (0i32, String::new());
    for c in inner.chars() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            _ => {}
        }
        if c == ',' && depth == 0 {
            parts.push(std::mem::take(&mut current));
        } else {
            current.push(c);
        }
    }
    parts.push(current);
    parts
        .iter()
        .filter(|p| !p.trim().is_empty())
        .flat_map(|p| expand_use_tree(p))
        .map(|p| format!("{prefix}{p}"))
        .collect()
}

/// The module-relative paths a file's code names: its `use` trees and every `crate::…`,
/// `super::…` or `self::…` path written inline.
fn named_paths(code: &str) -> Vec<String> {
    let mut paths = Vec::new();
    for statement in code.split(';') {
        if let Some(at) = statement.find("use ") {
            let before = &statement[..at];
            let is_use = before.trim().is_empty()
                || before.trim_end().ends_with("pub")
                || before.trim_end().ends_with(')')
                || before.trim_end().ends_with('}')
                || before.trim_end().ends_with(']');
            if is_use {
                paths.extend(expand_use_tree(&statement[at + 4..]));
            }
        }
    }
    let bytes = code.as_bytes();
    for start in ["crate::", "super::", "self::"] {
        let mut from = 0;
        while let Some(at) = code[from..].find(start) {
            let at = from + at;
            from = at + start.len();
            if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_' || bytes[at - 1] == b':') {
                continue;
            }
            let end = code[at..]
                .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == ':'))
                .map_or(code.len(), |e| at + e);
            paths.push(code[at..end].trim_end_matches(':').to_owned());
        }
    }
    paths
}

/// The module a path resolves to from module `from` (the longest prefix that is a file of
/// the crate), and the name after it.
fn resolve(path: &str, from: &ModulePath, modules: &BTreeSet<ModulePath>) -> Option<(ModulePath, String)> {
    let segments: Vec<&str> = path.split("::").map(str::trim).filter(|s| !s.is_empty()).collect();
    let (mut base, mut k) = match segments.first() {
        Some(&"crate") => (Vec::new(), 1),
        Some(&"super" | &"self") => (from.clone(), 0),
        _ => return None,
    };
    while k < segments.len() && matches!(segments[k], "super" | "self") {
        if segments[k] == "super" {
            base.pop();
        }
        k += 1;
    }
    while k < segments.len() {
        let mut deeper = base.clone();
        deeper.push(segments[k].to_owned());
        if !modules.contains(&deeper) {
            break;
        }
        base = deeper;
        k += 1;
    }
    Some((base, segments.get(k).map_or(String::new(), |s| s.to_string())))
}

/// A crate's module graph: an edge from each module to every module whose items it names,
/// re-exports followed to where the item is defined (a parent's `pub use child::X` is the
/// parent's own declaration, not an import).
fn module_graph(src: &Path) -> BTreeMap<ModulePath, BTreeSet<ModulePath>> {
    let files: BTreeMap<ModulePath, String> = rust_files(src)
        .into_iter()
        .map(|f| (module_of(src, &f), code_outside_tests(&std::fs::read_to_string(&f).expect("source"))))
        .collect();
    let modules: BTreeSet<ModulePath> = files.keys().cloned().collect();
    // Each module's re-exports of its children's items: name → child.
    let mut reexports: BTreeMap<ModulePath, BTreeMap<String, ModulePath>> = BTreeMap::new();
    for (module, code) in &files {
        for statement in code.split(';') {
            let Some(at) = statement.find("pub use ").or_else(|| statement.find("pub(crate) use ")) else {
                continue;
            };
            let tree = &statement[at..].splitn(2, "use ").nth(1).unwrap_or("");
            for path in expand_use_tree(tree) {
                let path = path.trim_start_matches("self::");
                let mut segments = path.split("::");
                let Some(child) = segments.next() else { continue };
                let mut child_path = module.clone();
                child_path.push(child.trim().to_owned());
                if modules.contains(&child_path) {
                    let name = path.rsplit("::").next().unwrap_or("").trim().to_owned();
                    reexports.entry(module.clone()).or_default().insert(name, child_path);
                }
            }
        }
    }
    let mut graph: BTreeMap<ModulePath, BTreeSet<ModulePath>> = BTreeMap::new();
    for (module, code) in &files {
        let edges = graph.entry(module.clone()).or_default();
        for path in named_paths(code) {
            let Some((target, name)) = resolve(&path, module, &modules) else { continue };
            let target = reexports.get(&target).and_then(|r| r.get(&name)).cloned().unwrap_or(target);
            if &target != module {
                edges.insert(target);
            }
        }
        // A parent's re-exports of its children are declarations.
        for child in reexports.get(module).into_iter().flat_map(|r| r.values()) {
            edges.remove(child);
        }
    }
    graph
}

/// The circles of a graph: its strongly connected components of more than one module.
fn circles(graph: &BTreeMap<ModulePath, BTreeSet<ModulePath>>) -> Vec<Vec<ModulePath>> {
    // Modules reach each other both ways exactly when they are in one component; the graphs
    // are small, so reachability by search is plenty.
    let reach = |from: &ModulePath| -> BTreeSet<ModulePath> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.clone()];
        while let Some(m) = stack.pop() {
            for next in graph.get(&m).into_iter().flatten() {
                if seen.insert(next.clone()) {
                    stack.push(next.clone());
                }
            }
        }
        seen
    };
    let reachable: BTreeMap<&ModulePath, BTreeSet<ModulePath>> = graph.keys().map(|m| (m, reach(m))).collect();
    let mut placed = BTreeSet::new();
    let mut found = Vec::new();
    for module in graph.keys() {
        if placed.contains(module) || !reachable[module].contains(module) {
            continue;
        }
        let circle: Vec<ModulePath> = graph
            .keys()
            .filter(|other| reachable[module].contains(*other) && reachable[*other].contains(module))
            .cloned()
            .collect();
        placed.extend(circle.iter().cloned());
        found.push(circle);
    }
    found
}

#[test]
fn no_module_imports_one_that_imports_it_back() {
    let root = workspace_root();
    let mut report = Vec::new();
    for folder in CRATE_SOURCES {
        let src = root.join(folder);
        if !src.is_dir() {
            continue;
        }
        let graph = module_graph(&src);
        for circle in circles(&graph) {
            let names: Vec<String> = circle.iter().map(|m| m.join("::")).collect();
            report.push(format!("{folder}: {}", names.join(" ⇄ ")));
        }
    }
    assert!(
        report.is_empty(),
        "import circles (modules that import each other, directly or round):\n{}",
        report.join("\n")
    );
}

#[test]
fn the_circle_check_finds_a_circle_through_a_parent_but_not_a_reexport() {
    let dir = tempfile::tempdir().expect("temp dir");
    let write = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("folder");
        std::fs::write(path, text).expect("write");
    };
    write("lib.rs", "mod a;\nmod b;\nmod c;\npub use a::A;\n");
    write("a.rs", "use crate::b::B;\npub struct A;\n");
    write("b.rs", "pub struct B;\nfn f() -> super::c::C { todo!() }\n");
    write("c.rs", "use crate::{A, d::D};\npub struct C;\n#[cfg(test)]\nmod tests { use crate::c::C; }\n");
    let graph = module_graph(dir.path());
    let found = circles(&graph);
    let names: Vec<Vec<String>> = found.iter().map(|c| c.iter().map(|m| m.join("::")).collect()).collect();
    assert_eq!(names, vec![vec!["a".to_owned(), "b".to_owned(), "c".to_owned()]], "{graph:?}");
    write("c.rs", "pub struct C;\n");
    assert!(circles(&module_graph(dir.path())).is_empty());
}

#[test]
fn no_source_file_is_longer_than_700_lines() {
    let root = workspace_root();
    let mut long = Vec::new();
    for folder in LENGTH_CHECKED {
        for file in rust_files(&root.join(folder)) {
            let lines = std::fs::read_to_string(&file).expect("source").lines().count();
            if lines > MAX_LINES {
                long.push(format!("{}: {lines} lines", file.strip_prefix(&root).unwrap_or(&file).display()));
            }
        }
    }
    assert!(
        long.is_empty(),
        "split these into files of one idea each (at most {MAX_LINES} lines):\n{}",
        long.join("\n")
    );
}

/// The names a workspace's sources define: modules (files and folders), items and enum
/// variants, and the messages, enums, services and calls of the `.proto` files.
fn defined_names(root: &Path) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    let mut files = Vec::new();
    for folder in CRATE_SOURCES {
        files.extend(rust_files(&root.join(folder)));
    }
    for file in &files {
        for part in file.strip_prefix(root).unwrap_or(file).iter() {
            names.insert(part.to_string_lossy().trim_end_matches(".rs").to_owned());
        }
        let text = std::fs::read_to_string(file).expect("source");
        for line in text.lines() {
            let words: Vec<&str> =
                line.split(|c: char| !(c.is_alphanumeric() || c == '_')).filter(|w| !w.is_empty()).collect();
            for pair in words.windows(2) {
                if ["fn", "struct", "enum", "trait", "type", "const", "static", "mod", "impl"].contains(&pair[0]) {
                    names.insert(pair[1].to_owned());
                }
            }
            // Enum variants and struct fields: `Name,`, `Name {`, `Name(` or `name:` leading a line.
            let trimmed = line.trim_start().trim_start_matches("pub ").trim_start_matches("pub(crate) ");
            let first: String = trimmed.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if !first.is_empty() && trimmed[first.len()..].starts_with([',', ' ', '(', ':', '{']) {
                names.insert(first);
            }
        }
    }
    let mut stack = vec![root.join("proto")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "proto") {
                let text = std::fs::read_to_string(&path).expect("proto");
                for pair in text.split_whitespace().collect::<Vec<_>>().windows(2) {
                    if ["message", "enum", "service", "rpc"].contains(&pair[0]) {
                        names.insert(pair[1].split('(').next().unwrap_or("").to_owned());
                    }
                }
            }
        }
    }
    names
}

/// The code names a Markdown page cites in backticks: paths (`a::b::C`) and single
/// CamelCase identifiers (types), each split into its segments.
fn cited_code_names(text: &str) -> Vec<(String, Vec<String>)> {
    let mut cited = Vec::new();
    for (k, quoted) in text.split('`').enumerate() {
        if k % 2 == 0 {
            continue;
        }
        let is_path = quoted.contains("::");
        let is_type = quoted.chars().next().is_some_and(|c| c.is_ascii_uppercase())
            && quoted.chars().any(|c| c.is_ascii_lowercase())
            && quoted.chars().all(|c| c.is_ascii_alphanumeric());
        let plain = quoted.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':');
        if !(plain && (is_path || is_type)) {
            continue;
        }
        let segments: Vec<String> = quoted.split("::").filter(|s| !s.is_empty()).map(str::to_owned).collect();
        cited.push((quoted.to_owned(), segments));
    }
    cited
}

#[test]
fn every_code_name_architecture_md_cites_exists() {
    let root = workspace_root();
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let names = defined_names(&root);
    // The crates as the page names them.
    let crates =
        ["model", "renderer", "calib", "experiments", "service", "proto", "bodyschema_calib", "bodyschema_model"];
    let mut missing = Vec::new();
    let cited = cited_code_names(&text);
    assert!(cited.len() > 30, "the page cites code: {}", cited.len());
    for (quoted, segments) in cited {
        for segment in &segments {
            if !crates.contains(&segment.as_str()) && !names.contains(segment) {
                missing.push(format!("`{quoted}`: no `{segment}` in the sources"));
                break;
            }
        }
    }
    assert!(missing.is_empty(), "ARCHITECTURE.md cites names the code no longer has:\n{}", missing.join("\n"));
}
