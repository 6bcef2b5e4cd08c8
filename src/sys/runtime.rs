//! The async runtime of the server and the clients.

/// One thread when the process may use one core only (pinned with
/// taskset, say), where the work-stealing scheduler would cost without
/// helping, and whose blocking pool (session figures) then runs at
/// background priority; otherwise one worker per core.
pub fn runtime() -> std::io::Result<tokio::runtime::Runtime> {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let mut builder = if cores == 1 {
        let mut b = tokio::runtime::Builder::new_current_thread();
        // On a current-thread runtime only the blocking pool's threads start.
        b.on_thread_start(super::priority::lower_current_thread);
        b
    } else {
        tokio::runtime::Builder::new_multi_thread()
    };
    builder.enable_all().build()
}
