//! Point-based value iteration (Pineau, Gordon and Thrun 2003) over beliefs reachable from the
//! initial belief.
//!
//! 1. **Belief set.** `B` starts as `{b0}` and grows for `expansions` rounds, at most to
//!    `max_beliefs`:
//!    - [`BeliefExpansion::Stochastic`] is PBVI's "stochastic simulation with explorative
//!      action" (SSEA): from every `b` in `B`, for every action `a`, sample `s ~ b`,
//!      `s' ~ T(. | s, a)`, `o ~ Z(. | s', a)` and form `tau(b, a, o)`; of these candidates,
//!      keep the one farthest (L1) from `B`, if it is farther than `belief_resolution`. At most
//!      doubles `|B|` per round. The random numbers of belief `j` in round `k` come from their
//!      own ChaCha8 stream (`seed`, stream `k * 2^32 + j`), so `B` does not depend on the
//!      number of threads.
//!    - [`BeliefExpansion::Exhaustive`] adds every successor `tau(b, a, o)` with
//!      `Pr(o | b, a) > 0` of the last round's new beliefs (breadth first, deterministic): all
//!      beliefs reachable in `expansions` steps, when `max_beliefs` allows.
//!
//!    SSEA does not look at the value function, so the whole set is built before the backups
//!    (the interleaved "anytime" schedule of the paper would reach the same fixed point).
//! 2. **Backups.** Every belief of `B` is backed up against the current alpha vectors
//!    (independently, in parallel; the results are gathered in belief order), duplicates are
//!    dropped, and the result is the next set.
//!    - Finite horizon `H`: `H` backups from `V_0 = 0`, keeping every stage: the policy is
//!      non-stationary, and `V_H(b0)` is a lower bound on the optimal `H`-step value.
//!    - Infinite horizon (discount < 1): starts from the blind-policy lower bound (Hauskrecht
//!      2000), `alpha_a = (I - discount T_a)^-1 R_a`, the value of repeating `a` forever. Each
//!      alpha vector is then the value of some policy, so `V(b) <= V*(b)` everywhere. If the
//!      backup at `b` is worse than the current value at `b`, the current best vector of `b`
//!      is kept instead (as Perseus does), so `V_n(b)` never decreases on `B`. Stops when
//!      `max_b (V_n(b) - V_(n-1)(b)) <= tolerance`, or after `max_iterations`.
//!
//! Cost: a backup takes about `|B| |Gamma| |A| |O| |S|` multiply-adds (`Gamma` the alpha
//! vectors, at most `|B|`), done as one small matrix product per belief when the successor
//! beliefs are dense. On the 2-core CI machine a 40-state, 26-action, 2-observation problem
//! with the default 500 beliefs takes about 60 ms per backup.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::time::Instant;

use super::model::PomdpModel;
use super::policy::{dot, AlphaSet, AlphaVectorPolicy, Method, PomdpSolution, SolveOutcome};
use super::{SettingsError, SolveError};

/// How the belief set grows from the initial belief.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeliefExpansion {
    /// PBVI's stochastic simulation with explorative action (seeded).
    #[default]
    Stochastic,
    /// Every reachable successor, breadth first (no randomness).
    Exhaustive,
}

/// Settings of [`solve_pbvi`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PbviSettings {
    /// `Some(H)`: the `H`-step problem (terminal value 0); `None`: infinite horizon, which
    /// needs a discount below 1.
    pub horizon: Option<usize>,
    /// Infinite horizon: stop when no value on the belief set changes by more than this.
    pub tolerance: f64,
    /// Infinite horizon: the most backups.
    pub max_iterations: usize,
    /// Rounds of belief-set expansion.
    pub expansions: usize,
    /// The largest belief set.
    pub max_beliefs: usize,
    pub expansion: BeliefExpansion,
    /// Seed of the stochastic expansion.
    pub seed: u64,
    /// Beliefs closer than this (L1; exhaustive expansion: entries equal after rounding to
    /// this resolution) count as the same belief.
    pub belief_resolution: f64,
}

