//! What a module names of its own crate: the paths of its `use` trees, its code and its macro
//! calls that lead into the crate (`crate::`, `super::`, `self::`, a child module or a name it
//! imported), made absolute; and the names its `use` items bind, through which another module's
//! path may lead on to a third (a re-export).

use crate::tree::{is_test_only, CrateTree, ModPath, Module};
use proc_macro2::{TokenStream, TokenTree};
use std::collections::{BTreeMap, BTreeSet};
use syn::visit::Visit;

/// One module's names of its crate.
#[derive(Debug, Default)]
pub struct ModuleRefs {
    /// Absolute paths it names, each from the crate root.
    pub named: Vec<Vec<String>>,
    /// The names its `use` items bind, each to the absolute path it stands for.
    pub bindings: BTreeMap<String, Vec<String>>,
    /// The modules its glob `use` items import every name of, absolute.
    pub globs: Vec<Vec<String>>,
    /// The names of the items it defines.
    pub own: BTreeSet<String>,
}

/// The names of its crate that every module of `tree` names.
pub fn of_crate(tree: &CrateTree) -> BTreeMap<ModPath, ModuleRefs> {
    tree.modules
        .iter()
        .map(|(path, module)| (path.clone(), of_module(tree, path, module)))
        .collect()
}

fn of_module(tree: &CrateTree, path: &ModPath, module: &Module) -> ModuleRefs {
    let mut refs = ModuleRefs::default();
    let scope = Scope { tree, path };
    for item in &module.items {
        if let Some(name) = defined_name(item) {
            refs.own.insert(name);
        }
        let syn::Item::Use(used) = item else {
            continue;
        };
        for import in flatten(&used.tree) {
            let Some(target) = scope.absolute(&import.path, None) else {
                continue;
            };
            match import.binds {
                Some(name) => {
                    refs.bindings.insert(name, target);
                }
                None => refs.globs.push(target),
            }
        }
    }
    let mut collector = Collector {
        scope,
        bindings: &refs.bindings,
        named: Vec::new(),
    };
    for item in &module.items {
        collector.visit_item(item);
    }
    refs.named = collector.named;
    refs
}

/// Where relative paths of one module lead.
#[derive(Clone, Copy)]
struct Scope<'a> {
    tree: &'a CrateTree,
    path: &'a ModPath,
}

impl Scope<'_> {
    /// `segments` from the crate root, or `None` when they lead out of the crate (or nowhere):
    /// through `crate`, `super` and `self`, a child module, or one of `bindings`.
    fn absolute(
        &self,
        segments: &[String],
        bindings: Option<&BTreeMap<String, Vec<String>>>,
    ) -> Option<Vec<String>> {
        let (first, rest) = segments.split_first()?;
        let mut base = match first.as_str() {
            "crate" => Vec::new(),
            "self" => self.path.clone(),
            "super" => {
                let mut base = self.path.clone();
                base.pop()?;
                let supers = rest.iter().take_while(|s| *s == "super").count();
                for _ in 0..supers {
                    base.pop()?;
                }
                base.extend(rest[supers..].iter().cloned());
                return Some(base);
            }
            _ => {
                let mut child = self.path.clone();
                child.push(first.clone());
                if self.tree.modules.contains_key(&child) {
                    child
                } else {
                    bindings?.get(first)?.clone()
                }
            }
        };
        base.extend(rest.iter().cloned());
        Some(base)
    }
}

/// One path a `use` tree imports: what it names, and the name it binds (`None` for a glob).
struct Import {
    path: Vec<String>,
    binds: Option<String>,
}

fn flatten(tree: &syn::UseTree) -> Vec<Import> {
    let mut out = Vec::new();
    flatten_into(tree, &mut Vec::new(), &mut out);
    out
}

