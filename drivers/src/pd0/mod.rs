//! Teledyne RDI PD0 binary ensembles (DVL); encoder for the simulator.
