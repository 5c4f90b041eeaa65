//! `beed pull`: one dataset version into a local folder, from a `beed serve` daemon
//! (`http://HOST:PORT`) or a data folder, checked file by file against the version's manifest.
//!
//! The folder becomes a LeRobot root that keeps its `manifest.json`. Each file is downloaded to
//! `DIR/.beed-pull/<path>.part` (resumed from its length with an HTTP range request), hashed,
//! fsynced and renamed into place; the manifest is written last, so a folder with a manifest
//! is complete. A file already in place with the right bytes is kept; one with wrong bytes is
//! fetched again. If the source's bytes do not match the manifest, the pull stops and names the
//! file. Files the manifest does not list are left alone and reported.

use anyhow::{bail, Context, Result};
use schema::fsutil;
use schema::manifest::{Manifest, VersionId, MANIFEST, MANIFEST_SHA};
use schema::store::{LocalStore, Store};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Folder inside the destination that holds partial downloads.
pub const PART_DIR: &str = ".beed-pull";

/// Where a version comes from.
pub enum Source {
    /// A `beed serve` daemon's base URL, with the bearer token if it protects reads.
    Http {
        /// `http://HOST:PORT`, no trailing slash.
        base: String,
        /// Bearer token.
        token: Option<String>,
    },
    /// A local data folder (the `--data-dir` of `beed collect`).
    Local(PathBuf),
}

impl Source {
    /// `http://…` is a daemon, a path a data folder; other URL schemes are refused.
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
        crate::location::local_path(s).map(Source::Local)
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

    /// The version `CURRENT` names.
    pub fn current(&self, name: &str) -> Result<VersionId> {
        match self {
            Source::Http { .. } => {
                let v: serde_json::Value = self
                    .get(&format!("/v1/datasets/{}", encode(name)), 0)?
                    .into_json()
                    .context("reading the dataset's summary")?;
                let cur = v["current"]
                    .as_str()
                    .with_context(|| format!("dataset '{name}' has no version yet"))?;
                Ok(cur.parse()?)
            }
            Source::Local(root) => {
                let p = schema::Dataset::dir(root, name).join("CURRENT");
                let s = std::fs::read_to_string(&p)
                    .with_context(|| format!("reading {}", p.display()))?;
                Ok(s.trim().parse()?)
            }
        }
    }

    /// The manifest's bytes and the content of `manifest.sha256`.
    fn manifest(&self, name: &str, v: VersionId) -> Result<(Vec<u8>, String)> {
        let (bytes, sha) = match self {
            Source::Http { .. } => {
                let mut bytes = Vec::new();
                self.get(&format!("/v1/datasets/{}/versions/{v}", encode(name)), 0)?
                    .into_reader()
                    .read_to_end(&mut bytes)?;
                let sha = self
                    .get(&self.file_path(name, v, MANIFEST_SHA), 0)?
                    .into_string()?;
                (bytes, sha)
            }
            Source::Local(root) => {
                let vdir = self.local_version(root, name, v);
                let read = |f: &str| {
                    std::fs::read(vdir.join(f))
                        .with_context(|| format!("reading {}", vdir.join(f).display()))
                };
                (
                    read(MANIFEST)?,
                    String::from_utf8_lossy(&read(MANIFEST_SHA)?).into_owned(),
                )
            }
        };
        Ok((bytes, sha.trim().to_string()))
    }

    fn local_version(&self, root: &Path, name: &str, v: VersionId) -> PathBuf {
        schema::Dataset::dir(root, name)
            .join("versions")
            .join(v.to_string())
    }

    fn file_path(&self, name: &str, v: VersionId, rel: &str) -> String {
        format!(
            "/v1/datasets/{}/versions/{v}/files/{}",
            encode(name),
            encode(rel)
        )
    }

