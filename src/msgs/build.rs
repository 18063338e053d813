//! Builders of the ROS messages the node publishes, from one [`Frame`] (and the node's
//! [`Status`], the static scene for the markers): used alike by the DDS
//! adapter, the MCAP recorder, render and replay, so each wire type has one conversion.

use crate::frame::{Frame, Particle};
use crate::msgs::*;
use crate::node::{PumpMode, Status};
use crate::sim::{Health, SceneParams};

/// `/fountain/points` for `particles` (every `decimation`-th), in the 32-byte layout of
/// [`Particle`]: x, y, z, density, vx, vy, vz, rgb, little-endian.
pub fn point_cloud(particles: &[Particle], decimation: usize, header: Header) -> PointCloud2 {
    let names = ["x", "y", "z", "density", "vx", "vy", "vz", "rgb"];
    let fields = names
        .iter()
        .enumerate()
        .map(|(i, n)| PointField {
            name: (*n).into(),
            offset: 4 * i as u32,
            // rgb is FLOAT32 holding the packed 0x00RRGGBB bits: the PCL convention rviz2
            // and Foxglove decode as colour.
            datatype: PointField::FLOAT32,
            count: 1,
        })
        .collect();
    let step = decimation.max(1);
    let n = particles.len().div_ceil(step);
    let mut data = Vec::with_capacity(n * 32);
    let mut dense = true;
    for p in particles.iter().step_by(step) {
        for v in [p.x, p.y, p.z, p.density, p.vx, p.vy, p.vz] {
            dense &= v.is_finite();
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&p.rgb.to_le_bytes());
    }
    PointCloud2 {
        header,
        height: 1,
        width: n as u32,
        fields,
        is_bigendian: false,
        point_step: 32,
        row_step: 32 * n as u32,
        data,
        is_dense: dense,
    }
}

/// How a cloud differs from the layout [`point_cloud`] writes.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CloudLayoutError {
    /// Other fields (named) than the fountain's 8 FLOAT32 ones in order.
    #[error("fields {0:?} are not the fountain's {FIELDS:?} (FLOAT32 at offsets 0, 4, ..., 28)")]
    Fields(Vec<String>),
    /// Points of another size or byte order.
    #[error(
        "points are {bytes} bytes{}, not 32 little-endian bytes",
        if *big_endian { " big-endian" } else { "" }
    )]
    PointStep {
        /// `point_step`.
        bytes: u32,
        /// `is_bigendian`.
        big_endian: bool,
    },
    /// Data that does not hold `height · width` points in rows of `width`.
    #[error(
        "{height} × {width} points need {} data bytes in rows of {}, the cloud has {data} in rows of {row_step}",
        *height as u64 * *width as u64 * 32,
        *width as u64 * 32
    )]
    Size {
        /// `height`.
        height: u32,
        /// `width`.
        width: u32,
        /// Bytes of `data`.
        data: usize,
        /// `row_step`.
        row_step: u32,
    },
}

/// The fields of a `/fountain/points` point, in order.
const FIELDS: [&str; 8] = ["x", "y", "z", "density", "vx", "vy", "vz", "rgb"];

