//! The feasible-set input sampler (issue 27): every input it returns passes the step's checks.
//!
//! # What the step admits
//!
//! Once `u` is fixed, the contact constraint at the next state fixes `F_c = G u + f0` (module
//! docs of [`super`]), so projecting a pair `(u, F_c)` onto "torque limits, CWC `W_c F_c <= 0`,
//! contact constraint" is projecting `u` onto the polytope `P = { u : K u <= k0 }` of the
//! [`StateMap`] (the torque rows, the CWC rows through `G`, the next-state joint limits). The
//! metric is `W = diag(1 / effort^2)`, so that every joint counts in units of its own limit.
//!
//! # Per state (once, before its inputs)
//!
//! - **Centre** `u_c`: the projection of the input mean `mu_u` (the holding torques by default)
//!   onto `P` shrunk by `CENTRE_MARGIN` (a distance in the scaled metric, per row), then onto
//!   `P` itself if the shrunk set is empty. `P` empty: the state has no feasible input.
//! - **Extremes**: for `n_d` output directions `d_j` (`extreme_directions`, evenly spread: a
//!   circle in 2-D, a Fibonacci sphere in 3-D, the axes otherwise), the input that maximises
//!   the first-order change of the next output, `c_j^T u` with `c_j = B^T d_j` and
//!   `B = J_y(q_k) dt^2 Q_u` (`dy_{k+1}/du`, with `J_y` by central differences). It is the
//!   projection of `u_c + R W^-1 c_j / |c_j|_{W^-1}` (`R = EXTREME_REACH` limits away) onto
//!   `P`: for `R` this large the projection is the linear programme's maximiser up to
//!   `O(1/R)`. Held step after step from the state that is extreme in `d_j`, these are the
//!   inputs that push the output furthest in `d_j` (the extremes of the reachable set in the
//!   paper's Fig. 5 come from such inputs, which a Gaussian around the holding torques almost
//!   never draws).
//!
//! Both are the small dense QPs of the SRS's eq. 11 projection, solved by the same
//! Goldfarb-Idnani solver ([`crate::qp::GoldfarbIdnani`]). What makes them cheap (issue 27;
//! the per-state cost is paid for every boundary state, about 130 inputs each in the main job):
//!
//! - the extremes' QPs hold only the torque box and the rows that can bind on it (a row the
//!   box implies cannot change the projection onto `P`), and each starts from the active rows
//!   of the previous direction's solution (neighbouring directions share most of them). Both
//!   change the path of the dual active-set method, not the optimum of the strictly convex QP:
//!   the extremes equal the cold projections onto every finite row to `1e-9` of each limit
//!   (unit test), not bit for bit, so sampled sets differ from the earlier ones in rounding;
//! - one QP problem per state (only `f` and `b` change between its projections), and one
//!   solver per kind of projection, so that neither re-sizes its workspace or refactorises `H`;
//! - a RandUP particle draws one input per step, input `j` of its state for particle `j`, so
//!   only the first `extreme_directions` particles draw an extreme: the others skip the output
//!   Jacobian and the extremes (the same sets, bit for bit).
//!
//! # Per input (the cost of one check)
//!
//! A candidate `v` is drawn from the torque box `|v| <= effort`, each coordinate uniform on its
//! interval except with probability `FACE_SHARE` on one of its two faces (as clipping a wide
//! Gaussian does: the corners of a sum of inputs need inputs at their limits), and pulled toward
//! the centre until it is feasible: `u = u_c + t (v - u_c)` with the largest `t <= 1` that keeps
//! every row, `t = min(1, min_{a_r > 0} (k0_r - K_r u_c) / a_r)`, `a = K (v - u_c)`. That is one
//! `m x n_u` product, as the Gaussian sampler's check. Candidates inside `P` are kept as they
//! are; the others land on its boundary, so the faces of the feasible set are sampled densely.
//! The acceptance rate is 1 whenever `P` is non-empty (no input is drawn twice).

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use robots::{Data, Model};

