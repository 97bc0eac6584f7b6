//! What the page's script sees: a [`Page`] to make, feed keys and redraw from every
//! `requestAnimationFrame` callback.

use crate::canvas::{centre, draw};
use crate::play::{Peer, Timing};
use client_demo::keys::Keys;
use client_demo::view::Camera;
use springlock_net::{Smoothing, Token, WebSocketTransport};
use std::fmt::Write;
use std::time::Duration;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use web_sys::{CanvasRenderingContext2d, HtmlCanvasElement, Performance};

/// One peer of a match, drawn on a canvas.
#[wasm_bindgen]
pub struct Page {
    peer: Peer,
    keys: Keys,
    canvas: HtmlCanvasElement,
    ctx: CanvasRenderingContext2d,
    clock: Performance,
    /// The work of one redraw: applying frames, sending input, drawing.
    work: Timing,
    /// Where each node is drawn: between ticks, corrections eased out.
    smoothing: Smoothing,
    /// The view, eased towards a framing of the ships each redraw.
    camera: Camera,
    /// Where our ship was drawn last (x, z), if we fly one.
    own_drawn: Option<[f64; 2]>,
}

/// The share of the way to its framing the camera moves each redraw (at 60 redraws a second,
/// most of the way in a quarter of a second).
const CAMERA_EASE: f64 = 0.12;

#[wasm_bindgen]
impl Page {
    /// Joins the match that `token` (its text form) names, through the relay's WebSocket
    /// endpoint at `url` (`ws://host:port/`), and draws it on `canvas`.
    #[wasm_bindgen(constructor)]
    pub fn new(canvas: HtmlCanvasElement, url: &str, token: &str) -> Result<Page, JsError> {
        let token: Token = token.parse()?;
        let transport = WebSocketTransport::connect(url)?;
        let ctx = canvas
            .get_context("2d")
            .ok()
            .flatten()
            .and_then(|c| c.dyn_into::<CanvasRenderingContext2d>().ok())
            .ok_or_else(|| JsError::new("the canvas has no 2d context"))?;
        let clock = web_sys::window()
            .and_then(|w| w.performance())
            .ok_or_else(|| JsError::new("no performance clock"))?;
        Ok(Self {
            peer: Peer::join(Box::new(transport), token),
            keys: Keys::default(),
            canvas,
            ctx,
            clock,
            work: Timing::default(),
            smoothing: Smoothing::default(),
            camera: Camera::ARENA,
            own_drawn: None,
        })
    }

    /// A key went down or up (`KeyboardEvent.code`); whether it steers or braces the ship.
    pub fn key(&mut self, code: &str, down: bool) -> bool {
        self.keys.set(code, down)
    }

    /// Lets go of every key (the page lost focus, so their key-ups will not come).
    pub fn release_keys(&mut self) {
        self.keys.release_all();
    }

    /// One redraw: play what is ready, then draw.
    pub fn redraw(&mut self) {
        let clock = self.clock.clone();
        let now = move || clock.now();
        let start = now();
        let brace = self.keys.take_brace();
        self.peer.redraw(self.keys.thrust(), brace, &now);
        if let Some(game) = self.peer.game_mut() {
            let size = f64::from(self.canvas.width());
            let at = Duration::from_secs_f64(now().max(0.0) / 1000.0);
            let positions = self.smoothing.positions(&mut game.lockstep, at);
            let world = game.lockstep.sim().world();
            let ships = game
                .ships
                .iter()
                .filter_map(|s| centre(world, positions, s));
            let follow = game.own_ship().and_then(|s| centre(world, positions, s));
            self.own_drawn = follow;
            self.camera
                .ease(&Camera::framing(ships, follow), CAMERA_EASE);
            let own = game.own_ship();
            draw(&self.ctx, size, world, positions, &self.camera, own);
        }
        self.work.add(now() - start);
    }

    /// The tick whose frame is applied next (0 until welcomed).
    pub fn tick(&self) -> f64 {
        self.peer
            .game()
            .map_or(0.0, |g| g.lockstep.next_tick().0 as f64)
    }

