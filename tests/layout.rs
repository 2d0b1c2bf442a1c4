//! The source layout the docs describe: the pipeline (`src/*.rs`, `src/scene`, `src/cpu`)
//! never imports the evaluation tools (`src/eval`), and no two modules import each other,
//! directly or through others. Modules are read from the source text: every `crate::…`
//! path and every name in a `use crate::{…}` list, comments removed.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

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

/// `src/eval/stability/leak.rs` → `eval::stability`, `src/cpu/rsm.rs` → `cpu`,
/// `src/lib.rs` → `lib`; `None` for the binaries.
fn module_of(rel: &Path) -> Option<String> {
    let mut parts: Vec<String> = rel.with_extension("").iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if parts[0] == "bin" {
        return None;
    }
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib")) && parts.len() > 1 {
        parts.pop();
    }
    Some(match parts[0].as_str() {
        "eval" if parts.len() > 1 => format!("eval::{}", parts[1]),
        _ => parts[0].clone(),
    })
}

fn strip_comments(text: &str) -> String {
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// Module names referenced by `text` (first path segment after `crate::`, two for `eval`).
fn references(text: &str) -> BTreeSet<String> {
    let mut refs = BTreeSet::new();
    let ident = |s: &str| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let mut add = |path: &str| {
        let first = ident(path);
        if first == "eval" {
            if let Some(rest) = path.strip_prefix("eval::") {
                refs.insert(format!("eval::{}", ident(rest)));
            }
        } else if !first.is_empty() {
            refs.insert(first);
        }
    };
    for (i, _) in text.match_indices("crate::") {
        let rest = &text[i + 7..];
        if let Some(list) = rest.strip_prefix('{') {
            for item in list[..list.find('}').unwrap_or(0)].split(',') {
                add(item.trim());
            }
        } else {
            add(rest);
        }
    }
    refs
}

fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let Some(m) = module_of(f.strip_prefix(&src).unwrap()) else { continue };
        let refs = references(&strip_comments(&std::fs::read_to_string(f).unwrap()));
        graph.entry(m.clone()).or_default().extend(refs.into_iter().filter(|r| *r != m));
    }
    let modules: BTreeSet<String> = graph.keys().cloned().collect();
    for deps in graph.values_mut() {
        // Re-exports at the crate root (`crate::Config`) are not module edges.
        deps.retain(|d| modules.contains(d) && d != "lib");
    }
    graph
}

#[test]
fn the_graph_reads_the_known_edges() {
    // The parser must see real edges, or the tests below could not fail.
    let g = module_graph();
    assert!(g["frame"].contains("rsm"), "frame → rsm not seen: {:?}", g["frame"]);
    assert!(g["eval::render"].contains("eval::reference"), "{:?}", g["eval::render"]);
    assert!(g.contains_key("eval::stability") && g.contains_key("cpu"), "{:?}", g.keys());
}

#[test]
fn the_pipeline_does_not_import_the_evaluation_tools() {
    for (m, deps) in module_graph() {
        if !m.starts_with("eval") {
            let bad: Vec<_> = deps.iter().filter(|d| d.starts_with("eval")).collect();
            assert!(bad.is_empty(), "pipeline module {m} imports {bad:?}");
        }
    }
}

#[test]
fn no_import_cycles_between_modules() {
    let g = module_graph();
    // Depth-first search with colours; a grey node reached again closes a cycle.
    fn visit<'a>(
        m: &'a str,
        g: &'a BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<&'a str, u8>,
        stack: &mut Vec<&'a str>,
    ) {
        state.insert(m, 1);
        stack.push(m);
        for d in &g[m] {
            match state.get(d.as_str()) {
                Some(1) => {
                    let from = stack.iter().position(|s| s == d).unwrap();
                    panic!("import cycle: {} → {d}", stack[from..].join(" → "));
                }
                Some(_) => {}
                None => visit(d, g, state, stack),
            }
        }
        stack.pop();
        state.insert(m, 2);
    }
    let mut state = BTreeMap::new();
    for m in g.keys() {
        if !state.contains_key(m.as_str()) {
            visit(m, &g, &mut state, &mut Vec::new());
        }
    }
}
