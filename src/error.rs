//! One error type for the whole crate, grouped by who is at fault.
//!
//! * [`Error::Input`]: the recording or file the user gave us is wrong (truncated, lying header,
//!   unreadable frame). The message names the file and what is wrong with it.
//! * [`Error::Param`]: an impossible parameter (α < 0, a band outside (0, fs/2), an even window).
//! * [`Error::Gpu`] / [`Error::NoAdapter`]: the GPU side failed or is missing.
//! * [`Error::Io`]: the operating system refused a read or write.
//! * [`Error::Tool`]: an external program we rely on (ffmpeg) is missing or failed.
//!
//! Every message is one line that says what is wrong and, where we can, what to do; [`chain_line`]
//! joins an error's causes onto it, each once.

use std::path::{Path, PathBuf};

/// Result alias used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The crate's error type.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input data: a file or recording that cannot be used as it is.
    #[error("{}: {reason}", path.display())]
    Input {
        /// The offending file or directory.
        path: PathBuf,
        /// What is wrong with it (one line).
        reason: String,
    },
    /// An impossible or out-of-range parameter.
    #[error("invalid {name}: {reason}")]
    Param {
        /// Parameter name as the user knows it (CLI option or API argument).
        name: String,
        /// Why it is not acceptable and what range is.
        reason: String,
    },
    /// No GPU adapter could be found or the requested one does not exist.
    #[error("no usable GPU adapter: {reason}")]
    NoAdapter {
        /// What was looked for and how to install one.
        reason: String,
    },
    /// A GPU operation failed (device lost, out of memory, validation error).
    #[error("GPU error: {0}")]
    Gpu(String),
    /// An I/O operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file the operation was on.
        path: PathBuf,
        /// The underlying OS error.
        #[source]
        source: std::io::Error,
    },
    /// An external tool (ffmpeg) is missing or failed.
    #[error("{tool}: {reason}")]
    Tool {
        /// The program's name.
        tool: String,
        /// What went wrong and how to fix it.
        reason: String,
    },
    /// The file system holding `path` is full.
    #[error("no space left on the device holding {}; free space there or write the output elsewhere", path.display())]
    NoSpace {
        /// The file being written.
        path: PathBuf,
    },
    /// The caller asked the work to stop (an interrupt from the Python package's Ctrl-C, or a
    /// caller's own cancellation through a frame reader).
    #[error("interrupted")]
    Cancelled,
    /// A request the library does not support (a format variant, a feature the adapter lacks).
    #[error("unsupported: {0}")]
    Unsupported(String),
}

/// `e`'s message and its causes on one line, joined with `: `, each cause once: a cause whose
/// text the line already ends with (an error that prints its source itself, as [`Error::Io`]
/// does) is dropped. What the CLI prints after `error: `, the Python exceptions and the studio's
/// 4xx bodies carry.
pub fn chain_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !line.ends_with(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = c.source();
    }
    line
}

impl Error {
    /// This error and its causes on one line ([`chain_line`]).
    pub fn line(&self) -> String {
        chain_line(self)
    }

    /// Bad input at `path`.
    pub fn input(path: impl AsRef<Path>, reason: impl Into<String>) -> Self {
        Error::Input {
            path: path.as_ref().to_path_buf(),
            reason: reason.into(),
        }
    }

    /// Invalid parameter `name`.
    pub fn param(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Param {
            name: name.into(),
            reason: reason.into(),
        }
    }

    /// I/O failure on `path` (a full file system becomes [`Error::NoSpace`]).
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        // ENOSPC (28) and, for a full quota, EDQUOT (122 on Linux).
        if source.kind() == std::io::ErrorKind::StorageFull
            || source.kind() == std::io::ErrorKind::QuotaExceeded
            || matches!(source.raw_os_error(), Some(28) | Some(122))
        {
            return Error::NoSpace {
                path: path.as_ref().to_path_buf(),
            };
        }
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// GPU failure.
    pub fn gpu(msg: impl Into<String>) -> Self {
        Error::Gpu(msg.into())
    }

    /// External tool failure.
    pub fn tool(tool: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Tool {
            tool: tool.into(),
            reason: reason.into(),
        }
    }
}
