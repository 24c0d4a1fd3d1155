//! `estimator run` keeps estimating through SIGCONT and SIGURG (a SIGSTOP/SIGCONT
//! pause, a runtime's preemption signal) and stops on SIGTERM only.

use std::process::{Command, Stdio};

#[test]
fn estimator_run_survives_sigcont_and_sigurg_and_stops_on_sigterm() {
    let prefix = shm_config::testing::unique_prefix("es", "sig");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_estimator"));
    cmd.args(["run", "--prefix", prefix.as_str()])
        .stdout(Stdio::null());
    shm_config::testing::check_stops_on_sigterm_only(cmd, &prefix, "estimator");
}
