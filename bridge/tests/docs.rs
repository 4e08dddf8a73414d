//! The pages of the guide marked `<!-- doc-test: page bridge -->`, every command run as shown by
//! the workspace's doc-test harness (etic/tests/docs_harness, included here by path: one copy;
//! etic/tests/docs.rs documents the format), with etic-bridge on PATH beside the main
//! workspace's binaries built in the same target directory.
//!
//! Run alone: `./test.sh --bridge --test docs`, or `cargo test --manifest-path bridge/Cargo.toml
//! --target-dir target --features tls --test docs` after `cargo build --workspace`.

#[path = "../../etic/tests/docs_harness/mod.rs"]
mod docs_harness;

use docs_harness::{guide_pages, read_page, run_pages, Env, Page};
use std::path::{Path, PathBuf};

#[test]
fn every_command_of_the_bridge_pages_runs_as_shown() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("bridge/ is in the repository");
    let dir = Path::new(env!("CARGO_BIN_EXE_etic-bridge"))
        .parent()
        .expect("a binary is in a directory");
    let binaries: Vec<PathBuf> = [
        "etic",
        "plant",
        "trigger",
        "actuator",
        "etic-bench",
        "etic-bridge",
    ]
    .iter()
    .map(|name| dir.join(name))
    .collect();
    let env = Env::new(
        &binaries,
        &root.join("examples"),
        "build the main workspace into the same target directory first (`cargo build \
         --workspace` at the root), or run ./test.sh",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let pages: Vec<Page> = guide_pages(root)
        .iter()
        .map(|(name, path)| read_page(name, path))
        .filter(|page| page.bridge)
        .collect();
    if pages.is_empty() {
        eprintln!("doc test: no page is marked `<!-- doc-test: page bridge -->`");
    }
    run_pages(pages, &env).assert_passed();
}
