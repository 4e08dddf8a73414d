//! An observer's end of a channel (a recorder's, a watcher's): a receiver the loop's senders never
//! wait for. What a full tap cannot take is dropped for it alone and counted by the sender.

use super::ports::{
    cause, count_receivers, open_services, reopen, ChannelQos, ConnectError, TransferError,
};
use super::ports::{TransportCause, OBSERVER_PORT, OBSERVER_ROOM, SUMMARY_KEY};
use super::run::RunContext;
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use std::fmt::Debug;

/// An observer's receiver on one channel.
pub struct Tap<S: Service, T: Debug + ZeroCopySend + Copy + 'static> {
    name: String,
    subscriber: Subscriber<S, T, ()>,
    /// The run's summary line, from the service's attributes.
    summary: Option<String>,
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> Tap<S, T> {
    /// Joins `channel` of the run `ctx` describes, creating it if no role has yet: a recorder
    /// that joins before the roles start sees every message.
    pub fn join(
        node: &Node<S>,
        ctx: &RunContext,
        channel: &str,
        qos: ChannelQos,
    ) -> Result<Self, ConnectError> {
        let services = open_services::<S, T>(node, ctx, channel, qos)?;
        let subscriber =
            subscribe(&services.pubsub, qos.buffer).map_err(|source| ConnectError::Service {
                name: services.name.clone(),
                source,
            })?;
        Ok(Self {
            summary: summary_of(&services.pubsub),
            name: services.name,
            subscriber,
        })
    }

    /// Attaches to the running loop's service `name` as it is, without knowing its run's
    /// settings (a watcher in another terminal); fails if no such service exists.
    pub fn attach(node: &Node<S>, name: &str) -> Result<Self, ConnectError> {
        let err = |source: TransportCause| ConnectError::Service {
            name: name.to_string(),
            source,
        };
        let factory = reopen::<S, T>(node, name).map_err(err)?;
        let buffer = factory.static_config().subscriber_max_buffer_size();
        let subscriber = subscribe(&factory, buffer).map_err(err)?;
        Ok(Self {
            name: name.to_string(),
            subscriber,
            summary: summary_of(&factory),
        })
    }

    /// The summary line of the run that created the channel.
    pub fn summary(&self) -> Option<&str> {
        self.summary.as_deref()
    }

    /// Hands every message waiting to `each`, in the order they arrived; returns how many.
    pub fn drain(&self, mut each: impl FnMut(&T)) -> Result<usize, TransferError> {
        let mut taken = 0;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| TransferError::Receive {
                name: self.name.clone(),
                source: cause(e),
            })?
        {
            each(sample.payload());
            taken += 1;
        }
        Ok(taken)
    }
}

/// Whether run `ctx` has its `channel` (an observer looks before it makes a node: a node would
/// leave the run id's shared memory behind if there is no run).
pub fn channel_exists<S: Service>(ctx: &RunContext, channel: &str) -> bool {
    let Ok(name) = ServiceName::new(&ctx.service_name(channel)) else {
        return false;
    };
    S::does_exist(&name, &ctx.config, MessagingPattern::PublishSubscribe).unwrap_or(false)
}

fn summary_of<S: Service, T: Debug + ZeroCopySend + Copy + 'static>(
    factory: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>,
) -> Option<String> {
    let key = iceoryx2::service::attribute::AttributeKey::new(SUMMARY_KEY.as_bytes()).ok()?;
    let value = factory.attributes().key_value(&key, 0)?;
    Some(value.to_string())
}

/// An observer's receiver on the service of `factory`. The channel keeps room for
/// [`OBSERVER_ROOM`] observers beside the loop's receivers and a restarted process's: one more
/// is refused, so that observers never take a slot the loop needs.
fn subscribe<S: Service, T: Debug + ZeroCopySend + Copy + 'static>(
    factory: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>,
    buffer: usize,
) -> Result<Subscriber<S, T, ()>, TransportCause> {
    let (_, observers) = count_receivers(factory);
    if observers >= OBSERVER_ROOM {
        return Err(no_room(observers));
    }
    let port = PortName::new(OBSERVER_PORT).map_err(cause)?;
    let subscriber = factory
        .subscriber_builder()
        .name(&port)
        .buffer_size(buffer)
        .create()
        .map_err(|e| match e {
            // Observers that looked at once all found room, and took the loop's places too.
            SubscriberCreateError::ExceedsMaxSupportedSubscribers => format!(
                "the channel has no place left for an observer ({} observers and the loop's \
                 receivers fill it); end one first",
                count_receivers(factory).1
            )
            .into(),
            e => cause(e),
        })?;
    // Of observers that looked at once, each that finds the room over-full backs out: none
    // keeps a place the loop needs (a restarted process's), even if all of them back out.
    let (_, observers) = count_receivers(factory);
    if observers > OBSERVER_ROOM {
        drop(subscriber);
        return Err(no_room(observers - 1));
    }
    Ok(subscriber)
}

