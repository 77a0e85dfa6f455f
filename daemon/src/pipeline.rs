//! The service pipeline: sources, stages, sinks.
