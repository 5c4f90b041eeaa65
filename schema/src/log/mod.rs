//! The dataset's commit protocol, in one place: how any number of writers, on one machine or
//! many, add episodes and publish versions of one dataset in a store (a local folder or a
//! bucket) without a lock server, and how readers, recovery and retention see it.
//!
//! - [`handle`]: the state a writer carries (store, key prefix, spec, identity, the published
//!   version it knows); the other modules work on it.
//! - [`layout`]: every key, spelled once.
//! - [`claim`]: the lease that decides which cutter builds version N.
//! - [`cut`]: publishing everything committed as the next version.
//! - [`build`]: staging a version's files and manifest, then uploading them.
//! - [`published`]: reading `CURRENT`, manifests and the published versions (the one rule).
//! - [`recover`]: what a writer does at open after a crash.
//! - [`retention`]: removing versions and datasets.
//!
//! # Invariants
//! Each names the tests that check it (test binary: test function).
//! 1. **An episode is stored once.** `raw/<uuid>.mcap` is written put-if-absent; a retried
//!    commit finds its own object and is a duplicate, not an error (`many_writers`:
//!    `four_writers`).
//! 2. **One builder per version.** Only the holder of a live claim on `claims/vN.json` writes
//!    under `versions/vN/`, and it checks the claim before each write; a dead holder blocks for
//!    at most one lease (`many_writers`: `sixteen_racing_cutters`, `dead_foreign_cutter`).
//! 3. **The manifest is written last.** A version folder with a manifest (and its checksum)
//!    holds every file it lists, with those sizes and hashes (`build::upload`; `many_writers`:
//!    `complete_but_unpublished`; `damage`: `missing_files_and_versions_are_named`).
//! 4. **`CURRENT` only moves forward, and only to a complete version**: a compare-and-swap on
//!    its tag from N to N+1, create-if-absent for the first (`cut`; `many_writers`:
//!    `current_is_complete`, checked by a reader racing the writers).
//! 5. **A published version is immutable.** Nothing writes under a folder `CURRENT` has named;
//!    retention removes a version whole, never `CURRENT` or one above it, and unpublishes it
//!    (checksum, then manifest) before deleting its data (`daemon`'s `serve::storage`:
//!    `prune_keeps_the_newest_current_and_held_versions`,
//!    `an_interrupted_prune_is_finished_and_never_looks_published`; `http_flow`:
//!    `retention_keeps_the_newest_versions_and_current`).
//! 6. **Readers see only published versions**: folders with a manifest, up to `CURRENT`
//!    ([`published`]'s `versions_in`, for every store and for a local folder).
//! 7. **A crash loses nothing acknowledged.** At open, a writer removes temporary files older
//!    than [`recover::ABANDONED_AFTER`], rolls a complete leftover version forward or removes
//!    an incomplete one (manifest first), and publishes every committed episode that no
//!    version holds (`crash`: `sigkill_at_random_moments_loses_nothing_acknowledged`;
//!    `many_writers`: `s3_writers_killed_at_random_moments_lose_nothing_acknowledged`).

pub(crate) mod build;
pub(crate) mod claim;
pub(crate) mod cut;
pub(crate) mod handle;
pub mod layout;
pub mod published;
pub(crate) mod recover;
pub mod retention;
