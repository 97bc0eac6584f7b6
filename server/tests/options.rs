//! Server options from a file, the environment and flags, through the real binary:
//! precedence, clear errors naming the option, and a secret that is never shown.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const SECRET: &str = "hunter2-do-not-show-hunter2-do-not-show";

/// The server binary with no `SPRINGLOCK_*` variable of the test's own environment.
fn server() -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_springlock-server"));
    for (key, _) in std::env::vars() {
        if key.starts_with("SPRINGLOCK_") {
            command.env_remove(key);
        }
    }
    command
}

/// A file in the test's own directory holding `text`.
fn file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("springlock-options-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// `config --print`'s value of `key`, as written.
fn value<'a>(printed: &'a str, key: &str) -> Option<&'a str> {
    printed
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(" = "))
}

fn failed(output: &Output) -> String {
    assert!(!output.status.success(), "expected a failure");
    text(&output.stderr)
}

#[test]
fn the_file_the_environment_and_flags_override_in_that_order() {
    let config = file(
        "order.toml",
        "tick_rate = 60\nwrite_timeout = \"2s\"\noutbox = 64\nmax_players = 4\n",
    );
    let output = server()
        .args(["config", "--print", "--config"])
        .arg(&config)
        .args(["--outbox", "200", "--quic-redundancy", "5"])
        .env("SPRINGLOCK_SECRET", SECRET)
        .env("SPRINGLOCK_QUIC_DATAGRAMS", "false")
        .env("SPRINGLOCK_TICK_RATE", "20")
        .env("SPRINGLOCK_OUTBOX", "100")
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", text(&output.stderr));
    let printed = text(&output.stdout);
    assert_eq!(
        value(&printed, "tick_rate"),
        Some("20"),
        "the environment over the file"
    );
    assert_eq!(
        value(&printed, "outbox"),
        Some("200"),
        "a flag over the environment"
    );
    assert_eq!(
        value(&printed, "write_timeout"),
        Some("\"2s\""),
        "the file over the default"
    );
    assert_eq!(value(&printed, "max_players"), Some("4"));
    assert_eq!(value(&printed, "max_spectators"), Some("16"), "a default");
    assert_eq!(value(&printed, "quic_redundancy"), Some("5"));
    assert_eq!(value(&printed, "quic_datagrams"), Some("false"));
    assert_eq!(value(&printed, "secret"), None);
    assert!(
        printed.starts_with("# secret: set, not shown\n"),
        "{printed}"
    );
    assert!(!printed.contains(SECRET));
}

#[test]
fn the_deployment_config_file_is_valid() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/springlock.toml");
    let output = server()
        .args(["config", "--print", "--config", config])
        .env("SPRINGLOCK_SECRET", SECRET)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert_eq!(
        value(&text(&output.stdout), "drain_timeout"),
        Some("\"5m\"")
    );
}