    /// Every applied tick's hash as `tick:hash` (hex), comma-separated, for tests.
    pub fn hashes(&self) -> String {
        let mut out = String::new();
        for (tick, hash) in self.peer.hashes() {
            let _ = write!(
                out,
                "{}{}:{hash:016x}",
                if out.is_empty() { "" } else { "," },
                tick.0
            );
        }
        out
    }

    /// Why the match is over for this page, once it is.
    pub fn over(&self) -> Option<String> {
        self.peer.over().map(str::to_string)
    }

    /// The HUD's lines.
    pub fn hud(&self) -> String {
        let Some(game) = self.peer.game() else {
            return match self.peer.over() {
                Some(why) => why.to_string(),
                None => "joining…".to_string(),
            };
        };
        let l = &game.lockstep;
        let next = l.next_tick();
        let delay = l.session().input_delay(next);
        let mut hud = format!(
            "tick {} · {} players · input delay {delay} ticks",
            next.0,
            self.peer.roster().len()
        );
        if let Some(rtt) = l.session().rtt() {
            let _ = write!(hud, " · rtt {} ms", rtt.as_millis());
        }
        hud.push('\n');
        match game.own_ship() {
            Some(_) => {
                let _ = write!(
                    hud,
                    "you: player {} (ringed) · arrows or WASD to thrust, space to brace",
                    game.player.0
                );
            }
            None => hud.push_str("watching"),
        }
        let ahead = l.predicted_tick().since(next);
        let seconds = self.peer.hashes().len() as f64 / f64::from(self.tick_rate().max(1));
        let rollbacks = l.prediction_stats().rollbacks as f64 / seconds.max(1.0);
        if l.prediction().is_some() && !l.spectating() {
            let _ = write!(
                hud,
                " · predicted tick {} (+{ahead}) · {rollbacks:.1} rollbacks/s",
                l.predicted_tick().0
            );
        }
        hud.push('\n');
        hud.push_str(
            self.peer
                .desync()
                .unwrap_or("hashes: no desync announced by the relay"),
        );
        let (step, work) = (self.peer.step_time(), self.work);
        let _ = write!(
            hud,
            "\nstep {:.2} ms (max {:.2}) · redraw {:.2} ms (max {:.2})",
            step.mean(),
            step.max(),
            work.mean(),
            work.max()
        );
        let traffic = l.session().traffic();
        // Per tick this page applied: a spectator joins from a checkpoint, not from tick 0.
        let ticks = self.peer.hashes().len().max(1) as f64;
        let _ = write!(
            hud,
            " · {:.0} B/tick in, {:.0} out",
            traffic.received as f64 / ticks,
            traffic.sent as f64 / ticks
        );
        if let Some(why) = self.peer.over() {
            let _ = write!(hud, "\n{why}");
        }
        hud
    }

    /// The figures a test reads: step and redraw means and maxima (ms), bytes, and what
    /// prediction did.
    pub fn stats(&self) -> String {
        let (step, work) = (self.peer.step_time(), self.work);
        let lockstep = self.peer.game().map(|g| &g.lockstep);
        let traffic = lockstep.map(|l| l.session().traffic()).unwrap_or_default();
        let p = lockstep.map(|l| l.prediction_stats()).unwrap_or_default();
        format!(
            "{{\"step_ms\":{:.4},\"step_max_ms\":{:.4},\"redraw_ms\":{:.4},\"redraw_max_ms\":{:.4},\"sent\":{},\"received\":{},\"rollbacks\":{},\"resimulated_ticks\":{},\"max_rollback_depth\":{},\"corrections\":{},\"camera\":[{:.3},{:.3},{:.3}],\"own\":{}}}",
            step.mean(),
            step.max(),
            work.mean(),
            work.max(),
            traffic.sent,
            traffic.received,
            p.rollbacks,
            p.resimulated_ticks,
            p.max_rollback_depth,
            self.smoothing.corrections(),
            self.camera.centre[0],
            self.camera.centre[1],
            self.camera.half_width,
            self.own_drawn
                .map_or("null".into(), |[x, z]| format!("[{x:.3},{z:.3}]")),
        )
    }

    /// The match's tick rate, once welcomed.
    fn tick_rate(&self) -> u16 {
        let welcome = self
            .peer
            .game()
            .and_then(|g| g.lockstep.session().welcome());
        welcome.map_or(60, |w| w.tick_rate)
    }
}
