//! The IPOPT backend (cargo feature `ipopt`): a small FFI to IPOPT's C interface
//! (`IpStdCInterface.h`), linked dynamically through pkg-config by `build.rs`.
//!
//! Written against IPOPT 3.11 (Debian 12's `coinor-libipopt-dev`), whose C interface has
//! `Number = double`, `Index = Int = int`, `Bool = int` and non-`const` `char*` option names;
//! the same declarations hold for later 3.x releases.
//!
//! Callback outputs are checked for NaN and infinity here (IPOPT would treat them as a failed
//! evaluation and cut the step); the first non-finite value stops the solve through the
//! intermediate callback and is returned as [`NlpError::NonFinite`]. A panic inside a callback is
//! caught at the FFI boundary and resumed after `IpoptSolve` returns.
//!
//! Status mapping (`ApplicationReturnStatus`): `Solve_Succeeded`, `Feasible_Point_Found` ->
//! `Converged`; `Infeasible_Problem_Detected` -> `Infeasible`; `Maximum_Iterations_Exceeded`,
//! `Maximum_CpuTime_Exceeded` -> `IterationLimit`; `Solved_To_Acceptable_Level` (the tolerance
//! was not reached), `Search_Direction_Becomes_Too_Small`, `Restoration_Failed` -> `Stalled`;
//! `Diverging_Iterates`, `Error_In_Step_Computation` and internal errors -> `NumericalError`;
//! `Not_Enough_Degrees_Of_Freedom`, `Invalid_Problem_Definition`, `Invalid_Option`,
//! `Invalid_Number_Detected` -> `Err`.

use std::any::Any;
use std::ffi::{c_char, c_void, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use super::problem::{check_finite, ProblemData};
use super::{
    HessianMode, NlpError, NlpProblem, NlpSettings, NlpSolution, NlpSolver, NlpStatus, WarmStart,
};

#[allow(non_camel_case_types, non_snake_case, dead_code)]
mod ffi {
    use std::ffi::{c_char, c_int, c_void};

    pub type Number = f64;
    pub type Index = c_int;
    pub type Int = c_int;
    pub type Bool = c_int;
    pub type UserDataPtr = *mut c_void;
    /// `struct IpoptProblemInfo*`, opaque.
    pub type IpoptProblem = *mut c_void;

    pub const TRUE: Bool = 1;
    pub const FALSE: Bool = 0;

    pub type Eval_F_CB = extern "C" fn(Index, *mut Number, Bool, *mut Number, UserDataPtr) -> Bool;
    pub type Eval_Grad_F_CB =
        extern "C" fn(Index, *mut Number, Bool, *mut Number, UserDataPtr) -> Bool;
    pub type Eval_G_CB =
        extern "C" fn(Index, *mut Number, Bool, Index, *mut Number, UserDataPtr) -> Bool;
    pub type Eval_Jac_G_CB = extern "C" fn(
        Index,
        *mut Number,
        Bool,
        Index,
        Index,
        *mut Index,
        *mut Index,
        *mut Number,
        UserDataPtr,
    ) -> Bool;
    pub type Eval_H_CB = extern "C" fn(
        Index,
        *mut Number,
        Bool,
        Number,
        Index,
        *mut Number,
        Bool,
        Index,
        *mut Index,
        *mut Index,
        *mut Number,
        UserDataPtr,
    ) -> Bool;
    pub type Intermediate_CB = extern "C" fn(
        Index,
        Index,
        Number,
        Number,
        Number,
        Number,
        Number,
        Number,
        Number,
        Number,
        Index,
        UserDataPtr,
    ) -> Bool;

    extern "C" {
        pub fn CreateIpoptProblem(
            n: Index,
            x_L: *mut Number,
            x_U: *mut Number,
            m: Index,
            g_L: *mut Number,
            g_U: *mut Number,
            nele_jac: Index,
            nele_hess: Index,
            index_style: Index,
            eval_f: Eval_F_CB,
            eval_g: Eval_G_CB,
            eval_grad_f: Eval_Grad_F_CB,
            eval_jac_g: Eval_Jac_G_CB,
            eval_h: Eval_H_CB,
        ) -> IpoptProblem;
        pub fn FreeIpoptProblem(ipopt_problem: IpoptProblem);
        pub fn AddIpoptStrOption(
            ipopt_problem: IpoptProblem,
            keyword: *mut c_char,
            val: *mut c_char,
        ) -> Bool;
        pub fn AddIpoptNumOption(
            ipopt_problem: IpoptProblem,
            keyword: *mut c_char,
            val: Number,
        ) -> Bool;
        pub fn AddIpoptIntOption(
            ipopt_problem: IpoptProblem,
            keyword: *mut c_char,
            val: Int,
        ) -> Bool;
        pub fn SetIntermediateCallback(
            ipopt_problem: IpoptProblem,
            intermediate_cb: Intermediate_CB,
        ) -> Bool;
        /// Returns `enum ApplicationReturnStatus` (an `int`).
        pub fn IpoptSolve(
            ipopt_problem: IpoptProblem,
            x: *mut Number,
            g: *mut Number,
            obj_val: *mut Number,
            mult_g: *mut Number,
            mult_x_L: *mut Number,
            mult_x_U: *mut Number,
            user_data: UserDataPtr,
        ) -> c_int;
    }
}

use ffi::{Bool, Index, Number, FALSE, TRUE};

/// IPOPT through its C interface (see the [module docs](self)).
#[derive(Clone, Debug)]
pub struct Ipopt {
    settings: NlpSettings,
}

impl Ipopt {
    /// A solver with validated settings.
    pub fn new(settings: NlpSettings) -> Result<Self, NlpError> {
        settings.validate()?;
        Ok(Self { settings })
    }

    /// The settings.
    pub fn settings(&self) -> &NlpSettings {
        &self.settings
    }
}

/// What the callbacks see through `user_data`.
struct Context<'a> {
    problem: &'a mut dyn NlpProblem,
    data: &'a ProblemData,
    error: Option<NlpError>,
    panic: Option<Box<dyn Any + Send>>,
    iterations: usize,
}

