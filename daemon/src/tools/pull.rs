//! `beed pull`: one dataset version into a local folder, from a `beed serve` daemon
//! (`http://HOST:PORT`), a data folder, or `s3://bucket/prefix`, checked file by file against
//! the version's manifest (the algorithm is `schema::pull`; this adds the daemon's HTTP API as a
//! source, with range requests to resume, and a progress bar).

use anyhow::{bail, Context, Result};
use schema::manifest::VersionId;
use schema::pull::{Progress, PullReport};
use schema::store::Store;
use std::io::{Read, Write};
use std::sync::Arc;

pub use schema::pull::PART_DIR;

/// Where a version comes from.
pub enum Source {
    /// A `beed serve` daemon's base URL, with the bearer token if it protects reads.
    Http {
        /// `http://HOST:PORT`, no trailing slash.
        base: String,
        /// Bearer token.
        token: Option<String>,
    },
    /// A data location: a local folder (the `--data-dir` of `beed collect`) or a bucket.
    Store(Arc<dyn Store>),
}

impl Source {
    /// `http://…` is a daemon, `s3://…` a bucket, a path a data folder; other schemes are
    /// refused.
    pub fn parse(s: &str, token: Option<String>) -> Result<Self> {
        if let Some(rest) = s.strip_prefix("http://") {
            return Ok(Source::Http {
                base: format!("http://{}", rest.trim_end_matches('/')),
                token,
            });
        }
        if s.starts_with("https://") {
            bail!("'{s}': beed pull speaks plain HTTP to a daemon (beed serve binds loopback; reach a remote one through an SSH tunnel)");
        }
        let loc: schema::store::Location = s.parse()?;
        Ok(Source::Store(loc.open()?))
    }

    fn get(&self, path: &str, range_from: u64) -> Result<ureq::Response> {
        let Source::Http { base, token } = self else {
            unreachable!("HTTP only")
        };
        let mut req = ureq::get(&format!("{base}{path}"));
        if let Some(t) = token {
            req = req.set("Authorization", &format!("Bearer {t}"));
        }
        if range_from > 0 {
            req = req.set("Range", &format!("bytes={range_from}-"));
        }
        match req.call() {
            Ok(r) => Ok(r),
            Err(ureq::Error::Status(code, r)) => {
                let body = r.into_string().unwrap_or_default();
                let msg = serde_json::from_str::<serde_json::Value>(&body)
                    .ok()
                    .and_then(|v| v["error"].as_str().map(str::to_string))
                    .unwrap_or(body);
                let hint = if code == 401 {
                    " (give the daemon's token with --token-file)"
                } else {
                    ""
                };
                bail!("GET {base}{path}: {code}: {msg}{hint}")
            }
            Err(e) => bail!("GET {base}{path}: {e} (is `beed serve` running there?)"),
        }
    }
}

fn http_err(e: anyhow::Error) -> schema::Error {
    schema::Error::Store(format!("{e:#}"))
}

impl schema::pull::Source for Source {
    fn describe(&self) -> String {
        match self {
            Source::Http { base, .. } => base.clone(),
            Source::Store(s) => s.describe(),
        }
    }

    fn current(&self, name: &str) -> schema::Result<VersionId> {
        match self {
            Source::Store(s) => s.as_ref().current(name),
            Source::Http { .. } => {
                let v: serde_json::Value = self
                    .get(&format!("/v1/datasets/{}", encode(name)), 0)
                    .and_then(|r| r.into_json().context("reading the dataset's summary"))
                    .map_err(http_err)?;
                let cur = v["current"].as_str().ok_or_else(|| {
                    schema::Error::NotFound(format!("dataset '{name}' has no version yet"))
                })?;
                cur.parse()
            }
        }
    }

    fn manifest(&self, name: &str, v: VersionId) -> schema::Result<(Vec<u8>, String)> {
        match self {
            Source::Store(s) => s.as_ref().manifest(name, v),
            Source::Http { .. } => {
                let mut bytes = Vec::new();
                self.get(&format!("/v1/datasets/{}/versions/{v}", encode(name)), 0)
                    .map_err(http_err)?
                    .into_reader()
                    .read_to_end(&mut bytes)
                    .map_err(|e| schema::Error::Store(format!("reading the manifest: {e}")))?;
                let sha = self
                    .get(&file_path(name, v, schema::manifest::MANIFEST_SHA), 0)
                    .and_then(|r| Ok(r.into_string()?))
                    .map_err(http_err)?;
                Ok((bytes, sha.trim().to_string()))
            }
        }
    }

