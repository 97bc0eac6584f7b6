//! The demo arena as a Bevy game: an embedded relay and three bots (client-demo's), and the
//! fourth ship flown from the keyboard (arrows or WASD to thrust, space to brace), drawn in
//! 3D with a HUD of the match.
//!
//! `cargo run --release --example arena --features render`, in `bevy/`. For a run without a
//! person: `-- --bot` flies the fourth ship by a bot too, `--seconds S` quits after S seconds
//! and prints the frame times, `--screenshot PATH` saves the window once the ships have met
//! (and fails the run unless it shows at least two of them, each where it is, in its colour).

use bevy::core_pipeline::tonemapping::Tonemapping;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use client_demo::arena::{self, Settings, Ship};
use client_demo::bots::{Bot, BotKind};
use client_demo::keys::Keys;
use client_demo::local::{self, LocalOptions};
use client_demo::view;
use springlock_bevy::prelude::*;
use springlock_net::{JoinRequest, Role, Session, TcpTransport, Welcome};
use springlock_sim::Scalar;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The bots of the embedded match; the player is the fourth.
const BOTS: u8 = 3;

/// How long the match runs, at the demo's 60 ticks a second: ten minutes.
const TICKS: u64 = 60 * 60 * 10;

/// The screenshot is taken at this tick: the ships have closed in and rammed.
const SCREENSHOT_TICK: u64 = 900;

/// What the command line asks for.
#[derive(Resource, Clone, Debug, Default)]
struct Args {
    bot: bool,
    seconds: Option<f64>,
    screenshot: Option<PathBuf>,
}

