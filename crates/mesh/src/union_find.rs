//! Disjoint sets (union–find) over `0..n`, the one every part of heatseek
//! that groups things uses (components of a mesh or of a matrix's graph,
//! welded vertices, corners around a vertex, bridged parts).
//!
//! A set's root is always its smallest member, so labels and the choices
//! made from them do not depend on the order of the unions.

/// Disjoint sets of `0..n`, path halving, the smaller root kept.
#[derive(Debug, Clone)]
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons.
    pub fn new(n: usize) -> UnionFind {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.parent.len()
    }

    pub fn is_empty(&self) -> bool {
        self.parent.is_empty()
    }

    /// The root (smallest member) of `x`'s set.
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = p;
            x = p;
        }
        x
    }

    /// Joins the sets of `a` and `b`; returns whether they were apart.
    pub fn union(&mut self, a: u32, b: u32) -> bool {
        let (a, b) = (self.find(a), self.find(b));
        if a == b {
            return false;
        }
        self.parent[a.max(b) as usize] = a.min(b);
        true
    }

    /// A label in `0..count` per element, numbered in order of first
    /// appearance (the order of the sets' smallest members), and `count`.
    pub fn labels(&mut self) -> (Vec<u32>, usize) {
        let n = self.parent.len();
        let mut id = vec![u32::MAX; n];
        let mut label = vec![0u32; n];
        let mut count = 0u32;
        for v in 0..n as u32 {
            let r = self.find(v) as usize;
            if id[r] == u32::MAX {
                id[r] = count;
                count += 1;
            }
            label[v as usize] = id[r];
        }
        (label, count as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_are_the_smallest_members_whatever_the_order_of_the_unions() {
        let mut a = UnionFind::new(6);
        assert!(a.union(4, 2));
        assert!(a.union(5, 4));
        assert!(!a.union(2, 5));
        assert!(a.union(3, 0));
        let mut b = UnionFind::new(6);
        b.union(0, 3);
        b.union(2, 5);
        b.union(4, 5);
        for x in 0..6 {
            assert_eq!(a.find(x), b.find(x));
        }
        assert_eq!(a.find(5), 2);
        assert_eq!(a.labels(), (vec![0, 1, 2, 0, 2, 2], 3));
    }
}