use super::step::StateMap;
use crate::qp::{GoldfarbIdnani, GoldfarbIdnaniSettings, QpProblem, QpSolution, QpStatus};
use crate::srs::OutputMap;

/// Shrink of the polytope for the centre, in the scaled metric (a fraction of the limits).
const CENTRE_MARGIN: f64 = 0.02;
/// Distance (in limits) of the far point projected for an extreme input.
const EXTREME_REACH: f64 = 100.0;
/// The probability that a candidate's coordinate lies on a face of the torque box (each side
/// gets half): sums of such inputs over the steps fill the corners of the reachable set.
const FACE_SHARE: f64 = 0.3;
/// Extremes closer than this (a fraction of each limit) count as one.
const DUPLICATE: f64 = 1e-9;
/// Central-difference step of the output Jacobian (rad or m).
const JACOBIAN_STEP: f64 = 1e-6;

/// The feasible inputs of one state.
#[derive(Debug, Clone)]
pub struct FeasibleInputs {
    /// `u_c`, inside `P`.
    pub centre: Vec<f64>,
    /// The rows that can bind, row-major (`n_u` entries each): the rows with a finite bound
    /// that the torque box does not imply (`sum_c |K_rc| effort_c > k0_r`). `u_c` and every
    /// candidate lie in the box, so the others hold on every pulled input.
    rows: Vec<f64>,
    /// `k0_r - K_r u_c` (>= 0) of those rows.
    slack: Vec<f64>,
    /// One maximiser per output direction (directions with `c_j = 0` are left out).
    pub extremes: Vec<Vec<f64>>,
}

/// Builds [`FeasibleInputs`] (one per worker: the QP workspace is reused).
pub struct SamplerBuilder {
    /// The centre's projection (every finite row) and the extremes' (the box and the rows
    /// that can bind): two solvers, so that each keeps its workspace size and `H` factor.
    centre_solver: GoldfarbIdnani,
    extreme_solver: GoldfarbIdnani,
    solution: QpSolution,
    effort: DVector<f64>,
    h: DMatrix<f64>,
    directions: Vec<Vec<f64>>,
    /// The active rows of the previous extreme of the state being built (its warm start).
    warm: Vec<usize>,
}

impl SamplerBuilder {
    pub fn new(effort: &DVector<f64>, ny: usize, n_directions: usize) -> Self {
        let nu = effort.len();
        Self {
            centre_solver: GoldfarbIdnani::new(GoldfarbIdnaniSettings::default()),
            extreme_solver: GoldfarbIdnani::new(GoldfarbIdnaniSettings::default()),
            solution: QpSolution::with_dims(nu, 0, 0),
            effort: effort.clone(),
            h: DMatrix::from_diagonal(&effort.map(|e| 1.0 / (e * e))),
            directions: output_directions(ny, n_directions),
            warm: Vec::with_capacity(nu),
        }
    }

