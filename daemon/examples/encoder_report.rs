//! The encoder ablation's table and figures from its committed replays
//! (`docs/results/encoder/<domain>/<arm>-s<seed>[-bf16].csv`, written by `encoder_health`).
//!
//! ```text
//! cargo run --release -p daemon --example encoder_report -- docs/results/encoder
//! ```
//!
//! Prints a markdown table (per domain, arm and precision: which seeds pass criterion 1 and
//! criterion 2 of docs/results/encoder/README.md, and each seed's readings at the last probe)
//! and draws, per domain, `<domain>-example-spread.png` (criterion 1's reading) and
//! `<domain>-example-snr.png` (criterion 2's: the example spread over the mean σ): per arm the
//! mean over seeds with the seeds' range as a band, on a log axis. Criterion 2 is computed
//! from each row's channels, spread and σ, so replays written before it existed are judged too.
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// One probe row of a replay.
struct Row {
    episode: f64,
    min_conv: f64,
    fc: f64,
    sigma: f64,
    example_spread: f64,
    /// Criterion 1, as the replay judged it.
    alive: bool,
}

impl Row {
    /// Criterion 2 (`bee::probe::EncoderReport::alive`), from the row's readings.
    fn alive_snr(&self) -> bool {
        bee::probe::channels_alive(self.min_conv, self.fc)
            && bee::probe::latent_alive(self.example_spread, self.sigma)
    }

    /// Criterion 2's reading: the example spread over the mean σ.
    fn snr(&self) -> f64 {
        self.example_spread / self.sigma
    }
}

fn read(path: &Path) -> Result<Vec<Row>> {
    let mut rd = csv::Reader::from_path(path).with_context(|| path.display().to_string())?;
    let h = rd.headers()?.clone();
    let col = |name: &str| h.iter().position(|c| c == name).context(name.to_string());
    let ch: Vec<usize> = (0..8)
        .map(|i| col(&format!("ch_enc{i}")))
        .collect::<Result<_>>()?;
    let (ep, fc, sig, ex, al) = (
        col("episode")?,
        col("ch_fc1")?,
        col("mean_sigma")?,
        col("example_spread")?,
        col("alive")?,
    );
    let mut rows = Vec::new();
    for r in rd.records() {
        let r = r?;
        let f = |i: usize| r[i].parse::<f64>().unwrap_or(f64::NAN);
        rows.push(Row {
            episode: f(ep),
            min_conv: ch.iter().map(|&i| f(i)).fold(f64::INFINITY, f64::min),
            fc: f(fc),
            sigma: f(sig),
            example_spread: f(ex),
            alive: &r[al] == "1",
        });
    }
    Ok(rows)
}

/// A criterion on a replay: alive at every probe in its last third.
fn passes(rows: &[Row], alive: fn(&Row) -> bool) -> bool {
    let last = rows.last().map_or(0.0, |r| r.episode);
    let from = (last + 1.0) * 2.0 / 3.0;
    let judged: Vec<&Row> = rows.iter().filter(|r| r.episode >= from).collect();
    !judged.is_empty() && judged.iter().all(|r| alive(r))
}

/// What a figure plots of each row.
type Reading = fn(&Row) -> f64;

fn c1(r: &Row) -> bool {
    r.alive
}

fn c2(r: &Row) -> bool {
    r.alive_snr()
}

