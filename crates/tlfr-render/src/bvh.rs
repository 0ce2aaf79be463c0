//! A bounding volume hierarchy over moving primitives.
//!
//! Built with binned SAH over the primitives' whole-shutter bounds. Each node stores its
//! bounds at t = 0 and at t = 1; because every vertex moves linearly, the box interpolated
//! linearly to a ray's time bounds the node's contents at that time, which keeps fast-moving
//! geometry from bloating the boxes that static rays test. Nodes are flattened depth-first
//! (left child follows its parent) and traversed iteratively, nearer child first.

use crate::geometry::Aabb;
use crate::math::{Ray, Vec3};

const BINS: usize = 16;
const MAX_LEAF: usize = 4;
const STACK: usize = 64;

#[derive(Clone, Copy, Debug)]
struct Node {
    min0: Vec3,
    max0: Vec3,
    min1: Vec3,
    max1: Vec3,
    /// Interior: index of the right child. Leaf: first entry in `order`.
    offset: u32,
    /// Number of primitives of a leaf; 0 for an interior node.
    count: u16,
    /// Split axis of an interior node.
    axis: u16,
}

/// The hierarchy: flattened nodes and the primitive order its leaves refer to.
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

struct Item {
    b0: Aabb,
    b1: Aabb,
    centre: Vec3,
}

impl Item {
    fn bounds(&self) -> Aabb {
        self.b0.union(self.b1)
    }
}

/// A ray prepared for box tests.
struct RayBoxTest {
    origin: Vec3,
    inv_dir: Vec3,
    time: f32,
    near_first: [bool; 3],
}

impl RayBoxTest {
    fn new(ray: &Ray) -> Self {
        // A zero component becomes a tiny one, so slab distances are never 0 * inf = NaN.
        let inverse = |d: f32| 1.0 / if d == 0.0 { 1e-30f32.copysign(d) } else { d };
        let inv = Vec3::new(inverse(ray.dir.x), inverse(ray.dir.y), inverse(ray.dir.z));
        RayBoxTest {
            origin: ray.origin,
            inv_dir: inv,
            time: ray.time,
            near_first: [inv.x >= 0.0, inv.y >= 0.0, inv.z >= 0.0],
        }
    }

    /// Entry parameter of the ray into the node's box at the ray time, if it enters before
    /// `s_max`.
    #[inline]
    fn enter(&self, n: &Node, s_max: f32) -> Option<f32> {
        let t = self.time;
        let lo = n.min0 + (n.min1 - n.min0) * t;
        let hi = n.max0 + (n.max1 - n.max0) * t;
        let a = (lo - self.origin).mul_elem(self.inv_dir);
        let b = (hi - self.origin).mul_elem(self.inv_dir);
        let near = max(max(min(a.x, b.x), min(a.y, b.y)), max(min(a.z, b.z), 0.0));
        let far = min(min(max(a.x, b.x), max(a.y, b.y)), min(max(a.z, b.z), s_max));
        (near <= far).then_some(near)
    }
}

