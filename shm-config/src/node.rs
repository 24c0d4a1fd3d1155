//! What every process of the set does before its real work: read the system config
//! (or the embedded default), apply the `--prefix` override, and on a setup error say
//! it in one line and exit with [`crate::EXIT_SETUP`], which the launcher does not
//! restart (restarting cannot mend a bad config or a missing file).

use std::fmt::Display;
use std::path::Path;

use crate::config::{ConfigError, SystemConfig};
use crate::names::Prefix;

/// The config at `path` (the embedded default without one) and the set's prefix
/// (`prefix` when given, else the config's).
pub fn load(
    path: Option<&Path>,
    prefix: Option<Prefix>,
) -> Result<(SystemConfig, Prefix), ConfigError> {
    let cfg = match path {
        Some(p) => SystemConfig::load(p)?,
        None => SystemConfig::embedded_default(),
    };
    let prefix = prefix.unwrap_or_else(|| cfg.prefix());
    Ok((cfg, prefix))
}

/// The value, or: print `who: error` and exit with [`crate::EXIT_SETUP`].
pub fn or_setup_exit<T, E: Display>(who: &str, result: Result<T, E>) -> T {
    match result {
        Ok(v) => v,
        Err(e) => {
            eprintln!("{who}: {e}");
            std::process::exit(i32::from(crate::EXIT_SETUP));
        }
    }
}
