//! Reading an episode's MCAP file back: every record checked, the steps, their images and the
//! final observation reassembled, the metadata parsed and the episode validated.

use super::{pb, CommitStamp, RawEpisode, DATASET_MD, EPISODE_MD};
use super::{FINAL_CAMERA_TOPIC, FINAL_OBSERVATION_TOPIC};
use crate::episode::{Episode, EpisodeMeta, FinalObservation, Step};
use crate::error::{Error, Result};
use crate::fsutil;
use crate::spec::EnvSpec;
use foxglove::messages::{CompressedImage, RawImage};
use prost::Message as _;
use std::collections::BTreeMap;
use std::path::Path;

/// Reads an episode's MCAP file back, checking chunk CRCs and every record.
pub fn read_episode(path: &Path) -> Result<RawEpisode> {
    read_episode_bytes(path, &fsutil::read(path)?)
}

/// The commit stamp in an episode's metadata record.
fn stamp_of(path: &Path, md: &BTreeMap<String, String>) -> Result<CommitStamp> {
    let num = |k: &str| -> Result<u64> {
        md.get(k)
            .ok_or_else(|| Error::corrupt(path, format!("{EPISODE_MD} metadata has no {k:?}")))?
            .parse::<u64>()
            .map_err(|e| Error::corrupt(path, format!("{EPISODE_MD} metadata {k:?}: {e}")))
    };
    Ok(match md.get("commit_seq") {
        Some(_) => CommitStamp {
            unix_ms: num("commit_unix_ms")?,
            writer: md.get("commit_writer").cloned().unwrap_or_default(),
            seq: num("commit_seq")?,
        },
        // Schema 1.0 and 1.1 recorded the index assigned at commit instead.
        None => CommitStamp {
            unix_ms: 0,
            writer: String::new(),
            seq: num("episode_index")?,
        },
    })
}

/// The commit stamp of an episode's MCAP file, read from its metadata record alone (chunks
/// are not decompressed): what orders the episodes of a cut before any is decoded.
pub(crate) fn read_stamp(path: &Path, bytes: &[u8]) -> Result<CommitStamp> {
    let recs = ::mcap::read::LinearReader::new(bytes)
        .map_err(|e| Error::corrupt(path, format!("not an MCAP file: {e}")))?;
    for rec in recs {
        if let ::mcap::records::Record::Metadata(m) =
            rec.map_err(|e| Error::corrupt(path, format!("MCAP: {e}")))?
        {
            if m.name == EPISODE_MD {
                return stamp_of(path, &m.metadata);
            }
        }
    }
    Err(Error::corrupt(
        path,
        format!("no {EPISODE_MD} metadata record"),
    ))
}

