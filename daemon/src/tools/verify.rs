//! `beed verify`: checks one version of a dataset, or every published version, against its
//! manifest, in a local folder or a bucket (the checks are `schema::verify`).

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
        .map(|v| schema::verify::check_version(store.as_ref(), name, v))
        .collect())
}
