//! PPS edges from the Linux PPS API.
