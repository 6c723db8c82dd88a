//! Points bucketed in cubes, for the searches of a fixed reach (gap closing,
//! bridging): the points within `cell` of a point lie in the 27 cubes
//! around its own.

use std::collections::HashMap;

pub(crate) struct PointGrid {
    cell: f64,
    cubes: HashMap<[i64; 3], Vec<u32>>,
}

impl PointGrid {
    /// An empty grid of cubes of side `cell` (> 0).
    pub(crate) fn new(cell: f64) -> PointGrid {
        PointGrid {
            cell,
            cubes: HashMap::new(),
        }
    }

    fn cube(&self, p: [f64; 3]) -> [i64; 3] {
        p.map(|x| (x / self.cell).floor() as i64)
    }

    /// Adds point `v` at `p`.
    pub(crate) fn insert(&mut self, p: [f64; 3], v: u32) {
        let c = self.cube(p);
        self.cubes.entry(c).or_default().push(v);
    }

    /// The points of the 27 cubes around `p`'s (every point within `cell`
    /// of `p`, and others), cube by cube, each in insertion order.
    pub(crate) fn near(&self, p: [f64; 3]) -> impl Iterator<Item = u32> + '_ {
        let c = self.cube(p);
        (-1..=1)
            .flat_map(move |dx| (-1..=1).flat_map(move |dy| (-1..=1).map(move |dz| [dx, dy, dz])))
            .filter_map(move |[dx, dy, dz]| self.cubes.get(&[c[0] + dx, c[1] + dy, c[2] + dz]))
            .flatten()
            .copied()
    }
}
