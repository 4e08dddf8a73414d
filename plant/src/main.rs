//! The `plant` binary: one process of the real loop (see `etic run` for launching all three).

use etic_role::role_main;
use etic_spec::role::Role;

fn main() -> std::process::ExitCode {
    role_main(
        Role::Plant,
        etic_plant::process::run_plant::<iceoryx2::prelude::ipc::Service>,
    )
}
