//! One MCAP file per episode (`raw/<uuid>.mcap`): the source of truth of a dataset.
//!
//! Channels: `/camera` carries the step images as `foxglove.RawImage` (rgb8) or
//! `foxglove.CompressedImage` (png); `/step` carries `beed.Step` (descriptor embedded, see
//! `proto/beed_step.proto`). Both use sequence = frame index and log time = episode start +
//! step timestamp. A `beed.episode` metadata record holds the episode metadata and the indexes
//! assigned at commit, a `beed.dataset` record the env spec and versions. zstd chunks.

use crate::episode::{Episode, EpisodeMeta, Step};
use crate::error::{Error, IoContext, Result};
use crate::fsutil;
use crate::spec::EnvSpec;
use foxglove::messages::{CompressedImage, RawImage, Timestamp};
use prost::Message as _;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Generated from `proto/beed_step.proto`.
pub(crate) mod pb {
    include!(concat!(env!("OUT_DIR"), "/beed.rs"));
}

/// The serialized `FileDescriptorSet` of `beed.Step`, embedded as the `/step` schema.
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

/// Dataset positions assigned to an episode when it was committed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Assigned {
    /// `episode_index` in the dataset.
    pub episode_index: u64,
    /// Global `index` of its first frame.
    pub from_index: u64,
}

/// An episode read back from its MCAP file.
#[derive(Clone, Debug, PartialEq)]
pub struct RawEpisode {
    /// The episode, bit-exact as committed.
    pub episode: Episode,
    /// Indexes assigned at commit.
    pub assigned: Assigned,
    /// The env spec of the dataset it was committed to.
    pub spec: EnvSpec,
    /// The schema version it was written with.
    pub schema_version: String,
    /// The program that wrote it (e.g. `"beed 0.1.0"`).
    pub writer: String,
}

const EPISODE_MD: &str = "beed.episode";
const DATASET_MD: &str = "beed.dataset";

/// Path of the raw file of `uuid` inside a dataset's `raw/` folder.
pub(crate) fn raw_path(raw_dir: &Path, uuid: &uuid::Uuid) -> PathBuf {
    raw_dir.join(format!("{uuid}.mcap"))
}

