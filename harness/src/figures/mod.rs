//! PNG figures that `ctbench run` draws into each run directory from what the stages produced,
//! so that a run's figures need nothing but the binary (plotters' bitmap backend, with DejaVu
//! Sans embedded by the `dejavu` crate: no system font is looked up). The Python scripts in
//! `scripts/` draw the same figures from the Parquet and JSON outputs, for papers.
//!
//! - `fig4.png` (Fig. 4): the SRS outputs (those whose configuration can be held at rest in dark
//!   grey over the others, when the srs stage computed holdability), the ellipsoid `E_kappa`, the start output
//!   `f_y(q_init)`, the goal and the obstacles; the state histograms before and after the
//!   projection (densities, so that the two shapes compare).
//! - `fig5a.png` (Fig. 5(a)): the POMDP nodes (cells), the obstacles and the waypoint sequence.
//! - `fig5b.png` (Fig. 5(b)): the reachable outputs growing over time (coloured by time), with
//!   the hulls of every fifth step and the waypoint cells.
//! - `fig6.png` (Fig. 6): the reachability computation time against the number of steps for
//!   the run's mode, per segment, with the stop point of a full propagation that hit its
//!   memory budget (`scripts/plot_fig6.py` aggregates seeds and modes).
//! - `fig5cd.png` (Fig. 5(c)-(d)): the optimised output path through the targets, and the joint
//!   positions over time.
//!
//! - `fig7.png`, `fig8.png`, `fig9.png` (Figs. 7-9, whole-body reaching): see [`whole_body`].
//!
//! A 3-D output is drawn in its first and last coordinates (x-z for a hand position). At most
//! [`MAX_POINTS`] outputs are drawn, evenly strided, so that 10^6 samples stay cheap.

use std::path::Path;
use std::sync::Once;

use algorithms::srs::{CoordinateHistogram, SrsResult};
use anyhow::{anyhow, Result};
use nalgebra::{DMatrix, DVector};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::config::{Axis, Obstacle};
use crate::robot_view::RobotView;
use crate::stages::ellipsoid::OutputEllipsoid;
use crate::stages::model::{Output, Robot};
use crate::stages::nlp::Trajectory;
use crate::stages::pomdp::Waypoints;
use crate::stages::reachability::ReachabilityRun;
use crate::stages::srs::Samples;
use crate::stages::start::StartState;
use crate::stages::RunContext;

mod whole_body;

/// The pomdp stage's waypoint centres, start first (none when it did not run).
fn waypoints<'a>(ctx: &'a RunContext) -> &'a [Vec<f64>] {
    ctx.products.find::<Waypoints>().map_or(&[], |w| &w.centres)
}

/// The pomdp stage's node centres (none when it did not run).
fn pomdp_nodes<'a>(ctx: &'a RunContext) -> &'a [Vec<f64>] {
    ctx.products.find::<Waypoints>().map_or(&[], |w| &w.nodes)
}

/// The pomdp stage's cell half-size `eps_y` (0 when it did not run).
fn cell_half_size(ctx: &RunContext) -> f64 {
    ctx.products
        .find::<Waypoints>()
        .map_or(0.0, |w| w.cell_half_size)
}

/// The most SRS outputs drawn in Fig. 4.
pub const MAX_POINTS: usize = 20_000;

const FONT: &str = "sans-serif";
const OBSTACLE: RGBColor = RGBColor(200, 50, 50);
const SAMPLE: RGBColor = RGBColor(220, 60, 60);
const HOLDABLE: RGBColor = RGBColor(40, 40, 40);
const ELLIPSE: RGBColor = RGBColor(30, 80, 200);
const PATH: RGBColor = RGBColor(20, 140, 60);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid TrueType: failure here is a build defect.
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .unwrap_or_else(|_| panic!("the embedded DejaVu Sans font does not parse"));
    });
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

/// The output coordinates drawn: the first and the last.
fn plane(dim: usize) -> (usize, usize) {
    (0, dim.saturating_sub(1).max(1))
}

