//! The plumbing of every figure: [`PlotError`], the check of the output directory, the
//! plotters types the drawing code uses, and [`render`], which draws one figure on a white
//! bitmap and saves it as a PNG file (a failed save is reported in the operating system's
//! words, and leaves no half-written file).

use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::font::font_ready;

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The output directory cannot be used, or a figure's file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The directory or file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// Drawing or encoding the figure failed (this includes failing to save the PNG file).
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// The figure file being written.
        path: PathBuf,
        /// What plotters reported.
        message: String,
    },
    /// The embedded font could not be loaded.
    #[error("the embedded plot font could not be loaded (while writing {path})")]
    Font {
        /// The figure file being written.
        path: PathBuf,
    },
}

/// `dir` must be an existing directory.
pub(crate) fn check_dir(dir: &Path) -> Result<(), PlotError> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(PlotError::Io {
            path: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotADirectory, "not a directory"),
        }),
        Err(source) => Err(PlotError::Io {
            path: dir.to_path_buf(),
            source,
        }),
    }
}

pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

pub(crate) type DResult<T> = DrawResult<T, BitMapBackend<'static>>;

/// The chart type of every panel.
pub(crate) type Chart<'a> =
    ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The operating system's error named in plotters' text of a failed save ("... (os error 28)
/// ..." or "Os { code: 28, ..."): plotters' bitmap errors only show it in their debug text, and
/// their types are not reachable from here.
pub(crate) fn os_error_in(text: &str) -> Option<std::io::Error> {
    ["(os error ", "Os { code: "].iter().find_map(|tag| {
        let rest = &text[text.find(tag)? + tag.len()..];
        let end = rest.find(|c: char| !c.is_ascii_digit())?;
        let n: i32 = rest[..end].parse().ok()?;
        Some(std::io::Error::from_raw_os_error(n))
    })
}

/// Run `draw` on a fresh white bitmap of `size` and save it to `path`.
pub(crate) fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DResult<()>,
) -> Result<(), PlotError> {
    if !font_ready() {
        return Err(PlotError::Font {
            path: path.to_path_buf(),
        });
    }
    let to_err = |e: DrawingAreaErrorKind<_>| {
        let message = e.to_string();
        match os_error_in(&message) {
            // Saving the file failed (a full disk, ...): the operating system's words.
            Some(source) => PlotError::Io {
                path: path.to_path_buf(),
                source,
            },
            None => PlotError::Draw {
                path: path.to_path_buf(),
                message,
            },
        }
    };
    let r = (|| {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(to_err)?;
        draw(&root).map_err(to_err)?;
        root.present().map_err(to_err)
    })();
    if r.is_err() {
        // A half-written PNG (a full disk) is no figure: gone, and its space with it.
        let _ = std::fs::remove_file(path);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_save_is_named_in_the_operating_system_s_words() {
        for text in [
            r#"Drawing backend error: ImageError(IoError(Custom { kind: Other, error: "No space left on device (os error 28)" }))"#,
            r#"Drawing backend error: ImageError(IoError(Os { code: 28, kind: StorageFull, message: "No space left on device" }))"#,
        ] {
            let e = os_error_in(text).expect(text);
            assert_eq!(e.raw_os_error(), Some(28));
        }
        assert!(os_error_in("font not found").is_none());
    }
}
