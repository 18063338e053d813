//! The viewer configurations in config/ parse and show what docs/MANUAL.md says they show:
//! the Foxglove layout and the rviz2 config, on the topics of docs/ROS2.md.

use serde_json::Value as Json;
use serde_yaml_ng::Value as Yaml;

#[test]
fn the_foxglove_layout_shows_the_cloud_by_rgb_and_plots_the_density() {
    let text = std::fs::read_to_string("config/fountain.foxglove.json").unwrap();
    let layout: Json = serde_json::from_str(&text).expect("valid JSON");
    let panels = layout["configById"].as_object().expect("configById");

    let (id3d, three_d) = panels
        .iter()
        .find(|(id, _)| id.starts_with("3D!"))
        .expect("a 3D panel");
    let points = &three_d["topics"]["/fountain/points"];
    assert_eq!(points["visible"], true);
    assert_eq!(points["colorMode"], "rgb");
    assert_eq!(points["colorField"], "rgb");
    assert_eq!(three_d["topics"]["/fountain/markers"]["visible"], true);

    let (id_plot, plot) = panels
        .iter()
        .find(|(id, _)| id.starts_with("Plot!"))
        .expect("a Plot panel");
    let paths: Vec<&str> = plot["paths"]
        .as_array()
        .expect("paths")
        .iter()
        .map(|p| p["value"].as_str().expect("a path"))
        .collect();
    assert_eq!(
        paths,
        [
            "/fountain/density.mean_density",
            "/fountain/density.rest_density"
        ]
    );
    // Both panels are placed in the layout tree.
    let tree = layout["layout"].to_string();
    assert!(
        tree.contains(id3d.as_str()) && tree.contains(id_plot.as_str()),
        "{tree}"
    );
}

fn displays(rviz: &Yaml) -> &Vec<Yaml> {
    rviz["Visualization Manager"]["Displays"]
        .as_sequence()
        .expect("Displays")
}

fn find<'a>(rviz: &'a Yaml, class: &str) -> &'a Yaml {
    displays(rviz)
        .iter()
        .find(|d| d["Class"].as_str() == Some(class))
        .unwrap_or_else(|| panic!("no {class} display"))
}

#[test]
fn the_rviz_config_shows_the_cloud_in_rgb8_and_the_markers_in_map() {
    let text = std::fs::read_to_string("config/fountain.rviz").unwrap();
    let rviz: Yaml = serde_yaml_ng::from_str(&text).expect("valid YAML");
    assert_eq!(
        rviz["Visualization Manager"]["Global Options"]["Fixed Frame"].as_str(),
        Some("map")
    );
    let cloud = find(&rviz, "rviz_default_plugins/PointCloud2");
    assert_eq!(cloud["Topic"]["Value"].as_str(), Some("/fountain/points"));
    assert_eq!(cloud["Color Transformer"].as_str(), Some("RGB8"));
    assert_eq!(cloud["Position Transformer"].as_str(), Some("XYZ"));
    assert_eq!(cloud["Enabled"].as_bool(), Some(true));
    let markers = find(&rviz, "rviz_default_plugins/MarkerArray");
    assert_eq!(
        markers["Topic"]["Value"].as_str(),
        Some("/fountain/markers")
    );
    assert_eq!(markers["Enabled"].as_bool(), Some(true));
    // Every display names a plugin class and has a name, as rviz2 requires to load it.
    for d in displays(&rviz) {
        assert!(
            d["Class"].as_str().is_some_and(|c| c.contains('/')),
            "{d:?}"
        );
        assert!(d["Name"].as_str().is_some(), "{d:?}");
    }
    assert!(
        rviz["Visualization Manager"]["Views"]["Current"]["Class"]
            .as_str()
            .is_some()
    );
}
