//! The encoder ablation's factors (`[bee] vae_posterior`, `vae_init`, `vae_decoder_last_relu`,
//! `crop_offsets`, `vae_loss = "paper_per_pixel"`, `vae_init_sigma`), each against an independent computation, and
//! the health probe that judges them.

mod common;

use bee::augment::{random_crop_bytes, random_crop_bytes_per_batch};
use bee::config::{CropOffsets, VaeLossKind};
use bee::models::posterior::{Posterior, PosteriorHead, LOGVAR_MAX, LOGVAR_MIN, SIGMA_MIN};
use bee::models::vae::{Vae, VaeInit, VaeRecipe};
use bee::probe::{EncoderReport, ProbeSet};
use bee::world::FrameFormat;
use common::{frame, TORCH_RNG};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn vals(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1)).unwrap()
}

fn t(v: &[f64]) -> Tensor {
    Tensor::from_slice(v).to_kind(Kind::Float).view([1, -1])
}

/// The σ head's KL is the closed form ½(μ² + σ² − 1) − ln σ, computed here by hand; a negative
/// σ output is clamped at 1e-5 (the released code), where the KL is −ln 1e-5 + ½μ² − ½.
#[test]
fn sigma_head_kl_matches_the_closed_form() {
    let post = Posterior::new(
        t(&[0.5, -1.0, 0.0]),
        t(&[0.2, -3.0, 1.0]),
        PosteriorHead::Sigma,
    );
    let kl = vals(&post.kl_terms());
    // 0.5·(0.25 + 0.04 − 1) − ln 0.2 = −0.355 + 1.6094379
    let want = [1.254_437_9, 0.5 * (1.0 - 1.0) + 11.512_925_5, 0.0];
    for (g, w) in kl.iter().zip(want) {
        assert!((g - w).abs() < 1e-4, "KL {kl:?} vs {want:?}");
    }
    assert_eq!(vals(&post.std)[1], SIGMA_MIN as f32 as f64);
    // The same posterior through the log-variance head (lv = 2 ln σ) has the same KL.
    let lv = t(&[2.0 * 0.2f64.ln(), 2.0 * SIGMA_MIN.ln(), 0.0]);
    let same = Posterior::new(t(&[0.5, -1.0, 0.0]), lv, PosteriorHead::LogVar);
    for (a, b) in vals(&same.kl_terms()).iter().zip(&kl) {
        assert!((a - b).abs() < 1e-3, "{a} vs {b}");
    }
}

/// The bounded log-variance is about the identity well inside [−10, 2], never leaves the
/// bounds, and still passes a gradient just past them (a clamp would pass none).
#[test]
fn bounded_log_variance_stays_inside_its_bounds() {
    let raw = t(&[-1e4, -12.0, -3.0, 0.0, 1.0, 4.0, 1e4]).set_requires_grad(true);
    let post = Posterior::new(
        t(&[0.0; 7]),
        raw.shallow_clone(),
        PosteriorHead::BoundedLogVar,
    );
    let lv = vals(&post.log_var);
    assert!(
        lv.iter()
            .all(|&v| (LOGVAR_MIN - 1e-4..=LOGVAR_MAX + 1e-4).contains(&v)),
        "{lv:?}"
    );
    assert!((lv[2] + 3.0).abs() < 0.02 && lv[3].abs() < 0.2, "{lv:?}");
    post.log_var.sum(Kind::Float).backward();
    let g = vals(&raw.grad());
    assert!(
        g[1] > 0.05 && g[5] > 0.05 && (g[2] - 1.0).abs() < 0.02,
        "{g:?}"
    );
}

