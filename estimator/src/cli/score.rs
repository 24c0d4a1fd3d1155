//! `estimator score` (placeholder until its owner lands it).

/// Arguments of `estimator score`.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`estimator score` is not built yet")
}
