//! Python users read a version straight from the bucket: `pyarrow.fs.S3FileSystem` and
//! `polars.scan_parquet` (from the test venv), against a real S3 server (SeaweedFS).

use crate::common::{episode, spec, test_python, writer};
use s3test::Weed;
use schema::store::{S3Store, Store};
use schema::{Dataset, Provenance};
use std::sync::Arc;

#[test]
fn pyarrow_and_polars_read_a_version_from_the_bucket() {
    let Some(w) = Weed::start() else { return };
    let store: Arc<dyn Store> =
        Arc::new(S3Store::from_vars(s3test::BUCKET, "lab", w.vars()).unwrap());
    let mut wr = Dataset::open_in(store, "d", &spec(), writer()).unwrap();
    let lens = [5usize, 7, 9];
    for (k, n) in lens.iter().enumerate() {
        wr.commit_episode(&episode(&spec(), k as u64, *n)).unwrap();
    }
    let v = wr.cut_version(Provenance::default()).unwrap().version;
    let root = format!("{}/lab/datasets/d/versions/{v}", s3test::BUCKET);
    let out = std::process::Command::new(test_python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/s3_read.py"))
        .args([&root, "3", &lens.iter().sum::<usize>().to_string()])
        .envs(w.env())
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && text.contains("S3-READ-OK"),
        "{text}"
    );
}
