//! An iceoryx2 session prefix owned by one test.

/// An iceoryx2 session prefix owned by one test, unique to this process and
/// call (`<tag><pid>_<n>`). Dropping the guard removes every file of the
/// prefix that is left (`beatforce_ipc::remove_session_files`: `/dev/shm`
/// and iceoryx2's root path), so tests leave nothing behind, also when an
/// assertion fails or a test killed a process.
pub struct TestPrefix(pub String);

impl TestPrefix {
    /// A fresh prefix starting with `tag` (letters and digits).
    pub fn new(tag: &str) -> Self {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let p = Self(format!("{tag}{}_{n}", std::process::id()));
        beatforce_ipc::remove_session_files(&p.0, None);
        p
    }
}

impl Drop for TestPrefix {
    fn drop(&mut self) {
        beatforce_ipc::remove_session_files(&self.0, None);
    }
}
