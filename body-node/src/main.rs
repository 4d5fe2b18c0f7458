//! `body-node`: the body node as its own process (see [`body_node::node`]).

fn main() -> std::process::ExitCode {
    body_node::node::main(std::env::args_os())
}
