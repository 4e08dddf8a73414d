//! Process faults of `etic run`: `--kill ROLE@T` (SIGKILL at model time T, then a restart) and
//! `--pause ROLE@T:D` (SIGSTOP for D of model time, then SIGCONT), on a role or, across hosts, on
//! a host's bridge; parsed and checked here, carried out by the launcher.

use crate::quote::excerpt;
use crate::role::{HostSide, Role};
use etic_model::short_number::{exact, short};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The process-fault flags of `etic run` (and of `etic scenario show`, which prints them).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ProcessFaultArgs {
    /// Kill a process at model time T [model s] with SIGKILL, repeatable; the launcher restarts
    /// it at once and it resumes from its journal: the plant integrates on from the state after
    /// its last impulse, the trigger keeps its event numbers and awaits the impulse in flight,
    /// the actuator loses the snapshots it held. ROLE is plant, trigger or actuator; with
    /// `--replicas 2`, trigger.I or actuator.I names one replica (trigger alone is trigger.0),
    /// with `--plant-replicas 2` plant.I; with `--hosts`, bridge.plant is the plant's host's
    /// bridge (started again, it takes the run up where the other left off).
    #[arg(long, value_name = "ROLE@T")]
    pub kill: Vec<String>,
    /// Stop a process at model time T with SIGSTOP for D of model time, then SIGCONT [model s],
    /// repeatable; e.g. --pause actuator@2.5:0.1, or --pause trigger.1@2.5:0.1 for one replica;
    /// with `--hosts`, bridge.plant or bridge.control (the network hop held up).
    #[arg(long, value_name = "ROLE@T:D")]
    pub pause: Vec<String>,
}

/// What the launcher does to a process.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ProcessAction {
    /// SIGKILL, then start the role again; it resumes from its journal.
    Kill,
    /// SIGSTOP, then SIGCONT after `duration` of model time.
    Pause {
        /// How long the process stays stopped [model s].
        duration: f64,
    },
}

/// The process a fault hits: (a replica of) one of the loop's roles or, in a run across hosts,
/// the bridge of one host. Written `plant`, `trigger`, `actuator`, `bridge.plant` or
/// `bridge.control`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum FaultProcess {
    /// A role's process.
    Role(Role),
    /// The bridge of the host on this side.
    Bridge(HostSide),
}

impl FaultProcess {
    /// Every name, as a message lists them.
    const NAMES: &'static str = "plant, trigger, actuator, bridge.plant or bridge.control";

    /// Its name: the role's, or `bridge.plant`, `bridge.control`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Role(role) => role.as_str(),
            Self::Bridge(HostSide::Plant) => "bridge.plant",
            Self::Bridge(HostSide::Control) => "bridge.control",
        }
    }

    /// The role it is, if it is one.
    pub fn role(self) -> Option<Role> {
        match self {
            Self::Role(role) => Some(role),
            Self::Bridge(_) => None,
        }
    }

    fn named(name: &str) -> Option<Self> {
        Role::ALL
            .into_iter()
            .map(Self::Role)
            .chain(HostSide::BOTH.map(Self::Bridge))
            .find(|p| p.as_str() == name)
    }
}

impl TryFrom<String> for FaultProcess {
    type Error = String;
    fn try_from(name: String) -> Result<Self, Self::Error> {
        Self::named(&name).ok_or_else(|| {
            format!(
                "unknown process {:?}, expected {}",
                excerpt(&name),
                Self::NAMES
            )
        })
    }
}

impl From<FaultProcess> for String {
    fn from(p: FaultProcess) -> Self {
        p.as_str().to_string()
    }
}

/// One scheduled process fault; in a run spec a `[[process_faults]]` table
/// `{ role, at, kind = "kill" }` or `{ role, at, kind = "pause", duration }`, with `replica = I`
/// to name one replica of a replicated role (`role = "bridge.plant"` for a host's bridge).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ProcessFaultTable", into = "ProcessFaultTable")]
pub struct ProcessFault {
    /// The process it hits.
    pub process: FaultProcess,
    /// Which replica of the role (`trigger.1`); `None` names replica 0, the only one without
    /// `--replicas`.
    pub replica: Option<u32>,
    /// Model time it happens [model s].
    pub at: f64,
    /// What happens.
    pub action: ProcessAction,
}

