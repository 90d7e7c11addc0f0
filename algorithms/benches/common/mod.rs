//! The fixtures shared by the benchmarks (and `examples/segment_profile.rs`): seeded random
//! QPs, Draco's real SRS QPs (eqs. 11 and 14), the Draco 50-knot segment NLP (Section 7) and
//! the Draco reachability problem of Fig. 6 (Section 6).
// Each benchmark uses only some of these.
#![allow(dead_code)]

pub mod bump;

use std::f64::consts::PI;

use algorithms::qp::QpProblem;
use algorithms::reachability::{InputSampler, ReachProblem, ReachabilitySettings};
use algorithms::srs::{feasibility_qp, projection_qp, run_srs, OutputMap, SrsProblem, SrsSettings};
use algorithms::trajopt::{
    balanced_start, initial_guess, BalanceSettings, SegmentProblem, TrajoptSettings,
};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use robots::{load_robot, Contact, Model, RobotRequest, WrenchCone};

/// Makes the calling thread the only worker of rayon's global pool (`use_current_thread`), so
/// that parallel loops run inline on it (the instruction benches: see `instructions.rs`).
pub fn single_thread() {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build_global()
        .unwrap();
}

pub fn gaussian(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.sample::<f64, _>(StandardNormal))
}

pub fn random_h(rng: &mut ChaCha8Rng, n: usize) -> DMatrix<f64> {
    let b = gaussian(rng, n, n) / (n as f64).sqrt();
    b.transpose() * b + DMatrix::identity(n, n) * 0.1
}

/// Feasible at a random `x0` (a quarter of the inequalities tight there), with the unconstrained
/// minimum away from it so that several rows are active.
pub fn random_problem(
    rng: &mut ChaCha8Rng,
    h: &DMatrix<f64>,
    m_eq: usize,
    m_in: usize,
) -> QpProblem {
    let n = h.nrows();
    let x0 = gaussian(rng, n, 1).column(0).into_owned();
    let target = &x0 + gaussian(rng, n, 1).column(0) * 1.5;
    let f = -(h * target);
    let a_eq = gaussian(rng, m_eq, n);
    let b_eq = &a_eq * &x0;
    let a_in = gaussian(rng, m_in, n);
    let slack = DVector::from_fn(m_in, |_, _| {
        if rng.random::<f64>() < 0.25 {
            0.0
        } else {
            rng.random_range(0.01..2.0)
        }
    });
    let b_in = &a_in * &x0 + slack;
    QpProblem::new(h.clone(), f, a_eq, b_eq, a_in, b_in).unwrap()
}

/// A seeded box-constrained QP `-1 <= x <= 1` (`A_in = [I; -I]`) of `n` variables, the form of
/// one block of the SRS eq. 11 QP; its unconstrained minimum violates some bounds.
pub fn seeded_box_problem(n: usize) -> QpProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(0xb0c5 + n as u64);
    let h = random_h(&mut rng, n);
    let f = gaussian(&mut rng, n, 1).column(0).into_owned() * 2.0;
    let mut a_in = DMatrix::zeros(2 * n, n);
    for j in 0..n {
        a_in[(j, j)] = 1.0;
        a_in[(n + j, j)] = -1.0;
    }
    let b_in = DVector::from_element(2 * n, 1.0);
    QpProblem::new(h, f, DMatrix::zeros(0, n), DVector::zeros(0), a_in, b_in).unwrap()
}

/// One problem of `n` variables, `m_eq` equalities and `m_in` inequalities, from a fixed seed.
pub fn seeded_problem(n: usize, m_eq: usize, m_in: usize) -> QpProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(0x1c0u64 + n as u64);
    let h = random_h(&mut rng, n);
    random_problem(&mut rng, &h, m_eq, m_in)
}

pub const DRACO_Q_INIT: [f64; 6] = [0.352, 0.348, 0.0, -0.95, 2.2, -1.25];

/// Draco with its sole contact planned at `q_init`.
pub fn draco() -> (Model, Vec<Contact>) {
    let model = load_robot(&RobotRequest::named("draco_one_leg")).unwrap();
    let q0 = DVector::from_row_slice(&DRACO_Q_INIT);
    let cone = WrenchCone::Planar {
        friction: 0.4,
        half_length: 0.1,
    };
    let contact = Contact::at_configuration(&model, "foot_sole", cone, &q0).unwrap();
    (model, vec![contact])
}

/// The Draco SRS problem of the paper's Section 4.1 (the harness's and tests' setting).
pub fn draco_problem<'a>(model: &'a Model, contacts: &'a [Contact]) -> SrsProblem<'a> {
    let mut mean = DVector::zeros(12);
    mean.rows_mut(0, 6).copy_from_slice(&DRACO_Q_INIT);
    SrsProblem {
        model,
        contacts,
        mean,
        variance: DVector::from_fn(12, |i, _| if i < 6 { PI } else { 2.0 * PI }),
        output: OutputMap::FramePosition {
            frame: model.frame_id("body").unwrap(),
            axes: vec![0, 2],
        },
    }
}

/// Draco and its contact, owned, for the SRS problem of [`draco_problem`].
pub struct DracoSrs {
    pub model: Model,
    pub contacts: Vec<Contact>,
}

impl DracoSrs {
    pub fn new() -> Self {
        let (model, contacts) = draco();
        Self { model, contacts }
    }

    pub fn problem(&self) -> SrsProblem<'_> {
        draco_problem(&self.model, &self.contacts)
    }
}

