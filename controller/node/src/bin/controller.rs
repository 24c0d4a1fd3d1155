//! `controller`: the landing controller of the process set.
//!
//! Subscribes to the estimator's poses, the references (bridge) and the carrier;
//! publishes a `ControlCommand` after every pose and at `controller.rate_hz` (attitude
//! and thrust for the autopilot, with the setpoints and the capture stamp of the pose
//! it came from), and talks MAVLink to a real autopilot when `[controller.mavlink]` is
//! set. The launcher starts it when `[controller] enabled = true`.

use clap::Parser;

#[derive(Parser)]
#[command(
    about = "The landing controller: poses of the camera in the target frame in, attitude and thrust commands out",
    after_help = "Examples:\n  controller --config config/flight-moving.toml      # as the launcher runs it\n  groundstation demo                                  # the whole loop, simulated"
)]
struct Cli {
    #[command(flatten)]
    node: controller_node::args::NodeArgs,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let (cfg, prefix) = cli.node.setup("controller");
    let s = controller_node::pilot::run(&cfg, &prefix)?;
    eprintln!(
        "controller: {} poses ({} valid), {} references, {} carrier reports ({} refused), {} commands",
        s.poses, s.valid, s.references, s.carrier_reports, s.carrier_refused, s.commands
    );
    Ok(())
}