/// What a process fault does, as its table names it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ProcessFaultKind {
    Kill,
    Pause,
}

/// A process fault as written: flat, so that an unknown key is refused (serde cannot refuse
/// unknown keys beside a flattened enum).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProcessFaultTable {
    role: FaultProcess,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    replica: Option<u32>,
    at: f64,
    kind: ProcessFaultKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    duration: Option<f64>,
}

impl TryFrom<ProcessFaultTable> for ProcessFault {
    type Error = &'static str;
    fn try_from(t: ProcessFaultTable) -> Result<Self, Self::Error> {
        let action = match (t.kind, t.duration) {
            (ProcessFaultKind::Kill, None) => ProcessAction::Kill,
            (ProcessFaultKind::Pause, Some(duration)) => ProcessAction::Pause { duration },
            (ProcessFaultKind::Kill, Some(_)) => {
                return Err("a kill has no duration (a pause has: kind = \"pause\")")
            }
            (ProcessFaultKind::Pause, None) => return Err("a pause needs a duration [model s]"),
        };
        if t.replica.is_some() && t.role.role().is_none() {
            return Err("a bridge has no replicas (leave out replica)");
        }
        Ok(Self {
            process: t.role,
            replica: t.replica,
            at: t.at,
            action,
        })
    }
}

impl From<ProcessFault> for ProcessFaultTable {
    fn from(f: ProcessFault) -> Self {
        let (kind, duration) = match f.action {
            ProcessAction::Kill => (ProcessFaultKind::Kill, None),
            ProcessAction::Pause { duration } => (ProcessFaultKind::Pause, Some(duration)),
        };
        Self {
            role: f.process,
            replica: f.replica,
            at: f.at,
            kind,
            duration,
        }
    }
}

impl ProcessFault {
    /// The process it names, as typed: `trigger`, or `trigger.1` for one replica.
    pub fn target(&self) -> String {
        match self.replica {
            Some(i) => format!("{}.{i}", self.process.as_str()),
            None => self.process.as_str().to_string(),
        }
    }

    /// The replica it hits: the one named, else replica 0.
    pub fn replica_index(&self) -> u32 {
        self.replica.unwrap_or(0)
    }
}

impl fmt::Display for ProcessFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.action {
            // As typed, every digit kept: a fault is named as the flag that makes it.
            ProcessAction::Kill => write!(f, "--kill {}@{}", self.target(), exact(self.at)),
            ProcessAction::Pause { duration } => write!(
                f,
                "--pause {}@{}:{}",
                self.target(),
                exact(self.at),
                exact(duration)
            ),
        }
    }
}

/// Why a process fault was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProcessFaultError {
    /// Not `ROLE@T` (or `ROLE@T:D`).
    #[error("--{flag} {:?}: expected {expected}", excerpt(.text))]
    Syntax {
        /// `kill` or `pause`.
        flag: &'static str,
        /// What was typed.
        text: String,
        /// The expected form.
        expected: &'static str,
    },
    /// Not one of the three roles, nor a host's bridge.
    #[error("--{flag} {:?}: unknown process {:?}, expected {}", excerpt(.text), excerpt(.role), FaultProcess::NAMES)]
    UnknownRole {
        /// `kill` or `pause`.
        flag: &'static str,
        /// What was typed.
        text: String,
        /// The process given.
        role: String,
    },
    /// A replica index that is not a number, or one given to the plant.
    #[error("--{flag} {:?}: {:?} is no replica index; expected ROLE or ROLE.I with I a replica (trigger.1, actuator.0, plant.1)", excerpt(.text), excerpt(.replica))]
    BadReplica {
        /// `kill` or `pause`.
        flag: &'static str,
        /// What was typed.
        text: String,
        /// The index given.
        replica: String,
    },
    /// A replica past the run's `--replicas` (`--plant-replicas` for the plant).
    #[error("{fault} names {target}, but the run has {replicas} replica(s) of the {role} (--{flag}): use an index below {replicas}")]
    NoSuchReplica {
        /// The fault as typed back.
        fault: String,
        /// The process it names.
        target: String,
        /// The run's replicas of the role.
        replicas: u32,
        /// The role.
        role: &'static str,
        /// The flag that sets them.
        flag: &'static str,
    },
    /// The time is not inside the run.
    #[error(
        "--{flag} {:?}: the time must be a number in [0, {}) (the horizon), got {}",
        excerpt(.text),
        short(*.horizon),
        short(*.value)
    )]
    TimeOutside {
        /// `kill` or `pause`.
        flag: &'static str,
        /// What was typed.
        text: String,
        /// The value.
        value: f64,
        /// The run's horizon.
        horizon: f64,
    },
    /// The pause duration is not positive.
    #[error("--pause {:?}: the duration must be a positive finite number of model seconds, got {}", excerpt(.text), short(*.value))]
    BadDuration {
        /// What was typed.
        text: String,
        /// The value.
        value: f64,
    },
    /// A `[[process_faults]]` table of the scenario file is wrong where it stands.
    #[error(transparent)]
    File(#[from] crate::file_error::ScenarioFileError),
    /// Two faults hit the same process at overlapping times.
    #[error("{first} and {second} hit the {role} at overlapping times; give them further apart")]
    Overlap {
        /// The earlier fault.
        first: String,
        /// The later one.
        second: String,
        /// The process.
        role: String,
    },
}

