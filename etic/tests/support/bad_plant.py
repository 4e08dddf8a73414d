"""A plant that breaks the wire protocol on purpose, for the tests of what the trigger refuses:
it joins the run by its wire card as examples/python/plant.py does, publishes a few good samples
of a resting state, then misbehaves as asked.

    python3 bad_plant.py CARD.json nan|backwards|silence|wide

`wide` opens the state service with a sample of a field too many (same type name, 8 bytes more),
says `open` on stdout and waits for SIGTERM.
"""

import ctypes

import gc
import os
import signal
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../../examples/python"))
import etic_wire as w  # noqa: E402


def main() -> int:
    card = w.load_card(sys.argv[1])
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    code = misbehave(card, sys.argv[2], stop)
    # Every port and the node are gone with misbehave's frame: the run's domain can go too.
    gc.collect()
    w.remove_domain_if_unused(card)
    return code


class WideSample(w.StateSample):
    """The protocol's sample with a field too many."""

    _fields_ = [("extra", ctypes.c_uint64)]


def wide(card: dict, stop: list) -> int:
    node = w.make_node(card, "plant")
    w.PAYLOADS["state"] = WideSample
    states, _ = w.open_channel(node, card, "state")
    print("open", flush=True)
    while not stop:
        time.sleep(0.01)
    del states, node
    return 0


def misbehave(card: dict, mode: str, stop: list) -> int:
    if mode == "wide":
        return wide(card, stop)
    node = w.make_node(card, "plant")
    states, state_event = w.open_channel(node, card, "state")
    impulses, _ = w.open_channel(node, card, "impulse")
    publisher = states.publisher_builder().create()
    notifier = state_event.notifier_builder().create()
    subscriber = impulses.subscriber_builder().create()
    give_up = time.monotonic() + 10
    while states.dynamic_config.number_of_subscribers < 1 or impulses.dynamic_config.number_of_publishers < 1:
        if time.monotonic() > give_up:
            return 3
        time.sleep(0.001)
    epoch = w.monotonic_ns() + 20_000_000
    speed = card["plant"]["speed"]
    seq = 0

    def publish(t0: float, t1: float, x: float) -> None:
        nonlocal seq
        sample = publisher.loan_uninit()
        p = sample.payload().contents
        p.seq, p.epoch_ns, p.speed, p.dim, p.flags = seq, epoch, speed, card["plant"]["dim"], 0
        p.t0, p.t1, p.h = t0, t1, t1 - t0
        p.interpolant = w.INTERPOLANT_LINEAR
        for i in range(8):
            p.x_end[i] = 0.0
            p.dx_end[i] = 0.0
        p.x_end[0] = x
        p.send_ns = w.monotonic_ns()
        del p
        sample.assume_init().send()
        notifier.notify()
        seq += 1

    # Far below the line: no event, so nothing but the samples matters.
    for i in range(5):
        while w.monotonic_ns() < epoch + int(i * 0.005 / speed * 1e9):
            time.sleep(0.0005)
        publish(max(0.0, (i - 1) * 0.005), i * 0.005, 1e-3)
    if mode == "nan":
        publish(0.02, 0.025, float("nan"))
    elif mode == "backwards":
        # A segment whole in itself (t0 <= t1), behind the last one sent.
        publish(0.01, 0.01, 1e-3)
    # Then silence: the trigger has refused the sample, or notices nothing comes.
    while True:
        while subscriber.receive() is not None:
            pass
        time.sleep(0.01)
        if stop or (states.dynamic_config.number_of_subscribers == 0 and mode != "silence"):
            return 0


if __name__ == "__main__":
    sys.exit(main())
