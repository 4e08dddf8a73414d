//! Where the binaries `etic` launches are: next to the running `etic`, else on `PATH`.

use super::error::LaunchError;
use etic_spec::role::Role;
use std::path::{Path, PathBuf};

/// The bridge's binary, built on its own (bridge/Cargo.toml).
pub const BRIDGE_BINARY: &str = "etic-bridge";

/// Whether `path` is a file someone may execute.
pub fn is_executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// Where the role binaries live: next to the running `etic`, else on `PATH`.
pub fn role_binary(role: Role) -> Result<PathBuf, LaunchError> {
    find_binary(role.as_str())
}

/// Finds the binary `name` that `etic` runs: next to the running `etic` first (a build directory
/// or an install holds all of them), then in the directories of `PATH` (`cargo install` puts each
/// crate's binaries in `~/.cargo/bin`); empty `PATH` entries, the working directory, are skipped.
pub fn find_binary(name: &'static str) -> Result<PathBuf, LaunchError> {
    let next_to = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(Path::to_path_buf));
    let path_var = std::env::var_os("PATH").unwrap_or_default();
    let found = next_to
        .iter()
        .cloned()
        .chain(std::env::split_paths(&path_var).filter(|d| !d.as_os_str().is_empty()))
        .map(|dir| dir.join(name))
        .find(|p| is_executable(p.as_path()));
    found.ok_or_else(|| LaunchError::MissingBinary {
        role: name,
        next_to: next_to.map_or_else(|| "?".into(), |d| d.display().to_string()),
        path_var: path_var.to_string_lossy().into_owned(),
    })
}
