//! `metrics.csv`, one row per episode, and the run-health checks read from it (the charts
//! drawn from it are in [`super::charts`]).

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// One row of `metrics.csv`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Episode index in the run.
    pub episode: usize,
    /// 1 if the target was interacted with; empty on a robot (nothing measures it).
    pub interaction: Option<u8>,
    /// Largest progress towards the interaction threshold, metres.
    pub progress_m: f32,
    /// Mean exploration reward over the episode's transitions.
    pub mean_reward: f32,
    /// Mean VAE loss of the updates after the episode (empty if none).
    pub vae_loss: Option<f64>,
    /// Mean dynamics loss.
    pub dynamics_loss: Option<f64>,
    /// Mean discriminator / density loss.
    pub reward_loss: Option<f64>,
    /// Dynamics horizon used in training.
    pub horizon: usize,
    /// Seconds planning (and scoring rewards).
    pub plan_s: f64,
    /// Seconds stepping and rendering the env.
    pub step_s: f64,
    /// Seconds training.
    pub train_s: f64,
    /// Seconds committing the episode (and cutting a version, when one was cut).
    pub commit_s: f64,
    /// Seconds writing the checkpoint.
    pub checkpoint_s: f64,
    /// Interaction rate over the last 100 episodes, this one included.
    pub interaction_rate_100: f64,
    /// The lowest fraction of positive outputs over the encoder's ReLU layers, on this
    /// episode's frames after training (empty for Random, and in files of older builds).
    #[serde(default)]
    pub encoder_active: Option<f64>,
    /// The posterior mean's standard deviation over this episode's frames, averaged over the
    /// latent dimensions.
    #[serde(default)]
    pub latent_spread: Option<f64>,
    /// The fraction of `enc0`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc0: Option<f64>,
    /// The fraction of `enc1`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc1: Option<f64>,
    /// The fraction of `enc2`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc2: Option<f64>,
    /// The fraction of `enc3`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc3: Option<f64>,
    /// The fraction of `enc4`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc4: Option<f64>,
    /// The fraction of `enc5`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc5: Option<f64>,
    /// The fraction of `enc6`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc6: Option<f64>,
    /// The fraction of `enc7`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_enc7: Option<f64>,
    /// The fraction of `fc1`'s channels (units) that fire on some probe image.
    #[serde(default)]
    pub ch_fc1: Option<f64>,
    /// The lowest fraction of positive outputs over the encoder's ReLU layers, on the probe set.
    #[serde(default)]
    pub probe_element_min: Option<f64>,
    /// The posterior's mean σ on the probe set.
    #[serde(default)]
    pub posterior_sigma: Option<f64>,
    /// The posterior mean's spread over the probe examples.
    #[serde(default)]
    pub example_spread: Option<f64>,
    /// The posterior mean's spread over the probe frames.
    #[serde(default)]
    pub frame_spread: Option<f64>,
    /// 1 when the probe passes the encoder criterion (`bee::probe::EncoderReport::alive`).
    #[serde(default)]
    pub encoder_alive: Option<u8>,
    /// 1 if the target moved by the released `count.py`'s rule (more than 0.05 in its own
    /// units: radians for the door); empty on a robot and in files of older builds.
    #[serde(default)]
    pub moved_released: Option<u8>,
    /// The ROC AUC of the method's state reward (BEE's discriminators, SMM's densities) on
    /// held-out examples against the probe's frames; empty where the run has no held-out
    /// examples (photos from a folder or the API, all trained on) and in older builds' files.
    #[serde(default)]
    pub relevance_auc: Option<f64>,
    /// Episodes done when the checkpoint or snapshot that acted in this episode was taken
    /// (`policy_seq` of the dataset's episodes table); empty for Random and in older files.
    #[serde(default)]
    pub policy_seq: Option<u64>,
    /// That snapshot's content id (`policy_sha256` of the episodes table).
    #[serde(default)]
    pub policy_sha256: Option<String>,
    /// For a collector of a learner: how many episodes the dataset had committed beyond that
    /// snapshot's `policy_seq` when the episode started (at most `max_policy_lag`).
    #[serde(default)]
    pub policy_lag: Option<u64>,
}

impl EpisodeRow {
    /// The row of episode `episode` with its training figures; the collection fields (interaction,
    /// timings, the rolling rate) are left for the caller, since a resumed episode has none.
    pub fn trained(episode: usize, mean_reward: f32, stats: &bee::TrainStats) -> Self {
        EpisodeRow {
            episode,
            mean_reward,
            vae_loss: stats.vae_loss,
            dynamics_loss: stats.dynamics_loss,
            reward_loss: stats.reward_loss,
            horizon: stats.horizon,
            encoder_active: stats.encoder.map(|e| e.min_relu_active),
            latent_spread: stats.encoder.map(|e| e.latent_spread),
            relevance_auc: stats.relevance_auc,
            ..EpisodeRow::default()
        }
        .with_probe(stats.probe.as_ref())
    }

