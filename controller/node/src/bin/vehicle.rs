//! `vehicle`: the simulated quadrotor (PX4 x500 figures) and its moving carrier, in
//! real time, in place of a real vehicle and motion-capture system.
//!
//! Tracks the controller's attitude and thrust commands through a PX4-like inner
//! loop, publishes the camera pose for `synth live --follow-vehicle`, and sends Vicon
//! Tracker datagrams of the vehicle and carrier to the bridge. Exits 0 once the
//! vehicle has rested on what it landed on (which ends the process set).

use std::path::PathBuf;

use clap::Parser;
use shm_config::{node, Prefix};

#[derive(Parser)]
#[command(
    about = "The simulated vehicle and carrier, in real time",
    after_help = "The world (airframe, autopilot gains, carrier, wind, start) is the config's [vehicle.world].\nExample:\n  vehicle --config config/flight-moving.toml"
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
        node::or_setup_exit("vehicle", node::load(cli.config.as_deref(), cli.prefix));
    shm_config::sched::apply(&cfg.realtime, "vehicle");
    let o = controller_node::vehicle::run(&cfg, &prefix)?;
    let end = match (&o.touchdown, o.interrupted) {
        (_, true) => "stopped",
        (Some(_), _) if o.landed_on_surface => "landed on the surface",
        (Some(_), _) => "landed OFF the surface",
        (None, _) => "did not land",
    };
    println!(
        "vehicle: {end} after {:.1} s; {} commands ({} unusable), {} Vicon datagrams",
        o.flight_s, o.commands, o.bad_commands, o.vicon_sent
    );
    Ok(())
}
