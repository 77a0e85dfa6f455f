//! Point-cloud files: PLY, XYZ/TXT, LAS/LAZ.