impl Args {
    fn parse() -> anyhow::Result<Self> {
        let mut args = Self::default();
        let mut given = std::env::args().skip(1);
        while let Some(arg) = given.next() {
            let mut value = || {
                given
                    .next()
                    .ok_or_else(|| anyhow::anyhow!("{arg} wants a value"))
            };
            match arg.as_str() {
                "--bot" => args.bot = true,
                "--seconds" => args.seconds = Some(value()?.parse()?),
                "--screenshot" => args.screenshot = Some(value()?.into()),
                other => anyhow::bail!(
                    "unknown argument {other} (--bot, --seconds S, --screenshot PATH)"
                ),
            }
        }
        Ok(args)
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse()?;
    let listener = Arc::new(std::net::TcpListener::bind("127.0.0.1:0")?);
    let addr = listener.local_addr()?;
    let stop = Arc::new(AtomicBool::new(false));
    let options = LocalOptions {
        peers: BOTS,
        guests: 1,
        ticks: TICKS,
        listener: Some(listener),
        stop: stop.clone(),
        ..LocalOptions::new()
    };
    let relay = std::thread::spawn(move || local::run(&options, |_| {}));
    let token = local::token(Role::Player, "you");
    let request = JoinRequest {
        match_id: local::MATCH_ID.into(),
        token,
        settings: Settings::DEMO.to_bytes(),
        rejoin: None,
    };
    let transport = TcpTransport::connect(addr)?;
    let session = Session::join(Box::new(transport), request, Duration::from_secs(10));

    let window = Window {
        title: "springlock arena".into(),
        resolution: (1024, 768).into(),
        ..default()
    };
    let exit = App::new()
        .add_plugins(DefaultPlugins.set(WindowPlugin {
            primary_window: Some(window),
            ..default()
        }))
        .add_plugins(SpringlockPlugin::default())
        .insert_resource(Springlock::join(session, build))
        .insert_resource(ClearColor(Color::srgb(0.06, 0.06, 0.09)))
        .insert_resource(args.clone())
        .init_resource::<Pilot>()
        .init_resource::<Verdict>()
        .init_resource::<FrameTimes>()
        .init_resource::<Shot>()
        .add_systems(Startup, setup)
        .add_systems(FixedUpdate, fly.in_set(SpringlockSet::Input))
        .add_systems(Update, (keyboard, follow_the_match))
        .add_systems(
            Update,
            (dress_nodes, draw_springs, frame_the_ships, show_hud).after(SpringlockSet::Mirror),
        )
        .add_systems(Update, (time_frames, finish))
        .run();
    stop.store(true, Ordering::Relaxed);
    let reports = relay
        .join()
        .map_err(|_| anyhow::anyhow!("the relay panicked"))??;
    let desyncs: usize = reports.iter().map(|r| r.desyncs.len()).sum();
    println!(
        "the bots played {} ticks, {desyncs} desyncs",
        reports[0].final_tick
    );
    anyhow::ensure!(exit.is_success(), "{exit:?}");
    Ok(())
}

/// The arena from the welcome's settings, the player's ship answering at once.
fn build(session: Session, welcome: &Welcome) -> anyhow::Result<Lockstep> {
    let settings = Settings::from_bytes(&welcome.settings)?;
    let arena = arena::build(&settings, welcome.tick_rate)?;
    let lockstep = Lockstep::new(session, arena.sim).with_commands(client_demo::brace::command);
    Ok(lockstep.with_prediction(Prediction::default()))
}

/// Who flies the player's ship, and the ships to find it among.
#[derive(Resource, Default)]
struct Pilot {
    keys: Keys,
    bot: Option<Bot>,
    ships: Vec<Ship>,
}

impl Pilot {
    fn own(&self, status: &MatchStatus) -> Option<&Ship> {
        self.ships.get(usize::from(status.player?.0))
    }
}

/// The keys held, as the browser's page names them (Bevy's `KeyCode` prints those names).
fn keyboard(keys: Res<ButtonInput<KeyCode>>, mut pilot: ResMut<Pilot>) {
    for key in keys.get_just_pressed() {
        pilot.keys.set(&format!("{key:?}"), true);
    }
    for key in keys.get_just_released() {
        pilot.keys.set(&format!("{key:?}"), false);
    }
}

/// This tick's input: the keys' thrust on the ship's thrusters and a brace if asked for, or
/// the bot's decision.
fn fly(
    mut springlock: ResMut<Springlock>,
    status: Res<MatchStatus>,
    mut pilot: ResMut<Pilot>,
    mut input: ResMut<TickInput>,
) {
    let (Some(lockstep), Some(me)) = (springlock.lockstep(), status.player) else {
        return;
    };
    let world = lockstep.sim().world();
    let Pilot { keys, bot, ships } = &mut *pilot;
    let Some(ship) = ships.get(usize::from(me.0)) else {
        return;
    };
    if let Some(bot) = bot {
        input.0 = bot.decide(world, usize::from(me.0), ships);
        return;
    }
    input.forces = keys.thrust().map_or(Vec::new(), |newtons| {
        client_demo::bots::thrust(world, ship, newtons)
    });
    if keys.take_brace() {
        input.command = client_demo::brace::BRACE.to_vec();
    }
}

/// What the HUD says of the match's agreement and end.
#[derive(Resource, Default)]
struct Verdict {
    desync: Option<String>,
    over: Option<String>,
}

/// The ships once welcomed; the verdict from the match's events.
fn follow_the_match(
    mut events: MessageReader<MatchEvent>,
    mut pilot: ResMut<Pilot>,
    mut verdict: ResMut<Verdict>,
    args: Res<Args>,
) {
    for event in events.read() {
        match event {
            MatchEvent::Welcomed(welcome) => {
                let settings = Settings::from_bytes(&welcome.settings).unwrap_or(Settings::DEMO);
                if let Ok(arena) = arena::build(&settings, welcome.tick_rate) {
                    pilot.ships = arena.ships;
                }
                let me = welcome.player.0;
                pilot.bot = args
                    .bot
                    .then(|| Bot::new(BotKind::Chaser, settings.seed, me));
            }
            MatchEvent::Desync(desync) => {
                let players: Vec<u8> = desync.disagreeing().iter().map(|p| p.0).collect();
                let tick = desync.tick.0;
                verdict.desync = Some(format!("DESYNC at tick {tick}: players {players:?}"));
            }
            MatchEvent::DesyncReport(report) => verdict.desync = Some(report.to_string()),
            MatchEvent::Ended(why) => verdict.over = Some(format!("the match ended: {why}")),
            MatchEvent::Disconnected(why) => verdict.over = Some(why.to_string()),
            MatchEvent::BuildFailed(why) => verdict.over = Some(why.clone()),
            _ => {}
        }
    }
}

/// A sphere per node, in its structure's colour (a piece that breaks off takes a colour of
/// its own), 0.4 of its radius so that the springs between show.
fn dress_nodes(
    mut commands: Commands,
    mut nodes: Query<(Entity, &MirroredNode, &mut Transform, Has<Mesh3d>), Changed<MirroredNode>>,
    mut springlock: ResMut<Springlock>,
    mut palette: Local<Palette>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let Some(lockstep) = springlock.lockstep() else {
        return;
    };
    let world = lockstep.sim().world();
    let sphere = palette
        .sphere
        .get_or_insert_with(|| meshes.add(Sphere::new(1.0).mesh().ico(1).unwrap()))
        .clone();
    for (entity, node, mut at, dressed) in &mut nodes {
        let material = palette.material(node.structure.0, &mut materials);
        let mut entity = commands.entity(entity);
        entity.insert(MeshMaterial3d(material));
        if !dressed {
            let row = world.nodes().row_of(node.id);
            let radius = row.map_or(0.1, |r| world.nodes().radii()[r].to_f64());
            at.scale = Vec3::splat((radius as f32 / 2.5).max(0.06));
            entity.insert(Mesh3d(sphere.clone()));
        }
    }
}

/// The node mesh and a material per colour, made once.
#[derive(Default)]
struct Palette {
    sphere: Option<Handle<Mesh>>,
    materials: HashMap<[u8; 3], Handle<StandardMaterial>>,
}

impl Palette {
    fn material(
        &mut self,
        structure: u32,
        materials: &mut Assets<StandardMaterial>,
    ) -> Handle<StandardMaterial> {
        let rgb = view::colour(structure);
        let handle = self.materials.entry(rgb).or_insert_with(|| {
            // Unlit: flat colours as the browser draws them, and cheap on a software
            // renderer.
            materials.add(StandardMaterial {
                base_color: srgb(rgb).into(),
                unlit: true,
                ..default()
            })
        });
        handle.clone()
    }
}

fn srgb([r, g, b]: [u8; 3]) -> Srgba {
    Srgba::rgb_u8(r, g, b)
}

/// Every spring a line in its structure's colour, and a ring around the player's ship.
fn draw_springs(
    lines: Res<SpringLines>,
    status: Res<MatchStatus>,
    pilot: Res<Pilot>,
    nodes: Query<(&MirroredNode, &Transform)>,
    mut gizmos: Gizmos,
) {
    for line in &lines.0 {
        let [a, b] = line.ends;
        gizmos.line(a, b, srgb(view::colour(line.structure.0)));
    }
    if let Some(centre) = pilot
        .own(&status)
        .and_then(|ship| centre(ship, nodes.iter()))
    {
        let flat = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
        gizmos.circle(Isometry3d::new(centre, flat), 1.6, Color::WHITE);
    }
}

/// The middle of a ship's nodes as drawn.
fn centre<'a>(
    ship: &Ship,
    nodes: impl Iterator<Item = (&'a MirroredNode, &'a Transform)>,
) -> Option<Vec3> {
    let (sum, count) = nodes
        .filter(|(node, _)| ship.nodes.contains(&node.id))
        .fold((Vec3::ZERO, 0), |(sum, n), (_, at)| {
            (sum + at.translation, n + 1)
        });
    (count > 0).then(|| sum / count as f32)
}