    /// This row with the probe's columns filled from `p`.
    fn with_probe(mut self, p: Option<&bee::ProbeHealth>) -> Self {
        let Some(p) = p else { return self };
        let ch = [
            &mut self.ch_enc0,
            &mut self.ch_enc1,
            &mut self.ch_enc2,
            &mut self.ch_enc3,
            &mut self.ch_enc4,
            &mut self.ch_enc5,
            &mut self.ch_enc6,
            &mut self.ch_enc7,
            &mut self.ch_fc1,
        ];
        for (c, v) in ch.into_iter().zip(p.channels) {
            *c = Some(v);
        }
        self.probe_element_min = Some(p.min_element);
        self.posterior_sigma = Some(p.mean_sigma);
        self.example_spread = Some(p.example_spread);
        self.frame_spread = Some(p.frame_spread);
        self.encoder_alive = Some(p.alive as u8);
        self
    }
}

const HEADER: &str = "episode,interaction,progress_m,mean_reward,vae_loss,dynamics_loss,reward_loss,horizon,plan_s,step_s,train_s,commit_s,checkpoint_s,interaction_rate_100,encoder_active,latent_spread,ch_enc0,ch_enc1,ch_enc2,ch_enc3,ch_enc4,ch_enc5,ch_enc6,ch_enc7,ch_fc1,probe_element_min,posterior_sigma,example_spread,frame_spread,encoder_alive,moved_released,relevance_auc,policy_seq,policy_sha256,policy_lag";

/// Reads the rows with `episode < keep` and rewrites the file with only those (a crash between
/// appending a row and checkpointing leaves rows the resumed run will write again).
pub fn load_and_truncate(path: &Path, keep: usize) -> Result<Vec<EpisodeRow>> {
    let mut rows = Vec::new();
    if path.exists() {
        let mut rd =
            csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
        for r in rd.deserialize::<EpisodeRow>() {
            match r {
                Ok(r) if r.episode < keep => rows.push(r),
                Ok(_) => {}
                // A torn last line from a crash: stop there.
                Err(_) => break,
            }
        }
    }
    let mut out = String::from(HEADER);
    out.push('\n');
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    for r in &rows {
        w.serialize(r)?;
    }
    out.push_str(std::str::from_utf8(&w.into_inner()?)?);
    crate::runs::write_atomic(path, out.as_bytes())?;
    Ok(rows)
}

/// Appends one row.
pub fn append(path: &Path, row: &EpisodeRow) -> Result<()> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(row)?;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)?;
    f.write_all(&w.into_inner()?)?;
    f.sync_data()?;
    Ok(())
}

/// Interaction rate over the last 100 rows.
pub fn rate_100(rows: &[EpisodeRow]) -> f64 {
    let tail = &rows[rows.len().saturating_sub(100)..];
    if tail.is_empty() {
        0.0
    } else {
        tail.iter()
            .map(|r| r.interaction.unwrap_or(0) as f64)
            .sum::<f64>()
            / tail.len() as f64
    }
}

/// What a run's state and log say when [`discriminators_at_chance`] holds.
pub const DISCRIMINATORS_AT_CHANCE: &str = "BEE's discriminators have been at chance for the last \
     25 episodes (loss within 0.01 of ln 2, exploration reward within 0.08 of 0.5): the reward \
     carries no signal, so planning explores about as Random does. If encoder_active in \
     metrics.csv stays above 2%, the encoder is live and it is the discriminators that stopped \
     learning; see docs/results/README.md (\"BEE's discriminators end at chance\") for the \
     diagnosis and the variants that test it";

/// Whether a BEE run's discriminators have stopped telling examples from agent data: after
/// 100 episodes, the last 25 all have a reward-model loss within 0.01 of ln 2 and a mean
/// exploration reward (a probability) within 0.08 of 0.5. Untrained discriminators look like
/// this too, hence the 100 episodes.
pub fn discriminators_at_chance(rows: &[EpisodeRow]) -> bool {
    const WINDOW: usize = 25;
    if rows.len() < 100 {
        return false;
    }
    rows[rows.len() - WINDOW..].iter().all(|r| {
        r.reward_loss
            .is_some_and(|l| (l - std::f64::consts::LN_2).abs() < 0.01)
            && (r.mean_reward as f64 - 0.5).abs() < 0.08
    })
}

/// What a run's state and log say when [`encoder_dead`] holds.
pub const ENCODER_DEAD: &str = "the image encoder has stopped coding the scene: for the last 25 \
     episodes its probe failed the encoder criterion (metrics.csv, encoder_alive = 0: a \
     convolution with under 25% of its channels firing on any probe image, enc_fc1 under 10% \
     of its units, or the examples' latents spread under 0.05), so the exploration reward is \
     about the same everywhere and planning explores as Random does. See \
     docs/results/encoder/README.md for the recipes that keep it alive";

