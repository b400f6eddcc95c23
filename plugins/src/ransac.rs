//! The one RANSAC skeleton (Fischler & Bolles 1981) every model fit of the plugins runs on.
//!
//! - [`run`], the hypothesis loop: draw a minimal sample → hypothesis → score a batch → keep
//!   the best. A model plugs in as a [`Model`]: how to draw one hypothesis, how to score a
//!   batch, which scores count ([`Model::eligible`]) and how many draws a best score still
//!   asks for ([`Model::draws_needed`], the adaptive stopping rule). The [`Budget`] says how
//!   many draws and hypotheses at most, how many per scoring batch and how many of the best to
//!   keep. Ties go to the earlier draw, so a fit is deterministic however a batch's scoring is
//!   split over threads.
//! - [`sequential`], sequential RANSAC ("fit one, remove its inliers, fit the next", as in
//!   Vincent & Laganière 2001, "Detecting planar homographies in an image pair"): each round
//!   fits one model on what is left and says what it takes; a round that finds nothing usable
//!   may set its band aside and go on, a set number of times.
//!
//! On the skeleton: the plane of `RansacPlane` (inlier counts, PCL's adaptive bound), the
//! cylinders of `CylinderFit` (MSAC on a subset, a hypothesis quota, the best few kept for
//! local optimisation), the sector lines of `SliceKeypoints` (MSAC, two lines in sequence) and
//! the planes of `find_planes` (sequential planes with misses, for `PipeOnPlateFit` and
//! `PlatePairFit`). What stays with each fit is what differs per model: the refit after the
//! loop (PCA plane, Gauss–Newton cylinder, least-squares line), and the two pipes of a saddle,
//! whose second search depends on the refined first (its band, radius windows and axis) and
//! fails with its own error — `fit_pipes`' steps, not a generic sequence.
//!
//! Every draw comes from the caller's [`SplitMix64`] in draw order, so a fit consumes the
//! stream exactly as the loop it replaced did.

use seamflow_core::rng::SplitMix64;

/// A model family the loop can fit.
pub trait Model {
    type Hypothesis: Copy;

    /// One hypothesis from a random minimal sample, or `None` when the sample is degenerate or
    /// the hypothesis not acceptable (the draw still counts against [`Budget::draws`]).
    fn draw(&self, rng: &mut SplitMix64) -> Option<Self::Hypothesis>;

    /// The score of each hypothesis of a batch, in order; higher is better.
    fn score(&self, batch: &[Self::Hypothesis]) -> Vec<f64>;

    /// Whether a hypothesis with this score may be kept at all (e.g. "at least 3 inliers").
    fn eligible(&self, _score: f64) -> bool {
        true
    }

    /// Draws the loop still needs in all once the best score is `best` (the adaptive stopping
    /// rule, checked between batches); infinite for a fixed budget.
    fn draws_needed(&self, _best: f64) -> f64 {
        f64::INFINITY
    }
}

/// How long the loop runs and what it keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Most draws, degenerate ones included.
    pub draws: usize,
    /// Most hypotheses (non-degenerate draws); `usize::MAX` for no quota.
    pub hypotheses: usize,
    /// Draws per scoring batch; the adaptive rule is checked between batches.
    pub batch: usize,
    /// How many of the best hypotheses to keep.
    pub keep: usize,
}

impl Budget {
    /// `draws` draws at most, scored `batch` at a time, the best one kept.
    pub fn draws(draws: usize, batch: usize) -> Self {
        Self {
            draws,
            hypotheses: usize::MAX,
            batch,
            keep: 1,
        }
    }
}

/// What the loop found.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome<H> {
    /// The best eligible hypotheses with their scores, best first; equal scores in draw order.
    pub ranked: Vec<(f64, H)>,
    /// Draws made.
    pub draws: usize,
    /// Hypotheses made (non-degenerate draws).
    pub hypotheses: usize,
}

impl<H: Copy> Outcome<H> {
    /// The best hypothesis and its score.
    pub fn best(&self) -> Option<(f64, H)> {
        self.ranked.first().copied()
    }
}

