//! A version being downloaded cannot be deleted, nor can its dataset: both deletions get 409
//! while a tar stream reads the version, the download finishes complete and intact, and once it
//! has ended the same deletion goes through. The real `beed serve`, with its tar stream slowed
//! by a test-only delay so that the download is in flight for seconds.

use e2e::{sha256_hex, tiny_run, Daemon};
use std::io::Read;

#[test]
fn a_version_being_downloaded_and_its_dataset_are_not_deleted() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let delay = [(
        "BEED_FAULT_TAR_FILE_DELAY_MS".to_string(),
        "400".to_string(),
    )];
    let d = Daemon::start_with(data.as_os_str(), &data, &delay, &[]);
    let mut run = tiny_run("dl", "dl", 4);
    run["method"] = "random".into();
    assert_eq!(d.post_json("/v1/runs", &run).status, 201);
    d.wait_run("dl", 120, |v| v["status"] == "finished");
    let ds = d.get("/v1/datasets/dl").json();
    let old = ds["versions"][0].as_str().unwrap().to_string();
    assert_ne!(ds["current"].as_str().unwrap(), old, "{ds}");

    // Start the tar of the old version; its headers mean the server holds the version.
    let url = format!("http://{}/v1/datasets/dl/versions/{old}.tar", d.addr);
    let resp = ureq::get(&url).call().unwrap();
    assert_eq!(resp.status(), 200);
    let (go, wait) = std::sync::mpsc::channel::<()>();
    let reader = std::thread::spawn(move || {
        wait.recv().unwrap();
        let mut bytes = Vec::new();
        resp.into_reader().read_to_end(&mut bytes).unwrap();
        bytes
    });

    let r = d.request("DELETE", &format!("/v1/datasets/dl/versions/{old}"), None);
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("being downloaded"), "{}", r.text());
    let r = d.request("DELETE", "/v1/datasets/dl", None);
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("download"), "{}", r.text());

    // The download ends complete: every file of the manifest, byte for byte.
    go.send(()).unwrap();
    let tar_bytes = reader.join().unwrap();
    let manifest = d.get(&format!("/v1/datasets/dl/versions/{old}")).json();
    let mut files = std::collections::BTreeMap::new();
    for e in tar::Archive::new(&tar_bytes[..]).entries().unwrap() {
        let mut e = e.unwrap();
        let path = e.path().unwrap().to_string_lossy().into_owned();
        let mut b = Vec::new();
        e.read_to_end(&mut b).unwrap();
        files.insert(path, b);
    }
    for f in manifest["files"].as_array().unwrap() {
        let path = format!("{old}/{}", f["path"].as_str().unwrap());
        let b = files
            .get(&path)
            .unwrap_or_else(|| panic!("{path} not in the tar"));
        assert_eq!(sha256_hex(b), f["sha256"].as_str().unwrap(), "{path}");
    }

    // Once it has ended, the version can go, and only it.
    let r = d.request("DELETE", &format!("/v1/datasets/dl/versions/{old}"), None);
    assert_eq!(r.status, 204, "{}", r.text());
    let after = d.get("/v1/datasets/dl").json();
    assert_eq!(after["current"], ds["current"], "{after}");
    assert_eq!(
        after["versions"].as_array().unwrap().len() + 1,
        ds["versions"].as_array().unwrap().len()
    );
}
