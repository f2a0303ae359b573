//! Aggregates over training seeds, as `rliable` (Agarwal et al., "Deep RL at the edge of
//! the statistical precipice", 2021) defines them: the interquartile mean, stratified
//! bootstrap confidence intervals and the probability of improvement.
//!
//! Scores are a matrix `runs x tasks`: one row per training seed, one column per task
//! (here a load pair), each a rate in [0, 1]. Contract: every row has the same length;
//! a matrix with no runs or no tasks has no aggregate (`None`); non-finite scores are the
//! caller's to keep out.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The interquartile mean of all scores: the mean of the middle half after dropping
/// `floor(n / 4)` from each end of the sorted scores (`scipy.stats.trim_mean(x, 0.25)`,
/// which `rliable` uses).
pub fn iqm(scores: &[Vec<f64>]) -> Option<f64> {
    let mut all: Vec<f64> = scores.iter().flatten().copied().collect();
    if all.is_empty() {
        return None;
    }
    all.sort_by(f64::total_cmp);
    let cut = all.len() / 4;
    let middle = all.get(cut..all.len() - cut)?;
    Some(middle.iter().sum::<f64>() / middle.len() as f64)
}

/// The mean of all scores.
pub fn mean(scores: &[Vec<f64>]) -> Option<f64> {
    let n: usize = scores.iter().map(Vec::len).sum();
    (n > 0).then(|| scores.iter().flatten().sum::<f64>() / n as f64)
}

/// A percentile interval of `aggregate` over `reps` stratified bootstrap resamples: each
/// task's column is resampled over the runs with replacement, independently of the other
/// tasks (`rliable`'s `StratifiedBootstrap`). `level` is the coverage, e.g. 0.95.
pub fn stratified_bootstrap_ci(
    scores: &[Vec<f64>],
    aggregate: fn(&[Vec<f64>]) -> Option<f64>,
    reps: usize,
    level: f64,
    seed: u64,
) -> Option<(f64, f64)> {
    let runs = scores.len();
    let tasks = scores.first()?.len();
    if runs == 0 || tasks == 0 || reps == 0 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut resample = vec![vec![0.0; tasks]; runs];
    let mut values = Vec::with_capacity(reps);
    for _ in 0..reps {
        resample_within_tasks(scores, &mut resample, &mut rng);
        values.extend(aggregate(&resample));
    }
    percentile_interval(values, level)
}

/// A percentile interval of [`probability_of_improvement`] over `reps` resamples, X's
/// and Y's runs each resampled within every task, independently of each other
/// (`rliable`'s `StratifiedIndependentBootstrap`, which its probability-of-improvement
/// plots use). `x` and `y` need the same tasks.
pub fn probability_of_improvement_ci(
    x: &[Vec<f64>],
    y: &[Vec<f64>],
    reps: usize,
    level: f64,
    seed: u64,
) -> Option<(f64, f64)> {
    let tasks = x.first()?.len();
    if tasks == 0 || reps == 0 || y.first()?.len() != tasks {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut rx, mut ry) = (
        vec![vec![0.0; tasks]; x.len()],
        vec![vec![0.0; tasks]; y.len()],
    );
    let mut values = Vec::with_capacity(reps);
    for _ in 0..reps {
        resample_within_tasks(x, &mut rx, &mut rng);
        resample_within_tasks(y, &mut ry, &mut rng);
        values.extend(probability_of_improvement(&rx, &ry));
    }
    percentile_interval(values, level)
}

/// Fills `into` (the shape of `scores`) with a stratified resample: each task's column
/// drawn from the runs with replacement, independently of the other tasks.
fn resample_within_tasks(scores: &[Vec<f64>], into: &mut [Vec<f64>], rng: &mut ChaCha8Rng) {
    let (runs, tasks) = (scores.len(), into.first().map_or(0, Vec::len));
    for task in 0..tasks {
        for row in into.iter_mut() {
            let pick = rng.gen_range(0..runs);
            row[task] = scores[pick][task];
        }
    }
}

/// The central `level` interval of bootstrap values.
fn percentile_interval(mut values: Vec<f64>, level: f64) -> Option<(f64, f64)> {
    values.sort_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    Some((percentile(&values, tail)?, percentile(&values, 1.0 - tail)?))
}

/// Linear-interpolation percentile of sorted values (numpy's default), `q` in [0, 1].
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let at = q.clamp(0.0, 1.0) * last as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    let (a, b) = (*sorted.get(lo)?, *sorted.get(hi)?);
    Some(a + (b - a) * (at - lo as f64))
}

