//! One writer per output folder (and per preparation's cache entry).
//!
//! A run holds `OUT/.esker.lock` for as long as it writes `OUT`: an advisory `flock(2)`
//! on the file, which holds the owner's pid. The kernel drops the lock when the owner
//! ends, however it ends (`kill -9`, the OOM killer), so a lock file whose lock nobody
//! holds is stale: the next run takes it over and says so. A second run into a folder
//! whose lock is held is refused at once, naming the owner's pid. Preparations wait
//! for the one preparing the same entry instead ([`Lock::acquire_waiting`]), then read
//! what it cached.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// Name of the lock file inside an output folder.
pub const LOCK_FILE: &str = ".esker.lock";

/// Why a lock was not taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process holds it.
    #[error("{path} is in use by another esker (pid {}); wait for it to finish, or write elsewhere (another --out)", pid.map_or("unknown".to_string(), |p| p.to_string()))]
    Busy {
        /// The lock file.
        path: PathBuf,
        /// The owner's pid, as its lock file says.
        pid: Option<u32>,
    },
    /// The lock file could not be created or locked.
    #[error("cannot lock {path}: {source}")]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// A held lock; released (and its file removed) when dropped.
#[derive(Debug)]
pub struct Lock {
    file: File,
    path: PathBuf,
    /// The pid named by a stale lock file that this lock took over.
    pub took_over: Option<u32>,
}

fn read_pid(file: &mut File) -> Option<u32> {
    let mut text = String::new();
    file.rewind().ok()?;
    file.read_to_string(&mut text).ok()?;
    text.split_whitespace().nth(1).and_then(|p| p.parse().ok())
}

impl Lock {
    /// The lock of an output folder (`dir/.esker.lock`; the folder is created).
    pub fn folder(dir: &Path) -> Result<Lock, LockError> {
        std::fs::create_dir_all(dir).map_err(|source| LockError::Io { path: dir.to_path_buf(), source })?;
        Lock::acquire(&dir.join(LOCK_FILE))
    }

    /// Takes the lock file `path` without waiting.
    pub fn acquire(path: &Path) -> Result<Lock, LockError> {
        let io = |source| LockError::Io { path: path.to_path_buf(), source };
        loop {
            let mut file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(path).map_err(io)?;
            // SAFETY: flock on a file descriptor this function owns.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let err = std::io::Error::last_os_error();
                if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    return Err(LockError::Busy { path: path.to_path_buf(), pid: read_pid(&mut file) });
                }
                return Err(io(err));
            }
            // The owner before us may have removed the file between our open and our
            // lock: then we hold the lock of a file nobody else sees. Start over.
            let same = match (file.metadata(), std::fs::metadata(path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            let me = std::process::id();
            let took_over = read_pid(&mut file).filter(|&p| p != me);
            file.set_len(0).map_err(io)?;
            file.rewind().map_err(io)?;
            writeln!(file, "pid {me}").and_then(|()| file.flush()).map_err(io)?;
            return Ok(Lock { file, path: path.to_path_buf(), took_over });
        }
    }

    /// Takes the lock file `path`, waiting while another process holds it: `on_wait` is
    /// told the owner's pid once. A stop ([`crate::stop::stop_all`]) while waiting
    /// returns [`crate::error::ModelError::Stopped`].
    pub fn acquire_waiting(path: &Path, what: &str, mut on_wait: impl FnMut(Option<u32>)) -> Result<Lock, crate::error::ModelError> {
        let mut told = false;
        loop {
            match Lock::acquire(path) {
                Ok(l) => return Ok(l),
                Err(LockError::Busy { pid, .. }) => {
                    if !told {
                        on_wait(pid);
                        told = true;
                    }
                    if crate::stop::stop_all_requested() {
                        return Err(crate::error::ModelError::Stopped(format!("waiting for {what}")));
                    }
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
                Err(LockError::Io { path, source }) => return Err(crate::error::ModelError::Io { path, source }),
            }
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Remove the file while still holding the lock; a process that opened it in the
        // meantime sees the inode change and starts over (see `acquire`).
        let _ = std::fs::remove_file(&self.path);
        // SAFETY: unlocking our own descriptor (closing it would too).
        unsafe { libc::flock(self.file.as_raw_fd(), libc::LOCK_UN) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_refuses_a_second_and_a_stale_file_is_taken_over() {
        let dir = std::env::temp_dir().join(format!("esker-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let a = Lock::folder(&dir).unwrap();
        assert!(a.took_over.is_none());
        match Lock::folder(&dir) {
            Err(LockError::Busy { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("a second lock was not refused: {other:?}"),
        }
        drop(a);
        assert!(!dir.join(LOCK_FILE).exists(), "a released lock leaves no file");
        // A file left by a process that died (nobody holds its flock): taken over.
        std::fs::write(dir.join(LOCK_FILE), "pid 4194999\n").unwrap();
        let b = Lock::folder(&dir).unwrap();
        assert_eq!(b.took_over, Some(4194999));
        drop(b);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
