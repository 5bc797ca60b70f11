//! Recordings as users have them, read without ROS: ROS1 bags (`.bag`), ROS2 bags (`.db3` with
//! its `metadata.yaml`, `.mcap`, or the bag folder), streamed message by message in file order
//! with memory bounded by one chunk; and the messages lidarcal uses decoded from either wire
//! format ([`decode`]). Writing: ROS1 bags and MCAP files ([`write`]).
//!
//! No I/O beyond the recording itself, no printing; damage is an error naming the file and the
//! byte, delivered after the messages before it so callers can keep them.

pub mod decode;
mod error;
pub mod info;
mod mcap_file;
mod ros1;
mod ros2;
pub mod write;

pub use decode::{Encoding, Header, MsgReader};
pub use error::{BagError, DecodeError};
pub use info::{info, BagInfo, TopicInfo};

use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A topic of a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topic {
    /// Its name (`/os_front/points`).
    pub name: String,
    /// Its message type as the file spells it (`sensor_msgs/PointCloud2`,
    /// `sensor_msgs/msg/PointCloud2`).
    pub msg_type: String,
    /// The wire format of its messages.
    pub encoding: Encoding,
}

/// One message as read from the file.
#[derive(Clone, Debug)]
pub struct Message {
    /// Its topic.
    pub topic: Arc<Topic>,
    /// When it was recorded (the bag's record time, MCAP's log time) [ns].
    pub log_time_ns: i64,
    /// Its serialised bytes.
    pub data: Vec<u8>,
}

/// Messages in file order; a damaged file yields an error after the last good message.
pub type Messages = Box<dyn Iterator<Item = Result<Message, BagError>> + Send>;

/// The container formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// ROS1 bag v2.0.
    Ros1,
    /// MCAP.
    Mcap,
    /// ROS2 SQLite (`.db3`).
    Db3,
}

/// A recording: one file, or a ROS2 bag folder of one or more storage files.
#[derive(Clone, Debug)]
pub struct Bag {
    path: PathBuf,
    files: Vec<(PathBuf, Format)>,
}

const ROS1_MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// The format of a file from its first bytes.
pub fn sniff(path: &Path) -> Result<Format, BagError> {
    use std::io::Read;
    let open = |e| BagError::Open {
        path: path.to_path_buf(),
        source: e,
    };
    let mut head = [0u8; 16];
    let mut f = std::fs::File::open(path).map_err(open)?;
    let mut n = 0;
    while n < head.len() {
        match f.read(&mut head[n..]).map_err(open)? {
            0 => break,
            k => n += k,
        }
    }
    let head = &head[..n];
    if head.starts_with(ROS1_MAGIC) {
        Ok(Format::Ros1)
    } else if head.starts_with(MCAP_MAGIC) {
        Ok(Format::Mcap)
    } else if head.starts_with(SQLITE_MAGIC) {
        Ok(Format::Db3)
    } else if head.starts_with(b"#ROSBAG V") {
        Err(BagError::format(
            path,
            Some(0),
            "only ROS1 bag version 2.0 is read (convert older bags with `rosbag fix`)",
        ))
    } else {
        Err(BagError::format(
            path,
            Some(0),
            "not a ROS1 bag, an MCAP file or a ROS2 .db3 (its first bytes are none of their signatures)",
        ))
    }
}

impl Bag {
    /// Open a `.bag`, `.mcap` or `.db3` file, or a ROS2 bag folder (its `metadata.yaml` names
    /// the storage files; without one, every `.db3` / `.mcap` in it, by name).
    pub fn open(path: &Path) -> Result<Self, BagError> {
        let files = if path.is_dir() {
            ros2::folder_files(path)?
        } else {
            vec![(path.to_path_buf(), sniff(path)?)]
        };
        Ok(Self {
            path: path.to_path_buf(),
            files,
        })
    }

    /// Where it was opened.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its storage files and their formats.
    pub fn files(&self) -> &[(PathBuf, Format)] {
        &self.files
    }

