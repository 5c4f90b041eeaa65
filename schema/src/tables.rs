//! The episodes and tasks tables of a version (Parquet): writing them, and reading them back
//! with typed errors.

use crate::episode::EpisodeMeta;
use crate::error::{Error, Result};
use crate::lerobot::{write_parquet, EpisodeInfo, VideoSpan};
use crate::stats::FeatureStats;
use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    Array, ArrayRef, BooleanArray, Int64Array, ListArray, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// Reads every batch of a Parquet file held in memory (`path` names it in errors).
pub(crate) fn read_batches(path: &Path, data: bytes::Bytes) -> Result<Vec<RecordBatch>> {
    let bad = |e: &dyn std::fmt::Display| Error::corrupt(path, format!("Parquet: {e}"));
    let r = ParquetRecordBatchReaderBuilder::try_new(data)
        .map_err(|e| bad(&e))?
        .with_batch_size(1 << 16)
        .build()
        .map_err(|e| bad(&e))?;
    r.map(|b| b.map_err(|e| bad(&e))).collect()
}

/// Typed access to a batch's columns by name.
pub(crate) struct Cols<'a> {
    pub path: &'a Path,
    pub batch: &'a RecordBatch,
}

impl<'a> Cols<'a> {
    /// The column `name` as array type `A`, or a corrupt-file error naming both.
    pub fn get<A: Array + 'static>(&self, name: &str) -> Result<&'a A> {
        self.batch
            .column_by_name(name)
            .ok_or_else(|| Error::corrupt(self.path, format!("no column {name:?}")))?
            .as_any()
            .downcast_ref::<A>()
            .ok_or_else(|| Error::corrupt(self.path, format!("column {name:?} has the wrong type")))
    }

    fn u64(&self, name: &str, i: usize) -> Result<u64> {
        let a = self.get::<Int64Array>(name)?;
        if a.is_null(i) || a.value(i) < 0 {
            return Err(Error::corrupt(
                self.path,
                format!("column {name:?} row {i} is null or negative"),
            ));
        }
        Ok(a.value(i) as u64)
    }

    fn string(&self, name: &str, i: usize) -> Result<Option<String>> {
        let a = self.get::<StringArray>(name)?;
        Ok((!a.is_null(i)).then(|| a.value(i).to_string()))
    }

    /// Whether the table has column `name` (columns added in later minor versions).
    fn has(&self, name: &str) -> bool {
        self.batch.column_by_name(name).is_some()
    }

    /// The policy columns of row `i` (schema 1.3): all three or none.
    fn policy(&self, i: usize) -> Result<Option<crate::PolicyRef>> {
        if !self.has("policy_sha256") {
            return Ok(None);
        }
        let seq = self.get::<Int64Array>("policy_seq")?;
        match (
            self.string("policy_run", i)?,
            self.string("policy_sha256", i)?,
        ) {
            (None, None) if seq.is_null(i) => Ok(None),
            (Some(run), Some(sha256)) if !seq.is_null(i) => Ok(Some(crate::PolicyRef {
                run,
                seq: self.u64("policy_seq", i)?,
                sha256,
            })),
            _ => Err(Error::corrupt(
                self.path,
                format!(
                    "row {i}: policy_run, policy_seq and policy_sha256 must be all set or all null"
                ),
            )),
        }
    }

    /// The camera's video columns of row `i` (schema 1.4), absent in PNG datasets.
    fn video_span(&self, i: usize) -> Result<Option<VideoSpan>> {
        let k = |c: &str| format!("videos/{}/{c}", crate::lerobot::IMAGE_KEY);
        if !self.has(&k("file_index")) {
            return Ok(None);
        }
        let f64_at = |c: &str| -> Result<f64> {
            let a = self.get::<arrow_array::Float64Array>(&k(c))?;
            if a.is_null(i) || !a.value(i).is_finite() {
                return Err(Error::corrupt(
                    self.path,
                    format!("column {:?} row {i} is null or not finite", k(c)),
                ));
            }
            Ok(a.value(i))
        };
        Ok(Some(VideoSpan {
            chunk: self.u64(&k("chunk_index"), i)?,
            file: self.u64(&k("file_index"), i)?,
            from_timestamp: f64_at("from_timestamp")?,
            to_timestamp: f64_at("to_timestamp")?,
        }))
    }

