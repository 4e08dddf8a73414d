//! The `actuator` binary: one process of the real loop (see `etic run` for launching all three).

use etic_role::role_main;
use etic_spec::role::Role;

fn main() -> std::process::ExitCode {
    role_main(
        Role::Actuator,
        etic_actuator::process::run_actuator::<iceoryx2::prelude::ipc::Service>,
    )
}
