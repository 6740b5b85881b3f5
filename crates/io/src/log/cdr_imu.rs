//! ROS 2 `sensor_msgs/msg/Imu` in CDR: a hand-written encoder and decoder. [`LogWriter::write_imu`]
//! uses the encoder; the reader decodes `Imu`, like every ROS 2 type, with the schema-driven decoder of
//! [`ros2`](super::ros2) (the tests check both give the same values).
//!
//! [`LogWriter::write_imu`]: super::LogWriter::write_imu
//!
//! Layout (XCDR1, the rosbag2 default): a 4-byte encapsulation header (`00 01 00 00` little-endian,
//! `00 00 00 00` big-endian), then `i32 sec`, `u32 nanosec`, the string `frame_id` (a `u32` length that
//! counts the terminating NUL, the bytes, the NUL), padding to an 8-byte boundary counted from just after
//! the encapsulation header, then 37 `f64`: orientation (x, y, z, w), its 9 covariances, angular velocity
//! (x, y, z), its 9 covariances, linear acceleration (x, y, z), its 9 covariances. Plain XCDR2
//! (`00 06` / `00 07`) aligns `f64` to 4 bytes instead of 8 and is read too.

/// Schema name of the ROS 2 IMU message.
pub const IMU_SCHEMA_NAME: &str = "sensor_msgs/msg/Imu";
/// Schema encoding of ROS 2 message definitions.
pub const ROS2MSG_ENCODING: &str = "ros2msg";
/// Message encoding of ROS 2 CDR messages.
pub const CDR_ENCODING: &str = "cdr";

/// The `ros2msg` schema text for `sensor_msgs/msg/Imu` with its dependencies appended, as rosbag2 and
/// `mcap_ros2` write it.
pub const IMU_SCHEMA_TEXT: &str = "\
std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// A `sensor_msgs/msg/Imu` message.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Imu {
    /// `header.stamp.sec`.
    pub stamp_sec: i32,
    /// `header.stamp.nanosec`.
    pub stamp_nanosec: u32,
    /// `header.frame_id`.
    pub frame_id: String,
    /// Orientation quaternion x, y, z, w.
    pub orientation: [f64; 4],
    /// Row-major 3×3 covariance of the orientation.
    pub orientation_covariance: [f64; 9],
    /// Angular velocity x, y, z (rad/s).
    pub angular_velocity: [f64; 3],
    /// Row-major 3×3 covariance of the angular velocity.
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration x, y, z (m/s²).
    pub linear_acceleration: [f64; 3],
    /// Row-major 3×3 covariance of the linear acceleration.
    pub linear_acceleration_covariance: [f64; 9],
}

impl Imu {
    /// The header stamp in nanoseconds since the epoch, or `None` if it is negative.
    pub fn stamp_ns(&self) -> Option<u64> {
        u64::try_from(self.stamp_sec)
            .ok()
            .map(|s| s * 1_000_000_000 + u64::from(self.stamp_nanosec))
    }
}

/// What is wrong with a CDR `Imu` message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CdrError {
    /// The message ends early.
    #[error(
        "CDR message truncated: {field} needs {needed} bytes at offset {offset}, message has {len}"
    )]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Offset of the field.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Message length.
        len: usize,
    },
    /// The encapsulation kind is not plain CDR / XCDR2.
    #[error(
        "unsupported CDR encapsulation {found:#06x} (expected 0x0000, 0x0001, 0x0006 or 0x0007)"
    )]
    Encapsulation {
        /// The encapsulation identifier.
        found: u16,
    },
    /// The `frame_id` string has length 0 or no terminating NUL, or is not UTF-8.
    #[error("bad frame_id string (length {len})")]
    BadString {
        /// The declared length.
        len: u32,
    },
}

/// Encodes `imu` as little-endian XCDR1, exactly as `mcap_ros2` / rosbag2 do, into `out` (cleared first).
pub fn encode_imu(imu: &Imu, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&[0, 1, 0, 0]);
    out.extend_from_slice(&imu.stamp_sec.to_le_bytes());
    out.extend_from_slice(&imu.stamp_nanosec.to_le_bytes());
    let len = imu.frame_id.len() as u32 + 1;
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(imu.frame_id.as_bytes());
    out.push(0);
    while !(out.len() - 4).is_multiple_of(8) {
        out.push(0);
    }
    let fields = imu
        .orientation
        .iter()
        .chain(&imu.orientation_covariance)
        .chain(&imu.angular_velocity)
        .chain(&imu.angular_velocity_covariance)
        .chain(&imu.linear_acceleration)
        .chain(&imu.linear_acceleration_covariance);
    for v in fields {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Decodes a CDR `Imu` message (little- or big-endian, XCDR1 or plain XCDR2).
///
/// # Errors
///
/// Truncation, an unknown encapsulation, a malformed `frame_id`.
pub fn decode_imu(buf: &[u8]) -> Result<Imu, CdrError> {
    let len = buf.len();
    let trunc = |field, offset, needed| CdrError::Truncated {
        field,
        offset,
        needed,
        len,
    };
    if len < 4 {
        return Err(trunc("encapsulation header", 0, 4));
    }
    let kind = u16::from_be_bytes([buf[0], buf[1]]);
    let (little, align8) = match kind {
        0x0000 => (false, 8),
        0x0001 => (true, 8),
        0x0006 => (false, 4),
        0x0007 => (true, 4),
        found => return Err(CdrError::Encapsulation { found }),
    };
    let body = &buf[4..];
    let mut pos = 0usize;
    let take4 = |field: &'static str, pos: &mut usize| -> Result<[u8; 4], CdrError> {
        let b = body.get(*pos..*pos + 4).ok_or(trunc(field, *pos + 4, 4))?;
        *pos += 4;
        Ok([b[0], b[1], b[2], b[3]])
    };
    let u32_of = |b: [u8; 4]| {
        if little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        }
    };
    let stamp_sec = u32_of(take4("stamp.sec", &mut pos)?) as i32;
    let stamp_nanosec = u32_of(take4("stamp.nanosec", &mut pos)?);
    let slen = u32_of(take4("frame_id length", &mut pos)?);
    let s = body
        .get(pos..pos.saturating_add(slen as usize))
        .ok_or(trunc("frame_id", pos + 4, slen as usize))?;
    let frame_id = match s.split_last() {
        Some((0, text)) => std::str::from_utf8(text)
            .map_err(|_| CdrError::BadString { len: slen })?
            .to_owned(),
        _ => return Err(CdrError::BadString { len: slen }),
    };
    pos += slen as usize;
    pos = pos.div_ceil(align8) * align8;
    let need = 37 * 8;
    let f = body
        .get(pos..pos + need)
        .ok_or(trunc("f64 fields", pos + 4, need))?;
    let mut vals = [0f64; 37];
    for (v, b) in vals.iter_mut().zip(f.chunks_exact(8)) {
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        *v = if little {
            f64::from_le_bytes(a)
        } else {
            f64::from_be_bytes(a)
        };
    }
    let mut imu = Imu {
        stamp_sec,
        stamp_nanosec,
        frame_id,
        ..Imu::default()
    };
    imu.orientation.copy_from_slice(&vals[0..4]);
    imu.orientation_covariance.copy_from_slice(&vals[4..13]);
    imu.angular_velocity.copy_from_slice(&vals[13..16]);
    imu.angular_velocity_covariance
        .copy_from_slice(&vals[16..25]);
    imu.linear_acceleration.copy_from_slice(&vals[25..28]);
    imu.linear_acceleration_covariance
        .copy_from_slice(&vals[28..37]);
    Ok(imu)
}
