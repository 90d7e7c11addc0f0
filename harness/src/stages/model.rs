//! The `model` stage: load the robot (URDF -> model) and set up its contacts.

use anyhow::{Context, Result};
use nalgebra::DVector;
use robots::{load_robot, BaseKind, Contact, RobotRequest, WrenchCone};

use super::products::{Product, ProductId};
use super::{RunContext, Stage, StageKind, StageReport, StagesConfig};
use crate::config::{ConeKind, Experiment, OutputKind};
use algorithms::srs::OutputMap;

pub struct ModelStage;

/// The robot as the model stage loads it: its model, its contacts (posed at `q_init`) and its
/// nominal configuration `q_init`.
pub struct Robot {
    pub model: robots::Model,
    pub contacts: Vec<Contact>,
    pub q_init: DVector<f64>,
}

impl Product for Robot {
    const MADE_BY: &'static str = "the model stage";
}

/// The output map `f_y` of the experiment's `output:` section, on the loaded model.
#[derive(Clone)]
pub struct Output(pub OutputMap);

impl Product for Output {
    const MADE_BY: &'static str = "an `output:` section";
}

impl StageKind for ModelStage {
    const NAME: &'static str = "model";
    type Settings = ();

    fn settings(_stages: &StagesConfig) -> Option<&()> {
        None
    }

    fn enabled(_experiment: &Experiment) -> bool {
        true
    }

    fn produces(experiment: &Experiment) -> Vec<ProductId> {
        let mut made = vec![ProductId::of::<Robot>()];
        if experiment.output.is_some() {
            made.push(ProductId::of::<Output>());
        }
        made
    }

    fn build(_experiment: &Experiment) -> Self {
        ModelStage
    }
}

impl Stage for ModelStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let robot = &ctx.experiment.robot;
        let request = RobotRequest {
            name_or_path: robot.name.clone(),
            base: robot.base.as_deref().and_then(BaseKind::parse),
            locked: robot.locked.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        };
        let model = load_robot(&request).context("robot")?;
        let q_init = match &robot.q_init {
            Some(q) => {
                model.check_len("robot.q_init", q.len())?;
                DVector::from_column_slice(q)
            }
            None => DVector::zeros(model.nq()),
        };
        let mut contacts = Vec::new();
        for (i, c) in ctx.experiment.contacts.iter().enumerate() {
            let cone = match c.cone {
                ConeKind::Planar => WrenchCone::Planar {
                    friction: c.friction,
                    half_length: c.half_length,
                },
                ConeKind::Rectangle => WrenchCone::Rectangle {
                    friction: c.friction,
                    half_length: c.half_length,
                    half_width: c.half_width.unwrap_or_default(),
                },
            };
            contacts.push(
                Contact::at_configuration(&model, &c.frame, cone, &q_init)
                    .with_context(|| format!("contacts[{i}]"))?,
            );
        }
        let report = StageReport::ok()
            .counter("nv", model.nv() as f64)
            .counter("nu", model.nu() as f64)
            .counter(
                "contact_dim",
                robots::contact::contact_dim(&contacts) as f64,
            )
            .counter("mass_kg", model.total_mass());
        if let Some(out) = &ctx.experiment.output {
            let axes = out.axes.iter().map(|a| *a as usize).collect();
            ctx.products.put(Output(match out.kind {
                OutputKind::Com => OutputMap::Com { axes },
                OutputKind::FramePosition => {
                    let frame = out.frame.as_deref().unwrap_or_default();
                    OutputMap::FramePosition {
                        frame: model.frame_id(frame).context("output.frame")?,
                        axes,
                    }
                }
            }));
        }
        ctx.products.put(Robot {
            model,
            contacts,
            q_init,
        });
        Ok(report)
    }
}
