"""etic's wire protocol, version 3, in Python (docs/wire.md): the three payloads as ctypes
structures whose iceoryx2 type names, sizes and alignment are the Rust types', and the opening
of a run's channels from its wire card (`etic scenario wire --run-id ID`, or the file `etic run
--plant-cmd` hands over in ETIC_WIRE).

Needs the `iceoryx2` package (PyPI, 0.10.x), the same iceoryx2 release as etic.
"""

import ctypes
import glob
import json
import os
import time

import iceoryx2 as iox2

PROTOCOL_VERSION = 3
MAX_DIM = 8

SAMPLE_FINAL = 1
SAMPLE_IMPULSE = 2
SNAPSHOT_END = 1
IMPULSE_END = 1
IMPULSE_ANNOUNCE = 2

INTERPOLANT_DENSE = 0
INTERPOLANT_HERMITE = 1
INTERPOLANT_LINEAR = 2

Vector = ctypes.c_double * MAX_DIM


class StateSample(ctypes.Structure):
    """`etic::StateSample`, 552 bytes: one plant step (docs/wire.md has every field's unit)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("send_ns", ctypes.c_uint64),
        ("epoch_ns", ctypes.c_uint64),
        ("speed", ctypes.c_double),
        ("dim", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("t0", ctypes.c_double),
        ("t1", ctypes.c_double),
        ("h", ctypes.c_double),
        ("coefficients", Vector * 5),
        ("x_end", Vector),
        ("last_impulse_k", ctypes.c_uint64),
        ("last_impulse_t", ctypes.c_double),
        ("next_step", ctypes.c_double),
        ("err_old", ctypes.c_double),
        ("replica", ctypes.c_uint32),
        ("interpolant", ctypes.c_uint32),
        ("dx_end", Vector),
    ]

    @staticmethod
    def type_name() -> str:
        return "etic::StateSample"


class ControllerSnapshot(ctypes.Structure):
    """`etic::ControllerSnapshot`, 192 bytes: the controller's snapshot at an event."""

    _fields_ = [
        ("k", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("dim", ctypes.c_uint32),
        ("t_event", ctypes.c_double),
        ("fire_at", ctypes.c_double),
        ("x", Vector),
        ("u", Vector),
        ("epoch_ns", ctypes.c_uint64),
        ("speed", ctypes.c_double),
        ("sample_send_ns", ctypes.c_uint64),
        ("send_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "etic::ControllerSnapshot"


class Impulse(ctypes.Structure):
    """`etic::Impulse`, 120 bytes: the actuator's command to jump by `u` now."""

    _fields_ = [
        ("k", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("dim", ctypes.c_uint32),
        ("t_event", ctypes.c_double),
        ("fire_at", ctypes.c_double),
        ("u", Vector),
        ("target_ns", ctypes.c_uint64),
        ("send_ns", ctypes.c_uint64),
        ("replica", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "etic::Impulse"


PAYLOADS = {"state": StateSample, "snapshot": ControllerSnapshot, "impulse": Impulse}


class WireError(Exception):
    """The card or the run refuses this process; the message says why, in one line."""


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC, the clock every `_ns` field of the protocol is on."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def load_card(path: str) -> dict:
    """The run's wire card, checked against this module's protocol version and payload sizes."""
    with open(path, encoding="utf-8") as f:
        card = json.load(f)
    if card.get("protocol") != PROTOCOL_VERSION:
        raise WireError(
            f"the run speaks etic wire protocol {card.get('protocol')}, this module speaks "
            f"{PROTOCOL_VERSION} (docs/wire.md names what each version changed)"
        )
    for name, payload in PAYLOADS.items():
        channel = card["channels"][name]
        if channel["type_name"] != payload.type_name() or channel["size"] != ctypes.sizeof(payload):
            raise WireError(
                f"channel {name}: the run's payload is {channel['type_name']} of "
                f"{channel['size']} bytes, this module's {payload.type_name()} of "
                f"{ctypes.sizeof(payload)}"
            )
    return card


def make_node(card: dict, process: str) -> "iox2.Node":
    """The node of `process` (`plant`, `trigger`, ...) in the run, with the run's prefix."""
    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(card["nodes"][process]))
        .config(config_of(card))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def open_channel(node, card: dict, name: str):
    """The publish/subscribe and event services of channel `name`, as etic opens them: the same
    limits, and the run's three attributes required. Returns (pubsub, event)."""
    channel = card["channels"][name]
    service = iox2.ServiceName.new(channel["service"])
    verifier = iox2.AttributeVerifier.new()
    for key, value in sorted(card["attributes"].items()):
        verifier = verifier.require(iox2.AttributeKey.new(key), iox2.AttributeValue.new(value))
    try:
        pubsub = (
            node.service_builder(service)
            .publish_subscribe(PAYLOADS[name])
            .enable_safe_overflow(False)
            .history_size(channel["history"])
            .subscriber_max_buffer_size(channel["buffer"])
            .subscriber_max_borrowed_samples(channel["max_borrowed_samples"])
            .max_publishers(channel["max_publishers"])
            .max_subscribers(channel["max_subscribers"])
            .max_nodes(channel["max_nodes"])
            .open_or_create_with_attributes(verifier)
        )
    except Exception as e:  # iceoryx2's error classes carry the reason in their text only
        raise WireError(f"cannot open service {channel['service']}: {e}") from None
    event = (
        node.service_builder(service)
        .event()
        .max_notifiers(channel["max_notifiers"])
        .max_listeners(channel["max_listeners"])
        .open_or_create()
    )
    return pubsub, event


def config_of(card: dict) -> "iox2.config.Config":
    """iceoryx2's default configuration with the run's prefix and root directory."""
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(card["prefix"])
    config.global_cfg.root_path = iox2.Path.new(card["root_path"])
    return config


def remove_domain_if_unused(card: dict) -> bool:
    """Removes what iceoryx2 keeps of the run once no node of it is left, as etic's processes do
    when they are the last to go: dead nodes' resources, and the run's domain segment
    (`/dev/shm/<prefix>*global_mgmt`, a node counter iceoryx2 never deletes and its Python
    binding has no call for). Returns whether the domain was removed."""
    config = config_of(card)
    alive = 0
    for state in iox2.Node.list(iox2.ServiceType.Ipc, config):
        if isinstance(state, iox2.NodeState.Dead):
            try:
                state[0].try_remove_stale_resources()
            except Exception:  # another process is cleaning it: it is not ours to finish
                alive += 1
        else:
            alive += 1
    if alive:
        return False
    removed = False
    for path in glob.glob(f"/dev/shm/{glob.escape(card['prefix'])}*global_mgmt"):
        try:
            os.unlink(path)
            removed = True
        except FileNotFoundError:  # a peer removed it first
            pass
    return removed
