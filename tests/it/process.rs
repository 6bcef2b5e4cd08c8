//! The `gaitq` binary as a process: how the tests run it, where they put
//! its files, and a port for a server it starts.

use std::path::PathBuf;
use std::process::{Command, Output};

/// A command that runs the binary under test.
pub fn command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gaitq"))
}

/// Runs the binary with `args` to its end.
pub fn gaitq(args: &[&str]) -> Output {
    command().args(args).output().expect("run gaitq")
}

/// A path for a file of this test process's own.
pub fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gaitq-it-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A port that was free a moment ago, for a server process that must be
/// told its port. Another process may take it in between; a test whose
/// server then fails to start says so.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Kills `child` with SIGKILL (no chance to clean up) and reaps it.
pub fn sigkill(child: &mut std::process::Child) {
    assert!(
        Command::new("kill")
            .args(["-KILL", &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    let _ = child.wait();
}
