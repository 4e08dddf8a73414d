//! A crate's module tree as the compiler finds it: the modules a crate root's `mod` declarations
//! reach, file by file and inline, each with its production items (`#[cfg(test)]` items left
//! out: tests may reach anywhere).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A module's path from the crate root: empty for the root, `["a", "b"]` for `a::b`.
pub type ModPath = Vec<String>;

/// One module and what it holds outside tests.
pub struct Module {
    /// The file it is written in (its parent's file for an inline module).
    pub file: PathBuf,
    /// Its items, without its child modules (each a [`Module`] of its own) and test-only items.
    pub items: Vec<syn::Item>,
}

/// Every module of a crate.
pub struct CrateTree {
    /// Modules by path; the root is `[]`.
    pub modules: BTreeMap<ModPath, Module>,
}

/// Why a crate's module tree could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The directory given does not exist or is no directory.
    #[error("{0}: not a directory (expected a crate's src directory)")]
    NotADirectory(PathBuf),
    /// The directory holds no crate root.
    #[error("{0}: holds neither lib.rs nor main.rs (expected a crate's src directory)")]
    NoRoot(PathBuf),
    /// A module's file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What reading it said.
        source: std::io::Error,
    },
    /// A module's file is not Rust syn can parse.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Where, from 1.
        line: usize,
        /// Where, from 1.
        column: usize,
        /// What syn said.
        message: String,
    },
    /// A `mod name;` whose file is in neither place the compiler looks.
    #[error("{file}: module `{name}` has no file (looked for {looked})")]
    MissingModuleFile {
        /// The file declaring it.
        file: PathBuf,
        /// The module's name.
        name: String,
        /// The paths looked at.
        looked: String,
    },
}

/// Reads the crate whose sources are in `src`, from `lib.rs` (else `main.rs`).
pub fn load(src: &Path) -> Result<CrateTree, LoadError> {
    if !src.is_dir() {
        return Err(LoadError::NotADirectory(src.to_path_buf()));
    }
    let root = ["lib.rs", "main.rs"]
        .iter()
        .map(|name| src.join(name))
        .find(|path| path.is_file())
        .ok_or_else(|| LoadError::NoRoot(src.to_path_buf()))?;
    let mut tree = CrateTree {
        modules: BTreeMap::new(),
    };
    let items = parse_file(&root)?;
    add_module(&mut tree, Vec::new(), &root, src.to_path_buf(), items)?;
    Ok(tree)
}

/// Adds the module at `path`, written in `file` with `items`, whose child module files are
/// looked for in `child_dir`; then its children.
fn add_module(
    tree: &mut CrateTree,
    path: ModPath,
    file: &Path,
    child_dir: PathBuf,
    items: Vec<syn::Item>,
) -> Result<(), LoadError> {
    let mut kept = Vec::new();
    for item in items {
        if is_test_only(item_attrs(&item)) {
            continue;
        }
        let syn::Item::Mod(module) = item else {
            kept.push(item);
            continue;
        };
        let name = module.ident.to_string();
        let mut child = path.clone();
        child.push(name.clone());
        match module.content {
            Some((_, inner)) => add_module(tree, child, file, child_dir.join(&name), inner)?,
            None => {
                let child_file = module_file(file, &child_dir, &name, &module.attrs)?;
                let grandchild_dir = children_dir_of(&child_file);
                let inner = parse_file(&child_file)?;
                add_module(tree, child, &child_file, grandchild_dir, inner)?;
            }
        }
    }
    let module = Module {
        file: file.to_path_buf(),
        items: kept,
    };
    tree.modules.insert(path, module);
    Ok(())
}

/// The file of `mod name;` declared in `file`: its `#[path]`, else `name.rs` or `name/mod.rs`
/// in `child_dir`.
fn module_file(
    file: &Path,
    child_dir: &Path,
    name: &str,
    attrs: &[syn::Attribute],
) -> Result<PathBuf, LoadError> {
    if let Some(path) = path_attribute(attrs) {
        let dir = file.parent().unwrap_or(Path::new("."));
        return Ok(dir.join(path));
    }
    let candidates = [
        child_dir.join(format!("{name}.rs")),
        child_dir.join(name).join("mod.rs"),
    ];
    match candidates.iter().find(|c| c.is_file()) {
        Some(found) => Ok(found.clone()),
        None => Err(LoadError::MissingModuleFile {
            file: file.to_path_buf(),
            name: name.to_string(),
            looked: format!(
                "{} and {}",
                candidates[0].display(),
                candidates[1].display()
            ),
        }),
    }
}

/// Where the child modules of the module in `file` live: beside a `mod.rs`, `lib.rs` or
/// `main.rs`; in the directory named after any other file.
fn children_dir_of(file: &Path) -> PathBuf {
    let dir = file.parent().unwrap_or(Path::new(".")).to_path_buf();
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    match stem {
        "mod" | "lib" | "main" => dir,
        _ => dir.join(stem),
    }
}

/// The value of a `#[path = "..."]` attribute.
fn path_attribute(attrs: &[syn::Attribute]) -> Option<String> {
    attrs.iter().find_map(|attr| match &attr.meta {
        syn::Meta::NameValue(nv) if nv.path.is_ident("path") => match &nv.value {
            syn::Expr::Lit(syn::ExprLit {
                lit: syn::Lit::Str(s),
                ..
            }) => Some(s.value()),
            _ => None,
        },
        _ => None,
    })
}

fn parse_file(path: &Path) -> Result<Vec<syn::Item>, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let parsed = syn::parse_file(&text).map_err(|e| {
        let at = e.span().start();
        LoadError::Parse {
            path: path.to_path_buf(),
            line: at.line,
            column: at.column + 1,
            message: e.to_string(),
        }
    })?;
    Ok(parsed.items)
}

/// Whether the attributes make an item exist only in tests: `#[cfg(test)]`, or `#[cfg(all(...))]`
/// with `test` among its terms.
pub fn is_test_only(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|attr| {
        let syn::Meta::List(list) = &attr.meta else {
            return false;
        };
        if !list.path.is_ident("cfg") {
            return false;
        }
        let cfg: String = list.tokens.to_string().split_whitespace().collect();
        cfg == "test"
            || cfg
                .strip_prefix("all(")
                .and_then(|rest| rest.strip_suffix(')'))
                .is_some_and(|terms| terms.split(',').any(|t| t == "test"))
    })
}

/// An item's outer attributes (none for items syn keeps verbatim).
pub fn item_attrs(item: &syn::Item) -> &[syn::Attribute] {
    use syn::Item::*;
    match item {
        Const(i) => &i.attrs,
        Enum(i) => &i.attrs,
        ExternCrate(i) => &i.attrs,
        Fn(i) => &i.attrs,
        ForeignMod(i) => &i.attrs,
        Impl(i) => &i.attrs,
        Macro(i) => &i.attrs,
        Mod(i) => &i.attrs,
        Static(i) => &i.attrs,
        Struct(i) => &i.attrs,
        Trait(i) => &i.attrs,
        TraitAlias(i) => &i.attrs,
        Type(i) => &i.attrs,
        Union(i) => &i.attrs,
        Use(i) => &i.attrs,
        _ => &[],
    }
}