/// A range around `values` with a 5 % margin (and a minimum width).
fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad)..(hi + pad)
}

/// Points of the ellipse `{m + sqrt(kappa) L u : |u| = 1}` of the marginal covariance in the
/// plane `(a, b)` (the projection of an ellipsoid is the ellipse of the marginal).
fn ellipse(
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    kappa: f64,
    (a, b): (usize, usize),
) -> Vec<(f64, f64)> {
    let m = nalgebra::Matrix2::new(cov[(a, a)], cov[(a, b)], cov[(b, a)], cov[(b, b)]);
    let l = m
        .cholesky()
        .map(|c| c.l())
        .unwrap_or_else(nalgebra::Matrix2::zeros);
    (0..=200)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / 200.0;
            let p = l * nalgebra::Vector2::new(t.cos(), t.sin()) * kappa.sqrt();
            (mean[a] + p[0], mean[b] + p[1])
        })
        .collect()
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_obstacles(chart: &mut Chart, obstacles: &[Obstacle], (a, b): (usize, usize)) -> Result<()> {
    for o in obstacles {
        match o {
            Obstacle::Box { min, max, .. } if min.len() > a.max(b) => {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(min[a], min[b]), (max[a], max[b])],
                        OBSTACLE.mix(0.45).filled(),
                    )))
                    .map_err(err)?;
            }
            Obstacle::Ball { center, radius, .. } if center.len() > a.max(b) => {
                let ring: Vec<(f64, f64)> = (0..=64)
                    .map(|i| {
                        let t = std::f64::consts::TAU * i as f64 / 64.0;
                        (center[a] + radius * t.cos(), center[b] + radius * t.sin())
                    })
                    .collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        ring,
                        OBSTACLE.mix(0.45).filled(),
                    )))
                    .map_err(err)?;
            }
            _ => {}
        }
    }
    Ok(())
}

/// The grid cell of half-size `e` centred at `c`, in the plane `(a, b)`.
fn cell(c: &[f64], e: f64, (a, b): (usize, usize), style: ShapeStyle) -> Rectangle<(f64, f64)> {
    Rectangle::new([(c[a] - e, c[b] - e), (c[a] + e, c[b] + e)], style)
}

fn marker(chart: &mut Chart, p: (f64, f64), label: &str, color: RGBColor) -> Result<()> {
    chart
        .draw_series(std::iter::once(Cross::new(p, 8, color.stroke_width(3))))
        .map_err(err)?
        .label(label.to_string())
        .legend(move |(x, y)| Cross::new((x + 10, y), 6, color.stroke_width(3)));
    Ok(())
}

/// Draws `points` as one polyline with a legend entry.
fn labelled_path(
    chart: &mut Chart,
    points: Vec<(f64, f64)>,
    style: ShapeStyle,
    label: String,
) -> Result<()> {
    chart
        .draw_series(std::iter::once(PathElement::new(points, style)))
        .map_err(err)?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    Ok(())
}

/// The series labels of a 2-D or 3-D chart, upper left.
fn legend<'a, 'b: 'a, C: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, C>,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(err)
}

fn axes<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    (x_desc, y_desc): (&str, &str),
) -> Result<Chart<'a, 'b>> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// The axis label of output coordinate `i`: `body x (m)` and so on.
fn output_label(ctx: &RunContext, i: usize) -> String {
    let Some(out) = &ctx.experiment.output else {
        return format!("y[{i}]");
    };
    let point = out.frame.as_deref().unwrap_or("COM");
    match out.axes.get(i) {
        Some(Axis::X) => format!("{point} x (m)"),
        Some(Axis::Y) => format!("{point} y (m)"),
        Some(Axis::Z) => format!("{point} z (m)"),
        None => format!("y[{i}]"),
    }
}

