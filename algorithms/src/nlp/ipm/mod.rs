//! The pure-Rust primal-dual interior-point backend (Wächter and Biegler 2006, the algorithm of
//! IPOPT).
//!
//! # Outline
//!
//! The problem is first brought into the form `min f(z) s.t. c(z) = 0, l <= z <= u` (see
//! `internal.rs`: slacks for inequality rows, fixed variables removed, gradient-based scaling,
//! bounds relaxed by `1e-8`). The start is pushed inside the bounds (IPOPT's `bound_push` and
//! `bound_frac`, both `1e-2`), the bound multipliers start at 1, and `lambda` is the
//! least-squares estimate (dropped if larger than 1000).
//!
//! Each iteration:
//!
//! 1. **Optimality error** `E_mu = max(||grad f + J^T lambda - z_l + z_u||_inf / s_d, ||c||_inf,
//!    ||Z_l (z - l) - mu||_inf / s_c, ||Z_u (u - z) - mu||_inf / s_c)`, with IPOPT's multiplier
//!    scalings `s_d, s_c >= 1`. The run converges when `E_0 <= tol` and the unscaled
//!    constraint violation, dual infeasibility (<= 1) and complementarity (<= 1e-4) meet their
//!    absolute tolerances.
//! 2. **Barrier update** (monotone): while `E_mu <= 10 mu`, `mu <- max(tol/10, min(0.2 mu,
//!    mu^1.5))`, `tau = max(0.99, 1 - mu)`, and the filter is reset.
//! 3. **Search direction** from the KKT system (see `kkt.rs`) with inertia correction (IPOPT's
//!    Algorithm IC: `dw` from `1e-4`, then x8 or x100, next iteration starting at `dw_last/3`;
//!    `dc = 1e-8 mu^{1/4}` when the matrix is singular); then
//!    `dz_l = mu/(z - l) - z_l - Sigma_l dz` and `dz_u = mu/(u - z) - z_u + Sigma_u dz`.
//! 4. **Filter line search** on `(theta, phi) = (||c||_1, barrier objective)` with the switching
//!    condition, Armijo condition on `phi` for f-type steps, sufficient decrease of `theta` or
//!    `phi` otherwise, up to four second-order corrections on the first trial, and backtracking by
//!    halves down to `alpha_min`. Primal step and `lambda` take `alpha`, the bound multipliers
//!    their own fraction-to-the-boundary step; then `z_l` is kept within `[mu/(1e10 s),
//!    1e10 mu/s]` of the barrier centre.
//! 5. **Restoration** when the line search fails: an interior-point solve of
//!    `min 1000 ||c(z)||_1 + sqrt(mu_r)/2 ||D (x - x_r)||^2` (with `c(z) = p - q`) that stops as
//!    soon as the original filter accepts a point with `theta <= 0.9 theta_r`. If the restoration
//!    problem converges first at a point whose constraint violation exceeds the tolerance, the
//!    problem is locally infeasible.
//!
//! In [`HessianMode::LimitedMemory`], `W` is the compact L-BFGS matrix of the free variables (see
//! `lbfgs.rs`), and the KKT system is solved by Sherman-Morrison-Woodbury on the sparse factor of
//! the system with `xi I` in place of `W`.

// Index loops mirror the maths (several arrays indexed together); iterator chains would not
// make them clearer.
#![allow(clippy::needless_range_loop)]

pub(crate) mod internal;
pub(crate) mod kkt;
pub(crate) mod lbfgs;

use std::time::Instant;

use internal::{InternalNlp, Reformulated, Restoration};
use kkt::{inf_norm, Kkt};
use lbfgs::Lbfgs;

use super::problem::ProblemData;
use super::{HessianMode, NlpError, NlpProblem, NlpSettings, NlpSolution, NlpSolver, NlpStatus};

/// Linear damping of variables with one bound only (IPOPT's `kappa_d`).
pub(crate) const KAPPA_D: f64 = 1e-5;
const MU_INIT: f64 = 0.1;
const KAPPA_EPS: f64 = 10.0;
const KAPPA_MU: f64 = 0.2;
const THETA_MU: f64 = 1.5;
const TAU_MIN: f64 = 0.99;
const KAPPA_SIGMA: f64 = 1e10;
const S_MAX: f64 = 100.0;
/// IPOPT's `bound_push` and `bound_frac` (equal here).
const BOUND_PUSH: f64 = 1e-2;
const GAMMA_THETA: f64 = 1e-5;
const GAMMA_PHI: f64 = 1e-8;
const DELTA_SWITCH: f64 = 1.0;
const S_THETA: f64 = 1.1;
const S_PHI: f64 = 2.3;
const ETA_PHI: f64 = 1e-8;
const GAMMA_ALPHA: f64 = 0.05;
const KAPPA_SOC: f64 = 0.99;
const MAX_SOC: usize = 4;
const DW_0: f64 = 1e-4;
const DW_MIN: f64 = 1e-20;
const DW_MAX: f64 = 1e40;
const KW_MINUS: f64 = 1.0 / 3.0;
const KW_PLUS: f64 = 8.0;
const KW_PLUS_BAR: f64 = 100.0;
const DC_BAR: f64 = 1e-8;
const KAPPA_C: f64 = 0.25;
const DUAL_INF_TOL: f64 = 1.0;
const COMPL_INF_TOL: f64 = 1e-4;
const MULT_INIT_MAX: f64 = 1e3;

