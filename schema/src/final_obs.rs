//! `meta/final_observations/chunk-CCC/file-FFF.parquet`: the observation after each episode's
//! last action (its `s'`), one row per episode that has one. Like the data files, a cut writes
//! new files only for its new episodes and hard-links the parent's, so a file never changes.
//! LeRobot's loader reads `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`,
//! `meta/episodes/*/*.parquet` and `data/*/*.parquet` only, so it never sees these files.

use crate::episode::FinalObservation;
use crate::error::{Error, IoContext, Result};
use crate::lerobot::{self, Feature, Kind, IMAGE_KEY};
use crate::spec::EnvSpec;
use crate::tables::Cols;
use arrow_array::{
    Array, ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, RecordBatch,
    StringArray, StructArray,
};
use arrow_schema::SchemaRef;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder, RowSelection,
    RowSelector,
};
use parquet::arrow::ProjectionMask;
use std::path::Path;
use std::sync::Arc;

/// Folder of the final observation files inside a version (with the trailing `/`).
pub(crate) const DIR: &str = "meta/final_observations/";

/// Rows per row group: a lookup decodes one row group, so keep them small.
const ROW_GROUP_ROWS: usize = 128;

/// Relative path of final observation file number `n` (counted over the whole dataset).
pub(crate) fn file_path(n: u64) -> String {
    let (c, f) = (n / lerobot::CHUNKS_SIZE, n % lerobot::CHUNKS_SIZE);
    format!("{DIR}chunk-{c:03}/file-{f:03}.parquet")
}

/// Whether `rel` (a manifest path) is a final observation file.
pub(crate) fn is_final_file(rel: &str) -> bool {
    rel.starts_with(DIR)
}

/// The columns, sorted by key like the data files'.
fn features(spec: &EnvSpec) -> Vec<Feature> {
    let mut f = vec![
        Feature {
            key: "episode_index".into(),
            kind: Kind::I64,
        },
        Feature {
            key: "frame_index".into(),
            kind: Kind::I64,
        },
        Feature {
            key: IMAGE_KEY.into(),
            kind: Kind::Image,
        },
        Feature {
            key: "observation.state".into(),
            kind: Kind::Vector(spec.state_names.clone()),
        },
        Feature {
            key: "timestamp".into(),
            kind: Kind::F32,
        },
    ];
    if !spec.env_state_names.is_empty() {
        f.push(Feature {
            key: "observation.environment_state".into(),
            kind: Kind::Vector(spec.env_state_names.clone()),
        });
    }
    f.sort_by(|a, b| a.key.cmp(&b.key));
    f
}

/// One final observation to write: its episode, that episode's length, and the observation.
pub(crate) struct Row {
    pub episode_index: u64,
    pub length: u64,
    pub obs: FinalObservation,
}

/// Writes `rows` (ascending `episode_index`) as a new file at `path`, fsynced.
pub(crate) fn write_file(path: &Path, spec: &EnvSpec, rows: &[Row]) -> Result<()> {
    let schema = lerobot::arrow_schema(features(spec));
    let batches = rows
        .chunks(ROW_GROUP_ROWS)
        .map(|group| batch(&schema, spec, group))
        .collect::<Result<Vec<_>>>()?;
    lerobot::write_parquet(path, &schema, &batches, true)
}

fn batch(schema: &SchemaRef, spec: &EnvSpec, rows: &[Row]) -> Result<RecordBatch> {
    let n = rows.len();
    let mut cols: Vec<ArrayRef> = Vec::new();
    for f in features(spec) {
        let col: ArrayRef = match (&f.kind, f.key.as_str()) {
            (Kind::Image, _) => {
                let pngs = rows
                    .iter()
                    .map(|r| {
                        crate::image::encode_png(&r.obs.image, spec.image.width, spec.image.height)
                    })
                    .collect::<Result<Vec<_>>>()?;
                Arc::new(StructArray::new(
                    lerobot::image_fields(),
                    vec![
                        Arc::new(BinaryArray::from_iter_values(pngs.iter())),
                        Arc::new(StringArray::new_null(n)),
                    ],
                    None,
                ))
            }
            (Kind::Vector(names), key) => {
                let flat: Vec<f32> = rows
                    .iter()
                    .flat_map(|r| match key {
                        "observation.state" => &r.obs.state,
                        _ => &r.obs.env_state,
                    })
                    .copied()
                    .collect();
                Arc::new(FixedSizeListArray::new(
                    lerobot::item_field(),
                    names.len() as i32,
                    Arc::new(Float32Array::from(flat)),
                    None,
                ))
            }
            (Kind::F32, _) => Arc::new(Float32Array::from(
                rows.iter().map(|r| r.obs.timestamp).collect::<Vec<_>>(),
            )),
            (_, key) => Arc::new(Int64Array::from(
                rows.iter()
                    .map(|r| match key {
                        "episode_index" => r.episode_index,
                        _ => r.length,
                    } as i64)
                    .collect::<Vec<_>>(),
            )),
        };
        cols.push(col);
    }
    RecordBatch::try_new(schema.clone(), cols)
        .map_err(|e| Error::InvalidSpec(format!("building the final observation columns: {e}")))
}