    /// The centre of `map` and, when `with_extremes` is set, its extremes (`None`: no input is
    /// feasible). Without extremes, [`FeasibleInputs::draw`] must only be asked for inputs past
    /// the first `extreme_directions` (RandUP's particles past the first: the others never
    /// draw an extreme).
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        &mut self,
        map: &StateMap,
        model: &Model,
        output: &OutputMap,
        data: &mut Data<f64>,
        mean: &DVector<f64>,
        dt: f64,
        with_extremes: bool,
    ) -> Option<FeasibleInputs> {
        let (k, bound) = finite_rows(map);
        // Row norms in the scaled metric: |K_r diag(effort)|.
        let norms = DVector::from_iterator(
            k.nrows(),
            (0..k.nrows()).map(|i| {
                k.row(i)
                    .iter()
                    .zip(self.effort.iter())
                    .map(|(a, e)| (a * e).powi(2))
                    .sum::<f64>()
                    .sqrt()
            }),
        );
        let shrunk = &bound - &norms * CENTRE_MARGIN;
        // One problem for the centre's projections (they change only `f` and `b_in`).
        let zero = DVector::zeros(self.effort.len());
        let mut qp = QpProblem::with_inequalities(self.h.clone(), zero, k, shrunk).ok()?;
        // Inside the shrunk rows if it can be, else inside the rows themselves.
        let centre = match self.project(&mut qp, mean, false) {
            Some(c) => c,
            None => {
                qp.set_b_in(bound.as_slice()).ok()?;
                self.project(&mut qp, mean, false)?
            }
        };
        let binding = binding_rows(map, &self.effort);
        let mut inputs = FeasibleInputs::new(map, &binding, centre);
        if with_extremes {
            let b = input_output_matrix(map, model, output, data, dt);
            let mut qp = self.box_and_rows(map, &binding)?;
            self.add_extremes(&mut inputs, &mut qp, &b);
        }
        Some(inputs)
    }

    /// The input of `P` nearest `target` in the scaled metric (`target` itself when it is
    /// admissible), clamped into the torque box and checked by [`StateMap::admissible`];
    /// `None` when `P` is empty. The inner bound's replay ([`super::inner_bound`]) moves an
    /// NLP's inputs onto the propagation's own admissible sets with it.
    pub fn nearest_admissible(
        &mut self,
        map: &StateMap,
        target: &DVector<f64>,
    ) -> Option<Vec<f64>> {
        if map.admissible(target.as_slice()) {
            return Some(target.as_slice().to_vec());
        }
        let (k, bound) = finite_rows(map);
        let zero = DVector::zeros(self.effort.len());
        let mut qp = QpProblem::with_inequalities(self.h.clone(), zero, k, bound).ok()?;
        let mut u = self.project(&mut qp, target, false)?;
        for (uk, e) in u.iter_mut().zip(self.effort.iter()) {
            *uk = uk.clamp(-e, *e);
        }
        map.admissible(&u).then_some(u)
    }

    /// `P` as the torque box and the rows of `map` that can bind (the others hold on the whole
    /// box): the same set as every finite row, with fewer rows for the extremes' projections.
    fn box_and_rows(&self, map: &StateMap, binding: &[usize]) -> Option<QpProblem> {
        let nu = self.effort.len();
        let m = binding.len() + 2 * nu;
        let mut a = DMatrix::zeros(m, nu);
        let mut b = DVector::zeros(m);
        for (i, &r) in binding.iter().enumerate() {
            a.row_mut(i).copy_from(&map.k.row(r));
            b[i] = map.k0[r];
        }
        for c in 0..nu {
            let (upper, lower) = (binding.len() + 2 * c, binding.len() + 2 * c + 1);
            a[(upper, c)] = 1.0;
            a[(lower, c)] = -1.0;
            b[upper] = self.effort[c];
            b[lower] = self.effort[c];
        }
        QpProblem::with_inequalities(self.h.clone(), DVector::zeros(nu), a, b).ok()
    }

    /// The extremes of `inputs` for the output directions (see the module docs), `qp` the
    /// state's projection onto `P` and `b` its `dy_{k+1}/du`. Each projection starts from the
    /// active rows of the previous direction's (neighbouring directions share most of them):
    /// the same strictly convex QP, so the same optimum, reached in fewer active-set changes.
    fn add_extremes(&mut self, inputs: &mut FeasibleInputs, qp: &mut QpProblem, b: &DMatrix<f64>) {
        let w_inv = self.effort.map(|e| e * e);
        let uc = DVector::from_column_slice(&inputs.centre);
        self.warm.clear();
        for j in 0..self.directions.len() {
            let c = b.tr_mul(&DVector::from_column_slice(&self.directions[j]));
            let wc = c.component_mul(&w_inv);
            let scale = c.dot(&wc).sqrt();
            if !(scale.is_finite() && scale > 0.0) {
                continue;
            }
            let far = &uc + wc * (EXTREME_REACH / scale);
            let Some(mut u) = self.project(qp, &far, true) else {
                continue;
            };
            // The QP's answer holds the rows to its own tolerance; clamped into the torque box
            // and pulled toward the centre, it holds them to rounding, as every other input.
            for ((uk, ck), e) in u.iter_mut().zip(&inputs.centre).zip(self.effort.iter()) {
                *uk = uk.clamp(-e, *e) - ck;
            }
            inputs.pull(&mut u);
            let duplicate = inputs.extremes.iter().any(|e| {
                e.iter()
                    .zip(&u)
                    .zip(self.effort.iter())
                    .all(|((a, b), l)| (a - b).abs() <= DUPLICATE * l)
            });
            if !duplicate {
                inputs.extremes.push(u);
            }
        }
    }

    /// `argmin |u - target|_W^2` s.t. `qp`'s rows (`None`: infeasible or failed); with `warm`
    /// (the extremes), from the active rows of the previous warm projection, which it then
    /// replaces.
    fn project(
        &mut self,
        qp: &mut QpProblem,
        target: &DVector<f64>,
        warm: bool,
    ) -> Option<Vec<f64>> {
        let f = -(&self.h * target);
        qp.set_f(f.as_slice()).ok()?;
        let solved = if warm {
            self.extreme_solver
                .solve_warm_into(qp, &self.warm, &mut self.solution)
        } else {
            self.centre_solver.solve_into(qp, &mut self.solution)
        };
        solved.ok()?;
        if self.solution.status != QpStatus::Optimal {
            return None;
        }
        if warm {
            self.warm.clone_from(&self.solution.active_set);
        }
        Some(self.solution.x.as_slice().to_vec())
    }
}

