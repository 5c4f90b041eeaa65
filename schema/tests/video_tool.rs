//! A video dataset without a working ffmpeg: the writer refuses to open with a message that
//! says what to install, and an encoder that fails mid-cut publishes nothing and loses nothing
//! (the next cut, with ffmpeg back, publishes every committed episode). One test in its own
//! binary, because it points `BEED_FFMPEG` at stand-ins.

mod common;

use common::{episode, spec, writer};
use schema::{Dataset, DatasetReader, Error, Provenance, VersionSel, VideoCodec};
use std::os::unix::fs::PermissionsExt;

#[test]
fn a_missing_or_failing_ffmpeg_is_named_and_loses_nothing() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let h264 = writer().with_video(Some(VideoCodec::H264));

    std::env::set_var("BEED_FFMPEG", root.path().join("no-such-ffmpeg"));
    let err = Dataset::create_or_open(root.path(), "v", &s, h264.clone())
        .err()
        .expect("no ffmpeg");
    assert!(matches!(err, Error::Tool(_)), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("no-such-ffmpeg")
            && msg.contains("apt-get install ffmpeg")
            && msg.contains("video = \"off\""),
        "{msg}"
    );
    assert!(
        !Dataset::dir(root.path(), "v").join("dataset.json").exists(),
        "a refused writer creates nothing"
    );
    // PNG datasets never need ffmpeg.
    let mut png = Dataset::create_or_open(root.path(), "p", &s, writer()).unwrap();
    png.commit_episode(&episode(&s, 0, 5)).unwrap();
    png.cut_version(Provenance::default()).unwrap();

    // An ffmpeg that lists the encoder but dies while encoding.
    let fake = root.path().join("broken-ffmpeg");
    std::fs::write(
        &fake,
        "#!/bin/sh\nfor a in \"$@\"; do [ \"$a\" = -encoders ] && { echo ' V..... libx264 H.264'; exit 0; }; done\necho 'broken on purpose' >&2\nexit 3\n",
    )
    .unwrap();
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::env::set_var("BEED_FFMPEG", &fake);
    let mut w = Dataset::create_or_open(root.path(), "v", &s, h264.clone()).unwrap();
    let eps: Vec<_> = (0..3).map(|k| episode(&s, k, 8)).collect();
    for e in &eps {
        w.commit_episode(e).unwrap();
    }
    let err = w.cut_version(Provenance::default()).unwrap_err();
    assert!(err.to_string().contains("broken on purpose"), "{err}");
    assert!(
        DatasetReader::open(root.path(), "v", VersionSel::Current).is_err(),
        "no version was published"
    );
    assert_eq!(
        w.pending_count().unwrap(),
        3,
        "every episode is still committed"
    );

    std::env::remove_var("BEED_FFMPEG");
    let mut w = Dataset::create_or_open(root.path(), "v", &s, h264).unwrap();
    let r = DatasetReader::open(root.path(), "v", VersionSel::Current).unwrap();
    assert_eq!(
        r.episodes().len(),
        3,
        "reopening published what the failed cut left"
    );
    r.verify().unwrap();
    assert_eq!(
        w.cut_version(Provenance::default()).unwrap().new_episodes,
        0
    );
}
