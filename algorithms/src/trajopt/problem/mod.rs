//! The direct transcription of eq. 36 for one segment, as an [`NlpProblem`].

// Index loops mirror the block layout of the transcription.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use robots::analytic::{
    cone_derivative, cone_derivative_contracted, contact_wrench, frame_wrench_derivative,
    frame_wrench_derivative_contracted, rnea_derivatives, rnea_derivatives_contracted,
    DerivativeData,
};
use robots::contact::{contact_dim, Contact};
use robots::dynamics::{
    crba, forward_kinematics, frame_jacobian, frame_jacobian_from_q, frame_placement,
    place_frame_chain, rnea, Data,
};
use robots::spatial::{log3, skew, Real};
use robots::Model;

use num_dual::HyperDual64;
use rayon::prelude::*;
use std::sync::Mutex;

use super::ad::{hessian_pairs, jacobian_columns, narrow_is_cheaper, DualJ, DualNarrow};
use super::obstacles::{smooth_obstacles, SmoothObstacle};
use super::{
    DynamicsDerivatives, EndCondition, GoalShape, Margins, OutputMap, TrajoptError, TrajoptSettings,
};
use crate::nlp::{NlpProblem, SparsityPattern};
use crate::waypoints::Obstacle;

mod analytic;
mod autodiff;
mod kinematics;
mod layout;
mod nlp_problem;
mod objective;
mod rows;
mod sparsity;
mod workspace;

use kinematics::*;
pub(crate) use kinematics::{contact_kinematics, output_value};
pub(crate) use layout::Layout;
use layout::*;
use sparsity::cone_entries;
use workspace::*;

/// One segment of eq. 36: from the fixed start `x_0` toward the output target `y^f`.
///
/// Decision variables: `x_k = [q_k; qd_k]` for `k = 0..=N`, `u_k` and `F_k` for `k < N`, and
/// `u_N`, `F_N` when the segment ends at rest (accelerations are eliminated: `qdd_k =
/// (qd_{k+1} - qd_k) / dt`). Constraints, per interval `k = 0..N-1`, in this order:
///
/// - position defect `q_{k+1} - q_k - dt qd_{k+1} = 0` (`nv` rows);
/// - dynamics defect, in impulse form,
///   `M(q_k) (qd_{k+1} - qd_k) + dt (b(q_k, qd_k) - S^T u_k - J_c(q_k)^T F_k) = 0` (`nv` rows,
///   evaluated as `dt (rnea(q_k, qd_k, (qd_{k+1} - qd_k) / dt) - S^T u_k - J_c^T F_k)`);
/// - the CWC `W_c(q_k) F_k <= 0` (eq. 6);
/// - the knot rows of knot `k + 1`: the contact pose `phi(q_{k+1}) = 0` (`n_c` rows;
///   `phi(q_0) = 0` is checked on the start) and one obstacle row `g_o(f_y(q_{k+1})) >= 0` per
///   obstacle (see `obstacles.rs`);
///
/// then the terminal rows: optionally `J_c(q_N) qd_N = 0` (`n_c` rows, free end only); with
/// the rest end the static equilibrium `S^T u_N + J_c(q_N)^T F_N - g(q_N) = 0` (`nv` rows) and
/// the CWC `W_c(q_N) F_N <= 0`; optionally the terminal output set `|f_y(q_N) - y^f| <= tol`
/// ([`Terminal`]: one row for a ball, `n_y` for a box).
///
/// With the rest end `qd_N = 0` is a pair of equal bounds, so the last position defect reads
/// `q_N = q_{N-1}`: the knot rows of `q_N` would repeat those of `q_{N-1}` (dependent
/// gradients, LICQ fails), so the last interval has none.
pub struct SegmentProblem<'a> {
    model: &'a Model,
    /// The contacts with the planning cones of [`TrajoptSettings::margins`].
    contacts: Vec<Contact>,
    /// The upper bounds of every cone row (`W_local f_min e_z`, [`Margins::cone_upper_bounds`]).
    cone_upper: Vec<f64>,
    margins: Margins,
    output: &'a OutputMap,
    obstacles: Vec<SmoothObstacle>,
    pub(crate) layout: Layout,
    dt: f64,
    x0: DVector<f64>,
    /// `y^f` of the output cost at every knot (one target, or a window's two: [`Self::windowed`]).
    targets: Vec<DVector<f64>>,
    qy: DVector<f64>,
    qc: DVector<f64>,
    qx: DVector<f64>,
    qv: DVector<f64>,
    /// `Q_r`, the wrench-rate weight, and whether it has a nonzero entry.
    qr: DVector<f64>,
    rate: bool,
    /// The last wrench of the previous segment of a staged plan (the join term of `Q_r`).
    previous_wrench: Option<DVector<f64>>,
    terminal_velocity: bool,
    /// The output sets `|f_y(q_k) - y| <= tol` (a ball or a box) and their knots `k`, whose rows
    /// follow the other terminal rows in this order: the terminal set at knot `N`, if any, and a
    /// window's hand-over set at its knot ([`Self::windowed`]). At most one per knot.
    output_sets: Vec<(usize, Terminal)>,
    /// Analytic dynamics derivatives (or dual numbers through the dynamics).
    analytic: bool,
    guess: Vec<f64>,
    pattern: SparsityPattern,
    hess_pattern: SparsityPattern,
    /// Local indices (in `[q_k, qd_k, u_k, F_k, qd_{k+1}]`) of the Hessian row blocks of an
    /// interval: `[q_k, qd_k, F_k, qd_{k+1}]` against `q_k`, and `qd_k` against itself.
    hess_rows: Vec<usize>,
    q_local: Vec<usize>,
    /// The `q` columns that the dynamics and cone rows' Lagrangian gradient depends on: all but
    /// the world translations ([`Model::is_world_translation`]), whose Hessian columns of
    /// those rows are zero.
    dynamics_q_columns: Vec<usize>,
    /// The number of Jacobian entries of an interval without and with knot rows, and the
    /// number of Hessian entries of an interval.
    jac_per_interval: usize,
    jac_per_knot: usize,
    hess_per_interval: usize,
    /// Scratch of the serial evaluations (the parallel ones have a [`Workspace`] per task).
    jac_buf: DMatrix<f64>,
    data: Data<f64>,
    jdata: Data<DualJ>,
    rows: RowScratch,
    /// Workspaces kept between evaluations (one per parallel task), so that the scratch is
    /// allocated once per problem, not once per task and call.
    pool: Mutex<Vec<Workspace>>,
}

