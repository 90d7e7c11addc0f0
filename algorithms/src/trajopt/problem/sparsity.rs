//! The sparsity of the constraint Jacobian and of the Lagrangian Hessian, one block per
//! interval plus the last knot.

use super::*;

/// The Jacobian entries of `nw` cone rows in the pattern's order
/// ([`SegmentProblem::build_pattern`]): per row, its `nv` entries in `q` (`dq`, `nw x nv`),
/// then its `nc` entries in the wrench, `W_c` (the rows are linear in it). Returns the number
/// written.
#[inline]
pub(super) fn cone_entries(
    dq: nalgebra::DMatrixView<f64>,
    w: &DMatrix<f64>,
    (nw, nv, nc): (usize, usize, usize),
    values: &mut [f64],
) -> usize {
    let mut e = 0;
    for i in 0..nw {
        for j in 0..nv {
            values[e] = dq[(i, j)];
            e += 1;
        }
        for j in 0..nc {
            values[e] = w[(i, j)];
            e += 1;
        }
    }
    e
}

impl<'a> SegmentProblem<'a> {
    /// The Jacobian entries of interval `k`.
    pub(super) fn jac_len(&self, k: usize) -> usize {
        self.jac_per_interval
            + if self.layout.has_knot_rows(k) {
                self.jac_per_knot
            } else {
                0
            }
    }

    /// The output sets with the first row of each (see [`SegmentProblem::output_sets`]).
    pub(super) fn output_set_rows(&self) -> impl Iterator<Item = (usize, &(usize, Terminal))> {
        let ny = self.layout.ny;
        let total: usize = self.output_sets.iter().map(|(_, t)| t.rows(ny)).sum();
        let mut r = self.num_rows() - total;
        self.output_sets.iter().map(move |set| {
            let first = r;
            r += set.1.rows(ny);
            (first, set)
        })
    }

