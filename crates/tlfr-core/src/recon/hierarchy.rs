//! A bounding-volume hierarchy over sample trajectories.
//!
//! Every sample's screen trajectory is bounded by a linear model in (u, v, t) plus an error
//! term ([`LinearTrajectory`]); a node stores intervals of the model's coefficients over its
//! samples, so the screen region its samples can reach from any box of lens positions and
//! times follows by interval arithmetic. The tree is built top-down by median splits along
//! the coefficient that spreads the samples' reach the most, so leaves gather samples with
//! similar positions *and* slopes, keeping the bounds tight for blurred and sharp samples
//! alike. Leaves are fixed-size runs of the reordered samples, which makes the binary tree's
//! shape a function of the sample count alone: it is laid out in pre-order with skip links and
//! built in parallel into disjoint parts of one array. Queries walk a 4-wide tree collapsed
//! from it, which tests the bounds of four children, and a leaf's eight samples, in vector
//! lanes at once; children are visited left to right, so candidates come out in leaf order.
//!
//! Samples whose trajectories cannot be bounded (they pass behind or arbitrarily close to the
//! camera during the shutter) are kept aside and offered to every query.

use std::ops::ControlFlow;

use super::preprocess::{LinearTrajectory, Prepared};
use super::{greater, lesser};
use crate::camera::CocCoefficients;

/// Samples per leaf.
pub const LEAF_SIZE: usize = 8;

/// Sub-trees larger than this many samples are built in parallel.
const PARALLEL_BUILD: usize = 1 << 15;

/// A box of lens positions and times and a screen rectangle, for one hierarchy query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QueryBox {
    /// Range of the lens coordinate u.
    pub u: [f32; 2],
    /// Range of the lens coordinate v.
    pub v: [f32; 2],
    /// Range of the time offset from mid-shutter, `t - 0.5`.
    pub s: [f32; 2],
    /// Screen x range that a trajectory must reach.
    pub x: [f32; 2],
    /// Screen y range that a trajectory must reach.
    pub y: [f32; 2],
}

impl QueryBox {
    /// The query of one location: trajectories that can pass within `radius` of `(x, y)` at
    /// lens point `(u, v)` and time `t`.
    pub fn point(x: f32, y: f32, u: f32, v: f32, t: f32, radius: f32) -> QueryBox {
        QueryBox {
            u: [u, u],
            v: [v, v],
            s: [t - 0.5, t - 0.5],
            x: [x - radius, x + radius],
            y: [y - radius, y + radius],
        }
    }
}

/// Interval bounds of the linear-model coefficients of a set of samples.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Bounds {
    x0: [f32; 2],
    y0: [f32; 2],
    k: [f32; 2],
    mx: [f32; 2],
    my: [f32; 2],
    err: f32,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        x0: [f32::INFINITY, f32::NEG_INFINITY],
        y0: [f32::INFINITY, f32::NEG_INFINITY],
        k: [f32::INFINITY, f32::NEG_INFINITY],
        mx: [f32::INFINITY, f32::NEG_INFINITY],
        my: [f32::INFINITY, f32::NEG_INFINITY],
        err: 0.0,
    };

    fn of(lin: &LinearTrajectory) -> Bounds {
        Bounds {
            x0: [lin.x0; 2],
            y0: [lin.y0; 2],
            k: [lin.k; 2],
            mx: [lin.mx; 2],
            my: [lin.my; 2],
            err: lin.err,
        }
    }

    fn union(&self, o: &Bounds) -> Bounds {
        let join = |a: [f32; 2], b: [f32; 2]| [a[0].min(b[0]), a[1].max(b[1])];
        Bounds {
            x0: join(self.x0, o.x0),
            y0: join(self.y0, o.y0),
            k: join(self.k, o.k),
            mx: join(self.mx, o.mx),
            my: join(self.my, o.my),
            err: self.err.max(o.err),
        }
    }
}

/// The linear models of up to [`LEAF_SIZE`] samples (a leaf's, or a packed run of a
/// candidate list), lane by lane, so that a query tests all of them at once; unused lanes are
/// NaN and reach nothing. The sign of a lane's `err` tells whether the sample keeps its depth
/// over the shutter (positive: its trajectory is the model itself, up to rounding) or not
/// (negative: the model only bounds a curve).
#[derive(Clone, Copy, Debug)]
pub struct ModelLanes {
    /// Pinhole x at mid-shutter.
    pub(super) x0: [f32; LEAF_SIZE],
    /// Pinhole y at mid-shutter.
    pub(super) y0: [f32; LEAF_SIZE],
    /// Defocus slope.
    pub(super) k: [f32; LEAF_SIZE],
    /// Motion slope dx/dt.
    pub(super) mx: [f32; LEAF_SIZE],
    /// Motion slope dy/dt.
    pub(super) my: [f32; LEAF_SIZE],
    /// Bound on the model's error, negative where the depth changes.
    pub(super) err: [f32; LEAF_SIZE],
}

impl ModelLanes {
    /// No model in any lane.
    pub const EMPTY: ModelLanes = ModelLanes {
        x0: [f32::NAN; LEAF_SIZE],
        y0: [f32::NAN; LEAF_SIZE],
        k: [f32::NAN; LEAF_SIZE],
        mx: [f32::NAN; LEAF_SIZE],
        my: [f32::NAN; LEAF_SIZE],
        err: [f32::NAN; LEAF_SIZE],
    };

    /// Copies lane `from_lane` of `from` into lane `lane`.
    #[inline]
    pub fn set_lane(&mut self, lane: usize, from: &ModelLanes, from_lane: usize) {
        self.x0[lane] = from.x0[from_lane];
        self.y0[lane] = from.y0[from_lane];
        self.k[lane] = from.k[from_lane];
        self.mx[lane] = from.mx[from_lane];
        self.my[lane] = from.my[from_lane];
        self.err[lane] = from.err[from_lane];
    }

