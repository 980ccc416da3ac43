use std::path::PathBuf;

/// Errors of the core crate: bad camera descriptions, image output and
/// resource limits. Each names the file, field or parameter at fault.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// A camera file is not valid JSON or a field has the wrong type.
    #[error("camera file {path}: {message}")]
    CameraParse {
        /// The camera file.
        path: PathBuf,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A camera parameter is missing or out of range.
    #[error("camera: {field}: {message}")]
    CameraInvalid {
        /// The camera field at fault (as in the camera file).
        field: &'static str,
        /// What is wrong and what is accepted.
        message: String,
    },
    /// A camera path file is unreadable, malformed or inconsistent.
    #[error("camera path {path}: {message}")]
    CameraPath {
        /// The path file.
        path: PathBuf,
        /// What is wrong, naming the keyframe and field.
        message: String,
    },
    /// An image path has an extension no writer supports.
    #[error("unsupported image extension for {path}: use .exr (linear RGB + Z) or .png (8-bit sRGB)")]
    UnsupportedImage {
        /// The path.
        path: PathBuf,
    },
    /// Writing a file failed.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The output path.
        path: PathBuf,
        /// The reason.
        message: String,
    },
    /// Reading an EXR file failed or it lacks a channel.
    #[error("cannot read {path}: {message}")]
    Read {
        /// The input path.
        path: PathBuf,
        /// The reason.
        message: String,
    },
    /// A file exists but its content is damaged or not of the expected form.
    #[error("{path}: {message}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A parameter is out of range.
    #[error("{name}: {message}")]
    Param {
        /// The parameter (as on the command line and in the library).
        name: &'static str,
        /// What is wrong and what is accepted.
        message: String,
    },
    /// A set of shard files cannot be merged: incomplete, duplicated, or of
    /// different jobs.
    #[error("shards: {message}")]
    Shards {
        /// What is wrong, naming the shards and files.
        message: String,
    },
    /// The estimated memory need exceeds what the machine has.
    #[error("{what} needs about {} but only {} is available; lower the resolution", crate::human_bytes(*needed), crate::human_bytes(*available))]
    OutOfMemory {
        /// The work refused.
        what: String,
        /// Estimated bytes needed.
        needed: u64,
        /// Bytes available.
        available: u64,
    },
}
