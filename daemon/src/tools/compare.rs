//! `beed compare`: the paper's interaction figure for several runs — one PNG with each run's
//! interaction rate over its last 100 episodes, a second one (`<out>-losses.png`) with their
//! VAE and dynamics losses, and a Markdown table of the final rates.

use crate::collect::metrics::{self, EpisodeRow};
use crate::runs::RunDir;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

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

/// Where `compare` draws the loss curves that go with the figure `out`: `<stem>-losses.png`.
pub fn losses_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or("comparison".into(), |s| s.to_string_lossy());
    out.with_file_name(format!("{stem}-losses.png"))
}

/// One loss of one run, as a mean over the last 10 episodes that have it.
fn loss_series(
    label: String,
    rows: &[EpisodeRow],
    pick: fn(&EpisodeRow) -> Option<f64>,
) -> plot::Series {
    let (x, v): (Vec<f64>, Vec<f64>) = rows
        .iter()
        .filter_map(|r| {
            pick(r)
                .filter(|v| v.is_finite() && *v > 0.0)
                .map(|v| (r.episode as f64 + 1.0, v))
        })
        .unzip();
    let points = plot::rolling_mean(&v, 10)
        .into_iter()
        .zip(x)
        .map(|((_, m), x)| (x, m))
        .collect();
    plot::Series { label, points }
}

/// Reads the runs' metrics, draws `out` and its loss curves, and returns the summaries.
pub fn compare(data_dir: &Path, run_ids: &[String], out: &Path) -> Result<Vec<Summary>> {
    let mut series = Vec::new();
    let mut losses = Vec::new();
    let mut sums = Vec::new();
    for id in run_ids {
        let run = RunDir::new(data_dir, id);
        let cfg = run.config().with_context(|| format!("run '{id}'"))?;
        let rows: Vec<EpisodeRow> = read_rows(&run.metrics_csv())?;
        series.push(metrics::rate_series(
            &format!("{} ({id})", cfg.method.as_str()),
            &rows,
        ));
        losses.push(loss_series(format!("VAE ({id})"), &rows, |r| r.vae_loss));
        losses.push(loss_series(format!("dynamics ({id})"), &rows, |r| {
            r.dynamics_loss
        }));
        sums.push(Summary {
            run_id: id.clone(),
            method: cfg.method.as_str().to_string(),
            episodes: rows.len(),
            rate_100: metrics::rate_100(&rows),
            interactions: rows.iter().filter(|r| r.interaction == Some(1)).count(),
        });
    }
    metrics::plot_series(out, &series)?;
    let chart = plot::Chart {
        title: "Training losses (mean over the last 10 episodes)",
        x_label: "episodes collected",
        y_label: "loss (log scale)",
        y_range: None,
        log_y: true,
    };
    plot::line_chart(&losses_path(out), &chart, &losses).map_err(|e| anyhow::anyhow!("{e}"))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(episode: usize, vae: Option<f64>) -> EpisodeRow {
        EpisodeRow {
            episode,
            interaction: Some(0),
            progress_m: 0.0,
            mean_reward: 0.0,
            vae_loss: vae,
            dynamics_loss: None,
            reward_loss: None,
            horizon: 2,
            plan_s: 0.0,
            step_s: 0.0,
            train_s: 0.0,
            commit_s: 0.0,
            checkpoint_s: 0.0,
            interaction_rate_100: 0.0,
        }
    }

    #[test]
    fn loss_curves_skip_episodes_without_a_loss_and_sit_beside_the_figure() {
        let rows = [row(0, Some(4.0)), row(1, None), row(2, Some(2.0))];
        let s = loss_series("VAE".into(), &rows, |r| r.vae_loss);
        assert_eq!(s.points, vec![(1.0, 4.0), (3.0, 3.0)]);
        assert!(loss_series("d".into(), &rows, |r| r.dynamics_loss)
            .points
            .is_empty());
        assert_eq!(
            losses_path(Path::new("out/fig.png")),
            Path::new("out/fig-losses.png")
        );
    }
}
