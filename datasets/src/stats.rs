//! Per-dimension statistics of a row-major array.

/// Per-dimension statistics of an array (for normalisation).
#[derive(Clone, Debug, PartialEq)]
pub struct Stats {
    /// Mean per dimension.
    pub mean: Vec<f32>,
    /// Population standard deviation per dimension.
    pub std: Vec<f32>,
    /// Minimum per dimension.
    pub min: Vec<f32>,
    /// Maximum per dimension.
    pub max: Vec<f32>,
}

impl Stats {
    /// Statistics of the rows of a row-major `rows x dim` array (accumulated in f64).
    pub fn of_rows(data: &[f32], dim: usize) -> Stats {
        let rows = data.len().checked_div(dim).unwrap_or(0);
        let mut sum = vec![0.0f64; dim];
        let mut sq = vec![0.0f64; dim];
        let mut min = vec![f32::INFINITY; dim];
        let mut max = vec![f32::NEG_INFINITY; dim];
        for row in data.chunks_exact(dim.max(1)).take(rows) {
            for j in 0..dim {
                let v = row[j];
                sum[j] += f64::from(v);
                sq[j] += f64::from(v) * f64::from(v);
                min[j] = min[j].min(v);
                max[j] = max[j].max(v);
            }
        }
        let n = rows.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sq.iter().zip(&mean).map(|(s, m)| ((s / n - m * m).max(0.0)).sqrt() as f32).collect();
        Stats { mean: mean.iter().map(|&m| m as f32).collect(), std, min, max }
    }
}
