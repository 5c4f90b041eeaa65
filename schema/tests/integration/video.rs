//! Datasets whose camera is stored as video (`video = "h264" | "av1"`): the LeRobot v3.0
//! layout (`videos/…mp4`, the `dtype: "video"` feature, the episodes' video columns), frames
//! that beed's reader decodes back within a stated PSNR of the recorded ones, versions that
//! share their parent's video files, and a dataset that refuses a writer with another setting.
//! These tests run the real ffmpeg (`scripts/setup.sh --test` installs Debian's).

use crate::common::{episode, spec, writer};
use schema::image::psnr_db;
use schema::{Dataset, DatasetReader, Episode, Error, Provenance, VersionSel, VideoCodec};
use std::path::Path;

fn prov() -> Provenance {
    Provenance {
        reason: "test".into(),
        ..Default::default()
    }
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The worst per-frame PSNR of every episode read back, and checks that everything but the
/// pixels is exact.
fn worst_psnr(r: &DatasetReader, eps: &[Episode]) -> f64 {
    let spec = r.spec().clone();
    let il = spec.image_len();
    let mut worst = f64::INFINITY;
    for (i, e) in eps.iter().enumerate() {
        let w = r.window(i as u64, 0, e.len()).unwrap();
        for (t, s) in e.steps.iter().enumerate() {
            let got = w.step(t, &spec);
            worst = worst.min(psnr_db(&w.images[t * il..(t + 1) * il], &s.image));
            assert_eq!(got.action, s.action, "episode {i} step {t}: action");
            assert_eq!(got.state, s.state, "episode {i} step {t}: state");
            assert_eq!(
                got.timestamp, s.timestamp,
                "episode {i} step {t}: timestamp"
            );
        }
        // A window inside the episode decodes the same frames as the whole episode.
        let mid = r.window(i as u64, 3, 4).unwrap();
        assert_eq!(
            mid.images,
            w.images[3 * il..7 * il],
            "episode {i}: window 3..7"
        );
    }
    worst
}

#[test]
fn an_h264_dataset_stores_the_camera_as_lerobot_video_and_reads_back_within_35_db() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let info = writer().with_video(Some(VideoCodec::H264));
    let mut w = Dataset::create_or_open(root.path(), "v", &s, info.clone()).unwrap();
    let eps: Vec<Episode> = (0..5).map(|k| episode(&s, k, 10 + k as usize)).collect();
    for e in &eps[..3] {
        w.commit_episode(e).unwrap();
    }
    w.cut_version(prov()).unwrap();
    for e in &eps[3..] {
        w.commit_episode(e).unwrap();
    }
    let v2 = w.cut_version(prov()).unwrap();
    assert_eq!(v2.new_episodes, 2);

    let r = DatasetReader::open(root.path(), "v", VersionSel::Current).unwrap();
    assert_eq!(r.video(), Some(VideoCodec::H264));
    r.verify().unwrap();
    let vdir = r.version_dir().to_path_buf();

    // LeRobot's layout: one mp4 beside each data file, the feature typed as video.
    let info = json(&vdir.join("meta/info.json"));
    let f = &info["features"]["observation.image"];
    assert_eq!(f["dtype"], "video");
    assert_eq!(f["shape"], serde_json::json!([64, 64, 3]));
    assert_eq!(f["info"]["video.codec"], "h264");
    assert_eq!(f["info"]["video.pix_fmt"], "yuv444p");
    assert_eq!(f["info"]["video.fps"], 10);
    assert_eq!(
        info["video_path"],
        "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    );
    let files: Vec<&str> = r.manifest().files.iter().map(|f| f.path.as_str()).collect();
    for n in 0..2 {
        let v = format!("videos/observation.image/chunk-000/file-{n:03}.mp4");
        assert!(files.contains(&v.as_str()), "{v} not in {files:?}");
    }
    // No PNG column in the data files (LeRobot reads the camera from the video only).
    let data = std::fs::read(vdir.join("data/chunk-000/file-000.parquet")).unwrap();
    let pq = parquet::file::reader::SerializedFileReader::new(bytes::Bytes::from(data)).unwrap();
    use parquet::file::reader::FileReader;
    let cols: Vec<String> = pq
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.path().string())
        .collect();
    assert!(
        !cols.iter().any(|c| c.starts_with("observation.image")),
        "{cols:?}"
    );

    // The episodes say where their frames are: the second file starts again at 0 s.
    let rows = r.episodes();
    let span = |i: usize| rows[i].video.expect("video columns");
    assert_eq!((span(0).file, span(0).from_timestamp), (0, 0.0));
    assert_eq!(span(1).from_timestamp, 1.0); // after episode 0's 10 frames at 10 fps
    assert_eq!(span(2).to_timestamp, (10 + 11 + 12) as f64 / 10.0);
    assert_eq!((span(3).file, span(3).from_timestamp), (1, 0.0));
    // The second version shares the first one's video file (copied, never rewritten).
    let v1 = DatasetReader::open(root.path(), "v", VersionSel::Pinned("v1".into())).unwrap();
    let sha = |r: &DatasetReader| {
        r.manifest()
            .file("videos/observation.image/chunk-000/file-000.mp4")
            .unwrap()
            .sha256
            .clone()
    };
    assert_eq!(sha(&v1), sha(&r));

    let worst = worst_psnr(&r, &eps);
    eprintln!("h264: worst frame {worst:.1} dB");
    assert!(worst >= 35.0, "worst frame PSNR {worst:.1} dB < 35 dB");
    // The image stats are of the recorded pixels, as with PNG frames.
    let stats = json(&vdir.join("meta/stats.json"));
    assert!(stats["observation.image"]["mean"].is_array());

    // Another writer must agree on the setting: the dataset keeps h264.
    let err = Dataset::create_or_open(root.path(), "v", &s, writer())
        .err()
        .expect("a PNG writer on an h264 dataset");
    assert!(
        matches!(err, Error::SpecMismatch { .. }) && err.to_string().contains("video"),
        "{err}"
    );
    // A writer opened on the dataset as it is (e.g. `beed cut`) takes its setting.
    let store = std::sync::Arc::new(schema::store::LocalStore::new(root.path()));
    let w2 = Dataset::open_existing(store, "v", writer()).unwrap();
    assert_eq!(w2.current_version().map(|v| v.0), Some(2));
}

