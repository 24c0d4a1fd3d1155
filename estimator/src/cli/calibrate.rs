//! `estimator calibrate` (placeholder until its owner lands it).

/// Arguments of `estimator calibrate`.
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`estimator calibrate` is not built yet")
}