/// The log-barrier objective `phi_mu` (with IPOPT's linear damping of one-sided bounds).
pub(crate) fn barrier_value(f: f64, z: &[f64], l: &[f64], u: &[f64], mu: f64, kd: f64) -> f64 {
    let mut phi = f;
    for i in 0..z.len() {
        let (hl, hu) = (l[i].is_finite(), u[i].is_finite());
        if hl {
            phi -= mu * (z[i] - l[i]).ln();
            if !hu {
                phi += kd * mu * (z[i] - l[i]);
            }
        }
        if hu {
            phi -= mu * (u[i] - z[i]).ln();
            if !hl {
                phi += kd * mu * (u[i] - z[i]);
            }
        }
    }
    phi
}

/// Whether `(theta, phi)` is acceptable to the filter.
pub(crate) fn filter_accepts(filter: &[(f64, f64)], theta: f64, phi: f64) -> bool {
    filter.iter().all(|&(t, p)| theta < t || phi < p)
}

fn one_norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x.abs()).sum()
}

/// How an interior-point run (main or restoration) ended.
#[derive(Debug)]
enum Outcome {
    Converged,
    Infeasible(String),
    IterationLimit,
    Stalled(String),
    Numerical(String),
    /// Restoration runs only: the original problem can continue.
    Restored,
}

struct Direction {
    dz: Vec<f64>,
    dlam: Vec<f64>,
}

/// The iteration state of one interior-point run.
struct Ipm<'s> {
    settings: &'s NlpSettings,
    restoration: bool,
    n: usize,
    m: usize,
    nq: usize,
    l: Vec<f64>,
    u: Vec<f64>,
    has_l: Vec<bool>,
    has_u: Vec<bool>,
    z: Vec<f64>,
    lam: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
    f: f64,
    grad: Vec<f64>,
    c: Vec<f64>,
    jac: Vec<f64>,
    hess: Vec<f64>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    exact: bool,
    mu: f64,
    tau: f64,
    mu_min: f64,
    filter: Vec<(f64, f64)>,
    theta_max: f64,
    theta_min: f64,
    kkt: Kkt,
    lbfgs: Option<Lbfgs>,
    dw_last: f64,
    last_dw: f64,
    tiny_steps: usize,
    force_mu_update: bool,
    last_alpha_pr: f64,
    last_alpha_du: f64,
    last_ls: usize,
    /// For the L-BFGS update: the previous point and its gradient and Jacobian values.
    prev: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

impl<'s> Ipm<'s> {
    fn new(
        nlp: &dyn InternalNlp,
        settings: &'s NlpSettings,
        restoration: bool,
        mu: f64,
    ) -> Result<Self, NlpError> {
        let n = nlp.n();
        let m = nlp.m();
        let (jr, jc) = nlp.jacobian_pattern();
        let (jac_rows, jac_cols) = (jr.to_vec(), jc.to_vec());
        let exact = nlp.hessian_pattern().is_some();
        let (hr, hc) = nlp
            .hessian_pattern()
            .map(|(r, c)| (r.to_vec(), c.to_vec()))
            .unwrap_or_default();
        let kkt = Kkt::new(n, m, (&hr, &hc), (&jac_rows, &jac_cols)).map_err(NlpError::Backend)?;
        let l = nlp.lower().to_vec();
        let u = nlp.upper().to_vec();
        let has_l = l.iter().map(|v| v.is_finite()).collect();
        let has_u = u.iter().map(|v| v.is_finite()).collect();
        let lbfgs = (!exact).then(|| Lbfgs::new(nlp.n_qn(), settings.lbfgs_memory));
        Ok(Self {
            settings,
            restoration,
            n,
            m,
            nq: nlp.n_qn(),
            l,
            u,
            has_l,
            has_u,
            z: vec![0.0; n],
            lam: vec![0.0; m],
            zl: vec![0.0; n],
            zu: vec![0.0; n],
            f: 0.0,
            grad: vec![0.0; n],
            c: vec![0.0; m],
            jac: vec![0.0; jac_rows.len()],
            hess: vec![0.0; hr.len()],
            jac_rows,
            jac_cols,
            exact,
            mu,
            tau: TAU_MIN.max(1.0 - mu),
            mu_min: settings.tolerance / 10.0,
            filter: Vec::new(),
            theta_max: f64::INFINITY,
            theta_min: 0.0,
            kkt,
            lbfgs,
            dw_last: 0.0,
            last_dw: 0.0,
            tiny_steps: 0,
            force_mu_update: false,
            last_alpha_pr: 0.0,
            last_alpha_du: 0.0,
            last_ls: 0,
            prev: None,
        })
    }

    fn sl(&self, i: usize) -> f64 {
        self.z[i] - self.l[i]
    }

    fn su(&self, i: usize) -> f64 {
        self.u[i] - self.z[i]
    }

