//! The command line every process of this package takes: the set's config and prefix.

use std::path::PathBuf;

use shm_config::{node, Prefix, SystemConfig};

/// `--config FILE --prefix P`, as the launcher passes them.
#[derive(clap::Args, Debug, Clone)]
pub struct NodeArgs {
    /// System config (TOML); default: the embedded one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    pub prefix: Option<Prefix>,
}

impl NodeArgs {
    /// The config and prefix, or exit 2 with one line naming the problem; then the
    /// real-time scheduling of the config for `who`.
    pub fn setup(&self, who: &str) -> (SystemConfig, Prefix) {
        let loaded = node::load(self.config.as_deref(), self.prefix.clone());
        let (cfg, prefix) = node::or_setup_exit(who, loaded);
        shm_config::sched::apply(&cfg.realtime, who);
        (cfg, prefix)
    }
}
