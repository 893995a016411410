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

/// The maze's lanes: columns and rows `(offset, width)` inside `area`.
struct Lanes {
    area: Rect,
    cols: Vec<(i32, i32)>,
    rows: Vec<(i32, i32)>,
}

impl Lanes {
    fn nx(&self) -> usize {
        self.cols.len()
    }
    fn ny(&self) -> usize {
        self.rows.len()
    }
    /// The corridor cell at column `i`, row `j`.
    fn cell(&self, i: usize, j: usize) -> Rect {
        let (a, c, r) = (self.area, self.cols[i], self.rows[j]);
        Rect::new(a.x0 + c.0, a.y0 + r.0, a.x0 + c.0 + c.1, a.y0 + r.0 + r.1)
    }
}

/// Lays out a maze in `area`: lanes, the plaza, the cells, a depth-first spanning tree of
/// passages, then loops.
pub fn plan(area: Rect, zone: usize, cx: &mut Ctx, plan: &mut Plan) {
    let c = cx.c;
    let cols = lanes(area.w(), &c, &mut cx.rng);
    let rows = lanes(area.h(), &c, &mut cx.rng);
    let g = Lanes { area, cols, rows };
    let (mut owner, plaza) = place_plaza(&g, zone, cx, plan);
    for j in 0..g.ny() {
        for i in 0..g.nx() {
            if owner[j * g.nx() + i] == usize::MAX {
                owner[j * g.nx() + i] = plan.room(g.cell(i, j), RoomKind::MazeCell, zone);
            }
        }
    }
    let edges = cell_edges(&g, &owner);
    let ids: Vec<usize> = {
        let mut v: Vec<usize> = owner.clone();
        v.sort_unstable();
        v.dedup();
        v
    };
    let base = ids[0];
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); ids.len()];
    for (e, ed) in edges.iter().enumerate() {
        adj[ed.a - base].push(e);
        adj[ed.b - base].push(e);
    }
    let mut tree = dfs_tree(&edges, &adj, plaza.unwrap_or(base) - base, base, cx);
    let extra = loop_edges(&edges, &adj, &tree, base, area.long() as f64 * c.res, cx);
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

/// The plaza: k × k cells from a random corner cell, k the least spanning 2.8 m each way
/// (or the whole short side). Returns each cell's room (`usize::MAX`: not yet a room)
/// and the plaza's id.
fn place_plaza(
    g: &Lanes,
    zone: usize,
    cx: &mut Ctx,
    plan: &mut Plan,
) -> (Vec<usize>, Option<usize>) {
    let c = cx.c;
    let (nx, ny) = (g.nx(), g.ny());
    let mut owner = vec![usize::MAX; nx * ny];
    if nx < 2 || ny < 2 {
        return (owner, None);
    }
    let mut k = 2usize;
    let (i0, j0) = (cx.rng.gen_range(0..nx), cx.rng.gen_range(0..ny));
    loop {
        let (i0, j0) = (i0.min(nx - k), j0.min(ny - k));
        let (lo, hi) = (g.cell(i0, j0), g.cell(i0 + k - 1, j0 + k - 1));
        let r = Rect::new(lo.x0, lo.y0, hi.x1, hi.y1);
        if (r.w() >= c.m(2.8) && r.h() >= c.m(2.8)) || k >= nx.min(ny) {
            let id = plan.room(r, RoomKind::Plaza, zone);
            for j in j0..j0 + k {
                for i in i0..i0 + k {
                    owner[j * nx + i] = id;
                }
            }
            return (owner, Some(id));
        }
        k += 1;
    }
}

/// The walls between neighbouring cells of different rooms, row by row.
fn cell_edges(g: &Lanes, owner: &[usize]) -> Vec<Edge> {
    let (nx, ny) = (g.nx(), g.ny());
    let mut edges = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let a = owner[j * nx + i];
            let r = g.cell(i, j);
            if i + 1 < nx && owner[j * nx + i + 1] != a {
                let n = g.cell(i + 1, j);
                edges.push(Edge {
                    a,
                    b: owner[j * nx + i + 1],
                    gap: Rect::new(r.x1, r.y0, n.x0, r.y1),
                    along_x: true,
                });
            }
            if j + 1 < ny && owner[(j + 1) * nx + i] != a {
                let n = g.cell(i, j + 1);
                edges.push(Edge {
                    a,
                    b: owner[(j + 1) * nx + i],
                    gap: Rect::new(r.x0, r.y1, r.x1, n.y0),
                    along_x: false,
                });
            }
        }
    }
    edges
}

/// A randomized depth-first search from room `start` (ids less `base`): the tree edges.
fn dfs_tree(
    edges: &[Edge],
    adj: &[Vec<usize>],
    start: usize,
    base: usize,
    cx: &mut Ctx,
) -> Vec<bool> {
    let mut tree = vec![false; edges.len()];
    let mut seen = vec![false; adj.len()];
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
    tree
}

/// The non-tree walls opened for loops (`0.4 × loop_probability` each); in a maze whose
/// long side is ≥ 19.5 m at least one: of 24 random walls, the one joining the cells
/// furthest apart.
fn loop_edges(
    edges: &[Edge],
    adj: &[Vec<usize>],
    tree: &[bool],
    base: usize,
    long_m: f64,
    cx: &mut Ctx,
) -> Vec<usize> {
    let mut extra: Vec<usize> = (0..edges.len())
        .filter(|&e| !tree[e] && cx.rng.gen_bool(cx.p.loop_probability * 0.4))
        .collect();
    if !extra.is_empty() || long_m < 19.5 {
        return extra;
    }
    let rest: Vec<usize> = (0..edges.len()).filter(|&e| !tree[e]).collect();
    let mut best: Option<(usize, usize)> = None;
    for _ in 0..24 {
        let Some(&e) = rest.choose(&mut cx.rng) else {
            break;
        };
        let d = tree_distance(edges, adj, tree, edges[e].a - base, edges[e].b - base, base);
        if best.is_none_or(|(bd, _)| d > bd) {
            best = Some((d, e));
        }
    }
    extra.extend(best.map(|(_, e)| e));
    extra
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
