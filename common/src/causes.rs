//! An error and the errors behind it as one line: what a user reads.

/// `e` and every error behind it, joined by ": " (what a user reads: our error says what failed,
/// its sources why).
pub fn with_causes(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(cause) = next {
        text.push_str(": ");
        text.push_str(&cause.to_string());
        next = cause.source();
    }
    text
}

/// clap's rendered error in one line: its first line names the flag and the value, the usage
/// block after it is noise. A missing argument, or a bad value's possible values, come on the
/// indented lines right after the first, so those join it.
pub fn clap_one_line(rendered: &str) -> String {
    let mut lines = rendered.lines();
    let first = lines
        .next()
        .unwrap_or("invalid arguments")
        .trim_start_matches("error: ");
    let named: Vec<&str> = lines
        .take_while(|l| l.starts_with("  "))
        .map(str::trim)
        .collect();
    if named.is_empty() {
        first.to_string()
    } else {
        format!("{first} {}", named.join(", "))
    }
}
