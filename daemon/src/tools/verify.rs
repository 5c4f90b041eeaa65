//! `beed verify`: checks one version of a dataset, or every published version, against its
//! manifest, in a local folder or a bucket, and that every model snapshot its episodes name is
//! there or was not kept on purpose (the checks are `schema::verify`).

use anyhow::{Context, Result};
use schema::manifest::VersionId;
use schema::store::Location;

pub use schema::verify::VersionCheck;

/// Checks version `version` (or every published version) of dataset `name` at `data_dir`.
pub fn verify(
    data_dir: &Location,
    name: &str,
    version: Option<VersionId>,
) -> Result<Vec<VersionCheck>> {
    let store = data_dir.open()?;
    if schema::published::spec(store.as_ref(), name)?.is_none() {
        anyhow::bail!("no dataset '{name}' in {data_dir}");
    }
    let versions = match version {
        Some(v) => vec![v],
        None => schema::verify::versions(store.as_ref(), name)
            .with_context(|| format!("listing the versions of '{name}'"))?,
    };
    Ok(versions
        .into_iter()
        .map(|v| {
            let mut c = schema::verify::check_version(store.as_ref(), name, v);
            if c.problems.is_empty() {
                c.problems = schema::verify::check_policies(store.as_ref(), name, v);
            }
            c
        })
        .collect())
}

/// Runs `beed verify`: prints each version's result; fails when any is bad.
pub fn command(data_dir: &schema::store::Location, dataset: &str) -> Result<()> {
    let (name, v) = super::pull::parse_dataset(dataset)?;
    let checks = verify(data_dir, &name, v)?;
    let mut bad = 0;
    for c in &checks {
        if c.problems.is_empty() {
            println!(
                "{name}@{}: ok ({} files, {} bytes)",
                c.version, c.files, c.bytes
            );
        } else {
            bad += 1;
            println!("{name}@{}: {} bad file(s)", c.version, c.problems.len());
            for p in &c.problems {
                println!("  {p}");
            }
        }
    }
    if checks.is_empty() {
        println!("{name}: no published version");
    }
    if bad > 0 {
        anyhow::bail!(
            "{bad} of {} version(s) of '{name}' failed verification",
            checks.len()
        );
    }
    Ok(())
}
