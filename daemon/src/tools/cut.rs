//! `beed cut`: publishes every committed episode of a dataset as a new version now.

use anyhow::{Context, Result};

/// Runs `beed cut`.
pub fn command(data_dir: &schema::store::Location, dataset: &str) -> Result<()> {
    let info = schema::WriterInfo::new("beed cut", env!("CARGO_PKG_VERSION"));
    let mut w = schema::Dataset::open_existing(data_dir.open()?, dataset, info)
        .with_context(|| format!("opening dataset '{dataset}' in {data_dir}"))?;
    // Opening already publishes what is pending (recovery); this cut catches the rest.
    let cut = w.cut_version(schema::Provenance {
        reason: "beed cut".into(),
        ..Default::default()
    })?;
    println!(
        "{dataset}@{} holds {} episodes (every committed episode)",
        cut.version,
        w.published_episodes()
    );
    Ok(())
}
