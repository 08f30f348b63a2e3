//! The figures of a DSRL-style dataset beside it: its episodes in the cost-reward plane
//! (`STEM-episodes.png`, those the filters dropped in grey) and the behaviour agent's training
//! curve (`STEM-training.png`).

use std::path::{Path, PathBuf};

use datasets::filter::EpisodePoint;
use onpolicy::EpochRecord;

/// Draws both figures for the dataset at `out`; returns the files written.
pub(super) fn write(
    out: &Path,
    env: &str,
    points: &[EpisodePoint],
    kept: &[usize],
    curve: &[EpochRecord],
) -> anyhow::Result<Vec<PathBuf>> {
    let stem = out.with_extension("");
    let mut is_kept = vec![false; points.len()];
    kept.iter().for_each(|&i| is_kept[i] = true);
    let pair = |p: &EpisodePoint| (p.cost, p.reward);
    let kept_pts: Vec<(f64, f64)> = kept.iter().map(|&i| pair(&points[i])).collect();
    let dropped: Vec<(f64, f64)> =
        points.iter().zip(&is_kept).filter(|(_, k)| !**k).map(|(p, _)| pair(p)).collect();
    let plane = PathBuf::from(format!("{}-episodes.png", stem.display()));
    crate::figures::dataset::episode_plane(
        &plane,
        &format!("{env}: DSRL-style dataset, episodes"),
        &dropped,
        &kept_pts,
    )?;
    let mut written = vec![plane];
    if !curve.is_empty() {
        let png = PathBuf::from(format!("{}-training.png", stem.display()));
        crate::figures::dataset::training_curve(&png, &format!("{env}: behaviour agent's training"), curve)?;
        written.push(png);
    }
    Ok(written)
}