impl Default for PbviSettings {
    fn default() -> Self {
        Self {
            horizon: None,
            tolerance: 1e-6,
            max_iterations: 10_000,
            expansions: 10,
            max_beliefs: 500,
            expansion: BeliefExpansion::Stochastic,
            seed: 0,
            belief_resolution: 1e-9,
        }
    }
}

impl PbviSettings {
    /// The first problem of [`PbviSettings::problems`].
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::settings::first(self.problems())
    }

    /// Every setting out of range.
    pub fn problems(&self) -> Vec<SettingsError> {
        let mut c = crate::settings::Checks::default();
        super::check_stopping(&mut c, self.horizon, self.tolerance, self.max_iterations);
        c.require(self.max_beliefs > 0, "max_beliefs", "expected at least 1");
        c.require(
            self.belief_resolution.is_finite()
                && self.belief_resolution > 0.0
                && self.belief_resolution < 1.0,
            "belief_resolution",
            "expected a number in (0, 1)",
        );
        c.into_problems()
    }
}

/// The model in the layout the backups want: sparse transition rows.
struct Kernel<'m> {
    model: &'m PomdpModel,
    ns: usize,
    na: usize,
    no: usize,
    discount: f64,
    /// `[a * ns + s]`: the `(s', p)` with `p = T(s' | s, a) > 0`.
    t: Vec<Vec<(usize, f64)>>,
    /// `[(a * ns + s') * no + o] = Z(o | s', a)`.
    z: Vec<f64>,
    /// `[a * ns + s] = R(s, a)`.
    r: Vec<f64>,
}

/// Identifies a backed-up vector: vectors with equal keys are bitwise equal.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum Key {
    /// Action and the chosen vector index for each observation.
    New(usize, Vec<u32>),
    /// A vector kept from the previous set.
    Old(usize),
}

struct Backup {
    alpha: Vec<f64>,
    action: usize,
    value: f64,
    key: Key,
}

impl<'m> Kernel<'m> {
    fn new(model: &'m PomdpModel) -> Self {
        let (ns, na, no) = (model.n_states(), model.n_actions(), model.n_observations());
        let mut t = Vec::with_capacity(na * ns);
        let mut z = Vec::with_capacity(na * ns * no);
        let mut r = Vec::with_capacity(na * ns);
        for a in 0..na {
            for s in 0..ns {
                let row = model.transition_row(a, s);
                t.push(
                    row.iter()
                        .copied()
                        .enumerate()
                        .filter(|&(_, p)| p > 0.0)
                        .collect(),
                );
                z.extend_from_slice(model.observation_row(a, s));
                r.push(model.reward(s, a));
            }
        }
        Self {
            model,
            ns,
            na,
            no,
            discount: model.discount(),
            t,
            z,
            r,
        }
    }

