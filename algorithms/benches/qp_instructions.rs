//! Instruction counts (callgrind, through gungraun) of one QP solve: Goldfarb-Idnani (cold,
//! and reusing the factorisation of the same `H`) against Clarabel, on a seeded problem of the
//! paper's size (12 variables, 6 equalities, 20 inequalities), and on Draco's real SRS QPs: eq. 11
//! (12 variables, 24 box rows) at a drawn sample and eq. 14 (7 variables, 3 equalities, 36
//! inequalities) at a kept state, as `run_srs` builds them, and a seeded 6-variable box QP (the
//! form and size of one eq. 11 block as `run_srs` solves it, with the same `H` as the previous
//! solve). Deterministic on a noisy machine.
//! Run with `bash scripts/instruction_counts.sh`.

use std::hint::black_box;

use algorithms::qp::{ClarabelQp, GoldfarbIdnani, QpProblem, QpSolver};
use gungraun::{library_benchmark, library_benchmark_group, main};

mod common;

fn problem() -> QpProblem {
    common::seeded_problem(12, 6, 20)
}

/// Draco's first eq. 11 QP (`eq11 = true`) or eq. 14 QP.
fn draco_qp(eq11: bool) -> QpProblem {
    let (mut a, mut b) = common::draco_srs_qps(1);
    if eq11 {
        a.remove(0)
    } else {
        b.remove(0)
    }
}

/// A solver that has already solved the problem once (so its `H` factorisation is cached). The
/// benchmark returns it, so that dropping it is not counted.
fn warmed_solver(p: QpProblem) -> (GoldfarbIdnani, QpProblem) {
    let mut gi = GoldfarbIdnani::new(Default::default());
    gi.solve(&p).unwrap();
    (gi, p)
}

#[library_benchmark]
#[bench::n12(problem())]
#[bench::draco_eq11(draco_qp(true))]
#[bench::draco_eq14(draco_qp(false))]
fn goldfarb_idnani(p: QpProblem) -> f64 {
    let mut gi = GoldfarbIdnani::new(Default::default());
    black_box(gi.solve(&p).unwrap().objective)
}

#[library_benchmark]
#[bench::n12(warmed_solver(problem()))]
#[bench::box_n6(warmed_solver(common::seeded_box_problem(6)))]
#[bench::draco_eq14(warmed_solver(draco_qp(false)))]
fn goldfarb_idnani_same_h(input: (GoldfarbIdnani, QpProblem)) -> (GoldfarbIdnani, QpProblem) {
    let (mut gi, p) = input;
    black_box(gi.solve(&p).unwrap().objective);
    (gi, p)
}

#[library_benchmark]
#[bench::n12(problem())]
#[bench::draco_eq11(draco_qp(true))]
#[bench::draco_eq14(draco_qp(false))]
fn clarabel(p: QpProblem) -> f64 {
    let mut solver = ClarabelQp::new(Default::default());
    black_box(solver.solve(&p).unwrap().objective)
}

library_benchmark_group!(
    name = qp_solves,
    benchmarks = [goldfarb_idnani, goldfarb_idnani_same_h, clarabel]
);

main!(library_benchmark_groups = qp_solves);
