//! `esker ... | head`: when the reader of esker's output goes away, esker ends quietly
//! (as a Unix filter does, by SIGPIPE) instead of panicking with "failed printing to
//! stdout: Broken pipe".

#![cfg(unix)]

use std::os::fd::{FromRawFd, OwnedFd};
use std::os::unix::process::ExitStatusExt;
use std::process::{Command, Stdio};

/// Runs esker with `args`, its stdout a pipe whose reading end is closed before esker
/// starts (so its first write finds no reader, whatever the timing); returns how it
/// ended and its stderr.
fn run_into_a_closed_pipe(args: &[&str]) -> (std::process::ExitStatus, String) {
    let mut fds = [0; 2];
    // SAFETY: `fds` has room for the two descriptors pipe(2) writes.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe: {}", std::io::Error::last_os_error());
    // SAFETY: pipe(2) returned two new descriptors that nothing else owns.
    let (read_end, write_end) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(read_end);
    let out = Command::new(env!("CARGO_BIN_EXE_esker"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::from(write_end))
        .stderr(Stdio::piped())
        .output()
        .expect("esker starts");
    (out.status, String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    for args in [&["plugins"][..], &["--help"], &["run", "--help"]] {
        let (status, stderr) = run_into_a_closed_pipe(args);
        assert!(!stderr.contains("panicked"), "esker {args:?} panicked: {stderr}");
        assert!(!stderr.contains("Broken pipe"), "esker {args:?}: {stderr}");
        // Ended by SIGPIPE, as `cat` or `ls` are.
        assert_eq!(status.signal(), Some(libc::SIGPIPE), "esker {args:?}: {status}, stderr: {stderr}");
    }
}
