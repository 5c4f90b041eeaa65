//! One MCAP file per episode (`raw/<uuid>.mcap`): the source of truth of a dataset.
//!
//! Channels: `/camera` carries the step images as `foxglove.RawImage` (rgb8) or
//! `foxglove.CompressedImage` (png); `/step` carries `beed.Step` (descriptor embedded, see
//! `proto/beed_step.proto`). Both use sequence = frame index and log time = episode start +
//! step timestamp. The observation after the last action is one message on `/final/camera`
//! (same image schema) and one `beed.FinalObservation` on `/final/observation`, sequence =
//! length (dedicated topics, so the step channels keep exactly one message per step and files
//! without them read as before). A `beed.episode` metadata record holds the episode metadata
//! and its commit stamp (writer, counter, time: the order of a cut), a `beed.dataset` record the env spec and versions. zstd
//! chunks.

use crate::episode::{Episode, EpisodeMeta, Step};
use crate::error::{Error, Result};
use crate::spec::EnvSpec;
use foxglove::messages::{CompressedImage, RawImage, Timestamp};
use prost::Message as _;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

mod read;
pub(crate) use read::read_stamp;
pub use read::{read_episode, read_episode_bytes};

/// Generated from `proto/beed_step.proto`.
pub(crate) mod pb {
    include!(concat!(env!("OUT_DIR"), "/beed.rs"));
}

/// The serialized `FileDescriptorSet` of `beed.Step` and `beed.FinalObservation`, embedded as
/// the `/step` and `/final/observation` schemas.
pub const STEP_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/beed_step.fds"));

/// How images are stored in the raw MCAP files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum McapImage {
    /// `foxglove.RawImage`, encoding `rgb8` (the default; sim data).
    #[default]
    Raw,
    /// `foxglove.CompressedImage`, format `png` (smaller; camera data).
    Png,
}

/// When and by whom an episode was committed: it orders the episodes that one version cut
/// publishes (`episode_index` and frame `index` are assigned at the cut, not at commit).
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct CommitStamp {
    /// Commit time, ms since the Unix epoch (0 in files of schema 1.0 and 1.1).
    pub unix_ms: u64,
    /// The committing writer's id (empty in files of schema 1.0 and 1.1).
    pub writer: String,
    /// The writer's commit counter (the episode index recorded at commit, in older files).
    pub seq: u64,
}

/// An episode read back from its MCAP file.
#[derive(Clone, Debug, PartialEq)]
pub struct RawEpisode {
    /// The episode, bit-exact as committed.
    pub episode: Episode,
    /// Its commit stamp.
    pub stamp: CommitStamp,
    /// The env spec of the dataset it was committed to.
    pub spec: EnvSpec,
    /// The schema version it was written with.
    pub schema_version: String,
    /// The program that wrote it (e.g. `"beed 0.1.0"`).
    pub writer: String,
}

const EPISODE_MD: &str = "beed.episode";
/// Topic of the final observation's image.
pub const FINAL_CAMERA_TOPIC: &str = "/final/camera";
/// Topic of the final observation's state (`beed.FinalObservation`).
pub const FINAL_OBSERVATION_TOPIC: &str = "/final/observation";
const DATASET_MD: &str = "beed.dataset";

/// Path of the raw file of `uuid` inside a dataset's `raw/` folder.
pub(crate) fn raw_path(raw_dir: &Path, uuid: &uuid::Uuid) -> PathBuf {
    raw_dir.join(raw_name(uuid))
}

/// File name of the raw file of `uuid`.
pub(crate) fn raw_name(uuid: &uuid::Uuid) -> String {
    format!("{uuid}.mcap")
}

