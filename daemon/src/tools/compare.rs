//! `beed compare`: the paper's interaction figure for several runs. Runs are run ids in a data
//! dir or run folders given by path (any folder with `metrics.csv` and `config.toml`, such as
//! `docs/results/interaction/blocks/bee-s0`). With `--group-by name`, runs of one domain whose
//! names differ only by a `-s<seed>` suffix form one group. Per domain it draws `<domain>.png` (each group's
//! interaction rate over the last 100 episodes against episodes: the mean over its seeds, with a
//! standard-error band, or with `--band t95` a 95% t-interval over seeds, the statistic of
//! `docs/results/PROTOCOL.md`) and `<domain>-losses.png` (each group's mean VAE and dynamics losses),
//! and it reports each run's final rate with its 95% Wilson interval and each group's mean ±
//! standard error over seeds.

use crate::collect::charts;
use crate::collect::metrics::EpisodeRow;
use crate::runs::config::RunConfig;
use crate::runs::RunDir;
use anyhow::{bail, Context, Result};
use plot::stats::{mean_se, t975, wilson};
use std::path::{Path, PathBuf};

/// How runs are grouped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GroupBy {
    /// Every run is its own group.
    #[default]
    Run,
    /// Runs whose names differ only by `-s<seed>` form one group.
    Name,
}

impl std::str::FromStr for GroupBy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "run" => Ok(Self::Run),
            "name" => Ok(Self::Name),
            o => Err(format!("unknown grouping '{o}': use run or name")),
        }
    }
}

/// What the band around a group's mean curve shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BandKind {
    /// Mean ± one standard error over seeds.
    #[default]
    Se,
    /// The 95% t-interval over seeds: mean ± t(0.975, n − 1) standard errors.
    T95,
}

impl std::str::FromStr for BandKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "se" => Ok(Self::Se),
            "t95" => Ok(Self::T95),
            o => Err(format!("unknown band '{o}': use se or t95")),
        }
    }
}

/// One run's metrics and what it was.
pub struct RunMetrics {
    /// Run id or folder name.
    pub name: String,
    /// Domain (blocks, door, drawer, panda).
    pub domain: String,
    /// Method.
    pub method: String,
    /// Rows of `metrics.csv`.
    pub rows: Vec<EpisodeRow>,
}

/// One run's final rate.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// Run id or folder name.
    pub name: String,
    /// Its group.
    pub group: String,
    /// Domain.
    pub domain: String,
    /// Method.
    pub method: String,
    /// Episodes in metrics.csv.
    pub episodes: usize,
    /// Episodes with an interaction among the last 100 (or fewer, in a short run).
    pub last_k: usize,
    /// How many episodes that is (100, or the run's length if shorter).
    pub last_n: usize,
    /// 95% Wilson interval of the final rate.
    pub wilson: (f64, f64),
    /// Episodes with an interaction over the whole run.
    pub interactions: usize,
}

impl RunSummary {
    /// Interaction rate over the last 100 episodes.
    pub fn rate(&self) -> f64 {
        if self.last_n == 0 {
            0.0
        } else {
            self.last_k as f64 / self.last_n as f64
        }
    }
}

/// One group's final rate over its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupSummary {
    /// Group name.
    pub name: String,
    /// Domain.
    pub domain: String,
    /// Runs (seeds) in it.
    pub runs: usize,
    /// Mean of the runs' final rates.
    pub mean: f64,
    /// Standard error of that mean (`None` with one run).
    pub se: Option<f64>,
}

/// What `compare` found and drew.
pub struct Report {
    /// Every run, in the order given.
    pub runs: Vec<RunSummary>,
    /// Every group, in order of first appearance.
    pub groups: Vec<GroupSummary>,
    /// The PNGs written.
    pub figures: Vec<PathBuf>,
}

/// `name` without a trailing `-s<digits>`.
pub fn strip_seed(name: &str) -> &str {
    match name.rsplit_once("-s") {
        Some((head, seed))
            if !head.is_empty() && !seed.is_empty() && seed.bytes().all(|b| b.is_ascii_digit()) =>
        {
            head
        }
        _ => name,
    }
}

