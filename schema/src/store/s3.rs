//! The S3 store, on `object_store`'s client.

use super::{check_key, ObjectMeta, Store};
use crate::error::{Error, Result};
use futures_util::TryStreamExt;
use object_store::{ObjectStore, ObjectStoreExt};
use std::path::{Path, PathBuf};

/// A store in an S3-compatible bucket (see the module doc).
pub struct S3Store {
    store: object_store::aws::AmazonS3,
    bucket: String,
    prefix: String,
    rt: tokio::runtime::Runtime,
    /// What to say with a failed request when no endpoint or credentials were given.
    hint: &'static str,
}

impl std::fmt::Debug for S3Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "S3Store(s3://{}/{})", self.bucket, self.prefix)
    }
}

/// How requests are retried. object_store's default gives up on a refused connection after 10
/// quick tries (about 2 s, measured against a SeaweedFS restart), so a store that restarts
/// killed every collector; these tries span about a minute. A request that failed after it was
/// sent (ambiguous: it may have been applied) is still not retried, and fails the run with a
/// resumable state.
fn retry() -> object_store::RetryConfig {
    object_store::RetryConfig {
        backoff: object_store::BackoffConfig {
            init_backoff: std::time::Duration::from_millis(250),
            max_backoff: std::time::Duration::from_secs(5),
            base: 2.0,
        },
        max_retries: 30,
        retry_timeout: std::time::Duration::from_secs(150),
    }
}

impl S3Store {
    /// The bucket with the endpoint and credentials of the standard `AWS_*` variables.
    pub fn from_env(bucket: &str, prefix: &str) -> Result<Self> {
        Self::from_vars(bucket, prefix, std::env::vars())
    }

    /// The bucket with the endpoint and credentials of the given `AWS_*` variables (the
    /// process's environment is not read).
    pub fn from_vars(
        bucket: &str,
        prefix: &str,
        vars: impl IntoIterator<Item = (String, String)>,
    ) -> Result<Self> {
        use object_store::aws::{AmazonS3Builder, AmazonS3ConfigKey, S3ConditionalPut};
        let mut b = AmazonS3Builder::new()
            .with_bucket_name(bucket)
            .with_conditional_put(S3ConditionalPut::ETagMatch)
            .with_retry(retry());
        let (mut region, mut endpoint, mut key) = (false, false, false);
        for (k, v) in vars {
            endpoint |= k == "AWS_ENDPOINT_URL";
            key |= k == "AWS_ACCESS_KEY_ID";
            if k == "AWS_ENDPOINT_URL" {
                b = b.with_endpoint(v);
            } else if k.starts_with("AWS_") {
                region |= k == "AWS_REGION" || k == "AWS_DEFAULT_REGION";
                if let Ok(key) = k.to_ascii_lowercase().parse::<AmazonS3ConfigKey>() {
                    b = b.with_config(key, v);
                }
            }
        }
        if !region {
            b = b.with_region("us-east-1");
        }
        let store = b.build().map_err(|e| {
            Error::Store(format!(
                "s3://{bucket}: {e} (set AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY; AWS_ALLOW_HTTP=true for http)"
            ))
        })?;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| Error::Store(format!("starting the S3 client's runtime: {e}")))?;
        let hint = match (endpoint, key) {
            (true, true) => "",
            _ => " (AWS_ENDPOINT_URL or AWS_ACCESS_KEY_ID is not set: set AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, and AWS_ALLOW_HTTP=true for a plain-http server)",
        };
        Ok(Self {
            store,
            bucket: bucket.to_string(),
            prefix: prefix.trim_matches('/').to_string(),
            rt,
            hint,
        })
    }

    fn path(&self, key: &str) -> Result<object_store::path::Path> {
        check_key(key)?;
        let full = if self.prefix.is_empty() {
            key.to_string()
        } else {
            format!("{}/{key}", self.prefix)
        };
        object_store::path::Path::parse(&full)
            .map_err(|e| Error::Store(format!("'{key}' is not a valid key: {e}")))
    }

    /// The bucket path a listing of `prefix` starts at (`None`: the whole bucket).
    fn list_path(&self, prefix: &str) -> Option<object_store::path::Path> {
        let trimmed = prefix.trim_end_matches('/');
        match (self.prefix.is_empty(), trimmed.is_empty()) {
            (true, true) => None,
            (true, false) => Some(trimmed.into()),
            (false, true) => Some(self.prefix.as_str().into()),
            (false, false) => Some(format!("{}/{trimmed}", self.prefix).into()),
        }
    }

    fn err(&self, key: &str, what: &str, e: object_store::Error) -> Error {
        Error::Store(format!(
            "s3://{}/{}: {what} {key}: {e}{}",
            self.bucket, self.prefix, self.hint
        ))
    }

    fn key_of(&self, p: &object_store::path::Path) -> String {
        let s = p.as_ref();
        match self.prefix.is_empty() {
            true => s.to_string(),
            false => s
                .strip_prefix(&format!("{}/", self.prefix))
                .unwrap_or(s)
                .to_string(),
        }
    }

    fn put_mode(
        &self,
        key: &str,
        bytes: &[u8],
        mode: object_store::PutMode,
    ) -> Result<Option<String>> {
        let p = self.path(key)?;
        let payload = object_store::PutPayload::from(bytes.to_vec());
        let opts = object_store::PutOptions {
            mode,
            ..Default::default()
        };
        match self.rt.block_on(self.store.put_opts(&p, payload, opts)) {
            Ok(r) => Ok(Some(r.e_tag.unwrap_or_default())),
            Err(object_store::Error::AlreadyExists { .. })
            | Err(object_store::Error::Precondition { .. }) => Ok(None),
            Err(e) => Err(self.err(key, "writing", e)),
        }
    }
}

