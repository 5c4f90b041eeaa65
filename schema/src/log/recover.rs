//! Recovery when a writer opens a dataset: removes provably abandoned temporary files, checks
//! the version `CURRENT` names, and publishes committed episodes that no version holds yet
//! (finishing or removing a version that a dead writer left half-cut).

use crate::error::{Error, Result};
use crate::handle::Writer;
use crate::manifest::{Provenance, VersionId};
use crate::published;
use std::time::Duration;

/// A temporary file older than this is abandoned: writes and cuts finish far sooner, so no
/// live writer still owns it.
pub const ABANDONED_AFTER: Duration = Duration::from_secs(3600);

/// The published versions of the local dataset folder `dir`, oldest first: the folders
/// `vNNNNNN` with a manifest, up to the one `CURRENT` names (a folder above it is an
/// unfinished cut).
pub(crate) fn list_versions(dir: &std::path::Path) -> Result<Vec<VersionId>> {
    published::versions_in(&crate::store::LocalStore::new(dir), "")
}

pub(crate) fn recover(w: &mut Writer) -> Result<()> {
    let swept = w.store.sweep_abandoned(&w.prefix, ABANDONED_AFTER)?;
    if swept > 0 {
        tracing::info!(dataset = %w.dir().display(), files = swept, "removed abandoned temporary files");
    }
    let (cur, _) = published::read_current(w)?;
    published::refresh(w, cur)?;
    // On a local disk the newest version is hashed in full at open, as it always was; in an
    // object store that would download the whole dataset at every collector start, so there
    // sizes are checked (by `refresh`) and `beed verify` hashes.
    if let (Some(root), Some(p)) = (w.store.local_root(), &w.published) {
        let vdir = root.join(crate::layout::version(&w.prefix, p.id));
        p.manifest.verify_files(&vdir)?;
    }
    let next = VersionId(cur.map_or(0, |c| c.0) + 1);
    let leftovers = !w
        .store
        .list(&format!("{}/", crate::layout::version(&w.prefix, next)))?
        .is_empty();
    if leftovers || !w.pending_uuids()?.is_empty() {
        let prov = Provenance {
            reason: "recovery".into(),
            ..Default::default()
        };
        match w.cut_version(prov) {
            Ok(_) | Err(Error::Empty { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}
