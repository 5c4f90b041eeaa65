//! State marginal matching's density models: small VAEs on the latent (encoder FC [150,150] →
//! mean and log-variance of size 100, decoder FC [150,150,L], β = 0.5). One is fitted to the
//! agent's latents p(z), one to the example latents p*(z); the ELBO stands in for log-density.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// One latent-space VAE.
pub struct LatentVae {
    enc: nn::Sequential,
    dec: nn::Sequential,
    /// KL weight.
    pub beta: f64,
}

impl LatentVae {
    /// Builds it under `p`: input size `latent`, code size `code` (100 in the paper).
    pub fn new(p: nn::Path, latent: i64, code: i64, beta: f64) -> Self {
        let enc = nn::seq()
            .add(nn::linear(&p / "e0", latent, 150, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&p / "e1", 150, 150, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&p / "e2", 150, 2 * code, Default::default()));
        let dec = nn::seq()
            .add(nn::linear(&p / "d0", code, 150, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&p / "d1", 150, 150, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&p / "d2", 150, latent, Default::default()));
        Self { enc, dec, beta }
    }

    /// Per-sample negative β-ELBO `[N]` (squared error + β·KL), with a reparameterised sample.
    pub fn neg_elbo(&self, z: &Tensor) -> Tensor {
        let (se, mu, logvar) = self.reconstruct(z);
        let kl = (mu.square() + logvar.exp() - logvar - 1.0).sum_dim_intlist(
            [1i64].as_slice(),
            false,
            Kind::Float,
        ) * 0.5;
        se + kl * self.beta
    }

    /// An estimate of log p(z) `[N]`: the β-ELBO.
    pub fn log_density(&self, z: &Tensor) -> Tensor {
        -self.neg_elbo(z)
    }

    /// Summed squared reconstruction error `[N]` through a sampled code: what the released
    /// code's `get_output_for` returns (about −log p(z), up to constants, without the KL).
    pub fn squared_error(&self, z: &Tensor) -> Tensor {
        self.reconstruct(z).0
    }

    /// Squared error of the decoding of a reparameterised code sample, with the code's posterior.
    fn reconstruct(&self, z: &Tensor) -> (Tensor, Tensor, Tensor) {
        let out = self.enc.forward(z);
        let parts = out.chunk(2, 1);
        let (mu, logvar) = (parts[0].shallow_clone(), parts[1].shallow_clone());
        let sample = &mu + (&logvar * 0.5).exp() * mu.randn_like();
        let se = (self.dec.forward(&sample) - z).square().sum_dim_intlist(
            [1i64].as_slice(),
            false,
            Kind::Float,
        );
        (se, mu, logvar)
    }
}
