//! A child's stderr, passed through to the launcher's own stderr and remembered.
//!
//! When a child fails (a setup error, the last crash of a loop), the launcher's last
//! line must say why in the child's own words: "replay: recording /x: not found" is
//! worth more than "exit status 2". The child writes into a pipe; a thread per child
//! copies every chunk at once to the launcher's stderr (so the terminal sees what it
//! saw before, progress lines included) and keeps the last lines.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::process::ChildStderr;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Lines kept per child.
const KEEP_LINES: usize = 32;
/// Longest line kept (a child writing without newlines cannot grow the launcher).
const MAX_LINE: usize = 1000;

/// The last lines a child wrote.
#[derive(Debug, Default)]
struct Tail {
    lines: VecDeque<String>,
    partial: Vec<u8>,
}

impl Tail {
    fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if b == b'\n' || b == b'\r' {
                self.end_line();
            } else if self.partial.len() < MAX_LINE {
                self.partial.push(b);
            }
        }
    }

    fn end_line(&mut self) {
        if self.partial.is_empty() {
            return;
        }
        let line = String::from_utf8_lossy(&self.partial)
            .trim_end()
            .to_string();
        self.partial.clear();
        if self.lines.len() == KEEP_LINES {
            self.lines.pop_front();
        }
        self.lines.push_back(line);
    }
}

/// The forwarding of one child's stderr.
pub struct ChildOutput {
    tail: Arc<Mutex<Tail>>,
    thread: Option<JoinHandle<()>>,
}

impl ChildOutput {
    /// Starts forwarding `stderr` (of the child `name`) to the launcher's stderr.
    pub fn forward(mut stderr: ChildStderr, name: &str) -> Self {
        let tail = Arc::new(Mutex::new(Tail::default()));
        let kept = Arc::clone(&tail);
        let thread = std::thread::Builder::new()
            .name(format!("{name}-stderr"))
            .spawn(move || {
                let mut buf = [0u8; 4096];
                loop {
                    match stderr.read(&mut buf) {
                        Ok(0) => break,
                        Ok(n) => {
                            // The launcher's stderr gone (closed, a dead pipe) must
                            // not stop the draining: the child would block on a full pipe.
                            let _ = std::io::stderr().write_all(&buf[..n]);
                            if let Ok(mut t) = kept.lock() {
                                t.push(&buf[..n]);
                            }
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(_) => break,
                    }
                }
                if let Ok(mut t) = kept.lock() {
                    t.end_line();
                }
            });
        let thread = match thread {
            Ok(t) => Some(t),
            Err(e) => {
                // Without the thread the pipe closes with this function and the
                // child's writes to stderr fail: it still runs, unheard.
                eprintln!("groundstation: cannot forward the output of {name}: {e}");
                None
            }
        };
        Self { tail, thread }
    }

    /// Waits (up to `limit`) until everything the child wrote was read and passed
    /// on: its stderr ends when it exits. After a stop, so that the children's last
    /// lines are on the terminal before the launcher's.
    pub fn wait_end(&mut self, limit: Duration) {
        let until = Instant::now() + limit;
        if let Some(t) = self.thread.take() {
            while !t.is_finished() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(5));
            }
            if t.is_finished() {
                let _ = t.join();
            } else {
                self.thread = Some(t);
            }
        }
    }

    /// Why the child failed, in its own words: waits (up to `limit`) until all it
    /// wrote before exiting was read, then picks the line (see [`reason`]).
    pub fn reason(&mut self, names: &[&str], limit: Duration) -> Option<String> {
        self.wait_end(limit);
        let tail = self.tail.lock().ok()?;
        let mut lines: Vec<String> = tail.lines.iter().cloned().collect();
        if !tail.partial.is_empty() {
            lines.push(String::from_utf8_lossy(&tail.partial).into_owned());
        }
        reason(&lines, names)
    }
}

/// The line of `lines` that says why a child failed: the last one in the set's
/// convention `<name>: <error>` (the processes of the set print their setup and
/// run errors so), else the message of a panic, else the last line but Rust's
/// `note:` hints.
pub fn reason(lines: &[String], names: &[&str]) -> Option<String> {
    let own = lines.iter().rev().find(|l| {
        names
            .iter()
            .any(|n| l.strip_prefix(n).is_some_and(|r| r.starts_with(": ")))
    });
    if let Some(l) = own {
        return Some(l.clone());
    }
    // "thread 'main' panicked at src/x.rs:1:2:" then the message on the next line.
    if let Some(i) = lines.iter().rposition(|l| l.contains(" panicked at ")) {
        return Some(match lines.get(i + 1) {
            Some(msg) if !msg.starts_with("note:") => format!("{} {msg}", lines[i]),
            _ => lines[i].clone(),
        });
    }
    lines
        .iter()
        .rev()
        .find(|l| !l.trim().is_empty() && !l.starts_with("note:"))
        .cloned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(text: &str) -> Vec<String> {
        let mut t = Tail::default();
        t.push(text.as_bytes());
        t.end_line();
        t.lines.into_iter().collect()
    }

    #[test]
    fn the_childs_own_error_line_is_picked() {
        let l = lines("starting\nreplay: recording /x: not found\n[W] later noise\n");
        assert_eq!(
            reason(&l, &["replay"]).as_deref(),
            Some("replay: recording /x: not found")
        );
        let panic = lines(
            "thread 'main' panicked at src/main.rs:3:5:\nboom\nnote: run with `RUST_BACKTRACE=1`\n",
        );
        assert_eq!(
            reason(&panic, &["estimator"]).as_deref(),
            Some("thread 'main' panicked at src/main.rs:3:5: boom")
        );
        let other = lines("something broke\nnote: a hint\n");
        assert_eq!(reason(&other, &["x"]).as_deref(), Some("something broke"));
        assert_eq!(reason(&[], &["x"]), None);
    }

    #[test]
    fn progress_lines_and_long_lines_stay_bounded() {
        let mut t = Tail::default();
        for i in 0..100 {
            t.push(format!("\r{i}%").as_bytes());
        }
        t.push(&[b'x'; 5000]);
        t.end_line();
        assert_eq!(t.lines.len(), KEEP_LINES);
        assert_eq!(t.lines.back().map(String::len), Some(MAX_LINE));
    }
}