/// Fig. 4 from the `srs` (and `ellipsoid`) stages.
fn fig4(ctx: &RunContext, start: &DVector<f64>, path: &Path) -> Result<()> {
    let Some(Samples(srs)) = ctx.products.find::<Samples>() else {
        return Ok(());
    };
    let root = BitMapBackend::new(path, (1600, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(720);
    srs_outputs_panel(ctx, srs, start, &left)?;
    let right = right
        .titled(
            "state densities: grey before, red after projection",
            (FONT, 16),
        )
        .map_err(err)?;
    let n = srs.histograms.len().max(1);
    let cols = n.div_ceil(2).max(1);
    let cells = right.split_evenly((n.div_ceil(cols), cols));
    for (h, cell) in srs.histograms.iter().zip(cells.iter()) {
        histogram_cell(cell, h)?;
    }
    root.present().map_err(err)
}

/// Fig. 4's left panel: the kept outputs (strided to at most `MAX_POINTS`), the holdable ones,
/// the obstacles, the output ellipsoid, the start and the goal.
fn srs_outputs_panel(
    ctx: &RunContext,
    srs: &SrsResult,
    start: &DVector<f64>,
    left: &DrawingArea<BitMapBackend, Shift>,
) -> Result<()> {
    let (a, b) = plane(start.len());
    let stride = srs.outputs.len().div_ceil(MAX_POINTS).max(1);
    let shown: Vec<(f64, f64)> = srs
        .outputs
        .iter()
        .step_by(stride)
        .map(|y| (y[a], y[b]))
        .collect();
    let ell = ctx
        .products
        .find::<OutputEllipsoid>()
        .map(|e| &e.0)
        .map(|e| ellipse(&e.mean, &e.covariance, e.kappa, (a, b)));
    let goal = ctx.experiment.goal.as_ref();
    let extra: Vec<(f64, f64)> = ell
        .iter()
        .flatten()
        .copied()
        .chain(std::iter::once((start[a], start[b])))
        .chain(goal.map(|g| (g[a], g[b])))
        .collect();
    let all = || shown.iter().chain(extra.iter());
    let caption = format!(
        "SRS outputs ({} kept of {}, {} drawn)",
        srs.counts.kept,
        srs.counts.samples,
        shown.len()
    );
    let mut chart = axes(
        left,
        &caption,
        range(all().map(|p| p.0)),
        range(all().map(|p| p.1)),
        (&output_label(ctx, a), &output_label(ctx, b)),
    )?;
    chart
        .draw_series(
            shown
                .iter()
                .map(|&p| Circle::new(p, 1, SAMPLE.mix(0.35).filled())),
        )
        .map_err(err)?
        .label("kept outputs")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, SAMPLE.filled()));
    if !srs.holdable.is_empty() {
        // The same strided subset, the holdable ones drawn over it.
        let held: Vec<(f64, f64)> = srs
            .outputs
            .iter()
            .zip(&srs.holdable)
            .step_by(stride)
            .filter(|(_, &h)| h)
            .map(|(y, _)| (y[a], y[b]))
            .collect();
        chart
            .draw_series(
                held.iter()
                    .map(|&p| Circle::new(p, 1, HOLDABLE.mix(0.5).filled())),
            )
            .map_err(err)?
            .label(format!(
                "holdable at rest ({} of {} kept)",
                srs.counts.holdable, srs.counts.kept
            ))
            .legend(|(x, y)| Circle::new((x + 10, y), 3, HOLDABLE.filled()));
    }
    draw_obstacles(&mut chart, &ctx.experiment.obstacles, (a, b))?;
    if let (Some(ell), Some(e)) = (ell, ctx.products.find::<OutputEllipsoid>().map(|e| &e.0)) {
        chart
            .draw_series(std::iter::once(PathElement::new(
                ell,
                ELLIPSE.stroke_width(2),
            )))
            .map_err(err)?
            .label(format!(
                "E_kappa (p = {}, kappa = {:.3})",
                e.probability, e.kappa
            ))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ELLIPSE.stroke_width(2)));
    }
    marker(&mut chart, (start[a], start[b]), "start f_y(q_init)", BLACK)?;
    if let Some(g) = goal {
        marker(&mut chart, (g[a], g[b]), "goal", PATH)?;
    }
    legend(&mut chart)?;
    Ok(())
}

