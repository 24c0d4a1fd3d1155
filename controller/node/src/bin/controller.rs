//! `controller`: the landing controller of the process set.
//!
//! Subscribes to the estimator's poses, the references (bridge) and the carrier;
//! publishes a `ControlCommand` after every pose and at `controller.rate_hz` (attitude
//! and thrust for the autopilot, with the setpoints and the capture stamp of the pose
//! it came from), and talks MAVLink to a real autopilot when `[controller.mavlink]` is
//! set. The launcher starts it when `[controller] enabled = true`.

use std::path::PathBuf;

use clap::Parser;
use shm_config::{node, Prefix};

#[derive(Parser)]
#[command(
    about = "The landing controller: poses of the camera in the target frame in, attitude and thrust commands out",
    after_help = "Examples:\n  controller --config config/flight-moving.toml      # as the launcher runs it\n  groundstation demo                                  # the whole loop, simulated"
)]
struct Cli {
    /// System config (TOML); default: the embedded one.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let (cfg, prefix) =
        node::or_setup_exit("controller", node::load(cli.config.as_deref(), cli.prefix));
    shm_config::sched::apply(&cfg.realtime, "controller");
    let s = controller_node::pilot::run(&cfg, &prefix)?;
    eprintln!(
        "controller: {} poses ({} valid), {} references, {} carrier reports ({} refused), {} commands",
        s.poses, s.valid, s.references, s.carrier_reports, s.carrier_refused, s.commands
    );
    Ok(())
}