/// The probability that a run of X scores higher than a run of Y on a task drawn at
/// random: per task, the share of (x, y) run pairs with x > y, ties counting half,
/// averaged over the tasks (`rliable`'s probability of improvement). `x` and `y` may
/// have different numbers of runs but the same tasks.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> Option<f64> {
    let tasks = x.first()?.len();
    if tasks == 0 || y.first()?.len() != tasks {
        return None;
    }
    let mut total = 0.0;
    for task in 0..tasks {
        let mut wins = 0.0;
        for xs in x {
            for ys in y {
                let (a, b) = (xs.get(task)?, ys.get(task)?);
                wins += match a.total_cmp(b) {
                    std::cmp::Ordering::Greater => 1.0,
                    std::cmp::Ordering::Equal => 0.5,
                    std::cmp::Ordering::Less => 0.0,
                };
            }
        }
        total += wins / (x.len() * y.len()) as f64;
    }
    Some(total / tasks as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_drops_a_quarter_from_each_end() {
        // 8 scores: drop 2 lowest (0, 1) and 2 highest (10, 100); mean of 2, 3, 4, 5.
        let s = vec![vec![0.0, 100.0, 3.0, 4.0], vec![1.0, 2.0, 5.0, 10.0]];
        assert_eq!(iqm(&s), Some(3.5));
        // 3 scores: floor(3/4) = 0 dropped, the plain mean (scipy agrees).
        assert_eq!(iqm(&[vec![1.0, 2.0, 6.0]]), Some(3.0));
        // 5 scores: one from each end.
        assert_eq!(iqm(&[vec![9.0, 1.0, 2.0, 3.0, 0.0]]), Some(2.0));
        assert_eq!(iqm(&[]), None);
        assert_eq!(iqm(&[vec![]]), None);
    }

    #[test]
    fn percentiles_interpolate_as_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        // numpy.percentile([1, 2, 3, 4], [2.5, 50, 97.5]) = 1.075, 2.5, 3.925
        assert!((percentile(&v, 0.025).unwrap() - 1.075).abs() < 1e-12);
        assert!((percentile(&v, 0.5).unwrap() - 2.5).abs() < 1e-12);
        assert!((percentile(&v, 0.975).unwrap() - 3.925).abs() < 1e-12);
    }

    #[test]
    fn the_bootstrap_interval_covers_the_estimate_and_shrinks_with_agreement() {
        let spread = vec![
            vec![0.2, 0.9, 0.5],
            vec![0.6, 0.7, 0.4],
            vec![0.9, 0.8, 0.6],
        ];
        let (lo, hi) = stratified_bootstrap_ci(&spread, mean, 2_000, 0.95, 1).unwrap();
        let m = mean(&spread).unwrap();
        assert!(lo < m && m < hi, "{lo} {m} {hi}");
        // Resamples only mix runs within a task: the interval stays inside the range
        // of the per-run means' extremes per task combination.
        let lowest = (0.2 + 0.7 + 0.4) / 3.0;
        let highest = (0.9 + 0.9 + 0.6) / 3.0;
        assert!(lo >= lowest - 1e-12 && hi <= highest + 1e-12, "{lo} {hi}");
        // Runs that agree on every task leave no spread.
        let same = vec![vec![0.5, 0.7]; 3];
        assert_eq!(
            stratified_bootstrap_ci(&same, iqm, 100, 0.95, 1),
            Some((0.6, 0.6))
        );
        // The same seed, the same interval.
        assert_eq!(
            stratified_bootstrap_ci(&spread, mean, 500, 0.95, 7),
            stratified_bootstrap_ci(&spread, mean, 500, 0.95, 7)
        );
    }

    #[test]
    fn probability_of_improvement_counts_pairs_and_ties() {
        // Task 0: x = {1, 3} against y = {2}: one win of two = 0.5.
        // Task 1: x = {5, 5} against y = {5}: two ties = 0.5.
        // Task 2: x = {1, 1} against y = {0}: 1.0.
        let x = vec![vec![1.0, 5.0, 1.0], vec![3.0, 5.0, 1.0]];
        let y = vec![vec![2.0, 5.0, 0.0]];
        let p = probability_of_improvement(&x, &y).unwrap();
        assert!((p - 2.0 / 3.0).abs() < 1e-12, "{p}");
        // Symmetric: P(X > Y) + P(Y > X) = 1.
        let q = probability_of_improvement(&y, &x).unwrap();
        assert!((p + q - 1.0).abs() < 1e-12);
        assert_eq!(probability_of_improvement(&x, &[vec![1.0]]), None);
    }

    #[test]
    fn the_improvement_interval_brackets_the_estimate_and_is_certain_only_when_runs_separate() {
        // X above Y on every task in every run: every resample gives 1.
        let high = vec![vec![0.9, 0.8], vec![0.95, 0.85]];
        let low = vec![vec![0.5, 0.4], vec![0.6, 0.3], vec![0.55, 0.35]];
        assert_eq!(
            probability_of_improvement_ci(&high, &low, 500, 0.95, 3),
            Some((1.0, 1.0))
        );
        assert_eq!(
            probability_of_improvement_ci(&low, &high, 500, 0.95, 3),
            Some((0.0, 0.0))
        );
        // Overlapping runs: the interval holds the estimate and is not a point.
        let x = vec![vec![0.9, 0.2], vec![0.4, 0.7], vec![0.6, 0.5]];
        let y = vec![vec![0.5, 0.6], vec![0.8, 0.1], vec![0.3, 0.4]];
        let p = probability_of_improvement(&x, &y).unwrap();
        let (lo, hi) = probability_of_improvement_ci(&x, &y, 2_000, 0.95, 3).unwrap();
        assert!(lo < p && p < hi && lo >= 0.0 && hi <= 1.0, "{lo} {p} {hi}");
        // Different tasks: no interval.
        assert_eq!(
            probability_of_improvement_ci(&x, &[vec![0.5]], 10, 0.95, 3),
            None
        );
    }
}
