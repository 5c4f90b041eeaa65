//! `beed compare`: the paper's interaction figure for several runs — one PNG with each run's
//! interaction rate over its last 100 episodes, and a Markdown table of the final rates.

use crate::collect::metrics::{self, EpisodeRow};
use crate::runs::RunDir;
use anyhow::{Context, Result};
use std::path::Path;

/// One run's summary.
pub struct Summary {
    /// Run id.
    pub run_id: String,
    /// Method.
    pub method: String,
    /// Episodes in metrics.csv.
    pub episodes: usize,
    /// Interaction rate over the last 100 episodes.
    pub rate_100: f64,
    /// Episodes with an interaction, over the whole run.
    pub interactions: usize,
}

/// Reads the runs' metrics, draws `out`, and returns the summaries.
pub fn compare(data_dir: &Path, run_ids: &[String], out: &Path) -> Result<Vec<Summary>> {
    let mut series = Vec::new();
    let mut sums = Vec::new();
    for id in run_ids {
        let run = RunDir::new(data_dir, id);
        let cfg = run.config().with_context(|| format!("run '{id}'"))?;
        let rows: Vec<EpisodeRow> = read_rows(&run.metrics_csv())?;
        series.push(metrics::rate_series(
            &format!("{} ({id})", cfg.method.as_str()),
            &rows,
        ));
        sums.push(Summary {
            run_id: id.clone(),
            method: cfg.method.as_str().to_string(),
            episodes: rows.len(),
            rate_100: metrics::rate_100(&rows),
            interactions: rows.iter().filter(|r| r.interaction == Some(1)).count(),
        });
    }
    metrics::plot_series(out, &series)?;
    Ok(sums)
}

fn read_rows(path: &Path) -> Result<Vec<EpisodeRow>> {
    let mut rd =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    rd.deserialize()
        .collect::<Result<_, _>>()
        .with_context(|| format!("parsing {}", path.display()))
}

/// The summaries as a Markdown table.
pub fn markdown(sums: &[Summary]) -> String {
    let mut s = String::from("| method | run | episodes | interaction rate (last 100) | episodes with interaction |\n|---|---|---|---|---|\n");
    for x in sums {
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} | {} |\n",
            x.method, x.run_id, x.episodes, x.rate_100, x.interactions
        ));
    }
    s
}
