//! Reading the user's input files safely: only regular files (never a
//! device such as `/dev/zero`, a FIFO or a directory, which would grow without
//! bound or block forever), and no more than a cap on their size.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// The largest scenario, overlay, sweep or fit file read, in bytes. The
/// shipped ones are under 4 kB; a scenario with thousands of waypoints is
/// still far below this.
pub const TOML_MAX_BYTES: u64 = 4 << 20;

/// The largest sweep part (`sweep.part-I-of-N.csv`) read, in bytes: a row is
/// about 100 bytes, so this is millions of runs.
pub const PART_MAX_BYTES: u64 = 1 << 30;

/// Checks that `path` is a regular file (following links) of at most `max`
/// bytes; the error names the file and what it is instead.
pub fn check_regular(path: &Path, max: u64) -> Result<u64> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, "reading", e))?;
    let ft = meta.file_type();
    if !ft.is_file() {
        use std::os::unix::fs::FileTypeExt;
        let what = if ft.is_dir() {
            "a directory"
        } else if ft.is_fifo() {
            "a FIFO (named pipe)"
        } else if ft.is_char_device() {
            "a character device"
        } else if ft.is_block_device() {
            "a block device"
        } else if ft.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        return Err(Error::InputFile {
            path: path.to_path_buf(),
            message: format!("it is {what}; give the path of a regular file"),
        });
    }
    if meta.len() > max {
        return Err(Error::InputFile {
            path: path.to_path_buf(),
            message: format!(
                "it has {} bytes, more than the {max} bytes an input file of this kind may have",
                meta.len()
            ),
        });
    }
    Ok(meta.len())
}

/// Reads at most `max` bytes of the regular file `path` (see [`check_regular`]).
/// The read itself is capped too, so a file that grows while being read is refused.
pub fn read_bytes(path: &Path, max: u64) -> Result<Vec<u8>> {
    let len = check_regular(path, max)?;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, "reading", e))?;
    let mut buf = Vec::with_capacity(len as usize);
    file.take(max + 1).read_to_end(&mut buf).map_err(|e| Error::io(path, "reading", e))?;
    if buf.len() as u64 > max {
        return Err(Error::InputFile {
            path: path.to_path_buf(),
            message: format!("it grew past {max} bytes while being read"),
        });
    }
    Ok(buf)
}

/// [`read_bytes`] as UTF-8 text.
pub fn read_text(path: &Path, max: u64) -> Result<String> {
    String::from_utf8(read_bytes(path, max)?)
        .map_err(|_| Error::InputFile { path: path.to_path_buf(), message: "it is not UTF-8 text".into() })
}

/// A scenario, overlay, sweep or fit file as text ([`TOML_MAX_BYTES`] at most).
pub fn read_toml_text(path: &Path) -> Result<String> {
    read_text(path, TOML_MAX_BYTES)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_devices_directories_and_large_files() {
        for p in ["/dev/zero", "/dev/null"] {
            let e = read_toml_text(Path::new(p)).unwrap_err().to_string();
            assert!(e.contains(p) && e.contains("character device"), "{e}");
        }
        let tmp = tempfile::tempdir().unwrap();
        let e = read_toml_text(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        let big = tmp.path().join("big.toml");
        std::fs::write(&big, vec![b'#'; 101]).unwrap();
        assert!(read_text(&big, 100).unwrap_err().to_string().contains("101 bytes"));
        assert_eq!(read_text(&big, 101).unwrap().len(), 101);
    }
}
