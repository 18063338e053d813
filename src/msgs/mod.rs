//! Rust mirrors of the ROS 2 messages the node speaks, their CDR encoding and their
//! `.msg` definition texts.
//!
//! Field order is the wire contract: CDR has no field names, so each struct lists its
//! fields exactly as the `.msg` file does (`tests/msgs.rs` checks the `fountain_msgs` ones
//! against `msgs/msg/*.msg`). [`encode`] gives the bytes a DDS publisher puts on the wire
//! (and an MCAP `ros2` recording must store); [`Schema`] gives the definition text rosbag2
//! writes into an MCAP schema (encoding `ros2msg`).

use serde::{Deserialize, Serialize};

pub mod build;
mod schema;

pub use schema::Schema;

/// The CDR encapsulation header of a little-endian plain-CDR sample (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why a message could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// The payload is shorter than the encapsulation header.
    #[error("CDR payload of {len} bytes has no encapsulation header")]
    NoHeader {
        /// Payload length, bytes.
        len: usize,
    },
    /// The encapsulation is not one this crate reads.
    #[error("unsupported CDR encapsulation {0:02x?} (only CDR_LE and CDR_BE)")]
    Encapsulation([u8; 2]),
    /// The body does not match the type (truncated, wrong type, bad string, ...).
    #[error("malformed CDR body: {0}")]
    Body(#[source] cdr_encoding::Error),
}

/// Encodes `msg` as a ROS 2 sample: the 4-byte `CDR_LE` encapsulation header, then the
/// little-endian CDR body, exactly as rclpy's `serialize_message` writes it (what MCAP
/// stores). The node's RustDDS publisher sends the same bytes, but pads samples that fit
/// one datagram with up to 3 zero bytes to a multiple of 4 (`tests/peers` checks both).
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = CDR_LE_HEADER.to_vec();
    let body = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg).map_err(CdrError::Body)?;
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decodes a sample with its encapsulation header (the inverse of [`encode`]).
pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::NoHeader { len: bytes.len() });
    }
    let body = &bytes[4..];
    let r = match [bytes[0], bytes[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        e => return Err(CdrError::Encapsulation(e)),
    };
    r.map(|(v, _)| v).map_err(CdrError::Body)
}

/// A message type with its ROS 2 name.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> + 'static {
    /// Package name, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `PointCloud2`.
    const NAME: &'static str;
    /// `msg` for messages, `srv` for service request/response parts.
    const KIND: &'static str = "msg";
}

macro_rules! ros_message {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl RosMessage for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
        impl ros2_client::Message for $t {}
    };
}

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// A time from nanoseconds (saturating at `i32::MAX` seconds).
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch of the clock (negative times give `None`).
    pub fn to_nanos(&self) -> Option<u64> {
        (self.sec >= 0 && self.nanosec < 1_000_000_000)
            .then(|| self.sec as u64 * 1_000_000_000 + self.nanosec as u64)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Time of the data (here: simulation time).
    pub stamp: Time,
    /// Coordinate frame, e.g. `map`.
    pub frame_id: String,
}

/// `sensor_msgs/msg/PointField`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PointField {
    /// Field name.
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// One of the `PointField::*` datatype constants.
    pub datatype: u8,
    /// Elements in the field.
    pub count: u32,
}

impl PointField {
    /// `FLOAT32` datatype constant.
    pub const FLOAT32: u8 = 7;
    /// `UINT32` datatype constant.
    pub const UINT32: u8 = 6;
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2 {
    /// Stamp and frame.
    pub header: Header,
    /// Rows (1 for an unordered cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Layout of a point.
    pub fields: Vec<PointField>,
    /// Whether `data` is big-endian.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    #[serde(with = "bytes")]
    pub data: Vec<u8>,
    /// True when no point holds a NaN or infinity.
    pub is_dense: bool,
}

/// `uint8[]` as one length-prefixed block: element-wise serde would cost a call per byte
/// (3 MB per 96k-point cloud).
mod bytes {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        Vec::<u8>::deserialize(d)
    }
}

/// `fountain_msgs/msg/PumpCommand`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PumpCommand {
    /// [`PumpCommand::MODE_MUSIC`] or [`PumpCommand::MODE_MANUAL`].
    pub mode: u8,
    /// Base exit speed, m/s.
    pub speed: f32,
    /// Amplitude of the random variation, m/s.
    pub jitter: f32,
}