/// The camera and the HUD.
fn setup(mut commands: Commands) {
    commands.spawn((
        Camera3d::default(),
        // Flat colours, exactly the palette's, for the screenshot's check too.
        Msaa::Off,
        Tonemapping::None,
        Transform::from_xyz(0.0, 40.0, 20.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        Text::new("joining..."),
        TextFont::from_font_size(16.0),
        Node {
            position_type: PositionType::Absolute,
            top: px(8),
            left: px(8),
            ..default()
        },
    ));
}

/// The camera framing the ships, following the player's own when they spread wide (but for
/// a bot's, which nobody watches closely), eased as the browser's is.
fn frame_the_ships(
    args: Res<Args>,
    status: Res<MatchStatus>,
    pilot: Res<Pilot>,
    nodes: Query<(&MirroredNode, &Transform), Without<Camera3d>>,
    mut camera: Single<&mut Transform, With<Camera3d>>,
    mut eased: Local<Option<view::Camera>>,
) {
    let flat = |at: Vec3| [f64::from(at.x), f64::from(at.z)];
    let centres: Vec<Option<[f64; 2]>> = pilot
        .ships
        .iter()
        .map(|ship| centre(ship, nodes.iter()).map(flat))
        .collect();
    let own = status.player.filter(|_| !args.bot);
    let own = own.and_then(|p| *centres.get(usize::from(p.0))?);
    let points = centres.into_iter().flatten();
    let target = view::Camera::framing(points, own);
    let eased = eased.get_or_insert(target);
    eased.ease(&target, 0.08);
    let look = Vec3::new(eased.centre[0] as f32, 0.0, eased.centre[1] as f32);
    let back = Vec3::new(0.0, 1.0, 0.55).normalize() * (eased.half_width as f32 * 2.1);
    **camera = Transform::from_translation(look + back).looking_at(look, Vec3::Y);
}

/// The HUD: tick, players, input delay, round trip and the desync verdict.
fn show_hud(
    status: Res<MatchStatus>,
    verdict: Res<Verdict>,
    times: Res<FrameTimes>,
    mut text: Single<&mut Text>,
) {
    let rtt = status
        .round_trip
        .map_or("-".into(), |r| format!("{:.1} ms", r.as_secs_f64() * 1e3));
    let confirmed = status.confirmed.map_or("-".into(), |t| t.0.to_string());
    let agreement = verdict.desync.as_deref().unwrap_or("every hash agrees");
    let mut hud = format!(
        "tick {} (confirmed {confirmed})   players {}   delay {} ticks   round trip {rtt}\n{agreement}\nframe {:.1} ms   arrows/WASD thrust, space braces",
        status.predicted.0,
        status.players.len(),
        status.input_delay,
        times.mean_ms(),
    );
    if let Some(over) = &verdict.over {
        hud.push('\n');
        hud.push_str(over);
    }
    text.0 = hud;
}

/// Every frame's time after the first second, for the figures.
#[derive(Resource, Default)]
struct FrameTimes(Vec<f64>);

impl FrameTimes {
    fn mean_ms(&self) -> f64 {
        let recent = &self.0[self.0.len().saturating_sub(120)..];
        recent.iter().sum::<f64>() / recent.len().max(1) as f64
    }
}

fn time_frames(time: Res<Time<Real>>, mut times: ResMut<FrameTimes>) {
    if time.elapsed_secs_f64() > 1.0 {
        times.0.push(time.delta_secs_f64() * 1e3);
    }
}

/// The screenshot: where each ship's nodes were on the screen when it was asked for (and in
/// which colour), and once taken, how many ships it shows.
#[derive(Resource, Default)]
struct Shot {
    asked: Option<Vec<Vec<Drawn>>>,
    ships_shown: Option<usize>,
}

/// A node on the screen: its pixel, and its structure's colour.
type Drawn = (Vec2, [u8; 3]);

/// Where each ship's nodes are on the screen.
fn ships_on_screen(
    pilot: &Pilot,
    nodes: &Query<(&MirroredNode, &Transform), Without<Camera3d>>,
    camera: (&Camera, &GlobalTransform),
) -> Vec<Vec<Drawn>> {
    let (camera, from) = camera;
    let place = |(node, at): (&MirroredNode, &Transform)| {
        let pixel = camera.world_to_viewport(from, at.translation).ok()?;
        Some((pixel, view::colour(node.structure.0)))
    };
    let ship = |ship: &Ship| {
        let on = nodes
            .iter()
            .filter(|(node, _)| ship.nodes.contains(&node.id));
        on.filter_map(place).collect()
    };
    pilot.ships.iter().map(ship).collect()
}

/// Counts the ships the screenshot shows: those with at least a quarter of their nodes (and
/// five) drawn in their colours where they were (within 3 pixels: the capture comes a frame
/// or two later). Rocks and the HUD cannot pass for a ship.
fn count_ships_shown(captured: On<ScreenshotCaptured>, mut shot: ResMut<Shot>) {
    let (Ok(image), Some(ships)) = (captured.image.clone().try_into_dynamic(), &shot.asked) else {
        return;
    };
    let image = image.to_rgb8();
    let near = |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= 4);
    let drawn = |&(at, colour): &Drawn| {
        let (x, y) = (at.x.round() as i64, at.y.round() as i64);
        (-3..=3).any(|dy| {
            (-3..=3).any(|dx| {
                let (px, py) = (x + dx, y + dy);
                let inside = (0..i64::from(image.width())).contains(&px)
                    && (0..i64::from(image.height())).contains(&py);
                inside && near(image.get_pixel(px as u32, py as u32).0, colour)
            })
        })
    };
    let shown = ships
        .iter()
        .filter(|nodes| {
            let hits = nodes.iter().filter(|n| drawn(n)).count();
            hits >= 5 && hits * 4 >= nodes.len()
        })
        .count();
    shot.ships_shown = Some(shown);
}

