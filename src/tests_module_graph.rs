//! The top-level modules of `src/` import one another without a circle, so that each stage can be
//! read, tested and changed from the modules below it up.
//!
//! The graph is read from the source text: every `crate::X` path (including `use crate::{X, Y}`)
//! in the production files of a module. Test code is left out as well as a text scan can: files
//! whose name starts with `tests`, `testutil.rs`, `testkit.rs`, and items behind `#[cfg(test)]`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// module -> module it imports -> one file that does so.
type Graph = BTreeMap<String, BTreeMap<String, PathBuf>>;

#[test]
fn top_level_modules_import_each_other_without_a_circle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let graph = module_graph(&src);
    assert!(
        graph.contains_key("lsq") && graph.contains_key("center"),
        "{graph:?}"
    );
    if let Err(report) = check_acyclic(&graph) {
        panic!("{report}");
    }
}

#[test]
fn circles_are_found_in_a_small_tree() {
    let dir = tempfile::tempdir().expect("tempdir");
    let src = dir.path();
    let write = |rel: &str, text: &str| {
        let p = src.join(rel);
        std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
        std::fs::write(p, text).expect("write");
    };
    write("lib.rs", "pub mod a;\n");
    write("a/mod.rs", "use crate::b::Thing;\n");
    write("a/tests.rs", "use crate::c::Other;\n");
    write(
        "b/mod.rs",
        "// crate::a in a comment is no import\n#[cfg(test)]\nmod tests {\n    use crate::a;\n}\n",
    );
    write("c.rs", "pub fn f() { crate::psf::g() }\n");
    write("psf.rs", "");
    let graph = module_graph(src);
    assert!(check_acyclic(&graph).is_ok(), "{graph:?}");

    write("b/mod.rs", "use crate::{c, psf::Epsf};\n");
    write("c.rs", "use crate::a::X;\n");
    let report = check_acyclic(&module_graph(src)).expect_err("a -> b -> c -> a");
    assert!(report.contains("a -> b -> c -> a"), "{report}");

    // A two-module circle is a circle too.
    write("c.rs", "");
    write("crossmatch/mod.rs", "use crate::plate::Error;\n");
    write("plate/mod.rs", "use crate::crossmatch::run;\n");
    let report = check_acyclic(&module_graph(src)).expect_err("crossmatch <-> plate");
    assert!(
        report.contains("crossmatch") && report.contains("plate"),
        "{report}"
    );
}

/// The import graph of the top-level modules under `src`.
fn module_graph(src: &Path) -> Graph {
    let mut modules: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for entry in std::fs::read_dir(src).expect("read src") {
        let path = entry.expect("entry").path();
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_string();
        if path.is_dir() {
            modules.insert(name, production_files(&path));
        } else if path.extension().is_some_and(|e| e == "rs")
            && !["lib", "main"].contains(&name.as_str())
            && !is_test_file(&path)
        {
            modules.insert(name, vec![path]);
        }
    }
    let names: BTreeSet<String> = modules.keys().cloned().collect();
    let mut graph = Graph::new();
    for (module, files) in &modules {
        let edges = graph.entry(module.clone()).or_default();
        for file in files {
            let text = std::fs::read_to_string(file).expect("read source");
            for target in crate_references(&without_test_code(&text)) {
                if target != *module && names.contains(&target) {
                    edges.entry(target).or_insert_with(|| file.clone());
                }
            }
        }
    }
    graph
}

fn is_test_file(path: &Path) -> bool {
    let name = path
        .file_name()
        .and_then(|s| s.to_str())
        .unwrap_or_default();
    name.starts_with("tests") || name == "testutil.rs" || name == "testkit.rs"
}

fn production_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).expect("read module dir") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            out.extend(production_files(&path));
        } else if path.extension().is_some_and(|e| e == "rs") && !is_test_file(&path) {
            out.push(path);
        }
    }
    out.sort();
    out
}

