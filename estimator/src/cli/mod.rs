//! One module per subcommand of the `estimator` binary.

pub mod calibrate;
pub mod offline;
pub mod run;
pub mod score;