/// `count` real Draco QPs of each kind: eq. 11 at drawn samples clamped into the limits, eq. 14
/// at kept SRS states (as `run_srs` builds them).
pub fn draco_srs_qps(count: usize) -> (Vec<QpProblem>, Vec<QpProblem>) {
    let (model, contacts) = draco();
    let p = draco_problem(&model, &contacts);
    let s = SrsSettings {
        samples: 8 * count,
        ..Default::default()
    };
    let r = run_srs(&p, &s, 1).unwrap();
    let eq14: Vec<QpProblem> = r
        .states
        .iter()
        .take(count)
        .map(|x| feasibility_qp(&model, &contacts, x, &s).unwrap().unwrap())
        .collect();
    assert_eq!(eq14.len(), count, "too few kept states");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let eq11: Vec<QpProblem> = (0..count)
        .map(|_| {
            let z = DVector::from_fn(12, |j, _| {
                let n: f64 = rng.sample(StandardNormal);
                let v = p.mean[j] + p.variance[j].sqrt() * n;
                let joint = &model.joints[j % 6];
                let (lo, hi) = if j < 6 {
                    (joint.lower, joint.upper)
                } else {
                    (-joint.velocity_limit, joint.velocity_limit)
                };
                v.clamp(lo + 1e-3, hi - 1e-3)
            });
            projection_qp(&p, &s, &z).unwrap()
        })
        .collect();
    (eq11, eq14)
}

/// The Draco segment NLP (Section 7, eq. 36): from the balanced start nearest to `q_init`
/// ([`balanced_start`]), the body origin 2 cm forward, a terminal output box of 1 mm, rest at
/// the end, `knots` intervals of the default `dt` (issue 6's benchmark at 50 knots).
pub struct DracoSegment {
    pub model: Model,
    pub contacts: Vec<Contact>,
    pub output: algorithms::trajopt::OutputMap,
    pub x0: DVector<f64>,
    pub target: DVector<f64>,
    pub settings: TrajoptSettings,
}

pub fn draco_segment(knots: usize) -> DracoSegment {
    let (model, contacts) = draco();
    let q_init = DVector::from_row_slice(&DRACO_Q_INIT);
    let output = algorithms::trajopt::OutputMap {
        frame: model.frame_id("body").unwrap(),
        axes: vec![0, 2],
    };
    let q = balanced_start(&model, &contacts, &q_init, &BalanceSettings::default())
        .unwrap()
        .q;
    let mut x0 = DVector::zeros(12);
    x0.rows_mut(0, 6).copy_from(&q);
    let target = output.value(&model, &q) + DVector::from_vec(vec![0.02, 0.0]);
    let settings = TrajoptSettings {
        knots,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    DracoSegment {
        model,
        contacts,
        output,
        x0,
        target,
        settings,
    }
}

impl DracoSegment {
    /// The transcription with its initial guess ([`initial_guess`]), as `solve_segment` builds
    /// it (no obstacles).
    pub fn problem(&self) -> SegmentProblem<'_> {
        let guess = initial_guess(
            &self.model,
            &self.contacts,
            &self.output,
            &self.x0,
            &self.target,
            &self.settings,
        );
        SegmentProblem::with_obstacles(
            &self.model,
            &self.contacts,
            &self.output,
            &[],
            &self.x0,
            &self.target,
            &self.settings,
            guess,
        )
        .unwrap()
    }
}

/// The statically balanced configuration of experiments/draco_table1.yaml and draco_fig6.yaml.
pub const DRACO_Q_BALANCED: [f64; 6] =
    [0.282198, 0.343114, -0.087599, -1.007134, 2.22004, -1.125306];

/// Draco's reachability problem of Fig. 6: the sole contact planted at the balanced
/// configuration, the body origin's `(x, z)` as the output, the start `[q_balanced; 0]`.
pub struct DracoReach {
    pub model: Model,
    pub contacts: Vec<Contact>,
    pub x0: DVector<f64>,
}

pub fn draco_reach() -> DracoReach {
    let model = load_robot(&RobotRequest::named("draco_one_leg")).unwrap();
    let q = DVector::from_row_slice(&DRACO_Q_BALANCED);
    let cone = WrenchCone::Planar {
        friction: 0.4,
        half_length: 0.1,
    };
    let contacts = vec![Contact::at_configuration(&model, "foot_sole", cone, &q).unwrap()];
    let mut x0 = DVector::zeros(12);
    x0.rows_mut(0, 6).copy_from(&q);
    DracoReach {
        model,
        contacts,
        x0,
    }
}

impl DracoReach {
    pub fn problem(&self) -> ReachProblem<'_> {
        ReachProblem {
            model: &self.model,
            contacts: &self.contacts,
            output: OutputMap::FramePosition {
                frame: self.model.frame_id("body").unwrap(),
                axes: vec![0, 2],
            },
        }
    }
}

/// The reachability settings of experiments/draco_fig6.yaml (boundary mode), with
/// `inputs_per_state` and `steps` given here.
pub fn fig6_settings(inputs_per_state: usize, steps: usize) -> ReachabilitySettings {
    ReachabilitySettings {
        steps,
        dt: 0.01,
        inputs_per_state,
        max_propagations_per_step: 100_000,
        // The instruction gate's kernel: the Gaussian sampler it was recorded with (issue 27
        // made the feasible sampler the default; its kernel would be a new one).
        input_sampler: InputSampler::Gaussian,
        input_std_fraction: 0.1,
        memory_budget_mib: 2048.0,
        keep_outputs_per_step: 5000,
        ..ReachabilitySettings::default()
    }
}
