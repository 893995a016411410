//! The checkpoint file frame shared by the world-server and the agents: written
//! atomically (a temporary file beside the target, then a rename, so a reader sees the
//! previous file or the new one, never half of one), versioned and checksummed.
//!
//! Layout (little-endian): magic (8 bytes), format version (u32), CRC-32 of everything
//! after it (u32), then the body (the caller's bytes: an agent's zstd payload, the world's
//! tick and payload). No fsync: the contract is surviving a killed process, whose writes
//! the page cache keeps (an fsync every tick or share period would stall the lockstep
//! clock).

use std::io::Write;
use std::path::{Path, PathBuf};

/// Bytes before the body: magic, version, CRC.
pub const FRAME_HEADER_BYTES: usize = 16;

/// Why a checkpoint file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CkptFileError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Shorter than its header, or another kind of file.
    #[error("bad magic ({expected} file expected)")]
    BadMagic { expected: String },
    #[error("unsupported format version {found} (this build reads {supported})")]
    UnsupportedVersion { found: u32, supported: u32 },
    #[error("checksum mismatch")]
    Checksum,
}

/// Writes `magic`, `version`, the CRC of `body` (the concatenated parts) and `body` to
/// `path` atomically (through `<path>.tmp`, removed again if the write fails).
pub fn write(
    path: &Path,
    magic: &[u8; 8],
    version: u32,
    body: &[&[u8]],
) -> Result<(), CkptFileError> {
    let io = |source| CkptFileError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut crc = crc32fast::Hasher::new();
    for part in body {
        crc.update(part);
    }
    let crc = crc.finalize();
    let mut name = path.as_os_str().to_owned();
    name.push(".tmp");
    let tmp = PathBuf::from(name);
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(magic)?;
        f.write_all(&version.to_le_bytes())?;
        f.write_all(&crc.to_le_bytes())?;
        for part in body {
            f.write_all(part)?;
        }
        Ok(())
    });
    if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, path)) {
        std::fs::remove_file(&tmp).ok();
        return Err(io(e));
    }
    Ok(())
}

/// The file at `path`, `Ok(None)` when there is none (any other I/O error is an error).
pub fn read_bytes(path: &Path) -> Result<Option<Vec<u8>>, CkptFileError> {
    match std::fs::read(path) {
        Ok(b) => Ok(Some(b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(CkptFileError::Io {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// Magic and version of a file's first bytes (the CRC is not checked: a header peek).
pub fn check_header(bytes: &[u8], magic: &[u8; 8], version: u32) -> Result<(), CkptFileError> {
    if bytes.len() < FRAME_HEADER_BYTES || &bytes[..8] != magic {
        return Err(CkptFileError::BadMagic {
            expected: String::from_utf8_lossy(magic).into_owned(),
        });
    }
    let found = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if found != version {
        return Err(CkptFileError::UnsupportedVersion {
            found,
            supported: version,
        });
    }
    Ok(())
}

/// The body of a whole file, after its magic, version and CRC are checked.
pub fn body<'a>(bytes: &'a [u8], magic: &[u8; 8], version: u32) -> Result<&'a [u8], CkptFileError> {
    check_header(bytes, magic, version)?;
    let crc = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]);
    let body = &bytes[FRAME_HEADER_BYTES..];
    if crc32fast::hash(body) != crc {
        return Err(CkptFileError::Checksum);
    }
    Ok(body)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAGIC: &[u8; 8] = b"SEALTEST";

    #[test]
    fn round_trip_and_damage() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.ckpt");
        assert!(read_bytes(&p).unwrap().is_none());
        write(&p, MAGIC, 3, &[b"ab", b"cd"]).unwrap();
        assert!(!dir.path().join("x.ckpt.tmp").exists());
        let bytes = read_bytes(&p).unwrap().unwrap();
        assert_eq!(body(&bytes, MAGIC, 3).unwrap(), b"abcd");
        assert!(matches!(
            body(&bytes, MAGIC, 4),
            Err(CkptFileError::UnsupportedVersion { found: 3, .. })
        ));
        assert!(matches!(
            body(&bytes, b"SEALELSE", 3),
            Err(CkptFileError::BadMagic { .. })
        ));
        let mut bad = bytes.clone();
        *bad.last_mut().unwrap() ^= 1;
        assert!(matches!(body(&bad, MAGIC, 3), Err(CkptFileError::Checksum)));
        assert!(matches!(
            body(&bytes[..5], MAGIC, 3),
            Err(CkptFileError::BadMagic { .. })
        ));
        // A folder where the file should go: an I/O error naming the path, no temp file left.
        let d = dir.path().join("d.ckpt");
        std::fs::create_dir(&d).unwrap();
        let e = write(&d, MAGIC, 3, &[b"x"]).unwrap_err();
        assert!(e.to_string().contains("d.ckpt"), "{e}");
        assert!(!dir.path().join("d.ckpt.tmp").exists());
    }
}
