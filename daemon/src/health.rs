//! The health state and the operator socket.