impl PumpCommand {
    /// Follow the notes (the default).
    pub const MODE_MUSIC: u8 = 0;
    /// Hold the speed and jitter given.
    pub const MODE_MANUAL: u8 = 1;
}

/// `fountain_msgs/msg/Note`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Note {
    /// Source time of the note's start.
    pub stamp: Time,
    /// MIDI note number (60 = middle C), fractional for voice; `< 0` = rest.
    pub pitch: f32,
    /// Loudness, 0..1.
    pub loudness: f32,
    /// Duration, s; 0 = until the next note.
    pub duration: f32,
}

/// `fountain_msgs/msg/DensityDiagnostics`. Decoding also takes the shorter message of
/// older recordings (without the fields from `signed_error` on, which then read 0).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DensityDiagnostics {
    /// Stamp = simulation time.
    pub header: Header,
    /// Step index.
    pub step: u64,
    /// Particles.
    pub particle_count: u32,
    /// kg/m³.
    pub rest_density: f32,
    /// kg/m³.
    pub mean_density: f32,
    /// kg/m³.
    pub max_density: f32,
    /// %, compression only.
    pub mean_error: f32,
    /// %.
    pub max_error: f32,
    /// Constraint iterations.
    pub solver_iterations: u32,
    /// m/s applied in this step.
    pub pump_speed: f32,
    /// Wall seconds the step took.
    pub step_time: f32,
    /// Simulated seconds per wall second.
    pub real_time_factor: f32,
    /// Inputs refused since start.
    pub rejected_inputs: u32,
    /// Mean signed density error, %.
    pub signed_error: f32,
    /// Volume the water fills, m³.
    pub volume: f32,
    /// Solver substeps of the step.
    pub substeps: u32,
    /// [`DensityDiagnostics::HEALTH_OK`], `HEALTH_WARN` or `HEALTH_ERROR`.
    pub health: u8,
    /// Particles asleep after the step.
    pub asleep_count: u32,
}

impl DensityDiagnostics {
    /// `health`: a healthy solve.
    pub const HEALTH_OK: u8 = 0;
    /// `health`: displacements cut, or density beyond 1.5 ρ0.
    pub const HEALTH_WARN: u8 = 1;
    /// `health`: a blow-up.
    pub const HEALTH_ERROR: u8 = 2;
}

/// The wire value of a step's health.
pub fn health_code(h: crate::sim::Health) -> u8 {
    match h {
        crate::sim::Health::Ok => DensityDiagnostics::HEALTH_OK,
        crate::sim::Health::Warn => DensityDiagnostics::HEALTH_WARN,
        crate::sim::Health::Blowup => DensityDiagnostics::HEALTH_ERROR,
    }
}

impl<'de> Deserialize<'de> for DensityDiagnostics {
    /// The fields in wire order; those added after the first release default to 0 when a
    /// message (an older recording's) ends before them.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::{Error, SeqAccess, Visitor};
        const FIELDS: &[&str] = &[
            "header",
            "step",
            "particle_count",
            "rest_density",
            "mean_density",
            "max_density",
            "mean_error",
            "max_error",
            "solver_iterations",
            "pump_speed",
            "step_time",
            "real_time_factor",
            "rejected_inputs",
            "signed_error",
            "volume",
            "substeps",
            "health",
            "asleep_count",
        ];
        /// Fields every version has.
        const FIRST: usize = 13;
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = DensityDiagnostics;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("fountain_msgs/msg/DensityDiagnostics")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                macro_rules! field {
                    () => {
                        seq.next_element()?
                            .ok_or_else(|| A::Error::invalid_length(FIRST, &self))?
                    };
                }
                let mut m = DensityDiagnostics {
                    header: field!(),
                    step: field!(),
                    particle_count: field!(),
                    rest_density: field!(),
                    mean_density: field!(),
                    max_density: field!(),
                    mean_error: field!(),
                    max_error: field!(),
                    solver_iterations: field!(),
                    pump_speed: field!(),
                    step_time: field!(),
                    real_time_factor: field!(),
                    rejected_inputs: field!(),
                    ..Default::default()
                };
                // An older message ends here: the reader then fails at its end, and the
                // later fields keep their defaults.
                macro_rules! later {
                    ($f:ident) => {
                        match seq.next_element() {
                            Ok(Some(v)) => m.$f = v,
                            _ => return Ok(m),
                        }
                    };
                }
                later!(signed_error);
                later!(volume);
                later!(substeps);
                later!(health);
                later!(asleep_count);
                Ok(m)
            }
        }
        d.deserialize_struct("DensityDiagnostics", FIELDS, V)
    }
}

