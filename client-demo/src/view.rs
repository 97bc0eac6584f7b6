//! The top view that every picture of the arena shares (the PNG frames and the browser's
//! canvas): an orthographic projection looking down the y axis (x right, z down), and a
//! colour per structure, so a piece that breaks off shows in a colour of its own.

/// World units from the centre of the view to its edge.
pub const HALF_WIDTH: f64 = 18.0;

/// Where the point at `x`, `z` lands in a square picture `size` pixels wide.
pub fn project(x: f64, z: f64, size: f64) -> (f64, f64) {
    let to_picture = |c: f64| (c / HALF_WIDTH + 1.0) * 0.5 * size;
    (to_picture(x), to_picture(z))
}

/// A colour for a structure id, the same in every picture.
pub fn colour(id: u32) -> [u8; 3] {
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
