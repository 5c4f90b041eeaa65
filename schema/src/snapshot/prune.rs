//! Pruning old snapshots without removing one that a collector is acting with or that a
//! committed episode names.
//!
//! A collector *claims* the snapshot it is about to load: it writes a lease,
//! `models/<run>/acting/<collector>.json`, then checks that no tombstone names the snapshot
//! ([`Snapshots::claim`]). The pruner reads the leases (L1), then asks which snapshots
//! committed episodes name, writes the tombstone of each snapshot it may remove, reads the
//! leases again (L2), takes back the tombstone of any snapshot claimed meanwhile, and only
//! then deletes. On a store where each read sees every write that finished before it (S3, a
//! local folder), every interleaving is safe:
//! - a claim written before L2 is seen by L2, so that snapshot stays;
//! - a claim written after L2 comes after the tombstone, so the collector sees the tombstone,
//!   does not act with it, and reads `LATEST` again (never pruned);
//! - an episode committed with snapshot S before its collector's lease moved on from S is
//!   either under S's lease at L1 or, committed before L1, in the committed episodes the
//!   pruner lists after L1.

use super::{now_unix, Pruned, SnapshotId, Snapshots, ID_IN_NAME, SNAPSHOT_MANIFEST};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// A collector's claim on the snapshot it acts with (`acting/<collector>.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lease {
    /// The collector (its run id).
    pub collector: String,
    /// The snapshot it acts with.
    pub id: SnapshotId,
    /// When it claimed it, seconds since the Unix epoch.
    pub at_unix: u64,
}

impl Snapshots {
    fn lease_key(&self, collector: &str) -> String {
        self.key(&format!("acting/{collector}.json"))
    }

    fn tombstone_key(&self, id: &SnapshotId) -> String {
        self.key(&format!("pruned/{}.json", id.name()))
    }

    /// Claims snapshot `id` for `collector` (one lease per collector, replacing its last):
    /// false if it was pruned or is being pruned, in which case the collector must not act
    /// with it and reads `LATEST` again. Call before fetching it.
    pub fn claim(&self, collector: &str, id: &SnapshotId) -> Result<bool> {
        let lease = Lease {
            collector: collector.to_string(),
            id: id.clone(),
            at_unix: now_unix(),
        };
        let bytes = serde_json::to_vec_pretty(&lease).expect("serialisable");
        self.store.put(&self.lease_key(collector), &bytes)?;
        Ok(self.store.head(&self.tombstone_key(id))?.is_none())
    }

    /// Drops `collector`'s lease (it acts with nothing any more).
    pub fn release(&self, collector: &str) -> Result<()> {
        self.store.delete(&self.lease_key(collector))
    }

    /// Every collector's lease.
    pub fn leases(&self) -> Result<Vec<Lease>> {
        let mut out = Vec::new();
        for o in self.store.list(&self.key("acting/"))? {
            if !o.key.ends_with(".json") {
                continue;
            }
            if let Some((b, _)) = self.store.get(&o.key)? {
                out.push(
                    serde_json::from_slice(&b)
                        .map_err(|e| Error::corrupt(self.store.display_path(&o.key), e))?,
                );
            }
        }
        Ok(out)
    }

    /// The folder names (`<seq>-<id16>`) of the snapshots pruned on purpose (their tombstones).
    pub fn pruned(&self) -> Result<Vec<String>> {
        let mut out: Vec<String> = self
            .store
            .list(&self.key("pruned/"))?
            .into_iter()
            .filter_map(|o| {
                let name = o.key.rsplit('/').next()?.strip_suffix(".json")?;
                Some(name.to_string())
            })
            .collect();
        out.sort();
        Ok(out)
    }

    fn leased(&self) -> Result<HashSet<SnapshotId>> {
        Ok(self.leases()?.into_iter().map(|l| l.id).collect())
    }

    /// Removes every snapshot but `LATEST` (and any newer), the newest `keep` folders, those
    /// a collector has claimed, and those whose id is in `named()` (the ids committed
    /// episodes name, asked for after the leases are read), tombstone first. Unfinished
    /// folders below `LATEST` are removed too (no publish can finish them: `LATEST` has passed
    /// them). Reads only the folder names and the manifests of what it removes, so it is cheap
    /// to call after every publish. Returns the snapshots pruned.
    pub fn prune(
        &self,
        keep: usize,
        named: impl FnOnce() -> Result<HashSet<String>>,
    ) -> Result<Vec<SnapshotId>> {
        let Some(latest) = self.latest()? else {
            return Ok(Vec::new());
        };
        let claimed: HashSet<String> = self.leased()?.iter().map(SnapshotId::name).collect();
        let named: HashSet<String> = named()?
            .iter()
            .filter_map(|sha| sha.get(..ID_IN_NAME).map(str::to_string))
            .collect();
        let mut folders = self.folders()?;
        folders.sort_by_key(|(name, seq)| (*seq, name.clone()));
        let keep_from = folders.len().saturating_sub(keep);
        let (mut doomed, mut unfinished) = (Vec::new(), Vec::new());
        for (i, (name, seq)) in folders.iter().enumerate() {
            let id16 = name.split_once('-').map_or("", |(_, id)| id);
            if *seq >= latest.seq
                || i >= keep_from
                || named.contains(id16)
                || claimed.contains(name)
            {
                continue;
            }
            let rel = format!("{name}/{SNAPSHOT_MANIFEST}");
            let Some((b, _)) = self.store.get(&self.key(&rel))? else {
                unfinished.push(name.clone());
                continue;
            };
            let mut m: super::SnapshotManifest =
                serde_json::from_slice(&b).map_err(|e| Error::corrupt(self.path(&rel), e))?;
            m.pruned = Some(Pruned {
                at_unix: now_unix(),
                reason: format!(
                    "keep_snapshots = {keep}; no committed episode names it and no collector acts with it"
                ),
            });
            let tomb = serde_json::to_vec_pretty(&m).expect("serialisable");
            self.store.put(&self.tombstone_key(&m.id), &tomb)?;
            doomed.push(m.id);
        }
        // Claimed between the two reads: not removed after all.
        let claimed = self.leased()?;
        let mut pruned = Vec::new();
        for id in doomed {
            if claimed.contains(&id) {
                self.store.delete(&self.tombstone_key(&id))?;
                continue;
            }
            self.store
                .delete(&self.key(&format!("{}/{SNAPSHOT_MANIFEST}", id.name())))?;
            self.delete_folder(&id.name())?;
            pruned.push(id);
        }
        for name in unfinished {
            self.delete_folder(&name)?;
        }
        Ok(pruned)
    }

    fn delete_folder(&self, name: &str) -> Result<()> {
        for o in self.store.list(&self.key(&format!("{name}/")))? {
            self.store.delete(&o.key)?;
        }
        Ok(())
    }
}