    fn of(items: &[Item]) -> ModelLanes {
        let lane = |field: fn(&LinearTrajectory) -> f32| {
            std::array::from_fn(|j| items.get(j).map_or(f32::NAN, |item| field(&item.lin)))
        };
        ModelLanes {
            x0: lane(|l| l.x0),
            y0: lane(|l| l.y0),
            k: lane(|l| l.k),
            mx: lane(|l| l.mx),
            my: lane(|l| l.my),
            err: std::array::from_fn(|j| {
                items.get(j).map_or(f32::NAN, |item| {
                    if item.straight {
                        item.lin.err
                    } else {
                        -item.lin.err
                    }
                })
            }),
        }
    }

    /// Bit `j` set where sample `j` keeps its depth over the shutter, so that its trajectory
    /// is the straight line of its model.
    #[inline]
    pub fn straight_mask(&self) -> u32 {
        let mut mask = 0;
        for (j, err) in self.err.iter().enumerate() {
            mask |= u32::from(err.is_sign_positive()) << j;
        }
        mask
    }

    /// Bit `j` set where lane `j` holds a model.
    #[inline]
    pub fn valid_mask(&self) -> u32 {
        let mut mask = 0;
        for (j, x0) in self.x0.iter().enumerate() {
            mask |= u32::from(!x0.is_nan()) << j;
        }
        mask
    }

    /// Bound on the error of sample `j`'s model (see [`LinearTrajectory`]).
    #[inline]
    pub fn error(&self, j: usize) -> f32 {
        self.err[j].abs()
    }

    /// The model `[x0, y0, k, mx, my]` of sample `j` (see [`LinearTrajectory`]).
    #[inline]
    pub fn model(&self, j: usize) -> [f32; 5] {
        [self.x0[j], self.y0[j], self.k[j], self.mx[j], self.my[j]]
    }

    /// Bit `j` set where sample `j`'s trajectory can reach the query's rectangle. Every lane
    /// is tested without branches, so the loop runs in vector registers.
    #[inline]
    pub fn reach_mask(&self, q: &QueryBox) -> u32 {
        let min = |a: f32, b: f32| if a < b { a } else { b };
        let max = |a: f32, b: f32| if a > b { a } else { b };
        let mut mask = 0;
        for j in 0..LEAF_SIZE {
            let (k, e) = (self.k[j], self.err[j].abs());
            let axis = |base: f32, lens: [f32; 2], motion: f32, range: [f32; 2]| {
                let ku = [k * lens[0], k * lens[1]];
                let ms = [motion * q.s[0], motion * q.s[1]];
                let lo = base + min(ku[0], ku[1]) + min(ms[0], ms[1]) - e;
                let hi = base + max(ku[0], ku[1]) + max(ms[0], ms[1]) + e;
                (lo <= range[1]) & (hi >= range[0])
            };
            let x = axis(self.x0[j], q.u, self.mx[j], q.x);
            let y = axis(self.y0[j], q.v, self.my[j], q.y);
            mask |= ((x & y) as u32) << j;
        }
        mask
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Bounds,
    /// Index of the node following this sub-tree in pre-order.
    skip: u32,
    /// Leaf number, or `u32::MAX` for an inner node.
    leaf: u32,
}

impl Default for Node {
    fn default() -> Self {
        Node {
            bounds: Bounds::EMPTY,
            skip: 0,
            leaf: u32::MAX,
        }
    }
}

/// Children per node of the tree that queries walk.
const WIDTH: usize = 4;

/// Marks a child reference as a leaf number rather than a node index.
const LEAF_BIT: u32 = 1 << 31;

/// A node of the tree that queries walk: up to [`WIDTH`] children of the binary tree's
/// top-down build, their bounds lane by lane so that a query tests all of them at once.
/// Lanes without a child have NaN bounds and reach nothing.
#[derive(Clone, Copy, Debug)]
struct WideNode {
    x0: [[f32; WIDTH]; 2],
    y0: [[f32; WIDTH]; 2],
    k: [[f32; WIDTH]; 2],
    mx: [[f32; WIDTH]; 2],
    my: [[f32; WIDTH]; 2],
    err: [f32; WIDTH],
    /// Per lane: a node index, or a leaf number with [`LEAF_BIT`] set.
    child: [u32; WIDTH],
}

impl WideNode {
    const EMPTY: WideNode = WideNode {
        x0: [[f32::NAN; WIDTH]; 2],
        y0: [[f32::NAN; WIDTH]; 2],
        k: [[f32::NAN; WIDTH]; 2],
        mx: [[f32::NAN; WIDTH]; 2],
        my: [[f32::NAN; WIDTH]; 2],
        err: [f32::NAN; WIDTH],
        child: [u32::MAX; WIDTH],
    };

    fn set_lane(&mut self, lane: usize, b: &Bounds, child: u32) {
        for (to, from) in [
            (&mut self.x0, b.x0),
            (&mut self.y0, b.y0),
            (&mut self.k, b.k),
            (&mut self.mx, b.mx),
            (&mut self.my, b.my),
        ] {
            to[0][lane] = from[0];
            to[1][lane] = from[1];
        }
        self.err[lane] = b.err;
        self.child[lane] = child;
    }