/// Encodes `ep` as an MCAP file in memory (`label` names it in errors).
pub(crate) fn encode_episode(
    label: &Path,
    ep: &Episode,
    spec: &EnvSpec,
    stamp: &CommitStamp,
    images: McapImage,
    writer: &str,
) -> Result<Vec<u8>> {
    let partial = label.to_path_buf();
    let f = std::io::Cursor::new(Vec::with_capacity(ep.len() * (spec.image_len() + 256)));
    let mcap_err =
        |e: ::mcap::McapError| Error::io(&partial, "writing MCAP", std::io::Error::other(e));
    let opts = ::mcap::WriteOptions::new()
        .compression(Some(::mcap::Compression::Zstd))
        .compression_level(1)
        .profile("")
        .library(writer);
    let mut w = opts
        .create(BufWriter::with_capacity(1 << 20, f))
        .map_err(mcap_err)?;
    let (img_schema, img_name) = match images {
        McapImage::Raw => (
            <RawImage as foxglove::Encode>::get_schema(),
            "foxglove.RawImage",
        ),
        McapImage::Png => (
            <CompressedImage as foxglove::Encode>::get_schema(),
            "foxglove.CompressedImage",
        ),
    };
    let img_schema =
        img_schema.ok_or_else(|| Error::InvalidSpec("foxglove schema missing".into()))?;
    let img_sid = w
        .add_schema(img_name, "protobuf", &img_schema.data)
        .map_err(mcap_err)?;
    let step_sid = w
        .add_schema("beed.Step", "protobuf", STEP_DESCRIPTOR_SET)
        .map_err(mcap_err)?;
    let none = BTreeMap::new();
    let cam = w
        .add_channel(img_sid, "/camera", "protobuf", &none)
        .map_err(mcap_err)?;
    let stp = w
        .add_channel(step_sid, "/step", "protobuf", &none)
        .map_err(mcap_err)?;

    let mut buf = Vec::with_capacity(spec.image_len() + 64);
    let log_time = |timestamp: f32| ep.meta.start_unix_ns + (timestamp as f64 * 1e9).round() as u64;
    for (i, s) in ep.steps.iter().enumerate() {
        let t = log_time(s.timestamp);
        encode_image(images, spec, t, &s.image, &mut buf)
            .map_err(|e| Error::io(&partial, "encoding image", e))?;
        let header = |channel_id| ::mcap::records::MessageHeader {
            channel_id,
            sequence: i as u32,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header(cam), &buf)
            .map_err(mcap_err)?;
        buf.clear();
        step_to_pb(i as u32, s)
            .encode(&mut buf)
            .map_err(|e| Error::io(&partial, "encoding step", std::io::Error::other(e)))?;
        w.write_to_known_channel(&header(stp), &buf)
            .map_err(mcap_err)?;
    }
    if let Some(o) = &ep.final_observation {
        // Channels of their own, added only when there is a final observation: a file
        // without one has exactly the layout of schema 1.0.
        let fcam = w
            .add_channel(img_sid, FINAL_CAMERA_TOPIC, "protobuf", &none)
            .map_err(mcap_err)?;
        let fobs_sid = w
            .add_schema("beed.FinalObservation", "protobuf", STEP_DESCRIPTOR_SET)
            .map_err(mcap_err)?;
        let fobs = w
            .add_channel(fobs_sid, FINAL_OBSERVATION_TOPIC, "protobuf", &none)
            .map_err(mcap_err)?;
        let t = log_time(o.timestamp);
        let header = |channel_id| ::mcap::records::MessageHeader {
            channel_id,
            sequence: ep.len() as u32,
            log_time: t,
            publish_time: t,
        };
        encode_image(images, spec, t, &o.image, &mut buf)
            .map_err(|e| Error::io(&partial, "encoding the final image", e))?;
        w.write_to_known_channel(&header(fcam), &buf)
            .map_err(mcap_err)?;
        buf.clear();
        pb::FinalObservation {
            frame_index: ep.len() as u32,
            timestamp: o.timestamp,
            state: o.state.clone(),
            env_state: o.env_state.clone(),
        }
        .encode(&mut buf)
        .map_err(|e| {
            Error::io(
                &partial,
                "encoding the final observation",
                std::io::Error::other(e),
            )
        })?;
        w.write_to_known_channel(&header(fobs), &buf)
            .map_err(mcap_err)?;
    }
    w.write_metadata(&::mcap::records::Metadata {
        name: EPISODE_MD.into(),
        metadata: meta_to_map(&ep.meta, ep.len(), stamp),
    })
    .map_err(mcap_err)?;
    let spec_json = serde_json::to_string(spec).map_err(|e| Error::InvalidSpec(e.to_string()))?;
    w.write_metadata(&::mcap::records::Metadata {
        name: DATASET_MD.into(),
        metadata: BTreeMap::from([
            ("env_spec".into(), spec_json),
            ("schema_version".into(), crate::SCHEMA_VERSION.into()),
            ("writer".into(), writer.into()),
        ]),
    })
    .map_err(mcap_err)?;
    w.finish().map_err(mcap_err)?;
    let bw = w.into_inner();
    let f = bw
        .into_inner()
        .map_err(|e| Error::io(&partial, "flushing", e.into_error()))?;
    Ok(f.into_inner())
}

