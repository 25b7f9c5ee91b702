//! bipmirror: capture a walking person, reconstruct their posture on the BIP2000 biped, mirror it
//! live, record, scrub and simulate. This file only parses the command line and dispatches; each
//! subcommand lives in its own module under `cli/` (and the window in `app/`).

mod cli;

#[cfg(feature = "gui")]
use bipmirror::app;
use bipmirror::pipeline;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "bipmirror", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Options of the live mirror when no subcommand is given.
    #[command(flatten)]
    live: cli::gui::LiveArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Mirror a live device (or the built-in emulated subject) in a window.
    Live(cli::gui::LiveArgs),
    /// Open a recording (C3D, TRC, CSV or a saved session) in the window.
    View(cli::gui::ViewArgs),
    /// Run the live pipeline without a window for a given time and print statistics.
    Run(cli::headless::RunArgs),
    /// Solve the posture of every frame of a recording.
    Solve(cli::solve::SolveArgs),
    /// Calibrate a subject (body dimensions, marker offsets, marker noise) on a static trial.
    Calibrate(cli::calibrate::CalibrateArgs),
    /// Reproduce the numerical study of the 2002 report on the synthetic subject.
    Study(cli::study::StudyArgs),
    /// Simulate BIP2000 in rapier3d tracking a posture series (CSV, JSON figures, report).
    Simulate(cli::simulate::SimulateArgs),
    /// Model tools (URDF export).
    Model(cli::model::ModelArgs),
    /// Dynamics of a motion on BIP: inverse dynamics with contact forces and the pelvis residual.
    Dynamics(cli::dynamics::DynamicsArgs),
    /// A virtual NDI tracker on a pseudo-terminal or serial port.
    Emulate(cli::serial::EmulateArgs),
    /// Record a live source (NDI, QTM, NatNet, a replay) to C3D (through a crash-safe journal).
    Record(cli::serial::RecordArgs),
    /// Measure a live source's camera-to-lab transform from markers on the floor (for `--lab`).
    Floor(cli::serial::FloorArgs),
    /// Turn the journal of an interrupted recording into a C3D file.
    Recover(cli::files::RecoverArgs),
    /// Describe a recording (header, rate, units, labels, missing markers, events).
    Inspect(cli::files::InspectArgs),
    /// Convert between C3D, TRC and CSV (by extension).
    Convert(cli::files::ConvertArgs),
    /// A C3D's force plates as CSV: ground reaction force, centre of pressure, free moment.
    Forces(cli::forces::ForcesArgs),
    /// A recording's gait events (foot strike, foot off, ...) as CSV or a table.
    Events(cli::forces::EventsArgs),
}

fn main() -> ExitCode {
    cli::pipe::quiet_on_broken_pipe();
    let cli = Cli::parse();
    let result = match cli.command {
        None => cli::gui::live(cli.live),
        Some(Command::Live(a)) => cli::gui::live(a),
        Some(Command::View(a)) => cli::gui::view(a),
        Some(Command::Run(a)) => cli::headless::run(a),
        Some(Command::Solve(a)) => cli::solve::run(a),
        Some(Command::Calibrate(a)) => cli::calibrate::run(a),
        Some(Command::Study(a)) => cli::study::run(a),
        Some(Command::Simulate(a)) => cli::simulate::run(a),
        Some(Command::Model(a)) => cli::model::run(a),
        Some(Command::Dynamics(a)) => cli::dynamics::run(a),
        Some(Command::Emulate(a)) => cli::serial::emulate(a),
        Some(Command::Record(a)) => cli::serial::record(a),
        Some(Command::Floor(a)) => cli::serial::floor(a),
        Some(Command::Recover(a)) => cli::files::recover(a),
        Some(Command::Inspect(a)) => cli::files::inspect(a),
        Some(Command::Convert(a)) => cli::files::convert(a),
        Some(Command::Forces(a)) => cli::forces::forces(a),
        Some(Command::Events(a)) => cli::forces::events(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if cli::pipe::is_closed_stdout(&*e) => ExitCode::from(cli::pipe::BROKEN_PIPE_STATUS),
        Err(e) => {
            eprintln!("bipmirror: {e}");
            ExitCode::FAILURE
        }
    }
}
