//! The mesh transformations of the SHREC'10 robustness benchmark (Bronstein
//! et al. 2010, the benchmark "Shape Google" reports on): each one turns a
//! "null" shape into a transformed query, deterministically from a seed, at a
//! strength from 1 (mild) to 5 (strong).
//!
//! | transformation | what it does | strength s = 1 … 5 |
//! |---|---|---|
//! | [`topology`] | welds pairs of vertices that are close in space but many edges apart (glued fingers, a hand fused to a hip) | up to `max(2^s, 0.0005·2^(s-1)·#V)` pairs within `(0.5 + 0.5·s)%` of the bounding-box diagonal |
//! | [`triangulation`] | 1→3 splits, edge flips and edge collapses: new connectivity, new vertices on the surface | `6·s %` of the faces split, `10·s %` of the flippable edges flipped, vertex count ending at `1 ± 0.04·s` times the input's |
//! | [`partiality`] | holes grown from random faces, and a planar cut | `s` holes of 3% of the area each; from s = 4 a cut removing 10% (s = 4) or 20% (s = 5) |
//! | [`noise`] | Gaussian displacement along the vertex normals | σ = `0.1·s` × the mean edge length |
//! | [`scale`] | uniform scaling about the area centroid | factor `5^(s/5)` or its inverse (1.38, 1.90, 2.63, 3.62, 5.0) |
//!
//! Strengths outside 1..=5 are clamped. No function here does I/O, and none
//! panics on a [`Mesh`] whose faces index its vertices; a mesh that does not
//! (or has non-finite coordinates) comes back unchanged.
//!
//! Every step is O(#F log #F): sorted half-edge tables instead of hash-ordered
//! iteration (so the output is bit-identical for a seed), a uniform grid for
//! spatial proximity, and breadth-first searches limited in depth.

use std::collections::{HashMap, HashSet, VecDeque};

use heatseek_mesh::Mesh;

/// The transformations a benchmark can apply, by their label names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Transformation {
    /// Vertices welded across gaps: [`topology`].
    Topology,
    /// Remeshing: [`triangulation`].
    Triangulation,
    /// Holes and cuts: [`partiality`].
    Partiality,
    /// Normal noise: [`noise`].
    Noise,
    /// Uniform rescaling: [`scale`].
    Scale,
    /// Another pose of the same class; nothing to compute.
    Isometry,
    /// [`topology`] applied to another pose (not the null shape).
    IsometryTopology,
}

impl Transformation {
    /// Every transformation, in label order.
    pub const ALL: [Transformation; 7] = [
        Transformation::Topology,
        Transformation::Triangulation,
        Transformation::Partiality,
        Transformation::Noise,
        Transformation::Scale,
        Transformation::Isometry,
        Transformation::IsometryTopology,
    ];

    /// The name used in `labels.tsv`: `topology`, `triangulation`,
    /// `partiality`, `noise`, `scale`, `isometry`, `isometry+topology`.
    pub fn name(self) -> &'static str {
        match self {
            Transformation::Topology => "topology",
            Transformation::Triangulation => "triangulation",
            Transformation::Partiality => "partiality",
            Transformation::Noise => "noise",
            Transformation::Scale => "scale",
            Transformation::Isometry => "isometry",
            Transformation::IsometryTopology => "isometry+topology",
        }
    }

    /// The transformation called `name` (as [`Transformation::name`] spells it).
    pub fn parse(name: &str) -> Option<Transformation> {
        Transformation::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Applies the transformation to `mesh` at `strength` (clamped to 1..=5)
    /// with the random stream `seed`. [`Transformation::Isometry`] returns
    /// the mesh unchanged (its "transformation" is the choice of another pose).
    pub fn apply(self, mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
        match self {
            Transformation::Topology | Transformation::IsometryTopology => {
                topology(mesh, strength, seed)
            }
            Transformation::Triangulation => triangulation(mesh, strength, seed),
            Transformation::Partiality => partiality(mesh, strength, seed),
            Transformation::Noise => noise(mesh, strength, seed),
            Transformation::Scale => scale(mesh, strength, seed),
            Transformation::Isometry => mesh.clone(),
        }
    }
}

// ---------------------------------------------------------------------------
// Topology: welding close but distant vertices.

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
struct Bfs {
    visited: Vec<u32>,
    target: Vec<u32>,
    generation: u32,
    queue: VecDeque<(u32, usize)>,
}