    /// The point-based backup at `b`:
    /// `a* = argmax_a [b . R_a + discount sum_o max_i b . g_(a,o)^i]`, with
    /// `g_(a,o)^i(s) = sum_s' T(s' | s, a) Z(o | s', a) alpha_i(s')`; the new vector is
    /// `R_a* + discount sum_o g_(a*,o)^(i_o)`. `b . g_(a,o)^i = alpha_i . beta_(a,o)`, with
    /// `beta_(a,o)(s') = Z(o | s', a) sum_s T(s' | s, a) b(s)` the unnormalised `tau(b, a, o)`,
    /// so the `g` vectors are only formed for the chosen action.
    fn point_backup(&self, b: &[f64], set: &AlphaSet, gamma: Option<&DMatrix<f64>>) -> Backup {
        let (ns, na, no) = (self.ns, self.na, self.no);
        let support: Vec<usize> = (0..ns).filter(|&s| b[s] != 0.0).collect();
        // beta[(a * no + o) * ns + s'] = Z(o | s', a) sum_s T(s' | s, a) b(s).
        let mut beta = vec![0.0; na * no * ns];
        let mut pred = vec![0.0; ns];
        let mut immediate = vec![0.0; na];
        let mut nnz = 0;
        for a in 0..na {
            pred.fill(0.0);
            for &s in &support {
                immediate[a] += b[s] * self.r[a * ns + s];
                for &(s2, p) in &self.t[a * ns + s] {
                    pred[s2] += b[s] * p;
                }
            }
            for (s2, &p) in pred.iter().enumerate() {
                if p != 0.0 {
                    for o in 0..no {
                        let w = p * self.z[(a * ns + s2) * no + o];
                        if w != 0.0 {
                            beta[(a * no + o) * ns + s2] = w;
                            nnz += 1;
                        }
                    }
                }
            }
        }
        // scores[(a * no + o) * |set| + i] = alpha_i . beta_(a,o): one matrix product when the
        // betas are dense enough, else sparse dot products.
        let n = set.len();
        let scores: Vec<f64> = match gamma {
            Some(g) if 6 * nnz > ns * na * no => {
                let bmat = DMatrix::from_column_slice(ns, na * no, &beta);
                (g * bmat).as_slice().to_vec()
            }
            _ => {
                let mut scores = vec![0.0; na * no * n];
                let mut idx: Vec<usize> = Vec::with_capacity(ns);
                for col in 0..na * no {
                    let bcol = &beta[col * ns..(col + 1) * ns];
                    idx.clear();
                    idx.extend((0..ns).filter(|&s2| bcol[s2] != 0.0));
                    if idx.is_empty() {
                        continue;
                    }
                    for (i, (alpha, _)) in set.iter().enumerate() {
                        scores[col * n + i] = idx.iter().map(|&s2| alpha[s2] * bcol[s2]).sum();
                    }
                }
                scores
            }
        };
        let mut best = (f64::NEG_INFINITY, 0usize, vec![0u32; no]);
        let mut choice = vec![0u32; no];
        for a in 0..na {
            let mut total = immediate[a];
            for (o, c) in choice.iter_mut().enumerate() {
                // Pr(o | b, a) = 0 gives a zero column: vector 0 is kept, and adds nothing.
                let col = &scores[(a * no + o) * n..(a * no + o + 1) * n];
                let mut best_v = f64::NEG_INFINITY;
                for (i, &v) in col.iter().enumerate() {
                    if v > best_v {
                        best_v = v;
                        *c = i as u32;
                    }
                }
                total += self.discount * best_v;
            }
            if total > best.0 {
                best = (total, a, choice.clone());
            }
        }
        let (_, a, choice) = best;
        // W(s') = sum_o Z(o | s', a) alpha_(i_o)(s'); alpha(s) = R(s, a) + discount T_a W.
        let w: Vec<f64> = (0..ns)
            .map(|s2| {
                choice
                    .iter()
                    .enumerate()
                    .map(|(o, &i)| self.z[(a * ns + s2) * no + o] * set.alpha(i as usize)[s2])
                    .sum()
            })
            .collect();
        let alpha: Vec<f64> = (0..ns)
            .map(|s| {
                let next: f64 = self.t[a * ns + s].iter().map(|&(s2, p)| p * w[s2]).sum();
                self.r[a * ns + s] + self.discount * next
            })
            .collect();
        Backup {
            value: dot(&alpha, b),
            alpha,
            action: a,
            key: Key::New(a, choice),
        }
    }

    /// Backs up every belief; returns the new set and `max_b |V_new(b) - V_old(b)|`.
    fn backup_all(&self, beliefs: &[Vec<f64>], set: &AlphaSet, keep_old: bool) -> (AlphaSet, f64) {
        let gamma = (set.len() > 5 && self.ns > 5)
            .then(|| DMatrix::from_row_slice(set.len(), self.ns, set.raw()));
        let results: Vec<(Backup, usize, f64)> = beliefs
            .par_iter()
            .map(|b| {
                let new = self.point_backup(b, set, gamma.as_ref());
                let (old_i, old_v) = set.best(b).expect("non-empty alpha set");
                (new, old_i, old_v)
            })
            .collect();
        let mut out = AlphaSet::new(self.ns);
        let mut seen = HashSet::new();
        let mut residual: f64 = 0.0;
        for (new, old_i, old_v) in results {
            if keep_old && new.value < old_v {
                if seen.insert(Key::Old(old_i)) {
                    out.push(set.alpha(old_i), set.action(old_i));
                }
            } else {
                residual = residual.max((new.value - old_v).abs());
                if seen.insert(new.key) {
                    out.push(&new.alpha, new.action);
                }
            }
        }
        (out, residual)
    }