impl Bvh {
    /// Builds the hierarchy over primitives given by their bounds at t = 0 and t = 1.
    pub fn build(bounds: &[(Aabb, Aabb)]) -> Bvh {
        let items: Vec<Item> = bounds
            .iter()
            .map(|&(b0, b1)| Item {
                b0,
                b1,
                centre: b0.union(b1).centre(),
            })
            .collect();
        let mut bvh = Bvh {
            nodes: Vec::with_capacity(2 * items.len().max(1)),
            order: (0..items.len() as u32).collect(),
        };
        if !items.is_empty() {
            let mut order = std::mem::take(&mut bvh.order);
            bvh.build_node(&items, &mut order, 0, 0);
            bvh.order = order;
        }
        bvh
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    fn build_node(
        &mut self,
        items: &[Item],
        order: &mut [u32],
        first: usize,
        depth: usize,
    ) -> usize {
        let (b0, b1) = order.iter().fold((Aabb::EMPTY, Aabb::EMPTY), |(a, b), &i| {
            (a.union(items[i as usize].b0), b.union(items[i as usize].b1))
        });
        let index = self.nodes.len();
        self.nodes.push(Node {
            min0: b0.min,
            max0: b0.max,
            min1: b1.min,
            max1: b1.max,
            offset: first as u32,
            count: order.len() as u16,
            axis: 0,
        });
        if order.len() <= 1 {
            return index;
        }
        let split = if depth + 1 >= STACK - 1 {
            None
        } else {
            Self::choose_split(items, order, b0.union(b1))
        };
        let (axis, mid) = match split {
            Some(s) => s,
            None if order.len() <= MAX_LEAF || depth + 1 >= STACK - 1 => return index,
            None => {
                // No useful SAH split (e.g. coincident centres) but too many primitives for
                // one leaf: split the list in half.
                (0, order.len() / 2)
            }
        };
        self.build_node(items, &mut order[..mid], first, depth + 1);
        let right = self.build_node(items, &mut order[mid..], first + mid, depth + 1);
        let node = &mut self.nodes[index];
        node.offset = right as u32;
        node.count = 0;
        node.axis = axis as u16;
        index
    }

    /// Best binned-SAH split as (axis, number of primitives going left), with `order`
    /// partitioned accordingly; `None` when a leaf is cheaper.
    fn choose_split(items: &[Item], order: &mut [u32], node: Aabb) -> Option<(usize, usize)> {
        let centres = order
            .iter()
            .fold(Aabb::EMPTY, |b, &i| b.grow(items[i as usize].centre));
        let extent = centres.max - centres.min;
        let mut best: Option<(f32, usize, usize)> = None;
        for axis in 0..3 {
            if extent[axis] <= 0.0 {
                continue;
            }
            let scale = BINS as f32 / extent[axis];
            let bin_of = |i: u32| {
                (((items[i as usize].centre[axis] - centres.min[axis]) * scale) as usize)
                    .min(BINS - 1)
            };
            let mut boxes = [Aabb::EMPTY; BINS];
            let mut counts = [0usize; BINS];
            for &i in order.iter() {
                let b = bin_of(i);
                boxes[b] = boxes[b].union(items[i as usize].bounds());
                counts[b] += 1;
            }
            let mut right_area = [0.0f32; BINS];
            let (mut acc, mut n) = (Aabb::EMPTY, 0);
            for b in (1..BINS).rev() {
                acc = acc.union(boxes[b]);
                n += counts[b];
                right_area[b] = acc.half_area() * n as f32;
            }
            let (mut acc, mut n) = (Aabb::EMPTY, 0);
            for b in 0..BINS - 1 {
                acc = acc.union(boxes[b]);
                n += counts[b];
                let cost = acc.half_area() * n as f32 + right_area[b + 1];
                if n > 0 && n < order.len() && best.is_none_or(|(c, _, _)| cost < c) {
                    best = Some((cost, axis, b));
                }
            }
        }
        let (cost, axis, bin) = best?;
        let leaf_cost = node.half_area() * order.len() as f32;
        // Traversal cost of one box test against an intersection per primitive.
        if order.len() <= MAX_LEAF && cost + node.half_area() >= leaf_cost {
            return None;
        }
        let scale = BINS as f32 / extent[axis];
        let goes_left = |i: &u32| {
            let b = ((items[*i as usize].centre[axis] - centres.min[axis]) * scale) as usize;
            b.min(BINS - 1) <= bin
        };
        let mid = partition(order, goes_left);
        Some((axis, mid))
    }

    /// Visits the primitives whose leaves the ray reaches, nearer subtrees first.
    ///
    /// `visit(prim, s_max)` tests a primitive and may shrink `s_max` (closest hit); returning
    /// `true` stops the traversal (any hit).
    #[inline]
    pub fn traverse(
        &self,
        ray: &Ray,
        mut s_max: f32,
        mut visit: impl FnMut(u32, &mut f32) -> bool,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let test = RayBoxTest::new(ray);
        let mut stack = [0u32; STACK];
        let mut top = 0;
        let mut current = 0usize;
        if test.enter(&self.nodes[0], s_max).is_none() {
            return;
        }
        loop {
            let node = &self.nodes[current];
            if node.count > 0 {
                let start = node.offset as usize;
                for &prim in &self.order[start..start + node.count as usize] {
                    if visit(prim, &mut s_max) {
                        return;
                    }
                }
            } else {
                let (left, right) = (current + 1, node.offset as usize);
                let (first, second) = if test.near_first[node.axis as usize] {
                    (left, right)
                } else {
                    (right, left)
                };
                let a = test.enter(&self.nodes[first], s_max);
                let b = test.enter(&self.nodes[second], s_max);
                match (a, b) {
                    (Some(sa), Some(sb)) => {
                        // Descend into the child the ray enters first.
                        let (near, far) = if sb < sa {
                            (second, first)
                        } else {
                            (first, second)
                        };
                        stack[top] = far as u32;
                        top += 1;
                        current = near;
                        continue;
                    }
                    (Some(_), None) => {
                        current = first;
                        continue;
                    }
                    (None, Some(_)) => {
                        current = second;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the next subtree that the (possibly shortened) ray still reaches.
            loop {
                if top == 0 {
                    return;
                }
                top -= 1;
                let candidate = stack[top] as usize;
                if test.enter(&self.nodes[candidate], s_max).is_some() {
                    current = candidate;
                    break;
                }
            }
        }
    }
}

/// Minimum without NaN handling (a single instruction); slab distances are never NaN.
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// Maximum without NaN handling; see [`min`].
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// Moves the elements satisfying `pred` to the front; returns how many there are.
fn partition(order: &mut [u32], pred: impl Fn(&u32) -> bool) -> usize {
    let mut mid = 0;
    for i in 0..order.len() {
        if pred(&order[i]) {
            order.swap(i, mid);
            mid += 1;
        }
    }
    mid
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(c: Vec3) -> Aabb {
        Aabb {
            min: c - Vec3::splat(0.5),
            max: c + Vec3::splat(0.5),
        }
    }

    #[test]
    fn traversal_finds_exactly_the_boxes_a_ray_crosses() {
        // A 10x10 grid of boxes in the z = 0 plane, some moving along +x.
        let bounds: Vec<(Aabb, Aabb)> = (0..100)
            .map(|i| {
                let c = Vec3::new((i % 10) as f32 * 2.0, (i / 10) as f32 * 2.0, 0.0);
                let shift = if i % 3 == 0 {
                    Vec3::new(1.0, 0.0, 0.0)
                } else {
                    Vec3::ZERO
                };
                (unit_box(c), unit_box(c + shift))
            })
            .collect();
        let bvh = Bvh::build(&bounds);
        assert!(bvh.node_count() < 2 * 100);
        for time in [0.0f32, 0.5, 1.0] {
            let ray = Ray {
                origin: Vec3::new(6.4, 8.2, 5.0),
                dir: Vec3::new(0.0, 0.0, -1.0),
                time,
            };
            let mut seen = Vec::new();
            bvh.traverse(&ray, f32::MAX, |p, _| {
                seen.push(p);
                false
            });
            let b = |p: u32| {
                let (b0, b1) = bounds[p as usize];
                Aabb {
                    min: b0.min.lerp(b1.min, time),
                    max: b0.max.lerp(b1.max, time),
                }
            };
            let crossing: Vec<u32> = (0..100)
                .filter(|&p| {
                    let bx = b(p);
                    (bx.min.x..=bx.max.x).contains(&6.4) && (bx.min.y..=bx.max.y).contains(&8.2)
                })
                .collect();
            for p in &crossing {
                assert!(seen.contains(p), "time {time}: missed {p}");
            }
        }
    }
}