/// Reads a run given as a folder path (holding `metrics.csv` and `config.toml`) or as a run id
/// in `data_dir`.
pub fn load_run(data_dir: &Path, arg: &str) -> Result<RunMetrics> {
    let as_path = Path::new(arg);
    let (dir, name) = if as_path.join("metrics.csv").is_file() {
        let name = as_path
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| arg.to_string());
        (as_path.to_path_buf(), name)
    } else {
        let run = RunDir::new(data_dir, arg);
        if !run.metrics_csv().is_file() {
            bail!(
                "'{arg}' is neither a folder with metrics.csv nor a run in {} (no {})",
                data_dir.display(),
                run.metrics_csv().display()
            );
        }
        (
            run.metrics_csv()
                .parent()
                .expect("in a folder")
                .to_path_buf(),
            arg.to_string(),
        )
    };
    let cfg_path = dir.join("config.toml");
    let cfg = RunConfig::from_toml(
        &std::fs::read_to_string(&cfg_path)
            .with_context(|| format!("reading {}", cfg_path.display()))?,
    )
    .with_context(|| format!("in {}", cfg_path.display()))?;
    let domain = if cfg.robot.is_some() {
        crate::runs::config::ROBOT_DOMAIN.to_string()
    } else {
        cfg.domain.clone()
    };
    Ok(RunMetrics {
        name,
        domain,
        method: cfg.method.as_str().to_string(),
        rows: read_rows(&dir.join("metrics.csv"))?,
    })
}

fn read_rows(path: &Path) -> Result<Vec<EpisodeRow>> {
    let mut rd =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    rd.deserialize()
        .collect::<Result<_, _>>()
        .with_context(|| format!("parsing {}", path.display()))
}

/// A run's final rate and interval.
pub fn summarize(run: &RunMetrics, group: &str) -> RunSummary {
    let tail = &run.rows[run.rows.len().saturating_sub(100)..];
    let hit = |r: &EpisodeRow| r.interaction == Some(1);
    let last_k = tail.iter().filter(|r| hit(r)).count();
    RunSummary {
        name: run.name.clone(),
        group: group.to_string(),
        domain: run.domain.clone(),
        method: run.method.clone(),
        episodes: run.rows.len(),
        last_k,
        last_n: tail.len(),
        wilson: wilson(last_k, tail.len()),
        interactions: run.rows.iter().filter(|r| hit(r)).count(),
    }
}

/// Points `(x, y)` of a line.
pub type Curve = Vec<(f64, f64)>;

/// Points `(x, low, high)` of a shaded band.
pub type Band = Vec<(f64, f64, f64)>;

/// Per episode (1-based x), the mean over `curves` of each curve's value there, with the band
/// `kind` asks for (none for one curve); only episodes every curve reaches.
pub fn mean_curve(curves: &[Curve], kind: BandKind) -> (Curve, Band) {
    let len = curves.iter().map(Vec::len).min().unwrap_or(0);
    let k = match kind {
        BandKind::Se => 1.0,
        BandKind::T95 => t975(curves.len().saturating_sub(1)),
    };
    let (mut line, mut band) = (Vec::with_capacity(len), Vec::new());
    for i in 0..len {
        let vals: Vec<f64> = curves.iter().map(|c| c[i].1).collect();
        let (m, se) = mean_se(&vals).expect("at least one curve");
        let x = curves[0][i].0;
        line.push((x, m));
        if let Some(se) = se {
            band.push((x, m - k * se, m + k * se));
        }
    }
    (line, band)
}

/// One loss of one run, as `(episode, mean over the last 10 episodes that have it)`.
fn loss_curve(rows: &[EpisodeRow], pick: fn(&EpisodeRow) -> Option<f64>) -> Vec<(f64, f64)> {
    let (x, v): (Vec<f64>, Vec<f64>) = rows
        .iter()
        .filter_map(|r| {
            pick(r)
                .filter(|v| v.is_finite() && *v > 0.0)
                .map(|v| (r.episode as f64 + 1.0, v))
        })
        .unzip();
    plot::rolling_mean(&v, 10)
        .into_iter()
        .zip(x)
        .map(|((_, m), x)| (x, m))
        .collect()
}