/// PyTorch's initialisation draws every weight and bias uniform in ±1/√fan_in, with fan_in as
/// `torch.nn.init` computes it (size(1) × receptive field; for a transposed conv, size(1) is
/// its output channels). The fan-ins below are worked out by hand from the architecture.
#[test]
fn torch_init_bounds_follow_fan_in() {
    let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(3);
    let l = 32;
    let fan_in = [
        ("enc0", 3 * 4 * 4),
        ("enc1", 32 * 3 * 3),
        ("enc2", 32 * 4 * 4),
        ("enc3", 64 * 3 * 3),
        ("enc4", 64 * 4 * 4),
        ("enc5", 128 * 3 * 3),
        ("enc6", 128 * 4 * 4),
        ("enc7", 256 * 3 * 3),
        ("enc_fc1", 1024),
        ("enc_fc2", 512),
        ("dec_fc0", l),
        ("dec_fc1", 128),
        ("dec_fc2", 128),
        ("dec0", 128 * 5 * 5),
        ("dec1", 64 * 5 * 5),
        ("dec2", 32 * 6 * 6),
        ("dec3", 3 * 6 * 6),
    ];
    let build = |init| {
        let vs = VarStore::new(Device::Cpu);
        let _vae = Vae::build(vs.root(), l, Kind::Float, VaeRecipe::default(), init);
        vs
    };
    let torch = build(VaeInit::Torch).variables();
    let tch_ = build(VaeInit::Tch).variables();
    assert_eq!(
        torch.len(),
        2 * fan_in.len(),
        "every layer has a weight and a bias"
    );
    for (name, fan) in fan_in {
        let bound = 1.0 / (fan as f64).sqrt();
        for part in ["weight", "bias"] {
            let v = vals(&torch[&format!("{name}.{part}")]);
            let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(
                max <= bound * (1.0 + 1e-6),
                "{name}.{part}: {max} > {bound}"
            );
            // Many draws come close to the bound (biases have as few as 3).
            let near = if v.len() >= 100 { 0.95 } else { 0.3 };
            assert!(
                max > near * bound,
                "{name}.{part}: max {max} vs bound {bound}"
            );
        }
        // tch's defaults: He-uniform weights, √6 wider than PyTorch's, zero conv biases.
        let w = vals(&tch_[&format!("{name}.weight")]);
        let max = w.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if name.starts_with("enc") && !name.starts_with("enc_") {
            assert!(max > 1.5 * bound, "{name}: tch's weights are wider ({max})");
            let b = vals(&tch_[&format!("{name}.bias")]);
            assert!(
                b.iter().all(|&x| x == 0.0),
                "{name}: tch's conv bias is zero"
            );
        }
    }
}

/// Without the decoder's last ReLU, `dec_fc2`'s negative outputs reach the transposed convs:
/// with its bias at −1000 every latent decodes to one image under the ReLU, and to different
/// images without it.
#[test]
fn decoder_last_relu_gates_negative_dec_fc2_outputs() {
    let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    let decodes = |relu: bool| {
        tch::manual_seed(5);
        let vs = VarStore::new(Device::Cpu);
        let recipe = VaeRecipe {
            decoder_last_relu: relu,
            ..VaeRecipe::default()
        };
        let vae = Vae::build(vs.root(), 8, Kind::Float, recipe, VaeInit::Tch);
        tch::no_grad(|| {
            let _ = vs.variables()["dec_fc2.bias"].shallow_clone().fill_(-1e3);
        });
        let z = Tensor::randn([2, 8], (Kind::Float, Device::Cpu));
        let out = tch::no_grad(|| vae.decode(&z));
        f64::try_from((out.get(0) - out.get(1)).abs().max()).unwrap()
    };
    assert_eq!(decodes(true), 0.0);
    assert!(decodes(false) > 1e-3);
}