impl Store for S3Store {
    fn describe(&self) -> String {
        format!("s3://{}/{}", self.bucket, self.prefix)
    }

    fn get(&self, key: &str) -> Result<Option<(Vec<u8>, String)>> {
        let p = self.path(key)?;
        let r = self.rt.block_on(async {
            match self.store.get(&p).await {
                Ok(r) => {
                    let etag = r.meta.e_tag.clone().unwrap_or_default();
                    r.bytes().await.map(|b| Some((b.to_vec(), etag)))
                }
                Err(object_store::Error::NotFound { .. }) => Ok(None),
                Err(e) => Err(e),
            }
        });
        r.map_err(|e| self.err(key, "reading", e))
    }

    fn head(&self, key: &str) -> Result<Option<ObjectMeta>> {
        let p = self.path(key)?;
        match self.rt.block_on(self.store.head(&p)) {
            Ok(m) => Ok(Some(ObjectMeta {
                key: key.to_string(),
                size: m.size,
                etag: m.e_tag.unwrap_or_default(),
            })),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(self.err(key, "reading", e)),
        }
    }

    fn get_range(&self, key: &str, range: std::ops::Range<u64>) -> Result<Option<Vec<u8>>> {
        let p = self.path(key)?;
        if range.is_empty() {
            return Ok(self.head(key)?.map(|_| Vec::new()));
        }
        match self.rt.block_on(self.store.get_range(&p, range)) {
            Ok(b) => Ok(Some(b.to_vec())),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(self.err(key, "reading", e)),
        }
    }

    fn list_dirs(&self, prefix: &str) -> Result<Vec<String>> {
        let p = self.list_path(prefix);
        let r = self
            .rt
            .block_on(self.store.list_with_delimiter(p.as_ref()))
            .map_err(|e| self.err(prefix, "listing", e))?;
        let mut out: Vec<String> = r
            .common_prefixes
            .iter()
            .filter_map(|c| c.filename().map(str::to_string))
            .collect();
        out.sort();
        Ok(out)
    }

    fn put(&self, key: &str, bytes: &[u8]) -> Result<String> {
        self.put_mode(key, bytes, object_store::PutMode::Overwrite)
            .map(Option::unwrap_or_default)
    }

    fn put_if_absent(&self, key: &str, bytes: &[u8]) -> Result<Option<String>> {
        self.put_mode(key, bytes, object_store::PutMode::Create)
    }

    fn put_if_match(&self, key: &str, bytes: &[u8], etag: &str) -> Result<Option<String>> {
        let v = object_store::UpdateVersion {
            e_tag: Some(etag.to_string()),
            version: None,
        };
        self.put_mode(key, bytes, object_store::PutMode::Update(v))
    }

    fn list(&self, prefix: &str) -> Result<Vec<ObjectMeta>> {
        let p = self.list_path(prefix);
        let metas: Vec<object_store::ObjectMeta> = self
            .rt
            .block_on(self.store.list(p.as_ref()).try_collect())
            .map_err(|e| self.err(prefix, "listing", e))?;
        let mut out: Vec<ObjectMeta> = metas
            .into_iter()
            .map(|m| ObjectMeta {
                key: self.key_of(&m.location),
                size: m.size,
                etag: m.e_tag.unwrap_or_default(),
            })
            .collect();
        out.sort_by(|a, b| a.key.cmp(&b.key));
        Ok(out)
    }

    fn delete(&self, key: &str) -> Result<()> {
        let p = self.path(key)?;
        match self.rt.block_on(self.store.delete(&p)) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(self.err(key, "removing", e)),
        }
    }

    fn copy(&self, from: &str, to: &str) -> Result<()> {
        let (a, b) = (self.path(from)?, self.path(to)?);
        self.rt
            .block_on(self.store.copy(&a, &b))
            .map_err(|e| self.err(from, "copying", e))
    }

    fn put_file(&self, key: &str, path: &Path) -> Result<String> {
        let bytes = std::fs::read(path)
            .map_err(|e| Error::Store(format!("{}: reading: {e}", path.display())))?;
        self.put(key, &bytes)
    }

    fn staging_root(&self) -> PathBuf {
        std::env::temp_dir().join("beed-staging")
    }

    fn local_root(&self) -> Option<&Path> {
        None
    }
}