    fn fetch(
        &self,
        name: &str,
        v: VersionId,
        rel: &str,
        offset: u64,
        out: &mut dyn Write,
    ) -> schema::Result<u64> {
        match self {
            Source::Store(s) => s.as_ref().fetch(name, v, rel, offset, out),
            Source::Http { .. } => {
                let r = self
                    .get(&file_path(name, v, rel), offset)
                    .map_err(http_err)?;
                let from = if r.status() == 206 { offset } else { 0 };
                std::io::copy(&mut r.into_reader(), out)
                    .map_err(|e| schema::Error::Store(format!("downloading {rel}: {e}")))?;
                Ok(from)
            }
        }
    }
}

fn file_path(name: &str, v: VersionId, rel: &str) -> String {
    format!(
        "/v1/datasets/{}/versions/{v}/files/{}",
        encode(name),
        encode(rel)
    )
}

/// Percent-encodes everything but unreserved characters and `/`.
fn encode(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' | b'/' => {
                out.push(b as char)
            }
            _ => out.push_str(&format!("%{b:02X}")),
        }
    }
    out
}

/// `NAME` or `NAME@vN`.
pub fn parse_dataset(s: &str) -> Result<(String, Option<VersionId>)> {
    match s.split_once('@') {
        Some((n, v)) => Ok((
            n.to_string(),
            Some(
                v.parse()
                    .map_err(|_| anyhow::anyhow!("'{v}' is not a version (use v3 or v000003)"))?,
            ),
        )),
        None => Ok((s.to_string(), None)),
    }
}

/// A progress bar on stderr.
struct Bar(indicatif::ProgressBar);

impl Progress for Bar {
    fn start(&mut self, total: u64, label: &str) {
        self.0.set_length(total);
        self.0.set_message(label.to_string());
    }
    fn add(&mut self, n: i64) {
        match n >= 0 {
            true => self.0.inc(n as u64),
            false => self.0.dec(n.unsigned_abs()),
        }
    }
    fn finish(&mut self) {
        self.0.finish_and_clear();
    }
}

/// Pulls `name` at `version` (default: its CURRENT) from `source` into `dir`.
pub fn pull(
    source: &Source,
    name: &str,
    version: Option<VersionId>,
    dir: &std::path::Path,
    show_progress: bool,
) -> Result<PullReport> {
    let r = if show_progress {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {bytes}/{total_bytes} ({bytes_per_sec}, eta {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        schema::pull::pull(source, name, version, dir, &mut Bar(b))
    } else {
        schema::pull::pull(source, name, version, dir, &mut ())
    };
    r.with_context(|| format!("pulling {name} into {}", dir.display()))
}

/// Runs `beed pull`: fetches the version and says what it did.
pub fn command(
    source: &str,
    dataset: &str,
    dir: &std::path::Path,
    token_file: Option<&std::path::Path>,
    quiet: bool,
) -> Result<()> {
    // The daemon's own token file format, read as `beed serve` reads it.
    let token = token_file
        .map(crate::serve::server::read_token)
        .transpose()?
        .map(|t| t.to_string());
    let src = Source::parse(source, token)?;
    let (name, v) = parse_dataset(dataset)?;
    let r = pull(&src, &name, v, dir, !quiet)?;
    println!(
        "pulled {name}@{}: {} files fetched ({} bytes), {} already in place; {}",
        r.version,
        r.fetched.len(),
        r.bytes,
        r.kept,
        dir.display()
    );
    if !r.unlisted.is_empty() {
        println!(
            "left alone, not in the manifest ({}): {}",
            r.unlisted.len(),
            r.unlisted.join(", ")
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dataset_arguments_and_sources_parse() {
        assert_eq!(
            parse_dataset("drawer-bee").unwrap(),
            ("drawer-bee".into(), None)
        );
        let (n, v) = parse_dataset("drawer-bee@v3").unwrap();
        assert_eq!(
            (n.as_str(), v.unwrap().to_string().as_str()),
            ("drawer-bee", "v000003")
        );
        assert!(parse_dataset("x@three").is_err());
        assert!(matches!(
            Source::parse("http://127.0.0.1:7878/", None).unwrap(),
            Source::Http { ref base, .. } if base == "http://127.0.0.1:7878"
        ));
        assert!(Source::parse("https://h:1", None).is_err());
        assert!(Source::parse("ftp://h/x", None).is_err());
        assert_eq!(
            encode("data/chunk-000/a b.parquet"),
            "data/chunk-000/a%20b.parquet"
        );
    }
}