/// The process faults of a run, in time order.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ProcessFaultPlan {
    /// Every fault, sorted by time.
    pub faults: Vec<ProcessFault>,
}

/// Least model time between two faults on one process: a restarted process needs a moment to
/// rejoin before it can be hit again.
const MIN_SPACING: f64 = 1e-3;

/// `ROLE`, `ROLE.I` or `bridge.SIDE`: the process, and the replica if one is named.
fn parse_target(
    flag: &'static str,
    text: &str,
    target: &str,
) -> Result<(FaultProcess, Option<u32>), ProcessFaultError> {
    if let Some(bridge) = FaultProcess::named(target).filter(|p| p.role().is_none()) {
        return Ok((bridge, None));
    }
    let (role, replica) = match target.split_once('.') {
        Some((role, replica)) => (role, Some(replica)),
        None => (target, None),
    };
    let role = Role::ALL
        .into_iter()
        .find(|r| r.as_str() == role)
        .map(FaultProcess::Role)
        .ok_or_else(|| ProcessFaultError::UnknownRole {
            flag,
            text: text.to_string(),
            // The process as typed (`bridge.x`, `motor.1`), not the part before its dot.
            role: target.to_string(),
        })?;
    let Some(replica) = replica else {
        return Ok((role, None));
    };
    match replica.parse::<u32>() {
        Ok(i) if replica == i.to_string() => Ok((role, Some(i))),
        _ => Err(ProcessFaultError::BadReplica {
            flag,
            text: text.to_string(),
            replica: replica.to_string(),
        }),
    }
}

fn parse_number(text: &str) -> Option<f64> {
    text.trim().parse::<f64>().ok()
}

