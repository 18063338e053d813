//! The Rust message mirrors match msgs/msg/*.msg field by field, in order (CDR has no
//! names: order is the wire contract), and encode as rosidl's CDR does.

use std::cell::Cell;

use fountain::msgs::{self, DensityDiagnostics, Note, PumpCommand, Schema};
use serde::de::{self, Deserialize, Deserializer, Visitor};

/// A deserializer that only records the field names serde asks for, in declaration order.
struct FieldNames<'a>(&'a Cell<&'static [&'static str]>);

#[derive(Debug)]
struct Done;
impl std::fmt::Display for Done {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("done")
    }
}
impl std::error::Error for Done {}
impl de::Error for Done {
    fn custom<T: std::fmt::Display>(_: T) -> Self {
        Done
    }
}

impl<'de> Deserializer<'de> for FieldNames<'_> {
    type Error = Done;
    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Done> {
        Err(Done)
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Done> {
        self.0.set(fields);
        Err(Done)
    }
    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 u8 u16 u32 u64 f32 f64 char str string bytes byte_buf option
        unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}

fn rust_fields<T: for<'de> Deserialize<'de>>() -> Vec<&'static str> {
    let cell = Cell::new(&[][..]);
    let _ = T::deserialize(FieldNames(&cell));
    cell.get().to_vec()
}

/// Field names of a .msg file, in order (constants and comments skipped).
fn msg_fields(path: &str) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .map(|l| l.split_whitespace().nth(1).unwrap().to_string())
        .collect()
}

#[test]
fn fountain_msgs_mirrors_follow_the_msg_files() {
    for (path, rust) in [
        ("msgs/msg/PumpCommand.msg", rust_fields::<PumpCommand>()),
        ("msgs/msg/Note.msg", rust_fields::<Note>()),
        (
            "msgs/msg/DensityDiagnostics.msg",
            rust_fields::<DensityDiagnostics>(),
        ),
    ] {
        let msg = msg_fields(path);
        assert!(!msg.is_empty());
        assert_eq!(rust, msg, "{path}");
    }
}

#[test]
fn schemas_carry_their_dependencies_once() {
    let d = <msgs::DensityDiagnostics as Schema>::definition();
    assert!(d.starts_with(include_str!("../msgs/msg/DensityDiagnostics.msg").trim_end()));
    assert_eq!(d.matches("MSG: std_msgs/Header").count(), 1);
    assert_eq!(d.matches("MSG: builtin_interfaces/Time").count(), 1);
    let m = <msgs::MarkerArray as Schema>::definition();
    for dep in [
        "visualization_msgs/Marker",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "builtin_interfaces/Duration",
        "sensor_msgs/CompressedImage",
    ] {
        assert_eq!(m.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep}");
    }
    let p = <msgs::PointCloud2 as Schema>::definition();
    assert!(p.contains("MSG: sensor_msgs/PointField\n"));
    assert_eq!(
        msgs::type_name::<msgs::PointCloud2>(),
        "sensor_msgs/msg/PointCloud2"
    );
}

#[test]
fn density_diagnostics_encodes_in_msg_order() {
    let m = DensityDiagnostics {
        header: msgs::Header {
            stamp: msgs::Time { sec: 1, nanosec: 2 },
            frame_id: "map".into(),
        },
        step: 3,
        particle_count: 4,
        rest_density: 5.0,
        mean_density: 6.0,
        max_density: 7.0,
        mean_error: 8.0,
        max_error: 9.0,
        solver_iterations: 10,
        pump_speed: 11.0,
        step_time: 12.0,
        real_time_factor: 13.0,
        rejected_inputs: 14,
        signed_error: 15.0,
        volume: 16.0,
        substeps: 17,
        health: 2,
        asleep_count: 18,
    };
    let b = msgs::encode(&m).unwrap();
    let mut want = msgs::CDR_LE_HEADER.to_vec();
    want.extend(1i32.to_le_bytes());
    want.extend(2u32.to_le_bytes());
    want.extend(4u32.to_le_bytes()); // "map" + NUL
    want.extend(b"map\0");
    want.extend(3u64.to_le_bytes()); // offset 16: already 8-aligned
    want.extend(4u32.to_le_bytes());
    for v in [5.0f32, 6.0, 7.0, 8.0, 9.0] {
        want.extend(v.to_le_bytes());
    }
    want.extend(10u32.to_le_bytes());
    for v in [11.0f32, 12.0, 13.0] {
        want.extend(v.to_le_bytes());
    }
    want.extend(14u32.to_le_bytes());
    // The first release ended here; a recording of it decodes with the rest at 0.
    let first_release = want.clone();
    for v in [15.0f32, 16.0] {
        want.extend(v.to_le_bytes());
    }
    want.extend(17u32.to_le_bytes());
    want.push(2);
    // Before sleeping water the message ended here.
    let before_sleep = want.clone();
    // CDR aligns the u32 to 4 bytes from the end of the encapsulation header.
    while !(want.len() - msgs::CDR_LE_HEADER.len()).is_multiple_of(4) {
        want.push(0);
    }
    want.extend(18u32.to_le_bytes());
    assert_eq!(b, want);
    assert_eq!(msgs::decode::<DensityDiagnostics>(&b).unwrap(), m);
    let old = msgs::decode::<DensityDiagnostics>(&first_release).unwrap();
    assert_eq!(
        old,
        DensityDiagnostics {
            signed_error: 0.0,
            volume: 0.0,
            substeps: 0,
            health: 0,
            asleep_count: 0,
            ..m.clone()
        }
    );
    assert_eq!(
        msgs::decode::<DensityDiagnostics>(&before_sleep).unwrap(),
        DensityDiagnostics {
            asleep_count: 0,
            ..m.clone()
        }
    );
    // A message cut inside the first release's fields is still an error.
    assert!(msgs::decode::<DensityDiagnostics>(&first_release[..first_release.len() - 2]).is_err());
}