    /// Bit `j` set where some trajectory within child `j`'s bounds can reach the query's
    /// rectangle, by interval arithmetic, in every lane without branches.
    #[inline]
    fn reach_mask(&self, q: &QueryBox) -> u32 {
        let min = |a: f32, b: f32| if a < b { a } else { b };
        let max = |a: f32, b: f32| if a > b { a } else { b };
        let product = |lo: f32, hi: f32, r: [f32; 2]| {
            let p = [lo * r[0], lo * r[1], hi * r[0], hi * r[1]];
            [
                min(min(p[0], p[1]), min(p[2], p[3])),
                max(max(p[0], p[1]), max(p[2], p[3])),
            ]
        };
        let mut mask = 0;
        for j in 0..WIDTH {
            let e = self.err[j];
            let axis = |base: &[[f32; WIDTH]; 2],
                        lens: [f32; 2],
                        motion: &[[f32; WIDTH]; 2],
                        range: [f32; 2]| {
                let ku = product(self.k[0][j], self.k[1][j], lens);
                let ms = product(motion[0][j], motion[1][j], q.s);
                let lo = base[0][j] + ku[0] + ms[0] - e;
                let hi = base[1][j] + ku[1] + ms[1] + e;
                (lo <= range[1]) & (hi >= range[0])
            };
            let x = axis(&self.x0, q.u, &self.mx, q.x);
            let y = axis(&self.y0, q.v, &self.my, q.y);
            mask |= ((x & y) as u32) << j;
        }
        mask
    }
}

/// Collapses the binary tree `nodes` (pre-order, skip links) below node `index` into
/// `wide`, each wide node taking up to [`WIDTH`] of the binary nodes below it in left-to-right
/// order; returns the index of the wide node.
fn widen(nodes: &[Node], index: usize, wide: &mut Vec<WideNode>) -> u32 {
    let mut children = vec![index];
    if nodes[index].leaf == u32::MAX {
        children = binary_children(nodes, index).to_vec();
        // Expand inner children in place, largest sub-tree first, keeping their order.
        while children.len() < WIDTH {
            let size = |&i: &usize| nodes[i].skip as usize - i;
            let inner = children
                .iter()
                .enumerate()
                .filter(|(_, &i)| nodes[i].leaf == u32::MAX)
                .max_by_key(|(_, i)| size(i));
            let Some((at, &i)) = inner else { break };
            children.splice(at..=at, binary_children(nodes, i));
        }
    }
    let slot = wide.len();
    wide.push(WideNode::EMPTY);
    for (lane, &c) in children.iter().enumerate() {
        let node = &nodes[c];
        let child = if node.leaf != u32::MAX {
            LEAF_BIT | node.leaf
        } else {
            widen(nodes, c, wide)
        };
        wide[slot].set_lane(lane, &node.bounds, child);
    }
    slot as u32
}

/// The two children of inner node `index` of the pre-order binary tree.
fn binary_children(nodes: &[Node], index: usize) -> [usize; 2] {
    [index + 1, nodes[index + 1].skip as usize]
}

/// A bounded sample as the build sorts it: its model, where it is in the samples, and
/// whether it keeps its depth over the shutter.
#[derive(Clone, Copy)]
struct Item {
    lin: LinearTrajectory,
    index: u32,
    straight: bool,
}

/// Items freed at a time while [`leaves_and_order`] reads them (4 MiB).
const RELEASE_ITEMS: usize = 1 << 17;

/// The linear models of the sorted `items`, leaf by leaf, and the index of each item's
/// sample. The items are read from the back and their memory released as they go, so that
/// they and the leaves never take their whole size together.
fn leaves_and_order(mut items: Vec<Item>) -> (Vec<ModelLanes>, Vec<u32>) {
    let count = items.len().div_ceil(LEAF_SIZE);
    let mut leaves = Vec::with_capacity(count);
    let mut order = vec![0; items.len()];
    for leaf in (0..count).rev() {
        let start = leaf * LEAF_SIZE;
        leaves.push(ModelLanes::of(&items[start..]));
        for (to, item) in order[start..].iter_mut().zip(&items[start..]) {
            *to = item.index;
        }
        items.truncate(start);
        if items.capacity() - items.len() >= RELEASE_ITEMS {
            items.shrink_to_fit();
        }
    }
    leaves.reverse();
    (leaves, order)
}

/// Destinations per bucket of [`permute`]'s last radix pass, as a power of 2 (a bucket's
/// samples fit in a core's cache).
const PERMUTE_BUCKET_SHIFT: u32 = 12;

/// Most buckets a range is split into by one radix pass of [`permute`], as a power of 2, so
/// that the places written at once stay few (in the cache and the TLB).
const PERMUTE_FAN_SHIFT: u32 = 8;

/// Puts `samples` in the order `order` (a permutation of their indices): `samples[k]`
/// becomes the old `samples[order[k]]`, in place. Following the permutation's cycles
/// through the whole array waits on memory at every step, so the samples are first sorted
/// by destination, in place, a few bits at a time (radix passes over ever smaller ranges,
/// each writing to at most 256 places at once), into buckets of 4096 consecutive
/// destinations; the cycles are then followed within each bucket, in the cache.
fn permute(samples: &mut [Prepared], order: &[u32]) {
    debug_assert_eq!(samples.len(), order.len());
    let count = samples.len();
    let mut destination = vec![0u32; count];
    for (to, &from) in order.iter().enumerate() {
        destination[from as usize] = to as u32;
    }
    let mut shift = PERMUTE_BUCKET_SHIFT;
    while (count.saturating_sub(1) >> shift) >= 1 << PERMUTE_FAN_SHIFT {
        shift += PERMUTE_FAN_SHIFT;
    }
    let mut range = count.max(1);
    while shift >= PERMUTE_BUCKET_SHIFT {
        for start in (0..count).step_by(range) {
            let end = (start + range).min(count);
            let (part, to) = (&mut samples[start..end], &mut destination[start..end]);
            sort_into_buckets(part, to, start, shift);
        }
        range = 1 << shift;
        shift -= PERMUTE_FAN_SHIFT;
    }
    for i in 0..count {
        while destination[i] as usize != i {
            let j = destination[i] as usize;
            samples.swap(i, j);
            destination.swap(i, j);
        }
    }
}

/// One in-place radix pass of [`permute`] over the range of positions from `start` (a
/// multiple of `1 << shift`), whose samples are all destined for it: afterwards each bucket
/// of `1 << shift` consecutive positions holds the samples destined for it.
fn sort_into_buckets(samples: &mut [Prepared], destination: &mut [u32], start: usize, shift: u32) {
    let base = start >> shift;
    let bucket = |d: u32| (d >> shift) as usize - base;
    let size = 1usize << shift;
    let buckets = samples.len().div_ceil(size);
    // Before `heads[b]`, bucket b holds only its own samples.
    let mut heads: Vec<usize> = (0..buckets).map(|b| b * size).collect();
    for b in 0..buckets {
        let end = ((b + 1) * size).min(samples.len());
        while heads[b] < end {
            let i = heads[b];
            let home = bucket(destination[i]);
            if home != b {
                let j = heads[home];
                samples.swap(i, j);
                destination.swap(i, j);
            }
            heads[home] += 1;
        }
    }
}

/// The scale of each model coefficient `[x0, y0, k, mx, my, err]` in its split key: how far
/// the coefficient moves a trajectory over the (u, t) domain.
const KEY_SCALE: [f32; 6] = [1.0, 1.0, 1.0, 0.5, 0.5, 1.0];

/// Reorders `items` so that the first `split` hold the smallest keys along `axis`
/// ([`KEY_SCALE`]), with one comparison function per axis (a field read each, no branch on
/// the axis).
fn split_along(items: &mut [Item], split: usize, axis: usize) {
    fn by(items: &mut [Item], split: usize, key: impl Fn(&Item) -> f32) {
        items.select_nth_unstable_by(split, |a, b| key(a).total_cmp(&key(b)));
    }
    match axis {
        0 => by(items, split, |i| i.lin.x0),
        1 => by(items, split, |i| i.lin.y0),
        2 => by(items, split, |i| i.lin.k),
        3 => by(items, split, |i| KEY_SCALE[3] * i.lin.mx),
        4 => by(items, split, |i| KEY_SCALE[4] * i.lin.my),
        _ => by(items, split, |i| i.lin.err),
    }
}

/// The hierarchy and the samples it indexes.
pub struct Hierarchy {
    /// The tree that queries walk; the root is node 0.
    nodes: Vec<WideNode>,
    /// Bounded samples in leaf order, then the unbounded ones.
    samples: Vec<Prepared>,
    /// Linear models of the bounded samples, leaf by leaf.
    leaves: Vec<ModelLanes>,
    /// Number of bounded samples (the first ones).
    bounded: usize,
}

impl Hierarchy {
    /// Builds the hierarchy over pre-processed samples (in parallel on the current rayon pool).
    pub fn build(samples: Vec<Prepared>, coc: &CocCoefficients) -> Hierarchy {
        Hierarchy::build_with_order(samples, coc).0
    }

