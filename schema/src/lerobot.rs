//! The LeRobot v3.0 files of a version: `meta/info.json`, the data Parquet files and
//! `meta/stats.json` (the episodes and tasks tables are in `tables.rs`; see
//! `../shared/docs/lerobot-v3.md`).

use crate::episode::EpisodeMeta;
use crate::error::{Error, Result};
use crate::mcap::RawEpisode;
use crate::spec::EnvSpec;
use crate::stats::FeatureStats;
use crate::video::VideoCodec;
use arrow_array::{
    ArrayRef, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Int64Array, RecordBatch,
    StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// LeRobot `codebase_version` the versions are written as.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Most files in one `chunk-CCC` directory.
pub const CHUNKS_SIZE: u64 = 1000;
/// A new data file is started once a file holds about this many bytes of images.
pub const DATA_FILE_TARGET_BYTES: usize = 100 << 20;

/// Column key of the camera image.
pub const IMAGE_KEY: &str = "observation.image";

/// What a feature column holds.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Kind {
    /// PNG image, `struct<bytes, path>`.
    Image,
    /// f32 vector with named dimensions, `fixed_size_list<float>[n]`.
    Vector(Vec<String>),
    /// f32 scalar.
    F32,
    /// i64 scalar.
    I64,
    /// bool scalar.
    Bool,
}

/// One column of the data files.
#[derive(Clone, Debug)]
pub(crate) struct Feature {
    pub key: String,
    pub kind: Kind,
}

/// The data columns for a spec, sorted by key (the order of `info.json`'s features too).
pub(crate) fn features(spec: &EnvSpec) -> Vec<Feature> {
    let mut f = vec![
        Feature {
            key: IMAGE_KEY.into(),
            kind: Kind::Image,
        },
        Feature {
            key: "observation.state".into(),
            kind: Kind::Vector(spec.state_names.clone()),
        },
        Feature {
            key: "action".into(),
            kind: Kind::Vector(spec.action_names.clone()),
        },
        Feature {
            key: "next.reward".into(),
            kind: Kind::F32,
        },
        Feature {
            key: "next.done".into(),
            kind: Kind::Bool,
        },
        Feature {
            key: "timestamp".into(),
            kind: Kind::F32,
        },
        Feature {
            key: "frame_index".into(),
            kind: Kind::I64,
        },
        Feature {
            key: "episode_index".into(),
            kind: Kind::I64,
        },
        Feature {
            key: "index".into(),
            kind: Kind::I64,
        },
        Feature {
            key: "task_index".into(),
            kind: Kind::I64,
        },
    ];
    if !spec.env_state_names.is_empty() {
        f.push(Feature {
            key: "observation.environment_state".into(),
            kind: Kind::Vector(spec.env_state_names.clone()),
        });
    }
    for e in &spec.extras {
        f.push(Feature {
            key: e.key.clone(),
            kind: Kind::Vector(e.names.clone()),
        });
    }
    f.sort_by(|a, b| a.key.cmp(&b.key));
    f
}

/// The fields of an image column: `struct<bytes: binary, path: string>` (LeRobot's `image`).
pub(crate) fn image_fields() -> Fields {
    Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ])
}

/// The item field of the float vector columns.
pub(crate) fn item_field() -> Arc<Field> {
    Arc::new(Field::new("item", DataType::Float32, true))
}

/// The columns of the data files: every feature, less the camera when it is stored as video.
pub(crate) fn data_features(spec: &EnvSpec, video: Option<VideoCodec>) -> Vec<Feature> {
    features(spec)
        .into_iter()
        .filter(|f| !(video.is_some() && f.kind == Kind::Image))
        .collect()
}

/// The Arrow schema of the data files, with the `huggingface` features metadata.
pub(crate) fn data_schema(spec: &EnvSpec, video: Option<VideoCodec>) -> SchemaRef {
    arrow_schema(data_features(spec, video))
}

/// An Arrow schema of nullable columns for `features`, with the `huggingface` features metadata
/// (so `datasets` decodes the images of any file written with it).
pub(crate) fn arrow_schema(features: Vec<Feature>) -> SchemaRef {
    let mut fields = Vec::new();
    let mut hf = serde_json::Map::new();
    for f in features {
        let (dt, hfv) = match &f.kind {
            Kind::Image => (DataType::Struct(image_fields()), json!({"_type": "Image"})),
            Kind::Vector(n) => (
                DataType::FixedSizeList(item_field(), n.len() as i32),
                json!({"feature": {"dtype": "float32", "_type": "Value"}, "length": n.len(), "_type": "Sequence"}),
            ),
            Kind::F32 => (
                DataType::Float32,
                json!({"dtype": "float32", "_type": "Value"}),
            ),
            Kind::I64 => (DataType::Int64, json!({"dtype": "int64", "_type": "Value"})),
            Kind::Bool => (
                DataType::Boolean,
                json!({"dtype": "bool", "_type": "Value"}),
            ),
        };
        fields.push(Field::new(&f.key, dt, true));
        hf.insert(f.key, hfv);
    }
    let md = json!({"info": {"features": hf}}).to_string();
    Arc::new(
        Schema::new(fields).with_metadata(std::collections::HashMap::from([(
            "huggingface".to_string(),
            md,
        )])),
    )
}

