//! `estimator offline` (placeholder until its owner lands it).

/// Arguments of `estimator offline`.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`estimator offline` is not built yet")
}
