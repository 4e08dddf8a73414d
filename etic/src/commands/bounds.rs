//! `etic bounds`: the theorems' constants and each condition's verdict for a scenario.

use super::*;

/// Flags of `etic bounds`.
#[derive(Debug, Args)]
pub struct BoundsArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Print one JSON document on stdout instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `etic bounds`.
pub(super) fn run(args: &BoundsArgs) -> Result<u8, CliError> {
    let scenario = resolve_all(
        &args.scenario,
        &[],
        &RunArgs::default(),
        &Default::default(),
    )?
    .scenario;
    let report = bounds_report(&scenario);
    if args.json {
        print_json(&report)?;
    } else {
        emit(&bounds_text(&scenario, &report))?;
    }
    Ok(if report.bounds.admissible { 0 } else { 1 })
}
