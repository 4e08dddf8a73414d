//! The loop's messages as they cross from one host to another: their bytes on the network, and
//! their `CLOCK_MONOTONIC` stamps carried from the sending host's clock to the receiving one's
//! (each host's monotonic clock has its own origin; a bridge knows the offset between them, see
//! [`super::clock_offset`]). Model times need no mapping: they are the same on every host once
//! the epoch is.

use super::wire::{ControllerSnapshot, Impulse, StateSample};

/// A message a bridge carries between hosts: plain data of a fixed layout (every field a number
/// or an array of numbers, no padding), so its bytes are the message on any host of the same
/// byte order, and a list of the stamps that are instants on the sender's clock.
pub trait HostMessage: Copy + sealed::PlainData {
    /// Rewrites every instant the message carries by `map` (one host's clock to another's). An
    /// instant that is 0 means "not set" and stays 0.
    fn map_instants(&mut self, map: impl Fn(u64) -> u64);

    /// The message's bytes, as they lie in memory.
    fn to_bytes(&self) -> Vec<u8> {
        let size = std::mem::size_of::<Self>();
        let mut bytes = vec![0u8; size];
        // SAFETY: `Self` is plain data without padding (`sealed::PlainData`), so all `size`
        // bytes of it are initialised; the destination holds `size` bytes.
        unsafe {
            std::ptr::copy_nonoverlapping(
                (self as *const Self).cast::<u8>(),
                bytes.as_mut_ptr(),
                size,
            );
        }
        bytes
    }

    /// The message whose bytes are `bytes`, if they are exactly as many as it has.
    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != std::mem::size_of::<Self>() {
            return None;
        }
        // SAFETY: the length matches, the read is unaligned-safe, and every bit pattern is a
        // valid value of a type made of integers and floats only (`sealed::PlainData`).
        Some(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<Self>()) })
    }
}

mod sealed {
    /// Types whose every field is an integer or a float (or an array of them) and whose layout
    /// has no padding: only the three messages of the loop, checked by the tests below.
    pub trait PlainData {}
    impl PlainData for super::StateSample {}
    impl PlainData for super::ControllerSnapshot {}
    impl PlainData for super::Impulse {}
}

fn mapped(instant: u64, map: &impl Fn(u64) -> u64) -> u64 {
    if instant == 0 {
        0
    } else {
        map(instant)
    }
}

impl HostMessage for StateSample {
    fn map_instants(&mut self, map: impl Fn(u64) -> u64) {
        self.send_ns = mapped(self.send_ns, &map);
        self.epoch_ns = mapped(self.epoch_ns, &map);
    }
}

impl HostMessage for ControllerSnapshot {
    fn map_instants(&mut self, map: impl Fn(u64) -> u64) {
        self.epoch_ns = mapped(self.epoch_ns, &map);
        self.sample_send_ns = mapped(self.sample_send_ns, &map);
        self.send_ns = mapped(self.send_ns, &map);
    }
}

impl HostMessage for Impulse {
    fn map_instants(&mut self, map: impl Fn(u64) -> u64) {
        self.target_ns = mapped(self.target_ns, &map);
        self.send_ns = mapped(self.send_ns, &map);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::clock_offset::{ClockOffset, RoundTrip};

    /// A message of all zero bytes (every field 0).
    fn zeroed<T: HostMessage>() -> T {
        T::from_bytes(&vec![0; std::mem::size_of::<T>()]).unwrap()
    }

    /// The sum of the sizes of a message's fields is its size: no padding, so no byte of
    /// `to_bytes` is uninitialised. (The documented layout test in `wire` checks each offset.)
    #[test]
    fn the_messages_have_no_padding() {
        let s = zeroed::<StateSample>();
        let fields = 8 * 4 + 4 * 2 + 8 * 3 + 8 * 8 * 5 + 8 * 8 + 8 * 4 + 4 * 2 + 8 * 8;
        assert_eq!(std::mem::size_of_val(&s), fields);
        assert_eq!(
            std::mem::size_of::<ControllerSnapshot>(),
            8 + 4 + 4 + 8 * 2 + 8 * 8 * 2 + 8 * 4
        );
        assert_eq!(
            std::mem::size_of::<Impulse>(),
            8 + 4 + 4 + 8 * 2 + 8 * 8 + 8 * 2 + 4 + 4
        );
    }

    #[test]
    fn bytes_read_back_to_the_message_and_other_lengths_are_refused() {
        let mut i = zeroed::<Impulse>();
        i.k = 7;
        i.u[2] = -0.25;
        i.target_ns = 123;
        i.send_ns = 456;
        let bytes = i.to_bytes();
        assert_eq!(bytes.len(), 120);
        let back = Impulse::from_bytes(&bytes).unwrap();
        assert_eq!(back.to_bytes(), bytes);
        assert_eq!(
            (back.k, back.u[2], back.target_ns, back.send_ns),
            (7, -0.25, 123, 456)
        );
        assert!(Impulse::from_bytes(&bytes[1..]).is_none());
        assert!(StateSample::from_bytes(&bytes).is_none());
    }

    /// A sample stamped on a remote clock 5 ms ahead reads, mapped, as the same instants on the
    /// local clock; unset instants stay unset.
    #[test]
    fn instants_are_carried_to_the_local_clock_and_unset_ones_stay_unset() {
        let ahead = 5_000_000;
        let trip = RoundTrip {
            t0: 1_000_000,
            t1: 1_000_000 + ahead + 40_000,
            t2: 1_000_000 + ahead + 45_000,
            t3: 1_085_000,
        };
        let offset = ClockOffset::estimate(&[trip], 0.0).unwrap();
        let mut s = zeroed::<StateSample>();
        s.epoch_ns = 2_000_000_000 + offset.to_remote(0);
        s.send_ns = 2_000_050_000 + offset.to_remote(0);
        s.map_instants(|remote| offset.to_local(remote));
        assert_eq!((s.epoch_ns, s.send_ns), (2_000_000_000, 2_000_050_000));
        let mut snapshot = zeroed::<ControllerSnapshot>();
        snapshot.send_ns = 3_000_000_000;
        snapshot.map_instants(|remote| offset.to_local(remote));
        assert_eq!(snapshot.epoch_ns, 0, "unset");
        assert_eq!(snapshot.send_ns, offset.to_local(3_000_000_000));
        let mut i = zeroed::<Impulse>();
        i.send_ns = 10_000_000;
        i.map_instants(|remote| remote + 1);
        assert_eq!((i.target_ns, i.send_ns), (0, 10_000_001));
    }
}