/// One coordinate's densities before (grey) and after (red) the projection.
fn histogram_cell(cell: &DrawingArea<BitMapBackend, Shift>, h: &CoordinateHistogram) -> Result<()> {
    let width = |i: usize| h.edges[i + 1] - h.edges[i];
    let density = |counts: &[u64]| -> Vec<f64> {
        let total: u64 = counts.iter().sum::<u64>().max(1);
        counts
            .iter()
            .enumerate()
            .map(|(i, &c)| c as f64 / total as f64 / width(i))
            .collect()
    };
    let (before, after) = (density(&h.before), density(&h.after));
    let top = before
        .iter()
        .chain(after.iter())
        .fold(0.0, |m: f64, &v| m.max(v))
        * 1.1;
    let lo = h.edges.first().copied().unwrap_or(0.0);
    let hi = h.edges.last().copied().unwrap_or(1.0);
    let mut chart = ChartBuilder::on(cell)
        .caption(&h.name, (FONT, 13))
        .margin(4)
        .x_label_area_size(20)
        .y_label_area_size(30)
        .build_cartesian_2d(lo..hi, 0.0..top.max(1e-12))
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .label_style((FONT, 9))
        .x_labels(4)
        .y_labels(3)
        .draw()
        .map_err(err)?;
    for (values, color) in [(&before, RGBColor(150, 150, 150)), (&after, SAMPLE)] {
        chart
            .draw_series(values.iter().enumerate().map(|(i, &v)| {
                Rectangle::new(
                    [(h.edges[i], 0.0), (h.edges[i + 1], v)],
                    color.mix(0.5).filled(),
                )
            }))
            .map_err(err)?;
    }
    Ok(())
}

/// Fig. 5(a) from the `pomdp` stage.
fn fig5a(ctx: &RunContext, start: &DVector<f64>, path: &Path) -> Result<()> {
    if pomdp_nodes(ctx).is_empty() {
        return Ok(());
    }
    let dim = start.len();
    let (a, b) = plane(dim);
    let e = cell_half_size(ctx);
    let root = BitMapBackend::new(path, (900, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let corners = pomdp_nodes(ctx)
        .iter()
        .flat_map(|c| [(c[a] - e, c[b] - e), (c[a] + e, c[b] + e)]);
    let goal = ctx.experiment.goal.as_ref().map(|g| (g[a], g[b]));
    let points: Vec<(f64, f64)> = corners
        .chain(std::iter::once((start[a], start[b])))
        .chain(goal)
        .collect();
    let caption = format!(
        "POMDP: {} nodes, {} waypoints{}",
        pomdp_nodes(ctx).len(),
        waypoints(ctx).len(),
        if dim == 3 { " (x-z projection)" } else { "" }
    );
    let mut chart = axes(
        &root,
        &caption,
        range(points.iter().map(|p| p.0)),
        range(points.iter().map(|p| p.1)),
        (&output_label(ctx, a), &output_label(ctx, b)),
    )?;
    chart
        .draw_series(pomdp_nodes(ctx).iter().map(|c| {
            cell(
                c,
                e,
                (a, b),
                RGBColor(120, 120, 200).mix(0.5).stroke_width(1),
            )
        }))
        .map_err(err)?
        .label("nodes (cells with SRS outputs)")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], RGBColor(120, 120, 200)));
    draw_obstacles(&mut chart, &ctx.experiment.obstacles, (a, b))?;
    chart
        .draw_series(
            waypoints(ctx)
                .iter()
                .map(|c| cell(c, e, (a, b), PATH.mix(0.35).filled())),
        )
        .map_err(err)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            waypoints(ctx)
                .iter()
                .map(|c| (c[a], c[b]))
                .collect::<Vec<_>>(),
            PATH.stroke_width(3),
        )))
        .map_err(err)?
        .label("waypoint sequence")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PATH.stroke_width(3)));
    marker(&mut chart, (start[a], start[b]), "start", BLACK)?;
    if let Some(g) = goal {
        marker(&mut chart, g, "goal", PATH)?;
    }
    legend(&mut chart)?;
    root.present().map_err(err)
}

