//! `recorder`: the recorder node as its own process (see [`recorder::node`]).

fn main() -> std::process::ExitCode {
    recorder::node::main(std::env::args_os())
}
