//! What a process needs to take part in a run over iceoryx2: the configuration that isolates the
//! run, the service and node names, and the scenario fingerprint that refuses a process started
//! with a different scenario. The run settings themselves are `etic_spec::settings`, re-exported
//! here.

pub use etic_spec::settings::*;

pub use super::root::{iceoryx2_root, PrivateRootError};
use etic_spec::role::Role;
use etic_spec::run_spec::RunSpec;
use etic_spec::scenario::Scenario;
use iceoryx2::prelude::*;

/// Channel carrying state samples from the plant to the trigger.
pub const STATE_CHANNEL: &str = "state";
/// Channel carrying controller snapshots from the trigger to the actuator.
pub const SNAPSHOT_CHANNEL: &str = "snapshot";
/// Channel carrying impulses from the actuator to the plant.
pub const IMPULSE_CHANNEL: &str = "impulse";

/// Everything about a run that its processes agree on.
#[derive(Debug, Clone)]
pub struct RunContext {
    /// Validated run settings.
    pub settings: RunSettings,
    /// The scenario.
    pub scenario: Scenario,
    /// iceoryx2 configuration with the run's prefix and this user's private root
    /// ([`super::root::iceoryx2_root`]).
    pub config: Config,
    /// The run's whole description ([`RunSpec::fingerprint`]); processes must agree on it to join.
    pub fingerprint: String,
    /// Message faults, injected by each channel's sender.
    pub faults: etic_spec::faults::FaultPlan,
    /// Process faults (the launcher carries them out; the roles only agree on them).
    pub process_faults: etic_spec::process_faults::ProcessFaultPlan,
    /// This process's journal (not part of what processes agree on).
    pub journal: Option<super::journal::JournalTarget>,
    /// Which replica of its role this process is, from 0 (the plant is always 0; not part of what
    /// processes agree on).
    pub replica: u32,
    /// The host this process stands on when one machine plays several (`--host`): the processes
    /// of one host meet in their own iceoryx2 domain and see none of another's shared memory, as
    /// on separate machines; a bridge carries the channels between them. `None` on a real host.
    pub host: Option<HostTag>,
}

/// The name of a host of a run that one machine plays (`etic run --hosts`): 1 to 8 lowercase
/// letters and digits, so that it fits every shared-memory name and says which side it is.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct HostTag(String);

/// A host tag that is not 1 to 8 lowercase letters and digits.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("host tag {:?}: expected 1 to 8 lowercase letters and digits, e.g. a or plant", etic_spec::quote::excerpt(.0))]
pub struct BadHostTag(pub String);

impl HostTag {
    /// The tag `text`, if it is 1 to 8 lowercase ASCII letters and digits.
    pub fn new(text: &str) -> Result<Self, BadHostTag> {
        let valid = (1..=8).contains(&text.len())
            && text
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit());
        if valid {
            Ok(Self(text.to_string()))
        } else {
            Err(BadHostTag(text.to_string()))
        }
    }

    /// The tag as given.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for HostTag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The prefix of every shared-memory and file name of run `id` (what cleanup checks are made on).
/// A host's domain (`--host`) adds its tag after it, so the run's prefix still covers it.
pub fn resource_prefix(id: &RunId) -> String {
    format!("iox2_etic_{id}_")
}

/// The prefix of the iceoryx2 domain of run `id` on `host`: the run's own without a host.
pub fn domain_prefix(id: &RunId, host: Option<&HostTag>) -> String {
    match host {
        Some(host) => format!("{}h{host}_", resource_prefix(id)),
        None => resource_prefix(id),
    }
}

impl RunContext {
    /// The context of a run; it fails when this user's iceoryx2 root cannot be made private.
    pub fn new(scenario: Scenario, settings: RunSettings) -> Result<Self, PrivateRootError> {
        let mut ctx = Self {
            config: domain_config(&settings.run_id, None)?,
            settings,
            scenario,
            fingerprint: String::new(),
            faults: etic_spec::faults::FaultPlan::default(),
            process_faults: etic_spec::process_faults::ProcessFaultPlan::default(),
            journal: None,
            replica: 0,
            host: None,
        };
        ctx.fingerprint = ctx.spec().fingerprint();
        Ok(ctx)
    }

