//! `diagnostic_msgs/msg/DiagnosticArray` in CDR, as ROS 2 puts it on the wire.
//!
//! Layout sources (facts, not code): the OMG CDR encoding of DDS-XTypes 1.3 §7.4.3 (plain CDR, "XCDR1")
//! with the RTPS serialized-payload header of DDS-RTPS 2.5 §10 (`00 01 00 00`: CDR, little-endian,
//! options 0), which ROS 2's rmw implementations (and `rmw_zenoh`'s payloads) use; and the message
//! definitions of ROS 2's `diagnostic_msgs` and `std_msgs` packages:
//!
//! ```text
//! DiagnosticArray:  std_msgs/Header header; DiagnosticStatus[] status
//! Header:           builtin_interfaces/Time stamp (int32 sec, uint32 nanosec); string frame_id
//! DiagnosticStatus: byte level; string name; string message; string hardware_id; KeyValue[] values
//! KeyValue:         string key; string value
//! ```
//!
//! Primitive values are aligned to their size, counted from the end of the 4-byte header; a string is a
//! `uint32` length that counts its terminating NUL, the UTF-8 bytes and the NUL; a sequence is a
//! `uint32` element count and the elements.

/// The RTPS encapsulation header of little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A `diagnostic_msgs/msg/KeyValue`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyValue {
    /// The key.
    pub key: String,
    /// The value.
    pub value: String,
}

/// A `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiagnosticStatus {
    /// 0 OK, 1 WARN, 2 ERROR, 3 STALE.
    pub level: u8,
    /// The status's name (`robodiag: <sensor>`).
    pub name: String,
    /// A human message.
    pub message: String,
    /// The hardware it is about.
    pub hardware_id: String,
    /// Key-value details.
    pub values: Vec<KeyValue>,
}

/// A `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiagnosticArray {
    /// `header.stamp.sec`.
    pub sec: i32,
    /// `header.stamp.nanosec`.
    pub nanosec: u32,
    /// `header.frame_id`.
    pub frame_id: String,
    /// The statuses.
    pub status: Vec<DiagnosticStatus>,
}

/// A little-endian CDR writer into a reusable buffer.
struct Writer<'a> {
    out: &'a mut Vec<u8>,
}

impl Writer<'_> {
    /// Pads to `n` bytes from the start of the body (after the header).
    fn align(&mut self, n: usize) {
        let body = self.out.len() - CDR_LE_HEADER.len();
        let pad = (n - body % n) % n;
        self.out.extend(std::iter::repeat_n(0u8, pad));
    }

    fn u8(&mut self, x: u8) {
        self.out.push(x);
    }

    fn u32(&mut self, x: u32) {
        self.align(4);
        self.out.extend_from_slice(&x.to_le_bytes());
    }

    fn i32(&mut self, x: i32) {
        self.align(4);
        self.out.extend_from_slice(&x.to_le_bytes());
    }

    /// A string; one longer than `u32::MAX - 1` bytes is cut (a message never holds one).
    fn string(&mut self, s: &str) {
        let bytes = &s.as_bytes()[..s.len().min(u32::MAX as usize - 1)];
        self.u32(bytes.len() as u32 + 1);
        self.out.extend_from_slice(bytes);
        self.out.push(0);
    }

    fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }
}

impl DiagnosticArray {
    /// Serializes the message with its encapsulation header into `out` (cleared first).
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(&CDR_LE_HEADER);
        let mut w = Writer { out };
        w.i32(self.sec);
        w.u32(self.nanosec);
        w.string(&self.frame_id);
        w.len(self.status.len());
        for s in &self.status {
            w.u8(s.level);
            w.string(&s.name);
            w.string(&s.message);
            w.string(&s.hardware_id);
            w.len(s.values.len());
            for kv in &s.values {
                w.string(&kv.key);
                w.string(&kv.value);
            }
        }
    }

    /// Parses a serialized message (the bridge's tests and tools; the interop test decodes with an
    /// independent library).
    ///
    /// # Errors
    ///
    /// [`CdrError`] for another encapsulation, a truncated buffer, a count larger than the bytes left,
    /// or a string that is not NUL-terminated UTF-8.
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        if bytes.len() < 4 || bytes[..4] != CDR_LE_HEADER {
            return Err(CdrError::Header);
        }
        let mut r = Reader { b: bytes, at: 4 };
        let sec = r.i32()?;
        let nanosec = r.u32()?;
        let frame_id = r.string()?;
        let n = r.count(5)?;
        let mut status = Vec::with_capacity(n);
        for _ in 0..n {
            let level = r.u8()?;
            let name = r.string()?;
            let message = r.string()?;
            let hardware_id = r.string()?;
            let m = r.count(10)?;
            let mut values = Vec::with_capacity(m);
            for _ in 0..m {
                values.push(KeyValue {
                    key: r.string()?,
                    value: r.string()?,
                });
            }
            status.push(DiagnosticStatus {
                level,
                name,
                message,
                hardware_id,
                values,
            });
        }
        Ok(Self {
            sec,
            nanosec,
            frame_id,
            status,
        })
    }
}

