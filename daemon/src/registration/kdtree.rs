//! The nearest-neighbour index: kiddo's immutable k-d tree over f32 local coordinates.

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

pub struct Tree {
    tree: ImmutableKdTree<f32, u32, 3, 32>,
    len: usize,
}

impl std::fmt::Debug for Tree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tree({} points)", self.len)
    }
}

impl Tree {
    pub fn new(points: &[[f32; 3]]) -> Self {
        Tree { tree: ImmutableKdTree::new_from_slice(points), len: points.len() }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Index and squared distance of the nearest point, `None` for an empty tree.
    #[inline]
    pub fn nearest(&self, q: &[f32; 3]) -> Option<(usize, f32)> {
        if self.len == 0 {
            return None;
        }
        let nn = self.tree.nearest_one::<SquaredEuclidean>(q);
        Some((nn.item as usize, nn.distance))
    }
}