/// The hypothesis loop (see the module doc). Stops when the draws or the hypotheses of
/// `budget` are spent, or after the batch that brings the draws made up to what
/// [`Model::draws_needed`] asks for the best score so far.
pub fn run<M: Model>(model: &M, rng: &mut SplitMix64, budget: &Budget) -> Outcome<M::Hypothesis> {
    let mut ranked: Vec<(f64, M::Hypothesis)> = Vec::with_capacity(budget.keep.min(64) + 1);
    let (mut draws, mut hypotheses) = (0usize, 0usize);
    let mut needed = budget.draws as f64;
    let batch = budget.batch.max(1);
    while (draws as f64) < needed && draws < budget.draws && hypotheses < budget.hypotheses {
        let m = batch.min(budget.draws - draws);
        let mut hyps = Vec::with_capacity(m.min(1024));
        for _ in 0..m {
            if hypotheses >= budget.hypotheses {
                break;
            }
            draws += 1;
            if let Some(h) = model.draw(rng) {
                hyps.push(h);
                hypotheses += 1;
            }
        }
        let scores = model.score(&hyps);
        for (s, h) in scores.into_iter().zip(hyps) {
            if model.eligible(s) {
                rank(&mut ranked, budget.keep, s, h);
            }
        }
        if let Some(&(best, _)) = ranked.first() {
            needed = needed.min(model.draws_needed(best));
        }
    }
    Outcome {
        ranked,
        draws,
        hypotheses,
    }
}

/// Insert `(s, h)` after every kept hypothesis at least as good (ties stay with the earlier
/// draw; total order, so a NaN score cannot scramble the ranking) and keep the best `keep`.
fn rank<H>(ranked: &mut Vec<(f64, H)>, keep: usize, s: f64, h: H) {
    let at = ranked.partition_point(|(r, _)| r.total_cmp(&s).is_ge());
    if at < keep {
        ranked.insert(at, (s, h));
        ranked.truncate(keep);
    }
}

/// One round of a [`sequential`] extraction.
#[derive(Debug, Clone, PartialEq)]
pub enum Round<T, I> {
    /// A model: kept, and the points it takes leave what is left.
    Found { model: T, taken: Vec<I> },
    /// No usable model: its band `set_aside` leaves what is left and the search goes on, while
    /// misses remain; the round that runs out of misses stops the search.
    Miss { set_aside: Vec<I> },
    /// The search ends here.
    Stop,
}

/// Sequential RANSAC over the point indices `left` (ascending): while fewer than `most`
/// models are found and at least `fewest` points are left, `round(left, k)` (k counts the
/// rounds, misses included) fits one model on `left`. At most `misses` rounds may miss; the
/// next miss stops the search with its band still left. Returns the models in the order found
/// and the indices none took (ascending).
pub fn sequential<T, I: Copy + Ord>(
    mut left: Vec<I>,
    most: usize,
    fewest: usize,
    misses: usize,
    mut round: impl FnMut(&[I], usize) -> Round<T, I>,
) -> (Vec<T>, Vec<I>) {
    let mut found = Vec::new();
    let (mut missed, mut k) = (0usize, 0usize);
    while found.len() < most && left.len() >= fewest {
        let gone = match round(&left, k) {
            Round::Found { model, taken } => {
                found.push(model);
                taken
            }
            Round::Miss { set_aside } if missed < misses => {
                missed += 1;
                set_aside
            }
            Round::Miss { .. } | Round::Stop => break,
        };
        k += 1;
        remove(&mut left, gone);
    }
    (found, left)
}

/// Drop the indices of `gone` (any order, repeats allowed) from `left`, keeping its order.
fn remove<I: Copy + Ord>(left: &mut Vec<I>, mut gone: Vec<I>) {
    gone.sort_unstable();
    gone.dedup();
    left.retain(|i| gone.binary_search(i).is_err());
}

#[cfg(test)]
mod tests {
    use seamflow_core::rng::Random;

    use super::*;

    /// Points y = 2x + 1 (x = 0..40) among 20 outliers far off the line.
    fn line_and_outliers() -> Vec<[f64; 2]> {
        let mut rng = SplitMix64(5);
        let mut pts: Vec<[f64; 2]> = (0..40).map(|i| [i as f64, 2.0 * i as f64 + 1.0]).collect();
        for _ in 0..20 {
            let x = rng.range(0.0, 40.0);
            pts.push([x, 2.0 * x + 1.0 + rng.range(5.0, 50.0)]);
        }
        pts
    }