/// Per-batch crops shift every frame of a batch by one offset, each axis in 0..2·pad (the
/// released `randint(0, 8)` for pad 4), where per-frame crops draw 0..=2·pad per frame.
#[test]
fn per_batch_crops_share_one_offset_in_the_released_range() {
    let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(11);
    // A frame whose red channel is the column and green the row: a crop's offset reads off
    // pixel (8, 8), away from the replicated edges.
    let mut f = vec![0u8; 64 * 64 * 3];
    for y in 0..64 {
        for x in 0..64 {
            f[(y * 64 + x) * 3] = x as u8;
            f[(y * 64 + x) * 3 + 1] = y as u8;
        }
    }
    let batch: Vec<u8> = (0..6).flat_map(|_| f.clone()).collect();
    let offset = |c: &[u8], i: usize| {
        let p = i * 64 * 64 * 3 + (8 * 64 + 8) * 3;
        (c[p + 1] as i64 - 8 + 4, c[p] as i64 - 8 + 4)
    };
    let (mut seen_batch, mut seen_frame) = (
        std::collections::BTreeSet::new(),
        std::collections::BTreeSet::new(),
    );
    for _ in 0..200 {
        let c = random_crop_bytes_per_batch(&batch, 6, 64, 64, 4);
        let o = offset(&c, 0);
        assert!((1..6).all(|i| offset(&c, i) == o), "one offset per batch");
        seen_batch.insert(o.0);
        let c = random_crop_bytes(&batch, 6, 64, 64, 4);
        seen_frame.extend((0..6).map(|i| offset(&c, i).0));
    }
    assert_eq!(seen_batch, (0..8).collect());
    assert_eq!(seen_frame, (0..9).collect());
}

/// `paper_per_pixel` is the paper's loss divided by 3·64·64, on the same noise.
#[test]
fn per_pixel_paper_loss_is_the_paper_loss_over_the_pixels() {
    let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(2);
    let vs = VarStore::new(Device::Cpu);
    let vae = Vae::new(vs.root(), 16);
    let bytes: Vec<u8> = (0..3).flat_map(|i| frame(10 * i, 5)).collect();
    let x = bee::models::images_to_tensor(&bytes, 3, 64, 64, Device::Cpu);
    tch::manual_seed(9);
    let paper = f64::try_from(vae.loss(&x, 1e-3).total).unwrap();
    tch::manual_seed(9);
    let scaled = f64::try_from(vae.per_pixel_loss(&x, 1e-3).total).unwrap();
    assert!(
        (scaled * 12288.0 / paper - 1.0).abs() < 1e-5,
        "{scaled} vs {paper}"
    );
    let cfg: bee::BeeConfig = toml::from_str(
        "vae_loss = \"paper_per_pixel\"\nvae_posterior = \"sigma\"\nvae_init = \"torch\"\n\
         vae_decoder_last_relu = false\ncrop_offsets = \"per_batch\"",
    )
    .unwrap();
    assert_eq!(cfg.vae_loss, VaeLossKind::PaperPerPixel);
    assert_eq!(cfg.crop_offsets, CropOffsets::PerBatch);
    assert_eq!(cfg.vae_recipe().head, PosteriorHead::Sigma);
    assert!(!cfg.vae_recipe().decoder_last_relu);
}

/// `vae_init_sigma` starts σ at the given value for any input, under each head, and the weights
/// of the spread half still learn (their gradient is not zero).
#[test]
fn start_sigma_sets_sigma_for_every_input_under_each_head() {
    let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    for head in [
        PosteriorHead::LogVar,
        PosteriorHead::BoundedLogVar,
        PosteriorHead::Sigma,
    ] {
        tch::manual_seed(4);
        let vs = VarStore::new(Device::Cpu);
        let recipe = VaeRecipe {
            head,
            ..VaeRecipe::default()
        };
        let mut vae = Vae::build(vs.root(), 8, Kind::Float, recipe, VaeInit::Tch);
        vae.start_sigma(0.1);
        let bytes: Vec<u8> = (0..4).flat_map(|i| frame(40 * i, 7 * i)).collect();
        let x = bee::models::images_to_tensor(&bytes, 4, 64, 64, Device::Cpu);
        let post = vae.encode(&x);
        for s in vals(&post.std) {
            assert!((s - 0.1).abs() < 1e-6, "{head:?}: σ {s}");
        }
        // The means still differ between images: only the spread half was reset.
        let m = vals(&(post.mean.get(0) - post.mean.get(3)).abs().max());
        assert!(m[0] > 1e-4, "{head:?}: means {m:?}");
        post.kl_terms().sum(Kind::Float).backward();
        let g = vs.variables()["enc_fc2.weight"].grad().narrow(0, 8, 8);
        assert!(f64::try_from(g.abs().max()).unwrap() > 0.0, "{head:?}");
    }
    let bad: bee::BeeConfig =
        toml::from_str("vae_posterior = \"bounded_log_var\"\nvae_init_sigma = 5.0").unwrap();
    assert!(bad.validate().unwrap_err().contains("vae_init_sigma"));
}