impl Bfs {
    fn new(n: usize) -> Bfs {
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
    fn reach(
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
struct Grid {
    h: f64,
    origin: [f64; 3],
    cells: HashMap<[i64; 3], Vec<u32>>,
}

impl Grid {
    fn new(points: &[[f64; 3]], h: f64) -> Grid {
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

    fn cell(&self, p: [f64; 3]) -> [i64; 3] {
        [0, 1, 2].map(|k| ((p[k] - self.origin[k]) / self.h).floor() as i64)
    }

    /// Calls `f` for every point within `r` (≤ the cell size) of `p`, in
    /// index order within a cell and cells in a fixed order.
    fn within(&self, points: &[[f64; 3]], p: [f64; 3], r: f64, mut f: impl FnMut(u32)) {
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

// ---------------------------------------------------------------------------
// Triangulation: splits, flips, collapses.

/// Settings of [`remesh`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RemeshParams {
    /// Fraction of the faces split 1→3 at a random interior point.
    pub split_fraction: f64,
    /// Probability that an eligible interior edge is flipped.
    pub flip_fraction: f64,
    /// The vertex count to end at, as a multiple of the input's; collapses of
    /// short edges remove vertices until it is reached (or no collapse is
    /// left that keeps the surface valid).
    pub vertex_factor: f64,
}

impl RemeshParams {
    /// The settings of strength `s` (clamped to 1..=5): `6·s %` of the faces
    /// split, flip probability `0.1·s`, and a vertex count of `1 ± 0.04·s`
    /// times the input's (the sign drawn from `seed`: denser or coarser).
    pub fn for_strength(strength: u32, seed: u64) -> RemeshParams {
        let s = f64::from(strength.clamp(1, 5));
        let sign = if Rng::new(seed ^ 0x5157_4A1E).next_u64() & 1 == 0 {
            1.0
        } else {
            -1.0
        };
        RemeshParams {
            split_fraction: 0.06 * s,
            flip_fraction: 0.1 * s,
            vertex_factor: 1.0 + sign * 0.04 * s,
        }
    }
}

/// The triangulation transformation at `strength` (see
/// [`RemeshParams::for_strength`]).
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3 (#V' ≈ `vertex_factor`·#V), F' #F' by 3
pub fn triangulation(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    remesh(mesh, &RemeshParams::for_strength(strength, seed), seed)
}

/// A new triangulation of the same surface, in three passes:
///
/// 1. 1→3 split of a random `split_fraction` of the faces at a random interior
///    point (barycentric weights in [0.2, 0.6]): new vertices on the surface;
/// 2. flips of interior edges, each with probability `flip_fraction`, when the
///    two triangles are nearly coplanar (normals within 15°), the quad is
///    convex (the new normals agree with the old within 25°), the new diagonal
///    is not an edge yet, and the new triangles are not worse than the old
///    (or than a quality of 0.2);
/// 3. collapses of edges shorter than the median to their midpoint, in rounds
///    of independent collapses (no two share a 1-ring), until the vertex count
///    reaches `vertex_factor`·#V. A collapse keeps the topology (link
///    condition, no boundary vertex, no valence below 3) and folds nothing
///    (every moved triangle turns by under 25°).
///
/// Collapsed vertices sit at edge midpoints, so every vertex stays on (or,
/// after repeated collapses, within a chord of) the input surface; the area
/// changes by the flattening of those chords only. A closed mesh stays closed
/// and the number of components stays the same.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3, F' #F' by 3
pub fn remesh(mesh: &Mesh, params: &RemeshParams, seed: u64) -> Mesh {
    if !is_valid(mesh) || mesh.faces.is_empty() {
        return mesh.clone();
    }
    let mut rng = Rng::new(seed);
    let mut vertices = mesh.vertices.clone();
    let mut faces = mesh.faces.clone();

    // 1. Splits.
    let original_faces = faces.len();
    for f in 0..original_faces {
        if rng.uniform() >= params.split_fraction {
            continue;
        }
        let [a, b, c] = faces[f];
        let w = [
            0.5 + rng.uniform(),
            0.5 + rng.uniform(),
            0.5 + rng.uniform(),
        ];
        let sum = w[0] + w[1] + w[2];
        let (pa, pb, pc) = (
            vertices[a as usize],
            vertices[b as usize],
            vertices[c as usize],
        );
        let p = [0, 1, 2].map(|k| (w[0] * pa[k] + w[1] * pb[k] + w[2] * pc[k]) / sum);
        let m = vertices.len() as u32;
        vertices.push(p);
        faces[f] = [a, b, m];
        faces.push([b, c, m]);
        faces.push([c, a, m]);
    }

    // 2. Flips.
    flip_edges(&vertices, &mut faces, params.flip_fraction, &mut rng);

    // 3. Collapses.
    let alive = referenced_count(vertices.len(), &faces);
    let target = (params.vertex_factor * mesh.vertices.len() as f64).round() as usize;
    if alive > target {
        collapse_edges(&mut vertices, &mut faces, alive - target, &mut rng);
    }
    compact(&vertices, &faces)
}

/// Mesh quality of a triangle: 4√3·area / (sum of squared edge lengths),
/// 1 for an equilateral triangle, 0 for a degenerate one.
fn quality(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let s = dist2(a, b) + dist2(b, c) + dist2(c, a);
    if s > 0.0 {
        4.0 * 3f64.sqrt() * 0.5 * norm(face_cross(a, b, c)) / s
    } else {
        0.0
    }
}

fn flip_edges(vertices: &[[f64; 3]], faces: &mut [[u32; 3]], fraction: f64, rng: &mut Rng) {
    const COPLANAR: f64 = 0.966; // cos 15°
    const AGREE: f64 = 0.906; // cos 25°
    let edges = EdgeTable::build(faces);
    let mut existing: HashSet<(u32, u32)> = edges.pairs.iter().map(|&[a, b]| (a, b)).collect();
    let mut order: Vec<u32> = (0..edges.pairs.len() as u32).collect();
    rng.shuffle(&mut order);
    let mut locked = vec![false; faces.len()];
    for e in order {
        if rng.uniform() >= fraction {
            continue;
        }
        let e = e as usize;
        let inc = edges.incident(e);
        if inc.len() != 2 || inc[0].1 == inc[1].1 {
            continue;
        }
        // f1 runs a→b (a < b), f2 runs b→a.
        let (f1, f2) = if inc[0].1 {
            (inc[0].0, inc[1].0)
        } else {
            (inc[1].0, inc[0].0)
        };
        let (f1, f2) = (f1 as usize, f2 as usize);
        if locked[f1] || locked[f2] {
            continue;
        }
        let [a, b] = edges.pairs[e];
        let c = third(faces[f1], a, b);
        let d = third(faces[f2], a, b);
        if c == d || existing.contains(&(c.min(d), c.max(d))) {
            continue;
        }
        let p = |i: u32| vertices[i as usize];
        let n1 = unit(face_cross(p(a), p(b), p(c)));
        let n2 = unit(face_cross(p(b), p(a), p(d)));
        if dot(n1, n2) < COPLANAR {
            continue;
        }
        let avg = unit(add(n1, n2));
        let t1 = [a, d, c];
        let t2 = [d, b, c];
        let m1 = unit(face_cross(p(t1[0]), p(t1[1]), p(t1[2])));
        let m2 = unit(face_cross(p(t2[0]), p(t2[1]), p(t2[2])));
        if dot(m1, avg) < AGREE || dot(m2, avg) < AGREE {
            continue;
        }
        let old_q = quality(p(a), p(b), p(c)).min(quality(p(b), p(a), p(d)));
        let new_q =
            quality(p(t1[0]), p(t1[1]), p(t1[2])).min(quality(p(t2[0]), p(t2[1]), p(t2[2])));
        if new_q < old_q.min(0.2) {
            continue;
        }
        faces[f1] = t1;
        faces[f2] = t2;
        locked[f1] = true;
        locked[f2] = true;
        existing.remove(&(a, b));
        existing.insert((c.min(d), c.max(d)));
    }
}

/// Collapses up to `wanted` short edges, in rounds of independent collapses.
fn collapse_edges(
    vertices: &mut [[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    wanted: usize,
    rng: &mut Rng,
) {
    const AGREE: f64 = 0.906; // cos 25°
    const MAX_VALENCE: usize = 12;
    let mut done = 0;
    for _round in 0..64 {
        if done >= wanted {
            break;
        }
        let n = vertices.len();
        let edges = EdgeTable::build(faces);
        if edges.pairs.is_empty() {
            break;
        }
        let adjacency = edges.vertex_adjacency(n);
        let incidence = vertex_faces(n, faces);
        // Vertices on a boundary, a non-manifold or an inconsistently oriented
        // edge never move: collapsing there could change the topology.
        let mut fixed = vec![false; n];
        for e in 0..edges.pairs.len() {
            let inc = edges.incident(e);
            if inc.len() != 2 || inc[0].1 == inc[1].1 {
                let [a, b] = edges.pairs[e];
                fixed[a as usize] = true;
                fixed[b as usize] = true;
            }
        }
        let lengths: Vec<f64> = edges
            .pairs
            .iter()
            .map(|&[a, b]| dist2(vertices[a as usize], vertices[b as usize]))
            .collect();
        let median = {
            let mut sorted_lengths = lengths.clone();
            let mid = sorted_lengths.len() / 2;
            sorted_lengths.select_nth_unstable_by(mid, f64::total_cmp);
            sorted_lengths[mid]
        };
        let mut order: Vec<u32> = (0..edges.pairs.len() as u32)
            .filter(|&e| {
                let [a, b] = edges.pairs[e as usize];
                lengths[e as usize] <= median && !fixed[a as usize] && !fixed[b as usize]
            })
            .collect();
        rng.shuffle(&mut order);
        let mut locked = vec![false; n];
        // Valences as this round's collapses change them (an opposite vertex
        // may be shared by two collapses of the round).
        let mut degree: Vec<usize> = (0..n as u32)
            .map(|v| adjacency.neighbours(v).len())
            .collect();
        let mut collapses: Vec<(u32, u32, [f64; 3])> = Vec::new();
        for e in order {
            if done + collapses.len() >= wanted {
                break;
            }
            let [a, b] = edges.pairs[e as usize];
            if locked[a as usize] || locked[b as usize] {
                continue;
            }
            let inc = edges.incident(e as usize);
            if inc.len() != 2 {
                continue;
            }
            let c = third(faces[inc[0].0 as usize], a, b);
            let d = third(faces[inc[1].0 as usize], a, b);
            let (na, nb) = (adjacency.neighbours(a), adjacency.neighbours(b));
            // Link condition: a and b share exactly the two opposite vertices.
            if c == d || common_count(na, nb) != 2 {
                continue;
            }
            // The merged vertex has valence deg a + deg b − 4, and c and d
            // lose one each: keep every valence at 3 or more.
            let merged = na.len() + nb.len();
            if degree[c as usize] <= 3
                || degree[d as usize] <= 3
                || merged < 7
                || merged - 4 > MAX_VALENCE
            {
                continue;
            }
            let m = midpoint(vertices[a as usize], vertices[b as usize]);
            let moved_ok = incidence
                .neighbours(a)
                .iter()
                .chain(incidence.neighbours(b))
                .all(|&f| {
                    let tri = faces[f as usize];
                    if tri.contains(&a) && tri.contains(&b) {
                        return true;
                    }
                    let old = tri.map(|i| vertices[i as usize]);
                    let new = tri.map(|i| {
                        if i == a || i == b {
                            m
                        } else {
                            vertices[i as usize]
                        }
                    });
                    let (no, nn) = (
                        unit(face_cross(old[0], old[1], old[2])),
                        unit(face_cross(new[0], new[1], new[2])),
                    );
                    let (qo, qn) = (
                        quality(old[0], old[1], old[2]),
                        quality(new[0], new[1], new[2]),
                    );
                    dot(no, nn) >= AGREE && qn >= qo.min(0.1)
                });
            if !moved_ok {
                continue;
            }
            for &x in na.iter().chain(nb) {
                locked[x as usize] = true;
            }
            locked[a as usize] = true;
            locked[b as usize] = true;
            degree[c as usize] -= 1;
            degree[d as usize] -= 1;
            collapses.push((a, b, m));
        }
        if collapses.is_empty() {
            break;
        }
        done += collapses.len();
        let mut target: Vec<u32> = (0..n as u32).collect();
        for &(a, b, m) in &collapses {
            vertices[a as usize] = m;
            target[b as usize] = a;
        }
        faces.retain_mut(|f| {
            *f = f.map(|i| target[i as usize]);
            f[0] != f[1] && f[1] != f[2] && f[0] != f[2]
        });
    }
}

/// Size of the intersection of two sorted lists.
fn common_count(a: &[u32], b: &[u32]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

/// The corner of `tri` that is neither `a` nor `b`.
fn third(tri: [u32; 3], a: u32, b: u32) -> u32 {
    tri.into_iter()
        .find(|&x| x != a && x != b)
        .unwrap_or(tri[0])
}

// ---------------------------------------------------------------------------
// Partiality: holes and cuts.

/// Settings of [`cut_holes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartialityParams {
    /// Number of holes.
    pub holes: usize,
    /// Area of each hole, as a fraction of the input's total area.
    pub hole_fraction: f64,
    /// Area cut off by a random plane, as a fraction of the total (0: no cut).
    pub cut_fraction: f64,
}

impl PartialityParams {
    /// The settings of strength `s` (clamped to 1..=5): `s` holes of 3% of the
    /// area each, and from s = 4 a planar cut of 10% (s = 4) or 20% (s = 5).
    /// Removed in all: 3%, 6%, 9%, 22%, 35%.
    pub fn for_strength(strength: u32) -> PartialityParams {
        let s = strength.clamp(1, 5);
        PartialityParams {
            holes: s as usize,
            hole_fraction: 0.03,
            cut_fraction: match s {
                4 => 0.1,
                5 => 0.2,
                _ => 0.0,
            },
        }
    }

    /// The fraction of the area these settings remove (before the small
    /// leftover components go).
    pub fn removed_fraction(&self) -> f64 {
        self.holes as f64 * self.hole_fraction + self.cut_fraction
    }
}

/// The partiality transformation at `strength` (see
/// [`PartialityParams::for_strength`]).
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3, F' #F' by 3, with open boundaries
pub fn partiality(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    cut_holes(mesh, &PartialityParams::for_strength(strength), seed)
}

/// Removes parts of the surface:
///
/// 1. when `cut_fraction > 0`, clips the mesh by a plane of random normal,
///    placed so that about that fraction of the area lies beyond it (the
///    crossing triangles are split at the plane, so the cut is straight);
/// 2. `holes` times, grows a patch of faces breadth-first (across shared
///    edges) from a random remaining face until it holds `hole_fraction` of
///    the input's area, and removes it;
/// 3. drops the components with fewer than 1% of the remaining faces (always
///    keeping the largest) and the vertices no face uses.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3, F' #F' by 3
pub fn cut_holes(mesh: &Mesh, params: &PartialityParams, seed: u64) -> Mesh {
    if !is_valid(mesh) || mesh.faces.is_empty() {
        return mesh.clone();
    }
    let mut rng = Rng::new(seed);
    let total_area = mesh.total_area();
    let (vertices, faces) = if params.cut_fraction > 0.0 {
        let normal = loop {
            let g = [rng.gaussian(), rng.gaussian(), rng.gaussian()];
            if norm(g) > 1e-6 {
                break unit(g);
            }
        };
        plane_cut(mesh, normal, params.cut_fraction.min(1.0))
    } else {
        (mesh.vertices.clone(), mesh.faces.clone())
    };

    // Holes.
    let areas: Vec<f64> = faces
        .iter()
        .map(|f| 0.5 * norm(face_cross_idx(&vertices, *f)))
        .collect();
    let edges = EdgeTable::build(&faces);
    let adjacency = edges.face_adjacency(faces.len());
    let mut removed = vec![false; faces.len()];
    let mut queue = VecDeque::new();
    let mut in_patch = vec![false; faces.len()];
    for _ in 0..params.holes {
        let remaining: usize = removed.iter().filter(|r| !**r).count();
        if remaining == 0 {
            break;
        }
        // A uniformly random remaining face: the k-th one not removed.
        let k = rng.below(remaining as u64) as usize;
        let Some(seed_face) = (0..faces.len()).filter(|&f| !removed[f]).nth(k) else {
            break;
        };
        let goal = params.hole_fraction * total_area;
        let mut area = 0.0;
        let mut patch = Vec::new();
        queue.clear();
        queue.push_back(seed_face as u32);
        in_patch[seed_face] = true;
        while let Some(f) = queue.pop_front() {
            area += areas[f as usize];
            patch.push(f);
            if area >= goal {
                break;
            }
            for &g in adjacency.neighbours(f) {
                if !removed[g as usize] && !in_patch[g as usize] {
                    in_patch[g as usize] = true;
                    queue.push_back(g);
                }
            }
        }
        for &f in &patch {
            removed[f as usize] = true;
        }
        // Faces queued but not taken go back to the pool.
        for f in queue.drain(..) {
            in_patch[f as usize] = false;
        }
        for &f in &patch {
            in_patch[f as usize] = false;
        }
    }
    let faces: Vec<[u32; 3]> = faces
        .into_iter()
        .zip(removed)
        .filter(|(_, r)| !r)
        .map(|(f, _)| f)
        .collect();
    let faces = drop_small_components(vertices.len(), faces, 0.01);
    compact(&vertices, &faces)
}

/// Clips `mesh` by the plane of unit `normal` whose far side holds about
/// `fraction` of the area (measured by face centroids). Returns the vertices
/// (input ones, then the points on cut edges) and the kept faces.
fn plane_cut(mesh: &Mesh, normal: [f64; 3], fraction: f64) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let total = mesh.total_area();
    let mut by_height: Vec<(f64, f64)> = (0..mesh.faces.len())
        .map(|f| {
            let [a, b, c] = mesh.faces[f].map(|i| mesh.vertices[i as usize]);
            let centroid = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
            (dot(centroid, normal), mesh.face_area(f))
        })
        .collect();
    by_height.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut acc = 0.0;
    let mut offset = by_height.last().map_or(0.0, |x| x.0);
    for &(h, a) in &by_height {
        acc += a;
        if acc >= fraction * total {
            offset = h;
            break;
        }
    }
    let mut vertices = mesh.vertices.clone();
    // Signed distance beyond the plane; > 0 is cut away.
    let d: Vec<f64> = mesh
        .vertices
        .iter()
        .map(|&p| dot(p, normal) - offset)
        .collect();
    let mut on_edge: HashMap<(u32, u32), u32> = HashMap::new();
    // The point where edge i–j (i kept, j cut) crosses the plane.
    let mut cross_point = |i: u32, j: u32, vertices: &mut Vec<[f64; 3]>| -> u32 {
        let (di, dj) = (d[i as usize], d[j as usize]);
        let t = di / (di - dj);
        // A crossing within 0.01% of the edge from the kept corner is the
        // corner: the sliver it would leave is dropped as degenerate.
        if t.is_nan() || t <= 1e-4 {
            return i;
        }
        *on_edge.entry((i.min(j), i.max(j))).or_insert_with(|| {
            let (p, q) = (vertices[i as usize], vertices[j as usize]);
            vertices.push([0, 1, 2].map(|k| p[k] + t * (q[k] - p[k])));
            (vertices.len() - 1) as u32
        })
    };
    let mut faces = Vec::with_capacity(mesh.faces.len());
    for &tri in &mesh.faces {
        let cut = tri.map(|i| d[i as usize] > 0.0);
        match cut.iter().filter(|c| **c).count() {
            0 => faces.push(tri),
            3 => {}
            1 => {
                // Rotate so that the cut corner comes first: (c, k1, k2).
                let r = cut.iter().position(|c| *c).unwrap_or(0);
                let [c, k1, k2] = [tri[r], tri[(r + 1) % 3], tri[(r + 2) % 3]];
                let p1 = cross_point(k2, c, &mut vertices);
                let p2 = cross_point(k1, c, &mut vertices);
                faces.push([p2, k1, k2]);
                faces.push([p2, k2, p1]);
            }
            _ => {
                // Rotate so that the kept corner comes first: (k, c1, c2).
                let r = cut.iter().position(|c| !*c).unwrap_or(0);
                let [k, c1, c2] = [tri[r], tri[(r + 1) % 3], tri[(r + 2) % 3]];
                let p1 = cross_point(k, c1, &mut vertices);
                let p2 = cross_point(k, c2, &mut vertices);
                faces.push([k, p1, p2]);
            }
        }
    }
    faces.retain(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
    (vertices, faces)
}

/// Keeps the faces of components (through shared vertices) that hold at least
/// `fraction` of the faces, and always the largest component.
fn drop_small_components(n: usize, faces: Vec<[u32; 3]>, fraction: f64) -> Vec<[u32; 3]> {
    if faces.is_empty() {
        return faces;
    }
    let (label, count) = heatseek_mesh::topology::connected_components(n, &faces);
    let mut size = vec![0usize; count];
    for f in &faces {
        size[label[f[0] as usize] as usize] += 1;
    }
    let largest = (0..count)
        .max_by_key(|&c| (size[c], std::cmp::Reverse(c)))
        .unwrap_or(0);
    let min = fraction * faces.len() as f64;
    faces
        .into_iter()
        .filter(|f| {
            let c = label[f[0] as usize] as usize;
            c == largest || size[c] as f64 >= min
        })
        .collect()
}

// ---------------------------------------------------------------------------
// Noise and scale.

/// The noise level of `strength` (clamped to 1..=5): σ = 0.1·s × `mean_edge`.
pub fn noise_sigma(strength: u32, mean_edge: f64) -> f64 {
    0.1 * f64::from(strength.clamp(1, 5)) * mean_edge
}

/// The noise transformation at `strength`: [`normal_noise`] with
/// σ = [`noise_sigma`] of the mesh's [`mean_edge_length`].
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V by 3, F unchanged
pub fn noise(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    if !is_valid(mesh) {
        return mesh.clone();
    }
    normal_noise(mesh, noise_sigma(strength, mean_edge_length(mesh)), seed)
}

/// Moves every vertex along its unit area-weighted normal by an independent
/// N(0, σ²) amount (so the RMS displacement is σ, the mean absolute one
/// σ·√(2/π) ≈ 0.8σ). A vertex without a normal (no face, or only degenerate
/// ones) stays put, consuming its random number all the same.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - `sigma` standard deviation of the displacement, in mesh units
/// - returns V' #V by 3, F unchanged
pub fn normal_noise(mesh: &Mesh, sigma: f64, seed: u64) -> Mesh {
    if !is_valid(mesh) || !sigma.is_finite() {
        return mesh.clone();
    }
    let normals = vertex_normals(mesh);
    let mut rng = Rng::new(seed);
    let vertices = mesh
        .vertices
        .iter()
        .zip(&normals)
        .map(|(&p, &n)| {
            let t = sigma * rng.gaussian();
            [p[0] + t * n[0], p[1] + t * n[1], p[2] + t * n[2]]
        })
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}

/// The scale factor of `strength` (clamped to 1..=5): `5^(s/5)` or its
/// inverse, the direction drawn from `seed` (s = 1: ×1.38 or ×0.72,
/// s = 3: ×2.63 or ×0.38, s = 5: ×5 or ×0.2).
pub fn scale_factor(strength: u32, seed: u64) -> f64 {
    let m = 5f64.powf(f64::from(strength.clamp(1, 5)) / 5.0);
    if Rng::new(seed).next_u64() & 1 == 0 {
        m
    } else {
        1.0 / m
    }
}

/// The scale transformation at `strength`: [`scale_about_centroid`] by
/// [`scale_factor`].
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V by 3, F unchanged; area × factor²
pub fn scale(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    scale_about_centroid(mesh, scale_factor(strength, seed))
}

/// Scales `mesh` by `factor` about its area-weighted centroid (the vertex
/// mean when the area is zero), so the shape stays where it was.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V by 3, F unchanged
pub fn scale_about_centroid(mesh: &Mesh, factor: f64) -> Mesh {
    if !is_valid(mesh) || !factor.is_finite() {
        return mesh.clone();
    }
    let c = centroid(mesh);
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| [0, 1, 2].map(|k| c[k] + factor * (p[k] - c[k])))
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}

// ---------------------------------------------------------------------------
// Shared geometry.

/// Mean length of the mesh's undirected edges (0 without faces).
///
/// - `mesh`  V #V by 3, F #F by 3
pub fn mean_edge_length(mesh: &Mesh) -> f64 {
    if !is_valid(mesh) {
        return 0.0;
    }
    EdgeTable::build(&mesh.faces).mean_length(&mesh.vertices)
}

/// Unit area-weighted vertex normals (the sum of the incident faces' cross
/// products, normalized); zero for a vertex without a well-defined normal.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns N #V by 3
pub fn vertex_normals(mesh: &Mesh) -> Vec<[f64; 3]> {
    let mut normals = vec![[0.0; 3]; mesh.vertices.len()];
    if !is_valid(mesh) {
        return normals;
    }
    for f in &mesh.faces {
        let n = face_cross_idx(&mesh.vertices, *f);
        for &i in f {
            normals[i as usize] = add(normals[i as usize], n);
        }
    }
    normals.into_iter().map(unit).collect()
}

/// The area-weighted centroid of the surface (vertex mean without area).
fn centroid(mesh: &Mesh) -> [f64; 3] {
    let mut c = [0.0; 3];
    let mut area = 0.0;
    for f in &mesh.faces {
        let [a, b, d] = f.map(|i| mesh.vertices[i as usize]);
        let w = 0.5 * norm(face_cross(a, b, d));
        for k in 0..3 {
            c[k] += w * (a[k] + b[k] + d[k]) / 3.0;
        }
        area += w;
    }
    if area > 0.0 && c.iter().all(|x| x.is_finite()) {
        return c.map(|x| x / area);
    }
    let n = mesh.vertices.len().max(1) as f64;
    let mut m = [0.0; 3];
    for p in &mesh.vertices {
        for k in 0..3 {
            m[k] += p[k] / n;
        }
    }
    m
}

fn diagonal(mesh: &Mesh) -> f64 {
    mesh.bounding_box()
        .map_or(0.0, |(lo, hi)| dist2(lo, hi).sqrt())
}

/// Faces index the vertices and every coordinate is finite.
fn is_valid(mesh: &Mesh) -> bool {
    let n = mesh.vertices.len();
    n < u32::MAX as usize
        && mesh
            .faces
            .iter()
            .all(|f| f.iter().all(|&i| (i as usize) < n))
        && mesh
            .vertices
            .iter()
            .all(|p| p.iter().all(|c| c.is_finite()))
}

/// Drops faces with a repeated corner and the vertices no face uses,
/// renumbering the rest in their old order.
fn compact(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Mesh {
    let mut index = vec![u32::MAX; vertices.len()];
    let faces: Vec<[u32; 3]> = faces
        .iter()
        .copied()
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .collect();
    for f in &faces {
        for &i in f {
            index[i as usize] = 0;
        }
    }
    let mut kept = Vec::with_capacity(vertices.len());
    for (i, p) in vertices.iter().enumerate() {
        if index[i] != u32::MAX {
            index[i] = kept.len() as u32;
            kept.push(*p);
        }
    }
    Mesh {
        vertices: kept,
        faces: faces
            .into_iter()
            .map(|f| f.map(|i| index[i as usize]))
            .collect(),
    }
}

fn referenced_count(n: usize, faces: &[[u32; 3]]) -> usize {
    let mut used = vec![false; n];
    for f in faces {
        for &i in f {
            used[i as usize] = true;
        }
    }
    used.into_iter().filter(|u| *u).count()
}

fn sorted(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = sub(a, b);
    dot(d, d)
}

fn midpoint(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|k| 0.5 * (a[k] + b[k]))
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a);
    if n > 0.0 && n.is_finite() {
        a.map(|x| x / n)
    } else {
        [0.0; 3]
    }
}

/// (b − a) × (c − a): twice the area times the unit normal.
fn face_cross(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let (u, v) = (sub(b, a), sub(c, a));
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

fn face_cross_idx(vertices: &[[f64; 3]], f: [u32; 3]) -> [f64; 3] {
    let [a, b, c] = f.map(|i| vertices[i as usize]);
    face_cross(a, b, c)
}

/// Compressed rows: row `i` is `items[start[i]..start[i + 1]]`.
struct Csr {
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Csr {
    /// Rows of `n` from (row, item) pairs; each row sorted and deduplicated.
    fn from_pairs(n: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> Csr {
        let mut count = vec![0u32; n + 1];
        for (r, _) in pairs.clone() {
            count[r as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[n] as usize];
        for (r, x) in pairs {
            items[fill[r as usize] as usize] = x;
            fill[r as usize] += 1;
        }
        // Sort and deduplicate each row in place, then repack.
        let mut start = vec![0u32; n + 1];
        let mut out = Vec::with_capacity(items.len());
        for i in 0..n {
            let row = &mut items[count[i] as usize..count[i + 1] as usize];
            row.sort_unstable();
            let mut last = None;
            for &x in row.iter() {
                if last != Some(x) {
                    out.push(x);
                    last = Some(x);
                }
            }
            start[i + 1] = out.len() as u32;
        }
        Csr { start, items: out }
    }

    fn neighbours(&self, i: u32) -> &[u32] {
        let i = i as usize;
        &self.items[self.start[i] as usize..self.start[i + 1] as usize]
    }
}

/// The faces incident to each vertex, in face order.
fn vertex_faces(n: usize, faces: &[[u32; 3]]) -> Csr {
    Csr::from_pairs(
        n,
        faces
            .iter()
            .enumerate()
            .flat_map(|(f, tri)| tri.map(|v| (v, f as u32))),
    )
}

/// Undirected edges in order of their sorted (lower, higher) vertex pair, each
/// with the faces that use it and whether they run lower → higher.
struct EdgeTable {
    pairs: Vec<[u32; 2]>,
    start: Vec<u32>,
    uses: Vec<(u32, bool)>,
}

impl EdgeTable {
    fn build(faces: &[[u32; 3]]) -> EdgeTable {
        let mut half: Vec<(u32, u32, u32, bool)> = Vec::with_capacity(3 * faces.len());
        for (f, tri) in faces.iter().enumerate() {
            for k in 0..3 {
                let (i, j) = (tri[k], tri[(k + 1) % 3]);
                half.push((i.min(j), i.max(j), f as u32, i < j));
            }
        }
        half.sort_unstable();
        let mut pairs = Vec::with_capacity(half.len() / 2 + 1);
        let mut start = Vec::with_capacity(half.len() / 2 + 2);
        let mut uses = Vec::with_capacity(half.len());
        for (k, &(a, b, f, fwd)) in half.iter().enumerate() {
            if k == 0 || half[k - 1].0 != a || half[k - 1].1 != b {
                pairs.push([a, b]);
                start.push(uses.len() as u32);
            }
            uses.push((f, fwd));
        }
        start.push(uses.len() as u32);
        EdgeTable { pairs, start, uses }
    }

    fn incident(&self, e: usize) -> &[(u32, bool)] {
        &self.uses[self.start[e] as usize..self.start[e + 1] as usize]
    }

    fn vertex_adjacency(&self, n: usize) -> Csr {
        Csr::from_pairs(n, self.pairs.iter().flat_map(|&[a, b]| [(a, b), (b, a)]))
    }

    /// Faces sharing an edge with each face.
    fn face_adjacency(&self, f: usize) -> Csr {
        let pairs = (0..self.pairs.len()).flat_map(move |e| {
            let inc = self.incident(e);
            (0..inc.len()).flat_map(move |i| {
                (0..inc.len())
                    .filter(move |&j| j != i)
                    .map(move |j| (inc[i].0, inc[j].0))
            })
        });
        Csr::from_pairs(f, pairs)
    }

    fn mean_length(&self, vertices: &[[f64; 3]]) -> f64 {
        if self.pairs.is_empty() {
            return 0.0;
        }
        let total: f64 = self
            .pairs
            .iter()
            .map(|&[a, b]| dist2(vertices[a as usize], vertices[b as usize]).sqrt())
            .sum();
        total / self.pairs.len() as f64
    }
}

/// SplitMix64 (Steele, Lea, Flood 2014): a fixed stream per seed, so the
/// benchmark does not change with a random-number crate's version.
#[derive(Debug, Clone)]
pub(crate) struct Rng {
    state: u64,
}

impl Rng {
    pub(crate) fn new(seed: u64) -> Rng {
        Rng {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
        }
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.state)
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in 0..n (n > 0), by the multiply-high method.
    fn below(&mut self, n: u64) -> u64 {
        ((u128::from(self.next_u64()) * u128::from(n)) >> 64) as u64
    }

    /// Standard normal (Box–Muller, one of the pair).
    fn gaussian(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Fisher–Yates.
    fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            items.swap(i, j);
        }
    }
}

/// The SplitMix64 output function: a bijective 64-bit mixer.
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
