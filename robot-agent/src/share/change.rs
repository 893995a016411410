//! Whether a tile changed enough to be sent again (issue 15: bytes per agent).
//!
//! [`Change::Class`] goes out at the next share; [`Change::Drift`] at most every
//! [`super::Outbox::drift_min_envelopes`] envelopes (it waits in `unsent` meanwhile).
//!
//! The GP map moves a little with every scan near a tile: the variance of cells already
//! explored keeps shrinking by fractions of a quantisation step, so nearly every tile near
//! the robot is "dirty" at every share. A tile goes out again only when, compared with the
//! content last sent:
//! * some cell's class changed — unknown / free / uncertain / occupied, as every receiver's
//!   planner and the orchestrator's explored fraction see it ([`gp_view`] at [`GP_THETA`]),
//! * some lidar-return bit changed (walls are anchored to them), or
//! * some mean byte moved by [`MEAN_STEP_Q`] or more, or some variance byte by
//!   [`VAR_STEP_Q`] or more (what the fusion's mixture weights and the information gain
//!   read stays within these bounds of the sender's map).
//!
//! Log-odds tiles (and anything not GP) go out on any change of a byte.

use ipc_types::tiles::{
    gp_dequantize_mean, gp_dequantize_var_ratio, gp_view, Tile, GP_THETA, GP_TILE_AREA,
    LOGODDS_OCCUPIED_Q,
};

/// A mean byte moving by this much (≈ 0.031 in μ) makes a tile worth resending. Tuned on
/// the bookstore, 3 robots, seed 1 (3/8 and 4/12 gave the same run; 4/12 sends 3 % less).
pub const MEAN_STEP_Q: u8 = 4;
/// A variance byte moving by this much (≈ 0.047 of the prior variance) does too.
pub const VAR_STEP_Q: u8 = 12;

/// The class of a GP cell as planners see it: 0 unknown, 1 free, 2 uncertain, 3 occupied.
fn class(mean_q: u8, var_q: u8) -> u8 {
    let v = gp_view(
        gp_dequantize_mean(mean_q),
        gp_dequantize_var_ratio(var_q),
        GP_THETA,
    );
    match v {
        0 => 0,
        v if v <= -LOGODDS_OCCUPIED_Q => 1,
        v if v >= LOGODDS_OCCUPIED_Q => 3,
        _ => 2,
    }
}

/// How a tile's content differs from the content last sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Change {
    /// Nothing worth sending.
    None,
    /// The values drifted past a step ([`MEAN_STEP_Q`], [`VAR_STEP_Q`]) but no cell changed
    /// its class.
    Drift,
    /// Some cell changed its class or its lidar-return bit (or the tile is not GP and some
    /// byte changed).
    Class,
}

/// How `now` differs from `sent` (the same tile as last sent).
pub fn compare(sent: &Tile, now: &Tile) -> Change {
    if sent.encoding != now.encoding || sent.data.len() != now.data.len() {
        return Change::Class;
    }
    let gp = now.encoding().is_some_and(|e| e.is_gp());
    if !gp || now.data.len() < 2 * GP_TILE_AREA {
        return if sent.data != now.data {
            Change::Class
        } else {
            Change::None
        };
    }
    let n = GP_TILE_AREA;
    if sent.data[2 * n..] != now.data[2 * n..] {
        return Change::Class;
    }
    let (sm, sv) = (&sent.data[..n], &sent.data[n..2 * n]);
    let (nm, nv) = (&now.data[..n], &now.data[n..2 * n]);
    let mut out = Change::None;
    for k in 0..n {
        if sm[k] == nm[k] && sv[k] == nv[k] {
            continue;
        }
        if class(sm[k], sv[k]) != class(nm[k], nv[k]) {
            return Change::Class;
        }
        if sm[k].abs_diff(nm[k]) >= MEAN_STEP_Q || sv[k].abs_diff(nv[k]) >= VAR_STEP_Q {
            out = Change::Drift;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::tiles::TileEncoding;

    /// A GP tile of uniform mean, variance and hit bytes.
    fn gp_tile(mean: u8, var: u8, hits: u8) -> Tile {
        use ipc_types::tiles::HIT_BITS_LEN;
        let mut data = vec![mean; GP_TILE_AREA];
        data.extend(std::iter::repeat_n(var, GP_TILE_AREA));
        data.extend(std::iter::repeat_n(hits, HIT_BITS_LEN));
        Tile {
            tx: 0,
            ty: 0,
            version: 0,
            encoding: TileEncoding::GpMeanVarHitsU8 as u8,
            data,
        }
    }

    #[test]
    fn small_drift_is_not_a_change_but_a_class_change_is() {
        // Explored free cell (μ ≈ −0.9, v ≈ 0.1).
        let sent = gp_tile(13, 25, 0);
        assert_eq!(compare(&sent, &gp_tile(14, 22, 0)), Change::None);
        let drift = gp_tile(13 + MEAN_STEP_Q, 25, 0);
        assert_eq!(compare(&sent, &drift), Change::Drift);
        let drift = gp_tile(13, 25 - VAR_STEP_Q, 0);
        assert_eq!(compare(&sent, &drift), Change::Drift);
        let hit = gp_tile(13, 25, 1);
        assert_eq!(compare(&sent, &hit), Change::Class, "a new lidar return");
        // One variance step across θ = 0.5 (v = 0.5 → byte 127/128) is a class change.
        let edge = gp_tile(13, 128, 0);
        assert_eq!(compare(&edge, &gp_tile(13, 127, 0)), Change::Class);
        assert_eq!(compare(&edge, &gp_tile(13, 129, 0)), Change::None);
    }

    #[test]
    fn log_odds_tiles_change_on_any_byte() {
        let a = Tile {
            tx: 0,
            ty: 0,
            version: 0,
            encoding: TileEncoding::LogOddsI8 as u8,
            data: vec![0; 8],
        };
        let mut b = a.clone();
        assert_eq!(compare(&a, &b), Change::None);
        b.data[3] = 1;
        assert_eq!(compare(&a, &b), Change::Class);
    }
}
