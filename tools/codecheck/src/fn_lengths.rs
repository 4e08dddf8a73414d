//! Production functions' lengths: every free function, method and trait method with a body
//! outside `#[cfg(test)]`, in lines from its `fn` to its closing brace (its doc comment and
//! attributes not counted).

use crate::tree::{is_test_only, CrateTree};
use std::path::PathBuf;

/// One function and its length.
#[derive(Debug, Clone, PartialEq)]
pub struct Function {
    /// `module::Type::name` (`name` alone in the crate root).
    pub name: String,
    /// The file it is written in.
    pub file: PathBuf,
    /// The line of its `fn`, from 1.
    pub line: usize,
    /// Lines from its `fn` to its closing brace.
    pub lines: usize,
}

/// Every production function of `tree`.
pub fn functions(tree: &CrateTree) -> Vec<Function> {
    let mut out = Vec::new();
    for (path, module) in &tree.modules {
        let mut at = |owner: Option<String>, sig: &syn::Signature, block: &syn::Block| {
            let mut name = path.clone();
            name.extend(owner);
            name.push(sig.ident.to_string());
            let first = sig.fn_token.span.start().line;
            let last = block.brace_token.span.close().end().line;
            out.push(Function {
                name: name.join("::"),
                file: module.file.clone(),
                line: first,
                lines: last + 1 - first,
            });
        };
        for item in &module.items {
            match item {
                syn::Item::Fn(f) => at(None, &f.sig, &f.block),
                syn::Item::Impl(imp) => {
                    let owner = type_name(&imp.self_ty);
                    for f in impl_fns(imp) {
                        at(owner.clone(), &f.sig, &f.block);
                    }
                }
                syn::Item::Trait(t) => {
                    for (sig, block) in t.items.iter().filter_map(trait_fn_with_body) {
                        at(Some(t.ident.to_string()), sig, block);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

fn impl_fns(imp: &syn::ItemImpl) -> impl Iterator<Item = &syn::ImplItemFn> {
    imp.items.iter().filter_map(|item| match item {
        syn::ImplItem::Fn(f) if !is_test_only(&f.attrs) => Some(f),
        _ => None,
    })
}

fn trait_fn_with_body(item: &syn::TraitItem) -> Option<(&syn::Signature, &syn::Block)> {
    match item {
        syn::TraitItem::Fn(f) if !is_test_only(&f.attrs) => Some((&f.sig, f.default.as_ref()?)),
        _ => None,
    }
}

/// The last segment of an impl's type (`Recording` of `Recording<'a, S>`).
fn type_name(ty: &syn::Type) -> Option<String> {
    match ty {
        syn::Type::Path(p) => p.path.segments.last().map(|s| s.ident.to_string()),
        _ => None,
    }
}
