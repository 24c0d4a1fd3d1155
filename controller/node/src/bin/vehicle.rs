//! `vehicle`: the simulated quadrotor (PX4 x500 figures) and its moving carrier, in
//! real time, in place of a real vehicle and motion-capture system.
//!
//! Tracks the controller's attitude and thrust commands through a PX4-like inner
//! loop, publishes the camera pose for `synth live --follow-vehicle`, and sends Vicon
//! Tracker datagrams of the vehicle and carrier to the bridge. Exits 0 once the
//! vehicle has rested on what it landed on (which ends the process set).

use clap::Parser;

#[derive(Parser)]
#[command(
    about = "The simulated vehicle and carrier, in real time",
    after_help = "The world (airframe, autopilot gains, carrier, wind, start) is the config's [vehicle.world].\nExample:\n  vehicle --config config/flight-moving.toml"
)]
struct Cli {
    #[command(flatten)]
    node: controller_node::args::NodeArgs,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let (cfg, prefix) = cli.node.setup("vehicle");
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