    /// `alpha_a = (I - discount T_a)^-1 R_a` for every action (discount < 1).
    fn blind_lower_bound(&self) -> AlphaSet {
        let (ns, g) = (self.ns, self.discount);
        let mut set = AlphaSet::new(ns);
        for a in 0..self.na {
            let m = DMatrix::from_fn(ns, ns, |i, j| {
                f64::from(u8::from(i == j)) - g * self.model.transition(a, i, j)
            });
            let r = DVector::from_fn(ns, |i, _| self.r[a * ns + i]);
            let alpha = m
                .lu()
                .solve(&r)
                .expect("I - discount T is invertible for a discount below 1");
            set.push(alpha.as_slice(), a);
        }
        set
    }

    fn expand(&self, settings: &PbviSettings) -> (Vec<Vec<f64>>, usize) {
        let b0 = self.model.initial_belief().to_vec();
        let res = settings.belief_resolution;
        let mut beliefs = vec![b0];
        let mut rounds = 0;
        match settings.expansion {
            BeliefExpansion::Stochastic => {
                for round in 0..settings.expansions {
                    if beliefs.len() >= settings.max_beliefs {
                        break;
                    }
                    let n_old = beliefs.len();
                    let old = &beliefs[..];
                    let candidates: Vec<Option<(f64, Vec<f64>)>> = (0..n_old)
                        .into_par_iter()
                        .map(|j| {
                            let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
                            rng.set_stream(((round as u64) << 32) | j as u64);
                            self.explore(&old[j], old, res, &mut rng)
                        })
                        .collect();
                    for (_, nb) in candidates.into_iter().flatten() {
                        if beliefs.len() >= settings.max_beliefs {
                            break;
                        }
                        if min_l1(&nb, &beliefs[n_old..]) > res {
                            beliefs.push(nb);
                        }
                    }
                    rounds += 1;
                }
            }
            BeliefExpansion::Exhaustive => {
                let key = |b: &[f64]| -> Vec<i64> {
                    b.iter().map(|&p| (p / res).round() as i64).collect()
                };
                let mut seen: HashSet<Vec<i64>> = HashSet::new();
                seen.insert(key(&beliefs[0]));
                let mut frontier = vec![0usize];
                'rounds: for _ in 0..settings.expansions {
                    if frontier.is_empty() || beliefs.len() >= settings.max_beliefs {
                        break;
                    }
                    rounds += 1;
                    let mut next = Vec::new();
                    for j in frontier {
                        for a in 0..self.na {
                            for o in 0..self.no {
                                let Ok(nb) = self.model.tau(&beliefs[j], a, o) else {
                                    continue;
                                };
                                if seen.insert(key(&nb)) {
                                    if beliefs.len() >= settings.max_beliefs {
                                        break 'rounds;
                                    }
                                    next.push(beliefs.len());
                                    beliefs.push(nb);
                                }
                            }
                        }
                    }
                    frontier = next;
                }
            }
        }
        (beliefs, rounds)
    }

    /// SSEA at one belief: one simulated successor per action; the farthest from `set`.
    fn explore(
        &self,
        b: &[f64],
        set: &[Vec<f64>],
        res: f64,
        rng: &mut ChaCha8Rng,
    ) -> Option<(f64, Vec<f64>)> {
        let mut best: Option<(f64, Vec<f64>)> = None;
        for a in 0..self.na {
            let s = sample(b, rng);
            let s2 = sample(self.model.transition_row(a, s), rng);
            let o = sample(self.model.observation_row(a, s2), rng);
            let Ok(nb) = self.model.tau(b, a, o) else {
                continue;
            };
            let d = min_l1(&nb, set);
            if d > res && best.as_ref().is_none_or(|(bd, _)| d > *bd) {
                best = Some((d, nb));
            }
        }
        best
    }
}