impl From<&crate::sim::StepDiagnostics> for DensityDiagnostics {
    /// Every field a step's diagnostics give; the header's stamp is the simulation time
    /// and its `frame_id` empty. `real_time_factor` and `rejected_inputs` are the node's,
    /// not the step's: 0 here, for the caller to fill.
    fn from(d: &crate::sim::StepDiagnostics) -> Self {
        Self {
            header: Header {
                stamp: Time::from_nanos(crate::frame::sim_time_ns(d)),
                frame_id: String::new(),
            },
            step: d.step,
            particle_count: d.particles,
            rest_density: d.rest_density,
            mean_density: d.mean_density,
            max_density: d.max_density,
            mean_error: d.mean_error,
            max_error: d.max_error,
            solver_iterations: d.iterations,
            pump_speed: d.pump_speed,
            step_time: d.step_time.as_secs_f32(),
            real_time_factor: 0.0,
            rejected_inputs: 0,
            signed_error: d.signed_error,
            volume: d.volume,
            substeps: d.substeps,
            health: health_code(d.health().0),
            asleep_count: d.asleep,
        }
    }
}

impl From<&DensityDiagnostics> for crate::sim::StepDiagnostics {
    /// The step's diagnostics a density message carries (a recording's, read back);
    /// what it does not carry (speeds, energy, the CFL limit's counts, stage times) stays
    /// zero.
    fn from(d: &DensityDiagnostics) -> Self {
        Self {
            step: d.step,
            time: d.header.stamp.to_nanos().map_or(0.0, |ns| ns as f64 * 1e-9),
            particles: d.particle_count,
            rest_density: d.rest_density,
            mean_density: d.mean_density,
            max_density: d.max_density,
            mean_error: d.mean_error,
            max_error: d.max_error,
            iterations: d.solver_iterations,
            pump_speed: d.pump_speed,
            step_time: std::time::Duration::try_from_secs_f32(d.step_time).unwrap_or_default(),
            signed_error: d.signed_error,
            volume: d.volume,
            substeps: d.substeps,
            asleep: d.asleep_count,
            ..Default::default()
        }
    }
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    /// Key.
    pub key: String,
    /// Value, printed.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// `OK`, `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    /// What is being reported on.
    pub name: String,
    /// A short description of the state.
    pub message: String,
    /// Hardware id.
    pub hardware_id: String,
    /// Values.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// Level: all well.
    pub const OK: u8 = 0;
    /// Level: a warning.
    pub const WARN: u8 = 1;
    /// Level: an error.
    pub const ERROR: u8 = 2;
    /// Level: no recent data.
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp and frame.
    pub header: Header,
    /// One status per component.
    pub status: Vec<DiagnosticStatus>,
}

/// `geometry_msgs/msg/Point`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// m.
    pub z: f64,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// 0..1.
    pub r: f32,
    /// 0..1.
    pub g: f32,
    /// 0..1.
    pub b: f32,
    /// 0..1 (0 = invisible).
    pub a: f32,
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// s.
    pub sec: i32,
    /// ns.
    pub nanosec: u32,
}