/// The image's `SPRINGLOCK_*` variables (its `ENV` lines) are options the server takes, and
/// every address it binds is exposed by the image and routed by the fleet, on its protocol.
#[test]
fn the_image_exposes_and_the_fleet_routes_every_port_the_image_binds() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let dockerfile = std::fs::read_to_string(format!("{root}/Dockerfile")).unwrap();
    let fleet = std::fs::read_to_string(format!("{root}/deploy/fleet.yaml")).unwrap();
    let env: Vec<(&str, &str)> = dockerfile
        .lines()
        .map(|l| {
            l.trim()
                .trim_start_matches("ENV ")
                .trim_end_matches('\\')
                .trim()
        })
        .filter_map(|l| l.split_once('='))
        .filter(|(key, _)| key.starts_with("SPRINGLOCK_"))
        .collect();
    let config = format!("{root}/deploy/springlock.toml");
    let output = server()
        .args(["config", "--print"])
        .envs(
            env.iter()
                .map(|&(k, v)| (k, v.replace("/etc/springlock/springlock.toml", &config))),
        )
        .env("SPRINGLOCK_SECRET", SECRET)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", text(&output.stderr));
    let printed = text(&output.stdout);
    let exposed = dockerfile
        .lines()
        .find_map(|l| l.strip_prefix("EXPOSE "))
        .expect("an EXPOSE line");
    let port = |key: &str| {
        let addr = value(&printed, key).expect(key).trim_matches('"');
        addr.rsplit(':').next().unwrap().to_owned()
    };
    for (key, protocol) in [("bind", "tcp"), ("quic_bind", "udp"), ("admin_bind", "tcp")] {
        let want = format!("{}/{protocol}", port(key));
        assert!(
            exposed.split(' ').any(|p| p == want),
            "{key}: EXPOSE lacks {want}"
        );
    }
    // The relay's port carries both protocols in the fleet; the admin port is the pod's own.
    assert_eq!(
        port("bind"),
        port("quic_bind"),
        "TCP and QUIC share one port"
    );
    let relay = fleet
        .split("- name: relay")
        .nth(1)
        .expect("a relay port in the fleet");
    let relay = &relay[..relay.find("health:").unwrap()];
    assert!(
        relay.contains(&format!("containerPort: {}", port("bind"))),
        "{relay}"
    );
    assert!(relay.contains("protocol: TCPUDP"), "{relay}");
}

#[test]
fn the_config_file_is_found_through_the_environment_too() {
    let config = file("env.toml", "max_force = 77\n");
    let output = server()
        .args(["config", "--print"])
        .env("SPRINGLOCK_CONFIG", &config)
        .env("SPRINGLOCK_SECRET", SECRET)
        .output()
        .unwrap();
    assert_eq!(value(&text(&output.stdout), "max_force"), Some("77"));
}

#[test]
fn bad_options_are_errors_that_name_them() {
    let cases = [
        ("bogus_key = 1\n", "bogus_key"),
        ("tick_rate = \"fast\"\n", "tick_rate"),
        ("tick_rate = 0\n", "tick_rate: 0 is not within 1 to 1000"),
        (
            "start_players = 9\n",
            "start_players: 9 is not within 1 to 8",
        ),
        ("input_delay = \"soon\"\n", "input_delay"),
        ("write_timeout = \"5 parsecs\"\n", "write_timeout"),
        ("log_format = \"xml\"\n", "log_format"),
        (
            "quic_redundancy = 17\n",
            "quic_redundancy: 17 is not within 0 to 16",
        ),
        ("quic_datagrams = \"yes\"\n", "quic_datagrams"),
        // Inputs come a delay ahead: a window shorter than the delay refuses them all.
        (
            "input_delay = \"12\"\ninput_window = 11\n",
            "input_window: 11 is not within 12 to 65535",
        ),
        (
            "max_input_delay = 40\ninput_window = 39\n",
            "input_window: 39 is not within 40 to 65535",
        ),
        // A checkpoint's part is 256 KiB and a little more.
        (
            "max_message_kib = 256\n",
            "max_message_kib: 256 is not within 257 to 262144",
        ),
        // Clients read frames of up to 1 MiB.
        (
            "max_players = 255\nmax_forces_per_tick = 128\n",
            "max_forces_per_tick: 128 is not within 1 to 125",
        ),
        (
            "max_forces_per_tick = 4096\n",
            "max_forces_per_tick: 4096 is not within 1 to 4093",
        ),
        // QUIC alone still reads its certificate's files when the options are checked.
        (
            "quic_bind = \"127.0.0.1:0\"\ncert = \"/no/such/cert.pem\"\nkey = \"/no/such/key.pem\"\n",
            "/no/such/",
        ),
        ("not toml at all", "not.toml"),
    ];
    for (contents, named) in cases {
        let config = file("not.toml", contents);
        let output = server()
            .args(["config", "--config"])
            .arg(&config)
            .env("SPRINGLOCK_SECRET", SECRET)
            .output()
            .unwrap();
        let error = failed(&output);
        assert!(error.contains(named), "{contents:?}: {error}");
    }
    let output = server()
        .args(["config"])
        .env("SPRINGLOCK_SECRET", SECRET)
        .env("SPRINGLOCK_TICK_RATE", "fast")
        .output()
        .unwrap();
    assert!(failed(&output).contains("--tick-rate"));
    let huge = server()
        .args(["config", "--tick-limit", "18446744073709551615"])
        .env("SPRINGLOCK_SECRET", SECRET)
        .output()
        .unwrap();
    assert!(failed(&huge).contains("--tick-limit"));
    let missing = server()
        .args(["config", "--config", "/no/such/file.toml"])
        .output()
        .unwrap();
    assert!(failed(&missing).contains("/no/such/file.toml"));
}