fn no_room(observers: usize) -> TransportCause {
    format!(
        "the channel has {observers} observers already, and room for {OBSERVER_ROOM} (a recorder \
         and watchers); end one first"
    )
    .into()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::ports::{create_node, Inbox, Outbox};
    use iceoryx2::prelude::local;

    // A stalled observer never holds up the loop: with its queue full, every further message is
    // dropped for it alone and counted, while the loop's own receiver gets every one; the loop's
    // receiver count leaves the observer out.
    #[test]
    fn a_full_observer_costs_the_loop_nothing_and_its_losses_are_counted() {
        let ctx =
            RunContext::from_flags(&["--run-id", &format!("tap{}", std::process::id())]).unwrap();
        let qos = ChannelQos::queue(4);
        {
            let node = create_node::<local::Service>(&ctx, "etic-tap-test").unwrap();
            let out = Outbox::<local::Service, u64>::open(&node, &ctx, "x", qos).unwrap();
            let inbox = Inbox::<local::Service, u64>::open(&node, &ctx, "x", qos).unwrap();
            let tap = Tap::<local::Service, u64>::join(&node, &ctx, "x", qos).unwrap();
            assert_eq!(
                out.receivers(),
                1,
                "the observer is not one of the loop's receivers"
            );
            assert!(tap.summary().is_some_and(|s| s.contains("etm1")));
            let mut received = Vec::new();
            for i in 0..20u64 {
                // Fails (after the stall timeout) if the sender waited for the tap.
                out.send(i).unwrap();
                received.push(inbox.try_receive().unwrap().unwrap());
            }
            assert_eq!(received, (0..20).collect::<Vec<_>>());
            let mut observed = Vec::new();
            assert_eq!(tap.drain(|v| observed.push(*v)).unwrap(), 4);
            assert_eq!(observed, [0, 1, 2, 3], "it keeps what it had room for");
            assert_eq!(out.dropped_for_observers(), 16);
            out.send(20).unwrap();
            assert_eq!(tap.drain(|v| observed.push(*v)).unwrap(), 1);
            assert_eq!(
                observed.last(),
                Some(&20),
                "drained, it takes messages again"
            );
        }
        crate::ipc::ports::remove_domain_if_unused::<local::Service>(&ctx);
    }

    // Room for OBSERVER_ROOM observers, and one more refused in words, also when the places are
    // all taken (observers attaching at once found room together): never iceoryx2's error name.
    #[test]
    fn an_observer_past_the_room_is_refused_in_words() {
        let ctx = RunContext::from_flags(&["--run-id", &format!("taproom{}", std::process::id())])
            .unwrap();
        let qos = ChannelQos::queue(4);
        {
            let node = create_node::<local::Service>(&ctx, "etic-tap-room").unwrap();
            let _out = Outbox::<local::Service, u64>::open(&node, &ctx, "x", qos).unwrap();
            let room: Vec<_> = (0..OBSERVER_ROOM)
                .map(|_| Tap::<local::Service, u64>::join(&node, &ctx, "x", qos).unwrap())
                .collect();
            let refused = |e: ConnectError| {
                let text = crate::causes::with_causes(&e);
                assert!(
                    text.ends_with(&format!(
                        "the channel has {OBSERVER_ROOM} observers already, and room for \
                         {OBSERVER_ROOM} (a recorder and watchers); end one first"
                    )),
                    "{text}"
                );
                assert!(!text.contains("Exceeds"), "{text}");
            };
            refused(
                Tap::<local::Service, u64>::join(&node, &ctx, "x", qos)
                    .err()
                    .unwrap(),
            );
            // Every place taken by the loop's own receivers: a tap finds no room either.
            drop(room);
            let places = ctx.settings.replicas as usize + 1 + OBSERVER_ROOM;
            let services = open_services::<local::Service, u64>(&node, &ctx, "x", qos).unwrap();
            let _loop: Vec<_> = (0..places)
                .map(|_| services.pubsub.subscriber_builder().create().unwrap())
                .collect();
            let e = Tap::<local::Service, u64>::join(&node, &ctx, "x", qos)
                .err()
                .unwrap();
            let text = crate::causes::with_causes(&e);
            assert!(
                text.ends_with(
                    "the channel has no place left for an observer (0 observers and the loop's \
                     receivers fill it); end one first"
                ),
                "{text}"
            );
        }
        crate::ipc::ports::remove_domain_if_unused::<local::Service>(&ctx);
    }
}
