//! One clock: every sensor time base mapped onto UTC with PPS.
