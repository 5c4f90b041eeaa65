//! Which models acted in an episode (`schema::PolicyRef`): the content id of the weights a
//! checkpoint holds (`bee::is_policy_file`), computed exactly as `schema::snapshot` ids a
//! published snapshot, so an episode collected by a single-process run and one collected with
//! a learner's snapshot of the same weights name the same id.

use anyhow::{Context, Result};
use std::path::Path;

/// The snapshot id (`schema::snapshot::policy_id`) of the policy files in checkpoint `dir`.
pub fn id_of(dir: &Path) -> Result<String> {
    schema::snapshot::dir_id(dir, bee::is_policy_file)
        .with_context(|| format!("hashing the model weights in {}", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_has_the_id_its_published_policy_gets() {
        let tmp = tempfile::tempdir().unwrap();
        let ck = tmp.path().join("checkpoint");
        std::fs::create_dir_all(&ck).unwrap();
        std::fs::write(ck.join("vae.safetensors"), b"weights").unwrap();
        std::fs::write(ck.join("vae.adam.safetensors"), b"moments").unwrap();
        std::fs::write(ck.join("probe.safetensors"), b"frames").unwrap();
        std::fs::write(ck.join("meta.json"), b"{}").unwrap();
        let id = id_of(&ck).unwrap();
        let policy = tmp.path().join("policy");
        std::fs::create_dir_all(&policy).unwrap();
        std::fs::copy(ck.join("vae.safetensors"), policy.join("vae.safetensors")).unwrap();
        let store = std::sync::Arc::new(schema::store::LocalStore::new(&tmp.path().join("s")));
        let (sid, _) = schema::Snapshots::new(store, "r")
            .unwrap()
            .publish(1, &policy)
            .unwrap();
        assert_eq!(sid.sha256, id);
        // The optimizer state does not change what acted.
        std::fs::write(ck.join("vae.adam.safetensors"), b"other moments").unwrap();
        assert_eq!(id_of(&ck).unwrap(), id);
    }
}
