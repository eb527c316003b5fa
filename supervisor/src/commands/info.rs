//! `info` (what a recording holds, from its summary) and `recover` (a cut recording made whole).

use super::input_error;
use anyhow::Result;
use std::path::Path;
use std::process::ExitCode;

/// `puma-supervisor info`.
pub fn info(file: &Path) -> Result<ExitCode> {
    let i = puma_recording::mcap_read::info(file).map_err(input_error)?;
    print!("{}", i.text(file));
    Ok(ExitCode::SUCCESS)
}

/// `puma-supervisor recover`.
pub fn recover(input: &Path, output: &Path) -> Result<ExitCode> {
    if output.exists() {
        return Err(crate::output::BadInput(format!(
            "recover: the output {} already exists; accepted: a path that does not exist yet",
            output.display()
        ))
        .into());
    }
    let r = puma_recording::mcap_read::recover(input, output).map_err(input_error)?;
    println!(
        "{}: {} messages and {} metadata records copied into {}{}",
        input.display(),
        r.messages,
        r.metadata,
        output.display(),
        if r.input_was_complete {
            " (the input was already a complete file)"
        } else {
            " (the input was truncated: everything up to its last complete chunk is kept)"
        }
    );
    Ok(ExitCode::SUCCESS)
}
