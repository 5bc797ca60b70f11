//! Recordings as sources: a bag topic of point clouds as a [`ScanSource`] for the odometry
//! ([`BagScans`]), and a bag topic of poses as a trajectory ([`bag_trajectory`]).
//!
//! The scans are streamed: opening reads the topic once for its stamps (each message's
//! header, or its record time with [`StampSource::Receive`]); reading scan k continues the
//! stream from where the last read stopped (the odometry reads in order, twice with the
//! second deskewing pass), so memory holds one message and a small window of messages whose
//! stamps came out of file order.

use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use lidarcal_bag::decode::{geometry, livox, pointcloud2, seconds, MsgReader};
use lidarcal_bag::{normalise_type, Bag, Message, Messages, Topic};
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::Trajectory;
use lidarcal_odometry::{ReadScan, ScanReadError, ScanSource};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Which time stamps a message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StampSource {
    /// The message's `header.stamp` (the driver's time of the data).
    #[default]
    Header,
    /// When the recorder received it (the bag's record time, MCAP's log time).
    Receive,
}

/// The kinds of scan message read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ScanKind {
    PointCloud2,
    Livox,
}

fn scan_kind(t: &Topic) -> Option<ScanKind> {
    match normalise_type(&t.msg_type).as_str() {
        "sensor_msgs/PointCloud2" => Some(ScanKind::PointCloud2),
        "livox_ros_driver2/CustomMsg" | "livox_ros_driver/CustomMsg" => Some(ScanKind::Livox),
        _ => None,
    }
}

/// The stream position reached and the messages read ahead of their turn.
struct Cursor {
    stream: Option<Messages>,
    /// Index (among the topic's messages in file order) of the next message the stream gives.
    next: usize,
    ahead: BTreeMap<usize, Message>,
}

/// Messages kept that were read before their turn (stamps out of file order); beyond this
/// the stream is restarted for them instead.
const AHEAD_LIMIT: usize = 32;

/// A topic of point clouds (`sensor_msgs/PointCloud2`, Livox `CustomMsg`) of one recording.
pub struct BagScans {
    bag: Bag,
    topic: Topic,
    kind: ScanKind,
    /// Stamps in time order [s].
    stamps_s: Vec<f64>,
    /// For scan k, its message's index in file order.
    order: Vec<usize>,
    cursor: Mutex<Cursor>,
    /// What opening found (duplicates, unreadable headers, damage).
    pub diagnostics: Diagnostics,
}

impl BagScans {
    /// Open `topic` of the recording at `path`.
    pub fn open(path: &Path, topic: &str, stamps: StampSource) -> Result<Self, PipelineError> {
        let bag = Bag::open(path)?;
        let t = bag.require_topic(topic)?;
        let kind = scan_kind(&t).ok_or_else(|| {
            PipelineError::Input(format!(
                "{}: topic '{topic}' is {}, not point clouds (sensor_msgs/PointCloud2 or livox_ros_driver2/CustomMsg): `lidarcal info {}` lists the topics",
                path.display(),
                t.msg_type,
                path.display()
            ))
        })?;
        let mut diagnostics = Diagnostics::default();
        diagnostics.extend_reports(bag.notes());
        let mut found: Vec<(i64, usize)> = Vec::new();
        let mut bad_header = 0usize;
        let mut first_bad = None;
        for (k, m) in bag.messages(Some(&[topic.to_string()]))?.enumerate() {
            let m = match m {
                Ok(m) => m,
                Err(e) if found.is_empty() && bad_header == 0 => {
                    return Err(PipelineError::Input(format!(
                        "{}:{topic}: damage before the topic's first message: {e}",
                        path.display()
                    )));
                }
                Err(e) => {
                    let kind = Kind::DamagedPartWay {
                        error: e.to_string(),
                        kept: found.len(),
                        what: "messages",
                    };
                    diagnostics.push(1, kind);
                    break;
                }
            };
            let stamp = match stamps {
                StampSource::Receive => Ok(m.log_time_ns),
                StampSource::Header => MsgReader::new(&m.data, m.topic.encoding)
                    .and_then(|mut r| r.header())
                    .map(|h| h.stamp_ns),
            };
            match stamp {
                Ok(s) => found.push((s, k)),
                Err(e) => {
                    bad_header += 1;
                    first_bad.get_or_insert(format!("message {k}: {e}"));
                }
            }
        }
        if let Some(first) = first_bad {
            let kind = Kind::Undecodable {
                source: format!("{}:{topic}", path.display()),
                what: "without a readable header",
                first,
            };
            diagnostics.push(bad_header, kind);
        }
        let sorted = found.windows(2).all(|w| w[0].0 <= w[1].0);
        if !sorted {
            let source = format!("{}:{topic}", path.display());
            diagnostics.push(1, Kind::StampsOutOfOrder { source });
        }
        found.sort_by_key(|&(s, k)| (s, k));
        let before = found.len();
        found.dedup_by_key(|(s, _)| *s);
        let dups = before - found.len();
        if dups > 0 {
            let kind = Kind::RepeatedStamps {
                source: format!("{}:{topic}", path.display()),
                what: "messages repeat the stamp of the one before and were skipped",
            };
            diagnostics.push(dups, kind);
        }
        Ok(Self {
            bag,
            topic: t,
            kind,
            stamps_s: found.iter().map(|&(s, _)| seconds(s)).collect(),
            order: found.iter().map(|&(_, k)| k).collect(),
            cursor: Mutex::new(Cursor {
                stream: None,
                next: 0,
                ahead: BTreeMap::new(),
            }),
            diagnostics,
        })
    }