    /// Builds the hierarchy as [`Hierarchy::build`] does, and the index in `samples` of each
    /// of its samples, so that other per-sample quantities can be put in its order.
    ///
    /// The tree is built over the samples' models and indices alone; the samples are put in
    /// its order in place at the end, so that no second copy of them is ever made.
    pub fn build_with_order(
        mut samples: Vec<Prepared>,
        coc: &CocCoefficients,
    ) -> (Hierarchy, Vec<u32>) {
        let mut items = Vec::with_capacity(samples.len());
        let mut unbounded = Vec::new();
        for (index, sample) in samples.iter().enumerate() {
            match LinearTrajectory::new(sample, coc) {
                Some(lin) => items.push(Item {
                    lin,
                    index: index as u32,
                    straight: sample.motion[2] == 0.0,
                }),
                None => unbounded.push(index as u32),
            }
        }
        let leaves = items.len().div_ceil(LEAF_SIZE);
        let mut nodes = vec![Node::default(); (2 * leaves).saturating_sub(1)];
        if !items.is_empty() {
            build_subtree(&mut items, &mut nodes, 0, 0);
        }
        // Collapsed before the per-sample arrays are made, and the binary tree freed, so that
        // the two trees never add to the peak memory.
        let mut wide = Vec::with_capacity(nodes.len() / (WIDTH - 1) + 1);
        if !nodes.is_empty() {
            widen(&nodes, 0, &mut wide);
        }
        drop(nodes);
        let bounded = items.len();
        let (leaves, mut order) = leaves_and_order(items);
        order.extend(unbounded);
        permute(&mut samples, &order);
        let hierarchy = Hierarchy {
            nodes: wide,
            samples,
            leaves,
            bounded,
        };
        (hierarchy, order)
    }

    /// All samples, indexed as the candidates that queries report.
    pub fn samples(&self) -> &[Prepared] {
        &self.samples
    }

    /// Number of samples whose trajectories could not be bounded.
    pub fn unbounded_count(&self) -> usize {
        self.samples.len() - self.bounded
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bytes held by the hierarchy and its samples.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<WideNode>()
            + self.samples.len() * std::mem::size_of::<Prepared>()
            + self.leaves.len() * std::mem::size_of::<ModelLanes>()
    }

    /// Calls `found` with the index of every sample whose trajectory may reach the query's
    /// rectangle from some lens point and time in its box (conservative: never misses one),
    /// in a fixed order.
    pub fn for_each_candidate(&self, q: &QueryBox, mut found: impl FnMut(u32)) {
        let _ = self.try_for_each_candidate(q, |i| {
            found(i);
            ControlFlow::Continue(())
        });
    }

