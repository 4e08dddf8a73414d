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