    /// Stream its messages in file order, only those of `topics` when given (a topic that
    /// never appears yields nothing: see [`Bag::topics`] to check first).
    pub fn messages(&self, topics: Option<&[String]>) -> Result<Messages, BagError> {
        let filter: Option<Arc<Vec<String>>> = topics.map(|t| Arc::new(t.to_vec()));
        let mut streams = Vec::new();
        for (file, format) in &self.files {
            streams.push((file.clone(), *format));
        }
        let mut iters = streams.into_iter();
        let first = iters.next();
        let mut current: Option<Messages> = match first {
            Some((f, k)) => Some(open_stream(&f, k, filter.clone())?),
            None => None,
        };
        Ok(Box::new(std::iter::from_fn(move || loop {
            let it = current.as_mut()?;
            match it.next() {
                Some(m) => return Some(m),
                None => match iters.next() {
                    Some((f, k)) => match open_stream(&f, k, filter.clone()) {
                        Ok(s) => current = Some(s),
                        Err(e) => {
                            current = None;
                            return Some(Err(e));
                        }
                    },
                    None => current = None,
                },
            }
        })))
    }

    /// Its topics (from the index or summary where the file has one, by reading it otherwise).
    pub fn topics(&self) -> Result<Vec<Topic>, BagError> {
        let mut out: Vec<Topic> = Vec::new();
        for (file, format) in &self.files {
            let found = match format {
                Format::Ros1 => ros1::topics(file)?,
                Format::Mcap => mcap_file::topics(file)?,
                Format::Db3 => ros2::db3_topics(file)?,
            };
            for t in found {
                if !out.iter().any(|o| o.name == t.name) {
                    out.push(t);
                }
            }
        }
        Ok(out)
    }

    /// Damage that costs no message: a ROS1 bag's index section damaged, or bytes appended
    /// after it. One sentence per file, for a warning (the messages are read in full).
    pub fn notes(&self) -> Vec<String> {
        self.files
            .iter()
            .filter(|(_, f)| *f == Format::Ros1)
            .filter_map(|(file, _)| {
                ros1::trailing_damage(file).map(|d| {
                    format!("{d} (past the last message, in the index or after it: every message is read, the index is not used)")
                })
            })
            .collect()
    }

    /// The first damage met reading every record (no message data is kept), if any: why a
    /// topic may be missing.
    pub fn damage(&self) -> Option<String> {
        let notes = self.notes();
        let streamed = match self.messages(Some(&[])) {
            Err(e) => Some(e.to_string()),
            Ok(mut messages) => messages.find_map(|m| m.err()).map(|e| e.to_string()),
        };
        streamed.or_else(|| notes.into_iter().next())
    }

    /// Check that `topic` exists: the error lists the topics there are.
    pub fn require_topic(&self, topic: &str) -> Result<Topic, BagError> {
        let topics = self.topics()?;
        topics
            .iter()
            .find(|t| t.name == topic)
            .cloned()
            .ok_or_else(|| BagError::NoTopic {
                damage: self.damage(),
                path: self.path.clone(),
                topic: topic.to_string(),
                available: if topics.is_empty() {
                    "none".into()
                } else {
                    topics
                        .iter()
                        .map(|t| format!("{} ({})", t.name, t.msg_type))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
            })
    }
}

fn open_stream(
    file: &Path,
    format: Format,
    filter: Option<Arc<Vec<String>>>,
) -> Result<Messages, BagError> {
    match format {
        Format::Ros1 => ros1::messages(file, filter),
        Format::Mcap => mcap_file::messages(file, filter),
        Format::Db3 => ros2::db3_messages(file, filter),
    }
}

/// A message type without ROS2's `/msg/` (`sensor_msgs/msg/PointCloud2` ->
/// `sensor_msgs/PointCloud2`).
pub fn normalise_type(msg_type: &str) -> String {
    msg_type.replacen("/msg/", "/", 1)
}

/// Split `run.bag:/os_front/points` (or `run.bag:groundtruth`, a ROS1 topic without its
/// slash) into the recording and the topic, when the part before the last `:` is a file or
/// folder that exists.
pub fn split_source(spec: &str) -> Option<(PathBuf, String)> {
    let k = spec.rfind(':')?;
    let (path, topic) = (&spec[..k], &spec[k + 1..]);
    let p = PathBuf::from(path);
    (!path.is_empty() && !topic.is_empty() && p.exists()).then(|| (p, topic.to_string()))
}
