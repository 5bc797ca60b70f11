//! Poses in messages: `nav_msgs/Odometry`, `geometry_msgs/PoseStamped`,
//! `geometry_msgs/PoseWithCovarianceStamped`, `tf2_msgs/TFMessage`.

use super::{Header, MsgReader};
use crate::error::DecodeError;
use lidarcal_core::{Mat6, Pose, Vec3};
use nalgebra::{Quaternion, UnitQuaternion};

/// A stamped pose from a message: `frame_from_child` (ROS's pose of the child in the header's
/// frame), with its covariance when the message has one.
#[derive(Clone, Debug)]
pub struct PoseMsg {
    /// The header (its frame is the parent).
    pub header: Header,
    /// The child frame (`child_frame_id`; empty for messages without one).
    pub child_frame_id: String,
    /// `header.frame_id _from_ child`.
    pub pose: Pose,
    /// Row-major 6x6 in ROS's order x y z rotX rotY rotZ, when the message has it.
    pub covariance: Option<Mat6>,
}

fn vector3(r: &mut MsgReader<'_>, what: &str) -> Result<Vec3, DecodeError> {
    Ok(Vec3::new(r.f64(what)?, r.f64(what)?, r.f64(what)?))
}

fn quaternion(r: &mut MsgReader<'_>) -> Result<UnitQuaternion<f64>, DecodeError> {
    let at = r.position();
    let (x, y, z, w) = (
        r.f64("orientation.x")?,
        r.f64("orientation.y")?,
        r.f64("orientation.z")?,
        r.f64("orientation.w")?,
    );
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
        return Err(DecodeError::new(
            at,
            format!("orientation ({x}, {y}, {z}, {w}) is not a unit quaternion (norm {norm})"),
        ));
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

fn pose(r: &mut MsgReader<'_>) -> Result<Pose, DecodeError> {
    let t = vector3(r, "position")?;
    let q = quaternion(r)?;
    Ok(Pose::from_parts(t.into(), q))
}

fn covariance(r: &mut MsgReader<'_>) -> Result<Mat6, DecodeError> {
    let mut m = Mat6::zeros();
    for i in 0..6 {
        for j in 0..6 {
            m[(i, j)] = r.f64("covariance")?;
        }
    }
    Ok(m)
}

/// `nav_msgs/Odometry` (its pose part).
pub fn odometry(r: &mut MsgReader<'_>) -> Result<PoseMsg, DecodeError> {
    let header = r.header()?;
    let child_frame_id = r.string("child_frame_id")?;
    let pose = pose(r)?;
    let covariance = Some(covariance(r)?);
    Ok(PoseMsg {
        header,
        child_frame_id,
        pose,
        covariance,
    })
}

/// `geometry_msgs/PoseStamped`.
pub fn pose_stamped(r: &mut MsgReader<'_>) -> Result<PoseMsg, DecodeError> {
    let header = r.header()?;
    let pose = pose(r)?;
    Ok(PoseMsg {
        header,
        child_frame_id: String::new(),
        pose,
        covariance: None,
    })
}

/// `geometry_msgs/PoseWithCovarianceStamped`.
pub fn pose_with_covariance_stamped(r: &mut MsgReader<'_>) -> Result<PoseMsg, DecodeError> {
    let header = r.header()?;
    let pose = pose(r)?;
    let covariance = Some(covariance(r)?);
    Ok(PoseMsg {
        header,
        child_frame_id: String::new(),
        pose,
        covariance,
    })
}

/// `tf2_msgs/TFMessage`: every transform in it.
pub fn tf_message(r: &mut MsgReader<'_>) -> Result<Vec<PoseMsg>, DecodeError> {
    // A TransformStamped is at least 12 bytes of header, two string lengths and 7 f64.
    let n = r.seq_len(12 + 8 + 56, "transforms")?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = r.header()?;
        let child_frame_id = r.string("child_frame_id")?;
        let pose = pose(r)?;
        out.push(PoseMsg {
            header,
            child_frame_id,
            pose,
            covariance: None,
        });
    }
    Ok(out)
}

/// Message types whose poses [`poses`] reads.
pub const POSE_TYPES: [&str; 4] = [
    "nav_msgs/Odometry",
    "geometry_msgs/PoseStamped",
    "geometry_msgs/PoseWithCovarianceStamped",
    "tf2_msgs/TFMessage",
];

/// The poses of a message of type `msg_type` (ROS1 `pkg/Type` or ROS2 `pkg/msg/Type`), or
/// `None` for a type without poses.
pub fn poses(r: &mut MsgReader<'_>, msg_type: &str) -> Option<Result<Vec<PoseMsg>, DecodeError>> {
    Some(match crate::normalise_type(msg_type).as_str() {
        "nav_msgs/Odometry" => odometry(r).map(|p| vec![p]),
        "geometry_msgs/PoseStamped" => pose_stamped(r).map(|p| vec![p]),
        "geometry_msgs/PoseWithCovarianceStamped" => {
            pose_with_covariance_stamped(r).map(|p| vec![p])
        }
        "tf2_msgs/TFMessage" => tf_message(r),
        _ => return None,
    })
}
