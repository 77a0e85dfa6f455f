//! Registration of soundings against the photogrammetry model.