/// Runs `f` on the context behind `user_data`, turning a recorded error or a panic into `FALSE`.
fn with_context(
    user_data: *mut c_void,
    f: impl FnOnce(&mut Context<'_>) -> Result<(), NlpError>,
) -> Bool {
    // SAFETY: `user_data` is the `&mut Context` that `solve` passed to `IpoptSolve`, alive and
    // not otherwise borrowed for the duration of the call.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_>) };
    if ctx.error.is_some() || ctx.panic.is_some() {
        return FALSE;
    }
    match catch_unwind(AssertUnwindSafe(|| f(ctx))) {
        Ok(Ok(())) => TRUE,
        Ok(Err(e)) => {
            ctx.error = Some(e);
            FALSE
        }
        Err(p) => {
            ctx.panic = Some(p);
            FALSE
        }
    }
}

/// `len` values at `ptr` as a slice (empty if `len == 0`, whatever `ptr` is).
///
/// # Safety
/// `ptr` must point to `len` valid `f64` when `len > 0`.
unsafe fn slice<'a>(ptr: *const Number, len: usize) -> &'a [f64] {
    if len == 0 {
        &[]
    } else {
        std::slice::from_raw_parts(ptr, len)
    }
}

/// # Safety
/// `ptr` must point to `len` valid, writable `f64` when `len > 0`.
unsafe fn slice_mut<'a>(ptr: *mut Number, len: usize) -> &'a mut [f64] {
    if len == 0 {
        &mut []
    } else {
        std::slice::from_raw_parts_mut(ptr, len)
    }
}

extern "C" fn eval_f(
    n: Index,
    x: *mut Number,
    _new_x: Bool,
    obj: *mut Number,
    user_data: *mut c_void,
) -> Bool {
    with_context(user_data, |ctx| {
        // SAFETY: IPOPT passes `n` values in `x` and one writable value in `obj`.
        let x = unsafe { slice(x, n as usize) };
        let f = ctx.problem.objective(x);
        check_finite("objective", &[f])?;
        unsafe { *obj = f };
        Ok(())
    })
}

extern "C" fn eval_grad_f(
    n: Index,
    x: *mut Number,
    _new_x: Bool,
    grad: *mut Number,
    user_data: *mut c_void,
) -> Bool {
    with_context(user_data, |ctx| {
        // SAFETY: IPOPT passes `n` values in `x` and `n` writable values in `grad`.
        let (x, grad) = unsafe { (slice(x, n as usize), slice_mut(grad, n as usize)) };
        ctx.problem.gradient(x, grad);
        check_finite("gradient", grad)
    })
}

extern "C" fn eval_g(
    n: Index,
    x: *mut Number,
    _new_x: Bool,
    m: Index,
    g: *mut Number,
    user_data: *mut c_void,
) -> Bool {
    with_context(user_data, |ctx| {
        // SAFETY: IPOPT passes `n` values in `x` and `m` writable values in `g`.
        let (x, g) = unsafe { (slice(x, n as usize), slice_mut(g, m as usize)) };
        ctx.problem.constraints(x, g);
        check_finite("constraints", g)
    })
}

#[allow(clippy::too_many_arguments)]
extern "C" fn eval_jac_g(
    n: Index,
    x: *mut Number,
    _new_x: Bool,
    _m: Index,
    nele: Index,
    i_row: *mut Index,
    j_col: *mut Index,
    values: *mut Number,
    user_data: *mut c_void,
) -> Bool {
    with_context(user_data, |ctx| {
        let nele = nele as usize;
        if values.is_null() {
            // SAFETY: in structure mode IPOPT passes `nele` writable indices in each array.
            let (rows, cols) = unsafe {
                (
                    std::slice::from_raw_parts_mut(i_row, nele),
                    std::slice::from_raw_parts_mut(j_col, nele),
                )
            };
            for k in 0..nele {
                rows[k] = ctx.data.jac.rows[k] as Index;
                cols[k] = ctx.data.jac.cols[k] as Index;
            }
            Ok(())
        } else {
            // SAFETY: in value mode IPOPT passes `n` values in `x` and `nele` writable values.
            let (x, v) = unsafe { (slice(x, n as usize), slice_mut(values, nele)) };
            ctx.problem.jacobian_values(x, v);
            check_finite("jacobian_values", v)
        }
    })
}

#[allow(clippy::too_many_arguments)]
extern "C" fn eval_h(
    n: Index,
    x: *mut Number,
    _new_x: Bool,
    obj_factor: Number,
    m: Index,
    lambda: *mut Number,
    _new_lambda: Bool,
    nele: Index,
    i_row: *mut Index,
    j_col: *mut Index,
    values: *mut Number,
    user_data: *mut c_void,
) -> Bool {
    with_context(user_data, |ctx| {
        let nele = nele as usize;
        let Some(h) = &ctx.data.hess else {
            return Ok(());
        };
        if values.is_null() {
            // SAFETY: in structure mode IPOPT passes `nele` writable indices in each array.
            let (rows, cols) = unsafe {
                (
                    std::slice::from_raw_parts_mut(i_row, nele),
                    std::slice::from_raw_parts_mut(j_col, nele),
                )
            };
            for k in 0..nele {
                rows[k] = h.rows[k] as Index;
                cols[k] = h.cols[k] as Index;
            }
            Ok(())
        } else {
            // SAFETY: in value mode IPOPT passes `n` values in `x`, `m` in `lambda` and `nele`
            // writable values.
            let (x, l, v) = unsafe {
                (
                    slice(x, n as usize),
                    slice(lambda, m as usize),
                    slice_mut(values, nele),
                )
            };
            ctx.problem.hessian_values(x, obj_factor, l, v);
            check_finite("hessian_values", v)
        }
    })
}

#[allow(clippy::too_many_arguments)]
extern "C" fn intermediate(
    _alg_mod: Index,
    iter_count: Index,
    _obj_value: Number,
    _inf_pr: Number,
    _inf_du: Number,
    _mu: Number,
    _d_norm: Number,
    _regularization_size: Number,
    _alpha_du: Number,
    _alpha_pr: Number,
    _ls_trials: Index,
    user_data: *mut c_void,
) -> Bool {
    // SAFETY: as in `with_context`.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_>) };
    ctx.iterations = ctx.iterations.max(iter_count.max(0) as usize);
    if ctx.error.is_some() || ctx.panic.is_some() {
        FALSE
    } else {
        TRUE
    }
}

/// Frees the IPOPT problem on every exit path.
struct Handle(ffi::IpoptProblem);

impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: the pointer came from `CreateIpoptProblem` and is freed once.
        unsafe { ffi::FreeIpoptProblem(self.0) }
    }
}

