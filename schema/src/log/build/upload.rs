//! Storing a staged version under its claim: the parent's shared files copied inside the
//! store, the new files put, and the manifest (then its checksum) last, so that a version
//! folder with a manifest is complete.

use super::stage::Staged;
use crate::error::Result;
use crate::log::claim::Claim;
use crate::log::handle::Writer;
use crate::manifest::{MANIFEST, MANIFEST_SHA};

/// Stores `s` as version `s.id` of `w`, renewing `claim` before every write.
pub(super) fn upload(w: &Writer, claim: &mut Claim, s: &Staged) -> Result<()> {
    let vkey = |rel: &str| crate::layout::version_file(&w.prefix, s.id, rel);
    if let Some(parent) = s.parent {
        for rel in &s.copies {
            claim.keep()?;
            w.store.copy(
                &crate::layout::version_file(&w.prefix, parent, rel),
                &vkey(rel),
            )?;
        }
    }
    let tmp = &s.staging.0;
    for f in s
        .manifest
        .files
        .iter()
        .filter(|f| !s.copies.contains(&f.path))
    {
        claim.keep()?;
        w.store.put_file(&vkey(&f.path), &tmp.join(&f.path))?;
    }
    let (json, sha) = s.manifest.encode();
    claim.keep()?;
    w.store.put(&vkey(MANIFEST), &json)?;
    w.store.put(&vkey(MANIFEST_SHA), &sha)?;
    Ok(())
}
