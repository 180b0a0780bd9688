//! The depth-first layout of a binary tree kept in an array, for both trees that grow by
//! splitting their leaves: the memory's k-d trees ([`crate::index`]) and the interest map's
//! regions ([`crate::interest_map`]).
//!
//! A split appends its children at the array's end, so that a tree grown a split at a time has
//! its neighbours far apart in memory: a search or a descent loads a cache line a node, out of
//! a tree much larger than the caches once the learner has learned a lot. Laid out depth
//! first, with a split's two children next to each other and its subtree below before its
//! subtree above, every subtree is one contiguous run, and the last levels of a path (where
//! searches spend their time) share cache lines. The tree itself is unchanged: the same
//! splits, the same leaves, so that no answer depends on the layout.

/// `nodes` laid out depth first from the root `nodes[0]`. `children` gives a split's two
/// children (`None` for a leaf); `place` is told where a split's children now are (the first
/// at `Some(at)`, the second at `at + 1`), and `None` for each leaf, in order.
pub(crate) fn depth_first<N: Copy>(
    nodes: &[N],
    children: impl Fn(&N) -> Option<(usize, usize)>,
    mut place: impl FnMut(&mut N, Option<usize>),
) -> Vec<N> {
    let mut laid = Vec::with_capacity(nodes.len());
    laid.push(nodes[0]);
    // Nodes placed whose children are not: each still names its children by their old places.
    let mut stack = vec![0];
    while let Some(at) = stack.pop() {
        let Some((first, second)) = children(&laid[at]) else {
            place(&mut laid[at], None);
            continue;
        };
        let to = laid.len();
        laid.push(nodes[first]);
        laid.push(nodes[second]);
        place(&mut laid[at], Some(to));
        stack.push(to + 1);
        stack.push(to);
    }
    laid
}

/// Whether a tree that grew from `before` nodes to `after` is due a layout: when it reaches a
/// power of two (from [`FIRST`] on), so that laying out costs O(1) a node, amortised, and a
/// tree restored from its nodes is laid out where the original was.
pub(crate) fn due(before: usize, after: usize) -> bool {
    after >= FIRST && (before + 1).next_power_of_two() <= after
}

/// The number of nodes of the first layout: smaller trees stay in the caches as they are.
const FIRST: usize = 32;

#[cfg(test)]
mod tests {
    use super::*;

    /// A tree of (children) nodes, leaves numbered by their value, laid out: the same tree
    /// read from the root, every subtree contiguous, leaves told in depth-first order.
    #[test]
    fn a_tree_laid_out_is_the_same_tree_in_one_run_a_subtree() {
        #[derive(Clone, Copy, Debug, PartialEq)]
        enum T {
            Leaf(u32),
            Split(usize, usize),
        }
        let children = |n: &T| match *n {
            T::Split(a, b) => Some((a, b)),
            T::Leaf(_) => None,
        };
        // Grown as splits append: 0 -> (1, 2); 2 -> (3, 4); 1 -> (5, 6); 4 -> (7, 8).
        let nodes = [
            T::Split(1, 2),
            T::Split(5, 6),
            T::Split(3, 4),
            T::Leaf(3),
            T::Split(7, 8),
            T::Leaf(1),
            T::Leaf(2),
            T::Leaf(4),
            T::Leaf(5),
        ];
        let mut leaves = Vec::new();
        let laid = depth_first(&nodes, children, |n, at| match (n, at) {
            (T::Split(a, b), Some(at)) => (*a, *b) = (at, at + 1),
            (T::Leaf(v), None) => leaves.push(*v),
            _ => panic!("a leaf given children or a split none"),
        });
        fn read(t: &[T], n: usize, out: &mut Vec<u32>) {
            match t[n] {
                T::Leaf(v) => out.push(v),
                T::Split(a, b) => {
                    read(t, a, out);
                    read(t, b, out);
                }
            }
        }
        let (mut was, mut is) = (Vec::new(), Vec::new());
        read(&nodes, 0, &mut was);
        read(&laid, 0, &mut is);
        assert_eq!(was, [1, 2, 3, 4, 5]);
        assert_eq!(is, was);
        assert_eq!(leaves, was);
        // Depth first: the root's children, then the subtree of the first, then the second's.
        assert_eq!(
            laid,
            [
                T::Split(1, 2),
                T::Split(3, 4),
                T::Split(5, 6),
                T::Leaf(1),
                T::Leaf(2),
                T::Leaf(3),
                T::Split(7, 8),
                T::Leaf(4),
                T::Leaf(5),
            ]
        );
    }

    #[test]
    fn layouts_are_due_at_powers_of_two() {
        let by_two: Vec<usize> = (3..300).step_by(2).filter(|&n| due(n - 2, n)).collect();
        assert_eq!(by_two, [33, 65, 129, 257]);
        let by_seven: Vec<usize> = (8..300).step_by(7).filter(|&n| due(n - 7, n)).collect();
        assert_eq!(by_seven, [36, 64, 134, 260]);
        assert!(due(10, 40) && due(31, 32) && !due(32, 33) && !due(40, 40));
    }
}
