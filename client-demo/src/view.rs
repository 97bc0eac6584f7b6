//! The top view that every picture of the arena shares (the PNG frames and the browser's
//! canvas): an orthographic projection looking down the y axis (x right, z down) through a
//! [`Camera`] (the whole arena, or one framing the ships and following the player's own),
//! and a colour per structure, so a piece that breaks off shows in a colour of its own.

/// World units from the centre of the whole arena's view to its edge.
pub const HALF_WIDTH: f64 = 18.0;

/// The least a framing camera shows from its centre to its edge: a ship and some room.
pub const MIN_HALF_WIDTH: f64 = 6.0;

/// The most a framing camera shows from its centre to its edge while it keeps every ship in
/// sight; ships spread wider are left to drift out, the player's own kept in the middle.
pub const MAX_FRAMING: f64 = 11.0;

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

    /// A view of every one of `points` (the ships) with a margin, at least
    /// [`MIN_HALF_WIDTH`] wide; if they are spread wider than [`MAX_FRAMING`], a view of that
    /// width centred on `follow` (the player's own ship) instead, or on their middle if there
    /// is nothing to follow.
    pub fn framing(points: impl IntoIterator<Item = [f64; 2]>, follow: Option<[f64; 2]>) -> Self {
        let points: Vec<[f64; 2]> = points.into_iter().collect();
        let Some(first) = points.first().copied() else {
            return follow.map_or(Self::ARENA, |centre| Self {
                centre,
                half_width: MIN_HALF_WIDTH,
            });
        };
        let (lo, hi) = points.iter().fold((first, first), |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        });
        let middle = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let spread = (hi[0] - lo[0]).max(hi[1] - lo[1]) / 2.0;
        let half_width = (spread * 1.15 + 2.5).max(MIN_HALF_WIDTH);
        match follow {
            Some(centre) if half_width > MAX_FRAMING => Self {
                centre,
                half_width: MAX_FRAMING,
            },
            _ => Self {
                centre: middle,
                half_width: half_width.min(HALF_WIDTH * 1.5),
            },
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
    fn the_framing_keeps_every_ship_in_sight_or_follows_ours() {
        let ships = [[4.0, 0.0], [-2.0, 3.0], [6.0, -1.0]];
        let camera = Camera::framing(ships, Some(ships[0]));
        assert_eq!(camera.centre, [2.0, 1.0], "the middle of the ships");
        for [x, z] in ships {
            let (px, pz) = camera.project(x, z, 100.0);
            assert!(
                (5.0..=95.0).contains(&px) && (5.0..=95.0).contains(&pz),
                "{x} {z}"
            );
        }
        assert!(
            camera.half_width < HALF_WIDTH / 2.0,
            "closer than the whole arena"
        );
        let scattered = [[0.0, 0.0], [-15.0, 10.0], [16.0, -12.0]];
        let camera = Camera::framing(scattered, Some([-15.0, 10.0]));
        assert_eq!(
            (camera.centre, camera.half_width),
            ([-15.0, 10.0], MAX_FRAMING)
        );
        let watched = Camera::framing(scattered, None);
        assert_eq!(watched.centre, [0.5, -1.0], "a spectator sees them all");
        assert!(watched.half_width > 16.0);
        let alone = Camera::framing([[1.0, 1.0]], None);
        assert_eq!(
            (alone.centre, alone.half_width),
            ([1.0, 1.0], MIN_HALF_WIDTH)
        );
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