/// The particles of a `/fountain/points` cloud, the inverse of [`point_cloud`] (into
/// `out`, reusing its buffer). Refuses a cloud whose layout is not the one
/// [`point_cloud`] writes (the 8 fields in order, 32-byte little-endian points) or whose
/// data does not hold `height · width` points; the error says what differs.
pub fn particles_from_cloud(
    cloud: &PointCloud2,
    out: &mut Vec<Particle>,
) -> Result<(), CloudLayoutError> {
    let layout_ok = cloud.fields.len() == FIELDS.len()
        && cloud
            .fields
            .iter()
            .zip(FIELDS)
            .enumerate()
            .all(|(i, (f, n))| {
                f.name == n
                    && f.offset == 4 * i as u32
                    && f.datatype == PointField::FLOAT32
                    && f.count == 1
            });
    if !layout_ok {
        return Err(CloudLayoutError::Fields(
            cloud.fields.iter().map(|f| f.name.clone()).collect(),
        ));
    }
    if cloud.is_bigendian || cloud.point_step != 32 {
        return Err(CloudLayoutError::PointStep {
            bytes: cloud.point_step,
            big_endian: cloud.is_bigendian,
        });
    }
    let n = cloud.height as u64 * cloud.width as u64;
    if cloud.data.len() as u64 != n * 32 || cloud.row_step as u64 != cloud.width as u64 * 32 {
        return Err(CloudLayoutError::Size {
            height: cloud.height,
            width: cloud.width,
            data: cloud.data.len(),
            row_step: cloud.row_step,
        });
    }
    out.clear();
    out.extend(cloud.data.chunks_exact(32).map(|b| {
        let w = |i: usize| u32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
        let f = |i: usize| f32::from_bits(w(i));
        Particle {
            x: f(0),
            y: f(1),
            z: f(2),
            density: f(3),
            vx: f(4),
            vy: f(5),
            vz: f(6),
            rgb: w(7),
        }
    }));
    Ok(())
}

/// `/fountain/density` for a frame.
pub fn density_message(frame: &Frame, status: &Status, header: Header) -> DensityDiagnostics {
    DensityDiagnostics {
        header,
        real_time_factor: status.real_time_factor,
        rejected_inputs: status.rejected_inputs,
        ..DensityDiagnostics::from(&frame.diagnostics)
    }
}

/// Mean density error (%) above which `/diagnostics` warns.
pub const WARN_MEAN_ERROR: f32 = 1.0;
/// Mean density error (%) above which `/diagnostics` reports an error.
pub const ERROR_MEAN_ERROR: f32 = 5.0;

