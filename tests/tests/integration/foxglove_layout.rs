//! `schema/foxglove/beed.json`, the Foxglove layout the README offers for opening an episode,
//! against a freshly collected episode's MCAP: every topic a panel names is a channel of the
//! file, with the schema that panel needs (an image schema for Image panels; for Plot panels a
//! message whose field exists, and for an indexed path an index inside the dataset's names).

use e2e::workspace_bin;
use prost::Message as _;
use prost_types::FileDescriptorSet;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

const IMAGE_SCHEMAS: [&str; 2] = ["foxglove.RawImage", "foxglove.CompressedImage"];

/// Topic → (schema name, schema data) of the MCAP file at `path`.
fn channels(path: &Path) -> BTreeMap<String, (String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("an MCAP file beed writes has a summary");
    summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("every beed channel has a schema");
            (c.topic.clone(), (s.name.clone(), s.data.to_vec()))
        })
        .collect()
}

/// The field names of message `full_name` (e.g. `beed.Step`) in a protobuf descriptor set.
fn fields(descriptor: &[u8], full_name: &str) -> Vec<String> {
    let set = FileDescriptorSet::decode(descriptor).unwrap();
    for file in &set.file {
        for m in &file.message_type {
            if format!("{}.{}", file.package(), m.name()) == full_name {
                return m.field.iter().map(|f| f.name().to_string()).collect();
            }
        }
    }
    panic!("{full_name} is not in its own schema's descriptor set");
}

/// `/step.action[3]` → (`/step`, `action`, Some(3)).
fn plot_path(p: &str) -> (String, String, Option<usize>) {
    let (topic, rest) = p.split_once('.').unwrap_or_else(|| panic!("{p}: no field"));
    let (field, index) = match rest.split_once('[') {
        Some((f, i)) => (f, Some(i.trim_end_matches(']').parse().unwrap())),
        None => (rest, None),
    };
    (topic.to_string(), field.to_string(), index)
}

#[test]
fn every_topic_of_the_layout_is_in_a_fresh_episode_with_the_schema_its_panel_needs() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let out = Command::new(workspace_bin("beed"))
        .args(["collect", "--data-dir", data.to_str().unwrap()])
        .args([
            "--domain", "blocks", "--preset", "tiny", "--method", "random",
        ])
        .args([
            "--episodes",
            "1",
            "--episode-length",
            "6",
            "--examples",
            "2",
        ])
        .args(["--dataset", "fox", "--run-id", "fox"])
        .env("MUJOCO_GL", "egl")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let raw = data.join("datasets/fox/raw");
    let file = std::fs::read_dir(&raw)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("the run committed an episode");
    let ch = channels(&file);
    let spec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("datasets/fox/dataset.json")).unwrap())
            .unwrap();
    let names = |field: &str| -> usize {
        let key = match field {
            "action" => "action_names",
            "state" => "state_names",
            "env_state" => "env_state_names",
            other => panic!("the layout plots {other}, which has no names in the spec"),
        };
        spec["spec"][key].as_array().unwrap().len()
    };

    let layout_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schema/foxglove/beed.json");
    let layout: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&layout_path).unwrap()).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let (mut images, mut plots, mut raws) = (0, 0, 0);
    for (id, cfg) in panels {
        match id.split('!').next().unwrap() {
            "Image" => {
                let topic = cfg["imageMode"]["imageTopic"].as_str().unwrap();
                let (schema, _) = ch.get(topic).unwrap_or_else(|| panic!("{id}: no {topic}"));
                assert!(
                    IMAGE_SCHEMAS.contains(&schema.as_str()),
                    "{id}: {topic} is {schema}"
                );
                images += 1;
            }
            "Plot" => {
                for p in cfg["paths"].as_array().unwrap() {
                    let (topic, field, index) = plot_path(p["value"].as_str().unwrap());
                    let (schema, data) =
                        ch.get(&topic).unwrap_or_else(|| panic!("{id}: no {topic}"));
                    let known = fields(data, schema);
                    assert!(
                        known.contains(&field),
                        "{id}: {schema} has no {field}: {known:?}"
                    );
                    if let Some(i) = index {
                        assert!(
                            i < names(&field),
                            "{id}: {field}[{i}] is past the spec's names"
                        );
                    }
                    plots += 1;
                }
            }
            "RawMessages" => {
                let topic = cfg["topicPath"].as_str().unwrap();
                assert!(ch.contains_key(topic), "{id}: no {topic}");
                raws += 1;
            }
            other => panic!("{id}: the test does not know panel kind {other}"),
        }
    }
    // The README's promise: the camera, the action and state plots, the reward, the final
    // observation.
    assert_eq!((images, raws), (2, 1));
    assert_eq!(plots, 5 + 5 + 1);
    // Every panel is placed in the layout tree.
    let tree = layout["layout"].to_string();
    for id in panels.keys() {
        assert!(
            tree.contains(&format!("\"{id}\"")),
            "{id} is not placed in the layout"
        );
    }
}
