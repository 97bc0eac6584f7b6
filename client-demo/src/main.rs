//! `client-demo`: refuses to start until the demo game exists.

fn main() -> std::process::ExitCode {
    eprintln!(
        "client-demo: the demo game is not built yet; try \
         `cargo run --release -p springlock-sim --example hashes`"
    );
    std::process::ExitCode::from(2)
}