/// Fig. 5(c)-(d) from the `nlp` stage.
fn fig5cd(ctx: &RunContext, path: &Path) -> Result<()> {
    let Some(traj) = ctx.products.find::<Trajectory>() else {
        return Ok(());
    };
    let Some(dim) = traj.targets.first().map(|t| t.len()) else {
        return Ok(());
    };
    let (a, b) = plane(dim);
    let root = BitMapBackend::new(path, (1600, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(750);
    let path_of = |segments: &[algorithms::trajopt::SegmentResult]| -> Vec<(f64, f64)> {
        segments
            .iter()
            .flat_map(|s| s.outputs.iter().map(|y| (y[a], y[b])))
            .collect()
    };
    let outputs = path_of(&traj.segments);
    let others: Vec<(&str, Vec<(f64, f64)>)> =
        traj.others.iter().map(|(p, s)| (*p, path_of(s))).collect();
    let targets: Vec<(f64, f64)> = traj.targets.iter().map(|t| (t[a], t[b])).collect();
    let all = || {
        outputs
            .iter()
            .chain(targets.iter())
            .chain(others.iter().flat_map(|(_, p)| p.iter()))
    };
    let mut chart = axes(
        &left,
        &format!("(c) output path, {} plan", traj.plan),
        range(all().map(|p| p.0)),
        range(all().map(|p| p.1)),
        (&output_label(ctx, a), &output_label(ctx, b)),
    )?;
    draw_obstacles(&mut chart, &ctx.experiment.obstacles, (a, b))?;
    if cell_half_size(ctx) > 0.0 {
        let e = cell_half_size(ctx);
        chart
            .draw_series(
                waypoints(ctx)
                    .iter()
                    .map(|c| cell(c, e, (a, b), PATH.mix(0.2).filled())),
            )
            .map_err(err)?;
    }
    labelled_path(
        &mut chart,
        outputs.clone(),
        ELLIPSE.stroke_width(2),
        format!("f_y(q_k), {} plan", traj.plan),
    )?;
    for (plan, path) in &others {
        labelled_path(
            &mut chart,
            path.clone(),
            RGBColor(230, 140, 20).stroke_width(2),
            format!("f_y(q_k), {plan} plan"),
        )?;
    }
    chart
        .draw_series(targets.iter().map(|&p| Circle::new(p, 4, PATH.filled())))
        .map_err(err)?
        .label("segment targets")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, PATH.filled()));
    if let Some(&first) = outputs.first() {
        marker(&mut chart, first, "start", BLACK)?;
    }
    legend(&mut chart)?;
    // Joint positions over time (the segments laid end to end).
    let mut series: Vec<Vec<(f64, f64)>> = vec![Vec::new(); traj.joint_names.len()];
    let mut t0 = 0.0;
    for seg in &traj.segments {
        let q = &seg.q;
        for (k, qk) in q.iter().enumerate() {
            for (j, s) in series.iter_mut().enumerate() {
                s.push((t0 + k as f64 * traj.dt, qk[j]));
            }
        }
        t0 += (q.len().saturating_sub(1)) as f64 * traj.dt;
    }
    let mut chart = axes(
        &right,
        "(d) joint positions",
        range(series.iter().flatten().map(|p| p.0)),
        range(series.iter().flatten().map(|p| p.1)),
        ("t (s)", "q (m or rad)"),
    )?;
    for (j, s) in series.into_iter().enumerate() {
        let style = Palette99::pick(j).stroke_width(2);
        labelled_path(&mut chart, s, style, traj.joint_names[j].clone())?;
    }
    legend(&mut chart)?;
    root.present().map_err(err)
}

/// A colour from blue (`f = 0`) to red (`f = 1`).
fn ramp(f: f64) -> RGBColor {
    let f = f.clamp(0.0, 1.0);
    RGBColor((40.0 + 200.0 * f) as u8, 60, (230.0 - 190.0 * f) as u8)
}

