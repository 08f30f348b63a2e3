//! Stable content hashes: FNV-1a over bytes, 64 bits, finalised with splitmix64's mixer. The
//! same input gives the same hash on every build and platform, which `std`'s hashers do not
//! promise: grid job names and the data hash recorded beside every result use it.

use std::io::Read;
use std::path::Path;

use crate::Error;

/// The running state of a hash.
#[derive(Clone, Copy, Debug)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    /// Adds `bytes`.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// The hash of everything written, mixed so that inputs that differ in one late byte get
    /// unlike hashes.
    pub fn finish(self) -> u64 {
        let mut h = self.0;
        h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h ^ (h >> 31)
    }
}

/// The hash of a list of strings, each followed by a 0 byte (so `["ab", "c"]` and `["a", "bc"]`
/// differ).
pub fn of_parts(parts: &[String]) -> u64 {
    let mut h = Fnv::default();
    for p in parts {
        h.write(p.as_bytes());
        h.write(&[0]);
    }
    h.finish()
}

/// The hash of a file's bytes, as 16 hex digits.
///
/// ```
/// let path = std::env::temp_dir().join(format!("jobkit-hash-{}", std::process::id()));
/// std::fs::write(&path, b"transitions")?;
/// assert_eq!(jobkit::hash::of_file(&path)?, jobkit::hash::of_file(&path)?);
/// assert_eq!(jobkit::hash::of_file(&path)?.len(), 16);
/// # std::fs::remove_file(&path)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn of_file(path: &Path) -> Result<String, Error> {
    let err = |e| Error::new(path, e);
    let mut file = std::fs::File::open(path).map_err(err)?;
    let mut h = Fnv::default();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf).map_err(err)?;
        if n == 0 {
            break;
        }
        h.write(&buf[..n]);
    }
    Ok(format!("{:016x}", h.finish()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_separated_and_late_bytes_matter() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert_ne!(of_parts(&s(&["ab", "c"])), of_parts(&s(&["a", "bc"])));
        assert_ne!(of_parts(&s(&["abcdef0"])), of_parts(&s(&["abcdef1"])));
        assert_eq!(of_parts(&s(&["x"])), of_parts(&s(&["x"])));
    }

    #[test]
    fn fnv1a_of_known_input_before_mixing() {
        // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c (the reference test vectors).
        let mut h = Fnv::default();
        h.write(b"a");
        assert_eq!(h.0, 0xaf63_dc4c_8601_ec8c);
    }
}
