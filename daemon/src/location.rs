//! Data locations as the command line gives them: a local folder. A string that looks like a
//! URL (`scheme://…`) is refused with a clear message instead of becoming a local folder named
//! after the scheme (`s3:`).

use anyhow::{bail, Result};
use std::path::PathBuf;

/// The local folder `s` names, or an error if `s` is a URL.
pub fn local_path(s: &str) -> Result<PathBuf> {
    if let Some((scheme, _)) = s.split_once("://") {
        if scheme.eq_ignore_ascii_case("s3") {
            bail!(
                "'{s}': this build keeps data in local folders only (object storage is not \
                 supported yet); give a local path"
            );
        }
        bail!("'{s}': unknown location scheme '{scheme}://'; give a local folder path");
    }
    if s.is_empty() {
        bail!("the data location is empty; give a folder path");
    }
    Ok(PathBuf::from(s))
}

/// A `clap` value parser for a data location that may be a bucket: a folder or
/// `s3://bucket/prefix` (other schemes are refused).
pub fn parse_location(s: &str) -> Result<schema::store::Location, String> {
    s.parse().map_err(|e: schema::Error| e.to_string())
}

/// A `clap` value parser for `--data-dir`.
pub fn parse_data_dir(s: &str) -> Result<PathBuf, String> {
    local_path(s).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_refused_and_paths_kept() {
        assert_eq!(local_path("data").unwrap(), PathBuf::from("data"));
        assert_eq!(local_path("/tmp/x").unwrap(), PathBuf::from("/tmp/x"));
        let e = local_path("s3://bucket/prefix").unwrap_err().to_string();
        assert!(e.contains("local folders only"), "{e}");
        let e = local_path("gs://b").unwrap_err().to_string();
        assert!(e.contains("unknown location scheme 'gs://'"), "{e}");
        assert!(local_path("").is_err());
    }
}
