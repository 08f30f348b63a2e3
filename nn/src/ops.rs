//! Row-wise concatenation and splitting, for concatenated inputs such as `[s, a]` and `[s, z]`.

/// Writes the rows of every part side by side: `out[r] = [parts[0][r], parts[1][r], ...]`.
/// Each part is `(data, width)` with `batch` rows.
pub fn concat_rows(out: &mut Vec<f32>, parts: &[(&[f32], usize)], batch: usize) {
    let width: usize = parts.iter().map(|(_, w)| w).sum();
    out.resize(batch * width, 0.0);
    for r in 0..batch {
        let mut offset = r * width;
        for (data, w) in parts {
            out[offset..offset + w].copy_from_slice(&data[r * w..(r + 1) * w]);
            offset += w;
        }
    }
}

/// The inverse of [`concat_rows`] for one part: copies columns `start..start + width` of each
/// `total`-wide row of `x` into `out` (e.g. the action part of a `[s, a]` input gradient).
pub fn column_block(out: &mut Vec<f32>, x: &[f32], total: usize, start: usize, width: usize) {
    let batch = x.len() / total;
    out.resize(batch * width, 0.0);
    for r in 0..batch {
        out[r * width..(r + 1) * width].copy_from_slice(&x[r * total + start..r * total + start + width]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concat_then_split_round_trips() {
        let s = [1.0, 2.0, 3.0, 4.0]; // 2 rows x 2
        let a = [9.0, 8.0]; // 2 rows x 1
        let mut x = Vec::new();
        concat_rows(&mut x, &[(&s, 2), (&a, 1)], 2);
        assert_eq!(x, vec![1.0, 2.0, 9.0, 3.0, 4.0, 8.0]);
        let mut back = Vec::new();
        column_block(&mut back, &x, 3, 2, 1);
        assert_eq!(back, a.to_vec());
        column_block(&mut back, &x, 3, 0, 2);
        assert_eq!(back, s.to_vec());
    }
}
