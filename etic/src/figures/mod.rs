//! Every figure etic draws (on one [`frame`]), and the writer that puts them on disk as SVG or
//! PNG. The commands and the benchmarks use this module; it knows nothing of either.

pub mod campaign_plot;
pub mod components_plot;
pub mod faults_plot;
pub mod frame;
pub mod plot;
pub mod png;
pub mod replay_plot;
pub mod run_plot;
pub mod sweep_plot;

use png::{PngError, PngRenderer};
use std::path::{Path, PathBuf};

/// The formats every figure is written in by `--plot-dir`.
pub const FIGURE_EXTENSIONS: &[&str] = &["svg", "png"];

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// Writing the file (or making its directory) failed.
    #[error("writing {path}: {source}")]
    Write {
        /// The file or directory.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The figure could not be rasterised to PNG.
    #[error("writing {path}: {source}")]
    Png {
        /// The file.
        path: String,
        /// Why.
        source: PngError,
    },
}

/// Writes `contents` to `path` through the exclusive temporary file and rename of
/// [`etic_spec::output_file`]: a reader never sees half a figure.
fn write_atomically(path: &Path, contents: &[u8]) -> Result<(), FigureError> {
    etic_spec::output_file::write_atomically(path, contents).map_err(|source| FigureError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Writes figures in the format their file names ask for. The fonts for PNGs are loaded once, at
/// the first PNG, and a machine without any gets one warning, not one per file.
#[derive(Default)]
pub struct FigureWriter {
    renderer: Option<PngRenderer>,
    written: Vec<PathBuf>,
}

impl FigureWriter {
    /// A writer that has loaded nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes `svg` to `path` atomically: as it is for `.svg`, rasterised for `.png`.
    pub fn write(&mut self, path: &Path, svg: &str) -> Result<(), FigureError> {
        if path.extension().and_then(|e| e.to_str()) == Some("png") {
            let renderer = self.renderer.get_or_insert_with(|| {
                let r = PngRenderer::with_system_fonts();
                if !r.has_fonts() {
                    etic_common::eprintln_whole!(
                        "etic: warning: no system font was found, so the PNG figures have no text"
                    );
                }
                r
            });
            let png = renderer.render(svg).map_err(|source| FigureError::Png {
                path: path.display().to_string(),
                source,
            })?;
            write_atomically(path, &png)?;
        } else {
            write_atomically(path, svg.as_bytes())?;
        }
        self.written.push(path.to_path_buf());
        Ok(())
    }

    /// Writes `NAME.svg` and `NAME.png` into `dir`, made first if missing.
    pub fn write_both(&mut self, dir: &Path, name: &str, svg: &str) -> Result<(), FigureError> {
        std::fs::create_dir_all(dir).map_err(|source| FigureError::Write {
            path: dir.display().to_string(),
            source,
        })?;
        for extension in FIGURE_EXTENSIONS {
            self.write(&dir.join(format!("{name}.{extension}")), svg)?;
        }
        Ok(())
    }

    /// The human line listing the files written (none if nothing was).
    pub fn summary_line(&self) -> Option<String> {
        let names: Vec<String> = self
            .written
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        match names.len() {
            0 => None,
            1 => Some(format!("  figure: {}", names[0])),
            _ => Some(format!("  figures: {}", names.join(", "))),
        }
    }
}