    /// Pushes `z` strictly inside the bounds (IPOPT's `bound_push` and `bound_frac`, both
    /// `push`).
    fn push_inside(&mut self, push: f64) {
        for i in 0..self.n {
            let (l, u) = (self.l[i], self.u[i]);
            let mut v = self.z[i];
            match (self.has_l[i], self.has_u[i]) {
                (true, true) => {
                    let pl = (push * l.abs().max(1.0)).min(push * (u - l));
                    let pu = (push * u.abs().max(1.0)).min(push * (u - l));
                    let (lo, hi) = (l + pl, u - pu);
                    v = if lo <= hi {
                        v.clamp(lo, hi)
                    } else {
                        0.5 * (l + u)
                    };
                }
                (true, false) => v = v.max(l + push * l.abs().max(1.0)),
                (false, true) => v = v.min(u - push * u.abs().max(1.0)),
                (false, false) => {}
            }
            self.z[i] = v;
        }
    }

    fn jt_times(&self, lam: &[f64], out: &mut [f64]) {
        for k in 0..self.jac.len() {
            out[self.jac_cols[k]] += self.jac[k] * lam[self.jac_rows[k]];
        }
    }

    /// `grad f + J^T lambda - z_l + z_u`.
    fn dual_residual(&self) -> Vec<f64> {
        let mut r = self.grad.clone();
        self.jt_times(&self.lam, &mut r);
        for i in 0..self.n {
            r[i] += self.zu[i] - self.zl[i];
        }
        r
    }

    /// `(dual, primal, complementarity)` parts of `E_mu`, unscaled by `s_d, s_c`, and the
    /// scalings `(s_d, s_c)`.
    fn error_parts(&self, mu: f64) -> (f64, f64, f64, f64, f64) {
        let dual = inf_norm(&self.dual_residual());
        let primal = inf_norm(&self.c);
        let mut compl: f64 = 0.0;
        let (mut zsum, mut nz) = (0.0, 0usize);
        for i in 0..self.n {
            if self.has_l[i] {
                compl = compl.max((self.zl[i] * self.sl(i) - mu).abs());
                zsum += self.zl[i].abs();
                nz += 1;
            }
            if self.has_u[i] {
                compl = compl.max((self.zu[i] * self.su(i) - mu).abs());
                zsum += self.zu[i].abs();
                nz += 1;
            }
        }
        let lsum = one_norm(&self.lam);
        let sd = if self.m + nz > 0 {
            S_MAX.max((lsum + zsum) / (self.m + nz) as f64) / S_MAX
        } else {
            1.0
        };
        let sc = if nz > 0 {
            S_MAX.max(zsum / nz as f64) / S_MAX
        } else {
            1.0
        };
        (dual, primal, compl, sd, sc)
    }

    fn error(&self, mu: f64) -> f64 {
        let (d, p, c, sd, sc) = self.error_parts(mu);
        (d / sd).max(p).max(c / sc)
    }

    fn phi(&self, f: f64, z: &[f64]) -> f64 {
        barrier_value(f, z, &self.l, &self.u, self.mu, KAPPA_D)
    }

    fn grad_phi(&self) -> Vec<f64> {
        let mut g = self.grad.clone();
        let mu = self.mu;
        for i in 0..self.n {
            if self.has_l[i] {
                g[i] -= mu / self.sl(i);
                if !self.has_u[i] {
                    g[i] += KAPPA_D * mu;
                }
            }
            if self.has_u[i] {
                g[i] += mu / self.su(i);
                if !self.has_l[i] {
                    g[i] -= KAPPA_D * mu;
                }
            }
        }
        g
    }

    fn evaluate_derivatives(&mut self, nlp: &mut dyn InternalNlp) -> Result<(), NlpError> {
        nlp.gradient(&self.z, &mut self.grad)?;
        nlp.jacobian(&self.z, &mut self.jac)?;
        Ok(())
    }

    /// The least-squares multiplier estimate `min ||grad f - z_l + z_u + J^T lambda||`.
    fn least_squares_multipliers(&mut self) {
        if self.m == 0 {
            return;
        }
        self.kkt.set_values(&vec![1.0; self.n], None, &self.jac);
        if self.kkt.factor(0.0, 0.0).is_none() {
            self.lam.fill(0.0);
            return;
        }
        let mut rhs = vec![0.0; self.n + self.m];
        for i in 0..self.n {
            rhs[i] = -(self.grad[i] - self.zl[i] + self.zu[i]);
        }
        self.kkt.solve(&mut rhs);
        let lam = &rhs[self.n..];
        if inf_norm(lam) > MULT_INIT_MAX || lam.iter().any(|v| !v.is_finite()) {
            self.lam.fill(0.0);
        } else {
            self.lam.copy_from_slice(lam);
        }
    }

