//! The life of one role's process, written once: the trait the plant, trigger and actuator
//! adapters implement (open on a node, run the loop, finish), and the driver that creates the
//! node, starts the janitor and turns how the role ended into its report.
//!
//! In the spirit of copper's task trait: the adapter owns its ports and its part of the report;
//! the driver owns what every role does around it, so no adapter repeats the early returns or
//! the report's assembly.

use crate::error::RoleError;
use crate::report::{NamedHistograms, ProcessReport, ProcessStatus};
use etic_common::ipc::ports::{create_node, remove_dead_nodes, Janitor, LoopService};
use etic_common::ipc::run::RunContext;
use etic_spec::faults::FaultRecord;
use etic_spec::role::Role;
use iceoryx2::prelude::Node;

/// What a role's process hands back: its report (with its part `P`), its histograms, and the
/// error that ended the run early, if one did (`role_main` prints it and chooses the exit code).
pub type RoleRun<P> = (ProcessReport<P>, NamedHistograms, Option<RoleError>);

/// One role's process over the service type `S`, borrowing the run's context for `'a`.
pub trait RoleProcess<'a, S: LoopService>: Sized {
    /// Which role it is (names its node and its report).
    const ROLE: Role;
    /// What it is built from besides the run: the plant model, or nothing.
    type Model;
    /// Its figures in the report: a type of the role's own crate.
    type Part: serde::Serialize;

    /// Opens its ports on `node` and gets ready to loop: `None` when a stop was requested before
    /// it was (the report then says interrupted, with no part).
    fn open(
        ctx: &'a RunContext,
        node: Node<S>,
        model: Self::Model,
    ) -> Result<Option<Self>, RoleError>;

    /// Runs the loop until the run ends, a stop is requested, or it fails.
    fn run(&mut self) -> Result<ProcessStatus, RoleError>;

    /// Told, before [`RoleProcess::finish`], that the loop failed: a role whose end marker tells
    /// its peers that the run ended leaves it out, so that they do not take a failed run for a
    /// completed one.
    fn loop_failed(&mut self) {}

    /// Winds down after the loop however it ended (end markers out, peers given the time to read
    /// them), and gives what goes into the report. Takes `&mut self`: the ports stay open until
    /// the janitor has stopped.
    fn finish(&mut self) -> Finished<Self::Part>;
}

/// What a role reports once its loop is over.
#[derive(Debug)]
pub struct Finished<P> {
    /// Its figures.
    pub part: P,
    /// The faults it injected on the channel it sends on.
    pub faults: Vec<FaultRecord>,
    /// Its histograms.
    pub histograms: NamedHistograms,
}

/// Runs role `R` over `S`: creates its node, opens it, runs and finishes it with the janitor
/// cleaning up after dead peers, and assembles what it reports.
pub fn run_role<'a, S: LoopService, R: RoleProcess<'a, S>>(
    ctx: &'a RunContext,
    model: R::Model,
) -> RoleRun<R::Part> {
    let mut report = ProcessReport::new(R::ROLE);
    // A role restarted after a kill takes the place of its dead self, whose ports still count
    // against each service's limits until they are removed. The janitor would, but it runs at
    // idle priority and a busy machine starves it (seen: a restarted actuator refused with
    // ExceedsMaxSupportedPublishers beside two CPU hogs), so the dead go before the ports open.
    remove_dead_nodes::<S>(&ctx.config);
    let opened = create_node::<S>(ctx, &ctx.node_name(R::ROLE))
        .map_err(RoleError::from)
        .and_then(|node| R::open(ctx, node, model));
    let mut role = match opened {
        Ok(Some(role)) => role,
        Ok(None) => {
            report.status = ProcessStatus::Interrupted;
            return (report, Vec::new(), None);
        }
        Err(e) => {
            let error = the_stops_doing(&mut report, e);
            return (report, Vec::new(), error);
        }
    };
    // Declared after the role, so it stops before the role's ports close.
    let _janitor = Janitor::start::<S>(ctx);
    let outcome = role.run();
    if outcome.is_err() {
        role.loop_failed();
    }
    let error = report
        .settle(outcome)
        .and_then(|e| the_stops_doing(&mut report, e));
    let finished = role.finish();
    report.part = Some(finished.part);
    report.faults = finished.faults;
    (report, finished.histograms, error)
}

