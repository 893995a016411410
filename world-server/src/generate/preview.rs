//! A colour picture of a generated building (binary PPM), for looking at worlds.

use super::building::Building;
use super::connect::DoorKind;
use super::geom::Cell;
use super::plan::RoomKind;

impl Building {
    /// A P6 PPM, `scale` pixels per cell, top row first: floor white (corridors pale
    /// yellow, the start region pale blue), walls black, clutter brown, outside grey,
    /// doors green (maze openings unmarked), the narrow-door feature's door red, the grazing one's blue.
    pub fn preview_ppm(&self, scale: usize) -> Vec<u8> {
        let s = scale.max(1);
        let (w, h) = (self.width, self.height);
        let mut rgb = vec![[0u8; 3]; w * h];
        for (i, c) in self.cells.iter().enumerate() {
            rgb[i] = match c {
                Cell::Free => [255, 255, 255],
                Cell::Wall => [0, 0, 0],
                Cell::Clutter => [150, 90, 40],
                Cell::Outside => [170, 170, 170],
            };
        }
        let mut paint = |r: super::geom::Rect, col: [u8; 3], only_free: bool| {
            for y in r.y0.max(0)..r.y1.min(h as i32) {
                for x in r.x0.max(0)..r.x1.min(w as i32) {
                    let i = y as usize * w + x as usize;
                    if !only_free || self.cells[i] == Cell::Free {
                        rgb[i] = col;
                    }
                }
            }
        };
        for room in &self.rooms {
            if matches!(room.kind, RoomKind::Corridor | RoomKind::Hall) {
                paint(room.rect, [255, 248, 200], true);
            }
        }
        let res = self.resolution_m;
        let sr = self.start_region_m;
        paint(
            super::geom::Rect::new(
                (sr.x_min_m / res).round() as i32,
                (sr.y_min_m / res).round() as i32,
                (sr.x_max_m / res).round() as i32,
                (sr.y_max_m / res).round() as i32,
            ),
            [200, 225, 255],
            true,
        );
        for d in self.doors.iter().filter(|d| d.kind == DoorKind::Door) {
            paint(d.rect, [40, 180, 40], true);
        }
        let f = &self.features;
        for (fd, col) in [
            (&f.narrow_door, [220, 30, 30]),
            (&f.grazing_door, [40, 80, 230]),
        ] {
            if let Some(door) = fd.as_ref().and_then(|fd| self.doors.get(fd.door)) {
                paint(door.rect, col, true);
            }
        }
        let mut out = format!("P6\n{} {}\n255\n", w * s, h * s).into_bytes();
        for y in (0..h).rev() {
            for _ in 0..s {
                for x in 0..w {
                    for _ in 0..s {
                        out.extend_from_slice(&rgb[y * w + x]);
                    }
                }
            }
        }
        out
    }
}
