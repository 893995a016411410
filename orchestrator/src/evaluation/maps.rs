//! Map images: agents' maps and the ground truth rendered on the world grid, written as PNG
//! and map_server PGM+YAML (through [`ipc_types::raster`]).
//!
//! Every map is rendered on the world's own grid (same size, resolution and origin) with
//! map_server grey levels (DESIGN §7): free [`FREE`] 254, occupied [`OCCUPIED`] 0, unknown
//! [`UNKNOWN`] 205. Images are north up: the top row is the largest y (the world grid's last
//! row), exactly like a map_server PGM, so each PGM+YAML loads back onto the world.

use std::path::Path;

use anyhow::Context;
use ipc_types::raster::GreyImage;
use ipc_types::tiles::{TileStore, LOGODDS_OCCUPIED_Q};
use ipc_types::Pose2;
use world_server::world::World;

use crate::evaluation::placement::PlacedMap;

/// map_server grey level of a free cell.
pub const FREE: u8 = 254;
/// map_server grey level of an occupied cell.
pub const OCCUPIED: u8 = 0;
/// map_server grey level of an unknown cell.
pub const UNKNOWN: u8 = 205;

/// Writes `pgm_path` (P5) and a map_server YAML beside it (same stem, `.yaml`):
/// `image`, `resolution`, `origin [x, y, 0]`, `negate 0`, `occupied_thresh 0.65`,
/// `free_thresh 0.196`. `origin` is the world position of the bottom-left pixel corner.
pub fn write_pgm_yaml(
    img: &GreyImage,
    pgm_path: &Path,
    resolution_m: f64,
    origin_x_m: f64,
    origin_y_m: f64,
) -> anyhow::Result<()> {
    img.save_pgm(pgm_path)?;
    let image = pgm_path
        .file_name()
        .and_then(|n| n.to_str())
        .context("PGM path has no UTF-8 file name")?;
    let yaml = format!(
        "image: {image}\nresolution: {resolution_m}\norigin: [{origin_x_m}, {origin_y_m}, 0.0]\n\
         negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    );
    let yaml_path = pgm_path.with_extension("yaml");
    std::fs::write(&yaml_path, yaml)
        .with_context(|| format!("cannot write {}", yaml_path.display()))?;
    Ok(())
}

/// Writes `<dir>/<stem>.png`, `<dir>/<stem>.pgm` and `<dir>/<stem>.yaml` of an image on the
/// world grid.
pub fn write_map_files(
    img: &GreyImage,
    dir: &Path,
    stem: &str,
    world: &World,
) -> anyhow::Result<()> {
    img.save_png(&dir.join(format!("{stem}.png")))?;
    write_pgm_yaml(
        img,
        &dir.join(format!("{stem}.pgm")),
        world.resolution_m,
        world.origin_x_m,
        world.origin_y_m,
    )
}

/// Builds an image on the world grid from a per-cell function of (cx, cy), north up.
fn render(world: &World, mut f: impl FnMut(i64, i64) -> u8) -> GreyImage {
    let mut img = GreyImage::filled(world.width, world.height, UNKNOWN);
    for row in 0..world.height {
        let cy = (world.height - 1 - row) as i64;
        for col in 0..world.width {
            img.put(col, row, f(col as i64, cy));
        }
    }
    img
}

/// Ground truth as a map_saver map would show it: free cells 254; solid cells 8-adjacent
/// to a free cell (the walls a lidar can see) 0; every other cell (solid interior, unknown,
/// the outside of the building) 205.
pub fn render_ground_truth(world: &World) -> GreyImage {
    render(world, |cx, cy| {
        if !world.is_occupied(cx, cy) {
            return FREE;
        }
        let touches_free = (-1..=1)
            .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
            .any(|(dx, dy)| (dx, dy) != (0, 0) && !world.is_occupied(cx + dx, cy + dy));
        if touches_free {
            OCCUPIED
        } else {
            UNKNOWN
        }
    })
}

/// What a placed map says about one world cell (DESIGN §7, the reading of `map_ssim`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellClass {
    /// Never observed (value 0).
    Unknown,
    /// Negative log-odds.
    Free,
    /// Observed but weakly positive (below [`LOGODDS_OCCUPIED_Q`]): neither wall nor free
    /// (rendered unknown, like map_server does); explored all the same.
    Uncertain,
    /// At least [`LOGODDS_OCCUPIED_Q`].
    Occupied,
}

