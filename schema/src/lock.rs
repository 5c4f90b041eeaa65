//! The dataset's lock file (`LOCK`): one writer owns a dataset at a time.

use crate::error::{Error, IoContext, Result};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// An exclusive hold on a dataset, released when dropped (or when the process dies).
#[derive(Debug)]
pub struct DatasetLock {
    _file: File,
    path: PathBuf,
}

impl DatasetLock {
    /// Takes the lock of the dataset in `dir`, or fails with [`Error::Locked`] naming the holder.
    pub fn acquire(dir: &Path, holder: &str) -> Result<Self> {
        let path = dir.join("LOCK");
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .at(&path, "opening lock file")?;
        match f.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut s = String::new();
                let _ = f.read_to_string(&mut s);
                return Err(Error::Locked {
                    path,
                    holder: s.trim().to_string(),
                });
            }
            Err(TryLockError::Error(e)) => return Err(Error::io(&path, "locking", e)),
        }
        f.set_len(0).at(&path, "truncating lock file")?;
        f.rewind().at(&path, "rewinding lock file")?;
        write!(f, "pid {} ({holder})", std::process::id()).at(&path, "writing lock file")?;
        Ok(DatasetLock { _file: f, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}
