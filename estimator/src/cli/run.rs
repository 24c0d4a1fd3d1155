//! `estimator run` (placeholder until its owner lands it).

/// Arguments of `estimator run`.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`estimator run` is not built yet")
}
