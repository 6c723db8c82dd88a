//! The topology transformation: vertices welded across gaps.

#![allow(clippy::needless_range_loop)]

use std::collections::{HashMap, VecDeque};

use heatseek_mesh::vector::dist2;
use heatseek_mesh::Mesh;

use super::edges::{Csr, EdgeTable};
use super::geometry::*;
use super::rng::Rng;

/// Settings of [`weld_close_pairs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeldParams {
    /// Most vertex pairs to weld.
    pub pairs: usize,
    /// Two vertices are "close" within this fraction of the bounding-box diagonal.
    pub radius_fraction: f64,
    /// They are "far along the mesh" when more than this many edges apart;
    /// `None`: `max(8, ⌈4·radius / mean edge length⌉)`, so that the path
    /// along the surface is several times the gap and a convex shape (whose
    /// surface paths are at most π/2 times the straight distance) has no pair.
    pub min_hops: Option<usize>,
}

impl WeldParams {
    /// The settings of strength `s` (clamped to 1..=5) for a mesh of
    /// `vertices` vertices: up to `max(2^s, round(0.0005·2^(s-1)·#V))` pairs
    /// (s = 1: 2 pairs or 0.05% of the vertices, s = 5: 32 pairs or 0.8%),
    /// within `0.5 + 0.5·s` percent of the diagonal (1% … 3%).
    pub fn for_strength(strength: u32, vertices: usize) -> WeldParams {
        let s = strength.clamp(1, 5);
        let by_size = (0.0005 * f64::from(1u32 << (s - 1)) * vertices as f64).round() as usize;
        WeldParams {
            pairs: by_size.max(1 << s),
            radius_fraction: 0.005 + 0.005 * f64::from(s),
            min_hops: None,
        }
    }
}

/// What [`weld_close_pairs`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Welded {
    /// The welded mesh: #V' = #V − `pairs` (minus vertices only duplicate
    /// faces used) by 3 positions, #F' by 3 faces.
    pub mesh: Mesh,
    /// Vertex pairs merged.
    pub pairs: usize,
    /// Faces removed because welding made them repeat another face (two
    /// touching sheets glued over a triangle lose both copies).
    pub faces_removed: usize,
}

/// The topology transformation at `strength` (see [`WeldParams::for_strength`]).
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3 (#V' ≤ #V), F' #F' by 3 (#F' ≤ #F)
///
/// A mesh with no close-but-distant vertices (a convex shape) comes back
/// unchanged.
pub fn topology(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    weld_close_pairs(
        mesh,
        &WeldParams::for_strength(strength, mesh.vertices.len()),
        seed,
    )
    .mesh
}

/// Welds up to `params.pairs` pairs of vertices that lie within
/// `params.radius_fraction` of the diagonal of each other but more than
/// `min_hops` edges apart. Each welded pair becomes one vertex at the pair's
/// midpoint; a vertex is welded at most once. Vertices are tried in a random
/// order (from `seed`), and each one is paired with its nearest distant
/// partner. Faces that become degenerate are dropped, and a face repeated
/// after welding is dropped with all its copies.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns [`Welded`]
///
/// Cost: a grid lookup per vertex, and a breadth-first search that stops as
/// soon as every spatial neighbour is reached (a few rings on a smooth
/// surface); only vertices that do get welded search `min_hops` deep.
pub fn weld_close_pairs(mesh: &Mesh, params: &WeldParams, seed: u64) -> Welded {
    let unchanged = || Welded {
        mesh: mesh.clone(),
        pairs: 0,
        faces_removed: 0,
    };
    if !is_valid(mesh) || mesh.faces.is_empty() {
        return unchanged();
    }
    let n = mesh.vertices.len();
    let radius = params.radius_fraction * diagonal(mesh);
    if !(radius > 0.0 && radius.is_finite()) {
        return unchanged();
    }
    let edges = EdgeTable::build(&mesh.faces);
    let adjacency = edges.vertex_adjacency(n);
    let mean_edge = edges.mean_length(&mesh.vertices);
    let min_hops = params.min_hops.unwrap_or_else(|| {
        ((4.0 * radius / mean_edge.max(f64::MIN_POSITIVE)).ceil() as usize).max(8)
    });
    let grid = Grid::new(&mesh.vertices, radius);

    let mut rng = Rng::new(seed);
    let mut order: Vec<u32> = (0..n as u32).collect();
    rng.shuffle(&mut order);
    let mut used = vec![false; n];
    let mut bfs = Bfs::new(n);
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    let mut candidates: Vec<u32> = Vec::new();
    for &v in &order {
        if pairs.len() >= params.pairs {
            break;
        }
        if used[v as usize] || adjacency.neighbours(v).is_empty() {
            continue;
        }
        let p = mesh.vertices[v as usize];
        candidates.clear();
        grid.within(&mesh.vertices, p, radius, |u| {
            if u != v && !used[u as usize] {
                candidates.push(u);
            }
        });
        if candidates.is_empty() {
            continue;
        }
        let reached = bfs.reach(&adjacency, v, min_hops, &candidates);
        let partner = candidates
            .iter()
            .copied()
            .filter(|&u| !reached(u))
            .min_by(|&a, &b| {
                dist2(mesh.vertices[a as usize], p)
                    .total_cmp(&dist2(mesh.vertices[b as usize], p))
                    .then(a.cmp(&b))
            });
        if let Some(u) = partner {
            used[v as usize] = true;
            used[u as usize] = true;
            pairs.push((v, u));
        }
    }
    if pairs.is_empty() {
        return unchanged();
    }

    let mut vertices = mesh.vertices.clone();
    let mut target: Vec<u32> = (0..n as u32).collect();
    for &(v, u) in &pairs {
        vertices[v as usize] = midpoint(vertices[v as usize], vertices[u as usize]);
        target[u as usize] = v;
    }
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| f.map(|i| target[i as usize]))
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .collect();
    // A face whose three corners now coincide with another face's: the two
    // sheets touch there, so the glued patch is interior and both copies go.
    let mut count: HashMap<[u32; 3], u32> = HashMap::with_capacity(faces.len());
    for f in &faces {
        *count.entry(sorted(*f)).or_insert(0) += 1;
    }
    let before = faces.len();
    let faces: Vec<[u32; 3]> = faces
        .into_iter()
        .filter(|f| count[&sorted(*f)] == 1)
        .collect();
    let faces_removed = before - faces.len();
    Welded {
        mesh: compact(&vertices, &faces),
        pairs: pairs.len(),
        faces_removed,
    }
}

