fn main() -> std::process::ExitCode {
    gaitq::cli::main()
}
