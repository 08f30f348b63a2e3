//! Mutated copies of a valid file, for the readers' fuzz tests: each crate's tests feed
//! `mutate(valid, seed)` for many seeds to its reader and require an error or a value, never a
//! panic or a hang.

/// A copy of `bytes` changed by a few seeded edits: byte flips, overwritten runs, inserted or
/// removed bytes, a truncation, or a repeated block (the sizes and offsets a header holds are
/// the usual victims).
pub fn mutate(bytes: &[u8], seed: u64) -> Vec<u8> {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut out = bytes.to_vec();
    let edits = 1 + next() % 4;
    for _ in 0..edits {
        let len = out.len().max(1) as u64;
        let at = (next() % len) as usize;
        match next() % 6 {
            0 => {
                if let Some(b) = out.get_mut(at) {
                    *b ^= 1 << (next() % 8);
                }
            }
            1 => {
                for i in at..(at + 1 + (next() % 16) as usize).min(out.len()) {
                    out[i] = next() as u8;
                }
            }
            2 => out.insert(at.min(out.len()), next() as u8),
            3 => {
                if at < out.len() {
                    out.remove(at);
                }
            }
            4 => out.truncate(at),
            _ => {
                let end = (at + 1 + (next() % 64) as usize).min(out.len());
                let block = out[at.min(end)..end].to_vec();
                let to = (next() % len) as usize;
                let to = to.min(out.len());
                out.splice(to..to, block);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn mutations_are_seeded_and_change_the_bytes() {
        let valid: Vec<u8> = (0..=255).collect();
        assert_eq!(super::mutate(&valid, 3), super::mutate(&valid, 3));
        let changed = (0..100).filter(|&s| super::mutate(&valid, s) != valid).count();
        assert!(changed > 90, "{changed} of 100 changed");
    }
}