#[test]
fn an_av1_dataset_decodes_every_frame_in_lerobots_default_codec() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let info = writer().with_video(Some(VideoCodec::Av1));
    let mut w = Dataset::create_or_open(root.path(), "a", &s, info).unwrap();
    let eps: Vec<Episode> = (0..2).map(|k| episode(&s, k, 12)).collect();
    for e in &eps {
        w.commit_episode(e).unwrap();
    }
    w.cut_version(prov()).unwrap();
    let r = DatasetReader::open(root.path(), "a", VersionSel::Current).unwrap();
    let info = json(&r.version_dir().join("meta/info.json"));
    assert_eq!(
        info["features"]["observation.image"]["info"]["video.codec"],
        "av1"
    );
    // 4:2:0 chroma on 64×64 frames costs quality (docs/results/video/): every frame decodes,
    // at a lower bound than h264's.
    let worst = worst_psnr(&r, &eps);
    assert!(worst >= 20.0, "worst frame PSNR {worst:.1} dB");
}

#[test]
fn a_video_dataset_refuses_episodes_off_the_constant_frame_rate() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let info = writer().with_video(Some(VideoCodec::H264));
    let mut w = Dataset::create_or_open(root.path(), "t", &s, info).unwrap();
    let mut e = episode(&s, 0, 6);
    e.steps[4].timestamp += 0.03;
    let err = w.commit_episode(&e).unwrap_err();
    assert!(
        err.to_string().contains("step 4") && err.to_string().contains("video = \"off\""),
        "{err}"
    );
    assert_eq!(w.episode_count().unwrap(), 0, "nothing was committed");
}
