//! `mountnet`: the yaw mounting angle of an IMU in a car, from the IMU alone.
//!
//! Offline commands run the stage code of `mountnet-core` in one process.

mod bench_fleet;
mod bench_pipeline;
mod csv_args;
mod dashboard;
mod estimate;
mod eval_cmd;
mod import;
mod model_args;
mod plot;
mod recover;
mod reset;
mod run;
mod status;
mod train_cmd;
mod watch;
mod zenoh_args;

use clap::{Parser, Subcommand};

/// Tell how an IMU is mounted in a car (yaw mounting angle), from the IMU alone.
#[derive(Parser, Debug)]
#[command(name = "mountnet", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Estimate the yaw mounting angle over time for one drive (CSV or MCAP).
    Estimate(estimate::EstimateArgs),
    /// Evaluate an estimator with the paper's protocol over a folder of drives.
    Eval(eval_cmd::EvalArgs),
    /// Train MountNet (the default equivariant model or the paper's) on a folder of drives.
    Train(train_cmd::TrainArgs),
    /// Convert a CSV drive into the project's MCAP drive format.
    Import(import::ImportArgs),
    /// Run the edge pipeline: one process per node over iceoryx2 (default: replay a bundled drive).
    Run(run::RunArgs),
    /// Repair an MCAP file whose writer was killed or that was cut short.
    Recover(recover::RecoverArgs),
    /// Benchmark the node processes: per-hop and end-to-end latency, CPU and RSS.
    BenchPipeline(bench_pipeline::BenchArgs),
    /// Simulate a fleet over Zenoh: N vehicles publishing estimates through one router to K subscribers.
    BenchFleet(bench_fleet::BenchFleetArgs),
    /// Watch live estimates over Zenoh in the terminal.
    Watch(watch::WatchArgs),
    /// Serve a live web dashboard fed from Zenoh.
    Dashboard(dashboard::DashboardArgs),
    /// Make a vehicle re-learn its mounting (after a re-mount) over Zenoh, and check that it did.
    Reset(reset::ResetArgs),
    /// Ask a vehicle over Zenoh what it runs (version, estimator, weights, config) and estimates now.
    Status(status::StatusArgs),
}

fn main() {
    // Never show a panic backtrace to a user: report one line and exit non-zero.
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        let loc = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!("error: internal error{loc}: {msg} (please report this)");
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Estimate(a) => estimate::run(a),
        Command::Eval(a) => eval_cmd::run(a),
        Command::Import(a) => import::run(a),
        Command::Train(a) => train_cmd::run(a),
        Command::Run(a) => run::run(a),
        Command::Recover(a) => recover::run(a),
        Command::BenchPipeline(a) => bench_pipeline::run(a),
        Command::BenchFleet(a) => bench_fleet::run(a),
        Command::Watch(a) => watch::run(a),
        Command::Dashboard(a) => dashboard::run(a),
        Command::Reset(a) => reset::run(a),
        Command::Status(a) => status::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
