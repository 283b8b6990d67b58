//! A small CDR (little-endian, XCDR1 as ROS 2 uses it) encoder and decoder, and the ROS 2 message
//! schemas (`ros2msg` text) of the messages placelearn writes.
//!
//! Layout: a 4-byte encapsulation header `00 01 00 00`, then each primitive aligned to its own size,
//! counted from the end of the header; strings are a `u32` length that includes a trailing NUL, then the
//! bytes and the NUL; sequences are a `u32` count then the elements.
//!
//! This is the one home of the encoding: `evgrid` reuses it for `nav_msgs/msg/OccupancyGrid`.

/// Writes one CDR message.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A new message with the little-endian encapsulation header.
    pub fn new() -> Self {
        Self { buf: vec![0x00, 0x01, 0x00, 0x00] }
    }
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    /// Appends a `uint8` (or `int8` as its bit pattern).
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// Appends a `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Appends an `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Appends a `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Appends a `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Appends a `string`.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// Appends a `float32[]`.
    pub fn f32_seq(&mut self, v: &[f32]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f32(x);
        }
    }
    /// Appends an `int8[]` / `uint8[]`.
    pub fn bytes_seq(&mut self, v: &[u8]) {
        self.u32(v.len() as u32);
        self.buf.extend_from_slice(v);
    }
    /// Appends a `std_msgs/Header`.
    pub fn header(&mut self, stamp_ns: u64, frame_id: &str) {
        self.time(stamp_ns);
        self.string(frame_id);
    }
    /// Appends a `builtin_interfaces/Time`.
    pub fn time(&mut self, stamp_ns: u64) {
        self.i32((stamp_ns / 1_000_000_000).min(i32::MAX as u64) as i32);
        self.u32((stamp_ns % 1_000_000_000) as u32);
    }
    /// The finished message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one CDR message; every read checks bounds.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// A CDR decoding failure (the message is shorter than its fields, or malformed).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct CdrError(pub String);

impl<'a> CdrReader<'a> {
    /// Starts reading after the encapsulation header, which must be little-endian CDR.
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        match buf.get(..4) {
            Some([0x00, 0x01, _, _]) => Ok(Self { buf, pos: 4 }),
            Some(h) => Err(CdrError(format!("unsupported encapsulation {h:02x?} (want 00 01)"))),
            None => Err(CdrError("shorter than the 4-byte header".into())),
        }
    }
    fn align(&mut self, n: usize) {
        let rem = (self.pos - 4) % n;
        if rem != 0 {
            self.pos += n - rem;
        }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(e) => {
                let s = &self.buf[self.pos..e];
                self.pos = e;
                Ok(s)
            }
            None => Err(CdrError(format!(
                "truncated: wants {n} bytes at offset {} of {}",
                self.pos,
                self.buf.len()
            ))),
        }
    }
    fn arr<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    /// Reads a `uint8`.
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1)?[0])
    }
    /// Reads a `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.align(4);
        Ok(u32::from_le_bytes(self.arr()?))
    }
    /// Reads an `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.align(4);
        Ok(i32::from_le_bytes(self.arr()?))
    }
    /// Reads a `float32`.
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        self.align(4);
        Ok(f32::from_le_bytes(self.arr()?))
    }
    /// Reads a `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.align(8);
        Ok(f64::from_le_bytes(self.arr()?))
    }
    /// Reads a `string`.
    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.u32()? as usize;
        let s = self.take(n)?;
        let s = s.strip_suffix(&[0]).unwrap_or(s);
        String::from_utf8(s.to_vec()).map_err(|_| CdrError("string is not UTF-8".into()))
    }
    /// Reads a sequence length and checks that `elem_size * n` bytes remain (before allocating).
    pub fn seq_len(&mut self, elem_size: usize) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        let need = n.saturating_mul(elem_size.max(1));
        if need > self.buf.len().saturating_sub(self.pos) {
            return Err(CdrError(format!("sequence of {n} elements runs past the message end")));
        }
        Ok(n)
    }
    /// Reads a `float32[]`.
    pub fn f32_seq(&mut self) -> Result<Vec<f32>, CdrError> {
        let n = self.seq_len(4)?;
        (0..n).map(|_| self.f32()).collect()
    }
    /// Reads an `int8[]` / `uint8[]`.
    pub fn bytes_seq(&mut self) -> Result<Vec<u8>, CdrError> {
        let n = self.seq_len(1)?;
        Ok(self.take(n)?.to_vec())
    }
    /// Reads a `builtin_interfaces/Time` as nanoseconds.
    pub fn time(&mut self) -> Result<u64, CdrError> {
        let sec = self.i32()?;
        let nsec = self.u32()?;
        if sec < 0 || nsec >= 1_000_000_000 {
            return Err(CdrError(format!("invalid time {sec} s {nsec} ns")));
        }
        Ok(sec as u64 * 1_000_000_000 + u64::from(nsec))
    }
    /// Reads a `std_msgs/Header` as (stamp ns, frame id).
    pub fn header(&mut self) -> Result<(u64, String), CdrError> {
        Ok((self.time()?, self.string()?))
    }
}

