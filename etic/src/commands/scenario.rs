//! `etic scenario show`: the effective scenario, file then flags, as TOML or JSON.

use super::*;

/// `etic scenario ...`.
#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// Print the effective scenario, run settings and faults as a scenario file: the file given
    /// with --scenario, overridden by the flags, with every default filled in. What it prints
    /// loads back to the same run.
    Show(ShowArgs),
}

/// Flags of `etic scenario show`.
#[derive(Debug, Args)]
pub struct ShowArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    run: RunArgs,
    /// Message faults, repeatable: CHANNEL:SPEC as for `etic simulate`.
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// Print one JSON document on stdout instead of TOML.
    #[arg(long)]
    json: bool,
}

/// Runs `etic scenario show`.
pub(super) fn show(args: &ShowArgs) -> Result<u8, CliError> {
    let mut run = args.run.clone();
    if run.run_id.is_none() {
        run.run_id = Some("show".into());
    }
    let (resolved, faults, settings) = resolve_all(&args.scenario, &args.fault, &run)?;
    let text = etic_common::scenario_file::effective_toml(&resolved.scenario, &settings, &faults);
    if args.json {
        // The same document as JSON: parse our own TOML back as a generic table.
        let table: toml::Table = toml::from_str(&text).unwrap_or_default();
        print_json(&table)?;
    } else {
        emit(&text)?;
    }
    Ok(0)
}
