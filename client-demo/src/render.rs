//! Pictures of the arena as PNG images, in the shared top view ([`crate::view`]), so a person
//! can see ships bend and break.

use crate::view::{Camera, colour};
use springlock_sim::{Fixed, World};
use std::path::Path;

/// Pixels per side.
const SIZE: usize = 512;

/// Writes the world as `dir/arena-TICK.png`.
pub fn write_image(world: &World<Fixed>, dir: &Path) -> anyhow::Result<()> {
    let mut pixels = vec![16u8; SIZE * SIZE * 3];
    let n = world.nodes();
    for (p, s) in n.positions().iter().zip(n.structures()) {
        let [x, _, z] = p.to_f64();
        let (px, pz) = Camera::ARENA.project(x, z, SIZE as f64);
        let (px, pz) = (px as i64, pz as i64);
        for dy in -2..=2 {
            for dx in -2..=2 {
                let (u, v) = (px + dx, pz + dy);
                if (0..SIZE as i64).contains(&u) && (0..SIZE as i64).contains(&v) {
                    let at = (v as usize * SIZE + u as usize) * 3;
                    pixels[at..at + 3].copy_from_slice(&colour(s.0));
                }
            }
        }
    }
    std::fs::create_dir_all(dir)?;
    let file = std::fs::File::create(dir.join(format!("arena-{:06}.png", world.tick())))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), SIZE as u32, SIZE as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(&pixels)?;
    Ok(())
}