    fn req_string(&self, name: &str, i: usize) -> Result<String> {
        self.string(name, i)?
            .ok_or_else(|| Error::corrupt(self.path, format!("column {name:?} row {i} is null")))
    }
}

/// Reads the episodes table, checking that `episode_index` and the frame ranges are contiguous.
pub(crate) fn read_episodes(
    path: &Path,
    data: bytes::Bytes,
    tasks: &[String],
) -> Result<Vec<EpisodeInfo>> {
    let mut out = Vec::new();
    for batch in read_batches(path, data)? {
        let c = Cols {
            path,
            batch: &batch,
        };
        let stat_keys: Vec<String> = batch
            .schema()
            .fields()
            .iter()
            .filter_map(|f| {
                f.name()
                    .strip_prefix("stats/")?
                    .strip_suffix("/count")
                    .map(str::to_string)
            })
            .collect();
        for i in 0..batch.num_rows() {
            let task_index = c.u64("task_index", i)?;
            let task = tasks.get(task_index as usize).ok_or_else(|| {
                Error::corrupt(
                    path,
                    format!("row {i}: task_index {task_index} is not in meta/tasks.parquet"),
                )
            })?;
            let uuid_s = c.req_string("uuid", i)?;
            let mut stats = BTreeMap::new();
            for key in &stat_keys {
                let list = |name: &str| -> Option<Vec<f64>> {
                    let a = c.get::<ListArray>(&format!("stats/{key}/{name}")).ok()?;
                    let v = a.value(i);
                    let v = v.as_any().downcast_ref::<arrow_array::Float64Array>()?;
                    Some(v.values().to_vec())
                };
                let count = c
                    .get::<ListArray>(&format!("stats/{key}/count"))?
                    .value(i)
                    .as_any()
                    .downcast_ref::<Int64Array>()
                    .and_then(|a| a.values().first().copied())
                    .unwrap_or(0);
                let s = FeatureStats::from_named(list, count as u64).ok_or_else(|| {
                    Error::corrupt(path, format!("stats of {key:?} are incomplete"))
                })?;
                stats.insert(key.clone(), s);
            }
            let seed = c.get::<UInt64Array>("seed")?;
            let start = c.get::<UInt64Array>("start_unix_ns")?;
            let inter = c.get::<BooleanArray>("interaction")?;
            let row = EpisodeInfo {
                episode_index: c.u64("episode_index", i)?,
                length: c.u64("length", i)?,
                from_index: c.u64("dataset_from_index", i)?,
                to_index: c.u64("dataset_to_index", i)?,
                task_index,
                data_chunk: c.u64("data/chunk_index", i)?,
                data_file: c.u64("data/file_index", i)?,
                meta: EpisodeMeta {
                    uuid: uuid_s.parse().map_err(|e| {
                        Error::corrupt(path, format!("row {i}: uuid {uuid_s:?}: {e}"))
                    })?,
                    run_id: c.req_string("run_id", i)?,
                    method: c.req_string("method", i)?,
                    domain: c.req_string("domain", i)?,
                    task: task.clone(),
                    seed: seed.value(i),
                    run_episode_index: c.u64("run_episode_index", i)?,
                    interaction: (!inter.is_null(i)).then(|| inter.value(i)),
                    truncation: c.string("truncation", i)?,
                    start_unix_ns: start.value(i),
                    policy: c.policy(i)?,
                },
                stats,
                video: c.video_span(i)?,
            };
            let expect_from = out.last().map(|p: &EpisodeInfo| p.to_index).unwrap_or(0);
            if row.episode_index != out.len() as u64
                || row.from_index != expect_from
                || row.to_index != row.from_index + row.length
                || row.length == 0
            {
                return Err(Error::corrupt(
                    path,
                    format!(
                        "row {i}: episode {} frames {}..{} (length {}) breaks the contiguous order",
                        row.episode_index, row.from_index, row.to_index, row.length
                    ),
                ));
            }
            out.push(row);
        }
    }
    Ok(out)
}

