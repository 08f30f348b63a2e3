//! Checks every size, count and numeric setting where it enters: a value outside its allowed
//! range, or an allocation the machine cannot hold, is refused with the range or the size in
//! the message, before any work starts.

use std::fmt::Display;
use std::ops::RangeInclusive;

/// `value` within `range`, or a message naming `what`, the value and the range.
pub fn in_range<T: PartialOrd + Display + Copy>(
    what: &str,
    value: T,
    range: RangeInclusive<T>,
) -> Result<T, String> {
    if range.contains(&value) {
        Ok(value)
    } else {
        Err(format!("{what} must be in {}..={}, got {value}", range.start(), range.end()))
    }
}

/// A finite `value` within `range`.
pub fn finite_in(what: &str, value: f64, range: RangeInclusive<f64>) -> Result<f64, String> {
    if value.is_finite() && range.contains(&value) {
        Ok(value)
    } else {
        Err(format!("{what} must be a finite number in [{}, {}], got {value}", range.start(), range.end()))
    }
}

/// The memory the system says is available, in bytes (`MemAvailable` of /proc/meminfo), where
/// it says.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// Refuses an allocation of `bytes` for `what` that is larger than 90 % of the available
/// memory (or than the address space), naming the size asked for.
pub fn check_memory(what: &str, bytes: u128) -> Result<(), String> {
    let gib = |b: u128| b as f64 / (1u128 << 30) as f64;
    if bytes > isize::MAX as u128 {
        return Err(format!("{what} needs {:.1} GiB, more than this machine can address", gib(bytes)));
    }
    if let Some(avail) = available_memory() {
        if bytes > u128::from(avail) * 9 / 10 {
            return Err(format!(
                "{what} needs {:.1} GiB, but {:.1} GiB of memory are available",
                gib(bytes),
                gib(u128::from(avail))
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_and_sizes_are_named() {
        assert_eq!(in_range("--threads", 2usize, 1..=8), Ok(2));
        let e = in_range("--threads", 0usize, 1..=8).unwrap_err();
        assert!(e.contains("--threads") && e.contains("1..=8") && e.contains('0'), "{e}");
        assert!(finite_in("tau", f64::NAN, 0.0..=10.0).is_err());
        assert!(finite_in("tau", 0.5, 0.0..=10.0).is_ok());
        let e = check_memory("collecting 1e12 transitions", 28_000_000_000_000).unwrap_err();
        assert!(e.contains("GiB"), "{e}");
        assert!(check_memory("a small buffer", 1024).is_ok());
    }
}
