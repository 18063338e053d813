//! The `.msg` definition texts, concatenated with their dependencies the way rosbag2
//! writes an MCAP schema (encoding `ros2msg`): the type's own text, then for each type it
//! uses (depth first, each once) a line of 80 `=`, a line `MSG: package/Name`, and that
//! type's text.

use super::*;

/// A message type's definition text, for MCAP schemas.
pub trait Schema: RosMessage {
    /// The type's own `.msg` text.
    const TEXT: &'static str;
    /// The `package/Name` types the text refers to (directly).
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        Vec::new()
    }

    /// The full definition: own text plus every dependency, as rosbag2 writes it.
    fn definition() -> String {
        let mut out = Self::TEXT.trim_end().to_string();
        out.push('\n');
        let mut seen: Vec<&str> = Vec::new();
        let deps = Self::dependencies();
        fn visit<'a>(
            name: &'a str,
            all: &[(&'a str, &'a str, Vec<&'a str>)],
            seen: &mut Vec<&'a str>,
            out: &mut String,
        ) {
            if seen.contains(&name) {
                return;
            }
            seen.push(name);
            let Some((_, text, sub)) = all.iter().find(|(n, _, _)| *n == name) else {
                return;
            };
            out.push_str(SEPARATOR);
            out.push_str("MSG: ");
            out.push_str(name);
            out.push('\n');
            out.push_str(text.trim_end());
            out.push('\n');
            for s in sub {
                visit(s, all, seen, out);
            }
        }
        for (name, _, _) in deps.iter().filter(|(n, _, _)| Self::TEXT_USES.contains(n)) {
            visit(name, &deps, &mut seen, &mut out);
        }
        out
    }

    /// The dependencies the type's own text names, in order.
    const TEXT_USES: &'static [&'static str] = &[];
}

const SEPARATOR: &str =
    "================================================================================\n";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const DURATION: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const POINT_FIELD: &str = "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\nuint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n\nstring name\nuint32 offset\nuint8  datatype\nuint32 count\n";
const KEY_VALUE: &str = "string key\nstring value\n";
const DIAGNOSTIC_STATUS: &str = "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const COLOR_RGBA: &str = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const UV_COORDINATE: &str = "float32 u\nfloat32 v\n";
const MESH_FILE: &str = "string filename\nuint8[] data\n";
const MARKER: &str = "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\n\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n";

fn header_deps() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
    vec![
        ("std_msgs/Header", HEADER, vec!["builtin_interfaces/Time"]),
        ("builtin_interfaces/Time", TIME, vec![]),
    ]
}

fn marker_deps() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
    let mut d = header_deps();
    d.extend([
        (
            "geometry_msgs/Pose",
            POSE,
            vec!["geometry_msgs/Point", "geometry_msgs/Quaternion"],
        ),
        ("geometry_msgs/Point", POINT, vec![]),
        ("geometry_msgs/Quaternion", QUATERNION, vec![]),
        ("geometry_msgs/Vector3", VECTOR3, vec![]),
        ("std_msgs/ColorRGBA", COLOR_RGBA, vec![]),
        ("builtin_interfaces/Duration", DURATION, vec![]),
        (
            "sensor_msgs/CompressedImage",
            COMPRESSED_IMAGE,
            vec!["std_msgs/Header"],
        ),
        ("visualization_msgs/UVCoordinate", UV_COORDINATE, vec![]),
        ("visualization_msgs/MeshFile", MESH_FILE, vec![]),
    ]);
    d
}

const MARKER_USES: &[&str] = &[
    "std_msgs/Header",
    "geometry_msgs/Pose",
    "geometry_msgs/Vector3",
    "std_msgs/ColorRGBA",
    "builtin_interfaces/Duration",
    "sensor_msgs/CompressedImage",
    "visualization_msgs/UVCoordinate",
    "visualization_msgs/MeshFile",
];

impl Schema for Time {
    const TEXT: &'static str = TIME;
}
impl Schema for Header {
    const TEXT: &'static str = HEADER;
    const TEXT_USES: &'static [&'static str] = &["builtin_interfaces/Time"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        header_deps()
    }
}
impl Schema for PointField {
    const TEXT: &'static str = POINT_FIELD;
}
impl Schema for PointCloud2 {
    const TEXT: &'static str = "std_msgs/Header header\n\nuint32 height\nuint32 width\n\nPointField[] fields\n\nbool    is_bigendian\nuint32  point_step\nuint32  row_step\nuint8[] data\n\nbool is_dense\n";
    const TEXT_USES: &'static [&'static str] = &["std_msgs/Header", "sensor_msgs/PointField"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        let mut d = header_deps();
        d.push(("sensor_msgs/PointField", POINT_FIELD, vec![]));
        d
    }
}
impl Schema for PumpCommand {
    const TEXT: &'static str = include_str!("../../msgs/msg/PumpCommand.msg");
}
impl Schema for Note {
    const TEXT: &'static str = include_str!("../../msgs/msg/Note.msg");
    const TEXT_USES: &'static [&'static str] = &["builtin_interfaces/Time"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        vec![("builtin_interfaces/Time", TIME, vec![])]
    }
}
impl Schema for DensityDiagnostics {
    const TEXT: &'static str = include_str!("../../msgs/msg/DensityDiagnostics.msg");
    const TEXT_USES: &'static [&'static str] = &["std_msgs/Header"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        header_deps()
    }
}
impl Schema for KeyValue {
    const TEXT: &'static str = KEY_VALUE;
}
impl Schema for DiagnosticStatus {
    const TEXT: &'static str = DIAGNOSTIC_STATUS;
    const TEXT_USES: &'static [&'static str] = &["diagnostic_msgs/KeyValue"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        vec![("diagnostic_msgs/KeyValue", KEY_VALUE, vec![])]
    }
}
impl Schema for DiagnosticArray {
    const TEXT: &'static str = "std_msgs/Header header\nDiagnosticStatus[] status\n";
    const TEXT_USES: &'static [&'static str] =
        &["std_msgs/Header", "diagnostic_msgs/DiagnosticStatus"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        let mut d = header_deps();
        d.push((
            "diagnostic_msgs/DiagnosticStatus",
            DIAGNOSTIC_STATUS,
            vec!["diagnostic_msgs/KeyValue"],
        ));
        d.push(("diagnostic_msgs/KeyValue", KEY_VALUE, vec![]));
        d
    }
}
impl Schema for Marker {
    const TEXT: &'static str = MARKER;
    const TEXT_USES: &'static [&'static str] = MARKER_USES;
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        marker_deps()
    }
}
impl Schema for MarkerArray {
    const TEXT: &'static str = "Marker[] markers\n";
    const TEXT_USES: &'static [&'static str] = &["visualization_msgs/Marker"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        let mut d = marker_deps();
        d.push(("visualization_msgs/Marker", MARKER, MARKER_USES.to_vec()));
        d
    }
}
impl Schema for Clock {
    const TEXT: &'static str = "builtin_interfaces/Time clock\n";
    const TEXT_USES: &'static [&'static str] = &["builtin_interfaces/Time"];
    fn dependencies() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
        vec![("builtin_interfaces/Time", TIME, vec![])]
    }
}
