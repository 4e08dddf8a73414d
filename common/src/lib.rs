//! The transport of an etic run, above its description and below the roles: wire types, ports
//! over iceoryx2, the model clock, journals, histograms, the run context (`ipc`), the one-line
//! error chains users read (`causes`), the writing of reports to stdout (`report_out`) and the
//! link secret of a run across hosts (`secret`). The mathematics is `etic-model`, the
//! description of a run `etic-spec`; both are named by their own crates, not through this one.

pub mod causes;
pub mod ipc;
pub mod report_out;
pub mod secret;
pub mod stderr_line;