/// Encodes `rgb` as the configured foxglove image message (log time `t`) into `buf`.
fn encode_image(
    images: McapImage,
    spec: &EnvSpec,
    t: u64,
    rgb: &[u8],
    buf: &mut Vec<u8>,
) -> std::io::Result<()> {
    let (h, wd) = (spec.image.height, spec.image.width);
    let ts = Some(Timestamp::new(
        (t / 1_000_000_000) as u32,
        (t % 1_000_000_000) as u32,
    ));
    buf.clear();
    match images {
        McapImage::Raw => RawImage {
            timestamp: ts,
            frame_id: "camera".into(),
            width: wd,
            height: h,
            encoding: "rgb8".into(),
            step: wd * 3,
            data: bytes::Bytes::copy_from_slice(rgb),
        }
        .encode(buf),
        McapImage::Png => CompressedImage {
            timestamp: ts,
            frame_id: "camera".into(),
            data: crate::image::encode_png(rgb, wd, h)
                .map_err(std::io::Error::other)?
                .into(),
            format: "png".into(),
        }
        .encode(buf),
    }
    .map_err(std::io::Error::other)
}

fn step_to_pb(i: u32, s: &Step) -> pb::Step {
    pb::Step {
        frame_index: i,
        timestamp: s.timestamp,
        state: s.state.clone(),
        env_state: s.env_state.clone(),
        action: s.action.clone(),
        reward: s.reward,
        extras: s
            .extras
            .iter()
            .map(|(k, v)| pb::Extra {
                key: k.clone(),
                values: v.clone(),
            })
            .collect(),
    }
}

fn meta_to_map(m: &EpisodeMeta, len: usize, c: &CommitStamp) -> BTreeMap<String, String> {
    let mut md = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        md.insert(k.to_string(), v);
    };
    put("uuid", m.uuid.to_string());
    put("run_id", m.run_id.clone());
    put("method", m.method.clone());
    put("domain", m.domain.clone());
    put("task", m.task.clone());
    put("seed", m.seed.to_string());
    put("run_episode_index", m.run_episode_index.to_string());
    put("length", len.to_string());
    put(
        "interaction",
        m.interaction.map(|b| b.to_string()).unwrap_or_default(),
    );
    put("truncation", m.truncation.clone().unwrap_or_default());
    put("start_unix_ns", m.start_unix_ns.to_string());
    if let Some(p) = &m.policy {
        put("policy_run", p.run.clone());
        put("policy_seq", p.seq.to_string());
        put("policy_sha256", p.sha256.clone());
    }
    put("commit_unix_ms", c.unix_ms.to_string());
    put("commit_writer", c.writer.clone());
    put("commit_seq", c.seq.to_string());
    md
}
