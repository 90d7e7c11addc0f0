//! The dual-number derivative path: the Jacobian and Hessian entries of each interval and of
//! the last knot by forward-mode automatic differentiation of the rows (`super::super::ad`).
//! It is the reference the analytic path is tested against, and the path `analytic: false`
//! runs.

use super::*;

impl<'a> SegmentProblem<'a> {
    /// The Hessian entries of interval `k` (see [`Self::build_hessian_pattern`]).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn interval_hessian(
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
        let Workspace {
            data,
            jdata: jd,
            hdata: hd,
            buf: [ha, hb, hc, jb],
            ..
        } = ws;
        let q_loc = &self.q_local;
        let mut e = 0;
        let z = Self::dyn_local(&l, x, k);
        let (lam_d, lam_w, lam_knot) = l.interval_multipliers(lambda, k);
        let f = &x[l.f(k)..l.f(k) + nc];
        let qs = &x[l.q(k)..l.q(k) + nv];
        let v = z.rows(nv, nv).into_owned();
        let v1 = z.rows(l.stride(), nv).into_owned();
        // The inertial part h(q, qd) = dt lambda_d^T rnea(q, qd, (qd_{k+1} - qd) / dt):
        // q x q by scalar hyper-duals, qd x q by the q-Jacobian of the exact central
        // differences in qd (h is quadratic in qd), qd x qd by exact second differences.
        ha.resize_mut(2 * nv, nv, 0.0);
        hessian_pairs(
            qs,
            |qh| {
                let lift = |w: &DVector<f64>| w.map(HyperDual64::from);
                Self::inertial(model, hd, dt, lam_d, qh, &lift(&v), &lift(&v1))
            },
            &mut ha.view_mut((0, 0), (nv, nv)),
        );
        jacobian_columns(
            qs,
            q_loc,
            |qj| {
                let lift = |w: &DVector<f64>| w.map(DualJ::from);
                DVector::from_fn(nv, |j, _| {
                    let mut vp = v.clone();
                    let mut vm = v.clone();
                    vp[j] += 1.0;
                    vm[j] -= 1.0;
                    let hp = Self::inertial(model, jd, dt, lam_d, qj, &lift(&vp), &lift(&v1));
                    let hm = Self::inertial(model, jd, dt, lam_d, qj, &lift(&vm), &lift(&v1));
                    (hp - hm) * 0.5
                })
            },
            jb,
        );
        ha.view_mut((nv, 0), (nv, nv)).copy_from(jb);
        Self::velocity_hessian_differences(model, data, &l, dt, lam_d, &z, hb);
        hc.resize_mut(nv, nv, 0.0);
        hessian_pairs(
            qs,
            |qh| {
                let (phi, jc, w) = contact_kinematics(model, hd, contacts, qh);
                let fh = DVector::from_iterator(nc, f.iter().map(|&v| HyperDual64::from(v)));
                let wrench = dot(lam_w, &(w * &fh)) - dot(lam_d, &(jc.transpose() * &fh)) * dt;
                wrench
                    + Self::knot_lagrangian(model, contacts, output, obstacles, hd, lam_knot, &phi)
                    + Self::output_terms(
                        target,
                        qy,
                        sigma,
                        lam_h,
                        &placed_output(model, hd, output),
                    )
            },
            &mut hc.view_mut((0, 0), (nv, nv)),
        );
        jacobian_columns(
            qs,
            q_loc,
            |qd| Self::bilinear_gradient(model, contacts, jd, dt, lam_d, lam_w, qd),
            jb,
        );
        for i in 0..self.hess_rows.len() {
            for j in 0..nv.min(i + 1) {
                values[e] = if i < nv {
                    ha[(i, j)] + hc[(i, j)]
                } else if i < 2 * nv {
                    ha[(i, j)]
                } else {
                    jb[(i - 2 * nv, j)]
                };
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

    /// The Hessian entries of the last knot: `sigma (e_y^T Q_y e_y + qd_N^T Q_v qd_N +
    /// F_N^T Q_c F_N)`, the knot rows of `q_N` (free end) and the terminal rows.
    pub(super) fn last_knot_hessian(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        sigma: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) {
        let l = self.layout;
        let (nv, nc) = (l.nv, l.nc);
        let (model, contacts, output) = (self.model, &self.contacts[..], self.output);
        let obstacles = &self.obstacles;
        let (target, qy) = (&self.targets[self.layout.n], &self.qy);
        let Workspace {
            hdata: hd,
            jdata: jd,
            dual_derivatives: ddj,
            buf: [ha, jb, hq, ..],
            ..
        } = ws;
        let mut e = 0;
        let rn = l.tail();
        let tv = self.terminal_velocity;
        let terminal = self.output_set_multipliers(lambda, l.n);
        let lam_knot: &[f64] = if l.rest {
            &[]
        } else {
            let r = l.knot_row(l.n);
            &lambda[r..r + l.knot_rows()]
        };
        let r_rest = rn + if tv { nc } else { 0 };
        let (lam_e, lam_rw): (&[f64], &[f64]) = if l.rest {
            (
                &lambda[r_rest..r_rest + nv],
                &lambda[r_rest + nv..r_rest + nv + l.nw],
            )
        } else {
            (&[], &[])
        };
        let (un, fn_) = if l.rest {
            (&x[l.u(l.n)..l.u(l.n) + l.nu], &x[l.f(l.n)..l.f(l.n) + nc])
        } else {
            (&x[0..0], &x[0..0])
        };
        let zn = &x[l.q(l.n)..l.q(l.n) + 2 * nv];
        ha.resize_mut(2 * nv, 2 * nv, 0.0);
        if self.analytic && l.rest {
            // Only q_N enters nonlinearly (qd_N = 0 is fixed, the free end's terminal rows are
            // absent): the q_N x q_N block is the Jacobian of the analytic gradient.
            let lam_y = terminal;
            jacobian_columns(
                &zn[..nv],
                &self.q_local,
                |qj| self.rest_gradient(ddj, jd, lam_e, lam_rw, lam_y, sigma, fn_, qj),
                hq,
            );
            ha.fill(0.0);
            ha.view_mut((0, 0), (nv, nv)).copy_from(hq);
        } else {
            hessian_pairs(
                zn,
                |zh| {
                    let q = zh.rows(0, nv).into_owned();
                    let qd = zh.rows(nv, nv).into_owned();
                    let mut s = HyperDual64::from(0.0);
                    if l.rest {
                        let rows = Self::rest_rows(model, contacts, hd, &q, un, fn_);
                        s += dot(lam_e, &rows.rows(0, nv).into_owned())
                            + dot(lam_rw, &rows.rows(nv, l.nw).into_owned());
                    }
                    let (phi, jc, _) = contact_kinematics(model, hd, contacts, &q);
                    s += Self::knot_lagrangian(
                        model, contacts, output, obstacles, hd, lam_knot, &phi,
                    );
                    if tv {
                        s += dot(&lambda[rn..rn + nc], &(jc * qd));
                    }
                    let y = placed_output(model, hd, output);
                    if let Some((t, lam)) = terminal {
                        s += dot(lam, &t.values(&y));
                    }
                    s + Self::output_cost(target, qy, &y) * sigma
                },
                &mut ha.view_mut((0, 0), (2 * nv, 2 * nv)),
            );
        }
        for i in 0..2 * nv {
            for j in 0..nv.min(i + 1) {
                values[e] = ha[(i, j)];
                e += 1;
            }
        }
        for i in 0..nv {
            values[e] = 2.0 * sigma * self.qv[i];
            e += 1;
        }
        if l.rest {
            jacobian_columns(
                &zn[..nv],
                &self.q_local,
                |qj| Self::rest_wrench_gradient(model, contacts, jd, lam_e, lam_rw, qj),
                jb,
            );
            for i in 0..nc {
                for j in 0..nv {
                    values[e] = jb[(i, j)];
                    e += 1;
                }
            }
            let terms = self.rate_terms(l.n);
            for i in 0..nc {
                values[e] = 2.0 * sigma * (self.qc[i] + terms * self.qr[i]);
                e += 1;
            }
        }
        debug_assert_eq!(e, values.len());
    }

    /// The Jacobian entries of interval `k` (see [`Self::build_pattern`]).
    pub(super) fn interval_jacobian(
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
            data,
            jdata: dd,
            buf: [jz, ..],
            ..
        } = ws;
        let mut e = Self::position_defect_entries(nv, dt, values);
        let all: Vec<usize> = (0..2 * nv).collect();
        // Autodiff over [q_k, qd_k]; the rows are affine in [u_k, F_k, qd_{k+1}] with the
        // coefficients -dt S^T, -dt J_c^T (cone: W_c) and M.
        let z = Self::dyn_local(&l, x, k);
        jacobian_columns(
            z.as_slice(),
            &all,
            |zd| Self::interval_rows(model, contacts, dd, &l, dt, zd).0,
            jz,
        );
        let q = z.rows(0, nv).into_owned();
        let (_, jc, w) = contact_kinematics(model, data, contacts, &q);
        let m = crba(model, data, &q);
        for i in 0..nv {
            for c in 0..2 * nv {
                values[e] = jz[(i, c)];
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
                values[e] = m[(i, j)];
                e += 1;
            }
        }
        e += cone_entries(
            jz.view((nv, 0), (nw, nv)),
            &w,
            (nw, nv, nc),
            &mut values[e..],
        );
        e += self.knot_jacobian_entries(ws, x, k, &mut values[e..]);
        debug_assert_eq!(e, values.len());
    }
}