/// The rows of `map` with a finite bound, and their bounds: `P`.
fn finite_rows(map: &StateMap) -> (DMatrix<f64>, DVector<f64>) {
    let rows: Vec<usize> = (0..map.k.nrows())
        .filter(|&r| map.k0[r].is_finite())
        .collect();
    let bound = DVector::from_iterator(rows.len(), rows.iter().map(|&r| map.k0[r]));
    (map.k.select_rows(&rows), bound)
}

/// The rows of `map` that can bind on the torque box `|u| <= effort`: a finite bound that the
/// box does not imply (`sum_c |K_rc| effort_c > k0_r`).
fn binding_rows(map: &StateMap, effort: &DVector<f64>) -> Vec<usize> {
    (0..map.k.nrows())
        .filter(|&r| {
            let box_max: f64 = map
                .k
                .row(r)
                .iter()
                .zip(effort.iter())
                .map(|(a, e)| a.abs() * e)
                .sum();
            // A NaN sum counts as binding, as a row the box does not imply.
            map.k0[r].is_finite()
                && !matches!(
                    box_max.partial_cmp(&map.k0[r]),
                    Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
                )
        })
        .collect()
}

/// `B = dy_{k+1}/du = J_y(q_k) dt^2 Q_u` (`J_y` by central differences).
fn input_output_matrix(
    map: &StateMap,
    model: &Model,
    output: &OutputMap,
    data: &mut Data<f64>,
    dt: f64,
) -> DMatrix<f64> {
    let nv = map.q.len();
    let mut jy = DMatrix::zeros(output.dim(), nv);
    let mut q = map.q.clone();
    for j in 0..nv {
        q[j] = map.q[j] + JACOBIAN_STEP;
        let plus = output.eval(model, data, &q);
        q[j] = map.q[j] - JACOBIAN_STEP;
        let minus = output.eval(model, data, &q);
        q[j] = map.q[j];
        jy.set_column(j, &((plus - minus) / (2.0 * JACOBIAN_STEP)));
    }
    jy * &map.qdd_u * (dt * dt)
}

