//! Writing recordings: ROS1 bags ([`Ros1Writer`]) and MCAP files with ROS2 CDR messages
//! ([`McapWriter`]), and the messages `lidarcal simulate` writes ([`encode`]).

pub mod encode;
mod mcap_writer;
mod ros1_writer;
pub mod schema;

pub use mcap_writer::McapWriter;
pub use ros1_writer::Ros1Writer;