/// Writes `ep` to `final_path` durably: `.partial` name, fsync, rename, fsync of the directory.
/// Returns the file size.
pub(crate) fn write_episode(
    final_path: &Path,
    ep: &Episode,
    spec: &EnvSpec,
    assigned: Assigned,
    images: McapImage,
    writer: &str,
) -> Result<u64> {
    let partial = final_path.with_extension("mcap.partial");
    let f = File::create(&partial).at(&partial, "creating")?;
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

    let (h, wd) = (spec.image.height, spec.image.width);
    let mut buf = Vec::with_capacity(spec.image_len() + 64);
    for (i, s) in ep.steps.iter().enumerate() {
        let t = ep.meta.start_unix_ns + (s.timestamp as f64 * 1e9).round() as u64;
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
                data: bytes::Bytes::copy_from_slice(&s.image),
            }
            .encode(&mut buf),
            McapImage::Png => CompressedImage {
                timestamp: ts,
                frame_id: "camera".into(),
                data: crate::image::encode_png(&s.image, wd, h)?.into(),
                format: "png".into(),
            }
            .encode(&mut buf),
        }
        .map_err(|e| Error::io(&partial, "encoding image", std::io::Error::other(e)))?;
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
    w.write_metadata(&::mcap::records::Metadata {
        name: EPISODE_MD.into(),
        metadata: meta_to_map(&ep.meta, ep.len(), assigned),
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
    f.sync_all().at(&partial, "fsync")?;
    let bytes = f.metadata().at(&partial, "stat")?.len();
    drop(f);
    fs::rename(&partial, final_path).at(final_path, "renaming into place")?;
    fsync_parent(final_path)?;
    Ok(bytes)
}

fn fsync_parent(p: &Path) -> Result<()> {
    fsutil::fsync_dir(p.parent().unwrap_or(Path::new(".")))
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

fn meta_to_map(m: &EpisodeMeta, len: usize, a: Assigned) -> BTreeMap<String, String> {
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
    put("episode_index", a.episode_index.to_string());
    put("dataset_from_index", a.from_index.to_string());
    md
}

/// Reads an episode's MCAP file back, checking chunk CRCs and every record.
pub fn read_episode(path: &Path) -> Result<RawEpisode> {
    let bytes = fsutil::read(path)?;
    let bad = |p: String| Error::corrupt(path, p);
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut steps: Vec<Option<Step>> = Vec::new();
    let mut images: BTreeMap<u32, Vec<u8>> = BTreeMap::new();
    let mut ep_md = None;
    let mut ds_md = None;
    let recs = ::mcap::read::ChunkFlattener::new_with_options(
        &bytes,
        ::mcap::read::Options::ValidateChunkCrcs.into(),
    )
    .map_err(|e| bad(format!("not an MCAP file: {e}")))?;
    let mut saw_footer = false;
    for rec in recs {
        match rec.map_err(|e| bad(format!("MCAP: {e}")))? {
            ::mcap::records::Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            ::mcap::records::Record::Message { header, data } => {
                let topic = topics.get(&header.channel_id).map(String::as_str);
                let seq = header.sequence;
                match topic {
                    Some("/step") => {
                        let s = pb::Step::decode(&*data)
                            .map_err(|e| bad(format!("/step message {seq}: {e}")))?;
                        let i = s.frame_index as usize;
                        if i >= 1 << 24 {
                            return Err(bad(format!("/step frame index {i} out of range")));
                        }
                        if steps.len() <= i {
                            steps.resize(i + 1, None);
                        }
                        steps[i] = Some(Step {
                            image: Vec::new(),
                            state: s.state,
                            env_state: s.env_state,
                            action: s.action,
                            reward: s.reward,
                            timestamp: s.timestamp,
                            extras: s.extras.into_iter().map(|e| (e.key, e.values)).collect(),
                        });
                    }
                    Some("/camera") => {
                        let img = decode_image(&data)
                            .map_err(|e| bad(format!("/camera message {seq}: {e}")))?;
                        images.insert(seq, img);
                    }
                    _ => {
                        return Err(bad(format!(
                            "message on unknown channel {}",
                            header.channel_id
                        )))
                    }
                }
            }
            ::mcap::records::Record::Metadata(m) if m.name == EPISODE_MD => {
                ep_md = Some(m.metadata)
            }
            ::mcap::records::Record::Metadata(m) if m.name == DATASET_MD => {
                ds_md = Some(m.metadata)
            }
            ::mcap::records::Record::Footer(_) => saw_footer = true,
            _ => {}
        }
    }
    if !saw_footer {
        return Err(bad("no footer: the file is truncated".into()));
    }
    let md = ep_md.ok_or_else(|| bad(format!("no {EPISODE_MD} metadata record")))?;
    let ds = ds_md.ok_or_else(|| bad(format!("no {DATASET_MD} metadata record")))?;
    let get = |k: &str| {
        md.get(k)
            .cloned()
            .ok_or_else(|| bad(format!("{EPISODE_MD} metadata has no {k:?}")))
    };
    let num = |k: &str| -> Result<u64> {
        get(k)?
            .parse::<u64>()
            .map_err(|e| bad(format!("{EPISODE_MD} metadata {k:?}: {e}")))
    };
    let length = num("length")? as usize;
    let interaction = match get("interaction")?.as_str() {
        "" => None,
        "true" => Some(true),
        "false" => Some(false),
        other => {
            return Err(bad(format!(
                "interaction {other:?} is not true/false/empty"
            )))
        }
    };
    let truncation = Some(get("truncation")?).filter(|s| !s.is_empty());
    let meta = EpisodeMeta {
        uuid: get("uuid")?
            .parse()
            .map_err(|e| bad(format!("uuid: {e}")))?,
        run_id: get("run_id")?,
        method: get("method")?,
        domain: get("domain")?,
        task: get("task")?,
        seed: num("seed")?,
        run_episode_index: num("run_episode_index")?,
        interaction,
        truncation,
        start_unix_ns: num("start_unix_ns")?,
    };
    if steps.len() != length || images.len() != length {
        return Err(bad(format!(
            "metadata says {length} steps, found {} steps and {} images",
            steps.len(),
            images.len()
        )));
    }
    let mut out = Vec::with_capacity(length);
    for (i, (s, img)) in steps.into_iter().zip(images.into_values()).enumerate() {
        let mut s = s.ok_or_else(|| bad(format!("step {i} is missing")))?;
        s.image = img;
        out.push(s);
    }
    let spec: EnvSpec = serde_json::from_str(
        ds.get("env_spec")
            .ok_or_else(|| bad("no env_spec in metadata".into()))?,
    )
    .map_err(|e| bad(format!("env_spec: {e}")))?;
    let schema_version = ds.get("schema_version").cloned().unwrap_or_default();
    crate::check_schema_version(path, &schema_version)?;
    let episode = Episode { meta, steps: out };
    episode.validate(&spec).map_err(|e| bad(e.to_string()))?;
    Ok(RawEpisode {
        assigned: Assigned {
            episode_index: num("episode_index")?,
            from_index: num("dataset_from_index")?,
        },
        episode,
        spec,
        schema_version,
        writer: ds.get("writer").cloned().unwrap_or_default(),
    })
}

fn decode_image(data: &[u8]) -> std::result::Result<Vec<u8>, String> {
    // Both foxglove image messages start with a timestamp; try RawImage (fixed32 width at tag 2)
    // and fall back to CompressedImage (bytes at tag 2): their field 2 wire types differ.
    if let Ok(r) = RawImage::decode(data) {
        if r.encoding == "rgb8" {
            return Ok(r.data.to_vec());
        }
    }
    let c = CompressedImage::decode(data).map_err(|e| e.to_string())?;
    if c.format != "png" {
        return Err(format!("image format {:?} is not rgb8 or png", c.format));
    }
    crate::image::decode_png(&c.data).map(|(px, _, _)| px)
}
