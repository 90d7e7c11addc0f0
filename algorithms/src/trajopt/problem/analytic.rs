//! The analytic derivative path (`analytic: true`): gradients of the rows' Lagrangian from
//! the closed-form derivatives of inverse dynamics and kinematics (`robots::analytic`), and
//! their Jacobian and Hessian entries. Tested against [`super::autodiff`].

use super::*;

impl<'a> SegmentProblem<'a> {
    /// The gradient of `lambda_d^T (dynamics rows) + lambda_w^T (cone rows)` with respect to
    /// `[F_k, qd_{k+1}]`, a function of `q_k` alone: `[W_c(q)^T lambda_w - dt J_c(q) lambda_d;
    /// M(q) lambda_d]`, with `M lambda_d = rnea(q, 0, lambda_d) - rnea(q, 0, 0)`. Its
    /// `q`-Jacobian is the bilinear Hessian block.
    pub(super) fn bilinear_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        dt: f64,
        lam_d: &[f64],
        lam_w: &[f64],
        q: &DVector<T>,
    ) -> DVector<T> {
        let (_, jc, w) = contact_kinematics(model, data, contacts, q);
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let (ld, lw) = (lift(lam_d), lift(lam_w));
        let gf = w.transpose() * lw - jc * &ld * T::from_f64(dt).unwrap();
        let zero = DVector::zeros(q.len());
        let g = rnea(model, data, q, &zero, &zero).clone();
        let gv = rnea(model, data, q, &zero, &ld) - g;
        let mut out = DVector::zeros(gf.len() + gv.len());
        out.rows_mut(0, gf.len()).copy_from(&gf);
        out.rows_mut(gf.len(), gv.len()).copy_from(&gv);
        out
    }

    /// The `qd_k x qd_k` block of `h(qd_k) = dt lambda_d^T rnea(q_k, qd_k, (qd_{k+1} - qd_k) /
    /// dt)`: inverse dynamics is affine in the acceleration and quadratic in the velocity, so
    /// the block is `dt` times the closed-form velocity Hessian of `lambda_d^T rnea`
    /// ([`robots::analytic::velocity_hessian`]), which depends on `q_k` alone.
    pub(super) fn velocity_hessian(
        model: &Model,
        data: &mut Data<f64>,
        dt: f64,
        lam_d: &[f64],
        q: &DVector<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let scaled: Vec<f64> = lam_d.iter().map(|l| l * dt).collect();
        out.resize_mut(q.len(), q.len(), 0.0);
        robots::analytic::velocity_hessian(model, data, q, &scaled, out);
    }

    /// The reference (autodiff path) for [`Self::velocity_hessian`]: the `qd_k x qd_k` block of `h(qd_k) = dt lambda_d^T rnea(q_k, qd_k, (qd_{k+1} - qd_k) /
    /// dt)`. Inverse dynamics of a tree of one-degree-of-freedom joints is a quadratic polynomial
    /// in the velocity and affine in the acceleration, so `h` is quadratic in `qd_k` and its
    /// second differences are exact: `h(v + e_i + e_j) - h(v + e_i) - h(v + e_j) + h(v) = H_ij`
    /// (`i = j` included), `1 + nv + nv (nv + 1) / 2` evaluations in `f64`.
    pub(super) fn velocity_hessian_differences(
        model: &Model,
        data: &mut Data<f64>,
        l: &Layout,
        dt: f64,
        lam_d: &[f64],
        z: &DVector<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let nv = l.nv;
        let q = z.rows(0, nv).into_owned();
        let qd1 = z.rows(l.stride(), nv).into_owned();
        let mut h = |v: &DVector<f64>| -> f64 {
            let qdd = (&qd1 - v) / dt;
            dot(lam_d, rnea(model, data, &q, v, &qdd)) * dt
        };
        let mut v = z.rows(nv, nv).into_owned();
        let h0 = h(&v);
        let hi: Vec<f64> = (0..nv)
            .map(|i| {
                v[i] += 1.0;
                let r = h(&v);
                v[i] -= 1.0;
                r
            })
            .collect();
        out.resize_mut(nv, nv, 0.0);
        for i in 0..nv {
            for j in 0..=i {
                v[i] += 1.0;
                v[j] += 1.0;
                let hij = h(&v);
                v[i] -= 1.0;
                v[j] -= 1.0;
                out[(i, j)] = hij - hi[i] - hi[j] + h0;
                out[(j, i)] = out[(i, j)];
            }
        }
    }

    /// `lambda_phi^T phi(q) + lambda_o^T g_o(f_y(q))`: the knot rows' part of the Lagrangian,
    /// after the forward kinematics of `q` (in `data`); `lambda` holds the knot rows'
    /// multipliers (empty for the start knot, which has none).
    pub(super) fn knot_lagrangian<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &Data<T>,
        lambda: &[f64],
        phi: &DVector<T>,
    ) -> T {
        if lambda.is_empty() {
            return T::zero();
        }
        let nc = contact_dim(contacts);
        let y = placed_output(model, data, output);
        let mut s = dot(&lambda[..nc], phi);
        for (i, o) in obstacles.iter().enumerate() {
            s += o.value(&y) * T::from_f64(lambda[nc + i]).unwrap();
        }
        s
    }

    /// The `q`-Jacobian of the knot rows `[phi(q); g_o(f_y(q))]` (`(n_c + n_o) x nv`, into
    /// `rows`), after the forward kinematics of `q` (in `data`), analytically: the frame
    /// Jacobian's rows for the positions, the rotation error's derivative `d atan2(E_02, E_00)`
    /// (planar) or `J_l^-1(rho)` for `rho = log3(E)`, `E = R R_0^T`, `dE = [w] E` (6-D), and
    /// `grad g_o(y)^T J_y` for the obstacle rows (`J_y` the output frame's position rows).
    /// `jac` is a `6 x nv` scratch.
    pub(super) fn knot_jacobian<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &Data<T>,
        jac: &mut DMatrix<T>,
        rows: &mut DMatrix<T>,
    ) {
        let nv = model.nv();
        let c = |x: f64| T::from_f64(x).unwrap();
        let nc = contact_dim(contacts);
        rows.resize_mut(nc + obstacles.len(), nv, T::zero());
        jac.resize_mut(6, nv, T::zero());
        let mut row = 0;
        for contact in contacts {
            frame_jacobian(model, data, contact.frame, jac);
            let r = frame_placement(model, data, contact.frame).rotation;
            let e = r * contact.target.rotation.map(c).transpose();
            if contact.dim() == 3 {
                // phi = (x, z, atan2(E_02, E_00)).
                let (a, b) = (e[(0, 2)], e[(0, 0)]);
                let den = a * a + b * b;
                for j in 0..nv {
                    let (wy, wz) = (jac[(4, j)], jac[(5, j)]);
                    let da = wy * e[(2, 2)] - wz * e[(1, 2)];
                    let db = wy * e[(2, 0)] - wz * e[(1, 0)];
                    rows[(row, j)] = jac[(0, j)];
                    rows[(row + 1, j)] = jac[(2, j)];
                    rows[(row + 2, j)] = (b * da - a * db) / den;
                }
            } else {
                // phi = (p - p_0, log3(E)); d log3 = J_l^-1(rho) w.
                let rho = log3(&e);
                let theta = rho.norm();
                let jl_inv = if theta < c(1e-6) {
                    // The derivative of log3's first-order branch, (tr(E) I - E^T) / 2.
                    (nalgebra::Matrix3::identity() * e.trace() - e.transpose()) * c(0.5)
                } else {
                    let k = skew(&rho);
                    let beta = T::one() / (theta * theta)
                        - (T::one() + theta.cos()) / (c(2.0) * theta * theta.sin());
                    nalgebra::Matrix3::identity() - k * c(0.5) + k * k * beta
                };
                for j in 0..nv {
                    for i in 0..3 {
                        rows[(row + i, j)] = jac[(i, j)];
                        let mut s = T::zero();
                        for m in 0..3 {
                            s += jl_inv[(i, m)] * jac[(3 + m, j)];
                        }
                        rows[(row + 3 + i, j)] = s;
                    }
                }
            }
            row += contact.dim();
        }
        if !obstacles.is_empty() {
            let y = placed_output(model, data, output);
            frame_jacobian(model, data, output.frame, jac);
            for (o, obstacle) in obstacles.iter().enumerate() {
                let g = obstacle.gradient(&y);
                for j in 0..nv {
                    let mut s = T::zero();
                    for (i, &axis) in output.axes.iter().enumerate() {
                        s += jac[(axis, j)] * g[i];
                    }
                    rows[(nc + o, j)] = s;
                }
            }
        }
    }

    /// The `q`-gradient of [`Self::knot_lagrangian`], `sigma` times the output cost and
    /// `lambda_t^T t(f_y(q))` (the terminal rows `t`, [`Terminal`]; none elsewhere), at `q`
    /// (runs the kinematics): `[J_phi; J_o]^T lambda` ([`Self::knot_jacobian`]) `+ J_y^T
    /// (2 sigma Q_y (y - y^f) + dt/dy^T lambda_t)`, where `J_y` is the output frame's Jacobian
    /// (position rows).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn knot_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &mut Data<T>,
        lambda: &[f64],
        terminal: Option<(&Terminal, &[f64])>,
        sigma: f64,
        target: &DVector<f64>,
        qy: &DVector<f64>,
        q: &DVector<T>,
    ) -> DVector<T> {
        let nv = model.nv();
        let c = |x: f64| T::from_f64(x).unwrap();
        forward_kinematics(model, data, q);
        let mut grad = DVector::zeros(nv);
        let mut jac = DMatrix::zeros(6, nv);
        if !lambda.is_empty() {
            let mut rows = DMatrix::zeros(0, nv);
            Self::knot_jacobian(
                model, contacts, output, obstacles, data, &mut jac, &mut rows,
            );
            for j in 0..nv {
                let mut s = T::zero();
                for (i, &l) in lambda.iter().enumerate() {
                    s += rows[(i, j)] * c(l);
                }
                grad[j] = s;
            }
        }
        let y = placed_output(model, data, output);
        let mut w_y = DVector::from_fn(y.len(), |i, _| {
            (y[i] - c(target[i])) * c(2.0 * sigma * qy[i])
        });
        if let Some((t, lam)) = terminal {
            w_y += t.output_gradient(lam, &y);
        }
        frame_jacobian(model, data, output.frame, &mut jac);
        for j in 0..nv {
            for (i, &axis) in output.axes.iter().enumerate() {
                grad[j] += jac[(axis, j)] * w_y[i];
            }
        }
        grad
    }

    /// The `q_N`-gradient of the rest end's rows in the Lagrangian, `lambda_e^T (S^T u_N +
    /// J_c^T F_N - g(q)) + lambda_w^T W_c(q) F_N`, from the analytic derivatives (`dg/dq` is
    /// `dtau/dq` at rest), plus [`Self::knot_gradient`] of the output cost and the terminal set.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn rest_gradient<T: Real>(
        &self,
        dd: &mut DerivativeData<T>,
        data: &mut Data<T>,
        lam_e: &[f64],
        lam_w: &[f64],
        lam_y: Option<(&Terminal, &[f64])>,
        sigma: f64,
        f: &[f64],
        q: &DVector<T>,
    ) -> DVector<T> {
        let (model, contacts) = (self.model, &self.contacts[..]);
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let zero = DVector::zeros(model.nv());
        rnea_derivatives(model, dd, q, &zero, &zero);
        let (_, w) = placed_contact_jacobians(model, &dd.kinematics, contacts);
        let mut d_q = -dd.dtau_dq.clone();
        let mut cone = DMatrix::zeros(w.nrows(), model.nv());
        let fl = lift(f);
        wrench_derivatives(
            model,
            contacts,
            dd,
            &w,
            fl.as_slice(),
            T::one(),
            &mut d_q,
            &mut cone,
        );
        d_q.tr_mul(&lift(lam_e))
            + cone.tr_mul(&lift(lam_w))
            + Self::knot_gradient(
                model,
                contacts,
                self.output,
                &self.obstacles,
                data,
                &[],
                lam_y,
                sigma,
                &self.targets[self.layout.n],
                &self.qy,
                q,
            )
    }

    /// The gradient of `lambda_e^T (equilibrium rows) + lambda_w^T (cone rows)` with respect
    /// to `F_N`: `J_c(q) lambda_e + W_c(q)^T lambda_w`, a function of `q_N` alone.
    pub(super) fn rest_wrench_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        lam_e: &[f64],
        lam_w: &[f64],
        q: &DVector<T>,
    ) -> DVector<T> {
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let (_, jc, w) = contact_kinematics(model, data, contacts, q);
        jc * lift(lam_e) + w.transpose() * lift(lam_w)
    }

    /// `G(q_k, qd_k)`: the gradient of the interval's dynamics and cone rows' part of the
    /// Lagrangian, `dt lambda_d^T (rnea(q, qd, (qd_{k+1} - qd) / dt) - J_c(q)^T F) +
    /// lambda_w^T W_c(q) F`, with respect to `[q_k, qd_k, F_k, qd_{k+1}]`, from the analytic
    /// derivatives (on any scalar, so that its Jacobian by dual numbers is the Hessian block):
    ///
    /// ```text
    /// g_q   = dt (dtau/dq - d(J_c^T F)/dq)^T lambda_d + (d(W_c F)/dq)^T lambda_w
    /// g_qd  = dt (dtau/dqd)^T lambda_d - M lambda_d
    /// g_F   = -dt J_c lambda_d + W_c^T lambda_w
    /// g_qd1 = M lambda_d
    /// ```
    #[allow(clippy::too_many_arguments)]
    pub(super) fn interval_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        dd: &mut DerivativeData<T>,
        dt: f64,
        lam_d: &[f64],
        lam_w: &[f64],
        z: &DVector<T>,
        qd1: &DVector<f64>,
        f: &[f64],
    ) -> DVector<T> {
        let nv = model.nv();
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let dtt = T::from_f64(dt).unwrap();
        let q = z.rows(0, nv).into_owned();
        let qd = z.rows(nv, nv).into_owned();
        let qdd = (lift(qd1.as_slice()) - &qd) / dtt;
        let (ld, lw, fl) = (lift(lam_d), lift(lam_w), lift(f));
        rnea_derivatives_contracted(model, dd, &q, &qd, &qdd, ld.as_slice());
        let (jc, w) = placed_contact_jacobians(model, &dd.kinematics, contacts);
        let mut g_dyn = dd.dtau_dq_lambda.clone();
        let mut g_cone = DVector::zeros(nv);
        wrench_derivatives_contracted(
            model,
            contacts,
            dd,
            &w,
            fl.as_slice(),
            lw.as_slice(),
            -T::one(),
            &mut g_dyn,
            &mut g_cone,
        );
        let g_q = g_dyn * dtt + g_cone;
        let m_ld = &dd.mass_lambda;
        let g_qd = &dd.dtau_dqd_lambda * dtt - m_ld;
        let g_f = w.tr_mul(&lw) - jc * &ld * dtt;
        let mut out = DVector::zeros(3 * nv + f.len());
        out.rows_mut(0, nv).copy_from(&g_q);
        out.rows_mut(nv, nv).copy_from(&g_qd);
        out.rows_mut(2 * nv, f.len()).copy_from(&g_f);
        out.rows_mut(2 * nv + f.len(), nv).copy_from(m_ld);
        out
    }

    /// [`Self::interval_hessian`] on the analytic derivatives: the block `[q_k, qd_k, F_k,
    /// qd_{k+1}] x q_k` of the dynamics and cone rows is the `q_k`-Jacobian of
    /// [`Self::interval_gradient`] by dual numbers, over the columns that are not world
    /// translations (theirs are zero: the gradient depends on relative placements only,
    /// [`Model::is_world_translation`]; on Draco 4 of 6 columns, one [`DualNarrow`] pass), the
    /// passes of the cheaper width ([`narrow_is_cheaper`]); the block
    /// `qd_k x qd_k` in closed form in `f64` (RNEA is quadratic in the velocity:
    /// [`Self::velocity_hessian`]); the knot rows and the output cost of `q_k` (kinematics only) as the
    /// `q_k`-Jacobian of their analytic gradient ([`Self::knot_gradient`]) by dual numbers.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn interval_hessian_analytic(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        sigma: f64,
        lambda: &[f64],
        k: usize,
        values: &mut [f64],
    ) {
        let l = self.layout;
        let (nv, nc) = (l.nv, l.nc);
        let (model, contacts, output, dt) = (self.model, &self.contacts[..], self.output, self.dt);
        let obstacles = &self.obstacles;
        let (target, qy) = (&self.targets[k], &self.qy);
        let lam_h = self.output_set_multipliers(lambda, k);
        let (lam_d, lam_w, lam_knot) = l.interval_multipliers(lambda, k);
        let f = &x[l.f(k)..l.f(k) + nc];
        let zs = &x[l.q(k)..l.q(k) + 2 * nv];
        let qd1 = DVector::from_column_slice(&x[l.qd(k + 1)..l.qd(k + 1) + nv]);
        let cols = &self.dynamics_q_columns;
        let Workspace {
            data,
            jdata: jd,
            dual_derivatives: ddj,
            narrow_derivatives: ddn,
            buf: [hb, hc, jb, ..],
            ..
        } = ws;
        if narrow_is_cheaper(cols.len()) {
            jacobian_columns(
                zs,
                cols,
                |zd| Self::interval_gradient(model, contacts, ddn, dt, lam_d, lam_w, zd, &qd1, f),
                jb,
            );
        } else {
            jacobian_columns(
                zs,
                cols,
                |zd| Self::interval_gradient(model, contacts, ddj, dt, lam_d, lam_w, zd, &qd1, f),
                jb,
            );
        }
        Self::velocity_hessian(
            model,
            data,
            dt,
            lam_d,
            &DVector::from_column_slice(&zs[..nv]),
            hb,
        );
        jacobian_columns(
            &zs[..nv],
            &self.q_local,
            |qj| {
                Self::knot_gradient(
                    model, contacts, output, obstacles, jd, lam_knot, lam_h, sigma, target, qy, qj,
                )
            },
            hc,
        );
        let mut e = 0;
        // Rows [q, qd, F, qd1] of G against q (G's row order is the Hessian row order).
        // `jb` holds the columns `cols` (ascending); a world translation's column is zero.
        for i in 0..self.hess_rows.len() {
            let mut next = 0;
            for j in 0..nv.min(i + 1) {
                let dynamics = if cols.get(next) == Some(&j) {
                    next += 1;
                    jb[(i, next - 1)]
                } else {
                    0.0
                };
                values[e] = dynamics + if i < nv { hc[(i, j)] } else { 0.0 };
                e += 1;
            }
        }
        for i in 0..nv {
            for j in 0..=i {
                values[e] = hb[(i, j)];
                e += 1;
            }
        }
        e += self.constant_hessian_entries(sigma, k, &mut values[e..]);
        debug_assert_eq!(e, values.len());
    }

    /// The constant entries of an interval's Hessian (the diagonals of `Q_x`, `Q_c` and `Q_r`,
    /// and the `F_{k+1} x F_k` pair of `Q_r`) into `values`; returns their number.
    pub(super) fn constant_hessian_entries(
        &self,
        sigma: f64,
        k: usize,
        values: &mut [f64],
    ) -> usize {
        let l = self.layout;
        let mut e = 0;
        for i in 0..2 * l.nv {
            values[e] = 2.0 * sigma * self.qx[i];
            e += 1;
        }
        // F_k; with the free end the final wrench term F_f = F_{N-1} doubles the last one.
        let w = if k + 1 == l.n && !l.rest { 4.0 } else { 2.0 };
        let terms = self.rate_terms(k);
        for i in 0..l.nc {
            values[e] = w * sigma * self.qc[i] + 2.0 * sigma * terms * self.qr[i];
            e += 1;
        }
        if self.wrench_pair(k) {
            for i in 0..l.nc {
                values[e] = -2.0 * sigma * self.qr[i];
                e += 1;
            }
        }
        e
    }

    /// [`Self::interval_jacobian`] on the analytic derivatives (the knot rows, kinematics
    /// only, stay on dual numbers).
    pub(super) fn interval_jacobian_analytic(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        k: usize,
        values: &mut [f64],
    ) {
        let l = self.layout;
        let (nv, nc, nw) = (l.nv, l.nc, l.nw);
        let (model, contacts, dt) = (self.model, &self.contacts[..], self.dt);
        let Workspace {
            derivatives: dd,
            buf: [d_q, cone, ..],
            ..
        } = ws;
        let mut e = Self::position_defect_entries(nv, dt, values);
        let q = DVector::from_column_slice(&x[l.q(k)..l.q(k) + nv]);
        let qd = DVector::from_column_slice(&x[l.qd(k)..l.qd(k) + nv]);
        let qd1 = DVector::from_column_slice(&x[l.qd(k + 1)..l.qd(k + 1) + nv]);
        let f = &x[l.f(k)..l.f(k) + nc];
        let qdd = (&qd1 - &qd) / dt;
        rnea_derivatives(model, dd, &q, &qd, &qdd);
        let (jc, w) = placed_contact_jacobians(model, &dd.kinematics, contacts);
        d_q.clone_from(&dd.dtau_dq);
        cone.resize_mut(nw, nv, 0.0);
        wrench_derivatives(model, contacts, dd, &w, f, -1.0, d_q, cone);
        for i in 0..nv {
            for c in 0..nv {
                values[e] = dt * d_q[(i, c)];
                e += 1;
            }
            for c in 0..nv {
                values[e] = dt * dd.dtau_dqd[(i, c)] - dd.mass_matrix[(i, c)];
                e += 1;
            }
            for a in 0..l.nu {
                values[e] = if model.actuated[a] == i { -dt } else { 0.0 };
                e += 1;
            }
            for j in 0..nc {
                values[e] = -dt * jc[(j, i)];
                e += 1;
            }
            for j in 0..nv {
                values[e] = dd.mass_matrix[(i, j)];
                e += 1;
            }
        }
        e += cone_entries(
            cone.view((0, 0), (nw, nv)),
            &w,
            (nw, nv, nc),
            &mut values[e..],
        );
        e += self.knot_jacobian_entries(ws, x, k, &mut values[e..]);
        debug_assert_eq!(e, values.len());
    }

    /// The position-defect entries of an interval (`-1`, `1`, `-dt` per row); returns their
    /// number.
    pub(super) fn position_defect_entries(nv: usize, dt: f64, values: &mut [f64]) -> usize {
        for i in 0..nv {
            values[3 * i] = -1.0;
            values[3 * i + 1] = 1.0;
            values[3 * i + 2] = -dt;
        }
        3 * nv
    }

    /// The Jacobian entries of the knot rows of knot `k + 1` (none when interval `k` has no
    /// knot rows) by dual numbers; returns their number.
    pub(super) fn knot_jacobian_entries(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        k: usize,
        values: &mut [f64],
    ) -> usize {
        let l = self.layout;
        if !l.has_knot_rows(k) {
            return 0;
        }
        let (model, contacts, output, obstacles) =
            (self.model, &self.contacts[..], self.output, &self.obstacles);
        let Workspace {
            data,
            jdata: dd,
            buf: [jz, jac, ..],
            ..
        } = ws;
        let q1 = &x[l.q(k + 1)..l.q(k + 1) + l.nv];
        if self.analytic {
            forward_kinematics(model, data, &DVector::from_column_slice(q1));
            Self::knot_jacobian(model, contacts, output, obstacles, data, jac, jz);
        } else {
            jacobian_columns(
                q1,
                &self.q_local,
                |qd| Self::knot_values(model, contacts, output, obstacles, dd, qd),
                jz,
            );
        }
        let mut e = 0;
        for i in 0..l.knot_rows() {
            for j in 0..l.nv {
                values[e] = jz[(i, j)];
                e += 1;
            }
        }
        e
    }
}