/// Fig. 6 from the `reachability` stage: the cumulative computation time against the number of
/// steps, per segment, with the stop point of a propagation that hit its memory budget.
fn fig6(ctx: &RunContext, path: &Path) -> Result<()> {
    let Some(run) = ctx.products.find::<ReachabilityRun>() else {
        return Ok(());
    };
    let root = BitMapBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let curves: Vec<Vec<(f64, f64)>> = run
        .segments
        .iter()
        .map(|g| {
            let mut t = 0.0;
            std::iter::once((0.0, 0.0))
                .chain(g.result.stats.iter().map(|s| {
                    t += s.seconds;
                    (s.iteration as f64, t)
                }))
                .collect()
        })
        .collect();
    let all = || curves.iter().flatten();
    let x_hi = all().map(|p| p.0).fold(1.0, f64::max);
    let y_hi = all().map(|p| p.1).fold(1e-6, f64::max);
    let mut chart = axes(
        &root,
        &format!(
            "Fig. 6: {} propagation, dt = {} s ({} segment{})",
            run.mode,
            run.dt,
            run.segments.len(),
            if run.segments.len() == 1 { "" } else { "s" }
        ),
        0.0..x_hi * 1.05,
        0.0..y_hi * 1.1,
        ("number of steps", "computation time (s)"),
    )?;
    for (k, c) in curves.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let series = chart
            .draw_series(LineSeries::new(c.clone(), color.stroke_width(2)))
            .map_err(err)?;
        if k < 8 {
            series
                .label(format!("segment {k}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
    }
    for (g, c) in run.segments.iter().zip(&curves) {
        if let algorithms::reachability::ReachStatus::MemoryBudget { step, bytes_needed } =
            g.result.status
        {
            let p = c.last().copied().unwrap_or((0.0, 0.0));
            marker(
                &mut chart,
                p,
                &format!(
                    "memory budget: stopped after step {step} (next: {:.0} MiB)",
                    bytes_needed as f64 / 1048576.0
                ),
                OBSTACLE,
            )?;
        }
    }
    legend(&mut chart)?;
    root.present().map_err(err)
}

/// Fig. 5(b) from the `reachability` stage: the reached outputs coloured by time (blue to
/// red), with the hull of every fifth step and the waypoint cells.
fn fig5b(ctx: &RunContext, path: &Path) -> Result<()> {
    let Some(run) = ctx.products.find::<ReachabilityRun>() else {
        return Ok(());
    };
    let Some(first) = run.segments.first() else {
        return Ok(());
    };
    let (a, b) = plane(first.result.reached.ny);
    let root = BitMapBackend::new(path, (900, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let total: usize = run.segments.iter().map(|g| g.result.reached.len()).sum();
    let stride = total.div_ceil(MAX_POINTS).max(1);
    let t_end: f64 = run
        .segments
        .iter()
        .map(|g| g.result.last_step() as f64 * run.dt)
        .sum::<f64>()
        .max(run.dt);
    let mut shown: Vec<((f64, f64), f64)> = Vec::new();
    let mut offset = 0.0;
    for g in &run.segments {
        let r = &g.result.reached;
        for i in (0..r.len()).step_by(stride) {
            let y = r.output(i);
            shown.push(((y[a], y[b]), offset + r.step[i] as f64 * run.dt));
        }
        offset += g.result.last_step() as f64 * run.dt;
    }
    let e = cell_half_size(ctx);
    let cells = waypoints(ctx)
        .iter()
        .flat_map(|c| [(c[a] - e, c[b] - e), (c[a] + e, c[b] + e)]);
    let pts: Vec<(f64, f64)> = shown.iter().map(|p| p.0).chain(cells).collect();
    let mut chart = axes(
        &root,
        &format!(
            "Fig. 5(b): reachable outputs over {:.3} s ({} mode, {} drawn)",
            t_end,
            run.mode,
            shown.len()
        ),
        range(pts.iter().map(|p| p.0)),
        range(pts.iter().map(|p| p.1)),
        (&output_label(ctx, a), &output_label(ctx, b)),
    )?;
    draw_obstacles(&mut chart, &ctx.experiment.obstacles, (a, b))?;
    if e > 0.0 {
        chart
            .draw_series(
                waypoints(ctx)
                    .iter()
                    .map(|c| cell(c, e, (a, b), PATH.mix(0.25).filled())),
            )
            .map_err(err)?;
    }
    chart
        .draw_series(
            shown
                .iter()
                .map(|&(p, t)| Circle::new(p, 1, ramp(t / t_end).mix(0.5).filled())),
        )
        .map_err(err)?
        .label("reached outputs (blue: early, red: late)")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, ramp(0.5).filled()));
    if first.result.reached.ny == 2 {
        let mut offset = 0.0;
        for g in &run.segments {
            let last = g.result.last_step();
            for k in (5..=last).step_by(5) {
                let t = offset + k as f64 * run.dt;
                for ring in g.result.hull(Some(k)).rings() {
                    let line: Vec<(f64, f64)> = ring.iter().map(|p| (p[a], p[b])).collect();
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            line,
                            ramp(t / t_end).stroke_width(1),
                        )))
                        .map_err(err)?;
                }
            }
            offset += last as f64 * run.dt;
        }
    }
    legend(&mut chart)?;
    root.present().map_err(err)
}

