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

/// Checks that the process `cmd` starts (its iceoryx2 node `node` of `prefix` comes
/// up), keeps running through SIGCONT and SIGURG (which interrupt its WaitSet), and
/// exits with success on SIGTERM. Panics naming what went wrong (a test helper).
pub fn check_stops_on_sigterm_only(mut cmd: std::process::Command, prefix: &Prefix, node: &str) {
    use std::time::{Duration, Instant};
    let _guard = crate::LeftoverGuard(prefix.clone());
    let mut child = cmd.spawn().expect("starting the process");
    let pid = child.id() as libc::pid_t;
    let gone = |child: &mut std::process::Child| child.try_wait().expect("try_wait");
    let until = Instant::now() + Duration::from_secs(60);
    while !crate::bus::alive_nodes(prefix)
        .map(|n| n.iter().any(|(name, _)| name == node))
        .unwrap_or(false)
    {
        if let Some(s) = gone(&mut child) {
            panic!("{node} exited before it was up: {s}");
        }
        assert!(Instant::now() < until, "{node} never came up");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Up to its WaitSet (the node comes first, the loop shortly after).
    std::thread::sleep(Duration::from_millis(300));
    for sig in [libc::SIGCONT, libc::SIGURG, libc::SIGCONT] {
        // SAFETY: kill(2) on the child this function started.
        unsafe { libc::kill(pid, sig) };
        std::thread::sleep(Duration::from_millis(200));
        if let Some(s) = gone(&mut child) {
            panic!("{node} exited on signal {sig} (only SIGINT/SIGTERM may stop it): {s}");
        }
    }
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGTERM) };
    let until = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = gone(&mut child) {
            break s;
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{node} did not stop on SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{node} on SIGTERM: {status}");
}