    /// The output set at knot `k` and its multipliers, if any.
    pub(super) fn output_set_multipliers<'l>(
        &'l self,
        lambda: &'l [f64],
        k: usize,
    ) -> Option<(&'l Terminal, &'l [f64])> {
        let ny = self.layout.ny;
        self.output_set_rows()
            .find(|(_, (m, _))| *m == k)
            .map(|(r, (_, t))| (t, &lambda[r..r + t.rows(ny)]))
    }

    pub(super) fn num_rows(&self) -> usize {
        let l = &self.layout;
        let mut m = l.tail();
        if self.terminal_velocity {
            m += l.nc;
        }
        if l.rest {
            m += l.nv + l.nw;
        }
        for (_, t) in &self.output_sets {
            m += t.rows(l.ny);
        }
        m
    }

    /// The pattern, in the order in which [`Self::jacobian_values`] writes the entries.
    pub(super) fn build_pattern(&self) -> SparsityPattern {
        let l = self.layout;
        let (nv, nc, nw) = (l.nv, l.nc, l.nw);
        let mut p = SparsityPattern::new();
        for k in 0..l.n {
            let r0 = k * l.rows_per_step();
            // Position defects: -q_k + q_{k+1} - dt qd_{k+1}.
            for i in 0..nv {
                p.push(r0 + i, l.q(k) + i);
                p.push(r0 + i, l.q(k + 1) + i);
                p.push(r0 + i, l.qd(k + 1) + i);
            }
            // Dynamics defects and cone rows over [q_k, qd_k, u_k, F_k, qd_{k+1}].
            let cols = self.dyn_cols(k);
            for i in 0..nv {
                for &c in &cols {
                    p.push(r0 + nv + i, c);
                }
            }
            for i in 0..nw {
                for j in 0..nv {
                    p.push(r0 + 2 * nv + i, l.q(k) + j);
                }
                for j in 0..nc {
                    p.push(r0 + 2 * nv + i, l.f(k) + j);
                }
            }
            // phi(q_{k+1}) and the obstacle rows.
            if l.has_knot_rows(k) {
                for i in 0..l.knot_rows() {
                    for j in 0..nv {
                        p.push(r0 + l.interval_rows() + i, l.q(k + 1) + j);
                    }
                }
            }
        }
        let mut r = l.tail();
        if self.terminal_velocity {
            for i in 0..nc {
                for j in 0..2 * nv {
                    p.push(r + i, l.q(l.n) + j);
                }
            }
            r += nc;
        }
        if l.rest {
            // Static equilibrium over [q_N, u_N, F_N], then the cone over [q_N, F_N].
            for i in 0..nv {
                for j in 0..nv + l.nu + nc {
                    p.push(r + i, l.q(l.n) + if j < nv { j } else { nv + j });
                }
            }
            for i in 0..nw {
                for j in 0..nv {
                    p.push(r + nv + i, l.q(l.n) + j);
                }
                for j in 0..nc {
                    p.push(r + nv + i, l.f(l.n) + j);
                }
            }
            r += nv + nw;
        }
        for (m, t) in &self.output_sets {
            for i in 0..t.rows(l.ny) {
                for j in 0..nv {
                    p.push(r + i, l.q(*m) + j);
                }
            }
            r += t.rows(l.ny);
        }
        p
    }

    /// The Hessian pattern, in the order in which [`Self::hessian_values`] writes the entries:
    /// per interval `k` the block `[q_k, qd_k, F_k, qd_{k+1}] x q_k` (lower triangle in
    /// `q_k x q_k`), the block `qd_k x qd_k` (lower triangle), the constant diagonals of the
    /// `Q_x` and `Q_c` terms; then the block `[q_N, qd_N] x q_N` of the last knot, the `Q_v`
    /// diagonal and, with the rest end, the block `F_N x q_N` and the `Q_c` diagonal of `F_N`.
    /// `u` enters linearly, and `F_k`, `qd_{k+1}` only through products with functions of
    /// `q_k`, so every other block is zero.
    pub(super) fn build_hessian_pattern(&self) -> SparsityPattern {
        let l = self.layout;
        let nv = l.nv;
        let mut p = SparsityPattern::new();
        for k in 0..l.n {
            let cols = self.dyn_cols(k);
            for (i, &r) in self.hess_rows.iter().enumerate() {
                for j in 0..nv.min(i + 1) {
                    p.push(cols[r], cols[j]);
                }
            }
            for i in 0..nv {
                for j in 0..=i {
                    p.push(l.qd(k) + i, l.qd(k) + j);
                }
            }
            for i in 0..2 * nv {
                p.push(l.q(k) + i, l.q(k) + i);
            }
            for i in 0..l.nc {
                p.push(l.f(k) + i, l.f(k) + i);
            }
            if self.wrench_pair(k) {
                for i in 0..l.nc {
                    p.push(l.f(k + 1) + i, l.f(k) + i);
                }
            }
        }
        for i in 0..2 * nv {
            for j in 0..nv.min(i + 1) {
                p.push(l.q(l.n) + i, l.q(l.n) + j);
            }
        }
        for i in 0..nv {
            p.push(l.qd(l.n) + i, l.qd(l.n) + i);
        }
        if l.rest {
            for i in 0..l.nc {
                for j in 0..nv {
                    p.push(l.f(l.n) + i, l.q(l.n) + j);
                }
            }
            for i in 0..l.nc {
                p.push(l.f(l.n) + i, l.f(l.n) + i);
            }
        }
        p
    }

    /// The number of Jacobian and Hessian entries after the intervals' (the terminal rows, the
    /// last knot's Hessian block).
    pub(super) fn last_knot_entries(&self) -> (usize, usize) {
        let l = self.layout;
        let mut jac = 0;
        let mut hess = (0..2 * l.nv).map(|i| l.nv.min(i + 1)).sum::<usize>() + l.nv;
        if self.terminal_velocity {
            jac += l.nc * 2 * l.nv;
        }
        if l.rest {
            jac += l.nv * (l.nv + l.nu + l.nc) + l.nw * (l.nv + l.nc);
            hess += l.nc * l.nv + l.nc;
        }
        for (_, t) in &self.output_sets {
            jac += t.rows(l.ny) * l.nv;
        }
        (jac, hess)
    }

    /// The columns of the dynamics rows of interval `k`: `q_k, qd_k, u_k, F_k, qd_{k+1}`.
    pub(super) fn dyn_cols(&self, k: usize) -> Vec<usize> {
        let l = self.layout;
        let mut cols: Vec<usize> = (l.q(k)..l.q(k) + l.stride()).collect();
        cols.extend(l.qd(k + 1)..l.qd(k + 1) + l.nv);
        cols
    }
}