/// The source without `//` comments and without the braced item that follows `#[cfg(test)]`.
fn without_test_code(text: &str) -> String {
    let code: String = text
        .lines()
        .map(|l| l.find("//").map_or(l, |k| &l[..k]))
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = String::with_capacity(code.len());
    let mut rest = code.as_str();
    while let Some(k) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..k]);
        let after = &rest[k..];
        // `#[cfg(test)] mod x;` has no body: skip to the `;`; otherwise to the matching `}`.
        let (semi, open) = (after.find(';'), after.find('{'));
        let end = match (semi, open) {
            (Some(s), Some(o)) if s < o => s + 1,
            (Some(s), None) => s + 1,
            (_, Some(o)) => matching_brace(after, o),
            (None, None) => after.len(),
        };
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// Index just past the `}` that closes the `{` at `open`.
fn matching_brace(s: &str, open: usize) -> usize {
    let mut depth = 0usize;
    for (k, c) in s[open..].char_indices() {
        match c {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return open + k + 1;
                }
            }
            _ => {}
        }
    }
    s.len()
}

/// The first path segment after every `crate::`, and every item of a `crate::{...}` group.
fn crate_references(code: &str) -> BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = BTreeSet::new();
    let bytes = code.as_bytes();
    let mut from = 0;
    while let Some(k) = code[from..].find("crate::") {
        let at = from + k;
        from = at + "crate::".len();
        // `$crate::` and `other_crate::` are not this crate's paths.
        if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || matches!(bytes[at - 1], b'_' | b'$'))
        {
            continue;
        }
        let rest = code[from..].trim_start();
        if let Some(group) = rest.strip_prefix('{') {
            let end = matching_brace(rest, 0).saturating_sub(2);
            let mut depth = 0usize;
            let mut start = 0;
            for (i, c) in group[..end].char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.insert(ident(group[start..i].trim_start()));
                        start = i + 1;
                    }
                    _ => {}
                }
            }
            out.insert(ident(group[start..end].trim_start()));
        } else {
            out.insert(ident(rest));
        }
    }
    out.remove("");
    out
}

/// Ok when every strongly connected component is a single module;
/// otherwise a report naming one circle of each offending component and the files behind it.
fn check_acyclic(graph: &Graph) -> Result<(), String> {
    let mut report = String::new();
    for component in strongly_connected(graph) {
        if component.len() < 2 {
            continue;
        }
        let circle = circle_in(graph, &component);
        report.push_str(&format!("import circle: {}\n", circle.join(" -> ")));
        for w in circle.windows(2) {
            report.push_str(&format!(
                "  {} -> {}: {}\n",
                w[0],
                w[1],
                graph[&w[0]][&w[1]].display()
            ));
        }
    }
    if report.is_empty() {
        Ok(())
    } else {
        Err(report)
    }
}

/// Tarjan's algorithm; components as sets of module names.
fn strongly_connected(graph: &Graph) -> Vec<BTreeSet<String>> {
    struct State<'a> {
        graph: &'a Graph,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on_stack: BTreeSet<&'a str>,
        out: Vec<BTreeSet<String>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on_stack.insert(v);
        let graph = s.graph;
        for w in graph[v].keys().map(String::as_str) {
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if s.on_stack.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut component = BTreeSet::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack.remove(w);
                component.insert(w.to_string());
                if w == v {
                    break;
                }
            }
            s.out.push(component);
        }
    }
    let mut s = State {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

/// A shortest circle through the first module of a strongly connected component, by
/// breadth-first search inside the component, written start -> ... -> start.
fn circle_in(graph: &Graph, component: &BTreeSet<String>) -> Vec<String> {
    let start = component.iter().next().expect("non-empty component");
    let mut parent: BTreeMap<&str, &str> = BTreeMap::new();
    let mut queue = std::collections::VecDeque::from([start.as_str()]);
    while let Some(v) = queue.pop_front() {
        for w in graph[v].keys().filter(|w| component.contains(*w)) {
            if w == start {
                let mut path = vec![start.clone()];
                let mut at = v;
                while at != start {
                    path.push(at.to_string());
                    at = parent[at];
                }
                path.push(start.clone());
                path.reverse();
                return path;
            }
            if !parent.contains_key(w.as_str()) {
                parent.insert(w, v);
                queue.push_back(w);
            }
        }
    }
    vec![start.clone()]
}
