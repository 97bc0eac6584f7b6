//! The arena drawn on a 2D canvas in the shared top view ([`client_demo::view`]): every spring
//! a line in its structure's colour, every node a dot, the player's own ship ringed. A piece
//! that breaks off becomes a structure of its own, so it shows in a colour of its own. Nodes
//! are drawn where [`springlock_net::Smoothing`] puts them, through a camera that frames the
//! ships and follows the player's own.

use client_demo::arena::Ship;
use client_demo::view::{Camera, colour};
use springlock_sim::{Fixed, World};
use web_sys::CanvasRenderingContext2d;

fn css([r, g, b]: [u8; 3]) -> String {
    format!("rgb({r} {g} {b})")
}

/// The middle of `ship`'s nodes still in `world`, drawn at `positions` (by row), on the
/// ground plane (x, z).
pub fn centre(world: &World<Fixed>, positions: &[glam::Vec3], ship: &Ship) -> Option<[f64; 2]> {
    let nodes = world.nodes();
    let live: Vec<glam::Vec3> = ship
        .nodes
        .iter()
        .filter_map(|&n| positions.get(nodes.row_of(n)?).copied())
        .collect();
    let sum: glam::Vec3 = live.iter().sum();
    let mean = sum / live.len().max(1) as f32;
    (!live.is_empty()).then(|| [f64::from(mean.x), f64::from(mean.z)])
}

/// Draws `world`'s nodes at `positions` (by row) through `camera`, filling a square canvas
/// `size` pixels wide; `own` is the ship to ring.
pub fn draw(
    ctx: &CanvasRenderingContext2d,
    size: f64,
    world: &World<Fixed>,
    positions: &[glam::Vec3],
    camera: &Camera,
    own: Option<&Ship>,
) {
    ctx.set_fill_style_str("rgb(16 16 22)");
    ctx.fill_rect(0.0, 0.0, size, size);
    let at: Vec<(f64, f64)> = positions
        .iter()
        .map(|p| camera.project(f64::from(p.x), f64::from(p.z), size))
        .collect();
    let structures = world.nodes().structures();
    // Springs: one path per colour, so a frame strokes a handful of paths, not thousands.
    let springs = world.springs().ends();
    let mut by_colour: Vec<([u8; 3], Vec<[u32; 2]>)> = Vec::new();
    for &ends in springs {
        let c = colour(structures[ends[0] as usize].0);
        match by_colour.iter_mut().find(|(k, _)| *k == c) {
            Some((_, list)) => list.push(ends),
            None => by_colour.push((c, vec![ends])),
        }
    }
    ctx.set_line_width(1.5);
    for (c, list) in &by_colour {
        ctx.set_stroke_style_str(&css(*c));
        ctx.begin_path();
        for [a, b] in list {
            let (ax, az) = at[*a as usize];
            let (bx, bz) = at[*b as usize];
            ctx.move_to(ax, az);
            ctx.line_to(bx, bz);
        }
        ctx.stroke();
    }
    for ((x, z), s) in at.iter().zip(structures) {
        ctx.set_fill_style_str(&css(colour(s.0)));
        ctx.fill_rect(x - 2.0, z - 2.0, 4.0, 4.0);
    }
    if let Some([x, z]) = own.and_then(|ship| centre(world, positions, ship)) {
        let (cx, cz) = camera.project(x, z, size);
        ctx.set_stroke_style_str("white");
        ctx.set_line_width(1.0);
        ctx.begin_path();
        let radius = size * 1.3 / camera.half_width;
        let _ = ctx.arc(cx, cz, radius, 0.0, std::f64::consts::TAU);
        ctx.stroke();
    }
}
