//! Every key of a dataset in its store, spelled once. A dataset `name` lives under
//! `datasets/<name>/` ([`dataset`]); inside it (`prefix`):
//!
//! ```text
//! dataset.json              the env spec every episode shares (put-if-absent by the first writer)
//! raw/<uuid>.mcap           one object per committed episode (put-if-absent)
//! claims/vNNNNNN.json       the lease on the version being cut
//! versions/vNNNNNN/...      published versions (immutable once `CURRENT` names them)
//! CURRENT                   the newest published version
//! ```
//!
//! Nothing outside this module formats one of these keys, in `schema` or in its users.

use crate::manifest::VersionId;

/// Where the datasets of a store live.
pub const DATASETS: &str = "datasets/";

/// `rest` inside the dataset under `prefix`; the empty prefix is a store rooted at the dataset
/// folder itself (a local dataset folder opened on its own).
fn at(prefix: &str, rest: &str) -> String {
    if prefix.is_empty() {
        rest.to_string()
    } else {
        format!("{prefix}/{rest}")
    }
}

/// The key prefix of dataset `name`: `datasets/<name>`.
pub fn dataset(name: &str) -> String {
    format!("{DATASETS}{name}")
}

/// `<prefix>/dataset.json`.
pub fn dataset_json(prefix: &str) -> String {
    at(prefix, "dataset.json")
}

/// `<prefix>/CURRENT`.
pub fn current(prefix: &str) -> String {
    at(prefix, "CURRENT")
}

/// `<prefix>/raw/`: the folder of committed episodes.
pub fn raw_dir(prefix: &str) -> String {
    at(prefix, "raw/")
}

/// `<prefix>/raw/<file>` (`file` from `mcap::raw_name`).
pub fn raw(prefix: &str, file: &str) -> String {
    at(prefix, &format!("raw/{file}"))
}

/// `<prefix>/claims/<v>.json`.
pub fn claim(prefix: &str, v: VersionId) -> String {
    at(prefix, &format!("claims/{v}.json"))
}

/// `<prefix>/versions/`: the folder of every version.
pub fn versions(prefix: &str) -> String {
    at(prefix, "versions/")
}

/// `<prefix>/versions/<v>`: one version's folder (no trailing slash).
pub fn version(prefix: &str, v: VersionId) -> String {
    at(prefix, &format!("versions/{v}"))
}

/// `<prefix>/versions/<v>/<rel>`.
pub fn version_file(prefix: &str, v: VersionId, rel: &str) -> String {
    at(prefix, &format!("versions/{v}/{rel}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_nest_under_the_dataset() {
        let p = dataset("ds");
        let v = VersionId(3);
        assert_eq!(p, "datasets/ds");
        assert_eq!(dataset_json(&p), "datasets/ds/dataset.json");
        assert_eq!(current(&p), "datasets/ds/CURRENT");
        assert_eq!(claim(&p, v), "datasets/ds/claims/v000003.json");
        assert_eq!(raw(&p, "a.mcap"), format!("{}a.mcap", raw_dir(&p)));
        assert_eq!(
            version_file(&p, v, "meta/info.json"),
            format!("{}/meta/info.json", version(&p, v))
        );
        assert!(version(&p, v).starts_with(&versions(&p)));
        assert_eq!(
            version_file("", v, "manifest.json"),
            "versions/v000003/manifest.json"
        );
    }
}