    /// A 2-D line through two drawn points, scored by its inlier count within 0.1; with
    /// `adaptive`, PCL's rule k = log(1 − 0.99) / log(1 − w²) for the best inlier share w.
    struct Lines<'a> {
        pts: &'a [[f64; 2]],
        adaptive: bool,
    }

    impl Lines<'_> {
        /// (a, b, c) with a·x + b·y + c = 0, (a, b) unit.
        fn inliers(&self, l: &(f64, f64, f64)) -> Vec<usize> {
            (0..self.pts.len())
                .filter(|&i| (l.0 * self.pts[i][0] + l.1 * self.pts[i][1] + l.2).abs() <= 0.1)
                .collect()
        }
    }

    impl Model for Lines<'_> {
        type Hypothesis = (f64, f64, f64);
        fn draw(&self, rng: &mut SplitMix64) -> Option<Self::Hypothesis> {
            let (p, q) = (
                self.pts[rng.below(self.pts.len())],
                self.pts[rng.below(self.pts.len())],
            );
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let len = dx.hypot(dy);
            (len > 1e-9).then(|| (-dy / len, dx / len, (dy * p[0] - dx * p[1]) / len))
        }
        fn score(&self, batch: &[Self::Hypothesis]) -> Vec<f64> {
            batch.iter().map(|l| self.inliers(l).len() as f64).collect()
        }
        fn eligible(&self, score: f64) -> bool {
            score >= 2.0
        }
        fn draws_needed(&self, best: f64) -> f64 {
            if !self.adaptive {
                return f64::INFINITY;
            }
            let w = best / self.pts.len() as f64;
            (1.0f64 - 0.99).ln() / (1.0 - w * w).ln()
        }
    }

    #[test]
    fn the_line_with_its_known_inliers_is_recovered() {
        let pts = line_and_outliers();
        let model = Lines {
            pts: &pts,
            adaptive: false,
        };
        let out = run(&model, &mut SplitMix64(1), &Budget::draws(200, 16));
        assert_eq!(out.draws, 200);
        let (score, line) = out.best().unwrap();
        assert_eq!(score, 40.0);
        assert_eq!(model.inliers(&line), (0..40).collect::<Vec<_>>());
        // slope 2: the normal is ±(2, −1)/√5
        assert!((line.0 / line.1 + 2.0).abs() < 1e-9, "{line:?}");
    }

    #[test]
    fn the_adaptive_rule_stops_after_the_batch_that_meets_it() {
        let pts = line_and_outliers();
        let model = Lines {
            pts: &pts,
            adaptive: true,
        };
        let out = run(&model, &mut SplitMix64(1), &Budget::draws(10_000, 4));
        assert_eq!(out.best().unwrap().0, 40.0);
        // the draw that first finds the line, replayed on the same stream
        let mut rng = SplitMix64(1);
        let first = (1usize..)
            .find(|_| {
                model
                    .draw(&mut rng)
                    .is_some_and(|l| model.inliers(&l).len() == 40)
            })
            .unwrap();
        // w = 40/60 asks for log 0.01 / log(1 − 4/9) = 7.8 draws; the rule is checked per
        // batch of 4, so the loop ends with the batch that holds both draw 8 and that draw
        assert!((model.draws_needed(40.0) - 7.83).abs() < 0.01);
        assert_eq!(out.draws, first.max(8).div_ceil(4) * 4);
        // the same model with a fixed budget draws all of it
        let fixed = Lines {
            pts: &pts,
            adaptive: false,
        };
        assert_eq!(
            run(&fixed, &mut SplitMix64(1), &Budget::draws(300, 4)).draws,
            300
        );
    }

    /// A "model" whose hypothesis is a drawn integer and its score that integer mod 10; 0 is a
    /// degenerate draw.
    struct Ints(usize);

    impl Model for Ints {
        type Hypothesis = usize;
        fn draw(&self, rng: &mut SplitMix64) -> Option<usize> {
            Some(rng.below(self.0)).filter(|&k| k != 0)
        }
        fn score(&self, batch: &[usize]) -> Vec<f64> {
            batch.iter().map(|&k| (k % 10) as f64).collect()
        }
        fn eligible(&self, score: f64) -> bool {
            score > 0.0
        }
    }

    #[test]
    fn the_best_few_are_kept_in_order_ties_to_the_earlier_draw() {
        let model = Ints(1000);
        let budget = Budget {
            keep: 5,
            ..Budget::draws(300, 7)
        };
        let out = run(&model, &mut SplitMix64(1), &budget);
        assert_eq!(out.draws, 300);
        // the same by brute force over the same draws: a stable sort keeps draw order
        let mut rng = SplitMix64(1);
        let mut all: Vec<(f64, usize)> = (0..300)
            .filter_map(|_| model.draw(&mut rng))
            .map(|k| ((k % 10) as f64, k))
            .filter(|&(s, _)| s > 0.0)
            .collect();
        assert_eq!(out.hypotheses, 300 - degenerate(1, 300));
        all.sort_by(|a, b| b.0.total_cmp(&a.0));
        all.truncate(5);
        assert_eq!(out.ranked, all);
        assert!(out.ranked.iter().all(|&(s, _)| s == 9.0));
    }

    /// Degenerate draws (0) of `Ints(1000)` in the first `n` draws of seed `seed`.
    fn degenerate(seed: u64, n: usize) -> usize {
        let mut rng = SplitMix64(seed);
        (0..n).filter(|_| rng.below(1000) == 0).count()
    }

    #[test]
    fn the_hypothesis_quota_and_the_draw_cap_both_stop_the_loop() {
        // Ints(2) draws 0 (degenerate) or 1, about half each
        let quota = Budget {
            hypotheses: 20,
            ..Budget::draws(10_000, usize::MAX)
        };
        let out = run(&Ints(2), &mut SplitMix64(3), &quota);
        assert_eq!(out.hypotheses, 20);
        assert!(out.draws > 20 && out.draws < 100, "{}", out.draws);
        // the loop stopped right at the 20th hypothesis: the next draw is the stream's next
        let mut rng = SplitMix64(3);
        let mut made = 0;
        let mut draws = 0;
        while made < 20 {
            draws += 1;
            made += usize::from(Ints(2).draw(&mut rng).is_some());
        }
        assert_eq!(out.draws, draws);
        // a draw cap below the quota: every draw made, no more
        let capped = run(&Ints(2), &mut SplitMix64(3), &Budget { draws: 30, ..quota });
        assert_eq!(capped.draws, 30);
        assert!(capped.hypotheses < 20);
        // nothing eligible: nothing kept, the whole budget spent
        let none = run(&Ints(1), &mut SplitMix64(3), &Budget::draws(50, 8));
        assert!(none.ranked.is_empty() && none.best().is_none());
        assert_eq!((none.draws, none.hypotheses), (50, 0));
    }

    #[test]
    fn sequential_extraction_takes_models_sets_misses_aside_and_stops() {
        // points 0..30 in three "lines" of 10 (i / 10); round k fits the line of the smallest
        // index left and takes it; a line whose points are all odd-numbered is a miss
        let fit = |left: &[u32], _k: usize| -> Round<u32, u32> {
            let line = left[0] / 10;
            let band: Vec<u32> = left.iter().copied().filter(|i| i / 10 == line).collect();
            Round::Found {
                model: line,
                taken: band,
            }
        };
        let (lines, left) = sequential((0..30).collect(), 5, 1, 0, fit);
        assert_eq!(lines, [0, 1, 2]);
        assert!(left.is_empty());
        // most and fewest stop it
        let (lines, left) = sequential((0..30).collect(), 2, 1, 0, fit);
        assert_eq!((lines, left), (vec![0, 1], (20..30).collect::<Vec<_>>()));
        let (lines, _) = sequential((0..30).collect(), 9, 11, 0, fit);
        assert_eq!(lines, [0, 1]); // 10 left < 11
        // line 1 misses: with one miss allowed it is set aside, with none the search stops
        // before it, its points still left
        let with_miss = |left: &[u32], k: usize| match fit(left, k) {
            Round::Found { model: 1, taken } => Round::Miss { set_aside: taken },
            r => r,
        };
        let (lines, left) = sequential((0..30).collect(), 9, 1, 1, with_miss);
        assert_eq!((lines, left), (vec![0, 2], vec![]));
        let (lines, left) = sequential((0..30).collect(), 9, 1, 0, with_miss);
        assert_eq!((lines, left), (vec![0], (10..30).collect::<Vec<_>>()));
        // rounds are numbered with misses counted; Stop ends it with nothing taken
        let mut seen = Vec::new();
        let (lines, left) = sequential((0..30).collect(), 9, 1, 1, |l: &[u32], k| {
            seen.push(k);
            if k == 2 { Round::Stop } else { with_miss(l, k) }
        });
        assert_eq!(
            (seen, lines, left),
            (vec![0, 1, 2], vec![0], (20..30).collect())
        );
    }
}