#[test]
fn the_secret_comes_from_a_file_and_must_be_at_least_32_bytes() {
    let secret = file("secret", &format!("{SECRET}\n"));
    let ok = server()
        .args(["config", "--print", "--secret-file"])
        .arg(&secret)
        .output()
        .unwrap();
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    assert!(!text(&ok.stdout).contains(SECRET));
    let empty = file("empty-secret", "\n");
    let output = server()
        .args(["config", "--secret-file"])
        .arg(&empty)
        .output()
        .unwrap();
    assert!(failed(&output).contains("secret: it is 0 bytes, and must be at least 32"));
    let short = file("short-secret", &"s".repeat(31));
    let output = server()
        .args(["config", "--secret-file"])
        .arg(&short)
        .output()
        .unwrap();
    assert!(failed(&output).contains("secret: it is 31 bytes, and must be at least 32"));
    let none = server().args(["config"]).output().unwrap();
    assert!(failed(&none).contains("SPRINGLOCK_SECRET"));
    // A secret file named by a flag wins over a secret in the configuration file (here it
    // is empty, which shows which one was taken).
    let config = file("with-secret.toml", &format!("secret = \"{SECRET}\"\n"));
    let output = server()
        .args(["config", "--config"])
        .arg(&config)
        .arg("--secret-file")
        .arg(&empty)
        .output()
        .unwrap();
    assert!(failed(&output).contains("secret: it is 0 bytes"));
}

/// A loopback address nothing listens on now.
fn free_address() -> String {
    let socket = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    socket.local_addr().unwrap().to_string()
}