    /// Assembles and factorises the KKT matrix with inertia correction. Returns `false` when no
    /// regularisation up to `DW_MAX` gives the right inertia.
    fn factorise(&mut self) -> bool {
        let mut diag = vec![0.0; self.n];
        for i in 0..self.n {
            if self.has_l[i] {
                diag[i] += self.zl[i] / self.sl(i);
            }
            if self.has_u[i] {
                diag[i] += self.zu[i] / self.su(i);
            }
        }
        if let Some(lb) = &self.lbfgs {
            let xi = lb.xi();
            for d in diag.iter_mut().take(self.nq) {
                *d += xi;
            }
        }
        let hess = self.exact.then_some(&self.hess[..]);
        self.kkt.set_values(&diag, hess, &self.jac);
        let (n, m) = (self.n, self.m);
        let good =
            |i: Option<kkt::Inertia>| matches!(i, Some(x) if x.negative == m && x.positive == n);
        let first = self.kkt.factor(0.0, 0.0);
        if good(first) {
            self.last_dw = 0.0;
            return self.install_low_rank();
        }
        // Singular (a breakdown or too few negative pivots) -> dual regularisation.
        let singular = match first {
            None => true,
            Some(x) => x.negative < m,
        };
        let dc = if singular {
            DC_BAR * self.mu.powf(KAPPA_C)
        } else {
            0.0
        };
        let mut dw = if self.dw_last == 0.0 {
            DW_0
        } else {
            DW_MIN.max(KW_MINUS * self.dw_last)
        };
        loop {
            if good(self.kkt.factor(dw, dc)) {
                self.dw_last = dw;
                self.last_dw = dw;
                return self.install_low_rank();
            }
            dw *= if self.dw_last == 0.0 {
                KW_PLUS_BAR
            } else {
                KW_PLUS
            };
            if dw > DW_MAX {
                return false;
            }
        }
    }

    fn install_low_rank(&mut self) -> bool {
        let compact = self.lbfgs.as_ref().and_then(|lb| lb.compact());
        self.kkt.set_low_rank(compact)
    }

    /// The Newton direction for the current factorisation and a constraint right-hand side.
    fn solve_direction(&mut self, gphi: &[f64], c_rhs: &[f64]) -> Direction {
        let (n, m) = (self.n, self.m);
        let mut rhs = vec![0.0; n + m];
        let mut r = gphi.to_vec();
        self.jt_times(&self.lam, &mut r);
        for i in 0..n {
            rhs[i] = -r[i];
        }
        for i in 0..m {
            rhs[n + i] = -c_rhs[i];
        }
        self.kkt.solve(&mut rhs);
        Direction {
            dz: rhs[..n].to_vec(),
            dlam: rhs[n..].to_vec(),
        }
    }

    /// The bound-multiplier steps for a primal step `dz`.
    fn bound_mult_steps(&self, dz: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut dzl = vec![0.0; self.n];
        let mut dzu = vec![0.0; self.n];
        for i in 0..self.n {
            if self.has_l[i] {
                let s = self.sl(i);
                dzl[i] = self.mu / s - self.zl[i] - self.zl[i] / s * dz[i];
            }
            if self.has_u[i] {
                let s = self.su(i);
                dzu[i] = self.mu / s - self.zu[i] + self.zu[i] / s * dz[i];
            }
        }
        (dzl, dzu)
    }

    fn max_step_primal(&self, dz: &[f64]) -> f64 {
        let mut a: f64 = 1.0;
        for i in 0..self.n {
            if self.has_l[i] && dz[i] < 0.0 {
                a = a.min(-self.tau * self.sl(i) / dz[i]);
            }
            if self.has_u[i] && dz[i] > 0.0 {
                a = a.min(self.tau * self.su(i) / dz[i]);
            }
        }
        a
    }

    fn max_step_dual(&self, dzl: &[f64], dzu: &[f64]) -> f64 {
        let mut a: f64 = 1.0;
        for i in 0..self.n {
            if self.has_l[i] && dzl[i] < 0.0 {
                a = a.min(-self.tau * self.zl[i] / dzl[i]);
            }
            if self.has_u[i] && dzu[i] < 0.0 {
                a = a.min(-self.tau * self.zu[i] / dzu[i]);
            }
        }
        a
    }

    /// `Some(f_type)` if the trial point is accepted.
    fn accept(
        &self,
        theta: f64,
        phi: f64,
        gphi_d: f64,
        alpha: f64,
        theta_t: f64,
        phi_t: f64,
    ) -> Option<bool> {
        if !filter_accepts(&self.filter, theta_t, phi_t) {
            return None;
        }
        let noise = 10.0 * f64::EPSILON * phi.abs();
        let switching =
            gphi_d < 0.0 && alpha * (-gphi_d).powf(S_PHI) > DELTA_SWITCH * theta.powf(S_THETA);
        if theta <= self.theta_min && switching {
            (phi_t <= phi + ETA_PHI * alpha * gphi_d + noise).then_some(true)
        } else {
            (theta_t <= (1.0 - GAMMA_THETA) * theta || phi_t <= phi - GAMMA_PHI * theta + noise)
                .then_some(false)
        }
    }

    fn augment_filter(&mut self, theta: f64, phi: f64) {
        let (t, p) = ((1.0 - GAMMA_THETA) * theta, phi - GAMMA_PHI * theta);
        self.filter.retain(|&(ft, fp)| !(ft >= t && fp >= p));
        self.filter.push((t, p));
    }

    fn reset_filter(&mut self) {
        self.filter.clear();
        self.filter.push((self.theta_max, f64::NEG_INFINITY));
    }

