//! The crate's typed errors: every one names the file and, where there is
//! one, the line (1-based) and the word.

use std::fmt;
use std::path::PathBuf;

/// What went wrong reading a program or a tool table, or sweeping a job.
#[derive(Debug)]
pub enum JobError {
    /// A file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line of a program cannot be simulated as written.
    Line {
        /// The program's name (its path, or what the caller named it).
        source_name: String,
        /// 1-based line number.
        line: usize,
        /// The word or construct at fault, as written (upper-cased).
        word: String,
        /// What is wrong.
        message: String,
    },
    /// A tool table is malformed or lacks what a tool needs.
    Tools {
        /// The table's name.
        source_name: String,
        /// 1-based line, where known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// The program moves a tool the table does not describe, or none.
    NoTool {
        /// The program's name.
        source_name: String,
        /// 1-based line of the first move that needs it.
        line: usize,
        /// The tool number wanted (`None`: no tool loaded).
        tool: Option<u32>,
    },
    /// A sweep parameter is unusable (tolerance, tool size).
    Sweep(String),
}

impl fmt::Display for JobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            JobError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            JobError::Line {
                source_name,
                line,
                word,
                message,
            } => {
                if word.is_empty() {
                    write!(f, "{source_name}:{line}: {message}")
                } else {
                    write!(f, "{source_name}:{line}: `{word}`: {message}")
                }
            }
            JobError::Tools {
                source_name,
                line,
                message,
            } => match line {
                Some(l) => write!(f, "{source_name}:{l}: {message}"),
                None => write!(f, "{source_name}: {message}"),
            },
            JobError::NoTool {
                source_name,
                line,
                tool,
            } => match tool {
                Some(t) => write!(
                    f,
                    "{source_name}:{line}: tool T{t} moves but the tool table has no tool {t}"
                ),
                None => write!(
                    f,
                    "{source_name}:{line}: a move with no tool loaded (program `Tn M6` first; a table with one tool loads it by itself)"
                ),
            },
            JobError::Sweep(m) => write!(f, "{m}"),
        }
    }
}

/// The message names the cause (an I/O error's text included), so
/// `source` is `None`: a chain of contexts prints it once.
impl std::error::Error for JobError {}
