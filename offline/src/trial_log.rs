//! The per-trial record of a foresight evaluation: `OUT/trials.csv`, with `OUT/trials.json`
//! beside it saying what the trials were run with. Each trial's row is appended and fsynced as
//! the trial ends, so an interrupted `eval foresight`, run again with the same settings, keeps
//! its finished trials and runs only the missing ones (a larger `--trials` extends an evaluation
//! the same way). Trial t is seeded with seed + t, so the rows of a resumed evaluation are those
//! of an uninterrupted one, save their seconds.

use crate::error::{io, OfflineError, Result};
use crate::foresight::{csv_field, ForesightConfig, TrialResult};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The CSV header of `trials.csv`.
pub const HEADER: &str = "policy,trial,seed,success,last_plan_score,seconds";
/// The per-trial rows.
pub const CSV_FILE: &str = "trials.csv";
/// The settings the rows were run with.
pub const SETTINGS_FILE: &str = "trials.json";

/// Everything a trial's outcome depends on, save its number.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialSettings {
    /// Downstream task name.
    pub task: String,
    /// `pixel` or `reward`.
    pub cost: String,
    /// sha256 of the reward classifier's weights, for `--cost reward`.
    pub reward_sha256: Option<String>,
    /// Planner settings.
    pub planner: ForesightConfig,
    /// What the convolutions compute in.
    pub precision: String,
    /// libtorch threads (a different count may change the float results).
    pub threads: usize,
    /// Trial t's seed is `seed + t`.
    pub seed: u64,
    /// The policies in table order: label, and the sha256 of its SV2P weights (none for random
    /// actions).
    pub policies: Vec<(String, Option<String>)>,
}

/// `trials.csv` open for appending, with the rows already in it.
pub struct TrialLog {
    path: PathBuf,
    file: File,
    settings: TrialSettings,
    done: HashMap<(String, usize), TrialResult>,
}

impl TrialLog {
    /// Opens `out`'s record for `settings`: a new one if `out` has none, else the rows already
    /// there, which must have been run with the same settings. A row cut short by a crash is
    /// dropped.
    pub fn open(out: &Path, settings: &TrialSettings) -> Result<Self> {
        let path = out.join(CSV_FILE);
        let json = out.join(SETTINGS_FILE);
        let resume = |problem: String| {
            OfflineError::Config(format!(
            "{} holds trials of an earlier evaluation, but {problem}. Run with that evaluation's \
             settings to resume it, or choose another --out (or delete {} and {} to run every \
             trial again)",
            out.display(),
            path.display(),
            json.display()
        ))
        };
        let mut done = HashMap::new();
        if path.exists() {
            if !json.exists() {
                return Err(resume(format!(
                    "{} is missing (written by an older bee-offline?), so they cannot be checked",
                    json.display()
                )));
            }
            let text = io(&json, std::fs::read_to_string(&json))?;
            let old: TrialSettings = serde_json::from_str(&text)
                .map_err(|e| resume(format!("{} does not parse ({e})", json.display())))?;
            if let Some(diff) = first_difference(&old, settings) {
                return Err(resume(diff));
            }
            let text = io(&path, std::fs::read_to_string(&path))?;
            // A crash can cut the last row short: keep what ends in a newline.
            let whole = text.rfind('\n').map_or(0, |i| i + 1);
            for (n, line) in text[..whole].lines().enumerate() {
                if n == 0 {
                    if line != HEADER {
                        return Err(resume(format!("its header is not '{HEADER}'")));
                    }
                    continue;
                }
                let (label, r) = parse_row(line, settings.seed).ok_or_else(|| {
                    resume(format!("its line {} is not a trial row: '{line}'", n + 1))
                })?;
                if done.insert((label, r.trial), r).is_some() {
                    return Err(resume(format!("its line {} repeats a trial", n + 1)));
                }
            }
            if whole == 0 {
                // A crash while the header was written: no trial ran yet.
                schema::fsutil::write_synced(&path, format!("{HEADER}\n").as_bytes())?;
            } else {
                let f = io(&path, OpenOptions::new().write(true).open(&path))?;
                io(&path, f.set_len(whole as u64))?;
                io(&path, f.sync_all())?;
            }
        } else {
            let body = serde_json::to_vec_pretty(settings)
                .map_err(|e| OfflineError::Config(format!("trial settings: {e}")))?;
            schema::fsutil::write_synced(&json, &body)?;
            schema::fsutil::write_synced(&path, format!("{HEADER}\n").as_bytes())?;
            schema::fsutil::fsync_dir(out)?;
        }
        let file = io(&path, OpenOptions::new().append(true).open(&path))?;
        Ok(TrialLog {
            path,
            file,
            settings: settings.clone(),
            done,
        })
    }

