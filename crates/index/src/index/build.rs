//! How an [`Index`] computes the neighbourhood lists still pending: all
//! rows measured (exact), or a partitioned build (approximate, see
//! [`crate::partition`]) where the exact one would take too long; in steps
//! of bounded work, computed from a read-only index and then applied.

use rayon::prelude::*;

use super::{Index, NeighbourhoodLists, PARALLEL_MIN_ENTRIES};
use crate::neighbourhood::{self, Near};
use crate::partition::{Partition, UNASSIGNED};

/// Distance terms (pending lists × N × D) up to which
/// [`NeighbourhoodBuild::Auto`] computes the pending lists exactly: about
/// 4·10¹² terms, some three minutes of two cores (2·10¹² for the
/// symmetric build of [`Index::keep_neighbourhoods`], where each pair is
/// measured once). At D = 1176 a whole build is exact up to about 58,000
/// shapes, at D = 48 up to about 290,000.
pub const EXACT_BUILD_TERMS: f64 = 4e12;

/// Clusters probed per row by [`NeighbourhoodBuild::Auto`]'s partitioned
/// build: the fewest of 1, 2, 4, 6, 8 whose radii were within 0.5% of the
/// exact ones on average and 5% at the 99th percentile, on the development
/// library (803 everyday models among 100,000 distractors drawn around
/// them; docs/scaling.md).
pub const DEFAULT_PROBES: usize = 2;

/// How lists still to compute are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NeighbourhoodBuild {
    /// Exact while the pending lists' exact work is at most
    /// [`EXACT_BUILD_TERMS`], else partitioned with [`DEFAULT_PROBES`].
    #[default]
    Auto,
    /// Every list against every row, whatever it costs.
    Exact,
    /// Every list against the rows of its `probes` nearest clusters' (and
    /// its step's other rows' probed clusters).
    Partitioned { probes: usize },
}

/// One step of a build, computed by [`Index::neighbourhood_step`] from a
/// read-only index, for [`Index::apply_neighbourhood_step`].
#[derive(Debug, Clone)]
pub struct NeighbourhoodStep {
    generation: u64,
    k: usize,
    work: Work,
}

#[derive(Debug, Clone)]
enum Work {
    Nothing,
    /// Trained centroids, every row unassigned.
    Train(Partition),
    /// (id, its probed clusters, nearest first).
    Assign(Vec<(u64, Vec<u32>)>),
    Lists(NeighbourhoodLists, bool),
}

impl NeighbourhoodStep {
    /// Whether the step does nothing (no list pending).
    pub fn is_empty(&self) -> bool {
        matches!(self.work, Work::Nothing)
    }
}

impl Index {
    /// How lists still to compute are computed from now on (the lists
    /// computed so far stay).
    pub fn set_neighbourhood_build(&mut self, build: NeighbourhoodBuild) {
        self.neighbourhood_build = build;
    }

    pub fn neighbourhood_build(&self) -> NeighbourhoodBuild {
        self.neighbourhood_build
    }

    /// Whether the complete lists were computed (some of them) by a
    /// partitioned build; None without complete lists.
    pub fn neighbourhoods_approximate(&self) -> Option<bool> {
        self.complete_neighbourhoods().map(|n| n.approximate)
    }

    /// The probes of a partitioned build of the lists now pending, or None
    /// for an exact one (see [`NeighbourhoodBuild`]).
    pub(super) fn partitioned_probes(&self, pending: usize) -> Option<usize> {
        match self.neighbourhood_build {
            NeighbourhoodBuild::Exact => None,
            NeighbourhoodBuild::Partitioned { probes } => Some(probes.max(1)),
            // (a partitioned build under way goes on: its last lists cost
            // little each, while an exact list costs a pass over every row)
            NeighbourhoodBuild::Auto
                if self
                    .neighbourhoods
                    .as_ref()
                    .is_some_and(|n| n.partition.is_some()) =>
            {
                Some(DEFAULT_PROBES)
            }
            NeighbourhoodBuild::Auto => {
                let terms = pending as f64 * self.len() as f64 * self.dim as f64;
                (terms > EXACT_BUILD_TERMS).then_some(DEFAULT_PROBES)
            }
        }
    }

