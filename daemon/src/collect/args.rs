//! `beed collect`'s arguments (the command body is `collect::cli`).

use clap::Args;
use std::path::PathBuf;

/// `beed collect --help`'s closing text: the released code's variants, set in run.toml.
pub const COLLECT_AFTER_HELP: &str = r#"The authors' released code differs from the paper's text in places; each difference is an option
(defaults: the paper's). Set them in the run.toml given with --config (README, "run.toml"):
  [bee] smm_variant = "released"         SMM as released: density VAEs never train (swapped
                                         optimizers), reward 1000·SE_goal − SE_density
  [bee] discriminator_loss = "released"  clean BCE + 0.1 × output-consistency mixup, summed
                                         over the ensemble (refused together with mixup_weight)
  [bee] latent_input = "sample"          reward models train on and score posterior samples
                                         (planning still starts from the posterior mean)
  [bee] vae_loss = "released"            per-pixel mean error + β·per-dimension mean KL,
                                         reconstructing the uncropped frame
  [bee] vae_posterior = "sigma"          the VAE head outputs σ itself, clamped at 1e-5
                                         ("bounded_log_var": a log-variance in soft bounds)
  [bee] vae_init = "torch"               PyTorch's default initialisation (±1/√fan_in)
  [bee] vae_decoder_last_relu = false    no ReLU after the decoder's third FC layer
  [bee] crop_offsets = "per_batch"       one crop offset per batch, in 0..2·pad
  [bee] vae_loss = "paper_per_pixel"     the paper's loss divided by 3·64·64 (not a released
                                         variant: it isolates Adam's ε in the encoder ablation)
  [bee] vae_init_sigma = S               the VAE posterior's σ starts at S for every input (not a
                                         released variant: the encoder ablation's arm A9)
  [bee] smm_example_weight = W           weight of log p* (paper 1; released variant 1000)
  [bee] vae_lr = R                       the VAE's own Adam rate (default 3e-4, the encoder
                                         ablation's A10; 1e-3 is the paper's and the released one)
  example_style = "released"             or --example-style released: the sim's examples as the
                                         released generator makes them (blocks moved in ±0.2 m,
                                         drawer open 5–14 cm); no effect with --examples-dir
  [bee] discriminator_schedule = "every_update"
                                         discriminators step in each of the U updates
  [bee] dynamics = "mlp"                 the released BEE's MLP dynamics"#;

/// `beed collect`'s arguments.
#[derive(Args, Clone)]
pub struct CollectArgs {
    /// Data location (datasets/ and runs/ live under it): a folder, or s3://bucket/prefix
    /// (endpoint and credentials from AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID,
    /// AWS_SECRET_ACCESS_KEY, AWS_REGION, AWS_ALLOW_HTTP; run folders are then mirrored to the
    /// bucket from a working copy under ~/.cache/beed/s3/).
    #[arg(long, default_value = "data", value_parser = crate::location::parse_dir_or_bucket)]
    pub data_dir: crate::location::DataDir,
    /// A run.toml with any of the fields below (flags given here override it).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue the run with this id from its last checkpoint (other flags are ignored).
    #[arg(long, value_name = "RUN_ID")]
    pub resume: Option<String>,
    /// Domain (the list comes from `sim::DOMAINS`).
    #[arg(long, help = one_of("Domain", &sim::DOMAINS))]
    pub domain: Option<String>,
    /// Target block(s) of the blocks domain: pink, green, blue, or two comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub target: Option<Vec<String>>,
    /// Exploration method (the list comes from `bee::Method::ALL`).
    #[arg(long, help = one_of("Exploration method", &bee::Method::ALL.map(|m| m.as_str())))]
    pub method: Option<String>,
    /// Preset of model sizes and schedule: paper (default) or tiny (tests and demos).
    #[arg(long)]
    pub preset: Option<String>,
    /// Episodes to collect (paper: 300+ in sim for the interaction figure).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seed of everything that can be seeded.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Dataset name under DATA_DIR/datasets/ (default <domain>-<method>).
    #[arg(long)]
    pub dataset: Option<String>,
    /// Number of generated example images (paper: 100).
    #[arg(long)]
    pub examples: Option<usize>,
    /// Use the PNG files in this folder as examples instead of generating them.
    #[arg(long)]
    pub examples_dir: Option<PathBuf>,
    /// Generator of the sim's examples: paper (default, the appendix) or released (the authors'
    /// code: the target block moved anywhere in ±0.2 m, the drawer open 5–14 cm).
    #[arg(long)]
    pub example_style: Option<sim::examples::ExampleStyle>,
    /// Model updates after each episode (paper: 20).
    #[arg(long)]
    pub updates: Option<usize>,
    /// Control steps per episode (paper: 50 in sim, 100 on the real robot).
    #[arg(long)]
    pub episode_length: Option<usize>,
    /// Collect on a real robot: a TOML file with the robot settings (a bare table or a
    /// [robot] section: bridge address, limits, workspace box, camera). Needs --examples-dir.
    #[arg(long, value_name = "PANDA_TOML")]
    pub robot: Option<PathBuf>,
    /// Run id (default: <unix time>-<domain>-<method>-s<seed>).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Act with the snapshots of this learner run (`beed learn --run-id RUN`, same dataset
    /// and settings) and train nothing.
    #[arg(long, value_name = "RUN")]
    pub learner: Option<String>,
    /// With --learner: wait before an episode while the newest snapshot is more than K
    /// episodes behind the dataset (default 0, the paper's algorithm).
    #[arg(long, value_name = "K")]
    pub max_policy_lag: Option<usize>,
    /// For `beed learn`: keep this many of the newest snapshots when pruning (default 3),
    /// besides every snapshot a committed episode names and those collectors act with.
    #[arg(long, value_name = "N")]
    pub keep_snapshots: Option<usize>,
    /// How a new dataset stores the camera: auto (PNG frames for the sim, h264 video for a
    /// robot), off (PNG frames, bit-exact), h264 (LeRobot video, yuv444p crf 10) or av1
    /// (LeRobot's default, yuv420p crf 30). Fixed when the dataset is created; needs ffmpeg.
    #[arg(long, value_name = "auto|off|h264|av1")]
    pub video: Option<crate::runs::config::VideoSetting>,
    /// Worker N of a job (a Ray task, a Kubernetes Indexed Job, a Slurm array): the run id is
    /// <run-id>-w<N>, the seed is --seed + N, --episodes is per worker, and started again with
    /// the same arguments it resumes that run instead of refusing it. `auto` reads
    /// JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID. Needs --run-id (the job's name).
    #[arg(long, value_name = "N|auto")]
    pub worker: Option<String>,
}

/// `"{what}: a, b or c"`, for a flag whose choices come from a registry.
pub(crate) fn one_of(what: &str, names: &[&str]) -> String {
    match names.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{what}: {} or {last}", rest.join(", ")),
        _ => format!("{what}: {}", names.join(", ")),
    }
}