impl<'a> SegmentProblem<'a> {
    /// Fills the first entries of `values`, `len(k)` for interval `k`, with `fill(ws, k,
    /// entries)` in parallel (at least [`MIN_KNOTS_PER_TASK`] intervals and one workspace per
    /// task); returns the entries after them (the last knot's).
    fn per_interval<'v>(
        &self,
        values: &'v mut [f64],
        len: impl Fn(usize) -> usize,
        fill: impl Fn(&mut Workspace, usize, &mut [f64]) + Sync + Send,
    ) -> &'v mut [f64] {
        let mut chunks = Vec::with_capacity(self.layout.n);
        let mut rest = values;
        for k in 0..self.layout.n {
            let (a, b) = std::mem::take(&mut rest).split_at_mut(len(k));
            chunks.push(a);
            rest = b;
        }
        let model = self.model;
        chunks
            .into_par_iter()
            .enumerate()
            .with_min_len(MIN_KNOTS_PER_TASK)
            .for_each_init(
                || Pooled::take(&self.pool, model),
                |ws, (k, out)| fill(ws.get(), k, out),
            );
        rest
    }

    /// Builds the transcription. `x0 = [q_0; qd_0]`, `target = y^f`; `guess` is a full decision
    /// vector (see [`super::initial_guess`]), `obstacles` the rows of `obstacles.rs`. Dimensions
    /// are checked by the caller ([`super::solve_segment`]).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_rows(
        model: &'a Model,
        contacts: &[Contact],
        output: &'a OutputMap,
        obstacles: Vec<SmoothObstacle>,
        x0: &DVector<f64>,
        target: &DVector<f64>,
        settings: &TrajoptSettings,
        guess: Vec<f64>,
    ) -> Self {
        let nv = model.nv();
        let nc = contact_dim(contacts);
        let nw = contacts.iter().map(|c| c.cone.num_rows()).sum();
        let margins = settings.margins.clone();
        let contacts = margins.planning_contacts(contacts);
        let qr = settings.q_wrench_rate.diagonal(nc);
        let layout = Layout {
            n: settings.knots,
            nv,
            nu: model.nu(),
            nc,
            nw,
            ny: output.axes.len(),
            no: obstacles.len(),
            rest: settings.end == EndCondition::Rest,
        };
        let mut p = Self {
            model,
            cone_upper: margins.cone_upper_bounds(&contacts),
            rows: RowScratch::new(model, &contacts),
            contacts,
            margins,
            output,
            obstacles,
            layout,
            dt: settings.dt,
            x0: x0.clone(),
            targets: vec![target.clone(); settings.knots + 1],
            qy: settings.q_y.diagonal(layout.ny),
            qc: settings.q_c.diagonal(nc),
            qx: settings.q_x.diagonal(2 * nv),
            qv: settings.q_v.diagonal(nv),
            rate: qr.iter().any(|&w| w != 0.0),
            qr,
            previous_wrench: None,
            terminal_velocity: settings.contact.terminal_velocity && !layout.rest,
            output_sets: settings
                .terminal_tolerance
                .map(|tolerance| {
                    let terminal = Terminal {
                        shape: settings.goal_shape,
                        tolerance,
                        target: target.clone(),
                    };
                    (settings.knots, terminal)
                })
                .into_iter()
                .collect(),
            analytic: settings.dynamics_derivatives == DynamicsDerivatives::Analytic,
            guess,
            pattern: SparsityPattern::new(),
            hess_pattern: SparsityPattern::new(),
            hess_rows: (0..2 * nv)
                .chain(2 * nv + layout.nu..layout.stride() + nv)
                .collect(),
            q_local: (0..nv).collect(),
            dynamics_q_columns: (0..nv)
                .filter(|&j| !model.is_world_translation(j))
                .collect(),
            jac_per_interval: 0,
            jac_per_knot: layout.knot_rows() * nv,
            hess_per_interval: 0,
            jac_buf: DMatrix::zeros(0, 0),
            data: Data::new(model),
            jdata: Data::new(model),
            pool: Mutex::new(Vec::new()),
        };
        p.build_patterns();
        p
    }

    /// The Jacobian and Hessian patterns and the entry counts per interval.
    fn build_patterns(&mut self) {
        let layout = self.layout;
        self.pattern = self.build_pattern();
        self.hess_pattern = self.build_hessian_pattern();
        let (j_last, h_last) = self.last_knot_entries();
        let knot_entries =
            (0..layout.n).filter(|&k| layout.has_knot_rows(k)).count() * self.jac_per_knot;
        self.jac_per_interval = (self.pattern.nnz() - j_last - knot_entries) / layout.n;
        let pairs = (0..layout.n).filter(|&k| self.wrench_pair(k)).count() * layout.nc;
        self.hess_per_interval = (self.hess_pattern.nnz() - h_last - pairs) / layout.n;
    }

    /// A receding-horizon window of a staged plan with moving hand-overs (see
    /// [`super::Handover::Moving`]): the knots `0..=m` aim at `waypoint` (the output cost's
    /// target) and knot `m` must lie in its set, `|f_y(q_m) - waypoint| <= tolerance` (rows after
    /// the terminal rows); the knots after `m` keep the problem's own target, the next waypoint.
    pub(crate) fn windowed(
        mut self,
        m: usize,
        waypoint: &DVector<f64>,
        shape: GoalShape,
        tolerance: f64,
    ) -> Self {
        for t in &mut self.targets[..=m] {
            t.clone_from(waypoint);
        }
        let set = Terminal {
            shape,
            tolerance,
            target: waypoint.clone(),
        };
        self.output_sets.push((m, set));
        self.build_patterns();
        self
    }

    /// The same problem with the join term `(F_0 - F_prev)^T Q_r (F_0 - F_prev)` to the last
    /// wrench of the previous segment (a staged plan's hand-over).
    pub fn after_wrench(mut self, previous: Option<&DVector<f64>>) -> Self {
        self.previous_wrench = previous.cloned();
        self
    }

    /// The transcription with the rows of `obstacles` under `settings.obstacles`; `Err` for an
    /// obstacle whose dimension is not the output's.
    #[allow(clippy::too_many_arguments)]
    pub fn with_obstacles(
        model: &'a Model,
        contacts: &[Contact],
        output: &'a OutputMap,
        obstacles: &[Obstacle],
        x0: &DVector<f64>,
        target: &DVector<f64>,
        settings: &TrajoptSettings,
        guess: Vec<f64>,
    ) -> Result<Self, TrajoptError> {
        let rows = smooth_obstacles(obstacles, &settings.obstacles, output.axes.len())
            .map_err(TrajoptError::Settings)?;
        Ok(Self::from_rows(
            model, contacts, output, rows, x0, target, settings, guess,
        ))
    }

    /// The transcription without obstacles.
    pub fn new(
        model: &'a Model,
        contacts: &[Contact],
        output: &'a OutputMap,
        x0: &DVector<f64>,
        target: &DVector<f64>,
        settings: &TrajoptSettings,
        guess: Vec<f64>,
    ) -> Self {
        Self::from_rows(
            model,
            contacts,
            output,
            Vec::new(),
            x0,
            target,
            settings,
            guess,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robots::{load_robot, RobotRequest, WrenchCone};

    /// The allocation-free `f64` constraint evaluation against the generic rows (those the
    /// autodiff path differentiates), on Draco (planar contact, an obstacle, free and rest
    /// ends) and Valkyrie (two 6-D soles), at a point off the guess.
    #[test]
    fn f64_constraints_equal_the_generic_rows() {
        use fixtures::{draco as d, valkyrie as v};
        let draco = load_robot(&RobotRequest::named(d::NAME)).unwrap();
        let valkyrie = load_robot(&RobotRequest::named(v::NAME)).unwrap();
        let q_d = DVector::from_row_slice(&d::Q_INIT);
        let q_v = valkyrie.random_configuration(|lo, hi| 0.5 * (lo + hi) + 0.1 * (hi - lo));
        // The fixtures' cones, built here: this crate's own test build does not share their
        // types (fixtures/src/lib.rs).
        let planar = WrenchCone::Planar {
            friction: d::FRICTION,
            half_length: d::HALF_LENGTH,
        };
        let rectangle = WrenchCone::Rectangle {
            friction: v::FRICTION,
            half_length: v::HALF_LENGTH,
            half_width: v::HALF_WIDTH,
        };
        let c_d = vec![Contact::at_configuration(&draco, d::SOLE, planar, &q_d).unwrap()];
        let c_v: Vec<Contact> = v::SOLES
            .iter()
            .map(|f| Contact::at_configuration(&valkyrie, f, rectangle, &q_v).unwrap())
            .collect();
        let o_d = OutputMap {
            frame: draco.frame_id("body").unwrap(),
            axes: vec![0, 2],
        };
        let o_v = OutputMap {
            frame: valkyrie.frame_id("leftPalm").unwrap(),
            axes: vec![0, 1, 2],
        };
        let obstacle = Obstacle::Box {
            name: "box".into(),
            min: vec![-0.3, 0.2],
            max: vec![0.3, 0.4],
        };
        let cases = [
            (
                &draco,
                &c_d,
                &o_d,
                &q_d,
                vec![obstacle.clone()],
                EndCondition::Free,
            ),
            (&draco, &c_d, &o_d, &q_d, vec![obstacle], EndCondition::Rest),
            (&valkyrie, &c_v, &o_v, &q_v, vec![], EndCondition::Rest),
        ];
        for (model, contacts, output, q0, obstacles, end) in cases {
            let nv = model.nv();
            let mut x0 = DVector::zeros(2 * nv);
            x0.rows_mut(0, nv).copy_from(q0);
            let target = output.value(model, q0);
            let settings = TrajoptSettings {
                knots: 4,
                end,
                terminal_tolerance: Some(1e-3),
                ..TrajoptSettings::default()
            };
            let guess =
                super::super::initial_guess(model, contacts, output, &x0, &target, &settings);
            let mut p = SegmentProblem::with_obstacles(
                model, contacts, output, &obstacles, &x0, &target, &settings, guess,
            )
            .unwrap();
            let mut x = vec![0.0; p.num_variables()];
            p.initial_point(&mut x);
            for (j, v) in x.iter_mut().enumerate() {
                *v += 0.05 * ((j as f64) * 0.7).sin();
            }
            let mut g = vec![0.0; p.num_constraints()];
            p.constraints(&x, &mut g);
            let l = p.layout;
            let mut data = Data::<f64>::new(model);
            let mut worst: f64 = 0.0;
            for k in 0..l.n {
                let z = SegmentProblem::dyn_local(&l, &x, k);
                let (rows, _) =
                    SegmentProblem::interval_rows(model, contacts, &mut data, &l, p.dt, &z);
                let r0 = k * l.rows_per_step() + nv;
                for (i, v) in rows.iter().enumerate() {
                    worst = worst.max((g[r0 + i] - v).abs() / v.abs().max(1.0));
                }
                if l.has_knot_rows(k) {
                    let q1 = p.q_at(&x, k + 1);
                    let knot = SegmentProblem::knot_values(
                        model,
                        contacts,
                        output,
                        &p.obstacles,
                        &mut data,
                        &q1,
                    );
                    let r = l.knot_row(k + 1);
                    for (i, v) in knot.iter().enumerate() {
                        worst = worst.max((g[r + i] - v).abs() / v.abs().max(1.0));
                    }
                }
            }
            assert!(
                worst < 1e-13,
                "{}: constraints differ by {worst:.2e}",
                model.name
            );
        }
    }
}