    /// Takes the step to `z_new` (already evaluated: `f_new`, `c_new`) with multiplier steps.
    #[allow(clippy::too_many_arguments)]
    fn take_step(
        &mut self,
        z_new: Vec<f64>,
        f_new: f64,
        c_new: Vec<f64>,
        alpha: f64,
        dlam: &[f64],
        dzl: &[f64],
        dzu: &[f64],
    ) {
        let az = self.max_step_dual(dzl, dzu);
        if self.lbfgs.is_some() {
            self.prev = Some((self.z.clone(), self.grad.clone(), self.jac.clone()));
        }
        self.z = z_new;
        self.f = f_new;
        self.c = c_new;
        for i in 0..self.m {
            self.lam[i] += alpha * dlam[i];
        }
        for i in 0..self.n {
            if self.has_l[i] {
                let s = self.sl(i);
                let v = self.zl[i] + az * dzl[i];
                self.zl[i] = v
                    .min(KAPPA_SIGMA * self.mu / s)
                    .max(self.mu / (KAPPA_SIGMA * s));
            }
            if self.has_u[i] {
                let s = self.su(i);
                let v = self.zu[i] + az * dzu[i];
                self.zu[i] = v
                    .min(KAPPA_SIGMA * self.mu / s)
                    .max(self.mu / (KAPPA_SIGMA * s));
            }
        }
        self.last_alpha_pr = alpha;
        self.last_alpha_du = az;
    }

    fn trial(&self, dz: &[f64], alpha: f64) -> Vec<f64> {
        self.z.iter().zip(dz).map(|(z, d)| z + alpha * d).collect()
    }

    /// The filter line search. Returns `false` if it failed (restoration needed).
    fn line_search(
        &mut self,
        nlp: &mut dyn InternalNlp,
        dir: &Direction,
        gphi: &[f64],
    ) -> Result<bool, NlpError> {
        let theta = one_norm(&self.c);
        let phi = self.phi(self.f, &self.z);
        let gphi_d: f64 = gphi.iter().zip(&dir.dz).map(|(a, b)| a * b).sum();
        let alpha_max = self.max_step_primal(&dir.dz);
        let (dzl, dzu) = self.bound_mult_steps(&dir.dz);
        // A tiny step: take it whole (IPOPT's tiny_step_tol).
        let tiny = dir
            .dz
            .iter()
            .zip(&self.z)
            .all(|(d, z)| d.abs() <= 10.0 * f64::EPSILON * (1.0 + z.abs()));
        if tiny {
            let z_t = self.trial(&dir.dz, alpha_max);
            let f_t = nlp.objective(&z_t)?;
            let mut c_t = vec![0.0; self.m];
            nlp.constraints(&z_t, &mut c_t)?;
            self.take_step(z_t, f_t, c_t, alpha_max, &dir.dlam, &dzl, &dzu);
            self.tiny_steps += 1;
            self.force_mu_update = true;
            self.last_ls = 0;
            return Ok(true);
        }
        self.tiny_steps = 0;
        let alpha_min = {
            let base = if gphi_d < 0.0 {
                let mut a = GAMMA_THETA.min(GAMMA_PHI * theta / -gphi_d);
                if theta <= self.theta_min {
                    a = a.min(DELTA_SWITCH * theta.powf(S_THETA) / (-gphi_d).powf(S_PHI));
                }
                a
            } else {
                GAMMA_THETA
            };
            GAMMA_ALPHA * base
        };
        let mut alpha = alpha_max;
        let mut ls = 0;
        let mut c_t = vec![0.0; self.m];
        loop {
            let z_t = self.trial(&dir.dz, alpha);
            let f_t = nlp.objective(&z_t)?;
            nlp.constraints(&z_t, &mut c_t)?;
            let theta_t = one_norm(&c_t);
            let phi_t = self.phi(f_t, &z_t);
            if let Some(f_type) = self.accept(theta, phi, gphi_d, alpha, theta_t, phi_t) {
                if !f_type {
                    self.augment_filter(theta, phi);
                }
                self.take_step(z_t, f_t, c_t.clone(), alpha, &dir.dlam, &dzl, &dzu);
                self.last_ls = ls;
                return Ok(true);
            }
            if ls == 0 && theta_t >= theta {
                // Second-order corrections.
                let mut c_soc: Vec<f64> = (0..self.m).map(|i| alpha * self.c[i] + c_t[i]).collect();
                let mut theta_prev = theta_t;
                for _ in 0..MAX_SOC {
                    let d = self.solve_direction(gphi, &c_soc);
                    let a_soc = self.max_step_primal(&d.dz);
                    let z_s = self.trial(&d.dz, a_soc);
                    let f_s = nlp.objective(&z_s)?;
                    let mut c_s = vec![0.0; self.m];
                    nlp.constraints(&z_s, &mut c_s)?;
                    let theta_s = one_norm(&c_s);
                    let phi_s = self.phi(f_s, &z_s);
                    if let Some(f_type) = self.accept(theta, phi, gphi_d, alpha, theta_s, phi_s) {
                        if !f_type {
                            self.augment_filter(theta, phi);
                        }
                        let dz_soc: Vec<f64> = d.dz.clone();
                        let (dzl_s, dzu_s) = self.bound_mult_steps(&dz_soc);
                        self.take_step(z_s, f_s, c_s, a_soc, &d.dlam, &dzl_s, &dzu_s);
                        self.last_ls = ls;
                        return Ok(true);
                    }
                    if theta_s > KAPPA_SOC * theta_prev {
                        break;
                    }
                    theta_prev = theta_s;
                    for i in 0..self.m {
                        c_soc[i] = a_soc * c_soc[i] + c_s[i];
                    }
                }
            }
            alpha *= 0.5;
            ls += 1;
            if alpha < alpha_min {
                self.last_ls = ls;
                return Ok(false);
            }
        }
    }

