//! `springlock-server`: refuses to start until the relay exists.

fn main() -> std::process::ExitCode {
    eprintln!("springlock-server: the relay is not built yet; see the README for what runs today");
    std::process::ExitCode::from(2)
}