    /// The recording's path.
    pub fn path(&self) -> &Path {
        self.bag.path()
    }

    fn message(&self, target: usize) -> Result<Message, ScanReadError> {
        let mut c = self.cursor.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(m) = c.ahead.remove(&target) {
            return Ok(m);
        }
        if c.stream.is_none() || c.next > target {
            c.stream = Some(
                self.bag
                    .messages(Some(std::slice::from_ref(&self.topic.name)))?,
            );
            c.next = 0;
            c.ahead.clear();
        }
        loop {
            let k = c.next;
            let m = c.stream.as_mut().and_then(|s| s.next()).ok_or_else(|| {
                format!(
                    "{}: the stream ended before message {target} of '{}'",
                    self.path().display(),
                    self.topic.name
                )
            })??;
            c.next += 1;
            if k == target {
                return Ok(m);
            }
            // A message passed on the way comes later in stamp order: keep a few for their
            // turn (beyond that, their turn restarts the stream).
            if c.ahead.len() < AHEAD_LIMIT {
                c.ahead.insert(k, m);
            }
        }
    }
}

impl ScanSource for BagScans {
    fn len(&self) -> usize {
        self.order.len()
    }

    fn reads_any_scan_cheaply(&self) -> bool {
        false
    }

    fn stamp_s(&self, k: usize) -> f64 {
        self.stamps_s[k]
    }

    fn name(&self, k: usize) -> String {
        format!(
            "{}:{} message {}",
            self.path().display(),
            self.topic.name,
            self.order[k]
        )
    }

    fn read(&self, k: usize) -> Result<ReadScan, ScanReadError> {
        let m = self.message(self.order[k])?;
        let named = |e: lidarcal_bag::DecodeError| -> ScanReadError {
            format!("{}: {e}", self.name(k)).into()
        };
        let mut r = MsgReader::new(&m.data, m.topic.encoding).map_err(named)?;
        match self.kind {
            ScanKind::PointCloud2 => {
                let msg = pointcloud2::parse(&mut r).map_err(named)?;
                let (cloud, report) = msg.to_cloud().map_err(named)?;
                Ok(ReadScan {
                    cloud,
                    non_finite_dropped: report.non_finite_dropped,
                })
            }
            ScanKind::Livox => {
                let msg = livox::parse(&mut r).map_err(named)?;
                Ok(ReadScan {
                    cloud: msg.cloud,
                    non_finite_dropped: msg.non_finite_dropped,
                })
            }
        }
    }
}

