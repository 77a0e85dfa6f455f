//! Teledyne RDI PD6 ASCII output (DVL).
