//! The life of a role's process, above the transport and below the roles: the `RoleProcess`
//! trait the plant, trigger and actuator adapters implement and the driver that runs one
//! (`lifecycle`), the report each process prints (`report`, generic over the role's own part,
//! which the role's crate defines), the role's errors (`error`), and the one `main` of the three
//! binaries (`role_main`: command line, validation, CPU pinning, printing), and the rule of a
//! replicated run that the first copy of each event wins (`first_copy`).

pub mod error;
pub mod first_copy;
pub mod lifecycle;
pub mod report;
pub mod role_main;

pub use error::{give_up_unless_joined, PeerError, PeerPresence, RoleError};
pub use first_copy::FirstCopies;
pub use lifecycle::{run_role, Finished, RoleProcess, RoleRun};
pub use report::{NamedHistograms, ProcessReport, ProcessStatus};
pub use role_main::role_main;
