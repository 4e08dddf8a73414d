//! Writing an output file (a report, a CSV, a figure, a histogram) so that a reader never sees half
//! of it and no other local user can redirect it: the bytes go to a temporary file of random name
//! created with `O_EXCL` beside the destination, which is then renamed over it.
//!
//! A predictable temporary name (`.NAME.PID.tmp`) opened with `File::create` follows a symlink
//! another user planted there, in a shared directory such as `/tmp`, and overwrites its target
//! with this process's rights; `O_EXCL` refuses to open anything that already exists, symlinks
//! included, and a rename replaces a symlink at the destination instead of following it.

use std::io::Write;
use std::path::Path;

/// Writes `contents` to `path` through a fresh temporary file in the same directory, then renames
/// it into place. The file gets the usual mode of a new file (0666 less the umask). On any error
/// the temporary file is removed; only a kill between its creation and the rename leaves it
/// (named `.NAME.XXXXXX.tmp`).
pub fn write_atomically(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    let mut tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".tmp")
        .permissions(std::fs::Permissions::from_mode(0o666))
        .tempfile_in(dir)?;
    tmp.write_all(contents)?;
    tmp.as_file().sync_all()?;
    // A failed rename hands the temporary file back inside the error; dropping it removes it.
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(name: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("etic-output-{name}-"))
            .tempdir()
            .unwrap()
    }

    fn names_in(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    /// This process's umask, read without changing it (`umask(2)` can only set it).
    fn umask() -> u32 {
        let status = std::fs::read_to_string("/proc/self/status").unwrap();
        let line = status.lines().find(|l| l.starts_with("Umask:")).unwrap();
        u32::from_str_radix(line["Umask:".len()..].trim(), 8).unwrap()
    }

    #[test]
    fn the_file_is_written_whole_and_replaces_the_old_one() {
        let dir = scratch("whole");
        let path = dir.path().join("r.json");
        std::fs::write(&path, "old").unwrap();
        write_atomically(&path, b"new contents").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new contents");
        assert_eq!(names_in(dir.path()), vec!["r.json"]);
        // An ordinary output file, readable as any other the user makes.
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o666 & !umask());
    }

    #[test]
    fn a_symlink_at_the_destination_is_replaced_not_followed() {
        let dir = scratch("symlink");
        let target = dir.path().join("precious");
        std::fs::write(&target, "precious").unwrap();
        let path = dir.path().join("r.json");
        std::os::unix::fs::symlink(&target, &path).unwrap();
        write_atomically(&path, b"report").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "precious");
        assert!(std::fs::symlink_metadata(&path).unwrap().is_file());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "report");
    }

    #[test]
    fn a_destination_that_cannot_be_replaced_leaves_no_temporary_file() {
        let dir = scratch("fail");
        // A rename of a file over a non-empty directory fails after the temporary file exists.
        let path = dir.path().join("r.json");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("inside"), "x").unwrap();
        assert!(write_atomically(&path, b"report").is_err());
        assert_eq!(names_in(dir.path()), vec!["r.json"]);
        assert_eq!(names_in(&path), vec!["inside"]);
    }

    #[test]
    fn a_missing_directory_is_an_error_not_a_panic() {
        let dir = scratch("missing");
        let path = dir.path().join("no/such/dir/r.json");
        assert!(write_atomically(&path, b"report").is_err());
    }
}
