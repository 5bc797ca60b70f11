//! The pipeline: the only place that knows every stage. Each function reads files, runs the
//! stages in order (io -> sync -> handeye) and returns plain results; commands print them.

pub mod demo;
pub mod handeye;
pub mod odometry;
pub mod result;
pub mod simulate;
