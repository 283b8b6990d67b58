//! `placelearn`: learn and recognise the places of a building from range sensing.
//!
//! The binary is thin: it parses arguments into the library crates' typed configurations, does the file
//! I/O, draws progress bars and writes reports. No maths lives here.

mod args;
mod commands;
mod draw;
mod experiment;
mod fsio;
mod progress;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = args::Cli::parse();
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the outermost context, then its causes.
            let mut msg = format!("error: {e}");
            for cause in e.chain().skip(1) {
                msg.push_str(": ");
                msg.push_str(&cause.to_string());
            }
            eprintln!("{msg}");
            ExitCode::FAILURE
        }
    }
}
