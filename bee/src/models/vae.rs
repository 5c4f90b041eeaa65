//! The convolutional VAE of the paper's appendix: 64×64×3 frames ↔ a latent of size L (256).
//!
//! Encoder: convs (32,4,2) (32,3,1) (64,4,2) (64,3,1) (128,4,2) (128,3,1) (256,4,2) (256,3,1),
//! the stride-1 convs padded as in the released code so the last map is 2×2×256, then FC
//! 1024→512→2L (mean, log-variance). Decoder: FC [128,128,128], then transposed convs
//! (128,5,2) (64,5,2) (32,6,2) (3,6,2) from a 1×1 map to 64×64, ReLU between, sigmoid at the end.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Image side the architecture is built for.
pub const IMAGE_SIZE: i64 = 64;

/// The VAE's networks.
pub struct Vae {
    convs: Vec<nn::Conv2D>,
    fc1: nn::Linear,
    fc2: nn::Linear,
    dec_fc: Vec<nn::Linear>,
    deconvs: Vec<nn::ConvTranspose2D>,
    /// Latent size L.
    pub latent: i64,
}

/// What one VAE loss evaluation produced.
pub struct VaeLoss {
    /// Reconstruction + β·KL, averaged over the batch (differentiable).
    pub total: Tensor,
    /// Sum of squared pixel errors per image, batch mean.
    pub recon: f64,
    /// KL to the unit Gaussian per image, batch mean.
    pub kl: f64,
}

impl Vae {
    /// Builds the VAE under `p` with latent size `latent`.
    pub fn new(p: nn::Path, latent: i64) -> Self {
        let spec: [(i64, i64, i64); 8] = [
            (32, 4, 2),
            (32, 3, 1),
            (64, 4, 2),
            (64, 3, 1),
            (128, 4, 2),
            (128, 3, 1),
            (256, 4, 2),
            (256, 3, 1),
        ];
        let mut convs = Vec::new();
        let mut cin = 3;
        for (i, (cout, k, s)) in spec.into_iter().enumerate() {
            let padding = if s == 1 { 1 } else { 0 };
            let cfg = nn::ConvConfig {
                stride: s,
                padding,
                ..Default::default()
            };
            convs.push(nn::conv2d(&p / format!("enc{i}"), cin, cout, k, cfg));
            cin = cout;
        }
        let fc1 = nn::linear(&p / "enc_fc1", 256 * 2 * 2, 512, Default::default());
        let fc2 = nn::linear(&p / "enc_fc2", 512, 2 * latent, Default::default());
        let dec_fc = vec![
            nn::linear(&p / "dec_fc0", latent, 128, Default::default()),
            nn::linear(&p / "dec_fc1", 128, 128, Default::default()),
            nn::linear(&p / "dec_fc2", 128, 128, Default::default()),
        ];
        let dspec: [(i64, i64); 4] = [(128, 5), (64, 5), (32, 6), (3, 6)];
        let mut deconvs = Vec::new();
        let mut cin = 128;
        for (i, (cout, k)) in dspec.into_iter().enumerate() {
            let cfg = nn::ConvTransposeConfig {
                stride: 2,
                ..Default::default()
            };
            deconvs.push(nn::conv_transpose2d(
                &p / format!("dec{i}"),
                cin,
                cout,
                k,
                cfg,
            ));
            cin = cout;
        }
        Self {
            convs,
            fc1,
            fc2,
            dec_fc,
            deconvs,
            latent,
        }
    }

    /// Encodes `[N,3,64,64]` frames in [0,1] into `(mean, logvar)`, each `[N, L]`.
    pub fn encode(&self, x: &Tensor) -> (Tensor, Tensor) {
        let mut h = x.shallow_clone();
        for c in &self.convs {
            h = c.forward(&h).relu();
        }
        let h = self.fc1.forward(&h.flatten(1, -1)).relu();
        let out = self.fc2.forward(&h);
        let parts = out.chunk(2, 1);
        (parts[0].shallow_clone(), parts[1].shallow_clone())
    }

    /// The latent used for dynamics and planning: the posterior mean.
    pub fn embed(&self, x: &Tensor) -> Tensor {
        self.encode(x).0
    }

    /// Decodes `[N, L]` latents into `[N,3,64,64]` frames in [0,1].
    pub fn decode(&self, z: &Tensor) -> Tensor {
        let mut h = z.shallow_clone();
        for l in &self.dec_fc {
            h = l.forward(&h).relu();
        }
        let mut h = h.view([-1, 128, 1, 1]);
        let last = self.deconvs.len() - 1;
        for (i, d) in self.deconvs.iter().enumerate() {
            h = d.forward(&h);
            h = if i == last { h.sigmoid() } else { h.relu() };
        }
        h
    }

    /// Reconstruction (sum of squared errors per image) + β·KL, with a reparameterised sample.
    pub fn loss(&self, x: &Tensor, beta: f64) -> VaeLoss {
        let (mu, logvar) = self.encode(x);
        let std = (&logvar * 0.5).exp();
        let z = &mu + &std * std.randn_like();
        let recon_x = self.decode(&z);
        let recon = (recon_x - x)
            .square()
            .sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float)
            .mean(Kind::Float);
        let kl = ((mu.square() + logvar.exp() - &logvar - 1.0).sum_dim_intlist(
            [1i64].as_slice(),
            false,
            Kind::Float,
        ) * 0.5)
            .mean(Kind::Float);
        let total = &recon + &kl * beta;
        VaeLoss {
            recon: f64::try_from(&recon).unwrap_or(f64::NAN),
            kl: f64::try_from(&kl).unwrap_or(f64::NAN),
            total,
        }
    }
}
