//! The claim on the next version: the one object that decides, before anything is written
//! under `versions/vN/`, which of several racing cutters builds version N.
//!
//! `claims/vNNNNNN.json` is created with put-if-absent and carries a lease. Its holder renews
//! it (compare-and-swap on its tag) at least every third of the lease while it builds, and
//! checks it before each write. A claim is stale, and may be taken over with a
//! compare-and-swap on the stale tag (so only one cutter breaks it), when either:
//! - this process has seen the same tag for a whole lease (its own clock only, so immune to
//!   clock skew between machines), or
//! - the holder's own `lease_until` is more than a lease in the past by this clock (skew up
//!   to a lease is tolerated; it spares a fresh process the wait after a crash), or
//! - the holder ran on this machine, in this pid namespace, and its process is gone (a local
//!   crash is recovered at once).

use crate::error::{Error, Result};
use crate::manifest::VersionId;
use crate::store::Store;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// The lease of a claim unless a writer sets another.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(30);

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Body {
    version: String,
    holder: String,
    writer: String,
    host: String,
    pid: u32,
    lease_ms: u64,
    lease_until_unix_ms: u64,
    /// The kernel boot and pid namespace of the holder: with `host`, where `pid` means
    /// something.
    #[serde(default)]
    pid_scope: String,
}

pub(crate) fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default()
}

/// This process's boot id and pid namespace (empty where unknown: then no pid is trusted).
fn pid_scope() -> String {
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").unwrap_or_default();
    let ns = std::fs::read_link("/proc/self/ns/pid").unwrap_or_default();
    match (boot.trim(), ns.to_string_lossy()) {
        ("", _) => String::new(),
        (_, n) if n.is_empty() => String::new(),
        (b, n) => format!("{b}/{n}"),
    }
}

/// True when the holder provably died: it ran in this very process scope (same host, boot and
/// pid namespace) and its pid no longer runs (absent, or a zombie).
fn holder_is_dead(b: &Body) -> bool {
    if b.pid_scope.is_empty() || b.pid_scope != pid_scope() || b.host != host() {
        return false;
    }
    match std::fs::read_to_string(format!("/proc/{}/stat", b.pid)) {
        Err(_) => true,
        // The state follows the parenthesised command name.
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with(['Z', 'X'])),
    }
}

/// What this process has seen of another holder's claim (to judge staleness by its own clock).
#[derive(Debug, Default)]
pub(crate) struct Watch {
    seen: Option<(String, Instant)>,
}

impl Watch {
    /// How long the tag `etag` has been seen unchanged.
    fn unchanged_for(&mut self, etag: &str) -> Duration {
        match &self.seen {
            Some((t, since)) if t == etag => since.elapsed(),
            _ => {
                self.seen = Some((etag.to_string(), Instant::now()));
                Duration::ZERO
            }
        }
    }
}

/// A claim this writer holds.
pub(crate) struct Claim<'a> {
    store: &'a dyn Store,
    key: String,
    etag: String,
    body: Body,
    renewed: Instant,
    lease: Duration,
}

/// Key of the claim on version `v` of the dataset under `prefix`.
pub(crate) fn key(prefix: &str, v: VersionId) -> String {
    crate::layout::claim(prefix, v)
}

/// Tries to claim version `v`: `None` while another cutter holds a live claim on it.
pub(crate) fn try_acquire<'a>(
    store: &'a dyn Store,
    prefix: &str,
    v: VersionId,
    holder: &str,
    writer: &str,
    lease: Duration,
    watch: &mut Watch,
) -> Result<Option<Claim<'a>>> {
    let key = key(prefix, v);
    let body = Body {
        version: v.to_string(),
        holder: holder.to_string(),
        writer: writer.to_string(),
        host: host(),
        pid: std::process::id(),
        lease_ms: lease.as_millis() as u64,
        lease_until_unix_ms: now_ms() + lease.as_millis() as u64,
        pid_scope: pid_scope(),
    };
    let bytes = serde_json::to_vec(&body).expect("a claim serializes");
    let won = |etag: String| Claim {
        store,
        key: key.clone(),
        etag,
        body: body.clone(),
        renewed: Instant::now(),
        lease,
    };
    if let Some(etag) = store.put_if_absent(&key, &bytes)? {
        return Ok(Some(won(etag)));
    }
    let Some((old, etag)) = store.get(&key)? else {
        // Released between the two calls: the next attempt may win it.
        return Ok(None);
    };
    let theirs: Option<Body> = serde_json::from_slice(&old).ok();
    let their_lease = theirs
        .as_ref()
        .map(|b| Duration::from_millis(b.lease_ms))
        .unwrap_or(lease);
    let expired_by_their_clock = theirs
        .as_ref()
        .is_some_and(|b| b.lease_until_unix_ms + b.lease_ms < now_ms());
    let stale = watch.unchanged_for(&etag) >= their_lease
        || expired_by_their_clock
        || theirs.as_ref().is_some_and(holder_is_dead);
    if !stale {
        return Ok(None);
    }
    match &theirs {
        Some(b) => tracing::warn!(
            claim = %store.display_path(&key).display(), writer = %b.writer, host = %b.host, pid = b.pid,
            "taking over a stale claim"
        ),
        None => {
            tracing::warn!(claim = %store.display_path(&key).display(), "taking over an unreadable stale claim")
        }
    }
    Ok(store.put_if_match(&key, &bytes, &etag)?.map(won))
}

impl Claim<'_> {
    fn lost(&self) -> Error {
        Error::Store(format!(
            "{}: this writer lost its claim on {} (its lease of {:?} ran out, and another writer took the cut over); nothing was published, the episodes stay committed",
            self.store.display_path(&self.key).display(),
            self.body.version,
            self.lease
        ))
    }

    /// Renews the lease if a third of it has passed; fails if the claim was taken over.
    pub(crate) fn keep(&mut self) -> Result<()> {
        if self.renewed.elapsed() < self.lease / 3 {
            return Ok(());
        }
        self.body.lease_until_unix_ms = now_ms() + self.lease.as_millis() as u64;
        let bytes = serde_json::to_vec(&self.body).expect("a claim serializes");
        match self.store.put_if_match(&self.key, &bytes, &self.etag)? {
            Some(t) => {
                self.etag = t;
                self.renewed = Instant::now();
                Ok(())
            }
            None => Err(self.lost()),
        }
    }

    /// Fails unless the claim is still this writer's (checked just before `CURRENT` moves).
    pub(crate) fn check(&mut self) -> Result<()> {
        self.keep()?;
        match self.store.head(&self.key)? {
            Some(m) if m.etag == self.etag => Ok(()),
            _ => Err(self.lost()),
        }
    }

    /// Gives the claim up (after `CURRENT` has moved, or when there was nothing to cut).
    pub(crate) fn release(self) -> Result<()> {
        if matches!(self.store.head(&self.key)?, Some(m) if m.etag == self.etag) {
            self.store.delete(&self.key)?;
        }
        Ok(())
    }
}
