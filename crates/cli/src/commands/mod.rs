//! One module per subcommand: parse arguments, call the pipeline, print.

pub mod demo;
pub mod handeye;
pub mod odometry;
pub mod simulate;
