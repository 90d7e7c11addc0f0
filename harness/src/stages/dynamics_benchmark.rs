//! The `dynamics_benchmark` stage: RNEA, CRBA, frame Jacobians and the COM Jacobian over `N`
//! seeded random states. It exercises the whole harness path until the pipeline stages exist,
//! and tracks the kernels' speed for regressions.
//!
//! Counters (deterministic): `states`, and per kernel a checksum (the sum of every output
//! entry), which catches a change of results. Metrics: per kernel, CPU nanoseconds per call
//! (CPU rather than wall time, so that a busy machine does not inflate them).
//!
//! The environment variable `CTBENCH_INJECT_SLOWDOWN=K` (an integer) repeats every kernel call
//! `K` times without changing any result: a deliberate slowdown to check that `ctbench bench`
//! flags regressions. It is off unless set.

use anyhow::{Context, Result};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::dynamics::{self, Data};
use robots::Model;

use super::model::Robot;
use super::{
    progress_bar, Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig,
};
use crate::config::{DynamicsBenchmarkConfig, Experiment, Kernel};
use crate::measure::process_cpu_seconds;

pub struct DynamicsBenchmark {
    settings: DynamicsBenchmarkConfig,
}

impl StageKind for DynamicsBenchmark {
    const NAME: &'static str = "dynamics_benchmark";
    type Settings = DynamicsBenchmarkConfig;

    fn settings(stages: &StagesConfig) -> Option<&DynamicsBenchmarkConfig> {
        stages.dynamics_benchmark.as_ref()
    }

    fn requires(_experiment: &Experiment) -> Vec<Need> {
        vec![Need::product::<Robot>()]
    }

    fn validate(
        settings: &DynamicsBenchmarkConfig,
        _experiment: &Experiment,
    ) -> Vec<SettingsError> {
        let mut problems = Vec::new();
        if settings.kernels.is_empty() {
            problems.push(SettingsError::new(
                "kernels",
                "expected at least one kernel",
            ));
        }
        problems
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment
                .stages
                .dynamics_benchmark
                .clone()
                .unwrap_or_default(),
        }
    }
}

/// A random state: positions by `Model::random_configuration`, velocities and accelerations
/// in [-2, 2].
fn random_state(model: &Model, rng: &mut ChaCha8Rng) -> [DVector<f64>; 3] {
    let q = model.random_configuration(|lo, hi| rng.random_range(lo..hi));
    let mut v = || {
        DVector::from_iterator(
            model.nv(),
            (0..model.nv()).map(|_| rng.random_range(-2.0..2.0)),
        )
    };
    [q, v(), v()]
}

fn slowdown() -> Result<usize> {
    match std::env::var("CTBENCH_INJECT_SLOWDOWN") {
        Ok(v) => v
            .parse::<usize>()
            .ok()
            .filter(|k| *k >= 1)
            .context("CTBENCH_INJECT_SLOWDOWN: expected a positive integer"),
        Err(_) => Ok(1),
    }
}

impl Stage for DynamicsBenchmark {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let Robot {
            model, contacts, ..
        } = ctx.products.get::<Robot>()?;
        let repeat = slowdown()?;
        let frames: Vec<usize> = if self.settings.frames.is_empty() {
            contacts.iter().map(|c| c.frame).collect()
        } else {
            self.settings
                .frames
                .iter()
                .map(|f| model.frame_id(f))
                .collect::<Result<_, _>>()
                .context("stages.dynamics_benchmark.frames")?
        };
        let n = self.settings.states.0;
        let mut rng = ChaCha8Rng::seed_from_u64(ctx.seed);
        let states: Vec<[DVector<f64>; 3]> =
            (0..n).map(|_| random_state(model, &mut rng)).collect();
        let mut data = Data::new(model);
        let mut jacobian = DMatrix::zeros(6, model.nv());
        let mut report = StageReport::ok().counter("states", n as f64);
        let bar = progress_bar(
            ctx.progress,
            self.settings.kernels.len() as u64,
            "dynamics kernels",
        );
        for kernel in &self.settings.kernels {
            let mut checksum = 0.0;
            let mut calls = 0usize;
            let start = process_cpu_seconds();
            for [q, qd, qdd] in &states {
                for r in 0..repeat {
                    let sum = match kernel {
                        Kernel::Rnea => dynamics::rnea(model, &mut data, q, qd, qdd).sum(),
                        Kernel::Crba => dynamics::crba(model, &mut data, q).sum(),
                        Kernel::FrameJacobian => {
                            dynamics::forward_kinematics(model, &mut data, q);
                            let mut s = 0.0;
                            for &f in &frames {
                                dynamics::frame_jacobian(model, &data, f, &mut jacobian);
                                s += jacobian.sum();
                            }
                            s
                        }
                        Kernel::ComJacobian => {
                            let (com, jcom) = dynamics::com_jacobian(model, &mut data, q);
                            com.sum() + jcom.sum()
                        }
                    };
                    if r == 0 {
                        checksum += sum;
                        calls += 1;
                    }
                }
            }
            let elapsed = process_cpu_seconds() - start;
            let name = serde_json::to_value(kernel)?
                .as_str()
                .unwrap_or("kernel")
                .to_string();
            report = report.counter(&format!("{name}_checksum"), checksum);
            report.metrics.insert(
                format!("{name}_ns_per_call"),
                elapsed * 1e9 / calls.max(1) as f64,
            );
            bar.inc(1);
        }
        bar.finish_and_clear();
        // The recording: the sampled states (first 100) and the frame positions they reach.
        let names: Vec<String> = model.joints.iter().map(|j| j.name.clone()).collect();
        let mut points = Vec::new();
        for (k, [q, qd, _]) in states.iter().enumerate().take(100) {
            let tau = dynamics::gravity(model, &mut data, q).clone();
            ctx.recorder.joint_state(
                "/dynamics_benchmark/states",
                k as f64,
                &names,
                q.as_slice(),
                qd.as_slice(),
                tau.as_slice(),
            )?;
            dynamics::forward_kinematics(model, &mut data, q);
            for &f in &frames {
                let p = dynamics::frame_placement(model, &data, f).translation;
                points.push([p.x, p.y, p.z]);
            }
        }
        ctx.recorder
            .point_cloud("/dynamics_benchmark/frame_positions", 0.0, &points)?;
        Ok(report)
    }
}