    /// The same run as a process on `host` sees it: in that host's iceoryx2 domain.
    pub fn on_host(mut self, host: Option<HostTag>) -> Self {
        let root = *self.config.global.root_path();
        self.config = domain_config_in(root, &self.settings.run_id, host.as_ref());
        self.host = host;
        self
    }

    /// The context of a resolved run: its scenario, settings and faults.
    pub fn of(run: etic_spec::resolve::ResolvedRun) -> Result<Self, PrivateRootError> {
        Ok(Self::new(run.scenario, run.settings)?
            .with_faults(run.faults)
            .with_process_faults(run.process_faults))
    }

    /// The context the scenario, run and fault flags `args` (as a role binary takes them) describe,
    /// without the pre-run checks of `etic run`: for tests and tools that make a run by hand.
    pub fn from_flags(args: &[&str]) -> Result<Self, ContextFromFlagsError> {
        Ok(Self::of(etic_spec::resolve::ResolvedRun::from_flags(
            args,
        )?)?)
    }

    /// The same run with message faults; they are part of what processes must agree on.
    pub fn with_faults(mut self, faults: etic_spec::faults::FaultPlan) -> Self {
        self.faults = faults;
        self.fingerprint = self.spec().fingerprint();
        self
    }

    /// The same run with process faults; they too are part of what processes must agree on.
    pub fn with_process_faults(
        mut self,
        faults: etic_spec::process_faults::ProcessFaultPlan,
    ) -> Self {
        self.process_faults = faults;
        self.fingerprint = self.spec().fingerprint();
        self
    }

    /// Whether the faults planned for `channel` are injected on the network hop, by the bridge
    /// of the sending host: in a run across hosts, on a channel that crosses between them.
    pub fn faults_on_network_hop(&self, channel: etic_spec::faults::Channel) -> bool {
        self.settings.hosts
            && self
                .settings
                .split
                .crosses(channel.sender(), channel.receiver())
    }

    /// The faults the role sending on `channel` injects: the plan's, unless they are the
    /// network hop's ([`Self::faults_on_network_hop`]).
    pub fn faults_sent_by_role(
        &self,
        channel: etic_spec::faults::Channel,
    ) -> Option<etic_spec::faults::FaultSpec> {
        if self.faults_on_network_hop(channel) {
            None
        } else {
            self.faults.channel(channel)
        }
    }

    /// The run's description, every default filled in: what the launcher hands its children.
    pub fn spec(&self) -> RunSpec {
        RunSpec::of(
            &self.scenario,
            &self.settings,
            &self.faults,
            &self.process_faults,
        )
    }

    /// The longest wall time [ns] this run may last from its launch before it has hung: the
    /// horizon and the pauses at the run's speed, plus the join timeout, a stall timeout per
    /// restart and a few more, and ten seconds. The launcher gives up on the run after it, and a
    /// message whose clock started longer ago than this is of no live run.
    pub fn longest_run_ns(&self) -> u64 {
        let speed = self.settings.speed;
        let expected_ns = (self.scenario.horizon + self.process_faults.total_pause()) / speed * 1e9;
        let restarts = self.process_faults.faults.len() as u64;
        expected_ns as u64
            + JOIN_TIMEOUT_NS
            + (4 + restarts) * self.settings.stall_timeout_ns
            + 10_000_000_000
    }

    /// The service name of a channel of this run.
    pub fn service_name(&self, channel: &str) -> String {
        format!("etic/{}/{channel}", self.settings.run_id)
    }

    /// The node name of this process, of role `role`, in this run: the replica's index follows a
    /// replicated role's name (`trigger.1`).
    pub fn node_name(&self, role: Role) -> String {
        format!("etic-{}-{}", self.settings.run_id, self.process_name(role))
    }

    /// This process's name in messages and reports: its role, and with replicas its index.
    pub fn process_name(&self, role: Role) -> String {
        self.settings.process_name(role, self.replica)
    }
}

