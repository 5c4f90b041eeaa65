//! Diagnostic: load a run's checkpoint, embed its example images and a sample of its dataset's
//! frames, and print latent statistics and discriminator outputs.
//! `cargo run --release -p daemon --example latent_probe -- RUN_DIR DATA_DIR DATASET PRECISION`
use schema::{DatasetReader, VersionSel};
use tch::Kind;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (run, data, ds, prec) = (&a[1], &a[2], &a[3], &a[4]);
    tch::set_num_threads(2);
    let mut ex_frames = Vec::new();
    let mut names: Vec<_> = std::fs::read_dir(format!("{run}/examples"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    names.sort();
    for p in &names {
        let (px, _, _) = schema::image::decode_any_png(&std::fs::read(p).unwrap()).unwrap();
        ex_frames.extend(px);
    }
    let n_ex = ex_frames.len() / (64 * 64 * 3);
    let cfg = bee::BeeConfig {
        updates_per_episode: 20,
        precision: prec.parse().unwrap(),
        ..bee::BeeConfig::default()
    };
    let mut e = bee::Explorer::new(cfg, (64, 64), 5, ex_frames.clone(), 0).unwrap();
    e.load(std::path::Path::new(&format!("{run}/checkpoint")))
        .unwrap();
    let r = DatasetReader::open(std::path::Path::new(data), ds, VersionSel::Current).unwrap();
    let mut frames = Vec::new();
    let eps = r.episodes();
    for ep in eps.iter().rev().take(40) {
        let steps = r.episode_steps(ep.episode_index).unwrap();
        for s in steps.iter().step_by(10) {
            frames.extend_from_slice(&s.image);
        }
    }
    let n = frames.len() / (64 * 64 * 3);
    let zx = e.world().image.embed(&ex_frames, n_ex);
    let za = e.world().image.embed(&frames, n);
    let norm = |z: &tch::Tensor| {
        f64::try_from(
            z.norm_scalaropt_dim(2, [1i64].as_slice(), false)
                .mean(Kind::Float),
        )
        .unwrap()
    };
    let d = zx.unsqueeze(1) - za.unsqueeze(0);
    let dist = d.norm_scalaropt_dim(2, [2i64].as_slice(), false);
    let nearest = f64::try_from(dist.amin([1i64].as_slice(), false).mean(Kind::Float)).unwrap();
    let mean_ex = zx.mean_dim([0i64].as_slice(), false, Kind::Float);
    let mean_ag = za.mean_dim([0i64].as_slice(), false, Kind::Float);
    let centroid = f64::try_from((&mean_ex - &mean_ag).norm()).unwrap();
    let spread = f64::try_from(
        (&za - &mean_ag)
            .norm_scalaropt_dim(2, [1i64].as_slice(), false)
            .mean(Kind::Float),
    )
    .unwrap();
    // Rewards: transition_rewards on frames (T+1) with zero actions gives the reward of frames 1..
    let rx = e.transition_rewards(
        &[&ex_frames[..64 * 64 * 3], &ex_frames[..]].concat(),
        &vec![0.0; 5 * n_ex],
    );
    let ra = e.transition_rewards(
        &[&frames[..64 * 64 * 3], &frames[..]].concat(),
        &vec![0.0; 5 * n],
    );
    let m = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    println!("{prec}: |z| examples {:.3} agent {:.3}; agent spread {:.3}; centroid gap {:.3}; example→nearest agent {:.3}; reward examples {:.3} agent {:.3} ({} ex, {} agent frames)",
        norm(&zx), norm(&za), spread, centroid, nearest, m(&rx), m(&ra), n_ex, n);
}