    /// The next step of the build of the pending lists, about `work`
    /// distance terms (targets × rows × D; at least 16 lists or one
    /// cluster's rows, whichever the build needs): an exact step computes
    /// lists against every row; a partitioned one first trains the
    /// centroids (on 32 sampled rows a centroid), then assigns rows to
    /// them, then computes the lists of one cluster's pending rows against
    /// the rows of the clusters they probe. Reads only, so that searches go
    /// on meanwhile.
    pub fn neighbourhood_step(&self, work: usize) -> NeighbourhoodStep {
        let step = |work| NeighbourhoodStep {
            generation: self.generation,
            k: self.neighbourhoods.as_ref().map_or(1, |n| n.k),
            work,
        };
        let Some(n) = self.neighbourhoods.as_ref().filter(|n| n.pending > 0) else {
            return step(Work::Nothing);
        };
        let (d, len) = (self.dim, self.len());
        let parallel = self.data.len() >= PARALLEL_MIN_ENTRIES / 16;
        let Some(probes) = self.partitioned_probes(n.pending) else {
            let rows = 16 * (work / (16 * len.max(1) * d)).clamp(2, 256);
            let ids = self.pending_neighbourhood_ids(rows);
            return step(Work::Lists(self.neighbourhood_lists_for(&ids), false));
        };
        let Some(p) = &n.partition else {
            return step(Work::Train(Partition::train(
                self.metric,
                d,
                &self.data,
                &self.ids,
                self.codes.as_ref(),
                probes,
                parallel,
            )));
        };
        let row = |r: usize| &self.data[r * d..(r + 1) * d];
        let c = p.clusters(d);
        if p.unassigned > 0 {
            let rows: Vec<usize> = (0..len)
                .filter(|&r| p.cluster(r) == UNASSIGNED)
                .take((work / (c * d).max(1)).max(16))
                .collect();
            let nearest = match &self.codes {
                Some(codes) => p.nearest_by_codes(self.metric, d, codes, &rows, parallel),
                None => {
                    let queries: Vec<&[f32]> = rows.iter().map(|&r| row(r)).collect();
                    p.nearest(self.metric, d, &queries, parallel)
                }
            };
            return step(Work::Assign(
                rows.iter().map(|&r| self.ids[r]).zip(nearest).collect(),
            ));
        }
        // One cluster's pending rows (the first pending row's), each against
        // the rows of the clusters it probes.
        let first = n.built.iter().position(|&b| !b).expect("a list is pending");
        let own = p.cluster(first);
        let mut targets: Vec<usize> = (0..len)
            .filter(|&r| !n.built[r] && p.cluster(r) == own)
            .collect();
        // (by id, so that two nodes holding the same rows in another order
        // split a cluster into the same steps and compute the same lists)
        targets.sort_unstable_by_key(|&r| self.ids[r]);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); c];
        for r in 0..len {
            members[p.cluster(r) as usize].push(r);
        }
        // As many targets as `work` allows, at least 16.
        let cost = |r: usize| -> usize {
            p.probed(r)
                .iter()
                .map(|&b| members[b as usize].len())
                .sum::<usize>()
                * d
        };
        let (mut spent, mut take) = (0usize, 0usize);
        for &r in &targets {
            if take >= 16 && spent + cost(r) > work {
                break;
            }
            spent += cost(r);
            take += 1;
        }
        targets.truncate(take);
        // Each probed cluster against the targets that probe it; the
        // partial lists merged per target (in cluster order).
        let mut probing: Vec<Vec<usize>> = vec![Vec::new(); c];
        for (t, &r) in targets.iter().enumerate() {
            for &b in p.probed(r) {
                probing[b as usize].push(t);
            }
        }
        let groups: Vec<(usize, Vec<usize>)> = probing
            .into_iter()
            .enumerate()
            .filter(|(_, ts)| !ts.is_empty())
            .collect();
        let partial = |(b, ts): &(usize, Vec<usize>)| -> Vec<Vec<Near>> {
            let queries: Vec<(&[f32], Option<u64>)> = ts
                .iter()
                .map(|&t| (row(targets[t]), Some(self.ids[targets[t]])))
                .collect();
            neighbourhood::k_nearest(
                self.metric,
                d,
                &self.data,
                &self.ids,
                Some(&members[*b]),
                &queries,
                n.k,
                parallel,
            )
        };
        let partials: Vec<Vec<Vec<Near>>> = if parallel {
            groups.par_iter().map(partial).collect()
        } else {
            groups.iter().map(partial).collect()
        };
        let mut lists: Vec<Vec<Near>> = vec![Vec::with_capacity(n.k + 1); targets.len()];
        for ((_, ts), ls) in groups.iter().zip(partials) {
            for (&t, l) in ts.iter().zip(ls) {
                for e in l {
                    neighbourhood::offer(&mut lists[t], n.k, e.distance, e.id);
                }
            }
        }
        // A list shorter than k (its probed clusters hold fewer other rows)
        // would be a mean over fewer, nearer shapes: such a list is computed
        // against the clusters nearest to its row, in order, until they hold
        // twice k rows and one cluster more than it probes.
        let full = n.k.min(len - 1);
        let lists: Vec<(u64, Vec<Near>)> = targets
            .iter()
            .zip(lists)
            .map(|(&r, l)| {
                if l.len() >= full {
                    return (self.ids[r], l);
                }
                let mut among = Vec::new();
                for (i, b) in p.ranked(self.metric, d, row(r)).into_iter().enumerate() {
                    if i > p.width && among.len() > 2 * n.k {
                        break;
                    }
                    among.extend_from_slice(&members[b as usize]);
                }
                let query = [(row(r), Some(self.ids[r]))];
                let l = neighbourhood::k_nearest(
                    self.metric,
                    d,
                    &self.data,
                    &self.ids,
                    Some(&among),
                    &query,
                    n.k,
                    false,
                );
                (self.ids[r], l.into_iter().next().unwrap_or_default())
            })
            .collect();
        step(Work::Lists(
            NeighbourhoodLists {
                generation: self.generation,
                k: n.k,
                lists,
            },
            true,
        ))
    }

    /// Takes a step of [`Index::neighbourhood_step`]; returns false (and
    /// takes nothing) if a row was inserted or removed since it was
    /// computed, or the lists were planned again.
    pub fn apply_neighbourhood_step(&mut self, step: NeighbourhoodStep) -> bool {
        let Some(n) = &mut self.neighbourhoods else {
            return false;
        };
        if step.generation != self.generation || step.k != n.k {
            return false;
        }
        match step.work {
            Work::Nothing => true,
            Work::Train(p) => {
                if n.pending == 0 || p.rows() != self.ids.len() {
                    return false;
                }
                n.partition = Some(p);
                true
            }
            Work::Assign(assigned) => {
                let Some(p) = &mut n.partition else {
                    return false;
                };
                for (id, near) in assigned {
                    if let Some(&r) = self.rows.get(&id) {
                        p.assign(r, &near);
                    }
                }
                true
            }
            Work::Lists(lists, approximate) => {
                if approximate && !lists.lists.is_empty() {
                    n.approximate = true;
                }
                self.set_neighbourhood_lists(lists)
            }
        }
    }

    /// Computes every pending list now, in steps of [`Index::neighbourhood_step`].
    pub(super) fn complete_pending_neighbourhoods(&mut self) {
        while self.neighbourhood_progress().is_some_and(|(_, p)| p > 0) {
            let step = self.neighbourhood_step(1 << 34);
            let applied = self.apply_neighbourhood_step(step);
            debug_assert!(applied, "nothing changes between a step and its apply");
        }
    }
}
