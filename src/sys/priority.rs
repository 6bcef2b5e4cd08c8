//! Background threads yield the core to the thread that answers streams.
//!
//! On one core (the server pinned with `taskset`, or a one-CPU container),
//! SQLite's worker threads (sqlx runs each connection on a thread of its
//! own) and the blocking pool (session figures) share the core with the
//! async thread. At equal priority the scheduler lets a checkpoint's write
//! run on for milliseconds while angle batches wait. At nice 19 the async thread preempts
//! them as soon as it wakes, and they still progress on whatever the core
//! has left. Linux only; elsewhere these do nothing.

/// The least favourable nice value; unprivileged threads may take it.
const BACKGROUND_NICE: i32 = 19;

/// Lowers the calling thread to background priority.
pub fn lower_current_thread() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: gettid has no preconditions.
        let tid = unsafe { libc::gettid() };
        lower(tid);
    }
}

/// Lowers every thread of this process whose name starts with `prefix`
/// (Linux truncates names to 15 bytes); returns how many there are.
pub fn lower_threads_named(prefix: &str) -> usize {
    #[cfg(target_os = "linux")]
    {
        let tids = threads_named(std::process::id(), prefix);
        for &tid in &tids {
            lower(tid as libc::pid_t);
        }
        tids.len()
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = prefix;
        0
    }
}

/// The ids of process `pid`'s threads whose names start with `prefix`.
#[cfg(target_os = "linux")]
pub fn threads_named(pid: u32, prefix: &str) -> Vec<u32> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    tasks
        .flatten()
        .filter(|task| {
            std::fs::read_to_string(task.path().join("comm"))
                .is_ok_and(|name| name.starts_with(prefix))
        })
        .filter_map(|task| task.file_name().to_str()?.parse().ok())
        .collect()
}

#[cfg(target_os = "linux")]
fn lower(tid: libc::pid_t) {
    // On Linux, PRIO_PROCESS with a thread id sets that thread alone.
    // SAFETY: setpriority only reads its arguments; a thread that has just
    // exited makes it fail with ESRCH, which is harmless.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, BACKGROUND_NICE) };
    if rc != 0 {
        tracing::debug!(tid, error = %std::io::Error::last_os_error(), "could not lower a background thread");
    }
}

/// The nice value of thread `tid` of process `pid`, from `/proc` (for
/// tests and diagnostics).
#[cfg(target_os = "linux")]
pub fn nice_of(pid: u32, tid: u32) -> Option<i32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/stat")).ok()?;
    // Field 19 of stat; fields after the parenthesised name start at 3.
    stat[stat.rfind(')')? + 2..]
        .split_whitespace()
        .nth(16)?
        .parse()
        .ok()
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;
    use std::sync::mpsc;

    fn named_thread(name: &str) -> (u32, mpsc::Sender<()>, std::thread::JoinHandle<()>) {
        let (tid_tx, tid_rx) = mpsc::channel();
        let (stop_tx, stop_rx) = mpsc::channel::<()>();
        let h = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                // SAFETY: gettid has no preconditions.
                tid_tx.send(unsafe { libc::gettid() } as u32).unwrap();
                let _ = stop_rx.recv();
            })
            .unwrap();
        (tid_rx.recv().unwrap(), stop_tx, h)
    }

    #[test]
    fn threads_with_the_prefix_are_lowered_and_no_others() {
        // New threads start at their creator's nice value.
        // SAFETY: gettid has no preconditions.
        let base = nice_of(std::process::id(), unsafe { libc::gettid() } as u32);
        let (mine, stop_mine, h1) = named_thread("gaitq-prio-test-a");
        let (other, stop_other, h2) = named_thread("unrelated-prio-b");
        assert_eq!(nice_of(std::process::id(), mine), base);
        assert_eq!(lower_threads_named("gaitq-prio-test"), 1);
        assert_eq!(nice_of(std::process::id(), mine), Some(BACKGROUND_NICE));
        assert_eq!(nice_of(std::process::id(), other), base);
        for (stop, h) in [(stop_mine, h1), (stop_other, h2)] {
            stop.send(()).unwrap();
            h.join().unwrap();
        }
    }

    #[test]
    fn the_calling_thread_is_lowered_alone() {
        // SAFETY: gettid has no preconditions.
        let me = unsafe { libc::gettid() } as u32;
        let base = nice_of(std::process::id(), me);
        let (tid, lowered) = std::thread::spawn(|| {
            lower_current_thread();
            // SAFETY: gettid has no preconditions.
            let tid = unsafe { libc::gettid() } as u32;
            (tid, nice_of(std::process::id(), tid))
        })
        .join()
        .unwrap();
        assert_eq!(lowered, Some(BACKGROUND_NICE), "thread {tid}");
        assert_eq!(nice_of(std::process::id(), me), base);
    }
}
