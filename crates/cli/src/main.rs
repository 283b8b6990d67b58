//! `placelearn`: learn and recognise the places of a building from range sensing.
//!
//! The binary is thin: it parses arguments into the library crates' typed configurations, does the file
//! I/O, draws progress bars and writes reports. No maths lives here.

/// `eprintln!` with the text made safe for a terminal ([`terminal_safe`]): what the commands say names
/// paths, frames, topics and places from files we did not write.
macro_rules! say {
    ($($arg:tt)*) => {
        eprintln!("{}", $crate::terminal_safe(&format!($($arg)*)))
    };
}

/// `writeln!` with the text made safe for a terminal ([`terminal_safe`]); JSON lines are written as they
/// are (serde_json escapes control characters itself, and an escape here would not be JSON).
macro_rules! tell {
    ($out:expr, $($arg:tt)*) => {
        writeln!($out, "{}", $crate::terminal_safe(&format!($($arg)*)))
    };
}

mod alignment;
mod args;
mod commands;
mod config;
mod draw;
mod experiment;
mod fsio;
mod progress;
mod values;

use clap::Parser;
use std::process::ExitCode;

/// mimalloc, not the system allocator: a search allocates and frees a spectrum of a few hundred KB per
/// stored grid on every worker thread, which glibc's malloc serves from fresh pages each time (a third
/// of one query's time on 10,000 grids went to page faults and zeroing).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    let cli = match args::Cli::try_parse() {
        Ok(cli) => cli,
        // Help and version go to stdout as clap writes them.
        Err(e) if !e.use_stderr() => {
            e.print().ok();
            return ExitCode::SUCCESS;
        }
        // A usage error: one line, as every other error.
        Err(e) => {
            let text = e.render().to_string();
            let mut lines = text.lines();
            let mut first = lines.next().unwrap_or("error: invalid arguments").to_string();
            // clap lists what is missing on the indented lines below ("...were not provided:").
            if first.ends_with(':') {
                let missing: Vec<&str> = lines.take_while(|l| l.starts_with("  ")).map(str::trim).collect();
                first = format!("{first} {}", missing.join(", "));
            }
            eprintln!("{} (see --help)", terminal_safe(&first));
            return ExitCode::from(2);
        }
    };
    if let Err(e) = read_limits().map(sensorlog::input::ReadLimits::install) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our output went away (`| head`): stop quietly, as grep does.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::from(141)
        }
        Err(e) => {
            // One line: the outermost context, then its causes.
            let mut msg = format!("error: {e}");
            for cause in e.chain().skip(1) {
                msg.push_str(": ");
                msg.push_str(&cause.to_string());
            }
            eprintln!("{}", terminal_safe(&msg));
            ExitCode::FAILURE
        }
    }
}

/// `text` with every character that must not reach a terminal as it is (control characters, which
/// start escape sequences, line breaks included, and text-direction controls) written as a Rust escape
/// (`\u{1b}`): an error names paths, frame ids and topics from files we did not write.
pub(crate) fn terminal_safe(text: &str) -> String {
    text.chars()
        .map(|c| if placelib::is_unprintable(c) { c.escape_unicode().to_string() } else { c.to_string() })
        .collect()
}

/// The read limits, from `PLACELEARN_MAX_INPUT_MB` (every byte limit, in MiB) and
/// `PLACELEARN_MAX_PIXELS` (pixels in one image); a value that is not a positive whole number is
/// refused, not ignored.
fn read_limits() -> Result<sensorlog::input::ReadLimits, String> {
    let var = |name: &str| -> Result<Option<u64>, String> {
        match std::env::var(name) {
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(_)) => Err(format!("{name} is not a number")),
            Ok(v) => match v.trim().parse::<u64>() {
                Ok(n) if n > 0 => Ok(Some(n)),
                _ => Err(format!("{name}={} is not a positive whole number", v.escape_debug())),
            },
        }
    };
    let defaults = sensorlog::input::ReadLimits::default();
    Ok(sensorlog::input::ReadLimits {
        max_input_bytes: var("PLACELEARN_MAX_INPUT_MB")?.map(|mb| mb.saturating_mul(1 << 20)),
        max_pixels: var("PLACELEARN_MAX_PIXELS")?.unwrap_or(defaults.max_pixels),
    })
}