/// The trajectory on a topic of poses (`nav_msgs/Odometry`, `geometry_msgs/PoseStamped`,
/// `PoseWithCovarianceStamped`), stamped by `stamps`; unreadable messages are skipped with
/// a count, unsorted stamps sorted, repeated ones dropped.
pub fn bag_trajectory(
    path: &Path,
    topic: &str,
    stamps: StampSource,
    diagnostics: &mut Diagnostics,
) -> Result<Trajectory, PipelineError> {
    let bag = Bag::open(path)?;
    let t = bag.require_topic(topic)?;
    let ty = normalise_type(&t.msg_type);
    if !geometry::POSE_TYPES[..3].contains(&ty.as_str()) {
        return Err(PipelineError::Input(format!(
            "{}: topic '{topic}' is {}; a trajectory topic is nav_msgs/Odometry, geometry_msgs/PoseStamped or PoseWithCovarianceStamped (`lidarcal info {}` lists the topics)",
            path.display(),
            t.msg_type,
            path.display()
        )));
    }
    let mut poses = Vec::new();
    let (mut bad, mut first_bad) = (0usize, None);
    diagnostics.extend_reports(bag.notes());
    for (k, m) in bag.messages(Some(&[topic.to_string()]))?.enumerate() {
        let m = match m {
            Ok(m) => m,
            Err(e) if poses.is_empty() && bad == 0 => {
                return Err(PipelineError::Input(format!(
                    "{}:{topic}: damage before the topic's first message: {e}",
                    path.display()
                )));
            }
            Err(e) => {
                let kind = Kind::DamagedPartWay {
                    error: e.to_string(),
                    kept: poses.len(),
                    what: "poses",
                };
                diagnostics.push(1, kind);
                break;
            }
        };
        let decoded = MsgReader::new(&m.data, m.topic.encoding).and_then(|mut r| {
            geometry::poses(&mut r, &m.topic.msg_type).unwrap_or_else(|| unreachable!())
        });
        match decoded {
            Ok(ps) => {
                for p in ps {
                    let stamp_ns = match stamps {
                        StampSource::Header => p.header.stamp_ns,
                        StampSource::Receive => m.log_time_ns,
                    };
                    poses.push(StampedPose {
                        t_s: seconds(stamp_ns),
                        world_from_sensor: p.pose,
                    });
                }
            }
            Err(e) => {
                bad += 1;
                first_bad.get_or_insert(format!("message {k}: {e}"));
            }
        }
    }
    if let Some(first) = first_bad {
        let kind = Kind::Undecodable {
            source: format!("{}:{topic}", path.display()),
            what: "could not be decoded and were",
            first,
        };
        diagnostics.push(bad, kind);
    }
    let (traj, report) = Trajectory::from_unsorted(poses);
    if let Some(text) = report.out_of_order() {
        let kind = Kind::TrajectoryOrder {
            source: format!("{}:{topic}", path.display()),
            text,
        };
        diagnostics.push(1, kind);
    }
    if report.duplicates_dropped > 0 {
        let n = report.duplicates_dropped;
        let kind = Kind::RepeatedStamps {
            source: format!("{}:{topic}", path.display()),
            what: "poses repeat an earlier stamp and were dropped",
        };
        diagnostics.push(n, kind);
    }
    Ok(traj)
}

/// A `PATH:/topic` source, when PATH exists and is a recording.
pub fn split_source(spec: &str) -> Option<(PathBuf, String)> {
    lidarcal_bag::split_source(spec)
}

/// What decoding a whole topic of point clouds gave ([`decode_all`]).
#[derive(Clone, Debug, Default)]
pub struct DecodeStats {
    /// Messages decoded.
    pub messages: usize,
    /// Points kept.
    pub points: usize,
    /// Points with a non-finite coordinate dropped.
    pub non_finite: usize,
    /// Bytes of the messages.
    pub bytes: usize,
    /// Where the recording was damaged, if it was.
    pub damage: Option<String>,
}

/// Decode every message of a topic of point clouds, streamed, one at a time (the path the
/// odometry's reads take); a message that does not decode is an error naming it.
pub fn decode_all(bag: &Bag, topic: &Topic) -> Result<DecodeStats, PipelineError> {
    let kind = scan_kind(topic).ok_or_else(|| {
        PipelineError::Input(format!(
            "{}: topic '{}' is {}, not point clouds",
            bag.path().display(),
            topic.name,
            topic.msg_type
        ))
    })?;
    let mut stats = DecodeStats::default();
    for (k, m) in bag
        .messages(Some(std::slice::from_ref(&topic.name)))?
        .enumerate()
    {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                stats.damage = Some(e.to_string());
                break;
            }
        };
        let named = |e: lidarcal_bag::DecodeError| {
            PipelineError::Bag(lidarcal_bag::BagError::Decode {
                path: bag.path().to_path_buf(),
                topic: topic.name.clone(),
                index: k,
                msg_type: topic.msg_type.clone(),
                source: e,
            })
        };
        let mut r = MsgReader::new(&m.data, m.topic.encoding).map_err(named)?;
        let (n, bad) = match kind {
            ScanKind::PointCloud2 => {
                let (cloud, report) = pointcloud2::parse(&mut r)
                    .and_then(|msg| msg.to_cloud())
                    .map_err(named)?;
                (cloud.len(), report.non_finite_dropped)
            }
            ScanKind::Livox => {
                let msg = livox::parse(&mut r).map_err(named)?;
                (msg.cloud.len(), msg.non_finite_dropped)
            }
        };
        stats.messages += 1;
        stats.points += n;
        stats.non_finite += bad;
        stats.bytes += m.data.len();
    }
    Ok(stats)
}