impl CellClass {
    /// Observed at all (free, uncertain or occupied): the `explored_fraction` rule.
    pub fn explored(self) -> bool {
        self != CellClass::Unknown
    }
}

/// Class of a (summed) quantised log-odds value, read as map_server reads a map:
/// occupied from [`LOGODDS_OCCUPIED_Q`] (p = 0.65, its `occupied_thresh`) on, free when
/// negative, uncertain otherwise — so a weakly positive cell (the GP's smear next to a wall
/// no return ended in) is neither wall nor free, as in the map the robot plans on.
fn class_of(observed: bool, logodds_sum: i32) -> CellClass {
    if !observed {
        CellClass::Unknown
    } else if logodds_sum < 0 {
        CellClass::Free
    } else if logodds_sum >= LOGODDS_OCCUPIED_Q as i32 {
        CellClass::Occupied
    } else {
        CellClass::Uncertain
    }
}

/// map_server grey level of a class (uncertain cells look unknown).
pub fn grey_of_class(class: CellClass) -> u8 {
    match class {
        CellClass::Free => FREE,
        CellClass::Occupied => OCCUPIED,
        CellClass::Unknown | CellClass::Uncertain => UNKNOWN,
    }
}

/// Grey level of a (summed) quantised log-odds value ([`class_of`], then
/// [`grey_of_class`]).
fn grey_of(observed: bool, logodds_sum: i32) -> u8 {
    grey_of_class(class_of(observed, logodds_sum))
}

/// One agent's map placed in `world` by its true start pose, classified per world cell
/// (sampled at each cell centre exactly as [`render_agent_map`] samples it), indexed like
/// `world.occupied` (`cy · width + cx`, y up).
pub fn classify_agent_map(
    world: &World,
    map: &TileStore,
    world_from_odom: Pose2,
) -> Vec<CellClass> {
    let placed = PlacedMap::new(map, world_from_odom);
    let mut out = Vec::with_capacity(world.width * world.height);
    for cy in 0..world.height as i64 {
        for cx in 0..world.width as i64 {
            let (x, y) = world.cell_center(cx, cy);
            let v = placed.at_world(x, y);
            out.push(class_of(v != 0, v as i32));
        }
    }
    out
}

/// Image row of world cell row `cy` (north up).
pub fn row_of(world: &World, cy: usize) -> usize {
    world.height - 1 - cy
}

/// One agent's map rendered in `world`, placed by its true start pose (`world_from_odom`),
/// sampled at each world cell centre.
pub fn render_agent_map(world: &World, map: &TileStore, world_from_odom: Pose2) -> GreyImage {
    render_team_map(world, &[(map, world_from_odom)])
}