/// Draws every figure that the run's stages produced data for; returns the files written.
pub fn draw(ctx: &RunContext) -> Result<Vec<String>> {
    register_font();
    let (Some(robot), Some(Output(output))) =
        (ctx.products.find::<Robot>(), ctx.products.find::<Output>())
    else {
        return Ok(Vec::new());
    };
    let model = &robot.model;
    let start = output.eval(model, &mut robots::Data::new(model), &robot.q_init);
    if start.is_empty() {
        return Ok(Vec::new());
    }
    let mut written = Vec::new();
    let mut one = |name: &str, present: bool, f: &dyn Fn(&Path) -> Result<()>| -> Result<()> {
        if present {
            f(&ctx.run_dir.join(name))?;
            written.push(name.to_string());
        }
        Ok(())
    };
    one("fig4.png", ctx.products.find::<Samples>().is_some(), &|p| {
        fig4(ctx, &start, p)
    })?;
    // The planning stages start at the `start` stage's state, which may differ from q_init.
    let plan_start = match ctx.products.find::<StartState>() {
        Some(StartState(x0)) => output.eval(
            model,
            &mut robots::Data::new(model),
            &x0.rows(0, model.nq()).into_owned(),
        ),
        None => start.clone(),
    };
    one("fig5a.png", !pomdp_nodes(ctx).is_empty(), &|p| {
        fig5a(ctx, &plan_start, p)
    })?;
    one(
        "fig5b.png",
        ctx.products.find::<ReachabilityRun>().is_some(),
        &|p| fig5b(ctx, p),
    )?;
    one(
        "fig6.png",
        ctx.products.find::<ReachabilityRun>().is_some(),
        &|p| fig6(ctx, p),
    )?;
    one(
        "fig5cd.png",
        ctx.products.find::<Trajectory>().is_some(),
        &|p| fig5cd(ctx, p),
    )?;
    // Figs. 7-9: a planned trajectory of a 3-D output (Section 8.2's hand).
    let whole_body = ctx.products.find::<Trajectory>().is_some() && start.len() == 3;
    one("fig8.png", whole_body, &|p| {
        whole_body::fig8(ctx, &plan_start, p)
    })?;
    one("fig9.png", whole_body && !robot.contacts.is_empty(), &|p| {
        whole_body::fig9(ctx, model, p)
    })?;
    // Fig. 7 needs the URDF file's link tree (absent for a model built without one).
    let view = if whole_body {
        RobotView::new(model)?
    } else {
        None
    };
    one("fig7.png", view.is_some(), &|p| match &view {
        Some(view) => whole_body::fig7(ctx, model, view, p),
        None => Ok(()),
    })?;
    Ok(written)
}