    /// The result of `policy`'s trial `trial`, if it was run before.
    pub fn finished(&self, policy: &str, trial: usize) -> Option<&TrialResult> {
        self.done.get(&(policy.to_string(), trial))
    }

    /// How many trials the record holds.
    pub fn len(&self) -> usize {
        self.done.len()
    }

    /// Whether the record holds no trial.
    pub fn is_empty(&self) -> bool {
        self.done.is_empty()
    }

    /// Appends `policy`'s trial durably.
    pub fn append(&mut self, policy: &str, r: &TrialResult) -> Result<()> {
        let line = row(policy, self.settings.seed, r);
        io(&self.path, self.file.write_all(line.as_bytes()))?;
        io(&self.path, self.file.sync_data())?;
        self.done.insert((policy.to_string(), r.trial), r.clone());
        Ok(())
    }

    /// Rewrites `trials.csv` with every row, by policy (table order) and trial (write, fsync,
    /// rename), and closes it.
    pub fn finish(self) -> Result<()> {
        let order: HashMap<&str, usize> = (self.settings.policies.iter().enumerate())
            .map(|(i, (l, _))| (l.as_str(), i))
            .collect();
        let mut rows: Vec<(&(String, usize), &TrialResult)> = self.done.iter().collect();
        rows.sort_by_key(|((l, t), _)| (order.get(l.as_str()).copied(), *t));
        let mut text = format!("{HEADER}\n");
        for ((l, _), r) in rows {
            text += &row(l, self.settings.seed, r);
        }
        let tmp = self.path.with_extension("csv.tmp");
        schema::fsutil::write_synced(&tmp, text.as_bytes())?;
        io(&self.path, std::fs::rename(&tmp, &self.path))?;
        let dir = self.path.parent().unwrap_or(Path::new("."));
        Ok(schema::fsutil::fsync_dir(dir)?)
    }
}

/// One CSV row (the label quoted where it holds a comma or a quote).
fn row(policy: &str, seed: u64, r: &TrialResult) -> String {
    format!(
        "{},{},{},{},{},{:.3}\n",
        csv_field(policy),
        r.trial,
        seed + r.trial as u64,
        r.success,
        r.last_plan_score.map(|s| s.to_string()).unwrap_or_default(),
        r.seconds
    )
}

/// Parses a row written by [`row`]; the label is everything before the last five fields.
fn parse_row(line: &str, seed: u64) -> Option<(String, TrialResult)> {
    let mut f = line.rsplitn(6, ',');
    let seconds: f64 = f.next()?.parse().ok()?;
    let score = match f.next()? {
        "" => None,
        s => Some(s.parse().ok()?),
    };
    let success: bool = f.next()?.parse().ok()?;
    let row_seed: u64 = f.next()?.parse().ok()?;
    let trial: usize = f.next()?.parse().ok()?;
    let label = f.next()?;
    let label = match label.strip_prefix('"').and_then(|l| l.strip_suffix('"')) {
        Some(l) => l.replace("\"\"", "\""),
        None => label.to_string(),
    };
    (row_seed == seed + trial as u64).then_some((
        label,
        TrialResult {
            trial,
            success,
            last_plan_score: score,
            seconds,
        },
    ))
}

/// The first setting that differs, said as "X: A there, B now".
fn first_difference(old: &TrialSettings, new: &TrialSettings) -> Option<String> {
    let (a, b) = (
        serde_json::to_value(old).ok()?,
        serde_json::to_value(new).ok()?,
    );
    let (a, b) = (a.as_object()?, b.as_object()?);
    b.iter().find_map(|(k, v)| {
        let o = a.get(k).unwrap_or(&serde_json::Value::Null);
        (o != v).then(|| format!("its {k} was {o} and is {v} now"))
    })
}
