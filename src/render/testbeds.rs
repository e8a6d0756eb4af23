//! The built-in testbeds drawn as simple 2-D pictures, from the state each
//! env hands over in its `Env::frame` (the drawing lives here, the state
//! stays private to the env).

use super::frame::{Frame, Rgb};

const BACKGROUND: Rgb = [16, 16, 48];
const WALL: Rgb = [70, 90, 200];
const PELLET: Rgb = [250, 200, 160];
const PLAYER: Rgb = [255, 220, 0];
const TRACK: Rgb = [200, 200, 200];
const MOTOR_COLORS: [Rgb; 3] = [[230, 80, 80], [80, 200, 90], [90, 140, 240]];

/// Pixels per tunnel cell.
const CELL: f64 = 20.0;

/// `testbed/tunnel`: the grid of `width × height` cells (`pellets` row-major),
/// walls above and below and at the ends of every row but the tunnel row,
/// the player at `(x, y)`.
pub fn tunnel(
    width: usize,
    height: usize,
    tunnel_row: usize,
    pellets: &[bool],
    at: (usize, usize),
) -> Frame {
    let w = width as f64 * CELL;
    let h = (height + 2) as f64 * CELL;
    let mut f = Frame::new(w as usize + 2 * CELL as usize, h as usize, BACKGROUND);
    let ox = CELL;
    f.rect(0.0, 0.0, w + 2.0 * CELL, CELL / 2.0, WALL);
    f.rect(0.0, h - CELL / 2.0, w + 2.0 * CELL, CELL / 2.0, WALL);
    for row in 0..height {
        if row != tunnel_row {
            let y = (row + 1) as f64 * CELL;
            f.rect(ox - CELL / 2.0, y, CELL / 2.0, CELL, WALL);
            f.rect(ox + w, y, CELL / 2.0, CELL, WALL);
        }
    }
    for (i, &p) in pellets.iter().enumerate() {
        let (cx, cy) = (i % width, i / width);
        if p && (cx, cy) != at {
            let (px, py) = cell_centre(ox, cx, cy);
            f.disc(px, py, 2.5, PELLET);
        }
    }
    let (px, py) = cell_centre(ox, at.0, at.1);
    f.disc(px, py, CELL * 0.4, PLAYER);
    f
}

fn cell_centre(ox: f64, x: usize, y: usize) -> (f64, f64) {
    (ox + (x as f64 + 0.5) * CELL, (y as f64 + 1.5) * CELL)
}

/// `testbed/torque`: a body on a track at position `x` (wrapping every
/// `track` units, so a long run stays in the picture), its speed as an
/// arrow, and the last torque of each motor as a bar (up: positive).
pub fn torque(x: f64, v: f64, torques: &[f64], track: f64) -> Frame {
    let (w, h) = (320.0, 160.0);
    let mut f = Frame::new(w as usize, h as usize, BACKGROUND);
    let ground = 60.0;
    f.rect(0.0, ground, w, 2.0, TRACK);
    let pos = x.rem_euclid(track) / track * (w - 40.0) + 20.0;
    f.rect(pos - 15.0, ground - 20.0, 30.0, 20.0, PLAYER);
    let tip = pos + 30.0 * v.clamp(-3.0, 3.0);
    f.line((pos, ground - 30.0), (tip, ground - 30.0), 3.0, TRACK);
    let mid = 115.0;
    f.rect(0.0, mid, w, 1.0, TRACK);
    for (k, &a) in torques.iter().enumerate() {
        let bar = 40.0 * a.clamp(-1.0, 1.0);
        let x0 = 70.0 + k as f64 * 70.0;
        let (top, height) = if bar >= 0.0 {
            (mid - bar, bar)
        } else {
            (mid, -bar)
        };
        f.rect(x0, top, 40.0, height.max(1.0), MOTOR_COLORS[k % 3]);
    }
    f
}

/// `cartpole`: Gymnasium's picture (cart on a track, pole at angle
/// `theta` from upright, the world ±`x_threshold` wide), half its size.
pub fn cartpole(x: f64, theta: f64, x_threshold: f64) -> Frame {
    let (w, h) = (300.0, 200.0);
    let mut f = Frame::new(w as usize, h as usize, [255, 255, 255]);
    let scale = w / (2.0 * x_threshold);
    let track_y = 150.0;
    f.rect(0.0, track_y, w, 1.0, [0, 0, 0]);
    let cx = x * scale + w / 2.0;
    let (cart_w, cart_h) = (25.0, 15.0);
    f.rect(
        cx - cart_w / 2.0,
        track_y - cart_h,
        cart_w,
        cart_h,
        [0, 0, 0],
    );
    let axle = (cx, track_y - cart_h + 3.0);
    // The pole is 2 × 0.5 m long, as Gymnasium's `length`.
    let len = scale * 1.0;
    let tip = (axle.0 + len * theta.sin(), axle.1 - len * theta.cos());
    f.line(axle, tip, 5.0, [202, 152, 101]);
    f.disc(axle.0, axle.1, 2.5, [129, 132, 203]);
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_player_and_the_pole_are_where_the_state_says() {
        let pellets = vec![true; 16 * 5];
        let f = tunnel(16, 5, 2, &pellets, (3, 2));
        let (px, py) = cell_centre(CELL, 3, 2);
        assert_eq!(f.pixel(px as usize, py as usize), PLAYER);
        let g = tunnel(16, 5, 2, &pellets, (4, 2));
        assert_ne!(f, g);
        let up = cartpole(0.0, 0.0, 2.4);
        // Straight up: the pole's colour right above the axle.
        assert_eq!(up.pixel(150, 100), [202, 152, 101]);
        let tilted = cartpole(0.0, 0.5, 2.4);
        assert_ne!(tilted.pixel(150, 100), [202, 152, 101]);
        let t = torque(0.0, 1.0, &[1.0, 0.0, -1.0], 10.0);
        assert_eq!(t.pixel(90, 100), MOTOR_COLORS[0]);
        assert_eq!(t.pixel(230, 130), MOTOR_COLORS[2]);
    }
}