impl Handle {
    fn str_option(&self, key: &str, value: &str) -> Result<(), NlpError> {
        let (k, v) = (CString::new(key).unwrap(), CString::new(value).unwrap());
        // SAFETY: IPOPT copies the NUL-terminated strings (the `char*` are not written).
        let ok = unsafe {
            ffi::AddIpoptStrOption(self.0, k.as_ptr() as *mut c_char, v.as_ptr() as *mut c_char)
        };
        (ok != FALSE)
            .then_some(())
            .ok_or_else(|| NlpError::Backend(format!("IPOPT rejected option {key} = {value}")))
    }
    fn num_option(&self, key: &str, value: f64) -> Result<(), NlpError> {
        let k = CString::new(key).unwrap();
        // SAFETY: as above.
        let ok = unsafe { ffi::AddIpoptNumOption(self.0, k.as_ptr() as *mut c_char, value) };
        (ok != FALSE)
            .then_some(())
            .ok_or_else(|| NlpError::Backend(format!("IPOPT rejected option {key} = {value}")))
    }
    fn int_option(&self, key: &str, value: i32) -> Result<(), NlpError> {
        let k = CString::new(key).unwrap();
        // SAFETY: as above.
        let ok = unsafe { ffi::AddIpoptIntOption(self.0, k.as_ptr() as *mut c_char, value) };
        (ok != FALSE)
            .then_some(())
            .ok_or_else(|| NlpError::Backend(format!("IPOPT rejected option {key} = {value}")))
    }
}

