//! `ctbench pomdp solve FILE`: solve a POMDP in Cassandra's `.pomdp` format with the same
//! solvers the waypoint planner uses, to check them on classic problems.

use anyhow::Result;
use clap::{Args, Subcommand};

#[derive(Subcommand, Debug)]
pub enum PomdpCommand {
    /// Solve a `.pomdp` file: the value at its initial belief, the first action, statistics.
    #[command(after_help = "Examples:
  ctbench pomdp solve algorithms/tests/data/pomdp/tiger.pomdp
  ctbench pomdp solve algorithms/tests/data/pomdp/tiger.pomdp --horizon 10
  ctbench pomdp solve algorithms/tests/data/pomdp/4x3.pomdp --horizon 20 --method qmdp --json")]
    Solve(SolveArgs),
}

#[derive(Args, Debug)]
pub struct SolveArgs {
    file: std::path::PathBuf,
    /// Finite horizon (default: infinite, discounted, to convergence).
    #[arg(long)]
    horizon: Option<usize>,
    /// Point-based value iteration, or the QMDP upper bound.
    #[arg(long, default_value = "pbvi", value_parser = ["pbvi", "qmdp"])]
    method: String,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn run(command: &PomdpCommand) -> Result<()> {
    let PomdpCommand::Solve(args) = command;
    let method = args
        .method
        .parse::<algorithms::pomdp::Method>()
        .map_err(anyhow::Error::msg)?;
    let report = algorithms::pomdp::solve_file(&args.file, method, args.horizon)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    let horizon = report
        .horizon
        .map_or("infinite".to_string(), |h| h.to_string());
    println!(
        "{}: {} states, {} actions, {} observations, discount {}",
        report.source, report.states, report.actions, report.observations, report.discount
    );
    println!("method {} (horizon {horizon})", report.method);
    println!(
        "value at the initial belief: {:.6} ({:?})",
        report.initial_value, report.values
    );
    println!(
        "first action: {} (index {})",
        report.first_action, report.first_action_index
    );
    let s = &report.stats;
    println!(
        "iterations {}, converged {}, residual {:.3e}, alpha vectors {}, beliefs {}",
        s.iterations, s.converged, s.residual, s.alpha_vectors, s.beliefs
    );
    Ok(())
}
