//! Import cycles between a crate's top-level modules: `a::x` naming `b::y` is an edge `a -> b`,
//! and a cycle means modules that cannot be read, or moved to another crate, one without the
//! other. A name is followed through the `use` items that re-export it to the module that defines
//! it, so an import through a re-export (`pub use` in `lib.rs`) is an edge to where it leads.

use crate::refs::{self, ModuleRefs};
use crate::tree::{CrateTree, ModPath};
use std::collections::{BTreeMap, BTreeSet};

/// How many re-exports a name is followed through before it counts as its last module's.
const MAX_REEXPORT_HOPS: usize = 16;

/// Top-level module -> the top-level modules its code names (the crate root declares the
/// modules and may name any: it is not a node).
pub fn top_level_graph(tree: &CrateTree) -> BTreeMap<String, BTreeSet<String>> {
    let refs = refs::of_crate(tree);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (path, module_refs) in &refs {
        let Some(from) = path.first() else {
            continue;
        };
        for named in &module_refs.named {
            let owner = owning_module(tree, &refs, named.clone(), 0);
            if let Some(to) = owner.first().filter(|to| *to != from) {
                graph.entry(from.clone()).or_default().insert(to.clone());
            }
        }
    }
    graph
}

/// The module that defines what `path` names: the longest module `path` lies in, followed on
/// through that module's imports when the name after it is one of them.
fn owning_module(
    tree: &CrateTree,
    refs: &BTreeMap<ModPath, ModuleRefs>,
    path: Vec<String>,
    hops: usize,
) -> ModPath {
    let module_len = (0..=path.len())
        .rev()
        .find(|&n| tree.modules.contains_key(&path[..n]))
        .unwrap_or(0);
    let module = path[..module_len].to_vec();
    let (Some(name), Some(module_refs)) = (path.get(module_len), refs.get(&module)) else {
        return module;
    };
    if hops >= MAX_REEXPORT_HOPS || module_refs.own.contains(name) {
        return module;
    }
    let rest = &path[module_len + 1..];
    if let Some(target) = module_refs.bindings.get(name) {
        return owning_module(tree, refs, [target.as_slice(), rest].concat(), hops + 1);
    }
    for glob in &module_refs.globs {
        let Some(glob_refs) = refs.get(glob) else {
            continue;
        };
        if glob_refs.own.contains(name) || glob_refs.bindings.contains_key(name) {
            let through = [glob.as_slice(), &path[module_len..]].concat();
            return owning_module(tree, refs, through, hops + 1);
        }
    }
    module
}

/// Every cycle that visits no module twice, each once, starting at its smallest module; the
/// shortest first.
pub fn elementary_cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    let mut cycles = Vec::new();
    for start in graph.keys() {
        let mut path = vec![start.clone()];
        walk(graph, start, start, &mut path, &mut cycles);
    }
    cycles.sort_by(|a, b| a.len().cmp(&b.len()).then_with(|| a.cmp(b)));
    cycles
}

fn walk(
    graph: &BTreeMap<String, BTreeSet<String>>,
    start: &str,
    node: &str,
    path: &mut Vec<String>,
    cycles: &mut Vec<Vec<String>>,
) {
    for next in graph.get(node).into_iter().flatten() {
        if next == start {
            cycles.push(path.clone());
        } else if next.as_str() > start && !path.contains(next) {
            path.push(next.clone());
            walk(graph, start, next, path, cycles);
            path.pop();
        }
    }
}
