//! Instruction counts (callgrind, through gungraun) of the algorithms' hot kernels, run by the
//! regression gate `bash scripts/instruction_gate.sh` against
//! `results/baselines/instructions.json`.
//!
//! **QPs.** One QP solve: Goldfarb-Idnani (cold,
//! and reusing the factorisation of the same `H`) against Clarabel, on a seeded problem of the
//! paper's size (12 variables, 6 equalities, 20 inequalities), and on Draco's real SRS QPs: eq. 11
//! (12 variables, 24 box rows) at a drawn sample and eq. 14 (7 variables, 3 equalities, 36
//! inequalities) at a kept state, as `run_srs` builds them, and a seeded 6-variable box QP (the
//! form and size of one eq. 11 block as `run_srs` solves it, with the same `H` as the previous
//! solve).
//!
//! **The Draco SRS per sample** (Section 4.1, Fig. 4; `experiments/draco_srs.yaml`'s settings
//! with the default holdability on): `run_srs` over 2000 samples of the paper's distribution,
//! seed 7, on one thread: the projections (eqs. 9-12), the eq. 14 checks, the holdability of
//! the kept states and the statistics. Divide by 2000 for the instructions per sample.
//!
//! **One interior-point iteration** of the Draco 50-knot segment NLP (Section 7, eq. 36; the
//! fixture of `benches/trajopt.rs`): the pure-Rust solver run with `max_iterations = 1` from
//! the initial guess. That is the unit of a solve: the problem read and reformulated, the KKT
//! pattern's symbolic analysis, two evaluations of the objective, constraints, gradient,
//! Jacobian and Hessian (at the start and at the accepted point), one numeric `LDL^T`
//! factorisation (with its inertia check) and solve, and the filter line search. The guess and
//! the transcription are built outside the measured call. Of its 182 million instructions, the
//! two Hessian evaluations take 50 %, the two Jacobians 15 %, the symbolic analysis (once per
//! solve) 11 % and the numeric factorisation 5 % (callgrind_annotate, this machine).
//!
//! **One reachability step** (Section 6, eqs. 30-31, Algorithm 1) of the Fig. 6 stage
//! (`experiments/draco_fig6.yaml`'s boundary mode at `dt = 0.01` from the balanced start):
//! `propagate` over one step with 2000 inputs (the figure uses 1e5; fewer keep the gate fast):
//! the input moments, the state's affine map, the propagations and the concave-hull boundary.
//! With the Gaussian sampler it was recorded with (`draco_fig6`), and with the feasible
//! sampler (`draco_fig6_feasible`; `draco_fig6_feasible_two_steps` adds a second step capped at
//! 2000 propagations, where the per-state QPs of ~50 boundary states weigh as in the main job).
//!
//! **The waypoint reach test** (eq. 23, `algorithms::waypoints::reach`; the pomdp stage of
//! `experiments/valkyrie.yaml`): the short-horizon test (0.05 s) of 40 seeded states around
//! Valkyrie's `q_init` (the reduced 23-DoF model, both soles in contact, the left palm's
//! position) along all 26 action directions, through one tester as the waypoint model runs a
//! cell: per state the maps (`M`, its factor, the contact terms, `J_y`) and the few QPs that
//! no earlier witness spares. Divide by 40 for the instructions per tested sample.
//!
//! Every setup first makes the main thread the only worker of rayon's global pool
//! ([`common::single_thread`]): the parallel loops of the trajectory and reachability code then
//! run inline on the main thread, so that callgrind counts all of their work, in one order; and
//! no other thread allocates during the setup (the SRS that draws Draco's QPs is parallel), so
//! the allocator's state at the measured call, and with it the cost of each `malloc`, is the
//! same in every run. And the bench runs on a bump allocator ([`common::bump`]): glibc's
//! `malloc` costs what its free lists make it, and their state differs between processes.

use std::hint::black_box;

use algorithms::nlp::{InteriorPoint, NlpSettings, NlpSolution, NlpSolver, NlpStatus};
use algorithms::qp::{ClarabelQp, GoldfarbIdnani, QpProblem, QpSolver};
use algorithms::reachability::{propagate, InputSampler, ReachResult, ReachabilitySettings};
use algorithms::srs::{run_srs, SrsCounts, SrsSettings};
use algorithms::trajopt::SegmentProblem;
use algorithms::waypoints::{ReachOracle, ShortHorizonOracle};
use gungraun::{
    library_benchmark, library_benchmark_group, main, Callgrind, LibraryBenchmarkConfig,
};

mod common;

#[global_allocator]
static ALLOCATOR: common::bump::Bump = common::bump::Bump;

fn problem() -> QpProblem {
    common::single_thread();
    fixtures::qp::seeded_problem(12, 6, 20)
}

/// Draco's first eq. 11 QP (`eq11 = true`) or eq. 14 QP.
fn draco_qp(eq11: bool) -> QpProblem {
    common::single_thread();
    let (mut a, mut b) = fixtures::draco::srs_qps(1);
    if eq11 {
        a.remove(0)
    } else {
        b.remove(0)
    }
}

