//! Pictures of the arena as PNG images: a top-down orthographic view (x right, z down), each
//! structure in its own colour, so a person can see ships bend and break.

use springlock_sim::{Fixed, World};
use std::path::Path;

/// Pixels per side.
const SIZE: usize = 512;
/// World units from the centre to the picture's edge.
const HALF_WIDTH: f64 = 18.0;

/// A colour for a structure id, the same in every image.
fn colour(id: u32) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 8] = [
        [230, 80, 60],
        [70, 160, 230],
        [240, 200, 60],
        [120, 210, 100],
        [200, 110, 220],
        [250, 150, 70],
        [90, 220, 210],
        [220, 220, 220],
    ];
    PALETTE[(id as usize).wrapping_mul(2_654_435_761) % PALETTE.len()]
}

/// Writes the world as `dir/arena-TICK.png`.
pub fn write_image(world: &World<Fixed>, dir: &Path) -> anyhow::Result<()> {
    let mut pixels = vec![16u8; SIZE * SIZE * 3];
    let n = world.nodes();
    for (p, s) in n.positions().iter().zip(n.structures()) {
        let [x, _, z] = p.to_f64();
        let px = ((x / HALF_WIDTH + 1.0) * 0.5 * SIZE as f64) as i64;
        let pz = ((z / HALF_WIDTH + 1.0) * 0.5 * SIZE as f64) as i64;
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
