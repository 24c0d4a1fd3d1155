//! The sibling executables of the launcher (same directory as its own executable).

use std::path::{Path, PathBuf};

/// The directory holding the launcher, where `cargo build --release --workspace`
/// puts every binary of the workspace.
pub fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()
        .map_err(|e| anyhow::anyhow!("cannot locate the groundstation executable: {e}"))?;
    Ok(exe
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".")))
}

/// The sibling `name`, or an error telling how to build it.
pub fn require(name: &str) -> anyhow::Result<PathBuf> {
    let dir = bin_dir()?;
    let path = dir.join(name);
    if path.is_file() {
        Ok(path)
    } else {
        anyhow::bail!(
            "`{name}` not found next to the launcher in {}: run `cargo build --release --workspace` first",
            dir.display()
        )
    }
}

/// The sibling `name` if it was built.
pub fn optional(name: &str) -> Option<PathBuf> {
    let path = bin_dir().ok()?.join(name);
    path.is_file().then_some(path)
}
