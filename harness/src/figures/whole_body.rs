//! Figs. 7-9 of the paper's Section 8.2 (whole-body reaching), drawn for a run that planned a
//! trajectory (`nlp` stage) of a 3-D output (a hand position):
//!
//! - `fig7.png` (Fig. 7): the robot as a stick figure of its links (parent link origin to child
//!   link origin, `crate::robot_view`) at the start and at the end of every segment of the
//!   plan, in a side (x-z) and a front (y-z) view at equal scale, coloured from blue (start) to
//!   red (goal), with the hand path.
//! - `fig8.png` (Fig. 8): (a) the 3-D output path of each plan with the segment targets (the
//!   POMDP waypoints), the waypoint cells, the start, the goal and the obstacles; (b) the output
//!   in time; (c) the joint trajectories of the plan. Both as displacements from the start
//!   (`f_y(q_k) - f_y(q_0)`, `q_k - q_0`: the absolute values differ by metres or radians and
//!   would flatten the motion); (c) shows the joints that move by more than 1 mrad.
//! - `fig9.png` (Fig. 9): (a) the ground projection of the centre of mass at every knot of each
//!   plan inside the soles and their convex hull, the support polygon that
//!   `algorithms::trajopt::verify` measures the COM margin against (the margin is in the
//!   caption); (b) the COM in time (displacement from the start); (c) the performance index, the
//!   cost (eq. 34), of each segment of the plan, beside the plan's total and the single NLP's
//!   cost when the `compare` plan ran it.
//!
//! In every time panel the segments of a plan are laid end to end; the plan of the stage is
//! drawn bold, the other plan (the single NLP) faint.

use std::path::Path;

use anyhow::Result;
use nalgebra::DVector;
use plotters::prelude::*;
use robots::dynamics::{center_of_mass, Data};
use robots::Model;

use super::{
    axes, err, labelled_path, legend, output_label, ramp, range, ELLIPSE, FONT, OBSTACLE, PATH,
};
use super::{cell_half_size, waypoints};
use crate::config::Obstacle;
use crate::robot_view::RobotView;
use crate::stages::model::Robot;
use crate::stages::nlp::Trajectory;
use crate::stages::RunContext;
use algorithms::trajopt::{sole_corners, SegmentResult, SupportRegion};

/// The colour of the second plan (the single NLP of `compare`).
const OTHER: RGBColor = RGBColor(230, 140, 20);
/// The bars of single segments in Fig. 9(b).
const SEGMENT: RGBColor = RGBColor(120, 155, 225);
/// Joints that move less than this (rad or m) are left out of Fig. 8(b).
const MIN_DISPLACEMENT: f64 = 1e-3;

type Point3 = (f64, f64, f64);

fn point3(y: &DVector<f64>) -> Point3 {
    (y[0], y[1], y[2])
}

/// Every plan of the run: `(name, segments, colour)`, the stage's own plan first.
fn plans(traj: &Trajectory) -> Vec<Plan<'_>> {
    std::iter::once((traj.plan, traj.segments.as_slice(), ELLIPSE))
        .chain(traj.others.iter().map(|(p, s)| (*p, s.as_slice(), OTHER)))
        .collect()
}

/// plotters' 3-D axes are (x, y, z) = (output x, output z, output y): z up.
fn up(p: Point3) -> Point3 {
    (p.0, p.2, p.1)
}

/// The twelve edges of the box `[lo, hi]`.
fn box_edges(lo: Point3, hi: Point3) -> Vec<[Point3; 2]> {
    let corner = |i: usize| {
        (
            if i & 1 == 0 { lo.0 } else { hi.0 },
            if i & 2 == 0 { lo.1 } else { hi.1 },
            if i & 4 == 0 { lo.2 } else { hi.2 },
        )
    };
    let mut edges = Vec::with_capacity(12);
    for i in 0..8 {
        for bit in [1, 2, 4] {
            if i & bit == 0 {
                edges.push([corner(i), corner(i | bit)]);
            }
        }
    }
    edges
}

