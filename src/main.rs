//! The `bftq` binary: everything happens in [`bftq::cli`].

fn main() -> std::process::ExitCode {
    bftq::cli::main()
}
