//! Reading and writing whole files within bounds: inputs read whole up to
//! [`MAX_INPUT_BYTES`], outputs replaced atomically (a temporary beside the
//! target, renamed), and the parse error every reader reports.

use crate::error::{Location, MeshError};
use std::path::Path;

/// The largest input file read whole: 2 GiB (a binary STL of 44 million
/// triangles). Larger files, and devices or pipes that never end, are
/// refused when the limit is reached.
pub const MAX_INPUT_BYTES: u64 = 2 << 30;

/// Reads a whole input file (a mesh, scene file, machining program, tool
/// table), at most [`MAX_INPUT_BYTES`]: beyond it an error of kind
/// `FileTooLarge` that says so.
pub fn read_input(path: &Path) -> std::io::Result<Vec<u8>> {
    read_at_most(path, MAX_INPUT_BYTES)
}

fn read_at_most(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let too_large = || {
        std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!(
                "larger than the {} an input file may have",
                bytes_text(limit)
            ),
        )
    };
    let file = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    if let Ok(m) = file.metadata() {
        if m.is_file() && m.len() > limit {
            return Err(too_large());
        }
        bytes.reserve(m.len() as usize);
    }
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    Ok(bytes)
}

/// `2 GiB`, `16 MiB`, `300 bytes`.
fn bytes_text(n: u64) -> String {
    match n {
        n if n >= 1 << 30 && n % (1 << 30) == 0 => format!("{} GiB", n >> 30),
        n if n >= 1 << 20 && n % (1 << 20) == 0 => format!("{} MiB", n >> 20),
        n => format!("{n} bytes"),
    }
}

/// [`read_input`] as UTF-8 text (an error of kind `InvalidData` naming the
/// byte where it stops being text).
pub fn read_input_text(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read_input(path)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Writes `path` through a temporary file beside it (same folder, so the
/// rename cannot cross file systems), renamed over `path` once `write` has
/// finished: an interrupted or failed write leaves the old file as it was,
/// never a truncated one.
pub fn replace_file<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
    io_error: impl Fn(std::io::Error) -> E,
) -> Result<(), E> {
    let name = path
        .file_name()
        .ok_or_else(|| io_error(std::io::Error::other("names a folder, not a file")))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".{}.tmp", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io_error(e)
    })
}

/// `bytes` written to `path` by [`replace_file`].
pub fn write_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    replace_file(path, |tmp| std::fs::write(tmp, bytes), |e| e)
}

pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, MeshError> {
    read_input(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })
}

pub(crate) fn parse_err(path: &Path, at: Location, message: impl Into<String>) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        at,
        message: message.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("grid-io-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    /// `/dev/zero` as a mesh grew until the kernel killed the reader.
    #[test]
    fn an_endless_input_is_refused_at_the_size_limit() {
        let e = read_at_most(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::FileTooLarge);
        assert!(e.to_string().contains("1 MiB"), "{e}");
        // A regular file: refused by its length, before it is read.
        let p = tmp("big.stl");
        std::fs::write(&p, vec![0u8; 3000]).unwrap();
        assert_eq!(
            read_at_most(&p, 2999).unwrap_err().kind(),
            std::io::ErrorKind::FileTooLarge
        );
        assert_eq!(read_at_most(&p, 3000).unwrap().len(), 3000);
        assert_eq!(MAX_INPUT_BYTES, 2 << 30);
        assert!(read_input(&p).is_ok());
    }

    /// An interrupted or failed write used to leave a truncated file where
    /// a good one was.
    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let p = tmp("keep.png");
        std::fs::write(&p, b"old").unwrap();
        let r: Result<(), std::io::Error> = replace_file(
            &p,
            |t| {
                std::fs::write(t, b"half")?;
                Err(std::io::Error::other("interrupted"))
            },
            |e| e,
        );
        assert!(r.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        let dir = p.parent().unwrap();
        let left: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        write_file(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert!(write_file(Path::new("/"), b"x").is_err());
    }
}