/// `/diagnostics`: one status for the solver (density error), one for the loop (real-time
/// factor, rejected inputs), and an ERROR one per sink that stopped
/// ([`Status::failed_sinks`], e.g. `fountain: mcap` after a write error).
pub fn diagnostics_message(
    frame: &Frame,
    status: &Status,
    warn_below_rtf: f32,
    header: Header,
) -> DiagnosticArray {
    let d = &frame.diagnostics;
    let kv = |k: &str, v: String| KeyValue {
        key: k.into(),
        value: v,
    };
    let (health, why) = d.health();
    let (level, message) = if health == Health::Blowup {
        (DiagnosticStatus::ERROR, format!("blow-up: {why}"))
    } else if !d.mean_error.is_finite() || d.mean_error > ERROR_MEAN_ERROR {
        (DiagnosticStatus::ERROR, "density error too large".into())
    } else if health == Health::Warn {
        (DiagnosticStatus::WARN, why)
    } else if d.mean_error > WARN_MEAN_ERROR {
        (DiagnosticStatus::WARN, "density error high".into())
    } else {
        (DiagnosticStatus::OK, "ok".into())
    };
    let solver = DiagnosticStatus {
        level,
        name: "fountain: solver".into(),
        message,
        hardware_id: "fountain".into(),
        values: vec![
            kv("step", d.step.to_string()),
            kv("sim_time_s", format!("{:.4}", d.time)),
            kv("particles", d.particles.to_string()),
            kv("mean_density", format!("{:.2}", d.mean_density)),
            kv("mean_error_pct", format!("{:.4}", d.mean_error)),
            kv("max_error_pct", format!("{:.4}", d.max_error)),
            kv("iterations", d.iterations.to_string()),
            kv("pump_speed", format!("{:.3}", d.pump_speed)),
            kv("max_speed", format!("{:.3}", d.max_speed)),
            kv("signed_error_pct", format!("{:.4}", d.signed_error)),
            kv("volume_m3", format!("{:.4}", d.volume)),
            kv("max_density", format!("{:.2}", d.max_density)),
            kv("substeps", d.substeps.to_string()),
            kv("clamped", d.clamped.to_string()),
            kv("limited", d.limited.to_string()),
            kv("asleep", d.asleep.to_string()),
        ],
    };
    let behind = status.real_time && status.real_time_factor < warn_below_rtf;
    let mut lp = DiagnosticStatus {
        level: if behind {
            DiagnosticStatus::WARN
        } else {
            DiagnosticStatus::OK
        },
        name: "fountain: loop".into(),
        message: if behind {
            "cannot keep up with real time".into()
        } else if status.paused {
            "paused".into()
        } else {
            "ok".into()
        },
        hardware_id: "fountain".into(),
        values: vec![
            kv(
                "real_time_factor",
                format!("{:.3}", status.real_time_factor),
            ),
            kv(
                "step_time_ms",
                format!("{:.3}", d.step_time.as_secs_f64() * 1e3),
            ),
            kv("paused", status.paused.to_string()),
            kv("rejected_inputs", status.rejected_inputs.to_string()),
            kv(
                "pump_mode",
                match status.pump_mode {
                    PumpMode::Music => "music",
                    PumpMode::Manual => "manual",
                }
                .into(),
            ),
        ],
    };
    lp.values.extend(
        status
            .rejected_by_reason
            .iter()
            .map(|(kind, n)| kv(&format!("rejected {kind}"), n.to_string())),
    );
    // Inputs lost before the node read them, and the ones that passed, per input (issue 17).
    let inputs = &status.inputs;
    lp.values
        .push(kv("dropped_inputs", inputs.dropped.to_string()));
    lp.values.extend(
        (inputs.dropped_by_reason.iter())
            .map(|(kind, n)| kv(&format!("dropped {kind}"), n.to_string()))
            .chain(
                (inputs.accepted.iter())
                    .map(|(source, n)| kv(&format!("accepted {source}"), n.to_string())),
            ),
    );
    match &status.governor {
        None => lp.values.push(kv("governor", "off".into())),
        Some(g) => lp.values.extend([
            kv("governor", format!("{:?}", g.choice).to_lowercase()),
            kv("governor_iterations", g.iterations.to_string()),
            kv("governor_floor", g.floor.to_string()),
            kv("governor_ceiling", g.ceiling.to_string()),
            kv(
                "governor_effects",
                g.effects
                    .map_or("the scene's".into(), |r| format!("{r:?}").to_lowercase()),
            ),
            kv(
                "governor_substeps",
                g.substeps.map_or("the scene's".into(), |(n, span)| {
                    format!("{n} ({}..={})", span.floor, span.ceiling)
                }),
            ),
            kv(
                "governor_target_error",
                g.target_error.map_or("the scene's".into(), |t| {
                    t.map_or("none".into(), |t| format!("{t} %"))
                }),
            ),
            kv(
                "governor_over_relaxation",
                g.over_relaxation
                    .map_or("the scene's".into(), |w| w.to_string()),
            ),
            kv(
                "governor_mean_iterations",
                format!("{:.2}", g.mean_iterations()),
            ),
            kv(
                "governor_mean_substeps",
                format!("{:.2}", g.mean_substeps()),
            ),
            kv("step_load", format!("{:.3}", g.load)),
        ]),
    }
    let mut all = vec![solver, lp];
    // A sink that stopped (a recording after a write error) stays an error until the
    // node stops, so a monitor that looks once a while still sees it.
    for f in &status.failed_sinks {
        all.push(DiagnosticStatus {
            level: DiagnosticStatus::ERROR,
            name: format!("fountain: {}", f.sink),
            message: f.message.clone(),
            hardware_id: "fountain".into(),
            values: vec![kv("stopped", "true".into())],
        });
    }
    DiagnosticArray {
        header,
        status: all,
    }
}

