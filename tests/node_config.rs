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
