//! The source layout the docs describe: the library depends on the design's crates only
//! (the lab and the CLI are their own crates, `crates/lpv-eval` and `crates/lpv-cli`, so
//! the library cannot import them), every stage is a kernel, a host module and a CPU twin,
//! and no two modules of the library or of the lab import each other, directly or through
//! others. Modules are read from the source text: every `crate::…` path and every name in
//! a `use crate::{…}` list, comments removed.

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

/// `stability/leak.rs` → `stability`, `cpu/rsm.rs` → `cpu`, `lib.rs` → `lib` (paths
/// relative to a crate's `src/`).
fn module_of(rel: &Path) -> String {
    let mut parts: Vec<String> = rel.with_extension("").iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib")) && parts.len() > 1 {
        parts.pop();
    }
    parts[0].clone()
}

fn strip_comments(text: &str) -> String {
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// Module names referenced by `text` (the first path segment after `crate::`).
fn references(text: &str) -> BTreeSet<String> {
    let mut refs = BTreeSet::new();
    let ident = |s: &str| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let mut add = |path: &str| {
        let first = ident(path);
        if !first.is_empty() {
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

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The module graph of the crate whose sources are `src` (relative to the workspace root).
fn module_graph(src: &str) -> BTreeMap<String, BTreeSet<String>> {
    let src = root().join(src);
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let m = module_of(f.strip_prefix(&src).unwrap());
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
    let g = module_graph("src");
    assert!(g["frame"].contains("rsm"), "frame → rsm not seen: {:?}", g["frame"]);
    assert!(g.contains_key("cpu") && g.contains_key("gather"), "{:?}", g.keys());
    let e = module_graph("crates/lpv-eval/src");
    assert!(e["render"].contains("reference"), "{:?}", e["render"]);
    assert!(e.contains_key("stability"), "{:?}", e.keys());
}

/// The names of the `[dependencies]` table of the manifest `path`.
fn dependencies(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = Vec::new();
    let mut inside = false;
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            inside = line == "[dependencies]";
        } else if inside && !line.is_empty() && !line.starts_with('#') {
            out.push(line.split(['=', ' ']).next().unwrap().to_string());
        }
    }
    out
}

#[test]
fn the_library_depends_on_the_designs_crates_only() {
    // ocl, glam, tobj, exr, rayon (the design) and the small essentials: no CLI, chart,
    // progress-bar or PNG crate (those are crates/lpv-cli's and crates/lpv-eval's).
    let allowed = ["ocl", "glam", "tobj", "exr", "rayon", "serde", "serde_json", "thiserror"];
    let deps = dependencies(&root().join("Cargo.toml"));
    assert!(deps.contains(&"ocl".to_string()) && deps.contains(&"rayon".to_string()), "parsed {deps:?}");
    let extra: Vec<_> = deps.iter().filter(|d| !allowed.contains(&d.as_str())).collect();
    assert!(extra.is_empty(), "the library depends on {extra:?}");
}

#[test]
fn every_stage_is_a_kernel_a_host_module_and_a_twin() {
    for stage in ["rsm", "inject", "gather", "propagate", "bounce"] {
        for path in [format!("kernels/{stage}.cl"), format!("src/{stage}.rs"), format!("src/cpu/{stage}.rs")] {
            assert!(root().join(&path).is_file(), "stage {stage}: {path} missing");
        }
    }
}

#[test]
fn no_import_cycles_between_modules() {
    for src in ["src", "crates/lpv-eval/src", "crates/lpv-cli/src"] {
        no_cycles(&module_graph(src));
    }
}

fn no_cycles(g: &BTreeMap<String, BTreeSet<String>>) {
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
            visit(m, g, &mut state, &mut Vec::new());
        }
    }
}