impl ProcessFaultPlan {
    /// Parses `--kill` and `--pause` values for a run of `horizon` model seconds.
    pub fn parse(
        kills: &[String],
        pauses: &[String],
        horizon: f64,
    ) -> Result<Self, ProcessFaultError> {
        let mut faults = Vec::new();
        let in_run = |flag: &'static str, text: &str, value: f64| {
            if value.is_finite() && (0.0..horizon).contains(&value) {
                Ok(value)
            } else {
                Err(ProcessFaultError::TimeOutside {
                    flag,
                    text: text.to_string(),
                    value,
                    horizon,
                })
            }
        };
        for text in kills {
            let syntax = || ProcessFaultError::Syntax {
                flag: "kill",
                text: text.clone(),
                expected: "ROLE@T, e.g. actuator@2.5",
            };
            let (role, at) = text.split_once('@').ok_or_else(syntax)?;
            let (process, replica) = parse_target("kill", text, role.trim())?;
            let at = in_run("kill", text, parse_number(at).ok_or_else(syntax)?)?;
            faults.push(ProcessFault {
                process,
                replica,
                at,
                action: ProcessAction::Kill,
            });
        }
        for text in pauses {
            let syntax = || ProcessFaultError::Syntax {
                flag: "pause",
                text: text.clone(),
                expected: "ROLE@T:D, e.g. trigger@2.5:0.2",
            };
            let (role, rest) = text.split_once('@').ok_or_else(syntax)?;
            let (process, replica) = parse_target("pause", text, role.trim())?;
            let (at, duration) = rest.split_once(':').ok_or_else(syntax)?;
            let at = in_run("pause", text, parse_number(at).ok_or_else(syntax)?)?;
            let duration = parse_number(duration).ok_or_else(syntax)?;
            if !(duration.is_finite() && duration > 0.0) {
                return Err(ProcessFaultError::BadDuration {
                    text: text.clone(),
                    value: duration,
                });
            }
            faults.push(ProcessFault {
                process,
                replica,
                at,
                action: ProcessAction::Pause { duration },
            });
        }
        Self::in_time_order(faults)
    }

    /// `faults` sorted by time, refused if two hit one process at overlapping times.
    pub fn in_time_order(mut faults: Vec<ProcessFault>) -> Result<Self, ProcessFaultError> {
        faults.sort_by(|a, b| a.at.total_cmp(&b.at));
        for (i, first) in faults.iter().enumerate() {
            let busy_until = first.at
                + match first.action {
                    ProcessAction::Kill => MIN_SPACING,
                    ProcessAction::Pause { duration } => duration + MIN_SPACING,
                };
            if let Some(second) = faults[i + 1..].iter().find(|f| {
                (f.process, f.replica_index()) == (first.process, first.replica_index())
                    && f.at < busy_until
            }) {
                return Err(ProcessFaultError::Overlap {
                    first: first.to_string(),
                    second: second.to_string(),
                    role: first.target(),
                });
            }
        }
        Ok(Self { faults })
    }

    /// Refuses a fault that names a replica the run does not have.
    /// `replicas_of` gives the run's replicas of a role (`RunSettings::replicas_of`).
    pub fn check_replicas(
        &self,
        replicas_of: impl Fn(Role) -> u32,
    ) -> Result<(), ProcessFaultError> {
        let beyond = self.faults.iter().find_map(|f| {
            let role = f.process.role()?;
            (f.replica_index() >= replicas_of(role)).then_some((f, role))
        });
        match beyond {
            Some((f, role)) => Err(ProcessFaultError::NoSuchReplica {
                fault: f.to_string(),
                target: f.target(),
                replicas: replicas_of(role),
                role: role.as_str(),
                flag: match role {
                    Role::Plant => "plant-replicas",
                    Role::Trigger | Role::Actuator => "replicas",
                },
            }),
            None => Ok(()),
        }
    }

    /// No process faults.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Model time the run is stretched by: every pause holds up the loop at most its duration.
    pub fn total_pause(&self) -> f64 {
        self.faults
            .iter()
            .map(|f| match f.action {
                ProcessAction::Kill => 0.0,
                ProcessAction::Pause { duration } => duration,
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn kills_and_pauses_parse_into_time_order() {
        let plan = ProcessFaultPlan::parse(
            &strings(&["actuator@2.5", "plant@1"]),
            &strings(&["trigger@0.5:0.2"]),
            10.0,
        )
        .unwrap();
        let got: Vec<String> = plan.faults.iter().map(|f| f.to_string()).collect();
        assert_eq!(
            got,
            [
                "--pause trigger@0.5:0.2",
                "--kill plant@1",
                "--kill actuator@2.5"
            ]
        );
        assert_eq!(plan.total_pause(), 0.2);
    }

    #[test]
    fn bad_values_are_named() {
        let err = |k: &[&str], p: &[&str]| {
            ProcessFaultPlan::parse(&strings(k), &strings(p), 10.0)
                .unwrap_err()
                .to_string()
        };
        assert!(err(&["actuator"], &[]).contains("expected ROLE@T"));
        assert!(err(&["motor@1"], &[]).contains("unknown process \"motor\""));
        assert!(err(&["plant@12"], &[]).contains("[0, 10)"));
        assert!(err(&["plant@nan"], &[]).contains("got NaN"));
        assert!(err(&[], &["plant@1"]).contains("expected ROLE@T:D"));
        assert!(err(&[], &["plant@1:0"]).contains("positive"));
        assert!(err(&["plant@1.1"], &["plant@1:0.5"]).contains("overlapping"));
    }

    #[test]
    fn faults_on_different_processes_may_overlap() {
        let plan = ProcessFaultPlan::parse(
            &strings(&["actuator@1.1"]),
            &strings(&["plant@1:0.5"]),
            10.0,
        )
        .unwrap();
        assert_eq!(plan.faults.len(), 2);
    }

    #[test]
    fn a_fault_may_name_one_replica() {
        let plan = ProcessFaultPlan::parse(
            &strings(&["trigger.1@1", "actuator.0@1"]),
            &strings(&["trigger.0@1:0.5"]),
            10.0,
        )
        .unwrap();
        let got: Vec<String> = plan.faults.iter().map(|f| f.to_string()).collect();
        assert_eq!(
            got,
            [
                "--kill trigger.1@1",
                "--kill actuator.0@1",
                "--pause trigger.0@1:0.5"
            ]
        );
        assert_eq!(plan.check_replicas(|_| 2), Ok(()));
        let e = plan.check_replicas(|_| 1).unwrap_err().to_string();
        assert!(
            e.contains("names trigger.1, but the run has 1 replica"),
            "{e}"
        );
        // `trigger` is replica 0: the same process as `trigger.0`.
        let e = ProcessFaultPlan::parse(
            &strings(&["trigger@1.2"]),
            &strings(&["trigger.0@1:0.5"]),
            10.0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("overlapping"), "{e}");
        let err = |k: &str| {
            ProcessFaultPlan::parse(&strings(&[k]), &[], 10.0)
                .unwrap_err()
                .to_string()
        };
        assert!(ProcessFaultPlan::parse(&strings(&["plant.1@1"]), &[], 10.0).is_ok());
        assert!(err("trigger.x@1").contains("\"x\" is no replica index"));
        assert!(err("trigger.01@1").contains("is no replica index"));
        assert!(err("motor.1@1").contains("unknown process \"motor.1\""));
    }

    #[test]
    fn a_fault_may_name_a_hosts_bridge() {
        let plan = ProcessFaultPlan::parse(
            &strings(&["bridge.plant@1"]),
            &strings(&["bridge.control@1:0.5"]),
            10.0,
        )
        .unwrap();
        let got: Vec<(FaultProcess, String)> = plan
            .faults
            .iter()
            .map(|f| (f.process, f.to_string()))
            .collect();
        assert_eq!(
            got,
            [
                (
                    FaultProcess::Bridge(HostSide::Plant),
                    "--kill bridge.plant@1".to_string()
                ),
                (
                    FaultProcess::Bridge(HostSide::Control),
                    "--pause bridge.control@1:0.5".to_string()
                )
            ]
        );
        // A bridge is no role: no replicas to check, and none to name.
        assert_eq!(plan.check_replicas(|_| 1), Ok(()));
        let e = ProcessFaultPlan::parse(&strings(&["bridge.trigger@1"]), &[], 10.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown process \"bridge.trigger\"")
                && e.contains("bridge.plant or bridge.control"),
            "{e}"
        );
        // As a run spec writes it, and back.
        #[derive(Deserialize, Serialize)]
        struct Spec {
            process_faults: Vec<ProcessFault>,
        }
        let spec: Spec = toml::from_str(
            "[[process_faults]]\nrole = \"bridge.plant\"\nat = 1.0\nkind = \"kill\"\n",
        )
        .unwrap();
        assert_eq!(spec.process_faults, [plan.faults[0]]);
        let text = toml::to_string(&spec).unwrap();
        assert!(text.contains("role = \"bridge.plant\""), "{text}");
        let bad = |table: &str| {
            toml::from_str::<Spec>(&format!("[[process_faults]]\n{table}"))
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default()
        };
        assert!(
            bad("role = \"bridge.plant\"\nreplica = 1\nat = 1.0\nkind = \"kill\"\n")
                .contains("a bridge has no replicas")
        );
        assert!(bad("role = \"bridge\"\nat = 1.0\nkind = \"kill\"\n")
            .contains("expected plant, trigger, actuator, bridge.plant or bridge.control"));
    }
}