/// Reads the runs, groups them, draws one figure and one loss chart per domain into `out_dir`,
/// and returns the summaries.
pub fn compare(
    data_dir: &Path,
    args: &[String],
    out_dir: &Path,
    by: GroupBy,
    band: BandKind,
) -> Result<Report> {
    let runs: Vec<RunMetrics> = args
        .iter()
        .map(|a| load_run(data_dir, a))
        .collect::<Result<_>>()?;
    let key = |r: &RunMetrics| match by {
        GroupBy::Run => r.name.clone(),
        GroupBy::Name => strip_seed(&r.name).to_string(),
    };
    // Groups are per domain: docs/results/interaction/<domain>/bee-s0 and another domain's
    // bee-s0 are different experiments.
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let k = key(r);
        match groups
            .iter_mut()
            .find(|(g, m)| *g == k && runs[m[0]].domain == r.domain)
        {
            Some((_, v)) => v.push(i),
            None => groups.push((k, vec![i])),
        }
    }
    let mut summaries = Vec::new();
    let mut group_sums = Vec::new();
    for (name, members) in &groups {
        let domain = &runs[members[0]].domain;
        let sums: Vec<(usize, RunSummary)> = members
            .iter()
            .map(|&i| (i, summarize(&runs[i], name)))
            .collect();
        let (mean, se) =
            mean_se(&sums.iter().map(|(_, s)| s.rate()).collect::<Vec<_>>()).expect("a run");
        group_sums.push(GroupSummary {
            name: name.clone(),
            domain: domain.clone(),
            runs: members.len(),
            mean,
            se,
        });
        summaries.extend(sums);
    }
    // Keep the runs in the order given.
    summaries.sort_by_key(|(i, _)| *i);
    let summaries: Vec<RunSummary> = summaries.into_iter().map(|(_, s)| s).collect();
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let mut figures = Vec::new();
    let mut domains: Vec<&str> = Vec::new();
    for (_, m) in &groups {
        let d = runs[m[0]].domain.as_str();
        if !domains.contains(&d) {
            domains.push(d);
        }
    }
    for domain in domains {
        let in_domain: Vec<&(String, Vec<usize>)> = groups
            .iter()
            .filter(|(_, m)| runs[m[0]].domain == domain)
            .collect();
        let (mut series, mut bands, mut losses) = (Vec::new(), Vec::new(), Vec::new());
        for (name, members) in &in_domain {
            let label = match members.len() {
                1 => name.clone(),
                n => format!("{name} ({n} seeds)"),
            };
            let curves: Vec<_> = members
                .iter()
                .map(|&i| charts::rate_series("", &runs[i].rows).points)
                .collect();
            let (line, shade) = mean_curve(&curves, band);
            series.push(plot::Series {
                label,
                points: line,
            });
            bands.push(shade);
            for (what, pick) in [
                (
                    "VAE",
                    (|r: &EpisodeRow| r.vae_loss) as fn(&EpisodeRow) -> Option<f64>,
                ),
                ("dynamics", |r: &EpisodeRow| r.dynamics_loss),
            ] {
                let curves: Vec<_> = members
                    .iter()
                    .map(|&i| loss_curve(&runs[i].rows, pick))
                    .filter(|c| !c.is_empty())
                    .collect();
                if !curves.is_empty() {
                    losses.push(plot::Series {
                        label: format!("{what} ({name})"),
                        points: mean_curve(&curves, band).0,
                    });
                }
            }
        }
        let title =
            format!("{domain}: interaction with the target (rate over the last 100 episodes)");
        let chart = plot::Chart {
            title: &title,
            x_label: "episodes collected",
            y_label: match band {
                BandKind::Se => "interaction rate (mean over seeds ± s.e.)",
                BandKind::T95 => "interaction rate (mean over seeds, 95% t-interval)",
            },
            y_range: Some((0.0, 1.0)),
            log_y: false,
            integer_x: true,
            ..Default::default()
        };
        let fig = out_dir.join(format!("{domain}.png"));
        plot::line_chart_with_bands(&fig, &chart, &series, &bands)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let title = format!("{domain}: training losses (mean over the last 10 episodes and seeds)");
        let chart = plot::Chart {
            title: &title,
            x_label: "episodes collected",
            y_label: "loss (log scale)",
            y_range: None,
            log_y: true,
            integer_x: true,
            ..Default::default()
        };
        let lfig = out_dir.join(format!("{domain}-losses.png"));
        plot::line_chart(&lfig, &chart, &losses).map_err(|e| anyhow::anyhow!("{e}"))?;
        figures.extend([fig, lfig]);
    }
    Ok(Report {
        runs: summaries,
        groups: group_sums,
        figures,
    })
}