/// The edges of the box `[lo, hi]` as paths in plotters' axes ([`up`]).
fn box_paths(lo: Point3, hi: Point3, style: ShapeStyle) -> Vec<PathElement<Point3>> {
    box_edges(lo, hi)
        .into_iter()
        .map(|[a, b]| PathElement::new(vec![up(a), up(b)], style))
        .collect()
}

/// What Fig. 8(a) draws: every plan's output path, the segment targets, the goal and the
/// box obstacles (3-D outputs only).
struct PathScene {
    paths: Vec<Vec<Point3>>,
    targets: Vec<Point3>,
    goal: Option<Point3>,
    boxes: Vec<(Point3, Point3)>,
}

impl PathScene {
    fn of(ctx: &RunContext, traj: &Trajectory, plans: &[Plan]) -> Self {
        let paths = plans
            .iter()
            .map(|(_, segs, _)| {
                segs.iter()
                    .flat_map(|s| s.outputs.iter().map(point3))
                    .collect()
            })
            .collect();
        let corner = |v: &[f64]| (v[0], v[1], v[2]);
        let boxes = ctx
            .experiment
            .obstacles
            .iter()
            .filter_map(|o| match o {
                Obstacle::Box { min, max, .. } if min.len() == 3 => {
                    Some((corner(min), corner(max)))
                }
                _ => None,
            })
            .collect();
        Self {
            paths,
            targets: traj.targets.iter().map(point3).collect(),
            goal: ctx
                .experiment
                .goal
                .as_deref()
                .filter(|g| g.len() == 3)
                .map(corner),
            boxes,
        }
    }
}

/// Fig. 8 from the `nlp` (and `pomdp`) stages: (a) the 3-D output path of every plan, (b) the
/// output over time, (c) the plan's joints over time.
pub(super) fn fig8(ctx: &RunContext, start: &DVector<f64>, path: &Path) -> Result<()> {
    let Some(traj) = ctx.products.find::<Trajectory>() else {
        return Ok(());
    };
    let plans = plans(traj);
    let root = BitMapBackend::new(path, (1700, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(850);
    let (middle, right) = right.split_horizontally(425);
    output_path_panel(&left, ctx, traj, &plans, start)?;
    output_in_time_panel(&middle, ctx, traj, &plans)?;
    joints_in_time_panel(&right, traj)?;
    root.present().map_err(err)
}

/// Fig. 8(a): the 3-D output path of every plan, with the segment targets, the start, the
/// goal, the obstacles and the waypoint cells.
fn output_path_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    ctx: &RunContext,
    traj: &Trajectory,
    plans: &[Plan],
    start: &DVector<f64>,
) -> Result<()> {
    let PathScene {
        paths,
        targets,
        goal,
        boxes,
    } = PathScene::of(ctx, traj, plans);
    let e = cell_half_size(ctx);
    let all: Vec<Point3> = paths
        .iter()
        .flatten()
        .copied()
        .chain(targets.iter().copied())
        .chain(goal)
        .chain(boxes.iter().flat_map(|(lo, hi)| [*lo, *hi]))
        .collect();
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "(a) {} path, every plan (m; x right, y into the page, z up)",
                output_label(ctx, 0).replace(" x (m)", "")
            ),
            (FONT, 18),
        )
        .margin(10)
        .build_cartesian_3d(
            range(all.iter().map(|p| p.0)),
            range(all.iter().map(|p| p.2)),
            range(all.iter().map(|p| p.1)),
        )
        .map_err(err)?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.8;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FONT, 11))
        .light_grid_style(BLACK.mix(0.1))
        .max_light_lines(3)
        .draw()
        .map_err(err)?;
    for (lo, hi) in &boxes {
        chart
            .draw_series(box_paths(*lo, *hi, OBSTACLE.stroke_width(2)))
            .map_err(err)?;
    }
    if e > 0.0 {
        for c in waypoints(ctx) {
            let (lo, hi) = (
                (c[0] - e, c[1] - e, c[2] - e),
                (c[0] + e, c[1] + e, c[2] + e),
            );
            chart
                .draw_series(box_paths(lo, hi, PATH.mix(0.35).into()))
                .map_err(err)?;
        }
    }
    for ((plan, _, color), points) in plans.iter().zip(&paths) {
        let color = *color;
        chart
            .draw_series(std::iter::once(PathElement::new(
                points.iter().map(|&p| up(p)).collect::<Vec<_>>(),
                color.stroke_width(2),
            )))
            .map_err(err)?
            .label(format!("f_y(q_k), {plan} plan"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .draw_series(
            targets
                .iter()
                .map(|&p| Circle::new(up(p), 5, PATH.filled())),
        )
        .map_err(err)?
        .label("segment targets (waypoints)")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, PATH.filled()));
    chart
        .draw_series(std::iter::once(Cross::new(
            up(point3(start)),
            8,
            BLACK.stroke_width(3),
        )))
        .map_err(err)?
        .label("start")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(3)));
    if let Some(g) = goal {
        chart
            .draw_series(std::iter::once(Cross::new(up(g), 8, PATH.stroke_width(3))))
            .map_err(err)?
            .label("goal")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, PATH.stroke_width(3)));
    }
    if !boxes.is_empty() {
        chart
            .draw_series(std::iter::empty::<PathElement<Point3>>())
            .map_err(err)?
            .label("obstacles")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], OBSTACLE.stroke_width(2)));
    }
    legend(&mut chart)?;
    Ok(())
}

