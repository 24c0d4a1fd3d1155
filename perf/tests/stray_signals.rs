//! `perf monitor` keeps watching through SIGCONT and SIGURG and stops on SIGTERM only.

use std::process::{Command, Stdio};

#[test]
fn monitor_survives_sigcont_and_sigurg_and_stops_on_sigterm() {
    let prefix = shm_config::testing::unique_prefix("pm", "sig");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_perf"));
    cmd.args(["monitor", "--quiet", "--prefix", prefix.as_str()])
        .stdout(Stdio::null());
    shm_config::testing::check_stops_on_sigterm_only(cmd, &prefix, "perf-monitor");
}
