//! What the tests of every member need to run beside each other and leave nothing:
//! a prefix of their own, and a scratch directory that goes when they do (with
//! [`crate::LeftoverGuard`] for the shared memory).

use std::path::PathBuf;

use crate::names::Prefix;

/// A prefix no other test (or earlier run) uses: `suite`, the pid, `tag`, the clock.
pub fn unique_prefix(suite: &str, tag: &str) -> Prefix {
    let n = crate::monotonic_ns() % 1_000_000_000;
    Prefix::new(&format!("{suite}{}{tag}{n}", std::process::id())).expect("valid prefix")
}

/// A scratch directory removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(suite: &str, tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!(
            "{suite}-test-{tag}-{}-{}",
            std::process::id(),
            crate::monotonic_ns()
        ));
        std::fs::create_dir_all(&p).expect("scratch dir");
        Self(p)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
