//! `fluid-node`: the fluid node as its own process (see [`fluid_node::node`]).

fn main() -> std::process::ExitCode {
    fluid_node::node::main(std::env::args_os())
}
