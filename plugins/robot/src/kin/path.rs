//! The joint path: one IK solution per pose, chosen for continuity by dynamic programming over
//! the layered graph of the poses' solutions (as ROS-Industrial's Descartes does).
//!
//! Every solution of pose i is joined to every solution of pose i+1. A step whose largest joint
//! move is within `max_step` costs its weighted joint motion `Σ wⱼ |Δqⱼ|`; a larger one is a
//! *reorientation* (the weld stops, the arm re-configures, the weld resumes) and costs one
//! split. Costs compare lexicographically, (splits, motion): the path with the fewest
//! reorientations, then the least motion, is the optimum the DP returns.

use super::model::Joints;

/// Weights and the step limit of the search.
#[derive(Debug, Clone, PartialEq)]
pub struct PathOptions {
    /// Weight of each joint's motion (rad) in the cost.
    pub weights: [f64; 6],
    /// The largest joint move between neighbouring poses before it counts as a
    /// reorientation (rad).
    pub max_step: f64,
}

/// The DP's answer for a run of layers.
#[derive(Debug, Clone, PartialEq)]
pub struct Chosen {
    /// The chosen node per layer.
    pub nodes: Vec<usize>,
    /// Layers `i` whose step from layer `i − 1` is a reorientation.
    pub splits: Vec<usize>,
    /// Weighted joint motion, reorientations included (rad).
    pub motion: f64,
}

/// Largest |Δqⱼ| between two solutions (rad).
pub fn max_step(a: &Joints, b: &Joints) -> (f64, usize) {
    (0..6)
        .map(|j| ((a[j] - b[j]).abs(), j))
        .fold((0.0, 0), |m, x| if x.0 > m.0 { x } else { m })
}

/// The best path through `layers` (each non-empty); `None` when a layer is empty.
pub fn best_path(layers: &[&[Joints]], opts: &PathOptions) -> Option<Chosen> {
    if layers.is_empty() || layers.iter().any(|l| l.is_empty()) {
        return None;
    }
    let w = opts.weights;
    // cost so far per node of the current layer, and back pointers for every layer
    let mut cost: Vec<(u32, f64)> = vec![(0, 0.0); layers[0].len()];
    let mut back: Vec<Vec<u32>> = Vec::with_capacity(layers.len());
    back.push(Vec::new());
    let mut next = Vec::new();
    for i in 1..layers.len() {
        let (prev, cur) = (layers[i - 1], layers[i]);
        let mut ptr = Vec::with_capacity(cur.len());
        next.clear();
        for b in cur {
            let mut best = (u32::MAX, f64::INFINITY);
            let mut arg = 0u32;
            for (ai, a) in prev.iter().enumerate() {
                let mut motion = 0.0;
                let mut big = false;
                for j in 0..6 {
                    let d = (a[j] - b[j]).abs();
                    big |= d > opts.max_step;
                    motion += w[j] * d;
                }
                let c = cost[ai];
                let cand = (c.0 + u32::from(big), c.1 + motion);
                if cand.0 < best.0 || (cand.0 == best.0 && cand.1 < best.1) {
                    best = cand;
                    arg = ai as u32;
                }
            }
            next.push(best);
            ptr.push(arg);
        }
        std::mem::swap(&mut cost, &mut next);
        back.push(ptr);
    }
    let (mut k, _) = cost
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.0.cmp(&b.1.0).then(a.1.1.total_cmp(&b.1.1)))?;
    let n = layers.len();
    let mut nodes = vec![0usize; n];
    for i in (0..n).rev() {
        nodes[i] = k;
        if i > 0 {
            k = back[i][k] as usize;
        }
    }
    let mut splits = Vec::new();
    let mut motion = 0.0;
    for i in 1..n {
        let (a, b) = (&layers[i - 1][nodes[i - 1]], &layers[i][nodes[i]]);
        if max_step(a, b).0 > opts.max_step {
            splits.push(i);
        }
        motion += (0..6).map(|j| w[j] * (a[j] - b[j]).abs()).sum::<f64>();
    }
    Some(Chosen {
        nodes,
        splits,
        motion,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> PathOptions {
        PathOptions {
            weights: [1.0; 6],
            max_step: 0.2,
        }
    }

    /// Brute force over every combination: the DP's optimum is the true one.
    #[test]
    fn dp_matches_brute_force_and_prefers_fewer_splits() {
        use seamflow_core::rng::{Random, SplitMix64};
        let mut rng = SplitMix64::new(3);
        for _ in 0..50 {
            let layers: Vec<Vec<Joints>> = (0..5)
                .map(|_| {
                    (0..3)
                        .map(|_| std::array::from_fn(|_| rng.range(-0.3, 0.3)))
                        .collect()
                })
                .collect();
            let refs: Vec<&[Joints]> = layers.iter().map(|l| l.as_slice()).collect();
            let got = best_path(&refs, &opts()).unwrap();
            let mut best = (u32::MAX, f64::INFINITY);
            for code in 0..3usize.pow(5) {
                let pick: Vec<usize> = (0..5).map(|i| code / 3usize.pow(i) % 3).collect();
                let (mut s, mut m) = (0u32, 0.0);
                for i in 1..5 {
                    let (a, b) = (&layers[i - 1][pick[i - 1]], &layers[i][pick[i]]);
                    s += u32::from(max_step(a, b).0 > 0.2);
                    m += (0..6).map(|j| (a[j] - b[j]).abs()).sum::<f64>();
                }
                if s < best.0 || (s == best.0 && m < best.1) {
                    best = (s, m);
                }
            }
            assert_eq!(got.splits.len() as u32, best.0);
            assert!(
                (got.motion - best.1).abs() < 1e-12,
                "{} vs {}",
                got.motion,
                best.1
            );
        }
        let empty: Vec<&[Joints]> = vec![&[[0.0; 6]], &[]];
        assert!(best_path(&empty, &opts()).is_none());
    }
}