const SEP: &str = "================================================================================\n";

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(SEP);
        s.push_str("MSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(text);
    }
    s
}

const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
const HEADER: (&str, &str) = ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n");
const VECTOR3: (&str, &str) = ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: (&str, &str) =
    ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n");

/// `ros2msg` schema of `sensor_msgs/msg/Range`.
pub fn range_schema() -> String {
    with_deps(
        "uint8 ULTRASOUND=0\nuint8 INFRARED=1\nstd_msgs/Header header\nuint8 radiation_type\nfloat32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range\n",
        &[HEADER, TIME],
    )
}

/// `ros2msg` schema of `sensor_msgs/msg/LaserScan`.
pub fn laser_scan_schema() -> String {
    with_deps(
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
        &[HEADER, TIME],
    )
}

/// `ros2msg` schema of `tf2_msgs/msg/TFMessage`.
pub fn tf_message_schema() -> String {
    with_deps(
        "geometry_msgs/TransformStamped[] transforms\n",
        &[
            (
                "geometry_msgs/TransformStamped",
                "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
            ),
            HEADER,
            TIME,
            (
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
            ),
            VECTOR3,
            QUATERNION,
        ],
    )
}

/// `ros2msg` schema of `nav_msgs/msg/Odometry`.
pub fn odometry_schema() -> String {
    with_deps(
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        &[
            HEADER,
            TIME,
            ("geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose pose\nfloat64[36] covariance\n"),
            ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"),
            POINT,
            QUATERNION,
            ("geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist twist\nfloat64[36] covariance\n"),
            ("geometry_msgs/Twist", "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"),
            VECTOR3,
        ],
    )
}

/// `ros2msg` schema of `nav_msgs/msg/OccupancyGrid`.
pub fn occupancy_grid_schema() -> String {
    with_deps(
        "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
        &[
            HEADER,
            TIME,
            (
                "nav_msgs/MapMetaData",
                "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
            ),
            (
                "geometry_msgs/Pose",
                "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
            ),
            POINT,
            QUATERNION,
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.f32(2.0);
        let b = w.finish();
        // header 4 + u8 1 + pad 7 + f64 8 + len 4 + "ab\0" 3 + pad 1 + f32 4
        assert_eq!(b.len(), 4 + 1 + 7 + 8 + 4 + 3 + 1 + 4);
        let mut r = CdrReader::new(&b).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.u8().ok(), Some(7));
        assert_eq!(r.f64().ok(), Some(1.5));
        assert_eq!(r.string().ok().as_deref(), Some("ab"));
        assert_eq!(r.f32().ok(), Some(2.0));
        assert!(r.f32().is_err());
    }

    #[test]
    fn oversized_sequence_is_rejected_before_allocating() {
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        let b = w.finish();
        let mut r = CdrReader::new(&b).unwrap_or_else(|e| panic!("{e}"));
        assert!(r.f32_seq().is_err());
    }
}
