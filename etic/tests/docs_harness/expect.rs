//! Whether a command's output is what its page shows: trycmd's matching (`...` alone on a line
//! for any lines, `[..]` in a line for any characters, `[CWD]` for the sandbox), by trycmd's own
//! engine, snapbox, whose diff on a mismatch shows the lines the wildcards took as the page has
//! them, so that only the real differences stand out.

use std::path::Path;

/// Text as compared: trailing spaces cut from each line, trailing blank lines dropped.
pub fn normalise(text: &str) -> String {
    let lines: Vec<&str> = text.lines().map(str::trim_end).collect();
    lines.join("\n").trim_end_matches('\n').to_string()
}

/// `Ok` when `actual` matches `expected` (both as [`normalise`] leaves them) in sandbox `cwd`;
/// else a line diff of the expected against the actual output.
pub fn matches(expected: &str, actual: &str, cwd: &Path) -> Result<(), String> {
    let mut redactions = snapbox::Redactions::new();
    redactions
        .insert("[CWD]", cwd.to_path_buf())
        .expect("[CWD] is a valid placeholder");
    snapbox::Assert::new()
        .redact_with(redactions)
        .normalize_paths(false)
        .palette(snapbox::report::Palette::plain())
        .try_eq(
            Some(&"actual output"),
            snapbox::Data::text(format!("{}\n", normalise(actual))),
            snapbox::Data::text(format!("{}\n", normalise(expected))),
        )
        .map_err(|e| e.to_string())
}