    /// Appends the file's bytes from `offset` on to `out`, which is at `offset`; returns the
    /// offset it actually continued from (0 when the source sent the whole file).
    fn fetch(
        &self,
        name: &str,
        v: VersionId,
        rel: &str,
        offset: u64,
        out: &mut std::fs::File,
        progress: &indicatif::ProgressBar,
    ) -> Result<u64> {
        let (mut reader, from): (Box<dyn Read>, u64) = match self {
            Source::Http { .. } => {
                let r = self.get(&self.file_path(name, v, rel), offset)?;
                let from = if r.status() == 206 { offset } else { 0 };
                (Box::new(r.into_reader()), from)
            }
            Source::Local(root) => {
                let p = self.local_version(root, name, v).join(rel);
                let mut f =
                    std::fs::File::open(&p).with_context(|| format!("opening {}", p.display()))?;
                f.seek(std::io::SeekFrom::Start(offset))?;
                (Box::new(f), offset)
            }
        };
        if from != offset {
            out.set_len(0)?;
            out.seek(std::io::SeekFrom::Start(0))?;
            progress.dec(offset);
        }
        let mut buf = vec![0u8; 1 << 16];
        loop {
            let n = reader
                .read(&mut buf)
                .with_context(|| format!("downloading {rel}"))?;
            if n == 0 {
                break;
            }
            out.write_all(&buf[..n])?;
            progress.inc(n as u64);
        }
        Ok(from)
    }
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

/// What a pull did.
#[derive(Debug)]
pub struct PullReport {
    /// The version pulled.
    pub version: VersionId,
    /// Files downloaded (or downloaded again).
    pub fetched: Vec<String>,
    /// Files already in place with the right bytes.
    pub kept: usize,
    /// Bytes downloaded.
    pub bytes: u64,
    /// Files in the folder that the manifest does not list (left alone).
    pub unlisted: Vec<String>,
}

/// Moves `from` to `to` (creating its folder) and fsyncs the folder.
fn sync_rename(from: &Path, to: &Path) -> Result<()> {
    let d = to.parent().expect("inside the destination");
    std::fs::create_dir_all(d)?;
    std::fs::rename(from, to)
        .with_context(|| format!("moving {} to {}", from.display(), to.display()))?;
    Ok(fsutil::fsync_dir(d)?)
}

/// Pulls `name` at `version` (default: its CURRENT) from `source` into `dir`.
pub fn pull(
    source: &Source,
    name: &str,
    version: Option<VersionId>,
    dir: &Path,
    show_progress: bool,
) -> Result<PullReport> {
    let v = match version {
        Some(v) => v,
        None => source.current(name)?,
    };
    let (mbytes, msha) = source.manifest(name, v)?;
    let actual = fsutil::sha256_hex(&mbytes);
    if actual != msha {
        bail!("the source's manifest.json of {name}@{v} does not match its manifest.sha256 ({actual} vs {msha}): the source is corrupt; run `beed verify` there");
    }
    let m: Manifest = serde_json::from_slice(&mbytes).context("parsing the manifest")?;
    if m.version != v {
        bail!("asked for {v}, the source's manifest says {}", m.version);
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let parts = dir.join(PART_DIR);
    // A manifest in place means a complete pull of *that* version; another version's manifest
    // is removed first, so the folder is never a complete root of a mix.
    let have = dir.join(MANIFEST);
    if have.is_file() && std::fs::read(&have)? != mbytes {
        std::fs::remove_file(dir.join(MANIFEST_SHA)).ok();
        std::fs::remove_file(&have)?;
    }
    let mut todo = Vec::new();
    let mut kept = 0;
    for f in &m.files {
        let good = std::fs::metadata(dir.join(&f.path)).is_ok_and(|md| md.len() == f.bytes)
            && f.verify(dir).is_ok();
        if good {
            kept += 1;
        } else {
            todo.push(f);
        }
    }
    let total: u64 = todo.iter().map(|f| f.bytes).sum();
    let bar = if show_progress {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {bytes}/{total_bytes} ({bytes_per_sec}, eta {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_message(format!("pulling {name}@{v}"));
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let (mut fetched, mut bytes) = (Vec::new(), 0);
    for f in todo {
        let part = parts.join(format!("{}.part", f.path));
        std::fs::create_dir_all(part.parent().expect("a parent"))?;
        let mut out = std::fs::OpenOptions::new()
            .create(true)
            .append(false)
            .write(true)
            .truncate(false)
            .read(true)
            .open(&part)
            .with_context(|| format!("opening {}", part.display()))?;
        let mut offset = out.metadata()?.len();
        if offset > f.bytes {
            out.set_len(0)?;
            offset = 0;
        }
        out.seek(std::io::SeekFrom::Start(offset))?;
        bar.inc(offset);
        source.fetch(name, v, &f.path, offset, &mut out, &bar)?;
        out.sync_all()?;
        drop(out);
        let mut sha = fsutil::sha256_file(&part)?.0;
        if sha != f.sha256 && offset > 0 {
            // The resumed part may have been a stale prefix: once more from the start.
            bar.dec(f.bytes.min(bar.position()));
            let mut out = std::fs::File::create(&part)?;
            source.fetch(name, v, &f.path, 0, &mut out, &bar)?;
            out.sync_all()?;
            sha = fsutil::sha256_file(&part)?.0;
        }
        if sha != f.sha256 {
            std::fs::remove_file(&part).ok();
            bail!(
                "{}: the source's bytes do not match the manifest (sha256 {sha}, manifest {}): the source is corrupt; run `beed verify` there",
                f.path,
                f.sha256
            );
        }
        sync_rename(&part, &dir.join(&f.path))?;
        fetched.push(f.path.clone());
        bytes += f.bytes;
    }
    bar.finish_and_clear();
    // The manifest last: its presence says the folder is complete.
    std::fs::create_dir_all(&parts)?;
    for (file, content) in [
        (MANIFEST_SHA, format!("{msha}\n").into_bytes()),
        (MANIFEST, mbytes),
    ] {
        let tmp = parts.join(file);
        fsutil::write_synced(&tmp, &content)?;
        sync_rename(&tmp, &dir.join(file))?;
    }
    std::fs::remove_dir_all(&parts).ok();
    let mut listed: std::collections::HashSet<&str> =
        m.files.iter().map(|f| f.path.as_str()).collect();
    listed.extend([MANIFEST, MANIFEST_SHA]);
    // The same walk as a local store's listing: every regular file, as a `/`-separated key.
    let unlisted: Vec<String> = LocalStore::new(dir)
        .list("")?
        .into_iter()
        .map(|o| o.key)
        .filter(|k| !listed.contains(k.as_str()))
        .collect();
    Ok(PullReport {
        version: v,
        bytes,
        fetched,
        kept,
        unlisted,
    })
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
