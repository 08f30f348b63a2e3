//! OSRL's VAE of the behaviour actions (CPQ): an encoder of `[s, a]` to the mean and clamped
//! log-std of a latent of twice the action width, and a decoder of `[s, z]` to a tanh action.

use nn::{Mlp, Module, Param};

use super::{concat, linear, relu_mlp, rename};
use crate::error::Result;

/// Clamp of the encoder's log-std.
const LOG_STD_RANGE: (f32, f32) = (-4.0, 15.0);

/// The VAE.
#[derive(Clone, Debug)]
pub struct Vae {
    encoder: Mlp,
    mean: Mlp,
    log_std: Mlp,
    decoder: Mlp,
    obs: usize,
    act: usize,
    latent: usize,
    act_lim: f32,
    /// Means of the last encode.
    pub z_mean: Vec<f32>,
    /// Clamped log-stds of the last encode.
    pub z_log_std: Vec<f32>,
    inside: Vec<bool>,
    h: Vec<f32>,
    input: Vec<f32>,
    z: Vec<f32>,
    recon: Vec<f32>,
}

impl Vae {
    /// Encoder and decoder of `hidden` units (names `e1`, `e2`, `mean`, `log_std`, `d1`, `d2`,
    /// `d3`), latent width `latent`.
    pub fn new(obs: usize, act: usize, hidden: usize, latent: usize, act_lim: f32, seed: u64) -> Self {
        let mut encoder = relu_mlp(obs + act, &[hidden, hidden], None, false, seed);
        rename(&mut encoder, &[("0", "e1"), ("2", "e2")], "");
        let mut decoder = relu_mlp(obs + latent, &[hidden, hidden], Some(act), true, seed.wrapping_add(3));
        rename(&mut decoder, &[("0", "d1"), ("2", "d2"), ("4", "d3")], "");
        Vae {
            encoder,
            mean: linear(hidden, latent, "mean", seed.wrapping_add(1)),
            log_std: linear(hidden, latent, "log_std", seed.wrapping_add(2)),
            decoder,
            obs,
            act,
            latent,
            act_lim,
            z_mean: Vec::new(),
            z_log_std: Vec::new(),
            inside: Vec::new(),
            h: Vec::new(),
            input: Vec::new(),
            z: Vec::new(),
            recon: Vec::new(),
        }
    }

    /// Latent width.
    pub fn latent(&self) -> usize {
        self.latent
    }

    /// The latent mean and clamped log-std of `rows` pairs `(obs, act)`.
    pub fn encode(&mut self, obs: &[f32], act: &[f32], rows: usize) -> Result<()> {
        concat(&mut self.input, obs, self.obs, act, self.act, rows);
        self.h.clear();
        self.h.extend_from_slice(self.encoder.forward(&self.input, rows)?);
        self.z_mean.clear();
        self.z_mean.extend_from_slice(self.mean.forward(&self.h, rows)?);
        let raw = self.log_std.forward(&self.h, rows)?;
        let (lo, hi) = LOG_STD_RANGE;
        self.inside.clear();
        self.inside.extend(raw.iter().map(|&v| (lo..=hi).contains(&v)));
        self.z_log_std.clear();
        self.z_log_std.extend(raw.iter().map(|&v| v.clamp(lo, hi)));
        Ok(())
    }

    /// The per-row KL term `-0.5 mean_l (1 + log std^2 - mean^2 - std^2)` of the last encode.
    pub fn kl_rows(&self) -> Vec<f32> {
        self.z_mean
            .chunks_exact(self.latent)
            .zip(self.z_log_std.chunks_exact(self.latent))
            .map(|(m, l)| {
                let s: f32 = m.iter().zip(l).map(|(&m, &l)| 1.0 + 2.0 * l - m * m - (2.0 * l).exp()).sum();
                -0.5 * s / self.latent as f32
            })
            .collect()
    }

    /// One step's loss `mse(decode(s, mean + std eps), a) + beta KL` and every parameter
    /// gradient; `eps` is `rows x latent`. Returns the loss.
    pub fn loss_backward(
        &mut self,
        obs: &[f32],
        act: &[f32],
        rows: usize,
        eps: &[f32],
        beta: f32,
    ) -> Result<f32> {
        let l = self.latent;
        self.encode(obs, act, rows)?;
        self.z.clear();
        self.z.extend(self.z_mean.iter().zip(&self.z_log_std).zip(eps).map(|((m, s), e)| m + s.exp() * e));
        concat(&mut self.input, obs, self.obs, &self.z, l, rows);
        self.recon.clear();
        self.recon.extend(self.decoder.forward(&self.input, rows)?.iter().map(|u| u * self.act_lim));
        let count = (rows * self.act) as f32;
        let mut recon_loss = 0.0f64;
        let mut d_recon = Vec::with_capacity(self.recon.len());
        for (u, a) in self.recon.iter().zip(act) {
            recon_loss += f64::from((u - a) * (u - a));
            d_recon.push(2.0 * (u - a) / count * self.act_lim);
        }
        let kl_count = (rows * l) as f32;
        let kl: f32 = self.kl_rows().iter().sum::<f32>() / rows as f32;
        let loss = recon_loss as f32 / count + beta * kl;
        // Decoder, then z = mean + std eps into the heads, plus the KL's own gradient.
        let d_input = self.decoder.backward(&d_recon)?;
        let mut d_mean = vec![0.0; rows * l];
        let mut d_log_std = vec![0.0; rows * l];
        for r in 0..rows {
            for j in 0..l {
                let i = r * l + j;
                let dz = d_input[r * (self.obs + l) + self.obs + j];
                let (m, s) = (self.z_mean[i], self.z_log_std[i]);
                d_mean[i] = dz + beta * m / kl_count;
                let d = dz * s.exp() * eps[i] + beta * ((2.0 * s).exp() - 1.0) / kl_count;
                d_log_std[i] = if self.inside[i] { d } else { 0.0 };
            }
        }
        let mut dh = self.mean.backward(&d_mean)?.to_vec();
        dh.iter_mut().zip(self.log_std.backward(&d_log_std)?).for_each(|(a, b)| *a += b);
        self.encoder.backward_params(&dh)?;
        Ok(loss)
    }
}

impl Module for Vae {
    fn params(&self) -> Vec<&Param> {
        let mut p = self.encoder.params();
        p.extend(self.mean.params());
        p.extend(self.log_std.params());
        p.extend(self.decoder.params());
        p
    }
    fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut p = self.encoder.params_mut();
        p.extend(self.mean.params_mut());
        p.extend(self.log_std.params_mut());
        p.extend(self.decoder.params_mut());
        p
    }
}
