//! The page in headless Chromium against a local match of three native bots: the engine built
//! for wasm32 and run by V8 gives the same hash as the bots' x86_64 builds at every tick, with
//! the browser's player pushing its ship from the keyboard, and a second page watching with a
//! spectator's token agrees too.
//!
//! It needs the page built (`web/build.sh`) and Chromium (`/usr/bin/chromium`, or the path in
//! `CHROMIUM`), so it is built only with the `browser-test` feature; `.ci/run` runs it:
//! `cargo test -p springlock-web --features browser-test --test browser -- --nocapture`.
//! The screenshot is written to `target/browser/arena.png`.

use client_demo::local::{self, LocalOptions};
use client_demo::web::{self, Page};
use headless_chrome::protocol::cdp::Page::CaptureScreenshotFormatOption;
use headless_chrome::{Browser, LaunchOptions, Tab};
use springlock_net::{PlayerId, Role};
use springlock_server::{Record, Replay};
use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Ticks the page must play and agree on.
const TICKS: u64 = 600;

fn chromium() -> PathBuf {
    std::env::var_os("CHROMIUM").map_or_else(|| "/usr/bin/chromium".into(), PathBuf::from)
}

/// Chromium as root in a container, with nothing that reaches for the network.
fn launch() -> Browser {
    let args: Vec<&OsStr> = [
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        // A hidden page's redraws are not throttled: the test watches, no one looks.
        "--disable-background-timer-throttling",
        "--disable-renderer-backgrounding",
        "--disable-backgrounding-occluded-windows",
    ]
    .iter()
    .map(OsStr::new)
    .collect();
    let options = LaunchOptions::default_builder()
        .path(Some(chromium()))
        .sandbox(false)
        .headless(true)
        .window_size(Some((700, 900)))
        .idle_browser_timeout(Duration::from_secs(180))
        .args(args)
        .build()
        .expect("launch options");
    Browser::new(options).expect("Chromium starts")
}

/// Evaluates `js` in the page: its value as JSON.
fn eval(tab: &Tab, js: &str) -> serde_json::Value {
    let result = tab.evaluate(js, false).expect("the page evaluates");
    result.value.unwrap_or(serde_json::Value::Null)
}