    /// [`Hierarchy::for_each_candidate`] until `found` breaks, which ends the walk at the
    /// end of the leaf that broke it; whether it broke.
    pub fn try_for_each_candidate(
        &self,
        q: &QueryBox,
        mut found: impl FnMut(u32) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        self.for_each_leaf(q, |first, mask, _| {
            let mut flow = ControlFlow::Continue(());
            for_each_bit(mask, |j| {
                if flow.is_continue() {
                    flow = found(first + j);
                }
            });
            flow
        })?;
        self.unbounded().try_for_each(found)
    }

    /// Indices of the samples whose trajectories could not be bounded, which every query
    /// must consider.
    pub fn unbounded(&self) -> std::ops::Range<u32> {
        self.bounded as u32..self.samples.len() as u32
    }

    /// The bounded part of [`Hierarchy::for_each_candidate`] leaf by leaf: calls
    /// `found(first, mask, models)` for every leaf with a sample that may reach the query,
    /// `first` the index of the leaf's first sample, bit `j` of `mask` set where sample
    /// `first + j` may reach it, `models` the leaf's linear models; until `found` breaks,
    /// and whether it broke.
    pub fn for_each_leaf(
        &self,
        q: &QueryBox,
        mut found: impl FnMut(u32, u32, &ModelLanes) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        // A balanced tree of 2^32 samples is 32 levels deep, and a level leaves at most
        // WIDTH - 1 siblings on the stack.
        let mut stack = [0u32; 32 * (WIDTH - 1) + WIDTH];
        let mut depth = usize::from(!self.nodes.is_empty());
        while depth > 0 {
            depth -= 1;
            let reference = stack[depth];
            if reference & LEAF_BIT != 0 {
                let leaf = reference & !LEAF_BIT;
                let models = &self.leaves[leaf as usize];
                let mask = models.reach_mask(q);
                if mask != 0 {
                    found(leaf * LEAF_SIZE as u32, mask, models)?;
                }
                continue;
            }
            let node = &self.nodes[reference as usize];
            // Pushed last first, so that leaves come out in order.
            let mut mask = node.reach_mask(q);
            while mask != 0 {
                let lane = 31 - mask.leading_zeros();
                stack[depth] = node.child[lane as usize];
                depth += 1;
                mask &= !(1 << lane);
            }
        }
        ControlFlow::Continue(())
    }
}

/// Words of a node of [`FlatHierarchy::nodes`]: for each of the quantities x0, y0, k, mx,
/// my, the [`WIDTH`] children's lower bounds, then their upper bounds; the children's error
/// bounds; the children (a node index, or a leaf number with [`LEAF_BIT`] set; `u32::MAX`
/// where a lane has no child, whose bounds are NaN). Floats are stored as their bits.
pub const NODE_WORDS: usize = 12 * WIDTH;

/// Words of a leaf of [`FlatHierarchy::leaves`]: the [`LEAF_SIZE`] samples' x0, then y0, k,
/// mx, my and err (see [`ModelLanes`]), as float bits.
pub const LEAF_WORDS: usize = 6 * LEAF_SIZE;

/// Children per node of the flattened hierarchy.
pub const NODE_WIDTH: usize = WIDTH;

/// The bit of a child reference that marks a leaf.
pub const FLAT_LEAF_BIT: u32 = LEAF_BIT;

/// The part of a hierarchy that some query inside a box can visit, in flat arrays of words:
/// the tree walked by every back end. Its samples are the leaves' samples, [`LEAF_SIZE`]
/// slots per leaf in leaf order, then the unbounded samples; slots keep the order of the
/// hierarchy's sample indices, so that ties broken by index break the same way.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlatHierarchy {
    /// Nodes, [`NODE_WORDS`] each, the root first (none without bounded samples).
    pub nodes: Vec<u32>,
    /// Leaves, [`LEAF_WORDS`] each.
    pub leaves: Vec<u32>,
    /// For each sample slot, its index in [`Hierarchy::samples`]; `u32::MAX` for the slots
    /// of a partial last leaf, whose lanes reach nothing.
    pub slots: Vec<u32>,
    /// Slots of the leaves; the unbounded samples follow.
    pub bounded_slots: u32,
}

impl FlatHierarchy {
    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len() / NODE_WORDS
    }

    /// Number of leaves.
    pub fn leaf_count(&self) -> usize {
        self.leaves.len() / LEAF_WORDS
    }

    /// Calls `found(slot)` for the slot of every sample whose trajectory may reach the
    /// query's rectangle, as [`Hierarchy::for_each_candidate`] finds them (the same tests on
    /// the same values): the walk every back end makes over these arrays.
    pub fn for_each_candidate(&self, q: &QueryBox, mut found: impl FnMut(u32)) {
        let mut stack = [0u32; 32 * (WIDTH - 1) + WIDTH];
        let mut depth = usize::from(!self.nodes.is_empty());
        while depth > 0 {
            depth -= 1;
            let reference = stack[depth];
            if reference & LEAF_BIT != 0 {
                let leaf = (reference & !LEAF_BIT) as usize;
                let models =
                    ModelLanes::from_words(&self.leaves[leaf * LEAF_WORDS..][..LEAF_WORDS]);
                for_each_bit(models.reach_mask(q), |j| {
                    found(leaf as u32 * LEAF_SIZE as u32 + j)
                });
                continue;
            }
            let at = reference as usize * NODE_WORDS;
            let node = WideNode::from_words(&self.nodes[at..at + NODE_WORDS]);
            let mut mask = node.reach_mask(q);
            while mask != 0 {
                let lane = 31 - mask.leading_zeros();
                stack[depth] = node.child[lane as usize];
                depth += 1;
                mask &= !(1 << lane);
            }
        }
        (self.bounded_slots..self.slots.len() as u32).for_each(found);
    }
}