/// `meta/info.json` for a version with the given totals.
pub(crate) fn info_json(
    spec: &EnvSpec,
    video: Option<VideoCodec>,
    episodes: u64,
    frames: u64,
    tasks: u64,
) -> Value {
    let mut feats = serde_json::Map::new();
    for f in features(spec) {
        let v = match &f.kind {
            Kind::Image => {
                let shape = [spec.image.height, spec.image.width, spec.image.channels];
                let names = ["height", "width", "channels"];
                match video {
                    None => json!({"dtype": "image", "shape": shape, "names": names}),
                    Some(c) => {
                        json!({"dtype": "video", "shape": shape, "names": names, "info": c.info(spec)})
                    }
                }
            }
            Kind::Vector(n) => json!({"dtype": "float32", "shape": [n.len()], "names": n}),
            Kind::F32 => json!({"dtype": "float32", "shape": [1], "names": null}),
            Kind::I64 => json!({"dtype": "int64", "shape": [1], "names": null}),
            Kind::Bool => json!({"dtype": "bool", "shape": [1], "names": null}),
        };
        feats.insert(f.key, v);
    }
    json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": spec.domain,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_TARGET_BYTES >> 20,
        "video_files_size_in_mb": 200,
        "fps": spec.fps,
        "splits": {"train": format!("0:{episodes}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": video.map(|_| VIDEO_PATH),
        "features": feats,
    })
}

/// Relative path of data file number `n` (counted over the whole dataset).
pub(crate) fn data_file_path(n: u64) -> (u64, u64, String) {
    let (c, f) = (n / CHUNKS_SIZE, n % CHUNKS_SIZE);
    (c, f, format!("data/chunk-{c:03}/file-{f:03}.parquet"))
}

/// Relative path of video file number `n` of the camera (the same chunk and file numbers as
/// the data file beside it).
pub(crate) fn video_file_path(n: u64) -> String {
    let (c, f, _) = data_file_path(n);
    format!("videos/{IMAGE_KEY}/chunk-{c:03}/file-{f:03}.mp4")
}

/// `info.json`'s `video_path` template.
pub(crate) const VIDEO_PATH: &str =
    "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";

/// Relative path of the episodes table of every version.
pub(crate) const EPISODES_PATH: &str = "meta/episodes/chunk-000/file-000.parquet";

/// One row of the episodes table: where an episode is and what it is.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeInfo {
    /// `episode_index` (0..N-1, contiguous).
    pub episode_index: u64,
    /// Number of frames.
    pub length: u64,
    /// Global index of its first frame.
    pub from_index: u64,
    /// Global index one past its last frame.
    pub to_index: u64,
    /// Its task's index in `meta/tasks.parquet`.
    pub task_index: u64,
    /// Data file chunk.
    pub data_chunk: u64,
    /// Data file index within the chunk.
    pub data_file: u64,
    /// Episode metadata (uuid, run, method, seed, …).
    pub meta: EpisodeMeta,
    /// Per-episode feature stats, by feature key.
    pub stats: BTreeMap<String, FeatureStats>,
    /// Where its camera frames are, when the dataset stores them as video.
    pub video: Option<VideoSpan>,
}

/// An episode's frames inside a video file (LeRobot's `videos/<key>/…` episode columns).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VideoSpan {
    /// Video file chunk.
    pub chunk: u64,
    /// Video file index within the chunk.
    pub file: u64,
    /// Time of its first frame in the file, s (frame number × 1 / fps).
    pub from_timestamp: f64,
    /// Time one frame past its last frame, s.
    pub to_timestamp: f64,
}

impl VideoSpan {
    /// The file's frame number of the episode's first frame.
    pub fn first_frame(&self, fps: u32) -> u64 {
        (self.from_timestamp * fps as f64).round() as u64
    }
}