    fn print_header(&self) {
        if self.settings.print_level >= 5 {
            eprintln!(
                "interior point{}: {} variables, {} constraints, KKT nnz {}, factor nnz {}",
                if self.restoration {
                    " (restoration)"
                } else {
                    ""
                },
                self.n,
                self.m,
                self.kkt.nnz(),
                self.kkt.factor_nnz()
            );
        }
        if self.settings.print_level >= 1 {
            eprintln!(
                "{}iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) alpha_du alpha_pr  ls",
                if self.restoration { "R" } else { " " }
            );
        }
    }

    fn print_iter(&self, iter: usize, dnorm: f64) {
        if self.settings.print_level >= 1 {
            let (d, p, _, _, _) = self.error_parts(self.mu);
            let rg = if self.last_dw > 0.0 {
                format!("{:6.1}", self.last_dw.log10())
            } else {
                "     -".to_string()
            };
            eprintln!(
                "{}{:4} {:14.7e} {:8.2e} {:8.2e} {:5.1} {:8.2e} {} {:8.2e} {:8.2e} {:3}",
                if self.restoration { "r" } else { " " },
                iter,
                self.f,
                p,
                d,
                self.mu.log10(),
                dnorm,
                rg,
                self.last_alpha_du,
                self.last_alpha_pr,
                self.last_ls
            );
        }
    }

    /// Whether the current point meets the tolerances.
    fn converged(&self, nlp: &dyn InternalNlp) -> bool {
        let (d, _, compl, sd, sc) = self.error_parts(0.0);
        let e0 = (d / sd).max(inf_norm(&self.c)).max(compl / sc);
        if e0 > self.settings.tolerance {
            return false;
        }
        let viol = (0..self.m).fold(0.0f64, |a, i| {
            a.max(self.c[i].abs() / nlp.constraint_scale(i))
        });
        let s = nlp.objective_scale();
        viol <= self.settings.constraint_violation_tolerance
            && d / s <= DUAL_INF_TOL
            && compl / s <= COMPL_INF_TOL
    }

    /// The interior-point iteration from the current iterate (whose `f` and `c` are evaluated).
    fn run(&mut self, nlp: &mut dyn InternalNlp, iters: &mut usize) -> Result<Outcome, NlpError> {
        let theta0 = one_norm(&self.c);
        self.theta_max = 1e4 * theta0.max(1.0);
        self.theta_min = 1e-4 * theta0.max(1.0);
        self.reset_filter();
        self.print_header();
        let mut dnorm = 0.0;
        let mut first = true;
        loop {
            self.evaluate_derivatives(nlp)?;
            if first && !self.restoration {
                self.least_squares_multipliers();
            }
            if let (Some(lb), Some((zp, gp, jp))) = (self.lbfgs.as_mut(), self.prev.take()) {
                let nq = self.nq;
                let s: Vec<f64> = (0..nq).map(|i| self.z[i] - zp[i]).collect();
                let mut gl_new = self.grad.clone();
                let mut gl_old = gp;
                for k in 0..self.jac.len() {
                    let (r, c) = (self.jac_rows[k], self.jac_cols[k]);
                    gl_new[c] += self.jac[k] * self.lam[r];
                    gl_old[c] += jp[k] * self.lam[r];
                }
                let y: Vec<f64> = (0..nq).map(|i| gl_new[i] - gl_old[i]).collect();
                lb.update(s, y);
            }
            if self.exact {
                nlp.hessian(&self.z, 1.0, &self.lam, &mut self.hess)?;
            }
            self.print_iter(*iters, dnorm);
            if self.restoration && !first && nlp.restoration_done(&self.z, &self.c)? {
                return Ok(Outcome::Restored);
            }
            first = false;
            if self.converged(nlp) {
                return Ok(Outcome::Converged);
            }
            if *iters >= self.settings.max_iterations {
                return Ok(Outcome::IterationLimit);
            }
            if inf_norm(&self.z) > 1e20 {
                return Ok(Outcome::Numerical("diverging iterates".into()));
            }
            if self.tiny_steps >= 2 && self.mu <= self.mu_min {
                return Ok(Outcome::Stalled("search direction became too small".into()));
            }
            // Barrier update.
            while self.mu > self.mu_min
                && (self.force_mu_update || self.error(self.mu) <= KAPPA_EPS * self.mu)
            {
                self.force_mu_update = false;
                self.mu = self
                    .mu_min
                    .max((KAPPA_MU * self.mu).min(self.mu.powf(THETA_MU)));
                self.tau = TAU_MIN.max(1.0 - self.mu);
                self.reset_filter();
            }
            self.force_mu_update = false;
            if !self.factorise() {
                return Ok(Outcome::Numerical(
                    "the KKT matrix could not be regularised".into(),
                ));
            }
            let gphi = self.grad_phi();
            let c = self.c.clone();
            let dir = self.solve_direction(&gphi, &c);
            if dir.dz.iter().chain(&dir.dlam).any(|v| !v.is_finite()) {
                return Ok(Outcome::Numerical("non-finite search direction".into()));
            }
            dnorm = inf_norm(&dir.dz);
            *iters += 1;
            if !self.line_search(nlp, &dir, &gphi)? {
                if self.restoration {
                    return Ok(Outcome::Stalled(
                        "the restoration phase's line search failed".into(),
                    ));
                }
                match self.restore(nlp, iters)? {
                    Outcome::Restored => {
                        self.print_header();
                        continue;
                    }
                    other => return Ok(other),
                }
            }
        }
    }