/// What is wrong with a CDR buffer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Not `00 01 00 00` (little-endian plain CDR).
    #[error("not a little-endian CDR payload (the header is not 00 01 00 00)")]
    Header,
    /// The buffer ends inside a value.
    #[error("CDR payload truncated at byte {at}")]
    Truncated {
        /// Where.
        at: usize,
    },
    /// A sequence claims more elements than the bytes left could hold.
    #[error("CDR sequence of {count} elements at byte {at} does not fit the {left} bytes left")]
    Count {
        /// The claimed count.
        count: u32,
        /// Where.
        at: usize,
        /// Bytes left.
        left: usize,
    },
    /// A string without its NUL, or not UTF-8.
    #[error("CDR string at byte {at} is not NUL-terminated UTF-8")]
    String {
        /// Where.
        at: usize,
    },
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn align(&mut self, n: usize) {
        let body = self.at - 4;
        self.at += (n - body % n) % n;
    }

    fn take(&mut self, n: usize) -> Result<&[u8], CdrError> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or(CdrError::Truncated { at: self.at })?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32, CdrError> {
        self.align(4);
        let s = self.take(4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }

    fn i32(&mut self) -> Result<i32, CdrError> {
        self.align(4);
        let s = self.take(4)?;
        Ok(i32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }

    /// A sequence count whose elements take at least `min_size` bytes each.
    fn count(&mut self, min_size: usize) -> Result<usize, CdrError> {
        let count = self.u32()?;
        let left = self.b.len().saturating_sub(self.at);
        if (count as usize).saturating_mul(min_size) > left {
            return Err(CdrError::Count {
                count,
                at: self.at,
                left,
            });
        }
        Ok(count as usize)
    }

    fn string(&mut self) -> Result<String, CdrError> {
        let at = self.at;
        let n = self.u32()? as usize;
        if n == 0 {
            return Err(CdrError::String { at });
        }
        let s = self.take(n)?;
        if s[n - 1] != 0 {
            return Err(CdrError::String { at });
        }
        std::str::from_utf8(&s[..n - 1])
            .map(str::to_owned)
            .map_err(|_| CdrError::String { at })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> DiagnosticArray {
        DiagnosticArray {
            sec: 1_700_000_000,
            nanosec: 123,
            frame_id: String::new(),
            status: vec![
                DiagnosticStatus {
                    level: 2,
                    name: "robodiag: joint3".into(),
                    message: "outer race defect, belief 0.97".into(),
                    hardware_id: "joint3".into(),
                    values: vec![KeyValue {
                        key: "class".into(),
                        value: "outer_0.014".into(),
                    }],
                },
                DiagnosticStatus {
                    level: 0,
                    name: "x".into(),
                    message: String::new(),
                    hardware_id: "é".into(),
                    values: vec![],
                },
            ],
        }
    }

    #[test]
    fn the_layout_byte_by_byte() {
        let mut out = Vec::new();
        DiagnosticArray {
            sec: -1,
            nanosec: 2,
            frame_id: "ab".into(),
            status: vec![DiagnosticStatus {
                level: 3,
                name: "n".into(),
                message: String::new(),
                hardware_id: String::new(),
                values: vec![],
            }],
        }
        .encode_into(&mut out);
        #[rustfmt::skip]
        let want: &[u8] = &[
            0, 1, 0, 0,                 // encapsulation: CDR_LE
            0xff, 0xff, 0xff, 0xff,     // stamp.sec = -1
            2, 0, 0, 0,                 // stamp.nanosec
            3, 0, 0, 0, b'a', b'b', 0,  // frame_id "ab" (length counts the NUL)
            0,                          // pad to 4
            1, 0, 0, 0,                 // one status
            3,                          // level (a byte: no alignment)
            0, 0, 0,                    // pad to 4
            2, 0, 0, 0, b'n', 0,        // name
            0, 0,                       // pad
            1, 0, 0, 0, 0,              // message ""
            0, 0, 0,                    // pad
            1, 0, 0, 0, 0,              // hardware_id ""
            0, 0, 0,                    // pad
            0, 0, 0, 0,                 // no values
        ];
        assert_eq!(out, want);
    }

    #[test]
    fn round_trips_and_refuses_bad_buffers() {
        let a = sample();
        let mut out = Vec::new();
        a.encode_into(&mut out);
        assert_eq!(DiagnosticArray::decode(&out).unwrap(), a);
        for cut in [0, 3, 5, 13, out.len() - 1] {
            assert!(DiagnosticArray::decode(&out[..cut]).is_err(), "cut {cut}");
        }
        let mut huge = out.clone();
        // The status count (after sec, nanosec and the empty frame_id) claims 2^31 statuses.
        huge[20..24].copy_from_slice(&0x8000_0000u32.to_le_bytes());
        assert!(matches!(
            DiagnosticArray::decode(&huge),
            Err(CdrError::Count { .. })
        ));
        let mut be = out;
        be[1] = 0;
        assert_eq!(DiagnosticArray::decode(&be), Err(CdrError::Header));
    }
}