/// Why the context of a run made from flags could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ContextFromFlagsError {
    /// The flags describe no valid run.
    #[error(transparent)]
    Flags(#[from] etic_spec::resolve::FromFlagsError),
    /// This user's iceoryx2 root is not private.
    #[error(transparent)]
    Root(#[from] PrivateRootError),
}

/// iceoryx2's configuration for the domain of run `id` on `host` (see [`domain_prefix`]), in this
/// user's private root: the one configuration every etic process builds its nodes with.
pub fn domain_config(id: &RunId, host: Option<&HostTag>) -> Result<Config, PrivateRootError> {
    let root = super::root::iceoryx2_root_path()?;
    Ok(domain_config_in(root, id, host))
}

fn domain_config_in(root: iceoryx2::prelude::Path, id: &RunId, host: Option<&HostTag>) -> Config {
    let mut config = Config::default();
    config.global.set_root_path(&root);
    // A run id is validated to letters, digits, '-' and '_', a host tag to lowercase letters and
    // digits, all valid in file names.
    if let Ok(prefix) = FileName::new(domain_prefix(id, host).as_bytes()) {
        config.global.prefix = prefix;
    }
    config
}

/// iceoryx2's log messages, passed to stderr with one exception (see [`quiet_transport_logs`]).
struct TransportLog;

impl iceoryx2_log::Log for TransportLog {
    fn log(&self, level: LogLevel, origin: core::fmt::Arguments, message: core::fmt::Arguments) {
        let text = message.to_string();
        if text.starts_with("No config file was loaded") {
            return;
        }
        // Once a stop is requested, iceoryx2 warns of every operation the signal interrupted
        // (measured: "Failed to check if the service ... contains dead nodes"): the stop says it.
        if level <= LogLevel::Warn && super::signals::stop_requested() {
            return;
        }
        // iceoryx2's origins carry the `{:?}` of their arguments, whole configurations among
        // them (5-9 KB a line): the function's name says where, the message says what.
        let origin = origin.to_string();
        let origin = origin
            .split(['(', '<', ' '])
            .next()
            .unwrap_or_default()
            .chars()
            .take(80)
            .collect::<String>();
        let text = text.lines().next().unwrap_or_default();
        let text: String = text.chars().take(300).collect();
        crate::eprintln_whole!("iceoryx2 {level:?} {origin}: {text}");
    }
}

static TRANSPORT_LOG: TransportLog = TransportLog;

/// Routes iceoryx2's warnings and errors to stderr, without its informational messages and
/// without the one warning that does not apply: every etic node is built with the run's own
/// configuration, but cleaning up a dead node whose details are unreadable falls back to
/// iceoryx2's global configuration, which then warns that no config file was found.
pub fn quiet_transport_logs() {
    set_logger(&TRANSPORT_LOG);
    set_log_level(LogLevel::Warn);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replica_is_named_by_its_index_only_when_the_run_has_replicas() {
        let mut one = RunContext::from_flags(&["--run-id", "names1"]).unwrap();
        one.replica = 0;
        assert_eq!(one.node_name(Role::Trigger), "etic-names1-trigger");
        let flags = [
            "--run-id",
            "names2",
            "--replicas",
            "2",
            "--plant-replicas",
            "1",
        ];
        let mut two = RunContext::from_flags(&flags).unwrap();
        two.replica = 1;
        assert_eq!(two.process_name(Role::Actuator), "actuator.1");
        assert_eq!(two.node_name(Role::Trigger), "etic-names2-trigger.1");
        // Told to have one plant, the plant is named alone; by default it has its shadow.
        assert_eq!(two.process_name(Role::Plant), "plant");
        let mut shadowed =
            RunContext::from_flags(&["--run-id", "names3", "--replicas", "2"]).unwrap();
        shadowed.replica = 1;
        assert_eq!(shadowed.process_name(Role::Plant), "plant.1");
        // Replicas are part of what the processes of a run agree on.
        assert_ne!(one.spec().run.replicas, two.spec().run.replicas);
        assert_ne!(
            two.spec().run.plant_replicas,
            shadowed.spec().run.plant_replicas
        );
    }
}
