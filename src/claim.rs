//! The claim on a prefix: one process set per prefix at a time, atomically.
//!
//! Two launchers started together on one prefix both passed the old check of the
//! live iceoryx2 nodes (neither had a node yet), and both ran, each estimator taking
//! both sources' frames. The claim is an exclusive `flock` on a lock file named
//! after the prefix, taken before anything is started and held for the set's life:
//! the kernel makes taking it atomic, and releases it when its holder dies however
//! it dies, so a killed launcher never leaves the prefix claimed. The pid written
//! into the file is only for the message of the launcher that is refused.
//!
//! The file lives in /dev/shm, beside the shared memory it guards: two launchers
//! that can collide there are exactly the ones that see the same lock file, whatever
//! their `TMPDIR` or `XDG_RUNTIME_DIR`.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use shm_config::Prefix;

/// Where the lock files are: /dev/shm (see the module doc), else the temp dir.
fn lock_dir() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        shm.to_path_buf()
    } else {
        std::env::temp_dir()
    }
}

/// The lock file of `prefix`.
pub fn lock_path(prefix: &Prefix) -> PathBuf {
    lock_dir().join(format!("groundstation-{prefix}.lock"))
}

/// Where the launcher of `prefix` writes the effective config every child reads.
pub fn config_path(prefix: &Prefix, pid: u32) -> PathBuf {
    std::env::temp_dir().join(format!("groundstation-{prefix}-{pid}.toml"))
}

/// Whether `name` is the file name of an effective config of `prefix`
/// (`groundstation-<prefix>-<pid>.toml`). Unambiguous: a prefix followed by `-`
/// and digits only is never another prefix's config (the rest would hold a `-`).
fn is_config_of(name: &str, prefix: &Prefix) -> bool {
    name.strip_prefix("groundstation-")
        .and_then(|r| r.strip_prefix(prefix.as_str()))
        .and_then(|r| r.strip_prefix('-'))
        .and_then(|r| r.strip_suffix(".toml"))
        .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}

/// The held claim on a prefix; released (and its file removed) on drop.
#[derive(Debug)]
pub struct Claim {
    /// Holds the lock: closing it (on drop, or by the kernel when the process
    /// dies) releases the claim.
    _lock: File,
    path: PathBuf,
    prefix: Prefix,
}

impl Claim {
    /// Claims `prefix`, or fails at once naming the launcher that holds it.
    pub fn take(prefix: &Prefix) -> anyhow::Result<Self> {
        let path = lock_path(prefix);
        // A holder removes the file as it leaves: a lock taken on the file it just
        // removed claims nothing, so open and lock again (a few times at most: each
        // retry means another launcher came and went meanwhile).
        for _ in 0..20 {
            let mut file = open(&path)?;
            // SAFETY: flock(2) on a descriptor this function owns.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    anyhow::bail!(
                        "prefix `{prefix}` is in use by groundstation {}; stop it or pick another --prefix",
                        holder(&mut file)
                    );
                }
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
            if !same_file(&file, &path) {
                continue;
            }
            // Only for the message of a launcher refused; failing to write it is no
            // reason not to run.
            let _ = file
                .set_len(0)
                .and_then(|()| writeln!(file, "{}", std::process::id()));
            return Ok(Self {
                _lock: file,
                path,
                prefix: prefix.clone(),
            });
        }
        anyhow::bail!(
            "cannot claim prefix `{prefix}`: {} keeps being replaced",
            path.display()
        )
    }

    /// Removes the effective configs of earlier launchers of this prefix, left in
    /// the temp dir by a launcher that was killed; returns how many. Safe only
    /// because the claim is held: no other launcher of the prefix is alive.
    pub fn remove_stale_configs(&self) -> usize {
        let own = config_path(&self.prefix, std::process::id());
        let Some(dir) = own.parent() else { return 0 };
        let Ok(entries) = std::fs::read_dir(dir) else {
            return 0;
        };
        entries
            .flatten()
            .filter(|e| {
                e.file_name()
                    .to_str()
                    .is_some_and(|n| is_config_of(n, &self.prefix))
            })
            .filter(|e| e.path() != own)
            .filter(|e| std::fs::remove_file(e.path()).is_ok())
            .count()
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        // Removed while still locked; the lock goes with the descriptor just after.
        // A launcher that opened the file meanwhile sees it was removed and retries.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Opens (creating) the lock file; read-only when another user created it (flock
/// needs no write access).
fn open(path: &Path) -> anyhow::Result<File> {
    let rw = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o644)
        .open(path);
    match rw {
        Ok(f) => Ok(f),
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
            File::open(path).with_context(|| format!("opening the prefix lock {}", path.display()))
        }
        Err(e) => Err(e).with_context(|| format!("opening the prefix lock {}", path.display())),
    }
}

