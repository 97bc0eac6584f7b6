//! springlock's demo in a browser: one peer of a local match, compiled to
//! `wasm32-unknown-unknown` with wasm-bindgen. The page (`static/index.html`) makes a
//! `Page` (wasm32 only) from the relay's WebSocket address and a join token, and calls
//! `Page::redraw` from `requestAnimationFrame`; the peer's logic is in [`play`], the drawing
//! in `canvas`, the keyboard in [`client_demo::keys`].
//!
//! Built by `web/build.sh` into `web/pkg`; `client-demo web` serves it beside a relay and
//! three bots.
#![forbid(unsafe_code)]

pub mod play;

#[cfg(all(target_family = "wasm", target_os = "unknown"))]
mod canvas;
#[cfg(all(target_family = "wasm", target_os = "unknown"))]
mod page;
#[cfg(all(target_family = "wasm", target_os = "unknown"))]
pub use page::Page;