impl WideNode {
    fn to_words(self, out: &mut Vec<u32>) {
        for bounds in [self.x0, self.y0, self.k, self.mx, self.my] {
            for side in bounds {
                out.extend(side.map(f32::to_bits));
            }
        }
        out.extend(self.err.map(f32::to_bits));
        out.extend(self.child);
    }

    fn from_words(words: &[u32]) -> WideNode {
        let lanes =
            |at: usize| -> [f32; WIDTH] { std::array::from_fn(|j| f32::from_bits(words[at + j])) };
        let bounds = |q: usize| [lanes(2 * q * WIDTH), lanes((2 * q + 1) * WIDTH)];
        WideNode {
            x0: bounds(0),
            y0: bounds(1),
            k: bounds(2),
            mx: bounds(3),
            my: bounds(4),
            err: lanes(10 * WIDTH),
            child: std::array::from_fn(|j| words[11 * WIDTH + j]),
        }
    }
}

impl ModelLanes {
    fn to_words(self, out: &mut Vec<u32>) {
        for lanes in [self.x0, self.y0, self.k, self.mx, self.my, self.err] {
            out.extend(lanes.map(f32::to_bits));
        }
    }

    fn from_words(words: &[u32]) -> ModelLanes {
        let lanes = |q: usize| -> [f32; LEAF_SIZE] {
            std::array::from_fn(|j| f32::from_bits(words[q * LEAF_SIZE + j]))
        };
        ModelLanes {
            x0: lanes(0),
            y0: lanes(1),
            k: lanes(2),
            mx: lanes(3),
            my: lanes(4),
            err: lanes(5),
        }
    }
}

impl Hierarchy {
    /// The part of the hierarchy that queries inside `reach` can visit: its nodes with the
    /// children `reach` cannot reach left out (the bounds tests are monotonic in the box, so
    /// no query inside it reaches them), its reached leaves whole, and every unbounded sample.
    pub fn flatten(&self, reach: &QueryBox) -> FlatHierarchy {
        let mut flat = FlatHierarchy::default();
        if !self.nodes.is_empty() {
            self.flatten_node(0, reach, &mut flat);
        }
        flat.bounded_slots = flat.slots.len() as u32;
        flat.slots.extend(self.unbounded());
        flat
    }

    /// Appends node `index` and the part of its sub-tree that `reach` reaches to `flat`;
    /// returns the node's index there.
    fn flatten_node(&self, index: usize, reach: &QueryBox, flat: &mut FlatHierarchy) -> u32 {
        let node = &self.nodes[index];
        let slot = flat.node_count();
        flat.nodes.resize(flat.nodes.len() + NODE_WORDS, 0);
        let mut kept = WideNode::EMPTY;
        for_each_bit(node.reach_mask(reach), |lane| {
            let lane = lane as usize;
            let child = node.child[lane];
            kept.child[lane] = if child & LEAF_BIT != 0 {
                LEAF_BIT | self.flatten_leaf(child & !LEAF_BIT, flat)
            } else {
                self.flatten_node(child as usize, reach, flat)
            };
            for (to, from) in [
                (&mut kept.x0, &node.x0),
                (&mut kept.y0, &node.y0),
                (&mut kept.k, &node.k),
                (&mut kept.mx, &node.mx),
                (&mut kept.my, &node.my),
            ] {
                to[0][lane] = from[0][lane];
                to[1][lane] = from[1][lane];
            }
            kept.err[lane] = node.err[lane];
        });
        let mut words = Vec::with_capacity(NODE_WORDS);
        kept.to_words(&mut words);
        flat.nodes[slot * NODE_WORDS..(slot + 1) * NODE_WORDS].copy_from_slice(&words);
        slot as u32
    }

    /// Appends leaf `leaf` and its sample slots to `flat`; returns its number there.
    fn flatten_leaf(&self, leaf: u32, flat: &mut FlatHierarchy) -> u32 {
        let number = flat.leaf_count() as u32;
        self.leaves[leaf as usize].to_words(&mut flat.leaves);
        let first = leaf as usize * LEAF_SIZE;
        flat.slots.extend((first..first + LEAF_SIZE).map(|i| {
            if i < self.bounded {
                i as u32
            } else {
                u32::MAX
            }
        }));
        number
    }
}

/// Calls `found(j)` for every set bit `j` of `mask`, lowest first.
#[inline]
pub(super) fn for_each_bit(mut mask: u32, mut found: impl FnMut(u32)) {
    while mask != 0 {
        found(mask.trailing_zeros());
        mask &= mask - 1;
    }
}