/// `/fountain/markers`: the basin's edges (a line list) and the faucet (a cylinder).
pub fn markers_message(p: &SceneParams, header: Header) -> MarkerArray {
    let (lo, hi) = (p.basin.min.map(f64::from), p.basin.max.map(f64::from));
    let corner = |i: usize| Point {
        x: if i & 1 == 0 { lo[0] } else { hi[0] },
        y: if i & 2 == 0 { lo[1] } else { hi[1] },
        z: if i & 4 == 0 { lo[2] } else { hi[2] },
    };
    let mut points = Vec::with_capacity(24);
    for a in 0..8usize {
        for bit in [1, 2, 4] {
            if a & bit == 0 {
                points.push(corner(a));
                points.push(corner(a | bit));
            }
        }
    }
    let basin = Marker {
        header: header.clone(),
        ns: "fountain".into(),
        id: 0,
        type_: Marker::LINE_LIST,
        action: Marker::ADD,
        scale: Vector3 {
            x: 0.02,
            ..Default::default()
        },
        color: ColorRGBA {
            r: 0.8,
            g: 0.8,
            b: 0.8,
            a: 1.0,
        },
        points,
        ..Default::default()
    };
    let mut markers = vec![basin];
    if p.fountain.enabled {
        let c = p.faucet_center();
        let height = p.fountain.height as f64;
        markers.push(Marker {
            header,
            ns: "fountain".into(),
            id: 1,
            type_: Marker::CYLINDER,
            action: Marker::ADD,
            pose: Pose {
                position: Point {
                    x: c[0] as f64,
                    y: c[1] as f64,
                    z: lo[2] + 0.5 * height,
                },
                orientation: Quaternion::default(),
            },
            scale: Vector3 {
                x: p.fountain.diameter as f64,
                y: p.fountain.diameter as f64,
                z: height,
            },
            color: ColorRGBA {
                r: 0.2,
                g: 0.4,
                b: 1.0,
                a: 0.5,
            },
            ..Default::default()
        });
    }
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs;

    #[test]
    fn a_cloud_decodes_back_to_its_particles_and_a_foreign_layout_is_refused() {
        let ps: Vec<Particle> = (0..5)
            .map(|i| Particle {
                x: i as f32,
                y: -0.5,
                z: 1e-3 * i as f32,
                density: 998.0,
                vx: 0.1,
                vy: f32::NAN,
                vz: -2.0,
                rgb: 0x00ff_8000 + i,
            })
            .collect();
        let cloud = point_cloud(&ps, 2, Header::default());
        let bytes = msgs::encode(&cloud).unwrap();
        let mut out = vec![Particle::default(); 9];
        particles_from_cloud(&msgs::decode(&bytes).unwrap(), &mut out).unwrap();
        assert_eq!(out.len(), 3);
        for (a, b) in out.iter().zip(ps.iter().step_by(2)) {
            assert_eq!(bits(a), bits(b), "bit-for-bit, NaN included");
        }
        let mut bad = cloud.clone();
        bad.fields.swap(0, 1);
        assert!(
            particles_from_cloud(&bad, &mut out)
                .unwrap_err()
                .to_string()
                .contains("fields")
        );
        let mut bad = cloud.clone();
        bad.data.pop();
        assert!(
            particles_from_cloud(&bad, &mut out)
                .unwrap_err()
                .to_string()
                .contains("data bytes")
        );
        let mut bad = cloud;
        bad.point_step = 16;
        assert!(
            particles_from_cloud(&bad, &mut out)
                .unwrap_err()
                .to_string()
                .contains("16 bytes")
        );
    }

    fn bits(p: &Particle) -> [u32; 8] {
        [
            p.x.to_bits(),
            p.y.to_bits(),
            p.z.to_bits(),
            p.density.to_bits(),
            p.vx.to_bits(),
            p.vy.to_bits(),
            p.vz.to_bits(),
            p.rgb,
        ]
    }
}