    /// The feasibility restoration phase.
    fn restore(
        &mut self,
        nlp: &mut dyn InternalNlp,
        iters: &mut usize,
    ) -> Result<Outcome, NlpError> {
        let theta = one_norm(&self.c);
        let phi = self.phi(self.f, &self.z);
        self.augment_filter(theta, phi);
        if self.lbfgs.is_some() {
            self.prev = None;
        }
        let mu_r = self.mu.max(inf_norm(&self.c));
        let (n, m) = (self.n, self.m);
        let z_ref = self.z.clone();
        let c_now = self.c.clone();
        let filter = self.filter.clone();
        let outcome;
        let (z_new, zl_new, zu_new);
        {
            let mut resto = Restoration::new(&mut *nlp, &z_ref, mu_r, filter, self.mu, theta);
            let (p, q) = resto.initial_pq(&c_now, mu_r);
            let rho = resto.rho;
            let mut sub = Ipm::new(&resto, self.settings, true, mu_r)?;
            sub.z[..n].copy_from_slice(&z_ref);
            sub.z[n..n + m].copy_from_slice(&p);
            sub.z[n + m..].copy_from_slice(&q);
            for i in 0..n {
                sub.zl[i] = if self.has_l[i] {
                    rho.min(self.zl[i])
                } else {
                    0.0
                };
                sub.zu[i] = if self.has_u[i] {
                    rho.min(self.zu[i])
                } else {
                    0.0
                };
            }
            for i in 0..m {
                sub.zl[n + i] = mu_r / p[i];
                sub.zl[n + m + i] = mu_r / q[i];
            }
            sub.f = resto.objective(&sub.z)?;
            resto.constraints(&sub.z.clone(), &mut sub.c)?;
            outcome = sub.run(&mut resto, iters)?;
            z_new = sub.z[..n].to_vec();
            zl_new = sub.zl[..n].to_vec();
            zu_new = sub.zu[..n].to_vec();
        }
        match outcome {
            Outcome::Restored => {
                self.z = z_new;
                let big = inf_norm(&zl_new).max(inf_norm(&zu_new)) > 1e3;
                for i in 0..n {
                    self.zl[i] = if self.has_l[i] {
                        if big {
                            1.0
                        } else {
                            zl_new[i]
                        }
                    } else {
                        0.0
                    };
                    self.zu[i] = if self.has_u[i] {
                        if big {
                            1.0
                        } else {
                            zu_new[i]
                        }
                    } else {
                        0.0
                    };
                }
                self.f = nlp.objective(&self.z)?;
                nlp.constraints(&self.z, &mut self.c)?;
                self.evaluate_derivatives(nlp)?;
                self.least_squares_multipliers();
                Ok(Outcome::Restored)
            }
            Outcome::Converged => {
                let mut c = vec![0.0; m];
                nlp.constraints(&z_new, &mut c)?;
                let viol = (0..m).fold(0.0f64, |a, i| a.max(c[i].abs() / nlp.constraint_scale(i)));
                self.z = z_new;
                self.f = nlp.objective(&self.z)?;
                self.c = c;
                self.zl = zl_new;
                self.zu = zu_new;
                self.evaluate_derivatives(nlp)?;
                if viol > self.settings.constraint_violation_tolerance {
                    Ok(Outcome::Infeasible(format!(
                        "converged to a point of local infeasibility (constraint violation {viol:.3e})"
                    )))
                } else {
                    Ok(Outcome::Stalled(
                        "the restoration phase found a feasible point the filter rejects".into(),
                    ))
                }
            }
            Outcome::Infeasible(s) => Ok(Outcome::Infeasible(s)),
            Outcome::IterationLimit => Ok(Outcome::IterationLimit),
            Outcome::Stalled(s) => Ok(Outcome::Stalled(format!("restoration failed: {s}"))),
            Outcome::Numerical(s) => Ok(Outcome::Numerical(format!("restoration failed: {s}"))),
        }
    }
}

/// The pure-Rust primal-dual interior-point solver (see the [module docs](self)).
#[derive(Clone, Debug)]
pub struct InteriorPoint {
    settings: NlpSettings,
    restart: Restart,
}

/// How the interior point starts: the initial barrier parameter `mu_0` and how far the start
/// is pushed inside its bounds (IPOPT's `mu_init` and `bound_push`/`bound_frac`). A warm start
/// from a previous solution gains from both small (IPOPT's `warm_start_init_point` with
/// `mu_init` 1e-4 to 1e-6 and a small `warm_start_bound_push`): the default restarts far from
/// the central path whatever the start point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Restart {
    /// `mu_0` (default 0.1).
    pub barrier: f64,
    /// The relative push inside the bounds (default 1e-2).
    pub bound_push: f64,
}

impl Default for Restart {
    fn default() -> Self {
        Self {
            barrier: MU_INIT,
            bound_push: BOUND_PUSH,
        }
    }
}

