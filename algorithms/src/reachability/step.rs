//! One propagation step (eqs. 30-31): the per-state affine map of the input.

use nalgebra::{DMatrix, DVector};
use robots::contact::contact_dim;
use robots::{Contact, Data, Model};

use crate::srs::{Feasibility, Limits, SrsSettings};

/// The affine maps of one state `x_k` (see the module docs of [`super`]):
/// `F_c = G u + f0`, `qdd = Q u + qdd0`, and the inequality rows `K u <= k` (torque limits,
/// CWC, next-state joint position and velocity limits).
#[derive(Debug, Clone)]
pub struct StateMap {
    pub q: DVector<f64>,
    pub qd: DVector<f64>,
    pub g: DMatrix<f64>,
    pub f0: DVector<f64>,
    pub qdd_u: DMatrix<f64>,
    pub qdd0: DVector<f64>,
    pub k: DMatrix<f64>,
    pub k0: DVector<f64>,
    /// The per-row slack `tol (1 + |k0|)`, added to `k0` (infinite rows stay infinite).
    pub k_bound: Vec<f64>,
}

/// Why a state has no map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapFailure {
    /// `M(q)` is not positive definite.
    MassMatrix,
    /// `J_c M^-1 J_c^T` is singular (redundant contacts): `F_c` is not unique.
    ContactInertia,
}

/// Builds [`StateMap`]s, reusing the eq. 14 kernel of the SRS ([`Feasibility::fill`]).
pub struct MapBuilder<'a> {
    model: &'a Model,
    contacts: &'a [Contact],
    limits: Limits,
    srs: SrsSettings,
    feas: Feasibility,
    data: Data<f64>,
    tol: f64,
}

impl<'a> MapBuilder<'a> {
    pub fn new(
        model: &'a Model,
        contacts: &'a [Contact],
        dt: f64,
        baumgarte: (f64, f64),
        constraint_tolerance: f64,
    ) -> Self {
        let srs = SrsSettings {
            dt,
            baumgarte_omega: baumgarte.0,
            baumgarte_zeta: baumgarte.1,
            ..SrsSettings::default()
        };
        let limits = Limits::new(model, srs.alpha);
        let feas = Feasibility::new(model, contacts, &limits, &srs);
        Self {
            model,
            contacts,
            limits,
            srs,
            feas,
            data: Data::new(model),
            tol: constraint_tolerance,
        }
    }

    /// The map of state `x = [q; qd]`.
    pub fn build(&mut self, x: &DVector<f64>) -> Result<StateMap, MapFailure> {
        let m = self.model;
        let (nq, nv, nu) = (m.nq(), m.nv(), m.nu());
        let nc = contact_dim(self.contacts);
        if !self
            .feas
            .fill(m, self.contacts, &mut self.data, &self.limits, x, &self.srs)
        {
            return Err(MapFailure::MassMatrix);
        }
        let f = &self.feas;
        // y = [u; F_c] = E u + e with F_c = G u + f0 from A_eq y = b_eq.
        let (g, f0) = if nc == 0 {
            (DMatrix::zeros(0, nu), DVector::zeros(0))
        } else {
            let a = f.a_eq.columns(nu, nc).into_owned();
            let chol = a.cholesky().ok_or(MapFailure::ContactInertia)?;
            let b = f.a_eq.columns(0, nu).into_owned();
            (-chol.solve(&b), chol.solve(&f.b_eq))
        };
        let (p_u, p_f) = (f.p.columns(0, nu), f.p.columns(nu, nc));
        let qdd_u = p_u + p_f * &g;
        let qdd0 = p_f * &f0 + &f.c;
        let (a_u, a_f) = (f.a_in.columns(0, nu), f.a_in.columns(nu, nc));
        let k = a_u + a_f * &g;
        let k0 = &f.b_in - a_f * &f0;
        let k_bound = k0.iter().map(|v| v + self.tol * (1.0 + v.abs())).collect();
        Ok(StateMap {
            q: x.rows(0, nq).into_owned(),
            qd: x.rows(nq, nv).into_owned(),
            g,
            f0,
            qdd_u,
            qdd0,
            k,
            k0,
            k_bound,
        })
    }
}

impl StateMap {
    /// Whether `u` passes every inequality row (`K u <= k0` with slack).
    #[inline]
    pub fn admissible(&self, u: &[f64]) -> bool {
        let (m, nu) = (self.k.nrows(), self.k.ncols());
        let ks = self.k.as_slice();
        for r in 0..m {
            let mut v = 0.0;
            for (c, uc) in u.iter().enumerate().take(nu) {
                v += ks[c * m + r] * uc;
            }
            // A NaN row (or bound) fails the check, as a violated one does.
            if !matches!(
                v.partial_cmp(&self.k_bound[r]),
                Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
            ) {
                return false;
            }
        }
        true
    }

    /// The next state of semi-implicit Euler for input `u`, into `q_next` and `qd_next`.
    /// `qdd = qdd0 + sum_c Q_c u_c` is accumulated column by column of the column-major `Q`
    /// (the sum of each row in the order `c = 0, 1, ...`, as a row-wise dot product would
    /// take it), into `qd_next`, which holds the accelerations until it is overwritten.
    #[inline(always)]
    pub fn next_state(&self, u: &[f64], dt: f64, q_next: &mut [f64], qd_next: &mut [f64]) {
        let nv = self.qd.len();
        let (q_next, qd_next) = (&mut q_next[..nv], &mut qd_next[..nv]);
        let (qdd0, qs) = (&self.qdd0.as_slice()[..nv], self.qdd_u.as_slice());
        // The first column with `qdd0` (no separate copy: it would be a call to `memcpy`).
        let Some((u0, rest)) = u.split_first() else {
            qd_next.copy_from_slice(qdd0);
            return self.integrate(dt, q_next, qd_next);
        };
        for ((a, a0), k) in qd_next.iter_mut().zip(qdd0).zip(&qs[..nv]) {
            *a = a0 + k * u0;
        }
        for (c, uc) in rest.iter().enumerate() {
            let column = &qs[(c + 1) * nv..(c + 2) * nv];
            for (a, k) in qd_next.iter_mut().zip(column) {
                *a += k * uc;
            }
        }
        self.integrate(dt, q_next, qd_next);
    }

    /// Semi-implicit Euler from the accelerations in `qd_next`.
    #[inline(always)]
    fn integrate(&self, dt: f64, q_next: &mut [f64], qd_next: &mut [f64]) {
        let nv = self.qd.len();
        let (q, qd) = (&self.q.as_slice()[..nv], &self.qd.as_slice()[..nv]);
        for i in 0..nv {
            let v = qd[i] + dt * qd_next[i];
            qd_next[i] = v;
            q_next[i] = q[i] + dt * v;
        }
    }

    /// `F_c` for input `u`.
    pub fn wrench(&self, u: &[f64]) -> DVector<f64> {
        &self.g * DVector::from_column_slice(u) + &self.f0
    }
}
