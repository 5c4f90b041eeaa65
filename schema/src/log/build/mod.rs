//! Building a version under its claim, in two steps: [`stage`] reads the pending episodes from
//! `raw/`, orders them by commit stamp, assigns their `episode_index` and frame `index`, and
//! writes the new files and the manifest in a private staging folder; [`upload`] stores them
//! (the parent's unchanged data files copied inside the store: a hard link locally, a
//! server-side copy on S3) with the manifest last. Nothing is visible to readers until the
//! caller moves `CURRENT`.

mod stage;
mod upload;

use super::claim::Claim;
use super::handle::{Published, Writer};
use crate::error::Result;
use crate::manifest::{Provenance, VersionId};

pub(crate) use stage::BEED_META;

/// Builds version `id` of `w` (the claim on it held) from its published version and the
/// committed episodes `pending`, and stores it; `CURRENT` is left to the caller.
pub(crate) fn build(
    w: &Writer,
    claim: &mut Claim,
    id: VersionId,
    pending: Vec<uuid::Uuid>,
    provenance: Provenance,
) -> Result<Published> {
    let staged = stage::stage(w, claim, id, pending, provenance)?;
    upload::upload(w, claim, &staged)?;
    Ok(staged.into_published())
}
