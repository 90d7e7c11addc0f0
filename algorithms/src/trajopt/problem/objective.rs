//! The objective of eq. 34: output tracking `Q_y |y - y^f|^2`, state and wrench
//! regularisation, and the wrench-rate term joining consecutive knots.

use super::*;

impl<'a> SegmentProblem<'a> {
    /// Whether the wrench-rate term pairs `F_k` with `F_{k+1}` (the pair's Hessian entries
    /// belong to interval `k`).
    pub(super) fn wrench_pair(&self, k: usize) -> bool {
        self.rate && (k + 1 < self.layout.n || self.layout.rest)
    }

    /// The number of wrench-rate terms that hold `F_k` (its pairs and the join).
    pub(super) fn rate_terms(&self, k: usize) -> f64 {
        if !self.rate {
            return 0.0;
        }
        let before = k > 0 || self.previous_wrench.is_some();
        let after = k < self.layout.n && self.wrench_pair(k);
        f64::from(u8::from(before) + u8::from(after))
    }

    /// The wrench-rate cost `sum_k (F_{k+1} - F_k)^T Q_r (F_{k+1} - F_k)` over the segment's
    /// consecutive wrenches, plus the join term, and its gradient (added into `grad`).
    pub(super) fn wrench_rate_cost(&self, x: &[f64], mut grad: Option<&mut [f64]>) -> f64 {
        if !self.rate {
            return 0.0;
        }
        let l = self.layout;
        let last = if l.rest { l.n } else { l.n - 1 };
        let mut total = 0.0;
        let mut term = |a: Option<usize>, b: usize, grad: &mut Option<&mut [f64]>| {
            for i in 0..l.nc {
                let fa = match (a, &self.previous_wrench) {
                    (Some(a), _) => x[l.f(a) + i],
                    (None, Some(p)) => p[i],
                    (None, None) => return,
                };
                let d = x[l.f(b) + i] - fa;
                total += self.qr[i] * d * d;
                if let Some(g) = grad.as_deref_mut() {
                    g[l.f(b) + i] += 2.0 * self.qr[i] * d;
                    if let Some(a) = a {
                        g[l.f(a) + i] -= 2.0 * self.qr[i] * d;
                    }
                }
            }
        };
        term(None, 0, &mut grad);
        for k in 0..last {
            term(Some(k), k + 1, &mut grad);
        }
        total
    }

    /// `sum_i Q_y,i (y^f_i - y_i)^2`.
    /// `sigma e_y^T Q_y e_y` and, at a window's hand-over knot, `lambda_h^T h(y)` of its
    /// waypoint rows `h`.
    pub(super) fn output_terms<T: Real>(
        target: &DVector<f64>,
        qy: &DVector<f64>,
        sigma: f64,
        handover: Option<(&Terminal, &[f64])>,
        y: &DVector<T>,
    ) -> T {
        let rows = handover.map_or(T::zero(), |(t, lam)| dot(lam, &t.values(y)));
        Self::output_cost(target, qy, y) * T::from_f64(sigma).unwrap() + rows
    }

    pub(super) fn output_cost<T: Real>(
        target: &DVector<f64>,
        qy: &DVector<f64>,
        y: &DVector<T>,
    ) -> T {
        let mut s = T::zero();
        for i in 0..y.len() {
            let e = T::from_f64(target[i]).unwrap() - y[i];
            s += e * e * T::from_f64(qy[i]).unwrap();
        }
        s
    }

    /// The cost of eqs. 34-35 and its gradient (if `grad` is given).
    pub(super) fn cost(&mut self, x: &[f64], mut grad: Option<&mut [f64]>) -> f64 {
        let l = self.layout;
        let nv = l.nv;
        if let Some(g) = grad.as_deref_mut() {
            g.fill(0.0);
        }
        let mut total = 0.0;
        for k in 0..=l.n {
            // Output error: e_y = y^f - f_y(q_k), running (k < N) and final (k = N).
            // The output frame's chain only, and its Jacobian (position rows) analytically.
            let (model, output) = (self.model, self.output);
            let q = &mut self.rows.q;
            q.copy_from_slice(&x[l.q(k)..l.q(k) + nv]);
            if grad.is_some() {
                frame_jacobian_from_q(model, &mut self.data, q, output.frame, &mut self.rows.jac);
            } else {
                place_frame_chain(model, &mut self.data, q, output.frame);
            }
            let y = placed_output(model, &self.data, output);
            let e = &self.targets[k] - &y;
            for i in 0..l.ny {
                total += self.qy[i] * e[i] * e[i];
            }
            if let Some(g) = grad.as_deref_mut() {
                let jy = &self.rows.jac;
                for j in 0..nv {
                    let mut s = 0.0;
                    for (i, &axis) in output.axes.iter().enumerate() {
                        s += -2.0 * self.qy[i] * e[i] * jy[(axis, j)];
                    }
                    g[l.q(k) + j] += s;
                }
            }
            // Wrench term: F_k for k < N; the final term uses F_N with the rest end and
            // F_{N-1} with the free end (see the module docs).
            let fk = if k < l.n || l.rest { k } else { l.n - 1 };
            for i in 0..l.nc {
                let f = x[l.f(fk) + i];
                total += self.qc[i] * f * f;
                if let Some(g) = grad.as_deref_mut() {
                    g[l.f(fk) + i] += 2.0 * self.qc[i] * f;
                }
            }
            // Final velocity term qd_N^T Q_v qd_N (not the paper's; see the module docs).
            if k == l.n {
                for i in 0..nv {
                    let v = x[l.qd(k) + i];
                    total += self.qv[i] * v * v;
                    if let Some(g) = grad.as_deref_mut() {
                        g[l.qd(k) + i] += 2.0 * self.qv[i] * v;
                    }
                }
            }
            // State term of the running cost: e_x^0 = x_0 - x_k.
            if k < l.n {
                for i in 0..2 * nv {
                    let e = self.x0[i] - x[l.q(k) + i];
                    total += self.qx[i] * e * e;
                    if let Some(g) = grad.as_deref_mut() {
                        g[l.q(k) + i] += -2.0 * self.qx[i] * e;
                    }
                }
            }
        }
        total + self.wrench_rate_cost(x, grad)
    }
}
