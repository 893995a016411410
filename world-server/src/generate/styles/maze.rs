//! Maze: an irregular grid of corridor cells (each column and row 1–2 m wide, each wall
//! line of its own thickness), carved by a randomized depth-first search (long corridors,
//! many dead ends), then `0.4 × loop_probability` of the remaining walls opened for loops
//! (at least one in mazes ≥ 20 m). 15 % of the passages are doorways of the door range
//! instead of full-width openings. A plaza of k × k cells (≥ 2.8 m) is the start room.

use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::generate::geom::{partition_exact, Rect};
use crate::generate::plan::{pick, CellParams, Ctx, LinkKind, Plan, RoomKind};

struct Edge {
    a: usize,
    b: usize,
    /// The wall gap between the two cells, across their whole shared side.
    gap: Rect,
    /// The passage runs along x (the gap is a vertical wall).
    along_x: bool,
}

pub fn plan(area: Rect, zone: usize, cx: &mut Ctx, plan: &mut Plan) {
    let c = cx.c;
    let cols = lanes(area.w(), &c, &mut cx.rng);
    let rows = lanes(area.h(), &c, &mut cx.rng);
    let (nx, ny) = (cols.len(), rows.len());
    let cell = |i: usize, j: usize| {
        Rect::new(
            area.x0 + cols[i].0,
            area.y0 + rows[j].0,
            area.x0 + cols[i].0 + cols[i].1,
            area.y0 + rows[j].0 + rows[j].1,
        )
    };
    // Plaza: k × k cells spanning at least 2.8 m each way.
    let mut owner = vec![usize::MAX; nx * ny];
    let mut plaza = None;
    if nx >= 2 && ny >= 2 {
        let mut k = 2usize;
        let (i0, j0) = (cx.rng.gen_range(0..nx), cx.rng.gen_range(0..ny));
        loop {
            let (i0, j0) = (i0.min(nx - k), j0.min(ny - k));
            let r = Rect::new(
                cell(i0, j0).x0,
                cell(i0, j0).y0,
                cell(i0 + k - 1, j0 + k - 1).x1,
                cell(i0 + k - 1, j0 + k - 1).y1,
            );
            if (r.w() >= c.m(2.8) && r.h() >= c.m(2.8)) || k >= nx.min(ny) {
                let id = plan.room(r, RoomKind::Plaza, zone);
                for j in j0..j0 + k {
                    for i in i0..i0 + k {
                        owner[j * nx + i] = id;
                    }
                }
                plaza = Some(id);
                break;
            }
            k += 1;
        }
    }
    for j in 0..ny {
        for i in 0..nx {
            if owner[j * nx + i] == usize::MAX {
                owner[j * nx + i] = plan.room(cell(i, j), RoomKind::MazeCell, zone);
            }
        }
    }
    let mut edges = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let a = owner[j * nx + i];
            let r = cell(i, j);
            if i + 1 < nx && owner[j * nx + i + 1] != a {
                let n = cell(i + 1, j);
                edges.push(Edge {
                    a,
                    b: owner[j * nx + i + 1],
                    gap: Rect::new(r.x1, r.y0, n.x0, r.y1),
                    along_x: true,
                });
            }
            if j + 1 < ny && owner[(j + 1) * nx + i] != a {
                let n = cell(i, j + 1);
                edges.push(Edge {
                    a,
                    b: owner[(j + 1) * nx + i],
                    gap: Rect::new(r.x0, r.y1, r.x1, n.y0),
                    along_x: false,
                });
            }
        }
    }
    let ids: Vec<usize> = {
        let mut v: Vec<usize> = owner.clone();
        v.sort_unstable();
        v.dedup();
        v
    };
    let base = ids[0];
    let nrooms = ids.len();
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); nrooms];
    for (e, ed) in edges.iter().enumerate() {
        adj[ed.a - base].push(e);
        adj[ed.b - base].push(e);
    }
    // Randomized depth-first search from the plaza.
    let mut tree = vec![false; edges.len()];
    let mut seen = vec![false; nrooms];
    let start = plaza.unwrap_or(base) - base;
    seen[start] = true;
    let mut stack = vec![start];
    while let Some(&cur) = stack.last() {
        let open: Vec<usize> = adj[cur]
            .iter()
            .copied()
            .filter(|&e| !seen[other(&edges[e], cur + base) - base])
            .collect();
        match open.choose(&mut cx.rng) {
            None => {
                stack.pop();
            }
            Some(&e) => {
                tree[e] = true;
                let o = other(&edges[e], cur + base) - base;
                seen[o] = true;
                stack.push(o);
            }
        }
    }
    let mut extra: Vec<usize> = (0..edges.len())
        .filter(|&e| !tree[e] && cx.rng.gen_bool(cx.p.loop_probability * 0.4))
        .collect();
    if extra.is_empty() && area.long() as f64 * c.res >= 19.5 {
        // One loop at least: of a few random walls, the one joining cells furthest apart.
        let rest: Vec<usize> = (0..edges.len()).filter(|&e| !tree[e]).collect();
        let mut best: Option<(usize, usize)> = None;
        for _ in 0..24 {
            let Some(&e) = rest.choose(&mut cx.rng) else {
                break;
            };
            let d = tree_distance(
                &edges,
                &adj,
                &tree,
                edges[e].a - base,
                edges[e].b - base,
                base,
            );
            if best.is_none_or(|(bd, _)| d > bd) {
                best = Some((d, e));
            }
        }
        extra.extend(best.map(|(_, e)| e));
    }
    for &e in &extra {
        tree[e] = true;
    }
    for e in (0..edges.len()).filter(|&e| tree[e]) {
        let ed = &edges[e];
        let kind = passage(ed, &c, &mut cx.rng);
        plan.link(ed.a, ed.b, kind);
    }
    if plan.start_room.is_none() {
        plan.start_room = plaza.or(Some(base));
    }
}