fn flatten_into(tree: &syn::UseTree, prefix: &mut Vec<String>, out: &mut Vec<Import>) {
    match tree {
        syn::UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            flatten_into(&p.tree, prefix, out);
            prefix.pop();
        }
        syn::UseTree::Name(n) if n.ident == "self" => out.push(Import {
            path: prefix.clone(),
            binds: prefix.last().cloned(),
        }),
        syn::UseTree::Name(n) => out.push(Import {
            path: [prefix.as_slice(), &[n.ident.to_string()]].concat(),
            binds: Some(n.ident.to_string()),
        }),
        syn::UseTree::Rename(r) => out.push(Import {
            path: [prefix.as_slice(), &[r.ident.to_string()]].concat(),
            binds: Some(r.rename.to_string()),
        }),
        syn::UseTree::Glob(_) => out.push(Import {
            path: prefix.clone(),
            binds: None,
        }),
        syn::UseTree::Group(g) => {
            for tree in &g.items {
                flatten_into(tree, prefix, out);
            }
        }
    }
}

/// The name an item defines in its module's namespace, if any.
fn defined_name(item: &syn::Item) -> Option<String> {
    use syn::Item::*;
    let ident = match item {
        Const(i) => &i.ident,
        Enum(i) => &i.ident,
        Fn(i) => &i.sig.ident,
        Static(i) => &i.ident,
        Struct(i) => &i.ident,
        Trait(i) => &i.ident,
        TraitAlias(i) => &i.ident,
        Type(i) => &i.ident,
        Union(i) => &i.ident,
        Macro(i) => i.ident.as_ref()?,
        _ => return None,
    };
    Some(ident.to_string())
}

/// Collects the crate paths of a module's code: `use` items anywhere (in function bodies too),
/// paths of two segments or more, and the same inside macro calls' tokens.
struct Collector<'a> {
    scope: Scope<'a>,
    bindings: &'a BTreeMap<String, Vec<String>>,
    named: Vec<Vec<String>>,
}

impl Collector<'_> {
    fn note(&mut self, segments: &[String]) {
        if let Some(path) = self.scope.absolute(segments, Some(self.bindings)) {
            self.named.push(path);
        }
    }

    fn note_tokens(&mut self, tokens: TokenStream) {
        let mut run: Vec<String> = Vec::new();
        let mut colons = 0;
        for token in tokens {
            match token {
                TokenTree::Ident(ident) if run.is_empty() || colons == 2 => {
                    run.push(ident.to_string());
                    colons = 0;
                }
                TokenTree::Punct(p) if p.as_char() == ':' && !run.is_empty() && colons < 2 => {
                    colons += 1;
                }
                other => {
                    self.end_run(&mut run);
                    colons = 0;
                    match other {
                        TokenTree::Group(group) => self.note_tokens(group.stream()),
                        TokenTree::Ident(ident) => run.push(ident.to_string()),
                        _ => {}
                    }
                }
            }
        }
        self.end_run(&mut run);
    }

    fn end_run(&mut self, run: &mut Vec<String>) {
        if run.len() >= 2 {
            self.note(run);
        }
        run.clear();
    }
}

impl<'ast> Visit<'ast> for Collector<'_> {
    fn visit_path(&mut self, path: &'ast syn::Path) {
        if path.leading_colon.is_none() && path.segments.len() >= 2 {
            let segments: Vec<String> = path.segments.iter().map(|s| s.ident.to_string()).collect();
            self.note(&segments);
        }
        syn::visit::visit_path(self, path);
    }

    fn visit_item_use(&mut self, used: &'ast syn::ItemUse) {
        for import in flatten(&used.tree) {
            self.note(&import.path);
        }
    }

    fn visit_macro(&mut self, mac: &'ast syn::Macro) {
        self.visit_path(&mac.path);
        self.note_tokens(mac.tokens.clone());
    }

    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        if !is_test_only(&f.attrs) {
            syn::visit::visit_impl_item_fn(self, f);
        }
    }

    fn visit_item_mod(&mut self, _: &'ast syn::ItemMod) {
        // A module inside a function body: rare, and its paths are its own.
    }
}
