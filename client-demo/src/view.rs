//! The top view that every picture of the arena shares (the PNG frames and the browser's
//! canvas): an orthographic projection looking down the y axis (x right, z down) through a
//! [`Camera`] (the whole arena, or one framing the ships and following the player's own),
//! and a colour per structure, so a piece that breaks off shows in a colour of its own.

/// World units from the centre of the whole arena's view to its edge.
pub const HALF_WIDTH: f64 = 18.0;

/// The least a framing camera shows from its centre to its edge: a ship and some room.
pub const MIN_HALF_WIDTH: f64 = 6.0;

/// A square window on the arena's top view: its centre (x, z) and half its width.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The point in the middle of the picture.
    pub centre: [f64; 2],
    /// World units from the centre to the edge.
    pub half_width: f64,
}

impl Camera {
    /// The whole arena, as the PNG frames show it.
    pub const ARENA: Self = Self {
        centre: [0.0, 0.0],
        half_width: HALF_WIDTH,
    };

    /// Where the point at `x`, `z` lands in a square picture `size` pixels wide.
    pub fn project(&self, x: f64, z: f64, size: f64) -> (f64, f64) {
        let to_picture = |c: f64, centre: f64| ((c - centre) / self.half_width + 1.0) * 0.5 * size;
        (to_picture(x, self.centre[0]), to_picture(z, self.centre[1]))
    }

    /// A view centred on `follow` (the player's own ship) wide enough for every one of
    /// `points` (the ships) with a margin, within [`MIN_HALF_WIDTH`] and the whole arena's
    /// width; centred on the points if there is nothing to follow.
    pub fn framing(points: impl IntoIterator<Item = [f64; 2]>, follow: Option<[f64; 2]>) -> Self {
        let points: Vec<[f64; 2]> = points.into_iter().collect();
        let Some(centre) = follow.or_else(|| middle(&points)) else {
            return Self::ARENA;
        };
        let reach = points
            .iter()
            .map(|p| (p[0] - centre[0]).abs().max((p[1] - centre[1]).abs()))
            .fold(0.0, f64::max);
        Self {
            centre,
            half_width: (reach * 1.2 + 2.0).clamp(MIN_HALF_WIDTH, HALF_WIDTH * 1.5),
        }
    }

    /// Moves this camera `share` (0 to 1) of the way to `target`: a camera eased each redraw
    /// glides where the framing jumps.
    pub fn ease(&mut self, target: &Self, share: f64) {
        let share = share.clamp(0.0, 1.0);
        for (c, t) in self.centre.iter_mut().zip(target.centre) {
            *c += (t - *c) * share;
        }
        self.half_width += (target.half_width - self.half_width) * share;
    }
}

/// The middle of the box around `points`.
fn middle(points: &[[f64; 2]]) -> Option<[f64; 2]> {
    let first = *points.first()?;
    let (lo, hi) = points.iter().fold((first, first), |(lo, hi), p| {
        (
            [lo[0].min(p[0]), lo[1].min(p[1])],
            [hi[0].max(p[0]), hi[1].max(p[1])],
        )
    });
    Some([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0])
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_framing_follows_our_ship_and_keeps_every_ship_in_sight() {
        let ships = [[4.0, 0.0], [-2.0, 3.0], [10.0, -1.0]];
        let camera = Camera::framing(ships, Some(ships[0]));
        assert_eq!(camera.centre, ships[0]);
        for [x, z] in ships {
            let (px, pz) = camera.project(x, z, 100.0);
            assert!(
                (0.0..=100.0).contains(&px) && (0.0..=100.0).contains(&pz),
                "{x} {z}"
            );
        }
        assert!(
            camera.half_width < HALF_WIDTH,
            "closer than the whole arena"
        );
        let alone = Camera::framing([[1.0, 1.0]], None);
        assert_eq!(
            (alone.centre, alone.half_width),
            ([1.0, 1.0], MIN_HALF_WIDTH)
        );
        let far = Camera::framing([[0.0, 0.0], [500.0, 0.0]], Some([0.0, 0.0]));
        assert_eq!(far.half_width, HALF_WIDTH * 1.5, "never wider than that");
        assert_eq!(Camera::framing([], None), Camera::ARENA);
    }

    #[test]
    fn an_eased_camera_glides_to_its_target() {
        let mut camera = Camera::ARENA;
        let target = Camera {
            centre: [10.0, -10.0],
            half_width: 8.0,
        };
        camera.ease(&target, 0.5);
        assert_eq!(camera.centre, [5.0, -5.0]);
        assert_eq!(camera.half_width, 13.0);
        camera.ease(&target, 1.0);
        assert_eq!(camera, target);
    }

    #[test]
    fn the_arena_view_maps_its_edges_to_the_pictures() {
        assert_eq!(
            Camera::ARENA.project(-HALF_WIDTH, HALF_WIDTH, 512.0),
            (0.0, 512.0)
        );
        assert_eq!(Camera::ARENA.project(0.0, 0.0, 512.0), (256.0, 256.0));
    }
}