fn main() -> Result<()> {
    let root = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/results/encoder".into());
    let root = Path::new(&root);
    // (domain, arm + precision) → seed → rows
    let mut runs: BTreeMap<(String, String), BTreeMap<u32, Vec<Row>>> = BTreeMap::new();
    for d in std::fs::read_dir(root)? {
        let d = d?.path();
        if !d.is_dir() {
            continue;
        }
        let domain = d.file_name().unwrap().to_string_lossy().to_string();
        for f in std::fs::read_dir(&d)? {
            let f = f?.path();
            let name = f.file_name().unwrap().to_string_lossy().to_string();
            let Some(stem) = name.strip_suffix(".csv") else {
                continue;
            };
            let Some((arm, rest)) = stem.split_once("-s") else {
                continue;
            };
            let (seed, prec) = rest.split_once('-').unwrap_or((rest, "fp32"));
            let key = (domain.clone(), format!("{arm} {prec}"));
            runs.entry(key)
                .or_default()
                .insert(seed.parse()?, read(&f)?);
        }
    }
    println!("| domain | arm, precision | seeds passing criterion 1 | criterion 2 | per seed at the last probe: example spread / spread÷σ / lowest conv channel fraction / enc_fc1 units / mean σ |");
    println!("|---|---|---|---|---|");
    for ((domain, arm), seeds) in &runs {
        let count = |c: fn(&Row) -> bool| seeds.values().filter(|r| passes(r, c)).count();
        let per: Vec<String> = seeds
            .iter()
            .map(|(s, r)| {
                let l = r.last().expect("a replay has rows");
                let fails: Vec<&str> = [(c1 as fn(&Row) -> bool, "1"), (c2, "2")]
                    .into_iter()
                    .filter(|(c, _)| !passes(r, *c))
                    .map(|(_, n)| n)
                    .collect();
                format!(
                    "s{s}{} {:.4} / {:.2} / {:.2} / {:.2} / {:.2}",
                    if fails.is_empty() {
                        String::new()
                    } else {
                        format!(" (fails {})", fails.join(", "))
                    },
                    l.example_spread,
                    l.snr(),
                    l.min_conv,
                    l.fc,
                    l.sigma
                )
            })
            .collect();
        println!(
            "| {domain} | {arm} | {} of {n} | {} of {n} | {} |",
            count(c1),
            count(c2),
            per.join("; "),
            n = seeds.len(),
        );
    }
    let domains: Vec<String> = runs.keys().map(|(d, _)| d.clone()).collect();
    let readings: [(&str, &str, Reading); 2] = [
        ("example-spread", "example spread", |r| r.example_spread),
        ("example-snr", "example spread ÷ mean σ", Row::snr),
    ];
    for domain in domains.iter().collect::<std::collections::BTreeSet<_>>() {
        for (file, what, read) in readings {
            let mut series = Vec::new();
            let mut bands = Vec::new();
            for ((d, arm), seeds) in &runs {
                if d != domain {
                    continue;
                }
                let n = seeds.values().map(Vec::len).min().unwrap_or(0);
                let mut pts = Vec::new();
                let mut band = Vec::new();
                for i in 0..n {
                    let v: Vec<f64> = seeds.values().map(|r| read(&r[i]).max(1e-5)).collect();
                    let x = seeds.values().next().expect("one seed")[i].episode;
                    let mean = v.iter().sum::<f64>() / v.len() as f64;
                    let (lo, hi) = v
                        .iter()
                        .fold((f64::INFINITY, 0.0f64), |(a, b), &y| (a.min(y), b.max(y)));
                    pts.push((x, mean));
                    band.push((x, lo, hi));
                }
                series.push(plot::Series {
                    label: format!("{arm} ({} seeds)", seeds.len()),
                    points: pts,
                });
                bands.push(band);
            }
            let path = root.join(format!("{domain}-{file}.png"));
            let title = format!("{domain}: {what} in the VAE-only replay, lr 1e-3");
            let y_label = format!("{what} (mean over seeds, band: range)");
            plot::line_chart_with_bands(
                &path,
                &plot::Chart {
                    title: &title,
                    x_label: "episode",
                    y_label: &y_label,
                    log_y: true,
                    integer_x: true,
                    markers: &[(39.5, "last third judged from here".to_string())],
                    ..Default::default()
                },
                &series,
                &bands,
            )?;
            eprintln!("wrote {}", path.display());
        }
    }
    Ok(())
}