/// The report as two Markdown tables: runs, then groups.
pub fn markdown(r: &Report) -> String {
    let mut s = String::from(
        "| domain | run | method | episodes | final rate (last 100) | 95% Wilson | episodes with interaction |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for x in &r.runs {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.2} ({}/{}) | [{:.2}, {:.2}] | {} |\n",
            x.domain,
            x.name,
            x.method,
            x.episodes,
            x.rate(),
            x.last_k,
            x.last_n,
            x.wilson.0,
            x.wilson.1,
            x.interactions
        ));
    }
    s.push_str(
        "\n| domain | group | runs | final rate, mean ± s.e. over seeds |\n|---|---|---|---|\n",
    );
    for g in &r.groups {
        let se =
            g.se.map_or("(one seed)".to_string(), |e| format!("± {e:.3}"));
        s.push_str(&format!(
            "| {} | {} | {} | {:.3} {} |\n",
            g.domain, g.name, g.runs, g.mean, se
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_suffixes_are_stripped_and_nothing_else() {
        assert_eq!(strip_seed("bee-s0"), "bee");
        assert_eq!(strip_seed("smm-released-s12"), "smm-released");
        assert_eq!(strip_seed("blocks-bee-s1"), "blocks-bee");
        assert_eq!(strip_seed("bee-every-update"), "bee-every-update");
        assert_eq!(strip_seed("bee-s"), "bee-s");
        assert_eq!(strip_seed("-s3"), "-s3");
        assert_eq!(strip_seed("bee-sx1"), "bee-sx1");
    }

    #[test]
    fn mean_curve_is_the_pointwise_mean_with_its_standard_error() {
        let a = vec![(1.0, 0.0), (2.0, 0.5), (3.0, 1.0)];
        let b = vec![(1.0, 1.0), (2.0, 0.5)];
        let (line, band) = mean_curve(&[a.clone(), b.clone()], BandKind::Se);
        assert_eq!(line, vec![(1.0, 0.5), (2.0, 0.5)]);
        // sd of {0, 1} is √0.5, s.e. √0.5/√2 = 0.5.
        assert!((band[0].1 - 0.0).abs() < 1e-12 && (band[0].2 - 1.0).abs() < 1e-12);
        assert_eq!((band[1].1, band[1].2), (0.5, 0.5));
        // Two seeds: the 95% t-interval is 12.706 standard errors each side.
        let (_, t) = mean_curve(&[a.clone(), b], BandKind::T95);
        assert!((t[0].1 - (0.5 - 12.706 * 0.5)).abs() < 1e-9 && (t[0].2 - 6.853).abs() < 1e-9);
        let (one, no_band) = mean_curve(&[a], BandKind::T95);
        assert_eq!(one.len(), 3);
        assert!(no_band.is_empty());
    }

    /// A run folder as `scripts/interaction/run.sh` commits it: config.toml and metrics.csv,
    /// with an interaction in every `every`-th episode.
    fn folder(root: &Path, domain: &str, name: &str, episodes: usize, every: usize) -> String {
        let dir = root.join(domain).join(name);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("config.toml"),
            format!("domain = \"{domain}\"\nmethod = \"smm\"\n"),
        )
        .unwrap();
        let mut w = csv::Writer::from_path(dir.join("metrics.csv")).unwrap();
        for e in 0..episodes {
            w.serialize(EpisodeRow {
                episode: e,
                interaction: Some(u8::from(e % every == 0)),
                vae_loss: Some(100.0 / (e + 1) as f64),
                ..Default::default()
            })
            .unwrap();
        }
        w.flush().unwrap();
        dir.display().to_string()
    }

    #[test]
    fn folders_group_by_name_into_seed_means_with_wilson_intervals() {
        let tmp = tempfile::tempdir().unwrap();
        let runs = [
            folder(tmp.path(), "door", "smm-s0", 150, 2),
            folder(tmp.path(), "door", "smm-s1", 120, 4),
            folder(tmp.path(), "drawer", "smm-s0", 50, 5),
        ];
        let out = tmp.path().join("figs");
        let r = compare(
            Path::new("/nonexistent"),
            &runs,
            &out,
            GroupBy::Name,
            BandKind::T95,
        )
        .unwrap();
        // A run of another domain with the same name is its own group.
        // Each run's last 100 episodes: 50/100, 25/100 and 10/50.
        let k: Vec<_> = r.runs.iter().map(|s| (s.last_k, s.last_n)).collect();
        assert_eq!(k, vec![(50, 100), (25, 100), (10, 50)]);
        assert_eq!(r.runs[0].wilson, wilson(50, 100));
        assert!(r.runs[0].wilson.0 < 0.5 && r.runs[0].wilson.1 > 0.5);
        assert_eq!(
            r.groups.len(),
            2,
            "door/smm and drawer/smm are different groups"
        );
        let door = &r.groups[0];
        assert_eq!((door.name.as_str(), door.runs), ("smm", 2));
        assert!((door.mean - 0.375).abs() < 1e-12);
        // s.e. of {0.5, 0.25}: sd 0.1768 / √2 = 0.125.
        assert!((door.se.unwrap() - 0.125).abs() < 1e-9);
        assert_eq!(r.groups[1].se, None);
        for f in [
            "door.png",
            "door-losses.png",
            "drawer.png",
            "drawer-losses.png",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        let md = markdown(&r);
        assert!(md.contains("| door | smm | 2 | 0.375 ± 0.125 |"), "{md}");
        // Without grouping, the two door runs stay apart.
        let r = compare(
            Path::new("/nonexistent"),
            &runs[..2],
            &out,
            GroupBy::Run,
            BandKind::Se,
        )
        .unwrap();
        assert_eq!(r.groups.len(), 2);
        // A name that is neither a folder nor a run says so.
        let e = compare(
            tmp.path(),
            &["nope".into()],
            &out,
            GroupBy::Run,
            BandKind::Se,
        )
        .err()
        .unwrap();
        assert!(format!("{e:#}").contains("neither a folder"), "{e:#}");
    }
}
