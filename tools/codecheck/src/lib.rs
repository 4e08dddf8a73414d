//! The codebase's own checks on Rust as syn parses it: import cycles between a crate's top-level
//! modules ([`cycles`]) and production functions' lengths ([`fn_lengths`]), over the module tree
//! a crate root's `mod` declarations reach ([`tree`]); and the dependency pins a workspace of its
//! own copies from the main one ([`pins`]).

pub mod cycles;
pub mod fn_lengths;
pub mod pins;
pub mod refs;
pub mod tree;

pub use pins::PinsError;
use std::path::PathBuf;
pub use tree::LoadError;

/// Prints each crate's module cycles, every one as `a -> b -> a`; whether there were none.
pub fn report_cycles(srcs: &[PathBuf]) -> Result<bool, LoadError> {
    let mut found = 0;
    for src in srcs {
        let crate_tree = tree::load(src)?;
        let cycles = cycles::elementary_cycles(&cycles::top_level_graph(&crate_tree));
        found += cycles.len();
        let plural = if cycles.len() == 1 { "" } else { "s" };
        println!("{}: {} module cycle{plural}", src.display(), cycles.len());
        for cycle in &cycles {
            println!("   {} -> {}", cycle.join(" -> "), cycle[0]);
        }
    }
    Ok(found == 0)
}

/// Prints every production function longer than `max` lines, longest first, then the longest
/// of all; whether none was over.
pub fn report_fn_lengths(srcs: &[PathBuf], max: usize) -> Result<bool, LoadError> {
    let mut all = Vec::new();
    for src in srcs {
        all.extend(fn_lengths::functions(&tree::load(src)?));
    }
    all.sort_by(|a, b| b.lines.cmp(&a.lines).then_with(|| a.name.cmp(&b.name)));
    let over: Vec<_> = all.iter().filter(|f| f.lines > max).collect();
    for f in &over {
        println!(
            "{}:{}: {} is {} lines",
            f.file.display(),
            f.line,
            f.name,
            f.lines
        );
    }
    match all.first() {
        Some(f) => println!(
            "{} functions over {max} lines of {}; the longest {} ({} lines, {}:{})",
            over.len(),
            all.len(),
            f.name,
            f.lines,
            f.file.display(),
            f.line
        ),
        None => println!("no functions"),
    }
    Ok(over.is_empty())
}

/// Prints every disagreement between the pins `other`'s manifest copies from `main`'s workspace;
/// whether there was none.
pub fn report_pins(main: &std::path::Path, other: &std::path::Path) -> Result<bool, PinsError> {
    let (lines, compared) = pins::disagreements(main, other)?;
    for line in &lines {
        println!("{line}");
    }
    println!(
        "{}: {compared} pins shared with {}, {} disagreeing",
        other.display(),
        main.display(),
        lines.len()
    );
    Ok(lines.is_empty())
}
