//! The wire card of a run: everything a process written outside etic (a plant in Python, a
//! bridge to hardware) needs to join it, as one JSON document: the protocol version, the
//! iceoryx2 prefix, each channel's service name, payload type and limits, the attributes to
//! present, and the run's clock and plant parameters. `etic wire` prints it; `etic run
//! --plant-cmd` hands it to the command it launches (docs/wire.md).

use super::ports::{
    service_attributes, ChannelQos, ServiceLimits, IMPULSE_QOS, SNAPSHOT_QOS, STATE_QOS,
};
use super::run::{domain_prefix, RunContext, IMPULSE_CHANNEL, SNAPSHOT_CHANNEL, STATE_CHANNEL};
use super::wire::{type_name_of, ControllerSnapshot, Impulse, StateSample, PROTOCOL_VERSION};
use serde::Serialize;

/// One channel's services as a joining process must open them.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelCard {
    /// The publish/subscribe and event service name.
    pub service: String,
    /// The payload's iceoryx2 type name.
    pub type_name: &'static str,
    /// The payload's size [bytes] (alignment 8).
    pub size: usize,
    /// `subscriber_max_buffer_size`.
    pub buffer: usize,
    /// `history_size`.
    pub history: usize,
    /// The services' limits.
    #[serde(flatten)]
    pub limits: ServiceLimits,
}

/// The run's clock and plant, as the plant needs them.
#[derive(Debug, Clone, Serialize)]
pub struct PlantCard {
    /// The scenario's plant (`paper-example`, or the file's model name).
    pub model: String,
    /// Its dimension.
    pub dim: usize,
    /// The initial state.
    pub x0: Vec<f64>,
    /// Model time the run ends at [s].
    pub horizon: f64,
    /// Model seconds per wall second.
    pub speed: f64,
    /// The longest step between two samples [model s].
    pub sample_interval: f64,
    /// How long a silent peer is waited for before the run fails [wall s].
    pub stall_timeout: f64,
    /// Plant replicas (2: etic's shadow `plant.1` publishes beside the plant).
    pub plant_replicas: u32,
    /// The constants every process of the run evaluates the theorems with: `certified` or
    /// `paper` (the scenario's `[plant] constants`, `--constants`).
    pub constants: &'static str,
    /// For a plant written as formulas, the system the run certifies and etic's plant integrates:
    /// a plant of the user's own can check that it runs the same one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub formulas: Option<FormulaCard>,
}

/// A plant written as formulas, as the scenario gives it.
#[derive(Debug, Clone, Serialize)]
pub struct FormulaCard {
    /// `x' = f(x)`, one formula of `x1..xn` per component.
    pub f: Vec<String>,
    /// The impulse `u = g(t, x)`, one formula of `t, x1..xn` per component.
    pub g: Vec<String>,
    /// `R` of the ball the constants are certified on (`null`: all of `R^n`), the ball
    /// `{x : V(x) <= R}`.
    #[serde(rename = "R")]
    pub radius: f64,
    /// `P` of the Lyapunov function `V(x) = sqrt(x' P x)` the constants, the ball and the
    /// trigger's `V` are of, as rows (as given, or as solved for `p = "lyapunov"`); left out for
    /// `V = ||x||`.
    #[serde(rename = "P", skip_serializing_if = "Option::is_none")]
    pub p: Option<Vec<Vec<f64>>>,
}

/// Everything a process needs to join the run.
#[derive(Debug, Clone, Serialize)]
pub struct WireCard {
    /// The wire protocol version ([`PROTOCOL_VERSION`]).
    pub protocol: u32,
    /// The run's id.
    pub run_id: String,
    /// iceoryx2's `global.prefix` for the run.
    pub prefix: String,
    /// iceoryx2's `global.root-path` for the run: this user's private root
    /// ([`super::root::iceoryx2_root`]).
    pub root_path: String,
    /// The node name of each process of the run, by process name.
    pub nodes: std::collections::BTreeMap<String, String>,
    /// The attributes every publish/subscribe service carries, to require when opening it.
    pub attributes: std::collections::BTreeMap<&'static str, String>,
    /// The subscriber port name that makes a receiver an observer.
    pub observer_port: &'static str,
    /// Trigger and actuator replicas.
    pub replicas: u32,
    /// The channels, by name (`state`, `snapshot`, `impulse`).
    pub channels: std::collections::BTreeMap<&'static str, ChannelCard>,
    /// The plant's part.
    pub plant: PlantCard,
}

impl WireCard {
    /// The card of the run `ctx` describes.
    pub fn of(ctx: &RunContext) -> Self {
        let settings = &ctx.settings;
        let limits = ServiceLimits::of(settings.replicas);
        let channel =
            |name: &str, type_name: &'static str, size: usize, qos: ChannelQos| ChannelCard {
                service: ctx.service_name(name),
                type_name,
                size,
                buffer: qos.buffer,
                history: qos.history,
                limits,
            };
        let names = [
            type_name_of::<StateSample>(),
            type_name_of::<ControllerSnapshot>(),
            type_name_of::<Impulse>(),
        ];
        let mut nodes = std::collections::BTreeMap::new();
        for role in etic_spec::role::Role::ALL {
            for replica in 0..settings.replicas_of(role) {
                let name = settings.process_name(role, replica);
                nodes.insert(name.clone(), format!("etic-{}-{name}", settings.run_id));
            }
        }
        let s = &ctx.scenario;
        WireCard {
            protocol: PROTOCOL_VERSION,
            run_id: settings.run_id.to_string(),
            prefix: domain_prefix(&settings.run_id, ctx.host.as_ref()),
            root_path: ctx.config.global.root_path().to_string(),
            nodes,
            attributes: service_attributes(ctx).into_iter().collect(),
            observer_port: super::ports::OBSERVER_PORT,
            replicas: settings.replicas,
            channels: [
                (
                    STATE_CHANNEL,
                    channel(STATE_CHANNEL, names[0], size_of::<StateSample>(), STATE_QOS),
                ),
                (
                    SNAPSHOT_CHANNEL,
                    channel(
                        SNAPSHOT_CHANNEL,
                        names[1],
                        size_of::<ControllerSnapshot>(),
                        SNAPSHOT_QOS,
                    ),
                ),
                (
                    IMPULSE_CHANNEL,
                    channel(IMPULSE_CHANNEL, names[2], size_of::<Impulse>(), IMPULSE_QOS),
                ),
            ]
            .into_iter()
            .collect(),
            plant: PlantCard {
                model: s.plant.name().to_string(),
                dim: s.plant.dim(),
                x0: s.x0.clone(),
                horizon: s.horizon,
                speed: settings.speed,
                sample_interval: settings.sample_interval,
                stall_timeout: settings.stall_timeout_ns as f64 / 1e9,
                plant_replicas: settings.plant_replicas,
                constants: s.constants.as_str(),
                formulas: match &s.plant {
                    etic_model::plants::PlantSpec::Formula(spec) => Some(FormulaCard {
                        f: spec.f().to_vec(),
                        g: spec.g().to_vec(),
                        radius: spec.radius(),
                        p: spec
                            .p()
                            .map(|p| p.chunks(spec.dim()).map(<[f64]>::to_vec).collect()),
                    }),
                    _ => None,
                },
            },
        }
    }
}
