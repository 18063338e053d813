//! config/node.toml documents the defaults; broken node files get errors that name the key.

use std::path::Path;

use fountain::config::{NodeConfig, NodeConfigError, load_node_config, parse_node_config};

#[test]
fn node_toml_is_the_defaults() {
    assert_eq!(
        load_node_config("config/node.toml").unwrap(),
        NodeConfig::default()
    );
}

#[test]
fn unknown_keys_are_refused() {
    let e = parse_node_config("[points]\nrate = 3\n", Path::new("x.toml")).unwrap_err();
    assert!(matches!(e, NodeConfigError::Parse { .. }), "{e}");
    assert!(e.to_string().contains("rate"), "{e}");
}

#[test]
fn out_of_range_values_name_their_key() {
    for (text, key) in [
        ("[points]\nrate_hz = -1.0\n", "points.rate_hz"),
        ("[points]\ndecimation = 0\n", "points.decimation"),
        ("[pacing]\nwarn_below_rtf = 2.0\n", "pacing.warn_below_rtf"),
        ("[pacing]\nwarn_below_rtf = -0.1\n", "pacing.warn_below_rtf"),
        ("[pacing]\nwarn_below_rtf = nan\n", "pacing.warn_below_rtf"),
        ("[iox2]\nreader_buffer = 17\n", "iox2.reader_buffer"),
        ("[governor]\nfloor = 0\n", "governor.floor"),
        ("[governor]\nfloor = 4\nceiling = 3\n", "governor.ceiling"),
        ("[governor]\noverrun = 1.5\n", "governor.overrun"),
        ("[governor]\nslack = 0.95\n", "governor.slack"),
        ("[governor]\nslack = nan\n", "governor.slack"),
        ("[governor]\npatience = 0\n", "governor.patience"),
        (
            "[governor]\nlongest_substep = -0.01\n",
            "governor.longest_substep",
        ),
        (
            "[governor]\nlongest_substep = 0.2\n",
            "governor.longest_substep",
        ),
        (
            "[governor]\nlongest_substep = nan\n",
            "governor.longest_substep",
        ),
        (
            "[governor]\ntarget_error = -0.05\n",
            "governor.target_error",
        ),
        (
            "[governor]\ntarget_error = 101.0\n",
            "governor.target_error",
        ),
        ("[governor]\ntarget_error = nan\n", "governor.target_error"),
        (
            "[governor]\nover_relaxation = 0.9\n",
            "governor.over_relaxation = 0.9 is outside 1..=1.5",
        ),
        (
            "[governor]\nover_relaxation = 1.6\n",
            "governor.over_relaxation",
        ),
        (
            "[governor]\nover_relaxation = nan\n",
            "governor.over_relaxation",
        ),
        (
            "[pacing]\nreal_time = false\n[governor]\nenabled = true\n",
            "governor.enabled = true is outside pacing.real_time = true",
        ),
        ("[iox2]\nprefix = \"a b\"\n", "iox2.prefix"),
        ("[ros2]\ndomain_id = 300\n", "ros2.domain_id"),
        ("[ros2]\ndepth = 0\n", "ros2.depth"),
        ("[ros2]\nname = \"no spaces\"\n", "ros2.name"),
        ("[ros2]\nmarkers_rate_hz = 0.0\n", "ros2.markers_rate_hz"),
    ] {
        let e = parse_node_config(text, Path::new("x.toml")).unwrap_err();
        assert!(e.to_string().contains(key), "{text}: {e}");
    }
}

#[test]
fn discovery_range_is_localhost_unless_asked() {
    let c = parse_node_config("[ros2]\ndiscovery_range = \"subnet\"\n", Path::new("x")).unwrap();
    assert_eq!(
        c.ros2.discovery_range,
        fountain::config::node::DiscoveryRange::Subnet
    );
    assert!(parse_node_config("[ros2]\ndiscovery_range = \"wan\"\n", Path::new("x")).is_err());
}

#[test]
fn a_mistyped_threshold_is_a_parse_error_naming_the_key() {
    let e = parse_node_config("[pacing]\nwarn_below_rtf = \"high\"\n", Path::new("x.toml"))
        .unwrap_err();
    assert!(matches!(e, NodeConfigError::Parse { .. }), "{e}");
    assert!(e.to_string().contains("warn_below_rtf"), "{e}");
}

/// `/diagnostics` uses the configured threshold, not a built-in one.
#[test]
fn diagnostics_warn_below_the_configured_real_time_factor() {
    use fountain::frame::Frame;
    use fountain::msgs::build::diagnostics_message;
    use fountain::msgs::{DiagnosticStatus, Header};
    use fountain::node::{PumpMode, Status};
    let status = Status {
        paused: false,
        steps_taken: 10,
        real_time_factor: 0.8,
        rejected_inputs: 0,
        rejected_by_reason: Default::default(),
        inputs: Default::default(),
        pump_mode: PumpMode::Music,
        points_rate_hz: 30.0,
        behind_warnings: 0,
        real_time: true,
        governor: None,
        failed_sinks: Vec::new(),
    };
    let level = |threshold: f32| {
        let m = diagnostics_message(&Frame::default(), &status, threshold, Header::default());
        let lp = m
            .status
            .iter()
            .find(|s| s.name == "fountain: loop")
            .unwrap();
        lp.level
    };
    let c = parse_node_config("[pacing]\nwarn_below_rtf = 0.5\n", Path::new("x")).unwrap();
    assert_eq!(level(c.pacing.warn_below_rtf), DiagnosticStatus::OK);
    assert_eq!(
        level(NodeConfig::default().pacing.warn_below_rtf),
        DiagnosticStatus::WARN
    );
    assert_eq!(level(0.0), DiagnosticStatus::OK);
}

#[test]
fn web_settings_are_off_loopback_and_checked() {
    let c = NodeConfig::default();
    assert!(!c.web.enabled);
    assert_eq!(c.web.address, "127.0.0.1:8080");
    assert!(!c.web.allow_remote);
    for (text, key) in [
        ("[web]\naddress = \"localhost:8080\"\n", "web.address"),
        ("[web]\naddress = \"127.0.0.1\"\n", "web.address"),
        ("[web]\naddress = \"0.0.0.0:8080\"\n", "web.address"),
        ("[web]\naddress = \"192.168.1.2:80\"\n", "web.allow_remote"),
        ("[web]\nmax_clients = 0\n", "web.max_clients"),
        ("[web]\nmax_clients = 65\n", "web.max_clients"),
        ("[web]\nrate_hz = 0.0\n", "web.rate_hz"),
        ("[web]\nrate_hz = nan\n", "web.rate_hz"),
        ("[web]\nrate_hz = 1000.0\n", "web.rate_hz"),
    ] {
        let e = parse_node_config(text, Path::new("x.toml")).unwrap_err();
        assert!(e.to_string().contains(key), "{text}: {e}");
    }
    let e = parse_node_config("[web]\nport = 8080\n", Path::new("x.toml")).unwrap_err();
    assert!(matches!(e, NodeConfigError::Parse { .. }), "{e}");
    let c = parse_node_config(
        "[web]\nenabled = true\naddress = \"0.0.0.0:9000\"\nallow_remote = true\n",
        Path::new("x"),
    )
    .unwrap();
    assert!(c.web.enabled && c.web.allow_remote);
    assert!(parse_node_config("[web]\naddress = \"[::1]:0\"\n", Path::new("x")).is_ok());
}
