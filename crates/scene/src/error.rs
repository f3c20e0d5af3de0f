//! Errors of the scene crate: invalid settings, cameras and poses, and problems with a recorded
//! frame folder.

use std::path::PathBuf;

/// What can go wrong when building a scene, a camera, or loading recorded frames.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// A scene, camera or pose value is out of range.
    #[error("invalid {field} = {value}: {reason}")]
    Invalid {
        /// The offending field (`camera.width`, `settings.loop_radius`, `pose.yaw`, ...).
        field: String,
        /// Its value, as text.
        value: String,
        /// What is wrong and what would fix it.
        reason: String,
    },
    /// A file or directory could not be read or written.
    #[error("cannot {op} {path}: {source}")]
    Io {
        /// What was attempted.
        op: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A line of a `poses.csv` does not parse.
    #[error("{path}, line {line}: {message}")]
    MalformedPose {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number (the header is line 1).
        line: usize,
        /// What is wrong (names the column).
        message: String,
    },
    /// `intrinsics.json` is missing a field, does not parse, or holds invalid values.
    #[error("{path}: {message}")]
    Intrinsics {
        /// The JSON file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A frame listed in `poses.csv` has no image file.
    #[error("frame {frame} is listed in poses.csv but {path} does not exist")]
    MissingFrame {
        /// The frame number of the pose row.
        frame: u64,
        /// The image file that was expected.
        path: PathBuf,
    },
    /// An image file is not the size `intrinsics.json` declares.
    #[error(
        "{path} is {found_width}x{found_height}, but intrinsics.json declares {width}x{height}"
    )]
    WrongImageSize {
        /// The image file.
        path: PathBuf,
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// Actual width.
        found_width: u32,
        /// Actual height.
        found_height: u32,
    },
    /// An image file is not a readable PNG.
    #[error("{path}: not a readable PNG image: {message}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// A recorded frame folder has no frames.
    #[error("{path} lists no frames (poses.csv has only a header)")]
    EmptyRecording {
        /// The `poses.csv` file.
        path: PathBuf,
    },
}

impl SceneError {
    /// Shorthand for [`SceneError::Invalid`].
    pub fn invalid(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        SceneError::Invalid {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// An I/O error on `path` while doing `op`.
    pub(crate) fn io(
        op: &'static str,
        path: &std::path::Path,
    ) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.to_path_buf();
        move |source| SceneError::Io { op, path, source }
    }
}