#[test]
fn json_logs_are_one_object_a_line_and_never_show_the_secret() {
    let admin = free_address();
    let unhealthy = server().args(["health", &admin]).output().unwrap();
    assert!(failed(&unhealthy).contains(&admin), "no server there yet");
    let mut child = server()
        .args(["--bind", "127.0.0.1:0", "--log-format", "json"])
        .args(["--drain-timeout", "0s", "--admin-bind", &admin])
        .env("SPRINGLOCK_SECRET", SECRET)
        .env("RUST_LOG", "trace")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().expect("a log line").unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    // The container health check: the binary asks the admin endpoint.
    while !server()
        .args(["health", &admin])
        .output()
        .unwrap()
        .status
        .success()
    {
        assert!(
            Instant::now() < deadline,
            "the health check passes once serving"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "the server stops on SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
    let all: Vec<String> = std::iter::once(first)
        .chain(lines.map(Result::unwrap))
        .collect();
    for line in &all {
        let object: serde_json::Value = serde_json::from_str(line).expect("a JSON line");
        assert!(object.get("level").is_some(), "{line}");
        assert!(!line.contains(SECRET), "{line}");
    }
    assert!(all.iter().any(|l| l.contains("serving")));
    assert!(all.iter().any(|l| l.contains("shutting down")));
}

/// A session joining `match_id` as `name` over `transport`: whether it was welcomed within
/// ten seconds.
fn welcomed(transport: Box<dyn springlock_net::Transport>, match_id: &str, name: &str) -> bool {
    use springlock_net::{Event, JoinRequest, Session, Token};
    let token = Token::mint_for(SECRET.as_bytes(), match_id, name, Duration::from_secs(60));
    let request = JoinRequest {
        match_id: match_id.into(),
        token,
        settings: vec![],
        rejoin: None,
    };
    let mut session = Session::join(transport, request, Duration::from_secs(10));
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        match session.poll().pop() {
            Some(Event::Welcome(_)) => return true,
            Some(other) => panic!("not welcomed: {other:?}"),
            None if Instant::now() > deadline => return false,
            None => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// An address the server logged as `Some(ADDR)`.
fn logged_addr(field: &serde_json::Value) -> std::net::SocketAddr {
    let addr = field.as_str().expect("an address");
    addr.trim_start_matches("Some(")
        .trim_end_matches(')')
        .parse()
        .unwrap()
}

#[test]
fn with_tls_and_no_certificate_the_server_logs_the_fingerprint_clients_pin() {
    use springlock_net::{Fingerprint, QuicTransport, TcpTransport, TlsClient};
    let mut child = server()
        .args(["--bind", "127.0.0.1:0", "--log-format", "json", "--tls"])
        .args(["--quic-bind", "127.0.0.1:0", "--drain-timeout", "0s"])
        .env("SPRINGLOCK_SECRET", SECRET)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut made = Vec::new();
    let mut serving = None;
    for line in lines {
        let object: serde_json::Value = serde_json::from_str(&line.unwrap()).unwrap();
        let fields = &object["fields"];
        if let Some(fingerprint) = fields["fingerprint"].as_str() {
            made.push(fingerprint.parse::<Fingerprint>().unwrap());
        }
        if fields["message"] == "serving" {
            serving = Some(fields.clone());
            break;
        }
    }
    let serving = serving.expect("a serving line");
    let [made] = made[..] else {
        panic!("one certificate made, for TLS and QUIC alike: {made:?}");
    };
    assert_eq!(
        serving["tls_fingerprint"].as_str(),
        Some(&*made.to_string())
    );
    assert_eq!(
        serving["quic_fingerprint"].as_str(),
        Some(&*made.to_string())
    );
    let pin = TlsClient::pinned(made);
    let tcp = TcpTransport::connect_tls(logged_addr(&serving["addr"]), &pin).unwrap();
    let over_tls = welcomed(Box::new(tcp), "pinned", "ada");
    let quic = QuicTransport::connect(logged_addr(&serving["quic_addr"]), &pin).unwrap();
    let over_quic = welcomed(Box::new(quic), "pinned", "bob");
    let _ = child.kill();
    let _ = child.wait();
    assert!(over_tls, "welcomed over TLS within 10 s");
    assert!(over_quic, "welcomed over QUIC within 10 s");
}

/// `springlock-server token` for ada in match m, bound to the settings file `settings`.
fn mint(settings: Option<&std::path::Path>) -> Output {
    let mut command = server();
    command.args(["token", "--match", "m", "--player", "ada"]);
    if let Some(path) = settings {
        command.arg("--settings-file").arg(path);
    }
    command.env("SPRINGLOCK_SECRET", SECRET).output().unwrap()
}

#[test]
fn a_minted_token_binds_the_settings_file_it_is_given() {
    let settings = file("match-settings", "ships = 4\n");
    let minted = mint(Some(&settings));
    assert!(minted.status.success(), "{}", text(&minted.stderr));
    let token: springlock_net::Token = text(&minted.stdout).parse().expect("a token");
    let digest = springlock_net::settings_digest(b"ships = 4\n");
    assert_eq!(token.settings(), Some(&digest));
    let unbound = mint(None);
    let token: springlock_net::Token = text(&unbound.stdout).parse().expect("a token");
    assert_eq!(token.settings(), None);
    let too_long = "x".repeat(springlock_net::MAX_SETTINGS_LEN + 1);
    let refused = mint(Some(&file("long-settings", &too_long)));
    assert!(failed(&refused).contains("at most 65536 bytes"));
    let missing = mint(Some(std::path::Path::new("/no/such")));
    assert!(failed(&missing).contains("/no/such"));
}
