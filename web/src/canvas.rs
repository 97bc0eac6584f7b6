//! The arena drawn on a 2D canvas in the shared top view ([`client_demo::view`]): every spring
//! a line in its structure's colour, every node a dot, the player's own ship ringed. A piece
//! that breaks off becomes a structure of its own, so it shows in a colour of its own.

use client_demo::arena::Ship;
use client_demo::view::{colour, project};
use springlock_sim::{Fixed, World};
use web_sys::CanvasRenderingContext2d;

fn css([r, g, b]: [u8; 3]) -> String {
    format!("rgb({r} {g} {b})")
}

/// Draws `world` filling a square canvas `size` pixels wide; `own` is the ship to ring.
pub fn draw(ctx: &CanvasRenderingContext2d, size: f64, world: &World<Fixed>, own: Option<&Ship>) {
    ctx.set_fill_style_str("rgb(16 16 22)");
    ctx.fill_rect(0.0, 0.0, size, size);
    let nodes = world.nodes();
    let at: Vec<(f64, f64)> = nodes
        .positions()
        .iter()
        .map(|p| {
            let [x, _, z] = p.to_f64();
            project(x, z, size)
        })
        .collect();
    let structures = nodes.structures();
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
    if let Some(ship) = own {
        let live: Vec<(f64, f64)> = ship
            .nodes
            .iter()
            .filter_map(|&n| nodes.row_of(n))
            .map(|row| at[row])
            .collect();
        if !live.is_empty() {
            let n = live.len() as f64;
            let (cx, cz) = live
                .iter()
                .fold((0.0, 0.0), |(sx, sz), (x, z)| (sx + x / n, sz + z / n));
            ctx.set_stroke_style_str("white");
            ctx.set_line_width(1.0);
            ctx.begin_path();
            let _ = ctx.arc(cx, cz, size / 14.0, 0.0, std::f64::consts::TAU);
            ctx.stroke();
        }
    }
}