/// `sensor_msgs/msg/CompressedImage` (only inside [`Marker`]; always empty here).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and frame.
    pub header: Header,
    /// Format.
    pub format: String,
    /// Bytes.
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate` (only inside [`Marker`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile` (only inside [`Marker`]; always empty here).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name.
    pub filename: String,
    /// Contents.
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker` (the Humble-and-later layout, with texture and mesh
/// fields).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape (`CUBE`, `CYLINDER`, `LINE_LIST`, ...).
    #[serde(rename = "type")]
    pub type_: i32,
    /// `ADD`, `DELETE`, `DELETEALL`.
    pub action: i32,
    /// Pose.
    pub pose: Pose,
    /// Size, m.
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRGBA,
    /// How long the marker lasts (0 = forever).
    pub lifetime: Duration,
    /// Whether it moves with its frame.
    pub frame_locked: bool,
    /// Points (line lists).
    pub points: Vec<Point>,
    /// Per-point colours.
    pub colors: Vec<ColorRGBA>,
    /// Texture resource.
    pub texture_resource: String,
    /// Texture.
    pub texture: CompressedImage,
    /// Texture coordinates.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text.
    pub text: String,
    /// Mesh resource.
    pub mesh_resource: String,
    /// Mesh file.
    pub mesh_file: MeshFile,
    /// Whether to use the mesh's materials.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// Shape: a cube.
    pub const CUBE: i32 = 1;
    /// Shape: a cylinder.
    pub const CYLINDER: i32 = 3;
    /// Shape: pairs of points, one segment each.
    pub const LINE_LIST: i32 = 5;
    /// Action: add or modify.
    pub const ADD: i32 = 0;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

/// `rosgraph_msgs/msg/Clock`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clock {
    /// The current simulation time.
    pub clock: Time,
}

/// `std_srvs/srv/Trigger` request (empty; CDR carries one padding byte).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// rosidl's placeholder member for an empty struct.
    pub structure_needs_at_least_one_member: u8,
}

/// `std_srvs/srv/Trigger` response.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// Whether the call did what it asked.
    pub success: bool,
    /// Why, in words.
    pub message: String,
}

ros_message!(Time, "builtin_interfaces", "Time");
ros_message!(Header, "std_msgs", "Header");
ros_message!(PointField, "sensor_msgs", "PointField");
ros_message!(PointCloud2, "sensor_msgs", "PointCloud2");
ros_message!(PumpCommand, "fountain_msgs", "PumpCommand");
ros_message!(Note, "fountain_msgs", "Note");
ros_message!(DensityDiagnostics, "fountain_msgs", "DensityDiagnostics");
ros_message!(KeyValue, "diagnostic_msgs", "KeyValue");
ros_message!(DiagnosticStatus, "diagnostic_msgs", "DiagnosticStatus");
ros_message!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray");
ros_message!(MarkerArray, "visualization_msgs", "MarkerArray");
ros_message!(Marker, "visualization_msgs", "Marker");
ros_message!(Clock, "rosgraph_msgs", "Clock");

impl RosMessage for TriggerRequest {
    const PACKAGE: &'static str = "std_srvs";
    const NAME: &'static str = "Trigger_Request";
    const KIND: &'static str = "srv";
}
impl ros2_client::Message for TriggerRequest {}
impl RosMessage for TriggerResponse {
    const PACKAGE: &'static str = "std_srvs";
    const NAME: &'static str = "Trigger_Response";
    const KIND: &'static str = "srv";
}
impl ros2_client::Message for TriggerResponse {}

/// `package/msg/Name`, the type name ROS tools print.
pub fn type_name<T: RosMessage>() -> String {
    format!("{}/{}/{}", T::PACKAGE, T::KIND, T::NAME)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_round_trips_through_cdr() {
        let t = Time::from_nanos(12_345_678_901);
        assert_eq!((t.sec, t.nanosec), (12, 345_678_901));
        let bytes = encode(&Clock { clock: t }).unwrap();
        assert_eq!(&bytes[..4], &CDR_LE_HEADER);
        assert_eq!(bytes.len(), 12);
        let back: Clock = decode(&bytes).unwrap();
        assert_eq!(back.clock.to_nanos(), Some(12_345_678_901));
    }

    #[test]
    fn pump_command_layout_is_rosidl_cdr() {
        // uint8 mode, pad to 4, float32 speed, float32 jitter.
        let b = encode(&PumpCommand {
            mode: 1,
            speed: 2.0,
            jitter: 0.5,
        })
        .unwrap();
        let mut want = CDR_LE_HEADER.to_vec();
        want.extend([1, 0, 0, 0]);
        want.extend(2.0f32.to_le_bytes());
        want.extend(0.5f32.to_le_bytes());
        assert_eq!(b, want);
    }

    #[test]
    fn truncated_payload_is_an_error_not_a_panic() {
        let b = encode(&Note {
            stamp: Time::default(),
            pitch: 60.0,
            loudness: 1.0,
            duration: 0.0,
        })
        .unwrap();
        for len in 0..b.len() {
            assert!(decode::<Note>(&b[..len]).is_err(), "length {len}");
        }
    }

    #[test]
    fn point_cloud_data_is_one_length_prefixed_block() {
        let cloud = PointCloud2 {
            data: vec![1, 2, 3],
            ..Default::default()
        };
        let b = encode(&cloud).unwrap();
        let back: PointCloud2 = decode(&b).unwrap();
        assert_eq!(back, cloud);
    }
}
