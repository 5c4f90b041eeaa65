//! Which models acted in an episode (`schema::PolicyRef`): the content id of the weights a
//! checkpoint holds, computed exactly as `schema::snapshot` ids a published snapshot, so an
//! episode collected by a single-process run and one collected with a learner's snapshot of
//! the same weights name the same id.

use anyhow::{Context, Result};
use std::path::Path;

/// Whether checkpoint file `name` is part of the policy: the networks' weights, not their
/// optimizer state (`*.adam.*`) or the encoder probe's images.
pub fn is_policy_file(name: &str) -> bool {
    name.ends_with(".safetensors")
        && !name.ends_with(".adam.safetensors")
        && name != "probe.safetensors"
}

/// The snapshot id (`schema::snapshot::policy_id`) of the policy files in checkpoint `dir`.
pub fn id_of(dir: &Path) -> Result<String> {
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if is_policy_file(&name) {
            let path = dir.join(&name);
            let bytes =
                std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
            files.push((name, schema::fsutil::sha256_hex(&bytes)));
        }
    }
    anyhow::ensure!(
        !files.is_empty(),
        "{} holds no model weights (*.safetensors)",
        dir.display()
    );
    Ok(schema::snapshot::policy_id(
        files.iter().map(|(n, s)| (n.as_str(), s.as_str())),
    ))
}

/// Copies the policy files of checkpoint `from` into the folder `to` (created), the set a
/// snapshot holds.
pub fn copy_policy(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for e in std::fs::read_dir(from).with_context(|| format!("listing {}", from.display()))? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if is_policy_file(&name) {
            std::fs::copy(from.join(&name), to.join(&name))
                .with_context(|| format!("copying {name} into {}", to.display()))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_policy_is_the_weights_alone() {
        for (name, is) in [
            ("vae.safetensors", true),
            ("discriminator2.safetensors", true),
            ("vae.adam.safetensors", false),
            ("probe.safetensors", false),
            ("meta.json", false),
            ("vae.adam.ot", false),
        ] {
            assert_eq!(is_policy_file(name), is, "{name}");
        }
    }

    #[test]
    fn a_checkpoint_and_its_copy_have_the_id_a_published_snapshot_gets() {
        let tmp = tempfile::tempdir().unwrap();
        let ck = tmp.path().join("checkpoint");
        std::fs::create_dir_all(&ck).unwrap();
        std::fs::write(ck.join("vae.safetensors"), b"weights").unwrap();
        std::fs::write(ck.join("vae.adam.safetensors"), b"moments").unwrap();
        std::fs::write(ck.join("meta.json"), b"{}").unwrap();
        let id = id_of(&ck).unwrap();
        let copy = tmp.path().join("copy");
        copy_policy(&ck, &copy).unwrap();
        assert_eq!(std::fs::read_dir(&copy).unwrap().count(), 1);
        let store = std::sync::Arc::new(schema::store::LocalStore::new(&tmp.path().join("s")));
        let (sid, _) = schema::Snapshots::new(store, "r")
            .unwrap()
            .publish(1, &copy)
            .unwrap();
        assert_eq!(sid.sha256, id);
        // The optimizer state does not change what acted.
        std::fs::write(ck.join("vae.adam.safetensors"), b"other moments").unwrap();
        assert_eq!(id_of(&ck).unwrap(), id);
    }
}