/// The team map in `world`: per world cell, the agents' quantised log-odds summed over the
/// agents that observed it; observed if any did.
pub fn render_team_map(world: &World, maps: &[(&TileStore, Pose2)]) -> GreyImage {
    let placed: Vec<PlacedMap> = maps.iter().map(|(m, p)| PlacedMap::new(m, *p)).collect();
    render(world, |cx, cy| {
        let (x, y) = world.cell_center(cx, cy);
        let (mut observed, mut sum) = (false, 0i32);
        for m in &placed {
            let v = m.at_world(x, y);
            if v != 0 {
                observed = true;
                sum += v as i32;
            }
        }
        grey_of(observed, sum)
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, store_with};

    #[test]
    fn map_files_are_png_pgm_and_yaml() {
        let dir = tempfile::tempdir().unwrap();
        let img = GreyImage::from_raw(3, 2, vec![0, 205, 254, 10, 20, 30]).unwrap();
        let pgm = dir.path().join("m.pgm");
        write_pgm_yaml(&img, &pgm, 0.05, -1.5, 2.0).unwrap();
        assert_eq!(GreyImage::read_pgm(&pgm).unwrap(), img);
        let yaml = std::fs::read_to_string(dir.path().join("m.yaml")).unwrap();
        assert!(yaml.contains("image: m.pgm\n"));
        assert!(yaml.contains("resolution: 0.05\n"));
        assert!(yaml.contains("origin: [-1.5, 2, 0.0]\n"));
        assert!(yaml.contains("negate: 0\n"));
        assert!(yaml.contains("occupied_thresh: 0.65\n"));
        assert!(yaml.contains("free_thresh: 0.196\n"));
        let world = boxed_world(3, 2, 0.0, 0.0);
        write_map_files(&img, dir.path(), "w", &world).unwrap();
        for ext in ["png", "pgm", "yaml"] {
            assert!(dir.path().join(format!("w.{ext}")).is_file(), "{ext}");
        }
    }

    #[test]
    fn ground_truth_marks_walls_and_hides_interior_solid() {
        // 6 × 5 world: free interior x 2..=3, y 1..=3; the rest solid.
        let (w, h) = (6, 5);
        let mut occ = vec![true; w * h];
        for cy in 1..=3 {
            for cx in 2..=3 {
                occ[cy * w + cx] = false;
            }
        }
        let world = World::from_grid("t", w, h, 0.05, 0.0, 0.0, occ);
        let img = render_ground_truth(&world);
        // Top row is cy = 4 (north up): solid, adjacent to free cells at cy = 3 → walls.
        assert_eq!(img.get(2, 0), Some(OCCUPIED));
        assert_eq!(img.get(1, 0), Some(OCCUPIED)); // diagonal neighbour of (2, 3)
        assert_eq!(img.get(0, 0), Some(UNKNOWN));
        assert_eq!(img.get(5, 2), Some(UNKNOWN));
        assert_eq!(img.get(2, 1), Some(FREE)); // cy = 3
        assert_eq!(img.get(3, 3), Some(FREE)); // cy = 1
        assert_eq!(img.get(3, 4), Some(OCCUPIED)); // cy = 0 below free
    }

    #[test]
    fn agent_and_team_maps_render_north_up() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let start = Pose2::new(0.25, 0.25, 0.0);
        // Odom (0, 0) ↦ world cell (5, 5) free; odom (0, 2) ↦ world (5, 7) occupied.
        let a = store_with(&[(0, 0)], -30);
        let b = store_with(&[(0, 2)], 30);
        let img = render_agent_map(&world, &a, start);
        assert_eq!(img.get(5, 9 - 5), Some(FREE));
        assert_eq!(img.get(5, 9 - 7), Some(UNKNOWN));
        let team = render_team_map(&world, &[(&a, start), (&b, start)]);
        assert_eq!(team.get(5, 4), Some(FREE));
        assert_eq!(team.get(5, 2), Some(OCCUPIED));
        assert_eq!(team.pixels().filter(|&p| p != UNKNOWN).count(), 2);
        // Weakly positive (below the occupied threshold) is neither wall nor free.
        let weak = store_with(&[(0, 2)], 3);
        let team = render_team_map(&world, &[(&a, start), (&weak, start)]);
        assert_eq!(team.get(5, 2), Some(UNKNOWN));
        // Disagreement sums: −30 + 40 → occupied.
        let c = store_with(&[(0, 0)], 40);
        let team = render_team_map(&world, &[(&a, start), (&c, start)]);
        assert_eq!(team.get(5, 4), Some(OCCUPIED));
        assert!(render_team_map(&world, &[]).pixels().all(|p| p == UNKNOWN));
    }

    #[test]
    fn classes_agree_with_the_rendered_agent_map() {
        let world = boxed_world(12, 9, -0.3, 0.1);
        let start = Pose2::new(-0.07, 0.31, 0.4);
        let cells: Vec<(i64, i64)> = (-6..6).flat_map(|x| (-4..5).map(move |y| (x, y))).collect();
        let mut store = store_with(&cells, -20);
        for (i, &(gx, gy)) in cells.iter().enumerate() {
            let v = [-20i8, 3, 10, 40, 0][i % 5];
            let (tx, cx) = ipc_types::tiles::split_cell(gx);
            let (ty, cy) = ipc_types::tiles::split_cell(gy);
            if let Some((_, data)) = store.tiles.get_mut(&(tx, ty)) {
                data[cy * ipc_types::tiles::TILE_CELLS + cx] = v;
            }
        }
        let classes = classify_agent_map(&world, &store, start);
        let img = render_agent_map(&world, &store, start);
        let mut seen = std::collections::BTreeSet::new();
        for cy in 0..world.height {
            for cx in 0..world.width {
                let c = classes[cy * world.width + cx];
                seen.insert(format!("{c:?}"));
                assert_eq!(img.get(cx, row_of(&world, cy)), Some(grey_of_class(c)));
            }
        }
        assert_eq!(seen.len(), 4, "{seen:?}");
    }
}
