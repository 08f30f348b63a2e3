//! The bridge's wire format: requests (`M` make with a JSON body, `R` reset, `S` step, `C`
//! close) and the binary replies (little-endian f64 observations, reward, cost, flags, extra
//! costs). Decoders return what was wrong as a message; the caller kills the child with it.

use crate::space::BoxSpace;

/// Protocol version passed to the child (it refuses another).
pub(crate) const PROTOCOL: &str = "1";
/// The first word of every reply.
pub(crate) const MAGIC: u32 = 0xFB5A_FE01;
/// Bounds at or beyond this magnitude are infinite (JSON has no infinity).
const INFINITE: f64 = 1e307;

/// The reply to `make`: the spaces and the time limit.
#[derive(serde::Deserialize)]
pub(crate) struct MadeSpec {
    pub obs_dim: usize,
    pub act_dim: usize,
    obs_low: Vec<f64>,
    obs_high: Vec<f64>,
    act_low: Vec<f64>,
    act_high: Vec<f64>,
    pub max_episode_steps: usize,
}

impl MadeSpec {
    fn space(low: &[f64], high: &[f64]) -> BoxSpace {
        let inf = |v: f64, sign: f64| if v.abs() >= INFINITE { sign * f64::INFINITY } else { v };
        BoxSpace {
            low: low.iter().map(|&v| inf(v, -1.0)).collect(),
            high: high.iter().map(|&v| inf(v, 1.0)).collect(),
        }
    }
    pub fn obs_space(&self) -> BoxSpace {
        Self::space(&self.obs_low, &self.obs_high)
    }
    pub fn act_space(&self) -> BoxSpace {
        Self::space(&self.act_low, &self.act_high)
    }
}

/// The body of a reset request.
pub(crate) fn reset_request(seed: Option<u64>) -> Vec<u8> {
    let mut body = vec![b'R', u8::from(seed.is_some())];
    body.extend(seed.unwrap_or(0).to_le_bytes());
    body
}

/// The body of a step request, written into `buf`.
pub(crate) fn step_request(action: &[f64], buf: &mut Vec<u8>) {
    buf.clear();
    buf.push(b'S');
    for v in action {
        buf.extend(v.to_le_bytes());
    }
}

/// The observation at the start of a reply (`u32 n`, then `n` f64), checked to have `want`
/// values; returns it and the rest of the reply.
pub(crate) fn observation<'a>(
    bytes: &'a [u8],
    want: usize,
    what: &str,
) -> Result<(Vec<f64>, &'a [u8]), String> {
    let n = bytes.get(..4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    match n {
        Some(n) if n == want && bytes.len() >= 4 + 8 * n => {
            Ok((f64s(&bytes[4..4 + 8 * n]), &bytes[4 + 8 * n..]))
        }
        Some(n) if n != want => {
            Err(format!("the observation of {what} has {n} values, the observation space {want}"))
        }
        _ => Err(format!("the reply to {what} is cut short ({} bytes)", bytes.len())),
    }
}

/// What a step reply holds after the observation.
pub(crate) struct StepTail {
    pub reward: f64,
    pub cost: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// `info["cost_*"]`, sorted by key.
    pub extra: Vec<f64>,
}

/// Decodes the part of a step reply after the observation.
pub(crate) fn step_tail(tail: &[u8]) -> Result<StepTail, String> {
    if tail.len() < 22 {
        return Err(format!(
            "the reply to step has {} bytes after the observation, expected at least 22 (reward, cost, flags)",
            tail.len()
        ));
    }
    let f = |i: usize| f64::from_le_bytes(tail[i..i + 8].try_into().unwrap_or([0; 8]));
    let n_extra = u32::from_le_bytes(tail[18..22].try_into().unwrap_or([0; 4])) as usize;
    if tail.len() != 22 + 8 * n_extra {
        return Err(format!(
            "the reply to step has {} bytes after the observation, expected {} for {n_extra} extra costs",
            tail.len(),
            22 + 8 * n_extra
        ));
    }
    Ok(StepTail {
        reward: f(0),
        cost: f(8),
        terminated: tail[16] != 0,
        truncated: tail[17] != 0,
        extra: f64s(&tail[22..]),
    })
}

fn f64s(bytes: &[u8]) -> Vec<f64> {
    bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()
}