/// Whether the open `file` is still the one at `path` (not removed or replaced).
fn same_file(file: &File, path: &Path) -> bool {
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// "pid N" of the holder, from its lock file. The holder writes it just after
/// taking the lock, so an empty file is read again a few times first.
fn holder(file: &mut File) -> String {
    for _ in 0..50 {
        let mut text = String::new();
        let read = file
            .seek(SeekFrom::Start(0))
            .and_then(|_| file.read_to_string(&mut text));
        if let (Ok(_), Ok(pid)) = (read, text.trim().parse::<u32>()) {
            return format!("pid {pid}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    "(pid unknown)".into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claimed_prefix_is_refused_naming_the_holder_and_free_once_released() {
        let prefix = shm_config::testing::unique_prefix("gsu", "claim");
        let first = Claim::take(&prefix).expect("first claim");
        let path = lock_path(&prefix);
        assert!(path.is_file());
        // flock conflicts between two open files even within one process.
        let err = Claim::take(&prefix).expect_err("second claim").to_string();
        let want = format!(
            "prefix `{prefix}` is in use by groundstation pid {}",
            std::process::id()
        );
        assert!(err.contains(&want), "{err}");
        drop(first);
        assert!(!path.exists(), "lock file left behind");
        let again = Claim::take(&prefix).expect("claim after release");
        drop(again);
        assert!(!path.exists(), "lock file left behind");
    }

    #[test]
    fn a_lock_file_left_by_a_dead_holder_does_not_block() {
        let prefix = shm_config::testing::unique_prefix("gsu", "stale");
        let path = lock_path(&prefix);
        // What a SIGKILLed launcher leaves: the file with its pid, no lock.
        std::fs::write(&path, "4194999\n").unwrap();
        let claim = Claim::take(&prefix).expect("claim over a stale file");
        drop(claim);
        assert!(!path.exists());
    }

    #[test]
    fn stale_configs_of_the_prefix_only_are_removed() {
        let prefix = shm_config::testing::unique_prefix("gsu", "cfg");
        let other = Prefix::new(&format!("{prefix}-1")).unwrap();
        let stale = config_path(&prefix, 4194999);
        let own = config_path(&prefix, std::process::id());
        let others = config_path(&other, 4194999);
        for p in [&stale, &own, &others] {
            std::fs::write(p, "").unwrap();
        }
        let claim = Claim::take(&prefix).unwrap();
        assert_eq!(claim.remove_stale_configs(), 1);
        assert!(!stale.exists());
        assert!(own.exists() && others.exists());
        for p in [&own, &others] {
            std::fs::remove_file(p).unwrap();
        }
        assert!(is_config_of(
            "groundstation-gs-12.toml",
            &Prefix::new("gs").unwrap()
        ));
        for name in [
            "groundstation-gs-1-12.toml",
            "groundstation-gs-.toml",
            "groundstation-gsx-1.toml",
        ] {
            assert!(!is_config_of(name, &Prefix::new("gs").unwrap()), "{name}");
        }
    }
}