/// Whether the encoder is dead by the run's probe: after 50 episodes, the last 25 all failed
/// the criterion (`encoder_alive` = 0). Rows of older builds, which have no probe columns, use
/// the old gauge: the last 10 with a ReLU layer positive on under 2% of its outputs.
pub fn encoder_dead(rows: &[EpisodeRow]) -> bool {
    if rows.last().is_some_and(|r| r.encoder_alive.is_some()) {
        const WINDOW: usize = 25;
        return rows.len() >= 50
            && rows[rows.len() - WINDOW..]
                .iter()
                .all(|r| r.encoder_alive == Some(0));
    }
    const OLD_WINDOW: usize = 10;
    rows.len() >= OLD_WINDOW
        && rows[rows.len() - OLD_WINDOW..]
            .iter()
            .all(|r| r.encoder_active.is_some_and(|a| a < 0.02))
}

/// The rows of a committed run under `docs/results/` (`rel`: e.g.
/// `interaction-round1/blocks/bee-s0`), for tests that read real runs.
#[cfg(test)]
pub(crate) fn committed_rows(rel: &str) -> Vec<EpisodeRow> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/results")
        .join(rel)
        .join("metrics.csv");
    csv::Reader::from_path(&p)
        .unwrap()
        .deserialize()
        .collect::<Result<_, _>>()
        .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the committed blocks/bee-s0 run, whose discriminators end at chance, the check first
    /// holds after episode 200; it never holds on the first 100 episodes, nor on SMM's run.
    #[test]
    fn the_at_chance_check_finds_the_bee_s0_discriminators_and_nothing_else() {
        let bee = committed_rows("interaction-round1/blocks/bee-s0");
        let first = (1..=bee.len()).find(|&n| discriminators_at_chance(&bee[..n]));
        let first = first.expect("the check never held on bee-s0");
        assert!(
            (200..300).contains(&first),
            "first held after {first} episodes"
        );
        assert!(discriminators_at_chance(&bee));
        let smm = committed_rows("interaction-round1/blocks/smm-s0");
        assert!((1..=smm.len()).all(|n| !discriminators_at_chance(&smm[..n])));
        // Episodes that learn (a loss away from ln 2) break the window.
        let mut learning = bee.clone();
        learning.last_mut().unwrap().reward_loss = Some(0.45);
        assert!(!discriminators_at_chance(&learning));
    }

    /// Files written before the encoder columns existed still load, with the columns empty;
    /// the dead-encoder check needs 10 rows in a row under 2%.
    #[test]
    fn old_files_load_and_the_dead_encoder_check_needs_ten_dead_rows() {
        let old = committed_rows("interaction-round1/blocks/bee-s0");
        assert_eq!(old.len(), 400);
        assert!(old.iter().all(|r| r.encoder_active.is_none()));
        assert!(!encoder_dead(&old));
        let mut rows = old[..20].to_vec();
        for (i, r) in rows.iter_mut().enumerate() {
            r.encoder_active = Some(if i < 11 { 0.12 } else { 0.005 });
        }
        assert!(!encoder_dead(&rows[..20]), "9 dead rows");
        rows.push(EpisodeRow {
            encoder_active: Some(0.004),
            ..Default::default()
        });
        assert!(encoder_dead(&rows));
        // And the columns round-trip through the file.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.csv");
        std::fs::write(&p, format!("{HEADER}\n")).unwrap();
        append(&p, &rows[20]).unwrap();
        let back = load_and_truncate(&p, 100).unwrap();
        assert_eq!(back[0].encoder_active, Some(0.004));
    }

    /// Rows with the probe's columns are judged by `encoder_alive`: 25 failed rows in a row
    /// after episode 50, whatever `encoder_active` says; and the columns round-trip.
    #[test]
    fn the_probe_decides_when_it_is_there() {
        let row = |alive: u8| EpisodeRow {
            encoder_active: Some(0.5),
            encoder_alive: Some(alive),
            ch_enc1: Some(0.1),
            example_spread: Some(0.01),
            ..Default::default()
        };
        let mut rows: Vec<EpisodeRow> = (0..30).map(|_| row(1)).collect();
        rows.extend((0..25).map(|_| row(0)));
        assert!(encoder_dead(&rows));
        assert!(!encoder_dead(&rows[..54]), "24 failed rows");
        assert!(!encoder_dead(&rows[30..]), "fewer than 50 episodes");
        // The old gauge alone no longer decides.
        let mut low: Vec<EpisodeRow> = (0..60).map(|_| row(1)).collect();
        for r in &mut low {
            r.encoder_active = Some(0.001);
        }
        assert!(!encoder_dead(&low));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.csv");
        std::fs::write(&p, format!("{HEADER}\n")).unwrap();
        append(&p, &rows[40]).unwrap();
        let back = load_and_truncate(&p, 100).unwrap();
        assert_eq!(back[0], rows[40]);
    }
}
