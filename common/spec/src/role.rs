//! The three roles of the loop, by name: what a process is, what a process fault hits.

/// The three roles of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Integrates the plant and applies impulses.
    Plant,
    /// Watches V against the line and publishes snapshots.
    Trigger,
    /// Buffers snapshots and fires impulses.
    Actuator,
}

impl Role {
    /// All roles, in launch order.
    pub const ALL: [Role; 3] = [Role::Plant, Role::Trigger, Role::Actuator];

    /// The role's name, which is also its binary's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::Trigger => "trigger",
            Self::Actuator => "actuator",
        }
    }
}

/// Which host of a networked run a process stands on.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum HostSide {
    /// The plant's host: its clock is the run's reference.
    Plant,
    /// The other host: the trigger's and the actuator's, or the one of them the split does not
    /// put beside the plant.
    Control,
}

impl HostSide {
    /// Both sides, the plant's first.
    pub const BOTH: [HostSide; 2] = [HostSide::Plant, HostSide::Control];

    /// The side's name on command lines (`--side`) and in process names (`bridge.plant`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::Control => "control",
        }
    }

    /// The host, as a sentence names it.
    pub fn host_name(self) -> &'static str {
        match self {
            Self::Plant => "plant's",
            Self::Control => "control",
        }
    }

    /// The other host.
    pub fn other(self) -> Self {
        match self {
            Self::Plant => Self::Control,
            Self::Control => Self::Plant,
        }
    }
}
