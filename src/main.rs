//! `sgim`: the one command of the project. A thin adapter: parses arguments, calls the libraries,
//! prints JSON or writes files, and reports errors with their context.

mod commands;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// mimalloc rather than glibc's malloc: a learner stores millions of small records, and at
/// 250,000 iterations glibc's frees and consolidations took 9 % of an iteration
/// (docs/learner.md#allocator).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "sgim",
    version,
    about = "SGIM-PB learners on a simulated YuMi and an interactive table"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Forward kinematics: the tool tip's position for joint angles (chain order).
    Fk(commands::fk::Args),
    /// Executes one action from the reset state and prints every step.
    World(commands::world::Args),
    /// Executes random actions and prints how often they touch, collide or end in the air.
    Explore(commands::explore::Args),
    /// Writes every teacher's repertoire of a setup as JSON.
    Teachers(commands::teachers::Args),
    /// One learning run: a learner of one algorithm in one setup.
    Run(commands::run::Args),
    /// An experiment: algorithms x runs in parallel, ending with a table of final errors.
    Experiment(commands::experiment::Args),
    /// Records one action as MCAP, with its 3D replay for Foxglove (YuMi setups).
    Record(commands::record::Args),
    /// The paper's figures and tables from a run's or an experiment's folder (PNG, SVG, HTML).
    Report(commands::report::Args),
    /// The fleet's broker: teacher registry, request router, dataset store (a zenoh router).
    Broker(commands::broker::Args),
    /// Serves a setup's teachers to the fleet.
    Teacher(commands::teacher::Args),
    /// One learner of the fleet, with the same outputs as `sgim run`.
    Agent(commands::agent::Args),
    /// Starts every process of a fleet file on this machine and stops them at the end.
    Fleet(commands::fleet::Args),
    /// The interactive table as its own process: touches from the arm's joints, over zenoh.
    Table(commands::table::Args),
    /// A simulated YuMi controller speaking ABB EGM on loopback UDP.
    EgmSim(commands::egm_sim::Args),
}

fn main() -> ExitCode {
    // Before any thread starts (zenoh reads it once).
    fleet::session::use_fleet_runtime();
    let cli = Cli::parse();
    // Before the learners' memory is touched (runner/src/pages.rs: why).
    if let Err(e) = runner::pages::defer_huge_pages() {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Command::Fk(a) => commands::fk::run(a),
        Command::World(a) => commands::world::run(a),
        Command::Explore(a) => commands::explore::run(a),
        Command::Teachers(a) => commands::teachers::run(a),
        Command::Run(a) => commands::run::run(a),
        Command::Experiment(a) => commands::experiment::run(a),
        Command::Record(a) => commands::record::run(a),
        Command::Report(a) => commands::report::run(a),
        Command::Broker(a) => commands::broker::run(a),
        Command::Teacher(a) => commands::teacher::run(a),
        Command::Agent(a) => commands::agent::run(a),
        Command::Fleet(a) => commands::fleet::run(a),
        Command::Table(a) => commands::table::run(a),
        Command::EgmSim(a) => commands::egm_sim::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// clap's own checks of the command line's definition (conflicting names, defaults that do
    /// not parse, required arguments with defaults...), which otherwise fail only when a user
    /// reaches the faulty subcommand.
    #[test]
    fn the_command_line_is_well_defined() {
        super::Cli::command().debug_assert();
    }
}