/// The screenshot once the ships have met, and the exit after `--seconds` (a failure if the
/// screenshot shows fewer than two ships).
#[allow(clippy::too_many_arguments)]
fn finish(
    mut commands: Commands,
    args: Res<Args>,
    status: Res<MatchStatus>,
    pilot: Res<Pilot>,
    nodes: Query<(&MirroredNode, &Transform), Without<Camera3d>>,
    camera: Single<(&Camera, &GlobalTransform)>,
    time: Res<Time<Real>>,
    times: Res<FrameTimes>,
    mut shot: ResMut<Shot>,
    mut exit: MessageWriter<AppExit>,
) {
    if let Some(path) = &args.screenshot
        && shot.asked.is_none()
        && status.confirmed.is_some_and(|t| t.0 >= SCREENSHOT_TICK)
    {
        shot.asked = Some(ships_on_screen(&pilot, &nodes, *camera));
        commands
            .spawn(Screenshot::primary_window())
            .observe(save_to_disk(path.clone()))
            .observe(count_ships_shown);
    }
    if args.seconds.is_some_and(|s| time.elapsed_secs_f64() >= s) {
        let mut sorted = times.0.clone();
        sorted.sort_by(f64::total_cmp);
        let at = |q: f64| {
            sorted
                .get(((sorted.len() as f64 - 1.0) * q) as usize)
                .copied()
                .unwrap_or(0.0)
        };
        let mean = sorted.iter().sum::<f64>() / sorted.len().max(1) as f64;
        println!(
            "{} frames: mean {mean:.2} ms, median {:.2} ms, p99 {:.2} ms (tick {})",
            sorted.len(),
            at(0.5),
            at(0.99),
            status.predicted.0
        );
        if args.screenshot.is_none() {
            exit.write(AppExit::Success);
            return;
        }
        let ships = shot.ships_shown.unwrap_or(0);
        println!(
            "the screenshot shows {ships} of the {} ships",
            pilot.ships.len()
        );
        exit.write(match ships >= 2 {
            true => AppExit::Success,
            false => AppExit::error(),
        });
    }
}
