//! An MCAP writer for ROS2 CDR messages (the `mcap` crate; zstd chunks), with each topic's
//! `ros2msg` schema so that ROS2 tools and Foxglove decode it.

use super::schema::Schema;
use crate::error::BagError;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Writes one MCAP file.
pub struct McapWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    sequence: u32,
}

impl McapWriter {
    /// Create `path`.
    pub fn create(path: &Path) -> Result<Self, BagError> {
        let err = |m: String| BagError::Write {
            path: path.to_path_buf(),
            message: m,
        };
        let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| err(e.to_string()))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            sequence: 0,
        })
    }

    fn err(&self, e: mcap::McapError) -> BagError {
        BagError::Write {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    /// Declare a topic; its channel id.
    pub fn add_topic(&mut self, topic: &str, schema: Schema) -> Result<u16, BagError> {
        let id = self
            .writer
            .add_schema(
                schema.ros2_name,
                "ros2msg",
                schema.ros2_definition.as_bytes(),
            )
            .map_err(|e| self.err(e))?;
        self.writer
            .add_channel(id, topic, "cdr", &BTreeMap::new())
            .map_err(|e| self.err(e))
    }

    /// Write one CDR message logged at `time_ns` (not negative).
    pub fn write(&mut self, channel: u16, time_ns: i64, data: &[u8]) -> Result<(), BagError> {
        let t = u64::try_from(time_ns).map_err(|_| BagError::Write {
            path: self.path.clone(),
            message: format!("a log time of {time_ns} ns: MCAP times cannot be negative"),
        })?;
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: t,
            publish_time: t,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.err(e))
    }

    /// Write the summary and close.
    pub fn finish(mut self) -> Result<(), BagError> {
        self.writer.finish().map_err(|e| self.err(e))?;
        Ok(())
    }
}