/// Builds the sub-tree over `items` into `nodes` (exactly `2 * leaves - 1` entries, the first
/// at global index `base`), whose first leaf is number `first_leaf`; returns its bounds.
fn build_subtree(items: &mut [Item], nodes: &mut [Node], base: u32, first_leaf: u32) -> Bounds {
    let leaves = items.len().div_ceil(LEAF_SIZE);
    debug_assert_eq!(nodes.len(), 2 * leaves - 1);
    let bounds = if leaves == 1 {
        nodes[0].leaf = first_leaf;
        items
            .iter()
            .fold(Bounds::EMPTY, |b, item| b.union(&Bounds::of(&item.lin)))
    } else {
        let left_leaves = leaves.div_ceil(2);
        let split = left_leaves * LEAF_SIZE;
        let axis = widest_axis(items);
        let parallel = items.len() > PARALLEL_BUILD;
        split_along(items, split, axis);
        let (left_items, right_items) = items.split_at_mut(split);
        let (_, children) = nodes.split_at_mut(1);
        let (left_nodes, right_nodes) = children.split_at_mut(2 * left_leaves - 1);
        let left_base = base + 1;
        let right_base = base + 2 * left_leaves as u32;
        let right_first = first_leaf + left_leaves as u32;
        let (l, r) = if parallel {
            rayon::join(
                || build_subtree(left_items, left_nodes, left_base, first_leaf),
                || build_subtree(right_items, right_nodes, right_base, right_first),
            )
        } else {
            (
                build_subtree(left_items, left_nodes, left_base, first_leaf),
                build_subtree(right_items, right_nodes, right_base, right_first),
            )
        };
        l.union(&r)
    };
    nodes[0].bounds = bounds;
    nodes[0].skip = base + nodes.len() as u32;
    bounds
}