fn box_problem() -> QpProblem {
    common::single_thread();
    fixtures::qp::seeded_box_problem(6)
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
#[bench::box_n6(warmed_solver(box_problem()))]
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

/// The Draco 50-knot segment (leaked: the problem borrows it for the process's life) and the
/// solver limited to one iteration.
fn segment_one_iteration() -> (SegmentProblem<'static>, InteriorPoint) {
    common::single_thread();
    let seg: &'static fixtures::draco::Segment = Box::leak(Box::new(fixtures::draco::segment(50)));
    let settings = NlpSettings {
        max_iterations: 1,
        ..seg.settings.nlp.clone()
    };
    (seg.problem(), InteriorPoint::new(settings).unwrap())
}

#[library_benchmark]
#[bench::draco_segment_n50(segment_one_iteration())]
fn interior_point_iteration(
    input: (SegmentProblem<'static>, InteriorPoint),
) -> (SegmentProblem<'static>, InteriorPoint, NlpSolution) {
    let (mut problem, mut solver) = input;
    let sol = solver.solve(&mut problem).unwrap();
    assert_eq!(sol.status, NlpStatus::IterationLimit, "{}", sol.message);
    black_box(sol.objective);
    (problem, solver, sol)
}

/// The Fig. 6 reachability problem (leaked, as above) and one step's settings.
fn fig6_one_step() -> (&'static fixtures::draco::Reach, ReachabilitySettings) {
    common::single_thread();
    let reach: &'static fixtures::draco::Reach = Box::leak(Box::new(fixtures::draco::reach()));
    (reach, fixtures::draco::fig6_settings(2000, 1))
}

/// The same step with the feasible sampler (issue 27, the default), and two steps of it
/// capped at 2000 propagations each: the second propagates ~50 boundary states with ~40 inputs
/// each, so each state's centre and 16 extremes (its small QPs) weigh as in the main job.
fn fig6_feasible(steps: usize) -> (&'static fixtures::draco::Reach, ReachabilitySettings) {
    let (reach, s) = fig6_one_step();
    let s = ReachabilitySettings {
        steps,
        input_sampler: InputSampler::Feasible,
        max_propagations_per_step: 2000,
        ..s
    };
    (reach, s)
}

#[library_benchmark]
#[bench::draco_fig6(fig6_one_step())]
#[bench::draco_fig6_feasible(fig6_feasible(1))]
#[bench::draco_fig6_feasible_two_steps(fig6_feasible(2))]
fn reachability_step(
    input: (&'static fixtures::draco::Reach, ReachabilitySettings),
) -> ReachResult {
    let (reach, s) = input;
    let r = propagate(
        &reach.problem(),
        std::slice::from_ref(&reach.x0),
        &s,
        0,
        None,
    )
    .unwrap();
    black_box(r.stats.len());
    r
}

/// Draco's SRS problem (leaked, as above) and the settings of 2000 samples.
fn draco_srs_2000() -> (&'static fixtures::draco::Srs, SrsSettings) {
    common::single_thread();
    let srs: &'static fixtures::draco::Srs = Box::leak(Box::new(fixtures::draco::Srs::new()));
    let settings = SrsSettings {
        samples: 2000,
        ..Default::default()
    };
    (srs, settings)
}

#[library_benchmark]
#[bench::draco_2000(draco_srs_2000())]
fn srs_samples(input: (&'static fixtures::draco::Srs, SrsSettings)) -> SrsCounts {
    let (srs, settings) = input;
    let counts = run_srs(&srs.problem(), &settings, 7).unwrap().counts;
    assert_eq!(counts.samples, 2000);
    black_box(counts)
}

library_benchmark_group!(name = srs, benchmarks = [srs_samples]);

/// Valkyrie's reduced model, its soles, the palm output and the states of the reach kernel.
struct ValkyrieReach {
    model: robots::Model,
    contacts: Vec<robots::Contact>,
    output: algorithms::srs::OutputMap,
    states: Vec<nalgebra::DVector<f64>>,
    directions: Vec<Vec<f64>>,
}

/// The reach kernel's scene (leaked, as above): 40 states and the 26 unit action vectors.
fn valkyrie_reach_40() -> &'static ValkyrieReach {
    common::single_thread();
    let model = fixtures::valkyrie::reduced_model();
    let q0 = fixtures::valkyrie::reduced_q_init();
    let contacts = fixtures::valkyrie::soles_at(&model, &q0);
    let palm = fixtures::valkyrie::palm_output(&model);
    let mut directions = Vec::new();
    for o in 0..27 {
        let offset = [o / 9, o / 3 % 3, o % 3].map(|k| k as f64 - 1.0);
        let norm = offset.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 {
            directions.push(offset.iter().map(|v| v / norm).collect());
        }
    }
    Box::leak(Box::new(ValkyrieReach {
        output: algorithms::srs::OutputMap::FramePosition {
            frame: palm.frame,
            axes: palm.axes,
        },
        states: fixtures::valkyrie::reduced_states(40, 3),
        model,
        contacts,
        directions,
    }))
}

#[library_benchmark]
#[bench::valkyrie_40(valkyrie_reach_40())]
fn waypoint_reach(input: &'static ValkyrieReach) -> usize {
    let r = input;
    let oracle = ShortHorizonOracle::new(&r.model, &r.contacts, &r.output, &r.states, 0.05);
    let directions: Vec<&[f64]> = r.directions.iter().map(|d| d.as_slice()).collect();
    let mut tester = oracle.tester();
    let (mut out, mut reached) = (Vec::new(), 0);
    for i in 0..r.states.len() {
        tester.can_reach_each(i, &directions, &mut out);
        reached += out.iter().filter(|&&ok| ok).count();
    }
    black_box(reached)
}

library_benchmark_group!(name = waypoints, benchmarks = [waypoint_reach]);

library_benchmark_group!(name = nlp, benchmarks = [interior_point_iteration]);

library_benchmark_group!(name = reachability, benchmarks = [reachability_step]);

main!(
    // Only instructions are compared; the cache simulation would double the run time.
    config = LibraryBenchmarkConfig::default().tool(Callgrind::with_args(["--cache-sim=no"]));
    library_benchmark_groups = qp_solves, srs, nlp, reachability, waypoints
);
