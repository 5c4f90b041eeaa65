//! The charts of a run, drawn from its `metrics.csv` rows: the rolling interaction rate (the
//! paper's figure), the training losses and the encoder's health, as PNGs in the run folder or
//! as the dashboard's SVGs.

use super::metrics::EpisodeRow;
use anyhow::Result;
use std::path::Path;

/// The rolling interaction rate of a run over its last 100 episodes, as a plot series.
pub fn rate_series(label: &str, rows: &[EpisodeRow]) -> plot::Series {
    let v: Vec<f64> = rows
        .iter()
        .map(|r| r.interaction.unwrap_or(0) as f64)
        .collect();
    plot::Series {
        label: label.to_string(),
        points: plot::rolling_mean(&v, 100),
    }
}

/// The charts of one run: `interaction.png` and `losses.png` in its folder, and the
/// dashboard's SVGs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunChart {
    /// The rolling interaction rate (sim runs).
    Interaction,
    /// The training losses, log-scaled when they span decades, with the horizon curriculum's
    /// steps marked.
    Losses,
    /// The encoder's health on the probe set (the `enc_fc1` units and the lowest convolution's
    /// channels that fire) and the state reward's held-out ROC AUC, all in [0, 1].
    Health,
}

impl RunChart {
    /// Parses `interaction` / `losses` / `health`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "interaction" => Some(Self::Interaction),
            "losses" => Some(Self::Losses),
            "health" => Some(Self::Health),
            _ => None,
        }
    }
}

/// The series of the health chart (episodes without a probe are skipped; an empty series,
/// e.g. the AUC of a Disagreement run, is left out).
pub fn health_series(rows: &[EpisodeRow]) -> Vec<plot::Series> {
    let lowest_conv: Pick = |r| {
        let ch = [
            r.ch_enc0, r.ch_enc1, r.ch_enc2, r.ch_enc3, r.ch_enc4, r.ch_enc5, r.ch_enc6, r.ch_enc7,
        ];
        ch.iter()
            .copied()
            .collect::<Option<Vec<f64>>>()
            .map(|v| v.into_iter().fold(f64::INFINITY, f64::min))
    };
    let pick: [(&str, Pick); 3] = [
        ("enc_fc1 units firing", |r| r.ch_fc1),
        ("lowest convolution's channels firing", lowest_conv),
        ("reward's ROC AUC on held-out examples", |r| r.relevance_auc),
    ];
    series_of(rows, &pick)
}

/// Reads one value of a row, or skips the row.
type Pick = fn(&EpisodeRow) -> Option<f64>;

/// One series per `(label, pick)`, at episode + 1, without the episodes `pick` skips.
fn series_of(rows: &[EpisodeRow], pick: &[(&str, Pick)]) -> Vec<plot::Series> {
    pick.iter()
        .map(|(label, f)| plot::Series {
            label: label.to_string(),
            points: rows
                .iter()
                .filter_map(|r| f(r).map(|v| ((r.episode + 1) as f64, v)))
                .collect(),
        })
        .filter(|s| !s.points.is_empty())
        .collect()
}

/// The series of each loss a run logs (episodes without one are skipped).
pub fn loss_series(rows: &[EpisodeRow]) -> Vec<plot::Series> {
    let pick: [(&str, Pick); 3] = [
        ("VAE", |r| r.vae_loss),
        ("dynamics", |r| r.dynamics_loss),
        ("reward models", |r| r.reward_loss),
    ];
    series_of(rows, &pick)
}

/// Where the dynamics horizon grows: `(episode, "horizon H")`.
pub fn horizon_markers(rows: &[EpisodeRow]) -> Vec<(f64, String)> {
    rows.windows(2)
        .filter(|w| w[1].horizon != w[0].horizon)
        .map(|w| {
            (
                w[1].episode as f64 + 0.5,
                format!("horizon {}", w[1].horizon),
            )
        })
        .collect()
}