/// Reads `meta/tasks.parquet`: the task texts in `task_index` order.
pub(crate) fn read_tasks(path: &Path, data: bytes::Bytes) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for batch in read_batches(path, data)? {
        let c = Cols {
            path,
            batch: &batch,
        };
        for i in 0..batch.num_rows() {
            if c.u64("task_index", i)? != out.len() as u64 {
                return Err(Error::corrupt(
                    path,
                    format!("row {i}: task_index is not {}", out.len()),
                ));
            }
            out.push(c.req_string("task", i)?);
        }
    }
    Ok(out)
}

const META_COLS: [&str; 6] = [
    "uuid",
    "run_id",
    "method",
    "domain",
    "seed",
    "run_episode_index",
];

/// Writes the episodes table (`meta/episodes/chunk-000/file-000.parquet`).
pub(crate) fn write_episodes(path: &Path, rows: &[EpisodeInfo], tasks: &[String]) -> Result<()> {
    let i64col = |f: &dyn Fn(&EpisodeInfo) -> u64| -> ArrayRef {
        Arc::new(Int64Array::from(
            rows.iter().map(|r| f(r) as i64).collect::<Vec<_>>(),
        ))
    };
    let strcol = |f: &dyn Fn(&EpisodeInfo) -> Option<String>| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let mut tasks_b = ListBuilder::new(StringBuilder::new());
    for r in rows {
        tasks_b.values().append_value(&tasks[r.task_index as usize]);
        tasks_b.append(true);
    }
    let mut cols: Vec<(String, ArrayRef)> = vec![
        ("episode_index".into(), i64col(&|r| r.episode_index)),
        ("tasks".into(), Arc::new(tasks_b.finish())),
        ("length".into(), i64col(&|r| r.length)),
        ("data/chunk_index".into(), i64col(&|r| r.data_chunk)),
        ("data/file_index".into(), i64col(&|r| r.data_file)),
        ("dataset_from_index".into(), i64col(&|r| r.from_index)),
        ("dataset_to_index".into(), i64col(&|r| r.to_index)),
        ("meta/episodes/chunk_index".into(), i64col(&|_| 0)),
        ("meta/episodes/file_index".into(), i64col(&|_| 0)),
        ("task_index".into(), i64col(&|r| r.task_index)),
        ("uuid".into(), strcol(&|r| Some(r.meta.uuid.to_string()))),
        ("run_id".into(), strcol(&|r| Some(r.meta.run_id.clone()))),
        ("method".into(), strcol(&|r| Some(r.meta.method.clone()))),
        ("domain".into(), strcol(&|r| Some(r.meta.domain.clone()))),
        (
            "seed".into(),
            Arc::new(UInt64Array::from(
                rows.iter().map(|r| r.meta.seed).collect::<Vec<_>>(),
            )),
        ),
        (
            "run_episode_index".into(),
            i64col(&|r| r.meta.run_episode_index),
        ),
        (
            "interaction".into(),
            Arc::new(BooleanArray::from(
                rows.iter().map(|r| r.meta.interaction).collect::<Vec<_>>(),
            )),
        ),
        ("truncation".into(), strcol(&|r| r.meta.truncation.clone())),
        (
            "start_unix_ns".into(),
            Arc::new(UInt64Array::from(
                rows.iter()
                    .map(|r| r.meta.start_unix_ns)
                    .collect::<Vec<_>>(),
            )),
        ),
        (
            "policy_run".into(),
            strcol(&|r| r.meta.policy.as_ref().map(|p| p.run.clone())),
        ),
        (
            "policy_seq".into(),
            Arc::new(Int64Array::from(
                rows.iter()
                    .map(|r| r.meta.policy.as_ref().map(|p| p.seq as i64))
                    .collect::<Vec<_>>(),
            )),
        ),
        (
            "policy_sha256".into(),
            strcol(&|r| r.meta.policy.as_ref().map(|p| p.sha256.clone())),
        ),
    ];
    debug_assert!(META_COLS.iter().all(|c| cols.iter().any(|(k, _)| k == c)));
    if rows.first().is_some_and(|r| r.video.is_some()) {
        let span = |r: &EpisodeInfo| {
            r.video.ok_or_else(|| {
                Error::corrupt(
                    path,
                    format!(
                        "episode {} has no video in a video dataset",
                        r.episode_index
                    ),
                )
            })
        };
        let spans = rows.iter().map(span).collect::<Result<Vec<_>>>()?;
        let k = |c: &str| format!("videos/{}/{c}", crate::lerobot::IMAGE_KEY);
        let i64s = |f: &dyn Fn(&VideoSpan) -> u64| -> ArrayRef {
            Arc::new(Int64Array::from(
                spans.iter().map(|v| f(v) as i64).collect::<Vec<_>>(),
            ))
        };
        let f64s = |f: &dyn Fn(&VideoSpan) -> f64| -> ArrayRef {
            Arc::new(arrow_array::Float64Array::from(
                spans.iter().map(f).collect::<Vec<_>>(),
            ))
        };
        cols.push((k("chunk_index"), i64s(&|v| v.chunk)));
        cols.push((k("file_index"), i64s(&|v| v.file)));
        cols.push((k("from_timestamp"), f64s(&|v| v.from_timestamp)));
        cols.push((k("to_timestamp"), f64s(&|v| v.to_timestamp)));
    }
    if let Some(first) = rows.first() {
        for (key, s0) in &first.stats {
            let mut count_b = ListBuilder::new(arrow_array::builder::Int64Builder::new());
            for r in rows {
                let c = r.stats.get(key).map(|s| s.count).unwrap_or(0);
                count_b.values().append_value(c as i64);
                count_b.append(true);
            }
            for (si, (name, _)) in s0.named().into_iter().enumerate() {
                let mut b = ListBuilder::new(arrow_array::builder::Float64Builder::new());
                for r in rows {
                    let s = r.stats.get(key).ok_or_else(|| {
                        Error::corrupt(
                            path,
                            format!("episode {} has no stats for {key}", r.episode_index),
                        )
                    })?;
                    b.values().append_slice(s.named()[si].1);
                    b.append(true);
                }
                cols.push((format!("stats/{key}/{name}"), Arc::new(b.finish())));
            }
            cols.push((format!("stats/{key}/count"), Arc::new(count_b.finish())));
        }
    }
    let fields: Vec<Field> = cols
        .iter()
        .map(|(k, a)| Field::new(k, a.data_type().clone(), true))
        .collect();
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), cols.into_iter().map(|(_, a)| a).collect())
        .map_err(|e| Error::corrupt(path, format!("building the episodes table: {e}")))?;
    write_parquet(path, &schema, &[batch], false)
}

/// Writes `meta/tasks.parquet`: a pandas frame indexed by task text with a `task_index` column.
pub(crate) fn write_tasks(path: &Path, tasks: &[String]) -> Result<()> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "beed-schema", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    let schema = Arc::new(
        Schema::new(vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("task", DataType::Utf8, true),
        ])
        .with_metadata(std::collections::HashMap::from([(
            "pandas".to_string(),
            pandas.to_string(),
        )])),
    );
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Int64Array::from(
                (0..tasks.len() as i64).collect::<Vec<_>>(),
            )),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(|e| Error::corrupt(path, format!("building the tasks table: {e}")))?;
    write_parquet(path, &schema, &[batch], false)
}
