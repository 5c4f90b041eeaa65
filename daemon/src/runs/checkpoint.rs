//! A run's model checkpoint: the explorer's files in `<run>/checkpoint/` with a `meta.json`
//! saying after how many episodes it was taken. It is written to `checkpoint.tmp` (every file
//! fsynced), then swapped in (`checkpoint` → `checkpoint.old`, `checkpoint.tmp` →
//! `checkpoint`, folder fsync); a crash in between leaves `.old`, which [`find`] takes. When
//! the run lives in a bucket, each swap is mirrored under a new prefix and a pointer
//! (`checkpoint.json`) moves to it, so the bucket too always names a complete checkpoint.

use super::RunDir;
use anyhow::Result;
use std::fs;
use std::path::{Path, PathBuf};

/// The bucket's pointer to the prefix of the run's current checkpoint.
pub(super) const CHECKPOINT_POINTER: &str = "checkpoint.json";

fn episodes_of(dir: &Path) -> Option<usize> {
    let text = fs::read_to_string(dir.join("meta.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()?
        .get("episodes_done")?
        .as_u64()
        .map(|v| v as usize)
}

/// The folder [`prepare`] writes, until [`publish`] swaps it in.
pub fn staging(run: &RunDir) -> PathBuf {
    run.checkpoint().with_extension("tmp")
}

/// Writes the checkpoint after `episodes_done` episodes to `checkpoint.tmp` with `save` (which
/// writes the models' files into the folder it is given), fsynced; nothing refers to it until
/// [`publish`].
pub fn prepare(
    run: &RunDir,
    episodes_done: usize,
    save: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let tmp = staging(run);
    let _ = fs::remove_dir_all(&tmp);
    save(&tmp)?;
    let meta = serde_json::json!({ "episodes_done": episodes_done });
    super::write_atomic(&tmp.join("meta.json"), meta.to_string().as_bytes())?;
    for e in fs::read_dir(&tmp)? {
        fs::File::open(e?.path())?.sync_all()?;
    }
    Ok(())
}

/// Swaps the prepared checkpoint in, and mirrors it to the bucket when the run lives in one.
pub fn publish(run: &RunDir, episodes_done: usize) -> Result<()> {
    let dir = run.checkpoint();
    let (tmp, old) = (dir.with_extension("tmp"), dir.with_extension("old"));
    let _ = fs::remove_dir_all(&old);
    if dir.exists() {
        fs::rename(&dir, &old)?;
    }
    fs::rename(&tmp, &dir)?;
    fs::File::open(&run.path)?.sync_all()?;
    let _ = fs::remove_dir_all(&old);
    run.push_checkpoint(episodes_done)
}

/// [`prepare`] then [`publish`].
pub fn save(
    run: &RunDir,
    episodes_done: usize,
    save: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    prepare(run, episodes_done, save)?;
    publish(run, episodes_done)
}

/// The newest complete checkpoint and its episode count (a crash during the swap leaves
/// `checkpoint.old`).
pub fn find(run: &RunDir) -> Option<(PathBuf, usize)> {
    let dir = run.checkpoint();
    [dir.clone(), dir.with_extension("old")]
        .into_iter()
        .find_map(|d| episodes_of(&d).map(|n| (d, n)))
}

impl RunDir {
    /// Stores the checkpoint of the working copy (after `episodes_done` episodes) in the bucket:
    /// its files under a new prefix `checkpoints/<n>/`, then the pointer `checkpoint.json`
    /// names it, then the previous prefix is deleted. A crash at any point leaves the pointer
    /// on a complete checkpoint.
    pub fn push_checkpoint(&self, episodes_done: usize) -> Result<()> {
        let Some((s, p)) = &self.remote else {
            return Ok(());
        };
        let new = format!("checkpoints/{episodes_done:06}");
        for e in fs::read_dir(self.checkpoint())? {
            let e = e?;
            let name = e.file_name().to_string_lossy().into_owned();
            let bytes = fs::read(e.path())?;
            s.put(&format!("{p}/{new}/{name}"), &bytes)?;
        }
        let old = self.remote_checkpoint()?;
        let pointer = serde_json::json!({ "episodes_done": episodes_done, "prefix": new });
        s.put(
            &format!("{p}/{CHECKPOINT_POINTER}"),
            pointer.to_string().as_bytes(),
        )?;
        if let Some(old) = old.filter(|o| *o != new) {
            for o in s.list(&format!("{p}/{old}/"))? {
                s.delete(&o.key)?;
            }
        }
        Ok(())
    }

    pub(super) fn remote_checkpoint(&self) -> Result<Option<String>> {
        let Some((s, p)) = &self.remote else {
            return Ok(None);
        };
        Ok(match s.get(&format!("{p}/{CHECKPOINT_POINTER}"))? {
            None => None,
            Some((b, _)) => serde_json::from_slice::<serde_json::Value>(&b)?["prefix"]
                .as_str()
                .map(str::to_string),
        })
    }
}
