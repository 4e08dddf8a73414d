//! Resolution of a run: the scenario file (if any) with every flag laid over it, validated into
//! the scenario, the run settings, the message faults and the process faults, and written back as
//! the one [`RunSpec`]. Above every other module of the crate: it is where they meet.

use crate::faults::{Channel, FaultParseError, FaultPlan, FaultSpec};
use crate::process_faults::{ProcessAction, ProcessFaultError, ProcessFaultPlan};
use crate::run_spec::{RunSpec, RunTable};
use crate::scenario::Scenario;
use crate::scenario_file::LoadedFile;
use crate::settings::RunSettings;
use etic_model::short_number::short;

impl RunSpec {
    /// The description of a validated run, every default filled in: written by `toml`, it loads
    /// back to the same run.
    pub fn of(
        scenario: &Scenario,
        settings: &RunSettings,
        faults: &FaultPlan,
        process_faults: &ProcessFaultPlan,
    ) -> Self {
        Self {
            run: RunTable::of(settings),
            faults: *faults,
            process_faults: process_faults.faults.clone(),
            ..Self::of_scenario(scenario)
        }
    }
}

/// Why a run's description was refused: the error of the part that is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunSpecError {
    /// The scenario (plant, trigger, simulation), or the file itself.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// The run settings.
    #[error(transparent)]
    Run(#[from] crate::settings::RunArgsError),
    /// A message fault.
    #[error(transparent)]
    Fault(#[from] crate::faults::FaultParseError),
    /// A process fault.
    #[error(transparent)]
    ProcessFault(#[from] crate::process_faults::ProcessFaultError),
}

/// Why [`ResolvedRun::from_flags`] made no run.
#[derive(Debug, thiserror::Error)]
pub enum FromFlagsError {
    /// The flags do not parse.
    #[error("{0}")]
    Flags(Box<clap::Error>),
    /// They parse, but describe no valid run.
    #[error(transparent)]
    Spec(#[from] RunSpecError),
}

/// The flags of a command that describe a run, each over its part of the scenario file.
#[derive(Debug, Clone, Copy)]
pub struct RunFlags<'a> {
    /// The scenario flags, with `--scenario FILE`.
    pub scenario: &'a crate::scenario::ScenarioArgs,
    /// The run flags.
    pub run: &'a crate::settings::RunArgs,
    /// `--fault CHANNEL:SPEC` values.
    pub faults: &'a [String],
    /// `--kill ROLE@T` values.
    pub kills: &'a [String],
    /// `--pause ROLE@T:D` values.
    pub pauses: &'a [String],
}

/// A run's description, validated: what the code runs on.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedRun {
    /// The scenario.
    pub scenario: Scenario,
    /// The run settings (a fresh run id unless one was given).
    pub settings: RunSettings,
    /// Message faults.
    pub faults: FaultPlan,
    /// Process faults.
    pub process_faults: ProcessFaultPlan,
    /// Whether the sample interval was given (by a flag or the file) rather than the default.
    pub sample_interval_given: bool,
    /// Whether the run id was given rather than made fresh.
    pub run_id_given: bool,
}

impl ResolvedRun {
    /// Reads the scenario file of `flags` (if any), lays every flag over it and validates the
    /// whole; a bad value from the file is reported at its line and column, one from a flag by
    /// its flag.
    ///
    /// ```
    /// use etic_spec::resolve::{ResolvedRun, RunFlags};
    /// use etic_spec::scenario::ScenarioArgs;
    /// use etic_spec::settings::RunArgs;
    ///
    /// let dir = tempfile::tempdir().unwrap();
    /// let path = dir.path().join("run.toml");
    /// std::fs::write(&path, "[trigger]\ntau = 0.03\n[run]\nspeed = 10.0\n").unwrap();
    /// let scenario = ScenarioArgs { scenario: Some(path.clone()), horizon: Some(5.0), ..Default::default() };
    /// let flags = RunFlags { scenario: &scenario, run: &RunArgs::default(), faults: &[], kills: &[], pauses: &[] };
    /// let run = ResolvedRun::resolve(flags).unwrap();
    /// // The file's values, the flag's horizon, and the defaults for the rest.
    /// assert_eq!((run.scenario.tau, run.scenario.horizon, run.settings.speed), (0.03, 5.0, 10.0));
    /// assert_eq!(run.scenario.line.a, 0.294);
    ///
    /// // A bad value in the file is named where it stands.
    /// std::fs::write(&path, "[trigger]\ntau = -1.0\n").unwrap();
    /// let e = ResolvedRun::resolve(flags).unwrap_err().to_string();
    /// assert!(e.ends_with("run.toml:2:7: tau must be a non-negative finite number, got -1"), "{e}");
    /// ```
    pub fn resolve(flags: RunFlags<'_>) -> Result<Self, RunSpecError> {
        let resolved = flags.scenario.resolve()?;
        let file = resolved.file.as_ref();
        let scenario = &resolved.scenario;
        let faults = faults_over_file(flags.faults, file)?;
        faults.check_horizon(scenario.horizon)?;
        let settings = flags.run.validate_in(scenario, file)?;
        let process_faults =
            process_faults_over_file(flags.kills, flags.pauses, scenario.horizon, file)?;
        process_faults.check_replicas(|role| settings.replicas_of(role))?;
        let from_file = |value: fn(&RunTable) -> bool| file.is_some_and(|f| value(&f.spec.run));
        Ok(Self {
            sample_interval_given: flags.run.sample_interval.is_some()
                || from_file(|r| r.sample_interval.is_some()),
            run_id_given: flags.run.run_id.is_some() || from_file(|r| r.run_id.is_some()),
            scenario: resolved.scenario,
            settings,
            faults,
            process_faults,
        })
    }

    /// The run that flags `args` describe, as a command line would give them (scenario, run,
    /// `--fault`, `--kill` and `--pause` flags): for tests and tools that make a run by hand.
    pub fn from_flags(args: &[&str]) -> Result<Self, FromFlagsError> {
        use clap::Parser;
        #[derive(Parser)]
        struct Flags {
            #[command(flatten)]
            scenario: crate::scenario::ScenarioArgs,
            #[command(flatten)]
            run: crate::settings::RunArgs,
            #[arg(long)]
            fault: Vec<String>,
            #[command(flatten)]
            process_faults: crate::process_faults::ProcessFaultArgs,
        }
        let flags = Flags::try_parse_from(std::iter::once("etic").chain(args.iter().copied()))
            .map_err(|e| FromFlagsError::Flags(Box::new(e)))?;
        Ok(Self::resolve(RunFlags {
            scenario: &flags.scenario,
            run: &flags.run,
            faults: &flags.fault,
            kills: &flags.process_faults.kill,
            pauses: &flags.process_faults.pause,
        })?)
    }

    /// The description of this run, every default filled in.
    pub fn spec(&self) -> RunSpec {
        RunSpec::of(
            &self.scenario,
            &self.settings,
            &self.faults,
            &self.process_faults,
        )
    }
}

/// The `--fault` flags over the `[faults]` tables of a scenario file: a channel that a flag
/// names replaces the file's table for it. A bad value of the file is reported where it stands.
fn faults_over_file(
    values: &[String],
    file: Option<&LoadedFile>,
) -> Result<FaultPlan, FaultParseError> {
    let flagged = FaultPlan::parse(values)?;
    let Some(loaded) = file else {
        return Ok(flagged);
    };
    let mut plan = loaded.spec.faults;
    for channel in Channel::ALL {
        if let Some(spec) = flagged.channel(channel) {
            *plan.channel_mut(channel) = Some(spec);
            continue;
        }
        let Some(spec) = plan.channel(channel) else {
            continue;
        };
        for key in FaultSpec::KEYS {
            if let Some(detail) = spec.check_key(channel, key) {
                let name = channel.as_str();
                let at = format!("faults.{name}.{key}");
                return Err(loaded
                    .error_at_key(&at, format!("[faults.{name}]: {detail}"))
                    .into());
            }
        }
    }
    Ok(plan)
}

/// The `--kill` and `--pause` flags, or if none is given the `[[process_faults]]` tables of
/// the scenario file (flags replace the file's list as a whole: which of two schedules the
/// user meant is not for etic to guess). A bad value of the file is reported where it stands.
fn process_faults_over_file(
    kills: &[String],
    pauses: &[String],
    horizon: f64,
    file: Option<&LoadedFile>,
) -> Result<ProcessFaultPlan, ProcessFaultError> {
    let from_flags = !kills.is_empty() || !pauses.is_empty();
    let (Some(loaded), false) = (file, from_flags) else {
        return ProcessFaultPlan::parse(kills, pauses, horizon);
    };
    let listed = &loaded.spec.process_faults;
    for (i, f) in listed.iter().enumerate() {
        if !(f.at.is_finite() && (0.0..horizon).contains(&f.at)) {
            return Err(loaded
                .error_at_key(
                    &format!("process_faults.{i}.at"),
                    format!(
                        "at must be a model time in [0, {}) (the horizon), got {}",
                        short(horizon),
                        short(f.at)
                    ),
                )
                .into());
        }
        if let ProcessAction::Pause { duration } = f.action {
            if !(duration.is_finite() && duration > 0.0) {
                return Err(loaded
                    .error_at_key(
                        &format!("process_faults.{i}.duration"),
                        format!(
                            "duration must be a positive finite number of model seconds, got {}",
                            short(duration)
                        ),
                    )
                    .into());
            }
        }
    }
    ProcessFaultPlan::in_time_order(listed.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve_file(text: &str, flags: &[&str]) -> Result<ResolvedRun, FromFlagsError> {
        let dir = tempfile::Builder::new()
            .prefix("etic-spec-")
            .tempdir()
            .unwrap();
        let path = dir.path().join("spec.toml");
        std::fs::write(&path, text).unwrap();
        let path = path.display().to_string();
        let mut args = vec!["--spec", path.as_str()];
        args.extend_from_slice(flags);
        ResolvedRun::from_flags(&args)
    }

    #[test]
    fn a_written_spec_loads_back_to_the_same_run() {
        let text = "[plant]\nmodel = \"linear\"\na = [[0.0, 1.0], [-1.0, 0.0]]\n\
                    c = [[-0.5, { amplitude = 0.1, omega = 2.0 }], [0.0, -0.5]]\n\
                    [trigger]\nkind = \"etm3\"\n[simulation]\nx0 = [1.0, 0.0]\nhorizon = 4.0\n\
                    [run]\nspeed = 7.0\nstall_timeout = 0.7\n\
                    [faults.snapshot]\ndrop = 0.1\nreorder = 0.2\n\
                    [[process_faults]]\nrole = \"trigger\"\nat = 2.0\nkind = \"pause\"\nduration = 0.1\n";
        let first = resolve_file(text, &["--tau", "0.03", "--kill", "plant@1"]).unwrap();
        let spec = first.spec();
        assert_eq!(spec.trigger.delta, Some(0.015));
        assert_eq!(
            spec.process_faults.len(),
            1,
            "flags replace the file's process faults"
        );
        let again = resolve_file(&spec.to_toml(), &[]).unwrap();
        assert_eq!(
            again,
            ResolvedRun {
                run_id_given: true,
                sample_interval_given: true,
                ..first
            }
        );
        assert_eq!(again.spec().fingerprint(), spec.fingerprint());
    }

    #[test]
    fn a_process_fault_of_the_file_may_name_a_replica() {
        let text = "[run]\nreplicas = 2\n[[process_faults]]\nrole = \"trigger\"\nreplica = 1\n\
                    at = 2.0\nkind = \"kill\"\n";
        let run = resolve_file(text, &[]).unwrap();
        assert_eq!(
            run.process_faults.faults[0].to_string(),
            "--kill trigger.1@2"
        );
        // Written back with its replica, and loaded back the same.
        let again = resolve_file(&run.spec().to_toml(), &[]).unwrap();
        assert_eq!(again.process_faults, run.process_faults);
        let one = resolve_file(&text.replace("replicas = 2", "replicas = 1"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            one.contains("names trigger.1, but the run has 1 replica"),
            "{one}"
        );
        let one_plant = text
            .replace("\"trigger\"", "\"plant\"")
            .replace("replicas = 2", "replicas = 2\nplant_replicas = 1");
        let plant = resolve_file(&one_plant, &[]).unwrap_err().to_string();
        assert!(
            plant.contains(
                "names plant.1, but the run has 1 replica(s) of the plant (--plant-replicas)"
            ),
            "{plant}"
        );
        let shadowed = text.replace("\"trigger\"", "\"plant\"");
        let run = resolve_file(&shadowed, &[]).unwrap();
        assert_eq!(run.process_faults.faults[0].to_string(), "--kill plant.1@2");
    }

    #[test]
    fn realtime_comes_from_the_file_unless_a_flag_says_otherwise_and_is_written_back() {
        let on = resolve_file("[run]\nrealtime = true\n", &[]).unwrap();
        assert!(on.settings.realtime);
        assert!(on.spec().to_toml().contains("realtime = true"));
        let again = resolve_file(&on.spec().to_toml(), &[]).unwrap();
        assert!(again.settings.realtime);
        let overridden = resolve_file("[run]\nrealtime = true\n", &["--realtime=false"]).unwrap();
        assert!(!overridden.settings.realtime);
        // Off, it is left out of the written spec, which reads as the specs before it.
        assert!(!overridden.spec().to_toml().contains("realtime"));
        let spinning = resolve_file("[run]\nrealtime = true\nwait = \"spin\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            spinning.contains("--realtime with --wait spin"),
            "{spinning}"
        );
    }

    #[test]
    fn a_bad_value_of_the_file_is_placed_where_it_stands() {
        for (text, expected) in [
            (
                "[faults.impulse]\ndrop = 1.5\n",
                ":2:8: [faults.impulse]: drop=1.5: expected a probability",
            ),
            (
                "[faults.state]\nreorder = 0.5\n",
                ":2:11: [faults.state]: reorder applies to",
            ),
            (
                "[faults.impulse]\nspeed = 1.0\n",
                ":2:1: unknown field `speed`",
            ),
            (
                "[[process_faults]]\nrole = \"plant\"\nat = 20.0\nkind = \"kill\"\n",
                ":3:6: at must be a model time in [0, 10)",
            ),
            (
                "[[process_faults]]\nrole = \"plant\"\nat = 2.0\nkind = \"pause\"\n",
                "a pause needs a duration",
            ),
            (
                "[[process_faults]]\nrole = \"motor\"\nat = 2.0\nkind = \"kill\"\n",
                ":2:8: unknown process \"motor\", expected plant, trigger, actuator, bridge.plant",
            ),
            (
                "[run]\nstall_timeout = 0.1\n",
                ":2:17: stall-timeout 0.1: expected at least 0.5 s",
            ),
            (
                "[plant]\nmodel = \"cubic\"\nradius = 2.0\nrate = 1.0\n",
                ":4:8: rate does not apply to the cubic plant",
            ),
        ] {
            let e = resolve_file(text, &[]).unwrap_err().to_string();
            assert!(e.contains(expected), "{text:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        // A flag for the channel replaces the file's table, bad value and all.
        assert!(resolve_file(
            "[faults.impulse]\ndrop = 1.5\n",
            &["--fault", "impulse:drop=0.5"]
        )
        .is_ok());
    }
}