/// Fig. 8(b): the output over time, as displacements from the start, every plan.
fn output_in_time_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    ctx: &RunContext,
    traj: &Trajectory,
    plans: &[Plan],
) -> Result<()> {
    let axis_colors = [
        RGBColor(210, 50, 50),
        RGBColor(30, 150, 60),
        RGBColor(40, 80, 210),
    ];
    let mut lines = Vec::new();
    for (i, (plan, segs, _)) in plans.iter().enumerate() {
        let samples = over_time(segs, traj.dt, |s, k| s.outputs[k].clone());
        for (axis, color) in axis_colors.iter().enumerate() {
            let y0 = samples.first().map_or(0.0, |(_, y)| y[axis]);
            let style = if i == 0 {
                color.stroke_width(2)
            } else {
                color.mix(0.45).stroke_width(1)
            };
            let name = output_label(ctx, axis);
            lines.push(Line {
                label: format!("{}, {plan}", name.split(" (").next().unwrap_or(&name)),
                style,
                points: samples.iter().map(|(t, y)| (*t, y[axis] - y0)).collect(),
            });
        }
    }
    lines_panel(
        area,
        "(b) output in time",
        "f_y(q_k) - f_y(q_0) (m)",
        &lines,
    )?;
    Ok(())
}

/// Fig. 8(c): the plan's joint trajectories, as displacements, the joints that move.
fn joints_in_time_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    traj: &Trajectory,
) -> Result<()> {
    let samples = over_time(&traj.segments, traj.dt, |s, k| s.q[k].clone());
    let Some((_, q0)) = samples.first() else {
        return Ok(());
    };
    let lines: Vec<Line> = (0..q0.len())
        .filter(|&j| {
            samples
                .iter()
                .any(|(_, q)| (q[j] - q0[j]).abs() > MIN_DISPLACEMENT)
        })
        .enumerate()
        .map(|(i, j)| Line {
            label: traj.joint_names[j].clone(),
            style: Palette99::pick(i).stroke_width(2),
            points: samples.iter().map(|(t, q)| (*t, q[j] - q0[j])).collect(),
        })
        .collect();
    lines_panel(
        area,
        &format!("(c) joints in time, {} plan", traj.plan),
        "q_k - q_0 (rad or m)",
        &lines,
    )?;
    Ok(())
}

