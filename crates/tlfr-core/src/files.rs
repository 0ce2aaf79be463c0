//! The files a user names: inputs must be regular files (a directory or a FIFO is refused
//! before it is opened, so that nothing blocks on a pipe), and outputs must go into an
//! existing, writable folder, checked before any long work starts.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::ErrorKind;
use std::path::Path;

/// The error for `path` of `kind`, whose message is `message`.
fn refused(path: &Path, kind: ErrorKind, message: &str) -> Error {
    Error::io(path, std::io::Error::new(kind, message.to_string()))
}

/// Fails unless `path` names an existing regular file (links followed): a directory "is a
/// directory", a FIFO, socket or device "is not a regular file".
pub fn check_input(path: &Path) -> Result<()> {
    let metadata = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if metadata.is_dir() {
        return Err(refused(path, ErrorKind::IsADirectory, "is a directory"));
    }
    if !metadata.is_file() {
        return Err(refused(
            path,
            ErrorKind::InvalidInput,
            "is not a regular file",
        ));
    }
    Ok(())
}

/// Opens the regular file `path` for reading (see [`check_input`]).
pub fn open_input(path: &Path) -> Result<File> {
    check_input(path)?;
    File::open(path).map_err(|e| Error::io(path, e))
}

/// The whole contents of the regular file `path` (see [`check_input`]).
pub fn read_input(path: &Path) -> Result<Vec<u8>> {
    check_input(path)?;
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Fails unless a file can be written at `path`: it is not a directory, and its folder
/// exists, is a directory and is writable. Writes nothing.
pub fn check_output(path: &Path) -> Result<()> {
    if path.is_dir() {
        return Err(refused(path, ErrorKind::IsADirectory, "is a directory"));
    }
    let folder = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    let shown = folder.display();
    match std::fs::metadata(folder) {
        Err(e) if e.kind() == ErrorKind::NotFound => {
            let message = format!("its folder {shown} does not exist");
            return Err(refused(path, ErrorKind::NotFound, &message));
        }
        Err(e) => {
            let message = format!("its folder {shown}: {e}");
            return Err(refused(path, e.kind(), &message));
        }
        Ok(m) if !m.is_dir() => {
            let message = format!("{shown} is not a directory");
            return Err(refused(path, ErrorKind::NotADirectory, &message));
        }
        Ok(_) => {}
    }
    let target = if path.exists() { path } else { folder };
    if !writable(target) {
        let message = if target == path {
            "is not writable".to_string()
        } else {
            format!("its folder {shown} is not writable")
        };
        return Err(refused(path, ErrorKind::PermissionDenied, &message));
    }
    Ok(())
}

/// Whether this process may write `path` (a file, or a folder to create files in).
#[cfg(unix)]
fn writable(path: &Path) -> bool {
    use std::os::unix::ffi::OsStrExt;
    let Ok(name) = std::ffi::CString::new(path.as_os_str().as_bytes()) else {
        return false;
    };
    // SAFETY: `name` is a valid NUL-terminated string that outlives the call, and
    // `access` only reads it.
    unsafe { libc::access(name.as_ptr(), libc::W_OK) == 0 }
}

/// Whether this process may write `path` (a file, or a folder to create files in).
#[cfg(not(unix))]
fn writable(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| !m.permissions().readonly())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_must_be_regular_files() {
        let dir = tempfile::tempdir().unwrap();
        let err = check_input(dir.path()).unwrap_err().to_string();
        assert!(err.ends_with(": is a directory"), "{err}");
        let missing = check_input(&dir.path().join("missing.bin")).unwrap_err();
        assert!(missing.to_string().contains("missing.bin"), "{missing}");
        let file = dir.path().join("a.bin");
        std::fs::write(&file, b"x").unwrap();
        assert_eq!(read_input(&file).unwrap(), b"x");
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe.bin");
        let name = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(name.as_ptr(), 0o600) }, 0);
        let err = open_input(&fifo).unwrap_err().to_string();
        assert!(err.ends_with("pipe.bin: is not a regular file"), "{err}");
    }

    #[test]
    fn outputs_need_an_existing_writable_folder() {
        let dir = tempfile::tempdir().unwrap();
        assert!(check_output(&dir.path().join("out.exr")).is_ok());
        assert!(check_output(Path::new("relative-name.exr")).is_ok());
        let missing = check_output(&dir.path().join("missing/out.exr")).unwrap_err();
        assert!(
            missing.to_string().contains("missing does not exist"),
            "{missing}"
        );
        let file = dir.path().join("file");
        std::fs::write(&file, b"x").unwrap();
        let below_file = check_output(&file.join("out.exr")).unwrap_err();
        assert!(
            below_file.to_string().contains("is not a directory"),
            "{below_file}"
        );
        let is_dir = check_output(dir.path()).unwrap_err();
        assert!(is_dir.to_string().ends_with("is a directory"), "{is_dir}");
    }
}