/// The probe counts a channel as firing when it is positive anywhere on any probe image, so a
/// layer with one live channel out of 32 reads 1/32, and its example spread is that of the
/// examples alone.
#[test]
fn probe_reads_channels_and_spreads() {
    let _g = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(7);
    let vs = VarStore::new(Device::Cpu);
    let vae = Vae::new(vs.root(), 32);
    let fl = 64 * 64 * 3;
    let examples: Vec<u8> = (0..4).flat_map(|i| frame(8 * i, 40)).collect();
    let frames: Vec<u8> = (0..20).flat_map(|i| frame(2 * i, 2 * i)).collect();
    let set = ProbeSet::new(&examples, &frames, fl, 3, 5, 100);
    assert_eq!((set.n_examples, set.n_frames), (3, 4));
    let format = FrameFormat {
        device: Device::Cpu,
        image: (64, 64),
    };
    let live = EncoderReport::measure(&vae.encoder(), &format, &set);
    assert_eq!(live.channel_fractions.len(), 9);
    assert!(live.example_spread > 0.0 && live.frame_spread > 0.0);
    // Kill all but channel 0 of enc1.
    let bias = vs.variables()["enc1.bias"].shallow_clone();
    tch::no_grad(|| {
        let _ = bias.shallow_clone().fill_(-1e3);
        let _ = bias.get(0).fill_(1e3);
    });
    let dead = EncoderReport::measure(&vae.encoder(), &format, &set);
    assert_eq!(dead.channel_fractions[1], 1.0 / 32.0, "{dead:?}");
    assert!(!dead.alive());
    // The examples' spread is over examples only: three copies of one frame have none.
    let same: Vec<u8> = (0..3).flat_map(|_| frame(8, 40)).collect();
    let set = ProbeSet::new(&same, &frames, fl, 3, 5, 100);
    let r = EncoderReport::measure(&vae.encoder(), &format, &set);
    assert!(r.example_spread < 1e-5, "{r:?}");
    assert!(r.frame_spread > 0.0);
}

/// Criterion 2 reads the example spread relative to σ, with a floor; criterion 1 reads it
/// alone. The figures are the ablation's: `drawer/A9-s1` (0.0464 at σ 0.0616) lives by 2 and
/// fails 1; `drawer/A5-s1` (0.0107 at σ 0.46) dies by both; a posterior whose σ collapsed
/// passes the ratio, and the floor (0.01) catches it.
#[test]
fn criterion_two_reads_the_spread_against_sigma() {
    let report = |spread: f64, sigma: f64| EncoderReport {
        channel_fractions: vec![0.5; 9],
        element_fractions: vec![0.3; 9],
        mean_sigma: sigma,
        example_spread: spread,
        frame_spread: spread,
        centroid_gap: 1.0,
    };
    let a9 = report(0.0464, 0.0616);
    assert!(a9.alive() && !a9.alive_by_spread());
    let a5 = report(0.0107, 0.46);
    assert!(!a5.alive() && !a5.alive_by_spread());
    let live = report(0.12, 0.3);
    assert!(live.alive() && live.alive_by_spread());
    // 0.15 × σ exactly passes; just under fails.
    assert!(report(0.15 * 0.4, 0.4).alive());
    assert!(!report(0.15 * 0.4 - 1e-6, 0.4).alive());
    // A collapsed σ: the ratio is large, the floor fails it.
    assert!(!report(0.009, 0.004).alive());
    // Channels still count: one dead convolution fails both criteria.
    let mut dead = report(0.12, 0.3);
    dead.channel_fractions[1] = 0.2;
    assert!(!dead.alive() && !dead.alive_by_spread());
}
