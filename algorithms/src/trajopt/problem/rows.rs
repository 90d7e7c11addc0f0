//! The constraint values: the interval rows (the discrete dynamics of eq. 36b and the wrench
//! cone of eq. 36d), the knot rows (contact eq. 36c, obstacles), the rest end and the terminal
//! velocity.

use super::*;

impl<'a> SegmentProblem<'a> {
    /// Dynamics defect and cone rows of one interval, on any scalar, and `phi(q_k)`.
    /// `z = [q_k, qd_k, u_k, F_k, qd_{k+1}]`. The defect is evaluated as
    /// `dt (rnea(q_k, qd_k, (qd_{k+1} - qd_k) / dt) - S^T u_k - J_c^T F_k)`, which equals
    /// `M(q_k) (qd_{k+1} - qd_k) + dt (b - S^T u_k - J_c^T F_k)` (one recursive pass instead of
    /// `M` and `b`).
    pub(super) fn interval_rows<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        l: &Layout,
        dt: f64,
        z: &DVector<T>,
    ) -> (DVector<T>, DVector<T>) {
        let nv = l.nv;
        let q = z.rows(0, nv).into_owned();
        let qd = z.rows(nv, nv).into_owned();
        let u = z.rows(2 * nv, l.nu).into_owned();
        let f = z.rows(2 * nv + l.nu, l.nc).into_owned();
        let qd1 = z.rows(l.stride(), nv).into_owned();
        let dtt = T::from_f64(dt).unwrap();
        let qdd = (qd1 - &qd) / dtt;
        let id = rnea(model, data, &q, &qd, &qdd).clone();
        // rnea left the kinematics of q in data.
        let (phi, jc, w) = placed_contact_kinematics(model, data, contacts);
        let tau = robots::discrete::actuation(model, &u) + jc.transpose() * &f;
        let defect = (id - tau) * dtt;
        let cone = w * f;
        let mut out = DVector::zeros(nv + l.nw);
        out.rows_mut(0, nv).copy_from(&defect);
        out.rows_mut(nv, l.nw).copy_from(&cone);
        (out, phi)
    }

    /// [`Self::interval_rows`] in `f64` into `out` (dynamics defects, then cone rows), on the
    /// scratch of `self` (no allocation); leaves the kinematics of `q_k` in `self.data`.
    pub(super) fn interval_rows_f64(&mut self, x: &[f64], k: usize, out: &mut [f64]) {
        let l = self.layout;
        let (nv, nc, dt) = (l.nv, l.nc, self.dt);
        let (model, contacts) = (self.model, &self.contacts[..]);
        let RowScratch {
            q,
            qd,
            qdd,
            jac,
            local,
            to_local,
            cone,
            tau,
        } = &mut self.rows;
        q.copy_from_slice(&x[l.q(k)..l.q(k) + nv]);
        qd.copy_from_slice(&x[l.qd(k)..l.qd(k) + nv]);
        for i in 0..nv {
            qdd[i] = (x[l.qd(k + 1) + i] - qd[i]) / dt;
        }
        let data = &mut self.data;
        rnea(model, data, q, qd, qdd);
        tau.fill(0.0);
        for (a, &j) in model.actuated.iter().enumerate() {
            tau[j] = x[l.u(k) + a];
        }
        let f = &x[l.f(k)..l.f(k) + nc];
        let (mut row, mut wrow) = (0, 0);
        for (((c, local), to_local), cone) in contacts
            .iter()
            .zip(local.iter())
            .zip(to_local.iter_mut())
            .zip(cone.iter_mut())
        {
            frame_jacobian(model, data, c.frame, jac);
            let rows = c.rows();
            for i in 0..nv {
                for (m, &r) in rows.iter().enumerate() {
                    tau[i] += jac[(r, i)] * f[row + m];
                }
            }
            let rot = frame_placement(model, data, c.frame).rotation;
            c.cone
                .world_matrix_into(local, &rot, to_local, &mut cone.as_view_mut());
            for r in 0..local.nrows() {
                let mut v = 0.0;
                for m in 0..c.dim() {
                    v += cone[(r, m)] * f[row + m];
                }
                out[nv + wrow + r] = v;
            }
            row += c.dim();
            wrow += local.nrows();
        }
        for i in 0..nv {
            out[i] = (data.tau[i] - tau[i]) * dt;
        }
    }

    /// The knot rows `[phi(q); g_o(f_y(q))]` into `out`, at the kinematics in `self.data`.
    pub(super) fn placed_knot_rows(&mut self, out: &mut [f64]) {
        let (model, data) = (self.model, &self.data);
        let mut row = 0;
        for c in &self.contacts {
            let mut view =
                nalgebra::DVectorViewMut::from_slice(&mut out[row..row + c.dim()], c.dim());
            c.pose_error_into(model, data, &mut view);
            row += c.dim();
        }
        let y = placed_output(model, data, self.output);
        for (i, o) in self.obstacles.iter().enumerate() {
            out[row + i] = o.value(&y);
        }
    }

    /// `dt lambda_d^T rnea(q, qd, (qd1 - qd) / dt)`.
    pub(super) fn inertial<T: Real>(
        model: &Model,
        data: &mut Data<T>,
        dt: f64,
        lam_d: &[f64],
        q: &DVector<T>,
        qd: &DVector<T>,
        qd1: &DVector<T>,
    ) -> T {
        let dtt = T::from_f64(dt).unwrap();
        let qdd = (qd1 - qd) / dtt;
        dot(lam_d, rnea(model, data, q, qd, &qdd)) * dtt
    }

    /// `[q_k, qd_k, u_k, F_k, qd_{k+1}]` from the decision vector.
    pub(super) fn dyn_local(l: &Layout, x: &[f64], k: usize) -> DVector<f64> {
        let (a, b) = (l.q(k), l.qd(k + 1));
        DVector::from_iterator(
            l.stride() + l.nv,
            x[a..a + l.stride()].iter().chain(&x[b..b + l.nv]).copied(),
        )
    }

    pub(super) fn q_at(&self, x: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&x[self.layout.q(k)..self.layout.q(k) + self.layout.nv])
    }

    /// The knot rows of a knot: `[phi(q); g_o(f_y(q))]`.
    pub(super) fn knot_values<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &mut Data<T>,
        q: &DVector<T>,
    ) -> DVector<T> {
        forward_kinematics(model, data, q);
        let nc = contact_dim(contacts);
        let mut out = DVector::zeros(nc + obstacles.len());
        let mut row = 0;
        for c in contacts {
            c.pose_error_into(model, data, &mut out.rows_mut(row, c.dim()));
            row += c.dim();
        }
        let y = placed_output(model, data, output);
        for (i, o) in obstacles.iter().enumerate() {
            out[nc + i] = o.value(&y);
        }
        out
    }

    /// The rest-end rows at `q_N`: `[S^T u_N + J_c(q)^T F_N - g(q); W_c(q) F_N]`.
    pub(super) fn rest_rows<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        q: &DVector<T>,
        u: &[f64],
        f: &[f64],
    ) -> DVector<T> {
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let (_, jc, w) = contact_kinematics(model, data, contacts, q);
        let zero = DVector::zeros(q.len());
        let g = rnea(model, data, q, &zero, &zero).clone();
        let fl = lift(f);
        let eq = robots::discrete::actuation(model, &lift(u)) + jc.transpose() * &fl - g;
        let cone = w * fl;
        let mut out = DVector::zeros(eq.len() + cone.len());
        out.rows_mut(0, eq.len()).copy_from(&eq);
        out.rows_mut(eq.len(), cone.len()).copy_from(&cone);
        out
    }

    pub(super) fn terminal_velocity_rows<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        nv: usize,
        z: &DVector<T>,
    ) -> DVector<T> {
        let q = z.rows(0, nv).into_owned();
        let qd = z.rows(nv, nv).into_owned();
        let (_, jc, _) = contact_kinematics(model, data, contacts, &q);
        jc * qd
    }
}
