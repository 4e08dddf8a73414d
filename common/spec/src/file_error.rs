//! Why a scenario file was refused: unreadable, or wrong at a place it names (`FILE:LINE:COLUMN`).

/// Why a scenario file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioFileError {
    /// The file could not be read.
    #[error("--scenario {path}: {detail}")]
    Unreadable {
        /// The file.
        path: String,
        /// The OS error.
        detail: String,
    },
    /// A key, a type or a value is wrong at this place in the file.
    #[error("{path}:{line}:{column}: {message}")]
    At {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
}