/// Breadth-first search over a vertex adjacency with reusable stamps (no
/// clearing between searches, so a search costs only what it visits).
pub(crate) struct Bfs {
    visited: Vec<u32>,
    target: Vec<u32>,
    generation: u32,
    queue: VecDeque<(u32, usize)>,
}

impl Bfs {
    pub(crate) fn new(n: usize) -> Bfs {
        Bfs {
            visited: vec![0; n],
            target: vec![0; n],
            generation: 0,
            queue: VecDeque::new(),
        }
    }

    /// Searches from `source` up to `depth` edges, stopping early once every
    /// vertex of `targets` (distinct, not `source`) is reached; returns "was
    /// this vertex reached".
    pub(crate) fn reach(
        &mut self,
        adjacency: &Csr,
        source: u32,
        depth: usize,
        targets: &[u32],
    ) -> impl Fn(u32) -> bool + '_ {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.visited.iter_mut().for_each(|s| *s = 0);
            self.target.iter_mut().for_each(|s| *s = 0);
            self.generation = 1;
        }
        let g = self.generation;
        for &t in targets {
            self.target[t as usize] = g;
        }
        let mut remaining = targets.len();
        self.queue.clear();
        self.visited[source as usize] = g;
        self.queue.push_back((source, 0));
        'search: while let Some((x, d)) = self.queue.pop_front() {
            if d == depth {
                continue;
            }
            for &y in adjacency.neighbours(x) {
                if self.visited[y as usize] != g {
                    self.visited[y as usize] = g;
                    if self.target[y as usize] == g {
                        remaining -= 1;
                        if remaining == 0 {
                            break 'search;
                        }
                    }
                    self.queue.push_back((y, d + 1));
                }
            }
        }
        let visited = &self.visited;
        move |u: u32| visited[u as usize] == g
    }
}

/// A uniform grid of cell size `h` over the vertices (cells hashed; only
/// looked up, never iterated, so the output does not depend on hash order).
pub(crate) struct Grid {
    h: f64,
    origin: [f64; 3],
    cells: HashMap<[i64; 3], Vec<u32>>,
}

impl Grid {
    pub(crate) fn new(points: &[[f64; 3]], h: f64) -> Grid {
        let mut origin = points.first().copied().unwrap_or([0.0; 3]);
        for p in points {
            for k in 0..3 {
                origin[k] = origin[k].min(p[k]);
            }
        }
        let mut grid = Grid {
            h,
            origin,
            cells: HashMap::new(),
        };
        for (i, &p) in points.iter().enumerate() {
            let key = grid.cell(p);
            grid.cells.entry(key).or_default().push(i as u32);
        }
        grid
    }

    pub(crate) fn cell(&self, p: [f64; 3]) -> [i64; 3] {
        [0, 1, 2].map(|k| ((p[k] - self.origin[k]) / self.h).floor() as i64)
    }

    /// Calls `f` for every point within `r` (≤ the cell size) of `p`, in
    /// index order within a cell and cells in a fixed order.
    pub(crate) fn within(&self, points: &[[f64; 3]], p: [f64; 3], r: f64, mut f: impl FnMut(u32)) {
        let c = self.cell(p);
        let r2 = r * r;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = self.cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        for &i in list {
                            if dist2(points[i as usize], p) <= r2 {
                                f(i);
                            }
                        }
                    }
                }
            }
        }
    }
}
