//! How a user's value is quoted in a one-line error message: whole when short, cut when long.

/// Characters of a user's value quoted in an error message: enough to recognise it, never so
/// many that a runaway value (a million-entry `--x0`) floods the terminal with one "line".
pub const EXCERPT_CHARS: usize = 40;

/// `text` as quoted in an error message: whole when short, else its first [`EXCERPT_CHARS`]
/// characters and its length.
pub fn excerpt(text: &str) -> String {
    match text.char_indices().nth(EXCERPT_CHARS) {
        Some((cut, _)) => format!("{}... ({} bytes)", &text[..cut], text.len()),
        None => text.to_string(),
    }
}
