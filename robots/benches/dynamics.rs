//! Dynamics kernels on draco_one_leg and valkyrie: RNEA, CRBA, a frame Jacobian, the RNEA
//! derivatives (analytic, and by autodiff for the ratio), and the exact (autodiff) Jacobian of
//! one step of `f_D`. `scripts/bench_vs_pinocchio.py` runs these beside
//! Pinocchio's C++ kernels on the same robots and reports the time ratios.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::DVector;
use num_dual::Dual64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::analytic::{self, DerivativeData};
use robots::discrete::{step, Baumgarte};
use robots::dynamics::{self, Data};
use robots::{load_robot, Contact, Model, RobotRequest};
use std::hint::black_box;

/// (robot, frame for the Jacobian: the same frames as scripts/pinocchio_bench).
const ROBOTS: [(&str, &str); 2] = [("draco_one_leg", "foot_sole"), ("valkyrie", "leftFoot")];

fn random_state(model: &Model, rng: &mut ChaCha8Rng) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    let q = model.random_configuration(|lo, hi| rng.random_range(lo..hi));
    let mut v = || {
        DVector::from_iterator(
            model.nv(),
            (0..model.nv()).map(|_| rng.random_range(-2.0..2.0)),
        )
    };
    (q, v(), v())
}

fn contacts(model: &Model, q: &DVector<f64>) -> Vec<Contact> {
    if model.name == fixtures::draco::NAME {
        fixtures::draco::sole_at(model, q)
    } else {
        fixtures::valkyrie::soles_at(model, q)
    }
}

fn kernels(c: &mut Criterion) {
    for (name, frame) in ROBOTS {
        let model = load_robot(&RobotRequest::named(name)).unwrap();
        let frame = model.frame_id(frame).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let states: Vec<_> = (0..64).map(|_| random_state(&model, &mut rng)).collect();
        let mut data = Data::new(&model);
        let mut group = c.benchmark_group(name);
        let mut k = 0;
        group.bench_function("rnea", |b| {
            b.iter(|| {
                let (q, v, a) = &states[k % states.len()];
                k += 1;
                black_box(dynamics::rnea(&model, &mut data, q, v, a)[0])
            })
        });
        let mut derivatives = DerivativeData::new(&model);
        group.bench_function("rnea_derivatives", |b| {
            b.iter(|| {
                let (q, v, a) = &states[k % states.len()];
                k += 1;
                analytic::rnea_derivatives(&model, &mut derivatives, q, v, a);
                black_box(derivatives.dtau_dq[(0, 0)])
            })
        });
        group.bench_function("rnea_derivatives_autodiff", |b| {
            b.iter(|| {
                let (q, v, a) = &states[k % states.len()];
                k += 1;
                black_box(robots::derivatives::rnea_derivatives(&model, q, v, a).0[(0, 0)])
            })
        });
        group.bench_function("crba", |b| {
            b.iter(|| {
                let (q, _, _) = &states[k % states.len()];
                k += 1;
                black_box(dynamics::crba(&model, &mut data, q)[(0, 0)])
            })
        });
        let mut jacobian = nalgebra::DMatrix::zeros(6, model.nv());
        // The frame Jacobian after the whole tree's kinematics (what the kernel did before
        // issue 12), beside the chain-only one that Pinocchio's computeFrameJacobian matches.
        group.bench_function("frame_jacobian_full_kinematics", |b| {
            b.iter(|| {
                let (q, _, _) = &states[k % states.len()];
                k += 1;
                dynamics::forward_kinematics(&model, &mut data, q);
                dynamics::frame_jacobian(&model, &data, frame, &mut jacobian);
                black_box(jacobian[(0, 0)])
            })
        });
        group.bench_function("frame_jacobian", |b| {
            b.iter(|| {
                let (q, _, _) = &states[k % states.len()];
                k += 1;
                dynamics::frame_jacobian_from_q(&model, &mut data, q, frame, &mut jacobian);
                black_box(jacobian[(0, 0)])
            })
        });
        let (q0, _, _) = &states[0];
        let contact_set = contacts(&model, q0);
        let mut dual = Data::<Dual64>::new(&model);
        let (nv, nu) = (model.nv(), model.nu());
        let stab = Baumgarte {
            omega: 50.0,
            zeta: 1.0,
        };
        group.bench_function("f_d_jacobian_autodiff", |b| {
            b.iter_batched(
                || {
                    let mut x = DVector::zeros(2 * nv + nu);
                    x.rows_mut(0, nv).copy_from(q0);
                    x
                },
                |x| {
                    robots::derivatives::jacobian(&x, |x| {
                        let (q, qd, u) = (
                            x.rows(0, nv).into_owned(),
                            x.rows(nv, nv).into_owned(),
                            x.rows(2 * nv, nu).into_owned(),
                        );
                        let next =
                            step(&model, &mut dual, &contact_set, &q, &qd, &u, 1e-3, stab).unwrap();
                        DVector::from_iterator(2 * nv, next.q.iter().chain(next.qd.iter()).copied())
                    })
                },
                BatchSize::SmallInput,
            )
        });
        group.finish();
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
