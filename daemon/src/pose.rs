//! Vehicle pose at ping time: navigation interpolation.