/// The static transforms of a recording (`/tf_static`), as a tree of frames.
#[derive(Clone, Debug, Default)]
pub struct StaticTransforms {
    /// Where they came from.
    pub origin: String,
    /// `(parent, child, parent_from_child)`.
    pub edges: Vec<(String, String, lidarcal_core::Pose)>,
}

impl StaticTransforms {
    /// `parent_from_child` through the tree (up and down any chain), `None` when the two
    /// frames are not connected.
    pub fn lookup(&self, parent: &str, child: &str) -> Option<lidarcal_core::Pose> {
        let strip = |f: &str| f.trim_start_matches('/').to_string();
        let (parent, child) = (strip(parent), strip(child));
        // Breadth first from `parent`, carrying parent_from_frame.
        let mut seen: Vec<(String, lidarcal_core::Pose)> =
            vec![(parent.clone(), lidarcal_core::Pose::identity())];
        let mut k = 0;
        while k < seen.len() {
            let (frame, p_from_f) = seen[k].clone();
            if frame == child {
                return Some(p_from_f);
            }
            for (a, b, a_from_b) in &self.edges {
                let (a, b) = (strip(a), strip(b));
                let next = if a == frame {
                    Some((b, p_from_f * a_from_b))
                } else if b == frame {
                    Some((a, p_from_f * a_from_b.inverse()))
                } else {
                    None
                };
                if let Some((f, pose)) = next {
                    if !seen.iter().any(|(s, _)| *s == f) {
                        seen.push((f, pose));
                    }
                }
            }
            k += 1;
        }
        None
    }
}

/// The `/tf_static` transforms of the recording at `path` (every message of every
/// `tf2_msgs/TFMessage` topic named `tf_static`), `None` when it has none.
pub fn static_transforms(path: &Path) -> Result<Option<StaticTransforms>, PipelineError> {
    let bag = Bag::open(path)?;
    let topics: Vec<String> = bag
        .topics()?
        .into_iter()
        .filter(|t| {
            t.name.trim_start_matches('/') == "tf_static"
                && normalise_type(&t.msg_type) == "tf2_msgs/TFMessage"
        })
        .map(|t| t.name)
        .collect();
    if topics.is_empty() {
        return Ok(None);
    }
    let mut out = StaticTransforms {
        origin: format!("{}:{}", path.display(), topics[0]),
        edges: Vec::new(),
    };
    for m in bag.messages(Some(&topics))? {
        let m = m?;
        let mut r = MsgReader::new(&m.data, m.topic.encoding).map_err(|e| {
            PipelineError::Input(format!("{}: a tf_static message: {e}", path.display()))
        })?;
        let poses = geometry::tf_message(&mut r).map_err(|e| {
            PipelineError::Input(format!("{}: a tf_static message: {e}", path.display()))
        })?;
        for p in poses {
            out.edges
                .push((p.header.frame_id, p.child_frame_id, p.pose));
        }
    }
    Ok(Some(out))
}

/// The `header.frame_id` of the first message of a topic, if it has one.
pub fn frame_of(path: &Path, topic: &str) -> Result<Option<String>, PipelineError> {
    let bag = Bag::open(path)?;
    let Some(m) = bag.messages(Some(&[topic.to_string()]))?.next() else {
        return Ok(None);
    };
    let m = m?;
    Ok(MsgReader::new(&m.data, m.topic.encoding)
        .and_then(|mut r| r.header())
        .ok()
        .map(|h| h.frame_id)
        .filter(|f| !f.is_empty()))
}