/// Waits until the page has applied `ticks`, or fails with what the page shows.
fn play_until(tab: &Tab, ticks: u64) {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let state = eval(
            tab,
            "JSON.stringify({error: window.springlockError ?? null, \
             tick: window.springlockPage?.tick() ?? 0, over: window.springlockPage?.over() ?? null, \
             hud: document.getElementById('hud').textContent})",
        );
        let state: serde_json::Value = serde_json::from_str(state.as_str().unwrap()).unwrap();
        assert!(state["error"].is_null(), "the page failed: {state}");
        if state["tick"].as_f64().unwrap() >= ticks as f64 {
            return;
        }
        assert!(state["over"].is_null(), "the page's match is over: {state}");
        assert!(Instant::now() < deadline, "the page is stuck: {state}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// A new tab on the page, joining as `role` under `name`.
fn open(browser: &Browser, http: SocketAddr, ws: SocketAddr, role: Role, name: &str) -> Arc<Tab> {
    let tab = browser.new_tab().unwrap();
    // A loaded machine (a CI run building beside it) can take more than the default 20 s
    // to load the page and its WebAssembly.
    tab.set_default_timeout(Duration::from_secs(60));
    let token = local::token(role, name).to_text();
    tab.navigate_to(&format!("http://{http}/#ws=ws://{ws}/&token={token}"))
        .unwrap();
    tab.wait_until_navigated().unwrap();
    tab
}

/// The page's hashes, tick by tick.
fn hashes_of(tab: &Tab) -> Vec<(u64, u64)> {
    let text = eval(tab, "springlockPage.hashes()");
    text.as_str()
        .unwrap()
        .split(',')
        .filter(|pair| !pair.is_empty())
        .map(|pair| {
            let (tick, hash) = pair.split_once(':').unwrap();
            (
                tick.parse().unwrap(),
                u64::from_str_radix(hash, 16).unwrap(),
            )
        })
        .collect()
}

/// Whether a PNG shows a picture: decodes, and has many colours (not a blank page).
fn colours_in(png_bytes: &[u8]) -> usize {
    let decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut pixels = vec![0; reader.output_buffer_size().expect("a size")];
    let info = reader.next_frame(&mut pixels).expect("a frame");
    let step = info.color_type.samples();
    let mut seen = std::collections::BTreeSet::new();
    for px in pixels[..info.buffer_size()].chunks(step) {
        seen.insert(px[..3].to_vec());
    }
    seen.len()
}

/// Every recorded hash in the replay: tick, then player, then hash.
fn recorded_hashes(replay: &Replay) -> BTreeMap<u64, BTreeMap<PlayerId, u64>> {
    let mut hashes: BTreeMap<u64, BTreeMap<PlayerId, u64>> = BTreeMap::new();
    for r in &replay.records {
        if let Record::Hash(tick, player, hash) = r {
            hashes.entry(tick.0).or_default().insert(*player, *hash);
        }
    }
    hashes
}

#[test]
fn the_page_plays_600_ticks_in_chromium_and_agrees_with_the_native_bots_at_every_tick() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let page = Page::load(&root.join("pkg")).expect("the page is built");
    let http = TcpListener::bind("127.0.0.1:0").unwrap();
    let ws = TcpListener::bind("127.0.0.1:0").unwrap();
    let (http_addr, ws_addr) = (http.local_addr().unwrap(), ws.local_addr().unwrap());
    let stop_page = tokio_util::sync::CancellationToken::new();
    let serving = web::serve(http, page, stop_page.clone()).unwrap();

    let replays = std::env::temp_dir().join(format!("springlock-browser-{}", std::process::id()));
    std::fs::create_dir_all(&replays).unwrap();
    let options = LocalOptions {
        peers: 3,
        guests: 1,
        // Long enough to be still running when the test has seen what it needs and stops it.
        ticks: TICKS * 3,
        tick_rate: 60,
        websocket: Some(Arc::new(ws)),
        replay_dir: Some(replays.clone()),
        ..LocalOptions::new()
    };
    let stop = options.stop.clone();
    let local_match = std::thread::spawn(move || local::run(&options, |_| {}));

    let browser = launch();
    let tab = open(&browser, http_addr, ws_addr, Role::Player, "browser");
    play_until(&tab, 30);
    // The browser's player steers: up the picture, towards the rocks at the centre, held.
    eval(&tab, "springlockPage.key('ArrowUp', true)");
    // And braces once, with the space bar.
    eval(
        &tab,
        "springlockPage.key('Space', true); springlockPage.key('Space', false)",
    );
    // A second page watches with a spectator's token, in a browser of its own: a tab in the
    // background gets no redraws.
    let second = launch();
    let watcher = open(&second, http_addr, ws_addr, Role::Spectator, "watcher");
    play_until(&tab, TICKS);
    let page_hashes = hashes_of(&tab);
    let stats: serde_json::Value =
        serde_json::from_str(eval(&tab, "springlockPage.stats()").as_str().unwrap()).unwrap();
    let screenshot = tab
        .capture_screenshot(CaptureScreenshotFormatOption::Png, None, None, true)
        .unwrap();
    let shots = root.join("../target/browser");
    std::fs::create_dir_all(&shots).unwrap();
    std::fs::write(shots.join("arena.png"), &screenshot).unwrap();
    let colours = colours_in(&screenshot);
    assert!(colours >= 6, "the screenshot shows {colours} colours");
    play_until(&watcher, TICKS);
    let watched = hashes_of(&watcher);
    let hud = eval(&watcher, "document.getElementById('hud').textContent");
    assert!(hud.as_str().unwrap().contains("watching"), "{hud}");
    assert!(
        !hud.as_str().unwrap().contains("predicted"),
        "a spectator never predicts: {hud}"
    );
    // The player's page predicts: the bots' changing pushes are guessed wrong, and undone.
    let played = eval(&tab, "document.getElementById('hud').textContent");
    assert!(
        played.as_str().unwrap().contains("predicted tick"),
        "{played}"
    );
    let rollbacks = stats["rollbacks"].as_u64().unwrap();
    assert!(
        rollbacks > 0 && stats["max_rollback_depth"].as_u64().unwrap() <= 8,
        "{stats}"
    );
    // What they moved was eased out, and the camera frames the ships closer than the whole
    // arena, our ship in sight.
    assert!(stats["corrections"].as_u64().unwrap() > 0, "{stats}");
    let (camera, own) = (&stats["camera"], &stats["own"]);
    let half_width = camera[2].as_f64().unwrap();
    assert!((6.0..18.0).contains(&half_width), "{stats}");
    for axis in 0..2 {
        let off = camera[axis].as_f64().unwrap() - own[axis].as_f64().unwrap();
        assert!(
            off.abs() < half_width * 0.9,
            "our ship in the view: {stats}"
        );
    }

    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let reports = local_match.join().unwrap().unwrap();
    stop_page.cancel();
    serving.join().unwrap();

    let played: Vec<u64> = page_hashes
        .iter()
        .map(|(t, _)| *t)
        .take(TICKS as usize)
        .collect();
    assert_eq!(
        played,
        (0..TICKS).collect::<Vec<_>>(),
        "a hash for every tick, in order"
    );

    let file = replays.join(springlock_server::replay_file_name(local::MATCH_ID));
    let replay = Replay::read(&file).unwrap();
    let recorded = recorded_hashes(&replay);
    let bots: Vec<PlayerId> = reports.iter().map(|r| PlayerId(r.player)).collect();
    let guest = (0..4).map(PlayerId).find(|p| !bots.contains(p)).unwrap();
    for &(tick, hash) in &page_hashes[..TICKS as usize] {
        let at = &recorded[&tick];
        assert_eq!(
            at.get(&guest),
            Some(&hash),
            "the relay holds the page's hash of {tick}"
        );
        for bot in &bots {
            assert_eq!(
                at.get(bot),
                Some(&hash),
                "tick {tick}: bot {} differs from the page",
                bot.0
            );
        }
    }
    // The watcher applied every frame from where it joined (the start, or a checkpoint).
    assert!(
        watched.len() >= 300,
        "the watcher applied {} frames",
        watched.len()
    );
    for &(tick, hash) in watched.iter().take_while(|(t, _)| *t < TICKS) {
        assert_eq!(
            recorded[&tick].get(&bots[0]),
            Some(&hash),
            "the watcher at {tick}"
        );
    }
    let guests = |r: &Record| match r {
        Record::Frame(_, inputs) => inputs
            .iter()
            .find(|(p, _)| *p == guest)
            .map(|(_, i)| i.clone()),
        _ => None,
    };
    let inputs: Vec<_> = replay.records.iter().filter_map(guests).collect();
    assert!(
        inputs.iter().any(|i| !i.forces.is_empty()),
        "the page's thrust reached the frames"
    );
    let braces = inputs
        .iter()
        .filter(|i| i.command == client_demo::brace::BRACE);
    assert_eq!(braces.count(), 1, "the page's one brace reached the frames");
    for r in &reports {
        assert!(r.desyncs.is_empty(), "bot {} saw {:?}", r.player, r.desyncs);
    }
    let verified = client_demo::replay::verify(&file).unwrap();
    assert_eq!(verified.first_mismatch, None);

    let bot = &reports[0];
    let per_tick = |bytes: u64, ticks: u64| bytes as f64 / ticks.max(1) as f64;
    println!(
        "browser: step {:.3} ms (max {:.2}), redraw {:.3} ms (max {:.2}); \
         bytes per tick over WebSocket {:.1} in / {:.1} out (messages), a TCP bot's {:.1} in / {:.1} out; \
         {rollbacks} rollbacks re-simulating {} ticks (deepest {}), {} corrections eased; screenshot {} bytes, {colours} colours",
        stats["step_ms"].as_f64().unwrap(),
        stats["step_max_ms"].as_f64().unwrap(),
        stats["redraw_ms"].as_f64().unwrap(),
        stats["redraw_max_ms"].as_f64().unwrap(),
        per_tick(
            stats["received"].as_u64().unwrap(),
            page_hashes.len() as u64
        ),
        per_tick(stats["sent"].as_u64().unwrap(), page_hashes.len() as u64),
        per_tick(bot.bytes.1, bot.final_tick),
        per_tick(bot.bytes.0, bot.final_tick),
        stats["resimulated_ticks"].as_u64().unwrap(),
        stats["max_rollback_depth"].as_u64().unwrap(),
        stats["corrections"].as_u64().unwrap(),
        screenshot.len(),
    );
    let _ = std::fs::remove_dir_all(replays);
}