fn other(e: &Edge, r: usize) -> usize {
    if e.a == r {
        e.b
    } else {
        e.a
    }
}

/// Full-width opening, or (15 %) a doorway of the door range centred at random.
fn passage(e: &Edge, c: &CellParams, rng: &mut ChaCha8Rng) -> LinkKind {
    let side = if e.along_x { e.gap.h() } else { e.gap.w() };
    if side >= c.door.0 + 2 * c.jamb && rng.gen_bool(0.15) {
        let w = pick(rng, c.door.0, c.door.1.min(side - 2 * c.jamb));
        let p = pick(rng, c.jamb, side - c.jamb - w);
        let g = e.gap;
        return LinkKind::Door(if e.along_x {
            Rect::new(g.x0, g.y0 + p, g.x1, g.y0 + p + w)
        } else {
            Rect::new(g.x0 + p, g.y0, g.x0 + p + w, g.y1)
        });
    }
    LinkKind::Opening(e.gap)
}

/// Hops between two rooms over the tree edges.
fn tree_distance(
    edges: &[Edge],
    adj: &[Vec<usize>],
    tree: &[bool],
    a: usize,
    b: usize,
    base: usize,
) -> usize {
    let mut dist = vec![usize::MAX; adj.len()];
    let mut q = std::collections::VecDeque::from([a]);
    dist[a] = 0;
    while let Some(r) = q.pop_front() {
        if r == b {
            return dist[r];
        }
        for &e in &adj[r] {
            if tree[e] {
                let o = other(&edges[e], r + base) - base;
                if dist[o] == usize::MAX {
                    dist[o] = dist[r] + 1;
                    q.push_back(o);
                }
            }
        }
    }
    usize::MAX
}

/// Corridor lanes across `total` cells: widths within the maze range, walls between.
fn lanes(total: i32, c: &CellParams, rng: &mut ChaCha8Rng) -> Vec<(i32, i32)> {
    let (lo, hi) = c.maze;
    let mean = (lo + hi) as f64 / 2.0;
    let tmean = (c.wall.0 + c.wall.1) as f64 / 2.0;
    let n0 = ((total as f64 + tmean) / (mean + tmean)).round().max(1.0) as i64;
    for d in [0i64, -1, 1, -2, 2, -3, 3] {
        let n = n0 + d;
        if n < 1 {
            continue;
        }
        for _ in 0..4 {
            let walls: Vec<i32> = (0..n - 1).map(|_| c.wall(rng)).collect();
            if let Some(p) = partition_exact(total, n as usize, lo, hi, &walls, rng) {
                return p;
            }
        }
    }
    vec![(0, total)]
}