/// Draws an index from a distribution (the last index with positive mass if rounding leaves
/// the uniform draw past the cumulative sum).
pub(crate) fn sample<R: Rng + ?Sized>(p: &[f64], rng: &mut R) -> usize {
    let u: f64 = rng.random();
    let mut cum = 0.0;
    let mut last = 0;
    for (i, &pi) in p.iter().enumerate() {
        if pi > 0.0 {
            cum += pi;
            last = i;
            if u < cum {
                return i;
            }
        }
    }
    last
}

fn min_l1(b: &[f64], set: &[Vec<f64>]) -> f64 {
    set.iter()
        .map(|c| c.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>())
        .fold(f64::INFINITY, f64::min)
}

/// The point-based backup of `set` at belief `b`: the new alpha vector and its action.
pub fn point_backup(model: &PomdpModel, set: &AlphaSet, b: &[f64]) -> (Vec<f64>, usize) {
    let gamma = DMatrix::from_row_slice(set.len(), model.n_states(), set.raw());
    let bk = Kernel::new(model).point_backup(b, set, Some(&gamma));
    (bk.alpha, bk.action)
}

/// The blind-policy lower bound `alpha_a = (I - discount T_a)^-1 R_a`, one vector per action.
/// Needs a valid model with a discount below 1.
pub fn blind_lower_bound(model: &PomdpModel) -> Result<AlphaSet, SolveError> {
    model.validate()?;
    if model.discount() >= 1.0 {
        return Err(SolveError::UndiscountedInfiniteHorizon(model.discount()));
    }
    Ok(Kernel::new(model).blind_lower_bound())
}

/// The belief set PBVI would back up (`[0]` is the initial belief).
pub fn expand_beliefs(
    model: &PomdpModel,
    settings: &PbviSettings,
) -> Result<Vec<Vec<f64>>, SolveError> {
    settings.validate()?;
    model.validate()?;
    Ok(Kernel::new(model).expand(settings).0)
}

/// Point-based value iteration; see the module documentation.
pub fn solve_pbvi(
    model: &PomdpModel,
    settings: &PbviSettings,
) -> Result<PomdpSolution, SolveError> {
    let start = Instant::now();
    settings.validate()?;
    model.validate()?;
    if settings.horizon.is_none() && model.discount() >= 1.0 {
        return Err(SolveError::UndiscountedInfiniteHorizon(model.discount()));
    }
    let kernel = Kernel::new(model);
    let (beliefs, rounds) = kernel.expand(settings);
    let ns = model.n_states();
    let (policy, iterations, converged, residual) = match settings.horizon {
        Some(h) => {
            let mut set = AlphaSet::new(ns);
            set.push(&vec![0.0; ns], 0);
            let mut stages = Vec::with_capacity(h);
            let mut residual = 0.0;
            for _ in 0..h {
                let (next, r) = kernel.backup_all(&beliefs, &set, false);
                residual = r;
                stages.push(next.clone());
                set = next;
            }
            stages.reverse();
            (AlphaVectorPolicy::finite(stages), h, true, residual)
        }
        None => {
            let mut set = kernel.blind_lower_bound();
            let mut residual = f64::INFINITY;
            let mut iterations = 0;
            while iterations < settings.max_iterations {
                let (next, r) = kernel.backup_all(&beliefs, &set, true);
                set = next;
                residual = r;
                iterations += 1;
                if residual <= settings.tolerance {
                    break;
                }
            }
            let converged = residual <= settings.tolerance;
            (
                AlphaVectorPolicy::stationary(set),
                iterations,
                converged,
                residual,
            )
        }
    };
    let outcome = SolveOutcome {
        method: Method::Pbvi,
        horizon: settings.horizon,
        iterations,
        converged,
        residual,
        expansions: rounds,
        started: start,
    };
    Ok(PomdpSolution::from_solve(model, policy, beliefs, outcome))
}
