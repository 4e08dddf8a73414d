//! `etic scenario show`: the effective scenario, file then flags, as TOML or JSON.

use super::*;

/// `etic scenario ...`.
#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// Print the effective scenario, run settings and faults as a scenario file: the file given
    /// with --scenario, overridden by the flags, with every default filled in. What it prints
    /// loads back to the same run.
    Show(ShowArgs),
    /// Print the run's wire card as one JSON document: what a process written outside etic (a
    /// plant of your own, in Python or C) needs to join the run: the protocol version, the
    /// iceoryx2 prefix, each channel's service name, payload type, size and limits, the
    /// attributes to present, the clock and plant parameters (docs/wire.md). Needs --run-id.
    Wire(ShowArgs),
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
    #[command(flatten)]
    process_faults: etic_spec::process_faults::ProcessFaultArgs,
    /// Print one JSON document on stdout instead of TOML.
    #[arg(long)]
    json: bool,
}

/// Runs `etic scenario wire`.
pub(super) fn wire(args: &ShowArgs) -> Result<u8, CliError> {
    let run = resolve_all(&args.scenario, &args.fault, &args.run, &args.process_faults)?;
    if !run.run_id_given {
        return Err(CliError::Usage(
            "etic scenario wire needs --run-id ID (or run.run_id in the scenario file): the \
             card names the run's services by it"
                .into(),
        ));
    }
    let ctx = etic_common::ipc::run::RunContext::of(run)?;
    print_json(&etic_common::ipc::wire_card::WireCard::of(&ctx))?;
    Ok(0)
}

/// Runs `etic scenario show`.
pub(super) fn show(args: &ShowArgs) -> Result<u8, CliError> {
    let run = resolve_all(&args.scenario, &args.fault, &args.run, &args.process_faults)?;
    super::run::refuse_process_faults_the_layout_cannot_take(&run.process_faults, &run.settings)?;
    let mut spec = run.spec();
    // A fresh id is this showing's, not the scenario's: a file meant for many runs has none.
    if !run.run_id_given {
        spec.run.run_id = None;
    }
    if args.json {
        print_json(&spec)?;
    } else {
        emit(&spec.to_toml_for_reading())?;
    }
    Ok(0)
}
