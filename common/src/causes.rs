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