/// Draws chart `kind` of a run's `rows` (`label`: method and domain) as a PNG at `path`, or
/// as SVG text when `path` is `None`.
pub fn draw_chart(
    kind: RunChart,
    label: &str,
    rows: &[EpisodeRow],
    path: Option<&Path>,
) -> Result<Option<String>> {
    let (series, markers, chart) = match kind {
        RunChart::Interaction => (vec![rate_series(label, rows)], Vec::new(), rate_chart()),
        RunChart::Health => (
            health_series(rows),
            Vec::new(),
            plot::Chart {
                title: "Encoder and reward health (probe set, after each episode's training)",
                x_label: "episodes collected",
                y_label: "fraction / AUC",
                y_range: Some((0.0, 1.0)),
                integer_x: true,
                ..Default::default()
            },
        ),
        RunChart::Losses => {
            let series = loss_series(rows);
            let ys = series.iter().flat_map(|s| s.points.iter().map(|p| p.1));
            let (lo, hi) = ys.fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
            let log = plot::spans_decades(lo, hi);
            (
                series,
                horizon_markers(rows),
                plot::Chart {
                    title: "Training losses (per episode)",
                    x_label: "episodes collected",
                    y_label: if log { "loss (log scale)" } else { "loss" },
                    log_y: log,
                    integer_x: true,
                    ..Default::default()
                },
            )
        }
    };
    let chart = plot::Chart {
        markers: &markers,
        ..chart
    };
    let res = match path {
        Some(p) => plot::line_chart(p, &chart, &series).map(|_| None),
        None => plot::svg_chart(&chart, &series, &[]).map(Some),
    };
    res.map_err(|e| anyhow::anyhow!("{e}"))
}

/// Writes a run's charts into its folder (and mirrors them): `interaction.png` for a sim run,
/// `losses.png`, and `health.png` for a method that trains an encoder.
pub fn write_charts(
    run: &crate::runs::RunDir,
    label: &str,
    rows: &[EpisodeRow],
    sim: bool,
) -> Result<()> {
    if sim {
        draw_chart(RunChart::Interaction, label, rows, Some(&run.plot()))?;
        run.push("interaction.png")?;
    }
    draw_chart(RunChart::Losses, label, rows, Some(&run.losses_plot()))?;
    run.push("losses.png")?;
    if !health_series(rows).is_empty() {
        draw_chart(RunChart::Health, label, rows, Some(&run.health_plot()))?;
        run.push("health.png")?;
    }
    Ok(())
}

/// The interaction-rate chart: episodes on x, the rate in [0, 1] on y.
fn rate_chart() -> plot::Chart<'static> {
    plot::Chart {
        title: "Interaction with the target (rate over the last 100 episodes)",
        x_label: "episodes collected",
        y_label: "interaction rate",
        y_range: Some((0.0, 1.0)),
        integer_x: true,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collect::metrics::committed_rows;

    /// The health chart reads the committed online A9 door run: `enc_fc1` and the lowest of
    /// the eight convolutions per episode, and no AUC series for a file that has none.
    #[test]
    fn the_health_chart_reads_the_probe_columns() {
        let rows = committed_rows("interaction-round1/door/bee-a9-bf16-s0");
        let s = health_series(&rows);
        assert_eq!(s.len(), 2, "no relevance_auc in this older file");
        let r = &rows[300];
        assert_eq!(s[0].points[300], (301.0, r.ch_fc1.unwrap()));
        let convs = [
            r.ch_enc0, r.ch_enc1, r.ch_enc2, r.ch_enc3, r.ch_enc4, r.ch_enc5, r.ch_enc6, r.ch_enc7,
        ];
        let lowest = convs.iter().map(|c| c.unwrap()).fold(1.0, f64::min);
        assert_eq!(s[1].points[300].1, lowest);
        assert!(
            lowest < r.ch_enc0.unwrap(),
            "the minimum, not the first layer"
        );
        let mut with_auc = rows.clone();
        with_auc[7].relevance_auc = Some(0.8);
        assert_eq!(health_series(&with_auc)[2].points, [(8.0, 0.8)]);
        let svg = draw_chart(RunChart::Health, "bee on door", &rows, None)
            .unwrap()
            .unwrap();
        assert!(svg.contains("enc_fc1 units firing"), "legend");
    }

    /// The committed blocks/bee-s0 run steps its horizon 2 → 4 → 8 → 10: its loss chart marks
    /// each step and goes on a log scale (the VAE loss is in the hundreds, dynamics ~1e-3).
    #[test]
    fn the_loss_chart_marks_the_horizon_curriculum_on_a_log_scale() {
        let rows = committed_rows("interaction-round1/blocks/bee-s0");
        let m = horizon_markers(&rows);
        let labels: Vec<&str> = m.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(labels, ["horizon 4", "horizon 8", "horizon 10"]);
        assert_eq!(m[0].0, 49.5);
        let svg = draw_chart(RunChart::Losses, "bee (blocks)", &rows, None)
            .unwrap()
            .unwrap();
        assert!(svg.contains("loss (log scale)"));
        assert!(svg.contains("horizon 10"));
        if let Ok(p) = std::env::var("BEED_KEEP_CHART") {
            draw_chart(RunChart::Losses, "bee (blocks)", &rows, Some(Path::new(&p))).unwrap();
        }
    }
}
