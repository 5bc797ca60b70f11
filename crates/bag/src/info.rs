//! What a recording holds: topics, types, counts, rates, time range, and which topics
//! lidarcal can use (`lidarcal info`).

use crate::error::BagError;
use crate::{normalise_type, Bag};

/// One topic's facts.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicInfo {
    /// Its name.
    pub name: String,
    /// Its type as the file spells it.
    pub msg_type: String,
    /// Messages read.
    pub count: usize,
    /// First and last record time [ns].
    pub span_ns: Option<(i64, i64)>,
    /// What lidarcal can do with it, `None` when nothing.
    pub usable_as: Option<&'static str>,
}

impl TopicInfo {
    /// Mean rate [Hz] from the record times.
    pub fn rate_hz(&self) -> Option<f64> {
        let (a, b) = self.span_ns?;
        (self.count > 1 && b > a).then(|| (self.count - 1) as f64 / ((b - a) as f64 * 1e-9))
    }
}

/// A recording's facts.
#[derive(Clone, Debug, PartialEq)]
pub struct BagInfo {
    /// Its topics, in the order first seen.
    pub topics: Vec<TopicInfo>,
    /// First and last record time over all topics [ns].
    pub span_ns: Option<(i64, i64)>,
    /// Where reading stopped early, and why (a damaged or truncated file): the counts are
    /// those of the messages before it.
    pub damage: Option<String>,
}

/// What lidarcal uses a message type for.
pub fn usable_as(msg_type: &str) -> Option<&'static str> {
    match normalise_type(msg_type).as_str() {
        "sensor_msgs/PointCloud2" => Some("scans (--lidar NAME=BAG:TOPIC, odometry --scans)"),
        "livox_ros_driver2/CustomMsg" | "livox_ros_driver/CustomMsg" => {
            Some("scans (Livox, --lidar NAME=BAG:TOPIC)")
        }
        "nav_msgs/Odometry"
        | "geometry_msgs/PoseStamped"
        | "geometry_msgs/PoseWithCovarianceStamped" => Some("trajectory (--lidar NAME=BAG:TOPIC)"),
        "tf2_msgs/TFMessage" => {
            Some("transforms (trajectory of one child frame; tf_static: initial guess)")
        }
        _ => None,
    }
}

/// Read the whole recording and count.
pub fn info(bag: &Bag) -> Result<BagInfo, BagError> {
    let mut out = BagInfo {
        topics: Vec::new(),
        span_ns: None,
        damage: None,
    };
    // Topics that have no messages still show (from the index or summary).
    for t in bag.topics()? {
        out.topics.push(TopicInfo {
            usable_as: usable_as(&t.msg_type),
            name: t.name,
            msg_type: t.msg_type,
            count: 0,
            span_ns: None,
        });
    }
    for m in bag.messages(None)? {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                out.damage = Some(e.to_string());
                break;
            }
        };
        let k = match out.topics.iter().position(|t| t.name == m.topic.name) {
            Some(k) => k,
            None => {
                out.topics.push(TopicInfo {
                    name: m.topic.name.clone(),
                    msg_type: m.topic.msg_type.clone(),
                    count: 0,
                    span_ns: None,
                    usable_as: usable_as(&m.topic.msg_type),
                });
                out.topics.len() - 1
            }
        };
        let t = &mut out.topics[k];
        t.count += 1;
        let s = m.log_time_ns;
        t.span_ns = Some(t.span_ns.map_or((s, s), |(a, b)| (a.min(s), b.max(s))));
        out.span_ns = Some(out.span_ns.map_or((s, s), |(a, b)| (a.min(s), b.max(s))));
    }
    Ok(out)
}