/// Reads an episode from the bytes of its MCAP file (`path` names it in errors).
pub fn read_episode_bytes(path: &Path, bytes: &[u8]) -> Result<RawEpisode> {
    let bad = |p: String| Error::corrupt(path, p);
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut steps: Vec<Option<Step>> = Vec::new();
    let mut images: BTreeMap<u32, Vec<u8>> = BTreeMap::new();
    let mut final_image: Option<Vec<u8>> = None;
    let mut final_obs: Option<pb::FinalObservation> = None;
    let mut unknown_topics = std::collections::BTreeSet::new();
    let mut ep_md = None;
    let mut ds_md = None;
    let recs = ::mcap::read::ChunkFlattener::new_with_options(
        bytes,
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
                    Some(FINAL_CAMERA_TOPIC) => {
                        let img = decode_image(&data)
                            .map_err(|e| bad(format!("{FINAL_CAMERA_TOPIC} message: {e}")))?;
                        if final_image.replace(img).is_some() {
                            return Err(bad(format!("more than one {FINAL_CAMERA_TOPIC} message")));
                        }
                    }
                    Some(FINAL_OBSERVATION_TOPIC) => {
                        let o = pb::FinalObservation::decode(&*data)
                            .map_err(|e| bad(format!("{FINAL_OBSERVATION_TOPIC} message: {e}")))?;
                        if final_obs.replace(o).is_some() {
                            return Err(bad(format!(
                                "more than one {FINAL_OBSERVATION_TOPIC} message"
                            )));
                        }
                    }
                    Some(other) => {
                        // Judged once the schema version is known (it is stored last).
                        unknown_topics.insert(other.to_string());
                    }
                    None => {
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
    // Files of schema < 1.3 name no policy; one key without the others is damage.
    let policy = match (
        md.get("policy_run"),
        md.get("policy_seq"),
        md.get("policy_sha256"),
    ) {
        (None, None, None) => None,
        (Some(run), Some(_), Some(sha)) => Some(crate::PolicyRef {
            run: run.clone(),
            seq: num("policy_seq")?,
            sha256: sha.clone(),
        }),
        _ => {
            return Err(bad(format!(
            "{EPISODE_MD} metadata has some of policy_run, policy_seq, policy_sha256 but not all"
        )))
        }
    };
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
        policy,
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
    // Topics a later minor version added are skipped (it only adds optional data); in a file
    // of this version or older they mean the file is not what it claims to be.
    if let Some(t) = unknown_topics.first() {
        if !crate::is_newer_minor(&schema_version) {
            return Err(bad(format!(
                "message on unknown topic {t:?} (schema {schema_version} has none)"
            )));
        }
    }
    let final_observation = match (final_image, final_obs) {
        (None, None) => None,
        (Some(image), Some(o)) => {
            if o.frame_index as usize != length {
                return Err(bad(format!(
                    "{FINAL_OBSERVATION_TOPIC} has frame index {}, the episode has {length} steps",
                    o.frame_index
                )));
            }
            Some(FinalObservation {
                image,
                state: o.state,
                env_state: o.env_state,
                timestamp: o.timestamp,
            })
        }
        (img, _) => {
            let (has, lacks) = if img.is_some() {
                (FINAL_CAMERA_TOPIC, FINAL_OBSERVATION_TOPIC)
            } else {
                (FINAL_OBSERVATION_TOPIC, FINAL_CAMERA_TOPIC)
            };
            return Err(bad(format!(
                "it has a {has} message but no {lacks} message"
            )));
        }
    };
    let episode = Episode {
        meta,
        steps: out,
        final_observation,
    };
    episode.validate(&spec).map_err(|e| bad(e.to_string()))?;
    Ok(RawEpisode {
        stamp: stamp_of(path, &md)?,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap::{encode_episode, McapImage};
    use crate::spec::ImageSpec;

    fn spec() -> EnvSpec {
        EnvSpec {
            domain: "t".into(),
            image: ImageSpec {
                height: 2,
                width: 2,
                channels: 3,
            },
            state_names: vec!["x".into()],
            env_state_names: vec![],
            action_names: vec!["v".into()],
            action_low: vec![-1.0],
            action_high: vec![1.0],
            fps: 10,
            extras: vec![],
        }
    }

    fn episode() -> Episode {
        let step = |t: usize| Step {
            image: vec![t as u8; 12],
            state: vec![t as f32],
            action: vec![0.5],
            timestamp: t as f32 / 10.0,
            ..Default::default()
        };
        Episode {
            meta: EpisodeMeta {
                uuid: uuid::Uuid::from_u64_pair(1, 2),
                run_id: "r".into(),
                method: "random".into(),
                domain: "t".into(),
                task: "task".into(),
                seed: 0,
                run_episode_index: 0,
                interaction: None,
                truncation: None,
                start_unix_ns: 0,
                policy: None,
            },
            steps: vec![step(0), step(1)],
            final_observation: Some(FinalObservation {
                image: vec![9; 12],
                state: vec![2.0],
                env_state: vec![],
                timestamp: 0.2,
            }),
        }
    }

    /// Copies the MCAP `src` to `dst` with one more message on `topic` and the schema version of
    /// its `beed.dataset` record set to `version`.
    fn with_extra_topic(src: &Path, dst: &Path, topic: &str, version: &str) {
        let bytes = std::fs::read(src).unwrap();
        let mut w =
            ::mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(dst).unwrap()))
                .unwrap();
        for m in ::mcap::MessageStream::new(&bytes).unwrap() {
            w.write(&m.unwrap()).unwrap();
        }
        let ch = w.add_channel(0, topic, "json", &BTreeMap::new()).unwrap();
        let header = ::mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        };
        w.write_to_known_channel(&header, b"{}").unwrap();
        for rec in ::mcap::read::LinearReader::new(&bytes).unwrap() {
            if let ::mcap::records::Record::Metadata(mut m) = rec.unwrap() {
                if m.name == DATASET_MD {
                    m.metadata.insert("schema_version".into(), version.into());
                }
                w.write_metadata(&m).unwrap();
            }
        }
        w.finish().unwrap();
    }

    #[test]
    fn the_stamp_alone_reads_as_the_full_read_does() {
        let (s, e) = (spec(), episode());
        let stamp = CommitStamp {
            unix_ms: 1_700_000_000_123,
            writer: "abc".into(),
            seq: 42,
        };
        let p = Path::new("e.mcap");
        let bytes = encode_episode(p, &e, &s, &stamp, McapImage::Png, "test").unwrap();
        assert_eq!(read_stamp(p, &bytes).unwrap(), stamp);
        assert_eq!(read_episode_bytes(p, &bytes).unwrap().stamp, stamp);
        assert!(read_stamp(p, b"not an mcap").is_err());
    }

    #[test]
    fn topics_of_a_newer_minor_version_are_skipped_and_others_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (s, e) = (spec(), episode());
        let stamp = CommitStamp {
            unix_ms: 1,
            writer: "w".into(),
            seq: 0,
        };
        let src = dir.path().join("e.mcap");
        let bytes = encode_episode(&src, &e, &s, &stamp, McapImage::Raw, "test").unwrap();
        std::fs::write(&src, bytes).unwrap();
        assert_eq!(read_episode(&src).unwrap().stamp, stamp);
        assert_eq!(read_episode(&src).unwrap().episode, e);
        let newer = format!("{}.{}.0", crate::SCHEMA_MAJOR, crate::SCHEMA_MINOR + 1);
        let dst = dir.path().join("f.mcap");
        with_extra_topic(&src, &dst, "/future", &newer);
        assert_eq!(read_episode(&dst).unwrap().episode, e);
        with_extra_topic(&src, &dst, "/future", crate::SCHEMA_VERSION);
        let err = read_episode(&dst).unwrap_err().to_string();
        assert!(err.contains("unknown topic \"/future\""), "{err}");
    }
}