/// The columns of one episode for a data file, the bytes of its PNG frames (0 when the camera
/// is video), and its per-episode stats (the camera's included either way).
pub(crate) fn episode_batch(
    schema: &SchemaRef,
    spec: &EnvSpec,
    video: bool,
    raw: &RawEpisode,
    info: &EpisodeInfo,
) -> Result<(RecordBatch, usize, BTreeMap<String, FeatureStats>)> {
    let steps = &raw.episode.steps;
    let n = steps.len();
    let mut cols: Vec<ArrayRef> = Vec::new();
    let mut stats = BTreeMap::new();
    let mut png_bytes = 0;
    let f64s = |it: &mut dyn Iterator<Item = f32>| it.map(f64::from).collect::<Vec<_>>();
    for f in features(spec) {
        let col: ArrayRef = match (&f.kind, f.key.as_str()) {
            (Kind::Image, _) => {
                // The stats are of the recorded pixels, whichever way the frames are stored.
                let mut all = Vec::with_capacity(n * spec.image_len());
                for s in steps {
                    all.extend_from_slice(&s.image);
                }
                stats.insert(f.key.clone(), FeatureStats::of_images(&all, n as u64));
                if video {
                    continue;
                }
                let pngs = steps
                    .iter()
                    .map(|s| {
                        crate::image::encode_png(&s.image, spec.image.width, spec.image.height)
                    })
                    .collect::<Result<Vec<_>>>()?;
                png_bytes = pngs.iter().map(Vec::len).sum();
                let bytes = BinaryArray::from_iter_values(pngs.iter());
                Arc::new(StructArray::new(
                    image_fields(),
                    vec![Arc::new(bytes), Arc::new(StringArray::new_null(n))],
                    None,
                ))
            }
            (Kind::Vector(names), key) => {
                let flat: Vec<f32> = steps
                    .iter()
                    .flat_map(|s| match key {
                        "observation.state" => &s.state,
                        "observation.environment_state" => &s.env_state,
                        "action" => &s.action,
                        k => &s.extras[k],
                    })
                    .copied()
                    .collect();
                stats.insert(
                    f.key.clone(),
                    FeatureStats::of_vectors(&f64s(&mut flat.iter().copied()), names.len()),
                );
                Arc::new(FixedSizeListArray::new(
                    item_field(),
                    names.len() as i32,
                    Arc::new(Float32Array::from(flat)),
                    None,
                ))
            }
            (Kind::F32, key) => {
                let v: Vec<f32> = steps
                    .iter()
                    .map(|s| {
                        if key == "timestamp" {
                            s.timestamp
                        } else {
                            s.reward
                        }
                    })
                    .collect();
                stats.insert(
                    f.key.clone(),
                    FeatureStats::of_vectors(&f64s(&mut v.iter().copied()), 1),
                );
                Arc::new(Float32Array::from(v))
            }
            (Kind::I64, key) => {
                let v: Vec<i64> = (0..n as u64)
                    .map(|i| match key {
                        "frame_index" => i,
                        "episode_index" => info.episode_index,
                        "index" => info.from_index + i,
                        _ => info.task_index,
                    } as i64)
                    .collect();
                let fv: Vec<f64> = v.iter().map(|x| *x as f64).collect();
                stats.insert(f.key.clone(), FeatureStats::of_vectors(&fv, 1));
                Arc::new(Int64Array::from(v))
            }
            (Kind::Bool, _) => Arc::new(BooleanArray::from(
                (0..n).map(|i| i + 1 == n).collect::<Vec<_>>(),
            )),
        };
        cols.push(col);
    }
    let batch = RecordBatch::try_new(schema.clone(), cols)
        .map_err(|e| Error::InvalidSpec(format!("building the data columns: {e}")))?;
    Ok((batch, png_bytes, stats))
}

fn props(image_col: bool) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(1).expect("level 1 is valid"),
        ))
        .set_max_row_group_row_count(Some(1 << 20))
        .set_created_by(format!("beed schema {}", env!("CARGO_PKG_VERSION")));
    if image_col {
        let p = ColumnPath::from(vec![IMAGE_KEY.to_string(), "bytes".to_string()]);
        b = b
            .set_column_compression(p.clone(), Compression::UNCOMPRESSED)
            .set_column_dictionary_enabled(p.clone(), false)
            .set_column_statistics_enabled(p, EnabledStatistics::None);
    }
    b.build()
}

/// Writes batches to a new Parquet file, one row group per batch, and fsyncs it.
pub(crate) fn write_parquet(
    path: &Path,
    schema: &SchemaRef,
    batches: &[RecordBatch],
    image_col: bool,
) -> Result<()> {
    use crate::error::IoContext;
    let f = std::fs::File::create(path).at(path, "creating")?;
    let perr = |e: parquet::errors::ParquetError| {
        Error::io(path, "writing Parquet", std::io::Error::other(e))
    };
    let mut w = ArrowWriter::try_new(f, schema.clone(), Some(props(image_col))).map_err(perr)?;
    for b in batches {
        w.write(b).map_err(perr)?;
        w.flush().map_err(perr)?;
    }
    let f = w.into_inner().map_err(perr)?;
    f.sync_all().at(path, "fsync")
}

/// `meta/stats.json`: every feature's stats aggregated over all episodes.
pub(crate) fn stats_json(rows: &[EpisodeInfo]) -> Value {
    let mut out = serde_json::Map::new();
    if let Some(first) = rows.first() {
        for key in first.stats.keys() {
            let parts: Vec<&FeatureStats> = rows.iter().filter_map(|r| r.stats.get(key)).collect();
            if let Some(s) = FeatureStats::aggregate(&parts) {
                out.insert(key.clone(), s.to_json(key == IMAGE_KEY));
            }
        }
    }
    Value::Object(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn video_files_share_the_data_files_numbers() {
        assert_eq!(data_file_path(1001).2, "data/chunk-001/file-001.parquet");
        assert_eq!(
            video_file_path(1001),
            "videos/observation.image/chunk-001/file-001.mp4"
        );
    }
}