/// `n` unit directions spread over the output space: evenly on the circle (`n_y = 2`), a
/// Fibonacci sphere (`n_y = 3`), `+-` the axes otherwise (the first `n`).
pub fn output_directions(ny: usize, n: usize) -> Vec<Vec<f64>> {
    match ny {
        2 => (0..n)
            .map(|j| {
                let a = std::f64::consts::TAU * j as f64 / n as f64;
                vec![a.cos(), a.sin()]
            })
            .collect(),
        3 => {
            let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
            (0..n)
                .map(|j| {
                    let z = 1.0 - 2.0 * (j as f64 + 0.5) / n as f64;
                    let r = (1.0 - z * z).sqrt();
                    let a = golden * j as f64;
                    vec![r * a.cos(), r * a.sin(), z]
                })
                .collect()
        }
        _ => (0..n.min(2 * ny))
            .map(|j| {
                let mut d = vec![0.0; ny];
                d[j / 2] = if j % 2 == 0 { 1.0 } else { -1.0 };
                d
            })
            .collect(),
    }
}

impl FeasibleInputs {
    /// The centre `centre` and the slacks of the rows `binding` of `map` (no extremes yet).
    fn new(map: &StateMap, binding: &[usize], centre: Vec<f64>) -> Self {
        let mut inputs = FeasibleInputs {
            rows: Vec::with_capacity(binding.len() * centre.len()),
            slack: Vec::with_capacity(binding.len()),
            centre,
            extremes: Vec::new(),
        };
        for &r in binding {
            let row = map.k.row(r);
            let kr: f64 = row.iter().zip(&inputs.centre).map(|(a, c)| a * c).sum();
            inputs.rows.extend(row.iter());
            inputs.slack.push((map.k0[r] - kr).max(0.0));
        }
        inputs
    }

    /// Input `index` of the state into `u`: the extreme `(index + offset) mod n_d` for the
    /// first `n_d` indices, a radially pulled uniform candidate otherwise. Returns whether `u`
    /// is admissible (`false` only for a non-finite row).
    #[inline]
    pub fn draw<R: Rng>(
        &self,
        index: usize,
        offset: usize,
        effort: &DVector<f64>,
        rng: &mut R,
        u: &mut [f64],
    ) -> bool {
        let ne = self.extremes.len();
        if index < ne {
            u.copy_from_slice(&self.extremes[(index + offset) % ne]);
            return true;
        }
        for (k, uk) in u.iter_mut().enumerate() {
            let r: f64 = rng.random_range(-1.0..=1.0);
            // The outer FACE_SHARE of [-1, 1] on each side maps to the face itself.
            let v = (r / (1.0 - FACE_SHARE)).clamp(-1.0, 1.0);
            *uk = v * effort[k] - self.centre[k];
        }
        self.pull(u)
    }