/// Serialises IPOPT solves (see [`Ipopt::solve`]).
static IPOPT_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn to_index(what: &'static str, v: usize) -> Result<Index, NlpError> {
    Index::try_from(v)
        .map_err(|_| NlpError::Backend(format!("{what} = {v} does not fit IPOPT's 32-bit Index")))
}

impl NlpSolver for Ipopt {
    fn name(&self) -> &'static str {
        "ipopt"
    }

    fn solve(&mut self, problem: &mut dyn NlpProblem) -> Result<NlpSolution, NlpError> {
        self.run(problem, None)
    }

    /// IPOPT's warm start: `warm_start_init_point yes` with the given multipliers, the initial
    /// barrier `mu_init` at the tolerance, and the bound pushes (`warm_start_bound_push`,
    /// `..._bound_frac`, `..._slack_bound_push`, `..._slack_bound_frac`,
    /// `..._mult_bound_push`) at `1e-9`, so that a KKT point is left (almost) where it is.
    fn solve_warm(
        &mut self,
        problem: &mut dyn NlpProblem,
        start: &WarmStart,
    ) -> Result<NlpSolution, NlpError> {
        start.check(problem.num_variables(), problem.num_constraints())?;
        self.run(problem, Some(start))
    }
}

impl Ipopt {
    fn run(
        &mut self,
        problem: &mut dyn NlpProblem,
        warm: Option<&WarmStart>,
    ) -> Result<NlpSolution, NlpError> {
        let start = Instant::now();
        let exact = self.settings.hessian == HessianMode::Exact;
        let data = ProblemData::read(problem, exact)?;
        let (n, m) = (data.n, data.m);
        let n_eq = (0..m).filter(|&i| data.g_l[i] == data.g_u[i]).count();
        let n_free = (0..n).filter(|&j| data.x_l[j] != data.x_u[j]).count();
        if n_eq > n_free {
            return Err(NlpError::TooFewDegreesOfFreedom {
                equalities: n_eq,
                free: n_free,
            });
        }
        let nele_hess = data.hess.as_ref().map_or(0, |h| h.nnz());
        // Debian's IPOPT solves its linear systems with MUMPS, whose Fortran state is global and
        // not reentrant: two solves at once (parallel tests, rayon sweeps) crash with SIGSEGV.
        // One IPOPT solve at a time per process.
        let _one_at_a_time = IPOPT_LOCK
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let (mut x_l, mut x_u, mut g_l, mut g_u) = (
            data.x_l.clone(),
            data.x_u.clone(),
            data.g_l.clone(),
            data.g_u.clone(),
        );
        // SAFETY: the arrays hold n and m values and are copied by IPOPT; the callbacks match
        // the C signatures.
        let raw = unsafe {
            ffi::CreateIpoptProblem(
                to_index("n", n)?,
                x_l.as_mut_ptr(),
                x_u.as_mut_ptr(),
                to_index("m", m)?,
                g_l.as_mut_ptr(),
                g_u.as_mut_ptr(),
                to_index("Jacobian nonzeros", data.jac.nnz())?,
                to_index("Hessian nonzeros", nele_hess)?,
                0,
                eval_f,
                eval_g,
                eval_grad_f,
                eval_jac_g,
                eval_h,
            )
        };
        if raw.is_null() {
            return Err(NlpError::Backend("CreateIpoptProblem failed".into()));
        }
        let handle = Handle(raw);
        let s = &self.settings;
        handle.str_option("sb", "yes")?;
        handle.int_option("print_level", s.print_level as i32)?;
        handle.num_option("tol", s.tolerance)?;
        handle.num_option("constr_viol_tol", s.constraint_violation_tolerance)?;
        handle.int_option("max_iter", s.max_iterations as i32)?;
        match s.hessian {
            HessianMode::Exact => handle.str_option("hessian_approximation", "exact")?,
            HessianMode::LimitedMemory => {
                handle.str_option("hessian_approximation", "limited-memory")?;
                handle.int_option("limited_memory_max_history", s.lbfgs_memory as i32)?;
            }
        }
        // SAFETY: `intermediate` matches `Intermediate_CB`.
        unsafe { ffi::SetIntermediateCallback(handle.0, intermediate) };

        let mut x = data.x0.clone();
        let mut g = vec![0.0; m];
        let mut obj = 0.0;
        let mut mult_g = vec![0.0; m];
        let mut mult_l = vec![0.0; n];
        let mut mult_u = vec![0.0; n];
        if let Some(w) = warm {
            handle.str_option("warm_start_init_point", "yes")?;
            handle.num_option("mu_init", s.tolerance)?;
            for key in [
                "warm_start_bound_push",
                "warm_start_bound_frac",
                "warm_start_slack_bound_push",
                "warm_start_slack_bound_frac",
                "warm_start_mult_bound_push",
            ] {
                handle.num_option(key, 1e-9)?;
            }
            x.copy_from_slice(&w.x);
            mult_g.copy_from_slice(&w.constraint_multipliers);
            mult_l.copy_from_slice(&w.lower_bound_multipliers);
            mult_u.copy_from_slice(&w.upper_bound_multipliers);
        }
        let mut ctx = Context {
            problem: &mut *problem,
            data: &data,
            error: None,
            panic: None,
            iterations: 0,
        };
        // SAFETY: every array has the size IPOPT expects; `ctx` outlives the call.
        let code = unsafe {
            ffi::IpoptSolve(
                handle.0,
                x.as_mut_ptr(),
                g.as_mut_ptr(),
                &mut obj,
                mult_g.as_mut_ptr(),
                mult_l.as_mut_ptr(),
                mult_u.as_mut_ptr(),
                &mut ctx as *mut Context<'_> as *mut c_void,
            )
        };
        drop(handle);
        let Context {
            error,
            panic,
            iterations,
            ..
        } = ctx;
        if let Some(p) = panic {
            std::panic::resume_unwind(p);
        }
        if let Some(e) = error {
            return Err(e);
        }
        let (status, name) = match code {
            0 => (NlpStatus::Converged, "Solve_Succeeded"),
            1 => (NlpStatus::Stalled, "Solved_To_Acceptable_Level"),
            2 => (NlpStatus::Infeasible, "Infeasible_Problem_Detected"),
            3 => (NlpStatus::Stalled, "Search_Direction_Becomes_Too_Small"),
            4 => (NlpStatus::NumericalError, "Diverging_Iterates"),
            5 => (NlpStatus::Stalled, "User_Requested_Stop"),
            6 => (NlpStatus::Converged, "Feasible_Point_Found"),
            -1 => (NlpStatus::IterationLimit, "Maximum_Iterations_Exceeded"),
            -2 => (NlpStatus::Stalled, "Restoration_Failed"),
            -3 => (NlpStatus::NumericalError, "Error_In_Step_Computation"),
            -4 => (NlpStatus::IterationLimit, "Maximum_CpuTime_Exceeded"),
            -10 => {
                return Err(NlpError::TooFewDegreesOfFreedom {
                    equalities: n_eq,
                    free: n_free,
                })
            }
            -11 => {
                return Err(NlpError::Backend(
                    "IPOPT: Invalid_Problem_Definition".into(),
                ))
            }
            -12 => return Err(NlpError::Backend("IPOPT: Invalid_Option".into())),
            -13 => return Err(NlpError::Backend("IPOPT: Invalid_Number_Detected".into())),
            -100 => (NlpStatus::NumericalError, "Unrecoverable_Exception"),
            -101 => (NlpStatus::NumericalError, "NonIpopt_Exception_Thrown"),
            -102 => (NlpStatus::NumericalError, "Insufficient_Memory"),
            _ => (NlpStatus::NumericalError, "Internal_Error"),
        };
        // Bound multipliers of fixed variables from stationarity (as the pure-Rust backend).
        if n_free < n {
            let mut r = vec![0.0; n];
            problem.gradient(&x, &mut r);
            let mut jv = vec![0.0; data.jac.nnz()];
            problem.jacobian_values(&x, &mut jv);
            for k in 0..jv.len() {
                r[data.jac.cols[k]] += jv[k] * mult_g[data.jac.rows[k]];
            }
            for j in 0..n {
                if data.x_l[j] == data.x_u[j] {
                    mult_l[j] = r[j].max(0.0);
                    mult_u[j] = (-r[j]).max(0.0);
                }
            }
        }
        let constraint_violation = data.violation(&x, &g);
        Ok(NlpSolution {
            status,
            message: format!("IPOPT: {name} ({code})"),
            x,
            constraints: g,
            constraint_multipliers: mult_g,
            lower_bound_multipliers: mult_l,
            upper_bound_multipliers: mult_u,
            objective: obj,
            constraint_violation,
            iterations,
            wall_time: start.elapsed(),
        })
    }
}