/// `error`, unless a stop was requested when it came: then it is the stop's doing (iceoryx2 gives
/// up opening a service when a signal interrupts it), and the role was interrupted. Judged when
/// the error comes, not once the role has wound down: a stop that arrives later (the launcher
/// stopping the run once a plant of the user's own left after this role refused it) does not
/// hide why this role failed.
fn the_stops_doing<P>(report: &mut ProcessReport<P>, error: RoleError) -> Option<RoleError> {
    if etic_common::ipc::signals::stop_requested() {
        report.status = ProcessStatus::Interrupted;
        return None;
    }
    Some(error)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::PeerError;
    use etic_common::ipc::latency::LatencyHistogram;
    use etic_common::ipc::ports::remove_domain_if_unused;
    use etic_common::ipc::run::random_u64;
    use iceoryx2::prelude::local;

    fn context() -> RunContext {
        RunContext::from_flags(&["--run-id", &format!("role{:016x}", random_u64())]).unwrap()
    }

    /// The fake role's figures.
    #[derive(Debug, serde::Serialize)]
    struct FakePart {
        fired: u64,
    }

    /// How the fake role's `open` goes.
    enum Opening {
        Ready,
        Stopped,
        Refused,
    }

    /// A role whose loop is told how to end, to see what the driver makes of each ending.
    struct FakeRole {
        _node: Node<local::Service>,
        ending: Option<ProcessStatus>,
    }

    impl<'a> RoleProcess<'a, local::Service> for FakeRole {
        const ROLE: Role = Role::Actuator;
        type Model = (Opening, Option<ProcessStatus>);
        type Part = FakePart;

        fn open(
            _: &'a RunContext,
            node: Node<local::Service>,
            (opening, ending): Self::Model,
        ) -> Result<Option<Self>, RoleError> {
            match opening {
                Opening::Ready => Ok(Some(Self {
                    _node: node,
                    ending,
                })),
                Opening::Stopped => Ok(None),
                Opening::Refused => Err(PeerError::Silent { silent_s: 1.0 }.into()),
            }
        }

        fn run(&mut self) -> Result<ProcessStatus, RoleError> {
            self.ending
                .clone()
                .ok_or_else(|| PeerError::Silent { silent_s: 2.0 }.into())
        }

        fn finish(&mut self) -> Finished<FakePart> {
            Finished {
                part: FakePart { fired: 7 },
                faults: Vec::new(),
                histograms: vec![("snapshot", LatencyHistogram::new(), 1000.0)],
            }
        }
    }

    fn run(model: (Opening, Option<ProcessStatus>)) -> RoleRun<FakePart> {
        let ctx = context();
        let ran = run_role::<local::Service, FakeRole>(&ctx, model);
        remove_domain_if_unused::<local::Service>(&ctx);
        ran
    }

    #[test]
    fn a_role_that_ran_reports_its_status_part_and_histograms() {
        let (report, histograms, error) = run((Opening::Ready, Some(ProcessStatus::Interrupted)));
        assert!(error.is_none());
        assert_eq!(report.role, Role::Actuator);
        assert_eq!(report.status, ProcessStatus::Interrupted);
        assert_eq!(report.part.map(|p| p.fired), Some(7));
        assert_eq!(histograms.len(), 1);
    }

    #[test]
    fn a_loop_that_failed_still_reports_its_part_and_hands_back_the_error() {
        let (report, histograms, error) = run((Opening::Ready, None));
        let error = error.expect("the loop's error");
        assert!(error.to_string().contains("2.0 s"), "{error}");
        assert!(report.part.is_some());
        assert_eq!(histograms.len(), 1);
    }

    #[test]
    fn a_role_that_did_not_open_reports_no_part() {
        let (report, histograms, error) = run((Opening::Stopped, None));
        assert!(error.is_none());
        assert_eq!(report.status, ProcessStatus::Interrupted);
        assert!(report.part.is_none() && histograms.is_empty());

        let (report, histograms, error) = run((Opening::Refused, None));
        assert!(error
            .expect("the open's error")
            .to_string()
            .contains("1.0 s"));
        assert!(report.part.is_none() && histograms.is_empty());
    }
}