/// The split key with the largest spread over `items`.
fn widest_axis(items: &[Item]) -> usize {
    let mut lo = [f32::INFINITY; 6];
    let mut hi = [f32::NEG_INFINITY; 6];
    for item in items {
        let l = &item.lin;
        let coefficients = [l.x0, l.y0, l.k, l.mx, l.my, l.err];
        lo = std::array::from_fn(|axis| lesser(coefficients[axis], lo[axis]));
        hi = std::array::from_fn(|axis| greater(coefficients[axis], hi[axis]));
    }
    // The keys' spreads: halving is exact, so this is the spread of each key itself.
    let spread = |axis: usize| KEY_SCALE[axis] * (hi[axis] - lo[axis]);
    (0..6)
        .max_by(|&a, &b| spread(a).total_cmp(&spread(b)))
        .unwrap_or(0)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::sample::Sample;
    use crate::sampling::{hash_u32, hash_words};

    fn random(seed: u32) -> f32 {
        (hash_u32(seed) >> 8) as f32 / (1 << 24) as f32
    }

    /// Samples of every kind: sharp, defocused, moving, moving in depth, crossing the camera.
    fn samples(count: u32, coc: &CocCoefficients) -> Vec<Prepared> {
        samples_of_kinds(count, 5, coc)
    }

    /// Kinds 0 and 1 have straight trajectories, the others curved ones.
    pub(in super::super) fn samples_of_kinds(
        count: u32,
        kinds: u32,
        coc: &CocCoefficients,
    ) -> Vec<Prepared> {
        (0..count)
            .filter_map(|i| {
                let r = |d: u32| random(hash_words(&[i, d]));
                let kind = i % kinds;
                let w = 1.0 + 9.0 * r(0);
                let motion = match kind {
                    0 => [0.0; 3],
                    1 => [60.0 * (r(1) - 0.5) * w, 60.0 * (r(2) - 0.5) * w, 0.0],
                    2 => [20.0 * (r(1) - 0.5) * w, 5.0 * w, 1.5 * w * (r(3) - 0.5)],
                    3 => [4.0 * w, 3.0 * w, -1.9 * w * r(3)],
                    _ => [10.0 * w, 0.0, -3.0 * w],
                };
                let s = Sample {
                    x: 64.0 * r(4),
                    y: 48.0 * r(5),
                    u: 2.0 * r(6) - 1.0,
                    v: 2.0 * r(7) - 1.0,
                    t: r(8),
                    w,
                    motion,
                    ..Default::default()
                };
                Prepared::new(&s, coc)
            })
            .collect()
    }

    #[test]
    fn permute_puts_every_sample_where_the_order_says() {
        // Two radix passes, a partial last range and bucket; a shuffle across all of them.
        let n =
            (1 << (PERMUTE_BUCKET_SHIFT + PERMUTE_FAN_SHIFT)) + (1 << PERMUTE_BUCKET_SHIFT) + 17;
        let mut order: Vec<u32> = (0..n as u32).collect();
        for i in (1..n).rev() {
            let j = hash_words(&[i as u32, 7]) as usize % (i + 1);
            order.swap(i, j);
        }
        let original: Vec<Prepared> = (0..n)
            .map(|i| Prepared {
                rgb: [i as f32, 0.0, 0.0],
                ..Default::default()
            })
            .collect();
        let mut samples = original.clone();
        permute(&mut samples, &order);
        for (k, &from) in order.iter().enumerate() {
            assert_eq!(samples[k].rgb, original[from as usize].rgb, "position {k}");
        }
    }

    #[test]
    fn the_order_names_where_each_sample_came_from() {
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let mut input = samples_of_kinds(3000, 5, &coc);
        for (i, p) in input.iter_mut().enumerate() {
            p.rgb = [i as f32 * 0.5, 1.0, f32::NAN];
        }
        let plain = Hierarchy::build(input.clone(), &coc);
        let (hierarchy, order) = Hierarchy::build_with_order(input.clone(), &coc);
        assert_eq!(order.len(), input.len());
        for (k, (p, &i)) in hierarchy.samples().iter().zip(&order).enumerate() {
            let original = &input[i as usize];
            assert_eq!(
                (p.hx, p.hy, p.hw, p.rgb[0]),
                (original.hx, original.hy, original.hw, original.rgb[0])
            );
            assert_eq!(p.hx, plain.samples()[k].hx);
        }
    }

    #[test]
    fn queries_never_miss_a_sample() {
        queries_find_every_sample(5, false);
    }

    #[test]
    fn straight_trajectories_are_bounded_tightly() {
        queries_find_every_sample(2, true);
    }

    fn queries_find_every_sample(kinds: u32, tight: bool) {
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let pair = (coc.c0 as f32, coc.c1 as f32);
        let hierarchy = Hierarchy::build(samples_of_kinds(5000, kinds, &coc), &coc);
        assert_eq!(hierarchy.unbounded_count() > 0, kinds > 2);
        let mut found = Vec::new();
        let mut total_candidates = 0;
        let mut total_hits = 0;
        for q in 0..400u32 {
            let r = |d: u32| random(hash_words(&[q, d, 77]));
            let (x, y) = (70.0 * r(0) - 3.0, 52.0 * r(1) - 2.0);
            let (u, v, t) = (2.0 * r(2) - 1.0, 2.0 * r(3) - 1.0, r(4));
            let radius = 0.5 + 3.0 * r(5);
            found.clear();
            hierarchy
                .for_each_candidate(&QueryBox::point(x, y, u, v, t, radius), |i| found.push(i));
            total_candidates += found.len();
            for (i, p) in hierarchy.samples().iter().enumerate() {
                let pr = p.project(pair, u, v, t);
                let d2 = (pr.x - x).powi(2) + (pr.y - y).powi(2);
                if pr.w > 0.0 && d2 <= radius * radius {
                    total_hits += 1;
                    assert!(found.contains(&(i as u32)), "query {q} missed sample {i}");
                }
            }
        }
        if tight {
            // A square around the gather circle: at most 4 / pi as many candidates as hits.
            assert!(
                total_candidates * 3 <= total_hits * 4 + 400,
                "{total_candidates} {total_hits}"
            );
        }
    }

    #[test]
    fn box_queries_cover_all_their_points() {
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let pair = (coc.c0 as f32, coc.c1 as f32);
        let hierarchy = Hierarchy::build(samples(3000, &coc), &coc);
        let mut found = Vec::new();
        for q in 0..40u32 {
            let r = |d: u32| random(hash_words(&[q, d, 99]));
            let (x0, y0) = (60.0 * r(0), 44.0 * r(1));
            let (u0, v0, t0) = (1.5 * r(2) - 1.0, 1.5 * r(3) - 1.0, 0.75 * r(4));
            let query = QueryBox {
                u: [u0, u0 + 0.5],
                v: [v0, v0 + 0.5],
                s: [t0 - 0.5, t0 - 0.25],
                x: [x0, x0 + 4.0],
                y: [y0, y0 + 4.0],
            };
            found.clear();
            hierarchy.for_each_candidate(&query, |i| found.push(i));
            for j in 0..200u32 {
                let r = |d: u32| random(hash_words(&[q, j, d]));
                let (u, v, t) = (u0 + 0.5 * r(0), v0 + 0.5 * r(1), t0 + 0.25 * r(2));
                for (i, p) in hierarchy.samples().iter().enumerate() {
                    let pr = p.project(pair, u, v, t);
                    let inside = (x0..=x0 + 4.0).contains(&pr.x) && (y0..=y0 + 4.0).contains(&pr.y);
                    if pr.w > 0.0 && inside {
                        assert!(found.contains(&(i as u32)));
                    }
                }
            }
        }
    }

    #[test]
    fn flattened_parts_offer_the_candidates_of_the_whole() {
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let hierarchy = Hierarchy::build(samples(3000, &coc), &coc);
        let whole = QueryBox {
            u: [-1.0, 1.0],
            v: [-1.0, 1.0],
            s: [-0.5, 0.5],
            x: [-1e9, 1e9],
            y: [-1e9, 1e9],
        };
        let tile = QueryBox {
            x: [20.0, 36.0],
            y: [10.0, 26.0],
            ..whole
        };
        let full = hierarchy.flatten(&whole);
        let part = hierarchy.flatten(&tile);
        assert_eq!(full.node_count(), hierarchy.node_count());
        assert!(part.leaf_count() < full.leaf_count());
        assert!(part
            .slots
            .windows(2)
            .all(|p| p[0] < p[1] || p[1] == u32::MAX || p[0] == u32::MAX));
        for q in 0..300u32 {
            let r = |d: u32| random(hash_words(&[q, d, 31]));
            let (x, y) = (20.0 + 16.0 * r(0), 10.0 + 16.0 * r(1));
            let (u, v, t) = (2.0 * r(2) - 1.0, 2.0 * r(3) - 1.0, r(4));
            let query = QueryBox::point(x, y, u, v, t, 2.0 * r(5));
            let mut direct = Vec::new();
            hierarchy.for_each_candidate(&query, |i| direct.push(i));
            for flat in [&full, &part] {
                let mut walked = Vec::new();
                flat.for_each_candidate(&query, |slot| walked.push(flat.slots[slot as usize]));
                assert_eq!(walked, direct, "query {q}");
            }
        }
    }

    #[test]
    fn layout_is_complete() {
        let coc = CocCoefficients::default();
        // Partial last leaves included: every sample is reported once, in order.
        for count in [0, 1, 7, 8, 9, 13, 100, 1000] {
            let h = Hierarchy::build(samples(count, &coc), &coc);
            let mut all = Vec::new();
            let everything = QueryBox {
                u: [-1.0, 1.0],
                v: [-1.0, 1.0],
                s: [-0.5, 0.5],
                x: [-1e9, 1e9],
                y: [-1e9, 1e9],
            };
            h.for_each_candidate(&everything, |i| all.push(i));
            assert_eq!(all, (0..h.samples().len() as u32).collect::<Vec<_>>());
            let nowhere = QueryBox {
                x: [1e6, 1e6 + 1.0],
                ..everything
            };
            let mut reached = Vec::new();
            h.for_each_candidate(&nowhere, |i| reached.push(i));
            // Only samples whose trajectories cannot be bounded are offered to every query.
            assert_eq!(reached.len(), h.unbounded_count(), "{count} samples");
        }
    }
}