/// `f(segment, k)` at every knot of `segments` laid end to end, with its time.
fn over_time<T>(
    segments: &[SegmentResult],
    dt: f64,
    f: impl Fn(&SegmentResult, usize) -> T,
) -> Vec<(f64, T)> {
    let mut out = Vec::new();
    let mut t0 = 0.0;
    for seg in segments {
        out.extend((0..seg.q.len()).map(|k| (t0 + k as f64 * dt, f(seg, k))));
        t0 += seg.q.len().saturating_sub(1) as f64 * dt;
    }
    out
}

/// One labelled curve of a time panel.
struct Line {
    label: String,
    style: ShapeStyle,
    points: Vec<(f64, f64)>,
}

/// A panel of curves against time.
fn lines_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    y_desc: &str,
    lines: &[Line],
) -> Result<()> {
    let mut chart = axes(
        area,
        title,
        range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0))),
        range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.1))),
        ("t (s)", y_desc),
    )?;
    for line in lines {
        labelled_path(
            &mut chart,
            line.points.clone(),
            line.style,
            line.label.clone(),
        )?;
    }
    legend(&mut chart)
}

/// Fig. 9 from the `nlp` stage and the model's contacts.
pub(super) fn fig9(ctx: &RunContext, model: &Model, path: &Path) -> Result<()> {
    let Some(traj) = ctx.products.find::<Trajectory>() else {
        return Ok(());
    };
    let plans = plans(traj);
    let support = SupportRegion::of(&ctx.products.get::<Robot>()?.contacts);
    let soles: Vec<Vec<(f64, f64)>> = ctx
        .products
        .get::<Robot>()?
        .contacts
        .iter()
        .map(sole_corners)
        .collect();
    let data = std::cell::RefCell::new(Data::new(model));
    let com_samples: Vec<Vec<(f64, (f64, f64))>> = plans
        .iter()
        .map(|(_, segs, _)| {
            over_time(segs, traj.dt, |s, k| {
                let c = center_of_mass(model, &mut data.borrow_mut(), &s.q[k]);
                (c.x, c.y)
            })
        })
        .collect();
    let com_paths: Vec<Vec<(f64, f64)>> = com_samples
        .iter()
        .map(|p| p.iter().map(|(_, c)| *c).collect())
        .collect();
    let margins: Vec<String> = plans
        .iter()
        .zip(&com_paths)
        .map(|((plan, ..), p)| {
            let m = p
                .iter()
                .map(|&(x, y)| support.margin(x, y))
                .fold(f64::INFINITY, f64::min);
            format!("{plan} {m:.3} m")
        })
        .collect();
    let root = BitMapBackend::new(path, (2100, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((1, 3));

    // (a) The COM's ground projection in the support polygon; (b) the same, near the path.
    let everything: Vec<(f64, f64)> = soles
        .iter()
        .flatten()
        .chain(com_paths.iter().flatten())
        .copied()
        .collect();
    com_panel(
        &panels[0],
        &everything,
        &format!("(a) COM ground projection; margin {}", margins.join(", ")),
        &soles,
        &support,
        &plans,
        &com_paths,
    )?;
    let mut lines = Vec::new();
    for (i, ((plan, ..), samples)) in plans.iter().zip(&com_samples).enumerate() {
        let Some(&(_, c0)) = samples.first() else {
            continue;
        };
        for (axis, color) in [RGBColor(210, 50, 50), RGBColor(30, 150, 60)]
            .iter()
            .enumerate()
        {
            let style = if i == 0 {
                color.stroke_width(2)
            } else {
                color.mix(0.45).stroke_width(1)
            };
            let value = |c: (f64, f64)| if axis == 0 { c.0 - c0.0 } else { c.1 - c0.1 };
            lines.push(Line {
                label: format!("COM {}, {plan}", ["x", "y"][axis]),
                style,
                points: samples.iter().map(|&(t, c)| (t, value(c))).collect(),
            });
        }
    }
    lines_panel(&panels[1], "(b) COM in time", "c_k - c_0 (m)", &lines)?;
    bars_panel(&panels[2], traj, &plans)?;
    root.present().map_err(err)
}

type Plan<'a> = (&'static str, &'a [SegmentResult], RGBColor);

/// One panel of Fig. 9's COM paths over the range of `points`.
fn com_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    points: &[(f64, f64)],
    title: &str,
    soles: &[Vec<(f64, f64)>],
    support: &SupportRegion,
    plans: &[Plan],
    com_paths: &[Vec<(f64, f64)>],
) -> Result<()> {
    let mut chart = axes(
        area,
        title,
        range(points.iter().map(|p| p.0)),
        range(points.iter().map(|p| p.1)),
        ("x (m)", "y (m)"),
    )?;
    chart
        .draw_series(
            soles
                .iter()
                .filter(|s| s.len() > 2)
                .map(|s| Polygon::new(s.clone(), BLACK.mix(0.12).filled())),
        )
        .map_err(err)?
        .label("soles")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLACK.mix(0.12).filled()));
    let outline = support.outline();
    if !outline.is_empty() {
        chart
            .draw_series(std::iter::once(PathElement::new(
                outline,
                BLACK.stroke_width(2),
            )))
            .map_err(err)?
            .label("support polygon (convex hull)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    }
    for ((plan, _, color), p) in plans.iter().zip(com_paths) {
        let color = *color;
        labelled_path(
            &mut chart,
            p.clone(),
            color.stroke_width(2),
            format!("COM, {plan} plan"),
        )?;
        if let (Some(&a), Some(&b)) = (p.first(), p.last()) {
            chart
                .draw_series([Circle::new(a, 4, color.filled()), Circle::new(b, 6, color)])
                .map_err(err)?;
        }
    }
    legend(&mut chart)
}

/// Fig. 9(c): each segment's cost of the plan, the plan's total, and the other plans' totals.
fn bars_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    traj: &Trajectory,
    plans: &[Plan],
) -> Result<()> {
    let mut bars: Vec<(String, f64, RGBColor)> = traj
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| (format!("{}", i + 1), s.cost, SEGMENT))
        .collect();
    for (plan, segs, color) in plans {
        bars.push((
            format!("{plan} total"),
            segs.iter().map(|s| s.cost).sum(),
            *color,
        ));
    }
    let top = bars.iter().map(|b| b.1).fold(0.0, f64::max) * 1.15;
    let names: Vec<String> = bars.iter().map(|b| b.0.clone()).collect();
    let mut chart = ChartBuilder::on(area)
        .caption("(c) cost (eq. 34) per segment and per plan", (FONT, 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(-0.5..bars.len() as f64 - 0.5, 0.0..top.max(1e-9))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_labels(bars.len())
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_desc(format!(
            "segment of the {} plan, then each plan's total",
            traj.plan
        ))
        .y_desc("cost")
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for (i, (_, cost, color)) in bars.iter().enumerate() {
        let x = i as f64;
        chart
            .draw_series([Rectangle::new(
                [(x - 0.35, 0.0), (x + 0.35, *cost)],
                color.filled(),
            )])
            .map_err(err)?;
        chart
            .draw_series([Text::new(
                format!("{cost:.3}"),
                (x - 0.3, *cost + top * 0.02),
                (FONT, 12),
            )])
            .map_err(err)?;
    }
    Ok(())
}

/// Ranges with equal scale on both axes for an area of `pixels`, around the points.
fn equal_ranges(
    points: &[(f64, f64)],
    pixels: (u32, u32),
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (x, y) = (
        range(points.iter().map(|p| p.0)),
        range(points.iter().map(|p| p.1)),
    );
    let per_pixel = ((x.end - x.start) / pixels.0 as f64).max((y.end - y.start) / pixels.1 as f64);
    let grow = |r: std::ops::Range<f64>, n: u32| {
        let (c, h) = ((r.start + r.end) / 2.0, per_pixel * n as f64 / 2.0);
        (c - h)..(c + h)
    };
    (grow(x, pixels.0), grow(y, pixels.1))
}

/// Fig. 7 from the `nlp` stage and the robot's URDF.
pub(super) fn fig7(ctx: &RunContext, model: &Model, view: &RobotView, path: &Path) -> Result<()> {
    let Some(traj) = ctx.products.find::<Trajectory>() else {
        return Ok(());
    };
    let mut poses: Vec<&DVector<f64>> = traj
        .segments
        .iter()
        .filter_map(|s| s.q.first())
        .take(1)
        .collect();
    poses.extend(traj.segments.iter().filter_map(|s| s.q.last()));
    let mut data = Data::new(model);
    let figures: Vec<Vec<([f64; 3], [f64; 3])>> = poses
        .iter()
        .map(|q| view.sticks(model, &mut data, q))
        .collect();
    let hand: Vec<[f64; 3]> = traj
        .segments
        .iter()
        .flat_map(|s| s.outputs.iter().map(|y| [y[0], y[1], y[2]]))
        .collect();
    let size = (1600u32, 900u32);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(size.0 / 2);
    let n = poses.len().saturating_sub(1).max(1) as f64;
    for (area, (a, title)) in [
        (left, (0, "side view (x-z)")),
        (right, (1, "front view (y-z)")),
    ] {
        let points: Vec<(f64, f64)> = figures
            .iter()
            .flatten()
            .flat_map(|(p, c)| [(p[a], p[2]), (c[a], c[2])])
            .collect();
        let (x, z) = equal_ranges(&points, (size.0 / 2 - 80, size.1 - 80));
        let axis = if a == 0 { "x (m)" } else { "y (m)" };
        let mut chart = axes(
            &area,
            &format!(
                "(Fig. 7) {title}: start and the end of each of {} segments",
                poses.len() - 1
            ),
            x,
            z,
            (axis, "z (m)"),
        )?;
        for (i, sticks) in figures.iter().enumerate() {
            let color = ramp(i as f64 / n);
            chart
                .draw_series(sticks.iter().map(|(p, c)| {
                    PathElement::new(vec![(p[a], p[2]), (c[a], c[2])], color.stroke_width(2))
                }))
                .map_err(err)?;
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                hand.iter().map(|y| (y[a], y[2])).collect::<Vec<_>>(),
                PATH.stroke_width(2),
            )))
            .map_err(err)?
            .label(format!(
                "{}, {} plan",
                output_label(ctx, 0).replace(" x (m)", ""),
                traj.plan
            ))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PATH.stroke_width(2)));
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(err)?
            .label("links: start (blue) to goal (red)")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], ramp(0.5).stroke_width(2))
            });
        legend(&mut chart)?;
    }
    root.present().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_has_twelve_distinct_unit_edges() {
        let edges = box_edges((0.0, 0.0, 0.0), (1.0, 2.0, 3.0));
        assert_eq!(edges.len(), 12);
        // Four edges along each axis, of that axis's length.
        let mut lengths: Vec<f64> = edges
            .iter()
            .map(|[a, b]| (b.0 - a.0) + (b.1 - a.1) + (b.2 - a.2))
            .collect();
        lengths.sort_by(f64::total_cmp);
        assert_eq!(
            lengths,
            [1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0, 3.0]
        );
    }

    #[test]
    fn equal_ranges_share_one_scale() {
        let (x, y) = equal_ranges(&[(0.0, 0.0), (1.0, 0.1)], (200, 100));
        let (sx, sy) = ((x.end - x.start) / 200.0, (y.end - y.start) / 100.0);
        assert!((sx - sy).abs() < 1e-12);
        assert!(x.start <= 0.0 && x.end >= 1.0 && y.start <= 0.0 && y.end >= 0.1);
    }
}
