use clap::Parser;
use std::process::ExitCode;

// The system allocator, noting the largest single request, so that
// `poolside bench fuzz` can flag an input that asks for gigabytes.
#[global_allocator]
static ALLOC: poolside::fuzz::TrackingAlloc = poolside::fuzz::TrackingAlloc;

fn main() -> ExitCode {
    let cli = poolside::cli::Cli::parse();
    // No subcommand: the desktop app (demo mode on simulated devices).
    if cli.command.is_none() {
        return poolside::ui::run_app();
    }
    match poolside::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            // A message may quote a damaged file: it must not drive the terminal.
            eprintln!("poolside: {}", poolside::text::terminal_safe(&message));
            ExitCode::FAILURE
        }
    }
}
