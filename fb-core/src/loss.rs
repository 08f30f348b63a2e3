//! The FB loss terms and their gradients as plain functions on row-major buffers
//! (Touati & Ollivier 2021; the off-diagonal/diagonal split of controllable_agent's `fb_ddpg.py`;
//! VC-FB's penalty of zero-shot-rl's `agents/cfb/agent.py`), golden-tested against PyTorch.

/// `a . b`.
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// One head's successor-measure TD loss on `M = F B^T` (`n x n`) against the target measure
/// `target` (`n x n`, no gradient) with per-row discounts `gamma_i = gamma (1 - terminal_i)`:
///
/// `0.5 mean_{i != j} (M_ij - gamma_i target_ij)^2 - mean_i M_ii`.
///
/// Adds `dL/dM` into `dm` and returns `(off-diagonal term, diagonal term)`. Needs `n >= 2`.
pub fn measure_loss(m: &[f32], target: &[f32], discount: &[f32], n: usize, dm: &mut [f32]) -> (f32, f32) {
    let count = (n * (n - 1)) as f32;
    let mut off = 0.0f64;
    let mut diag = 0.0f64;
    for (i, &g) in discount.iter().enumerate().take(n) {
        let row = i * n..(i + 1) * n;
        for ((j, (&mij, &tij)), d) in
            m[row.clone()].iter().zip(&target[row.clone()]).enumerate().zip(&mut dm[row])
        {
            if i == j {
                diag += f64::from(mij);
                *d -= 1.0 / n as f32;
            } else {
                let diff = mij - g * tij;
                off += f64::from(diff * diff);
                *d += diff / count;
            }
        }
    }
    ((0.5 * off / f64::from(count)) as f32, (-diag / n as f64) as f32)
}

/// The orthonormality penalty on `C = B B^T` (`n x n`), controllable_agent's form:
/// `coef (mean_{i != j} C_ij^2 - 2 mean_i C_ii)`. Adds `dL/dC` into `dc`; returns the value.
pub fn ortho_loss(c: &[f32], n: usize, coef: f32, dc: &mut [f32]) -> f32 {
    let count = (n * (n - 1)) as f32;
    let mut off = 0.0f64;
    let mut diag = 0.0f64;
    for i in 0..n {
        for j in 0..n {
            let v = c[i * n + j];
            if i == j {
                diag += f64::from(v);
                dc[i * n + j] -= coef * 2.0 / n as f32;
            } else {
                off += f64::from(v * v);
                dc[i * n + j] += coef * 2.0 * v / count;
            }
        }
    }
    coef * ((off / f64::from(count)) as f32 - 2.0 * (diag / n as f64) as f32)
}

/// The VC-FB penalty of one head: `mean_i [logsumexp(Q_cand[:, i], Q_data[i] x copies) -
/// Q_data[i]]`, with `q_cand` candidate-major (`k x n`). Adds `weight * dP/dQ` into `d_cand`
/// and `d_data`; returns `weight * P`.
pub fn vc_penalty(
    q_cand: &[f32],
    q_data: &[f32],
    n: usize,
    data_copies: usize,
    weight: f32,
    d_cand: &mut [f32],
    d_data: &mut [f32],
) -> f32 {
    let k = q_cand.len() / n;
    let mut total = 0.0f64;
    for i in 0..n {
        let qd = q_data[i];
        let max = (0..k).map(|c| q_cand[c * n + i]).fold(qd, f32::max);
        let mut sum = data_copies as f32 * (qd - max).exp();
        for c in 0..k {
            sum += (q_cand[c * n + i] - max).exp();
        }
        total += f64::from(max + sum.ln() - qd);
        let scale = weight / n as f32;
        for c in 0..k {
            d_cand[c * n + i] += scale * (q_cand[c * n + i] - max).exp() / sum;
        }
        d_data[i] += scale * (data_copies as f32 * (qd - max).exp() / sum - 1.0);
    }
    weight * (total / n as f64) as f32
}

/// Projects each row of `raw` (`rows x d`) onto the sphere of radius `sqrt(d)`:
/// `out = sqrt(d) raw / |raw|`. Returns nothing; `norms` receives each row's `|raw|`.
pub fn sphere_project(raw: &[f32], d: usize, out: &mut Vec<f32>, norms: &mut Vec<f32>) {
    let rows = raw.len() / d;
    out.resize(raw.len(), 0.0);
    norms.resize(rows, 0.0);
    let radius = (d as f32).sqrt();
    for ((r, o), nrm) in raw.chunks_exact(d).zip(out.chunks_exact_mut(d)).zip(norms.iter_mut()) {
        let norm = r.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
        *nrm = norm;
        for (oi, ri) in o.iter_mut().zip(r) {
            *oi = radius * ri / norm;
        }
    }
}

/// Backward of [`sphere_project`]: given `dL/d out`, writes `dL/d raw =
/// sqrt(d) / |raw| (g - u (u . g))` with `u = out / sqrt(d)`.
pub fn sphere_project_backward(out: &[f32], norms: &[f32], d: usize, g: &[f32], d_raw: &mut Vec<f32>) {
    d_raw.resize(out.len(), 0.0);
    let radius = (d as f32).sqrt();
    for (((o, gr), dr), &norm) in
        out.chunks_exact(d).zip(g.chunks_exact(d)).zip(d_raw.chunks_exact_mut(d)).zip(norms)
    {
        let ug: f32 = o.iter().zip(gr).map(|(a, b)| a * b).sum::<f32>() / radius;
        for ((x, oi), gi) in dr.iter_mut().zip(o).zip(gr) {
            *x = radius / norm * (gi - oi / radius * ug);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_projection_gradient_matches_finite_differences() {
        let raw = vec![0.3f32, -1.2, 0.7, 2.0, 0.1, -0.4];
        let g = vec![0.5f32, -0.2, 0.9, -1.0, 0.3, 0.25];
        let (mut out, mut norms, mut d_raw) = (Vec::new(), Vec::new(), Vec::new());
        sphere_project(&raw, 3, &mut out, &mut norms);
        sphere_project_backward(&out, &norms, 3, &g, &mut d_raw);
        let loss = |r: &[f32]| {
            let (mut o, mut n) = (Vec::new(), Vec::new());
            sphere_project(r, 3, &mut o, &mut n);
            o.iter().zip(&g).map(|(a, b)| f64::from(a * b)).sum::<f64>()
        };
        for i in 0..raw.len() {
            let (mut p, mut m) = (raw.clone(), raw.clone());
            p[i] += 1e-3;
            m[i] -= 1e-3;
            let fd = (loss(&p) - loss(&m)) / 2e-3;
            assert!((fd - f64::from(d_raw[i])).abs() < 1e-3, "{i}: {fd} vs {}", d_raw[i]);
        }
        assert!((out[..3].iter().map(|v| v * v).sum::<f32>() - 3.0).abs() < 1e-5);
    }
}
