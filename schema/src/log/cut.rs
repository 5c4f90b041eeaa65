//! The cut protocol: how any number of writers publish versions of one dataset without ever
//! overwriting each other's files or exposing a partial version.
//!
//! 1. Read `CURRENT` (version N, with its tag) and claim N+1 ([`crate::claim`]); while
//!    another writer holds a live claim, wait and start again.
//! 2. With the claim, read `CURRENT` again: if it moved, give the claim up and start again.
//! 3. Anything already under `versions/vN+1/` is a dead holder's leftover: a complete one
//!    (manifest present, every file matching it, parent N) is rolled forward; any other is
//!    removed, manifest first.
//! 4. List `raw/`: every episode that version N does not hold is pending. Build the version
//!    ([`crate::build`]), renewing the claim as it goes; the manifest is written last.
//! 5. Check the claim, then move `CURRENT` from N to N+1 with a compare-and-swap on its tag
//!    (create-if-absent for the first version): `CURRENT` only moves forward, and only to a
//!    complete version. Release the claim.

use crate::claim::{self, Watch};
use crate::error::{Error, Result};
use crate::handle::{CutInfo, Writer};
use crate::manifest::{Provenance, VersionId, MANIFEST, MANIFEST_SHA};
use crate::published;
use std::time::Duration;

/// How long a waiting cutter sleeps between looks at another writer's claim.
const POLL: Duration = Duration::from_millis(100);

pub(crate) fn cut(w: &mut Writer, provenance: Provenance) -> Result<CutInfo> {
    let mut watch = Watch::default();
    loop {
        let (cur, cur_tag) = published::read_current(w)?;
        published::refresh(w, cur)?;
        let target = VersionId(cur.map_or(0, |c| c.0) + 1);
        let vprefix = format!("{}/", crate::layout::version(&w.prefix, target));
        let leftovers = w.store.list(&vprefix)?;
        if leftovers.is_empty() && w.pending_uuids()?.is_empty() {
            return nothing_to_do(w);
        }
        let store = w.store.clone();
        let Some(mut claim) = claim::try_acquire(
            store.as_ref(),
            &w.prefix,
            target,
            &w.id,
            &w.info.label(),
            w.lease,
            &mut watch,
        )?
        else {
            // Jitter spreads racing waiters apart.
            let jitter = (uuid::Uuid::new_v4().as_u128() % 50) as u64;
            std::thread::sleep(POLL + Duration::from_millis(jitter));
            continue;
        };
        watch = Watch::default();
        if published::read_current(w)?.0 != cur {
            claim.release()?;
            continue;
        }
        // Listed again under the claim: a dead holder may have written until its lease ran out.
        let leftovers = w.store.list(&vprefix)?;
        if !leftovers.is_empty() {
            if complete_leftover(w, target, cur)? {
                tracing::info!(dataset = %w.dir().display(), version = %target, "publishing a version its writer completed but did not publish");
                claim.check()?;
                move_current(w, target, cur_tag.as_deref())?;
                claim.release()?;
                continue;
            }
            remove_leftovers(w, &leftovers)?;
        }
        let pending = w.pending_uuids()?;
        if pending.is_empty() {
            claim.release()?;
            return nothing_to_do(w);
        }
        let n = pending.len() as u64;
        let p = match crate::build::build(w, &mut claim, target, pending, provenance.clone()) {
            Ok(p) => p,
            Err(e) => {
                // A failed build (e.g. ffmpeg died) gives its claim back at once, so the next
                // cut need not wait out the lease; it removes whatever this one left (step 3).
                let _ = claim.release();
                return Err(e);
            }
        };
        claim.check()?;
        move_current(w, target, cur_tag.as_deref())?;
        claim.release()?;
        w.in_published = p.rows.iter().map(|r| r.meta.uuid).collect();
        w.published = Some(p);
        return Ok(CutInfo {
            version: target,
            new_episodes: n,
            created: true,
        });
    }
}

fn nothing_to_do(w: &Writer) -> Result<CutInfo> {
    match &w.published {
        Some(p) => Ok(CutInfo {
            version: p.id,
            new_episodes: 0,
            created: false,
        }),
        None => Err(Error::Empty { path: w.dir() }),
    }
}

/// Moves `CURRENT` forward to `to`, only if it still has the tag `from_tag` read before the
/// claim (absent: the dataset's first version).
fn move_current(w: &Writer, to: VersionId, from_tag: Option<&str>) -> Result<()> {
    let key = crate::layout::current(&w.prefix);
    let body = format!("{to}\n");
    let moved = match from_tag {
        Some(t) => w.store.put_if_match(&key, body.as_bytes(), t)?,
        None => w.store.put_if_absent(&key, body.as_bytes())?,
    };
    match moved {
        Some(_) => Ok(()),
        None => Err(Error::Store(format!(
            "{}: CURRENT changed while this writer held the claim on {to}: another writer broke the protocol (an older beed, or a process paused longer than the lease); {to} is complete but unpublished, and the next cut publishes it or replaces it",
            w.store.display_path(&key).display()
        ))),
    }
}

/// Whether a leftover `versions/<target>/` is complete: it extends `parent`, and every file
/// matches its manifest (hashed in full: roll-forward is rare, and must never publish a bad
/// file).
fn complete_leftover(w: &Writer, target: VersionId, parent: Option<VersionId>) -> Result<bool> {
    let Ok(m) = published::load_manifest(w, target) else {
        return Ok(false);
    };
    if m.parent != parent {
        return Ok(false);
    }
    let vprefix = crate::layout::version(&w.prefix, target);
    for f in &m.files {
        let key = format!("{vprefix}/{}", f.path);
        match w.store.get(&key)? {
            Some((bytes, _)) if crate::fsutil::sha256_hex(&bytes) == f.sha256 => {}
            _ => return Ok(false),
        }
    }
    Ok(true)
}

/// Removes a dead holder's partial version, manifest first, so that it never looks complete.
fn remove_leftovers(w: &Writer, leftovers: &[crate::store::ObjectMeta]) -> Result<()> {
    tracing::warn!(dataset = %w.dir().display(), objects = leftovers.len(), "removing an unfinished version left by a writer whose claim ran out");
    let first = |k: &str| k.ends_with(MANIFEST_SHA) || k.ends_with(MANIFEST);
    for o in leftovers.iter().filter(|o| first(&o.key)) {
        w.store.delete(&o.key)?;
    }
    for o in leftovers.iter().filter(|o| !first(&o.key)) {
        w.store.delete(&o.key)?;
    }
    Ok(())
}