    /// `u` holds `v - u_c`; replaces it by `u_c + t (v - u_c)` with the largest `t <= 1` that
    /// keeps every row (`K u <= k0`). `false` for a non-finite row.
    #[inline]
    fn pull(&self, u: &mut [f64]) -> bool {
        let nu = u.len();
        let mut t = 1.0f64;
        for (row, slack) in self.rows.chunks_exact(nu).zip(&self.slack) {
            // `K_r (v - u_c)` from its first product (the sum's `-0.0` start adds nothing).
            let a = (1..nu).fold(row[0] * u[0], |a, c| a + row[c] * u[c]);
            if a > 0.0 {
                t = t.min(slack / a);
            }
        }
        for (uk, ck) in u.iter_mut().zip(&self.centre) {
            *uk = ck + t * *uk;
        }
        t.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reachability::step::MapBuilder;

    /// Draco at its balanced start, its sole, the body's (x, z) and the effort limits.
    struct DracoScene {
        model: Model,
        contacts: Vec<robots::Contact>,
        output: OutputMap,
        x0: DVector<f64>,
        effort: DVector<f64>,
    }

    impl DracoScene {
        fn new() -> Self {
            let model = fixtures::draco::model();
            let q = fixtures::draco::q_balanced();
            let effort = model.effort_limits();
            Self {
                contacts: fixtures::draco::sole_at(&model, &q),
                output: OutputMap::FramePosition {
                    frame: model.frame_id(fixtures::draco::BODY).unwrap(),
                    axes: vec![0, 2],
                },
                x0: fixtures::draco::at_rest(&q),
                effort,
                model,
            }
        }

        /// The start with every joint moving, `speed` on alternate joints (`-speed / 2` on the
        /// others, which ones set by `j`): toward its limits.
        fn moving(&self, j: usize, speed: f64) -> DVector<f64> {
            let mut x = self.x0.clone();
            for i in 0..6 {
                x[6 + i] = speed * if (i + j).is_multiple_of(2) { 1.0 } else { -0.5 };
            }
            x
        }
    }

    /// The extremes as they were first computed (issue 27): a cold Goldfarb-Idnani projection
    /// of each far point onto every finite row of the map, clamped and pulled.
    fn cold_extremes(
        map: &StateMap,
        inputs: &FeasibleInputs,
        b: &DMatrix<f64>,
        effort: &DVector<f64>,
        directions: &[Vec<f64>],
    ) -> Vec<Option<Vec<f64>>> {
        let (k, bound) = finite_rows(map);
        let h = DMatrix::from_diagonal(&effort.map(|e| 1.0 / (e * e)));
        let w_inv = effort.map(|e| e * e);
        let uc = DVector::from_column_slice(&inputs.centre);
        directions
            .iter()
            .map(|d| {
                let c = b.tr_mul(&DVector::from_column_slice(d));
                let wc = c.component_mul(&w_inv);
                let far = &uc + &wc * (EXTREME_REACH / c.dot(&wc).sqrt());
                let qp =
                    QpProblem::with_inequalities(h.clone(), -(&h * far), k.clone(), bound.clone())
                        .unwrap();
                let mut solver = GoldfarbIdnani::new(GoldfarbIdnaniSettings::default());
                let mut sol = QpSolution::with_dims(effort.len(), 0, 0);
                solver.solve_into(&qp, &mut sol).unwrap();
                (sol.status == QpStatus::Optimal).then(|| {
                    let mut u: Vec<f64> = sol
                        .x
                        .iter()
                        .zip(&inputs.centre)
                        .zip(effort.iter())
                        .map(|((x, c), e)| x.clamp(-e, *e) - c)
                        .collect();
                    inputs.pull(&mut u);
                    u
                })
            })
            .collect()
    }

    #[test]
    fn warm_started_extremes_on_the_binding_rows_are_the_cold_projections() {
        // Draco from its balanced start and from states moving toward its limits: the extremes
        // (warm-started, on the box and the rows that can bind) equal the cold projections onto
        // every finite row to 1e-9 of each limit, and a build without extremes has the same
        // centre and rows.
        let scene = DracoScene::new();
        let (m, contacts, output, effort) =
            (&scene.model, &scene.contacts, &scene.output, &scene.effort);
        let problem = crate::reachability::ReachProblem {
            model: m,
            contacts,
            output: output.clone(),
        };
        let x0 = &scene.x0;
        let dt = 0.01;
        let mut maps = MapBuilder::new(m, contacts, dt, (0.0, 0.0), 1e-9);
        let mut sb = SamplerBuilder::new(effort, 2, 16);
        let mut data = Data::new(m);
        let settings = crate::reachability::ReachabilitySettings::default();
        let mean = crate::reachability::input_moments(&problem, &settings, x0).0;
        let mut compared = 0;
        for (j, speed) in [0.0, 0.3, -0.6, 1.2].into_iter().enumerate() {
            let x = scene.moving(j, speed);
            let map = maps.build(&x).unwrap();
            let Some(inputs) = sb.build(&map, m, output, &mut data, &mean, dt, true) else {
                continue;
            };
            let bare = sb
                .build(&map, m, output, &mut data, &mean, dt, false)
                .unwrap();
            assert_eq!(bare.centre, inputs.centre);
            assert_eq!((&bare.rows, &bare.slack), (&inputs.rows, &inputs.slack));
            assert!(bare.extremes.is_empty());
            let b = input_output_matrix(&map, m, output, &mut data, dt);
            let cold = cold_extremes(&map, &inputs, &b, effort, &sb.directions);
            let same = |a: &[f64], b: &[f64]| {
                a.iter()
                    .zip(b)
                    .zip(effort.iter())
                    .all(|((x, y), l)| (x - y).abs() <= DUPLICATE * l)
            };
            let mut kept: Vec<Vec<f64>> = Vec::new();
            for u in cold.into_iter().flatten() {
                if !kept.iter().any(|k| same(k, &u)) {
                    kept.push(u);
                }
            }
            let cold = kept;
            assert_eq!(cold.len(), inputs.extremes.len(), "state {j}");
            for (a, c) in inputs.extremes.iter().zip(&cold) {
                for ((x, y), l) in a.iter().zip(c).zip(effort.iter()) {
                    assert!((x - y).abs() <= 1e-9 * l, "state {j}: {a:?} against {c:?}");
                }
                compared += 1;
            }
        }
        assert!(compared >= 16, "{compared} extremes compared");
    }

    #[test]
    fn nearest_admissible_is_admissible_and_no_farther_than_any_feasible_input() {
        // Draco from its balanced start and from moving states: for targets across (and past)
        // the torque box, the nearest admissible input passes the map's check, an admissible
        // target comes back unchanged, and no feasible input the sampler knows (the centre, the
        // extremes) is nearer the target in the scaled metric.
        use rand::SeedableRng;
        let scene = DracoScene::new();
        let (m, contacts, output, effort) =
            (&scene.model, &scene.contacts, &scene.output, &scene.effort);
        let dt = 0.01;
        let mut maps = MapBuilder::new(m, contacts, dt, (0.0, 0.0), 1e-9);
        let mut sb = SamplerBuilder::new(effort, 2, 16);
        let mut data = Data::new(m);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let distance = |a: &[f64], b: &[f64]| -> f64 {
            a.iter()
                .zip(b)
                .zip(effort.iter())
                .map(|((x, y), e)| ((x - y) / e).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let mut projected = 0;
        for (j, speed) in [0.0, 0.3, -0.6].into_iter().enumerate() {
            let x = scene.moving(j, speed);
            let map = maps.build(&x).unwrap();
            let mean = DVector::zeros(m.nu());
            let inputs = sb
                .build(&map, m, output, &mut data, &mean, dt, true)
                .unwrap();
            let centre = DVector::from_column_slice(&inputs.centre);
            assert_eq!(sb.nearest_admissible(&map, &centre).unwrap(), inputs.centre);
            for _ in 0..50 {
                let target = DVector::from_iterator(
                    m.nu(),
                    effort.iter().map(|e| rng.random_range(-1.5..=1.5) * e),
                );
                let u = sb.nearest_admissible(&map, &target).unwrap();
                assert!(map.admissible(&u));
                let d = distance(&u, target.as_slice());
                for other in std::iter::once(&inputs.centre).chain(&inputs.extremes) {
                    assert!(d <= distance(other, target.as_slice()) + 1e-9);
                }
                projected += usize::from(!map.admissible(target.as_slice()));
            }
        }
        // Most targets were outside the admissible set, so the projection did the work.
        assert!(projected > 75, "{projected} of 150 targets projected");
    }

    #[test]
    fn output_directions_are_unit_and_spread() {
        for (ny, n) in [(2, 16), (3, 16), (1, 4)] {
            let d = output_directions(ny, n);
            assert!(!d.is_empty());
            for v in &d {
                let norm: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                assert!((norm - 1.0).abs() < 1e-12, "{v:?}");
            }
            // Spread: the mean direction is near zero.
            let mean: Vec<f64> = (0..ny)
                .map(|i| d.iter().map(|v| v[i]).sum::<f64>() / d.len() as f64)
                .collect();
            assert!(mean.iter().all(|m| m.abs() < 0.1), "{ny}: {mean:?}");
        }
    }
}