/// What a reader keeps of one final observation file: its Parquet metadata and which episode
/// each row holds.
pub(crate) struct FileIndex {
    meta: ArrowReaderMetadata,
    /// `episode_index` of each row, strictly ascending.
    pub episodes: Vec<u64>,
}

/// Loads the metadata of the file at `path` and its `episode_index` column (nothing else).
pub(crate) fn load_index(path: &Path) -> Result<FileIndex> {
    let pq = |e: &dyn std::fmt::Display| Error::corrupt(path, format!("Parquet: {e}"));
    let file = std::fs::File::open(path).at(path, "opening")?;
    let meta = ArrowReaderMetadata::load(&file, ArrowReaderOptions::new()).map_err(|e| pq(&e))?;
    let col = meta
        .schema()
        .index_of("episode_index")
        .map_err(|_| Error::corrupt(path, "no column \"episode_index\""))?;
    let mask = ProjectionMask::roots(meta.parquet_schema(), [col]);
    let reader = ParquetRecordBatchReaderBuilder::new_with_metadata(file, meta.clone())
        .with_projection(mask)
        .build()
        .map_err(|e| pq(&e))?;
    let mut episodes: Vec<u64> = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| pq(&e))?;
        let c = Cols {
            path,
            batch: &batch,
        };
        let a = c.get::<Int64Array>("episode_index")?;
        for i in 0..a.len() {
            let e = a.value(i);
            if a.is_null(i) || e < 0 || episodes.last().is_some_and(|p| *p >= e as u64) {
                return Err(Error::corrupt(
                    path,
                    format!(
                        "row {}: episode_index is null or not ascending",
                        episodes.len()
                    ),
                ));
            }
            episodes.push(e as u64);
        }
    }
    Ok(FileIndex { meta, episodes })
}

/// Reads row `row` of the file at `path` (which must hold episode `episode` of `length`
/// steps), the image decoded to `height × width × 3` u8.
pub(crate) fn read_row(
    path: &Path,
    index: &FileIndex,
    row: usize,
    spec: &EnvSpec,
    length: u64,
) -> Result<FinalObservation> {
    let pq = |e: &dyn std::fmt::Display| Error::corrupt(path, format!("Parquet: {e}"));
    let md = index.meta.metadata();
    let mut start = 0usize;
    let mut rg = 0;
    while rg < md.num_row_groups() && start + md.row_group(rg).num_rows() as usize <= row {
        start += md.row_group(rg).num_rows() as usize;
        rg += 1;
    }
    if rg == md.num_row_groups() {
        return Err(Error::corrupt(path, format!("has no row {row}")));
    }
    let file = std::fs::File::open(path).at(path, "opening")?;
    let reader = ParquetRecordBatchReaderBuilder::new_with_metadata(file, index.meta.clone())
        .with_row_groups(vec![rg])
        .with_row_selection(RowSelection::from(vec![
            RowSelector::skip(row - start),
            RowSelector::select(1),
        ]))
        .build()
        .map_err(|e| pq(&e))?;
    let batch = reader
        .into_iter()
        .next()
        .ok_or_else(|| Error::corrupt(path, format!("row {row} is missing")))?
        .map_err(|e| pq(&e))?;
    let c = Cols {
        path,
        batch: &batch,
    };
    let episode = index.episodes[row];
    let bad = |p: String| Error::corrupt(path, format!("episode {episode}: {p}"));
    let frame = c.get::<Int64Array>("frame_index")?.value(0);
    if frame != length as i64 {
        return Err(bad(format!(
            "frame_index is {frame}, the episode has {length} steps"
        )));
    }
    let img = c.get::<StructArray>(IMAGE_KEY)?;
    let bytes = img
        .column_by_name("bytes")
        .and_then(|a| a.as_any().downcast_ref::<BinaryArray>())
        .ok_or_else(|| bad("image column has no binary `bytes` field".into()))?;
    let (image, w, h) = crate::image::decode_png(bytes.value(0)).map_err(bad)?;
    if (w, h) != (spec.image.width, spec.image.height) {
        return Err(bad(format!(
            "image is {w}x{h}, the spec says {}x{}",
            spec.image.width, spec.image.height
        )));
    }
    let vec = |key: &str, n: usize| -> Result<Vec<f32>> {
        if n == 0 {
            return Ok(Vec::new());
        }
        let a = c.get::<FixedSizeListArray>(key)?;
        let v = a
            .values()
            .as_any()
            .downcast_ref::<Float32Array>()
            .ok_or_else(|| bad(format!("{key} is not float32")))?;
        if a.value_length() as usize != n {
            return Err(bad(format!(
                "{key} has {} values, the spec declares {n}",
                a.value_length()
            )));
        }
        Ok(v.values()[a.offset() * n..(a.offset() + 1) * n].to_vec())
    };
    Ok(FinalObservation {
        image,
        state: vec("observation.state", spec.state_names.len())?,
        env_state: vec("observation.environment_state", spec.env_state_names.len())?,
        timestamp: c.get::<Float32Array>("timestamp")?.value(0),
    })
}
