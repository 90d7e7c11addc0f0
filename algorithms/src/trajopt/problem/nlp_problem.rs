//! [`SegmentProblem`] as an [`NlpProblem`]: bounds, values and derivatives, with the
//! intervals evaluated in parallel (rayon) over pooled workspaces.

use super::*;

impl NlpProblem for SegmentProblem<'_> {
    fn num_variables(&self) -> usize {
        self.layout.num_variables()
    }

    fn num_constraints(&self) -> usize {
        self.num_rows()
    }

    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        let l = self.layout;
        let nv = l.nv;
        for k in 0..=l.n {
            for j in 0..nv {
                let joint = &self.model.joints[j];
                let (lo, hi) = self
                    .margins
                    .joint_bounds(joint.lower, joint.upper, self.x0[j]);
                x_l[l.q(k) + j] = lo;
                x_u[l.q(k) + j] = hi;
                x_l[l.qd(k) + j] = -joint.velocity_limit;
                x_u[l.qd(k) + j] = joint.velocity_limit;
            }
            if k < l.n || l.rest {
                for (a, &j) in self.model.actuated.iter().enumerate() {
                    let e = self.margins.effort(self.model.joints[j].effort_limit);
                    x_l[l.u(k) + a] = -e;
                    x_u[l.u(k) + a] = e;
                }
                for i in 0..l.nc {
                    x_l[l.f(k) + i] = f64::NEG_INFINITY;
                    x_u[l.f(k) + i] = f64::INFINITY;
                }
            }
        }
        // The start state is fixed.
        for i in 0..2 * nv {
            x_l[i] = self.x0[i];
            x_u[i] = self.x0[i];
        }
        // The rest end: qd_N = 0.
        if l.rest {
            for j in 0..nv {
                x_l[l.qd(l.n) + j] = 0.0;
                x_u[l.qd(l.n) + j] = 0.0;
            }
        }
    }

    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        let l = self.layout;
        g_l.fill(0.0);
        g_u.fill(0.0);
        for k in 0..l.n {
            let r0 = k * l.rows_per_step() + 2 * l.nv;
            for i in 0..l.nw {
                g_l[r0 + i] = f64::NEG_INFINITY;
                g_u[r0 + i] = self.cone_upper[i];
            }
            if l.has_knot_rows(k) {
                let r = l.knot_row(k + 1) + l.nc;
                for i in 0..l.no {
                    g_u[r + i] = f64::INFINITY;
                }
            }
        }
        if l.rest {
            let r = l.tail() + l.nv;
            for i in 0..l.nw {
                g_l[r + i] = f64::NEG_INFINITY;
                g_u[r + i] = self.cone_upper[i];
            }
        }
        for (r, (_, t)) in self.output_set_rows() {
            let rows = r..r + t.rows(l.ny);
            t.bounds(&mut g_l[rows.clone()], &mut g_u[rows]);
        }
    }

    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&self.guess);
    }

    fn objective(&mut self, x: &[f64]) -> f64 {
        self.cost(x, None)
    }

    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        self.cost(x, Some(grad));
    }

    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        let l = self.layout;
        let nv = l.nv;
        for k in 0..l.n {
            let r0 = k * l.rows_per_step();
            for i in 0..nv {
                g[r0 + i] = x[l.q(k + 1) + i] - x[l.q(k) + i] - self.dt * x[l.qd(k + 1) + i];
            }
            self.interval_rows_f64(x, k, &mut g[r0 + nv..r0 + 2 * nv + l.nw]);
            // The knot rows of knot k at the kinematics that interval_rows_f64 left.
            if k > 0 && l.has_knot_rows(k - 1) {
                let r = l.knot_row(k);
                self.placed_knot_rows(&mut g[r..r + l.knot_rows()]);
            }
        }
        if l.has_knot_rows(l.n - 1) {
            let q = self.q_at(x, l.n);
            forward_kinematics(self.model, &mut self.data, &q);
            let r = l.knot_row(l.n);
            self.placed_knot_rows(&mut g[r..r + l.knot_rows()]);
        }
        let mut r = l.tail();
        if self.terminal_velocity {
            let z = DVector::from_column_slice(&x[l.q(l.n)..l.q(l.n) + 2 * nv]);
            let v =
                Self::terminal_velocity_rows(self.model, &self.contacts, &mut self.data, nv, &z);
            g[r..r + l.nc].copy_from_slice(v.as_slice());
            r += l.nc;
        }
        if l.rest {
            let q = self.q_at(x, l.n);
            let v = Self::rest_rows(
                self.model,
                &self.contacts,
                &mut self.data,
                &q,
                &x[l.u(l.n)..l.u(l.n) + l.nu],
                &x[l.f(l.n)..l.f(l.n) + l.nc],
            );
            g[r..r + nv + l.nw].copy_from_slice(v.as_slice());
            r += nv + l.nw;
        }
        for (m, t) in &self.output_sets {
            let q = self.q_at(x, *m);
            let y = output_value(self.model, &mut self.data, self.output, &q);
            let v = t.values(&y);
            g[r..r + v.len()].copy_from_slice(v.as_slice());
            r += v.len();
        }
    }

    fn jacobian_structure(&self) -> SparsityPattern {
        self.pattern.clone()
    }

    fn hessian_structure(&self) -> Option<SparsityPattern> {
        Some(self.hess_pattern.clone())
    }

    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let per = self.hess_per_interval;
        let nc = self.layout.nc;
        let last = self.per_interval(
            values,
            |k| per + if self.wrench_pair(k) { nc } else { 0 },
            |ws, k, out| {
                if self.analytic {
                    self.interval_hessian_analytic(ws, x, sigma, lambda, k, out)
                } else {
                    self.interval_hessian(ws, x, sigma, lambda, k, out)
                }
            },
        );
        let mut ws = Pooled::take(&self.pool, self.model);
        self.last_knot_hessian(ws.get(), x, sigma, lambda, last);
    }

    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        let last = self.per_interval(
            values,
            |k| self.jac_len(k),
            |ws, k, out| {
                if self.analytic {
                    self.interval_jacobian_analytic(ws, x, k, out)
                } else {
                    self.interval_jacobian(ws, x, k, out)
                }
            },
        );
        let (l, model) = (self.layout, self.model);
        let (nv, nc) = (l.nv, l.nc);
        let (contacts, output) = (&self.contacts[..], self.output);
        let (dd, jz) = (&mut self.jdata, &mut self.jac_buf);
        let values = last;
        let mut e = 0;
        let all: Vec<usize> = (0..2 * nv).collect();
        let zn = &x[l.q(l.n)..l.q(l.n) + 2 * nv];
        if self.terminal_velocity {
            jacobian_columns(
                zn,
                &all,
                |zd| Self::terminal_velocity_rows(model, contacts, dd, nv, zd),
                jz,
            );
            for i in 0..nc {
                for j in 0..2 * nv {
                    values[e] = jz[(i, j)];
                    e += 1;
                }
            }
        }
        if l.rest {
            // Equilibrium: q_N by autodiff, u_N: S^T, F_N: J_c^T; cone: q_N by autodiff, F_N: W_c.
            let (un, fv) = (&x[l.u(l.n)..l.u(l.n) + l.nu], &x[l.f(l.n)..l.f(l.n) + nc]);
            jacobian_columns(
                &zn[..nv],
                &self.q_local,
                |qd| Self::rest_rows(model, contacts, dd, qd, un, fv),
                jz,
            );
            let q = DVector::from_column_slice(&zn[..nv]);
            let (_, jc, w) = contact_kinematics(model, &mut self.data, contacts, &q);
            for i in 0..nv {
                for j in 0..nv {
                    values[e] = jz[(i, j)];
                    e += 1;
                }
                for a in 0..l.nu {
                    values[e] = if model.actuated[a] == i { 1.0 } else { 0.0 };
                    e += 1;
                }
                for j in 0..nc {
                    values[e] = jc[(j, i)];
                    e += 1;
                }
            }
            let dims = (l.nw, nv, nc);
            e += cone_entries(jz.view((nv, 0), (l.nw, nv)), &w, dims, &mut values[e..]);
        }
        for (m, t) in &self.output_sets {
            jacobian_columns(
                &x[l.q(*m)..l.q(*m) + nv],
                &self.q_local,
                |qd| t.values(&output_value(model, dd, output, qd)),
                jz,
            );
            for i in 0..t.rows(l.ny) {
                for j in 0..nv {
                    values[e] = jz[(i, j)];
                    e += 1;
                }
            }
        }
        debug_assert_eq!(e, values.len());
    }
}