impl InteriorPoint {
    /// A solver with validated settings.
    pub fn new(settings: NlpSettings) -> Result<Self, NlpError> {
        settings.validate()?;
        Ok(Self {
            settings,
            restart: Restart::default(),
        })
    }

    /// The same solver starting with `restart`'s barrier and bound push (both in `(0, 0.5)`).
    pub fn with_restart(mut self, restart: Restart) -> Result<Self, NlpError> {
        for (name, v) in [
            ("restart barrier", restart.barrier),
            ("restart bound_push", restart.bound_push),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 0.5) {
                return Err(NlpError::InvalidSettings(format!(
                    "{name}: must be in (0, 0.5), got {v}"
                )));
            }
        }
        self.restart = restart;
        Ok(self)
    }

    /// How the solver starts.
    pub fn restart(&self) -> Restart {
        self.restart
    }

    /// The settings.
    pub fn settings(&self) -> &NlpSettings {
        &self.settings
    }
}

impl NlpSolver for InteriorPoint {
    fn name(&self) -> &'static str {
        "interior-point"
    }

    fn solve(&mut self, problem: &mut dyn NlpProblem) -> Result<NlpSolution, NlpError> {
        let start = Instant::now();
        let exact = self.settings.hessian == HessianMode::Exact;
        let data = ProblemData::read(problem, exact)?;
        let (n_orig, m_orig) = (data.n, data.m);
        let mut nlp = Reformulated::new(problem, data, exact)?;
        let mut iters = 0usize;
        let mut z = nlp.initial_z()?;
        if z.is_empty() {
            // Every variable fixed and no inequality rows (so, by the degrees-of-freedom check,
            // no constraints at all): nothing to optimise.
            let x = nlp.full_x(&z);
            let (objective, g) = nlp.evaluate_original(&x)?;
            let r = nlp.lagrangian_gradient(&x, &[])?;
            return Ok(NlpSolution {
                status: NlpStatus::Converged,
                message: "every variable is fixed".to_string(),
                constraint_violation: nlp.data.violation(&x, &g),
                x,
                constraints: g,
                constraint_multipliers: Vec::new(),
                lower_bound_multipliers: r.iter().map(|v| v.max(0.0)).collect(),
                upper_bound_multipliers: r.iter().map(|v| (-v).max(0.0)).collect(),
                objective,
                iterations: 0,
                wall_time: start.elapsed(),
            });
        }
        let mut ipm = Ipm::new(&nlp, &self.settings, false, self.restart.barrier)?;
        ipm.z.copy_from_slice(&z);
        ipm.push_inside(self.restart.bound_push);
        for i in 0..ipm.n {
            ipm.zl[i] = if ipm.has_l[i] { 1.0 } else { 0.0 };
            ipm.zu[i] = if ipm.has_u[i] { 1.0 } else { 0.0 };
        }
        ipm.f = nlp.objective(&ipm.z)?;
        let zc = ipm.z.clone();
        nlp.constraints(&zc, &mut ipm.c)?;
        let outcome = ipm.run(&mut nlp, &mut iters)?;
        z.copy_from_slice(&ipm.z);
        let (status, message) = match outcome {
            Outcome::Converged => (NlpStatus::Converged, "optimal solution found".to_string()),
            Outcome::Infeasible(s) => (NlpStatus::Infeasible, s),
            Outcome::IterationLimit => (
                NlpStatus::IterationLimit,
                "maximum number of iterations exceeded".to_string(),
            ),
            Outcome::Stalled(s) => (NlpStatus::Stalled, s),
            Outcome::Numerical(s) => (NlpStatus::NumericalError, s),
            Outcome::Restored => (
                NlpStatus::Stalled,
                "unexpected restoration outcome".to_string(),
            ),
        };
        // Back to the original problem's units.
        let nf = nlp.free.len();
        // Back inside the original (unrelaxed) variable bounds (IPOPT's honor_original_bounds).
        for (k, &j) in nlp.free.iter().enumerate() {
            z[k] = z[k].clamp(nlp.data.x_l[j], nlp.data.x_u[j]);
        }
        let x = nlp.full_x(&z[..nf]);
        let s_f = nlp.obj_scale;
        let lambda: Vec<f64> = (0..m_orig)
            .map(|i| ipm.lam[i] * nlp.con_scale[i] / s_f)
            .collect();
        let mut zl = vec![0.0; n_orig];
        let mut zu = vec![0.0; n_orig];
        for (k, &j) in nlp.free.iter().enumerate() {
            zl[j] = ipm.zl[k] / s_f;
            zu[j] = ipm.zu[k] / s_f;
        }
        if nf < n_orig {
            let r = nlp.lagrangian_gradient(&x, &lambda)?;
            for j in 0..n_orig {
                if nlp.free_pos[j] == usize::MAX {
                    if r[j] > 0.0 {
                        zl[j] = r[j];
                    } else {
                        zu[j] = -r[j];
                    }
                }
            }
        }
        let (objective, g) = nlp.evaluate_original(&x)?;
        let constraint_violation = nlp.data.violation(&x, &g);
        Ok(NlpSolution {
            status,
            message,
            x,
            constraints: g,
            constraint_multipliers: lambda,
            lower_bound_multipliers: zl,
            upper_bound_multipliers: zu,
            objective,
            constraint_violation,
            iterations: iters,
            wall_time: start.elapsed(),
        })
    }
}
